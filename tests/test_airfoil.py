"""Airfoil meshes (gmsh O-mesh with a y+ boundary layer) and a laminar section flow."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fsi.errors import ParameterError
from fsi.fluid.airfoil import (
    FARFIELD,
    WALL,
    AirfoilMesh,
    airfoil_mesh,
    check_profile,
    first_cell_height,
)
from fsi.fluid.ns import Farfield, FlowSettings, IncompressibleFlow, Wall
from fsi.geometry.naca import Profile, naca4


def test_first_cell_height_gives_the_requested_y_plus():
    """y+ = u_tau y / nu with u_tau from the same flat-plate cf: 1 at Re 6e6, 1 m chord."""
    y = first_cell_height(6e6, 1.0, 1.0)
    cf = 0.026 * 6e6 ** (-1 / 7)
    assert math.isclose(y * math.sqrt(0.5 * cf) * 6e6, 1.0, rel_tol=1e-12)
    assert 1e-6 < y < 1e-5


def test_mesh_is_valid_and_tagged():
    data, first = airfoil_mesh(naca4("naca0012", 80), 1e5, AirfoilMesh(
        farfield_chords=10, surface_cells=40, h_far=2.0), comm=MPI.COMM_SELF)
    mesh = data.mesh
    x = mesh.geometry.x
    c = mesh.geometry.dofmaps[0]
    a, b = x[c[:, 1]] - x[c[:, 0]], x[c[:, 2]] - x[c[:, 0]]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    assert np.all(det > 0)  # no inverted cell
    wall = data.facet_tags.find(WALL)
    far = data.facet_tags.find(FARFIELD)
    assert len(wall) >= 80 and len(far) >= 8
    # the nearest interior node to the wall sits about one first-layer height away
    from fsi.fluid.walldistance import distance_to_segments, wall_segments

    d = distance_to_segments(x[:, :2], wall_segments(mesh, data.facet_tags, [WALL]))
    assert 0.5 * first < d[d > 1e-12].min() < 1.5 * first


def test_bad_profiles_and_meshes_are_refused():
    with pytest.raises(ParameterError, match="farfield_chords"):
        AirfoilMesh(farfield_chords=3)
    t = np.linspace(0, 1, 20)
    upper = np.column_stack([t, 0.1 * np.sin(np.pi * t)])
    lower = np.column_stack([t, -0.2 * np.sin(3 * np.pi * t)])  # crosses the upper surface
    with pytest.raises(ParameterError, match="cross"):
        check_profile(Profile(upper, lower, True))
    flat = Profile(np.column_stack([t, 0 * t]), np.column_stack([t, 0 * t]), True)
    with pytest.raises(ParameterError, match="profile"):
        check_profile(flat)


def test_symmetric_section_has_no_lift_at_zero_incidence():
    """NACA 0012, Re 200, laminar: CL = 0 within 1e-3, drag positive (mostly viscous)."""
    data, _ = airfoil_mesh(naca4("naca0012", 100), 200, AirfoilMesh(
        farfield_chords=20, surface_cells=60, h_far=2.0), comm=MPI.COMM_SELF)

    def freestream(x):
        return np.vstack([np.ones(x.shape[1]), np.zeros(x.shape[1])])

    flow = IncompressibleFlow(data.mesh, data.facet_tags, 1.0 / 200,
                              [Wall(WALL), Farfield(FARFIELD, freestream)],
                              FlowSettings(cfl_initial=5, cfl_growth=1.3, cfl_max=1e4))
    flow.w.x.array[flow._V_to_W[0::2]] = 1.0
    assert flow.solve_steady().converged
    f = flow.forces(WALL, moment_point=(0.25, 0.0))
    CL, CD = 2 * f["Fy"], 2 * f["Fx"]
    assert abs(CL) < 1e-3
    assert 0.1 < CD < 0.6 and f["Fx_pressure"] < f["Fx"]


def test_symmetric_profile_gets_a_mirror_symmetric_mesh():
    """Every node of a NACA 00xx mesh has its mirror image (so CL(0) = 0 is not spoilt)."""
    from scipy.spatial import cKDTree

    data, _ = airfoil_mesh(naca4("naca0012", 80), 1e5, AirfoilMesh(
        farfield_chords=10, surface_cells=40, h_far=2.0), comm=MPI.COMM_SELF)
    x = data.mesh.geometry.x[:, :2]
    dist, _ = cKDTree(x).query(x * [1.0, -1.0])
    assert dist.max() < 1e-12
    assert len(data.facet_tags.find(WALL)) % 2 == 0
