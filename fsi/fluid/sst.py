r"""Menter's k-omega SST model (2003 form, as NASA's Turbulence Modeling Resource defines it).

The model supplies coefficients and source terms as UFL expressions; the RANS solver
(:mod:`fsi.fluid.rans`) owns the forms. omega enters as :math:`W = \ln\omega` (positive by
construction). With :math:`S = \sqrt{2\,\varepsilon(\mathbf u):\varepsilon(\mathbf u)}` and
the wall distance :math:`d`:

.. math::
    \frac{Dk}{Dt} = \tilde P - \beta^* \omega k
        + \nabla\cdot[(\nu + \sigma_k\nu_t)\nabla k], \qquad
    \tilde P = \min(\nu_t S^2,\; 10\beta^*\omega k),

    \frac{D\omega}{Dt} = \frac{\gamma}{\nu_t}\tilde P - \beta\omega^2
        + \nabla\cdot[(\nu + \sigma_\omega\nu_t)\nabla\omega]
        + 2(1 - F_1)\frac{\sigma_{\omega 2}}{\omega}\nabla k\cdot\nabla\omega,

    \nu_t = \frac{a_1 k}{\max(a_1\omega, S F_2)}, \qquad
    \phi = F_1\phi_1 + (1 - F_1)\phi_2 \text{ for } \sigma_k, \sigma_\omega, \beta, \gamma,

    F_1 = \tanh(\arg_1^4),\;
    \arg_1 = \min\Big[\max\Big(\frac{\sqrt k}{\beta^*\omega d}, \frac{500\nu}{d^2\omega}\Big),
        \frac{4\sigma_{\omega 2} k}{CD_{k\omega} d^2}\Big],\;
    CD_{k\omega} = \max\Big(\frac{2\sigma_{\omega 2}}{\omega}\nabla k\cdot\nabla\omega,
        10^{-10}\Big),

    F_2 = \tanh(\arg_2^2),\;
    \arg_2 = \max\Big(\frac{2\sqrt k}{\beta^*\omega d}, \frac{500\nu}{d^2\omega}\Big).

Divided by omega, the omega equation becomes the W equation
:math:`DW/Dt = \gamma\tilde P/(\nu_t\omega) - \beta\omega
+ \nabla\cdot(\mu_\omega\nabla W) + \mu_\omega|\nabla W|^2
+ 2(1 - F_1)\sigma_{\omega 2}\nabla k\cdot\nabla W/\omega`, with
:math:`\mu_\omega = \nu + \sigma_\omega\nu_t` and the production written without dividing by
:math:`\nu_t`: :math:`\gamma\tilde P/(\nu_t\omega) = \gamma\min(S^2/\omega,
10\beta^*\max(a_1\omega, S F_2)/a_1)`.

Wall values on resolved walls (y+ ~ 1): k = 0, omega = 10 * 6 nu / (beta_1 d_1^2) with d_1
the first-node wall distance. On wall-function walls (:meth:`KOmegaSST.wall_function`) the
first cell is the near-wall layer: omega at the wall node is the value at the distance y of
the wall law, from its friction velocity, and k has zero flux through the wall.
"""

import math
from dataclasses import dataclass, fields

import numpy as np
import ufl

from fsi.data import benchmarks
from fsi.errors import ParameterError

_TANH_CAP = 20.0  # tanh(20) = 1 - 8e-18: capping avoids cosh overflow in UFL derivatives


@dataclass(frozen=True)
class SSTConstants:
    """Closure constants of SST-2003 (TMR); set 1 is the inner (k-omega), set 2 the outer."""

    sigma_k1: float = 0.85
    sigma_w1: float = 0.5
    beta1: float = 0.075
    sigma_k2: float = 1.0
    sigma_w2: float = 0.856
    beta2: float = 0.0828
    beta_star: float = 0.09
    kappa: float = 0.41
    a1: float = 0.31
    gamma1: float = 5.0 / 9.0
    gamma2: float = 0.44
    CDkw_floor: float = 1e-10

    @classmethod
    def tmr(cls) -> "SSTConstants":
        """The constants as stored in ``fsi/data/benchmarks.json`` (NASA TMR's SST page)."""
        ref = benchmarks()["nasa_tmr"]["sst_2003"]
        return cls(**{f.name: ref[f.name] for f in fields(cls)})


@dataclass
class Freestream:
    """Freestream turbulence as TMR recommends it (checked against its ranges).

    Attributes:
        omega_factor: omega_inf L / U, in [1, 10].
        viscosity_ratio: nu_t / nu in the freestream; k_inf = ratio * nu * omega_inf must lie
            in TMR's range [1e-5, 0.1] U^2 / Re_L.
    """

    omega_factor: float = 5.0
    viscosity_ratio: float = 0.009

    def values(self, U: float, L: float, nu: float) -> tuple[float, float]:
        """(k_inf [m^2/s^2], omega_inf [1/s]) for speed U [m/s], length L [m], viscosity nu."""
        if not 1.0 <= self.omega_factor <= 10.0:
            raise ParameterError("turbulence.omega_factor", self.omega_factor,
                                 "[1, 10] (omega_inf L / U, TMR)")
        omega = self.omega_factor * U / L
        k = self.viscosity_ratio * nu * omega
        Re = U * L / nu
        lo, hi = 1e-5 * U**2 / Re, 0.1 * U**2 / Re
        if not lo <= k <= hi:
            r_lo, r_hi = lo / (nu * omega), hi / (nu * omega)
            raise ParameterError("turbulence.viscosity_ratio", self.viscosity_ratio,
                                 f"[{r_lo:.3g}, {r_hi:.3g}] (k_inf in TMR's range for "
                                 f"omega_factor {self.omega_factor})")
        return k, omega


class KOmegaSST:
    """SST-2003 coefficients and sources as UFL expressions of (u, k, W = ln omega, d)."""

    name = "sst"

    def __init__(self, constants: SSTConstants | None = None):
        self.c = constants or SSTConstants.tmr()

    # -- building blocks --------------------------------------------------------------------

    @staticmethod
    def strain_rate(u):
        """S = sqrt(2 eps:eps) (with a tiny floor so its derivative exists at rest)."""
        e = ufl.sym(ufl.grad(u))
        return ufl.sqrt(2.0 * ufl.inner(e, e) + 1e-30)

    def blend(self, F1, phi1: float, phi2: float):
        return F1 * phi1 + (1.0 - F1) * phi2

    def F1(self, k, W, d, nu):
        c = self.c
        omega = ufl.exp(W)
        sk = ufl.sqrt(ufl.max_value(k, 0.0))
        CD = ufl.max_value(2.0 * c.sigma_w2 * ufl.dot(ufl.grad(k), ufl.grad(W)), c.CDkw_floor)
        arg1 = ufl.min_value(
            ufl.max_value(sk / (c.beta_star * omega * d), 500.0 * nu / (d**2 * omega)),
            4.0 * c.sigma_w2 * ufl.max_value(k, 0.0) / (CD * d**2))
        return ufl.tanh(ufl.min_value(arg1**4, _TANH_CAP))

    def F2(self, k, W, d, nu):
        c = self.c
        omega = ufl.exp(W)
        sk = ufl.sqrt(ufl.max_value(k, 0.0))
        arg2 = ufl.max_value(2.0 * sk / (c.beta_star * omega * d), 500.0 * nu / (d**2 * omega))
        return ufl.tanh(ufl.min_value(arg2**2, _TANH_CAP))

    def nu_t(self, u, k, W, d, nu):
        """Eddy viscosity a1 k / max(a1 omega, S F2)."""
        c = self.c
        S = self.strain_rate(u)
        return c.a1 * ufl.max_value(k, 0.0) / ufl.max_value(
            c.a1 * ufl.exp(W), S * self.F2(k, W, d, nu))

    # -- the two equations ------------------------------------------------------------------

    def k_terms(self, u, k_lag, W, d, nu, nu_t):
        """(diffusivity, destruction rate beta* omega, limited production P~ [m^2/s^3])."""
        c = self.c
        F1 = self.F1(k_lag, W, d, nu)
        S = self.strain_rate(u)
        omega = ufl.exp(W)
        production = ufl.min_value(nu_t * S**2, 10.0 * c.beta_star * omega
                                   * ufl.max_value(k_lag, 0.0))
        return nu + self.blend(F1, c.sigma_k1, c.sigma_k2) * nu_t, c.beta_star * omega, production

    def W_terms(self, u, k, W, W_lag, d, nu, nu_t):
        """(diffusivity mu_w, source of the W equation: RHS terms except diffusion).

        The source is ``gamma P~/(nu_t omega) - beta omega + mu_w |grad W|^2
        + 2 (1 - F1) sigma_w2 grad k . grad W / omega``, with the blending F1 from the lagged
        W and the unknown ``W`` everywhere else.
        """
        c = self.c
        F1 = self.F1(k, W_lag, d, nu)
        S = self.strain_rate(u)
        omega = ufl.exp(W)
        gamma = self.blend(F1, c.gamma1, c.gamma2)
        beta = self.blend(F1, c.beta1, c.beta2)
        mu_w = nu + self.blend(F1, c.sigma_w1, c.sigma_w2) * nu_t
        F2 = self.F2(k, W_lag, d, nu)
        production = gamma * ufl.min_value(
            S**2 / omega, 10.0 * c.beta_star * ufl.max_value(c.a1 * omega, S * F2) / c.a1)
        cross = 2.0 * (1.0 - F1) * c.sigma_w2 * ufl.dot(ufl.grad(k), ufl.grad(W)) / omega
        # |grad W|^2 linearised about the lagged W (Picard): the Newton linearisation of the
        # quadratic term overshot by the clamp (1) each iteration at the node upstream of a
        # leading edge, where W falls by 11 over one cell, and never settled
        source = production - beta * omega + mu_w * ufl.dot(ufl.grad(W_lag), ufl.grad(W)) + cross
        return mu_w, source

    def wall_W(self, nu: float, d1: float) -> float:
        """Ln omega at a wall: ln(10 * 6 nu / (beta1 d1^2)) (TMR)."""
        if not d1 > 0:
            raise ParameterError("d1", d1, "> 0 m (first-node wall distance)")
        return math.log(60.0 * nu / (self.c.beta1 * d1**2))

    def wall_function(self, u_star, y, nu: float):
        r"""The omega [1/s] of a wall-function node, per friction velocity u_* at the law's y.

        Menter's automatic wall treatment blends the viscous-sublayer and log-layer omega,

        .. math::
            \omega = \sqrt{\omega_{vis}^2 + \omega_{log}^2},\quad
            \omega_{vis} = \frac{6\nu}{\beta_1 y^2},\quad
            \omega_{log} = \frac{u_*}{\sqrt{\beta^*}\kappa y}.

        k has no wall value on these walls: its flux through the wall is zero (the practice of
        finite-volume wall functions, e.g. OpenFOAM's kqRWallFunction), so it takes the value
        that production and destruction in the first cell give. Setting k = u_*^2/sqrt(beta*)
        at the wall nodes was 2-4 % closer to TMR on the flat plate but made the rigid glider
        at 8 deg cycle without converging (k rose to 6.5 U^2 over the wing's rear half).
        """
        c = self.c
        u_star, y = np.asarray(u_star, dtype=float), np.asarray(y, dtype=float)
        omega_vis = 6.0 * nu / (c.beta1 * y**2)
        omega_log = u_star / (math.sqrt(c.beta_star) * c.kappa * y)
        return np.sqrt(omega_vis**2 + omega_log**2)
