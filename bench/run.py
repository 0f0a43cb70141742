"""Benchmarks (`make bench`): wall times and iteration counts.

solid_ramp: the 0 -> 51.2 kPa inflation of the soft wing on the default 2D mesh, one core
(target: under 20 s), with the secant predictor of the load steps and without it, alternating.
The first run compiles the forms (JIT, cached afterwards) and is reported separately; the
medians are over the repeats that follow.
naca0012: SST, Re 6e6, alpha = 10 deg from a cold start to CL converged (changing less than
1e-4 over 10 iterations), on the TMR mesh (`fsi.fluid.polar.tmr_naca0012`: 340 cells per
side, the one that meets the accuracy targets; target: under 10 minutes on 2 cores).
naca0016: the soft wing's section polar at Re 9.2e4, alpha 0..10 deg, total time.
fsi1: Turek-Hron FSI1 on the default meshes, one core, to |r|/|x~| < 1e-8 with each
accelerator: coupling iterations and wall time (the median of the repeats; one flow + one solid
solve per iteration).
glider: the rigid glider (SST, Spalding wall function) at 0.50 m/s: the 9-angle polar
-8..8 deg on the coarse preset (target: under 30 minutes on 2 cores), and one angle (6 deg) on
each further preset given: DOFs, peak memory (summed over ranks) and time per angle.
The flow cases are single runs (minutes each). Writes OUT/bench.json (OUT/bench_fluid.json,
OUT/bench_glider.json).
"""

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

from mpi4py import MPI

from fsi.logs import setup_logging
from fsi.results import write_json
from fsi.solid.wing import SoftWingSolid, WingSolidOptions


def solid_ramp(repeats: int, mesh: str) -> dict:
    """The ramp with the secant predictor (the default) and without, the two alternating."""
    from fsi.solid.solver import SolverSettings

    def run(predictor):
        t0 = time.perf_counter()
        wing = SoftWingSolid(options=WingSolidOptions(mesh=mesh),
                             settings=SolverSettings(predictor=predictor))
        t_setup = time.perf_counter() - t0
        r = wing.inflate(51.2e3)
        return wing, {"setup_s": t_setup, "solve_s": r.wall_time_s,
                      "total_s": time.perf_counter() - t0, "converged": r.converged,
                      "load_steps": len(r.steps),
                      "newton_iterations": sum(s.newton_iterations for s in r.steps)}

    wing, first = run("secant")
    runs = {"secant": [], "none": []}
    for _ in range(repeats):
        for predictor, out in runs.items():
            out.append(run(predictor)[1])
    med = {p: {"median_total_s": statistics.median(r["total_s"] for r in out),
               "median_solve_s": statistics.median(r["solve_s"] for r in out),
               "load_steps": out[0]["load_steps"],
               "newton_iterations": out[0]["newton_iterations"]} for p, out in runs.items()}
    return {"mesh": mesh, "num_dofs": wing.solid.num_dofs, "num_cells": wing.num_cells,
            "first_run_with_jit": first, "runs": runs["secant"], "runs_without_predictor":
            runs["none"], **med["secant"], "without_predictor": med["none"],
            "solve_ratio_without_to_with": (med["none"]["median_solve_s"]
                                            / med["secant"]["median_solve_s"]),
            "target_s": 20.0}


def fsi1(repeats: int) -> dict:
    from fsi.coupling.accelerators import ACCELERATORS, CouplingSettings
    from fsi.coupling.turek_hron import TurekHronMesh
    from fsi.coupling.turek_hron import fsi1 as run

    res = {}
    for name in ACCELERATORS:
        runs = [run(TurekHronMesh.preset("default"), CouplingSettings(name))
                for _ in range(repeats)]
        res[name] = {"coupling_iterations": runs[0]["coupling_iterations"],
                     "median_wall_time_s": statistics.median(r["wall_time_s"] for r in runs),
                     "wall_times_s": [r["wall_time_s"] for r in runs],
                     "fluid_dofs": runs[0]["fluid_dofs"], "solid_dofs": runs[0]["solid_dofs"],
                     "uy_A_m_rel_error": runs[0]["uy_A_m_rel_error"]}
    return res


def naca0012() -> dict:
    from fsi.data import benchmarks
    from fsi.fluid.polar import SectionFlow, tmr_naca0012

    ref = benchmarks()["nasa_tmr"]["naca0012_sst"]
    case, mesh = tmr_naca0012([10.0])
    t0 = time.perf_counter()
    section = SectionFlow(case, mesh)
    row = section.solve(10.0)
    return {"num_dofs": section.flow.num_dofs(), "surface_cells": mesh.surface_cells,
            "num_cells": section.mesh.topology.index_map(2).size_global,
            "total_s": time.perf_counter() - t0, "solve_s": row["wall_time_s"],
            "iterations": row["iterations"], "converged": row["converged"],
            "CL": row["CL"], "CD": row["CD"], "CL_ref": ref["CL"]["10"], "CD_ref": ref["CD"]["10"],
            "CL_rel_error": row["CL"] / ref["CL"]["10"] - 1,
            "CD_rel_error": row["CD"] / ref["CD"]["10"] - 1, "target_s": 600.0}


def naca0016(out: Path) -> dict:
    from fsi.fluid.polar import PolarCase, run_polar

    case = PolarCase(profile="naca0016", chord_m=0.23, speed_m_s=0.40, nu_m2_s=1.0e-6,
                     aoa_deg=[0.0, 2.0, 4.0, 6.0, 8.0, 10.0], model="sst")
    t0 = time.perf_counter()
    rows = run_polar(case, out / "naca0016_polar")
    return {"reynolds": case.Re, "total_s": time.perf_counter() - t0,
            "rows": [{k: r[k] for k in ("alpha_deg", "CL", "CD", "converged", "iterations",
                                        "wall_time_s")} for r in rows]}


def glider(out: Path, presets: list[str]) -> None:
    from fsi.glider.flow import ILU_PRESETS, GliderCase
    from fsi.glider.polar import run_glider_polar

    res = {"machine": _machine()}
    for preset in presets:
        angles = [-8.0, -6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0, 8.0] if preset == "coarse" \
            else [6.0]
        case = GliderCase(preset=preset, aoa_deg=angles,
                          linear_solver="ilu" if preset in ILU_PRESETS else "lu")
        t0 = time.perf_counter()
        rows = run_glider_polar(case, out / f"glider_{preset}", force=True, fields=False)
        res[preset] = {
            "angles": len(rows), "total_s": time.perf_counter() - t0,
            "num_dofs": rows[0]["num_dofs"], "num_cells": rows[0]["num_cells"],
            "peak_memory_MB": max(r["peak_memory_MB"] for r in rows),
            "time_per_angle_s": [r["wall_time_s"] for r in rows],
            "converged": [r["converged"] for r in rows], "linear_solver": case.linear_solver,
            "target_s": 1800.0 if preset == "coarse" else None}
        if MPI.COMM_WORLD.rank == 0:
            r = res[preset]
            print(f"glider {preset} ({r['num_dofs']} dofs, {r['num_cells']} cells, "
                  f"{MPI.COMM_WORLD.size} ranks): {r['angles']} angles in {r['total_s']:.0f} s, "
                  f"median {statistics.median(r['time_per_angle_s']):.0f} s per angle, peak "
                  f"memory {r['peak_memory_MB']:.0f} MB"
                  + (" (target < 1800 s)" if preset == "coarse" else ""))
    write_json(out / "bench_glider.json", res)


def _machine() -> dict:
    return {"cpu_count": os.cpu_count(), "python": platform.python_version(),
            "mpi_ranks": MPI.COMM_WORLD.size}


def fluid(out: Path, cases: list[str]) -> None:
    res = {"machine": _machine()}
    if "naca0012" in cases:
        res["naca0012_alpha10"] = naca0012()
    if "naca0016" in cases:
        res["naca0016_polar"] = naca0016(out)
    write_json(out / f"bench_fluid_{'_'.join(cases)}.json", res)
    if MPI.COMM_WORLD.rank == 0 and "naca0012" in cases:
        n = res["naca0012_alpha10"]
        print(f"naca0012 alpha 10 (SST, {n['num_dofs']} dofs, {MPI.COMM_WORLD.size} ranks): "
              f"{n['total_s']:.0f} s, {n['iterations']} iterations, CL {n['CL']:.4f} "
              f"({100 * n['CL_rel_error']:+.1f} %), CD {n['CD']:.5f} "
              f"({100 * n['CD_rel_error']:+.1f} %) (target < 600 s)")
    if MPI.COMM_WORLD.rank == 0 and "naca0016" in cases:
        p = res["naca0016_polar"]
        print(f"naca0016 polar Re {p['reynolds']:.3g}, alpha 0..10: {p['total_s']:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/bench")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fluid", nargs="*", choices=["naca0012", "naca0016"],
                    help="run these flow benchmarks instead (none given: both)")
    ap.add_argument("--glider", nargs="*", choices=["coarse", "default", "fine", "xfine"],
                    help="run the glider benchmark on these presets instead (none: coarse)")
    args = ap.parse_args()
    setup_logging(-1)
    if args.glider is not None:
        glider(Path(args.out), args.glider or ["coarse"])
        return
    if args.fluid is not None:
        fluid(Path(args.out), args.fluid or ["naca0012", "naca0016"])
        return
    res = {"machine": _machine(), "solid_ramp": solid_ramp(args.repeats, "default"),
           "fsi1": fsi1(args.repeats)}
    write_json(Path(args.out) / "bench.json", res)
    if MPI.COMM_WORLD.rank == 0:
        s = res["solid_ramp"]
        print(f"solid_ramp (default mesh, {s['num_dofs']} dofs, {s['num_cells']} cells): "
              f"median {s['median_total_s']:.2f} s total, {s['median_solve_s']:.2f} s solve, "
              f"{s['load_steps']} load steps, {s['newton_iterations']} Newton iterations "
              f"(target < 20 s); without the secant predictor "
              f"{s['without_predictor']['median_solve_s']:.2f} s solve, "
              f"{s['without_predictor']['newton_iterations']} Newton iterations "
              f"({s['solve_ratio_without_to_with']:.2f}x)")
        for name, f in res["fsi1"].items():
            print(f"fsi1 {name} ({f['fluid_dofs']} + {f['solid_dofs']} dofs): "
                  f"{f['coupling_iterations']} coupling iterations, median "
                  f"{f['median_wall_time_s']:.1f} s")


if __name__ == "__main__":
    main()
