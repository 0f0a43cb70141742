"""Wall distance for the turbulence model: the exact distance to the wall facets (2D).

Every rank gathers the wall segments (each facet split at its geometry nodes, so a curved P2
facet is followed by two chords) and computes, for its own dofs, the distance to the nearest
segment. This is exact for straight walls, independent of the partition, and costs
O(dofs x wall segments) in chunks of numpy work (a few seconds for 10^5 dofs and 10^3
segments).
"""

import dolfinx
import numpy as np
from dolfinx import fem

from fsi.errors import ParameterError

_CHUNK = 4_000_000  # point-segment pairs per numpy chunk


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
    segs = np.concatenate(mesh.comm.allgather(segs))
    # a facet on a partition boundary is seen by two ranks: drop duplicates
    key = np.round(np.sort(segs.reshape(-1, 4), axis=1), 12)
    _, unique = np.unique(key, axis=0, return_index=True)
    return segs[np.sort(unique)]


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


def wall_distance(V: fem.FunctionSpace, facet_tags, wall_tags) -> fem.Function:
    """Distance to the walls ``wall_tags`` at the dofs of the scalar space ``V`` [m]."""
    mesh = V.mesh
    segments = wall_segments(mesh, facet_tags, wall_tags)
    if len(segments) == 0:
        raise ParameterError("wall_tags", list(wall_tags), "tags of at least one wall facet")
    d = fem.Function(V, name="wall_distance")
    d.x.array[:] = distance_to_segments(V.tabulate_dof_coordinates(), segments)
    return d
