r"""Two-way coupled soft wing: chamber pressure plus the hydrodynamic load.

For each angle of attack and each inflation (the paper's 0, 15, 30, 60, 90, 120 mL, with the
pressures of its Table II and, for 15 mL, of its fit):

* **one-way**: the chamber pressure alone deforms the section (no hydrodynamic load), the
  flow is solved on that shape: the paper's procedure;
* **two-way**: the flow's nodal forces load the wetted surface, the structure deforms further,
  the fluid mesh follows; Dirichlet-Neumann iterations (:mod:`fsi.coupling.partitioned`) until
  the interface displacement is stationary.

Both give the trailing-edge deflection, the maximum camber, CL, CD, CL/CD; the two-way run also
its coupling iterations. The flow is the section solver of :mod:`fsi.fluid.polar` (SST by
default) with the wall split at the end of the rigid leading-edge insert: the part aft of it is
the coupling interface. Angles rotate the freestream; every solve starts from the previous
converged state (of the previous inflation, then of the previous angle). A static flow solve
that fails, the one-way one or one inside a coupling iteration, starts again from uniform
flow on its shape, then with a lower CFL cap (:class:`SectionInterface`).
"""

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fsi.coupling.accelerators import CouplingSettings
from fsi.coupling.meshmotion import MeshMotion
from fsi.coupling.partitioned import CouplingError, PartitionedFSI
from fsi.errors import ConvergenceError, ParameterError, check_ranges
from fsi.fluid.airfoil import AirfoilMesh
from fsi.fluid.interface import FlowInterface
from fsi.fluid.polar import SOFT_WALL, PolarCase, SectionFlow, write_surface
from fsi.geometry import softwing as sw
from fsi.results import write_json
from fsi.solid.interface import SolidInterface
from fsi.solid.solver import SolverSettings
from fsi.solid.wing import SoftWingSolid, WingSolidOptions

log = logging.getLogger("fsi.coupling")

INFLATION_RANGE_ML = (0.0, 120.0)


def inflation_pressure_Pa(volume_mL: float) -> float:
    """Chamber pressure of an inflation: the paper's Table II, else its quadratic fit [Pa].

    Fit: P = -0.025 I^2 + 0.7273 I - 0.1543 with I in 10 mL and P in 10 kPa (0 at 0 mL).
    """
    lo, hi = INFLATION_RANGE_ML
    if not lo <= volume_mL <= hi:
        raise ParameterError("couple.inflation_mL", volume_mL, f"[{lo:g}, {hi:g}] mL")
    from fsi.solid.study import paper_data

    table = paper_data()["soft_wing"]["inflation_table"]
    for v, p in zip(table["inflation_mL"], table["pressure_kPa"], strict=True):
        if math.isclose(v, volume_mL):
            return 1e3 * p
    return max(paper_fit_pressure_Pa(volume_mL), 0.0)


def paper_fit_pressure_Pa(volume_mL: float) -> float:
    """The paper's quadratic fit P(I) [Pa] at an inflation [mL] (unclipped: -1.5 kPa at 0).

    P = c2 I^2 + c1 I + c0 with I in 10 mL and P in 10 kPa; the coefficients are the paper's
    (``fsi/data/paper.json``).
    """
    from fsi.solid.study import paper_data

    c2, c1, c0 = paper_data()["soft_wing"]["pressure_fit"]["coefficients_I2_I1_I0"]
    i = volume_mL / 10.0
    return 1e4 * (c2 * i**2 + c1 * i + c0)


@dataclass
class CoupleCase:
    """The two-way soft-wing study.

    Attributes:
        speed_m_s: freestream speed [m/s] (paper: 0.25 and 0.40; Re = U c / nu).
        nu_m2_s: kinematic viscosity [m^2/s].
        rho_kg_m3: water density [kg/m^3].
        aoa_deg: angles of attack [deg], each in [-15, 15].
        inflation_mL: inflations [mL], each in [0, 120] (pressure from the paper's table/fit).
        model: "sst" or "laminar".
        solid_mesh: "coarse", "default" or "fine" (the wing's solid mesh preset).
        max_flow_iterations: pseudo time steps per flow solve.
        cl_tol: a flow solve has converged when CL changed less than this over 10 iterations,
        cd_tol: ... and CD less than this (at 0 deg CL is converged by symmetry at once while
            CD still drifts: without it, CD fell by 0.0007 between one-way and two-way at 0 deg
            and 0 mL on an unchanged shape, measured).
        unsteady_time_c: if > 0, a flow solve whose steady iteration does not settle is a
            time mean instead: the flow is marched on the fixed shape for this many
            convective times c/U (unsteady RANS), and the structure is loaded by the mean
            nodal forces over the second half (the coefficients are the means too). The
            rest of that point's coupling iterations march as well. 0: off.
        unsteady_dt_c: the time step of those marches [c/U].
        cfl_max: the flow's pseudo-time CFL cap, >= 2, or 0 (default) for the section's own
            (200 with SST; ``PolarCase.cfl_max``).
    """

    speed_m_s: float = 0.40
    nu_m2_s: float = 1.0e-6
    rho_kg_m3: float = 1000.0
    aoa_deg: list = field(default_factory=lambda: [0.0, 4.0, 8.0])
    inflation_mL: list = field(default_factory=lambda: [0.0, 15.0, 30.0, 60.0, 90.0, 120.0])
    model: str = "sst"
    solid_mesh: str = "coarse"
    max_flow_iterations: int = 300
    cl_tol: float = 1e-4
    cd_tol: float = 1e-5
    unsteady_time_c: float = 0.0
    unsteady_dt_c: float = 0.02
    cfl_max: float = 0.0

    def __post_init__(self):
        lo, hi = INFLATION_RANGE_ML
        check_ranges("couple", self, {
            "speed_m_s": (0 < self.speed_m_s <= 5, "(0, 5] m/s"),
            "nu_m2_s": (self.nu_m2_s > 0, "> 0 m^2/s"),
            "rho_kg_m3": (500 <= self.rho_kg_m3 <= 2000, "[500, 2000] kg/m^3"),
            "aoa_deg": (bool(self.aoa_deg) and all(-15 <= a <= 15 for a in self.aoa_deg),
                        "angles in [-15, 15] deg"),
            "inflation_mL": (bool(self.inflation_mL)
                             and all(lo <= v <= hi for v in self.inflation_mL),
                             f"volumes in [{lo:g}, {hi:g}] mL"),
            "model": (self.model in ("sst", "laminar"), "sst|laminar"),
            "solid_mesh": (self.solid_mesh in sw.MESH_PRESETS_M, "|".join(sw.MESH_PRESETS_M)),
            "max_flow_iterations": (self.max_flow_iterations >= 1, ">= 1"),
            "cl_tol": (self.cl_tol > 0, "> 0"),
            "cd_tol": (self.cd_tol > 0, "> 0"),
            "unsteady_dt_c": (0 < self.unsteady_dt_c <= 0.5, "(0, 0.5] c/U"),
            "cfl_max": (self.cfl_max >= 2 or self.cfl_max == 0, ">= 2, or 0 for the default"),
            "unsteady_time_c": (self.unsteady_time_c == 0
                                or self.unsteady_time_c >= 10 * self.unsteady_dt_c,
                                f"0 (off) or >= 10 steps ({10 * self.unsteady_dt_c:g} c/U)"),
        })


def default_coupling() -> CouplingSettings:
    """Coupling of the soft wing: IQN-ILS without reuse, 1e-3 of the interface displacement.

    The SST solves are converged on the lift (1e-4 over 10 iterations), so the loads carry
    noise of that order: with a tolerance of 1e-4 the iteration went on for 6 more
    iterations on it (measured at alpha 4 deg, 0 mL). Each inflation is a different static
    problem: IQN-ILS columns reused from the previous one (built from those noise-level
    iterations) sent the next one wandering for 5 iterations; without reuse both converge in
    3 (measured, alpha 4 deg, 0 and 60 mL).
    """
    return CouplingSettings(accelerator="iqn-ils", omega=0.5, reuse=0, rel_tol=1e-3,
                            abs_tol=1e-6, max_iterations=20)


def coarse_fluid_mesh() -> AirfoilMesh:
    """The demo's airfoil mesh: 20 chords, 80 cells per surface."""
    return AirfoilMesh(farfield_chords=20.0, surface_cells=80, growth=1.2, h_far=3.0)


CASE_TABLES = {"couple": CoupleCase, "mesh": AirfoilMesh, "coupling": CouplingSettings}
"""Tables of a coupling case file (``fsi couple CASE.toml``)."""


class SectionInterface(FlowInterface):
    """The section flow's coupling adapter, whose failed static solves start again.

    A static solve that fails (diverges, or does not converge and has no time mean to fall
    back on) is solved again on the same shape from uniform flow, then from uniform flow
    with a lower CFL cap (:meth:`~fsi.fluid.polar.SectionFlow.solve_or_start_cold`). The
    one-way flow of a point and the flows of its coupling iterations alike: in 0.6.1's
    paper study seven points (0.25 m/s, 0 deg, 60 and 90 mL; 0.40 m/s, 8 deg, 60 and 90 mL,
    and 10 deg, 30 to 90 mL) had a converged one-way flow and stopped in a coupling
    iteration (the 2nd to the 6th) whose flow, started from the previous iteration's on the
    moved shape, stalled (|R| 6e-7 to 2e-5 after 600 pseudo steps) or failed its linear
    solve. Not yet a cure for them: at 0.40 m/s, 8 deg, 60 mL the flow of iteration 2
    stalled from all three starts (measured; README, "The paper study").

    :attr:`restarts` lists the solves since :meth:`new_point` that restarted, as (k, the
    restart's name) for its k-th static solve: the one-way flow is the first, and as the
    first coupling iteration takes its forces, the k-th is the flow of coupling iteration k.

    Args:
        section: the section flow; its ``flow`` is the flow solved.
        motion, tags, rho_kg_m3, time_mean: as :class:`~fsi.fluid.interface.FlowInterface`
            (the steady solve is the section's lift-monitored ``converge``).
    """

    def __init__(self, section: SectionFlow, motion, tags: tuple[int, ...], rho_kg_m3: float,
                 time_mean=None):
        super().__init__(section.flow, motion, tags, rho_kg_m3, steady=section.converge,
                         time_mean=time_mean)
        self.section = section
        self.new_point("the flow")

    def new_point(self, what: str) -> None:
        """The next solves are of a new coupled point ``what`` (named in the log)."""
        self.what, self.solves, self.restarts = what, 0, []
        self.try_steady_again()

    def solve(self, displacement: np.ndarray, dt: float | None = None) -> np.ndarray:
        if dt is not None:  # a time step is not restarted: its start is the last step's end
            return super().solve(displacement, dt)
        self.solves += 1
        forces = self.section.solve_or_start_cold(
            lambda: FlowInterface.solve(self, displacement),
            f"{self.what}, static flow solve {self.solves}", after_restart=self.try_steady_again)
        if self.section.last_restart is not None:
            self.restarts.append((self.solves, self.section.last_restart))
        return forces


class SoftWingFSI:
    """The coupled problem for one section flow and one wing structure."""

    def __init__(self, case: CoupleCase, mesh_opts: AirfoilMesh | None = None,
                 coupling: CouplingSettings | None = None, comm=MPI.COMM_WORLD):
        self.case, self.comm = case, comm
        self.coupling = coupling or default_coupling()
        self.section = sw.SoftWingSection()
        c = self.section.chord_m
        polar = PolarCase(profile="naca0016", chord_m=c, speed_m_s=case.speed_m_s,
                          nu_m2_s=case.nu_m2_s, aoa_deg=list(case.aoa_deg), model=case.model,
                          max_iterations=case.max_flow_iterations, cl_tol=case.cl_tol,
                          cd_tol=case.cd_tol, cfl_max=case.cfl_max)
        self.flow = SectionFlow(polar, mesh_opts, comm, profile=self.section.profile(),
                                soft_from_x_m=self.section.insert_x_over_c * c)
        self.motion = MeshMotion(self.flow.mesh, self.flow.tags, (SOFT_WALL,))
        self.flow_interface = SectionInterface(
            self.flow, self.motion, (SOFT_WALL,), case.rho_kg_m3,
            time_mean=self._time_mean if case.unsteady_time_c > 0 else None)
        self.wing = None
        self.driver = None

    def _time_mean(self, nodal_forces) -> tuple[np.ndarray, dict]:
        """March the flow on the current shape: the mean of ``nodal_forces()``, and the rest.

        The mean is over the second half of the march; the rest is the march's result
        (:meth:`~fsi.fluid.polar.SectionFlow.march`) without its history.

        Raises:
            ConvergenceError: if the march stopped before ``case.unsteady_time_c``.
        """
        case = self.case
        log.info("alpha %g deg: the steady flow did not settle; marching %g c/U in steps of "
                 "%g c/U for its time mean", self.flow.alpha, case.unsteady_time_c,
                 case.unsteady_dt_c)
        march = self.flow.march(case.unsteady_time_c, case.unsteady_dt_c, observe=nodal_forces)
        if not march["complete"]:
            raise ConvergenceError(f"flow: the unsteady march stopped at t = "
                                   f"{march['time_c']:.4g} of {case.unsteady_time_c:g} c/U")
        log.info("alpha %g deg: time mean CL %.4f +- %.4f, CD %.5f +- %.5f (%d steps, %d "
                 "iterations)", self.flow.alpha, march["CL"], march["CL_std"], march["CD"],
                 march["CD_std"], march["steps"], march["iterations"])
        return march.pop("observed_mean"), {k: v for k, v in march.items() if k != "history"}

    def destroy(self) -> None:
        """Free the flow's and the mesh motion's PETSc solvers now (collective)."""
        self.flow.flow.destroy()
        self.motion.destroy()

    def new_structure(self) -> None:
        """A fresh, undeformed wing structure (for a new angle of attack)."""
        self.wing = SoftWingSolid(
            self.section, WingSolidOptions(mesh=self.case.solid_mesh),
            SolverSettings(), self.comm)
        self.structure = SolidInterface(self.wing.solid, self.wing.traction, (sw.WETTED,))
        self.driver = PartitionedFSI(self.flow_interface, self.structure, self.coupling,
                                     self.comm)

    def _shape(self) -> dict:
        prof = self.wing.deformed_profile()
        cam = self.wing.camber(prof)
        te = self.wing.te_displacement()
        return {"te_dx_m": float(te[0]), "te_dy_m": float(te[1]),
                "max_camber_m": cam["max_camber_m"], "chord_angle_deg": cam["chord_angle_deg"],
                "profile_upper_m": prof["upper"].tolist(),
                "profile_lower_m": prof["lower"].tolist()}

    def _coefficients(self) -> dict:
        """The section's coefficients and where it separates.

        C_L, C_D (with its pressure and viscous parts), C_M, C_L/C_D, and the reversed-flow
        fractions of the upper and lower surfaces; ``flow`` "steady", or "time mean" (then
        the coefficients are the march's means, with ``CL_std`` and ``CD_std``, and the
        reversed-flow fractions those at its end).
        """
        co = self.flow.coefficients()
        extra = {"flow": "steady"}
        if self.flow_interface.marching:
            march = self.flow_interface.mean_summary
            co = {k: march[k] for k in co}
            extra = {"flow": "time mean", "CL_std": march["CL_std"], "CD_std": march["CD_std"],
                     "march_time_c": march["time_c"], "march_steps": march["steps"]}
        return {**co, "CL_CD": co["CL"] / co["CD"] if co["CD"] else float("nan"),
                **self.flow.reversed_flow(), **extra}

    def run_point(self, alpha_deg: float, volume_mL: float) -> dict:
        """One-way and two-way results at one angle and inflation.

        The structure's current state (the previous inflation) is the starting point.
        """
        t0 = time.perf_counter()
        self.flow.set_alpha(alpha_deg)
        pressure = inflation_pressure_Pa(volume_mL)
        # one-way: the chamber pressure alone (the hydrodynamic load removed); an unloaded
        # fresh structure is already there (its residual is round-off: nothing to solve)
        loaded = self.comm.allreduce(bool(np.any(self.structure.traction.x.array)), op=MPI.LOR)
        if loaded or pressure != self.wing.pressure_Pa:
            self.structure.set_forces(np.zeros_like(self.structure.points))
            inflation = self.wing.inflate(pressure)
            if not inflation.converged:
                raise ConvergenceError(f"inflation to {pressure:g} Pa: {inflation.message}")
        self.driver.restart_from_structure()
        self.flow_interface.new_point(f"alpha {alpha_deg:g}, {volume_mL:g} mL")
        one_shape = self._shape()
        wall = self.driver.to_fluid.consistent(self.driver.x.reshape(-1, 2))
        # from the previous shape's flow the jump can be too large (0.25 m/s, 0 deg, 30 -> 60
        # mL diverged): then again from uniform flow on the new shape (SectionInterface)
        self.flow_interface.solve(wall)
        if self.flow.last_restart is not None:
            one_shape["flow_restarted"] = self.flow.last_restart
        one = {**one_shape, **self._coefficients()}
        # two-way
        record = {"alpha_deg": float(alpha_deg), "inflation_mL": float(volume_mL),
                  "pressure_Pa": pressure, "one_way": one}
        try:
            result = self.driver.solve_static(flow_is_current=True)
            converged, history = True, result.history
        except CouplingError as exc:
            # the record says why: a flow that stopped inside the window (both solvers back
            # at its start, so two_way is the one-way state) or too many iterations
            log.warning("alpha %g, %g mL: %s", alpha_deg, volume_mL, exc)
            converged, history = False, exc.history
            record["error"] = str(exc)
        two = {**self._shape(), **self._coefficients()}
        record["flow_restarts"] = [{"iteration": k, "restart": name}
                                   for k, name in self.flow_interface.restarts if k > 1]
        record.update(two_way=two, converged=converged, coupling_iterations=len(history),
                      coupling_history=history, accelerator=self.coupling.accelerator,
                      force_balance=self.driver.balance(),
                      wall_time_s=time.perf_counter() - t0)
        log.info("alpha %+5.1f deg, %5.1f mL (%.1f kPa): TE dy %.2f -> %.2f mm, CL %.4f -> "
                 "%.4f, CD %.5f -> %.5f, reversed flow upper %.1f -> %.1f %% (%s, %d coupling "
                 "iterations, %.0f s)", alpha_deg,
                 volume_mL, pressure / 1e3, 1e3 * one["te_dy_m"], 1e3 * two["te_dy_m"],
                 one["CL"], two["CL"], one["CD"], two["CD"], 100 * one["reversed_upper"],
                 100 * two["reversed_upper"],
                 "converged" if converged else "NOT converged", len(history),
                 record["wall_time_s"])
        return record


def run_couple(parts: dict, out, comm=MPI.COMM_WORLD) -> list[dict]:
    """Run the study of a case (tables ``couple``, ``mesh``, ``coupling``); write ``out``.

    Writes couple.json (every point, one-way and two-way, coupling histories), couple.csv,
    case.toml (the resolved case with a results table), a PNG of both profiles per point
    and the two-way C_p and C_f along the section (profiles/, ``*_surface.csv/png``) and
    summary.png. An angle stops at its first failed point (recorded with its
    error): the larger inflations would start from that unconverged state.
    """
    case, mesh_opts, coupling = parts["couple"], parts["mesh"], parts["coupling"]
    out = Path(out)
    t0 = time.perf_counter()
    problem = SoftWingFSI(case, mesh_opts, coupling, comm)
    log.info("soft wing FSI: U %.3g m/s (Re %.3g), %s, fluid %d dofs", case.speed_m_s,
             case.speed_m_s * problem.section.chord_m / case.nu_m2_s, case.model,
             problem.flow.flow.num_dofs())
    records = []
    for alpha in sorted(case.aoa_deg, key=abs):
        problem.new_structure()
        for volume in sorted(case.inflation_mL):
            try:
                records.append(problem.run_point(alpha, volume))
                marched = records[-1]["two_way"]["flow"] == "time mean"
                write_surface(out / "profiles" / f"a{alpha:+05.1f}_v{volume:05.1f}_surface",
                              problem.flow.surface_distribution(),
                              f"soft wing, U = {case.speed_m_s:g} m/s, alpha {alpha:g} deg, "
                              f"{volume:g} mL, two-way"
                              f"{' (last step of the time-mean march)' if marched else ''}",
                              comm)
            except ConvergenceError as exc:
                log.error("alpha %g deg, %g mL stopped: %s", alpha, volume, exc)
                records.append({"alpha_deg": float(alpha), "inflation_mL": float(volume),
                                "converged": False, "error": str(exc)})
                break
    records.sort(key=lambda r: (r["alpha_deg"], r["inflation_mL"]))
    summary = {"records": records, "case": asdict(case), "mesh": asdict(mesh_opts),
               "coupling": asdict(coupling), "fluid_dofs": problem.flow.flow.num_dofs(),
               "solid_dofs": problem.wing.solid.num_dofs,
               "fluid_cells": problem.flow.mesh.topology.index_map(2).size_global,
               "solid_cells": problem.wing.num_cells, "mpi_ranks": comm.size,
               "total_time_s": time.perf_counter() - t0}
    problem.destroy()
    write_json(out / "couple.json", summary, comm)
    _write_table(out, records, parts, comm)
    if comm.rank == 0:
        _figures(out, records, case)
    return records


TABLE = [("alpha_deg", None), ("inflation_mL", None), ("pressure_Pa", None),
         ("te_dy_m", "one_way"), ("te_dy_m", "two_way"), ("max_camber_m", "one_way"),
         ("max_camber_m", "two_way"), ("CL", "one_way"), ("CL", "two_way"),
         ("CD", "one_way"), ("CD", "two_way"), ("CD_pressure", "two_way"),
         ("CL_CD", "one_way"), ("CL_CD", "two_way"), ("reversed_upper", "one_way"),
         ("reversed_upper", "two_way"), ("reversed_lower", "two_way"),
         ("coupling_iterations", None), ("converged", None)]


def _write_table(out: Path, records: list[dict], parts: dict, comm) -> None:
    from fsi.config import write_case
    from fsi.results import write_csv

    names = [k if side is None else f"{k}_{side.replace('_way', '')}" for k, side in TABLE]

    def value(r, k, side):
        v = r.get(k) if side is None else r.get(side, {}).get(k)
        return float("nan") if v is None else v

    rows = [[value(r, k, side) for k, side in TABLE] for r in records]
    write_csv(out / "couple.csv", names, rows, comm)
    if comm.rank == 0:
        write_case(out / "case.toml", parts, {
            n: [v if isinstance(v, (bool, int)) else float(v) for v in col]
            for n, col in zip(names, zip(*rows, strict=True), strict=True)})


def _figures(out: Path, records: list[dict], case: CoupleCase) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (out / "profiles").mkdir(parents=True, exist_ok=True)
    for r in records:
        if "two_way" not in r:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(11, 2.8), width_ratios=[2.2, 1])
        for ax in axes:  # the whole section, and its aft 30 % enlarged
            for side, style, label in (("one_way", "--", "one-way (pressure)"),
                                       ("two_way", "-", "two-way (pressure + flow)")):
                for surf in ("profile_upper_m", "profile_lower_m"):
                    p = np.asarray(r[side][surf])
                    ax.plot(1e3 * p[:, 0], 1e3 * p[:, 1], style,
                            color="C0" if side == "one_way" else "C3",
                            label=label if surf == "profile_upper_m" else None)
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            ax.grid(alpha=0.3)
        axes[0].set_aspect("equal")
        axes[0].legend(fontsize=7)
        c = max(np.asarray(r["one_way"]["profile_upper_m"])[:, 0])
        axes[1].set_xlim(700 * c, 1010 * c)
        aft = np.vstack([np.asarray(r[sd][sf]) for sd in ("one_way", "two_way")
                         for sf in ("profile_upper_m", "profile_lower_m")])
        aft = aft[aft[:, 0] > 0.7 * c]
        axes[1].set_ylim(1e3 * aft[:, 1].min() - 1, 1e3 * aft[:, 1].max() + 1)
        axes[1].set_title("aft 30 %", fontsize=8)
        axes[0].set_title(
            f"alpha {r['alpha_deg']:g} deg, {r['inflation_mL']:g} mL: TE dy "
            f"{1e3 * r['one_way']['te_dy_m']:.2f} / {1e3 * r['two_way']['te_dy_m']:.2f} mm, CL "
            f"{r['one_way']['CL']:.3f} / {r['two_way']['CL']:.3f} (one-way / two-way)",
            fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "profiles" / f"a{r['alpha_deg']:+05.1f}_v{r['inflation_mL']:05.1f}.png",
                    dpi=130)
        plt.close(fig)
    quantities = [("te_dy_m", "TE deflection [mm]", 1e3), ("CL", "CL", 1.0),
                  ("CD", "CD", 1.0), ("CL_CD", "CL / CD", 1.0),
                  ("reversed_upper", "upper surface reversed [%]", 100.0)]
    fig, axes = plt.subplots(1, 5, figsize=(18.5, 3.4))
    for k, (alpha) in enumerate(sorted({r["alpha_deg"] for r in records})):
        rows = [r for r in records if r["alpha_deg"] == alpha and "two_way" in r]
        v = [r["inflation_mL"] for r in rows]
        for ax, (q, label, scale) in zip(axes, quantities, strict=True):
            ax.plot(v, [scale * r["one_way"][q] for r in rows], "--o", color=f"C{k}", ms=3,
                    label=f"{alpha:g} deg one-way")
            ax.plot(v, [scale * r["two_way"][q] for r in rows], "-s", color=f"C{k}", ms=3,
                    label=f"{alpha:g} deg two-way")
            ax.set_xlabel("inflation [mL]")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle(f"Soft wing, U = {case.speed_m_s:g} m/s, {case.model}: one-way (dashed) vs "
                 "two-way (solid)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "summary.png", dpi=140)
    plt.close(fig)
