"""Weakly imposed walls (Nitsche, Spalding wall function) and Spalding's law itself."""

import math

import dolfinx
import numpy as np
import pytest
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI

import fsi  # noqa: F401  (dolfinx_solver first)
from fsi.errors import ParameterError
from fsi.fluid.ns import FlowSettings, IncompressibleFlow, Inlet, Traction, Wall
from fsi.fluid.wallfunction import (
    friction_velocity,
    spalding_y_plus,
    wall_penalty,
    wall_penalty_log_slope,
)


@pytest.mark.parametrize("u_plus", [0.3, 4.0, 11.0, 20.0, 28.0])
def test_friction_velocity_inverts_spalding(u_plus):
    """From the sublayer (y+ 0.3) to the log layer (y+ ~ 1e4): u_* back to round-off."""
    nu, u_star = 1e-6, 0.02
    y = spalding_y_plus(u_plus) * nu / u_star
    got = friction_velocity(np.array([u_plus * u_star]), np.array([y]), nu)[0]
    assert abs(got / u_star - 1) < 1e-12


def test_spalding_penalty_tends_to_the_laminar_one():
    """y+ -> 0: tau_B -> nu / y (Spalding's u+ = y+ in the sublayer)."""
    nu, y = 1e-6, 1e-3
    tau = wall_penalty(np.array([0.0, 1e-7]), np.array([y, y]), nu)
    assert np.allclose(tau, nu / y, rtol=1e-6)


@pytest.mark.parametrize("y_plus", [0.5, 5.0, 11.0, 30.0, 300.0])
def test_penalty_slope_is_the_derivative_of_the_law(y_plus):
    """d ln tau_B / d ln |u_t| against a central difference of :func:`wall_penalty`, from the
    sublayer (slope 0: tau_B = nu / y) into the log layer."""
    nu, y, u_star = 1e-6, 1e-3, y_plus * 1e-6 / 1e-3
    u_plus = np.array([_u_plus_at(y_plus)])
    slip, h = u_plus * u_star, 1e-5
    tau = [wall_penalty(slip * (1 + e), np.array([y]), nu)[0] for e in (-h, h)]
    expected = (math.log(tau[1]) - math.log(tau[0])) / (math.log(1 + h) - math.log(1 - h))
    assert abs(wall_penalty_log_slope(u_plus)[0] - expected) < 1e-6
    assert (wall_penalty_log_slope(u_plus)[0] < 1e-3) == (y_plus < 1)


def _u_plus_at(y_plus: float) -> float:
    """Spalding's u+ at y+ (bisection: the law gives y+ of u+)."""
    lo, hi = 0.0, 60.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if spalding_y_plus(mid) > y_plus else (mid, hi)
    return 0.5 * (lo + hi)


def test_flow_jacobian_carries_the_wall_law_slope():
    """The flow's Jacobian is the derivative of its residual with the Spalding penalty
    re-evaluated: a central difference of the residual along a shear perturbation matches J dw.
    Channel [0, 2] x [0, 1], nu 1e-5, u = (0.8 + y(1 - y), 0): the walls' slip 0.8 puts their
    first cells at y+ 130 (log layer, slope 0.7); the perturbation (0.3 + y(1 - y), 0) is
    uniform along each wall facet, where the law samples the slip at the midpoint. Measured:
    J dw misses by 1e-10 of |dF| (5.6e-4 with the penalty held fixed in J: Picard on the law).
    """
    mesh, tags = _channel(4)

    def shear(base):
        return lambda x: np.vstack([base + x[1] * (1 - x[1]), 0 * x[0]])

    boundaries = [Inlet(1, shear(0.8)), Traction(2, ufl.as_vector((0.0, 0.0))), Wall(3, "spalding")]
    flow = IncompressibleFlow(mesh, tags, 1e-5, boundaries, FlowSettings(degree=1))
    state, direction = fem.Function(flow.V), fem.Function(flow.V)
    state.interpolate(shear(0.8))
    direction.interpolate(shear(0.3))
    w0 = np.zeros_like(flow.w.x.array)
    w0[flow._V_to_W] = state.x.array
    dw = np.zeros_like(w0)
    dw[flow._V_to_W] = direction.x.array

    def residual(w):
        flow.w.x.array[:] = w
        flow.w.x.scatter_forward()
        flow._residual()
        return flow.b.array.copy()

    eps = 1e-6
    difference = (residual(w0 + eps * dw) - residual(w0 - eps * dw)) / (2 * eps)
    residual(w0)
    y_plus = flow.wall_y_plus
    assert 100 < y_plus.min() and y_plus.max() < 200, y_plus
    def miss():
        """|J dw - the central difference| with the flow's current Jacobian."""
        flow.A.zeroEntries()
        fem_petsc.assemble_matrix(flow.A, flow.J, bcs=flow._bcs, diag=1.0)
        flow.A.assemble()
        x, Jdw = flow.A.createVecs()
        x.array[:] = dw
        flow.A.mult(x, Jdw)
        return np.linalg.norm(Jdw.array - difference)

    newton = miss()
    flow._wall_dtau.x.array[:] = 0.0  # the Picard Jacobian
    picard = miss()
    assert newton < 1e-7 * np.linalg.norm(difference) and newton < 1e-4 * picard
    flow.destroy()


def test_wall_law_name_is_checked():
    with pytest.raises(ParameterError) as err:
        Wall(3, "wallfunction")
    assert err.value.name == "Wall.law"


def _poiseuille(n: int, degree: int, law: str):
    """The L2 velocity error of :func:`_poiseuille_flow`."""
    flow, exact = _poiseuille_flow(n, degree, law)
    u, ue = flow.velocity(), fem.Function(flow.V)
    ue.interpolate(exact)
    return math.sqrt(fem.assemble_scalar(fem.form(ufl.inner(u - ue, u - ue) * ufl.dx)))


def _channel(n: int):
    """[0, 2] x [0, 1], 2n x n crossed cells; facet tags 1 inlet (x = 0), 2 outlet, 3 walls."""
    mesh = dolfinx.mesh.create_rectangle(MPI.COMM_SELF, [[0, 0], [2, 1]], [2 * n, n],
                                         diagonal=dolfinx.mesh.DiagonalType.crossed)
    mesh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, 1, facets)
    values = np.where(np.isclose(mid[:, 0], 0), 1, np.where(np.isclose(mid[:, 0], 2), 2, 3))
    order = np.argsort(facets)
    return mesh, dolfinx.mesh.meshtags(mesh, 1, facets[order], values[order].astype(np.int32))


def _poiseuille_flow(n: int, degree: int, law: str):
    """Channel [0, 2] x [0, 1], nu 0.1: parabolic inlet, exact traction at the outlet."""
    mesh, tags = _channel(n)
    nu = 0.1

    def exact(x):
        return np.vstack([4 * x[1] * (1 - x[1]), 0 * x[0]])

    y = ufl.SpatialCoordinate(mesh)[1]
    traction = ufl.as_vector((0.0, nu * 4 * (1 - 2 * y)))  # sigma n at x = 2 (p = 0 there)
    flow = IncompressibleFlow(mesh, tags, nu, [Inlet(1, exact), Traction(2, traction),
                                               Wall(3, law)],
                              FlowSettings(degree=degree, cfl_initial=10, cfl_growth=2))
    assert flow.solve_steady().converged
    return flow, exact


@pytest.mark.parametrize("law", ["strong", "nitsche"])
def test_wall_distribution_gives_the_poiseuille_wall_shear(law):
    """u = 4 y (1 - y), nu 0.1: on both walls tau_w = nu |du/dy| = 0.4 along +x (the flow
    drags the walls downstream) and p = 0.8 (2 - x); Taylor-Hood holds both exactly. A wall
    function's shear is modelled: ``spalding`` walls are refused."""
    flow, _ = _poiseuille_flow(4, 2, law)
    d = flow.wall_distribution(3)
    assert len(d["p"]) == 16 and np.allclose(d["ds"], 0.25)  # 2 x 8 facets of length 1/4
    assert np.allclose(np.abs(d["m"][:, 1]), 1.0)
    assert np.allclose(d["tau"][:, 0], 0.4, atol=1e-7) and np.allclose(d["tau"][:, 1], 0)
    assert np.allclose(d["p"], 0.8 * (2 - d["x"][:, 0]), atol=1e-7)
    flow.destroy()
    spalding, _ = _poiseuille_flow(4, 2, "spalding")
    with pytest.raises(ParameterError, match="wall_distribution"):
        spalding.wall_distribution(3)
    spalding.destroy()


@pytest.mark.parametrize("law", ["nitsche", "spalding"])
def test_weak_walls_are_consistent(law):
    """Taylor-Hood reproduces Poiseuille flow with weak walls (the terms are consistent), and
    P1-P1 converges at second order in L2."""
    assert _poiseuille(4, 2, law) < 1e-8
    e = [_poiseuille(n, 1, law) for n in (4, 8)]
    assert math.log2(e[0] / e[1]) > 1.8, e


@pytest.mark.parametrize("law", ["nitsche", "spalding"])
def test_a_weak_walls_force_is_the_momentum_its_flux_gives_the_fluid(law):
    """Momentum conservation at a weak wall (Bazilevs & Hughes 2007): the force on the wall is
    the wall terms tested with a constant, the Nitsche flux

        F = int_wall (-(2 nu eps(u) - p I) n + inflow + tau_t (u - w)_t + tau_n ((u - w).n) n) ds,

    without the adjoint-consistency term -int 2 nu eps(v) n . (u - w), which vanishes for a
    constant test function and only moves momentum between the wall nodes and the first
    interior nodes. NACA 0012 at Re 200, P1, 60 cells per side (a closed wall away from the
    farfield's Dirichlet nodes): the P1 velocity slips along the weak wall, and that term's
    wall-node share is -2.8 % of the drag with either law (at Re 200 Spalding's law is in its
    sublayer, where its penalty is the Nitsche one); version 0.5.0 counted it. On TMR's NACA
    0012 at y+ 50 it was -27 % of the wall law's shear (test_polar.py)."""
    from fsi.fluid.airfoil import FARFIELD, WALL, AirfoilMesh, airfoil_mesh, naca4
    from fsi.fluid.ns import WALL_PENALTY_CB, Farfield, _wall_inflow_stress

    data, _ = airfoil_mesh(naca4("naca0012", 100), 200, AirfoilMesh(
        farfield_chords=20, surface_cells=60, h_far=2.0), comm=MPI.COMM_SELF)

    def freestream(x):
        return np.vstack([np.ones(x.shape[1]), np.zeros(x.shape[1])])

    flow = IncompressibleFlow(data.mesh, data.facet_tags, 1.0 / 200,
                              [Wall(WALL, law), Farfield(FARFIELD, freestream)],
                              FlowSettings(degree=1, cfl_initial=5, cfl_growth=1.3, cfl_max=1e4))
    flow.w.x.array[flow._V_to_W[0::2]] = 1.0
    assert flow.solve_steady().converged
    u, p = ufl.split(flow.w)
    n = ufl.FacetNormal(flow.mesh)
    ds = ufl.Measure("ds", domain=flow.mesh, subdomain_data=flow.facet_tags)(WALL)
    du = u - flow.mesh_velocity
    du_n = ufl.dot(du, n)
    K = ufl.JacobianInverse(flow.mesh)
    tau_n = WALL_PENALTY_CB * flow.nu * ufl.sqrt(ufl.dot(K * n, K * n))
    tau_t = tau_n if law == "nitsche" else flow._wall_tau
    traction = (-(2 * flow.nu * ufl.sym(ufl.grad(u)) - p * ufl.Identity(2)) * n
                + _wall_inflow_stress("full", du, du, n) + tau_t * (du - du_n * n)
                + tau_n * du_n * n)
    flux = fem.assemble_scalar(fem.form(traction[0] * ds))
    force = flow.forces(WALL)["Fx"]
    assert force > 0
    assert abs(force - flux) < 1e-6 * abs(flux), (force, flux)
    # the adjoint-consistency term at the wall nodes: what the force must not contain
    v, _ = ufl.TestFunctions(flow.W)
    adjoint = fem_petsc.assemble_vector(fem.form(
        -ufl.dot(2 * flow.nu * ufl.sym(ufl.grad(v)) * n, du) * ds))
    wall_dofs = flow._force_data(WALL)[0][0][1]
    share = adjoint.array[wall_dofs].sum() / force
    assert abs(share) > 0.01
    adjoint.destroy()
    flow.destroy()
