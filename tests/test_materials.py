import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI

from fsi.errors import ParameterError
from fsi.solid.materials import ECOFLEX_00_50, MooneyRivlin, NeoHookean, StVenantKirchhoff
from fsi.solid.solver import plane_strain_3x3


def _stress(mat, Fnum):
    m = mesh.create_unit_square(MPI.COMM_SELF, 1, 1)
    F = ufl.variable(ufl.as_matrix(Fnum.tolist()))
    P = ufl.diff(mat.psi(plane_strain_3x3(F)), F)
    return np.array([[fem.assemble_scalar(fem.form(P[i, j] * ufl.dx(domain=m)))
                      for j in range(2)] for i in range(2)])


@pytest.mark.parametrize("mat", [ECOFLEX_00_50, NeoHookean(1e3, 5e3),
                                 StVenantKirchhoff(1e3, 0.3)])
def test_stress_free_reference_and_small_shear_modulus(mat):
    assert np.allclose(_stress(mat, np.eye(2)), 0.0, atol=1e-9 * mat.mu)
    g = 1e-6
    P = _stress(mat, np.array([[1.0, g], [0.0, 1.0]]))
    assert P[0, 1] / g == pytest.approx(mat.mu, rel=1e-5)


def test_mooney_rivlin_moduli_from_paper():
    assert ECOFLEX_00_50.mu == pytest.approx(2 * (47.6e3 + 11.9e3))
    assert ECOFLEX_00_50.kappa == pytest.approx(200e6)
    assert 1600 < ECOFLEX_00_50.kappa / ECOFLEX_00_50.mu < 1800


@pytest.mark.parametrize("make, name", [
    (lambda: MooneyRivlin(-1.0, 0.0, 1e-8), "C10_Pa"),
    (lambda: MooneyRivlin(1.0, -2.0, 1e-8), "C01_Pa"),
    (lambda: MooneyRivlin(1.0, 0.0, 0.0), "D1_per_Pa"),
    (lambda: NeoHookean.from_E_nu(1e6, 0.5), "nu"),
    (lambda: NeoHookean(-1.0, 1.0), "mu_Pa"),
])
def test_bad_material_parameters_are_refused(make, name):
    with pytest.raises(ParameterError) as err:
        make()
    assert err.value.name == name
