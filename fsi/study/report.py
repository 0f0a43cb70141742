"""The study's report: ``report.md`` and a self-contained ``report.html`` (images inline).

Every number comes from a case record of the run (``DIR/cases/*/outcome.json``, and a glider
case's flat-plate friction lines in its ``glider_polar.json``) or from the paper's data file
(``fsi/data/paper.json``, with its source); nothing is typed in here. The report is a list of
blocks (heading, paragraph, table, figure, code) rendered twice, as Markdown and as HTML, so the
two always say the same. Figures go to ``DIR/figures/``.
"""

import base64
import html
import json
import math
import shutil
from pathlib import Path

import numpy as np

from fsi.study.pipeline import STATUSES, Outcome, _hms

# -- blocks and their two renderings -----------------------------------------------------------


def _md(blocks: list[tuple]) -> str:
    out = []
    for b in blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "code":
            out.append("```\n" + b[1] + "\n```")
        elif kind == "img":
            out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        elif kind == "table":
            header, rows = b[1], b[2]
            lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |"
                      for r in rows]
            out.append("\n".join(lines))
    return "\n\n".join(out) + "\n"


def _html(blocks: list[tuple], root: Path, title: str) -> str:
    body = []
    for b in blocks:
        kind = b[0]
        if kind == "h":
            body.append(f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>")
        elif kind == "p":
            body.append(f"<p>{html.escape(b[1])}</p>")
        elif kind == "code":
            body.append(f"<pre><code>{html.escape(b[1])}</code></pre>")
        elif kind == "img":
            data = base64.b64encode((root / b[1]).read_bytes()).decode()
            body.append(f'<figure><img src="data:image/png;base64,{data}" alt="'
                        f'{html.escape(b[2])}"><figcaption>{html.escape(b[2])}</figcaption>'
                        "</figure>")
        elif kind == "table":
            head = "".join(f"<th>{html.escape(str(c))}</th>" for c in b[1])
            rows = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r)
                           + "</tr>" for r in b[2])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
             "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
             "img{max-width:100%}figcaption{font-style:italic;font-size:90%}"
             "pre{background:#f4f4f4;padding:6px;overflow-x:auto}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body>{''.join(body)}</body></html>\n")


# -- helpers ------------------------------------------------------------------------------------


def _f(value, fmt: str = ".4f", unit: str = "") -> str:
    """A number for a table; "-" when missing or not finite."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{fmt}}{unit}"


def _diff(ours, ref, relative: bool = False) -> str:
    if ours is None or ref is None or not math.isfinite(ours):
        return "-"
    if relative:
        return f"{100 * (ours / ref - 1):+.1f} %"
    return f"{ours - ref:+.4f}"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)


def _status_line(outcomes: list[Outcome]) -> str:
    counts = {s: sum(o.status == s for o in outcomes) for s in STATUSES}
    return ", ".join(f"{n} {s}" for s, n in counts.items() if n)


FINISHED = ("done", "partial")
"""Statuses of a case that has results to show."""


def _stage(blocks: list, outcomes: list[Outcome], stage: str, title: str) -> list[Outcome]:
    """A section's heading, its failed and missing cases; returns its finished cases."""
    blocks.append(("h", 2, title))
    cases = [o for o in outcomes if o.stage == stage]
    if not cases:
        blocks.append(("p", f"Not run in this study (stage {stage} not selected)."))
    _failed(blocks, cases)
    return [o for o in cases if o.status in FINISHED]


def _failed(blocks: list, outcomes: list[Outcome]) -> None:
    """Failed cases with their reason, and the cases not run yet."""
    bad = [o for o in outcomes if o.status == "failed"]
    if bad:
        blocks.append(("table", ["case", "failed because"],
                       [[o.name, o.reason] for o in bad]))
    missing = [o.name for o in outcomes if o.status == "not run"]
    if missing:
        blocks.append(("p", "Not run yet: " + ", ".join(missing) + "."))


# -- sections -----------------------------------------------------------------------------------


def _solid_section(blocks, outcomes, paper, root: Path, figs: Path) -> None:
    from fsi.coupling.softwing import inflation_pressure_Pa, paper_fit_pressure_Pa

    done = _stage(blocks, outcomes, "solid", "1. Pressure-inflation calibration and deformed "
                  "profiles (paper Fig. 2, Table II, Fig. 3)")
    if not done:
        return
    o = done[0]
    wing = paper["soft_wing"]
    table = wing["inflation_table"]
    def record_at(p_Pa):  # the sweep's 15 mL point is the paper's rounded 8.80 kPa
        near = [r for r in o.summary["records"] if abs(r["pressure_Pa"] - p_Pa) < 100.0]
        return near[0] if near else None

    volumes = sorted(set(table["inflation_mL"]) | {15.0})
    rows = []
    for v in volumes:
        p_ours = inflation_pressure_Pa(v)
        fit = paper_fit_pressure_Pa(v)
        k = table["inflation_mL"].index(v) if v in table["inflation_mL"] else None
        r = record_at(p_ours)
        rows.append([f"{v:g}", _f(table["pressure_kPa"][k], ".2f") if k is not None else
                     "(fit)", _f(fit / 1e3, ".2f"), _f(p_ours / 1e3, ".2f"),
                     _f(1e3 * r["te_displacement_m"][1], ".2f") if r else "-",
                     _f(1e3 * r["max_camber_m"], ".2f") if r else "-",
                     _f(table["rms_error_mm"][k], ".3f") if k is not None else "-",
                     _f(table["max_error_mm"][k], ".3f") if k is not None else "-"])
    blocks.append(("table", ["inflation [mL]", "paper pressure [kPa]", "paper fit P(I) [kPa]",
                             "pressure used [kPa]", "our TE dy [mm]", "our max camber [mm]",
                             "paper RMS error vs experiment [mm]",
                             "paper max error [mm]"], rows))
    first = o.summary["records"][0]
    blocks.append(("p", f"Solid: {first['num_cells']} cells, {first['num_dofs']} DOFs, "
                   f"{_hms(o.wall_time_s)} for the sweep ({o.status}). The paper's profile "
                   "errors are against the experimental camber lines of Giordano et al. 2024, "
                   "which are not in this repository's data: our profiles cannot be scored the "
                   "same way, so the table gives our trailing-edge deflection and camber "
                   "instead. The fit does not pass through its own table points (its residual "
                   "is the difference of the second and third columns); we use the table where "
                   "it has a value and the fit between."))
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    iv = np.linspace(0, 120, 121)
    axes[0].plot(iv, [paper_fit_pressure_Pa(v) / 1e3 for v in iv], "-",
                 label=wing["pressure_fit"]["formula"] + " (paper)")
    axes[0].plot(table["inflation_mL"], table["pressure_kPa"], "ks",
                 label="paper Table II (used at its inflations)")
    axes[0].plot([15], [inflation_pressure_Pa(15) / 1e3], "o", color="C1",
                 label="15 mL from the fit")
    axes[0].set_xlabel("inflation [mL]")
    axes[0].set_ylabel("chamber pressure [kPa]")
    axes[0].legend(fontsize=8)
    pr = sorted(o.summary["records"], key=lambda r: r["pressure_Pa"])
    axes[1].plot([r["pressure_Pa"] / 1e3 for r in pr],
                 [-1e3 * r["te_displacement_m"][1] for r in pr], "o-",
                 label="TE deflection (down) [mm]")
    axes[1].plot([r["pressure_Pa"] / 1e3 for r in pr], [1e3 * r["max_camber_m"] for r in pr],
                 "s-", label="max camber [mm]")
    axes[1].set_xlabel("chamber pressure [kPa]")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    _save(fig, figs / "pressure_fit.png")
    blocks.append(("img", "figures/pressure_fit.png", "Pressure-inflation relation (paper "
                   "table and fit) and the section's response in this study"))
    src = root / "cases" / "solid" / "profile.png"
    if src.exists():
        shutil.copy(src, figs / "profiles.png")
        blocks.append(("img", "figures/profiles.png", "Deformed sections at the paper's "
                       "pressures (dotted: camber lines)"))
    blocks.append(("code", o.summary.get("command", "")))


def _wing_section(blocks, outcomes, paper, figs: Path) -> None:
    done = _stage(blocks, outcomes, "wing",
                  "2. Soft wing polars, one-way and two-way coupled (paper Fig. 4-5)")
    if not done:
        return
    cfd = paper["soft_wing"]["cfd"]
    blocks.append(("p", "The paper shows these polars as curves only, against water-tunnel "
                   "data that are not in this repository; it states its Fluent SST error "
                   f"against that experiment: {cfd['errors_vs_experiment']['Re_5.75e4']} at "
                   f"Re 5.75e4, {cfd['errors_vs_experiment']['Re_9.2e4']} at Re 9.2e4. "
                   "No difference to a paper number can be formed here; the table gives ours. "
                   "The paper's CFD is one-way (profiles from the pressure alone); two-way adds "
                   "the flow load on the silicone."))
    records = [(o, r) for o in done for r in o.summary["records"]]
    plt = _plt()
    for speed in sorted({float(o.name.split("_")[0][6:]) for o in done}):
        at = [r for o, r in records if o.name.startswith(f"wing/U{speed:.2f}")]
        if not at:
            continue
        rows = []
        for r in sorted(at, key=lambda r: (r["alpha_deg"], r["inflation_mL"])):
            one = r.get("one_way", {})
            # a coupling that did not converge has no two-way state to show (its solvers
            # went back to the window's start, or stopped at an unconverged iterate)
            two = r.get("two_way", {}) if r.get("converged") else {}
            rows.append([f"{r['alpha_deg']:g}", f"{r['inflation_mL']:g}",
                         _f(one.get("CL")), _f(two.get("CL")), _f(one.get("CD"), ".5f"),
                         _f(two.get("CD"), ".5f"), _f(_scale(one.get("te_dy_m")), ".2f"),
                         _f(_scale(two.get("te_dy_m")), ".2f"),
                         r.get("coupling_iterations") or "-",
                         "yes" if r.get("converged") else f"no {r.get('error') or ''}".strip()])
        blocks.append(("h", 3, f"U = {speed:.2f} m/s"))
        blocks.append(("table", ["alpha [deg]", "inflation [mL]", "CL one-way", "CL two-way",
                                 "CD one-way", "CD two-way", "TE dy one-way [mm]",
                                 "TE dy two-way [mm]", "coupling iterations", "converged"], rows))
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
        for k, v in enumerate(sorted({r["inflation_mL"] for r in at})):
            pts = sorted((r for r in at if r["inflation_mL"] == v and r.get("converged")),
                         key=lambda r: r["alpha_deg"])
            a = [r["alpha_deg"] for r in pts]
            for ax, key in zip(axes, ("CL", "CD", "CL_CD"), strict=True):
                ax.plot(a, [r["one_way"][key] for r in pts], "--o", color=f"C{k}", ms=3)
                ax.plot(a, [r["two_way"][key] for r in pts], "-s", color=f"C{k}", ms=3,
                        label=f"{v:g} mL")
        for ax, label in zip(axes, ("CL", "CD", "CL/CD"), strict=True):
            ax.set_xlabel("alpha [deg]")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"soft wing, U = {speed:.2f} m/s: one-way (dashed), two-way (solid)",
                     fontsize=9)
        name = f"wing_polar_U{speed:.2f}.png"
        _save(fig, figs / name)
        blocks.append(("img", f"figures/{name}", f"Soft wing polars at {speed:.2f} m/s"))
    # coupling residual histories
    fig, ax = plt.subplots(figsize=(6, 4))
    volumes = sorted({r["inflation_mL"] for _, r in records})
    for _, r in records:
        if r.get("residuals"):
            k = volumes.index(r["inflation_mL"])
            ax.semilogy(range(1, len(r["residuals"]) + 1), r["residuals"], "-o", ms=2,
                        color=f"C{k}", alpha=0.7)
    for k, v in enumerate(volumes):
        ax.plot([], [], color=f"C{k}", label=f"{v:g} mL")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel("coupling iteration")
    ax.set_ylabel("|r| / |x~|")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("two-way coupling residuals, every wing point", fontsize=9)
    _save(fig, figs / "coupling_residuals.png")
    its = [r["coupling_iterations"] for _, r in records if r.get("converged")]
    if its:
        blocks.append(("p", f"Coupling iterations per converged point: median "
                       f"{np.median(its):g}, max {max(its)} over {len(its)} points "
                       "(accelerator IQN-ILS)."))
    blocks.append(("img", "figures/coupling_residuals.png", "Coupling residual histories"))
    blocks.append(("code", done[0].summary.get("command", "")))


def _scale(v, s=1e3):
    return None if v is None else s * v


def _friction_lines(root: Path, o: Outcome) -> dict | None:
    """The flat-plate friction lines a glider case's polar wrote (its glider_polar.json)."""
    path = root / "cases" / o.name / "glider_polar.json"
    if not path.exists():
        return None
    return json.loads(path.read_text()).get("friction_lines")


def _glider_section(blocks, outcomes, paper, root: Path, figs: Path) -> None:
    from fsi.glider.polar import fit_summary

    gl = _stage(blocks, outcomes, "glider", "3. Rigid glider validation (paper Fig. 7)")
    if not gl:
        return
    g = paper["glider"]
    exp_cd = g["validation_numbers"]["experimental_mean_CD"]
    paper_cd = exp_cd + g["validation_numbers"]["paper_cfd_mean_CD_overestimate"]
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    rows, shear_rows = [], []
    polars = {}
    for o in gl:
        speed = float(o.name.split("U")[1])
        ok = [r for r in o.summary["rows"] if r["converged"]]
        polars[speed] = {r["alpha_deg"]: r for r in ok}
        for ax, key in zip(axes, ("CL", "CD", "CM_pitch"), strict=True):
            ax.plot([r["alpha_deg"] for r in ok], [r[key] for r in ok], "o-",
                    label=f"{speed:.2f} m/s")
        fit = fit_summary(o.summary["rows"])
        top = fit.get("CL_antisymmetry_alpha_deg")
        anti_rel = fit.get("CL_antisymmetry")
        cl0 = polars[speed].get(0.0, {}).get("CL")
        lines = _friction_lines(root, o)
        u = f"{speed:.2f}"  # the speed column
        shear0 = polars[speed].get(0.0, {}).get("CD_viscous")
        if lines and shear0 is not None:
            shear_rows.append([u, "wall-shear part of CD(0)",
                               f"{lines['CD_friction_laminar']:.4f} / "
                               f"{lines['CD_friction_turbulent']:.4f} (flat-plate laminar / "
                               "turbulent)", _f(shear0),
                               f"x{shear0 / lines['CD_friction_turbulent']:.2f} turbulent"])
        rows += [
            [u, "converged angles", f"{len(o.summary['rows'])}",
             f"{fit['points_converged']}", "-"],
            [u, "CL(0)", "0", _f(cl0), _diff(cl0, 0.0)],
            [u, f"max |CL(a) + CL(-a)| / |CL({top:g})|" if top else "antisymmetry",
             "< 2 %", _f(None if anti_rel is None else 100 * anti_rel, ".2f", " %"), "-"],
            [u, "R^2 of CL(alpha)", "> 0.99", _f(fit.get("CL_R2"), ".5f"), "-"],
            [u, "mean CD", f"{exp_cd} (experiment; paper CFD ~{paper_cd:.3f})",
             _f(fit.get("CD_mean")), _diff(fit.get("CD_mean"), exp_cd)],
            [u, "max L/D (alpha)", "-",
             f"{_f(fit.get('eta_max'), '.2f')} ({_f(fit.get('eta_max_alpha_deg'), 'g')})", "-"],
        ]
    for ax, label in zip(axes, ("CL", "CD", "CM pitch (nose-up +)"), strict=True):
        ax.set_xlabel("alpha [deg]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].axhline(exp_cd, color="k", ls=":", label="experiment, mean")
    axes[1].axhline(paper_cd, color="grey", ls="--", label="paper CFD, mean")
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=7)
    _save(fig, figs / "glider_validation.png")
    if len(polars) == 2:
        (s1, p1), (s2, p2) = sorted(polars.items(), reverse=True)
        common = [a for a in p1 if a in p2 and a != 0]
        if common:
            d = max(max(abs(p2[a][k] / p1[a][k] - 1) for k in ("CL", "CD")) for a in common)
            rows.append([f"{s1:g} vs {s2:g}", "Reynolds similarity: max relative CL, CD "
                         "difference", "< 3 %", _f(100 * d, ".2f", " %"), "-"])
    blocks.append(("table", ["U [m/s]", "quantity", "target / paper", "ours", "difference"],
                   rows + shear_rows))
    means = [o.summary["fit"]["CD_mean"] for o in gl if "CD_mean" in o.summary["fit"]]
    over = g["validation_numbers"]["paper_cfd_mean_CD_overestimate"]
    verdict = ""
    if means:
        worst = max(abs(m - exp_cd) for m in means)
        verdict = (f" Our mean CD is off the experiment by up to {worst:.4f}: "
                   + ("closer than" if worst < over else "not closer than")
                   + f" the paper's CFD ({over}).")
    blocks.append(("p", f"Paper: {g['validation_result']}.{verdict} Our wall treatment and "
                   "mesh (README, glider section) set the drag. The flat-plate lines are the "
                   "skin friction of the glider's wetted area (OpenCASCADE faces) with each "
                   "part's length (hull, chord): laminar Blasius 1.328/sqrt(Re), fully "
                   "turbulent ITTC-1957 0.075/(log10 Re - 2)^2; they bracket the wall shear of "
                   "a flow laminar or turbulent from the leading edges, without form factor."))
    blocks.append(("img", "figures/glider_validation.png", "Rigid glider polars"))
    blocks.append(("code", gl[0].summary.get("command", "")))


def _soft_section(blocks, outcomes, paper, figs: Path) -> None:
    from fsi.glider.softwing import (
        added_drag_to_match,
        gain_with_added_drag,
        max_efficiency,
        plot_by_inflation,
    )

    soft = _stage(blocks, outcomes, "soft", "4. Soft-wing glider: efficiency and pitch "
                  "(paper Fig. 9, Fig. 8 left)")
    rows = [r for o in soft for r in o.summary["rows"]]
    if not rows:
        return
    speed = rows[0]["speed_m_s"]
    eff = paper["glider"]["efficiency_0p26"]
    top = {r["inflation_mL"]: r for r in max_efficiency(rows)}
    table = []
    paper_rows = {0.0: (eff["rigid_max_eta"], eff["rigid_alpha_deg"], None),
                  15.0: (eff["soft_15mL_max_eta"], eff["soft_15mL_alpha_deg"],
                         eff["gain_percent"])}
    for v in sorted({r["inflation_mL"] for r in rows}):
        t = top.get(v)
        p = paper_rows.get(v)
        peak = (f"{t['eta_peak']:.2f} at {t['alpha_peak_deg']:.1f}" if t and t["bracketed"]
                else "not bracketed" if t else "-")
        table.append([f"{v:g}", _f(t and t["eta_max"], ".2f"), _f(t and t["alpha_deg"], "g"),
                      peak, _f(t and t["gain_percent"], "+.1f", " %"),
                      _f(t and t["gain_at_rigid_alpha_percent"], "+.1f", " %"),
                      _f(p[0], ".2f") if p else "-", _f(p[1], "g") if p else "-",
                      _f(p[2], "+.2f", " %") if p and p[2] is not None else "-",
                      _diff(t and t["eta_max"], p[0], relative=True) if p and t else "-"])
    blocks.append(("table", ["inflation [mL]", "our best L/D", "at alpha [deg]",
                             "peak L/D (parabola) at alpha [deg]", "gain of peaks over rigid",
                             "gain at rigid's best alpha", "paper max L/D",
                             "paper alpha [deg]", "paper gain", "our best vs paper max"],
                   table))
    rigid = top.get(0.0)
    gains = [t for t in top.values() if t["inflation_mL"] != 0 and
             math.isfinite(t["gain_percent"])]
    if gains:
        best = max(gains, key=lambda t: t["gain_percent"])
        text = (f"Best inflation here: {best['inflation_mL']:g} mL, peak L/D "
                f"{best['eta_peak']:.2f} at {best['alpha_peak_deg']:.1f} deg, "
                f"{best['gain_percent']:+.1f} % over the rigid wing's peak "
                f"{rigid['eta_peak']:.2f} at {rigid['alpha_peak_deg']:.1f} deg")
    else:
        text = ("The gain of maximum efficiencies is not measured: "
                + ("the rigid (0 mL) polar has no converged point" if rigid is None else
                   "the rigid polar's best point (" f"{rigid['eta_max']:.2f} at "
                   f"{rigid['alpha_deg']:g} deg) is not bracketed by converged neighbours"
                   if not rigid["bracketed"] else
                   "no inflated polar has a maximum bracketed by converged neighbours")
                + ", and a best point at the end of the converged range is only a lower bound "
                "of the maximum")
    blocks.append(("p", text + f". The paper finds {eff['gain_percent']} % for 15 mL "
                   f"({eff['soft_15mL_max_eta']} at {eff['soft_15mL_alpha_deg']} deg against "
                   f"{eff['rigid_max_eta']} at {eff['rigid_alpha_deg']} deg). The gain at the "
                   "rigid polar's best angle compares the two wings at one angle of attack."))
    # would the paper's higher drag explain its larger gain? The same Delta C_D on every point
    d = added_drag_to_match(rows, speed, float(eff["rigid_alpha_deg"]), eff["rigid_max_eta"])
    if speed == paper["glider"]["scaled_up"]["speed_m_s"] and d >= 0:
        shifted = {t["inflation_mL"]: t for t in gain_with_added_drag(rows, [d])}
        cells = [f"{v:g} mL {t['gain_best_percent']:+.1f} % (best point at "
                 f"{t['alpha_deg']:g} deg)" for v, t in sorted(shifted.items()) if v != 0]
        blocks.append(("p", f"With C_D raised by {d:.4f} at every point, the rigid glider's "
                       f"L/D at {eff['rigid_alpha_deg']} deg is the paper's "
                       f"{eff['rigid_max_eta']}; its best point is then "
                       f"{shifted[0.0]['eta_max']:.2f} at {shifted[0.0]['alpha_deg']:g} deg, "
                       "and the best points' gains over it are " + ", ".join(cells)
                       + " (demos/soft_wing_glider.py writes the same for a range of Delta "
                       "C_D: drag_sensitivity.csv)."))
    plot_by_inflation(figs / "soft_efficiency.png", rows, "eta", "CL/CD",
                      f"soft-wing glider, U = {speed:.2f} m/s")
    plot_by_inflation(figs / "soft_pitch.png", rows, "CM_pitch", "CM pitch (nose-up +)",
                      f"soft-wing glider, U = {speed:.2f} m/s")
    blocks.append(("img", "figures/soft_efficiency.png", "Soft-wing glider efficiency"))
    slopes = []
    for v in sorted({r["inflation_mL"] for r in rows}):
        pts = [r for r in rows if r["inflation_mL"] == v and r["converged"]]
        if len(pts) >= 2:
            s = np.polyfit([r["alpha_deg"] for r in pts], [r["CM_pitch"] for r in pts], 1)[0]
            slopes.append([f"{v:g}", _f(s, "+.5f"), "unstable (nose-up grows with alpha)"
                           if s > 0 else "stable"])
    if slopes:
        blocks.append(("table", ["inflation [mL]", "dCM_pitch/dalpha [1/deg] (fit)",
                                 "static stability (our sign: nose-up +)"], slopes))
    blocks.append(("p", "Paper: " + paper["glider"]["observations"][3] + "."))
    blocks.append(("img", "figures/soft_pitch.png", "Soft-wing glider pitching moment"))
    blocks.append(("code", soft[0].summary.get("command", "")))


def _roll_section(blocks, outcomes, paper, figs: Path) -> None:
    roll = _stage(blocks, outcomes, "roll",
                  "5. Roll moment from differential inflation (paper Fig. 8 right)")
    ok = sorted((o.summary for o in roll), key=lambda r: r["delta_inflation_mL"])
    if not ok:
        return
    blocks.append(("table", ["+V right / -V left [mL]", "CM_roll", "CL", "CD", "converged",
                             "DOFs"],
                   [[f"{r['delta_inflation_mL']:g}", _f(r["CM_roll"], "+.5f"), _f(r["CL"]),
                     _f(r["CD"]), "yes" if r["converged"] else "no", r["num_dofs"]]
                    for r in ok]))
    blocks.append(("p", "The paper plots the roll moment without giving numbers; ours is "
                   "the moment about the hull axis over q S b."))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    done = [r for r in ok if r["converged"]]
    ax.plot([0] + [r["delta_inflation_mL"] for r in done], [0] + [r["CM_roll"] for r in done],
            "o-")
    ax.set_xlabel("differential inflation +V right / -V left [mL]")
    ax.set_ylabel("CM roll")
    ax.grid(alpha=0.3)
    ax.set_title("roll moment at alpha = 0 (0 mL: zero by symmetry)", fontsize=9)
    _save(fig, figs / "roll.png")
    blocks.append(("img", "figures/roll.png", "Roll moment"))
    blocks.append(("code", roll[0].summary.get("command", "")))


def write_report(out: str | Path, outcomes: list[Outcome], study, command: str,
                 total_s: float, report_only: bool = False) -> list[Path]:
    """Write DIR/report.md and DIR/report.html (call on rank 0); return their paths.

    ``report_only``: the run computed nothing (``--report-only``); the report says so.
    """
    from fsi.solid.study import paper_data

    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    paper = paper_data()
    blocks = [("h", 1, "The paper study: soft morphing wings for underwater gliders"),
              ("p", "Every number below comes from this run's case records (cases/*/"
               "outcome.json); the paper's numbers come from fsi/data/paper.json: "
               + paper["_about"]),
              ("code", command),
              *([("p", "Written from the records alone (--report-only): the same command "
                  "without --report-only, under mpiexec -n 2 for the coarse preset, computes "
                  "the cases; each section shows the command of its own stage.")]
                if report_only else []),
              ("p", f"Preset {study.preset}; {len(outcomes)} cases ({_status_line(outcomes)}); "
               f"{sum(o.cached for o in outcomes)} taken from earlier runs; this run "
               f"{_hms(total_s)}, the cases' own wall times add up to "
               f"{_hms(sum(_compute_time(o) for o in outcomes))} (a polar case interrupted and "
               "resumed counts the wall times of all its points). The resolved study is "
               "case.toml.")]
    _solid_section(blocks, outcomes, paper, out, figs)
    _wing_section(blocks, outcomes, paper, figs)
    _glider_section(blocks, outcomes, paper, out, figs)
    _soft_section(blocks, outcomes, paper, figs)
    _roll_section(blocks, outcomes, paper, figs)
    blocks.append(("h", 2, "Cases"))
    blocks.append(("table", ["case", "status", "wall time", "DOFs", "cells", "note"],
                   [[o.name, o.status + (" (cached)" if o.cached else ""), _hms(_compute_time(o)),
                     _size(o.summary, "num_dofs"), _size(o.summary, "num_cells"),
                     o.reason or _unconverged(o.summary)] for o in outcomes]))
    (out / "report.md").write_text(_md(blocks))
    (out / "report.html").write_text(_html(blocks, out, "fsi paper study"))
    return [out / "report.md", out / "report.html"]


def _compute_time(o: Outcome) -> float:
    """Wall time of a case [s]: that of the run that finished it, or more if larger.

    A polar that resumed after an interruption counts the sum of its points' own wall times
    (each angle's mesh and solves).
    """
    rows = o.summary.get("rows") or []
    points = sum(r.get("wall_time_s", 0.0) for r in rows if isinstance(r, dict))
    return max(o.wall_time_s, points)


def _unconverged(summary: dict) -> str:
    """The points of a partial case that did not converge, with the first error."""
    rows = summary.get("rows") or summary.get("records") or []
    if not rows:  # a one-point case (a roll point)
        return "" if summary.get("converged", True) else "not converged"
    bad = [r for r in rows if isinstance(r, dict) and not r.get("converged", True)]
    if not bad:
        return ""
    # a wing case's records run over inflations at one angle; polar rows over angles
    names = [f"{r['inflation_mL']:g} mL" if summary.get("records") else
             f"{r['alpha_deg']:g} deg" for r in bad]
    error = next((r["error"] for r in bad if r.get("error")), "")
    return "not converged: " + ", ".join(names) + (f" ({error})" if error else "")


def _size(summary: dict, key: str) -> str:
    """DOFs or cells of a case: its own, or the largest of its rows/records."""
    if key in summary:
        return str(summary[key])
    rows = summary.get("rows") or summary.get("records") or []
    vals = [r[key] for r in rows if isinstance(r, dict) and r.get(key)]
    return str(max(vals)) if vals else "-"
