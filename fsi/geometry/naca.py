r"""NACA 4-digit sections.

The half thickness of a NACA 00tt section of unit chord is

.. math::
    y_t(x) = 5 t \left(0.2969\sqrt{x} - 0.1260 x - 0.3516 x^2 + 0.2843 x^3 - a_4 x^4\right),

with :math:`a_4 = 0.1015` (the original, open trailing edge of thickness :math:`0.0021\,t/0.1`)
or :math:`a_4 = 0.1036` (closed, sharp trailing edge). Cambered sections (``mptt``) add the
two-parabola mean line and lay the thickness normal to it. Points are cosine-spaced,
:math:`x = (1 - \cos\beta)/2`, which clusters them at both edges.
"""

from dataclasses import dataclass

import numpy as np

from fsi.errors import ParameterError

_A = (0.2969, -0.1260, -0.3516, 0.2843)
_A4_OPEN, _A4_CLOSED = -0.1015, -0.1036


def half_thickness(x: np.ndarray, t: float, closed_te: bool = True) -> np.ndarray:
    """Half thickness y_t(x) of a NACA 4-digit section of unit chord and thickness ratio t."""
    x = np.asarray(x, dtype=float)
    a4 = _A4_CLOSED if closed_te else _A4_OPEN
    return 5.0 * t * (_A[0] * np.sqrt(x) + _A[1] * x + _A[2] * x**2 + _A[3] * x**3 + a4 * x**4)


@dataclass(frozen=True)
class Profile:
    """A closed 2D section as two surfaces, both ordered from leading to trailing edge.

    Attributes:
        upper: (n, 2) suction-side points [m], from the leading edge (0, 0) to the trailing edge.
        lower: (n, 2) pressure-side points [m], same stations.
        closed_te: True when both surfaces end at one trailing-edge point.
    """

    upper: np.ndarray
    lower: np.ndarray
    closed_te: bool

    def loop(self) -> np.ndarray:
        """Closed loop TE -> upper -> LE -> lower -> TE, without repeated points, shape (m, 2)."""
        lower = self.lower[1:-1] if self.closed_te else self.lower[1:]
        return np.vstack([self.upper[::-1], lower])

    @property
    def chord(self) -> float:
        """Distance from the leading edge to the trailing-edge mid point [m]."""
        te = 0.5 * (self.upper[-1] + self.lower[-1])
        return float(np.linalg.norm(te - self.upper[0]))


def parse_naca(code: str) -> tuple[float, float, float]:
    """Parse ``"naca2412"`` or ``"0016"`` into (max camber m, its position p, thickness t)."""
    digits = code.lower().removeprefix("naca")
    if len(digits) != 4 or not digits.isdigit():
        raise ParameterError("profile", code, "a NACA 4-digit code such as naca0016 or naca2412")
    m, p, t = int(digits[0]) / 100, int(digits[1]) / 10, int(digits[2:]) / 100
    if t <= 0 or (m > 0) != (p > 0):
        raise ParameterError("profile", code, "t > 0, and camber position > 0 iff camber > 0")
    return m, p, t


def naca4(code: str, n: int = 100, chord: float = 1.0, closed_te: bool = True) -> Profile:
    """NACA 4-digit profile with ``n`` cosine-spaced panels per surface.

    Args:
        code: e.g. ``"naca0016"``.
        n: panels per surface (n + 1 points), >= 8.
        chord: chord length [m], > 0.
        closed_te: sharp trailing edge (a4 = 0.1036) instead of the original open one.
    """
    if n < 8:
        raise ParameterError("n", n, "[8, inf)")
    if not chord > 0:
        raise ParameterError("chord_m", chord, "(0, inf)")
    m, p, t = parse_naca(code)
    beta = np.linspace(0.0, np.pi, n + 1)
    x = 0.5 * (1.0 - np.cos(beta))
    yt = half_thickness(x, t, closed_te)
    if m > 0:
        fore = m / p**2 * (2 * p * x - x**2)
        aft = m / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x**2)
        yc = np.where(x < p, fore, aft)
        dyc = np.where(x < p, 2 * m / p**2 * (p - x), 2 * m / (1 - p) ** 2 * (p - x))
        th = np.arctan(dyc)
        upper = np.column_stack([x - yt * np.sin(th), yc + yt * np.cos(th)])
        lower = np.column_stack([x + yt * np.sin(th), yc - yt * np.cos(th)])
    else:
        upper = np.column_stack([x, yt])
        lower = np.column_stack([x, -yt])
    if closed_te:
        upper[-1] = lower[-1] = (1.0, 0.0) if m == 0 else upper[-1]
    return Profile(upper * chord, lower * chord, closed_te)
