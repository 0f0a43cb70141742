"""k-omega SST: NASA TMR flat plate and the model's input checks."""

import numpy as np
import pytest
from mpi4py import MPI

from fsi.errors import ConvergenceError, ParameterError
from fsi.fluid.flatplate import PlateMesh, flat_plate
from fsi.fluid.sst import Freestream, KOmegaSST, SSTConstants


def test_flat_plate_skin_friction_matches_tmr_and_is_smooth():
    """TMR 2DZP, Re 5e6/m, 64 x 48 cells: cf(0.97) within 3 % of 0.00269 (SST, CFL3D).

    And cf(x) is smooth along the plate: a grad-div factor of 5 let it alternate in sign
    between stations (relative second differences of 1 and more).
    """
    r = flat_plate(PlateMesh(nx_plate=48, nx_up=16, ny=48, y1_m=5e-6), comm=MPI.COMM_SELF)
    assert r["converged"]
    assert abs(r["cf_rel_error"]) < 0.03, r["cf"]
    x, cf = np.array(r["profile"]["x"]), np.array(r["profile"]["cf"])
    inner = (x > 0.2) & (x < 1.7)
    second = np.abs(cf[2:] - 2 * cf[1:-1] + cf[:-2]) / cf[1:-1]
    assert second[inner[1:-1]].max() < 0.01
    assert np.all(np.diff(cf[inner]) < 0)  # decreasing along a zero-pressure-gradient plate


def test_freestream_turbulence_is_checked_against_tmr_ranges():
    k, omega = Freestream().values(1.0, 1.0, 2e-7)
    assert omega == pytest.approx(5.0) and k == pytest.approx(0.009 * 2e-7 * 5.0)
    with pytest.raises(ParameterError, match="omega_factor"):
        Freestream(omega_factor=20.0).values(1.0, 1.0, 2e-7)
    with pytest.raises(ParameterError, match="viscosity_ratio"):
        Freestream(viscosity_ratio=1e4).values(1.0, 1.0, 2e-7)


def test_constants_are_tmr_sst_2003():
    c = SSTConstants.tmr()
    assert (c.beta1, c.beta2, c.a1, c.sigma_w2) == (0.075, 0.0828, 0.31, 0.856)
    # gamma_i = beta_i / beta* - sigma_wi kappa^2 / sqrt(beta*) (TMR's definition of gamma_1)
    assert c.gamma1 == pytest.approx(c.beta1 / c.beta_star
                                     - c.sigma_w1 * c.kappa**2 / np.sqrt(c.beta_star), abs=3e-3)


SMALL_PLATE = PlateMesh(nx_plate=24, nx_up=8, ny=32, y1_m=5e-6)


@pytest.fixture(scope="module")
def newton_plate():
    """The small SST flat plate solved by Newton (a new Jacobian every pseudo step)."""
    return flat_plate(SMALL_PLATE, comm=MPI.COMM_SELF, jacobian_lag=1)


def test_reused_jacobian_reaches_the_same_flat_plate_solution(newton_plate):
    """A factorisation every 6th pseudo step (GMRES on the current Jacobian in between,
    preconditioned by the old LU) converges like Newton and to Newton's cf(x)."""
    lagged = flat_plate(SMALL_PLATE, comm=MPI.COMM_SELF, jacobian_lag=6)
    assert newton_plate["converged"] and lagged["converged"]
    assert abs(lagged["iterations"] - newton_plate["iterations"]) <= 2
    assert lagged["cf"] == pytest.approx(newton_plate["cf"], rel=1e-4)
    assert np.allclose(lagged["profile"]["cf"], newton_plate["profile"]["cf"], rtol=1e-3)


def test_step_rejection_rescues_a_diverging_chord_iteration(newton_plate):
    """Chord steps (the Jacobian of every 6th step itself) blow up on this plate at pseudo
    step 33; rejecting the steps whose residual rose tenfold over the lowest (retaken at a
    quarter of the CFL with a new factorisation) converges to Newton's cf(x)."""
    with pytest.raises(ConvergenceError, match="pseudo step"):
        flat_plate(SMALL_PLATE, comm=MPI.COMM_SELF, lagged_step="chord")
    rescued = flat_plate(SMALL_PLATE, comm=MPI.COMM_SELF, lagged_step="chord",
                         reject_rise=10.0)
    assert rescued["converged"]
    assert rescued["cf"] == pytest.approx(newton_plate["cf"], rel=1e-4)
    assert np.allclose(rescued["profile"]["cf"], newton_plate["profile"]["cf"], rtol=1e-3)


def test_wall_function_omega_follows_the_log_and_the_viscous_layer():
    """omega -> u_* / (sqrt(beta*) kappa y) in the log layer (then nu_t = k / omega =
    kappa u_* y for the log layer's k = u_*^2 / sqrt(beta*)) and 6 nu / (beta1 y^2) in the
    sublayer."""
    model, nu, u_star = KOmegaSST(), 1e-6, 0.02
    c = model.c
    y = np.array([300.0, 1000.0]) * nu / u_star  # y+ 300, 1000
    omega = model.wall_function(u_star * np.ones(2), y, nu)
    k_log = u_star**2 / np.sqrt(c.beta_star)
    assert np.allclose(k_log / omega, c.kappa * u_star * y, rtol=1e-3)
    y = np.array([0.01, 0.02]) * nu / u_star  # y+ 0.01, 0.02
    omega = model.wall_function(u_star * np.ones(2), y, nu)
    assert np.allclose(omega, 6 * nu / (c.beta1 * y**2), rtol=1e-3)


@pytest.mark.parametrize("y1_m, ny", [(6.5e-4, 24), (2.6e-3, 16)])
def test_wall_function_flat_plate_matches_tmr_on_coarse_first_cells(y1_m, ny):
    """SST with the wall function on P1 (Spalding's law at y = h_n, omega at the wall node
    from the law's u_*, k of zero wall flux): cf(0.97) within 10 % of TMR's 0.00269 with first
    cells 130 and 520 times the y1 of the resolved plate (y+ of the law 160 and 570; measured
    -6.4 and -7.3 %)."""
    r = flat_plate(PlateMesh(nx_plate=48, nx_up=16, ny=ny, y1_m=y1_m), comm=MPI.COMM_SELF,
                   wall_law="spalding", degree=1)
    assert r["converged"]
    assert abs(r["cf_rel_error"]) < 0.10, r["cf"]
    assert r["y_plus_max"] > 100


def test_wall_function_on_p2_velocities_is_refused():
    """The wall function is calibrated for P1 (P2 gave cf +124 % on the plate): refused."""
    with pytest.raises(ParameterError) as err:
        flat_plate(PlateMesh(nx_plate=8, nx_up=4, ny=8, y1_m=6.5e-4), comm=MPI.COMM_SELF,
                   wall_law="spalding", degree=2, max_it=2)
    assert err.value.name == "Wall.law"
