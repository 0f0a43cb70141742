r"""Data mapping between non-matching interface discretisations (radial basis functions).

The solid interface carries values at its points :math:`\mathbf x^s_j` (the boundary dofs of
the displacement), the fluid interface at its points :math:`\mathbf x^f_i`. A thin-plate spline
:math:`\phi(r) = r^2\ln r` with a linear polynomial interpolates the solid values,

.. math::
    u(\mathbf x) = \sum_j \gamma_j\,\phi(|\mathbf x - \mathbf x^s_j|) + \beta_0
        + \boldsymbol\beta\cdot\mathbf x,
    \qquad u(\mathbf x^s_j) = u^s_j,\quad \sum_j\gamma_j = 0,\quad
    \sum_j \gamma_j\mathbf x^s_j = \mathbf 0,

which defines the matrix :math:`H` of the **consistent** map :math:`\mathbf u^f = H\mathbf u^s`
(displacements, solid to fluid). Loads go the other way by its transpose, the **conservative**
map :math:`\mathbf f^s = H^T\mathbf f^f`, applied to *nodal forces* (the fluid's reaction forces
at its wall dofs, in N). Because :math:`H` reproduces constant and linear fields exactly,

.. math::
    \sum_j \mathbf f^s_j = \sum_i \mathbf f^f_i, \qquad
    \sum_j \mathbf y^s_j\times\mathbf f^s_j = \sum_i (H\mathbf y^s)_i\times\mathbf f^f_i
    = \sum_i \mathbf y^f_i\times\mathbf f^f_i

for the reference and for the deformed positions (:math:`\mathbf y = \mathbf x + \mathbf u`):
force and moment pass the interface to round-off (tests/test_coupling.py).

Parallel: the solid points are gathered on every rank (an interface is small: 10^2 to 10^4
points), the dense interpolation system is factorised on each, and each rank keeps the rows of
its own fluid points; the conservative map sums the contributions over the ranks.
"""

import numpy as np
import scipy.linalg
from mpi4py import MPI
from scipy.spatial.distance import cdist


def _tps(r: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r > 0.0, r * r * np.log(np.where(r > 0.0, r, 1.0)), 0.0)


class InterfaceMap:
    """Thin-plate-spline map from the solid interface points to the fluid interface points.

    Args:
        solid_points: the solid interface points this rank owns, (n_s, gdim) [m].
        fluid_points: this rank's fluid interface points, (n_f, gdim) [m] (each physical point
            should be passed by one rank only if forces are mapped back).
        comm: communicator of both solvers.
    """

    def __init__(self, solid_points: np.ndarray, fluid_points: np.ndarray,
                 comm: MPI.Comm = MPI.COMM_WORLD):
        self.comm = comm
        ps = np.asarray(solid_points, dtype=float)
        pf = np.asarray(fluid_points, dtype=float)
        self.gdim = ps.shape[1]
        counts = comm.allgather(len(ps))
        self._offsets = np.concatenate([[0], np.cumsum(counts)])
        all_s = np.concatenate([p.reshape(-1, self.gdim) for p in comm.allgather(ps)])
        self.n_solid = len(all_s)
        if self.n_solid < self.gdim + 1:
            raise ValueError(f"interface map: {self.n_solid} solid points, need >= "
                             f"{self.gdim + 1}")
        # scale to O(1) for conditioning (the map is invariant to it up to round-off)
        centre = all_s.mean(axis=0)
        scale = np.ptp(all_s, axis=0).max()
        s = (all_s - centre) / scale
        f = (pf.reshape(-1, self.gdim) - centre) / scale
        n = self.n_solid
        m = self.gdim + 1
        A = np.zeros((n + m, n + m))
        A[:n, :n] = _tps(cdist(s, s))
        P = np.hstack([np.ones((n, 1)), s])
        A[:n, n:] = P
        A[n:, :n] = P.T
        B = np.hstack([_tps(cdist(f, s)),
                       np.ones((len(f), 1)), f])
        # H = B A^{-1} restricted to the data columns (A symmetric)
        lu = scipy.linalg.lu_factor(A)
        self.H = scipy.linalg.lu_solve(lu, B.T).T[:, :n] if len(f) else np.zeros((0, n))

    def _gather(self, values_owned: np.ndarray) -> np.ndarray:
        parts = self.comm.allgather(np.asarray(values_owned, dtype=float))
        return np.concatenate([p.reshape(-1, self.gdim) for p in parts])

    def consistent(self, solid_values: np.ndarray) -> np.ndarray:
        """Consistent map: values at the owned solid points -> at this rank's fluid points.

        (n_s, gdim) -> (n_f, gdim).
        """
        return self.H @ self._gather(solid_values)

    def conservative(self, fluid_forces: np.ndarray) -> np.ndarray:
        """Conservative map: nodal forces at this rank's fluid points -> at owned solid points.

        (n_f, gdim) -> (n_s, gdim), with the same sum and moment.
        """
        local = self.H.T @ np.asarray(fluid_forces, dtype=float).reshape(-1, self.gdim)
        total = np.empty_like(local)
        self.comm.Allreduce(local, total, op=MPI.SUM)
        r = self.comm.rank
        return total[self._offsets[r]: self._offsets[r + 1]]
