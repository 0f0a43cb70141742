"""The glider with soft morphing wings: efficiency, pitching moment and roll control.

The paper's scaled-up laboratory glider (hull 0.409 m, span 0.714 m) with the soft wing (NACA
0016, chord 0.230 m, incidence 0) deformed by its chamber pressure (the solid's profile at each
inflation), steady flow (k-omega SST with the Spalding wall function by default, coarse
preset) for each speed, inflation and angle. Each polar is resumable (``fsi glider polar``
underneath): rerunning skips what is done, the points that did not converge included
(``--retry`` computes those again); ``--summary-only`` computes nothing and writes the tables
and figures below from the points done so far (of the speeds, inflations and angles asked
for), so a sweep run in parts, or still running, can be looked at whole. Writes in OUT:

* ``U<speed>/<V>mL/``: the polar of each inflation (glider_polar.csv/json/png, points/);
* ``efficiency.csv``: speed, inflation, alpha, CL, CD, CM_pitch, eta, converged;
* ``max_efficiency.csv`` / ``.md``: the best L/D of each speed and inflation, its angle, the
  parabolic peak where the best point is bracketed by converged neighbours, and the gain over
  the rigid (0 mL) wing (``fsi.glider.softwing.max_efficiency``);
* ``lift_fit.csv`` (and a table in ``max_efficiency.md``): straight lines through each polar's
  converged points: lift slope and R^2, zero-lift angle, CM_pitch at 0 and its slope, the
  aerodynamic centre aft of the moment reference point, the mean CD, and the parabolic drag
  polar C_D(C_L) with its maximum L/D
  (``fsi.glider.polar.fit_summary``); ``lift_fit.png``: the zero-lift angle, CM_pitch at 0
  and the aerodynamic centre against inflation, one curve per speed; ``max_efficiency.md``
  ends with the list of the points that did not converge (left out of maxima and lines);
* ``drag_sensitivity.csv`` (and a table in ``max_efficiency.md``), ``gain_added_drag.png``:
  the maxima and gains with the same drag Delta C_D added to every point (``--added-drag``;
  at 0.26 m/s also the Delta C_D that gives the rigid glider the paper's L/D 6.36 at 8 deg):
  does a drag level like the paper's explain its larger gain?
  (``fsi.glider.softwing.gain_with_added_drag``);
* ``efficiency_U<speed>.png``, ``pitch_U<speed>.png``: eta(alpha) and CM_pitch(alpha) curves;
  ``drag_polar_U<speed>.png``: C_D against C_L with the parabolic drag polars;
  with several speeds also ``efficiency_speeds.png``, one panel per speed;
* with ``--roll V1,V2,..``: ``roll.csv`` / ``roll.png``, the roll moment at alpha = 0 for +V on
  the right wing and -V on the left (full model, both halves meshed) at the first speed, with
  each wing's and the hull's C_L and C_D, the pressure and viscous C_D and the wings'
  reversed-flow fractions; its points are kept in ``U<speed>/roll/`` and reused like the
  polars' points.

Default: 0.26 m/s, 0 / 15 / 30 / 60 / 90 / 120 mL, alpha -8..8 deg (54 points). With SST
(version 0.5.0, coarse, about 100 000 cells, 2 cores, idle machine) an angle started from its
neighbour's flow takes 66-90 s (21-25 pseudo steps) at 0-30 mL, a start from uniform flow
about 140 s (54 steps); the inflated wings' separated flows take longer (120 mL: 85-173 s
from a neighbour's flow; 6, 8 and 10 deg diverged from it and took 414-1348 s with the
restarts from uniform flow). A roll point (full model, 200 000 cells) takes about 6 min.
``fsi study paper`` runs the same study as part of the paper's. Run:
``mpiexec -n 2 python demos/soft_wing_glider.py --out results/soft_wing_glider``
"""

import argparse
import sys
from pathlib import Path

from mpi4py import MPI

from fsi.cli import _join_negative_values
from fsi.data import paper
from fsi.errors import ParameterError
from fsi.fluid.polar import parse_aoa
from fsi.glider.polar import fit_summary
from fsi.glider.softwing import (
    ADDED_DRAG,
    ROLL_KEYS,
    SoftGliderRun,
    added_drag_to_match,
    check_inflation,
    gain_with_added_drag,
    max_efficiency,
    plot_by_inflation,
    plot_by_speed,
    plot_drag_polars,
    plot_gain_with_added_drag,
    plot_lift_fit,
    roll_point,
    soft_polar,
)
from fsi.logs import setup_logging
from fsi.results import write_csv, write_json


def _floats(text: str, name: str) -> list[float]:
    try:
        return parse_aoa(text)
    except ParameterError:
        raise ParameterError(name, text, "a,b,c or start:stop:step") from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--speed", default="0.26", help="speeds [m/s]: a,b,c (paper: "
                    "0.15,0.26,0.35,0.55)")
    ap.add_argument("--inflation", default="0,15,30,60,90,120", help="[mL], each in [0, 120]")
    ap.add_argument("--aoa", default="-8:8:2", help="angles [deg]")
    ap.add_argument("--roll", default="", help="differential inflations [mL] for the roll "
                    "moment at alpha 0 (paper: 30,60,90,120); empty: none")
    ap.add_argument("--added-drag", default=",".join(f"{d:g}" for d in ADDED_DRAG),
                    help="uniform drag increments Delta C_D, each in [0, 0.5], for the gain's "
                    "sensitivity to the drag level (drag_sensitivity.csv)")
    ap.add_argument("--preset", default="coarse")
    ap.add_argument("--model", default="sst", help="sst (default) or laminar")
    ap.add_argument("--cfl-max", type=float, default=100.0, help="pseudo-time CFL cap")
    ap.add_argument("--out-of-core", action="store_true", help="the flow's LU factors on "
                    "disk (MUMPS): same numbers, under half the memory (default/fine presets)")
    ap.add_argument("--linear-solver", default="lu", choices=("lu", "ilu"),
                    help="lu (MUMPS) or ilu (GMRES, ILU(0) per rank: the same flows to the "
                    "steady tolerance in a fraction of the memory; default/fine presets)")
    ap.add_argument("--retry", action="store_true", help="recompute the points done before "
                    "that did not converge (a rerun keeps them)")
    ap.add_argument("--summary-only", action="store_true", help="compute nothing: write the "
                    "tables and figures from the points done so far")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    setup_logging(-1 if args.quiet else 0)
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    run = SoftGliderRun(preset=args.preset, model=args.model, cfl_max=args.cfl_max,
                        out_of_core=args.out_of_core, linear_solver=args.linear_solver)
    try:
        speeds = _floats(args.speed, "--speed")
        volumes = _floats(args.inflation, "--inflation")
        aoa = _floats(args.aoa, "--aoa")
        rolls = _floats(args.roll, "--roll") if args.roll else []
        added = _floats(args.added_drag, "--added-drag")
        for d in added:
            if not 0.0 <= d <= 0.5:
                raise ParameterError("--added-drag", d, "[0, 0.5] (a drag coefficient)")
        for v in volumes:
            check_inflation(v, "--inflation")
            if v < 0:
                raise ParameterError("--inflation", v, "[0, 120] mL (roll: --roll)")
        for v in rolls:
            check_inflation(v, "--roll")
        for s in speeds:
            run.case(s)
        rows = [r for s in speeds for v in volumes for r in soft_polar(
            run, s, v, aoa, out / f"U{s:g}" / f"{v:g}mL", out / "sections", comm,
            retry=args.retry, compute=not args.summary_only)]
        roll_rows = [roll_point(run, speeds[0], v, out / "sections", comm,
                                cache=out / f"U{speeds[0]:g}" / "roll", retry=args.retry,
                                compute=not args.summary_only) for v in rolls]
        roll_rows = [r for r in roll_rows if r is not None]  # --summary-only: not done yet
    except ParameterError as exc:
        if comm.rank == 0:
            sys.stderr.write(f"soft_wing_glider: error: {exc}\n")
        return 2
    missing = len(speeds) * len(volumes) * len(set(aoa)) + len(rolls) - len(rows) - len(
        roll_rows)
    if not rows and not roll_rows:
        if comm.rank == 0:
            sys.stderr.write(f"soft_wing_glider: no points done in {out} for these speeds, "
                             "inflations and angles\n")
        return 3
    if missing and comm.rank == 0:
        sys.stderr.write(f"soft_wing_glider: {missing} of the points asked for are not done "
                         f"yet; the summary has the other {len(rows) + len(roll_rows)}\n")
    speeds = [s for s in speeds if any(r["speed_m_s"] == s for r in rows)]
    _summarise(out, rows, roll_rows, speeds, volumes, added, comm)
    return 0 if not missing and all(r["converged"] for r in rows + roll_rows) else 3


def _summarise(out: Path, rows: list[dict], roll_rows: list[dict], speeds: list[float],
               volumes: list[float], added: list[float], comm) -> None:
    """The tables (CSV, JSON, ``max_efficiency.md``) and figures of the points done."""
    top = max_efficiency(rows)
    cols = ["speed_m_s", "inflation_mL", "alpha_deg", "CL", "CD", "CM_pitch", "eta",
            "converged"]
    write_csv(out / "efficiency.csv", cols, [[r[k] for k in cols] for r in rows], comm)
    tcols = ["speed_m_s", "inflation_mL", "eta_max", "alpha_deg", "bracketed", "eta_peak",
             "alpha_peak_deg", "gain_percent", "gain_at_rigid_alpha_percent"]
    write_csv(out / "max_efficiency.csv", tcols, [[r[k] for k in tcols] for r in top], comm)
    if roll_rows:
        rcols = ["delta_inflation_mL", *ROLL_KEYS]
        # a row cached before a key was recorded has NaN there
        write_csv(out / "roll.csv", rcols,
                  [[r.get(k, float("nan")) for k in rcols] for r in roll_rows], comm)
    # straight lines through each polar's converged points: lift slope, zero-lift angle,
    # pitching-moment slope, the aerodynamic centre and the drag polar (fit_summary)
    fits = []
    for s in speeds:
        for v in volumes:
            fit = fit_summary([r for r in rows if r["speed_m_s"] == s and r["inflation_mL"] == v])
            if "CL_slope_per_deg" in fit:
                fits.append({"speed_m_s": s, "inflation_mL": v, **fit})
    fcols = ["speed_m_s", "inflation_mL", "points_converged", "CL_slope_per_deg", "CL_R2",
             "alpha_L0_deg", "CM_0", "CM_slope_per_deg", "x_ac_aft_of_ref_c", "CD_mean",
             "CD_min", "CL_at_CD_min", "CD_k", "CD_polar_rms", "eta_max_polar",
             "CL_at_eta_max_polar"]
    # (a polar of two points has no drag polar: NaN there)
    write_csv(out / "lift_fit.csv", fcols,
              [[f.get(k, float("nan")) for k in fcols] for f in fits], comm)
    # how the gain depends on the drag's level: the same Delta C_D added to every point, and
    # the one that gives the rigid glider the paper's L/D at its best angle, 0.26 m/s
    ref = paper()["glider"]
    eff = ref["efficiency_0p26"]
    u_ref = ref["scaled_up"]["speed_m_s"]
    matched = {}
    if u_ref in speeds:
        d = added_drag_to_match(rows, u_ref, float(eff["rigid_alpha_deg"]), eff["rigid_max_eta"])
        if d >= 0:  # NaN (no converged rigid point there) fails too
            matched[u_ref] = d
    added = sorted(set(added) | set(matched.values()))
    sens = gain_with_added_drag(rows, added) if added else []
    scols = ["speed_m_s", "added_CD", "inflation_mL", "eta_max", "alpha_deg",
             "gain_best_percent", "bracketed", "eta_peak", "alpha_peak_deg", "gain_percent"]
    write_csv(out / "drag_sensitivity.csv", scols, [[r[k] for k in scols] for r in sens], comm)
    # the rigid (0 mL) glider is up-down symmetric: its lift must be antisymmetric in alpha
    rigid = {f["speed_m_s"]: {k: f[k] for k in ("CL_antisymmetry", "CL_antisymmetry_alpha_deg")}
             for f in fits if f["inflation_mL"] == 0 and "CL_antisymmetry" in f}
    write_json(out / "soft_wing_glider.json", {"rows": rows, "max_efficiency": top,
                                               "lift_fit": fits, "rigid_antisymmetry": rigid,
                                               "roll": roll_rows, "drag_sensitivity": sens,
                                               "added_CD_matching_paper_rigid": matched},
               comm)
    if comm.rank != 0:
        return
    lines = (_efficiency_table(top, rigid) + _lines_table(fits) + _polar_table(fits)
             + _drag_table(sens, speeds, added, matched, eff))
    unconverged = [r for r in rows if not r["converged"]]
    if unconverged:
        lines += [f"\nNot converged, so left out of the maxima and the lines above "
                  f"(`--retry` computes them again): {len(unconverged)}\n"]
        lines += [f"- {r['speed_m_s']:g} m/s, {r['inflation_mL']:g} mL, "
                  f"{r['alpha_deg']:+g} deg ("
                  + (f"{r['iterations']} pseudo steps)" if r["iterations"] >= 0
                     else "diverged)") for r in unconverged]
        sys.stderr.write(f"soft_wing_glider: {len(unconverged)} of the points done did not "
                         f"converge (listed in {out / 'max_efficiency.md'})\n")
    (out / "max_efficiency.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    for s in speeds:
        at = [r for r in rows if r["speed_m_s"] == s]
        plot_by_inflation(out / f"efficiency_U{s:g}.png", at, "eta", "CL/CD",
                          f"soft-wing glider, U = {s:g} m/s")
        plot_by_inflation(out / f"pitch_U{s:g}.png", at, "CM_pitch",
                          "CM pitch (nose-up +)", f"soft-wing glider, U = {s:g} m/s")
        plot_drag_polars(out / f"drag_polar_U{s:g}.png", at,
                         [f for f in fits if f["speed_m_s"] == s],
                         f"soft-wing glider, U = {s:g} m/s")
    if len(speeds) > 1:
        plot_by_speed(out / "efficiency_speeds.png", rows, "eta", "CL/CD",
                      "soft-wing glider: L/D at each speed")
    if fits:
        plot_lift_fit(out / "lift_fit.png", fits)
    if sens:
        plot_gain_with_added_drag(
            out / "gain_added_drag.png", sens, eff["gain_percent"], matched,
            f"rigid L/D at {eff['rigid_alpha_deg']} deg = paper's {eff['rigid_max_eta']}")
    if roll_rows:
        from fsi.plotting import plot_curves

        plot_curves(out / "roll.png", [r["delta_inflation_mL"] for r in roll_rows],
                    [{"y": [r["CM_roll"] for r in roll_rows], "ylabel": "CM roll"}],
                    "differential inflation +V right / -V left [mL]",
                    title="roll moment at alpha = 0")


def _pct(x: float) -> str:
    return "-" if x != x else f"{x:+.1f} %"


def _num(x: float, spec: str) -> str:
    return "-" if x != x else format(x, spec)


def _efficiency_table(top: list[dict], rigid: dict) -> list[str]:
    """The maxima and gains of ``max_efficiency``, and the rigid glider's antisymmetry."""
    lines = ["| U [m/s] | inflation [mL] | best L/D | at alpha [deg] | peak L/D (parabola) "
             "| at alpha [deg] | gain of peaks | gain at rigid's best alpha |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['speed_m_s']:g} | {r['inflation_mL']:g} | {r['eta_max']:.2f} | "
              f"{r['alpha_deg']:g} | "
              + (f"{r['eta_peak']:.2f} | {r['alpha_peak_deg']:.1f} | " if r["bracketed"]
                 else "not bracketed | - | ")
              + f"{_pct(r['gain_percent'])} | {_pct(r['gain_at_rigid_alpha_percent'])} |"
              for r in top]
    lines += [f"\n0 mL at {s:g} m/s: max |CL(a) + CL(-a)| = {100 * f['CL_antisymmetry']:.1f} "
              f"% of CL({f['CL_antisymmetry_alpha_deg']:g} deg)" for s, f in rigid.items()]
    return lines


def _lines_table(fits: list[dict]) -> list[str]:
    """The straight lines of ``fit_summary``."""
    lines = ["\nStraight lines through the converged angles (x_ac: aerodynamic centre aft "
             "of the moment reference point, in chords):\n",
             "| U [m/s] | inflation [mL] | points | dCL/dalpha [1/deg] | R^2 | zero-lift "
             "alpha [deg] | CM line at 0 deg | dCM/dalpha [1/deg] | x_ac [c] | mean CD |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    return lines + [f"| {f['speed_m_s']:g} | {f['inflation_mL']:g} | {f['points_converged']} | "
                    f"{f['CL_slope_per_deg']:.4f} | {f['CL_R2']:.4f} | "
                    f"{_num(f['alpha_L0_deg'], '+.2f')} | "
                    f"{f['CM_0']:+.4f} | {f['CM_slope_per_deg']:+.5f} | "
                    f"{_num(f['x_ac_aft_of_ref_c'], '+.3f')} | {f['CD_mean']:.4f} |"
                    for f in fits]


def _polar_table(fits: list[dict]) -> list[str]:
    """The parabolic drag polars of ``fit_summary`` (polars of three points or more)."""
    polars = [f for f in fits if "CD_k" in f]
    if not polars:
        return []
    lines = ["\nParabolic drag polars C_D = C_D,min + k (C_L - C_L,m)^2 through the "
             "converged points, and their maximum L/D (tangent from the origin):\n",
             "| U [m/s] | inflation [mL] | C_D,min | C_L,m | k | rms | max L/D of "
             "the polar | at C_L |", "|---|---|---|---|---|---|---|---|"]
    return lines + [f"| {f['speed_m_s']:g} | {f['inflation_mL']:g} | "
                    f"{_num(f['CD_min'], '.4f')} | {_num(f['CL_at_CD_min'], '+.3f')} | "
                    f"{f['CD_k']:.4f} | {f['CD_polar_rms']:.1e} | "
                    f"{_num(f['eta_max_polar'], '.2f')} | "
                    f"{_num(f['CL_at_eta_max_polar'], '.3f')} |" for f in polars]


def _drag_table(sens: list[dict], speeds: list[float], added: list[float], matched: dict,
                eff: dict) -> list[str]:
    """The gains of ``gain_with_added_drag``, one row per speed and Delta C_D."""
    if not sens:
        return []

    def cell(t):
        text = f"{_pct(t['gain_best_percent'])} at {t['alpha_deg']:g}"
        peaks = t["gain_percent"]
        return text if peaks != peaks else f"{text} ({_pct(peaks)})"

    infl = sorted({r["inflation_mL"] for r in sens} - {0.0})
    lines = ["\nGain with the same drag added to every point, L/D = C_L / (C_D + "
             "Delta C_D): the best point's L/D over the rigid's best (its angle), and "
             "in brackets the gain of the parabola peaks where both are bracketed "
             "(`drag_sensitivity.csv`):\n",
             "| U [m/s] | Delta C_D | rigid best L/D | "
             + " | ".join(f"{v:g} mL" for v in infl) + " |",
             "|---|---|---|" + "---|" * len(infl)]
    for u in speeds:
        for d in added:
            at = {r["inflation_mL"]: r for r in sens
                  if r["speed_m_s"] == u and r["added_CD"] == d}
            r0 = at.get(0.0)
            cells = [cell(at[v]) if v in at else "-" for v in infl]
            lines.append(f"| {u:g} | {d:.4f} | "
                         + (f"{r0['eta_max']:.2f} at {r0['alpha_deg']:g}" if r0 else "-")
                         + " | " + " | ".join(cells) + " |")
    return lines + [f"\nDelta C_D = {d:.4f} gives the rigid glider at {u:g} m/s the paper's "
                    f"L/D {eff['rigid_max_eta']} at {eff['rigid_alpha_deg']} deg (paper: "
                    f"{eff['gain_percent']:+.2f} % at 15 mL)" for u, d in matched.items()]


if __name__ == "__main__":
    sys.exit(main())
