r"""Hyperelastic materials, each given by its strain energy per unit reference volume.

Stress follows by differentiation (UFL does it): :math:`\mathbf P = \partial\psi/\partial\mathbf F`.
Materials used with the mixed displacement-pressure formulation are split into an isochoric part
:math:`\psi_\mathrm{iso}(\bar{\mathbf C})` and a volumetric part :math:`U(J)` of initial bulk
modulus :math:`\kappa = U''(1)`; invariants are always those of the 3x3 tensors (plane strain
embeds the 2x2 deformation gradient with :math:`F_{33} = 1`).
"""

from dataclasses import dataclass

import ufl

from fsi.errors import ParameterError


def invariants(F3):
    """Return (J, I1bar, I2bar) of a 3x3 deformation gradient."""
    C = F3.T * F3
    J = ufl.det(F3)
    I1 = ufl.tr(C)
    I2 = 0.5 * (I1**2 - ufl.tr(C * C))
    return J, J ** (-2.0 / 3.0) * I1, J ** (-4.0 / 3.0) * I2


class Material:
    """Base: ``psi(F3) = psi_iso(F3) + psi_vol(J)``; ``kappa`` and ``mu`` are initial moduli."""

    split = True  # psi = psi_iso + U(J), usable by the mixed u-p formulation

    mu: float
    kappa: float

    def psi_iso(self, F3):
        """Isochoric strain energy [J/m^3]."""
        raise TypeError(f"{type(self).__name__} has no isochoric/volumetric split")

    def psi_vol(self, J):
        """Volumetric strain energy U(J) [J/m^3]."""
        raise TypeError(f"{type(self).__name__} has no isochoric/volumetric split")

    def psi(self, F3):
        """Total strain energy [J/m^3]."""
        return self.psi_iso(F3) + self.psi_vol(ufl.det(F3))


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = value >= 0 if allow_zero else value > 0
    if not ok:
        raise ParameterError(name, value, "[0, inf)" if allow_zero else "(0, inf)")


@dataclass(frozen=True)
class MooneyRivlin(Material):
    r"""Nearly incompressible two-parameter Mooney-Rivlin, Ansys form.

    .. math:: \psi = C_{10}(\bar I_1 - 3) + C_{01}(\bar I_2 - 3) + \frac{1}{D_1}(J - 1)^2,

    so :math:`\mu = 2(C_{10} + C_{01})` and :math:`\kappa = 2/D_1`.

    Attributes:
        C10_Pa: first constant [Pa], > 0.
        C01_Pa: second constant [Pa], >= 0.
        D1_per_Pa: incompressibility parameter [1/Pa], > 0 (EcoFlex 00-50: 1e-8, i.e. 0.01/MPa).
    """

    C10_Pa: float
    C01_Pa: float
    D1_per_Pa: float

    def __post_init__(self):
        _positive("C10_Pa", self.C10_Pa)
        _positive("C01_Pa", self.C01_Pa, allow_zero=True)
        _positive("D1_per_Pa", self.D1_per_Pa)

    @property
    def mu(self) -> float:
        return 2.0 * (self.C10_Pa + self.C01_Pa)

    @property
    def kappa(self) -> float:
        return 2.0 / self.D1_per_Pa

    def psi_iso(self, F3):
        _, I1b, I2b = invariants(F3)
        return self.C10_Pa * (I1b - 3) + self.C01_Pa * (I2b - 3)

    def psi_vol(self, J):
        return (J - 1) ** 2 / self.D1_per_Pa


@dataclass(frozen=True)
class NeoHookean(Material):
    r"""Compressible neo-Hookean, :math:`\psi = \frac{\mu}{2}(\bar I_1 - 3) + U(J)`.

    ``volumetric="quadratic"``: :math:`U = \frac{\kappa}{2}(J-1)^2`;
    ``volumetric="ln"``: :math:`U = \frac{\kappa}{4}(J^2 - 1 - 2\ln J)` (deal.II's Cook membrane).

    Attributes:
        mu_Pa: shear modulus [Pa], > 0.
        kappa_Pa: bulk modulus [Pa], > 0.
        volumetric: "quadratic" or "ln".
    """

    mu_Pa: float
    kappa_Pa: float
    volumetric: str = "quadratic"

    def __post_init__(self):
        _positive("mu_Pa", self.mu_Pa)
        _positive("kappa_Pa", self.kappa_Pa)
        if self.volumetric not in ("quadratic", "ln"):
            raise ParameterError("volumetric", self.volumetric, "quadratic|ln")

    @classmethod
    def from_E_nu(cls, E_Pa: float, nu: float, volumetric: str = "quadratic") -> "NeoHookean":
        """From Young's modulus [Pa] and Poisson's ratio (-1, 0.5)."""
        _positive("E_Pa", E_Pa)
        if not -1.0 < nu < 0.5:
            raise ParameterError("nu", nu, "(-1, 0.5)")
        return cls(E_Pa / (2 * (1 + nu)), E_Pa / (3 * (1 - 2 * nu)), volumetric)

    @property
    def mu(self) -> float:
        return self.mu_Pa

    @property
    def kappa(self) -> float:
        return self.kappa_Pa

    def psi_iso(self, F3):
        _, I1b, _ = invariants(F3)
        return 0.5 * self.mu_Pa * (I1b - 3)

    def psi_vol(self, J):
        if self.volumetric == "ln":
            return 0.25 * self.kappa_Pa * (J**2 - 1 - 2 * ufl.ln(J))
        return 0.5 * self.kappa_Pa * (J - 1) ** 2


@dataclass(frozen=True)
class StVenantKirchhoff(Material):
    r"""St Venant-Kirchhoff material.

    :math:`\psi = \frac{\lambda}{2}(\mathrm{tr}\,\mathbf E)^2 + \mu\,\mathbf E:\mathbf E`.

    The Turek-Hron benchmark's solid law. It has no isochoric/volumetric split, so it is used
    with the displacement formulation only.

    Attributes:
        E_Pa: Young's modulus [Pa], > 0.
        nu: Poisson's ratio, (-1, 0.5).
    """

    E_Pa: float
    nu: float
    split = False

    def __post_init__(self):
        _positive("E_Pa", self.E_Pa)
        if not -1.0 < self.nu < 0.5:
            raise ParameterError("nu", self.nu, "(-1, 0.5)")

    @property
    def mu(self) -> float:
        return self.E_Pa / (2 * (1 + self.nu))

    @property
    def kappa(self) -> float:
        return self.E_Pa / (3 * (1 - 2 * self.nu))

    def psi(self, F3):
        lam = self.E_Pa * self.nu / ((1 + self.nu) * (1 - 2 * self.nu))
        E = 0.5 * (F3.T * F3 - ufl.Identity(3))
        return 0.5 * lam * ufl.tr(E) ** 2 + self.mu * ufl.inner(E, E)


# The paper's Table I.
ECOFLEX_00_50 = MooneyRivlin(C10_Pa=4.76e4, C01_Pa=1.19e4, D1_per_Pa=1.0e-8)
PLA = NeoHookean.from_E_nu(3.5e9, 0.20)
ALUMINIUM = NeoHookean.from_E_nu(6.9e10, 0.33)
