"""gmsh O-type meshes around a closed 2D profile, with a boundary layer sized for y+.

The profile (any :class:`fsi.geometry.naca.Profile`: NACA, a deformed soft-wing surface or a
``.dat`` file) is split into its upper and lower surfaces, each a spline with bump-clustered
nodes at the leading and trailing edges; a circular farfield of radius R (in chords) is centred
at the mid chord. gmsh's boundary-layer field extrudes ``layers`` triangle-split layers with a
geometric growth from a first height chosen for the requested y+ (flat-plate estimate), with a
fan of cells around a sharp trailing edge. Triangles throughout (dolfinx needs one cell type).
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fsi.errors import ParameterError, check_ranges
from fsi.geometry.meshing import mesh_from_gmsh, size_growing_from
from fsi.geometry.naca import Profile, naca4

FLUID = 1
WALL, FARFIELD = 1, 2


def first_cell_height(reynolds: float, chord_m: float, y_plus: float = 1.0) -> float:
    """Wall-normal height for a given y+ from the flat-plate friction cf = 0.026 Re^(-1/7)."""
    if not reynolds > 0:
        raise ParameterError("reynolds", reynolds, "> 0")
    cf = 0.026 * reynolds ** (-1.0 / 7.0)
    return y_plus * chord_m / (reynolds * math.sqrt(0.5 * cf))


@dataclass
class AirfoilMesh:
    """Mesh parameters (lengths in chords unless the name says m).

    Attributes:
        farfield_chords: farfield radius R / c, >= 5.
        surface_cells: cells along each surface (upper, lower).
        y_plus: target y+ of the first cell at the given Reynolds number, [0.1, 300]; above 5
            the boundary layer is not resolved and the polar needs a weak wall law
            (``wall_law = "spalding"``).
        growth: layer-to-layer growth ratio of the boundary layer (1.05 .. 1.5).
        bl_thickness: boundary-layer mesh thickness / c.
        h_far: cell size at the farfield / c.
        bump: clustering of surface nodes at the leading and trailing edges (gmsh "Bump").
        mirror: for a profile symmetric about its chord line (sharp TE), mesh the upper half
            and mirror it, so that the mesh is exactly symmetric: an unstructured full mesh
            gave NACA 0012 (SST, Re 6e6) CL = -0.03 at zero incidence.
    """

    farfield_chords: float = 50.0
    surface_cells: int = 120
    y_plus: float = 1.0
    growth: float = 1.15
    bl_thickness: float = 0.05
    h_far: float = 5.0
    bump: float = 0.1
    mirror: bool = True

    def __post_init__(self):
        checks = {
            "farfield_chords": (self.farfield_chords >= 5, ">= 5 chords"),
            "surface_cells": (self.surface_cells >= 20, ">= 20"),
            "y_plus": (0.1 <= self.y_plus <= 300, "[0.1, 300]"),
            "growth": (1.05 <= self.growth <= 1.5, "[1.05, 1.5]"),
            "bl_thickness": (0 < self.bl_thickness <= 0.5, "(0, 0.5] chords"),
            "h_far": (0 < self.h_far <= self.farfield_chords, "(0, farfield_chords]"),
            "bump": (0 < self.bump <= 1, "(0, 1]"),
        }
        check_ranges("mesh", self, checks)


def check_profile(profile: Profile) -> None:
    """Refuse a profile that is not a simple closed curve (gmsh would fail obscurely)."""
    loop = profile.loop()
    if len(loop) < 8:
        raise ParameterError("profile", f"{len(loop)} points", ">= 8 points")
    if not np.all(np.isfinite(loop)):
        raise ParameterError("profile", "non-finite coordinates", "finite coordinates")
    closed = np.vstack([loop, loop[:1]])
    seg = np.stack([closed[:-1], closed[1:]], axis=1)
    n = len(seg)
    a, b = seg[:, None, 0], seg[:, None, 1]
    c, d = seg[None, :, 0], seg[None, :, 1]

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (
            p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    hits = ((cross(a, b, c) * cross(a, b, d) < 0) & (cross(c, d, a) * cross(c, d, b) < 0))
    i, j = np.nonzero(np.triu(hits, 2))
    keep = ~((i == 0) & (j == n - 1))
    if np.any(keep):
        raise ParameterError("profile", f"segments {i[keep][0]} and {j[keep][0]} cross",
                             "a simple (non self-intersecting) closed curve")
    area = 0.5 * np.sum(closed[:-1, 0] * closed[1:, 1] - closed[1:, 0] * closed[:-1, 1])
    if abs(area) < 1e-12 * profile.chord**2:
        raise ParameterError("profile", "zero enclosed area", "a closed curve with thickness")


def read_profile(path: str | Path, chord_m: float = 1.0) -> Profile:
    """A profile from a Selig-format ``.dat`` file, scaled to ``chord_m``.

    The file has a name line, then x y rows from the TE over the upper surface to the LE and
    back over the lower surface.
    """
    path = Path(path)
    if not path.is_file():
        raise ParameterError("--profile", str(path), "naca#### or an existing .dat file")
    rows = []
    for line in path.read_text().splitlines():
        parts = line.replace(",", " ").split()
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except (ValueError, IndexError):
            continue
    xy = np.array(rows)
    if len(xy) < 8:
        raise ParameterError("--profile", str(path), "a .dat file with >= 8 coordinate rows")
    le = int(np.argmin(xy[:, 0]))
    upper, lower = xy[: le + 1][::-1], xy[le:]
    x0, x1 = xy[le, 0], max(upper[-1, 0], lower[-1, 0])
    scale = chord_m / (x1 - x0)
    upper = (upper - xy[le]) * scale
    lower = (lower - xy[le]) * scale
    closed = bool(np.allclose(upper[-1], lower[-1], atol=1e-9 * chord_m))
    profile = Profile(upper, lower, closed)
    check_profile(profile)
    return profile


def profile_from_name(name: str, chord_m: float, closed_te: bool, n: int = 200) -> Profile:
    """``naca####`` (cosine spaced) or a ``.dat`` file."""
    if name.lower().startswith("naca") and not name.lower().endswith(".dat"):
        return naca4(name, n=n, chord=chord_m, closed_te=closed_te)
    return read_profile(name, chord_m)


def airfoil_mesh(profile: Profile, reynolds: float, opts: AirfoilMesh | None = None,
                 comm=MPI.COMM_WORLD):
    """Distributed O-mesh around ``profile`` (tags: WALL the profile, FARFIELD the circle).

    Returns:
        (mesh data, first cell height [m]).
    """
    opts = opts or AirfoilMesh()
    check_profile(profile)
    c = profile.chord
    first = first_cell_height(reynolds, c, opts.y_plus)
    R = opts.farfield_chords * c
    centre = 0.5 * (profile.upper[0] + 0.5 * (profile.upper[-1] + profile.lower[-1]))
    if opts.mirror and is_symmetric(profile):
        return _mirrored_mesh(profile, opts, first, R, centre, comm), first

    def build(model):
        import gmsh

        geo = model.geo
        up = [geo.addPoint(x, y, 0.0) for x, y in profile.upper]
        lo = [up[0]] + [geo.addPoint(x, y, 0.0) for x, y in profile.lower[1:-1]]
        lo.append(up[-1] if profile.closed_te else geo.addPoint(*profile.lower[-1], 0.0))
        s_up = geo.addSpline(up)
        s_lo = geo.addSpline(lo)
        curves = [s_up, s_lo]
        if not profile.closed_te:
            curves.append(geo.addLine(lo[-1], up[-1]))
        wall_loop = geo.addCurveLoop([-s_lo, s_up] if profile.closed_te else
                                     [-s_lo, s_up, -curves[2]])
        ctr = geo.addPoint(centre[0], centre[1], 0.0)
        ring = [geo.addPoint(centre[0] + R * math.cos(a), centre[1] + R * math.sin(a), 0.0)
                for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)]
        arcs = [geo.addCircleArc(ring[i], ctr, ring[(i + 1) % 4]) for i in range(4)]
        far_loop = geo.addCurveLoop(arcs)
        surf = geo.addPlaneSurface([far_loop, wall_loop])
        geo.synchronize()
        n = opts.surface_cells + 1
        for curve in (s_up, s_lo):
            model.mesh.setTransfiniteCurve(curve, n, "Bump", opts.bump)
        if not profile.closed_te:
            model.mesh.setTransfiniteCurve(curves[2], 4)
        for arc in arcs:
            model.mesh.setTransfiniteCurve(arc, max(8, int(0.5 * math.pi * R / (opts.h_far * c))))
        f = model.mesh.field
        bl = f.add("BoundaryLayer")
        f.setNumbers(bl, "CurvesList", curves)
        f.setNumber(bl, "Size", first)
        f.setNumber(bl, "Ratio", opts.growth)
        f.setNumber(bl, "Thickness", opts.bl_thickness * c)
        f.setNumber(bl, "Quads", 0)
        if profile.closed_te:
            f.setNumbers(bl, "FanPointsList", [up[-1]])
            f.setNumbers(bl, "FanPointsSizesList", [9])
        f.setAsBoundaryLayer(bl)
        # cell size grows linearly with the distance from the profile
        size_growing_from(model, curves, c / opts.surface_cells * 2.0, 0.12, opts.h_far * c)
        gmsh.option.setNumber("Mesh.Algorithm", 5)
        model.addPhysicalGroup(2, [surf], FLUID, "fluid")
        model.addPhysicalGroup(1, curves, WALL, "wall")
        model.addPhysicalGroup(1, arcs, FARFIELD, "farfield")
        model.mesh.generate(2)

    return mesh_from_gmsh(build, comm, gdim=2), first


def is_symmetric(profile: Profile) -> bool:
    """Upper and lower surfaces mirror images about the chord line y = 0 (sharp TE)."""
    up, lo = profile.upper, profile.lower
    return bool(profile.closed_te and up.shape == lo.shape and np.allclose(
        up, lo * [1.0, -1.0], rtol=0.0, atol=1e-12 * profile.chord)
        and np.allclose(up[[0, -1], 1], 0.0, atol=1e-12 * profile.chord))


def _mirrored_mesh(profile: Profile, opts: AirfoilMesh, first: float, R: float, centre,
                   comm):
    """Mesh the half domain y >= 0 with gmsh (on rank 0), mirror it, distribute it."""
    import types

    import basix.ufl
    import dolfinx
    import ufl

    from fsi.geometry.meshing import gmsh_session, number_arrays_canonically

    c = profile.chord
    x_all = np.zeros((0, 2))
    cells = np.zeros((0, 3), dtype=np.int64)
    error = None
    with gmsh_session() as model:
        if comm.rank == 0:
            try:
                x_half, tri = _half_mesh(model, profile, opts, first, R, centre)
                x_half, tri = number_arrays_canonically(x_half, tri)  # not as gmsh had it
                on_axis = np.abs(x_half[:, 1]) < 1e-14 * c
                n = len(x_half)
                mirror_index = np.where(on_axis, np.arange(n),
                                        n + np.cumsum(~on_axis) - 1)
                x_all = np.vstack([x_half, x_half[~on_axis] * [1.0, -1.0]])
                cells = np.vstack([tri, mirror_index[tri][:, [0, 2, 1]]]).astype(np.int64)
            except Exception as exc:  # re-raised on all ranks below
                error = exc
        error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    element = ufl.Mesh(basix.ufl.element("Lagrange", "triangle", 1, shape=(2,)))
    mesh = dolfinx.mesh.create_mesh(comm, cells, element, x_all)
    fdim = 1
    mesh.topology.create_connectivity(fdim, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, facets)[:, :2]
    far = np.linalg.norm(mid - np.asarray(centre), axis=1) > 0.5 * R
    values = np.where(far, FARFIELD, WALL).astype(np.int32)
    order = np.argsort(facets)
    tags = dolfinx.mesh.meshtags(mesh, fdim, facets[order], values[order])
    return types.SimpleNamespace(mesh=mesh, facet_tags=tags, cell_tags=None)


def _half_mesh(model, profile: Profile, opts: AirfoilMesh, first: float, R: float, centre):
    """The half domain y >= 0 meshed by gmsh: nodes (n, 2) and triangles (m, 3), 0-based.

    Its boundary: the profile's upper surface, the wake and front cuts along y = 0 and the
    farfield semicircle.
    """
    import gmsh

    c = profile.chord
    geo = model.geo
    up = [geo.addPoint(x, y, 0.0) for x, y in profile.upper]  # LE -> TE
    surface = geo.addSpline(up)
    f_le = geo.addPoint(centre[0] - R, 0.0, 0.0)
    f_te = geo.addPoint(centre[0] + R, 0.0, 0.0)
    ctr = geo.addPoint(centre[0], 0.0, 0.0)
    arc = geo.addCircleArc(f_te, ctr, f_le)
    front = geo.addLine(f_le, up[0])
    wake = geo.addLine(up[-1], f_te)
    geo.addPlaneSurface([geo.addCurveLoop([surface, wake, arc, front])])
    geo.synchronize()
    mesh = model.mesh
    mesh.setTransfiniteCurve(surface, opts.surface_cells + 1, "Bump", opts.bump)
    mesh.setTransfiniteCurve(arc, max(8, int(math.pi * R / (opts.h_far * c))))
    f = mesh.field
    bl = f.add("BoundaryLayer")
    f.setNumbers(bl, "CurvesList", [surface])
    f.setNumbers(bl, "PointsList", [up[0], up[-1]])
    f.setNumber(bl, "Size", first)
    f.setNumber(bl, "Ratio", opts.growth)
    f.setNumber(bl, "Thickness", opts.bl_thickness * c)
    f.setNumber(bl, "Quads", 0)
    f.setAsBoundaryLayer(bl)
    size_growing_from(model, [surface], 2.0 * c / opts.surface_cells, 0.12, opts.h_far * c)
    gmsh.option.setNumber("Mesh.Algorithm", 5)
    mesh.generate(2)
    tags, x, _ = mesh.getNodes()
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    types, _, nodes = mesh.getElements(2)
    tri = np.concatenate([n for t, n in zip(types, nodes, strict=True) if t == 2])
    return x.reshape(-1, 3)[:, :2].copy(), index[tri.astype(np.int64)].reshape(-1, 3)
