"""Section geometry (NACA profiles, the soft-wing section) and gmsh -> dolfinx meshing."""

from fsi.geometry.naca import Profile, naca4
from fsi.geometry.softwing import SoftWingSection

__all__ = ["Profile", "SoftWingSection", "naca4"]
