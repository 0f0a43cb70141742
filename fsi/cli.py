"""Command line: ``fsi <command> [options]``. Exit codes: 0 ok, 2 bad input, 3 not converged."""

import argparse
import logging
import sys
from dataclasses import dataclass

from fsi.errors import ConvergenceError, ParameterError, check_ranges

log = logging.getLogger("fsi")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: message and exit code 2, no traceback
        self.print_usage(sys.stderr)
        sys.stderr.write(f"fsi: error: {message}\n")
        sys.exit(2)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("-q", "--quiet", action="store_true", help="warnings only")
    p.add_argument("-v", "--verbose", action="store_true", help="debug output (Newton residuals)")


def _solid(args) -> int:
    from fsi.config import read_case
    from fsi.solid.study import CASE_TABLES, paper_pressures_Pa, run_inflation

    parts = read_case(args.case, CASE_TABLES) if args.case else {
        name: cls() for name, cls in CASE_TABLES.items()}
    solid = parts["solid"]
    overrides = {"pressure_Pa": args.pressure, "mesh": args.mesh, "dim": args.dim}
    for key, value in overrides.items():
        if value is not None:
            setattr(solid, key, value)
    solid.__post_init__()
    pressures = paper_pressures_Pa() if args.paper_sweep else None
    records = run_inflation(parts, args.out, pressures)
    return 0 if all(r["converged"] for r in records) else 3


BENCH_MESHES = {"coarse": (0.04, 0.008), "default": (0.02, 0.004), "fine": (0.01, 0.002)}


BENCH_CASES = {"schaefer-turek": ("2d-1", "2d-2"), "turek-hron": ("csm1", "cfd1", "fsi1"),
               "cylinder": ("re40",)}

CYLINDER_WALL_CELLS = {"coarse": 0.04, "default": 0.02, "fine": 0.01}
"""Cell size on the unconfined cylinder of ``fsi bench cylinder`` [diameters]."""


@dataclass
class BenchCase:
    """The ``[bench]`` table of ``fsi bench --case FILE.toml`` (SI units).

    Attributes:
        mesh: coarse | default | fine (sizes in ``fsi bench --help``).
        dt_s: Schaefer-Turek 2D-2 time step [s], in (0, 0.02].
        t_end_s: 2D-2 end time [s], > 0.
        accelerator: Turek-Hron FSI1: constant | aitken | iqn-ils | all.
        omega: FSI1 relaxation factor, in (0, 1].
        max_iterations: FSI1 coupling iterations, >= 1.
        rel_tol: FSI1 relative interface residual to reach, in (0, 1).
    """

    mesh: str = "default"
    dt_s: float = 0.005
    t_end_s: float = 8.0
    accelerator: str = "iqn-ils"
    omega: float = 0.5
    max_iterations: int = 50
    rel_tol: float = 1e-8

    def __post_init__(self):
        from fsi.coupling.accelerators import ACCELERATORS

        check_ranges("bench", self, {
            "mesh": (self.mesh in BENCH_MESHES, "|".join(BENCH_MESHES)),
            "dt_s": (0 < self.dt_s <= 0.02, "(0, 0.02] s"),
            "t_end_s": (self.t_end_s > 0, "> 0 s"),
            "accelerator": (self.accelerator in (*ACCELERATORS, "all"),
                            "|".join((*ACCELERATORS, "all"))),
            "omega": (0 < self.omega <= 1, "(0, 1]"),
            "max_iterations": (self.max_iterations >= 1, ">= 1"),
            "rel_tol": (0 < self.rel_tol < 1, "(0, 1)"),
        })


def _bench(args) -> int:
    from pathlib import Path

    from mpi4py import MPI

    from fsi.config import read_case, write_case

    if args.case not in BENCH_CASES[args.benchmark]:
        raise ParameterError("case", args.case, "|".join(BENCH_CASES[args.benchmark]))
    parts = read_case(args.case_file, {"bench": BenchCase}) if args.case_file else {
        "bench": BenchCase()}
    bench = parts["bench"]
    given = {"mesh": ("--mesh", args.mesh), "dt_s": ("--dt", args.dt),
             "t_end_s": ("--t-end", args.t_end), "accelerator": ("--accelerator",
                                                                args.accelerator),
             "omega": ("--omega", args.omega), "max_iterations": ("--max-it", args.max_it),
             "rel_tol": ("--tol", args.tol)}
    _override(bench, {k: v for k, (_, v) in given.items()})
    try:
        bench.__post_init__()
    except ParameterError as exc:  # name the option the user typed, if it was one
        key = exc.name.split(".")[-1]
        if given.get(key, (None, None))[1] is not None:
            raise ParameterError(f"{given[key][0]} ({exc.name})", exc.value,
                                 exc.allowed) from None
        raise
    (args.mesh, args.dt, args.t_end, args.accelerator, args.omega, args.max_it,
     args.tol) = (bench.mesh, bench.dt_s, bench.t_end_s, bench.accelerator, bench.omega,
                  bench.max_iterations, bench.rel_tol)
    code = {"turek-hron": _turek_hron, "schaefer-turek": _schaefer_turek,
            "cylinder": _cylinder}[args.benchmark](args)
    if MPI.COMM_WORLD.rank == 0:
        write_case(Path(args.out) / "case.toml", parts,
                   {"benchmark": args.benchmark, "case": args.case, "exit_code": code})
    return code


def _schaefer_turek(args) -> int:
    from pathlib import Path

    from fsi.fluid.benchmarks import CylinderMesh, schaefer_turek_2d1, schaefer_turek_2d2
    from fsi.plotting import plot_curves
    from fsi.results import write_json

    h, h_cyl = BENCH_MESHES[args.mesh]
    mesh = CylinderMesh(h, h_cyl)
    out = Path(args.out)
    if args.case == "2d-1":
        res = schaefer_turek_2d1(mesh)
        log.info("Schaefer-Turek 2D-1 (%d dofs): cD %.5f (%+.3f %%), cL %.6f (%+.2f %%), "
                 "delta_p %.5f (%+.3f %%)", res["num_dofs"], res["cD"],
                 100 * res["cD_rel_error"], res["cL"], 100 * res["cL_rel_error"],
                 res["delta_p"], 100 * res["delta_p_rel_error"])
        ok = res["converged"]
    else:
        res = schaefer_turek_2d2(mesh, dt_s=args.dt, t_end_s=args.t_end)
        log.info("Schaefer-Turek 2D-2 (%d dofs, dt %.4g s): St %.4f (range %s), cD_max %.4f, "
                 "cL_max %.4f", res["num_dofs"], args.dt, res["St"], res["St_range"],
                 res["cD_max"], res["cL_max"])
        hist = res["history"]
        plot_curves(out / "forces.png", hist["t"],
                    [{"y": hist["cD"], "ylabel": "cD"}, {"y": hist["cL"], "ylabel": "cL"}],
                    "t [s]", title=f"Schaefer-Turek 2D-2, St = {res['St']:.4f}")
        ok = True
    res["mesh"] = args.mesh
    write_json(out / "result.json", res)
    return 0 if ok else 3


def _cylinder(args) -> int:
    from pathlib import Path

    from fsi.fluid.benchmarks import FreeCylinderMesh, cylinder_separation
    from fsi.results import write_json

    res = cylinder_separation(40.0, FreeCylinderMesh(h_wall=CYLINDER_WALL_CELLS[args.mesh]))
    log.info("cylinder, Re 40 (%d dofs): separation %.1f / %.1f deg (upper / lower; from the "
             "wall shear's sign change %.2f / %.2f; Dennis & Chang %.1f), wake %.3f D (%.3f), "
             "cD %.4f (%.3f)", res["num_dofs"], res["theta_s_upper_deg"],
             res["theta_s_lower_deg"], res["theta_s_wall_shear_upper_deg"],
             res["theta_s_wall_shear_lower_deg"], res["theta_s_deg_ref"],
             res["wake_length_D"], res["wake_length_D_ref"], res["cD"], res["cD_ref"])
    res["mesh"] = args.mesh
    write_json(Path(args.out) / "result.json", res)
    return 0 if res["converged"] else 3


def _turek_hron(args) -> int:
    from pathlib import Path

    from mpi4py import MPI

    from fsi.coupling.accelerators import ACCELERATORS, CouplingSettings
    from fsi.coupling.turek_hron import TurekHronMesh, cfd1, csm1, fsi1
    from fsi.plotting import plot_histories
    from fsi.results import write_json

    mesh = TurekHronMesh.preset(args.mesh)
    out = Path(args.out)
    rank0 = MPI.COMM_WORLD.rank == 0
    if rank0:
        out.mkdir(parents=True, exist_ok=True)
    if args.case == "csm1":
        res = csm1(mesh)
        log.info("CSM1 (%d solid dofs): ux_A %.5g mm (%+.2f %%), uy_A %.5g mm (%+.2f %%)",
                 res["solid_dofs"], 1e3 * res["ux_A_m"], 100 * res["ux_A_rel_error"],
                 1e3 * res["uy_A_m"], 100 * res["uy_A_rel_error"])
    elif args.case == "cfd1":
        res = cfd1(mesh)
        log.info("CFD1 (%d fluid dofs): drag %.5g (%+.3f %%), lift %.5g (%+.2f %%)",
                 res["fluid_dofs"], res["drag"], 100 * res["drag_rel_error"], res["lift"],
                 100 * res["lift_rel_error"])
    else:
        names = list(ACCELERATORS) if args.accelerator == "all" else [args.accelerator]
        settings = [CouplingSettings(accelerator=a, omega=args.omega,
                                     max_iterations=args.max_it, rel_tol=args.tol)
                    for a in names]
        runs = {}
        for coupling in settings:
            runs[coupling.accelerator] = res = fsi1(mesh, coupling)
            log.info(
                "FSI1 (%d fluid + %d solid dofs, %s): %d coupling iterations; ux_A %.5g mm "
                "(%+.2f %%), uy_A %.5g mm (%+.2f %%), drag %.5g (%+.3f %%), lift %.5g "
                "(%+.2f %%)", res["fluid_dofs"], res["solid_dofs"], coupling.accelerator,
                res["coupling_iterations"], 1e3 * res["ux_A_m"],
                100 * res["ux_A_m_rel_error"], 1e3 * res["uy_A_m"],
                100 * res["uy_A_m_rel_error"], res["drag"], 100 * res["drag_rel_error"],
                res["lift"], 100 * res["lift_rel_error"])
        if rank0:
            plot_histories(out / "residuals.png", {
                a: ([h["iteration"] for h in r["history"]],
                    [h["relative"] for h in r["history"]]) for a, r in runs.items()},
                "coupling iteration", "|r| / |x~|",
                title=f"Turek-Hron FSI1 ({args.mesh} mesh)")
        if len(runs) > 1:  # the IQN-ILS run at the top level, every run under "runs"
            res = {**runs["iqn-ils"], "accelerator": "all", "runs": runs,
                   "coupling_iterations_by_accelerator": {
                       a: r["coupling_iterations"] for a, r in runs.items()},
                   "converged": all(r["converged"] for r in runs.values())}
    res["mesh"] = args.mesh
    write_json(out / "result.json", res)
    return 0 if res.get("converged", True) else 3


def _couple(args) -> int:
    from fsi.config import read_case
    from fsi.coupling.softwing import CASE_TABLES, coarse_fluid_mesh, default_coupling, run_couple
    from fsi.fluid.polar import parse_aoa

    if args.case and args.case_option:
        raise ParameterError("--case", args.case_option, "one case file (CASE or --case)")
    args.case = args.case or args.case_option
    defaults = {"mesh": coarse_fluid_mesh(), "coupling": default_coupling()}
    if args.case:  # a table or key it leaves out: as without a case file
        parts = read_case(args.case, CASE_TABLES, defaults)
    else:
        parts = {name: cls() for name, cls in CASE_TABLES.items()} | defaults
    case, coupling = parts["couple"], parts["coupling"]
    if args.aoa is not None:
        case.aoa_deg = parse_aoa(args.aoa)
    if args.inflation is not None:
        try:
            case.inflation_mL = parse_aoa(args.inflation)
        except ParameterError:
            raise ParameterError("--inflation", args.inflation, "a,b,c or start:stop:step "
                                 "[mL]") from None
    if args.model is not None:
        case.model = args.model
    if args.accelerator is not None:
        coupling.accelerator = args.accelerator
    _override(case, {"max_flow_iterations": args.max_flow_it, "cfl_max": args.cfl_max,
                     "unsteady_time_c": args.unsteady_time, "unsteady_dt_c": args.unsteady_dt})
    case.__post_init__()
    coupling.__post_init__()
    records = run_couple(parts, args.out)
    return 0 if all(r["converged"] for r in records) else 3


def _override(obj, values: dict) -> None:
    """Set the command-line options that were given (not None) on a case dataclass."""
    for key, value in values.items():
        if value is not None:
            setattr(obj, key, value)


def _polar(args) -> int:
    from fsi.config import read_case
    from fsi.fluid.polar import CASE_TABLES, parse_aoa, run_polar

    parts = read_case(args.case, CASE_TABLES) if args.case else {
        name: cls() for name, cls in CASE_TABLES.items()}
    polar, mesh = parts["polar"], parts["mesh"]
    overrides = {"profile": args.profile, "chord_m": args.chord, "speed_m_s": args.speed,
                 "reynolds": args.reynolds, "nu_m2_s": args.nu, "model": args.model,
                 "closed_te": args.closed_te, "max_iterations": args.max_it,
                 "wall_law": args.wall_law, "wall_inflow": args.wall_inflow,
                 "unsteady_time_c": args.unsteady_time,
                 "unsteady_dt_c": args.unsteady_dt, "velocity_degree": args.velocity_degree,
                 "grad_div": args.grad_div, "cfl_max": args.cfl_max,
                 "aoa_deg": parse_aoa(args.aoa) if args.aoa is not None else None}
    _override(polar, overrides)
    _override(mesh, {"farfield_chords": args.farfield, "y_plus": args.y_plus,
                     "surface_cells": args.surface_cells})
    polar.__post_init__()
    mesh.__post_init__()
    rows = run_polar(polar, args.out, mesh)
    return 0 if all(r["converged"] for r in rows) else 3


def _glider(args) -> int:
    from fsi.config import read_case
    from fsi.fluid.polar import parse_aoa
    from fsi.glider.polar import CASE_TABLES, case_mesh, run_glider_polar

    parts = read_case(args.case, CASE_TABLES, raw=("mesh",)) if args.case else {
        **{name: cls() for name, cls in CASE_TABLES.items()}, "mesh": {}}
    case, glider = parts["glider_case"], parts["glider"]
    overrides = {"preset": args.preset, "speed_m_s": args.speed, "model": args.model,
                 "scale": args.scale, "max_iterations": args.max_it, "cfl_max": args.cfl_max,
                 "half": None if args.full is None else not args.full,
                 "out_of_core": args.out_of_core, "linear_solver": args.linear_solver,
                 "checkpoint_every": args.checkpoint_every, "grad_div": args.grad_div,
                 "wall_inflow": args.wall_inflow,
                 "aoa_deg": parse_aoa(args.aoa) if args.aoa is not None else None}
    _override(case, overrides)
    _override(glider, {"span_m": args.span, "chord_m": args.chord,
                       "wing_le_fraction": args.wing_x, "sweep_deg": args.sweep,
                       "incidence_deg": args.incidence, "fin": args.fin})
    case.__post_init__()
    glider.__post_init__()
    mesh = case_mesh(case, parts["mesh"])  # the preset's sizes, or the case file's
    rows = run_glider_polar(case, args.out, glider, parts["domain"], mesh, force=args.force,
                            retry=args.retry, start_dir=args.start_from,
                            compute=not args.status)
    if args.status:
        return 0
    return 0 if all(r["converged"] for r in rows) else 3


def _study(args) -> int:
    import time
    from pathlib import Path

    from mpi4py import MPI

    from fsi.config import from_table, read_case, write_case
    from fsi.logs import show_progress
    from fsi.study.paper import CASE_TABLES, STAGES, PaperStudy, launcher, paper_cases
    from fsi.study.pipeline import STATUSES, Progress, run_study
    from fsi.study.report import write_report

    table = {}
    if args.case:
        import tomllib

        read_case(args.case, CASE_TABLES)  # refuses unknown tables, keys, types, ranges
        table = tomllib.loads(Path(args.case).read_text()).get("study", {})
    if args.preset is not None:
        table["preset"] = args.preset
    if args.stages is not None:
        table["stages"] = [s for s in args.stages.split(",") if s]
        for s in table["stages"]:
            if s not in STAGES:
                raise ParameterError("--stages", s, ",".join(STAGES))
    study = from_table(PaperStudy, table, "study")
    out = Path(args.out)
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    cases = paper_cases(study, out, comm)
    progress = Progress(list(cases))
    show_progress(progress)
    outcomes = run_study(cases, out, force=args.force, retry=args.retry, comm=comm,
                         progress=progress, compute=not args.report_only)
    command = launcher(comm) + "fsi " + " ".join(args.argv)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        counts = {s: sum(o.status == s for o in outcomes) for s in STATUSES}
        write_case(out / "case.toml", {"study": study}, {
            "cases": len(outcomes), **{s.replace(" ", "_"): n for s, n in counts.items()},
            "wall_time_s": time.perf_counter() - t0})
        paths = write_report(out, outcomes, study, command, time.perf_counter() - t0,
                             report_only=args.report_only)
        log.info("study: %d cases (%s); report: %s", len(outcomes),
                 ", ".join(f"{n} {s}" for s, n in counts.items()),
                 ", ".join(str(p) for p in paths))
    return 0 if all(o.status == "done" for o in outcomes) else 3


def _cfl_option(p) -> None:
    """``--cfl-max`` of a section flow command."""
    p.add_argument("--cfl-max", type=float, help="pseudo-time CFL cap of the flow, >= 2 "
                   "(default 200 with SST, 1e4 laminar; a restart lowers it 4x)")


def _unsteady_options(p, what: str, default_dt_c: float) -> None:
    """``--unsteady-time`` (doing ``what``) and ``--unsteady-dt`` of a section flow command."""
    p.add_argument("--unsteady-time", type=float, help=f"{what} (default 0: off)")
    p.add_argument("--unsteady-dt", type=float, help="time step of that march [c/U], (0, 0.5] "
                   f"(default {default_dt_c:g})")


def build_parser() -> argparse.ArgumentParser:
    """The ``fsi`` argument parser."""
    parser = _Parser(prog="fsi", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("solid", help="inflate the soft-wing section (hyperelastic, quasi-static)")
    p.add_argument("--pressure", type=float, help="chamber pressure [Pa] in [-1e5, 2e5] "
                   "(> 0: suction-side chamber, positive camber); default 35.5e3")
    p.add_argument("--mesh", help="coarse|default|fine (2, 1, 0.5 mm)")
    p.add_argument("--dim", type=int, help="2 (plane strain) or 3 (extruded span)")
    p.add_argument("--case", help="case file (TOML); the resolved case is written to OUT")
    p.add_argument("--paper-sweep", action="store_true",
                   help="run the paper's pressures 0, 8.8, 18.8, 35.5, 44.3, 51.2 kPa")
    p.add_argument("--out", required=True, help="results directory")
    _common(p)
    p.set_defaults(run=_solid)

    p = sub.add_parser("polar", help="polar of a 2D section (CL, CD, CM against alpha; steady, "
                       "or time means with --unsteady-time)")
    p.add_argument("--profile", help="naca#### or a Selig .dat file (default naca0016)")
    p.add_argument("--chord", type=float, help="chord [m] (default 0.23)")
    p.add_argument("--speed", type=float, help="freestream speed [m/s] (default 0.40)")
    p.add_argument("--reynolds", type=float, help="Reynolds number (overrides --speed)")
    p.add_argument("--nu", type=float, help="kinematic viscosity [m^2/s] (default 1.0e-6)")
    p.add_argument("--aoa", help="angles [deg]: start:stop:step or a,b,c (default 0,2,4)")
    p.add_argument("--model", help="sst (default) or laminar")
    p.add_argument("--closed-te", action=argparse.BooleanOptionalAction, default=None,
                   help="sharp trailing edge (default) or the open NACA one")
    p.add_argument("--farfield", type=float, help="farfield radius [chords], >= 5 (default 50)")
    p.add_argument("--surface-cells", type=int, help="cells per surface (default 120)")
    p.add_argument("--y-plus", type=float, help="first-cell y+ in [0.1, 300] (default 1; "
                   "above 5 use --wall-law spalding)")
    p.add_argument("--wall-law", help="strong (default: Dirichlet no-slip) | nitsche | "
                   "spalding (wall function)")
    p.add_argument("--wall-inflow", choices=("full", "normal"),
                   help="what a weak wall's inflow term acts on: normal ((u - w).n, default: "
                   "the tangential wall stress is the wall law's alone) or full (u - w)")
    p.add_argument("--velocity-degree", type=int, help="2 (default: P2-P1) or 1 (P1-P1, as "
                   "the glider; SST with --wall-law spalding needs it)")
    p.add_argument("--grad-div", type=float, help="grad-div factor c_C >= 0 (default: 0 on "
                   "P1, 5 on P2-P1, 50 on P2-P1 with SST)")
    p.add_argument("--max-it", type=int, help="pseudo time steps per angle (default 300)")
    _cfl_option(p)
    _unsteady_options(p, "march an angle whose steady solve does not converge in time for "
                      "this many convective times c/U (unsteady RANS) and report the means "
                      "over the second half", 0.01)
    p.add_argument("--case", help="case file (TOML, tables [polar] and [mesh]); the resolved "
                   "case is written to OUT/case.toml with the results")
    p.add_argument("--out", required=True, help="results directory")
    _common(p)
    p.set_defaults(run=_polar)

    p = sub.add_parser("glider", help="3D glider: steady polars (CL, CD, CM, L/D against "
                       "alpha); resumes an interrupted sweep")
    p.add_argument("action", choices=["polar"])
    p.add_argument("--preset", help="mesh: tiny (tests) | coarse (default, 2 cores) | default "
                   "| fine | xfine (2 cores with --linear-solver ilu)")
    p.add_argument("--speed", type=float, help="freestream speed [m/s] (default 0.50)")
    p.add_argument("--scale", type=float, help="length factor of the 0.213 m laboratory "
                   "glider; 0 (default) keeps its Re: 0.50 / speed (0.26 m/s: 1.923)")
    p.add_argument("--aoa", help="angles [deg]: start:stop:step or a,b,c (default -8:8:2)")
    p.add_argument("--model", help="sst (default; k-omega SST with the wall function) or "
                   "laminar")
    p.add_argument("--full", action=argparse.BooleanOptionalAction, default=None,
                   help="mesh both halves (default: half model with a symmetry plane)")
    p.add_argument("--span", type=float, help="wing span tip to tip [m] at scale 1 (0.372)")
    p.add_argument("--chord", type=float, help="wing chord [m] at scale 1 (0.060)")
    p.add_argument("--wing-x", type=float, help="root leading edge / hull length (0.35)")
    p.add_argument("--sweep", type=float, help="leading-edge sweep [deg] (0)")
    p.add_argument("--incidence", type=float, help="wing incidence [deg] (0)")
    p.add_argument("--fin", action=argparse.BooleanOptionalAction, default=None,
                   help="vertical tail fin (default off)")
    p.add_argument("--max-it", type=int, help="pseudo time steps per angle (default 200)")
    p.add_argument("--cfl-max", type=float, help="pseudo-time CFL cap, >= 2 (default 100; "
                   "10-20 where the default diverges)")
    p.add_argument("--grad-div", type=float, help="grad-div factor c_C of the P1 flow, >= 0 "
                   "(default 0: on P1 the term locks and adds a pressure drag first order in "
                   "h; 5 until version 0.5.0)")
    p.add_argument("--wall-inflow", choices=("full", "normal"),
                   help="what the weak walls' inflow term acts on: normal ((u - w).n, default: "
                   "the tangential wall stress is the wall law's alone) or full (u - w: "
                   "the leak of the faceted walls is then a drag, CD_leak)")
    p.add_argument("--out-of-core", action=argparse.BooleanOptionalAction, default=None,
                   help="keep the flow's LU factors on disk (MUMPS, $MUMPS_OOC_TMPDIR or "
                   "/tmp): same numbers, under half the memory; for the fine preset")
    p.add_argument("--linear-solver", choices=("lu", "ilu"),
                   help="flow and turbulence solves: lu (MUMPS, default) or ilu (GMRES with "
                   "ILU(0) per rank: the same flow to the steady tolerance in a fraction of "
                   "the memory and time on the finer presets)")
    p.add_argument("--start-from", metavar="DIR",
                   help="start each angle that the polar in DIR has converged from that flow "
                   "(e.g. the same glider on a coarser preset: mesh sequencing)")
    p.add_argument("--checkpoint-every", type=int, metavar="N",
                   help="save an unfinished angle's flow every N pseudo steps (default 20; "
                   "0: never); a rerun goes on from there")
    p.add_argument("--force", action="store_true", help="recompute angles already done")
    p.add_argument("--retry", action="store_true",
                   help="recompute the angles done before that did not converge (a resume "
                   "keeps them)")
    p.add_argument("--status", action="store_true",
                   help="compute nothing: show each angle's state in OUT for these options "
                   "(done, not converged, in progress at its checkpoint, not computed)")
    p.add_argument("--case", help="case file (TOML, tables [glider_case], [glider], "
                   "[domain], and [mesh]: cell sizes that differ from the preset's); the "
                   "resolved case is written to OUT/case.toml")
    p.add_argument("--out", required=True, help="results directory")
    _common(p)
    p.set_defaults(run=_glider)

    p = sub.add_parser("couple", help="two-way coupled soft wing against one-way (pressure only)")
    p.add_argument("case", nargs="?", help="case file (TOML, tables [couple], [mesh], "
                   "[coupling]); default: U 0.40 m/s, alpha 0/4/8 deg, 0..120 mL, coarse meshes")
    p.add_argument("--case", dest="case_option", help="the case file, as an option (same as "
                   "the positional CASE)")
    p.add_argument("--aoa", help="angles [deg]: start:stop:step or a,b,c")
    p.add_argument("--inflation", help="inflations [mL] in [0, 120]: a,b,c or start:stop:step")
    p.add_argument("--model", help="sst (default) or laminar")
    p.add_argument("--accelerator", help="constant|aitken|iqn-ils (default iqn-ils)")
    p.add_argument("--max-flow-it", type=int,
                   help="pseudo time steps of a steady flow solve (default 300)")
    _cfl_option(p)
    _unsteady_options(p, "where a steady flow solve does not settle, march the flow this "
                      "many convective times c/U and load the wing with the mean forces over "
                      "the second half", 0.02)
    p.add_argument("--out", required=True, help="results directory")
    _common(p)
    p.set_defaults(run=_couple)

    p = sub.add_parser("study", help="the paper's whole study (cached, resumable) and its "
                       "report (report.md, report.html)")
    p.add_argument("study", choices=["paper"])
    p.add_argument("--preset", help="tiny (tests) | coarse (default, 2 cores) | default: the "
                   "values of the [study] keys a case file leaves out")
    p.add_argument("--stages", help="comma-separated subset of solid,wing,glider,soft,roll "
                   "(default all)")
    p.add_argument("--case", help="case file (TOML, table [study]); the resolved study is "
                   "written to OUT/case.toml")
    p.add_argument("--force", action="store_true", help="recompute every case")
    p.add_argument("--retry", action="store_true",
                   help="recompute the cases that failed or did not fully converge")
    p.add_argument("--report-only", action="store_true",
                   help="compute nothing: write the report from the cases done so far")
    p.add_argument("--out", required=True, help="results directory (cases/, figures/, "
                   "report.md, report.html)")
    _common(p)
    p.set_defaults(run=_study)

    p = sub.add_parser("bench", help="benchmarks: Schaefer-Turek 1996 (flow), Turek-Hron 2006 "
                       "(solid, flow, FSI), cylinder separation (Dennis & Chang 1970)")
    p.add_argument("benchmark", choices=list(BENCH_CASES))
    p.add_argument("case", help="schaefer-turek: 2d-1 (steady Re 20) | 2d-2 (Re 100); "
                   "turek-hron: csm1 (flap under gravity) | cfd1 (rigid, Re 20) | fsi1 "
                   "(steady FSI, Re 20); cylinder: re40 (unconfined, where it separates)")
    p.add_argument("--mesh", help="coarse | default (default) | fine; schaefer-turek: cell "
                   "size far/at the cylinder coarse 40/8, default 20/4, fine 10/2 mm; "
                   "turek-hron: fluid far/at the body/solid coarse 40/6/5, default 20/3/2.5, "
                   "fine 10/1.5/1.25 mm; cylinder: cell size on it coarse D/25, default "
                   "D/50, fine D/100")
    p.add_argument("--dt", type=float, help="2d-2 time step [s], (0, 0.02] (default 0.005)")
    p.add_argument("--t-end", type=float, help="2d-2 end time [s] (default 8)")
    p.add_argument("--accelerator", help="fsi1: constant|aitken|iqn-ils (default), or all "
                   "(the three, one residual plot)")
    p.add_argument("--omega", type=float, help="fsi1: relaxation factor (0, 1] (default 0.5)")
    p.add_argument("--max-it", type=int, help="fsi1: coupling iterations, >= 1 (default 50)")
    p.add_argument("--tol", type=float,
                   help="fsi1: relative interface residual |r|/|x~| to reach, (0, 1) (1e-8)")
    p.add_argument("--case", dest="case_file", help="case file (TOML, table [bench]); the "
                   "resolved case is written to OUT/case.toml")
    p.add_argument("--out", required=True, help="results directory")
    _common(p)
    p.set_defaults(run=_bench)
    return parser


LIST_OPTIONS = ("--aoa", "--inflation", "--roll")
"""Options whose values may start with a minus sign (``--aoa -8:8:2``)."""


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--aoa -8:8:2`` -> ``--aoa=-8:8:2`` (argparse takes "-8:8:2" for an option)."""
    out, i = [], 0
    while i < len(argv):
        if (argv[i] in LIST_OPTIONS and i + 1 < len(argv) and len(argv[i + 1]) > 1
                and argv[i + 1][0] == "-" and (argv[i + 1][1].isdigit() or argv[i + 1][1] == ".")):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fsi`` console script."""
    from fsi.logs import setup_logging

    argv = _join_negative_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)
    args.argv = argv  # for the record of a study
    setup_logging(-1 if args.quiet else (1 if args.verbose else 0))
    try:
        return args.run(args)
    except ParameterError as exc:
        sys.stderr.write(f"fsi: error: {exc}\n")
        return 2
    except ConvergenceError as exc:
        sys.stderr.write(f"fsi: not converged: {exc}\n")
        return 3


if __name__ == "__main__":
    sys.exit(main())
