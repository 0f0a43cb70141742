r"""Steady flow around the 3D glider and its coefficients; resumable polars.

The body is pitched to each angle of attack and the box re-meshed (the box walls stay parallel
to the freestream, slip walls as in the paper). The flow is the fluid package's stabilised
Navier-Stokes in equal-order P1-P1 form (Taylor-Hood P2 on a 2-core 3D mesh would need six
times the DOFs), laminar or with k-omega SST. Conditions::

    inlet      u = (U, 0, 0)                    (x = x_min)
    outlet     traction free, backflow-stabilised (x = x_max)
    side, top and bottom walls: slip (u . n = 0)
    symmetry   u_y = 0 on y = 0 (half model)
    hull, wings, fin: no slip

With q = rho U^2 / 2, S = b c (the wing planform through the hull), lift L = F_z, drag
D = F_x (wind axes, the flow along +x):

.. math::
    C_L = \frac{F_z}{qS},\quad C_D = \frac{F_x}{qS},\quad
    C_{M,pitch} = \frac{M_y}{qSc},\quad C_{M,roll} = \frac{M_x}{qSb},\quad \eta = C_L / C_D,

moments about the moment reference point, M_y > 0 nose up, M_x > 0 right-handed about +x (x
points aft: the right wing, y > 0, going up). Forces are the reactions of the discrete momentum
equation at the wall nodes (consistent nodal forces), moments the sums of r x F over those
nodes. On a half model the forces and the pitching moment are doubled and the side force and
roll moment are zero by symmetry.
"""

import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from fsi.errors import ConvergenceError, ParameterError, check_ranges
from fsi.fluid.ns import (
    LINEAR_SOLVERS,
    MONITOR_WINDOW,
    P1_GRAD_DIV,
    WALL_INFLOWS,
    WALL_LAWS,
    FlowSettings,
    IncompressibleFlow,
    Inlet,
    Outlet,
    Slip,
    Wall,
    continue_stalled,
    steady_with_retry,
)
from fsi.geometry.meshing import mesh_from_gmsh
from fsi.glider.geometry import (
    BODY_TAGS,
    FIN,
    HULL,
    INLET,
    OUTLET,
    SIDE,
    SYMMETRY,
    TOP_BOTTOM,
    WING_LEFT,
    WING_RIGHT,
    GliderGeometry,
    GliderMesh,
    GliderModel,
    build_glider,
    mesh_preset,
    wetted_areas_m2,
)

log = logging.getLogger("fsi.glider")

MODELS = ("laminar", "sst")
ILU_MAX_IT = 200
"""GMRES iterations of a flow step with ``linear_solver = "ilu"`` before its preconditioner is
rebuilt (and the step fails if that does not help)."""
GLIDER_GRAD_DIV = P1_GRAD_DIV
"""grad-div factor of the glider's P1 flow (``GliderCase.grad_div``): none, as on the P1
sections. On P1 velocities the term adds a pressure drag first order in h (README, "P1-P1 and
grad-div"); through session 41 the glider kept Taylor-Hood's 5, which also made up for the lift
that the weak walls' full inflow term took (session 41 removed that term)."""
COLUMNS = ["alpha_deg", "CL", "CD", "CM_pitch", "CM_roll", "eta", "converged", "iterations",
           "wall_time_s"]
LAB_SPEED_M_S = 0.50
"""Speed of the laboratory glider's experiments (Re 1.06e5 on its 0.213 m hull)."""


@dataclass
class GliderCase:
    """A glider polar: flow, model and solver limits (SI units).

    Attributes:
        speed_m_s: freestream speed U [m/s], in (0, 5].
        nu_m2_s: kinematic viscosity [m^2/s] (water: 1.0e-6).
        rho_kg_m3: density [kg/m^3] (forces in N; coefficients do not depend on it).
        scale: lengths of the glider multiplied by this; 0 (auto) picks 0.50 m/s / U, which
            keeps the laboratory glider's Re = 1.06e5 (0.26 m/s: 1.923, the paper's 0.409 /
            0.213 scale-up).
        aoa_deg: angles of attack [deg], each in [-20, 20].
        model: "sst" (k-omega SST with the wall function on Spalding walls) or "laminar".
        wall_law: how no-slip is imposed on the glider: "strong" (Dirichlet), "nitsche"
            (weak, laminar penalty) or "spalding" (weak with Spalding's law of the wall: a
            wall function for cells far thicker than the boundary layer).
        preset: mesh preset (tiny|coarse|default|fine|xfine).
        half: half model with a symmetry plane (both wings alike).
        max_iterations: pseudo time steps per angle; an angle that used them up without
            diverging gets as many again, on from its last state with the CFL cap lowered by
            ``STALL_CFL_FACTOR`` (if that leaves it >= 2).
        cfl_max: cap of the pseudo-time CFL number (from 2, x1.1 per step); lower it (10-20)
            where the default diverges in the transient.
        cl_tol: converged when CL and CD changed by less than this over the last 10 steps.
        warm_start: a polar starts each angle from the angle before it on the same side of
            0 deg (its flow turned with the body) if that one converged, else from uniform
            flow.
        warm_cfl: first pseudo-time CFL number of a warm-started angle, >= 2 (at most
            cfl_max; a start from uniform flow begins at 2).
        warm_turbulence: a warm start carries the neighbour's k and omega too (SST), so the
            angle skips the frozen start and the release of the eddy-viscosity floor.
        retry_diverged: retry a diverged angle once from its start with the CFL cap 10 times
            lower (``steady_with_retry``; costs a second budget of pseudo steps).
        out_of_core: the flow's LU factors on disk (``FlowSettings.lu_out_of_core``): the same
            numbers in less than half the memory; what lets the ``fine`` preset run on a
            24 GB machine with 2 ranks. Not part of the resume hash. LU only.
        linear_solver: "lu" (MUMPS, the default) or "ilu": GMRES with additive Schwarz and
            ILU(0) per rank for the flow and the turbulence (``FlowSettings.linear_solver``):
            the memory of the matrices alone and a fraction of the time on the finer presets.
            The same steady state to the steady tolerance; not part of the resume hash.
        checkpoint_every: in a polar, every this many pseudo steps an unfinished angle's flow
            is saved (``DIR/points/alpha_<a>.partial.npz``, with the step, the CFL number and
            the time so far), and a rerun goes on from there instead of from the angle's
            start (:func:`~fsi.glider.polar.run_glider_polar`); 0: never. Not while SST is
            still developing from uniform flow (its frozen steps and the floor's release).
            Not part of the resume hash.
        grad_div: factor c_C of the flow's grad-div term, >= 0 (default 0,
            :data:`GLIDER_GRAD_DIV`). With 5 (Taylor-Hood's, the default through session 41) the
            coarse glider at 6 deg had C_L 0.4682 and C_D 0.0468 against 0.4634 and 0.0391
            without (version 0.5.0's wall forces); the difference is a pressure drag that
            falls with the mesh (README, "P1-P1 and grad-div").
        wall_inflow: what the weak walls' inflow term acts on (:class:`~fsi.fluid.ns.Wall`):
            "normal" (default: (u - w).n) or "full" (u - w, Bazilevs & Hughes). The P1 slip
            crosses the faceted walls, and the full term then puts a drag of the order of
            |u.n| |u - w| on the flow (``CD_leak``: 38 % of the coarse C_D at 6 deg, first
            order in h); with "normal" the wall law alone sets the tangential stress (README,
            "Where the drag comes from").
    """

    speed_m_s: float = 0.50
    nu_m2_s: float = 1.0e-6
    rho_kg_m3: float = 1000.0
    scale: float = 0.0
    aoa_deg: list = field(default_factory=lambda: [-8.0, -6.0, -4.0, -2.0, 0.0, 2.0, 4.0,
                                                   6.0, 8.0])
    model: str = "sst"
    wall_law: str = "spalding"
    preset: str = "coarse"
    half: bool = True
    max_iterations: int = 200
    cfl_max: float = 100.0
    cl_tol: float = 1e-4
    warm_start: bool = True
    warm_cfl: float = 20.0
    warm_turbulence: bool = True
    retry_diverged: bool = False
    out_of_core: bool = False
    linear_solver: str = "lu"
    checkpoint_every: int = 20
    grad_div: float = GLIDER_GRAD_DIV
    wall_inflow: str = "normal"

    def __post_init__(self):
        check_ranges("glider_case", self, {
            "speed_m_s": (0 < self.speed_m_s <= 5, "(0, 5] m/s"),
            "nu_m2_s": (0 < self.nu_m2_s < 1, "(0, 1) m^2/s"),
            "rho_kg_m3": (self.rho_kg_m3 > 0, "> 0 kg/m^3"),
            "scale": (0 <= self.scale <= 100, "[0, 100] (0: auto)"),
            "aoa_deg": (len(self.aoa_deg) > 0 and all(-20 <= a <= 20 for a in self.aoa_deg),
                        "a non-empty list in [-20, 20] deg"),
            "model": (self.model in MODELS, "|".join(MODELS)),
            "wall_law": (self.wall_law in WALL_LAWS, "|".join(WALL_LAWS)),
            "max_iterations": (self.max_iterations >= 1, ">= 1"),
            "cfl_max": (self.cfl_max >= 2, ">= 2"),
            "cl_tol": (self.cl_tol > 0, "> 0"),
            "warm_cfl": (self.warm_cfl >= 2, ">= 2"),
            "linear_solver": (self.linear_solver in LINEAR_SOLVERS, "|".join(LINEAR_SOLVERS)),
            "checkpoint_every": (self.checkpoint_every >= 0, ">= 0 pseudo steps (0: never)"),
            "grad_div": (self.grad_div >= 0, ">= 0 (0: off)"),
            "wall_inflow": (self.wall_inflow in WALL_INFLOWS, "|".join(WALL_INFLOWS)),
        })
        if self.out_of_core and self.linear_solver != "lu":
            raise ParameterError("glider_case.out_of_core", self.out_of_core,
                                 "false with linear_solver 'ilu'", "ILU keeps no LU factors")
        mesh_preset(self.preset)


SOLVER_ONLY = ("out_of_core", "linear_solver", "checkpoint_every")
"""Case fields that change how a point is computed, not the steady state it converges to: left
out of the hashes that decide whether a cached result is still valid (out of core: the same
numbers; ILU: the same to the steady tolerance; checkpoints: a start like a neighbour's flow)."""

ILU_PRESETS = ("default", "fine", "xfine")
"""Mesh presets the bench and the study solve with ``linear_solver = "ilu"`` (the fine one's LU
fits a 24 GB machine with 2 ranks only out of core, in 5 times the memory and twice the time;
the coarse one keeps the LU, whose results do not depend on the number of ranks)."""


REJECT_RISE = 10.0
"""The last restart of a diverged angle rejects pseudo steps whose residual rose above this
factor of the lowest (:meth:`GliderFlow.solve_with_restarts`)."""

UNIFORM, REJECTING = "uniform flow", "uniform flow with step rejection"
"""The restarts of a diverged angle, as its row's ``restarts`` names them."""


def resolved_scale(case: GliderCase) -> float:
    """The case's length scale factor (auto: the laboratory glider's Re at the case's speed)."""
    return case.scale if case.scale > 0 else LAB_SPEED_M_S / case.speed_m_s


def reynolds(glider: GliderGeometry, case: GliderCase) -> float:
    """Re = U L / nu on the hull length."""
    return case.speed_m_s * glider.hull_length_m / case.nu_m2_s


def friction_lines(model: GliderModel, case: GliderCase) -> dict:
    r"""Flat-plate skin-friction drag of the glider's wetted areas, laminar and turbulent.

    .. math:: C_{D,f} = \sum_{parts} c_f(Re_\ell)\, S_{wet} / S, \qquad
              Re_\ell = U \ell / \nu,

    with \ell the part's length along the flow (hull: L; wings: c; fin: its chord), the
    laminar mean (Blasius) c_f = 1.328 / \sqrt{Re_\ell} and the fully turbulent ITTC-1957
    line c_f = 0.075 / (\log_{10} Re_\ell - 2)^2. No form factor or pressure drag: the
    numbers bracket the wall-shear part of C_D (``CD_viscous``) of a flow that is laminar or
    turbulent from the leading edges.

    Returns:
        {"wetted_area_m2": {part: S_wet}, "CD_friction_laminar", "CD_friction_turbulent"}.
    """
    g = model.glider
    areas = wetted_areas_m2(model)
    lengths = {"hull": g.hull_length_m, "wing_right": g.chord_m, "wing_left": g.chord_m,
               "fin": g.fin_chord_m}
    lam = turb = 0.0
    for part, area in areas.items():
        if part == "total":
            continue
        re = case.speed_m_s * lengths[part] / case.nu_m2_s
        lam += 1.328 / math.sqrt(re) * area
        turb += 0.075 / (math.log10(re) - 2.0) ** 2 * area
    S = g.reference_area_m2
    return {"wetted_area_m2": areas, "CD_friction_laminar": lam / S,
            "CD_friction_turbulent": turb / S}


class GliderFlow:
    """The steady flow around one pitched glider on its own mesh.

    Args:
        model: the glider, its angle of attack and the box.
        case: flow and solver settings.
        comm: communicator.
        mesh_opts: mesh sizes (default: the case's preset).
    """

    def __init__(self, model: GliderModel, case: GliderCase, comm=MPI.COMM_WORLD,
                 mesh_opts: GliderMesh | None = None):
        self.model, self.case, self.comm = model, case, comm
        t0 = time.perf_counter()
        info = {}
        opts = mesh_opts or mesh_preset(case.preset)
        # meshed at unit hull length and scaled: gmsh's absolute tolerances would otherwise
        # give similar gliders (same Re, other size) slightly different meshes
        L = model.glider.hull_length_m
        unit = model.scaled(1.0 / L)
        data = mesh_from_gmsh(lambda gm: info.update(build_glider(gm, unit, opts)), comm,
                              gdim=3)
        data.mesh.geometry.x[:] *= L
        info = comm.bcast(info, root=0)
        self.mesh_info = {**info, "box_lo_m": [L * v for v in info["box_lo_m"]],
                          "box_hi_m": [L * v for v in info["box_hi_m"]]}
        self.mesh, self.tags = data.mesh, data.facet_tags
        present = _present_tags(self.tags, comm)
        self.walls = tuple(t for t in BODY_TAGS if t in present)
        U = case.speed_m_s
        boundaries = [Inlet(INLET, (U, 0.0, 0.0)), Outlet(OUTLET), Slip(SIDE, 1),
                      Slip(TOP_BOTTOM, 2),
                      *(Wall(t, case.wall_law, case.wall_inflow) for t in self.walls)]
        if SYMMETRY in present:
            boundaries.append(Slip(SYMMETRY, 1))
        turbulence = None
        if case.model == "sst":
            from fsi.fluid.rans import RANSSettings, RANSSolver
            from fsi.fluid.sst import Freestream, KOmegaSST

            freestream = Freestream().values(U, model.glider.chord_m, case.nu_m2_s)
            # the eddy-viscosity floor of the start shrinks by 0.7 per step after 20 frozen
            # ones: coarse, 0.50 m/s, 0 and 4 deg converged in 54 steps (124 s) to the C_L
            # and C_D of the default 0.85 (92 steps, 230 s) to 4 digits
            turbulence = RANSSolver(self.mesh, self.tags, case.nu_m2_s, KOmegaSST(),
                                    freestream, U,
                                    RANSSettings(initial_viscosity_ratio=100.0,
                                                 frozen_iterations=20, release_factor=0.7,
                                                 linear_solver=case.linear_solver),
                                    velocity_degree=1)
        # a factorisation every 6th step, GMRES on the current Jacobian in between: coarse,
        # 0.50 m/s, 4 deg: the same 45 steps and CL to 1e-5 in 86 s against 185 s (2 ranks);
        # chord steps (the old Jacobian itself) diverged with a factorisation every 3rd or
        # 8th step and converged with every 4th
        settings = FlowSettings(degree=1, grad_div=case.grad_div, cfl_initial=2.0,
                                cfl_growth=1.1, cfl_max=case.cfl_max, lag_tau=True,
                                steady_rtol=1e-8, divergence_factor=1e6,
                                steady_max_it=case.max_iterations, jacobian_lag=6,
                                krylov_rtol=1e-2, lu_out_of_core=case.out_of_core,
                                linear_solver=case.linear_solver,
                                krylov_max_it=ILU_MAX_IT if case.linear_solver == "ilu" else 30)
        self.flow = IncompressibleFlow(self.mesh, self.tags, case.nu_m2_s, boundaries,
                                       settings, turbulence=turbulence)
        self._cold_settings = settings
        self.restart_from_freestream()
        self._parts = self._part_nodes()
        self.setup_time_s = time.perf_counter() - t0
        self.history = []
        self.checkpoint: Path | None = None
        """Where :meth:`solve` saves the unfinished flow every ``case.checkpoint_every`` steps."""
        self.checkpoint_key = ""  # stored with it: the inputs the flow is a state of
        self._created = t0
        self.steps_taken = 0  # pseudo steps of this angle over all attempts (and a checkpoint's)
        self.resumed = None  # (step, wall time [s]) of the checkpoint this flow went on from
        # the attempts of solve_with_restarts made so far (a checkpoint carries them over)
        self.restarts: list[str] = []
        self.warm_start_failed_from: float | None = None
        self.attempt_steps = 0  # pseudo steps of the current attempt (a checkpoint's too)
        self.carried_steps = 0  # of those, made before the checkpoint this flow resumed from

    @property
    def num_cells(self) -> int:
        return self.mesh.topology.index_map(3).size_global

    def destroy(self) -> None:
        """Free the flow's PETSc solvers and matrices now (collective).

        The mesh and fields stay readable: a destroyed flow can still start a neighbour angle.
        """
        self.flow.destroy()

    def restart_from_freestream(self) -> None:
        """Uniform flow (U, 0, 0), zero pressure (and SST at its start): the cold start."""
        self.flow.start_uniform((self.case.speed_m_s, 0.0, 0.0))
        self.flow.settings = self._cold_settings
        self.started_from = None

    def start_fields(self) -> tuple:
        """What starts a neighbour: alpha [deg], pitch pivot (3,) [m], velocity, pressure.

        The fifth item is (k, ln omega) with SST, else None.
        """
        t = self.flow.turbulence
        return (self.model.alpha_deg, self.model.glider.moment_ref, self.flow.velocity(),
                self.flow.pressure(), None if t is None else (t.k, t.W))

    def start_from(self, previous: "GliderFlow | SavedStart") -> None:
        """Start from a neighbour angle's flow, turned with the body, instead of uniform flow.

        The previous mesh and velocity are rotated about the moment reference point by the
        change of pitch, R_y(da) (x' = x cos + z sin, z' = -x sin + z cos: nose up), so that
        the previous body lies on this one, and interpolated onto this mesh (non-matching,
        parallel); points outside the previous box keep the freestream. ``previous`` is left
        as it was (a 0 deg flow starts both the +2 and the -2 deg angles). With
        ``case.warm_turbulence`` the neighbour's k and ln omega are interpolated as well (else
        SST starts as from uniform flow), and the pseudo time starts at ``case.warm_cfl``.
        """
        alpha_old, x0, u_old, p_old, turb_old = previous.start_fields()
        V_old, Q_old = u_old.function_space, p_old.function_space
        geometry = V_old.mesh.geometry
        da = math.radians(self.model.alpha_deg - alpha_old)
        c, s = math.cos(da), math.sin(da)
        R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        x_old = geometry.x.copy()  # turned for the interpolation, then put back
        geometry.x[:] = (x_old - x0) @ R.T + x0
        u_old.x.array[:] = (u_old.x.array.reshape(-1, 3) @ R.T).ravel()
        found_old = fem.Function(V_old)
        found_old.x.array[:] = 1.0
        cmap = self.mesh.topology.index_map(3)
        cells = np.arange(cmap.size_local + cmap.num_ghosts, dtype=np.int32)
        u, p, found = fem.Function(self.flow.V), fem.Function(self.flow.Q), \
            fem.Function(self.flow.V)
        to_V = fem.create_interpolation_data(self.flow.V, V_old, cells, padding=1e-8)
        u.interpolate_nonmatching(u_old, cells, to_V)
        found.interpolate_nonmatching(found_old, cells, to_V)
        # the data depend on the target element's points and the source mesh only, so the
        # pressure's serve k and ln omega, P1 like it (the glider's flow is P1-P1)
        to_P1 = fem.create_interpolation_data(self.flow.Q, Q_old, cells, padding=1e-8)
        p.interpolate_nonmatching(p_old, cells, to_P1)
        turbulence = self.flow.turbulence
        carry = turb_old is not None and turbulence is not None and self.case.warm_turbulence
        if carry:
            S = turbulence.S1
            k, W, found_S = fem.Function(S), fem.Function(S), fem.Function(S)
            k.interpolate_nonmatching(turb_old[0], cells, to_P1)
            W.interpolate_nonmatching(turb_old[1], cells, to_P1)
            ones = fem.Function(turb_old[0].function_space)
            ones.x.array[:] = 1.0
            found_S.interpolate_nonmatching(ones, cells, to_P1)
        geometry.x[:] = x_old
        outside = found.x.array.reshape(-1, 3)[:, 0] < 0.5
        uu = u.x.array.reshape(-1, 3)
        uu[outside] = (self.case.speed_m_s, 0.0, 0.0)
        self.flow.w.x.array[self.flow._V_to_W] = u.x.array
        self.flow.w.x.array[self.flow._Q_to_W] = p.x.array  # 0 where not found
        self.flow.w.x.scatter_forward()
        if carry:  # after the velocity: the closure's lagged velocity is taken from the flow
            lost = found_S.x.array < 0.5
            k.x.array[lost] = turbulence.k_inf
            W.x.array[lost] = math.log(turbulence.omega_inf)
            turbulence.start_from(k.x.array, W.x.array)
        self.flow.settings = replace(self._cold_settings,
                                     cfl_initial=min(self.case.warm_cfl, self.case.cfl_max))
        self.started_from = alpha_old
        n_out = self.comm.allreduce(int(np.count_nonzero(outside[:self.flow.V.dofmap.index_map
                                                                  .size_local])), op=MPI.SUM)
        log.info("alpha %+.1f deg starts from the flow at %+.1f deg%s (%d nodes outside its "
                 "box take the freestream), CFL %g", self.model.alpha_deg, alpha_old,
                 " with its k and omega" if carry else "", n_out,
                 self.flow.settings.cfl_initial)

    def resume_from(self, saved: "SavedStart") -> None:
        """Go on from a checkpoint of this angle's unfinished solve (:meth:`solve`).

        The saved flow (and k, ln omega) as a start of the same angle, the pseudo time at the
        checkpoint's CFL number under its cap; the steps and time already spent are carried
        over (``steps_taken``, ``resumed``). The attempts of :meth:`solve_with_restarts`
        begin anew from this state.
        """
        meta = saved.meta
        self.start_from(saved)
        if "start_alpha_deg" in meta:  # where the solve began, which attempt it is in
            self.started_from = None if math.isnan(meta["start_alpha_deg"]) else \
                meta["start_alpha_deg"]
            self.restarts = [r for r in meta["restarts"].split("|") if r]
            failed = meta["warm_start_diverged_from_deg"]
            self.warm_start_failed_from = None if math.isnan(failed) else failed
        # a checkpoint from before these were stored is taken as one of the first attempt
        self.attempt_steps = self.carried_steps = int(meta.get("attempt_step", meta["step"]))
        # the case's cap, unless the checkpoint's solve had lowered it (a stalled solve's
        # continuation): then that one, if lower still
        cap = self.case.cfl_max if meta["cfl_max"] >= meta["case_cfl_max"] else \
            min(meta["cfl_max"], self.case.cfl_max)
        rejecting = bool(self.restarts) and self.restarts[-1] == REJECTING
        self.flow.settings = replace(self._cold_settings, cfl_max=cap,
                                     cfl_initial=min(meta["cfl"], cap),
                                     reject_rise=REJECT_RISE if rejecting else 0.0)
        self.steps_taken = int(meta["step"])
        self.resumed = (self.steps_taken, meta["wall_time_s"])
        log.info("alpha %+.1f deg resumes at pseudo step %d (CFL %g, cap %g) after %.0f s",
                 self.model.alpha_deg, self.steps_taken, self.flow.settings.cfl_initial, cap,
                 meta["wall_time_s"])

    def _after_step(self, it: int, cfl: float) -> None:
        """Count the pseudo step; every ``case.checkpoint_every``-th, save the flow.

        The file holds ``checkpoint_key`` (which inputs it is a state of), the step count,
        the CFL number of the next step, the cap in force and the case's cap, the time
        spent on the angle so far, and where its solve came from: the start angle of the
        attempt (NaN: uniform flow), the attempts of :meth:`solve_with_restarts` made so far
        and the warm start that diverged before them.
        """
        self.steps_taken += 1
        self.attempt_steps += 1
        every = self.case.checkpoint_every
        turbulence = self.flow.turbulence
        if self.checkpoint is None or every == 0 or self.steps_taken % every or (
                turbulence is not None and turbulence.frozen()):
            return
        spent = time.perf_counter() - self._created + (self.resumed[1] if self.resumed else 0.0)
        save_start(self, self.checkpoint, key=self.checkpoint_key, step=self.steps_taken,
                   cfl=cfl, cfl_max=self.flow.settings.cfl_max, case_cfl_max=self.case.cfl_max,
                   wall_time_s=spent, attempt_step=self.attempt_steps,
                   start_alpha_deg=_nan_if_none(self.started_from),
                   restarts="|".join(self.restarts),
                   warm_start_diverged_from_deg=_nan_if_none(self.warm_start_failed_from))
        log.info("alpha %+.1f deg: checkpoint at pseudo step %d (%s)", self.model.alpha_deg,
                 self.steps_taken, self.checkpoint.name)

    def _part_nodes(self) -> list:
        """(name, coordinates, indices in the mixed state) of the wall nodes of each part.

        A node on the line where two parts meet (wing root on the hull) belongs to the first:
        counted in both, its force would be counted twice in the total (8 % of the lift on the
        tiny mesh).
        """
        names = {HULL: "hull", WING_RIGHT: "wing_right", WING_LEFT: "wing_left", FIN: "fin"}
        parts, claimed = [], np.zeros(0, dtype=np.int64)
        for tag in self.walls:
            x, in_W = self.flow.wall_nodes(tag)
            new = ~np.isin(in_W[:, 0], claimed)
            claimed = np.concatenate([claimed, in_W[new, 0]])
            parts.append((names[tag], x[new], in_W[new]))
        return parts

    def loads(self) -> dict:
        """Forces [N] and moments [N m] on the whole glider and on each part.

        Returns:
            {"total": {"F": (3,), "M": (3,)}, "hull": ..., "wing_right": ..., ...}; on a half
            model the totals are of the whole (mirrored) glider.
        """
        x0 = self.model.glider.moment_ref  # the pitch pivot
        reactions = self.flow.reactions(self.case.rho_kg_m3)
        out = {}
        F_tot, M_tot = np.zeros(3), np.zeros(3)
        for name, x, in_W in self._parts:
            f = reactions[in_W]
            F = self.comm.allreduce(f.sum(axis=0), op=MPI.SUM)
            M = self.comm.allreduce(np.cross(x - x0, f).sum(axis=0), op=MPI.SUM)
            out[name] = {"F": F, "M": M}
            F_tot += F
            M_tot += M
        if self.model.half:  # the mirror image (y -> -y) adds F_x, F_z, M_y; cancels the rest
            F_tot = 2 * F_tot * np.array([1.0, 0.0, 1.0])
            M_tot = 2 * M_tot * np.array([0.0, 1.0, 0.0]) + 0.0  # no negative zeros
        out["total"] = {"F": F_tot, "M": M_tot}
        return out

    def coefficients(self) -> dict:
        g, U = self.model.glider, self.case.speed_m_s
        qS = 0.5 * self.case.rho_kg_m3 * U**2 * g.reference_area_m2
        loads = self.loads()
        F, M = loads["total"]["F"], loads["total"]["M"]
        co = {"CL": F[2] / qS, "CD": F[0] / qS, "CY": F[1] / qS,
              "CM_pitch": M[1] / (qS * g.chord_m), "CM_roll": M[0] / (qS * g.span_m)}
        co["eta"] = co["CL"] / co["CD"] if co["CD"] != 0 else float("nan")
        fp = self.flow.pressure_force(self.walls, self.case.rho_kg_m3)
        if self.model.half:
            fp = 2 * fp
        co["CD_pressure"] = fp[0] / qS
        co["CD_viscous"] = co["CD"] - co["CD_pressure"]
        share = 2.0 if self.model.half else 1.0
        for name, part in loads.items():
            if name != "total":
                co[f"CL_{name}"] = share * part["F"][2] / qS
                co[f"CD_{name}"] = share * part["F"][0] / qS
        return co

    def wing_reversed_flow(self) -> dict:
        """Parts of the wings' surface under reversed near-wall flow (separation).

        :meth:`~fsi.fluid.ns.IncompressibleFlow.reversed_flow` on both wings with the
        freestream direction +x, split into the upper (outward normal up, +z) and lower
        surfaces: ``wing_reversed_upper`` and ``wing_reversed_lower``, area fractions in
        [0, 1]. On the suction side (upper for positive lift) it is the separated part; the
        pressure side has the small forward-running strip between stagnation line and
        leading edge.
        """
        wings = tuple(t for t in self.walls if t in (WING_RIGHT, WING_LEFT))
        f = self.flow.reversed_flow(wings, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        return {"wing_reversed_upper": f["upper"], "wing_reversed_lower": f["lower"]}

    def wall_leak(self) -> dict:
        """The parts of C_D and C_L that are momentum flowing into the faceted weak walls.

        :meth:`~fsi.fluid.ns.IncompressibleFlow.wall_inflow_force`, first order in h:
        ``CD - CD_leak`` is the drag of the walls' traction alone. For the row, not the
        monitor of every pseudo step.
        """
        g, U = self.model.glider, self.case.speed_m_s
        qS = 0.5 * self.case.rho_kg_m3 * U**2 * g.reference_area_m2
        f_in = self.flow.wall_inflow_force(self.walls, self.case.rho_kg_m3)
        if self.model.half:
            f_in = 2 * f_in
        return {"CD_leak": f_in[0] / qS, "CL_leak": f_in[2] / qS}

    def turbulent_walls(self) -> dict:
        """Parts of the wings' and the hull's surface under a turbulent boundary layer.

        :meth:`~fsi.fluid.ns.IncompressibleFlow.turbulent_fraction` (near-wall nu_t > nu),
        upper (+z) and lower surfaces: ``wing_turbulent_upper``/``_lower`` and
        ``hull_turbulent_upper``/``_lower``, area fractions in [0, 1]. Empty for laminar flow.
        At a wing chord Reynolds number of 3e4 SST's boundary layers are laminar over much of
        the wings (coarse, 6 deg: 98 % of the lower surface), so the model is not fully
        turbulent here.
        """
        wings = tuple(t for t in self.walls if t in (WING_RIGHT, WING_LEFT))
        out = {}
        for name, tags in (("wing", wings), ("hull", (HULL,))):
            f = self.flow.turbulent_fraction(tags, (0.0, 0.0, 1.0))
            out |= {f"{name}_turbulent_{side}": v for side, v in f.items()}
        return out

    def _monitor(self) -> np.ndarray:
        co = self.coefficients()
        return np.array([co["CL"], co["CD"]])

    def solve_with_restarts(self) -> dict:
        """:meth:`solve`; where it diverges, again from uniform flow; where it stalls, on.

        The restarts, each only if the one before diverged:

        1. from the start set (a neighbour's flow, or uniform flow);
        2. from uniform flow, if 1 started from a neighbour (coarse, 0.50 m/s: 8 deg diverged
           from the 6 deg flow and converged from uniform flow in 73 steps);
        3. from uniform flow with step rejection (``FlowSettings.reject_rise`` =
           ``REJECT_RISE``; coarse, 0.26 m/s: +6 deg diverged from uniform flow at pseudo step
           47 and converged with rejection in 80 steps, 2 of them rejected, to the C_L and
           C_D of the 0.50 m/s polar's warm start to 4 digits).

        An attempt that uses up its ``max_iterations`` pseudo steps without diverging
        (:meth:`solve`; stalled: on the soft glider at 0.55 m/s the residual stops at about
        1e-6 and C_L cycles by +-0.0015 with a period of about 30 steps at the CFL cap 100),
        the pseudo time goes on from its last state (or an earlier one with a lower residual,
        :func:`~fsi.fluid.ns.continue_stalled`) with the cap lowered by
        ``STALL_CFL_FACTOR``, for up to ``max_iterations`` more steps, if the lowered cap is
        still >= 2 (measured at 60 mL, 4 deg: after 200 steps cycling at the cap 100 it
        converged in 26 more at the cap 30, to C_L 2.6e-4 from where the cap 30 from the 2 deg
        flow converges in 34 steps). No restart follows it.

        A point that converges in an attempt is what the attempts before it would give, and
        the stalled continuation only follows a point that did not converge, so a converged
        result cached from before step 3 or the continuation existed is still the result of
        this method. The row's ``wall_time_s`` counts every attempt; ``iterations`` counts
        the steps of a stalled attempt and its continuation together;
        ``warm_start_diverged_from_deg`` and ``restarts`` say which attempts were made. A flow
        resumed from a checkpoint (:meth:`resume_from`) goes on in the attempt the checkpoint
        was taken in, whose steps before it ``iterations`` includes.
        """
        row = self.solve()
        solving = row["wall_time_s"] - self.setup_time_s
        restarts = self.restarts  # after a checkpoint: the attempts made before it
        if not restarts:
            self.warm_start_failed_from = self.started_from
        failed_from = self.warm_start_failed_from
        plain = self._cold_settings  # the restarts are from uniform flow: CFL from 2
        attempts = [(UNIFORM, 0.0)] if failed_from is not None else []
        attempts = [(a, rise) for a, rise in attempts + [(REJECTING, REJECT_RISE)]
                    if a not in restarts]
        for attempt, reject_rise in attempts:
            if row["iterations"] >= 0:
                break
            log.warning("alpha %+.1f deg diverged: again from %s", self.model.alpha_deg,
                        attempt)
            self.restart_from_freestream()
            self.flow.settings = replace(plain, reject_rise=reject_rise)
            restarts.append(attempt)  # before the solve: its checkpoints carry it
            self.attempt_steps = self.carried_steps = 0
            row = self.solve()
            solving += row["wall_time_s"] - self.setup_time_s
        if row["iterations"] > 0:  # the steps of its attempt before a checkpoint
            row["iterations"] += self.carried_steps
        restarts = list(restarts)
        self.restarts, self.warm_start_failed_from = [], None  # this solve is done
        self.attempt_steps = self.carried_steps = 0
        if "continued" in row:  # only the last attempt can have stalled: it did not diverge
            restarts.append(row.pop("continued"))
        self.flow.settings = plain
        if restarts:
            row["wall_time_s"] = solving + self.setup_time_s  # every attempt, one mesh
            row["restarts"] = restarts
            if failed_from is not None:
                row["warm_start_diverged_from_deg"] = failed_from
        return row

    def solve(self) -> dict:
        """Converge the steady flow; a diverging solve gives NaN coefficients, not an error.

        A solve that stalls goes on with a lower CFL cap from where it stopped
        (:func:`~fsi.fluid.ns.continue_stalled`, from ``case.warm_cfl``); the row then has
        ``continued``.
        """
        t0 = time.perf_counter()
        try:
            def steady():
                return self.flow.solve_steady(monitor=self._monitor,
                                              monitor_tol=self.case.cl_tol,
                                              after_step=self._after_step)

            report = steady_with_retry(self.flow, steady) if self.case.retry_diverged \
                else steady()
            report = continue_stalled(self.flow, report, steady, cfl_initial=self.case.warm_cfl)
            converged, its = report.converged, report.iterations
            self.history = report.history
        except ConvergenceError as exc:
            log.warning("alpha = %g deg: %s", self.model.alpha_deg, exc)
            converged, its = False, -1
        co = {**self.coefficients(), **self.wall_leak(), **self.wing_reversed_flow(),
              **self.turbulent_walls()}
        if its < 0:
            co = {k: float("nan") for k in co}
        # how much CL still moved over the last monitor window (0 when converged by residual)
        last = [h["monitor"][0] for h in self.history[-MONITOR_WINDOW - 1:] if "monitor" in h]
        co["CL_spread"] = float(np.ptp(last)) if len(last) > 1 and its > 0 else float("nan")
        row = {"alpha_deg": self.model.alpha_deg, **co, "converged": converged,
               "iterations": its, "wall_time_s": time.perf_counter() - t0 + self.setup_time_s,
               "num_cells": self.num_cells, "num_dofs": self.flow.num_dofs(),
               "peak_memory_MB": peak_memory_mb(self.comm),
               "linear_solver": self.case.linear_solver, "cfl_max": self.case.cfl_max,
               **{f"wall_y_plus_{k}": v for k, v in self.flow.wall_y_plus_summary().items()},
               "start_alpha_deg": float("nan") if self.started_from is None
               else self.started_from}
        if its > 0 and report.continued_from:  # popped into "restarts" by the caller
            row["continued"] = (f"on from step {report.continued_from} with CFL cap "
                                f"{report.continued_cfl_max:g}"
                                + (" (diverged)" if report.continuation_diverged else ""))
        turbulent = "" if "wing_turbulent_upper" not in row else (
            f", turbulent upper {100 * row['wing_turbulent_upper']:.0f} % "
            f"lower {100 * row['wing_turbulent_lower']:.0f} %")
        log.info("alpha %+5.1f deg: CL %+.4f CD %.4f (leak %.4f) CM %+.4f L/D %+.2f, wing "
                 "reversed flow upper %.1f %% lower %.1f %%%s (%s, %d it, %.0f s, %d cells)",
                 row["alpha_deg"], row["CL"], row["CD"], row["CD_leak"], row["CM_pitch"],
                 row["eta"],
                 100 * row["wing_reversed_upper"], 100 * row["wing_reversed_lower"], turbulent,
                 "converged" if converged else "NOT converged", its, row["wall_time_s"],
                 row["num_cells"])
        return row

    def write_fields(self, path) -> None:
        """Velocity and pressure as VTX (ParaView)."""
        from fsi.results import write_vtx

        write_vtx(Path(path), [self.flow.velocity(), self.flow.pressure()])


# -- warm starts kept on disk ----------------------------------------------------------------
#
# A polar starts each angle from its neighbour's converged flow. An interrupted polar that
# resumes has no neighbour in memory, and from uniform flow some angles diverge that converge
# from their neighbour (coarse, 0.26 m/s after a restart: +-6 deg). So each converged angle
# also writes its P1 mesh, velocity, pressure and SST's k and ln omega (rank 0, nodes by gmsh
# index), and a resumed polar starts from that file as the uninterrupted one would from memory.


def _at_nodes(space, f, geo: np.ndarray, n_nodes: int) -> np.ndarray:
    """Values of the P1 function ``f`` at the local geometry nodes.

    P1 dofs and geometry nodes follow the same reference vertex order in each cell.
    """
    bs = space.dofmap.index_map_bs
    out = np.empty((n_nodes, bs))
    out[geo.ravel()] = f.x.array.reshape(-1, bs)[space.dofmap.list.ravel()]
    return out


def save_start(flow: GliderFlow, path: Path, **meta: float | str) -> None:
    """Write the flow of ``flow`` as a warm start file ``path`` (.npz, collective).

    Nodes are numbered by their mesh-input (gmsh) index, so the file does not depend on the
    partition. ``meta``: numbers stored with it (a checkpoint's step, CFL number, time), read
    back as :attr:`SavedStart.meta`.
    """
    mesh = flow.mesh
    geo = mesh.geometry.dofmaps[0]
    n_nodes = mesh.geometry.x.shape[0]
    n_owned = mesh.geometry.index_map().size_local
    ids = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    nodal = {"u": _at_nodes(flow.flow.V, flow.flow.velocity(), geo, n_nodes),
             "p": _at_nodes(flow.flow.Q, flow.flow.pressure(), geo, n_nodes)[:, 0]}
    turbulence = flow.flow.turbulence
    if turbulence is not None:
        nodal["k"] = _at_nodes(turbulence.S1, turbulence.k, geo, n_nodes)[:, 0]
        nodal["W"] = _at_nodes(turbulence.S1, turbulence.W, geo, n_nodes)[:, 0]
    n_cells = mesh.topology.index_map(3).size_local
    local = {"id": ids[:n_owned], "x": mesh.geometry.x[:n_owned],
             **{key: v[:n_owned] for key, v in nodal.items()}, "cells": ids[geo[:n_cells]]}
    parts = flow.comm.gather(local, root=0)
    if flow.comm.rank == 0:
        node = np.concatenate([q["id"] for q in parts])
        order = np.argsort(node)
        data = {k: np.concatenate([q[k] for q in parts])[order] for k in ("x", *nodal)}
        data["cells"] = np.searchsorted(node[order], np.concatenate([q["cells"] for q in parts]))
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez(tmp, alpha_deg=flow.model.alpha_deg, moment_ref=flow.model.glider.moment_ref,
                 **data, **{f"meta_{k}": v for k, v in meta.items()})
        tmp.replace(path)
    flow.comm.barrier()


class SavedStart:
    """A warm start read back from :func:`save_start` (collective).

    The P1 mesh, velocity, pressure (and SST's k and ln omega) of a converged angle, for
    :meth:`GliderFlow.start_from`, or of a checkpoint, for :meth:`GliderFlow.resume_from`;
    ``meta`` holds the numbers :func:`save_start` stored with it.
    """

    def __init__(self, path: Path, comm=MPI.COMM_WORLD):
        import basix.ufl
        import dolfinx
        import ufl

        data = np.load(path) if comm.rank == 0 else None
        x = data["x"] if data is not None else np.zeros((0, 3))
        cells = data["cells"] if data is not None else np.zeros((0, 4), dtype=np.int64)
        self.alpha_deg, pivot, self.meta = comm.bcast(
            (float(data["alpha_deg"]), data["moment_ref"].tolist(),
             {k[5:]: data[k].item() for k in data.files if k.startswith("meta_")})
            if data is not None else None, root=0)
        self.moment_ref = np.array(pivot)
        element = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
        mesh = dolfinx.mesh.create_mesh(comm, cells.astype(np.int64), ufl.Mesh(element), x)
        # the file index of each local geometry node; P1 dofs and geometry nodes follow the
        # same reference vertex order in each cell
        wanted = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
        geo = mesh.geometry.dofmaps[0]
        self._u = fem.Function(fem.functionspace(mesh, ("Lagrange", 1, (3,))))
        S = fem.functionspace(mesh, ("Lagrange", 1))
        self._p = fem.Function(S)
        fields = [(self._u, "u"), (self._p, "p")]
        # files of laminar flows (and those written before k and omega were kept) have none
        if comm.bcast(data is not None and "k" in data.files, root=0):
            self._turb = (fem.Function(S), fem.Function(S))
            fields += [(self._turb[0], "k"), (self._turb[1], "W")]
        else:
            self._turb = None
        for f, key in fields:
            values = comm.bcast(data[key] if data is not None else None, root=0)
            dofmap, bs = f.function_space.dofmap, f.function_space.dofmap.index_map_bs
            arr = f.x.array.reshape(-1, bs)
            arr[dofmap.list.ravel()] = values[wanted[geo.ravel()]].reshape(-1, bs)

    def start_fields(self) -> tuple:
        """As :meth:`GliderFlow.start_fields` (copies: :meth:`GliderFlow.start_from` turns them)."""
        u, p = fem.Function(self._u.function_space), fem.Function(self._p.function_space)
        u.x.array[:] = self._u.x.array
        p.x.array[:] = self._p.x.array
        return self.alpha_deg, self.moment_ref, u, p, self._turb


def _nan_if_none(value: float | None) -> float:
    return float("nan") if value is None else float(value)


def peak_memory_mb(comm) -> float:
    """Sum over the ranks of each process's peak resident memory so far [MB] (Linux)."""
    import resource

    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                          op=MPI.SUM)


def _present_tags(tags, comm) -> set:
    local = set(np.unique(tags.values).tolist())
    return set().union(*comm.allgather(local))
