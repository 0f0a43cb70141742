"""Reused LU factorisations against Newton: steps, wall time and CL of one steady solve.

    mpiexec -n 2 python bench/jacobian_lag.py wing 1     # soft wing, 0.40 m/s, 2 deg, SST
    mpiexec -n 2 python bench/jacobian_lag.py glider 6   # coarse rigid glider, 0.50 m/s, 4 deg

The second argument is ``FlowSettings.jacobian_lag`` (1: Newton); a third, "chord", takes
chord steps between the factorisations instead of GMRES ones. Prints one line (rank 0).
"""

import sys
from dataclasses import replace

from mpi4py import MPI

import fsi  # noqa: F401  (dolfinx_solver first)


def main(which: str, lag: int, step: str = "krylov") -> None:
    if which == "wing":
        from fsi.coupling.softwing import CoupleCase, SoftWingFSI, coarse_fluid_mesh

        problem = SoftWingFSI(CoupleCase(speed_m_s=0.40, aoa_deg=[2.0], inflation_mL=[0.0]),
                              coarse_fluid_mesh())
        section = problem.flow
        section.set_alpha(2.0)
        flow = section.flow
    else:
        from fsi.glider.flow import GliderCase, GliderFlow
        from fsi.glider.geometry import GliderGeometry, GliderModel

        glider = GliderFlow(GliderModel(GliderGeometry(), 4.0), GliderCase(aoa_deg=[4.0]))
        flow = glider.flow
    flow.settings = replace(flow.settings, jacobian_lag=lag, lagged_step=step)  # checked
    flow._setup_linear_solver("fsi_fluid_")  # the KSP type follows the settings
    if which == "wing":
        report = section.converge()
        cl, steps, wall = section.coefficients()["CL"], report.iterations, report.wall_time_s
    else:
        row = glider.solve()
        cl, steps, wall = row["CL"], row["iterations"], row["wall_time_s"]
    if MPI.COMM_WORLD.rank == 0:
        print(f"{which} lag {lag} {step}: {steps} steps, {wall:.1f} s, CL {cl:.7f}, "
              f"{flow.num_dofs()} dofs, {MPI.COMM_WORLD.size} ranks")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), *sys.argv[3:4])
