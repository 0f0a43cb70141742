"""Resident memory after each angle of a small glider polar, with and without destroy().

    mpiexec -n 2 python bench/polar_memory.py new   # each angle's flow destroyed (the code)
    mpiexec -n 2 python bench/polar_memory.py old   # GliderFlow.destroy a no-op: the leak

Seven angles on a glider mesh between the tiny and coarse presets, 4 pseudo steps each (no
angle converges, so no flow is kept for a warm start). Prints the resident memory summed over
the ranks after each angle (rank 0).
"""

import sys
import tempfile

from mpi4py import MPI

import fsi  # noqa: F401  (dolfinx_solver first)
from fsi.glider import polar
from fsi.glider.flow import GliderCase, GliderFlow
from fsi.glider.geometry import GliderMesh


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def main(variant: str) -> None:
    comm = MPI.COMM_WORLD
    if variant == "old":
        GliderFlow.destroy = lambda self: None
    summary = polar._write_summary

    def report(*args, **kw):  # called after every angle
        total = comm.allreduce(rss_mb())
        if comm.rank == 0:
            print(f"{variant}: resident memory {total:.0f} MB ({comm.size} ranks)", flush=True)
        return summary(*args, **kw)

    polar._write_summary = report
    case = GliderCase(aoa_deg=[0, 2, 4, 6, 8, -2, -4], max_iterations=4)
    mesh = GliderMesh(wing_size=0.12, hull_size=0.06, wake_size=0.8, far_size=1.0, growth=0.4)
    out = comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None)
    polar.run_glider_polar(case, out, mesh_opts=mesh, comm=comm, fields=False)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "new")
