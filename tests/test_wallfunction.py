"""Weakly imposed walls (Nitsche, Spalding wall function) and Spalding's law itself."""

import math

import dolfinx
import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

import fsi  # noqa: F401  (dolfinx_solver first)
from fsi.errors import ParameterError
from fsi.fluid.ns import FlowSettings, IncompressibleFlow, Inlet, Traction, Wall
from fsi.fluid.wallfunction import friction_velocity, spalding_y_plus, wall_penalty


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


def _poiseuille_flow(n: int, degree: int, law: str):
    """Channel [0, 2] x [0, 1], nu 0.1: parabolic inlet, exact traction at the outlet."""
    mesh = dolfinx.mesh.create_rectangle(MPI.COMM_SELF, [[0, 0], [2, 1]], [2 * n, n],
                                         diagonal=dolfinx.mesh.DiagonalType.crossed)
    mesh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, 1, facets)
    values = np.where(np.isclose(mid[:, 0], 0), 1, np.where(np.isclose(mid[:, 0], 2), 2, 3))
    order = np.argsort(facets)
    tags = dolfinx.mesh.meshtags(mesh, 1, facets[order], values[order].astype(np.int32))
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
