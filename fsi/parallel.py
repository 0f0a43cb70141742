"""Small MPI helpers: point evaluation and gathering of distributed values on every rank."""

import dolfinx
import numpy as np
from dolfinx import fem
from mpi4py import MPI


def evaluate(function: fem.Function, points: np.ndarray) -> np.ndarray:
    """Values of ``function`` at ``points`` (n, 2 or 3), the same array on every rank.

    Each point is evaluated by the lowest rank whose local cells contain it; a point that no
    rank finds gives NaN.
    """
    mesh = function.function_space.mesh
    comm = mesh.comm
    pts = np.zeros((len(points), 3))
    pts[:, : np.shape(points)[1]] = points
    tdim = mesh.topology.dim
    tree = dolfinx.geometry.bb_tree(mesh, tdim)
    candidates = dolfinx.geometry.compute_collisions_points(tree, pts)
    colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, pts)
    bs = int(np.prod(function.ufl_shape)) if function.ufl_shape else 1
    local = np.zeros((len(pts), bs))
    found = np.full(len(pts), comm.size, dtype=np.int32)
    for i in range(len(pts)):
        cells = colliding.links(i)
        if len(cells):
            local[i] = function.eval(pts[i], cells[:1])
            found[i] = comm.rank
    owner = np.empty_like(found)
    comm.Allreduce(found, owner, op=MPI.MIN)
    local[owner != comm.rank] = 0.0
    values = np.empty_like(local)
    comm.Allreduce(local, values, op=MPI.SUM)
    values[owner == comm.size] = np.nan
    return values


def gather_boundary_dofs(u: fem.Function, facets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates and values of the dofs of ``u`` on the given facets, gathered on every rank.

    Returns:
        (x, values): reference coordinates (n, gdim) and values (n, bs) of owned dofs of all
        ranks, sorted lexicographically by coordinate so the result does not depend on the
        partition.
    """
    V = u.function_space
    mesh = V.mesh
    gdim = mesh.geometry.dim
    fdim = mesh.topology.dim - 1
    dofs = fem.locate_dofs_topological(V, fdim, facets)
    dofs = dofs[dofs < V.dofmap.index_map.size_local]
    bs = V.dofmap.index_map_bs
    x = V.tabulate_dof_coordinates()[dofs, :gdim]
    values = u.x.array.reshape(-1, bs)[dofs]
    x = np.vstack(mesh.comm.allgather(x))
    values = np.vstack(mesh.comm.allgather(values))
    order = np.lexsort(x.T[::-1])
    return x[order], values[order]
