r"""Convergence measures of a coupling iteration, kept apart from the accelerators.

Each measure looks at the pair (x, x_tilde) of an iteration, with the residual
:math:`\mathbf r = \tilde{\mathbf x} - \mathbf x` and MPI-reduced norms:

* :class:`Absolute`: :math:`|\mathbf r| < \epsilon`;
* :class:`Relative`: :math:`|\mathbf r| < \epsilon\,|\tilde{\mathbf x}|` (never met by a zero
  :math:`\tilde{\mathbf x}` unless :math:`\mathbf r = 0`);
* :class:`ResidualRelative`: :math:`|\mathbf r_k| < \epsilon\,|\mathbf r_0|`, with
  :math:`\mathbf r_0` the first residual of the window.

The driver stops a window when one of its measures is met (relative, or absolute if set).
"""

import abc

import numpy as np
from mpi4py import MPI

from fsi.coupling.accelerators import norm
from fsi.errors import ParameterError


class Measure(abc.ABC):
    """Base: ``check(x, x_tilde) -> bool``; ``value`` is the last measured quantity."""

    name = ""

    def __init__(self, limit: float, comm: MPI.Comm = MPI.COMM_WORLD):
        if not limit > 0.0:
            raise ParameterError(f"{self.name}_tol", limit, "> 0")
        self.limit, self.comm = limit, comm
        self.value = np.inf

    def check(self, x: np.ndarray, x_tilde: np.ndarray) -> bool:
        self.value = self._measure(x, x_tilde)
        return bool(self.value < self.limit)

    @abc.abstractmethod
    def _measure(self, x, x_tilde) -> float:
        """The measured quantity of one iteration."""

    def reset(self) -> None:  # noqa: B027 (a hook: most measures keep no state)
        """A new window starts."""


class Absolute(Measure):
    """|r| < limit."""

    name = "absolute"

    def _measure(self, x, x_tilde):
        return norm(x_tilde - x, self.comm)


class Relative(Measure):
    """|r| < limit |x_tilde|."""

    name = "relative"

    def _measure(self, x, x_tilde):
        r = norm(x_tilde - x, self.comm)
        scale = norm(x_tilde, self.comm)
        if scale == 0.0:
            return 0.0 if r == 0.0 else np.inf
        return r / scale


class ResidualRelative(Measure):
    """|r_k| < limit |r_0| (r_0: first residual of the window)."""

    name = "residual-relative"

    def __init__(self, limit: float, comm: MPI.Comm = MPI.COMM_WORLD):
        super().__init__(limit, comm)
        self._r0: float | None = None

    def _measure(self, x, x_tilde):
        r = norm(x_tilde - x, self.comm)
        if self._r0 is None:
            self._r0 = r
        if self._r0 == 0.0:
            return 0.0
        return r / self._r0

    def reset(self):
        self._r0 = None
