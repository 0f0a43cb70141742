"""Wall distance for the turbulence model: the exact distance to the wall facets.

Every rank gathers the wall facets and computes, for its own dofs, the distance to the nearest
one. In 2D the facets are segments (a curved P2 facet is followed by two chords) and every
segment is tried: O(dofs x wall segments) in chunks of numpy work (a few seconds for 10^5 dofs
and 10^3 segments). In 3D the facets are the (flat) wall triangles and only the
``TRIANGLE_CANDIDATES`` triangles with the nearest centroids are tried (a k-d tree); the
distance is exact whenever the nearest triangle is among them, which holds on graded surface
meshes. Both are independent of the partition.
"""

import dolfinx
import numpy as np
from dolfinx import fem
from scipy.spatial import cKDTree

from fsi.errors import ParameterError

_CHUNK = 4_000_000  # point-segment pairs per numpy chunk
TRIANGLE_CANDIDATES = 16
"""Wall triangles tried per point in 3D (those with the nearest centroids)."""


def wall_segments(mesh, facet_tags, wall_tags) -> np.ndarray:
    """The wall as straight segments (m, 2, 2), gathered on every rank."""
    if mesh.geometry.dim != 2:
        raise ParameterError("mesh.geometry.dim", mesh.geometry.dim,
                             "2 (the exact wall distance is implemented for 2D meshes)")
    fdim = mesh.topology.dim - 1
    facets = np.concatenate([facet_tags.find(t) for t in wall_tags]).astype(np.int32)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, fdim, facets)  # (nf, 2 or 3)
    x = mesh.geometry.x[:, :2]
    if nodes.shape[1] == 2:
        segs = x[nodes]
    else:  # quadratic facet: nodes (v0, v1, mid) -> two chords
        segs = np.concatenate([x[nodes[:, [0, 2]]], x[nodes[:, [2, 1]]]])
    return _unique_simplices(np.concatenate(mesh.comm.allgather(segs)))


def _unique_simplices(s: np.ndarray) -> np.ndarray:
    """Drop repeated facets (m, vertices, dim).

    A facet on a partition boundary is seen by two ranks. Facets are compared with their
    vertices in lexicographic order (sorting the coordinates themselves would merge different
    facets with the same coordinate values).
    """
    r = np.round(s, 12)
    order = np.lexsort(tuple(r[..., j] for j in reversed(range(r.shape[-1]))), axis=-1)
    key = np.take_along_axis(r, order[..., None], axis=1).reshape(len(s), -1)
    _, unique = np.unique(key, axis=0, return_index=True)
    return s[np.sort(unique)]


def distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Euclidean distance of each point (n, 2) to the nearest of the segments (m, 2, 2)."""
    points = np.asarray(points, dtype=float)[:, :2]
    a = segments[:, 0]
    ab = segments[:, 1] - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    out = np.empty(len(points))
    step = max(1, _CHUNK // max(len(segments), 1))
    for s in range(0, len(points), step):
        p = points[s: s + step, None, :]
        t = np.clip(np.einsum("nmj,mj->nm", p - a, ab) / len2, 0.0, 1.0)
        closest = a + t[..., None] * ab
        out[s: s + step] = np.sqrt(np.min(np.sum((p - closest) ** 2, axis=-1), axis=1))
    return out


def wall_triangles(mesh, facet_tags, wall_tags) -> np.ndarray:
    """The wall of a 3D mesh with affine cells as triangles (m, 3, 3), gathered on every rank."""
    if mesh.geometry.dim != 3 or mesh.geometry.cmaps[0].degree != 1:
        raise ParameterError("mesh", f"dim {mesh.geometry.dim}, degree "
                             f"{mesh.geometry.cmaps[0].degree}", "3D with affine (degree 1) cells")
    facets = np.concatenate([facet_tags.find(t) for t in wall_tags]).astype(np.int32)
    nodes = dolfinx.mesh.entities_to_geometry(mesh, 2, facets)
    return _unique_simplices(np.concatenate(mesh.comm.allgather(mesh.geometry.x[nodes])))


def _distance_to_segments_3d(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("...j,...j", p - a, ab) / np.maximum(
        np.einsum("...j,...j", ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1)


def distance_to_triangles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 3) to the nearest of the triangles (m, 3, 3).

    The point is projected on each candidate's plane; inside the triangle the distance is the
    normal one, outside it is the distance to the nearest edge.
    """
    points = np.asarray(points, dtype=float)[:, :3]
    k = min(TRIANGLE_CANDIDATES, len(triangles))
    _, cand = cKDTree(triangles.mean(axis=1)).query(points, k=k)
    cand = cand.reshape(len(points), k)
    a, b, c = (triangles[cand, i] for i in range(3))  # (n, k, 3)
    p = points[:, None, :]
    e0, e1, w = b - a, c - a, p - a
    n = np.cross(e0, e1)
    n2 = np.maximum(np.einsum("...j,...j", n, n), 1e-300)
    # barycentric coordinates of the projection
    s = np.einsum("...j,...j", np.cross(w, e1), n) / n2
    t = np.einsum("...j,...j", np.cross(e0, w), n) / n2
    inside = (s >= 0) & (t >= 0) & (s + t <= 1)
    normal = np.abs(np.einsum("...j,...j", w, n)) / np.sqrt(n2)
    edges = np.minimum(np.minimum(_distance_to_segments_3d(p, a, b),
                                  _distance_to_segments_3d(p, b, c)),
                       _distance_to_segments_3d(p, c, a))
    return np.where(inside, normal, edges).min(axis=1)


def wall_distance(V: fem.FunctionSpace, facet_tags, wall_tags) -> fem.Function:
    """Distance to the walls ``wall_tags`` at the dofs of the scalar space ``V`` [m]."""
    mesh = V.mesh
    if mesh.geometry.dim == 3:
        facets, distance = wall_triangles(mesh, facet_tags, wall_tags), distance_to_triangles
    else:
        facets, distance = wall_segments(mesh, facet_tags, wall_tags), distance_to_segments
    if len(facets) == 0:
        raise ParameterError("wall_tags", list(wall_tags), "tags of at least one wall facet")
    d = fem.Function(V, name="wall_distance")
    d.x.array[:] = distance(V.tabulate_dof_coordinates(), facets)
    return d
