"""`fsi polar`: output contract, a symmetric section, and refused input."""

import csv
import functools
import json
import subprocess
import sys

import numpy as np
import pytest

CMD = [sys.executable, "-m", "fsi.cli", "polar"]
SMALL = ["--profile", "naca0012", "--chord", "1", "--reynolds", "1000", "--nu", "1e-3",
         "--model", "laminar", "--farfield", "20", "--surface-cells", "60"]


@functools.cache
def _glider_section(cells: int, y_plus: float, alpha_deg: float, grad_div: float = -1.0) -> dict:
    """The P1 NACA 0009 section at the glider's Re_c 3e4 (chord 0.06 m, 0.5 m/s; SST,
    Spalding walls, ``cells`` per side, first cell at ``y_plus``), solved at ``alpha_deg``
    from uniform flow on one rank: its polar row. Cached, so the slow mesh studies below
    that share a mesh solve it once."""
    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0009", chord_m=0.06, speed_m_s=0.5, aoa_deg=[alpha_deg],
                     model="sst", wall_law="spalding", velocity_degree=1, grad_div=grad_div)
    return SectionFlow(case, AirfoilMesh(surface_cells=cells, y_plus=y_plus),
                       MPI.COMM_SELF).solve(alpha_deg)


def _re1000_section(**settings):
    """The laminar NACA 0012 at Re 1000 and 4 deg on the small O-mesh of ``SMALL`` (one
    rank), its flow settings replaced by ``settings``, not yet solved."""
    import dataclasses

    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     model="laminar", aoa_deg=[4.0])
    flow = SectionFlow(case, AirfoilMesh(farfield_chords=20, surface_cells=60), MPI.COMM_SELF)
    flow.flow.settings = dataclasses.replace(flow.flow.settings, **settings)
    flow.set_alpha(4.0)
    return flow


def test_laminar_polar_contract(tmp_path):
    """NACA 0012 at Re 1000: CL(0) = 0 (symmetry), CL(4 deg) > 0, drag mostly viscous; the
    reversed-flow fractions of the two surfaces."""
    run = subprocess.run(CMD + SMALL + ["--aoa", "0,4", "--out", str(tmp_path), "-q"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    with open(tmp_path / "polar.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["alpha_deg", "CL", "CD", "CM", "converged", "iterations",
                             "wall_time_s", "mode", "CL_std", "CD_std"]
    assert {r["mode"] for r in rows} == {"steady"} and float(rows[1]["CL_std"]) == 0.0
    assert [float(r["alpha_deg"]) for r in rows] == [0.0, 4.0]
    assert abs(float(rows[0]["CL"])) < 1e-3
    assert float(rows[1]["CL"]) > 0.1 and float(rows[1]["CD"]) > float(rows[0]["CD"]) > 0
    data = json.loads((tmp_path / "polar.json").read_text())
    assert {"rows", "num_dofs", "num_cells", "reynolds", "model"} <= set(data)
    assert data["reynolds"] == pytest.approx(1000.0) and data["model"] == "laminar"
    assert data["rows"][0]["CD_viscous"] > data["rows"][0]["CD_pressure"] > 0
    # attached at 0 deg; at 4 deg the suction side's trailing edge separates (measured 10.7 %
    # of the upper surface) and the pressure side runs forwards ahead of the stagnation point
    # (0.6 % of the lower)
    zero, four = data["rows"]
    assert zero["reversed_upper"] == zero["reversed_lower"] == 0.0
    assert 0.03 < four["reversed_upper"] < 0.3 and 0 < four["reversed_lower"] < 0.02
    assert (tmp_path / "polar.png").stat().st_size > 0
    assert (tmp_path / "velocity.bp").is_dir()
    with open(tmp_path / "surface" / "alpha_+04.00.csv") as f:
        surface = list(csv.DictReader(f))
    assert list(surface[0]) == ["side", "x_over_c", "Cp", "Cf"]
    assert {r["side"] for r in surface} == {"upper", "lower"}
    assert (tmp_path / "surface" / "alpha_+00.00.png").stat().st_size > 0
    import tomllib

    case = tomllib.loads((tmp_path / "case.toml").read_text())
    assert case["polar"]["profile"] == "naca0012" and case["polar"]["model"] == "laminar"
    assert case["mesh"]["farfield_chords"] == 20 and len(case["results"]["CL"]) == 2


def test_p1_section_flow_agrees_with_taylor_hood():
    """The glider's P1-P1 (PSPG) discretisation on the section, against P2-P1 on the same
    Re 1000 mesh (120 cells per side) at 4 deg: C_L and C_D within 2 % and the pressure part
    of C_D within 0.004 (measured +0.6 %, -0.5 %, +0.0024). With the Taylor-Hood grad-div
    factor 5 instead of P1_GRAD_DIV the P1 flow locks: C_L +5.4 %, pressure part +0.021."""
    import dataclasses

    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    base = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     model="laminar", aoa_deg=[4.0])
    row = {}
    for degree in (1, 2):
        flow = SectionFlow(dataclasses.replace(base, velocity_degree=degree),
                           AirfoilMesh(farfield_chords=20, surface_cells=120), MPI.COMM_SELF)
        row[degree] = flow.solve(4.0)
        assert row[degree]["converged"]
    assert row[1]["CL"] == pytest.approx(row[2]["CL"], rel=0.02)
    assert row[1]["CD"] == pytest.approx(row[2]["CD"], rel=0.02)
    assert row[1]["CD_pressure"] == pytest.approx(row[2]["CD_pressure"], abs=0.004)


@pytest.mark.slow
def test_p1_grad_div_adds_a_pressure_drag_first_order_in_h():
    """Why the glider runs without grad-div: on the NACA 0009 section at the glider's Re_c
    3e4 (SST, Spalding walls at y+ 50 and 24.5, 33 and 67 cells per side, 0 deg) c_C = 5
    adds a pressure drag that falls with the mesh (measured 0.0105 and 0.0051 against
    0.0033 and 0.0029 without it), while without grad-div the pressure drag changes by
    13 %. Asserted: that change < 20 %, c_C = 5 at least doubles the coarse mesh's pressure
    drag and its excess at least halves with the cells' size."""
    cd_p = {}
    for cc in (0.0, 5.0):
        for cells, y_plus in ((33, 50.0), (67, 24.5)):
            row = _glider_section(cells, y_plus, 0.0, grad_div=cc)
            assert row["converged"]
            cd_p[cc, cells] = row["CD_pressure"]
    assert cd_p[0.0, 67] == pytest.approx(cd_p[0.0, 33], rel=0.2)
    assert cd_p[5.0, 33] > 2 * cd_p[0.0, 33]
    assert cd_p[5.0, 67] - cd_p[0.0, 67] < 0.5 * (cd_p[5.0, 33] - cd_p[0.0, 33])


@pytest.mark.slow
def test_p1_section_pressure_drag_at_6_deg_falls_first_order_in_h():
    """Why the glider's C_D is not mesh-converged: the P1 NACA 0009 section at the glider's
    Re_c 3e4 and 6 deg (SST, Spalding walls, no grad-div, each mesh from uniform flow) has a
    pressure drag that falls with the wall cells, measured 0.0197 / 0.0168 / 0.0147 on 47 /
    67 / 96 cells per side (y+ 35 / 24.5 / 17: a refinement by 1.43), while at 0 deg it
    changes by a few per cent. Asserted: it falls on each step, the observed order of the
    two steps lies in [0.5, 2] (measured 1.0), and the fall is over 15 % in all."""
    import math

    cd_p = []
    for cells, y_plus in ((47, 35.0), (67, 24.5), (96, 17.0)):
        row = _glider_section(cells, y_plus, 6.0)
        assert row["converged"]
        cd_p.append(row["CD_pressure"])
    d1, d2 = cd_p[0] - cd_p[1], cd_p[1] - cd_p[2]
    assert d1 > 0 and d2 > 0, cd_p
    order = math.log(d1 / d2) / math.log(96 / 67)
    assert 0.5 <= order <= 2.0, (order, cd_p)
    assert cd_p[2] < 0.85 * cd_p[0], cd_p


@pytest.mark.slow
def test_p1_section_6_deg_drag_follows_the_first_cell_not_the_surface_cells():
    """The two wall sizes of the family above taken apart (Re_c 3e4, 6 deg, from uniform
    flow): at a 0.62 mm first cell (y+ 17) the surface cells are converged, 67 -> 96 per side
    moving the pressure drag by 2 % (measured 0.0144 -> 0.0147) and C_L by 0.2 %, while at
    67 per side the first cell 1.83 -> 0.62 mm (y+ 50 -> 17) lowers it by 40 % (0.0241 ->
    0.0144) with C_L within 2 %. Asserted: under 5 % and 1 % for the surface cells, over 25 %
    for the first cell with C_L within 5 %."""
    rows = {}
    for cells, y_plus in ((67, 17.0), (96, 17.0), (67, 50.0)):
        row = _glider_section(cells, y_plus, 6.0)
        assert row["converged"] and row["reversed_upper"] < 0.05, (cells, y_plus, row)
        rows[cells, y_plus] = row
    fine, finer, thick = rows[67, 17.0], rows[96, 17.0], rows[67, 50.0]
    assert abs(finer["CD_pressure"] / fine["CD_pressure"] - 1) < 0.05, rows
    assert abs(finer["CL"] / fine["CL"] - 1) < 0.01, rows
    assert fine["CD_pressure"] < 0.75 * thick["CD_pressure"], rows
    assert abs(fine["CL"] / thick["CL"] - 1) < 0.05, rows


def test_case_file_is_read_and_checked(tmp_path):
    """A case file sets the polar; an unknown key is refused naming it (exit 2)."""
    bad = tmp_path / "bad.toml"
    bad.write_text('[polar]\nprofile = "naca0012"\nspeed = 3.0\n')
    run = subprocess.run(CMD + ["--case", str(bad), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "polar.speed" in run.stderr, run.stderr


@pytest.mark.parametrize("args, name", [
    (["--reynolds", "-5"], "reynolds"),
    (["--aoa", "0:40:10"], "aoa"),
    (["--aoa", "0:4:-1"], "--aoa"),
    (["--farfield", "3"], "farfield_chords"),
    (["--profile", "no-such-file.dat"], "--profile"),
    (["--model", "k-epsilon"], "model"),
    (["--unsteady-dt", "1"], "unsteady_dt_c"),
    (["--unsteady-time", "0.05"], "unsteady_time_c"),
    (["--velocity-degree", "3"], "velocity_degree"),
    (["--grad-div", "-2"], "grad_div"),
    (["--cfl-max", "1"], "cfl_max"),
    (["--model", "sst", "--wall-law", "spalding"], "velocity_degree"),
])
def test_bad_input_is_refused(tmp_path, args, name):
    run = subprocess.run(CMD + SMALL + args + ["--out", str(tmp_path)], capture_output=True,
                         text=True)
    assert run.returncode == 2, run.stderr
    assert name in run.stderr and "Traceback" not in run.stderr


def test_self_intersecting_profile_file_is_refused(tmp_path):
    dat = tmp_path / "bad.dat"
    pts = [(1, 0), (0.5, 0.1), (0, 0), (0.5, 0.2), (0.7, -0.1), (1, 0), (0.3, 0.05), (0.2, 0.3)]
    dat.write_text("bad\n" + "\n".join(f"{x} {y}" for x, y in pts) + "\n")
    run = subprocess.run(CMD + SMALL + ["--profile", str(dat), "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "profile" in run.stderr, run.stderr


def test_restart_after_a_failed_factorisation():
    """A restart from uniform flow forgets a failed LU factorisation: PETSc's MUMPS keeps
    failing on a KSP whose factorisation failed once, also for a good matrix. Laminar NACA
    0012 at Re 1000, 4 deg: the restarted solve converges to the CL of a fresh one (without
    the reset it failed at its first step: "linear solve failed")."""

    from fsi.errors import ConvergenceError

    fresh = _re1000_section()
    assert fresh.converge().converged
    flow = _re1000_section()
    flow.flow.w.x.array[:] = np.nan  # a Jacobian MUMPS cannot factorise
    flow.flow._residual()
    with pytest.raises(ConvergenceError, match="linear solve failed"):
        flow.flow._newton_update()
    flow.restart_from_freestream()
    report = flow.converge()
    assert report.converged
    # the restart starts from the 4 deg freestream, the fresh flow from 0 deg: equal to the
    # solves' convergence on CL (1e-4 over 10 steps)
    assert flow.coefficients()["CL"] == pytest.approx(fresh.coefficients()["CL"], abs=1e-4)


def test_step_rejection_on_every_rise_still_reaches_the_steady_state():
    """Rejecting every pseudo step whose residual rose at all above the lowest (reject_rise
    barely above 1) retakes steps down to the smallest CFL number and keeps the steps taken
    there: the solve reaches the CL and CD of the plain one. (Before, a step rejected again
    and again at the smallest CFL left the state unchanged, and ten unchanged states in the
    history passed the monitor's convergence test far from the steady state.)"""
    results = {}
    for rise in (0.0, 1.0001):
        flow = _re1000_section(reject_rise=rise)
        report = flow.converge()
        assert report.converged
        results[rise] = flow.coefficients()
    for key in ("CL", "CD"):
        assert results[1.0001][key] == pytest.approx(results[0.0][key], rel=1e-3), key


def test_a_step_whose_linear_solve_failed_is_rejected_and_retaken(monkeypatch):
    """With step rejection, a pseudo step whose linear solve fails (here: made to fail once,
    at step 8, as GMRES fails at a large CFL number) is undone and taken again at a quarter
    of its CFL number, and the solve reaches the plain one's CL and CD; without rejection the
    failure stops the solve."""
    from fsi.errors import ConvergenceError
    from fsi.fluid.ns import IncompressibleFlow

    plain = _re1000_section()
    assert plain.converge().converged
    update, calls = IncompressibleFlow._newton_update, []

    def failing_once(self, *args, **kw):
        calls.append(float(self._inv_cfl.value))
        if len(calls) == 8:
            raise ConvergenceError("flow: linear solve failed (KSP reason -3)")
        return update(self, *args, **kw)

    monkeypatch.setattr(IncompressibleFlow, "_newton_update", failing_once)
    for rise in (0.0, 10.0):
        calls.clear()
        flow = _re1000_section(reject_rise=rise)
        if not rise:
            with pytest.raises(ConvergenceError, match="at pseudo step 8"):
                flow.converge()
            continue
        report = flow.converge()
        assert report.converged
        assert 1.0 / calls[8] == pytest.approx(0.25 / calls[7])  # retaken at a quarter
        for key in ("CL", "CD"):
            assert flow.coefficients()[key] == pytest.approx(plain.coefficients()[key],
                                                             rel=1e-3), key


def test_a_stalled_section_solve_goes_on_to_the_same_flow():
    """A steady solve cut short (half the pseudo steps the plain one needs) goes on from
    where it stopped with the CFL cap lowered by STALL_CFL_FACTOR and reaches the plain
    solve's CL and CD; the report counts the steps of both parts and keeps one history.
    Laminar NACA 0012 at Re 1000, 4 deg (24 steps; 12, then 8 more, CL 1.3e-4 apart)."""
    from fsi.fluid.ns import STALL_CFL_FACTOR

    plain = _re1000_section()
    whole = plain.converge()
    assert whole.converged and whole.continued_from == 0
    budget = whole.iterations // 2
    flow = _re1000_section(steady_max_it=budget)
    settings = flow.flow.settings
    report = flow.converge()
    assert report.converged and report.continued_from == budget
    assert report.continued_cfl_max == pytest.approx(STALL_CFL_FACTOR * settings.cfl_max)
    assert [h["iteration"] for h in report.history] == list(range(1, report.iterations + 1))
    assert budget < report.iterations <= 2 * budget
    assert flow.flow.settings == settings  # the flow's own settings are put back
    for key in ("CL", "CD"):
        assert flow.coefficients()[key] == pytest.approx(plain.coefficients()[key],
                                                         rel=1e-3), key


def test_a_stalled_solve_goes_on_from_its_lowest_residual():
    """A stalled solve whose last state went bad (as the coarse glider without grad-div at
    +4 deg, whose residual rose from 7e-7 to 5e-2 in its last 100 steps) goes on from its
    lowest-residual state: here the last state is spoiled by hand, the continuation's
    first residual is the stalled solve's lowest to round-off, and it converges to the
    plain solve's CL and CD."""
    import dataclasses

    from fsi.fluid.ns import continue_stalled

    plain = _re1000_section()
    assert plain.converge().converged
    section = _re1000_section(steady_max_it=8)
    flow = section.flow

    def steady():
        return flow.solve_steady(monitor=section._monitor, monitor_tol=section.case.cl_tol)

    stalled = steady()
    assert not stalled.converged
    lowest = min(h["residual"] for h in stalled.history)
    assert flow.lowest_state[0] == lowest
    flow.w.x.array[:] *= 1.5  # the last state went bad ...
    report = continue_stalled(flow, dataclasses.replace(stalled, residual=1e3 * lowest),
                              steady)  # ... and its residual said so
    assert report.continued_from == 8 and report.converged
    assert report.history[8]["residual"] == pytest.approx(lowest, rel=1e-10)
    for key in ("CL", "CD"):
        assert section.coefficients()[key] == pytest.approx(plain.coefficients()[key],
                                                            rel=1e-3), key


def test_an_unconverged_angle_is_marched_in_time_to_the_steady_flow(tmp_path):
    """`--unsteady-time`: the Re 1000 section at 4 deg, its steady solve cut at 5 pseudo
    steps, marched 4 c/U in steps of 0.1 c/U, reaches the steady solve's CL within 0.5 % and
    CD within 0.1 % (measured: 0.205833 against 0.206001, 0.1248089 against 0.1248085; with
    the time step's term in the stabilisation, 0.205749 and 0.1248095), with a small spread
    over the second half (CL std 5e-5); the history is written."""
    run = subprocess.run(CMD + SMALL + ["--aoa", "4", "--max-it", "5", "--unsteady-time", "4",
                                        "--unsteady-dt", "0.1", "--out", str(tmp_path), "-q"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    with open(tmp_path / "polar.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert row["mode"] == "unsteady" and row["converged"] == "True"
    steady = _re1000_section()
    assert steady.converge().converged
    reference = steady.coefficients()
    assert float(row["CL"]) == pytest.approx(reference["CL"], rel=5e-3)
    assert float(row["CD"]) == pytest.approx(reference["CD"], rel=1e-3)
    assert float(row["CL_std"]) < 1e-3
    with open(tmp_path / "unsteady" / "alpha_+04.00.csv") as f:
        history = list(csv.DictReader(f))
    assert len(history) == 40 and float(history[-1]["t_c"]) == pytest.approx(4.0)
    assert (tmp_path / "unsteady" / "alpha_+04.00.png").stat().st_size > 0


def test_a_failed_time_step_is_halved_and_a_hopeless_march_keeps_what_it_reached(
        monkeypatch):
    """SectionFlow.march: a step that does not converge is taken again at half the step; when
    even 1/16 of the requested step fails, the march stops where it was and averages what it
    reached (time steps 3 and 7 onwards made to fail)."""
    from fsi.errors import ConvergenceError
    from fsi.fluid.ns import IncompressibleFlow

    section = _re1000_section(steady_max_it=5)
    assert not section.converge().converged
    advance, calls = IncompressibleFlow.advance, []

    def advance_or_fail(self, dt):
        calls.append(dt)
        if len(calls) == 3 or len(calls) >= 7:
            raise ConvergenceError("made to fail")
        return advance(self, dt)

    monkeypatch.setattr(IncompressibleFlow, "advance", advance_or_fail)
    march = section.march(1.0, 0.1)
    assert [h["dt_c"] for h in march["history"]] == pytest.approx([0.1, 0.1, 0.05, 0.05, 0.05])
    assert len(calls) == 10  # 0.05 failed, then 0.025, 0.0125 and 0.00625 (= 0.1 / 16)
    assert not march["complete"] and march["time_c"] == pytest.approx(0.35)
    window = [h["CL"] for h in march["history"][1:]]  # t > 0.175: equal steps from 0.2 on
    assert march["CL"] == pytest.approx(np.average(window, weights=[0.1, 0.05, 0.05, 0.05]))
    assert section.flow.time == pytest.approx(0.35 * section.case.chord_m / section.case.speed)
    # only the third fails: ten steps at half the step, then the requested one again
    calls.clear()

    def third_fails(self, dt):
        return advance_or_fail(self, dt) if len(calls) < 3 else advance(self, dt)

    monkeypatch.setattr(IncompressibleFlow, "advance", third_fails)
    march = section.march(1.0, 0.1)
    assert [h["dt_c"] for h in march["history"]] == pytest.approx([0.1] * 2 + [0.05] * 10
                                                                  + [0.1] * 3)
    assert march["complete"] and march["time_c"] == pytest.approx(1.0)


@pytest.mark.slow
def test_an_sst_march_from_the_steady_flow_stays_on_it():
    """The time-mean march's fixed point is the steady solve's flow: SST NACA 0012 at Re 1e5
    and 4 deg (farfield 10 c, 40 cells a side, one rank; about 5 minutes), solved steady,
    then marched 0.2 c/U in steps of 0.05 c/U: C_L and C_D stay at their steady values.
    Measured: C_L within 5e-5 and C_D within 1.4e-3, relative (the steady solve stops on
    its C_L and C_D monitor while omega still changes by 2 % a pseudo step, and the march
    goes on from there; no step halved, 17-38 iterations each; with the correction
    tolerance UNSTEADY_NEWTON_STOL at 1e-6, one). With the time step's term in the
    stabilisation's tau the first step did not converge at 0.05 c/U, and C_D fell by 1.3 %
    in the first 0.025 c/U and from 0.01779 to 0.01744 within 0.2 c/U."""
    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1e5, nu_m2_s=1e-5,
                     model="sst", aoa_deg=[4.0])
    section = SectionFlow(case, AirfoilMesh(farfield_chords=10, surface_cells=40),
                          MPI.COMM_SELF)
    section.set_alpha(4.0)
    assert section.converge().converged
    steady = section.coefficients()
    march = section.march(0.2, 0.05)
    assert march["complete"]
    for h in march["history"]:
        assert h["CL"] == pytest.approx(steady["CL"], rel=1e-3), h["t_c"]
        assert h["CD"] == pytest.approx(steady["CD"], rel=5e-3), h["t_c"]


@pytest.mark.slow
def test_tmr_naca0012_sst(tmp_path):
    """NASA TMR's NACA 0012 (SST, Re 6e6, sharp TE) on the TMR mesh (340 cells per side,
    about 380k DOFs; 35 minutes on one core): CL(0) = 0 within 1e-3; CL within 3 % and
    CD within 10 % of CFL3D's SST values at 0, 10 and 15 deg. 0 deg and 10 deg start from
    uniform flow, 15 deg from 10 deg (10 deg from the 0 deg flow diverged at pseudo step 47)."""
    from mpi4py import MPI

    from fsi.data import benchmarks
    from fsi.fluid.polar import run_polar, tmr_naca0012

    ref = benchmarks()["nasa_tmr"]["naca0012_sst"]
    rows = {}
    for chain in ([0.0], [10.0, 15.0]):
        case, mesh = tmr_naca0012(chain)
        rows.update({r["alpha_deg"]: r for r in run_polar(case, tmp_path / f"{chain[0]:g}",
                                                           mesh, MPI.COMM_SELF)})
    assert all(r["converged"] for r in rows.values())
    assert abs(rows[0.0]["CL"]) < 1e-3
    for alpha in (0.0, 10.0, 15.0):
        key = f"{alpha:g}"
        if alpha:
            assert abs(rows[alpha]["CL"] / ref["CL"][key] - 1) < 0.03, rows[alpha]
        assert abs(rows[alpha]["CD"] / ref["CD"][key] - 1) < 0.10, rows[alpha]


def test_tmr_naca0012_drag_with_the_wall_function(tmp_path):
    """TMR's NACA 0012 (SST, Re 6e6, 0 deg) on P1 with the first cell at y+ 50 (170 cells per
    side, 40 122 DOFs; 25-40 s on one core): with the wall function C_D is within 5 % of
    CFL3D's 0.00809 (measured 0.00789, -2.5 %). Its friction is the wall flux without the
    weak wall's adjoint-consistency term; version 0.5.0 counted that term's share at the wall
    nodes (-0.00174) and reported 0.00614 (-24 %)."""
    import dataclasses

    from mpi4py import MPI

    from fsi.data import benchmarks
    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import run_polar, tmr_naca0012

    ref = benchmarks()["nasa_tmr"]["naca0012_sst"]
    case, _ = tmr_naca0012([0.0])
    run = dataclasses.replace(case, wall_law="spalding", velocity_degree=1)
    (row,) = run_polar(run, tmp_path, AirfoilMesh(surface_cells=170, y_plus=50.0),
                       MPI.COMM_SELF)
    assert row["converged"]
    assert abs(row["CD"] / ref["CD"]["0"] - 1) < 0.05, row


@pytest.mark.slow
def test_tmr_naca0012_with_the_wall_function(tmp_path):
    """TMR's NACA 0012 (SST, Re 6e6) on P1 with the first cell at y+ 50 (170 cells per side,
    40 122 DOFs; about 3-6 minutes on one core of a shared machine). With Spalding walls whose
    inflow term acts on the normal velocity alone (the default) the lift stays within 5 % of
    CFL3D up to 15 deg (measured +1.3 % at 10, +3.1 % at 15 deg from the 10 deg flow) and the
    drag is within 5 % at 0 deg (-2.5 %) and 10 % at 10 deg (-6.2 %; -14 % at 15 deg), above
    strong no-slip on the same mesh at 0 deg (-32 %). With the full inflow term (Bazilevs &
    Hughes) its tangential part, a drag on the flow where the faceted wall lets it in, made
    C_L(15 deg) 18 % low and C_D +93 %: the wall is checked at 15 deg for that."""
    import dataclasses

    from mpi4py import MPI

    from fsi.data import benchmarks
    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import run_polar, tmr_naca0012

    ref = benchmarks()["nasa_tmr"]["naca0012_sst"]
    case, _ = tmr_naca0012([0.0, 10.0])
    assert case.wall_inflow == "normal"
    mesh = AirfoilMesh(surface_cells=170, y_plus=50.0)
    wf, strong = {}, {}
    for law, angles, rows in (("spalding", [0.0], wf), ("spalding", [10.0, 15.0], wf),
                              ("strong", [0.0], strong)):  # 15 deg from the 10 deg flow
        run = dataclasses.replace(case, wall_law=law, velocity_degree=1, aoa_deg=angles)
        for r in run_polar(run, tmp_path / f"{law}{angles[0]:g}", mesh, MPI.COMM_SELF):
            rows[r["alpha_deg"]] = r
    assert all(r["converged"] for r in (*wf.values(), *strong.values()))
    assert abs(wf[10.0]["CL"] / ref["CL"]["10"] - 1) < 0.05, wf[10.0]
    assert abs(wf[15.0]["CL"] / ref["CL"]["15"] - 1) < 0.05, wf[15.0]
    assert strong[0.0]["CD"] < wf[0.0]["CD"] < ref["CD"]["0"], (strong[0.0], wf[0.0])
    assert abs(wf[0.0]["CD"] / ref["CD"]["0"] - 1) < 0.05, wf[0.0]
    assert abs(wf[10.0]["CD"] / ref["CD"]["10"] - 1) < 0.10, wf[10.0]
    assert abs(wf[0.0]["CD_leak"]) < 1e-3 * wf[0.0]["CD"]


def test_mesh_study_order_and_limit_of_a_manufactured_sequence():
    """demos/naca0012_tmr.py's Richardson estimate recovers v = L + C n^-p (p = 1.5) exactly
    for a constant refinement ratio, and declines a sequence that does not converge."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "demos" / "naca0012_tmr.py"
    spec = importlib.util.spec_from_file_location("naca0012_tmr", path)
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    n = [100, 141.4213562373095, 200, 282.842712474619]
    est = demo.observed_order(n, [0.013 + 2.0 * v**-1.5 for v in n])
    assert est["order"] == pytest.approx(1.5, rel=1e-9)
    assert est["limit"] == pytest.approx(0.013, rel=1e-9)
    assert demo.observed_order(n, [1.0, 2.0, 1.5, 1.7]) is None  # oscillates
    assert demo.observed_order(n, [1.0, 1.1, 1.3, 1.6]) is None  # differences grow


def test_the_angle_after_a_failed_factorisation_converges(monkeypatch):
    """A polar angle whose LU factorisation fails is reported as not converged, and the next
    angle starts from the last converged state with a reset solver. (Before, PETSc's MUMPS
    kept failing on the KSP of the failed factorisation: on the TMR mesh, 10 deg failed from
    the 0 deg flow at pseudo step 47 and 15 deg then failed at its first step.)"""
    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     model="laminar", aoa_deg=[0.0, 4.0])
    section = SectionFlow(case, AirfoilMesh(farfield_chords=20, surface_cells=60),
                          MPI.COMM_SELF)
    assert section.solve(0.0)["converged"]

    def poisoned():  # a Jacobian MUMPS cannot factorise, in the middle of a solve
        section.flow.w.x.array[:] = np.nan
        section.flow._residual()
        section.flow._newton_update()

    monkeypatch.setattr(section, "converge", poisoned)
    failed = section.solve(4.0)
    assert not failed["converged"] and np.isnan(failed["CL"])
    monkeypatch.undo()
    again = section.solve(4.0)
    assert again["converged"] and again["CL"] > 0.1


def test_an_angle_whose_warm_start_diverges_is_solved_from_uniform_flow():
    """The P1 NACA 0009 section at the glider's Re_c 3e4 (SST, Spalding walls, 33 cells per
    side) diverged at 6 deg from its 0 deg flow (SST live from the first step, CFL to 200:
    C_L -0.96 at step 14, NaN by step 52). On the canonically numbered meshes of version
    0.6.3 6 deg converges from there on 33 cells and diverges on 34 and 35; 8 deg diverges
    on all three. The polar solves such an angle again from uniform flow, where SST starts
    frozen: it converges to the flow that 8 deg alone gives."""
    from mpi4py import MPI

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0009", chord_m=0.06, speed_m_s=0.5, aoa_deg=[0.0, 8.0],
                     model="sst", wall_law="spalding", velocity_degree=1)
    mesh = AirfoilMesh(surface_cells=33, y_plus=50.0)
    polar = SectionFlow(case, mesh, MPI.COMM_SELF)
    first = polar.solve(0.0)
    assert first["converged"] and not first["restarted"]
    row = polar.solve(8.0)
    assert row["converged"] and row["restarted"]
    alone = SectionFlow(case, mesh, MPI.COMM_SELF).solve(8.0)
    assert alone["converged"] and not alone["restarted"]
    for key in ("CL", "CD", "CM"):
        assert row[key] == pytest.approx(alone[key], rel=1e-4, abs=1e-6), key


def test_a_section_that_diverges_from_uniform_flow_is_solved_with_a_lower_cfl_cap():
    """solve_or_start_cold's restarts: a warm start that diverges is solved again from
    uniform flow, and if that diverges too, from uniform flow with the CFL cap lowered by
    RESTART_CFL_FACTOR; the section keeps the lowered cap for its later solves and lowers it
    only once. If every attempt diverges, the last error is raised and the cap is the
    section's own (the case's ``cfl_max``). (The solves are stand-ins that diverge a given
    number of times.)"""
    from mpi4py import MPI

    from fsi.errors import ConvergenceError
    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import LOWER_CAP, RESTART_CFL_FACTOR, UNIFORM, PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     model="laminar", aoa_deg=[4.0], cfl_max=40.0)  # the case's own cap
    section = SectionFlow(case, AirfoilMesh(farfield_chords=20, surface_cells=60),
                          MPI.COMM_SELF)
    cap = section.flow.settings.cfl_max
    assert cap == 40.0
    seen = []

    def solve(diverging: int):
        seen.append((section.at_freestream, section.flow.settings.cfl_max))
        if len(seen) <= diverging:
            raise ConvergenceError(f"attempt {len(seen)} diverged")
        section.at_freestream = False
        return "converged"

    section.at_freestream = False  # as after a solve: the next one starts warm
    with pytest.raises(ConvergenceError, match="attempt 3"):
        section.solve_or_start_cold(lambda: solve(3), "three divergences")
    assert seen == [(False, cap), (True, cap), (True, RESTART_CFL_FACTOR * cap)]
    assert section.flow.settings.cfl_max == cap and not section.cap_lowered
    for diverging, restart in ((0, None), (1, UNIFORM), (2, LOWER_CAP)):
        seen.clear()
        section.at_freestream = False
        result = section.solve_or_start_cold(lambda d=diverging: solve(d), "warm")
        assert result == "converged" and section.last_restart == restart
    assert section.flow.settings.cfl_max == RESTART_CFL_FACTOR * cap  # kept
    seen.clear()
    section.restart_from_freestream()  # lowered once: a cold start has no restart left
    with pytest.raises(ConvergenceError, match="attempt 1"):
        section.solve_or_start_cold(lambda: solve(1), "cold")
    assert seen == [(True, RESTART_CFL_FACTOR * cap)]


def test_surface_distribution_integrates_to_the_forces():
    """C_p and C_f along NACA 0012 at Re 1000: the facet sums of -p m and tau_w give the
    pressure force exactly (midpoint rule, linear p) and the viscous force within 7 % of the
    reaction's viscous part (measured 5 %: the cell's velocity gradient against the
    consistent reaction); at 0 deg the two surfaces carry the same C_p (symmetry) and
    no C_f < 0; at 4 deg the suction side's trailing edge has C_f < 0 (measured 15 % of its
    length) and the stagnation point C_p > 1 (viscous, at Re 1000 measured 1.2)."""
    import math

    from fsi.fluid.airfoil import AirfoilMesh
    from fsi.fluid.polar import PolarCase, SectionFlow

    case = PolarCase(profile="naca0012", chord_m=1.0, reynolds=1000.0, nu_m2_s=1e-3,
                     model="laminar")
    section = SectionFlow(case, AirfoilMesh(farfield_chords=20, surface_cells=60, h_far=2.0))
    q = 0.5 * case.speed**2
    for alpha in (0.0, 4.0):
        row = section.solve(alpha)
        assert row["converged"]
        f = section.flow.wall_distribution(section.walls)
        a = math.radians(alpha)
        drag = np.array([math.cos(a), math.sin(a)])
        pressure = -(f["p"][:, None] * f["m"] * f["ds"][:, None]).sum(axis=0)
        viscous = (f["tau"] * f["ds"][:, None]).sum(axis=0)
        assert pressure @ drag / q == pytest.approx(row["CD_pressure"], rel=1e-10)
        assert viscous @ drag / q == pytest.approx(row["CD_viscous"], rel=0.07)
        d = section.surface_distribution()
        up, low = d["upper"], d["lower"]
        assert np.all(np.diff(up["x_over_c"]) >= 0) and 0 <= up["x_over_c"][0] < 0.02
        if alpha == 0.0:
            cp_low = np.interp(up["x_over_c"], low["x_over_c"], low["Cp"])
            assert np.max(np.abs(up["Cp"] - cp_low)) < 0.02
            assert up["separated"] == low["separated"] == 0.0
        else:
            assert 0.05 < up["separated"] < 0.3 and low["separated"] < 0.02
            assert np.max(low["Cp"]) > 1.0
    section.flow.destroy()
