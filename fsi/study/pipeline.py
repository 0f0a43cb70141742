"""Cached cases run in order, with a progress line and an estimate of the time left.

A study is a list of :class:`Case` objects, each a unit of work that can be skipped when done:
its ``name`` is its directory under ``DIR/cases/``, its ``inputs`` (a JSON-able dict: every
setting its result depends on) are hashed, and its ``run(directory, force)`` computes it and
returns a JSON-able summary. When a case ends, ``DIR/cases/<name>/outcome.json`` records the
hash, the status and the summary (or the reason it failed). A later run skips every case whose
record carries the same hash, so

* a rerun with nothing changed only reads the records (seconds);
* an interrupted run resumes with the case it was in (a case writes its record last; the
  glider polars inside a case also resume per angle);
* a changed setting recomputes the cases it enters, and only those.

Status: ``done`` (every point converged), ``partial`` (finished, some points did not
converge: ``summary["converged"]`` is false), ``failed`` (the case raised; the reason is kept
and the study goes on with the next case). Failed and partial cases are kept as they are on a
rerun (a deterministic solve fails again) unless ``retry`` is set; ``force`` recomputes all.

Under MPI every rank runs every case (each is a collective solve); rank 0 reads and writes the
records and broadcasts them.
"""

import gc
import hashlib
import json
import logging
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import fsi
from fsi.results import read_json, write_json

log = logging.getLogger("fsi.study")

STATUSES = ("done", "partial", "failed", "not run")


@dataclass
class Case:
    """One cached unit of a study.

    Attributes:
        name: path of its directory under ``DIR/cases`` ("wing/U0.40_a4").
        stage: the group it belongs to (for the report and the time estimate).
        inputs: every setting the result depends on (JSON-able; hashed).
        run: ``run(directory, force, retry) -> summary`` (``force``: recompute the points
            inside it; ``retry``: recompute its points that did not converge); the summary is
            JSON-able and carries ``converged`` (bool).
        estimate_s: expected wall time [s] before any case of its stage has been timed.
    """

    name: str
    stage: str
    inputs: dict
    run: Callable[[Path, bool, bool], dict]
    estimate_s: float = 60.0

    @property
    def hash(self) -> str:
        """Hash of the inputs and the code version."""
        key = json.dumps({"inputs": self.inputs, "fsi": fsi.__version__}, sort_keys=True,
                         default=str)
        return hashlib.sha256(key.encode()).hexdigest()[:16]


@dataclass
class Outcome:
    """What a case gave: status, summary or reason, wall time; ``cached`` if not run now."""

    name: str
    stage: str
    status: str
    summary: dict = field(default_factory=dict)
    reason: str = ""
    wall_time_s: float = 0.0
    cached: bool = False
    hash: str = ""

    def as_dict(self) -> dict:
        return {"name": self.name, "stage": self.stage, "status": self.status,
                "summary": self.summary, "reason": self.reason,
                "wall_time_s": self.wall_time_s, "hash": self.hash, "fsi": fsi.__version__}


def _hms(seconds: float) -> str:
    s = int(round(max(seconds, 0.0)))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress(logging.Filter):
    """Study position and time estimate, attached to every log record as ``record.study``.

    The estimate of a case not yet run is the mean wall time of the cases of its stage run
    so far in this session, else the case's own ``estimate_s``.
    """

    def __init__(self, cases: list[Case]):
        super().__init__()
        self.cases, self.index, self.t0 = cases, -1, time.perf_counter()
        self.case_t0 = self.t0
        self.timed: dict[str, list[float]] = {}

    def start(self, index: int) -> None:
        self.index, self.case_t0 = index, time.perf_counter()

    def finished(self, case: Case, seconds: float) -> None:
        self.timed.setdefault(case.stage, []).append(seconds)

    def skip(self, case: Case) -> None:
        """A cached case costs nothing now."""
        self.cases = [c for c in self.cases if c is not case]

    def _estimate(self, case: Case) -> float:
        times = self.timed.get(case.stage)
        return sum(times) / len(times) if times else case.estimate_s

    def remaining_s(self) -> float:
        if self.index < 0:
            return sum(self._estimate(c) for c in self.cases)
        now = time.perf_counter()
        current = self.cases[self.index]
        left = max(self._estimate(current) - (now - self.case_t0), 0.0)
        return left + sum(self._estimate(c) for c in self.cases[self.index + 1:])

    def text(self) -> str:
        if self.index < 0 or self.index >= len(self.cases):
            return ""
        return (f"[case {self.index + 1}/{len(self.cases)} {self.cases[self.index].name} | "
                f"{_hms(time.perf_counter() - self.t0)} elapsed, ~{_hms(self.remaining_s())} "
                "left] ")

    def filter(self, record: logging.LogRecord) -> bool:
        record.study = self.text()
        return True


def run_study(cases: list[Case], out: str | Path, force: bool = False, retry: bool = False,
              comm=MPI.COMM_WORLD, progress: Progress | None = None,
              compute: bool = True) -> list[Outcome]:
    """Run the cases in order (skipping those recorded with the same hash); return outcomes.

    Args:
        cases: the study, in dependency order (unique names).
        out: the study directory (records in ``out/cases/<name>/outcome.json``).
        force: recompute every case (and the points inside it).
        retry: recompute the cases recorded as failed or partial (and, inside them, the
            points that did not converge).
        comm: every rank runs every case.
        compute: False only collects the records there are (the others: "not run").
        progress: the Progress filter the log handlers use (one is made if None).
    """
    out = Path(out)
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"case names are not unique: {names}")
    progress = progress or Progress(list(cases))

    def reusable(case: Case, record: dict | None) -> bool:
        return record is not None and record.get("hash") == case.hash and not (
            retry and record.get("status") != "done")

    # the records first, so that the progress line counts only the cases to compute
    records = {c.name: None if force else read_json(out / "cases" / c.name / "outcome.json",
                                                    comm) for c in cases}
    for case in cases:
        if reusable(case, records[case.name]):
            progress.skip(case)
    outcomes = []
    for case in cases:
        record_path = out / "cases" / case.name / "outcome.json"
        record, digest = records[case.name], case.hash
        if reusable(case, record):
            outcomes.append(Outcome(case.name, case.stage, record["status"],
                                    record.get("summary", {}), record.get("reason", ""),
                                    record.get("wall_time_s", 0.0), cached=True, hash=digest))
            log.info("%s: %s before (%s), skipped", case.name, record["status"],
                     record_path.parent)
            continue
        if not compute:
            outcomes.append(Outcome(case.name, case.stage, "not run", hash=digest))
            continue
        progress.start(progress.cases.index(case))
        log.info("%s: running", case.name)
        t0 = time.perf_counter()
        summary, reason = {}, ""
        try:
            summary = case.run(out / "cases" / case.name, force, retry)
        except Exception as exc:  # a failed case is recorded and the study goes on
            reason = f"{type(exc).__name__}: {exc}"
            log.debug("%s", traceback.format_exc())
        gc.collect()  # free the case's meshes and solvers before the next one
        reasons = [r for r in comm.allgather(reason) if r]
        seconds = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        if reasons:
            status, reason = "failed", reasons[0]
        else:
            status = "done" if summary.get("converged", True) else "partial"
        outcome = Outcome(case.name, case.stage, status, summary, reason, seconds, hash=digest)
        write_json(record_path, outcome.as_dict(), comm)
        progress.finished(case, seconds)
        outcomes.append(outcome)
        level = logging.WARNING if status != "done" else logging.INFO
        log.log(level, "%s: %s in %s%s", case.name, status, _hms(seconds),
                f" ({reason})" if reason else "")
    progress.index = len(progress.cases)
    return outcomes
