r"""Spalding's law of the wall, the friction velocity behind weakly imposed no-slip walls.

Spalding (1961) gives the distance from the wall in wall units as one expression of the
velocity in wall units, valid from the viscous sublayer through the buffer layer into the log
layer:

.. math::
    y^+ = u^+ + e^{-\kappa B}\Big(e^{\kappa u^+} - 1 - \kappa u^+ - \frac{(\kappa u^+)^2}{2}
          - \frac{(\kappa u^+)^3}{6}\Big),\qquad u^+ = \frac{|u_t|}{u_*},\quad
    y^+ = \frac{y\,u_*}{\nu}.

Given the slip speed |u_t| at a distance y from the wall, the friction velocity u_* solves it;
the wall shear stress is :math:`\tau_w = u_*^2` (kinematic), and the penalty of a weakly imposed
wall (Bazilevs et al. 2007, CMAME 196: 4853) is :math:`\tau_B = u_*^2 / |u_t|`, which tends to
:math:`\nu / y` (the laminar Nitsche penalty) as :math:`y^+ \to 0`.

The penalty grows with the slip: with :math:`g(u^+) = u^+ y^+(u^+) = y|u_t|/\nu` and
:math:`\tau_B = |u_t| / u^{+2}`,

.. math::
    \frac{d\ln\tau_B}{d\ln|u_t|} = 1 - \frac{2 g}{u^+ g'(u^+)},

0 in the viscous sublayer, 0.29 / 0.55 / 0.69 at y+ 11 / 24 / 65. A Newton iteration that
holds :math:`\tau_B` fixed (Picard on the law) contracts the wall slip by this number with a
minus sign where the law's term dominates the near-wall equations; the flow's Jacobian
therefore carries the slope (:meth:`fsi.fluid.ns.IncompressibleFlow.update_wall_law`).
"""

import numpy as np

KAPPA = 0.41
B = 5.5
_EKB = np.exp(-KAPPA * B)


def spalding_y_plus(u_plus: np.ndarray) -> np.ndarray:
    """y+ of Spalding's law at u+."""
    k = KAPPA * np.asarray(u_plus, dtype=float)
    return u_plus + _EKB * (np.expm1(k) - k - k**2 / 2 - k**3 / 6)


def friction_velocity(u_t: np.ndarray, y: np.ndarray, nu: float) -> np.ndarray:
    """u_* [m/s] from Spalding's law for slip speeds ``u_t`` [m/s] at distances ``y`` [m].

    With Re_y = y |u_t| / nu the law reads u+ y+(u+) = Re_y, monotone in u+: bisection on
    ln u+ over [1e-8, 200] (64 halvings: to round-off), then u_* = |u_t| / u+.
    """
    u_t = np.maximum(np.asarray(u_t, dtype=float), 0.0)
    re_y = np.asarray(y, dtype=float) * u_t / nu
    lo = np.full(re_y.shape, np.log(1e-8))
    hi = np.full(re_y.shape, np.log(200.0))
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        up = np.exp(mid)
        above = up * spalding_y_plus(up) > re_y
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    up = np.exp(0.5 * (lo + hi))
    return np.where(u_t > 0, u_t / up, 0.0)


def wall_penalty_log_slope(u_plus: np.ndarray) -> np.ndarray:
    """The slope d ln tau_B / d ln |u_t| of Spalding's law at fixed y, a function of u+."""
    u_plus = np.asarray(u_plus, dtype=float)
    k = KAPPA * u_plus
    y_plus = spalding_y_plus(u_plus)
    dy_plus = 1.0 + _EKB * KAPPA * (np.expm1(k) - k - k**2 / 2)
    g, dg = u_plus * y_plus, y_plus + u_plus * dy_plus
    return np.where(u_plus > 0, 1.0 - 2.0 * g / np.maximum(u_plus * dg, 1e-300), 0.0)


def wall_penalty(u_t: np.ndarray, y: np.ndarray, nu: float,
                 u_star: np.ndarray | None = None) -> np.ndarray:
    """tau_B = u_*^2 / |u_t| [m/s] (nu / y where the slip vanishes); ``u_star`` if known."""
    u_t = np.asarray(u_t, dtype=float)
    u_s = friction_velocity(u_t, y, nu) if u_star is None else u_star
    safe = np.maximum(u_t, 1e-300)
    return np.where(u_t * y / nu > 1e-8, u_s**2 / safe, nu / y)
