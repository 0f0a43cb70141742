"""Resumable glider polars: one mesh and one steady solve per angle of attack.

Each finished angle is written to ``DIR/points/alpha_<a>.json`` together with a hash of the
inputs that determine it (glider, domain, mesh, flow case without the angle list); a rerun
skips the angles whose point file carries the same hash, so an interrupted sweep resumes
where it stopped and a changed case recomputes. A point that did not converge (or diverged) is
kept as such too: from the same inputs and start it fails again as a rule (up to 8 min for 200
pseudo steps of the coarse glider; 2-rank runs are not bitwise reproducible, so not always),
so it is tried again only when asked (``retry``).
A converged angle also writes its flow (``alpha_<a>.start.npz``), from which a resumed polar
starts the next angle on that side as an uninterrupted one starts it from memory. An angle
still being solved saves its flow every ``checkpoint_every`` pseudo steps
(``alpha_<a>.partial.npz``, removed when the angle is done), so that a polar stopped in the
middle of a long angle goes on from there rather than from that angle's start.
``glider_polar.csv`` / ``.json`` / ``.png`` and the resolved ``case.toml`` are rewritten from all
points of the current case after every angle.
"""

import gc
import hashlib
import json
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

import numpy as np
from mpi4py import MPI

import fsi
from fsi.config import from_table, write_case
from fsi.errors import ParameterError
from fsi.glider.flow import (
    COLUMNS,
    SOLVER_ONLY,
    GliderCase,
    GliderFlow,
    SavedStart,
    friction_lines,
    resolved_scale,
    reynolds,
    save_start,
)
from fsi.glider.geometry import GliderDomain, GliderGeometry, GliderMesh, GliderModel, mesh_preset
from fsi.results import read_json, write_csv, write_json

log = logging.getLogger("fsi.glider")

CASE_TABLES = {"glider_case": GliderCase, "glider": GliderGeometry, "domain": GliderDomain}
"""The tables of a glider case file; it may also have ``[mesh]``: the cell sizes
(:class:`GliderMesh`) that differ from those of its preset (:func:`case_mesh`)."""


def case_mesh(case: GliderCase, table: dict | None = None) -> GliderMesh:
    """The mesh sizes of ``case``: its preset's, with those a case file's ``[mesh]`` sets."""
    return from_table(GliderMesh, table or {}, "mesh", default=mesh_preset(case.preset))


def mesh_table(case: GliderCase, mesh: GliderMesh) -> dict:
    """The ``[mesh]`` table of a case file: the sizes of ``mesh`` that differ from the preset's."""
    preset = asdict(mesh_preset(case.preset))
    return {k: v for k, v in asdict(mesh).items() if v != preset[k]}


NOT_HASHED = ("aoa_deg",) + SOLVER_ONLY
"""Case fields a point does not depend on: its angle is the point's own, and the solver-only
ones give the same numbers."""


PATH_ONLY = ("max_iterations", "cfl_max", "warm_start", "warm_cfl", "warm_turbulence",
             "retry_diverged")
"""Case fields that decide by which path and how far an angle's solve goes, not the steady
state it converges to: a converged point is reused under other values of them (its key,
:data:`CONVERGED_KEY`), a point that did not converge only under the same (its hash: it may
converge under others)."""

CONVERGED_KEY = NOT_HASHED + PATH_ONLY
"""What the key of a converged point leaves out of the case."""

CHECKPOINT_KEY = CONVERGED_KEY + ("cl_tol",)
"""What the key of a checkpoint leaves out of the case: it is a state on the way, and the
monitor's tolerance only says where the way ends."""


def case_hash(glider: GliderGeometry, domain: GliderDomain, mesh: GliderMesh,
              case: GliderCase, sections=None, exclude: tuple = NOT_HASHED) -> str:
    """Hash of everything a point depends on except its angle (and the code version).

    ``exclude``: the case fields left out (``CONVERGED_KEY``: the key of a converged point;
    ``CHECKPOINT_KEY``: of a checkpoint).
    """
    key = {"fsi": fsi.__version__, "glider": asdict(glider), "domain": asdict(domain),
           "mesh": asdict(mesh),
           "case": {k: v for k, v in asdict(case).items() if k not in exclude},
           "sections": None if sections is None else [
               np.round(np.vstack([p.upper, p.lower]), 12).tolist() for p in sections]}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _point_path(out: Path, alpha: float) -> Path:
    return out / "points" / f"alpha_{alpha:+07.3f}.json"


def _start_path(point: Path) -> Path:
    """The warm start file written beside a converged point (:func:`save_start`)."""
    return point.with_suffix(".start.npz")


def _partial_path(point: Path) -> Path:
    """The checkpoint of an unfinished angle beside its point (``case.checkpoint_every``)."""
    return point.with_suffix(".partial.npz")


class Checkpoint(NamedTuple):
    """An unfinished angle's checkpoint as the polar reads it (the flow is read on resume)."""

    path: Path
    step: int  # pseudo steps of the angle up to it
    wall_time_s: float  # time spent on the angle up to it
    restarts: str  # of GliderFlow.solve_with_restarts made before it, "|"-separated


def _checkpoints(out: Path, angles, key: str, comm) -> dict[float, Checkpoint]:
    """The checkpoints in ``out`` of ``angles`` saved under ``key``, by angle."""
    found = None
    if comm.rank == 0:
        found = {}
        for a in angles:
            path = _partial_path(_point_path(out, a))
            if path.exists():
                with np.load(path) as data:  # lazy: only these entries are read
                    same = "meta_key" in data.files and data["meta_key"].item() == key
                    if same:
                        restarts = data["meta_restarts"].item() \
                            if "meta_restarts" in data.files else ""
                        found[a] = Checkpoint(path, int(data["meta_step"]),
                                              float(data["meta_wall_time_s"]), restarts)
                if not same:
                    log.info("alpha %+.1f deg: %s is of other inputs, not used", a, path.name)
    return comm.bcast(found, root=0)


IN_MEMORY_STARTS = 2
"""Converged flows a polar keeps in memory as starts; older ones are read from their files."""


def _unasked_starts(out: Path, angles, digest: str, key: str, comm) -> dict[float, Path]:
    """The start files of the converged angles in ``out`` that were not asked for, by angle.

    A run asked for some angles of a polar (or for new ones) starts them from the nearest
    converged flow the directory holds, not only from those among the angles asked for.
    """
    asked = {_point_path(out, a).name for a in angles}
    found = None
    if comm.rank == 0:
        found = sorted(float(p.name[len("alpha_"):-len(".start.npz")])
                       for p in (out / "points").glob("alpha_*.start.npz")
                       if p.name.replace(".start.npz", ".json") not in asked)
    starts = {}
    for alpha in comm.bcast(found, root=0):
        path = _point_path(out, alpha)
        if load_point(path, digest, comm, retry=True, key=key) is not None:  # converged only
            starts[alpha] = _start_path(path)
    return starts


def _next_angle(pending: list[float], starts: dict) -> tuple[float, float | None]:
    """The angle to compute next and the converged angle it starts from (None: uniform flow).

    The next angle is the pending one nearest to a converged angle, ties going to the smaller
    |alpha| (then the smaller alpha), and it starts from that nearest converged angle (ties: the
    smaller |alpha|). Without converged angles it is the pending angle of smallest |alpha|, from
    uniform flow. From nothing this sweeps out from 0 deg, each angle from its converged inner
    neighbour; a resumed or extended polar goes on from the points it has.
    """
    def gap(a):
        return min((abs(a - s) for s in starts), default=0.0)

    alpha = min(pending, key=lambda a: (gap(a), abs(a), a))
    if not starts:
        return alpha, None
    return alpha, min(starts, key=lambda s: (abs(alpha - s), abs(s), s))


def _seeds(start_dir, angles, comm) -> dict:
    """The converged flows of the polar in ``start_dir`` for ``angles``: angle -> start file."""
    if not comm.bcast((Path(start_dir) / "points").is_dir() if comm.rank == 0 else None,
                      root=0):
        raise ParameterError("start_from", str(start_dir), "a glider polar's directory (with "
                             "points/)")
    found = None
    if comm.rank == 0:
        found = {a: p for a in angles
                 if (p := _start_path(_point_path(Path(start_dir), a))).exists()}
        log.info("starts from %s: %s", start_dir,
                 ", ".join(f"{a:+g} deg" for a in sorted(found)) or "none for these angles")
    return comm.bcast(found, root=0)


def load_point(path: Path, digest: str, comm, retry: bool = False,
               key: str | None = None) -> dict | None:
    """The cached point of ``path`` if it is of these inputs, else None.

    It is if it has the inputs' hash ``digest``, or if it converged and has their ``key``
    (:data:`CONVERGED_KEY`: the same steady state under another CFL cap or step budget); with
    ``retry`` only if it converged.
    """
    data = read_json(path, comm)
    if data is None:
        return None
    converged = bool(data.get("row", {}).get("converged"))
    same = data.get("hash") == digest or (
        converged and key is not None and data.get("key") == key)
    return data if same and (converged or not retry) else None


def run_glider_polar(case: GliderCase, out, glider: GliderGeometry | None = None,
                     domain: GliderDomain | None = None, mesh_opts: GliderMesh | None = None,
                     force: bool = False, comm=MPI.COMM_WORLD, fields: bool = True,
                     sections=None, retry: bool = False, compute: bool = True,
                     start_dir=None) -> list[dict]:
    """Run (or resume) the polar of ``glider`` (scaled by the case) into ``out``.

    ``sections``: optional (right, left) wing profiles [m] at the scaled glider's size (e.g.
    deformed soft wings); they replace ``glider.wing_section``. ``force`` recomputes every
    angle, ``retry`` those cached as not converged. ``compute=False`` computes and writes
    nothing: it returns the cached points of the requested angles and logs the state of each
    (done, not converged, in progress at a checkpoint, not computed).

    With ``case.warm_start`` each new angle starts from the nearest converged one, cached
    (asked for or not: :func:`_unasked_starts`) or computed in this run
    (:func:`_next_angle`): from nothing the sweep goes out from 0 deg, and an extended polar
    goes on from the points it has.

    ``start_dir``: another polar's directory (the same glider on a coarser mesh, say): the
    angles whose converged flow it holds are computed first, each from that flow
    interpolated onto its own mesh (mesh sequencing), then the others as above. The start
    changes the path to the steady state, not the state, so it is not part of the hash.

    A cached angle is kept if it has the case's hash, or if it converged under other values of
    the path-only fields (:data:`PATH_ONLY`: another CFL cap, step budget or start). An angle
    interrupted in its solve goes on from its last checkpoint (``case.checkpoint_every``;
    saved under the inputs that decide its flow, :data:`CHECKPOINT_KEY`), before any other
    angle, in the attempt of :meth:`GliderFlow.solve_with_restarts` it was taken in; its row
    then has ``resumed_from_step`` (the steps of all attempts before the checkpoint),
    ``iterations`` includes that attempt's steps before it (unless a later attempt
    converged) and ``wall_time_s`` the time before it.

    Returns:
        the rows of all requested angles (with ``compute=False``: of those cached), sorted
        by angle.
    """
    out = Path(out)
    base = glider or GliderGeometry()
    scale = resolved_scale(case)
    g = base.scaled(scale)
    domain = domain or GliderDomain()
    mesh_opts = mesh_opts or mesh_preset(case.preset)
    digest = case_hash(g, domain, mesh_opts, case, sections)
    key = case_hash(g, domain, mesh_opts, case, sections, CONVERGED_KEY)
    checkpoint_key = case_hash(g, domain, mesh_opts, case, sections, CHECKPOINT_KEY)
    log.info("glider polar: L %.4g m, span %.4g m, chord %.4g m (scale %.4g), U %.3g m/s, "
             "Re_L %.4g, %s, preset %s, %s model", g.hull_length_m, g.span_m, g.chord_m, scale,
             case.speed_m_s, reynolds(g, case), case.model, case.preset,
             "half" if case.half else "full")
    lines = friction_lines(GliderModel(g, 0.0, sections=sections, half=case.half,
                                       domain=domain), case)
    log.info("flat-plate friction of the %.4g m^2 wetted area: C_D laminar %.4f, turbulent "
             "%.4f", lines["wetted_area_m2"]["total"], lines["CD_friction_laminar"],
             lines["CD_friction_turbulent"])
    symmetric = g.up_down_symmetric and sections is None
    t0 = time.perf_counter()
    angles = sorted(set(float(a) for a in case.aoa_deg), key=lambda a: (abs(a), a))
    rows, pending = {}, []
    starts = {}  # converged angle -> its flow (the latest ones) or its start file
    for alpha in angles:
        path = _point_path(out, alpha)
        point = None if force else load_point(path, digest, comm, retry, key)
        if point is None:
            pending.append(alpha)
            continue
        row = rows[alpha] = point["row"]
        log.info("alpha %+.1f deg %s before (%s): CL %.4f CD %.4f, %d steps, %.0f s", alpha,
                 "done" if row["converged"] else "not converged", path.name, row["CL"],
                 row["CD"], row["iterations"], row["wall_time_s"])
        # its start file is read only if an angle starts from it; a point cached without one
        # (not converged, or cached before start files existed) starts nothing
        start = _start_path(path)
        if case.warm_start and comm.bcast(start.exists() if comm.rank == 0 else None, root=0):
            starts[alpha] = start
    partial = {} if force else _checkpoints(out, pending, checkpoint_key, comm)
    if not compute:
        for alpha in pending:
            at = partial.get(alpha)
            log.info("alpha %+.1f deg not computed yet%s", alpha, "" if at is None else
                     f": in progress, checkpoint at pseudo step {at.step} after "
                     f"{at.wall_time_s:.0f} s" + (f" (in the restart from "
                     f"{at.restarts.split('|')[-1]})" if at.restarts else ""))
        pending = []
    if case.warm_start and pending and not force:  # only a run that computes reads them
        starts.update(_unasked_starts(out, angles, digest, key, comm))
    seeds = _seeds(start_dir, pending, comm) if start_dir is not None else {}
    for i in range(1, len(pending) + 1):
        first = [a for a in pending if a in partial] or [a for a in pending if a in seeds]
        if first:  # interrupted angles, then those with a flow in start_dir
            alpha, source = min(first, key=lambda a: (abs(a), a)), None
        else:
            alpha, source = _next_angle(pending, starts if case.warm_start else {})
        checkpoint = partial[alpha].path if alpha in partial else None
        seed = seeds.get(alpha) if checkpoint is None else None  # a checkpoint goes further
        pending.remove(alpha)
        log.info("angle %d of %d to compute: alpha %+.1f deg%s", i, i + len(pending), alpha,
                 f" from its checkpoint {checkpoint}" if checkpoint is not None else
                 "" if seed is None else f" from {seed}")
        path = _point_path(out, alpha)
        flow = GliderFlow(GliderModel(g, alpha, sections=sections, half=case.half,
                                      domain=domain), case, comm, mesh_opts)
        flow.checkpoint, flow.checkpoint_key = _partial_path(path), checkpoint_key
        if checkpoint is not None:
            flow.resume_from(SavedStart(checkpoint, comm))
        elif seed is not None:
            flow.start_from(SavedStart(seed, comm))
        elif source is not None:
            start = starts[source]
            flow.start_from(SavedStart(start, comm) if isinstance(start, Path) else start)
        row = flow.solve_with_restarts()
        if seed is not None:
            row["start_file"] = str(seed)
        if flow.resumed is not None:
            step, spent = flow.resumed
            row["resumed_from_step"] = step
            row["wall_time_s"] += spent
        rows[alpha] = row
        if fields and alpha == max(angles, key=abs):
            flow.write_fields(out / "fields" / f"alpha_{alpha:+.1f}.bp")
        write_json(path, {"hash": digest, "key": key, "row": row, "history": flow.history,
                          "mesh": flow.mesh_info}, comm)
        if comm.rank == 0:  # the point is done: its checkpoint has served
            _partial_path(path).unlink(missing_ok=True)
        flow.destroy()  # its LU factors now; a warm start needs only its mesh and fields
        if case.warm_start and row["converged"]:
            save_start(flow, _start_path(path))
            starts[alpha] = flow
            kept = [a for a, s in starts.items() if not isinstance(s, Path)]
            for old in kept[:-IN_MEMORY_STARTS]:  # the oldest flows: their files from now on
                starts[old] = _start_path(_point_path(out, old))
        del flow
        gc.collect()  # the meshes no longer kept
        _write_summary(out, case, base, domain, mesh_opts, scale, rows, time.perf_counter() - t0,
                       lines, symmetric, comm)
    result = [rows[a] for a in sorted(rows)]
    if compute:
        fit = _write_summary(out, case, base, domain, mesh_opts, scale, rows,
                             time.perf_counter() - t0, lines, symmetric, comm)
        if "CD_mean" in fit:
            log.info("%d of %d angles converged; mean C_D %.4f%s", fit["points_converged"],
                     fit["points"], fit["CD_mean"], "" if "CD_mean_mirrored" not in fit else
                     f", over -{fit['CD_mean_mirrored_alpha_deg']:g}.."
                     f"{fit['CD_mean_mirrored_alpha_deg']:g} deg with C_D(-a) = C_D(a) "
                     f"{fit['CD_mean_mirrored']:.4f}")
    return result


def _write_summary(out, case, base, domain, mesh_opts, scale, rows, elapsed, lines,
                   symmetric, comm):
    """Write the polar's CSV, JSON, case file and figure; return its :func:`fit_summary`.

    The JSON has the glider solved (``base`` scaled by ``scale``); the case file has it as
    given, so that ``fsi glider polar --case OUT/case.toml`` runs the same polar again (deformed
    ``sections`` are not in it: the soft glider's demo makes them from its inflations).
    """
    g = base.scaled(scale)
    table = [rows[a] for a in sorted(rows)]
    fit = fit_summary(table, symmetric)
    write_csv(out / "glider_polar.csv", COLUMNS, [[r[k] for k in COLUMNS] for r in table], comm)
    write_json(out / "glider_polar.json", {
        "rows": table, "scale": scale, "reynolds_hull": reynolds(g, case),
        "friction_lines": lines,
        "reference_area_m2": g.reference_area_m2, "reference_chord_m": g.chord_m,
        "reference_span_m": g.span_m, "moment_ref_m": g.moment_ref.tolist(),
        "case": asdict(case), "glider": asdict(g), "domain": asdict(domain),
        "mesh": asdict(mesh_opts), "elapsed_s": elapsed, **fit}, comm)
    if comm.rank == 0:
        write_case(out / "case.toml", {"glider_case": case, "glider": base, "domain": domain,
                                       "mesh": mesh_table(case, mesh_opts)},
                   {k: [v if isinstance(v, (bool, int)) else float(v) for v in
                        (r[k] for r in table)] for k in COLUMNS})
        _plot(out / "glider_polar.png", table, case, g, lines)
    return fit


def fit_summary(rows: list[dict], symmetric: bool = False) -> dict:
    r"""Straight-line fits of the converged points, mean CD, max L/D and its angle.

    Least squares over the converged angles: :math:`C_L = C_{L,0} + C_{L\alpha}\alpha`
    (``CL_0``, ``CL_slope_per_deg``, its ``CL_R2``) and :math:`C_M = C_{M,0} +
    C_{M\alpha}\alpha` (pitch, ``CM_0``, ``CM_slope_per_deg``). The zero-lift angle
    ``alpha_L0_deg`` is where the polar itself changes sign, interpolated linearly between the
    two converged angles around it (the crossing nearest 0 deg; NaN if CL keeps its sign): the
    line's :math:`-C_{L,0}/C_{L\alpha}` would shift with the curvature of the polar's ends. A
    lift :math:`C_L` acting a distance :math:`d` aft of the moment reference point gives
    :math:`C_M = C_{M,ac} - C_L d / c` (nose up positive), so the aerodynamic centre lies
    ``x_ac_aft_of_ref_c`` = :math:`d/c = -C_{M\alpha}/C_{L\alpha}` chords aft of it
    (negative: ahead of it; NaN for a flat lift line).

    With three or more converged points also the parabolic drag polar, least squares in C_L:
    :math:`C_D = C_{D,min} + k\,(C_L - C_{L,m})^2` (``CD_min``, ``CL_at_CD_min``, ``CD_k``,
    the rms of its residuals ``CD_polar_rms``). Its maximum L/D, where the line from the origin
    touches it, is :math:`1 / (2\sqrt{k\,C_{D,0}} - 2 k C_{L,m})` at :math:`C_L =
    \sqrt{C_{D,0}/k}`, with :math:`C_{D,0} = C_{D,min} + k C_{L,m}^2` the drag at zero lift
    (``eta_max_polar``, ``CL_at_eta_max_polar``; NaN unless k > 0 and C_{D,0} > 0). It does not
    depend on where in alpha the lift is: camber that only shifts the lift line leaves it as
    it is, and a drag added to every point changes it the same way for every such polar.

    Where converged angles come in +-a pairs also the antisymmetry of a symmetric glider's
    lift: ``CL_antisymmetry`` = max |CL(a) + CL(-a)| / |CL(a_top)| over the pairs, a_top the
    largest paired angle (the acceptance asks for under 2 %).

    For a ``symmetric`` glider (:attr:`GliderGeometry.up_down_symmetric`) C_D is even in
    alpha, so a polar computed on one side of 0 deg gives the mean of the whole range:
    ``CD_mean_mirrored`` is the mean over -A..A (A the largest converged |alpha|) with
    C_D(-a) = C_D(a), each |a| counted twice (0 deg once) with the mean of the two sides where
    both converged. It needs every |a| of the polar's step from 0 to A, else it is left out.
    ``CD_asymmetry`` = max |CD(a) - CD(-a)| / max(CD(a), CD(-a)) over the converged pairs checks the
    assumption on a polar that has both sides.
    """
    ok = [r for r in rows if r["converged"] and np.isfinite(r["CL"])]
    out = {"points_converged": len(ok), "points": len(rows)}
    cl = {r["alpha_deg"]: r["CL"] for r in ok}
    pairs = [a for a in cl if a > 0 and -a in cl]
    if pairs and cl[max(pairs)] != 0:
        out |= {"CL_antisymmetry": max(abs(cl[a] + cl[-a]) for a in pairs) / abs(cl[max(pairs)]),
                "CL_antisymmetry_alpha_deg": max(pairs)}
    if len(ok) >= 2:
        a = np.array([r["alpha_deg"] for r in ok])
        cl = np.array([r["CL"] for r in ok])
        slope, icpt = np.polyfit(a, cl, 1)
        ss = np.sum((cl - cl.mean()) ** 2)
        out |= {"CL_slope_per_deg": slope, "CL_0": icpt,
                "CL_R2": 1 - np.sum((cl - (slope * a + icpt)) ** 2) / ss if ss > 0 else 1.0}
        cm_slope, cm_0 = np.polyfit(a, [r["CM_pitch"] for r in ok], 1)
        out |= {"CM_slope_per_deg": cm_slope, "CM_0": cm_0}
        out["x_ac_aft_of_ref_c"] = -cm_slope / slope if slope != 0 else math.nan
        order = np.argsort(a)
        a, cl = a[order], cl[order]
        cross = [a[i] - cl[i] * (a[i + 1] - a[i]) / (cl[i + 1] - cl[i])
                 for i in range(len(a) - 1) if cl[i] * cl[i + 1] <= 0 and cl[i] != cl[i + 1]]
        out["alpha_L0_deg"] = float(min(cross, key=abs)) if cross else math.nan
    if len(ok) >= 3:
        out |= _drag_polar(np.array([r["CL"] for r in ok]), np.array([r["CD"] for r in ok]))
    if symmetric and ok:
        out |= _mirrored_drag(ok)
    if ok:
        best = max(ok, key=lambda r: r["eta"])
        out |= {"CD_mean": float(np.mean([r["CD"] for r in ok])), "eta_max": best["eta"],
                "eta_max_alpha_deg": best["alpha_deg"]}
    return out


def _drag_polar(cl: np.ndarray, cd: np.ndarray) -> dict:
    """The parabolic drag polar of :func:`fit_summary` and its maximum L/D."""
    k, c1, c0 = np.polyfit(cl, cd, 2)  # C_D = c0 + c1 C_L + k C_L^2
    nan = math.nan
    out = {"CD_k": float(k), "CD_polar_rms": float(np.sqrt(np.mean((cd - np.polyval(
        [k, c1, c0], cl)) ** 2))), "CD_min": nan, "CL_at_CD_min": nan, "eta_max_polar": nan,
        "CL_at_eta_max_polar": nan}
    if k > 0:
        out |= {"CL_at_CD_min": float(-c1 / (2 * k)), "CD_min": float(c0 - c1**2 / (4 * k))}
        if c0 > 0:
            out |= {"eta_max_polar": float(1 / (2 * math.sqrt(k * c0) + c1)),
                    "CL_at_eta_max_polar": float(math.sqrt(c0 / k))}
    return out


def _mirrored_drag(ok: list[dict]) -> dict:
    """``CD_mean_mirrored`` and ``CD_asymmetry`` of :func:`fit_summary` (symmetric glider)."""
    sides = {}
    for r in ok:
        sides.setdefault(abs(r["alpha_deg"]), {})[r["alpha_deg"]] = r["CD"]
    out = {}
    pairs = [v for v in sides.values() if len(v) == 2]
    if pairs:
        out["CD_asymmetry"] = max(abs(a - b) / max(a, b) for a, b in (v.values() for v in pairs))
    mags = np.array(sorted(sides))
    steps = np.diff(mags)
    if len(mags) >= 2 and mags[0] == 0 and np.allclose(steps, steps[0]):
        cd = np.array([np.mean(list(sides[m].values())) for m in mags])
        weight = np.where(mags == 0, 1.0, 2.0)
        out |= {"CD_mean_mirrored": float(np.sum(weight * cd) / np.sum(weight)),
                "CD_mean_mirrored_alpha_deg": float(mags[-1])}
    return out


def _plot(path, rows, case, g, lines):
    from fsi.plotting import plot_curves, reversed_flow_panel

    a = [r["alpha_deg"] for r in rows]
    friction = [(lines["CD_friction_turbulent"], "flat-plate friction, turbulent"),
                (lines["CD_friction_laminar"], "flat-plate friction, laminar")]
    curves = [{"y": [r["CL"] for r in rows], "ylabel": "CL"},
              {"y": [r["CD"] for r in rows], "ylabel": "CD", "hlines": friction},
              {"y": [r["CM_pitch"] for r in rows], "ylabel": "CM pitch (nose-up +)"},
              {"y": [r["eta"] for r in rows], "ylabel": "CL/CD"},
              reversed_flow_panel(rows, "wing_reversed_upper", "wing_reversed_lower")]
    if case.model != "laminar":
        curves.append(reversed_flow_panel(rows, "wing_turbulent_upper", "wing_turbulent_lower",
                                          "wings' turbulent boundary layer [% of area]"))
    plot_curves(path, a, curves, "alpha [deg]",
                title=f"glider L = {g.hull_length_m:.3f} m, U = {case.speed_m_s:g} m/s, "
                      f"{case.model}, {case.preset}")
