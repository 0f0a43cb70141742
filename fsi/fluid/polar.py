"""Steady polars of a 2D section: CL, CD, CM against the angle of attack.

The mesh is built once; the angle of attack rotates the freestream (never the mesh), and each
point starts from the converged previous one (warm start). Coefficients use the chord c and
q = rho U^2 / 2; lift is normal to the freestream, drag along it, the pitching moment about the
quarter chord is positive nose-up. An angle whose steady solve does not converge can be
marched in time instead (unsteady RANS, ``PolarCase.unsteady_time_c``), its row then holding
time means.
"""

import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import dolfinx
import numpy as np
from mpi4py import MPI

from fsi.errors import ConvergenceError, ParameterError
from fsi.fluid.airfoil import FARFIELD, WALL, AirfoilMesh, airfoil_mesh, profile_from_name
from fsi.fluid.ns import (
    WALL_INFLOWS,
    WALL_LAWS,
    Farfield,
    FlowSettings,
    IncompressibleFlow,
    Wall,
    continue_stalled,
    grad_div_for,
)
from fsi.results import write_csv, write_json

log = logging.getLogger("fsi.fluid")

MODELS = ("laminar", "sst")
UNSTEADY_NEWTON_RTOL = 1e-4
"""Newton tolerance of the flow in a time step of unsteady RANS: the segregated k, W iteration
leaves the flow's residual at a floor near 1e-8 (NACA 0016 at Re 9.2e4, from 1e-2..1e-4 at a
step's start); laminar steps keep the flow's own tolerance."""
UNSTEADY_NEWTON_STOL = 5e-6
"""And converged when a Newton correction changed the flow by less than this, relative: at
the floor of a step's iteration the correction stops falling with k and W converged (NACA 0016
at 12 deg: 5e-7 for 40 iterations at |R| = 1.2e-7; the 8 deg soft wing at 30 mL, a flow
close to steady: 3e-6 at |R| 9.3e-8, and without the time step's term in tau, where the
steps start at only 3-7e-7, 1.3e-6 at 2.3e-8 and 2.1e-6 at 7.2e-8, |R| alternating between
two values, for 30 iterations). 1e-6 until session 36."""
UNSTEADY_NEWTON_STALL_RTOL = 1e-3
"""And converged when the flow's residual stalled below this times its start: a step of the
8 deg soft wing at 30 mL (0.02 c/U) starts at |R| 4.1e-4 and floors at 9.3e-8 (2.3e-4 of it,
the steady solves there stop at 2-5e-7), k and W converged, the correction 3e-6."""
UNSTEADY_NEWTON_MAX_IT = 40
UNSTEADY_MIN_DT_FRACTION = 1.0 / 16.0
"""A time step that does not converge is halved, down to this fraction of the requested one."""
UNSTEADY_REGROW_STEPS = 10
"""After this many converged steps at a halved step the step is doubled again (up to the
requested one): the 8 deg soft wing at 30 mL needed 0.005 c/U for two steps of a start."""
MAX_VORTEX_CL = 3.0
"""Lift coefficients beyond this (transients) do not update the farfield vortex."""
SST_CFL_MAX, LAMINAR_CFL_MAX = 200.0, 1e4
"""The pseudo-time CFL caps of a section flow with SST and laminar (``PolarCase.cfl_max``)."""
RESTART_CFL_FACTOR = 0.25
"""A section flow that failed from uniform flow is solved once more from uniform flow with the
CFL cap lowered by this factor, which it keeps for its later solves
(:meth:`SectionFlow.solve_or_start_cold`)."""
UNIFORM, LOWER_CAP = "uniform flow", "uniform flow with the CFL cap lowered"
"""The restarts of a failed section flow, as :attr:`SectionFlow.last_restart` names them."""
VORTEX_STEPS = 10
"""An unsteady march sets the farfield vortex to the mean lift of this many steps."""
COLUMNS = ["alpha_deg", "CL", "CD", "CM", "converged", "iterations", "wall_time_s", "mode",
           "CL_std", "CD_std"]


@dataclass
class PolarCase:
    """A polar: the section, the flow and the angles.

    Attributes:
        profile: ``naca####`` or a Selig ``.dat`` file.
        chord_m: chord [m].
        speed_m_s: freestream speed [m/s] (ignored if ``reynolds`` is set).
        reynolds: Re = U c / nu; if > 0 it sets the speed.
        nu_m2_s: kinematic viscosity [m^2/s] (water at 20 C: 1.0e-6).
        aoa_deg: angles of attack [deg], each in [-30, 30].
        model: "laminar" or "sst".
        closed_te: sharp trailing edge (NACA: a4 = 0.1036).
        max_iterations: pseudo time steps per angle.
        cl_tol: convergence when CL changed less than this over the last 10 iterations.
        cd_tol: and, if > 0, CD less than this. Default 1e-5: at 0 deg CL is converged by
            symmetry from a symmetric start while CD still drifts (NACA 0012, Re 1000: CD(0)
            0.133 "converged" after 10 steps against 0.125 at 4 deg).
        vortex_farfield: add the point vortex of the current lift to the farfield values.
        wall_law: no-slip imposed "strong" (Dirichlet, for y+ ~ 1 meshes), "nitsche" (weak)
            or "spalding" (weak, Spalding's law of the wall: a wall function).
        wall_inflow: what a weak wall's inflow term acts on (:class:`~fsi.fluid.ns.Wall`):
            "normal" (default: (u - w).n, so the wall law alone sets the tangential stress)
            or "full" (u - w, Bazilevs & Hughes; on TMR's NACA 0012 at y+ 50 it made C_L(15
            deg) 18 % low, README "The 2D check on TMR's NACA 0012").
        unsteady_time_c: if > 0, an angle whose steady solve does not converge is marched in
            time (unsteady RANS, or unsteady laminar flow) for this many convective times
            c/U, and its row holds the means over the second half (:meth:`SectionFlow.march`).
            0: off.
        unsteady_dt_c: the time step of that march [c/U].
        velocity_degree: 2 (default: Taylor-Hood P2-P1) or 1 (P1-P1 with PSPG, the glider's
            discretisation; SST on Spalding walls needs it, :mod:`fsi.fluid.wallfunction`).
        grad_div: factor c_C of the grad-div term, >= 0, or -1 (default) for the
            discretisation's own: 0 on P1 (:data:`~fsi.fluid.ns.P1_GRAD_DIV`), on Taylor-Hood
            5 laminar and 50 with SST (:data:`~fsi.fluid.rans.BOUNDARY_LAYER_GRAD_DIV`).
        cfl_max: cap of the pseudo-time CFL number (from 5, x1.3 per step), >= 2, or 0
            (default) for the model's own: :data:`SST_CFL_MAX` with SST, 1e4 laminar. A
            restart may lower it (:meth:`SectionFlow.solve_or_start_cold`).
    """

    profile: str = "naca0016"
    chord_m: float = 0.23
    speed_m_s: float = 0.40
    reynolds: float = 0.0
    nu_m2_s: float = 1.0e-6
    aoa_deg: list = field(default_factory=lambda: [0.0, 2.0, 4.0])
    model: str = "sst"
    closed_te: bool = True
    max_iterations: int = 300
    cl_tol: float = 1e-4
    cd_tol: float = 1e-5
    vortex_farfield: bool = True
    wall_law: str = "strong"
    wall_inflow: str = "normal"
    unsteady_time_c: float = 0.0
    unsteady_dt_c: float = 0.01
    velocity_degree: int = 2
    grad_div: float = -1.0
    cfl_max: float = 0.0

    def __post_init__(self):
        if not self.chord_m > 0:
            raise ParameterError("chord_m", self.chord_m, "> 0 m")
        if not self.nu_m2_s > 0:
            raise ParameterError("nu_m2_s", self.nu_m2_s, "> 0 m^2/s")
        if self.reynolds < 0 or (self.reynolds == 0 and not self.speed_m_s > 0):
            raise ParameterError("reynolds / speed_m_s", (self.reynolds, self.speed_m_s),
                                 "Reynolds > 0 or speed > 0")
        if self.model not in MODELS:
            raise ParameterError("model", self.model, " or ".join(MODELS))
        if not self.aoa_deg:
            raise ParameterError("aoa_deg", self.aoa_deg, "at least one angle")
        for a in self.aoa_deg:
            if not -30.0 <= a <= 30.0:
                raise ParameterError("aoa_deg", a, "[-30, 30] deg")
        if self.max_iterations < 1:
            raise ParameterError("max_iterations", self.max_iterations, ">= 1")
        if not self.cl_tol > 0:
            raise ParameterError("cl_tol", self.cl_tol, "> 0")
        if self.wall_law not in WALL_LAWS:
            raise ParameterError("wall_law", self.wall_law, "|".join(WALL_LAWS))
        if self.wall_inflow not in WALL_INFLOWS:
            raise ParameterError("wall_inflow", self.wall_inflow, "|".join(WALL_INFLOWS))
        if self.cd_tol < 0:
            raise ParameterError("cd_tol", self.cd_tol, ">= 0 (0: CD not monitored)")
        if self.velocity_degree not in (1, 2):
            raise ParameterError("velocity_degree", self.velocity_degree, "1 or 2")
        if (self.model == "sst" and self.wall_law == "spalding"
                and self.velocity_degree != 1):
            raise ParameterError("velocity_degree", self.velocity_degree,
                                 "1 with SST on Spalding walls (the wall function is made "
                                 "for P1)")
        if not (self.grad_div >= 0 or self.grad_div == -1):
            raise ParameterError("grad_div", self.grad_div, ">= 0, or -1 for the default")
        if not (self.cfl_max >= 2 or self.cfl_max == 0):
            raise ParameterError("cfl_max", self.cfl_max, ">= 2, or 0 for the default")
        if not 0 < self.unsteady_dt_c <= 0.5:
            raise ParameterError("unsteady_dt_c", self.unsteady_dt_c, "(0, 0.5] c/U")
        if self.unsteady_time_c < 0 or 0 < self.unsteady_time_c < 10 * self.unsteady_dt_c:
            raise ParameterError("unsteady_time_c", self.unsteady_time_c,
                                 f"0 (off) or >= 10 steps ({10 * self.unsteady_dt_c:g} c/U)")

    @property
    def speed(self) -> float:
        return self.reynolds * self.nu_m2_s / self.chord_m if self.reynolds > 0 else \
            self.speed_m_s

    @property
    def Re(self) -> float:
        return self.speed * self.chord_m / self.nu_m2_s


TMR_SURFACE_CELLS = 340
"""Cells per side of the NACA 0012 mesh that meets the TMR targets (README's mesh study: CD at
10 / 15 deg is +10.8 / +18.0 % with 120 cells per side, +8.8 / +12.8 % with 170, +7.5 / +10.2 %
with 240 and +6.5 / +8.7 % with 340)."""


def tmr_naca0012(aoa_deg=(0.0, 10.0, 15.0), max_iterations: int = 800
                 ) -> tuple[PolarCase, AirfoilMesh]:
    """NASA TMR's NACA 0012 validation case (SST, Re 6e6, sharp TE) and our mesh for it.

    TMR's farfield is 500 chords away; ours is at 50 chords with the point-vortex farfield.
    The chord is 1 m and nu = 1/Re, so U = 1 m/s.
    """
    from fsi.data import benchmarks

    ref = benchmarks()["nasa_tmr"]["naca0012_sst"]
    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=ref["Re"], nu_m2_s=1.0 / ref["Re"],
                     aoa_deg=list(aoa_deg), model="sst", max_iterations=max_iterations)
    return case, AirfoilMesh(surface_cells=TMR_SURFACE_CELLS)


def parse_aoa(text: str) -> list[float]:
    """``"-6:12:2"`` (start:stop:step, stop included) or ``"0,5,10"``."""
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            return [round(start + i * step, 10) for i in range(n)]
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError("--aoa", text, "start:stop:step with step > 0, or a,b,c") from None


CASE_TABLES = {"polar": PolarCase, "mesh": AirfoilMesh}
"""Tables of a polar case file (``fsi polar --case FILE``)."""


SOFT_WALL = 3
"""Facet tag of the part of the wall aft of ``soft_from_x_m`` (the coupling moves it)."""


def _grad_div(case: PolarCase, taylor_hood: float) -> float:
    """c_C of a section's flow: the case's, or the default of its velocity degree."""
    return case.grad_div if case.grad_div >= 0 else grad_div_for(case.velocity_degree,
                                                                  taylor_hood)


def _split_wall(mesh, tags, x_m: float):
    """The facet tags with the wall facets whose midpoint lies aft of x_m retagged SOFT_WALL."""
    fdim = mesh.topology.dim - 1
    values = tags.values.copy()
    wall = np.nonzero(values == WALL)[0]
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, tags.indices[wall])
    values[wall[mid[:, 0] > x_m]] = SOFT_WALL
    return dolfinx.mesh.meshtags(mesh, fdim, tags.indices, values)


class SectionFlow:
    """The flow around one section mesh with a rotatable freestream.

    Args:
        case: section, flow and solver limits.
        mesh_opts: the O-mesh.
        comm: communicator.
        profile: the section's outer profile (default: ``case.profile``).
        soft_from_x_m: if given, the wall aft of this x [m] gets the tag :data:`SOFT_WALL`
            (the deformable part of a soft wing); forces are always on the whole wall.
    """

    def __init__(self, case: PolarCase, mesh_opts: AirfoilMesh | None = None,
                 comm=MPI.COMM_WORLD, profile=None, soft_from_x_m: float | None = None):
        self.case = case
        self.profile = profile or profile_from_name(case.profile, case.chord_m, case.closed_te)
        data, self.first_cell_m = airfoil_mesh(self.profile, case.Re, mesh_opts, comm)
        self.mesh, self.tags = data.mesh, data.facet_tags
        self.walls = (WALL,)
        if soft_from_x_m is not None:
            self.tags = _split_wall(self.mesh, self.tags, soft_from_x_m)
            self.walls = (WALL, SOFT_WALL)
        self.alpha = 0.0
        self.cl = 0.0
        self._calls = 0
        self.last_march = None  # what solve()'s unsteady march returned, if it ran
        self.last_restart = None  # the restart of solve_or_start_cold that converged
        self.cap_lowered = False  # by solve_or_start_cold, for good
        self.quarter = (self.profile.upper[0] + 0.25 * (
            0.5 * (self.profile.upper[-1] + self.profile.lower[-1]) - self.profile.upper[0]))
        U, nu = case.speed, case.nu_m2_s
        turbulence = None
        if case.model == "sst":
            from fsi.fluid.rans import RANSSettings, RANSSolver
            from fsi.fluid.sst import Freestream, KOmegaSST

            freestream = Freestream().values(U, case.chord_m, nu)
            turbulence = RANSSolver(self.mesh, self.tags, nu, KOmegaSST(), freestream, U,
                                    RANSSettings(initial_viscosity_ratio=1000.0,
                                                 frozen_iterations=30),
                                    velocity_degree=case.velocity_degree)
        cfl_initial = min(5.0, case.cfl_max or 5.0)
        if turbulence is None:
            settings = FlowSettings(degree=case.velocity_degree,
                                    grad_div=_grad_div(case, FlowSettings.grad_div),
                                    cfl_initial=cfl_initial, cfl_growth=1.3,
                                    cfl_max=case.cfl_max or LAMINAR_CFL_MAX,
                                    steady_rtol=1e-8, steady_max_it=case.max_iterations)
        else:  # as on the TMR flat plate
            from fsi.fluid.rans import BOUNDARY_LAYER_GRAD_DIV

            # the SST solve is paced by the model's pseudo time, not by Newton: a
            # factorisation every 6th step (GMRES steps in between) gave the same 213 steps
            # and CL to 1e-9 in 43 s against 70 s (coarse soft-wing mesh, 0.40 m/s, 2 deg,
            # 2 ranks). Chord steps took 25 s here but diverged on a 24 x 32 flat plate.
            settings = FlowSettings(degree=case.velocity_degree,
                                    cfl_initial=cfl_initial, cfl_growth=1.3,
                                    cfl_max=case.cfl_max or SST_CFL_MAX,
                                    grad_div=_grad_div(case, BOUNDARY_LAYER_GRAD_DIV),
                                    lag_tau=True,
                                    steady_rtol=1e-8, steady_max_it=case.max_iterations,
                                    jacobian_lag=6)
        self.flow = IncompressibleFlow(
            self.mesh, self.tags, nu,
            [*(Wall(t, case.wall_law, case.wall_inflow) for t in self.walls),
             Farfield(FARFIELD, self._freestream)],
            settings, turbulence=turbulence)
        self.restart_from_freestream()

    def restart_from_freestream(self) -> None:
        """Uniform flow at the current angle, zero pressure, SST back at its start.

        The farfield vortex is off until the lift is measured again.
        """
        self.cl = 0.0
        self.at_freestream = True  # until the next solve
        a = math.radians(self.alpha)
        self.flow.update_boundary_values()
        self.flow.start_uniform((self.case.speed * math.cos(a), self.case.speed * math.sin(a)))

    def _freestream(self, x):
        """Freestream plus the point vortex of the current lift (Kutta-Joukowski).

        u = U_inf + Gamma / (2 pi r) e_theta about the quarter chord, Gamma = -CL U c / 2
        (clockwise for positive lift): a farfield at R chords then carries the induced
        velocity that an infinite domain would have there.
        """
        a = math.radians(self.alpha)
        U = self.case.speed
        u = np.vstack([np.full(x.shape[1], U * math.cos(a)), np.full(x.shape[1], U * math.sin(a))])
        if self.case.vortex_farfield and self.cl != 0.0:
            gamma = -0.5 * self.cl * U * self.case.chord_m
            r = x[:2] - self.quarter[:, None]
            r2 = np.maximum(np.sum(r**2, axis=0), 1e-300)
            u += gamma / (2 * math.pi) * np.vstack([-r[1], r[0]]) / r2
        return u

    def _monitor(self) -> float | np.ndarray:
        """CL (and CD scaled to CL's tolerance if ``cd_tol`` is set).

        Every 10 calls the farfield vortex is updated to the current CL.
        """
        co = self.coefficients()
        cl = co["CL"]
        self._calls += 1
        if self.case.vortex_farfield and self._calls % 10 == 0 and abs(cl) <= MAX_VORTEX_CL:
            self.cl = cl  # a transient (or diverging) lift must not drive the farfield
            self.flow.update_boundary_values()
        if self.case.cd_tol > 0:
            return np.array([cl, co["CD"] * self.case.cl_tol / self.case.cd_tol])
        return cl

    def set_alpha(self, alpha_deg: float) -> None:
        """Rotate the freestream to ``alpha_deg`` (the farfield values follow)."""
        self.alpha = float(alpha_deg)
        self.flow.refresh_farfield()

    def converge(self):
        """Steady solve from the current state, converged on the monitored coefficients.

        A solve that uses up its pseudo steps without diverging goes on from there with a
        lower CFL cap (:func:`~fsi.fluid.ns.continue_stalled`). Returns the flow's
        StepReport; raises ConvergenceError on divergence (the state before the failing step
        is kept).
        """
        self.at_freestream = False

        def steady():
            return self.flow.solve_steady(monitor=self._monitor, monitor_tol=self.case.cl_tol)

        return continue_stalled(self.flow, steady(), steady)

    def coefficients(self) -> dict:
        c, U = self.case.chord_m, self.case.speed
        f = self.flow.forces(self.walls if len(self.walls) > 1 else WALL,
                             moment_point=self.quarter)
        a = math.radians(self.alpha)
        q = 0.5 * U**2
        drag = f["Fx"] * math.cos(a) + f["Fy"] * math.sin(a)
        lift = -f["Fx"] * math.sin(a) + f["Fy"] * math.cos(a)
        dp = f["Fx_pressure"] * math.cos(a) + f["Fy_pressure"] * math.sin(a)
        # the momentum flowing into weak walls (zero on strong ones), a part of the reaction
        f_in = self.flow.wall_inflow_force(self.walls)
        leak = f_in[0] * math.cos(a) + f_in[1] * math.sin(a)
        return {"CL": lift / (q * c), "CD": drag / (q * c), "CM": f["Mz"] / (q * c**2),
                "CD_pressure": dp / (q * c), "CD_viscous": (drag - dp) / (q * c),
                "CD_leak": leak / (q * c)}

    def reversed_flow(self) -> dict:
        """Parts of the profile under reversed near-wall flow (separation).

        ``reversed_upper`` and ``reversed_lower``: area fractions of its upper (outward normal
        +y) and lower surfaces (:meth:`~fsi.fluid.ns.IncompressibleFlow.reversed_flow`,
        against the freestream direction).
        """
        a = math.radians(self.alpha)
        f = self.flow.reversed_flow(self.walls, (math.cos(a), math.sin(a)), (0.0, 1.0))
        return {"reversed_upper": f["upper"], "reversed_lower": f["lower"]}

    def surface_distribution(self) -> dict:
        r"""Pressure and skin friction along the profile's upper and lower surfaces.

        At the midpoint of every wall facet
        (:meth:`~fsi.fluid.ns.IncompressibleFlow.wall_distribution`)

        .. math::
            C_p = \frac{p - p_\infty}{U^2/2}, \qquad
            C_f = \frac{\tau_w\cdot t}{U^2/2},

        with the kinematic pressure p (p_inf = 0: the farfield outlet's level), the wall shear
        stress tau_w and t the unit tangent along the freestream's tangential part: C_f < 0
        where the near-wall flow runs against the freestream (separated). The side is that of
        the outward normal (upper: m_y > 0), x/c runs from the leading edge along the chord
        (the current, moved shape of a soft wing).

        Returns:
            {"upper": {...}, "lower": {...}}, each with arrays ``x_over_c``, ``Cp``, ``Cf``
            sorted by x, and ``separated`` (the length fraction of the side with C_f < 0).
        """
        a = math.radians(self.alpha)
        d = self.flow.wall_distribution(self.walls, (math.cos(a), math.sin(a)))
        m = d["m"]
        q = 0.5 * self.case.speed**2
        cp, cf = d["p"] / q, d["shear"] / q
        le, c = self.profile.upper[0], self.case.chord_m
        out = {}
        for side, on in (("upper", m[:, 1] > 0), ("lower", m[:, 1] <= 0)):
            order = np.argsort(d["x"][on, 0])
            ds = d["ds"][on][order]
            out[side] = {"x_over_c": (d["x"][on, 0][order] - le[0]) / c,
                         "Cp": cp[on][order], "Cf": cf[on][order],
                         "separated": float(ds[cf[on][order] < 0].sum() / ds.sum())}
        return out

    def march(self, time_c: float, dt_c: float, observe=None) -> dict:
        """Unsteady flow from the current state at the current angle; time-mean coefficients.

        Marches ``time_c`` convective times c/U in steps of ``dt_c`` c/U (BDF2, unsteady RANS
        with SST: :meth:`~fsi.fluid.ns.IncompressibleFlow.advance`) with the steady
        stabilisation parameters (``FlowSettings.tau_time_term`` off), so that a flow with a
        steady state has it as its time mean, the steady solve's. A step that does not
        converge is taken again at half the step (the BDF2 history restarted with a BDF1
        step), and the march goes on with the halved step, down to
        ``UNSTEADY_MIN_DT_FRACTION`` of ``dt_c``; below that the march stops and keeps what it
        reached. After ``UNSTEADY_REGROW_STEPS`` converged steps a halved step is doubled
        again (a BDF1 step restarts the history), up to ``dt_c``. The coefficients are
        averaged over the second half of the time reached, each step weighted by its length.
        The farfield vortex follows the mean lift of every ``VORTEX_STEPS`` steps (a march
        from a poor start must not keep that start's circulation) and ends at the mean lift.

        Args:
            time_c: time to march [c/U].
            dt_c: time step [c/U].
            observe: a callable returning an array after every step (the wall's nodal
                forces of a coupling), averaged over the same window as the coefficients.

        Returns:
            the means of :meth:`coefficients`, their standard deviations ``CL_std``,
            ``CD_std``, ``CM_std``, ``time_c`` (reached), ``steps``, ``iterations`` (flow
            Newton iterations in all), ``complete`` (the whole time was marched),
            ``history`` (t_c, dt_c and the coefficients after every step) and, with
            ``observe``, ``observed_mean``.
        """
        from dataclasses import replace

        c, U = self.case.chord_m, self.case.speed
        flow, settings = self.flow, self.flow.settings
        flow.settings = replace(settings, tau_time_term=False)  # steady flows stay steady
        if flow.turbulence is not None:
            flow.settings = replace(flow.settings, newton_rtol=UNSTEADY_NEWTON_RTOL,
                                    newton_stol=UNSTEADY_NEWTON_STOL,
                                    newton_stall_rtol=UNSTEADY_NEWTON_STALL_RTOL,
                                    newton_max_it=UNSTEADY_NEWTON_MAX_IT)
        dt, t, history, iterations, observed = dt_c, 0.0, [], 0, []
        since_change = 0  # converged steps since the step was last changed
        flow.start_unsteady()
        try:
            while t < time_c * (1 - 1e-9):
                try:
                    report = flow.advance(dt * c / U)
                except ConvergenceError as exc:
                    if dt / 2 < dt_c * UNSTEADY_MIN_DT_FRACTION * (1 - 1e-9):
                        log.warning("alpha = %g deg: unsteady march stopped at t = %.4g c/U, "
                                    "the step %.3g c/U did not converge: %s",
                                    self.alpha, t, dt, exc)
                        break
                    dt /= 2
                    log.warning("alpha = %g deg: time step not converged at t = %.4g c/U; "
                                "halved to %.3g c/U", self.alpha, t, dt)
                    flow.start_unsteady()
                    since_change = 0
                    continue
                t += dt
                iterations += report.iterations
                since_change += 1
                co = self.coefficients()
                history.append({"t_c": t, "dt_c": dt, **co})
                if observe is not None:
                    observed.append(np.array(observe(), dtype=float))
                if self.case.vortex_farfield and len(history) % VORTEX_STEPS == 0:
                    recent = float(np.mean([h["CL"] for h in history[-VORTEX_STEPS:]]))
                    if abs(recent) <= MAX_VORTEX_CL:
                        self.cl = recent
                        flow.update_boundary_values()
                if dt < dt_c * (1 - 1e-9) and since_change >= UNSTEADY_REGROW_STEPS:
                    dt = min(2 * dt, dt_c)
                    log.info("alpha = %g deg: time step doubled to %.3g c/U at t = %.4g c/U",
                             self.alpha, dt, t)
                    flow.start_unsteady()
                    since_change = 0
                log.info("alpha %+6.2f deg, t = %.4g c/U: CL %+.5f CD %.5f (%d it)",
                         self.alpha, t, co["CL"], co["CD"], report.iterations)
        finally:
            flow.settings = settings
        result = {"time_c": t, "steps": len(history), "iterations": iterations,
                  "complete": t >= time_c * (1 - 1e-9), "history": history}
        in_window = [h["t_c"] > 0.5 * t for h in history]
        window = [h for h, inside in zip(history, in_window, strict=True) if inside]
        if not window:
            return result
        weights = np.array([h["dt_c"] for h in window])
        if observe is not None:
            result["observed_mean"] = np.average(
                np.array([o for o, inside in zip(observed, in_window, strict=True) if inside]),
                axis=0, weights=weights)
        for key in window[0]:
            if key in ("t_c", "dt_c"):
                continue
            values = np.array([h[key] for h in window])
            mean = float(np.average(values, weights=weights))
            result[key] = mean
            result[f"{key}_std"] = float(np.sqrt(np.average((values - mean) ** 2,
                                                            weights=weights)))
        if self.case.vortex_farfield and abs(result["CL"]) <= MAX_VORTEX_CL:
            self.cl = result["CL"]
            flow.update_boundary_values()
        return result

    def write_fields(self, out) -> None:
        """The current flow as VTX (ParaView): velocity.bp, and turbulence.bp for SST."""
        from pathlib import Path

        from fsi.results import write_vtx

        write_vtx(Path(out) / "velocity.bp", [self.flow.velocity()], t=self.alpha)
        rans = self.flow.turbulence
        if rans is not None:
            write_vtx(Path(out) / "turbulence.bp", [rans.k, rans.W, rans.eddy_viscosity()],
                      t=self.alpha)

    def solve_or_start_cold[T](self, solve: Callable[[], T], what: str,
                               after_restart: Callable[[], None] | None = None) -> T:
        """``solve()``; where it fails, again from uniform flow, then with a lower CFL cap.

        A failure is a ConvergenceError: a divergence, or for the soft wing's flow interface
        also a solve that did not converge. The restarts, each only if the one before failed:

        1. from uniform flow, if ``solve()`` started from a previous flow (another angle's,
           another shape's): with SST the cold start holds the turbulence frozen until the
           flow has settled, which a warm start cannot. The P1 NACA 0009 section with SST and
           wall functions diverges from its 0 deg flow at 8 deg and converges from uniform
           flow (the test; 6 deg diverged on the mesh as gmsh numbered it, before version
           0.6.3, and on its canonical numbering converges warm); the 2D soft wing at
           0.25 m/s, 0 deg diverged from the 30 mL flow at 60 mL.
        2. from uniform flow with the CFL cap lowered by :data:`RESTART_CFL_FACTOR`, unless
           it is lowered already; the section keeps that cap for its later solves (the next
           inflations and the coupled flows of a soft wing, the next angles of a polar). The
           soft wing at 0.25 m/s, 8 deg, 0 mL (coarse mesh) came within a relative residual
           of 1e-8 at the cap 200 and then diverged (|R| 1e-7 at step 150, not finite at
           275); at the cap 50 it converges (C_L 0.6792, C_D 0.03055), and so do its
           inflations. At 0.40 m/s, 10 deg, 0 mL the cap 200 stalled (|R| 2e-7 after 300
           steps and 300 more at the cap 60); the cap 50 converges (C_L 0.8490). At 2 deg the
           cap 50 takes 222 pseudo steps against 219 to the same C_L and C_D to 1e-4.

        ``after_restart`` runs after :meth:`restart_from_freestream`, before each restart's
        solve; :attr:`last_restart` names the restart that gave the result (None: none).
        Returns the result; if the last attempt fails too, its ConvergenceError is raised
        and the section's own cap is kept.
        """
        attempts = [UNIFORM] if not self.at_freestream else []
        if not self.cap_lowered:
            attempts.append(LOWER_CAP)
        self.last_restart = None
        try:
            return solve()
        except ConvergenceError as exc:
            error = exc
        plain = self.flow.settings
        for attempt in attempts:
            log.warning("%s failed (%s): again from %s", what, error, attempt)
            self.restart_from_freestream()
            if after_restart is not None:
                after_restart()
            if attempt == LOWER_CAP:
                cap = RESTART_CFL_FACTOR * plain.cfl_max
                self.flow.settings = replace(plain, cfl_max=cap,
                                             cfl_initial=min(plain.cfl_initial, cap))
            self.last_restart = attempt
            try:
                result = solve()
            except ConvergenceError as exc:
                error = exc
                self.flow.settings = plain
                continue
            self.cap_lowered = attempt == LOWER_CAP or self.cap_lowered
            return result
        raise error

    def solve(self, alpha_deg: float) -> dict:
        """Converge the flow at ``alpha_deg`` from the current state.

        If the start from the previous angle's flow diverges, the angle is solved again from
        uniform flow, and if that diverges, from uniform flow with a lower CFL cap
        (:meth:`solve_or_start_cold`); its row then has ``restarted`` True. If every attempt
        diverges, the previous angle's flow is kept for the next angle. (A solve that only
        stalls is continued, :meth:`converge`, but not restarted.)
        """
        self.set_alpha(alpha_deg)
        t0 = time.perf_counter()
        self.flow.save_state()
        cl_saved, warm = self.cl, not self.at_freestream
        try:
            report = self.solve_or_start_cold(self.converge, f"alpha = {alpha_deg:g} deg")
            converged, its = report.converged, report.iterations
            restarted = self.last_restart is not None
        except ConvergenceError as exc:  # from uniform flow: back to the previous angle's
            log.warning("alpha = %g deg: %s", alpha_deg, exc)
            self.flow.restore_state()
            self.cl = cl_saved
            self.flow.update_boundary_values()
            converged, its, restarted = False, -1, warm
        self.last_march = None
        stds = {"CL_std": 0.0, "CD_std": 0.0, "CM_std": 0.0}
        mode = "steady"
        if not converged and self.case.unsteady_time_c > 0:
            # from the state the steady solve left (the previous angle's if it diverged)
            march = self.last_march = self.march(self.case.unsteady_time_c,
                                                 self.case.unsteady_dt_c)
            if march["steps"]:
                mode, converged, its = "unsteady", march["complete"], march["iterations"]
        coeffs = {**self.coefficients(), **self.reversed_flow()}
        if mode == "unsteady":  # the time means; the reversed-flow fractions at the end
            march = self.last_march
            coeffs.update({k: march[k] for k in self.coefficients()})
            stds = {k: march[k] for k in stds}
        if its < 0:  # diverged: the state is the previous angle's, its coefficients are not ours
            coeffs = {k: float("nan") for k in coeffs}
            stds = {k: float("nan") for k in stds}
        row = {"alpha_deg": self.alpha, **coeffs, "converged": converged,
               "iterations": its, "wall_time_s": time.perf_counter() - t0, "mode": mode,
               **stds, "restarted": restarted}
        log.info("alpha %+6.2f deg: CL %+.4f CD %.5f CM %+.4f, reversed flow upper %.1f %% "
                 "lower %.1f %% (%s%s, %d it, %.1f s)", self.alpha, row["CL"], row["CD"],
                 row["CM"], 100 * row["reversed_upper"], 100 * row["reversed_lower"],
                 "converged" if converged else "NOT converged",
                 "" if mode == "steady" else f", unsteady mean, CL std {row['CL_std']:.2g}",
                 its, row["wall_time_s"])
        return row


def write_surface(stem, dist: dict, title: str, comm=MPI.COMM_WORLD) -> None:
    """Write a :meth:`SectionFlow.surface_distribution` as ``stem.csv`` and ``stem.png``.

    The CSV has the columns side, x_over_c, Cp, Cf; the PNG shows -C_p (suction up) and C_f
    against x/c, both surfaces.
    """
    from pathlib import Path

    csv_path, png_path = Path(f"{stem}.csv"), Path(f"{stem}.png")  # stems hold dots
    rows = [[side, float(x), float(cp), float(cf)] for side in ("upper", "lower")
            for x, cp, cf in zip(dist[side]["x_over_c"], dist[side]["Cp"], dist[side]["Cf"],
                                 strict=True)]
    write_csv(csv_path, ["side", "x_over_c", "Cp", "Cf"], rows, comm)
    if comm.rank != 0:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True)
    for side, colour in (("upper", "C3"), ("lower", "C0")):
        d = dist[side]
        top.plot(d["x_over_c"], -d["Cp"], color=colour, label=f"{side} surface")
        bottom.plot(d["x_over_c"], d["Cf"], color=colour,
                    label=f"{side}: C_f < 0 on {100 * d['separated']:.1f} %")
    bottom.axhline(0.0, color="k", lw=0.6)
    top.set_ylabel("-Cp")
    bottom.set_ylabel("Cf")
    bottom.set_xlabel("x / c")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    top.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(png_path, dpi=130)
    plt.close(fig)


def write_history(stem, march: dict, title: str, comm=MPI.COMM_WORLD) -> None:
    """Write an unsteady march (:meth:`SectionFlow.march`) as ``stem.csv`` and ``stem.png``.

    The CSV has the columns t_c, dt_c, CL, CD, CM (t in convective times c/U); the PNG shows
    CL, CD and CM against t with their means over the second half.
    """
    from pathlib import Path

    keys = ["t_c", "dt_c", "CL", "CD", "CM"]
    history = march["history"]
    write_csv(Path(f"{stem}.csv"), keys, [[h[k] for k in keys] for h in history], comm)
    if comm.rank != 0:
        return
    from fsi.plotting import plot_curves

    plot_curves(Path(f"{stem}.png"), [h["t_c"] for h in history],
                [{"y": [h[k] for h in history], "ylabel": k,
                  "hlines": [(march[k], f"mean over t > {0.5 * march['time_c']:.3g} c/U")]}
                 for k in ("CL", "CD", "CM")], "t U / c", title=title)


def run_polar(case: PolarCase, out, mesh_opts: AirfoilMesh | None = None,
              comm=MPI.COMM_WORLD) -> list[dict]:
    """Run the polar, write ``polar.csv``, ``polar.json`` and ``polar.png`` into ``out``.

    Each converged angle's C_p and C_f along the profile go to ``surface/alpha_+04.00.csv``
    and ``.png`` (:func:`write_surface`), except with the wall function, whose wall shear is
    modelled, not resolved.

    The fields of the last angle solved (the largest |alpha|) go to ``velocity.bp`` (and
    ``turbulence.bp``: k, ln omega, nu_t for SST).

    With ``case.unsteady_time_c`` > 0 an angle whose steady solve did not converge is marched
    in time (:meth:`SectionFlow.march`); its row has ``mode`` "unsteady", the time means and
    ``CL_std``, ``CD_std``, and its history goes to ``unsteady/alpha_+12.00.csv`` and ``.png``
    (:func:`write_history`). ``converged`` is then: the whole time was marched.
    """
    from pathlib import Path

    out = Path(out)
    t0 = time.perf_counter()
    section = SectionFlow(case, mesh_opts, comm)
    log.info("polar %s, Re %.4g, %s: %d cells, %d dofs, first cell %.3g m", case.profile,
             case.Re, case.model, section.mesh.topology.index_map(2).size_global,
             section.flow.num_dofs(), section.first_cell_m)
    rows = []
    for a in sorted(case.aoa_deg, key=abs):
        rows.append(section.solve(a))
        if rows[-1]["mode"] == "unsteady":
            write_history(out / "unsteady" / f"alpha_{a:+06.2f}", section.last_march,
                          f"{case.profile}, Re = {case.Re:.3g}, {case.model}, alpha {a:g} deg",
                          comm)
        elif rows[-1]["converged"] and case.wall_law != "spalding":  # modelled shear: none
            write_surface(out / "surface" / f"alpha_{a:+06.2f}", section.surface_distribution(),
                          f"{case.profile}, Re = {case.Re:.3g}, {case.model}, alpha {a:g} deg",
                          comm)
    rows.sort(key=lambda r: r["alpha_deg"])
    section.write_fields(out)
    write_csv(out / "polar.csv", COLUMNS, [[r[k] for k in COLUMNS] for r in rows], comm)
    if comm.rank == 0:
        from fsi.config import write_case

        write_case(out / "case.toml", {"polar": case, "mesh": mesh_opts or AirfoilMesh()},
                   {k: [v if isinstance(v, (bool, int, str)) else float(v)
                        for v in (r[k] for r in rows)] for k in COLUMNS})
    write_json(out / "polar.json", {
        "rows": rows, "num_dofs": section.flow.num_dofs(),
        "num_cells": section.mesh.topology.index_map(2).size_global,
        "reynolds": case.Re, "model": case.model, "case": asdict(case),
        "mesh": asdict(mesh_opts or AirfoilMesh()), "first_cell_m": section.first_cell_m,
        "total_time_s": time.perf_counter() - t0}, comm)
    section.flow.destroy()
    if comm.rank == 0:
        _plot(out / "polar.png", rows, case)
    return rows


def _plot(path, rows, case):
    from fsi.plotting import plot_curves, reversed_flow_panel

    a = [r["alpha_deg"] for r in rows]
    curves = [{"y": [r["CL"] for r in rows], "ylabel": "CL"},
              {"y": [r["CD"] for r in rows], "ylabel": "CD"},
              {"y": [r["CM"] for r in rows], "ylabel": "CM (c/4, nose-up +)"},
              {"y": [r["CL"] / r["CD"] if r["CD"] else np.nan for r in rows],
               "ylabel": "CL/CD"},
              reversed_flow_panel(rows, "reversed_upper", "reversed_lower")]
    plot_curves(path, a, curves, "alpha [deg]",
                title=f"{case.profile}, Re = {case.Re:.3g}, {case.model}")
