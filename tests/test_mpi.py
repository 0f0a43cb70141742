"""1 and 2 MPI ranks agree (run by `make test` under mpiexec -n 2; serially it is 1 vs 1)."""

import numpy as np
import pytest
from mpi4py import MPI

from fsi.solid.wing import SoftWingSolid, WingSolidOptions


@pytest.mark.mpi
def test_soft_wing_serial_and_parallel_agree():
    results = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), comm=comm)
        assert wing.inflate(35.5e3).converged
        results[name] = np.array([*wing.te_displacement(), wing.chamber_area_change(),
                                  wing.camber()["max_camber_m"]])
    rel = np.abs(results["world"] - results["self"]) / np.abs(results["self"])
    assert rel.max() < 1e-8, rel


@pytest.mark.mpi
def test_soft_glider_section_is_the_same_on_1_and_2_ranks():
    """The deformed section the glider meshes is rounded to 1 nm, so the solid's rank-dependent
    last digits (about 6e-15 m) do not reach gmsh: the profiles are bitwise equal."""
    from fsi.glider.softwing import deformed_section

    sections = [deformed_section(15.0, "coarse", comm=comm)
                for comm in (MPI.COMM_WORLD, MPI.COMM_SELF)]
    for side in ("upper", "lower"):
        assert np.array_equal(getattr(sections[0], side), getattr(sections[1], side))


@pytest.mark.mpi
def test_laminar_flow_serial_and_parallel_agree():
    """Schaefer-Turek 2D-1 (coarse mesh): cD, cL, delta_p on 1 and 2 ranks agree to 1e-6."""
    from fsi.fluid.benchmarks import CylinderMesh, schaefer_turek_2d1

    results = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        r = schaefer_turek_2d1(CylinderMesh(0.04, 0.008), comm=comm)
        results[name] = np.array([r["cD"], r["cL"], r["delta_p"]])
    rel = np.abs(results["world"] - results["self"]) / np.abs(results["self"])
    assert rel.max() < 1e-6, rel


@pytest.mark.mpi
def test_separation_on_the_cylinder_is_the_same_on_1_and_2_ranks():
    """Re 40, coarse free-cylinder mesh: the backflow fractions (facets counted once, by their
    owner), the wall-shear separation angles (facets gathered from both ranks) and c_D agree
    to 1e-6."""
    from fsi.fluid.benchmarks import FreeCylinderMesh, cylinder_separation

    keys = ("theta_s_upper_deg", "theta_s_lower_deg", "wake_length_D", "cD",
            "theta_s_wall_shear_upper_deg", "theta_s_wall_shear_lower_deg")
    results = {name: np.array([r[k] for k in keys]) for name, r in (
        (name, cylinder_separation(40.0, FreeCylinderMesh(h_wall=0.04), comm=comm))
        for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)))}
    assert np.all(results["self"][:2] > 45.0)  # separated
    rel = np.abs(results["world"] - results["self"]) / np.abs(results["self"])
    assert rel.max() < 1e-6, rel


@pytest.mark.mpi
@pytest.mark.parametrize("wall_law, y1_m", [("strong", 5e-6), ("spalding", 6.5e-4)])
def test_rans_flow_serial_and_parallel_agree(wall_law, y1_m):
    """SST flat plate, 32 x 24 cells, 30 pseudo steps: cf on 1 and 2 ranks agree to 1e-6,
    resolved (P2) and with the wall function (P1; its wall-node k and omega are averaged
    over facets that the partition splits between the ranks)."""
    from fsi.fluid.flatplate import PlateMesh, flat_plate

    results = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        r = flat_plate(PlateMesh(nx_plate=24, nx_up=8, ny=24, y1_m=y1_m), comm=comm, max_it=30,
                       wall_law=wall_law, **({"degree": 1} if wall_law == "spalding" else {}))
        results[name] = np.array(r["profile"]["cf"])
    rel = np.abs(results["world"] - results["self"]) / np.abs(results["self"]).max()
    assert rel.max() < 1e-6, rel.max()


@pytest.mark.mpi
def test_unsteady_sst_serial_and_parallel_agree():
    """Unsteady SST at rest from a non-uniform k and omega (diffusion and cross-diffusion
    act), 10 BDF2 steps: the integrals of k, k^2 and omega on 1 and 2 ranks agree to 1e-9."""
    from test_rans import decaying_turbulence

    world = decaying_turbulence(10, comm=MPI.COMM_WORLD, bump=0.5)["integrals"]
    serial = decaying_turbulence(10, comm=MPI.COMM_SELF, bump=0.5)["integrals"]
    assert np.abs(world / serial - 1).max() < 1e-9, (world, serial)


@pytest.mark.mpi
def test_section_polar_serial_and_parallel_agree():
    """Laminar NACA 0012 at Re 1000 and 4 deg on the mirrored mesh: CL, CD, CM to 1e-6."""
    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     aoa_deg=[4.0], model="laminar")
    mesh = AirfoilMesh(farfield_chords=20, surface_cells=60, h_far=2.0)
    results = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        row = SectionFlow(case, mesh, comm).solve(4.0)
        assert row["converged"]
        results[name] = np.array([row["CL"], row["CD"], row["CM"]])
    rel = np.abs(results["world"] - results["self"]) / np.abs(results["self"])
    assert rel.max() < 1e-6, rel


def _small_sst_section(comm):
    """The mirrored NACA 0012 (40 cells per side, farfield 10 chords), SST with Spalding
    walls, P1, Re 1e5, after 20 pseudo steps at 4 deg."""
    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", reynolds=1e5, aoa_deg=[4.0], model="sst",
                     wall_law="spalding", velocity_degree=1, max_iterations=20)
    mesh = AirfoilMesh(farfield_chords=10, surface_cells=40, y_plus=30)
    section = SectionFlow(case, mesh, comm)
    section.set_alpha(4.0)
    section.flow.solve_steady()
    return section


@pytest.mark.mpi
def test_a_rank_without_wall_function_facets_does_not_hang():
    """SST with Spalding walls on a mesh small enough that one of 2 ranks has no wall facet
    (the mirrored NACA 0012, 40 cells per side, farfield 10 chords): until version 0.6.3 only
    the ranks with wall facets made the velocity Function in ``wall_friction``, a collective
    call, and ``fsi polar`` hung. 20 pseudo steps on 1 and 2 ranks give C_L to 1e-6."""
    cl = {}
    for name, comm in (("world", MPI.COMM_WORLD), ("self", MPI.COMM_SELF)):
        section = _small_sst_section(comm)
        cl[name] = section.coefficients()["CL"]
        if name == "world" and comm.size > 1:
            facets = len(section.flow.wall_friction()["facets"])
            assert comm.allreduce(facets == 0, op=MPI.LOR)  # the case this test is for
    assert abs(cl["world"] - cl["self"]) < 1e-6 * abs(cl["self"]), cl


REPEATABLE_LU = {f"{prefix}pc_factor_mat_solver_type": "superlu_dist"
                 for prefix in ("fsi_fluid_", "fsi_rans_k_", "fsi_rans_w_")}
"""PETSc options that give the flow's and the turbulence's LU to SuperLU_DIST (README,
Conventions, "Repeatable runs")."""


@pytest.mark.mpi
def test_the_same_flow_twice_on_2_ranks_is_the_same_bit_for_bit_with_superlu_dist():
    """Everything of a parallel SST section flow but MUMPS repeats: two solves of the same case
    in one process (mesh, partition, assembly, wall law, lagged-Jacobian GMRES) give the same
    state, bit for bit, when the LU factorisations are SuperLU_DIST's. (MUMPS's parallel
    factorisation rounds differently from one factorisation of the same matrix to the next:
    session 51 found 2-rank solutions of one assembled matrix differing run to run and
    within a run, where SuperLU_DIST's were the same; serially both repeat.)"""
    from petsc4py import PETSc

    options = PETSc.Options()
    for key, value in REPEATABLE_LU.items():
        options.setValue(key, value)
    runs = []
    try:
        for _ in range(2):
            section = _small_sst_section(MPI.COMM_WORLD)
            assert section.flow.ksp.getPC().getFactorSolverType() == "superlu_dist"
            rans = section.flow.turbulence
            runs.append((section.coefficients()["CL"], section.flow.w.x.array.copy(),
                         rans.k.x.array.copy(), rans.W.x.array.copy()))
    finally:
        for key in REPEATABLE_LU:
            options.delValue(key)
    first, second = runs
    assert first[0] == second[0], (first[0], second[0])
    for a, b in zip(first[1:], second[1:], strict=True):
        assert np.array_equal(a, b), np.abs(a - b).max()


def _relative_spread(run) -> np.ndarray:
    """|run(world) - run(self)| / |run(self)| for a function of the communicator."""
    world, alone = (np.asarray(run(comm)) for comm in (MPI.COMM_WORLD, MPI.COMM_SELF))
    return np.abs(world - alone) / np.abs(alone)


@pytest.mark.mpi
def test_turek_hron_fsi1_serial_and_parallel_agree():
    """Coupled FSI1 (coarse meshes, IQN-ILS to 1e-8): uy_A, drag, lift on 1 and 2 ranks."""
    from fsi.coupling.accelerators import CouplingSettings
    from fsi.coupling.turek_hron import TurekHronMesh, fsi1

    def run(comm):
        r = fsi1(TurekHronMesh.preset("coarse"), CouplingSettings("iqn-ils"), comm=comm)
        assert r["converged"]
        return [r["ux_A_m"], r["uy_A_m"], r["drag"], r["lift"]]

    rel = _relative_spread(run)
    assert rel.max() < 1e-6, rel


@pytest.mark.mpi
def test_soft_wing_coupling_serial_and_parallel_agree():
    """Two-way soft wing (laminar, Re 920, 30 mL): TE deflection, CL, CD on 1 and 2 ranks."""
    from test_coupling import _laminar_wing_case

    from fsi.coupling.softwing import SoftWingFSI

    def run(comm):
        parts = _laminar_wing_case()
        problem = SoftWingFSI(parts["couple"], parts["mesh"], parts["coupling"], comm)
        problem.new_structure()
        r = problem.run_point(4.0, 30.0)
        assert r["converged"]
        return [r["two_way"][k] for k in ("te_dy_m", "CL", "CD")]

    rel = _relative_spread(run)
    assert rel.max() < 1e-6, rel


@pytest.mark.mpi
def test_glider_serial_and_parallel_agree():
    """3D glider, tiny mesh, 4 deg, SST with the wall function (the default; converged):
    CL, CD, CM on 1 and 2 ranks."""
    from fsi.glider.flow import GliderCase, GliderFlow
    from fsi.glider.geometry import GliderModel

    def run(comm):
        row = GliderFlow(GliderModel(alpha_deg=4.0), GliderCase(preset="tiny",
                                                                max_iterations=60), comm).solve()
        assert row["converged"]
        return [row["CL"], row["CD"], row["CM_pitch"]]

    rel = _relative_spread(run)
    assert rel.max() < 1e-6, rel


@pytest.mark.mpi
def test_a_checkpoint_saved_on_all_ranks_resumes_on_one(tmp_path, monkeypatch,
                                                        stop_glider_after):
    """A tiny laminar polar (4 deg, checkpoints every 5 steps) stopped after pseudo step 12 on
    all ranks goes on from its step-10 checkpoint (nodes in the mesh input's numbering, not
    the partition's) on one rank, to the flow of an uninterrupted one-rank run (1e-6; both
    converged by the residual, measured: 2e-10 serially)."""
    import shutil
    from pathlib import Path

    from fsi.glider.flow import GliderCase
    from fsi.glider.polar import run_glider_polar

    world = MPI.COMM_WORLD
    shared = Path(world.bcast(str(tmp_path), root=0)) / "cut"
    case = GliderCase(preset="tiny", model="laminar", max_iterations=60, aoa_deg=[4.0],
                      checkpoint_every=5)

    stopped = stop_glider_after(12)
    with pytest.raises(stopped):
        run_glider_polar(case, shared, comm=world, fields=False)
    monkeypatch.undo()
    world.barrier()
    mine = tmp_path / f"rank{world.rank}"
    shutil.copytree(shared, mine / "cut")  # each rank resumes its own copy
    world.barrier()
    resumed = run_glider_polar(case, mine / "cut", comm=MPI.COMM_SELF, fields=False)[0]
    whole = run_glider_polar(case, mine / "whole", comm=MPI.COMM_SELF, fields=False)[0]
    assert resumed["resumed_from_step"] == 10 and resumed["converged"] and whole["converged"]
    for key in ("CL", "CD", "CM_pitch"):
        assert resumed[key] == pytest.approx(whole[key], rel=1e-6), key
