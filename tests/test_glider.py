"""The 3D glider: geometry checks, the 3D wall distance, P1-P1 rates, polars and their resume."""

import json
import math
import subprocess
import sys
from dataclasses import replace

import dolfinx
import numpy as np
import pytest
from mpi4py import MPI

import fsi  # noqa: F401  (dolfinx_solver first)
from fsi.errors import ParameterError
from fsi.fluid.benchmarks import manufactured
from fsi.fluid.ns import STALL_CFL_FACTOR
from fsi.fluid.walldistance import distance_to_triangles, wall_distance
from fsi.geometry.naca import naca4
from fsi.glider.flow import (
    REJECT_RISE,
    GliderCase,
    GliderFlow,
    friction_lines,
    resolved_scale,
)
from fsi.glider.geometry import (
    HULL,
    INLET,
    OUTLET,
    SIDE,
    SYMMETRY,
    TOP_BOTTOM,
    WING_RIGHT,
    GliderDomain,
    GliderGeometry,
    GliderModel,
    wetted_areas_m2,
)
from fsi.glider.polar import run_glider_polar


@pytest.mark.parametrize("kwargs, name", [
    ({"span_m": 0.0}, "glider.span_m"),
    ({"span_m": 0.02}, "glider.span_m"),  # inside the hull
    ({"wing_le_fraction": 0.9}, "glider.wing_le_fraction"),  # chord beyond the base
    ({"wing_le_fraction": -0.1}, "glider.wing_le_fraction"),
    ({"hull_diameter_m": 0.3}, "glider.hull_diameter_m"),
    ({"wing_section": "naca00"}, "profile"),
])
def test_glider_geometry_refuses_bad_dimensions(kwargs, name):
    with pytest.raises(ParameterError) as err:
        GliderGeometry(**kwargs)
    assert err.value.name == name


@pytest.mark.parametrize("key", ["upstream", "downstream", "side", "vertical"])
def test_domain_smaller_than_the_papers_is_refused(key):
    with pytest.raises(ParameterError) as err:
        GliderDomain(**{key: 1.0})
    assert err.value.name == f"domain.{key}"


def test_glider_cli_bad_input_exit_2(tmp_path):
    for args in (["--span", "-1"], ["--aoa", "-30,0"], ["--preset", "huge"],
                 ["--speed", "0"], ["--cfl-max", "1"], ["--linear-solver", "ilu", "--out-of-core"],
                 ["--checkpoint-every", "-1"], ["--grad-div", "-1"],
                 ["--preset", "tiny", "--aoa", "0", "--start-from", str(tmp_path / "none")]):
        r = subprocess.run([sys.executable, "-m", "fsi.cli", "glider", "polar", *args,
                            "--out", str(tmp_path)], capture_output=True, text=True)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and "not allowed" in r.stderr, r.stderr


def test_a_written_case_file_runs_the_same_polar_with_its_mesh_table(tmp_path):
    """``OUT/case.toml`` is the case: read back it gives the same hash (so the point is found
    done), with the glider as given (the scale is applied once) and the ``[mesh]`` sizes that
    differ from the preset's. Bad mesh sizes are refused, naming ``mesh.<key>``."""
    import tomllib

    case = tmp_path / "in.toml"
    case.write_text('[glider_case]\npreset = "tiny"\nmodel = "laminar"\nmax_iterations = 60\n'
                    'speed_m_s = 0.26\naoa_deg = [2.0]\n\n[mesh]\nwing_size = 0.3\n')
    out = tmp_path / "out"

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "fsi.cli", "glider", "polar", *args,
                               "--out", str(out)], capture_output=True, text=True)

    r = cli("--case", str(case))
    assert r.returncode == 0, r.stderr
    written = tomllib.loads((out / "case.toml").read_text())
    assert written["mesh"] == {"wing_size": 0.3}
    assert written["glider"]["hull_length_m"] == GliderGeometry().hull_length_m
    assert written["glider_case"]["scale"] == 0.0  # 0.50 / 0.26 = 1.92 again when read
    summary = json.loads((out / "glider_polar.json").read_text())
    assert summary["mesh"]["wing_size"] == 0.3
    assert summary["glider"]["hull_length_m"] == pytest.approx(0.213 * 0.50 / 0.26)
    r = cli("--case", str(out / "case.toml"), "--status")
    assert r.returncode == 0 and "alpha +2.0 deg done before" in r.stderr, r.stderr
    for table, name in (("[mesh]\nedge_size = 2.0\n", "mesh.edge_size"),
                        ("[mesh]\nwing = 0.1\n", "mesh.wing"),
                        ("mesh = 3\n", "mesh")):
        case.write_text(table)
        r = cli("--case", str(case), "--status")
        assert r.returncode == 2 and name in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_warm_start_cfl_below_2_is_refused():
    with pytest.raises(ParameterError, match="glider_case.warm_cfl"):
        GliderCase(warm_cfl=1.0)
    # above the cap it is capped, not refused: a case that lowers cfl_max keeps working
    assert GliderCase(cfl_max=10.0).warm_cfl == 20.0


def test_auto_scale_keeps_the_laboratory_reynolds_number():
    """0.26 m/s: the paper's scale-up 0.409 / 0.213 (to 0.2 %)."""
    s = resolved_scale(GliderCase(speed_m_s=0.26))
    assert abs(s / (0.409 / 0.213) - 1) < 2e-3
    assert resolved_scale(GliderCase(speed_m_s=0.26, scale=1.0)) == 1.0


def test_wetted_areas_match_the_hand_formula():
    """The OpenCASCADE wetted areas of the default glider against closed forms: hull =
    ellipsoidal nose + cylinder + cone + base disc - two root footprints; wing = section
    perimeter x exposed half-span + tip cap (the root meets the cylinder at |y| ~ R)."""
    g = GliderGeometry()
    L, R = g.hull_length_m, 0.5 * g.hull_diameter_m
    a, t, rb = g.nose_fraction * L, g.tail_fraction * L, g.base_diameter_fraction * R
    th = np.linspace(0.0, 0.5 * math.pi, 20001)
    x, r = a * (1 - np.cos(th)), R * np.sin(th)
    nose = np.sum(math.pi * (r[1:] + r[:-1]) * np.hypot(np.diff(x), np.diff(r)))
    hull_shell = (nose + 2 * math.pi * R * (L - t - a) + math.pi * (R + rb) * math.hypot(t, R - rb)
                  + math.pi * rb**2)
    p = naca4(g.wing_section, n=400, chord=g.chord_m)
    ring = np.vstack([p.upper, p.lower[::-1]])
    perimeter = np.sum(np.hypot(*np.diff(ring, axis=0).T))
    section = 0.5 * abs(np.dot(ring[:, 0], np.roll(ring[:, 1], -1))
                        - np.dot(ring[:, 1], np.roll(ring[:, 0], -1)))
    areas = wetted_areas_m2(GliderModel(g))
    assert areas["hull"] == pytest.approx(hull_shell - 2 * section, rel=1e-4)
    for side in ("wing_right", "wing_left"):
        assert areas[side] == pytest.approx(perimeter * (0.5 * g.span_m - R) + section,
                                            rel=3e-3)
    # Blasius and ITTC-1957 lines on those areas (chord and hull Reynolds numbers)
    case = GliderCase(speed_m_s=0.50)
    lines = friction_lines(GliderModel(g), case)
    wings = areas["wing_right"] + areas["wing_left"]
    re_c, re_l = 0.50 * g.chord_m / 1e-6, 0.50 * L / 1e-6
    assert lines["CD_friction_laminar"] == pytest.approx(
        (1.328 / math.sqrt(re_c) * wings + 1.328 / math.sqrt(re_l) * areas["hull"])
        / g.reference_area_m2, rel=1e-12)
    assert lines["CD_friction_laminar"] < lines["CD_friction_turbulent"]


def test_wall_distance_3d_exact_on_flat_and_edge_cases():
    """Distance to a unit-square wall (two triangles) above, beside and beyond a corner."""
    tris = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]],
                    dtype=float)
    pts = np.array([[0.3, 0.6, 0.25], [1.5, 0.5, 0.0], [2.0, 2.0, 1.0], [0.5, 0.5, -0.1]])
    exact = [0.25, 0.5, math.sqrt(3.0), 0.1]
    assert np.allclose(distance_to_triangles(pts, tris), exact, atol=1e-14)


def test_wall_distance_3d_on_a_box_mesh():
    """The distance to the bottom z = 0 of a box is z at every vertex."""
    mesh = dolfinx.mesh.create_box(MPI.COMM_SELF, [[0, 0, 0], [1, 1, 0.5]], [4, 4, 3])
    fdim = 2
    mesh.topology.create_connectivity(fdim, 3)
    facets = dolfinx.mesh.locate_entities_boundary(mesh, fdim, lambda x: np.isclose(x[2], 0))
    tags = dolfinx.mesh.meshtags(mesh, fdim, np.sort(facets), np.full(len(facets), 5, np.int32))
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    d = wall_distance(V, tags, [5])
    z = V.tabulate_dof_coordinates()[:, 2]
    assert np.abs(d.x.array - z).max() < 1e-12


def test_equal_order_p1_rates():
    """P1-P1 with SUPG/PSPG at Re 100, grad-div off (P1_GRAD_DIV, as the P1 sections and
    the plate): the optimal rates, velocity L2 2, H1 1, pressure L2 2 (measured 2.01 / 1.00 /
    2.01 between 32 and 64 cells), and a velocity error at 64 cells under 0.003 (measured
    0.0017; with the glider's grad-div factor 5 the P1 velocity locks: 0.0128, rates 1.9 /
    1.3 / 1.9)."""
    runs = [manufactured(n, degree=1, comm=MPI.COMM_SELF) for n in (16, 32, 64)]
    assert all(r["converged"] for r in runs)
    rate = {k: np.log2(runs[-2][k] / runs[-1][k]) for k in ("u_L2", "u_H1", "p_L2")}
    assert rate["u_L2"] > 1.9 and rate["u_H1"] > 0.95 and rate["p_L2"] > 1.9, rate
    assert runs[-1]["u_L2"] < 0.003, runs[-1]


def _tiny_case(**kw) -> GliderCase:
    return GliderCase(**({"preset": "tiny", "max_iterations": 60, "model": "laminar"} | kw))


def test_edge_refinement_puts_small_cells_at_the_leading_and_trailing_edges():
    """``edge_size`` refines along the wing's two spanwise edges (found from the geometry:
    the leading and the trailing edge of the half model's wing): the wing facets within
    0.15 c of the leading edge shrink towards the edge size, those at mid-chord do not."""
    from fsi.geometry.meshing import gmsh_session
    from fsi.glider.geometry import _wing_edges, build_glider, mesh_preset

    g = GliderGeometry()
    c = g.chord_m
    sizes = {}
    for edge in (0.0, 0.05):
        opts = replace(mesh_preset("tiny"), wing_size=0.2, edge_size=edge)
        with gmsh_session() as gm:
            build_glider(gm, GliderModel(g, 0.0), opts)
            wing = [int(t) for t in gm.getEntitiesForPhysicalGroup(2, WING_RIGHT)]
            assert len(_wing_edges(gm, wing)) == 2
            lengths, x_mid = [], []
            for s in wing:
                _, _, nodes = gm.mesh.getElements(2, s)
                xyz = np.vstack([gm.mesh.getNode(int(n))[0] for n in nodes[0]]).reshape(-1, 3, 3)
                lengths.append(np.linalg.norm(xyz[:, 1] - xyz[:, 0], axis=1))
                x_mid.append(xyz[:, :, 0].mean(axis=1))
        h, x = np.concatenate(lengths), np.concatenate(x_mid)
        x_le = g.wing_le_fraction * g.hull_length_m
        sizes[edge] = (np.median(h[x < x_le + 0.15 * c]) / c,
                       np.median(h[abs(x - x_le - 0.5 * c) < 0.1 * c]) / c)
    assert sizes[0.05][0] < 0.5 * sizes[0.0][0], sizes
    assert sizes[0.05][1] > 0.5 * sizes[0.0][1], sizes
    with pytest.raises(ParameterError, match="edge_size"):
        replace(mesh_preset("tiny"), edge_size=0.5).__post_init__()


def test_tiny_glider_mesh_and_loads():
    """The half model has every boundary; lift and drag come out positive at 4 deg, the wings'
    flow is attached and the pitching moment is the sum of the parts' r x F (consistent nodal
    forces)."""
    flow = GliderFlow(GliderModel(GliderGeometry(), 4.0), _tiny_case(), MPI.COMM_SELF)
    present = set(np.unique(flow.tags.values).tolist())
    assert {INLET, OUTLET, SIDE, TOP_BOTTOM, SYMMETRY, HULL, WING_RIGHT} <= present
    row = flow.solve()
    assert row["converged"]
    assert row["CL"] > 0 and row["CD"] > 0
    assert row["wing_reversed_upper"] == row["wing_reversed_lower"] == 0.0  # attached
    assert row["CY"] == 0 and row["CM_roll"] == 0  # half model: zero by symmetry
    assert "wing_turbulent_upper" not in row  # laminar: no turbulent fractions
    assert abs(row["CL_hull"] + row["CL_wing_right"] - row["CL"]) < 1e-12
    # the restart after a diverged warm start is the cold start: the same steps, the same CL
    flow.restart_from_freestream()
    again = flow.solve()
    assert again["iterations"] == row["iterations"]
    assert again["CL"] == pytest.approx(row["CL"], rel=1e-10, abs=1e-14)


def test_out_of_core_factors_give_the_same_flow_and_keep_the_cache(tmp_path):
    """MUMPS's out-of-core LU (the factors on disk) is the same factorisation: the same pseudo
    steps and coefficients as in core; the option survives a reset of the factorisations,
    and a polar resumed out of core reuses the points computed in core."""
    case = _tiny_case(aoa_deg=[4.0])
    rows = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)
    point = next((tmp_path / "points").glob("*.json"))
    stamp = point.stat().st_mtime_ns
    ooc = _tiny_case(aoa_deg=[4.0], out_of_core=True)
    run_glider_polar(ooc, tmp_path, comm=MPI.COMM_SELF, fields=False)
    assert point.stat().st_mtime_ns == stamp
    flow = GliderFlow(GliderModel(GliderGeometry(), 4.0), ooc, MPI.COMM_SELF)
    flow.flow.reset_factorisations()
    assert flow.flow.ksp.getPC().getFactorMatrix().getMumpsIcntl(22) == 1
    row = flow.solve()
    assert flow.flow.ksp.getPC().getFactorMatrix().getMumpsIcntl(22) == 1
    assert row["iterations"] == rows[0]["iterations"]
    for key in ("CL", "CD", "CM_pitch"):
        assert row[key] == pytest.approx(rows[0][key], rel=1e-9), key


def test_ilu_solver_converges_to_the_lu_flow_and_keeps_the_cache(tmp_path):
    """GMRES with ILU(0) per rank (flow and SST) converges to the steady state of the LU
    solver (an inexact Newton step only changes the path): the coefficients agree to 1e-4 of
    C_L at 4 deg, the solver option is not part of the resume hash, and it refuses the LU's
    out-of-core option."""
    lu = _tiny_case(model="sst", aoa_deg=[4.0])
    rows = run_glider_polar(lu, tmp_path, comm=MPI.COMM_SELF, fields=False)
    point = next((tmp_path / "points").glob("*.json"))
    stamp = point.stat().st_mtime_ns
    ilu = _tiny_case(model="sst", aoa_deg=[4.0], linear_solver="ilu")
    run_glider_polar(ilu, tmp_path, comm=MPI.COMM_SELF, fields=False)
    assert point.stat().st_mtime_ns == stamp
    flow = GliderFlow(GliderModel(GliderGeometry(), 4.0), ilu, MPI.COMM_SELF)
    assert flow.flow.ksp.getType() == "gmres" and flow.flow.ksp.getPC().getType() == "asm"
    row = flow.solve()
    assert rows[0]["converged"] and row["converged"]
    for key in ("CL", "CD", "CM_pitch"):
        assert abs(row[key] - rows[0][key]) < 1e-4 * abs(rows[0]["CL"]), key
    with pytest.raises(ParameterError, match="out_of_core"):
        _tiny_case(linear_solver="ilu", out_of_core=True)
    with pytest.raises(ParameterError, match="linear_solver"):
        _tiny_case(linear_solver="cg")


def test_turbulent_fraction_counts_the_facets_above_the_eddy_viscosity_ratio():
    """The turbulent part of the walls (nu_t > r nu at the facet midpoints) is an area
    fraction: all of each surface for r = 0 (nu_t > 0 everywhere), none for r above the
    largest nu_t / nu, monotone in between, and the row's wing fractions are those of r = 1."""
    flow = GliderFlow(GliderModel(GliderGeometry(), 4.0), _tiny_case(model="sst"),
                      MPI.COMM_SELF)
    row = flow.solve()
    assert row["converged"]
    wings = (WING_RIGHT,)
    up = (0.0, 0.0, 1.0)
    f = {r: flow.flow.turbulent_fraction(wings, up, r) for r in (0.0, 1.0, 10.0, 1e12)}
    for side in ("upper", "lower"):
        assert f[0.0][side] == pytest.approx(1.0, abs=1e-12)
        assert f[1e12][side] == 0.0
        assert f[0.0][side] >= f[1.0][side] >= f[10.0][side] >= f[1e12][side]
        assert row[f"wing_turbulent_{side}"] == pytest.approx(f[1.0][side], abs=1e-12)
        assert 0.0 <= row[f"hull_turbulent_{side}"] <= 1.0


def test_the_momentum_leaking_into_weak_walls_is_a_part_of_the_drag():
    """The inflow of a weak wall's faceted surface carries momentum that the reaction counts
    (CD_leak): none through strong walls (u = 0 at the wall nodes), a positive part of the
    drag through the Spalding walls, whose P1 slip cannot be tangent to every facet. With the
    inflow term on the normal velocity alone the leak has no tangential part: what is left,
    (c.n)^2 n, is second order in the crossing velocity."""
    rows = {}
    for name, law, inflow in (("strong", "strong", "full"), ("spalding", "spalding", "full"),
                              ("normal", "spalding", "normal")):
        flow = GliderFlow(GliderModel(GliderGeometry(), 4.0),
                          _tiny_case(wall_law=law, wall_inflow=inflow), MPI.COMM_SELF)
        rows[name] = flow.solve()
        assert rows[name]["converged"], name
    assert rows["strong"]["CD_leak"] == 0.0 and rows["strong"]["CL_leak"] == 0.0
    assert 0.0 < rows["spalding"]["CD_leak"] < rows["spalding"]["CD"]
    # (tiny mesh: 0.0069 against 0.188)
    assert abs(rows["normal"]["CD_leak"]) < 0.1 * rows["spalding"]["CD_leak"], rows["normal"]
    with pytest.raises(ParameterError, match="wall_inflow"):
        _tiny_case(wall_inflow="tangential")


def test_reynolds_similarity_of_scaled_gliders():
    """The 0.213 m glider at 0.50 m/s and the x1.923 one at 0.26 m/s (same Re) give the same
    coefficients (acceptance: 3 %; the discrete problems are similar, so far closer)."""
    rows = []
    for speed in (0.50, 0.26):
        case = _tiny_case(speed_m_s=speed)
        g = GliderGeometry().scaled(resolved_scale(case))
        rows.append(GliderFlow(GliderModel(g, 4.0), case, MPI.COMM_SELF).solve())
    for key in ("CL", "CD", "CM_pitch"):
        assert abs(rows[0][key] - rows[1][key]) < 1e-3 * abs(rows[0][key]), key


def test_polar_resumes_and_recomputes_on_change(tmp_path):
    """A second run with one more angle computes only that angle; --force recomputes all.
    C_D(-2) = C_D(2) for the symmetric glider."""
    case = _tiny_case(aoa_deg=[0.0, 2.0])
    run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)
    points = sorted((tmp_path / "points").glob("*.json"))
    stamps = {p.name: p.stat().st_mtime_ns for p in points}
    case.aoa_deg = [0.0, 2.0, -2.0]
    rows = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)
    assert [r["alpha_deg"] for r in rows] == [-2.0, 0.0, 2.0]
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "points").glob("*.json")}
    assert all(after[k] == v for k, v in stamps.items()) and len(after) == 3
    # the symmetric glider's drag is even in alpha (tiny meshes, not mirror images: 2.8 %
    # without grad-div, 0.96 % with c_C 5; the coarse polar's is 0.3 %)
    summary = json.loads((tmp_path / "glider_polar.json").read_text())
    assert summary["CD_asymmetry"] < 0.04
    csv = (tmp_path / "glider_polar.csv").read_text().splitlines()
    assert csv[0] == "alpha_deg,CL,CD,CM_pitch,CM_roll,eta,converged,iterations,wall_time_s"
    assert len(csv) == 4
    # a changed case (another speed) does not reuse the points
    case.speed_m_s = 0.45
    run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)
    after2 = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "points").glob("*.json")}
    assert all(after2[k] > after[k] for k in after)
    summary = json.loads((tmp_path / "glider_polar.json").read_text())
    assert summary["points"] == 3 and summary["case"]["speed_m_s"] == 0.45


def test_a_resume_keeps_unconverged_points_and_retry_recomputes_them(tmp_path):
    """A point that ran out of pseudo steps is a result: a rerun with the same inputs keeps
    it (it would fail again), ``retry`` computes it again, and so does a larger budget (a
    changed case)."""
    case = _tiny_case(aoa_deg=[4.0])
    case.max_iterations = 3
    first = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)[0]
    # 3 steps, then 3 more on from there with the lower CFL cap (the stalled continuation)
    assert not first["converged"] and first["iterations"] == 6
    point = next((tmp_path / "points").glob("*.json"))
    stamp = point.stat().st_mtime_ns
    kept = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)[0]
    assert point.stat().st_mtime_ns == stamp
    assert all(kept[k] == first[k] for k in ("converged", "iterations", "CL", "CD"))
    again = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False, retry=True)[0]
    assert point.stat().st_mtime_ns > stamp
    assert not again["converged"] and again["CL"] == pytest.approx(first["CL"], rel=1e-9)
    stamp = point.stat().st_mtime_ns
    case.max_iterations = 60
    done = run_glider_polar(case, tmp_path, comm=MPI.COMM_SELF, fields=False)[0]
    assert point.stat().st_mtime_ns > stamp and done["converged"]


def test_negative_inflation_is_the_mirror_image(tmp_path):
    """-V fills the other chamber: by symmetry the profile is the z-mirror of +V's."""
    from fsi.glider.softwing import deformed_section

    up = deformed_section(30.0, cache=tmp_path, comm=MPI.COMM_SELF)
    down = deformed_section(-30.0, cache=tmp_path, comm=MPI.COMM_SELF)
    assert np.allclose(down.upper, up.lower * [1, -1]) and np.allclose(down.lower,
                                                                         up.upper * [1, -1])
    assert up.upper[-1, 1] < -1e-3  # 30 mL bends the trailing edge down (positive camber)


def test_inflated_soft_glider_lifts_more(tmp_path):
    """Soft-wing glider (tiny mesh, 0.26 m/s, alpha 0): 60 mL shifts CL up by > 0.08."""
    from fsi.glider.softwing import SOFT_SCALE, deformed_section, soft_glider

    g = soft_glider().scaled(SOFT_SCALE)
    case = _tiny_case(speed_m_s=0.26, scale=SOFT_SCALE)
    cl = {}
    for v in (0.0, 60.0):
        s = deformed_section(v, cache=tmp_path, comm=MPI.COMM_SELF)
        row = GliderFlow(GliderModel(g, 0.0, sections=(s, s)), case, MPI.COMM_SELF).solve()
        assert row["converged"]
        cl[v] = row["CL"]
    assert cl[60.0] - cl[0.0] > 0.08, cl


def test_soft_glider_summary_only_collects_what_is_done(tmp_path):
    """``--summary-only`` computes nothing (no point, no solid section): its tables hold
    exactly the cached points of the speeds, inflations and angles asked for, and list those
    that did not converge."""
    from fsi.glider.softwing import SoftGliderRun, soft_polar

    run = SoftGliderRun(preset="tiny", model="laminar")
    done = soft_polar(run, 0.26, 0.0, [0.0, 2.0], tmp_path / "U0.26" / "0mL",
                      tmp_path / "sections", MPI.COMM_SELF)
    files = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    summary_only = [sys.executable, "demos/soft_wing_glider.py", "--out", str(tmp_path),
                    "--preset", "tiny", "--model", "laminar", "--speed", "0.26,0.35",
                    "--inflation", "0,15", "--aoa", "0,2", "--summary-only", "-q"]
    r = subprocess.run(summary_only, capture_output=True, text=True)
    assert r.returncode == 3 and "6 of the points asked for are not done" in r.stderr
    assert "did not converge" not in r.stderr
    new = {p.relative_to(tmp_path) for p in tmp_path.rglob("*")} - set(files)
    assert {p.parts[0] for p in new} <= {"efficiency.csv", "max_efficiency.csv",
                                         "max_efficiency.md", "soft_wing_glider.json",
                                         "lift_fit.csv", "lift_fit.png",
                                         "drag_sensitivity.csv", "gain_added_drag.png",
                                         "drag_polar_U0.26.png",
                                         "efficiency_U0.26.png", "pitch_U0.26.png"}, new
    summary = json.loads((tmp_path / "soft_wing_glider.json").read_text())
    rows = summary["rows"]
    assert [(r["speed_m_s"], r["inflation_mL"], r["alpha_deg"]) for r in rows] == [
        (0.26, 0.0, 0.0), (0.26, 0.0, 2.0)]
    assert [r["CL"] for r in rows] == [r["CL"] for r in done]
    # the line through the one polar with two points: its slope is the secant's
    (fit,) = summary["lift_fit"]
    assert (fit["speed_m_s"], fit["inflation_mL"], fit["points_converged"]) == (0.26, 0.0, 2)
    assert fit["CL_slope_per_deg"] == pytest.approx((done[1]["CL"] - done[0]["CL"]) / 2)
    assert (tmp_path / "lift_fit.png").is_file()
    # a point cached as not converged is listed, and left out of the lines
    point = tmp_path / "U0.26" / "0mL" / "points" / "alpha_+02.000.json"
    data = json.loads(point.read_text())
    data["row"]["converged"] = False
    point.write_text(json.dumps(data))
    r = subprocess.run(summary_only, capture_output=True, text=True)
    assert r.returncode == 3 and "1 of the points done did not converge" in r.stderr
    table = (tmp_path / "max_efficiency.md").read_text()
    assert f"- 0.26 m/s, 0 mL, +2 deg ({done[1]['iterations']} pseudo steps)" in table
    assert json.loads((tmp_path / "soft_wing_glider.json").read_text())["lift_fit"] == []
    r = subprocess.run([sys.executable, "demos/soft_wing_glider.py", "--out",
                        str(tmp_path / "empty"), "--summary-only", "-q"],
                       capture_output=True, text=True)
    assert r.returncode == 3 and "no points done" in r.stderr, r.stderr


def test_roll_points_are_cached_like_polar_points(tmp_path):
    """A roll point (+-15 mL, full tiny model) is computed once: asked again, or with
    compute=False, it is read back; an uncached one with compute=False is None, and its
    sections are not computed.

    Its moment is the two wings' opposite lifts on a lever between root and tip: 2 C_M,roll /
    (C_L,right - C_L,left) = y_c / (b/2), asserted in (0.35, 0.75) (measured 0.52 here,
    0.53-0.54 on the coarse SST glider at +-30..120 mL). Against the symmetric glider's lift
    at the same inflation, 2 C_M,roll / C_L,sym is asserted in (0.2, 0.5) (0.33 here, 0.31-0.33
    on coarse): under the antisymmetric load each wing lifts about 2/3 of what it lifts on
    the symmetric glider (coarse)."""
    from fsi.glider.softwing import SoftGliderRun, roll_point, soft_polar

    run = SoftGliderRun(preset="tiny", model="laminar")
    sections, cache = tmp_path / "sections", tmp_path / "roll"
    row = roll_point(run, 0.26, 15.0, sections, MPI.COMM_SELF, cache=cache)
    # +15 mL on the right wing lifts it more: M_x = sum y F_z > 0 (x aft, y right, z up)
    assert row["converged"] and row["CM_roll"] > 0
    (sym,) = soft_polar(run, 0.26, 15.0, [0.0], tmp_path / "sym", sections, MPI.COMM_SELF)
    assert sym["converged"] and sym["CL"] > 0
    lever = 2 * row["CM_roll"] / sym["CL"]  # against the symmetric glider's lift
    assert 0.2 < lever < 0.5, (row, sym)
    # each wing's own lift: the +15 mL wing is cambered up and lifts, the -15 mL wing is
    # cambered down (+0.009 / -0.018 on this tiny full mesh), and the moment is their
    # difference at a lever between root and tip: y_c = C_M,roll b / (C_L,R - C_L,L)
    assert row["CL_wing_right"] > 0 > row["CL_wing_left"], row
    wing_lever = 2 * row["CM_roll"] / (row["CL_wing_right"] - row["CL_wing_left"])
    assert 0.35 < wing_lever < 0.75, row
    point = cache / "roll_015.0mL.json"
    stamp = point.stat().st_mtime_ns
    for compute in (True, False):
        again = roll_point(run, 0.26, 15.0, sections, MPI.COMM_SELF, cache=cache,
                           compute=compute)
        assert again["CM_roll"] == row["CM_roll"] and point.stat().st_mtime_ns == stamp
    assert roll_point(run, 0.26, 30.0, sections, MPI.COMM_SELF, cache=cache,
                      compute=False) is None
    assert not list(sections.glob("section_030*"))


@pytest.mark.parametrize("args", [["--inflation", "150"], ["--roll", "-130"],
                                  ["--speed", "9"], ["--preset", "huge"],
                                  ["--added-drag", "0,-0.01"]])
def test_soft_glider_demo_bad_input_exit_2(tmp_path, args):
    r = subprocess.run([sys.executable, "demos/soft_wing_glider.py", "--out", str(tmp_path),
                        *args], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "not allowed" in r.stderr, r.stderr


def _sweep(angles, converged, fails=()):
    """(angle, its start) in the order a polar computes them (:func:`_next_angle`)."""
    from fsi.glider.polar import _next_angle

    pending, starts, order = sorted(angles, key=lambda a: (abs(a), a)), dict.fromkeys(converged), []
    while pending:
        alpha, source = _next_angle(pending, starts)
        pending.remove(alpha)
        order.append((alpha, source))
        if alpha not in fails:
            starts[alpha] = None
    return order


def test_a_polar_sweeps_out_from_0_deg_and_goes_on_from_the_points_it_has():
    """From nothing: 0 deg from uniform flow, then outwards, each angle from its converged
    inner neighbour. An angle that failed starts nothing: the next one on that side starts
    from the nearest converged angle. Extending a polar cached at 6 deg to 0..8 goes 4, 2, 0
    inwards from it and 8 from 6 (no angle from uniform flow)."""
    assert _sweep([-4, -2, 0, 2, 4], []) == [(0, None), (-2, 0), (2, 0), (-4, -2), (4, 2)]
    assert _sweep([0, 2, 4, 6], [], fails=(2,)) == [(0, None), (2, 0), (4, 0), (6, 4)]
    assert _sweep([0, 2, 4, 8], [6]) == [(4, 6), (2, 4), (0, 2), (8, 6)]
    assert _sweep([2, 4], [], fails=(2,)) == [(2, None), (4, None)]


def test_warm_start_from_the_turned_neighbour_gives_the_same_flow(tmp_path):
    """A polar angle started from its neighbour's flow (turned with the body, interpolated
    onto the new mesh) converges to the coefficients of a start from uniform flow. A later
    run asked for a new angle alone starts it from the nearest angle the polar has."""
    rows = {}
    for warm in (False, True):
        case = _tiny_case(aoa_deg=[0.0, 2.0, -2.0], warm_start=warm)
        rows[warm] = run_glider_polar(case, tmp_path / str(warm), comm=MPI.COMM_SELF,
                                      fields=False)
    assert [r["start_alpha_deg"] for r in rows[True]] == [0.0, pytest.approx(np.nan,
                                                                              nan_ok=True), 0.0]
    for cold, warm in zip(rows[False], rows[True], strict=True):
        assert cold["converged"] and warm["converged"]
        for key in ("CL", "CD", "CM_pitch"):
            assert abs(warm[key] - cold[key]) < 1e-4 * max(abs(cold[key]), 0.01), key
    new = run_glider_polar(_tiny_case(aoa_deg=[4.0], warm_start=True), tmp_path / "True",
                           comm=MPI.COMM_SELF, fields=False)
    assert [r["alpha_deg"] for r in new] == [4.0] and new[0]["start_alpha_deg"] == 2.0


def test_sst_warm_start_with_k_and_omega_skips_the_frozen_start(tmp_path):
    """SST: an angle started from its neighbour's u, p, k and omega converges to the
    coefficients of a start from the neighbour's u and p alone (SST from its frozen start)
    in less than half the pseudo steps (tiny mesh: 15 against 54)."""
    rows = {}
    for carry in (False, True):
        case = _tiny_case(model="sst", aoa_deg=[0.0, 2.0], warm_turbulence=carry)
        rows[carry] = run_glider_polar(case, tmp_path / str(carry), comm=MPI.COMM_SELF,
                                       fields=False)[1]
    assert rows[False]["converged"] and rows[True]["converged"]
    assert rows[True]["start_alpha_deg"] == 0.0
    assert rows[True]["iterations"] < 0.5 * rows[False]["iterations"]
    for key in ("CL", "CD", "CM_pitch"):
        assert abs(rows[True][key] - rows[False][key]) < 1e-4 * max(abs(rows[False][key]),
                                                                    0.01), key


def test_a_polar_on_a_finer_mesh_starts_from_a_coarser_ones_flows(tmp_path):
    """Mesh sequencing: a polar on a finer mesh started from a coarser polar's converged
    flows (``start_dir``) computes the angles that polar has first, each from the flow of the
    same angle, and ends at the flow it reaches from uniform flow (1e-4) in fewer steps."""
    from dataclasses import replace

    from fsi.glider.geometry import mesh_preset

    finer = replace(mesh_preset("tiny"), wing_size=0.25, hull_size=0.08)
    case = _tiny_case(aoa_deg=[4.0])
    run_glider_polar(case, tmp_path / "tiny", comm=MPI.COMM_SELF, fields=False)
    cold = run_glider_polar(_tiny_case(aoa_deg=[4.0]), tmp_path / "cold", mesh_opts=finer,
                            comm=MPI.COMM_SELF, fields=False)[0]
    seeded = run_glider_polar(case, tmp_path / "seeded", mesh_opts=finer, comm=MPI.COMM_SELF,
                              fields=False, start_dir=tmp_path / "tiny")[0]
    assert cold["converged"] and seeded["converged"]
    assert seeded["num_cells"] == cold["num_cells"]
    assert seeded["start_file"].endswith("alpha_+04.000.start.npz")
    assert seeded["iterations"] < cold["iterations"]
    for key in ("CL", "CD", "CM_pitch"):
        assert abs(seeded[key] - cold[key]) < 1e-4 * max(abs(cold[key]), 0.01), key
    with pytest.raises(ParameterError, match="start_from"):
        run_glider_polar(case, tmp_path / "x", comm=MPI.COMM_SELF, start_dir=tmp_path / "no")


def test_a_converged_angle_is_kept_under_another_cfl_cap_one_that_did_not_is_not(tmp_path):
    """The CFL cap and the step budget change the path to the steady state, not the state: a
    converged point is reused under others; a point that did not converge is computed again
    under a new budget (it may converge now, and does)."""
    short = _tiny_case(aoa_deg=[4.0], max_iterations=5)
    first = run_glider_polar(short, tmp_path, comm=MPI.COMM_SELF, fields=False)[0]
    assert not first["converged"]
    longer = replace(short, max_iterations=60)
    again = run_glider_polar(longer, tmp_path, comm=MPI.COMM_SELF, fields=False)[0]
    assert again["converged"] and again["wall_time_s"] != first["wall_time_s"]
    kept = run_glider_polar(replace(longer, cfl_max=50.0), tmp_path, comm=MPI.COMM_SELF,
                            fields=False)[0]
    assert kept["wall_time_s"] == again["wall_time_s"]  # read back, not recomputed
    assert kept["CL"] == again["CL"]
    assert kept["cfl_max"] == longer.cfl_max
    # the model is not a path: another one is computed
    sst = run_glider_polar(replace(longer, model="sst", max_iterations=1), tmp_path,
                           comm=MPI.COMM_SELF, fields=False)[0]
    assert sst["iterations"] <= 2 and not sst["converged"]


def test_an_angle_stopped_in_its_solve_goes_on_from_its_checkpoint(tmp_path, monkeypatch,
                                                                    stop_glider_after):
    """A polar stopped in the middle of an angle (after pseudo step 12, checkpoints every 5)
    goes on at the rerun from the checkpoint of step 10, also under another CFL cap (the
    checkpoint belongs to the flow's inputs, not to the solver's path), and reaches the flow
    of the uninterrupted run (1e-7); the row counts the steps and time before the stop, and
    the checkpoint is removed once the angle is done (measured: 10 + 15 steps against 25,
    C_L to 2e-10; both converged by the residual)."""
    case = _tiny_case(aoa_deg=[4.0], checkpoint_every=5)
    whole = run_glider_polar(case, tmp_path / "whole", comm=MPI.COMM_SELF, fields=False)[0]
    assert whole["converged"] and whole["iterations"] > 15
    assert not (tmp_path / "whole" / "points" / "alpha_+04.000.partial.npz").exists()
    stopped = stop_glider_after(12)
    with pytest.raises(stopped):
        run_glider_polar(case, tmp_path / "cut", comm=MPI.COMM_SELF, fields=False)
    monkeypatch.undo()
    partial = tmp_path / "cut" / "points" / "alpha_+04.000.partial.npz"
    assert partial.exists() and not partial.with_name("alpha_+04.000.json").exists()
    status = subprocess.run([sys.executable, "-m", "fsi.cli", "glider", "polar", "--status",
                             "--preset", "tiny", "--model", "laminar", "--aoa", "4",
                             "--out", str(tmp_path / "cut")], capture_output=True, text=True)
    assert status.returncode == 0, status.stderr
    assert "in progress, checkpoint at pseudo step 10" in status.stdout + status.stderr
    lower_cap = replace(case, cfl_max=50.0)
    resumed = run_glider_polar(lower_cap, tmp_path / "cut", comm=MPI.COMM_SELF,
                               fields=False)[0]
    assert resumed["converged"] and resumed["resumed_from_step"] == 10
    assert math.isnan(resumed["start_alpha_deg"]) and math.isnan(whole["start_alpha_deg"])
    assert abs(resumed["iterations"] - whole["iterations"]) <= 2
    assert not partial.exists()
    for key in ("CL", "CD", "CM_pitch"):
        assert resumed[key] == pytest.approx(whole[key], rel=1e-7), key


@pytest.mark.parametrize("model", ["laminar", "sst"])
def test_a_resumed_polar_starts_from_the_saved_neighbour(tmp_path, model):
    """An interrupted polar resumes with the warm start an uninterrupted one had in memory:
    the converged neighbour's flow (with SST: and its k and omega) read back from its point's
    start file (another mesh object, the same nodes and values) gives the same iterations and
    coefficients."""
    whole = run_glider_polar(_tiny_case(model=model, aoa_deg=[0.0, 2.0]), tmp_path / "whole",
                             comm=MPI.COMM_SELF, fields=False)
    run_glider_polar(_tiny_case(model=model, aoa_deg=[0.0]), tmp_path / "resumed",
                     comm=MPI.COMM_SELF, fields=False)
    resumed = run_glider_polar(_tiny_case(model=model, aoa_deg=[0.0, 2.0]),
                               tmp_path / "resumed", comm=MPI.COMM_SELF, fields=False)
    assert whole[1]["start_alpha_deg"] == resumed[1]["start_alpha_deg"] == 0.0
    assert resumed[1]["iterations"] == whole[1]["iterations"]
    for key in ("CL", "CD", "CM_pitch"):
        assert resumed[1][key] == pytest.approx(whole[1][key], rel=1e-8, abs=1e-12), key


def test_a_diverged_angle_is_restarted_from_uniform_flow_then_with_step_rejection(
        monkeypatch):
    """solve_with_restarts: a warm start that diverges is solved again from uniform flow,
    and if that diverges too, from uniform flow with step rejection; the wall time counts
    every attempt and the mesh once."""
    case = _tiny_case()
    flows = {a: GliderFlow(GliderModel(GliderGeometry(), a), case, MPI.COMM_SELF)
             for a in (0.0, 2.0)}
    flow = flows[2.0]
    flow.start_from(flows[0.0])
    seen = []

    def solve(self):
        seen.append((self.started_from, self.flow.settings.reject_rise))
        diverged = len(seen) < 3
        return {"iterations": -1 if diverged else 7, "converged": not diverged,
                "wall_time_s": self.setup_time_s + 10.0 * len(seen)}

    monkeypatch.setattr(GliderFlow, "solve", solve)
    row = flow.solve_with_restarts()
    assert seen == [(0.0, 0.0), (None, 0.0), (None, REJECT_RISE)]
    assert row["restarts"] == ["uniform flow", "uniform flow with step rejection"]
    assert row["warm_start_diverged_from_deg"] == 0.0
    assert row["wall_time_s"] == pytest.approx(flow.setup_time_s + 60.0)
    assert flow.flow.settings.reject_rise == 0.0  # the flow's own settings are kept


def test_a_checkpoint_taken_after_a_restart_resumes_in_that_restart(tmp_path, monkeypatch):
    """A checkpoint saved in the restart from uniform flow of an angle whose warm start (from
    0 deg) diverged: the resumed flow goes on in that attempt (no second restart from uniform
    flow; a divergence goes to the one with step rejection), its row names the restarts and
    the diverged warm start, and ``iterations`` adds the attempt's 7 steps before the
    checkpoint only if that attempt converges."""
    from fsi.glider.flow import REJECTING, UNIFORM, SavedStart
    from fsi.glider.polar import _checkpoints, _partial_path, _point_path

    case = _tiny_case(checkpoint_every=1)
    model = GliderModel(GliderGeometry(), 2.0)
    first = GliderFlow(model, case, MPI.COMM_SELF)
    first.checkpoint, first.checkpoint_key = _partial_path(_point_path(tmp_path, 2.0)), "k"
    first.checkpoint.parent.mkdir()
    first.restarts, first.warm_start_failed_from = [UNIFORM], 0.0
    first.steps_taken, first.attempt_steps = 18, 6  # 12 of the warm start, 6 from uniform
    first._after_step(1, 20.0)
    _, step, _, restarts = _checkpoints(tmp_path, [2.0], "k", MPI.COMM_SELF)[2.0]
    assert (step, restarts) == (19, UNIFORM)  # what --status shows
    seen = []

    def solve(self, diverging):
        seen.append((self.started_from, self.flow.settings.reject_rise))
        its = -1 if len(seen) <= diverging else 5
        return {"iterations": its, "converged": its > 0,
                "wall_time_s": self.setup_time_s + 1.0}

    for diverging, restarts, iterations in ((0, [UNIFORM], 12), (1, [UNIFORM, REJECTING], 5)):
        seen.clear()
        monkeypatch.setattr(GliderFlow, "solve", lambda self, d=diverging: solve(self, d))
        flow = GliderFlow(model, case, MPI.COMM_SELF)
        flow.resume_from(SavedStart(first.checkpoint, MPI.COMM_SELF))
        assert flow.steps_taken == 19 and flow.flow.settings.cfl_initial == 20.0
        row = flow.solve_with_restarts()
        assert seen == [(None, 0.0), (None, REJECT_RISE)][:diverging + 1]
        assert row["restarts"] == restarts and row["warm_start_diverged_from_deg"] == 0.0
        assert row["iterations"] == iterations


def test_a_stalled_angle_goes_on_to_the_same_flow():
    """An angle that used up its pseudo steps is continued (from its lowest-residual state,
    here the last) with the CFL cap lowered by STALL_CFL_FACTOR: it reaches the steady
    state of an uninterrupted solve, and the row counts the steps of both attempts
    (laminar, tiny mesh, 4 deg: 25 steps uninterrupted; 15, then 10 more)."""
    model = GliderModel(GliderGeometry(), 4.0)
    whole = GliderFlow(model, _tiny_case(), MPI.COMM_SELF).solve_with_restarts()
    assert whole["converged"] and "restarts" not in whole
    flow = GliderFlow(model, _tiny_case(max_iterations=15), MPI.COMM_SELF)
    row = flow.solve_with_restarts()
    assert row["converged"] and 15 < row["iterations"] <= 30
    cap = STALL_CFL_FACTOR * _tiny_case().cfl_max
    assert row["restarts"] == [f"on from step 15 with CFL cap {cap:g}"]
    assert [h["iteration"] for h in flow.history] == list(range(1, row["iterations"] + 1))
    assert max(h["cfl"] for h in flow.history[15:]) == pytest.approx(cap)
    assert flow.flow.settings.cfl_max == _tiny_case().cfl_max  # the flow's own settings kept
    for key in ("CL", "CD", "CM_pitch"):
        assert row[key] == pytest.approx(whole[key], rel=1e-5), key


def test_start_from_leaves_the_neighbour_as_it_was():
    """The 0 deg flow starts both +2 and -2 deg: start_from turns its mesh only while it
    interpolates, and the turned flow matches the neighbour's freestream far away."""
    case = _tiny_case()
    flows = {a: GliderFlow(GliderModel(GliderGeometry(), a), case, MPI.COMM_SELF)
             for a in (0.0, 2.0)}
    x = flows[0.0].mesh.geometry.x.copy()
    w = flows[0.0].flow.w.x.array.copy()
    flows[2.0].start_from(flows[0.0])
    assert np.array_equal(flows[0.0].mesh.geometry.x, x)
    assert np.array_equal(flows[0.0].flow.w.x.array, w)
    u = flows[2.0].flow.velocity().x.array.reshape(-1, 3)
    # a uniform old field (the neighbour's start) turned by 2 deg: (U cos, 0, -U sin)
    c, s = np.cos(np.radians(2.0)), np.sin(np.radians(2.0))
    inside = np.abs(u[:, 2]) > 0
    assert np.allclose(u[inside], [case.speed_m_s * c, 0.0, -case.speed_m_s * s], atol=1e-9)


def test_the_start_is_the_freestream_along_x():
    """The initial state is u = (U, 0, 0), p = 0 (the maps of the mixed space are flat: an
    unflattened (1, n) map once set every velocity component to U)."""
    case = _tiny_case()
    flow = GliderFlow(GliderModel(GliderGeometry(), 0.0), case, MPI.COMM_SELF)
    u = flow.flow.velocity().x.array.reshape(-1, 3)
    assert np.allclose(u, [case.speed_m_s, 0.0, 0.0])
    assert not np.any(flow.flow.pressure().x.array)


def _row(v, alpha, eta, converged=True):
    return {"speed_m_s": 0.26, "inflation_mL": v, "alpha_deg": alpha, "eta": eta,
            "converged": converged}


def test_fit_summary_antisymmetry_over_converged_pairs():
    """CL(a) = 0.05 a with CL(-4) off by 0.004: 1 % of CL(8); an unconverged -8 does not
    count, so the top pair is 4 deg (0.004 / 0.2 = 2 %); without pairs there is no key."""
    from fsi.glider.polar import fit_summary

    def row(a, ok=True, d=0.0):
        return {"alpha_deg": a, "CL": 0.05 * a + d, "CD": 0.05, "CM_pitch": 0.0, "eta": a,
                "converged": ok}

    rows = [row(a) for a in (-8, -4, 0, 4, 8)]
    rows[1] = row(-4, d=0.004)
    fit = fit_summary(rows)
    assert fit["CL_antisymmetry"] == pytest.approx(0.01) and fit["CL_antisymmetry_alpha_deg"] == 8
    rows[0] = row(-8, ok=False)
    fit = fit_summary(rows)
    assert fit["CL_antisymmetry"] == pytest.approx(0.02) and fit["CL_antisymmetry_alpha_deg"] == 4
    assert "CL_antisymmetry" not in fit_summary([row(0), row(4), row(8)])


def test_mirrored_mean_drag_of_a_one_sided_polar():
    """C_D = 0.04 + 1e-3 a^2 is even: the polar on 0..8 deg gives the mean of -8..8 (the
    9-angle mean, 0.04 + 0.240 / 9); where both sides converged their mean counts, and their
    difference is the asymmetry. Gaps in the |alpha| steps, no 0 deg, or a glider that is
    not symmetric: no mirrored mean."""
    from fsi.glider.polar import fit_summary

    def row(a, d=0.0):
        cd = 0.04 + 1e-3 * a * a + d
        return {"alpha_deg": a, "CL": 0.05 * a, "CD": cd, "CM_pitch": 0.0, "eta": 0.05 * a / cd,
                "converged": True}

    full = fit_summary([row(a) for a in range(-8, 9, 2)], symmetric=True)
    assert full["CD_mean_mirrored"] == pytest.approx(full["CD_mean"])
    assert full["CD_asymmetry"] < 1e-12
    half = fit_summary([row(a) for a in range(0, 9, 2)], symmetric=True)
    assert half["CD_mean_mirrored"] == pytest.approx(0.04 + 0.240 / 9)
    assert half["CD_mean_mirrored_alpha_deg"] == 8 and "CD_asymmetry" not in half
    assert half["CD_mean"] == pytest.approx(0.064)  # the plain mean of the angles computed
    mixed = fit_summary([row(a) for a in (0, 2, 4, 6, 8)] + [row(-4, d=0.002)], symmetric=True)
    assert mixed["CD_mean_mirrored"] == pytest.approx(0.04 + 0.240 / 9 + 2 * 0.001 / 9)
    assert mixed["CD_asymmetry"] == pytest.approx(0.002 / 0.058)
    for rows in ([row(a) for a in (0, 2, 6, 8)], [row(a) for a in (2, 4, 6)]):
        assert "CD_mean_mirrored" not in fit_summary(rows, symmetric=True)
    assert "CD_mean_mirrored" not in fit_summary([row(a) for a in range(0, 9, 2)])


def test_only_a_finless_uncambered_glider_at_zero_incidence_is_up_down_symmetric():
    assert GliderGeometry().up_down_symmetric
    for kwargs in ({"fin": True}, {"incidence_deg": 2.0}, {"wing_section": "naca2409"}):
        assert not GliderGeometry(**kwargs).up_down_symmetric, kwargs


def test_fit_summary_zero_lift_angle_and_aerodynamic_centre():
    """A cambered wing's lines CL = 0.04 (a + 3), CM = -0.02 + 0.003 a: zero lift at -3 deg;
    the lift acts where CM does not change with it, 0.003 / 0.04 = 0.075 c ahead of the
    reference point (x_ac = -0.075 c). An unconverged point (NaN) does not enter the fits."""
    from fsi.glider.polar import fit_summary

    rows = [{"alpha_deg": a, "CL": 0.04 * (a + 3), "CD": 0.06 + 1e-3 * a * a,
             "CM_pitch": -0.02 + 0.003 * a, "eta": 0.04 * (a + 3) / (0.06 + 1e-3 * a * a),
             "converged": True} for a in (-8, -4, 0, 4, 8)]
    rows.append({"alpha_deg": 10, "CL": float("nan"), "CD": float("nan"),
                 "CM_pitch": float("nan"), "eta": float("nan"), "converged": False})
    fit = fit_summary(rows)
    assert fit["points_converged"] == 5 and fit["CL_R2"] == pytest.approx(1.0)
    assert fit["CL_slope_per_deg"] == pytest.approx(0.04) and fit["CL_0"] == pytest.approx(0.12)
    assert fit["alpha_L0_deg"] == pytest.approx(-3.0)
    assert fit["CM_0"] == pytest.approx(-0.02) and fit["CM_slope_per_deg"] == pytest.approx(0.003)
    assert fit["x_ac_aft_of_ref_c"] == pytest.approx(-0.075)
    assert fit["CD_mean"] == pytest.approx(0.06 + 1e-3 * (64 + 16 + 0 + 16 + 64) / 5)
    # a polar that bends at its ends: the line's intercept moves, the crossing does not
    for r in rows[:5]:
        r["CL"] += 0.05 if abs(r["alpha_deg"]) == 8 else 0.0
    bent = fit_summary(rows)
    assert bent["alpha_L0_deg"] == pytest.approx(-3.0)
    assert -bent["CL_0"] / bent["CL_slope_per_deg"] == pytest.approx(-3.5)
    # lift of one sign over the whole range: no zero-lift angle
    assert math.isnan(fit_summary(rows[2:])["alpha_L0_deg"])


def test_fit_summary_drag_polar_and_its_maximum_efficiency():
    """C_D = 0.03 + 0.1 (C_L - 0.05)^2 is recovered from five angles, whatever the lift line
    (C_L = 0.06 (a + 2) or 0.06 (a - 3): camber that shifts it in alpha), and its maximum
    L/D is the largest C_L / C_D over a fine C_L grid, 1 / (2 sqrt(k C_D,0) - 2 k C_L,m)."""
    from fsi.glider.polar import fit_summary

    def polar(shift):
        out = []
        for a in (-8.0, -4.0, 0.0, 4.0, 8.0):
            cl = 0.06 * (a + shift)
            cd = 0.03 + 0.1 * (cl - 0.05) ** 2
            out.append({"alpha_deg": a, "CL": cl, "CD": cd, "CM_pitch": 0.0, "eta": cl / cd,
                        "converged": True})
        return out

    grid = np.linspace(0.0, 2.0, 2_000_001)
    best = np.max(grid / (0.03 + 0.1 * (grid - 0.05) ** 2))
    for shift in (2.0, -3.0):
        fit = fit_summary(polar(shift))
        assert fit["CD_min"] == pytest.approx(0.03, abs=1e-12)
        assert fit["CL_at_CD_min"] == pytest.approx(0.05, abs=1e-10)
        assert fit["CD_k"] == pytest.approx(0.1, abs=1e-10) and fit["CD_polar_rms"] < 1e-12
        assert fit["eta_max_polar"] == pytest.approx(best, rel=1e-9)
        assert fit["CL_at_eta_max_polar"] == pytest.approx(math.sqrt(0.03 / 0.1 + 0.05**2))
    assert "CD_k" not in fit_summary(polar(0.0)[:2])
    flat = [{**r, "CD": 0.05 - 0.01 * r["CL"] ** 2} for r in polar(0.0)]  # k < 0: no minimum
    assert math.isnan(fit_summary(flat)["eta_max_polar"])


def test_max_efficiency_gain_only_between_bracketed_maxima():
    """Peaks from parabolas through converged neighbours; no gain from an end-point maximum."""
    from fsi.glider.softwing import max_efficiency

    def eta(a, a0, e0):  # a parabola peaking at (a0, e0)
        return e0 - 0.02 * (a - a0) ** 2

    angles = [-8.0, -4.0, 0.0, 4.0, 8.0]
    rows = [_row(0.0, a, eta(a, 5.0, 6.36)) for a in angles]
    rows += [_row(15.0, a, eta(a, 3.0, 6.98)) for a in angles]
    rows += [_row(30.0, a, eta(a, 6.0, 7.0), converged=a != 8.0) for a in angles]
    top = {r["inflation_mL"]: r for r in max_efficiency(rows)}
    assert top[0.0]["bracketed"] and top[15.0]["bracketed"]
    assert top[0.0]["alpha_peak_deg"] == pytest.approx(5.0, abs=1e-9)
    assert top[15.0]["eta_peak"] == pytest.approx(6.98, abs=1e-9)
    assert top[15.0]["gain_percent"] == pytest.approx(100 * (6.98 / 6.36 - 1), abs=1e-6)
    # the best converged 30 mL point (4 deg) sits next to an angle that did not converge
    assert not top[30.0]["bracketed"] and math.isnan(top[30.0]["gain_percent"])
    assert top[30.0]["alpha_deg"] == 4.0
    assert top[30.0]["gain_at_rigid_alpha_percent"] == pytest.approx(
        100 * (eta(4.0, 6.0, 7.0) / eta(4.0, 5.0, 6.36) - 1), abs=1e-9)
    # a rigid maximum at the end of the range: no gain of maxima for anyone
    rigid_edge = [_row(0.0, a, eta(a, 12.0, 6.36)) for a in angles] + rows[5:10]
    assert all(math.isnan(t["gain_percent"]) for t in max_efficiency(rigid_edge))


def test_added_drag_moves_the_maxima_as_the_drag_polar_says():
    """Rigid C_L = a alpha and cambered C_L = a (alpha + 2) with C_D = C_D0 + k alpha^2:
    with Delta C_D added, L/D peaks where C_D0 + Delta C_D + k alpha^2 = 2 k alpha (alpha +
    alpha_0) at a / (2 k alpha) (rigid: alpha* = sqrt((C_D0 + Delta C_D) / k)); the parabola
    peaks through 1-deg points and their gain are those of the closed form to 0.5 %, the
    maximum moves to larger angles as the drag grows, and the Delta C_D that gives the rigid
    glider L/D 6.36 at 8 deg does."""
    from fsi.glider.softwing import added_drag_to_match, gain_with_added_drag, max_efficiency

    a, k, cd0 = 0.06, 0.03 / 36, 0.03  # rigid: peak at 6 deg, L/D 6.0

    def row(v, alpha, shift):
        cl, cd = a * (alpha + shift), cd0 + k * alpha**2
        return {**_row(v, alpha, cl / cd), "CL": cl, "CD": cd}

    rows = [row(v, float(al), s) for v, s in ((0.0, 0.0), (15.0, 2.0)) for al in range(-8, 15)]

    def exact(shift, d):  # (alpha*, eta*) of C_L / (C_D + d)
        al = -shift + math.sqrt(shift**2 + (cd0 + d) / k)
        return al, a / (2 * k * al)

    sens = gain_with_added_drag(rows, [0.0, 0.01, 0.025])
    assert [{k: t[k] for k in t if k != "added_CD" and k != "gain_best_percent"}
            for t in sens if t["added_CD"] == 0.0] == max_efficiency(rows)
    peaks = []
    for d in (0.0, 0.01, 0.025):
        top = {t["inflation_mL"]: t for t in sens if t["added_CD"] == d}
        peaks.append(top[0.0]["alpha_peak_deg"])
        for v, shift in ((0.0, 0.0), (15.0, 2.0)):
            al, e = exact(shift, d)
            assert top[v]["bracketed"]
            assert top[v]["alpha_peak_deg"] == pytest.approx(al, abs=0.1)
            assert top[v]["eta_peak"] == pytest.approx(e, rel=5e-3)
        gain = 100 * (exact(2.0, d)[1] / exact(0.0, d)[1] - 1)
        assert top[15.0]["gain_percent"] == pytest.approx(gain, abs=0.5)
        assert top[15.0]["gain_best_percent"] == pytest.approx(
            100 * (top[15.0]["eta_max"] / top[0.0]["eta_max"] - 1))
    assert peaks[0] < peaks[1] < peaks[2]
    d = added_drag_to_match(rows, 0.26, 8.0, 6.36)
    (r8,) = [r for r in rows if r["inflation_mL"] == 0.0 and r["alpha_deg"] == 8.0]
    assert r8["CL"] / (r8["CD"] + d) == pytest.approx(6.36, rel=1e-12)
    assert math.isnan(added_drag_to_match(rows, 0.35, 8.0, 6.36))


@pytest.mark.slow
def test_sst_coarse_glider_converges_at_8_deg(tmp_path):
    """The coarse rigid glider with SST at 0.50 m/s converges at 6 deg and, from that flow, at
    8 deg, with C_L and C_D near the 2-rank runs' (no grad-div, the default since session
    42; version 0.6.0's polar, session 47: 0.4628, 0.0427 at 6 deg, C_L 0.5990 at 8 deg;
    version 0.5.0's forces counted the walls' adjoint term and gave C_D 0.0391). With the
    weak walls' inflow term on u.n the leak is a small part of the drag (measured -2.3 % and
    -3.2 % at 6 and 8 deg), the friction (0.0180 / 0.0164) lies between the laminar and the
    turbulent flat-plate lines of the wetted area (0.0175, 0.0292) and SST keeps the wings'
    boundary layers laminar (no facet with nu_t > nu)."""
    rows = run_glider_polar(GliderCase(aoa_deg=[6.0, 8.0]), tmp_path, comm=MPI.COMM_SELF,
                            fields=False)
    assert [r["converged"] for r in rows] == [True, True]
    assert rows[1]["start_alpha_deg"] == 6.0
    assert rows[0]["CL"] == pytest.approx(0.4628, rel=0.01)
    assert rows[0]["CD"] == pytest.approx(0.0427, rel=0.02)
    assert rows[1]["CL"] == pytest.approx(0.5990, rel=0.01)
    assert rows[1]["CL"] > rows[0]["CL"]
    for r in rows:
        assert abs(r["CD_leak"]) < 0.05 * r["CD"], r["CD_leak"]
        assert 0.014 < r["CD_viscous"] < 0.0292, r["CD_viscous"]
        assert r["wing_turbulent_upper"] < 0.05 and r["wing_turbulent_lower"] < 0.05
