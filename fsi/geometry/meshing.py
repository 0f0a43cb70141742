"""gmsh -> dolfinx: build a gmsh model on rank 0, distribute the mesh over the communicator."""

from collections.abc import Callable
from contextlib import contextmanager

import gmsh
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


def mesh_from_gmsh(
    build: Callable[[object], None], comm: MPI.Comm, gdim: int
) -> gmshio.MeshData:
    """Run ``build(gmsh.model)`` on rank 0 of ``comm`` and return the distributed mesh data.

    ``build`` must create the geometry, the physical groups and the mesh. An exception on
    rank 0 is re-raised on every rank, so no rank waits forever in the collective call.
    """
    error = None
    with gmsh_session():
        if comm.rank == 0:
            try:
                build(gmsh.model)
            except Exception as exc:  # re-raised below on all ranks
                error = exc
        error = comm.bcast(error, root=0)
        if error is not None:
            raise error
        return gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=gdim)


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
