"""Benchmarks (`make bench`): wall times and iteration counts, medians of repeated runs.

solid_ramp: the 0 -> 51.2 kPa inflation of the soft wing on the default 2D mesh, one core
(target: under 20 s). The first run compiles the forms (JIT, cached afterwards) and is reported
separately; the median is over the repeats that follow. Writes OUT/bench.json.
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
    runs = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        wing = SoftWingSolid(options=WingSolidOptions(mesh=mesh))
        t_setup = time.perf_counter() - t0
        r = wing.inflate(51.2e3)
        runs.append({"setup_s": t_setup, "solve_s": r.wall_time_s,
                     "total_s": time.perf_counter() - t0, "converged": r.converged,
                     "load_steps": len(r.steps),
                     "newton_iterations": sum(s.newton_iterations for s in r.steps)})
    warm = runs[1:]
    return {"mesh": mesh, "num_dofs": wing.solid.num_dofs, "num_cells": wing.num_cells,
            "first_run_with_jit": runs[0], "runs": warm,
            "median_total_s": statistics.median(r["total_s"] for r in warm),
            "median_solve_s": statistics.median(r["solve_s"] for r in warm),
            "target_s": 20.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/bench")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    setup_logging(-1)
    res = {"machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                       "mpi_ranks": MPI.COMM_WORLD.size},
           "solid_ramp": solid_ramp(args.repeats, "default")}
    write_json(Path(args.out) / "bench.json", res)
    if MPI.COMM_WORLD.rank == 0:
        s = res["solid_ramp"]
        print(f"solid_ramp (default mesh, {s['num_dofs']} dofs, {s['num_cells']} cells): "
              f"median {s['median_total_s']:.2f} s total, {s['median_solve_s']:.2f} s solve, "
              f"{s['runs'][0]['load_steps']} load steps, "
              f"{s['runs'][0]['newton_iterations']} Newton iterations (target < 20 s)")


if __name__ == "__main__":
    main()
