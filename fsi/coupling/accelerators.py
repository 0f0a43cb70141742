r"""Accelerators of the interface fixed point :math:`\mathbf x = S(F(\mathbf x))`.

They see plain numpy arrays only: ``x`` the iterate that went into the solvers, ``x_tilde`` what
came out, :math:`\mathbf r = \tilde{\mathbf x} - \mathbf x` the residual. Each rank holds the
entries it owns; every inner product is summed over the communicator, so 1 and n ranks take the
same steps. An accelerator never decides convergence (see :mod:`fsi.coupling.convergence`).

* :class:`ConstantRelaxation`: :math:`\mathbf x_{k+1} = \mathbf x_k + \omega\,\mathbf r_k`.
* :class:`Aitken`: the same with the dynamic factor of Irons & Tuck (preCICE's form)

  .. math:: \omega_k = -\omega_{k-1}\,
        \frac{\mathbf r_{k-1}\cdot(\mathbf r_k - \mathbf r_{k-1})}
             {|\mathbf r_k - \mathbf r_{k-1}|^2},

  clamped to :math:`[\omega_\mathrm{min}, \omega_\mathrm{max}]` in magnitude; the first factor of a
  window is the last one of the previous window, capped by :math:`\omega_0`.
* :class:`IQNILS`: interface quasi-Newton with an inverse Jacobian from least squares
  (Degroote et al. 2009). With the differences :math:`V = [\Delta\mathbf r_i]`,
  :math:`W = [\Delta\tilde{\mathbf x}_i]` (newest first, earlier windows reused), solve
  :math:`\min_\alpha|V\alpha + \mathbf r_k|` by a QR decomposition that drops columns
  nearly dependent on the newer ones, then :math:`\mathbf x_{k+1} = \tilde{\mathbf x}_k +
  W\alpha`. With no columns yet (first iteration) it relaxes by :math:`\omega_0`. A pair whose
  :math:`|\Delta\mathbf r_i|` is below a floor is not kept: solvers converged to a tolerance
  give residual differences at that level that are noise, and a noise column reused in a later
  window points its quasi-Newton step in a random direction.
"""

import abc
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from fsi.errors import ParameterError, check_ranges


def dot(a: np.ndarray, b: np.ndarray, comm: MPI.Comm) -> float:
    """Inner product of two distributed vectors (each rank passes its owned entries)."""
    return comm.allreduce(float(np.dot(a.ravel(), b.ravel())), op=MPI.SUM)


def norm(a: np.ndarray, comm: MPI.Comm) -> float:
    """Euclidean norm of a distributed vector."""
    return float(np.sqrt(dot(a, a, comm)))


def _check_omega(name: str, value: float) -> None:
    if not 0.0 < value <= 1.0:
        raise ParameterError(name, value, "(0, 1]")


class Accelerator(abc.ABC):
    """Base: ``update(x, x_tilde) -> next x``; ``next_window()`` between time windows."""

    name = ""

    def __init__(self, comm: MPI.Comm = MPI.COMM_WORLD):
        self.comm = comm
        self.omega = np.nan  # last relaxation factor (reported in the coupling log)

    @abc.abstractmethod
    def update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        """The next iterate from the one that went in (x) and what came out (x_tilde)."""

    def next_window(self) -> None:  # noqa: B027 (a hook: nothing to forget by default)
        """The current window converged: forget what is window-local."""


class ConstantRelaxation(Accelerator):
    r"""Fixed relaxation, :math:`\mathbf x_{k+1} = \mathbf x_k + \omega\,\mathbf r_k`."""

    name = "constant"

    def __init__(self, omega: float = 0.5, comm: MPI.Comm = MPI.COMM_WORLD):
        super().__init__(comm)
        _check_omega("coupling.omega", omega)
        self.omega = omega

    def update(self, x, x_tilde):
        return x + self.omega * (x_tilde - x)


class Aitken(Accelerator):
    """Aitken's dynamic relaxation (see the module docstring).

    Args:
        omega: initial factor, also the cap of the first factor of every window, (0, 1].
        omega_min, omega_max: bounds of |omega| (0 < omega_min <= omega_max).
    """

    name = "aitken"

    def __init__(self, omega: float = 0.5, omega_min: float = 1e-3, omega_max: float = 1.0,
                 comm: MPI.Comm = MPI.COMM_WORLD):
        super().__init__(comm)
        _check_omega("coupling.omega", omega)
        if not 0.0 < omega_min <= omega_max:
            raise ParameterError("coupling.omega_min/omega_max", (omega_min, omega_max),
                                 "0 < omega_min <= omega_max")
        self.omega0, self.omega_min, self.omega_max = omega, omega_min, omega_max
        self.omega = omega
        self._r_old: np.ndarray | None = None

    def update(self, x, x_tilde):
        r = x_tilde - x
        if self._r_old is None:  # first iteration of a window: carried factor, capped
            self.omega = np.sign(self.omega) * min(abs(self.omega), self.omega0)
        else:
            dr = r - self._r_old
            dr2 = dot(dr, dr, self.comm)
            if dr2 > 0.0:
                self.omega = -self.omega * dot(self._r_old, dr, self.comm) / dr2
            magnitude = float(np.clip(abs(self.omega), self.omega_min, self.omega_max))
            self.omega = magnitude if self.omega >= 0 else -magnitude
        self._r_old = r.copy()
        return x + self.omega * r

    def next_window(self):
        self._r_old = None


class IQNILS(Accelerator):
    """Interface quasi-Newton, inverse least-squares (see the module docstring).

    Args:
        omega: relaxation of the first iteration ever (no difference columns yet), (0, 1].
        reuse: earlier windows whose columns are kept, >= 0.
        filter_eps: a column is dropped when its part orthogonal to the newer columns is smaller
            than ``filter_eps`` times its norm (QR2-type filter), (0, 1).
        max_columns: most difference columns kept, >= 1.
        min_column_norm: residual differences with a smaller norm (units of x) are not kept,
            >= 0 (0: all are kept).
    """

    name = "iqn-ils"

    def __init__(self, omega: float = 0.5, reuse: int = 8, filter_eps: float = 1e-2,
                 max_columns: int = 100, min_column_norm: float = 0.0,
                 comm: MPI.Comm = MPI.COMM_WORLD):
        super().__init__(comm)
        _check_omega("coupling.omega", omega)
        if min_column_norm < 0:
            raise ParameterError("coupling.min_column_m", min_column_norm, ">= 0")
        if reuse < 0:
            raise ParameterError("coupling.reuse", reuse, ">= 0")
        if not 0.0 < filter_eps < 1.0:
            raise ParameterError("coupling.filter_eps", filter_eps, "(0, 1)")
        if max_columns < 1:
            raise ParameterError("coupling.max_columns", max_columns, ">= 1")
        self.omega0, self.reuse, self.eps, self.max_columns = omega, reuse, filter_eps, max_columns
        self.min_column_norm = min_column_norm
        self.omega = omega
        self._V: list[np.ndarray] = []  # this window, newest first
        self._W: list[np.ndarray] = []
        self._old: list[tuple[list, list]] = []  # earlier windows, newest first
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (r, x_tilde) of last call
        self.columns_used = 0
        self.columns_dropped = 0

    def _columns(self):
        V, W = list(self._V), list(self._W)
        for v_old, w_old in self._old:
            V += v_old
            W += w_old
        return V[: self.max_columns], W[: self.max_columns]

    def _filtered_qr(self, V: list[np.ndarray]):
        """Modified Gram-Schmidt of the columns, newest first, dropping nearly dependent ones.

        Returns (Q columns, R, kept column indices).
        """
        Q, kept, R_cols = [], [], []
        for j, v in enumerate(V):
            q = v.astype(float).copy()
            nv = norm(q, self.comm)
            if nv == 0.0:
                continue
            coeffs = []
            for qi in Q:
                c = dot(qi, q, self.comm)
                q -= c * qi
                coeffs.append(c)
            nq = norm(q, self.comm)
            if nq < self.eps * nv:
                continue
            Q.append(q / nq)
            R_cols.append(coeffs + [nq])
            kept.append(j)
        m = len(Q)
        R = np.zeros((m, m))
        for j, col in enumerate(R_cols):
            R[: len(col), j] = col
        return Q, R, kept

    def update(self, x, x_tilde):
        r = x_tilde - x
        if self._last is not None:
            r_prev, xt_prev = self._last
            dr = r - r_prev
            if norm(dr, self.comm) >= self.min_column_norm:
                self._V.insert(0, dr)
                self._W.insert(0, x_tilde - xt_prev)
        self._last = (r.copy(), x_tilde.copy())
        V, W = self._columns()
        if not V:
            self.omega = self.omega0
            self.columns_used = 0
            return x + self.omega0 * r
        Q, R, kept = self._filtered_qr(V)
        self.columns_used, self.columns_dropped = len(kept), len(V) - len(kept)
        if not kept:
            self.omega = self.omega0
            return x + self.omega0 * r
        # drop the filtered columns from this window's storage too (they would return)
        n_new = len(self._V)
        drop_new = [j for j in range(min(n_new, len(V))) if j not in kept]
        for j in sorted(drop_new, reverse=True):
            del self._V[j], self._W[j]
        rhs = np.array([-dot(q, r, self.comm) for q in Q])
        alpha = np.linalg.solve(R, rhs)  # R upper triangular, well conditioned after filtering
        self.omega = np.nan
        return x_tilde + sum(a * W[j] for a, j in zip(alpha, kept, strict=True))

    def next_window(self):
        if self.reuse > 0 and self._V:
            self._old.insert(0, (self._V, self._W))
            del self._old[self.reuse:]
        self._V, self._W, self._last = [], [], None


ACCELERATORS = {"constant": ConstantRelaxation, "aitken": Aitken, "iqn-ils": IQNILS}


@dataclass
class CouplingSettings:
    """How the interface fixed point is iterated.

    Attributes:
        accelerator: "constant", "aitken" or "iqn-ils".
        omega: relaxation factor in (0, 1]: constant factor, Aitken's initial factor and cap,
            IQN-ILS's first step.
        reuse: IQN-ILS: earlier windows whose columns are reused, >= 0.
        filter_eps: IQN-ILS: QR filter limit, (0, 1).
        min_column_m: IQN-ILS: residual differences smaller than this [m] (2-norm over the
            interface dofs) are not kept as columns, >= 0 (0: all kept); set it above the
            noise of the solvers' converged loads.
        max_iterations: coupling iterations per window, >= 1.
        rel_tol: converged when |x_tilde - x| / |x_tilde| < rel_tol, in (0, 1).
        abs_tol: or when |x_tilde - x| < abs_tol [m] (2-norm over the interface dofs),
            >= 0 (0: not used).
    """

    accelerator: str = "iqn-ils"
    omega: float = 0.5
    reuse: int = 8
    filter_eps: float = 1e-2
    min_column_m: float = 0.0
    max_iterations: int = 50
    rel_tol: float = 1e-8
    abs_tol: float = 0.0

    def __post_init__(self):
        check_ranges("coupling", self, {
            "accelerator": (self.accelerator in ACCELERATORS, "|".join(ACCELERATORS)),
            "omega": (0.0 < self.omega <= 1.0, "(0, 1]"),
            "reuse": (self.reuse >= 0, ">= 0"),
            "filter_eps": (0.0 < self.filter_eps < 1.0, "(0, 1)"),
            "min_column_m": (self.min_column_m >= 0.0, ">= 0 m"),
            "max_iterations": (self.max_iterations >= 1, ">= 1"),
            "rel_tol": (0.0 < self.rel_tol < 1.0, "(0, 1)"),
            "abs_tol": (self.abs_tol >= 0.0, ">= 0 m"),
        })

    def make(self, comm: MPI.Comm = MPI.COMM_WORLD) -> Accelerator:
        """The accelerator these settings describe."""
        if self.accelerator == "constant":
            return ConstantRelaxation(self.omega, comm)
        if self.accelerator == "aitken":
            return Aitken(self.omega, comm=comm)
        return IQNILS(self.omega, self.reuse, self.filter_eps,
                      min_column_norm=self.min_column_m, comm=comm)
