"""The soft-wing structure: paper pressures, sign convention, symmetry, CLI contract."""

import json
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from fsi.errors import ParameterError
from fsi.solid.study import paper_pressures_Pa
from fsi.solid.wing import SoftWingSolid, WingSolidOptions, check_pressure


@pytest.fixture(scope="module")
def coarse_sweep():
    wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), comm=MPI.COMM_SELF)
    out = []
    for p in [p for p in paper_pressures_Pa() if p > 0]:
        r = wing.inflate(p)
        out.append((p, r, wing.te_displacement(), wing.chamber_area_change(), wing.camber()))
    return out


def test_converges_at_every_paper_pressure(coarse_sweep):
    assert len(coarse_sweep) == 5
    assert all(r.converged for _, r, *_ in coarse_sweep)


def test_inflation_bends_te_to_pressure_side_monotonically(coarse_sweep):
    dy = [te[1] for _, _, te, _, _ in coarse_sweep]
    assert all(d < 0 for d in dy)
    assert np.all(np.diff(dy) < 0)
    area = [a for *_, a, _ in coarse_sweep]
    assert np.all(np.diff(area) > 0) and area[0] > 0
    camber = [c["max_camber_m"] for *_, c in coarse_sweep]
    assert all(c > 0 for c in camber)


def test_negative_pressure_is_the_mirror_image():
    wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), comm=MPI.COMM_SELF)
    wing.inflate(18.8e3)
    up = wing.te_displacement()
    wing2 = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), comm=MPI.COMM_SELF)
    wing2.inflate(-18.8e3)
    down = wing2.te_displacement()
    assert down[1] == pytest.approx(-up[1], rel=0.02)  # meshes are not exactly mirror images
    assert down[0] == pytest.approx(up[0], rel=0.05, abs=2e-5)


@pytest.mark.parametrize("p", [-100.1e3, 200.1e3])
def test_pressure_range(p):
    with pytest.raises(ParameterError, match="pressure_Pa"):
        check_pressure(p)


def test_cli_contract_and_errors(tmp_path):
    cmd = [sys.executable, "-m", "fsi.cli", "solid", "--mesh", "coarse", "-q"]
    ok = subprocess.run(cmd + ["--pressure", "8.8e3", "--out", str(tmp_path)],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    data = json.loads((tmp_path / "solid.json").read_text())
    for key in ("pressure_Pa", "converged", "te_displacement_m", "max_camber_m",
                "max_camber_x_over_c", "chamber_area_change_m2", "newton_iterations",
                "num_dofs", "wall_time_s"):
        assert key in data
    assert data["converged"] and data["te_displacement_m"][1] < 0
    assert (tmp_path / "case.toml").exists() and (tmp_path / "profile.png").exists()
    bad = subprocess.run(cmd + ["--pressure", "3e5", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "pressure_Pa" in bad.stderr and "Traceback" not in bad.stderr
    case = tmp_path / "bad.toml"
    case.write_text("[section]\nskin_thickness_m = 0.02\n")
    bad = subprocess.run(cmd + ["--case", str(case), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "section.skin_thickness_m" in bad.stderr
    case.write_text("[solid]\npresure_Pa = 1.0\n")
    bad = subprocess.run(cmd + ["--case", str(case), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "solid.presure_Pa" in bad.stderr
    case.write_text('[solver]\npredictor = "tangent"\n')
    bad = subprocess.run(cmd + ["--case", str(case), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "solver.predictor" in bad.stderr and "secant|none" in bad.stderr


def test_resolved_case_reruns_identically(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    cmd = [sys.executable, "-m", "fsi.cli", "solid", "--mesh", "coarse", "-q"]
    subprocess.run(cmd + ["--pressure", "8.8e3", "--out", str(a)], check=True)
    subprocess.run(cmd + ["--case", str(a / "case.toml"), "--out", str(b)], check=True)
    ja = json.loads((a / "solid.json").read_text())
    jb = json.loads((b / "solid.json").read_text())
    assert ja["te_displacement_m"] == jb["te_displacement_m"]


@pytest.mark.slow
def test_mesh_convergence_richardson():
    """TE deflection at 51.2 kPa on three meshes: finest within 1 % of the extrapolate."""
    dy = []
    for mesh in ("coarse", "default", "fine"):
        wing = SoftWingSolid(options=WingSolidOptions(mesh=mesh), comm=MPI.COMM_SELF)
        assert wing.inflate(51.2e3).converged
        dy.append(wing.te_displacement()[1])
    e1, e2 = dy[0] - dy[1], dy[1] - dy[2]
    order = np.log(abs(e1 / e2)) / np.log(2.0)
    extrapolated = dy[2] - e2 / (2**order - 1)
    assert abs(dy[2] - extrapolated) < 0.01 * abs(extrapolated)


def test_failed_ramp_keeps_last_converged_state():
    from fsi.solid.solver import SolverSettings

    tight = SolverSettings(newton_max_it=4, max_cutbacks=1, load_steps=2)
    wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), settings=tight,
                         comm=MPI.COMM_SELF)
    result = wing.inflate(51.2e3)
    assert not result.converged
    assert 0.0 <= result.reached_pressure_Pa < 51.2e3
    assert "last converged pressure" in result.message
    assert wing.pressure_Pa == result.reached_pressure_Pa
    # the kept state is the converged one: re-solving at that pressure needs no iteration
    assert wing.solid.newton() <= 1


def test_3d_extruded_with_plane_ends_matches_plane_strain():
    """The 3D mode (extruded span, u_z = 0 at both ends) reproduces the 2D section."""
    out = {}
    for dim in (2, 3):
        opts = WingSolidOptions(mesh=0.004, dim=dim, span_m=0.008, span_layers=1,
                                span_ends="plane")
        wing = SoftWingSolid(options=opts, comm=MPI.COMM_SELF)
        assert wing.inflate(8.8e3).converged
        out[dim] = (wing.te_displacement()[1], wing.chamber_area_change())
    assert out[3][0] == pytest.approx(out[2][0], rel=0.02)
    assert out[3][1] == pytest.approx(out[2][1], rel=0.02)


def test_inflating_to_the_current_pressure_is_a_converged_no_op():
    """The paper sweep starts at 0 Pa: nothing to solve, the unloaded state is the answer."""
    from mpi4py import MPI

    from fsi.solid.wing import SoftWingSolid, WingSolidOptions

    wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"), comm=MPI.COMM_SELF)
    result = wing.inflate(0.0)
    assert result.converged and result.steps == [] and result.reached_pressure_Pa == 0.0
    assert max(abs(v) for v in wing.te_displacement()) == 0.0


def test_secant_predictor_reaches_the_same_state_in_fewer_newton_iterations():
    """Newton started on the secant through the last two load steps lands on the same
    equilibrium as Newton started at the last step (to Newton's tolerance) in fewer iterations
    (measured on the coarse mesh, 0 -> 51.2 kPa: 27 against 38). With 6 iterations a step the
    ramp fails after predicted steps twice: each failure goes back to the converged state."""
    from fsi.solid.solver import SolverSettings

    def ramp(**kw):
        wing = SoftWingSolid(options=WingSolidOptions(mesh="coarse"),
                             settings=SolverSettings(**kw), comm=MPI.COMM_SELF)
        r = wing.inflate(51.2e3)
        assert r.converged
        return wing, sum(s.newton_iterations for s in r.steps), wing.te_displacement()

    _, its_none, te_none = ramp(predictor="none")
    _, its_secant, te_secant = ramp(predictor="secant")
    assert its_secant <= 0.8 * its_none
    assert np.allclose(te_secant, te_none, rtol=0, atol=1e-11)  # |te| 0.033 m; 2e-14 m apart
    wing, _, te_tight = ramp(predictor="secant", newton_max_it=6, load_steps=8, max_cutbacks=2)
    assert np.allclose(te_tight, te_none, rtol=0, atol=1e-10)  # measured 1.1e-11 m
    assert wing.solid.newton() <= 1
