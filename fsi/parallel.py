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
            cell = _most_inside(mesh, cells, pts[i]) if len(cells) > 1 else cells[0]
            local[i] = function.eval(pts[i], np.array([cell], dtype=np.int32))
            found[i] = comm.rank
    owner = np.empty_like(found)
    comm.Allreduce(found, owner, op=MPI.MIN)
    local[owner != comm.rank] = 0.0
    values = np.empty_like(local)
    comm.Allreduce(local, values, op=MPI.SUM)
    values[owner == comm.size] = np.nan
    return values


def _most_inside(mesh, cells: np.ndarray, point: np.ndarray) -> int:
    """The candidate cell that contains ``point`` best (largest smallest barycentric weight).

    The collision search accepts cells within a tolerance, which on boundary-layer cells
    (heights of 1e-6 m) can be a neighbour: evaluating there would extrapolate. Uses the
    cell vertices (exact for affine simplices, a good choice for curved ones).
    """
    tdim = mesh.topology.dim
    if mesh.topology.cell_type not in (dolfinx.mesh.CellType.triangle,
                                       dolfinx.mesh.CellType.tetrahedron):
        return int(cells[0])
    gdim = mesh.geometry.dim
    nodes = mesh.geometry.dofmaps[0][cells][:, : tdim + 1]
    X = mesh.geometry.x[nodes][:, :, :gdim]  # (nc, tdim + 1, gdim)
    T = np.transpose(X[:, 1:] - X[:, :1], (0, 2, 1))  # (nc, gdim, tdim)
    rhs = point[:gdim] - X[:, 0]
    if gdim == tdim:
        bary = np.linalg.solve(T, rhs[..., None])[..., 0]
    else:  # a manifold cell: least-squares reference coordinates
        bary = np.array([np.linalg.lstsq(t, r, rcond=None)[0]
                         for t, r in zip(T, rhs, strict=True)])
    weights = np.column_stack([1.0 - bary.sum(axis=1), bary])
    return int(cells[np.argmax(weights.min(axis=1))])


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
