r"""Stabilised incompressible Navier-Stokes on a moving (ALE) mesh, laminar or RANS.

Taylor-Hood P2-P1 (inf-sup stable, so no pressure stabilisation) with SUPG on the momentum
equation and grad-div (LSIC); or, where P2 costs too much (3D on two cores), equal-order P1-P1
with the pressure-stabilising (PSPG) term :math:`\tau_M\,\mathbf r_M\cdot\nabla q` added to
SUPG, the VMS form of the same method. With the convecting velocity :math:`\mathbf c = \mathbf u -
\mathbf w` (:math:`\mathbf w` the mesh velocity), :math:`\nu_e = \nu + \nu_t`, and the time
derivative :math:`\delta_t\mathbf u = (\alpha_0\mathbf u - \alpha_1\mathbf u^n -
\alpha_2\mathbf u^{n-1})/\Delta t` (BDF1/BDF2, or a local pseudo time step for steady solves):

.. math::
    R(\mathbf u, p; \mathbf v, q) = \int_\Omega \Big[\delta_t\mathbf u\cdot\mathbf v
        + (\nabla\mathbf u\,\mathbf c)\cdot\mathbf v
        + 2\nu_e\,\boldsymbol\varepsilon(\mathbf u):\boldsymbol\varepsilon(\mathbf v)
        - p\,\nabla\cdot\mathbf v + q\,\nabla\cdot\mathbf u - \mathbf f\cdot\mathbf v\Big]
        \mathrm d\Omega
      + \sum_K\int_K \tau_M\,\mathbf r_M\cdot(\nabla\mathbf v\,\mathbf c)
        + \tau_C\,(\nabla\cdot\mathbf u)(\nabla\cdot\mathbf v)\,\mathrm d\Omega
      - \int_{\Gamma_o} \tfrac{\beta}{2}\min(\mathbf c\cdot\mathbf n, 0)\,
        \mathbf u\cdot\mathbf v\,\mathrm d\Gamma
      - \int_{\Gamma_N} \mathbf h\cdot\mathbf v\,\mathrm d\Gamma,

with the strong residual :math:`\mathbf r_M = \delta_t\mathbf u + \nabla\mathbf u\,\mathbf c +
\nabla p - \nabla\cdot(2\nu_e\boldsymbol\varepsilon(\mathbf u)) - \mathbf f` and the metric
:math:`G = 4J^{-T}J^{-1}` of dolfinx's [0, 1] reference cell:

.. math::
    \tau_M = \big(4/\Delta t^2 + \mathbf c\cdot G\mathbf c + C_I\nu_e^2\,G:G\big)^{-1/2},
    \qquad \tau_C = \frac{c_C}{\tau_M\,\mathrm{tr}\,G}.

The time-step term :math:`4/\Delta t^2` makes the discrete equations depend on the step: a
steady flow is then not a fixed point of the time steps (on an SST NACA 0012 at Re 1e5 and
4 deg, C_D left its steady 0.01779 for 0.01744 within 0.2 c/U at 0.025-0.05 c/U; without
the term C_L and C_D stayed within 5e-5 and 1.4e-3 of their steady values).
``FlowSettings.tau_time_term = False`` drops it (the steady tau), as a time-mean march that
stands in for a steady solve needs; see Hsu et al., CMAME 199 (2010) 828-840, on this term
at small time steps.

On a moving mesh, set the node positions and :attr:`IncompressibleFlow.mesh_velocity` before
each step, the latter as the time scheme's derivative of the positions (BDF2:
(3 x^{n+1} - 4 x^n + x^{n-1}) / (2 dt)): then a steady Poiseuille flow under an oscillating
mesh converges at second order in dt (tests/test_ale.py).

Pressure is kinematic (p / rho) and rho = 1: forces are per unit density and span unless a
density is given to :meth:`IncompressibleFlow.forces`. The outlet term (backflow stabilisation)
only acts where flow re-enters; elsewhere the outlet is traction-free ("do nothing").

Steady problems are solved by Newton with pseudo-transient continuation: the local pseudo time
step is :math:`\mathrm{CFL}\cdot\tau_M` of the previous iterate, the CFL number grows
geometrically, and the converged solution does not depend on it (the steady tau omits the
time-step term).
"""

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import basix.ufl
import dolfinx
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from fsi.errors import ConvergenceError, ParameterError, check_ranges

log = logging.getLogger("fsi.fluid")


LINEAR_SOLVERS = ("lu", "ilu")


@dataclass
class FlowSettings:
    """Numerical settings of the flow solver.

    Attributes:
        degree: velocity degree k; k >= 2: Taylor-Hood (pressure k - 1); k = 1: P1-P1 with
            PSPG (needs ``supg``).
        supg: streamline-upwind/Petrov-Galerkin stabilisation on the momentum equation.
        C_I: inverse-estimate constant in tau_M (36 for quadratic elements).
        grad_div: factor c_C of tau_C = c_C / (tau_M tr G); 0 switches grad-div off. The
            default suits Taylor-Hood; P1-P1 flows want :data:`P1_GRAD_DIV` (0),
            :func:`grad_div_for`.
        backflow_beta: backflow stabilisation factor beta on outlets, in [0, 2].
        cfl_initial: first pseudo-time CFL number of a steady solve (> 0).
        cfl_growth: factor applied to the CFL number after each pseudo step (>= 1).
        cfl_max: largest CFL number; ``math.inf`` gives plain Newton at the end.
        divergence_factor: if > 0, a steady solve whose residual grew by this factor over its
            first one stops as diverging (ConvergenceError) instead of running on to its
            iteration limit; 0 (default) stops only on a non-finite residual (a warm start has
            a tiny first residual that later transients may exceed many times over).
        reject_rise: 0 (default) or > 1: a pseudo step after which the residual is more than
            this many times the lowest residual of the solve so far is undone and taken again
            from the state before it with a quarter of its CFL number (not below
            ``cfl_initial``) and a new factorisation; the CFL number then grows again. A step
            taken at ``cfl_initial`` is kept whatever its residual; at most
            ``MAX_REJECTIONS`` per solve, each counted against ``steady_max_it``. The history
            (and so the monitor's window) holds each state once, and the monitor does not
            count as converged until the CFL number is back at that of the rejected step
            (small steps change the monitored values little). A step whose linear solve
            failed (GMRES out of iterations at a large CFL number, a singular factor) or
            whose turbulence update was not finite is rejected the same way.
        steady_rtol: steady convergence when the residual fell by this factor.
        steady_atol: or when its norm is below this.
        steady_max_it: pseudo time steps of a steady solve.
        newton_rtol: relative residual tolerance of the Newton loop of a time step.
        newton_stol: the step has also converged when the last Newton correction changed the
            flow by less than this, relative (||dw|| / ||w||); 0: off. For unsteady RANS,
            whose flow residual can stall above ``newton_rtol`` (see :meth:`advance`).
        newton_stall_rtol: the step has also converged when the flow's residual stalled
            (fell by less than half over ``NEWTON_STALL_ITERATIONS`` iterations) below this
            times its value at the step's start; 0: off. For unsteady RANS, whose segregated
            k, W iteration can leave the flow's residual at a floor above ``newton_rtol``
            times a small start (see :meth:`advance`).
        newton_max_it: Newton iterations of a time step.
        lag_tau: evaluate tau_M with the previous iterate / time level (not differentiated:
            a more robust, inexact Newton for high-Reynolds starts).
        tau_time_term: the time step's term in tau_M (and in the SUPG time scale of k and W)
            in time steps. True: the usual unsteady tau; False: the steady one, so that a
            steady flow is a fixed point of the time steps (the time-mean march of
            :meth:`fsi.fluid.polar.SectionFlow.march`).
        jacobian_lag: in a steady solve the LU factorisation is rebuilt at the first pseudo
            step and then every this many steps, and reused in between (the factorisation
            is most of a Newton step's cost). 1: a new one every step (plain Newton).
        lagged_step: how the steps between two factorisations are taken: "krylov" (default:
            the current Jacobian is assembled and solved by GMRES to ``krylov_rtol``,
            preconditioned by the old factorisation, which is rebuilt at once if GMRES does
            not converge in ``krylov_max_it``: Newton's iteration count at a lower cost) or
            "chord" (the old Jacobian itself, one back-substitution: cheaper again, but it
            diverged on a small SST flat plate and on the glider where Newton converges).
        krylov_rtol: relative tolerance of those GMRES solves (an inexact Newton step).
        krylov_max_it: their iteration limit.
        quadrature_degree: quadrature degree of all integrals; 0 means 2 * degree + 1 (exact
            for the Galerkin convection term on affine cells; the stabilisation terms are not
            polynomial, and without a fixed degree UFL's estimate makes assembly slow).
        lu_out_of_core: MUMPS writes the flow's LU factors to disk (ICNTL(22) = 1, in
            ``$MUMPS_OOC_TMPDIR``, else ``/tmp``) and keeps only the active fronts in memory.
            The solution is the same; on the default glider preset (192 076 DOFs, 2 ranks, 8
            pseudo steps) the summed peak memory was 2.3 GB against 5.1 GB in core, in 102 s
            against 106 s.
        linear_solver: "lu" (MUMPS; the steps between two factorisations as
            ``lagged_step`` says) or "ilu": every step by GMRES to ``krylov_rtol`` (an inexact
            Newton step), preconditioned by additive Schwarz with one block per rank (overlap
            1) and ILU(0) inside each block, rebuilt every ``jacobian_lag`` steps. No fill, so
            the memory is that of the matrix; P1-P1 only (the PSPG term gives the pressure
            rows a diagonal, which Taylor-Hood lacks). The steady state is the same to the
            steady tolerance, not to round-off, and it depends on the number of ranks at that
            level.
    """

    degree: int = 2
    supg: bool = True
    C_I: float = 36.0
    grad_div: float = 5.0
    backflow_beta: float = 1.0
    cfl_initial: float = 5.0
    cfl_growth: float = 1.5
    cfl_max: float = math.inf
    divergence_factor: float = 0.0
    reject_rise: float = 0.0
    steady_rtol: float = 1e-9
    steady_atol: float = 1e-12
    steady_max_it: int = 200
    newton_rtol: float = 1e-8
    newton_max_it: int = 15
    newton_stol: float = 0.0
    newton_stall_rtol: float = 0.0
    quadrature_degree: int = 0
    lag_tau: bool = False
    tau_time_term: bool = True
    jacobian_lag: int = 1
    lagged_step: str = "krylov"
    krylov_rtol: float = 1e-3
    krylov_max_it: int = 30
    lu_out_of_core: bool = False
    linear_solver: str = "lu"

    def __post_init__(self):
        checks = {
            "degree": (self.degree >= 1, ">= 1 (1: P1-P1 + PSPG, >= 2: Taylor-Hood)"),
            "C_I": (self.C_I > 0, "> 0"),
            "grad_div": (self.grad_div >= 0, ">= 0"),
            "backflow_beta": (0 <= self.backflow_beta <= 2, "[0, 2]"),
            "cfl_initial": (self.cfl_initial > 0, "> 0"),
            "cfl_growth": (self.cfl_growth >= 1, ">= 1"),
            "cfl_max": (self.cfl_max >= self.cfl_initial, ">= cfl_initial"),
            "divergence_factor": (self.divergence_factor == 0 or self.divergence_factor > 1,
                                  "0 (off) or > 1"),
            "reject_rise": (self.reject_rise == 0 or self.reject_rise > 1, "0 (off) or > 1"),
            "steady_rtol": (0 < self.steady_rtol < 1, "(0, 1)"),
            "steady_max_it": (self.steady_max_it >= 1, ">= 1"),
            "newton_rtol": (0 < self.newton_rtol < 1, "(0, 1)"),
            "newton_max_it": (self.newton_max_it >= 1, ">= 1"),
            "newton_stol": (0 <= self.newton_stol < 1, "[0, 1) (0: off)"),
            "newton_stall_rtol": (0 <= self.newton_stall_rtol < 1, "[0, 1) (0: off)"),
            "quadrature_degree": (self.quadrature_degree >= 0, ">= 0 (0: 2 degree + 1)"),
            "jacobian_lag": (self.jacobian_lag >= 1, ">= 1 (1: a new Jacobian every step)"),
            "lagged_step": (self.lagged_step in ("chord", "krylov"), "chord|krylov"),
            "krylov_rtol": (0 < self.krylov_rtol < 1, "(0, 1)"),
            "krylov_max_it": (self.krylov_max_it >= 1, ">= 1"),
            "linear_solver": (self.linear_solver in LINEAR_SOLVERS, "|".join(LINEAR_SOLVERS)),
            "tau_time_term": (isinstance(self.tau_time_term, bool), "True|False"),
        }
        check_ranges("flow", self, checks)
        if self.degree == 1 and not self.supg:
            raise ParameterError("flow.supg", self.supg, "True with degree 1",
                                 "equal-order P1-P1 needs the PSPG term")
        if self.linear_solver == "ilu" and self.degree != 1:
            raise ParameterError("flow.linear_solver", self.linear_solver, "lu with degree >= 2",
                                 "ILU(0) needs the pressure diagonal of P1-P1 with PSPG")
        if self.linear_solver == "ilu" and self.lu_out_of_core:
            raise ParameterError("flow.lu_out_of_core", self.lu_out_of_core,
                                 "False with linear_solver 'ilu'", "ILU keeps no LU factors")

    @property
    def pressure_degree(self) -> int:
        return max(self.degree - 1, 1)


# -- boundary conditions --------------------------------------------------------------------

VelocityValue = Callable[[np.ndarray], np.ndarray] | np.ndarray | tuple | list


@dataclass
class Inlet:
    """Prescribed velocity: a constant vector or ``f(x) -> (gdim, n)`` array, m/s."""

    tag: int
    velocity: VelocityValue


WALL_LAWS = ("strong", "nitsche", "spalding")
WALL_INFLOWS = ("full", "normal")


@dataclass
class Wall:
    """No-slip wall; it moves with the mesh (u = w), so ALE walls need nothing else.

    ``law`` says how u = w is imposed: ``strong`` (Dirichlet), or weakly (Nitsche, after
    Bazilevs & Hughes 2007) with the tangential penalty ``nitsche``: C_b nu / h_n, or
    ``spalding``: u_*^2 / |u_t| from Spalding's law of the wall at y = h_n / C_b (a wall function
    for meshes that do not resolve the boundary layer, Bazilevs et al. 2007).

    ``inflow`` says which part of u - w the weak wall's inflow (upwind) term acts on where the
    discrete flow enters the domain through the wall: ``full`` (Bazilevs & Hughes) or
    ``normal``, only (u - w).n, so that the wall's tangential stress is the law's alone
    (:meth:`IncompressibleFlow.wall_inflow_force`).
    """

    tag: int
    law: str = "strong"
    inflow: str = "full"

    def __post_init__(self):
        if self.law not in WALL_LAWS:
            raise ParameterError("Wall.law", self.law, "|".join(WALL_LAWS))
        if self.inflow not in WALL_INFLOWS:
            raise ParameterError("Wall.inflow", self.inflow, "|".join(WALL_INFLOWS))


@dataclass
class Slip:
    """Symmetry / slip wall aligned with a coordinate axis: u[component] = 0, no shear."""

    tag: int
    component: int


@dataclass
class Outlet:
    """Traction-free ("do nothing") outlet with backflow stabilisation."""

    tag: int


@dataclass
class Farfield:
    """Freestream boundary: Dirichlet except on the downstream arc, where it is an outlet.

    ``velocity`` is a callable ``f(x) -> (gdim, n)``; it may change between solves (e.g. a
    point-vortex correction), call :meth:`IncompressibleFlow.update_boundary_values`.
    """

    tag: int
    velocity: Callable[[np.ndarray], np.ndarray]


@dataclass
class Traction:
    """Prescribed traction h = sigma n (per unit density): constant or UFL expression."""

    tag: int
    value: object


@dataclass
class StepReport:
    """What one steady or time-step solve did."""

    converged: bool
    iterations: int
    residual: float
    wall_time_s: float
    history: list = field(default_factory=list)
    continued_from: int = 0
    """A stalled solve's step count if it went on with a lower CFL cap (0: it did not)."""
    continued_cfl_max: float = 0.0
    """The lowered cap of that continuation."""
    continuation_diverged: bool = False
    """The continuation diverged: the report and the state are the stalled solve's."""


P1_GRAD_DIV = 0.0
"""grad-div factor c_C of P1-P1 flows (the glider, P1 sections, the wall-function plate).
With P1 velocities the grad-div term locks. On the laminar NACA 0012 (Re 1000, 4 deg, 60 /
120 cells per side) c_C = 5 gave C_L +9.1 / +5.4 % against Taylor-Hood, with a pressure part
of the drag 0.021 above it at 120 cells; c_C = 0 gave C_L +3.2 / +0.6 % and the pressure part
within 0.0024. On TMR's NACA 0012 (SST, Re 6e6, 10 deg, y+ 1, 170 cells) c_C = 50 gave C_L
1.2138 and C_D 0.01856, c_C = 0 1.0745 and 0.01303, where P2 has 1.0745 and 0.01345. On the
manufactured flow (Re 100, 64^2) the velocity error fell from 0.0128 to 0.0017. Taylor-Hood
is insensitive to it and keeps its c_C."""


def grad_div_for(degree: int, taylor_hood: float = FlowSettings.grad_div) -> float:
    """The grad-div factor c_C for a velocity of ``degree`` (1 or 2).

    :data:`P1_GRAD_DIV` on P1; on P2 ``taylor_hood`` (e.g. ``BOUNDARY_LAYER_GRAD_DIV`` on RANS
    boundary-layer meshes).
    """
    return P1_GRAD_DIV if degree == 1 else taylor_hood


WALL_PENALTY_CB = 4.0
"""C_b of the weak-wall penalty C_b nu / h_n, and y = h_n / C_b of the Spalding law (Bazilevs
et al. 2007 use 4 for linear elements)."""

WALL_LAW_DIVISOR_RANS = 1.0
"""y = h_n / this is the Spalding law's distance when a RANS model (k-omega SST with its wall
function) sees the wall. Measured on the TMR flat plate, P1, cf(0.97) against 0.00269 with
the law at y = h_n / 4, h_n / 2, h_n: -11.2 / -5.3 / -3.7 % at a first cell of 6.5e-4 and
-8.9 / -2.4 / -2.0 % at 2.6e-4; with y = h_n cf stays within -3.8..+1.5 % for first cells
from 1e-4 to 1.3e-3 (y+ of the law 35 to 320). Laminar flows keep h_n / C_b."""

PROGRESS_EVERY = 25
"""Every this many pseudo steps a steady solve logs its residual at INFO (the rest at DEBUG)."""

MONITOR_WINDOW = 10
"""Iterations over which a monitored quantity must change by less than its tolerance."""

NEWTON_STALL_ITERATIONS = 3
"""A time step's flow residual has stalled when it fell by less than half over this many
Newton iterations (``FlowSettings.newton_stall_rtol``)."""


def newton_step_converged(history: list[float], change: float, s: FlowSettings) -> bool:
    """Whether the flow's Newton iteration of a time step has converged.

    ``history`` holds the residual norms |R| of the step so far (the first at its start, the
    last the current one), ``change`` is ||dw|| / ||w|| of the last correction. Converged
    when |R| fell by ``newton_rtol``, or is below 1e-13, or the correction is below
    ``newton_stol``, or |R| stalled below ``newton_stall_rtol`` |R_0|: it fell by less than
    half over the last ``NEWTON_STALL_ITERATIONS`` iterations.
    """
    r, r0 = history[-1], history[0]
    stalled = len(history) > NEWTON_STALL_ITERATIONS and r <= s.newton_stall_rtol * r0 \
        and r > 0.5 * history[-1 - NEWTON_STALL_ITERATIONS]
    return r <= s.newton_rtol * max(r0, 1e-300) or r < 1e-13 or change < s.newton_stol \
        or stalled


OUTFLOW_CONE_COS = 0.97
"""The farfield is a do-nothing outlet where u . n > 0.97 |u| (within 14 deg of the flow)."""


def farfield_dirichlet_mask(u: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """True where a farfield point gets the freestream as a Dirichlet value.

    Everywhere except the downstream arc within 14 degrees of the flow direction: a
    traction-free condition where the freestream is tangential to the boundary is ill-posed
    (laminar NACA 0012 trials diverged with a 60 degree arc at Re 200 and with a 26 degree
    arc at Re 1000), so only the wake leaves freely. At Re 1000 the drag with this arc and
    with Dirichlet on the whole circle agree to 3e-6.
    """
    un = np.einsum("ij,ij->i", u, outward)
    norm = np.linalg.norm(u, axis=1) * np.linalg.norm(outward, axis=1)
    return un <= OUTFLOW_CONE_COS * norm


def _wall_inflow_stress(inflow: str, c, du, n):
    r"""The weak wall's inflow stress :math:`\max(-c\cdot n, 0)\,a` (per unit density).

    ``a`` is the velocity's departure from the wall's, ``du`` = u - w (``inflow`` "full"), or
    its normal part :math:`(du\cdot n)\,n` ("normal"); ``c`` is the advecting velocity.
    """
    cn = ufl.dot(c, n)
    a = du if inflow == "full" else ufl.dot(du, n) * n
    return 0.5 * (abs(cn) - cn) * a


def _as_callable(value: VelocityValue, gdim: int):
    if callable(value):
        return value
    vec = np.asarray(value, dtype=float).reshape(gdim, 1)
    return lambda x: np.broadcast_to(vec, (gdim, x.shape[1])).copy()


class IncompressibleFlow:
    """Stabilised Navier-Stokes (P2-P1, or P1-P1 + PSPG) on ``mesh`` with its boundaries.

    Args:
        mesh: the fluid mesh (it may move: set ``mesh.geometry.x`` and :attr:`mesh_velocity`).
        facet_tags: facet markers used by the boundary conditions.
        nu: kinematic viscosity [m^2/s].
        boundaries: list of :class:`Inlet`, :class:`Wall`, :class:`Slip`, :class:`Outlet`,
            :class:`Farfield`, :class:`Traction`.
        settings: numerical settings.
        body_force: optional UFL vector f [m/s^2] (a function of ``ufl.SpatialCoordinate``).
        turbulence: optional RANS model solver (see :mod:`fsi.fluid.rans`) providing ``nu_t``
            and a ``step(flow)`` called after every nonlinear iteration.
        prefix: PETSc options prefix.
    """

    def __init__(self, mesh, facet_tags, nu: float, boundaries: list, settings=None,
                 body_force=None, turbulence=None, prefix: str = "fsi_fluid_"):
        if not nu > 0:
            raise ParameterError("nu", nu, "> 0 m^2/s")
        self.mesh, self.facet_tags, self.nu = mesh, facet_tags, float(nu)
        self.settings = s = settings or FlowSettings()
        self.boundaries = list(boundaries)
        self.turbulence = turbulence
        gdim = mesh.geometry.dim
        self.gdim = gdim
        cell = mesh.basix_cell()
        P2 = basix.ufl.element("Lagrange", cell, s.degree, shape=(gdim,))
        P1 = basix.ufl.element("Lagrange", cell, s.pressure_degree)
        self.W = fem.functionspace(mesh, basix.ufl.mixed_element([P2, P1]))
        # collapse() gives the maps as (1, n) arrays: flattened, so that _V_to_W[c::gdim]
        # selects velocity component c (unflattened, [0::gdim] selected every component)
        self.V, to_W = self.W.sub(0).collapse()
        self._V_to_W = np.asarray(to_W).ravel()
        self.Q, to_W = self.W.sub(1).collapse()
        self._Q_to_W = np.asarray(to_W).ravel()
        self.w = fem.Function(self.W, name="state")
        self.w_n = fem.Function(self.W)
        self.w_nn = fem.Function(self.W)
        self.mesh_velocity = fem.Function(
            fem.functionspace(mesh, ("Lagrange", 1, (gdim,))), name="mesh_velocity")
        if turbulence is not None:
            turbulence.prepare([b.tag for b in self.boundaries if isinstance(b, Wall)])
        self.nu_t = turbulence.nu_t if turbulence is not None else None
        # time discretisation: delta_t u = (a0 u - a1 u^n - a2 u^{n-1}) * inv_dt
        self._a = [fem.Constant(mesh, PETSc.ScalarType(c)) for c in (1.0, 1.0, 0.0)]
        self._inv_dt = fem.Constant(mesh, PETSc.ScalarType(0.0))  # physical 1/dt
        self._inv_cfl = fem.Constant(mesh, PETSc.ScalarType(0.0))  # pseudo 1/CFL (local)
        self._tau_inv_dt = fem.Constant(mesh, PETSc.ScalarType(0.0))  # 1/dt in the taus
        self._body_force = body_force
        self._wall_tau, self._wall_facets = None, None
        self._u_wall = None  # the velocity wall_friction evaluates, made once
        self._wall_dtau = None  # d tau_B / d|u_t| / |u_t| of a Spalding wall (Jacobian only)
        self._wall_jacobian = []  # the law's slope terms of the Jacobian, per Spalding wall
        self.wall_y_plus = np.zeros(0)
        self._build_bcs()
        self._build_forms()
        self._setup_linear_solver(prefix)
        if turbulence is not None:
            turbulence.attach(self)
        self.time = 0.0
        self._steps_taken = 0
        self.lowest_state: tuple | None = None
        """(residual, snapshot) of the lowest-residual state of the last steady solve."""

    # -- set-up ---------------------------------------------------------------------------

    def _facets(self, tag):
        """Facets of one tag or of a tuple of tags (their union)."""
        if isinstance(tag, (tuple, list)):
            return np.unique(np.concatenate([self.facet_tags.find(t) for t in tag]))
        return self.facet_tags.find(tag)

    def _build_bcs(self):
        fdim = self.mesh.topology.dim - 1
        self.mesh.topology.create_connectivity(fdim, self.mesh.topology.dim)
        self._bcs, self._bc_updates = [], []
        self._outlet_tags, self._traction = [], []
        self._wall_tags = []
        self._weak_walls = []
        for b in self.boundaries:
            if isinstance(b, Inlet):
                g = fem.Function(self.V)
                f = _as_callable(b.velocity, self.gdim)
                self._bc_updates.append(lambda g=g, f=f: g.interpolate(f))
                dofs = fem.locate_dofs_topological((self.W.sub(0), self.V), fdim,
                                                   self._facets(b.tag))
                self._bcs.append(fem.dirichletbc(g, dofs, self.W.sub(0)))
            elif isinstance(b, Wall) and b.law != "strong":
                self._weak_walls.append(b)
                self._wall_tags.append(b.tag)
            elif isinstance(b, Wall):
                g = fem.Function(self.V)
                self._bc_updates.append(lambda g=g: g.interpolate(self.mesh_velocity))
                dofs = fem.locate_dofs_topological((self.W.sub(0), self.V), fdim,
                                                   self._facets(b.tag))
                self._bcs.append(fem.dirichletbc(g, dofs, self.W.sub(0)))
                self._wall_tags.append(b.tag)
            elif isinstance(b, Slip):
                if not 0 <= b.component < self.gdim:
                    raise ParameterError("Slip.component", b.component, f"0..{self.gdim - 1}")
                Vi, _ = self.W.sub(0).sub(b.component).collapse()
                g = fem.Function(Vi)
                dofs = fem.locate_dofs_topological((self.W.sub(0).sub(b.component), Vi), fdim,
                                                   self._facets(b.tag))
                self._bcs.append(fem.dirichletbc(g, dofs, self.W.sub(0).sub(b.component)))
            elif isinstance(b, Outlet):
                self._outlet_tags.append(b.tag)
            elif isinstance(b, Farfield):
                self._outlet_tags.append(b.tag)
                g = fem.Function(self.V)
                self._bc_updates.append(lambda g=g, b=b: g.interpolate(b.velocity))
                facets = self._facets(b.tag)
                dofs = fem.locate_dofs_topological((self.W.sub(0), self.V), fdim, facets)
                self._farfield = (b, g, dofs)
                self._farfield_index = len(self._bcs)
                self._bcs.append(self._farfield_bc())
            elif isinstance(b, Traction):
                self._traction.append(b)
            else:
                raise ParameterError("boundaries", type(b).__name__,
                                     "Inlet, Wall, Slip, Outlet, Farfield, Traction")
        self.update_boundary_values()

    def _farfield_bc(self):
        """Dirichlet on the farfield dofs where the freestream enters (u . x_outward < 0)."""
        b, g, (dofs_W, dofs_V) = self._farfield
        # dofs of a blocked (vector) space are unrolled: node = dof // block size
        x = self.V.tabulate_dof_coordinates()[dofs_V // self.V.dofmap.index_map_bs, : self.gdim]
        u = b.velocity(x.T).T
        # the farfield is centred on the body: the outward normal is parallel to x - centre
        inflow = farfield_dirichlet_mask(u, x - self._farfield_centre())
        return fem.dirichletbc(g, [dofs_W[inflow], dofs_V[inflow]], self.W.sub(0))

    def _farfield_centre(self):
        """Centre of the farfield's bounding box (the farfield is a circle about the body)."""
        b = self._farfield[0]
        x = self.mesh.geometry.x[:, : self.gdim]
        facets = self._facets(b.tag)
        nodes = dolfinx.mesh.entities_to_geometry(self.mesh, self.mesh.topology.dim - 1, facets)
        local = x[nodes.ravel()]
        lo_local = local.min(axis=0) if len(local) else np.full(self.gdim, np.inf)
        hi_local = local.max(axis=0) if len(local) else np.full(self.gdim, -np.inf)
        lo, hi = np.empty(self.gdim), np.empty(self.gdim)
        self.mesh.comm.Allreduce(lo_local, lo, op=MPI.MIN)
        self.mesh.comm.Allreduce(hi_local, hi, op=MPI.MAX)
        return 0.5 * (lo + hi)

    def refresh_farfield(self):
        """Re-split the farfield into Dirichlet and outflow parts for a new freestream.

        Call it after the freestream direction changed (a new angle of attack); it also
        re-evaluates all prescribed values.
        """
        if hasattr(self, "_farfield"):
            self._bcs[self._farfield_index] = self._farfield_bc()
        self.update_boundary_values()
        if self.turbulence is not None:
            self.turbulence.refresh_inflow(self)

    def update_boundary_values(self):
        """Re-evaluate all prescribed velocities (after a change of inflow or mesh motion)."""
        for update in self._bc_updates:
            update()

    def _build_forms(self):
        s, mesh = self.settings, self.mesh
        u, p = ufl.split(self.w)
        v, q = ufl.TestFunctions(self.W)
        u_n, _ = ufl.split(self.w_n)
        u_nn, _ = ufl.split(self.w_nn)
        a0, a1, a2 = self._a
        nu_e = self.nu + (self.nu_t if self.nu_t is not None else 0.0)
        c = u - self.mesh_velocity
        f = self._body_force if self._body_force is not None else ufl.zero(self.gdim)

        def eps(a):
            return ufl.sym(ufl.grad(a))

        K = ufl.JacobianInverse(mesh)
        G = 4.0 * K.T * K
        self._G = G

        def tau_m(conv, unsteady):
            t = ufl.dot(conv, G * conv) + s.C_I * nu_e**2 * ufl.inner(G, G)
            if unsteady:
                t = t + 4.0 * self._tau_inv_dt**2
            return 1.0 / ufl.sqrt(t)

        # pseudo time step CFL * tau_M(u^n) (steady) or the physical step (unsteady)
        c_n = u_n - self.mesh_velocity
        inv_dt = self._inv_dt + self._inv_cfl / tau_m(c_n, unsteady=False)
        dudt = (a0 * u - a1 * u_n - a2 * u_nn) * inv_dt
        qdeg = s.quadrature_degree or 2 * s.degree + 1
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": qdeg})
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=self.facet_tags,
                         metadata={"quadrature_degree": qdeg})
        n = ufl.FacetNormal(mesh)
        F = (ufl.inner(dudt + ufl.grad(u) * c - f, v) + 2 * nu_e * ufl.inner(eps(u), eps(v))
             - p * ufl.div(v) + q * ufl.div(u)) * dx
        tauM = tau_m(c_n if s.lag_tau else c, unsteady=True)
        if s.supg:
            r_m = dudt + ufl.grad(u) * c + ufl.grad(p) - f
            if s.degree > 1:  # P1: no second derivatives (and grad nu_t, whose sqrt(S) is
                r_m = r_m - ufl.div(2 * nu_e * eps(u))  # not differentiable at S = 0)
            test = ufl.grad(v) * c
            if s.degree == 1:  # PSPG
                test = test + ufl.grad(q)
            F += tauM * ufl.inner(r_m, test) * dx
        if s.grad_div > 0:
            tauC = s.grad_div / (tauM * ufl.tr(G))
            F += tauC * ufl.div(u) * ufl.div(v) * dx
        if s.backflow_beta > 0:
            for tag in self._outlet_tags:
                cn = ufl.dot(c, n)
                F -= 0.5 * s.backflow_beta * 0.5 * (cn - abs(cn)) * ufl.inner(u, v) * ds(tag)
        for t in self._traction:
            F -= ufl.inner(t.value, v) * ds(t.tag)
        # forces are reactions of the equations without the weak walls' flux terms (their
        # adjoint-consistency term stays: it is no force on the wall, see forces())
        F_reaction = F
        for wall in self._weak_walls:
            F += self._weak_wall_terms(wall, u, p, v, q, c, nu_e, n, ds(wall.tag))
            F_reaction += self._weak_wall_adjoint(wall, u, v, q, nu_e, n, ds(wall.tag))
        self._F_ufl = F
        self.F = fem.form(F)
        self.F_reaction = fem.form(F_reaction) if self._weak_walls else self.F
        J = ufl.derivative(F, self.w)
        for term in self._wall_jacobian:
            J += term
        self.J = fem.form(J)
        # pressure force on walls (for the pressure/viscous split of the reaction force)
        self._ds = ds
        self._n = n

    def _weak_wall_terms(self, wall, u, p, v, q, c, nu_e, n, ds):
        r"""Weak no-slip on a wall moving with the mesh (g = w), Bazilevs & Hughes (2007).

        .. math::
            -\int (2\nu_e\varepsilon(u)n - pn)\cdot v
            - \int (2\nu_e\varepsilon(v)n + qn)\cdot(u - g)
            - \int \min(c\cdot n, 0)(u - g)\cdot v
            + \int \tau_t (u - g)_t\cdot v + \tau_n ((u - g)\cdot n)(v\cdot n),

        with :math:`\tau_n = C_b\nu_e/h_n`, :math:`h_n = 1/|K n|` the cell size normal to
        the wall, and :math:`\tau_t` as :attr:`Wall.law` says. With :attr:`Wall.inflow`
        "normal" the inflow term keeps only :math:`((u - g)\cdot n)(v\cdot n)`: the P1 slip
        of a faceted curved wall crosses its facets (:meth:`wall_inflow_force`), and the
        full term is then a drag :math:`|c\cdot n|\,(u - g)_t` on the near-wall flow, first
        order in h, that on the coarse glider was five times the wall law's shear.

        On a Spalding wall the two consistency terms carry the molecular :math:`\nu` instead
        of :math:`\nu_e`: the wall law's :math:`\tau_t (u - g)_t = u_*^2` is the whole
        turbulent wall stress (a Robin condition), and with the eddy viscosity of the first
        cell (about :math:`\kappa u_* y` under the RANS wall function,
        :meth:`fsi.fluid.sst.KOmegaSST.wall_function`) the symmetric :math:`\nu_e` terms
        outweighed the penalty: the SST flat plate on a y+ 50 mesh diverged within 5 pseudo
        steps, and converged with :math:`\nu` in 49 (measured with version 0.3.0's k wall
        value).

        The Spalding penalty :math:`\tau_t(|u - g|_t)` is a cell constant evaluated at the
        facet midpoint before each residual; the Jacobian adds its slope,
        :math:`\int \tau_t'/|u-g|_t\,((u-g)_t\cdot\delta u)((u-g)_t\cdot v)`, so that the
        law is solved by Newton rather than by a fixed-point iteration whose factor, where
        the law dominates, is :math:`-d\ln\tau_t/d\ln|u_t|` (-0.3 to -0.7 from y+ 11 to
        65, :mod:`fsi.fluid.wallfunction`).
        """
        g = self.mesh_velocity
        eps = ufl.sym
        du = u - g
        K = ufl.JacobianInverse(self.mesh)
        h_n = 1.0 / ufl.sqrt(ufl.dot(K * n, K * n))
        tau_n = WALL_PENALTY_CB * nu_e / h_n
        if wall.law == "nitsche":
            tau_t = tau_n
        else:
            if self._wall_tau is None:
                DG0 = fem.functionspace(self.mesh, ("DG", 0))
                self._wall_tau = fem.Function(DG0, name="wall_penalty")
                self._wall_dtau = fem.Function(DG0, name="wall_penalty_slope")
            tau_t = self._wall_tau
            du_trial = ufl.split(ufl.TrialFunction(self.W))[0]
            du_t = du - ufl.dot(du, n) * n
            self._wall_jacobian.append(self._wall_dtau * ufl.dot(du_t, du_trial)
                                       * ufl.dot(du_t, v) * ds)
        du_n = ufl.dot(du, n)
        nu_c = self._wall_nu(wall, nu_e)
        return (-ufl.dot(2 * nu_c * eps(ufl.grad(u)) * n - p * n, v)
                + ufl.dot(_wall_inflow_stress(wall.inflow, c, du, n), v)
                + tau_t * ufl.dot(du - du_n * n, v) + tau_n * du_n * ufl.dot(v, n)) * ds \
            + self._weak_wall_adjoint(wall, u, v, q, nu_e, n, ds)

    def _wall_nu(self, wall, nu_e):
        """The viscosity of a weak wall's consistency terms (:meth:`_weak_wall_terms`)."""
        return self.nu if wall.law == "spalding" else nu_e

    def _weak_wall_adjoint(self, wall, u, v, q, nu_e, n, ds):
        r"""The weak wall's adjoint-consistency term (the second line of :meth:`_weak_wall_terms`).

        :math:`-\int (2\nu\varepsilon(v)n + qn)\cdot(u - g)` tests the slip with the
        gradients of the test functions, so it acts on the wall nodes and on the first
        interior nodes with equal and opposite forces (the gradients of the hat functions of
        a cell sum to zero): it moves momentum within the fluid and exerts none on the wall
        (:meth:`forces`).
        """
        nu_c = self._wall_nu(wall, nu_e)
        return -ufl.dot(2 * nu_c * ufl.sym(ufl.grad(v)) * n + q * n, u - self.mesh_velocity) * ds

    def _wall_law_data(self):
        """Per wall facet of the Spalding walls: facet, cell, midpoint, outward normal, h_n.

        Built once: the mesh of a weak-wall flow must not move enough to change them much.
        """
        if self._wall_facets is not None:
            return self._wall_facets
        tdim = self.mesh.topology.dim
        tags = tuple(w.tag for w in self._weak_walls if w.law == "spalding")
        facets = self._facets(tags)
        self.mesh.topology.create_connectivity(tdim - 1, tdim)
        f2c = self.mesh.topology.connectivity(tdim - 1, tdim)
        cells = np.array([f2c.links(f)[0] for f in facets], dtype=np.int32)
        x = self.mesh.geometry.x[:, : self.gdim]
        fnodes = dolfinx.mesh.entities_to_geometry(self.mesh, tdim - 1, facets)[:, : self.gdim]
        cnodes = dolfinx.mesh.entities_to_geometry(self.mesh, tdim, cells)[:, : tdim + 1]
        xf, xc = x[fnodes], x[cnodes]
        mid = xf.mean(axis=1)
        if self.gdim == 2:
            t = xf[:, 1] - xf[:, 0]
            normal = np.column_stack([t[:, 1], -t[:, 0]])
        else:
            normal = np.cross(xf[:, 1] - xf[:, 0], xf[:, 2] - xf[:, 0])
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        outward = np.sign(np.einsum("ij,ij->i", mid - xc.mean(axis=1), normal))
        normal *= outward[:, None]
        J = np.transpose(xc[:, 1:] - xc[:, :1], (0, 2, 1))  # columns: edge vectors
        Kn = np.linalg.solve(J, normal[..., None])[..., 0]  # K n with K = J^-1
        h_n = 1.0 / np.linalg.norm(Kn, axis=1)
        self._wall_facets = (facets.astype(np.int32), cells, mid, normal, h_n)
        return self._wall_facets

    def wall_friction(self) -> dict:
        """Spalding's law on every Spalding-wall facet at the current velocity.

        Returns a dict of per-facet arrays: ``facets``, ``cells``, ``midpoints``, the law's
        distance ``y`` [m] (h_n / C_b, or h_n with a RANS model: ``WALL_LAW_DIVISOR_RANS``),
        the slip speed ``slip`` = |u - w|_t [m/s] at the facet midpoint and the friction
        velocity ``u_star`` [m/s] (tau_w = u_star^2).
        """
        from fsi.fluid.wallfunction import friction_velocity

        facets, cells, mid, normal, h_n = self._wall_law_data()
        pad = np.zeros((len(mid), 3))
        pad[:, : self.gdim] = mid
        if self._u_wall is None:  # on every rank: making a Function is collective
            self._u_wall = fem.Function(self.V)
        u = self.velocity(out=self._u_wall)
        if len(cells):
            du = (u.eval(pad, cells) - self.mesh_velocity.eval(pad, cells)) \
                .reshape(len(cells), self.gdim)
        else:
            du = np.zeros((0, self.gdim))
        du_t = du - np.einsum("ij,ij->i", du, normal)[:, None] * normal
        slip = np.linalg.norm(du_t, axis=1)
        y = h_n / (WALL_LAW_DIVISOR_RANS if self.turbulence is not None else WALL_PENALTY_CB)
        return {"facets": facets, "cells": cells, "midpoints": mid, "y": y, "slip": slip,
                "u_star": friction_velocity(slip, y, self.nu)}

    def update_wall_law(self):
        """Re-evaluate the Spalding penalty u_*^2/|u_t| and its slope from the current slip."""
        if self._wall_tau is None:
            return
        from fsi.fluid.wallfunction import wall_penalty, wall_penalty_log_slope

        wf = self.wall_friction()
        slip, u_star = wf["slip"], wf["u_star"]
        tau = wall_penalty(slip, wf["y"], self.nu, u_star)
        u_plus = np.where(u_star > 0, slip / np.maximum(u_star, 1e-300), 0.0)
        # d tau / d|u_t| / |u_t| = tau * (d ln tau / d ln |u_t|) / |u_t|^2
        dtau = np.zeros_like(slip)
        moving = slip > 1e-150  # (slip^2 stays a normal float)
        dtau[moving] = tau[moving] * wall_penalty_log_slope(u_plus[moving]) / slip[moving] ** 2
        # a cell with several wall facets gets their mean (independent of the numbering)
        dofs = self._wall_tau.function_space.dofmap.list[wf["cells"], 0]
        count = np.zeros(len(self._wall_tau.x.array))
        np.add.at(count, dofs, 1.0)
        hit = count > 0
        for target, value in ((self._wall_tau, tau), (self._wall_dtau, dtau)):
            total = np.zeros(len(target.x.array))
            np.add.at(total, dofs, value)
            target.x.array[hit] = total[hit] / count[hit]
            target.x.scatter_forward()
        self.wall_y_plus = wf["y"] * wf["u_star"] / self.nu

    def wall_y_plus_summary(self) -> dict:
        """Median and largest y+ of the wall law over all ranks' Spalding-wall facets.

        Empty where there are none, or where the flow is not finite.
        """
        y_plus = np.concatenate(self.mesh.comm.allgather(self.wall_y_plus))
        if not len(y_plus) or not np.all(np.isfinite(y_plus)):
            return {}
        return {"median": float(np.median(y_plus)), "max": float(y_plus.max())}

    def _setup_linear_solver(self, prefix):
        self.A = fem_petsc.create_matrix(self.J)
        self.b = fem_petsc.create_vector(self.W)
        self._b_raw = fem_petsc.create_vector(self.W)
        self._force_cache = {}
        self.dw = fem_petsc.create_vector(self.W)
        ksp = PETSc.KSP().create(self.mesh.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(self.A)
        pc = ksp.getPC()
        s = self.settings
        if s.linear_solver == "ilu":
            pc.setType("asm")  # PETSc's default blocks: one per rank, ILU(0) in each
        else:
            pc.setType("lu")
            pc.setFactorSolverType("mumps")
        if s.linear_solver == "ilu" or (s.jacobian_lag > 1 and s.lagged_step == "krylov"):
            ksp.setType("gmres")
            ksp.setGMRESRestart(min(s.krylov_max_it, 100))
            ksp.setTolerances(rtol=s.krylov_rtol, atol=0.0, max_it=s.krylov_max_it)
            reproducible_gmres(ksp)
        else:
            ksp.setType("preonly")
        ksp.setFromOptions()
        self.ksp = ksp
        self._configure_factor()

    def _configure_factor(self) -> None:
        """MUMPS options of the flow's LU that the settings choose (again after a reset)."""
        if self.settings.lu_out_of_core:  # LU only (FlowSettings refuses it with ILU)
            pc = self.ksp.getPC()
            pc.setFactorSetUpSolverType()
            pc.getFactorMatrix().setMumpsIcntl(22, 1)

    # -- nonlinear iteration --------------------------------------------------------------

    def _residual(self) -> float:
        """Assemble the residual (Dirichlet rows: u - g) into ``self.b``; return its norm."""
        self.update_wall_law()
        x = self.w.x.petsc_vec
        with self.b.localForm() as b_local:
            b_local.set(0.0)
        fem_petsc.assemble_vector(self.b, self.F)
        fem_petsc.apply_lifting(self.b, [self.J], bcs=[self._bcs], x0=[x], alpha=-1.0)
        self.b.ghostUpdate(PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(self.b, self._bcs, x0=x, alpha=-1.0)
        return self.b.norm()

    def _newton_update(self, relax: float = 1.0, factorise: bool = True):
        """One Newton correction from the residual in ``self.b``; True if it factorised.

        ``factorise`` False: the last factorisation is reused, with the last Jacobian (a
        chord step) or, with ``lagged_step = "krylov"``, as GMRES preconditioner of the
        current one.
        """
        krylov = self.ksp.getType() != "preonly"
        if factorise or krylov:
            self.A.zeroEntries()
            fem_petsc.assemble_matrix(self.A, self.J, bcs=self._bcs, diag=1.0)
            self.A.assemble()
        pc = self.ksp.getPC()
        pc.setReusePreconditioner(not factorise)
        reason = self._linear_solve()
        if reason < 0 and not factorise:  # the old factorisation is too far off: a new one
            pc.setReusePreconditioner(False)
            reason = self._linear_solve()
            factorise = True
        if reason < 0:
            # a KSP whose factorisation failed keeps failing (see reset_factorisations): the
            # caller that goes on from a saved state gets a fresh solver
            self.reset_factorisations()
            raise ConvergenceError(f"flow: linear solve failed (KSP reason {reason})")
        self.w.x.petsc_vec.axpy(-relax, self.dw)
        self.w.x.scatter_forward()
        return factorise

    def _linear_solve(self) -> int:
        """Solve A dw = b; return the KSP's converged reason (< 0: failed).

        A PETSc error (MUMPS failing on a solve after a failed factorisation) is a failure.
        """
        try:
            self.ksp.solve(self.b, self.dw)
        except PETSc.Error:
            return int(PETSc.KSP.ConvergedReason.DIVERGED_PC_FAILED)
        return self.ksp.getConvergedReason()

    def start_uniform(self, velocity) -> None:
        """The cold start: uniform ``velocity`` (one value per component), zero pressure.

        Also fresh LU solvers and the turbulence model (if any) back at its start.
        """
        w = self.w.x.array
        w[:] = 0.0
        for c, value in enumerate(velocity):
            w[self._V_to_W[c::self.gdim]] = value
        self.w.x.scatter_forward()
        self.reset_factorisations()
        if self.turbulence is not None:
            self.turbulence.restart()

    def reset_factorisations(self) -> None:
        """Forget the LU factorisations (of the flow and the turbulence model).

        After a failed factorisation PETSc's MUMPS keeps failing on the same KSP, also for a
        good matrix (measured on a 4 x 4 matrix with a zero pivot): a restart after a
        divergence must start from a reset solver.
        """
        self.ksp.reset()
        self.ksp.setOperators(self.A)
        self._configure_factor()
        if self.turbulence is not None:
            self.turbulence.reset_factorisations()

    def destroy(self) -> None:
        """Free the PETSc matrices, vectors and LU factors now (collective).

        The flow cannot be solved afterwards; its mesh and fields stay readable.

        Under MPI, petsc4py does not destroy a parallel object that Python's garbage collector
        frees: it queues it until a collective ``PETSc.garbage_cleanup`` on its communicator.
        A glider polar that dropped one 3D flow per angle grew by about 1.4 GB per angle
        (coarse preset, 2 ranks) until it was killed at 21.5 GB; dolfinx recommends calling
        ``destroy()`` on the PETSc objects one creates.
        """
        for obj in (self.ksp, self.A, self.b, self._b_raw, self.dw):
            obj.destroy()
        self._force_cache = {}
        if self.turbulence is not None:
            self.turbulence.destroy()

    def _check_finite(self, value, where):
        if not np.isfinite(value):
            raise ConvergenceError(f"flow: residual is not finite at {where}")

    def solve_steady(self, monitor: Callable[[], float | np.ndarray] | None = None,
                     monitor_tol: float | None = None,
                     after_step: Callable[[int, float], None] | None = None) -> StepReport:
        """Steady state by pseudo-transient Newton (with the RANS model if there is one).

        Converged when the residual fell by ``steady_rtol`` (or below ``steady_atol``) and
        the turbulence model reports convergence, or, if ``monitor`` and ``monitor_tol`` are
        given, when the monitored quantity (e.g. the lift coefficient; an array: every
        component) changed by less than ``monitor_tol`` over the last ``MONITOR_WINDOW`` (10)
        iterations. (With 3 iterations
        of 1e-4 each, SST airfoil runs stopped with CL still drifting by 1e-2.)

        ``after_step(it, cfl)``, if given, is called (on every rank) after each pseudo step
        ``it`` has updated the state, with the CFL number of the step to come: e.g. to save
        a checkpoint of a long solve.

        The state with the lowest residual on the way is kept as :attr:`lowest_state`
        (residual, :meth:`snapshot`), for a continuation of a solve that stopped elsewhere.

        Raises:
            ConvergenceError: on a non-finite residual; the state before the failing step is
                restored. Not reaching the tolerance is reported (``converged = False``), not
                raised.
        """
        s = self.settings
        t0 = time.perf_counter()
        self._set_time_scheme(steady=True)
        cfl = s.cfl_initial
        r0 = None
        history = []
        saved = self.snapshot()
        lagged = 0  # steps since the last factorisation
        rejected, monitor_from_cfl = 0, 0.0
        for it in range(1, s.steady_max_it + 1):
            self.w_n.x.array[:] = self.w.x.array
            self._inv_cfl.value = 0.0 if math.isinf(cfl) else 1.0 / cfl
            r = self._residual()
            lowest = min((h["residual"] for h in history), default=math.inf)
            if s.reject_rise and rejected < MAX_REJECTIONS and np.isfinite(lowest) and \
                    history[-1]["cfl"] > s.cfl_initial and \
                    not (r <= s.reject_rise * lowest):  # also a non-finite residual
                # a step at the smallest CFL number is kept: retaking it would give it again
                rejected += 1
                before = history.pop()  # the state before the step: retaken, logged once
                cfl = max(before["cfl"] / 4.0, s.cfl_initial)
                log.info("flow pseudo step %d rejected: |R| = %.3e, %.3g times the lowest; "
                         "again from the step before with CFL %.3g (was %.3g)", it, r,
                         r / lowest, cfl, before["cfl"])
                self.restore(saved)
                self._inv_cfl.value = 1.0 / cfl
                r = self._residual()
                lagged = s.jacobian_lag  # the next step factorises
                # small steps change the monitored values little: they must not count as
                # converged before the CFL number is back where the rejected step failed
                monitor_from_cfl = before["cfl"]
            try:
                self._check_finite(r, f"pseudo step {it}")
                if r0 is not None and s.divergence_factor > 0 and \
                        r > s.divergence_factor * r0:
                    raise ConvergenceError(f"flow: the residual grew from {r0:.3e} to "
                                           f"{r:.3e} (diverging) at pseudo step {it}")
            except ConvergenceError:
                self.restore(saved)
                raise
            # the residual of the steady equations (pseudo term vanishes at u = u^n)
            r0 = r if r0 is None else r0
            state = self.snapshot()  # at r: the lowest so far, and the one before the update
            if it == 1 or r < self.lowest_state[0]:
                self.lowest_state = (r, state)
            turb = ""
            if self.turbulence is not None:
                turb = self.turbulence.residual_summary()
            value = monitor() if monitor is not None else None
            history.append({"iteration": it, "residual": r, "cfl": cfl,
                            **({"monitor": value} if value is not None else {})})
            log.log(logging.INFO if it % PROGRESS_EVERY == 0 else logging.DEBUG,
                    "flow pseudo step %d: |R| = %.3e (rel %.2e), CFL %.3g %s%s", it, r,
                    r / r0 if r0 > 0 else 0.0, cfl, turb,
                    f" monitor {np.round(value, 6)}" if value is not None else "")
            converged = (r <= s.steady_rtol * r0 or r <= s.steady_atol)
            if self.turbulence is not None:
                converged = converged and self.turbulence.converged()
            developing = self.turbulence is not None and self.turbulence.frozen()
            if monitor_tol is not None and len(history) > MONITOR_WINDOW and not developing \
                    and cfl >= monitor_from_cfl:
                last = [h["monitor"] for h in history[-MONITOR_WINDOW - 1:]]
                change = np.abs(np.asarray(last[-1]) - np.asarray(last[0]))
                converged = converged or bool(np.all(change < monitor_tol))
            if converged and it > 1:
                break
            saved = state
            fresh = it == 1 or lagged + 1 >= s.jacobian_lag
            try:
                lagged = 0 if self._newton_update(factorise=fresh) else lagged + 1
                if self.turbulence is not None:
                    self.turbulence.step(self, cfl)
            except ConvergenceError as exc:
                self.restore(saved)
                if not (s.reject_rise and rejected < MAX_REJECTIONS and cfl > s.cfl_initial):
                    raise ConvergenceError(f"{exc} at pseudo step {it}") from exc
                rejected += 1
                history.pop()  # this state again, at the next step
                monitor_from_cfl, cfl = cfl, max(cfl / 4.0, s.cfl_initial)
                lagged = s.jacobian_lag
                log.info("flow pseudo step %d rejected: %s; again with CFL %.3g (was %.3g)",
                         it, exc, cfl, monitor_from_cfl)
                continue
            cfl = min(cfl * s.cfl_growth, s.cfl_max)
            if after_step is not None:
                after_step(it, cfl)
        else:
            converged = False
        wall = time.perf_counter() - t0
        log.info("flow steady: %s after %d iterations, |R| = %.3e (%.1f s%s)",
                 "converged" if converged else "NOT converged", it, r, wall,
                 f", {rejected} steps rejected" if rejected else "")
        return StepReport(converged, it, r, wall, history)

    def _set_time_scheme(self, steady: bool, dt: float = 0.0, bdf2: bool = False):
        if steady:
            coeffs, self._inv_dt.value = (1.0, 1.0, 0.0), 0.0
            self._tau_inv_dt.value = 0.0
        else:
            coeffs = (1.5, 2.0, -0.5) if bdf2 else (1.0, 1.0, 0.0)
            self._inv_dt.value = 1.0 / dt
            self._tau_inv_dt.value = 1.0 / dt if self.settings.tau_time_term else 0.0
            self._inv_cfl.value = 0.0
        for c, v in zip(self._a, coeffs, strict=True):
            c.value = v

    def advance(self, dt: float) -> StepReport:
        """One time step of length ``dt`` [s] (BDF2 after the first step, which is BDF1).

        The boundary values are re-evaluated at the new time first if they are time
        dependent: update the callables and call :meth:`update_boundary_values` before.

        With a RANS model (unsteady RANS) each Newton iteration of the flow is followed by
        iterations of k and W in the same time scheme (:meth:`RANSSolver.step_in_time`, 3 at
        the held flow by default); the step has converged when the flow's residual fell by
        ``newton_rtol`` and the first of those k, W iterations changed them by less than the
        model's ``step_rtol``: the segregated iteration then solves the implicit BDF
        equations of all fields together. The flow's residual stops falling at what the
        k, W iterations leave (about 1e-8 on
        the NACA 0016 section at Re 9.2e4, from 1e-2 to 1e-4 at the start of a step, and
        once at 1.2e-7 for 40 iterations): use ``newton_rtol`` about 1e-4, not the laminar
        default, ``newton_stol`` and ``newton_stall_rtol``.

        Raises:
            ConvergenceError: if Newton does not converge; the state is left at the last step.
        """
        if not dt > 0:
            raise ParameterError("dt", dt, "> 0 s")
        s, turbulence = self.settings, self.turbulence
        t0 = time.perf_counter()
        bdf2 = self._steps_taken > 0
        self._set_time_scheme(steady=False, dt=dt, bdf2=bdf2)
        if turbulence is not None:
            turbulence.set_time_step(dt, bdf2)
        saved = self.snapshot()
        history, change = [], np.inf  # change: ||dw|| / ||w|| of the last update
        flow_done = turbulence_done = False
        failure = ""
        for it in range(1, s.newton_max_it + 1):
            r = self._residual()
            history.append(r)
            log.debug("flow t = %.5g Newton %d: |R| = %.3e, |dw|/|w| %.2e%s", self.time + dt,
                      it, r, change,
                      "" if turbulence is None else " " + turbulence.residual_summary())
            if not np.isfinite(r):
                break
            flow_done = newton_step_converged(history, change, s)
            turbulence_done = turbulence is None or (it > 1 and turbulence.converged_in_step())
            if it > 1 and flow_done and turbulence_done:
                break
            try:
                self._newton_update()
                change = self.dw.norm() / max(self.w.x.petsc_vec.norm(), 1e-300)
                if turbulence is not None:
                    turbulence.step_in_time(self)
            except ConvergenceError as exc:  # a failed linear solve, k or W not finite
                flow_done, failure = False, f": {exc}"
                break
        converged = bool(np.isfinite(r) and flow_done and turbulence_done)
        if not converged:
            self.restore(saved)
            raise ConvergenceError(
                f"flow: Newton did not converge in the step to t = {self.time + dt:.6g} s "
                f"(|R| {history[0]:.3e} -> {history[-1]:.3e}"
                f"{'' if turbulence is None else ', ' + turbulence.residual_summary()})"
                f"{failure}; state kept at t = {self.time:.6g}")
        self.w_nn.x.array[:] = self.w_n.x.array
        self.w_n.x.array[:] = self.w.x.array
        if turbulence is not None:
            turbulence.end_time_step()
        self.time += dt
        self._steps_taken += 1
        return StepReport(True, it, r, time.perf_counter() - t0, history)

    def start_unsteady(self):
        """Use the current state as the initial condition of a time integration."""
        self.w_n.x.array[:] = self.w.x.array
        self.w_nn.x.array[:] = self.w.x.array
        self._steps_taken = 0
        if self.turbulence is not None:
            self.turbulence.start_time_integration()

    # -- output ---------------------------------------------------------------------------

    def velocity(self, out: fem.Function | None = None) -> fem.Function:
        """The velocity as a Function of the (collapsed) velocity space.

        A new Function, or ``out`` (a Function of ``self.V``) overwritten and returned.
        """
        u = fem.Function(self.V, name="velocity") if out is None else out
        u.x.array[:] = self.w.x.array[self._V_to_W]
        return u

    def pressure(self) -> fem.Function:
        """The kinematic pressure p / rho as a Function of the pressure space."""
        p = fem.Function(self.Q, name="pressure")
        p.x.array[:] = self.w.x.array[self._Q_to_W]
        return p

    def num_dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs

    def forces(self, tag: int, moment_point=(0.0, 0.0), rho: float = 1.0) -> dict:
        r"""Force and moment the fluid exerts on the boundary ``tag`` (per unit span in 2D).

        The total force is the reaction of the discrete momentum equation at the velocity
        dofs of the boundary (consistent, accurate on boundary-layer meshes); its pressure part
        is the surface integral of -p n, the viscous part the difference. The moment is about
        ``moment_point``, positive counter-clockwise (nose-up for a wing in +x flow).

        On a weak wall the reaction is that of the equations without the wall's flux terms,
        which at a converged state is the wall's Nitsche flux tested with the wall nodes'
        hat functions :math:`\phi`: the traction terms
        :math:`\int (-(2\nu\varepsilon(u) - pI)n + \tau(u - g) + \ldots)\cdot\phi`,
        which need only :math:`\phi = 1` on the wall, and sum to the flux of Bazilevs &
        Hughes (2007) that conserves momentum with a constant test function. The
        adjoint-consistency term :math:`-\int 2\nu\varepsilon(\phi)n\cdot(u - g)` is
        not counted: it pairs a force on the wall nodes with an opposite one on the first
        interior nodes and vanishes for a constant test function, and with a wall
        function's slip (u - g of the order of U) its wall-node half is not small:
        :math:`-\nu|u_t|/h_n = -(u^+/y^+)\,u_*^2` per area. Counting it (before version
        0.6.0) took 0.0017 (27 % of the law's shear) off TMR's NACA 0012 at y+ 50 and
        0.0032-0.0037 (6-15 %) off the coarse rigid glider's C_D (README, "The wall's force
        is its flux").

        Returns:
            dict with Fx, Fy, Mz (total), Fx_pressure, Fy_pressure, Mz_pressure [N/m for
            rho in kg/m^3].
        """
        dofs, pressure_forms, point = self._force_data(tag)
        point.value[:] = np.asarray(moment_point, dtype=float)[: self.gdim]
        self._residual_raw()
        b = self._b_raw.array_r
        F = np.zeros(self.gdim)
        M = 0.0
        for i, (Vi, dW, dV) in enumerate(dofs):
            react = -b[dW]
            F[i] = react.sum()
            if self.gdim == 2:  # Mz = sum (x - x0) Fy - (y - y0) Fx
                r = Vi.tabulate_dof_coordinates()[dV, :2] - point.value
                M += np.sum(r[:, 0] * react) if i == 1 else -np.sum(r[:, 1] * react)
        comm = self.mesh.comm
        F = comm.allreduce(F, op=MPI.SUM) * rho
        M = comm.allreduce(M, op=MPI.SUM) * rho
        Fp = [rho * comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) for f in pressure_forms]
        return {"Fx": F[0], "Fy": F[1], "Mz": M, "Fx_pressure": Fp[0], "Fy_pressure": Fp[1],
                "Mz_pressure": Fp[2] if self.gdim == 2 else 0.0}

    def pressure_force(self, tag, rho: float = 1.0) -> np.ndarray:
        """The pressure part -int p n of the force on the boundary ``tag`` (or a tuple of tags).

        Returns (gdim,) [N/m in 2D, N in 3D for rho in kg/m^3].
        """
        _, forms, _ = self._force_data(tag)
        comm = self.mesh.comm
        return np.array([rho * comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM)
                         for f in forms[: self.gdim]])

    def wall_inflow_force(self, tags, rho: float = 1.0) -> np.ndarray:
        r"""The momentum that flows into the weak walls ``tags``, a part of their reaction.

        A weak wall lets the discrete velocity cross it: the slip of a P1 velocity at a node
        cannot be tangent to all the flat facets around it, so the facets of a curved wall
        see :math:`u\cdot n \neq 0` of the order of the slip times the angle between them
        (first order in h). The inflow term of the weak wall (:meth:`_weak_wall_terms`)
        carries the momentum of what flows in, and the reaction force includes it:

        .. math::
            F_{in} = \rho\int_\Gamma \max(-c\cdot n, 0)\,a\,ds,\qquad c = u - w,

        with :math:`a = u - w`, or its normal part :math:`(c\cdot n)\,n` on a wall whose
        ``inflow`` is "normal" (there the leak has no tangential part: no drag on a wing).

        The exact flow does not cross the wall, so this part of the force is a discretisation
        error that vanishes as the mesh is refined; ``reaction - F_in`` is the force of the
        wall's traction (pressure, viscous and wall-law terms) alone.

        Returns:
            (gdim,) [N/m in 2D, N in 3D for rho in kg/m^3]; zeros on strong walls.
        """
        tags = tuple(int(t) for t in np.atleast_1d(tags))
        key = ("inflow", tags)
        if key not in self._force_cache:
            u, _ = ufl.split(self.w)
            du = u - self.mesh_velocity
            walls = [w for w in self._weak_walls if w.tag in tags]  # (zero on strong ones)
            stresses = [(_wall_inflow_stress(w.inflow, du, du, self._n), w.tag) for w in walls]
            self._force_cache[key] = [
                fem.form(sum(t[i] * self._ds(tag) for t, tag in stresses))
                for i in range(self.gdim)] if walls else []
        if not self._force_cache[key]:
            return np.zeros(self.gdim)
        comm = self.mesh.comm
        return np.array([rho * comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM)
                         for f in self._force_cache[key]])

    def reversed_flow(self, tags, direction, up) -> dict:
        r"""Area fractions of the walls ``tags`` where the near-wall flow runs backwards.

        The near-wall velocity :math:`\bar u` of a wall facet is :math:`u - w` at the centre
        of the cell the facet bounds, on strong and weak walls alike (on a weak wall the
        slip at the facet itself is no guide: with Nitsche's no-slip the cylinder below put
        the separation at 92 deg instead of 53). Its tangential part
        :math:`\bar u_t = \bar u - (\bar u\cdot n)n` runs backwards where
        :math:`\bar u_t\cdot e < 0`, with :math:`e` = ``direction`` (the freestream's). The
        walls are split by their outward normal :math:`m = -n` (``n``: the fluid's) into an
        upper side, :math:`m\cdot` ``up`` :math:`> 0`, and a lower one:

        .. math::
            f_\pm = \frac{\int_{\Gamma_\pm} H(-\bar u_t\cdot e)\,ds}{\int_{\Gamma_\pm} ds}.

        Between the stagnation line and the leading edge a lifting wing's near-wall flow runs
        forwards, attached: so at incidence the pressure side can have a small f of its own,
        while on the suction side f is the part of the surface under separated flow.

        Returns:
            {"upper": f_+, "lower": f_-} in [0, 1] (NaN for a side with no facets).
        """
        tags = tuple(int(t) for t in np.atleast_1d(tags))
        key = ("reversed", tags)
        if key not in self._force_cache:
            V0 = fem.functionspace(self.mesh, ("DG", 0, (self.gdim,)))
            cell = (fem.Function(V0), fem.Function(V0))  # u and w at the cell centres
            e = fem.Constant(self.mesh, np.zeros(self.gdim, dtype=PETSc.ScalarType))
            u = cell[0] - cell[1]
            u_t = u - ufl.dot(u, self._n) * self._n
            backwards = ufl.conditional(ufl.lt(ufl.dot(u_t, e), 0.0), 1.0, 0.0)
            self._force_cache[key] = (cell, e, self._side_fraction_forms(backwards, tags))
        cell, e, sides = self._force_cache[key]
        cell[0].interpolate(self.velocity())
        cell[1].interpolate(self.mesh_velocity)
        e.value[:] = np.asarray(direction, dtype=float)[: self.gdim]
        return self._side_fractions(sides, up)

    def turbulent_fraction(self, tags, up, ratio: float = 1.0) -> dict:
        r"""Area fractions of the walls ``tags`` under a turbulent boundary layer.

        A wall facet counts as turbulent where the eddy viscosity at its midpoint exceeds
        ``ratio`` times the molecular one, :math:`\nu_t > r\,\nu`; the sides are split as in
        :meth:`reversed_flow`. At the low Reynolds numbers of a small glider's wings k-omega
        SST leaves parts of the walls laminar (its near-wall :math:`\nu_t/\nu` of 1e-3 there
        against 10-300 downstream of its transition), so the fraction does not depend on
        ``ratio`` between those levels.

        Returns:
            {"upper": f_+, "lower": f_-} in [0, 1]; empty without a turbulence model.
        """
        if self.turbulence is None:
            return {}
        tags = tuple(int(t) for t in np.atleast_1d(tags))
        key = ("turbulent", tags)
        if key not in self._force_cache:
            r = fem.Constant(self.mesh, PETSc.ScalarType(ratio))
            turbulent = ufl.conditional(ufl.gt(self.turbulence.nu_t, r * self.nu), 1.0, 0.0)
            self._force_cache[key] = (r, self._side_fraction_forms(turbulent, tags))
        r, sides = self._force_cache[key]
        r.value = ratio
        return self._side_fractions(sides, up)

    def _side_fraction_forms(self, indicator, tags) -> tuple:
        """Forms of the area under ``indicator`` (0 or 1) and of all area of the walls ``tags``.

        One pair for each side of the direction ``e_up``, which :meth:`_side_fractions` sets.
        """
        e_up = fem.Constant(self.mesh, np.zeros(self.gdim, dtype=PETSc.ScalarType))
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.facet_tags,
                         metadata={"quadrature_degree": 1})
        forms = {}
        for name, sign in (("upper", 1.0), ("lower", -1.0)):
            on_side = ufl.conditional(ufl.gt(-sign * ufl.dot(self._n, e_up), 0.0), 1.0, 0.0)
            forms[name] = (fem.form(indicator * on_side * ds(tags)),
                           fem.form(on_side * ds(tags)))
        return e_up, forms

    def _side_fractions(self, sides, up) -> dict:
        e_up, forms = sides
        e_up.value[:] = np.asarray(up, dtype=float)[: self.gdim]
        comm = self.mesh.comm
        out = {}
        for name, (part, area) in forms.items():
            a = comm.allreduce(fem.assemble_scalar(area), op=MPI.SUM)
            b = comm.allreduce(fem.assemble_scalar(part), op=MPI.SUM)
            out[name] = b / a if a > 0 else float("nan")
        return out

    def wall_distribution(self, tags, direction=None) -> dict:
        r"""Pressure and wall shear stress at the midpoints of the wall facets ``tags``.

        With the body's outward normal :math:`m = -n` the fluid's traction on the wall is
        :math:`\sigma m = -p\,m + 2\nu\,\varepsilon(u)\,m` (kinematic), whose tangential part
        is the wall shear stress

        .. math::
            \tau_w = 2\nu\,\varepsilon(u)\,m - \big((2\nu\,\varepsilon(u)\,m)\cdot m\big)\,m,

        taken from the velocity gradient of the facet's cell (at the wall nu_t = 0). That
        is the shear of a resolved wall; a wall function's shear is modelled, not resolved,
        so ``spalding`` walls are refused. Given a ``direction`` e (the freestream's), the
        signed shear :math:`\tau_w\cdot t` along the unit tangent t of e's tangential part
        :math:`e - (e\cdot m)m` is negative where the near-wall flow runs against e.

        Returns:
            dict of arrays over the walls' facets (gathered on every rank, one row per
            facet): ``x`` (n, gdim) midpoints [m], ``m`` (n, gdim) unit outward normals,
            ``ds`` (n,) facet measures (midpoint rule) [m in 2D, m^2 in 3D], ``p`` (n,)
            kinematic pressure [m^2/s^2], ``tau`` (n, gdim) kinematic wall shear stress
            [m^2/s^2]; with ``direction`` also ``shear`` (n,) [m^2/s^2].
        """
        tags = tuple(int(t) for t in np.atleast_1d(tags))
        laws = {b.tag: b.law for b in self.boundaries if isinstance(b, Wall)}
        for t in tags:
            if laws.get(t) == "spalding":
                raise ParameterError("wall_distribution tags", t, "walls that are not "
                                     "wall-function (spalding) walls")
        key = ("distribution", tags)
        tdim = self.mesh.topology.dim
        if key not in self._force_cache:
            self.mesh.topology.create_connectivity(tdim - 1, tdim)
            self.mesh.topology.create_connectivity(tdim, tdim - 1)
            facets = self._facets(tags)
            entities = np.asarray(fem.compute_integration_domains(
                fem.IntegralType.exterior_facet, self.mesh.topology, facets)).reshape(-1, 2)
            u, p = ufl.split(self.w)
            m = -ufl.FacetNormal(self.mesh)
            traction = 2.0 * self.nu * ufl.sym(ufl.grad(u)) * m
            tau = traction - ufl.dot(traction, m) * m
            x = ufl.SpatialCoordinate(self.mesh)
            facet = basix.cell.subentity_types(self.mesh.basix_cell())[tdim - 1][0]
            X = basix.geometry(facet).mean(axis=0, keepdims=True)  # reference facet midpoint
            # the facet's measure by the midpoint rule (exact on straight facets; FFCx has no
            # FacetArea for curved ones): |det J_facet| times the reference facet's measure
            measure = basix.cell.volume(facet) * abs(
                ufl.geometry.FacetJacobianDeterminant(self.mesh))
            values = ufl.as_vector([*x, *m, p, *tau, measure])
            self._force_cache[key] = (entities, fem.Expression(values, X))
        entities, expr = self._force_cache[key]
        g = self.gdim
        # a rank may own no facet of the walls: its block is (0, 3 gdim + 2)
        v = expr.eval(self.mesh, entities).reshape(len(entities), 3 * g + 2)
        rows = np.vstack(self.mesh.comm.allgather(v))
        out = {"x": rows[:, :g], "m": rows[:, g:2 * g], "p": rows[:, 2 * g],
               "tau": rows[:, 2 * g + 1:3 * g + 1], "ds": rows[:, 3 * g + 1]}
        if direction is not None:
            e, m = np.asarray(direction, dtype=float)[:g], out["m"]
            t = e - (m @ e)[:, None] * m
            t /= np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
            out["shear"] = np.einsum("ij,ij->i", out["tau"], t)
        return out

    def wall_nodes(self, tags) -> tuple[np.ndarray, np.ndarray]:
        """Owned velocity nodes on the boundary ``tags`` (a tag or a tuple of tags).

        Returns:
            (current coordinates (n, gdim) [m], indices into the mixed
            state (n, gdim)), the node order of :meth:`nodal_forces`.
        """
        nodes, in_W = self._wall_node_data(tags)
        points = self.V.tabulate_dof_coordinates()[nodes, : self.gdim]
        return points, in_W

    def _wall_node_data(self, tags):
        """(owned velocity nodes, their indices in the mixed state) of ``tags``, built once."""
        key = ("nodes", tuple(np.atleast_1d(tags)))
        if key not in self._force_cache:
            fdim = self.mesh.topology.dim - 1
            bs = self.gdim
            nodes = fem.locate_dofs_topological(self.V, fdim, self._facets(key[1]))
            nodes = nodes[nodes < self.V.dofmap.index_map.size_local]
            in_W = self._V_to_W[(nodes[:, None] * bs + np.arange(bs)).ravel()]
            self._force_cache[key] = (nodes, in_W.reshape(-1, bs))
        return self._force_cache[key]

    def nodal_forces(self, tags, rho: float = 1.0) -> np.ndarray:
        """Force on each owned wall node of ``tags`` (:meth:`wall_nodes` order), (n, gdim) [N/m].

        The reaction of the discrete momentum equation: the consistent nodal forces whose sum is
        the force of :meth:`forces`.
        """
        _, in_W = self._wall_node_data(tags)
        return self.reactions(rho)[in_W]

    def reactions(self, rho: float = 1.0) -> np.ndarray:
        """-rho times the residual without boundary conditions at the owned mixed-state dofs.

        One assembly; at wall nodes these are the consistent nodal forces.
        """
        self._residual_raw()
        return -rho * self._b_raw.array_r

    def _force_data(self, tag: int):
        """Wall dofs and compiled pressure-force forms of a boundary tag, built once.

        The owned wall dofs of each velocity component, and the pressure-force and
        pressure-moment forms (the moment point a Constant). Forces are monitored every
        iteration of a polar: collapsing spaces, locating dofs and compiling forms there each
        time would dominate the monitor's cost.
        """
        if tag in self._force_cache:
            return self._force_cache[tag]
        fdim = self.mesh.topology.dim - 1
        facets = self._facets(tag)
        nown = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        dofs = []
        for i in range(self.gdim):
            Vi, _ = self.W.sub(0).sub(i).collapse()
            dW, dV = fem.locate_dofs_topological((self.W.sub(0).sub(i), Vi), fdim, facets)
            own = dW < nown
            dofs.append((Vi, dW[own], dV[own]))
        # pressure part: the fluid's outward normal n points into the body
        _, p = ufl.split(self.w)
        ds, n = self._ds(tag), self._n
        point = fem.Constant(self.mesh, np.zeros(self.gdim, dtype=PETSc.ScalarType))
        forms = [fem.form(p * n[i] * ds) for i in range(self.gdim)]
        if self.gdim == 2:
            r = ufl.SpatialCoordinate(self.mesh) - point
            forms.append(fem.form(p * (r[0] * n[1] - r[1] * n[0]) * ds))
        self._force_cache[tag] = (dofs, forms, point)
        return self._force_cache[tag]

    def _residual_raw(self):
        """Assemble the residual without boundary conditions (for reactions).

        It has its own vector: forces are monitored between Newton iterations and must not
        overwrite the Newton residual.
        """
        with self._b_raw.localForm() as b_local:
            b_local.set(0.0)
        fem_petsc.assemble_vector(self._b_raw, self.F_reaction)
        self._b_raw.ghostUpdate(PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)

    def snapshot(self) -> tuple:
        """A copy of the state (flow, time levels, turbulence) for :meth:`restore`."""
        return (self.w.x.array.copy(), self.w_n.x.array.copy(), self.w_nn.x.array.copy(),
                self.time, self._steps_taken,
                None if self.turbulence is None else self.turbulence.snapshot())

    def restore(self, snap: tuple) -> None:
        """Return to a :meth:`snapshot`."""
        w, wn, wnn, self.time, self._steps_taken, turb = snap
        self.w.x.array[:] = w
        self.w_n.x.array[:] = wn
        self.w_nn.x.array[:] = wnn
        if turb is not None:
            self.turbulence.restore(turb)

    def save_state(self):
        """Remember the current state (the coupling's checkpoint, :meth:`restore_state`)."""
        self._saved = self.snapshot()

    def restore_state(self):
        self.restore(self._saved)


def reproducible_gmres(ksp: PETSc.KSP) -> None:
    """Orthogonalise ``ksp``'s GMRES basis by modified Gram-Schmidt: repeatable runs.

    Call before ``ksp.setFromOptions()``, which reads it (a user's
    ``-<prefix>ksp_gmres_classicalgramschmidt`` still wins). With PETSc's default, classical
    Gram-Schmidt, two runs of the same SST section flow on the same mesh (the same node
    coordinates and numbering, bit for bit), rank and machine had the same states after
    5 factorised pseudo steps and different ones from the first GMRES step with a lagged
    Jacobian on (NACA 0012, Re 1e5, P1, wall function; C_L 1e-16 apart after 184 steps);
    with address-space randomisation off (``setarch -R``) they were identical, so its
    rounding depends on where the vectors lie in memory. With modified Gram-Schmidt the
    runs were identical (3 of 3, and 4 of 4 ``fsi polar`` runs on canonically numbered
    meshes, :func:`~fsi.geometry.meshing.number_canonically`), with the residuals of the
    classical one to 15 digits.
    """
    options = PETSc.Options(ksp.getOptionsPrefix())
    if not options.hasName("ksp_gmres_classicalgramschmidt"):
        options.setValue("ksp_gmres_modifiedgramschmidt", True)


MAX_REJECTIONS = 20
"""Pseudo steps a steady solve may reject (``FlowSettings.reject_rise``)."""

RETRY_CFL_FACTOR = 10.0
"""A diverged steady solve is retried once with the CFL cap divided by this."""


def steady_with_retry(flow: IncompressibleFlow, solve: Callable[[], StepReport]) -> StepReport:
    """A steady solve of ``flow``, retried once with a lower CFL cap if it diverges.

    The retry starts from the state ``solve()`` started from, with the pseudo-time CFL cap
    RETRY_CFL_FACTOR times lower and the same budget of pseudo steps. Meant for a start far
    from the solution (the next inflation of a coupled wing, the next angle of a glider
    polar), where the CFL ramp may reach its cap before the transient has passed. Measured,
    it has not yet turned a failure into a converged point: the 0.25 m/s soft wing at 60 mL
    (diverged at CFL 200) drifted without converging at CFL 20 for 600 steps (500 s), and the
    coarse glider at 8 deg (diverged at CFL 45 from the 6 deg flow) oscillated at CFL 10 (C_L
    0.33-0.37 over 125 steps, residual stalled at 5e-6). So it is opt-in
    (``GliderCase.retry_diverged``). Raises ConvergenceError with both reasons if the retry
    fails too.
    """
    start = flow.snapshot()
    try:
        return solve()
    except ConvergenceError as first:
        settings = flow.settings
        gentle = replace(settings, cfl_max=settings.cfl_max / RETRY_CFL_FACTOR)
        log.warning("%s; retrying with the pseudo-time CFL capped at %g", first,
                    gentle.cfl_max)
        flow.restore(start)
        flow.settings = gentle
        try:
            return solve()
        except ConvergenceError as second:
            raise ConvergenceError(f"{first}; with CFL cap {gentle.cfl_max:g}: "
                                   f"{second}") from None
        finally:
            flow.settings = settings


STALL_CFL_FACTOR = 0.3
"""A steady solve that used up its pseudo steps without diverging goes on from its last state
with the CFL cap lowered by this factor (:func:`continue_stalled`)."""


def continue_stalled(flow: IncompressibleFlow, report: StepReport,
                     solve: Callable[[], StepReport],
                     cfl_initial: float | None = None) -> StepReport:
    """More pseudo steps for a stalled steady solve, from its best state, with a lower cap.

    A solve that used up ``steady_max_it`` steps with a finite residual may be cycling at its
    CFL cap rather than drifting: the 3D soft glider at 0.55 m/s stopped at |R| ~ 1e-6 with
    C_L cycling by +-0.0015 (period about 30 steps) at the cap 100, and at the cap 30 it
    settled (:meth:`fsi.glider.flow.GliderFlow.solve_with_restarts`). ``solve()`` is called
    once more with the cap lowered by ``STALL_CFL_FACTOR``, starting at ``cfl_initial``
    (default: the lowered cap) and with the same budget, from the state of the stalled
    solve with the lowest residual (``flow.lowest_state``): the coarse glider without
    grad-div at +4 deg cycled at |R| ~ 3e-7-7e-7 for 100 steps, rose to 5e-2 by step 175
    (4e-3 at its 200th), and from there the continuation spent 100 steps with C_D above 4.
    Nothing is done when the lowered cap would be below 2.

    Returns:
        the continuation's report with the iterations and histories of both; ``report``
        if nothing was done; the stalled ``report`` flagged ``continuation_diverged`` if the
        continuation diverged, the state then put back where the continuation started.
        ``continued_from`` is the stalled solve's step count when a continuation ran, and
        ``continued_cfl_max`` its cap.
    """
    settings = flow.settings
    cap = STALL_CFL_FACTOR * settings.cfl_max
    if report.converged or cap < 2.0:
        return report
    if flow.lowest_state is not None and flow.lowest_state[0] < report.residual:
        log.warning("steady solve did not settle in %d pseudo steps (|R| = %.3e): on from "
                    "its lowest residual, %.3e, with the CFL capped at %g", report.iterations,
                    report.residual, flow.lowest_state[0], cap)
        flow.restore(flow.lowest_state[1])
    else:
        log.warning("steady solve did not settle in %d pseudo steps: on from there with the "
                    "CFL capped at %g", report.iterations, cap)
    stalled = flow.snapshot()
    flow.settings = replace(settings, cfl_max=cap,
                            cfl_initial=cap if cfl_initial is None else min(cfl_initial, cap))
    try:
        more = solve()
    except ConvergenceError as exc:
        log.warning("the continuation diverged (%s): back to the stalled state", exc)
        flow.restore(stalled)
        return replace(report, continued_from=report.iterations, continued_cfl_max=cap,
                       continuation_diverged=True)
    finally:
        flow.settings = settings
    n = report.iterations
    return StepReport(more.converged, n + more.iterations, more.residual,
                      report.wall_time_s + more.wall_time_s,
                      report.history + [{**h, "iteration": h["iteration"] + n}
                                        for h in more.history],
                      continued_from=n, continued_cfl_max=cap)
