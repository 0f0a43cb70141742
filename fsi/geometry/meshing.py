"""gmsh -> dolfinx: build a gmsh model on rank 0, distribute the mesh over the communicator."""

from collections.abc import Callable
from contextlib import contextmanager

import gmsh
import numpy as np
from dolfinx.io import gmsh as gmshio
from mpi4py import MPI


@contextmanager
def gmsh_session(verbose: bool = False):
    """Initialise gmsh for one model (finalising it afterwards unless it was already running)."""
    owner = not gmsh.isInitialized()
    if owner:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 1 if verbose else 0)
    gmsh.option.setNumber("General.NumThreads", 1)  # deterministic meshes
    gmsh.clear()
    try:
        yield gmsh.model
    finally:
        gmsh.clear()
        if owner:
            gmsh.finalize()


SNAP_BITS = 40
"""Coordinates are rounded to 2^-SNAP_BITS of the mesh's extent (rounded up to a power of 2):
7e-12 m on a 4.6 m domain; 1.2e-10 m, 3e-5 of the first cell, on TMR's NACA 0012 at y+ 1."""


def snap_quantum(points: np.ndarray) -> float:
    """The power of 2 that :func:`snap` rounds the coordinates ``points`` (n, 3) to."""
    extent = float(np.ptp(points, axis=0).max()) if len(points) else 1.0
    return 2.0 ** (np.ceil(np.log2(max(extent, 1e-300))) - SNAP_BITS)


def snap(points: np.ndarray, quantum: float) -> np.ndarray:
    """``points`` rounded to multiples of ``quantum`` (a power of 2: exact arithmetic)."""
    return np.round(points / quantum) * quantum


def canonical_rank(points: np.ndarray) -> np.ndarray:
    """Each point's index in the lexicographic order of the points (x, then y, then z)."""
    order = np.lexsort(np.asarray(points).T[::-1])
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank


def canonical_rows(rows: np.ndarray) -> np.ndarray:
    """The order that sorts ``rows`` (elements as node indices) by their sorted node indices."""
    key = np.sort(rows, axis=1)
    return np.lexsort(key.T[::-1])


def number_arrays_canonically(points: np.ndarray, cells: np.ndarray):
    """:func:`number_canonically` for a mesh given as arrays (0-based cells).

    Returns ``points`` snapped and in the order of their coordinates, and ``cells``
    renumbered and in the order of their nodes.
    """
    points = snap(points, snap_quantum(points))
    rank = canonical_rank(points)
    ordered = np.empty_like(points)
    ordered[rank] = points
    cells = rank[cells]
    return ordered, cells[canonical_rows(cells)]


def number_canonically(model) -> float:
    """Number gmsh's mesh by its coordinates; return the quantum to :func:`snap` them to.

    The nodes are renumbered in the order of their snapped coordinates (those of the cells
    first), and the elements of each entity are stored in the order of their nodes.

    gmsh numbers the nodes and stores the elements of one model in an order that depends
    on where its objects lie in memory, so it differs from process to process, and now and
    then a few coordinates differ in the last digits. Measured (gmsh 4.15, one thread): the
    half-domain NACA 0012 flow mesh came in 5 node orders in 12 processes (the same
    triangles, each with its nodes in the same cyclic order), the unmirrored NACA 2412 one
    (2234 nodes) with 3 sets of coordinates, at most 1.3e-14 m apart, in 29 processes.
    dolfinx orders the cells, the dofs and so every sum of an assembly after that
    numbering: two runs of one command differed in the last digits, and on a failing path
    in their outcome. With this numbering and :func:`mesh_from_gmsh` snapping the
    coordinates, the mesh handed to dolfinx depends only on the nodes and elements gmsh
    made (``tests/test_geometry.py``), unless a coordinate's difference straddles the
    middle between two multiples of the quantum.
    """
    tags, xyz, _ = model.mesh.getNodes()
    quantum = snap_quantum(xyz.reshape(-1, 3))
    xyz = snap(xyz.reshape(-1, 3), quantum)
    # the cells' nodes first: dolfinx's model_to_mesh fails on a node that no cell uses (a
    # spline's control point, say) numbered below one that a cell uses
    cell_nodes = np.concatenate(model.mesh.getElements(model.getDimension())[2])
    in_cells = np.isin(tags, cell_nodes)
    new = np.empty_like(tags)
    new[in_cells] = 1 + canonical_rank(xyz[in_cells])
    new[~in_cells] = 1 + in_cells.sum() + canonical_rank(xyz[~in_cells])
    model.mesh.renumberNodes(tags, new)
    for dim, tag in model.getEntities():
        types, _, nodes = model.mesh.getElements(dim, tag)
        for etype, enodes in zip(types, nodes, strict=True):
            per = model.mesh.getElementProperties(etype)[3]
            model.mesh.reorderElements(int(etype), tag,
                                       canonical_rows(enodes.reshape(-1, per)).tolist())
    return quantum


def mesh_from_gmsh(
    build: Callable[[object], None], comm: MPI.Comm, gdim: int
) -> gmshio.MeshData:
    """Run ``build(gmsh.model)`` on rank 0 of ``comm`` and return the distributed mesh data.

    ``build`` must create the geometry, the physical groups and the mesh; the mesh is then
    numbered canonically and its coordinates snapped (:func:`number_canonically`), so that
    the same command gives the same mesh, bit for bit. An exception on rank 0 is re-raised
    on every rank, so no rank waits forever in the collective call.
    """
    error, quantum = None, None
    with gmsh_session():
        if comm.rank == 0:
            try:
                build(gmsh.model)
                quantum = number_canonically(gmsh.model)
            except Exception as exc:  # re-raised below on all ranks
                error = exc
        error, quantum = comm.bcast((error, quantum), root=0)
        if error is not None:
            raise error
        data = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=gdim)
    x = data.mesh.geometry.x
    x[:] = snap(x, quantum)
    return data


def distance_size_field(model, entities: str, tags: list[int], h_wall: float, growth: float,
                        h_far: float, sampling: int = 400) -> int:
    """A gmsh field h = min(h_wall + growth d, h_far), d the distance from the entities.

    ``entities`` is "CurvesList" or "SurfacesList" (``tags`` are their gmsh tags), sampled
    with ``sampling`` points per entity (per direction on surfaces). Returns the field's tag.
    """
    f = model.mesh.field
    dist = f.add("Distance")
    f.setNumbers(dist, entities, tags)
    f.setNumber(dist, "Sampling", sampling)
    size = f.add("MathEval")
    f.setString(size, "F", f"Min({h_wall} + {growth} * F{dist}, {h_far})")
    return size


def size_growing_from(model, curves: list[int], h_wall: float, growth: float,
                      h_far: float) -> None:
    """Cell size h = min(h_wall + growth d, h_far), d the distance from ``curves`` (2D).

    Set as the background field, with the sizes from points, boundaries and curvature off,
    so that it alone sets the cell size.
    """
    model.mesh.field.setAsBackgroundMesh(
        distance_size_field(model, "CurvesList", curves, h_wall, growth, h_far))
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
