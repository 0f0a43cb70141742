"""ALE: Poiseuille flow stays exact while the mesh moves inside the channel."""

import math

import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI
from scipy.spatial import cKDTree

from fsi.fluid.ns import FlowSettings, IncompressibleFlow, Inlet, Traction, Wall

NU = 0.01


def _run(ale: bool, steps: int) -> float:
    """Max velocity error after one period of interior mesh oscillation in ``steps`` steps.

    Poiseuille flow is quadratic, so P2 represents it exactly on any mesh; the only error
    left comes from the moving mesh. With the ALE term and the mesh velocity taken as the BDF2
    derivative of the node positions it is a second-order time error (measured 8.6e-4,
    2.0e-4, 4.6e-5 for 10, 20, 40 steps; a backward-difference mesh velocity gave first
    order). Without it (``ale=False``) w . grad u is left unbalanced: 1.3e-2 for any step.
    """
    comm = MPI.COMM_SELF
    mesh = dolfinx.mesh.create_unit_square(comm, 8, 8)
    fdim = 1
    mesh.topology.create_connectivity(fdim, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, facets)
    values = np.select([np.isclose(mid[:, 0], 0), np.isclose(mid[:, 0], 1)], [1, 2], 3)
    order = np.argsort(facets)
    tags = dolfinx.mesh.meshtags(mesh, fdim, facets[order], values[order].astype(np.int32))
    x = ufl.SpatialCoordinate(mesh)
    u_ex = ufl.as_vector((4 * x[1] * (1 - x[1]), 0.0))
    p_ex = -8 * NU * x[0]
    sigma = -p_ex * ufl.Identity(2) + 2 * NU * ufl.sym(ufl.grad(u_ex))

    def poiseuille(y):
        return np.vstack([4 * y[1] * (1 - y[1]), np.zeros(y.shape[1])])

    flow = IncompressibleFlow(mesh, tags, NU, [Inlet(1, poiseuille), Wall(3),
                                               Traction(2, sigma * ufl.as_vector((1.0, 0.0)))],
                              FlowSettings())
    u0 = flow.velocity()
    u0.interpolate(poiseuille)
    flow.w.x.array[flow._V_to_W] = u0.x.array
    flow.start_unsteady()
    X0 = mesh.geometry.x[:, :2].copy()
    W = flow.mesh_velocity.function_space
    node_of_dof = cKDTree(X0).query(W.tabulate_dof_coordinates()[:, :2])[1]
    T, a = 0.2, 0.05
    dt = T / steps

    def position(t):
        bump = np.sin(math.pi * X0[:, 0]) * np.sin(math.pi * X0[:, 1])
        return X0 + a * bump[:, None] * math.sin(2 * math.pi * t / T) * np.array([1.0, 0.6])

    older = None
    for step in range(1, steps + 1):
        old = mesh.geometry.x[:, :2].copy()
        mesh.geometry.x[:, :2] = position(step * dt)
        new = mesh.geometry.x[:, :2]
        # the mesh velocity of the flow's time scheme (BDF1 first, then BDF2)
        w = (new - old) / dt if older is None else (1.5 * new - 2 * old + 0.5 * older) / dt
        older = old
        flow.mesh_velocity.x.array[:] = (w[node_of_dof] if ale else 0.0 * w[node_of_dof]).ravel()
        flow.update_boundary_values()
        flow.advance(dt)
    exact = flow.velocity()
    exact.interpolate(poiseuille)
    return float(np.abs(flow.velocity().x.array - exact.x.array).max())


def test_moving_mesh_error_vanishes_with_the_time_step_only_with_ale():
    ale = [_run(True, n) for n in (10, 20, 40)]
    wrong = [_run(False, n) for n in (10, 20, 40)]
    rates = np.log2(np.array(ale[:-1]) / np.array(ale[1:]))
    assert rates.min() > 1.8, (ale, rates)  # second order in dt
    assert min(wrong) > 10 * ale[-1]  # without the mesh velocity it does not


def test_diverged_steady_flow_is_retried_from_its_start_with_a_lower_cfl_cap():
    """steady_with_retry: a diverging steady solve restarts from the state it started from
    with the CFL cap 10x lower; the settings are put back afterwards; a second divergence
    raises with both reasons."""
    from dataclasses import dataclass

    from fsi.errors import ConvergenceError
    from fsi.fluid.ns import RETRY_CFL_FACTOR, FlowSettings, steady_with_retry

    @dataclass
    class Flow:
        settings: FlowSettings
        state: float = 1.0

        def snapshot(self):
            return self.state

        def restore(self, snap):
            self.state = snap

    flow = Flow(FlowSettings(cfl_max=200.0))
    seen = []

    def steady():  # diverges (spoiling the state) unless the cap is low
        seen.append((flow.settings.cfl_max, flow.state))
        if flow.settings.cfl_max > 50:
            flow.state = float("nan")
            raise ConvergenceError("flow: residual is not finite at pseudo step 42")
        flow.state = 2.0
        return "report"

    assert steady_with_retry(flow, steady) == "report"
    assert seen == [(200.0, 1.0), (200.0 / RETRY_CFL_FACTOR, 1.0)]  # restarted from 1.0
    assert flow.settings.cfl_max == 200.0 and flow.state == 2.0
    flow.settings = FlowSettings(cfl_max=1e4)
    with pytest.raises(ConvergenceError, match="pseudo step 42; with CFL cap 1000"):
        steady_with_retry(flow, steady)
    assert flow.settings.cfl_max == 1e4
