"""The study pipeline: cached cases, resume after a kill, failures recorded, the report.

The tiny paper study runs every stage on meshes of a few thousand cells (about a minute).
"""

import io
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mpi4py import MPI

from fsi.cli import main
from fsi.study.pipeline import Case, Progress, run_study


def _toy_cases(calls: list, fail: str = "", scale: float = 1.0) -> list[Case]:
    """Three cases computing x^2 * scale; the one named ``fail`` raises."""

    def make(name, x):
        def run(directory: Path, force: bool, retry: bool) -> dict:
            calls.append(name)
            if name == fail:
                raise ArithmeticError(f"{name} diverged")
            return {"converged": x != 3, "y": scale * x * x}

        return Case(name, "toy", {"x": x, "scale": scale}, run, estimate_s=1.0)

    return [make("a", 1), make("b/c", 2), make("d", 3)]


def test_cases_are_cached_by_hash_and_failures_recorded(tmp_path):
    calls = []
    out = run_study(_toy_cases(calls, fail="b/c"), tmp_path, comm=MPI.COMM_SELF)
    assert calls == ["a", "b/c", "d"]  # the study goes on after a failed case
    assert [o.status for o in out] == ["done", "failed", "partial"]
    assert out[1].reason == "ArithmeticError: b/c diverged"
    record = json.loads((tmp_path / "cases" / "b" / "c" / "outcome.json").read_text())
    assert record["status"] == "failed" and "diverged" in record["reason"]
    # nothing changed: nothing runs, the records are read back
    calls.clear()
    again = run_study(_toy_cases(calls, fail="b/c"), tmp_path, comm=MPI.COMM_SELF)
    assert calls == [] and all(o.cached for o in again)
    assert again[0].summary["y"] == 1.0
    # --retry: the failed and the partial case; --force: all
    run_study(_toy_cases(calls), tmp_path, retry=True, comm=MPI.COMM_SELF)
    assert calls == ["b/c", "d"]
    calls.clear()
    run_study(_toy_cases(calls), tmp_path, force=True, comm=MPI.COMM_SELF)
    assert calls == ["a", "b/c", "d"]
    # a changed input recomputes every case it enters
    calls.clear()
    changed = run_study(_toy_cases(calls, scale=2.0), tmp_path, comm=MPI.COMM_SELF)
    assert calls == ["a", "b/c", "d"] and changed[1].summary["y"] == 8.0


def test_progress_counts_only_the_cases_to_compute(tmp_path):
    run_study(_toy_cases([])[2:], tmp_path, comm=MPI.COMM_SELF)  # d is recorded
    seen = []

    class Watch(Progress):
        def start(self, index):
            super().start(index)
            seen.append(self.text())

    cases = _toy_cases([])
    run_study(cases, tmp_path, comm=MPI.COMM_SELF, progress=Watch(list(cases)))
    assert [t.split(" |")[0] for t in seen] == ["[case 1/2 a", "[case 2/2 b/c"]


def test_progress_line_on_a_terminal_and_plain_lines_elsewhere():
    from fsi.logs import setup_logging, show_progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    cases = _toy_cases([])
    for stream, rewritten in ((Tty(), True), (io.StringIO(), False)):
        setup_logging(0)
        progress = Progress(cases)
        show_progress(progress, stream)
        progress.start(1)
        logging.getLogger("fsi.fluid").info("pseudo step 25: |R| = 1e-3")
        logging.getLogger("fsi.study").info("b/c: done")
        text = stream.getvalue()
        assert "[case 2/3 b/c |" in text and "left]" in text
        assert ("\r\x1b[K" in text) == rewritten
        assert text.count("\n") == (1 if rewritten else 2)  # the solver line is rewritten
    setup_logging(0)


@pytest.mark.parametrize("table,message", [
    ("wing_speedz_m_s = [0.4]", "study.wing_speedz_m_s"),
    ('wing_speeds_m_s = "fast"', "study.wing_speeds_m_s"),
    ("soft_inflations_mL = [0.0, 150.0]", "study.soft_inflations_mL"),
    ('stages = ["solid", "wind"]', "study.stages"),
    ('preset = "huge"', "study.preset"),
    ("wing_max_flow_iterations = 0", "study.wing_max_flow_iterations"),
])
def test_bad_study_case_file_exit_2(tmp_path, capsys, table, message):
    case = tmp_path / "study.toml"
    case.write_text(f"[study]\n{table}\n")
    assert main(["study", "paper", "--case", str(case), "--out", str(tmp_path / "o"),
                 "-q"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def _study(out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "fsi.cli", "study", "paper", "--preset",
                             "tiny", "--out", str(out), *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _records(out: Path) -> dict:
    return {p.parent.relative_to(out / "cases").as_posix(): p.stat().st_mtime_ns
            for p in (out / "cases").rglob("outcome.json")}


def test_tiny_paper_study_killed_half_way_resumes_and_reports(tmp_path):
    """Kill the tiny study once its glider stage has started; the rerun computes only the
    cases without a record, and the report's numbers are those of the records."""
    out = tmp_path / "paper"
    proc = _study(out)
    deadline = time.time() + 600
    while time.time() < deadline and "glider/U0.50" not in _records(out):
        time.sleep(0.2)
        assert proc.poll() is None, proc.stdout.read()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _records(out)
    assert "solid" in before and "roll/U0.26_030.0mL" not in before
    proc = _study(out)
    log, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, log
    after = _records(out)
    assert all(after[k] == v for k, v in before.items())  # nothing done was redone
    assert set(after) - set(before) and len(after) == 7
    for name in before:
        assert f"{name}: done before" in log
    # a rerun with nothing changed only reads the records
    proc = _study(out)
    log, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0 and "running" not in log and _records(out) == after
    # the report: every section, numbers from the records, a self-contained HTML
    report = (out / "report.md").read_text()
    for title in ("1. Pressure-inflation", "2. Soft wing polars", "3. Rigid glider",
                  "4. Soft-wing glider", "5. Roll moment"):
        assert title in report
    wing = json.loads((out / "cases/wing/U0.40_a+04.0/outcome.json").read_text())
    flat, inflated = wing["summary"]["records"]
    assert f"| 4 | 30 | {inflated['one_way']['CL']:.4f} | {inflated['two_way']['CL']:.4f} |" \
        in report
    assert inflated["one_way"]["CL"] > flat["one_way"]["CL"]  # camber lifts
    sizes = wing["summary"]
    assert sizes["num_cells"] == sizes["fluid_cells"] + sizes["solid_cells"] > 0
    row = next(line for line in report.splitlines() if line.startswith("| wing/U0.40_a+04.0 |"))
    assert f"| {sizes['num_dofs']} | {sizes['num_cells']} |" in row  # the table of cases
    gliders = [json.loads((out / f"cases/glider/{u}/outcome.json").read_text())["summary"]
               for u in ("U0.50", "U0.26")]
    for a, b in zip(gliders[0]["rows"], gliders[1]["rows"], strict=True):  # same Re
        assert abs(a["CL"] - b["CL"]) < 1e-3 * abs(b["CL"]) + 1e-6
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(list((out / "figures").glob("*.png")))
    assert 'src="figures' not in html
    case = (out / "case.toml").read_text()
    assert 'preset = "tiny"' in case and "wing_aoa_deg" in case  # resolved, defaults filled


@pytest.mark.mpi
def test_study_records_are_shared_by_the_ranks(tmp_path):
    """Under MPI: rank 0 writes the records, every rank reads the same; a case that raises on
    one rank only is failed on all, with that rank's reason, and the study goes on."""
    comm = MPI.COMM_WORLD
    out = Path(comm.bcast(str(tmp_path), root=0))
    calls = []

    def run(directory, force, retry):
        calls.append(1)
        if comm.rank == comm.size - 1:
            raise FloatingPointError("rank-local overflow")
        return {"converged": True}

    cases = [Case("one", "toy", {"k": 1}, run), Case("two", "toy", {"k": 2},
                                                      lambda d, f, r: {"converged": True})]
    first = run_study(cases, out, comm=comm)
    assert [o.status for o in first] == ["failed", "done"]
    assert first[0].reason == "FloatingPointError: rank-local overflow"
    again = run_study(cases, out, comm=comm)
    assert all(o.cached for o in again) and len(calls) == 1
    assert comm.allgather(again[0].reason) == [first[0].reason] * comm.size


def test_report_names_failed_cases_with_their_reason_and_the_cases_not_run(tmp_path):
    """A failed case is reported as failed with its reason; the study's other sections stay;
    cases without a record are listed as not run."""
    from fsi.study.paper import PaperStudy
    from fsi.study.pipeline import Outcome
    from fsi.study.report import write_report

    outcomes = [Outcome("wing/U0.40_a+04.0", "wing", "failed",
                        reason="ConvergenceError: flow: residual is not finite at pseudo step 7"),
                Outcome("glider/U0.50", "glider", "not run"),
                Outcome("roll/U0.26_120.0mL", "roll", "partial", summary={
                    "delta_inflation_mL": 120.0, "CM_roll": float("nan"), "CL": float("nan"),
                    "CD": float("nan"), "converged": False, "num_dofs": 99652})]
    md, html = write_report(tmp_path, outcomes, PaperStudy(preset="tiny"), "fsi study paper",
                            1.0)
    text = md.read_text()
    assert "| wing/U0.40_a+04.0 | ConvergenceError: flow: residual is not finite at pseudo " \
           "step 7 |" in text
    assert "Not run yet: glider/U0.50." in text
    assert "| glider/U0.50 | not run |" in text
    assert "1 failed, 1 not run" in text and "residual is not finite" in html.read_text()
    assert "| roll/U0.26_120.0mL | partial |" in text and "| not converged |" in text


def test_report_shows_no_two_way_state_for_a_coupling_that_did_not_converge(tmp_path):
    """A wing point whose coupling stopped (its solvers back at the window's start) has only
    its one-way numbers in the report, with the reason the coupling gave; a record written
    before the reason was kept says "no", not "no None"."""
    from fsi.study.paper import PaperStudy
    from fsi.study.pipeline import Outcome
    from fsi.study.report import write_report

    one = {"te_dy_m": -0.0149, "CL": 0.6496, "CD": 0.08541, "CL_CD": 7.61}
    good = {"alpha_deg": 8.0, "inflation_mL": 30.0, "converged": True,
            "coupling_iterations": 3, "one_way": {**one, "CL": 0.7660},
            "two_way": {**one, "CL": 0.7596}, "residuals": [0.1, 0.05, 1e-4]}
    stopped = {"alpha_deg": 8.0, "inflation_mL": 60.0, "converged": False,
               "coupling_iterations": 1, "one_way": one, "two_way": one, "residuals": [0.05],
               "error": "coupling window 3 stopped in iteration 2: flow: steady solve not "
                        "converged after 600 iterations"}
    old = {**stopped, "inflation_mL": 90.0, "error": None}
    wing = Outcome("wing/U0.40_a+08.0", "wing", "partial",
                   summary={"records": [good, stopped, old], "command": "fsi couple"})
    md, _ = write_report(tmp_path, [wing], PaperStudy(preset="tiny"), "fsi study paper", 1.0)
    text = md.read_text()
    assert "| 8 | 30 | 0.7660 | 0.7596 |" in text
    assert "| 8 | 60 | 0.6496 | - | 0.08541 | - | -14.90 | - | 1 | no coupling window 3 " \
           "stopped in iteration 2" in text
    assert "| 8 | 90 | 0.6496 | - | 0.08541 | - | -14.90 | - | 1 | no |" in text
    assert "None" not in text
    assert "median 3, max 3 over 1 points" in text  # the converged point only


def test_report_gives_the_gain_at_the_papers_drag_level(tmp_path):
    """The soft-glider section says which uniform Delta C_D gives the rigid glider the paper's
    L/D 6.36 at 8 deg, and the best points' gains with it. Polars C_L = 0.06 (alpha + s),
    C_D = 0.02 + k alpha^2 (rigid peak L/D 9.0 at 6 deg): Delta C_D = 0.48 / 6.36 - C_D(8);
    the 15 mL gain is that of the best 1-deg points with it."""
    from fsi.study.paper import PaperStudy
    from fsi.study.pipeline import Outcome
    from fsi.study.report import write_report

    k = 0.02 / 36

    def row(v, alpha, s, d=0.0):
        cl, cd = 0.06 * (alpha + s), 0.02 + k * alpha**2
        return {"speed_m_s": 0.26, "inflation_mL": v, "alpha_deg": alpha, "CL": cl, "CD": cd,
                "CM_pitch": 0.0, "eta": cl / (cd + d), "converged": True}

    angles = [float(a) for a in range(-8, 11)]
    rows = [row(v, a, s) for v, s in ((0.0, 0.0), (15.0, 1.0)) for a in angles]
    soft = Outcome("soft/U0.26", "soft", "done", summary={"rows": rows})
    md, _ = write_report(tmp_path, [soft], PaperStudy(preset="tiny"), "fsi study paper", 1.0)
    d = 0.48 / 6.36 - (0.02 + 64 * k)
    best = {v: max((row(v, a, s, d) for a in angles), key=lambda r: r["eta"])
            for v, s in ((0.0, 0.0), (15.0, 1.0))}
    gain = 100 * (best[15.0]["eta"] / best[0.0]["eta"] - 1)
    assert best[0.0]["alpha_deg"] == 8.0  # the higher drag moves the rigid maximum up from 6
    text = md.read_text()
    assert (f"With C_D raised by {d:.4f} at every point, the rigid glider's L/D at 8 deg is "
            f"the paper's 6.36; its best point is then {best[0.0]['eta']:.2f} at 8 deg") in text
    assert (f"15 mL {gain:+.1f} % (best point at {best[15.0]['alpha_deg']:g} deg)") in text
