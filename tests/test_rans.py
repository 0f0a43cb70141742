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
    cells 130 and 520 times the y1 of the resolved plate (y+ of the law 160 and 590; measured
    -6.6 and -8.0 % with P1_GRAD_DIV, -6.4 and -7.3 % with the Taylor-Hood factor 50)."""
    r = flat_plate(PlateMesh(nx_plate=48, nx_up=16, ny=ny, y1_m=y1_m), comm=MPI.COMM_SELF,
                   wall_law="spalding", degree=1)
    assert r["converged"]
    assert abs(r["cf_rel_error"]) < 0.10, r["cf"]
    assert r["y_plus_max"] > 100


@pytest.mark.parametrize("value", [0, 11, 2.0])
def test_time_subiterations_are_checked(value):
    from fsi.fluid.rans import RANSSettings

    with pytest.raises(ParameterError, match="1..10") as err:
        RANSSettings(time_subiterations=value)
    assert err.value.name == "rans.time_subiterations"


def test_wall_function_on_p2_velocities_is_refused():
    """The wall function is calibrated for P1 (P2 gave cf +124 % on the plate): refused."""
    with pytest.raises(ParameterError) as err:
        flat_plate(PlateMesh(nx_plate=8, nx_up=4, ny=8, y1_m=6.5e-4), comm=MPI.COMM_SELF,
                   wall_law="spalding", degree=2, max_it=2)
    assert err.value.name == "Wall.law"



def decaying_turbulence(steps: int, T_s: float = 1.0, comm=MPI.COMM_SELF, bump: float = 0.0):
    """Unsteady SST in a fluid at rest (unit square, 4 x 4 cells, no wall), BDF2 to T.

    With u = 0, uniform fields and F1 = 0 (no wall), SST reduces to d_t k = -beta* omega k and
    d_t omega = -beta2 omega^2, solved by omega = omega0 / (1 + beta2 omega0 t) and
    k = k0 (1 + beta2 omega0 t)^(-beta*/beta2). ``bump`` > 0 multiplies the initial k and
    omega by 1 + bump sin(pi x) sin(pi y) (diffusion and cross-diffusion then act).

    Returns the relative errors of the mean k and omega at T against the uniform solution,
    the spread of k over the mesh (relative to the exact k), and the integrals of k, k^2 and
    omega over the square at T.
    """
    import dolfinx
    import ufl
    from dolfinx import fem

    from fsi.fluid.ns import FlowSettings, IncompressibleFlow, Outlet
    from fsi.fluid.rans import RANSSettings, RANSSolver

    mesh = dolfinx.mesh.create_unit_square(comm, 4, 4)
    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, fdim + 1)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    tags = dolfinx.mesh.meshtags(mesh, fdim, facets, np.full(len(facets), 1, dtype=np.int32))
    nu, k0, w0 = 1e-3, 1e-2, 10.0
    model = KOmegaSST()
    rans = RANSSolver(mesh, tags, nu, model, (k0, w0), 1.0,
                      RANSSettings(k_min_factor=1e-12, step_rtol=1e-12), velocity_degree=1)
    flow = IncompressibleFlow(mesh, tags, nu, [Outlet(1)],
                              FlowSettings(degree=1, newton_max_it=40), turbulence=rans)
    flow.start_uniform((0.0, 0.0))
    x = rans.S1.tabulate_dof_coordinates()
    shape = 1.0 + bump * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])
    rans.k.x.array[:], rans.W.x.array[:] = k0 * shape, np.log(w0 * shape)
    flow.start_unsteady()
    for _ in range(steps):
        flow.advance(T_s / steps)
    b2, bs = model.c.beta2, model.c.beta_star
    k_exact = k0 * (1 + b2 * w0 * T_s) ** (-bs / b2)
    w_exact = w0 / (1 + b2 * w0 * T_s)
    n_own = rans.S1.dofmap.index_map.size_local
    k, w = rans.k.x.array[:n_own], np.exp(rans.W.x.array[:n_own])
    n = comm.allreduce(n_own)
    k_mean, w_mean = comm.allreduce(k.sum()) / n, comm.allreduce(w.sum()) / n
    spread = comm.allreduce(k.max(), op=MPI.MAX) - comm.allreduce(k.min(), op=MPI.MIN)
    k_f, W_f = rans.k, rans.W
    integrals = [comm.allreduce(fem.assemble_scalar(fem.form(e * ufl.dx)))
                 for e in (k_f, k_f**2, ufl.exp(W_f))]
    return {"k_error": abs(k_mean - k_exact) / k_exact, "omega_error": abs(w_mean - w_exact)
            / w_exact, "k_spread": spread / k_exact, "integrals": np.array(integrals)}


def test_unsteady_sst_decay_converges_at_second_order():
    """Decaying turbulence at rest: BDF2 errors of k and omega fall by 4 per halved step.

    Measured: k errors 1.69e-2, 4.01e-3, 9.96e-4 at 5, 10, 20 steps over 1 s (order 2.0),
    omega errors 7.0e-3, 1.7e-3, 4.2e-4; the fields stay uniform to 1e-14.
    """
    runs = [decaying_turbulence(n) for n in (5, 10, 20)]
    assert max(r["k_spread"] for r in runs) < 1e-12
    for coarse, fine in zip(runs, runs[1:], strict=False):
        for key in ("k_error", "omega_error"):
            assert np.log2(coarse[key] / fine[key]) > 1.8, (key, coarse[key], fine[key])
    assert runs[-1]["k_error"] < 2e-3


def test_a_time_step_converges_on_its_residual_floor_only_far_below_its_start():
    """The step criterion of unsteady RANS: a flow residual that stops falling (the floor the
    segregated k, W iteration leaves) ends the step when it is below ``newton_stall_rtol``
    of the step's start, not while it still falls and not at a floor above that. The
    histories are modelled on a 0.02 c/U step of the 8 deg soft wing at 30 mL: its start
    (4.1e-4) and floor (9.3e-8) were measured, the values between are illustrative."""
    from fsi.fluid.ns import FlowSettings, newton_step_converged

    tight = FlowSettings(degree=1, newton_rtol=1e-4)
    stall = FlowSettings(degree=1, newton_rtol=1e-4, newton_stall_rtol=1e-3)
    floor = [4.1e-4, 2.0e-5, 1.1e-6, 1.2e-7, 9.6e-8, 9.4e-8, 9.3e-8]
    assert not newton_step_converged(floor, 3e-6, tight)
    assert newton_step_converged(floor, 3e-6, stall)
    falling = [4.1e-4, 2.0e-5, 1.1e-6, 4.0e-7, 1.9e-7, 9.3e-8]  # halves every iteration
    assert not newton_step_converged(falling, 3e-6, stall)
    high = [4.1e-4, 3.0e-6, 1.2e-6, 1.1e-6, 1.1e-6]  # a floor at 2.7e-3 of the start
    assert not newton_step_converged(high, 3e-6, stall)
    assert newton_step_converged(high[:1] + [3.0e-8], 3e-6, stall)  # newton_rtol reached
