"""Two-way coupled soft wing: how the hydrodynamic load changes the camber the pressure made.

At U = 0.40 m/s (Re 9.2e4, k-omega SST) the soft wing is inflated (the paper's pressures for
0..120 mL) and the flow solved twice: on the shape the chamber pressure alone gives (one-way,
the paper's procedure) and on the shape of pressure plus flow load (two-way, Dirichlet-Neumann
with IQN-ILS). Writes in OUT: ``couple.json`` / ``couple.csv`` (TE deflection, camber, CL, CD,
CL/CD one-way and two-way, coupling iterations), ``table.md``, ``summary.png`` and one PNG of
both profiles per case in ``profiles/``.

* default (``make demo``): alpha = 4 deg, 0 / 30 / 60 mL, coarse meshes (about 4 min on 2
  ranks);
* ``--full``: alpha = 0, 4, 8 deg and 0, 15, 30, 60, 90, 120 mL (the issue's matrix);
* ``--compare``: constant relaxation, Aitken, IQN-ILS, and IQN-ILS reusing the columns of the
  previous inflations (``--reuse``, ``--min-column``), on one sweep (``--alpha``, default 4
  deg; ``--inflation``, default 60 mL; ``--runs``: a subset), each from the same flow start:
  ``accelerators.json`` and ``accelerators.png``;
* ``--tol`` / ``--flow-tol`` / ``--flow-its``: the coupling tolerance |r|/|x~| (default 1e-3),
  the flow's (CL change over 10 pseudo steps, default 1e-4; CD a tenth of it) and its pseudo
  steps per solve (default 300).

Run: ``mpiexec -n 2 python demos/soft_wing_fsi.py --out results/soft_wing_fsi [--full]``
"""

import argparse
import dataclasses
import sys
from pathlib import Path

from mpi4py import MPI

from fsi.coupling.softwing import (
    CASE_TABLES,
    SoftWingFSI,
    coarse_fluid_mesh,
    default_coupling,
    run_couple,
)
from fsi.errors import ParameterError
from fsi.logs import setup_logging
from fsi.plotting import plot_histories
from fsi.results import write_json


def table(records) -> str:
    lines = ["| alpha [deg] | inflation [mL] | p [kPa] | TE dy one/two [mm] | camber one/two "
             "[mm] | CL one/two | CD one/two | CL/CD one/two | coupling its |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        if "two_way" not in r:
            lines.append(f"| {r['alpha_deg']:g} | {r['inflation_mL']:g} | stopped: "
                         f"{r.get('error', '')} |||||||")
            continue
        o, t = r["one_way"], r["two_way"]
        lines.append(
            f"| {r['alpha_deg']:g} | {r['inflation_mL']:g} | {r['pressure_Pa'] / 1e3:.1f} | "
            f"{1e3 * o['te_dy_m']:.2f} / {1e3 * t['te_dy_m']:.2f} | "
            f"{1e3 * o['max_camber_m']:.2f} / {1e3 * t['max_camber_m']:.2f} | "
            f"{o['CL']:.4f} / {t['CL']:.4f} | {o['CD']:.5f} / {t['CD']:.5f} | "
            f"{o['CL_CD']:.2f} / {t['CL_CD']:.2f} | {r['coupling_iterations']}"
            f"{'' if r['converged'] else ' (not converged)'} |")
    return "\n".join(lines) + "\n"


COMPARE = ("constant", "aitken", "iqn-ils", "iqn-ils-reuse")
"""The --compare runs: IQN-ILS alone in each point, and with the previous points' columns."""


def compare(parts, out: Path, alpha: float = 4.0, volumes=(60.0,), reuse: int = 8,
            min_column_m: float = 1e-5, names=COMPARE) -> dict:
    """The accelerators on one sweep of inflations, each from the same flow state.

    Every run starts from the converged rigid-wing flow and an undeformed wing and goes
    through ``volumes`` in order, one coupling window per inflation, as ``fsi couple`` does.
    ``iqn-ils-reuse`` keeps the columns of the last ``reuse`` windows, except residual
    differences below ``min_column_m``.
    """
    comm = MPI.COMM_WORLD
    problem = SoftWingFSI(parts["couple"], parts["mesh"], parts["coupling"], comm)
    problem.flow.set_alpha(alpha)
    problem.flow.converge()
    problem.flow.flow.save_state()  # the converged rigid-wing flow: every run starts here
    start = problem.flow.cl
    base = parts["coupling"]
    variants = {"constant": dataclasses.replace(base, accelerator="constant"),
                "aitken": dataclasses.replace(base, accelerator="aitken"),
                "iqn-ils": dataclasses.replace(base, accelerator="iqn-ils", reuse=0),
                "iqn-ils-reuse": dataclasses.replace(base, accelerator="iqn-ils", reuse=reuse,
                                                     min_column_m=min_column_m)}
    runs = {}
    for name in names:
        settings = variants[name]
        problem.flow.flow.restore_state()
        problem.flow.cl = start
        problem.coupling = settings
        problem.new_structure()
        points = []
        for v in volumes:
            r = problem.run_point(alpha, v)
            points.append({"inflation_mL": v, "iterations": r["coupling_iterations"],
                           "converged": r["converged"], "history": r["coupling_history"],
                           "two_way": {k: r["two_way"][k] for k in ("te_dy_m", "CL", "CD")},
                           "wall_time_s": r["wall_time_s"]})
            if not r["converged"]:
                break
        runs[name] = {"iterations": sum(p["iterations"] for p in points),
                      "per_point": [p["iterations"] for p in points],
                      "converged": len(points) == len(volumes)
                      and all(p["converged"] for p in points),
                      "settings": dataclasses.asdict(settings), "points": points,
                      "wall_time_s": sum(p["wall_time_s"] for p in points)}
    result = {"alpha_deg": alpha, "inflation_mL": list(volumes), "runs": runs,
              "fluid_dofs": problem.flow.flow.num_dofs(), "mpi_ranks": comm.size}
    problem.destroy()
    write_json(out / "accelerators.json", result, comm)
    if comm.rank == 0:
        curves = {}
        for name, run in runs.items():
            rel = [h["relative"] for p in run["points"] for h in p["history"]]
            curves[f"{name} ({run['iterations']})"] = (list(range(1, len(rel) + 1)), rel)
        plot_histories(out / "accelerators.png", curves,
                       "coupling iteration (all points of the sweep)", "|r| / |x~|",
                       title=f"soft wing, alpha {alpha:g} deg, "
                             f"{', '.join(f'{v:g}' for v in volumes)} mL")
    return result


def _volumes(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError("--inflation", text, "a,b,c [mL]") from None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/soft_wing_fsi")
    ap.add_argument("--full", action="store_true", help="alpha 0/4/8 deg x 0..120 mL")
    ap.add_argument("--compare", action="store_true", help="compare the accelerators")
    ap.add_argument("--alpha", type=float, default=4.0,
                    help="angle of attack of --compare [deg] (default 4)")
    ap.add_argument("--inflation", default="60",
                    help="inflations of --compare [mL], a,b,c in 0..120, run in this order "
                         "(default 60)")
    ap.add_argument("--reuse", type=int, default=8,
                    help="--compare's iqn-ils-reuse: earlier windows reused (default 8)")
    ap.add_argument("--min-column", type=float, default=1e-5,
                    help="--compare's iqn-ils-reuse: smallest residual difference kept as "
                         "a column [m] (default 1e-5, above the SST load noise)")
    ap.add_argument("--runs", default=",".join(COMPARE),
                    help=f"--compare's runs, a subset of {','.join(COMPARE)} (default all)")
    ap.add_argument("--tol", type=float, help="coupling |r|/|x~| to reach (default 1e-3)")
    ap.add_argument("--flow-tol", type=float,
                    help="flow convergence: CL change over 10 steps (default 1e-4; CD: a tenth)")
    ap.add_argument("--flow-its", type=int, help="pseudo steps per flow solve (default 300)")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args()
    setup_logging(-1 if args.quiet else 0)
    out = Path(args.out)
    parts = {name: cls() for name, cls in CASE_TABLES.items()}
    parts["mesh"], parts["coupling"] = coarse_fluid_mesh(), default_coupling()
    if args.tol is not None:
        parts["coupling"].rel_tol = args.tol
        parts["coupling"].abs_tol = 0.0
    if args.flow_tol is not None:
        parts["couple"].cl_tol, parts["couple"].cd_tol = args.flow_tol, 0.1 * args.flow_tol
    if args.flow_its is not None:
        parts["couple"].max_flow_iterations = args.flow_its
    if args.compare:
        volumes = _volumes(args.inflation)
        names = args.runs.split(",")
        if not names or any(n not in COMPARE for n in names):
            raise ParameterError("--runs", args.runs, f"a subset of {','.join(COMPARE)}")
        parts["couple"].aoa_deg, parts["couple"].inflation_mL = [args.alpha], volumes
        dataclasses.replace(parts["coupling"], reuse=args.reuse,
                            min_column_m=args.min_column)  # checks both
    parts["coupling"].__post_init__()
    parts["couple"].__post_init__()  # also checks --alpha / --inflation
    if args.compare:
        res = compare(parts, out, args.alpha, volumes, args.reuse, args.min_column, names)
        if MPI.COMM_WORLD.rank == 0:
            print({n: (r["iterations"], r["per_point"]) for n, r in res["runs"].items()})
        return 0 if all(r["converged"] for r in res["runs"].values()) else 3
    if not args.full:
        parts["couple"].aoa_deg = [4.0]
        parts["couple"].inflation_mL = [0.0, 30.0, 60.0]
    records = run_couple(parts, out)
    text = table(records)
    if MPI.COMM_WORLD.rank == 0:
        (out / "table.md").write_text(text)
        print(text)
    return 0 if all(r["converged"] for r in records) else 3


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ParameterError as exc:  # bad input: the message and exit code 2, no traceback
        sys.stderr.write(f"soft_wing_fsi: error: {exc}\n")
        sys.exit(2)
