"""NASA TMR zero-pressure-gradient flat plate (2DZP), incompressible, k-omega SST.

TMR's domain: x in [-1/3, 2], y in [0, 1]; the plate (no-slip) starts at x = 0, upstream of
it a symmetry plane; Re = 5e6 per unit length (U = 1, nu = 2e-7 here). The top y = 1 is a
slip wall (a traction-free top diverged in every trial), the outflow a do-nothing outlet.
Skin friction cf = 2 tau_w / (rho U^2) from the wall-normal velocity gradient.
"""

import logging
import time
from dataclasses import dataclass

import dolfinx
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fsi.data import benchmarks
from fsi.errors import ParameterError
from fsi.fluid.ns import (
    FlowSettings,
    IncompressibleFlow,
    Inlet,
    Outlet,
    Slip,
    Wall,
    grad_div_for,
)
from fsi.fluid.rans import BOUNDARY_LAYER_GRAD_DIV, RANSSettings, RANSSolver
from fsi.fluid.sst import Freestream, KOmegaSST
from fsi.parallel import evaluate

log = logging.getLogger("fsi.fluid")

INLET, SYMMETRY, PLATE, TOP, OUTLET = 1, 2, 3, 4, 5
X0, X1, H = -1.0 / 3.0, 2.0, 1.0


@dataclass
class PlateMesh:
    """Structured triangle mesh: nx_plate x ny cells on the plate, nx_up upstream.

    Attributes:
        nx_plate: cells along the plate (clustered towards the leading edge).
        nx_up: cells upstream of the plate.
        ny: cells across (geometric growth from the wall).
        y1_m: first cell height at the wall [m] (y+ ~ 0.2 at x = 1 for the default).
    """

    nx_plate: int = 48
    nx_up: int = 16
    ny: int = 48
    y1_m: float = 2e-6

    def __post_init__(self):
        for name in ("nx_plate", "nx_up", "ny"):
            if getattr(self, name) < 4:
                raise ParameterError(f"mesh.{name}", getattr(self, name), ">= 4")
        if not 0 < self.y1_m < 1e-2:
            raise ParameterError("mesh.y1_m", self.y1_m, "(0, 0.01) m")


def _geometric(n: int, first: float, length: float) -> np.ndarray:
    """N + 1 points on [0, length] with the first interval ``first`` and a constant ratio."""
    lo, hi = 1.0 + 1e-12, 10.0
    for _ in range(200):  # bisection for the ratio r: first (r^n - 1) / (r - 1) = length
        r = 0.5 * (lo + hi)
        if first * (r**n - 1) / (r - 1) > length:
            hi = r
        else:
            lo = r
    return np.concatenate([[0.0], first * np.cumsum(r ** np.arange(n))]) * length / (
        first * (r**n - 1) / (r - 1))


def plate_mesh(opts: PlateMesh, comm=MPI.COMM_WORLD):
    """The mesh and its facet tags (inlet, symmetry, plate, top, outlet)."""
    nx = opts.nx_up + opts.nx_plate
    mesh = dolfinx.mesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([1.0, 1.0])],
                                         [nx, opts.ny], dolfinx.mesh.CellType.triangle,
                                         diagonal=dolfinx.mesh.DiagonalType.left)
    # x: geometric growth from 2 mm cells at the leading edge, downstream over the plate and
    # upstream over the symmetry plane; y: geometric growth from y1 at the wall
    dx_le = 2e-3
    x_plate = _geometric(opts.nx_plate, dx_le, X1)
    x_up = -_geometric(opts.nx_up, dx_le, -X0)[::-1]
    xs = np.concatenate([x_up[:-1], x_plate])
    ys = _geometric(opts.ny, opts.y1_m, H)
    g = mesh.geometry.x
    i = np.rint(g[:, 0] * nx).astype(int)
    j = np.rint(g[:, 1] * opts.ny).astype(int)
    g[:, 0], g[:, 1] = xs[i], ys[j]
    fdim = 1
    mesh.topology.create_connectivity(fdim, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, facets)
    tol = 1e-12
    values = np.select(
        [np.abs(mid[:, 0] - X0) < tol, np.abs(mid[:, 0] - X1) < tol,
         np.abs(mid[:, 1] - H) < tol, (np.abs(mid[:, 1]) < tol) & (mid[:, 0] < 0)],
        [INLET, OUTLET, TOP, SYMMETRY], default=PLATE).astype(np.int32)
    order = np.argsort(facets)
    return mesh, dolfinx.mesh.meshtags(mesh, fdim, facets[order], values[order])


def plate_flow(opts: PlateMesh | None = None, Re_per_m: float = 5e6, comm=MPI.COMM_WORLD,
               max_it: int = 400, rans_settings: RANSSettings | None = None,
               jacobian_lag: int = 6, wall_law: str = "strong", **flow_settings):
    """The SST flat plate's flow at uniform flow, its RANS solver and its cf(x) probe.

    Args as :func:`flat_plate`. Returns (flow, rans, skin_friction), ``skin_friction(x)``
    giving cf at the stations x along the plate.
    """
    opts = opts or PlateMesh()
    U, nu = 1.0, 1.0 / Re_per_m
    mesh, tags = plate_mesh(opts, comm)
    model = KOmegaSST()
    k_inf, w_inf = Freestream().values(U, 1.0, nu)
    rans = RANSSolver(mesh, tags, nu, model, (k_inf, w_inf), U, rans_settings or RANSSettings())
    degree = flow_settings.get("degree", FlowSettings.degree)
    settings = FlowSettings(cfl_initial=5.0, cfl_growth=1.3, cfl_max=200.0,
                            grad_div=grad_div_for(degree, BOUNDARY_LAYER_GRAD_DIV),
                            lag_tau=True, steady_rtol=1e-8, steady_max_it=max_it,
                            jacobian_lag=jacobian_lag, **flow_settings)
    flow = IncompressibleFlow(
        mesh, tags, nu, [Inlet(INLET, (U, 0.0)), Slip(SYMMETRY, 1), Wall(PLATE, wall_law),
                         Slip(TOP, 1), Outlet(OUTLET)], settings, turbulence=rans)
    flow.start_uniform((U, 0.0))
    skin_friction = SkinFriction(flow, U) if wall_law == "strong" else WallLawFriction(flow, U)
    return flow, rans, skin_friction


def flat_plate(opts: PlateMesh | None = None, Re_per_m: float = 5e6, comm=MPI.COMM_WORLD,
               max_it: int = 400, rans_settings: RANSSettings | None = None,
               jacobian_lag: int = 6, wall_law: str = "strong", **flow_settings) -> dict:
    """Steady SST flat plate; cf(x) along the plate and cf at TMR's station x = 0.97.

    Args:
        opts: the mesh.
        Re_per_m: Reynolds number per metre (U = 1 m/s, nu = 1 / Re).
        comm: communicator.
        max_it: pseudo time steps.
        rans_settings: settings of the k and omega solves.
        jacobian_lag: pseudo steps per Jacobian (:class:`FlowSettings`; the airfoil's 6).
        wall_law: the plate's :class:`~fsi.fluid.ns.Wall` law: "strong" (no-slip on a y+ ~ 1
            mesh) or "spalding" (wall function; cf from its friction velocity).
        flow_settings: further :class:`FlowSettings` fields (e.g. ``lagged_step``,
            ``degree``).
    """
    ref = benchmarks()["nasa_tmr"]["flat_plate_zpg"]
    opts = opts or PlateMesh()
    t0 = time.perf_counter()
    flow, rans, skin_friction = plate_flow(opts, Re_per_m, comm, max_it, rans_settings,
                                           jacobian_lag, wall_law, **flow_settings)
    x_cf = np.linspace(0.05, 1.95, 39)
    report = flow.solve_steady(monitor=lambda: skin_friction(np.array([ref["cf_x"]]))[0],
                               monitor_tol=1e-7)
    cf = skin_friction(x_cf)
    cf97 = skin_friction(np.array([ref["cf_x"]]))[0]
    return {"cf_x": ref["cf_x"], "cf": cf97, "cf_ref": ref["cf_sst_cfl3d"],
            "cf_rel_error": cf97 / ref["cf_sst_cfl3d"] - 1.0,
            "converged": report.converged, "iterations": report.iterations,
            "num_dofs": flow.num_dofs() + 2 * rans.S1.dofmap.index_map.size_global,
            "cells": [opts.nx_up + opts.nx_plate, opts.ny], "y1_m": opts.y1_m,
            "wall_law": wall_law, "y_plus_max": flow.wall_y_plus_summary().get("max", 0.0),
            "wall_time_s": time.perf_counter() - t0, "jacobian_lag": jacobian_lag,
            "profile": {"x": x_cf.tolist(), "cf": cf.tolist()},
            "history": report.history}


class SkinFriction:
    """cf = 2 nu du/dy / U^2 on the wall y = 0 (P2 gradient, exact in DG1).

    The DG1 space and the compiled expression are built once: the flat plate monitors cf(0.97)
    in every pseudo step.
    """

    def __init__(self, flow: IncompressibleFlow, U: float):
        u, _ = ufl.split(flow.w)
        DG1 = fem.functionspace(flow.mesh, ("Discontinuous Lagrange", flow.settings.degree - 1))
        self._tau = fem.Function(DG1)
        self._expr = fem.Expression(flow.nu * u[0].dx(1), DG1.element.interpolation_points)
        self._scale = 2.0 / U**2

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Cf at the stations x (on every rank)."""
        self._tau.interpolate(self._expr)
        return self._scale * evaluate(self._tau, np.column_stack([x, np.zeros_like(x)]))[:, 0]


class WallLawFriction:
    """cf = 2 u_*^2 / U^2 of the wall law (Spalding walls), linear between facet midpoints."""

    def __init__(self, flow: IncompressibleFlow, U: float):
        self.flow, self._scale = flow, 2.0 / U**2

    def __call__(self, x: np.ndarray) -> np.ndarray:
        wf = self.flow.wall_friction()
        comm = self.flow.mesh.comm
        xs = np.concatenate(comm.allgather(wf["midpoints"][:, 0]))
        tau = np.concatenate(comm.allgather(wf["u_star"] ** 2))
        xs, index = np.unique(xs, return_index=True)
        return self._scale * np.interp(x, xs, tau[index])
