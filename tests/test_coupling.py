"""Coupling: accelerators on toy maps, conservative data mapping, mesh motion, Turek-Hron."""

import dolfinx
import numpy as np
import pytest
from mpi4py import MPI

from fsi.coupling.accelerators import IQNILS, Aitken, ConstantRelaxation, CouplingSettings
from fsi.coupling.convergence import Absolute, Relative, ResidualRelative
from fsi.coupling.meshmotion import MeshMotion, MeshMotionError
from fsi.coupling.transfer import InterfaceMap
from fsi.errors import ParameterError


def affine(x):
    """Scalar toy map S(x) = -2 x + 3 (fixed point 1; plain iteration diverges)."""
    return -2.0 * x + 3.0


# -- accelerators: hand-computed steps -------------------------------------------------------


def test_constant_relaxation_step():
    acc = ConstantRelaxation(0.25)
    assert acc.update(np.array([0.0]), np.array([3.0]))[0] == pytest.approx(0.75)


def test_aitken_by_hand():
    # x0 = 0 -> S = 3, r0 = 3, omega0 = 0.5 -> x1 = 1.5 -> S = 0, r1 = -1.5
    # omega1 = -0.5 * r0 (r1 - r0) / (r1 - r0)^2 = -0.5 * 3 * (-4.5) / 20.25 = 1/3
    # x2 = 1.5 + (1/3)(-1.5) = 1 (the secant step: exact for a linear scalar map)
    acc = Aitken(0.5)
    x1 = acc.update(np.array([0.0]), affine(np.array([0.0])))
    assert x1[0] == pytest.approx(1.5)
    x2 = acc.update(x1, affine(x1))
    assert acc.omega == pytest.approx(1.0 / 3.0)
    assert x2[0] == pytest.approx(1.0)


def test_aitken_first_factor_is_carried_and_capped():
    acc = Aitken(0.5)
    x1 = acc.update(np.array([0.0]), affine(np.array([0.0])))
    acc.update(x1, affine(x1))  # omega = 1/3
    acc.next_window()
    acc.update(np.array([0.0]), np.array([1.0]))
    assert acc.omega == pytest.approx(1.0 / 3.0)  # carried (below the cap 0.5)
    big = Aitken(0.5, omega_max=1.0)
    big.omega = 0.9
    big.update(np.array([0.0]), np.array([1.0]))
    assert big.omega == pytest.approx(0.5)  # capped by the initial factor


def test_aitken_clamped():
    acc = Aitken(0.5, omega_max=0.8)
    x1 = acc.update(np.array([0.0]), np.array([1.0]))  # S(x) = 1 + 0.9 x: omega -> 10
    acc.update(x1, 1.0 + 0.9 * x1)
    assert acc.omega == pytest.approx(0.8)


def test_iqn_ils_by_hand():
    # x0 = 0 -> S = 3, r0 = 3; first step x1 = 0.1 * 3 = 0.3 -> S = 2.4, r1 = 2.1
    # V = [r1 - r0] = [-0.9], W = [2.4 - 3] = [-0.6], alpha = -r1 / V = 7/3
    # x2 = 2.4 - 0.6 * 7/3 = 1
    acc = IQNILS(omega=0.1)
    x1 = acc.update(np.array([0.0]), affine(np.array([0.0])))
    assert x1[0] == pytest.approx(0.3)
    x2 = acc.update(x1, affine(x1))
    assert x2[0] == pytest.approx(1.0)


def _iterate(acc, S, x, tol=1e-10, max_it=50):
    for k in range(1, max_it + 1):
        xt = S(x)
        if np.linalg.norm(xt - x) < tol * max(np.linalg.norm(xt), 1e-300):
            return k, xt
        x = acc.update(x, xt)
    return max_it + 1, x


def test_iqn_ils_linear_map_and_reuse():
    """A divergent 6D linear fixed point converges in <= n + 2 evaluations; reuse of the
    previous window's columns makes a shifted problem converge at once."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    assert max(abs(np.linalg.eigvals(A))) > 1  # plain iteration diverges
    b = rng.normal(size=6)
    acc = IQNILS(omega=0.1, reuse=2, filter_eps=1e-3)
    its, x = _iterate(acc, lambda x: A @ x + b, np.zeros(6))
    assert its <= 8
    assert np.allclose(x, np.linalg.solve(np.eye(6) - A, b))
    acc.next_window()
    its2, _ = _iterate(acc, lambda x: A @ x + b + 1.0, x)
    assert its2 <= 3


def test_iqn_ils_zero_start_and_filter():
    acc = IQNILS(omega=0.5, filter_eps=0.1)
    x = acc.update(np.zeros(3), np.zeros(3))  # nothing to do: stays zero, no NaN
    assert np.all(x == 0) and np.all(np.isfinite(x))
    # two identical difference columns: the second is dropped by the filter
    acc = IQNILS(omega=0.5, filter_eps=0.1)
    for xt in ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]):
        acc.update(np.zeros(3), np.array(xt))
    assert acc.columns_used == 1 and acc.columns_dropped == 1


def test_iqn_ils_keeps_no_column_below_the_floor():
    # x0 = 0 -> x~ = (1, 0): first step 0.5 * r = (0.5, 0)
    # x1 = (0.5, 0) -> x~ = (1, 0.01): r1 = (0.5, 0.01), |r1 - r0| = |(-0.5, 0.01)| > 0.1: kept
    acc = IQNILS(omega=0.5, min_column_norm=0.1)
    x1 = acc.update(np.zeros(2), np.array([1.0, 0.0]))
    x2 = acc.update(x1, np.array([1.0, 0.01]))
    assert acc.columns_used == 1
    # a difference of norm 0.02 < 0.1 is not kept: the step uses the one column only,
    # alpha = -(V . r2) / |V|^2 with V = (-0.5, 0.01), W = (0, 0.01)
    r1, r2 = np.array([1.0, 0.01]) - x1, np.array([0.52, 0.0])
    assert np.linalg.norm(r2 - r1) < 0.1
    xt = x2 + r2
    x3 = acc.update(x2, xt)
    V, W = np.array([-0.5, 0.01]), np.array([0.0, 0.01])
    assert acc.columns_used == 1
    assert np.allclose(x3, xt + W * (-(V @ r2) / (V @ V)))
    with pytest.raises(ParameterError, match="min_column_m"):
        CouplingSettings(min_column_m=-1.0)


def test_aitken_beats_constant_on_a_toy_map():
    A = np.diag([-0.9, 0.5])
    S = lambda x: A @ x + 1.0  # noqa: E731
    its_c, _ = _iterate(ConstantRelaxation(0.5), S, np.zeros(2))
    its_a, _ = _iterate(Aitken(0.5), S, np.zeros(2))
    its_q, _ = _iterate(IQNILS(0.5), S, np.zeros(2))
    assert its_q < its_a < its_c, (its_q, its_a, its_c)


def test_convergence_measures():
    x, xt = np.array([1.0, 0.0]), np.array([1.0, 1e-9])
    assert Absolute(1e-8).check(x, xt) and not Absolute(1e-10).check(x, xt)
    assert Relative(1e-8).check(x, xt)
    assert Relative(1e-8).check(np.zeros(2), np.zeros(2))  # zero start: no division by 0
    rr = ResidualRelative(1e-2)
    assert not rr.check(np.zeros(2), np.ones(2))
    assert rr.check(np.zeros(2), np.full(2, 1e-3))


@pytest.mark.parametrize("key, value", [("accelerator", "broyden"), ("omega", 0.0),
                                        ("omega", 1.5), ("max_iterations", 0),
                                        ("rel_tol", 2.0)])
def test_coupling_settings_refuse_bad_input(key, value):
    with pytest.raises(ParameterError, match=f"coupling.{key}"):
        CouplingSettings(**{key: value})


# -- data mapping ---------------------------------------------------------------------------


def _curve(n, jitter=0.0, seed=0):
    t = np.sort(np.random.default_rng(seed).uniform(0, 1, n)) if jitter else np.linspace(0, 1, n)
    return np.c_[0.3 * np.cos(3 * t), 0.1 * np.sin(5 * t) + 0.05 * t]


def test_interface_map_is_exact_for_linear_fields():
    solid, fluid = _curve(80), _curve(57, jitter=1.0)
    m = InterfaceMap(solid, fluid, MPI.COMM_SELF)
    field = lambda p: np.c_[1.0 + 2 * p[:, 0] - p[:, 1], 0.5 * p[:, 1]]  # noqa: E731
    assert np.abs(m.consistent(field(solid)) - field(fluid)).max() < 1e-10


def test_interface_map_conserves_force_and_moment():
    """Conservative map: total force and moment (reference and deformed) to round-off."""
    solid, fluid = _curve(80), _curve(57, jitter=1.0)
    m = InterfaceMap(solid, fluid, MPI.COMM_SELF)
    f_f = np.random.default_rng(1).normal(size=fluid.shape)
    f_s = m.conservative(f_f)
    assert np.abs(f_s.sum(0) - f_f.sum(0)).max() < 1e-12 * np.abs(f_f).sum()
    u_s = 0.01 * np.c_[np.sin(solid[:, 0] * 7), solid[:, 0] ** 2]
    for ys, yf in ((solid, fluid), (solid + u_s, fluid + m.consistent(u_s))):
        Ms = np.sum(ys[:, 0] * f_s[:, 1] - ys[:, 1] * f_s[:, 0])
        Mf = np.sum(yf[:, 0] * f_f[:, 1] - yf[:, 1] * f_f[:, 0])
        assert abs(Ms - Mf) < 1e-12 * np.abs(f_f).sum()


# -- mesh motion ----------------------------------------------------------------------------


def _square_with_moving_left_side(n=8):
    mesh = dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, n, n)
    mesh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.locate_entities_boundary(mesh, 1, lambda x: np.isclose(x[0], 0.0))
    tags = dolfinx.mesh.meshtags(mesh, 1, facets, np.full(len(facets), 3, dtype=np.int32))
    return mesh, tags


def test_mesh_motion_moves_walls_exactly_and_refuses_inversion():
    mesh, tags = _square_with_moving_left_side()
    motion = MeshMotion(mesh, tags, (3,))
    p = motion.wall_points()
    d = np.c_[0.2 * np.sin(np.pi * p[:, 1]), np.zeros(len(p))]
    info = motion.move(d)
    assert 0.05 < info["min_jacobian_ratio"] < 1.0
    moved = mesh.geometry.x[motion._node[motion.moving_dofs], :2]
    assert np.abs(moved - (p + d)).max() < 1e-14
    before = mesh.geometry.x.copy()
    with pytest.raises(MeshMotionError, match="inverted cell near"):
        motion.move(5 * d)
    assert np.array_equal(mesh.geometry.x, before)  # not moved


def test_mesh_motion_is_linear_and_path_independent():
    """d(wall) is linear and does not depend on where the mesh was before (a lifting
    re-assembled on the moved mesh broke both, and stalled the accelerators near 1e-6)."""
    mesh, tags = _square_with_moving_left_side()
    motion = MeshMotion(mesh, tags, (3,))
    p = motion.wall_points()
    d = np.c_[0.05 * np.sin(np.pi * p[:, 1]), 0.02 * p[:, 1] * (1 - p[:, 1])]
    motion.move(d)
    once = motion.state()
    motion.move(3 * d)
    motion.move(d)
    assert np.abs(motion.state() - once).max() < 1e-14
    motion.move(2 * d)
    assert np.abs(motion.state() - 2 * once).max() < 1e-14


# -- Turek-Hron (coarse meshes) -------------------------------------------------------------


def test_turek_hron_csm1():
    from fsi.coupling.turek_hron import TurekHronMesh, csm1

    r = csm1(TurekHronMesh.preset("coarse"))
    assert abs(r["uy_A_rel_error"]) < 0.01, r


def test_turek_hron_cfd1():
    from fsi.coupling.turek_hron import TurekHronMesh, cfd1

    r = cfd1(TurekHronMesh.preset("coarse"))
    assert abs(r["drag_rel_error"]) < 0.01 and abs(r["lift_rel_error"]) < 0.03, r


def test_turek_hron_fsi1():
    """Steady FSI1 with IQN-ILS to |r|/|x~| < 1e-8: the benchmark's tolerances, and force and
    moment equal on both sides of the interface."""
    from fsi.coupling.turek_hron import TurekHronMesh, fsi1

    r = fsi1(TurekHronMesh.preset("coarse"), CouplingSettings("iqn-ils"))
    assert r["converged"] and r["relative_residual"] < 1e-8
    assert abs(r["uy_A_m_rel_error"]) < 0.02, r["uy_A_m"]
    assert abs(r["ux_A_m_rel_error"]) < 0.05, r["ux_A_m"]
    assert abs(r["drag_rel_error"]) < 0.01, r["drag"]
    assert abs(r["lift_rel_error"]) < 0.03, r["lift"]
    assert r["force_balance"]["force_rel_difference"] < 1e-10
    assert r["force_balance"]["moment_rel_difference"] < 1e-10


def test_fsi1_that_does_not_converge_stops_with_its_history(tmp_path):
    """Two coupling iterations are not enough: exit code 3, and result.json keeps the
    residual history and the last iterate's numbers."""
    import json

    from fsi.cli import main

    code = main(["bench", "turek-hron", "fsi1", "--mesh", "coarse", "--max-it", "2", "--out",
                 str(tmp_path), "-q"])
    assert code == 3
    r = json.loads((tmp_path / "result.json").read_text())
    assert not r["converged"] and len(r["history"]) == 2
    assert r["history"][1]["relative"] < r["history"][0]["relative"]
    assert abs(r["uy_A_m_rel_error"]) < 0.5  # the last iterate, near the answer


def test_solid_interface_turns_nodal_forces_into_an_equal_load():
    """Nodal forces -> nominal traction by the interface mass matrix: the traction's
    integral equals the sum of the nodal forces to round-off."""
    from fsi.coupling.turek_hron import WET, TurekHronMesh, _parameters, _solid
    from fsi.solid.interface import SolidInterface

    solid, _ = _solid(TurekHronMesh.preset("coarse"), _parameters("FSI1")[0], MPI.COMM_WORLD)
    traction = solid.add_traction(WET)
    interface = SolidInterface(solid, traction, (WET,))
    f = np.random.default_rng(3).normal(size=interface.points.shape)
    interface.set_forces(f)
    total = MPI.COMM_WORLD.allreduce(f.sum(axis=0), op=MPI.SUM)
    assert np.abs(interface.load_total() - total).max() < 1e-12 * np.abs(f).sum()


def test_bench_turek_hron_cli_refuses_bad_input(capsys):
    from fsi.cli import main

    assert main(["bench", "turek-hron", "fsi1", "--accelerator", "newton", "--out", "x"]) == 2
    assert "--accelerator (bench.accelerator)" in capsys.readouterr().err
    assert main(["bench", "turek-hron", "fsi1", "--max-it", "0", "--out", "x"]) == 2
    assert "--max-it (bench.max_iterations)" in capsys.readouterr().err
    assert main(["bench", "turek-hron", "2d-1", "--out", "x"]) == 2


def test_bench_case_file_refuses_bad_input_and_is_written_back(tmp_path, capsys):
    from fsi.cli import main

    case = tmp_path / "bench.toml"
    case.write_text("[bench]\nomega = 1.5\n")
    assert main(["bench", "turek-hron", "fsi1", "--case", str(case), "--out", "x"]) == 2
    assert "bench.omega = 1.5" in capsys.readouterr().err
    case.write_text("[bench]\nmesh = \"coarse\"\n")
    assert main(["bench", "turek-hron", "csm1", "--case", str(case), "--out",
                 str(tmp_path / "o"), "-q"]) == 0
    written = (tmp_path / "o" / "case.toml").read_text()
    assert 'mesh = "coarse"' in written and "rel_tol" in written and "exit_code = 0" in written


# -- soft wing: input contract ----------------------------------------------------------------


@pytest.mark.parametrize("table, key, value, name", [
    ("couple", "speed_kn", 1.0, "couple.speed_kn"),          # a wrong unit is an unknown key
    ("couple", "colour", "red", "couple.colour"),
    ("couple", "inflation_mL", [0.0, 150.0], "couple.inflation_mL"),
    ("couple", "unsteady_dt_c", 0.0, "couple.unsteady_dt_c"),
    ("couple", "unsteady_time_c", 0.1, "couple.unsteady_time_c"),  # under 10 steps
    ("couple", "cfl_max", 1.0, "couple.cfl_max"),
    ("coupling", "accelerator", "anderson", "coupling.accelerator"),
    ("coupling", "omega", 0.0, "coupling.omega"),
    ("coupling", "max_iterations", 0, "coupling.max_iterations"),
])
def test_couple_case_file_refuses_bad_input(tmp_path, capsys, table, key, value, name):
    import tomli_w

    from fsi.cli import main

    case = tmp_path / "case.toml"
    case.write_text(tomli_w.dumps({table: {key: value}}))
    assert main(["couple", str(case), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert name in err and "Traceback" not in err


def test_a_case_file_leaving_out_tables_and_keys_gets_the_command_defaults(tmp_path):
    """``fsi couple --case`` without a [coupling] table (or with some of its keys) couples
    as ``fsi couple`` without a case file: the soft wing's IQN-ILS at 1e-3, not the
    dataclass's 1e-8 (32 coupling iterations instead of 3 per point, measured)."""
    from dataclasses import replace

    import tomli_w

    from fsi.config import read_case
    from fsi.coupling.softwing import CASE_TABLES, coarse_fluid_mesh, default_coupling

    defaults = {"mesh": coarse_fluid_mesh(), "coupling": default_coupling()}
    case = tmp_path / "case.toml"
    case.write_text(tomli_w.dumps({"couple": {"speed_m_s": 0.25}}))
    parts = read_case(case, CASE_TABLES, defaults)
    assert parts["mesh"] == coarse_fluid_mesh() and parts["coupling"] == default_coupling()
    case.write_text(tomli_w.dumps({"coupling": {"max_iterations": 7}}))
    parts = read_case(case, CASE_TABLES, defaults)
    assert parts["coupling"] == replace(default_coupling(), max_iterations=7)
    assert defaults["coupling"] == default_coupling()  # the defaults were not changed


def test_inflation_pressures_follow_the_paper():
    from fsi.coupling.softwing import inflation_pressure_Pa

    assert inflation_pressure_Pa(60.0) == pytest.approx(35.5e3)  # Table II
    assert inflation_pressure_Pa(15.0) == pytest.approx(8.8e3, rel=0.01)  # the paper's fit
    assert inflation_pressure_Pa(0.0) == 0.0
    with pytest.raises(ParameterError, match="inflation_mL"):
        inflation_pressure_Pa(-5.0)


# -- soft wing: two-way coupling end to end (laminar, Re 920) ---------------------------------


def _laminar_wing_case():
    from fsi.coupling.softwing import CoupleCase
    from fsi.fluid.airfoil import AirfoilMesh

    # water density, a viscous liquid (nu 1e-4): the paper's dynamic pressure at a laminar Re
    case = CoupleCase(speed_m_s=0.4, nu_m2_s=1e-4, aoa_deg=[4.0], inflation_mL=[0.0, 30.0],
                      model="laminar", cl_tol=1e-10)
    return {"couple": case, "mesh": AirfoilMesh(farfield_chords=10, surface_cells=40,
                                                h_far=2.0),
            "coupling": CouplingSettings(rel_tol=1e-6)}


def test_soft_wing_two_way_coupling(tmp_path):
    """``fsi couple CASE.toml``: lift unloads the pressure-driven downward TE deflection, the
    uninflated wing bends up, the inflated one separates over more of its suction side; force
    and moment balance across the interface; outputs exist."""
    import json

    from fsi.cli import main
    from fsi.config import write_case

    write_case(tmp_path / "wing.toml", _laminar_wing_case())
    assert main(["couple", str(tmp_path / "wing.toml"), "--out", str(tmp_path), "-q"]) == 0
    records = json.loads((tmp_path / "couple.json").read_text())["records"]
    assert all(r["converged"] for r in records)
    flat, inflated = records
    assert flat["one_way"]["te_dy_m"] == 0.0
    assert 0.0 < flat["two_way"]["te_dy_m"] < 1e-4  # lifted, by microns
    assert inflated["one_way"]["te_dy_m"] < -1e-3  # 18.8 kPa: millimetres down
    assert 0.0 < inflated["two_way"]["te_dy_m"] - inflated["one_way"]["te_dy_m"] < 1e-3
    # the inflated section (bumped skin, deflected tail) adds to the suction side's laminar
    # separation at Re 920
    # (measured: 30 % -> 39 % of the upper surface under reversed flow; the lower surface
    # only the strip ahead of the stagnation point, 1 %)
    assert inflated["two_way"]["reversed_upper"] > flat["two_way"]["reversed_upper"] + 0.05
    assert all(r["two_way"]["reversed_lower"] < 0.03 for r in records)
    for r in records:
        assert r["coupling_history"][-1]["relative"] < 1e-6
        assert r["force_balance"]["force_rel_difference"] < 1e-10
        assert r["force_balance"]["moment_rel_difference"] < 1e-10
    assert len(records) == 2
    for name in ("couple.csv", "case.toml", "summary.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert len(list((tmp_path / "profiles").glob("*.png"))) == 4  # profiles, C_p and C_f
    assert len(list((tmp_path / "profiles").glob("*_surface.csv"))) == 2


def test_a_coupling_that_does_not_converge_is_recorded_with_its_reason(tmp_path):
    """``fsi couple`` with one coupling iteration allowed: the point is kept, not converged,
    with the coupling's message as its error, and the command exits 3."""
    import json
    from dataclasses import replace

    from fsi.cli import main
    from fsi.config import write_case

    parts = _laminar_wing_case()
    parts["couple"] = replace(parts["couple"], inflation_mL=[30.0])
    parts["coupling"] = replace(parts["coupling"], max_iterations=1)
    write_case(tmp_path / "wing.toml", parts)
    assert main(["couple", str(tmp_path / "wing.toml"), "--out", str(tmp_path), "-q"]) == 3
    (record,) = json.loads((tmp_path / "couple.json").read_text())["records"]
    assert not record["converged"] and record["coupling_iterations"] == 1
    assert "not converged in 1 iterations" in record["error"]
    assert record["one_way"]["te_dy_m"] < -1e-3  # the one-way point is kept


def test_a_point_whose_flow_does_not_settle_is_coupled_on_its_time_mean(tmp_path):
    """``fsi couple --max-flow-it 5 --unsteady-time 5 --unsteady-dt 0.25``: the steady solves
    stop unconverged, so every flow solve of the point is a march on the current shape and
    the wing is loaded by its mean nodal forces. The laminar flow at Re 920 has a steady
    state, and the point coupled on time means is the point coupled on steady solves: the
    same deformation and coefficients to within what the march's second half leaves of its
    start. Measured: the one-way C_L, marched from 5 pseudo steps, 0.45 % low with a std of
    1.5e-4; the settled two-way one (std 1.3e-6) 8e-5 high, its C_D 4e-6, and the flow's
    part of the deformation 0.06 % (with the time step's term in the stabilisation's tau,
    before the march dropped it: 0.2 % low and 2.3 %)."""
    import json

    from fsi.cli import main
    from fsi.config import write_case

    parts = _laminar_wing_case()
    parts["couple"].inflation_mL = [30.0]
    parts["coupling"] = CouplingSettings(rel_tol=1e-5)
    write_case(tmp_path / "wing.toml", parts)
    runs = {"steady": [], "mean": ["--max-flow-it", "5", "--unsteady-time", "5",
                                   "--unsteady-dt", "0.25"]}
    for name, options in runs.items():
        assert main(["couple", str(tmp_path / "wing.toml"), *options, "--out",
                     str(tmp_path / name), "-q"]) == 0
    steady, mean = (json.loads((tmp_path / name / "couple.json").read_text())["records"][0]
                    for name in runs)
    assert steady["converged"] and mean["converged"]
    assert steady["two_way"]["flow"] == "steady"
    assert mean["one_way"]["flow"] == mean["two_way"]["flow"] == "time mean"
    assert mean["two_way"]["march_time_c"] == pytest.approx(5.0)
    for key, rel in (("CL", 1e-2), ("CD", 2e-3)):
        assert mean["one_way"][key] == pytest.approx(steady["one_way"][key], rel=rel)
    for key, rel in (("CL", 5e-4), ("CD", 1e-4)):  # settled: the steady flow itself
        assert mean["two_way"][key] == pytest.approx(steady["two_way"][key], rel=rel)
    # the flow's part of the deformation: the two-way minus the one-way TE deflection
    lift_back = [r["two_way"]["te_dy_m"] - r["one_way"]["te_dy_m"] for r in (steady, mean)]
    assert lift_back[0] > 1e-5  # 24 microns at this dynamic pressure
    assert lift_back[1] == pytest.approx(lift_back[0], rel=0.01)
    assert mean["two_way"]["CL_std"] < 1e-4 < mean["one_way"]["CL_std"]  # settled by then


def test_a_coupled_flow_that_fails_starts_again_from_uniform_flow():
    """A flow solve inside a coupling iteration that fails (a stand-in divergence of the
    second static solve, the flow of coupling iteration 2) is solved again from uniform flow
    on its shape, and the coupling goes on to the fixed point it reaches without the
    failure: the same deformation and coefficients to the coupling's tolerance (1e-6 of the
    interface displacement; measured: TE deflection 1.8e-7 apart, C_L 3e-8, C_D 5e-9, in 4
    coupling iterations against 5); the record names the restart."""
    from dataclasses import replace

    from fsi.coupling.softwing import SoftWingFSI
    from fsi.errors import ConvergenceError
    from fsi.fluid.polar import UNIFORM

    parts = _laminar_wing_case()
    case = replace(parts["couple"], inflation_mL=[30.0])
    records = []
    for fail_at in (None, 2):
        problem = SoftWingFSI(case, parts["mesh"], parts["coupling"], MPI.COMM_SELF)
        problem.new_structure()
        steady, calls = problem.flow_interface._steady, []

        def flaky(steady=steady, calls=calls, fail_at=fail_at, section=problem.flow):
            calls.append(section.at_freestream)
            if len(calls) == fail_at:
                raise ConvergenceError("stand-in divergence")
            return steady()

        problem.flow_interface._steady = flaky
        records.append(problem.run_point(4.0, 30.0))
        problem.destroy()
    plain, restarted = records
    assert plain["converged"] and restarted["converged"]
    assert plain["flow_restarts"] == []
    assert restarted["flow_restarts"] == [{"iteration": 2, "restart": UNIFORM}]
    assert "flow_restarted" not in restarted["one_way"]
    assert calls[fail_at] is True  # the retry of solve 2 began at uniform flow
    for key in ("te_dy_m", "CL", "CD"):
        assert restarted["two_way"][key] == pytest.approx(plain["two_way"][key], rel=1e-6)


def test_time_windows_checkpoint_and_steady_fixed_point():
    """Time windows (BDF flow on the moving mesh, quasi-static flap): a window that needs many
    coupling iterations restarts each from its checkpoint (the flow advances one dt, not one
    per iteration); the converged steady FSI1 state is a fixed point of the windows (zero
    mesh velocity at rest), up to the dt-dependence of the stabilisation."""
    from fsi.coupling.turek_hron import TurekHronMesh, _point_A, build_fsi1

    coupling = CouplingSettings("iqn-ils", rel_tol=1e-6)
    driver, flow, solid = build_fsi1(TurekHronMesh.preset("coarse"), coupling)
    driver.flow.start_unsteady()  # from the rigid flow: the flap starts to move
    first = driver.advance(0.05)
    assert first.converged and first.iterations > 3
    assert flow.time == pytest.approx(0.05) and flow._steps_taken == 1

    driver, flow, solid = build_fsi1(TurekHronMesh.preset("coarse"),
                                     CouplingSettings("iqn-ils", rel_tol=1e-8))
    driver.solve_static()
    steady = _point_A(solid)
    driver.flow.start_unsteady()
    for _ in range(2):
        assert driver.advance(0.05).converged
    # not to round-off: the unsteady tau_M has the 4/dt^2 term the steady one lacks, which moves
    # the discrete steady state by 2.8e-6 (measured); with the mesh history left at the
    # reference (a wall velocity d/dt) the second window did not converge at all (measured)
    assert np.abs(_point_A(solid) - steady).max() < 1e-4 * np.abs(steady).max()


def test_mesh_motion_survives_20mm_te_deflection_on_the_default_wing_mesh():
    """The default NACA 0016 wing mesh (y+ 1 boundary layer) under a 20 mm trailing-edge
    deflection of the soft part (a bending shape): no inverted or badly distorted cell."""
    from fsi.fluid.airfoil import AirfoilMesh, airfoil_mesh
    from fsi.fluid.polar import SOFT_WALL, _split_wall
    from fsi.geometry.softwing import SoftWingSection

    section = SoftWingSection()
    c, x0 = section.chord_m, section.insert_x_over_c * section.chord_m
    data, _ = airfoil_mesh(section.profile(), 0.4 * c / 1e-6, AirfoilMesh(), MPI.COMM_WORLD)
    tags = _split_wall(data.mesh, data.facet_tags, x0)
    motion = MeshMotion(data.mesh, tags, (SOFT_WALL,))
    p = motion.wall_points()
    s = np.clip((p[:, 0] - x0) / (c - x0), 0.0, 1.0)
    info = motion.move(np.c_[np.zeros(len(p)), -0.020 * s**2])
    assert info["min_jacobian_ratio"] > 0.5, info
    te = np.argmax(p[:, 0])
    assert data.mesh.geometry.x[motion._node[motion.moving_dofs[te]], 1] == pytest.approx(
        p[te, 1] - 0.020)
