"""The glider with soft wings: deformed sections from the solid, efficiency and roll studies.

As in the paper, the scaled-up laboratory glider (hull 0.409 m, span 0.714 m) carries the soft
wing (NACA 0016, chord 0.230 m, incidence 0) in place of its rigid one; each inflation's section
is the solid's deformed profile under the chamber pressure alone (one-way: the flow load on the
wing is not fed back here; ``fsi couple`` measures that it takes back 2-22 % of the trailing-edge
deflection on the 2D section). A negative inflation fills the other chamber: by the section's
symmetry its profile is the mirror image (z -> -z) of the positive one, so differential
inflation (+V on the right wing, -V on the left) needs one solid solve per |V|.
"""

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fsi.errors import ConvergenceError, ParameterError
from fsi.geometry.naca import Profile
from fsi.glider.geometry import GliderGeometry
from fsi.results import read_json, write_json

log = logging.getLogger("fsi.glider")

SOFT_SCALE = 0.409 / 0.213
"""The paper's scale-up of the laboratory glider for the soft-wing study."""
SOFT_CHORD_M = 0.230
INFLATION_LIMIT_ML = 120.0


def soft_glider() -> GliderGeometry:
    """The soft-wing glider at the laboratory size (``scaled(SOFT_SCALE)`` gives the paper's).

    The rigid glider with the soft wing's chord (0.230 m after scaling) and NACA 0016.
    """
    return GliderGeometry(chord_m=SOFT_CHORD_M / SOFT_SCALE, wing_section="naca0016")


def check_inflation(volume_mL: float, name: str = "inflation_mL") -> None:
    """Refuse an inflation outside [-120, 120] mL (negative: the pressure-side chamber)."""
    if not -INFLATION_LIMIT_ML <= volume_mL <= INFLATION_LIMIT_ML:
        raise ParameterError(name, volume_mL,
                             f"[{-INFLATION_LIMIT_ML:g}, {INFLATION_LIMIT_ML:g}] mL")


SECTION_DECIMALS = 9
"""Deformed sections are rounded to this many decimals of a metre (1 nm on a 0.23 m chord)
before they are cached and meshed. The same section from 1 and 2 ranks of the solid differs
by about 6e-15 m, and on the coarse soft glider (15 mL, 4 deg) that gave meshes 144 cells
apart and C_L 0.1917 against 0.1861."""


def deformed_section(volume_mL: float, mesh: str = "coarse", cache: Path | None = None,
                     comm=MPI.COMM_WORLD) -> Profile:
    """The soft wing's outer profile [m] at an inflation (chamber pressure alone).

    Profiles are cached as JSON in ``cache`` (one file per |V| and solid mesh), read by rank 0
    (:func:`~fsi.results.read_json`: the solid solve on a miss is collective).
    """
    check_inflation(volume_mL)
    v = abs(volume_mL)
    path = None if cache is None else Path(cache) / f"section_{v:05.1f}mL_{mesh}.json"
    data = None if path is None else read_json(path, comm)
    if data is None:
        from fsi.coupling.softwing import inflation_pressure_Pa
        from fsi.solid.wing import SoftWingSolid, WingSolidOptions

        wing = SoftWingSolid(options=WingSolidOptions(mesh=mesh), comm=comm)
        pressure = inflation_pressure_Pa(v)
        if pressure > 0:
            report = wing.inflate(pressure)
            if not report.converged:
                raise ConvergenceError(f"soft wing at {v:g} mL ({pressure:g} Pa): the solid "
                                       f"stopped at {report.steps[-1]}")
        prof = wing.deformed_profile()
        # rounded: the solid's last digits depend on the number of ranks, and gmsh meshes
        # the glider differently for coordinates 1e-15 m apart
        data = {"inflation_mL": v, "pressure_Pa": pressure, "solid_mesh": mesh,
                "upper_m": np.round(prof["upper"], SECTION_DECIMALS).tolist(),
                "lower_m": np.round(prof["lower"], SECTION_DECIMALS).tolist()}
        if path is not None:
            write_json(path, data, comm)
        log.info("soft wing %g mL (%.1f kPa): TE at (%.4f, %+.4f) m", v, pressure / 1e3,
                 *np.asarray(data["upper_m"])[-1])
    upper, lower = np.asarray(data["upper_m"]), np.asarray(data["lower_m"])
    if volume_mL < 0:  # the other chamber: mirror image
        upper, lower = lower * [1, -1], upper * [1, -1]
    return Profile(upper, lower, closed_te=True)




@dataclass
class SoftGliderRun:
    """How the soft-wing glider is computed (shared by its polars and roll points).

    Attributes:
        preset: glider mesh preset (tiny|coarse|default|fine|xfine).
        model: "sst" or "laminar".
        cfl_max: pseudo-time CFL cap (see GliderCase).
        max_iterations: pseudo time steps per angle.
        solid_mesh: solid mesh preset of the deformed sections (coarse|default|fine).
        out_of_core: the flow's LU factors on disk (see GliderCase).
        linear_solver: "lu" or "ilu" (see GliderCase).
    """

    preset: str = "coarse"
    model: str = "sst"
    cfl_max: float = 100.0
    max_iterations: int = 200
    solid_mesh: str = "coarse"
    out_of_core: bool = False
    linear_solver: str = "lu"

    def case(self, speed_m_s: float, **kw):
        """The GliderCase of the scaled-up soft glider at a speed."""
        from fsi.glider.flow import GliderCase

        return GliderCase(speed_m_s=speed_m_s, scale=SOFT_SCALE, preset=self.preset,
                          model=self.model, cfl_max=self.cfl_max,
                          max_iterations=self.max_iterations, out_of_core=self.out_of_core,
                          linear_solver=self.linear_solver, **kw)


EFFICIENCY_KEYS = ("alpha_deg", "CL", "CD", "CM_pitch", "eta", "converged", "iterations",
                   "wall_time_s", "num_dofs", "num_cells")


def soft_polar(run: SoftGliderRun, speed_m_s: float, volume_mL: float, aoa_deg: list[float],
               out: Path, sections: Path, comm=MPI.COMM_WORLD, force: bool = False,
               retry: bool = False, compute: bool = True) -> list[dict]:
    """The resumable polar of the soft glider at one speed and inflation (both wings alike).

    ``force`` recomputes every angle, ``retry`` those cached as not converged,
    ``compute=False`` only collects the cached ones (:func:`fsi.glider.polar.run_glider_polar`).

    Returns rows with ``speed_m_s``, ``inflation_mL`` and EFFICIENCY_KEYS.
    """
    from fsi.glider.polar import run_glider_polar

    if volume_mL < 0:
        raise ParameterError("inflation_mL", volume_mL, "[0, 120] mL (roll: differential)")
    if not compute and not comm.bcast(Path(out, "points").is_dir() if comm.rank == 0 else None):
        return []  # nothing cached, so no need for the section (a solid solve on a miss)
    section = deformed_section(volume_mL, run.solid_mesh, cache=sections, comm=comm)
    result = run_glider_polar(run.case(speed_m_s, aoa_deg=list(aoa_deg)), out, soft_glider(),
                              sections=(section, section), comm=comm, fields=False,
                              force=force, retry=retry, compute=compute)
    return [{"speed_m_s": speed_m_s, "inflation_mL": volume_mL,
             **{k: r[k] for k in EFFICIENCY_KEYS}} for r in result]


def roll_point(run: SoftGliderRun, speed_m_s: float, volume_mL: float, sections: Path,
               comm=MPI.COMM_WORLD, cache: Path | None = None, force: bool = False,
               retry: bool = False, compute: bool = True) -> dict | None:
    """Roll moment at alpha 0 with +V on the right wing and -V on the left (full model).

    With ``cache`` (a directory) the point is kept in ``cache/roll_<V>mL.json`` with the hash
    of its inputs and reused as a polar's points are (:func:`fsi.glider.polar.run_glider_polar`:
    ``force``, ``retry``; ``compute=False`` returns the cached point or None).
    """
    from fsi.glider.flow import GliderFlow
    from fsi.glider.geometry import GliderDomain, GliderModel, mesh_preset
    from fsi.glider.polar import CONVERGED_KEY, case_hash, load_point

    path = None if cache is None else Path(cache) / f"roll_{volume_mL:05.1f}mL.json"
    if not compute and (path is None or not comm.bcast(path.exists() if comm.rank == 0
                                                       else None)):
        return None  # nothing cached: no need for the sections either
    right = deformed_section(volume_mL, run.solid_mesh, cache=sections, comm=comm)
    left = deformed_section(-volume_mL, run.solid_mesh, cache=sections, comm=comm)
    glider = soft_glider().scaled(SOFT_SCALE)
    case = run.case(speed_m_s, aoa_deg=[0.0], half=False)
    inputs = (glider, GliderDomain(), mesh_preset(case.preset), case, (right, left))
    digest, key = case_hash(*inputs), case_hash(*inputs, CONVERGED_KEY)
    cached = None if path is None or force else load_point(path, digest, comm, retry, key)
    if cached is not None:
        log.info("roll +-%g mL: %s before (%s)", volume_mL,
                 "done" if cached["row"]["converged"] else "not converged", path.name)
        return cached["row"]
    if not compute:
        return None
    log.info("roll +-%g mL: +%g mL on the right wing, -%g mL on the left, alpha 0, full model",
             volume_mL, volume_mL, volume_mL)
    flow = GliderFlow(GliderModel(glider, 0.0, sections=(right, left), half=False), case, comm)
    row = flow.solve_with_restarts()
    flow.destroy()
    row = {"delta_inflation_mL": volume_mL, **{k: row[k] for k in ROLL_KEYS}}
    log.info("roll +-%g mL: CM_roll %+.5f, CL %+.4f (right wing %+.4f, left %+.4f), CD %.4f "
             "(%s, %d steps, %.0f s)", volume_mL, row["CM_roll"], row["CL"],
             row["CL_wing_right"], row["CL_wing_left"], row["CD"],
             "converged" if row["converged"] else "NOT converged", row["iterations"],
             row["wall_time_s"])
    if path is not None:
        write_json(path, {"hash": digest, "key": key, "row": row}, comm)
    return row


# a roll row: the totals, then where they come from (each wing's and the hull's lift and drag,
# pressure and viscous drag, the wings' separated fractions), then the solve
ROLL_KEYS = ("CM_roll", "CL", "CD", "CL_wing_right", "CL_wing_left", "CL_hull",
             "CD_wing_right", "CD_wing_left", "CD_hull", "CD_pressure", "CD_viscous",
             "wing_reversed_upper", "wing_reversed_lower", "converged", "iterations",
             "wall_time_s", "num_dofs", "num_cells")


def _peak(points: list[dict], all_angles: list[float]) -> dict:
    """The maximum L/D of one polar's converged ``points``.

    ``eta_max`` and ``alpha_deg`` of the best point. It is ``bracketed`` when the angles just
    below and above it in ``all_angles`` (the angles run, converged or not) converged with a
    lower L/D; then the vertex of the parabola through the three is the peak (``eta_peak``,
    ``alpha_peak_deg``). Otherwise the best point is only a lower bound of the maximum (NaN
    peak).
    """
    best = max(points, key=lambda r: r["eta"])
    peak = {"eta_max": best["eta"], "alpha_deg": best["alpha_deg"], "bracketed": False,
            "eta_peak": float("nan"), "alpha_peak_deg": float("nan")}
    i = all_angles.index(best["alpha_deg"])
    at = {r["alpha_deg"]: r for r in points}
    if 0 < i < len(all_angles) - 1:
        lo, hi = at.get(all_angles[i - 1]), at.get(all_angles[i + 1])
        if lo and hi and lo["eta"] < best["eta"] > hi["eta"]:
            a = [lo["alpha_deg"], best["alpha_deg"], hi["alpha_deg"]]
            c2, c1, c0 = np.polyfit(a, [lo["eta"], best["eta"], hi["eta"]], 2)
            alpha = -c1 / (2 * c2)
            peak.update(bracketed=True, eta_peak=float(c0 + c1 * alpha + c2 * alpha**2),
                        alpha_peak_deg=float(alpha))
    return peak


def max_efficiency(rows: list[dict]) -> list[dict]:
    """Maximum L/D of each speed and inflation, and its gain over the rigid (0 mL) wing.

    Per polar: the keys of :func:`_peak`, and the gains over 0 mL at the same speed, in
    percent:

    * ``gain_percent``: the ratio of the peaks, as the paper's 6.98 / 6.36 compares maxima at
      different angles; NaN unless both maxima are bracketed (a maximum at the end of the
      converged range, or next to a point that did not converge, is not a maximum).
    * ``gain_at_rigid_alpha_percent``: L/D at the angle of the rigid polar's best point
      against the rigid L/D there; NaN if either point did not converge there.
    """
    out = []
    nan = float("nan")
    for speed in sorted({r["speed_m_s"] for r in rows}):
        polars = {}  # inflation -> (peak, converged rows by angle)
        for v in sorted({r["inflation_mL"] for r in rows if r["speed_m_s"] == speed}):
            run = sorted((r for r in rows if r["speed_m_s"] == speed
                          and r["inflation_mL"] == v), key=lambda r: r["alpha_deg"])
            ok = [r for r in run if r["converged"]]
            if ok:
                polars[v] = (_peak(ok, [r["alpha_deg"] for r in run]),
                             {r["alpha_deg"]: r for r in ok})
        rigid = polars.get(0.0, (None,))[0]
        for v, (peak, ok) in polars.items():
            gain = gain_at = nan
            if rigid is not None:
                if peak["bracketed"] and rigid["bracketed"] and rigid["eta_peak"] > 0:
                    gain = 100 * (peak["eta_peak"] / rigid["eta_peak"] - 1)
                same = ok.get(rigid["alpha_deg"])
                if same is not None and rigid["eta_max"] > 0:
                    gain_at = 100 * (same["eta"] / rigid["eta_max"] - 1)
            out.append({"speed_m_s": speed, "inflation_mL": v, **peak, "gain_percent": gain,
                        "gain_at_rigid_alpha_percent": gain_at})
    return out


ADDED_DRAG = (0.0, 0.005, 0.010, 0.015, 0.020, 0.030)
"""Uniform drag increments Delta C_D of :func:`gain_with_added_drag` (the demo's default)."""


def gain_with_added_drag(rows: list[dict], added_CD) -> list[dict]:
    """The gain of maximum L/D when every point's drag is higher by the same Delta C_D.

    Each converged point's efficiency becomes

        eta(alpha; Delta C_D) = C_L(alpha) / (C_D(alpha) + Delta C_D),

    a drag error that depends on neither the angle nor the inflation (a friction or pressure
    drag read too high everywhere, as the paper's was by 0.015 on average on the validation
    glider), and the maxima and gains are those of :func:`max_efficiency` with it. Per speed,
    Delta C_D and inflation: its keys (``added_CD`` too), and ``gain_best_percent``, the ratio
    of the best points' L/D to the rigid's, which exists also where a best point sits at the
    end of the range (as the rigid's does once the drag is high): that point only bounds its
    maximum from below, so with the inflated maximum inside the range and the rigid's at the
    end the true gain is at most ``gain_best_percent``.
    """
    out = []
    for d in added_CD:
        shifted = [{**r, "eta": r["CL"] / (r["CD"] + d)} for r in rows]
        top = max_efficiency(shifted)
        rigid = {t["speed_m_s"]: t["eta_max"] for t in top if t["inflation_mL"] == 0}
        for t in top:
            eta0 = rigid.get(t["speed_m_s"], float("nan"))
            out.append({"added_CD": float(d), **t, "gain_best_percent":
                        100 * (t["eta_max"] / eta0 - 1) if eta0 > 0 else float("nan")})
    return out


def added_drag_to_match(rows: list[dict], speed_m_s: float, alpha_deg: float,
                        eta: float) -> float:
    """The Delta C_D that gives the rigid (0 mL) glider the L/D ``eta`` at ``alpha_deg``.

    C_L / eta - C_D of that speed's converged rigid point there; NaN if there is none.
    """
    for r in rows:
        if (r["speed_m_s"] == speed_m_s and r["inflation_mL"] == 0 and r["converged"]
                and r["alpha_deg"] == alpha_deg):
            return r["CL"] / eta - r["CD"]
    return float("nan")


def _curves_by_inflation(ax, rows: list[dict], key: str) -> None:
    for v in sorted({r["inflation_mL"] for r in rows}):
        pts = sorted((r for r in rows if r["inflation_mL"] == v and r["converged"]),
                     key=lambda r: r["alpha_deg"])
        ax.plot([r["alpha_deg"] for r in pts], [r[key] for r in pts], "o-", ms=4,
                label=f"{v:g} mL")
    ax.set_xlabel("alpha [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_by_inflation(path, rows: list[dict], key: str, ylabel: str, title: str) -> None:
    """One curve per inflation of ``key`` against alpha (rank 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    _curves_by_inflation(ax, rows, key)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_by_speed(path, rows: list[dict], key: str, ylabel: str, title: str) -> None:
    """One panel per speed (shared axes), one curve per inflation of ``key`` (rank 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = sorted({r["speed_m_s"] for r in rows})
    fig, axes = plt.subplots(1, len(speeds), figsize=(3.3 * len(speeds), 3.6), sharey=True,
                             squeeze=False)
    for ax, u in zip(axes[0], speeds, strict=True):
        _curves_by_inflation(ax, [r for r in rows if r["speed_m_s"] == u], key)
        ax.set_title(f"U = {u:.2f} m/s", fontsize=9)
    axes[0][0].set_ylabel(ylabel)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_gain_with_added_drag(path, sens: list[dict], paper_gain_percent: float,
                              matched: dict, matched_label: str = "") -> None:
    """The best points' gain over the rigid's against Delta C_D (rank 0).

    One panel per speed, one curve per inflation; ``sens`` is :func:`gain_with_added_drag`'s,
    ``matched`` maps a speed to a Delta C_D drawn there as a vertical line labelled
    ``matched_label``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = sorted({r["speed_m_s"] for r in sens})
    fig, axes = plt.subplots(1, len(speeds), figsize=(3.6 * len(speeds) + 2.2, 3.8),
                             sharey=True, squeeze=False)
    for ax, u in zip(axes[0], speeds, strict=True):
        at = [r for r in sens if r["speed_m_s"] == u]
        for v in sorted({r["inflation_mL"] for r in at} - {0.0}):
            pts = sorted((r for r in at if r["inflation_mL"] == v), key=lambda r: r["added_CD"])
            ax.plot([r["added_CD"] for r in pts], [r["gain_best_percent"] for r in pts],
                    "o-", ms=4, label=f"{v:g} mL")
        ax.axhline(paper_gain_percent, color="grey", ls="--",
                   label=f"paper, 15 mL: {paper_gain_percent:+.2f} %")
        ax.axhline(0.0, color="k", lw=0.6)
        if u in matched:
            ax.axvline(matched[u], color="grey", ls=":", label=matched_label)
        ax.set_xlabel("drag added to every point, Delta C_D")
        ax.set_title(f"U = {u:.2f} m/s", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("best L/D over the rigid's [%]")
    axes[0][-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle("soft-wing glider: gain of the maximum L/D with a uniform drag error",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_drag_polars(path, rows: list[dict], fits: list[dict], title: str) -> None:
    """C_D against C_L of one speed's polars, one colour per inflation (rank 0).

    The converged points, the parabola C_D,min + k (C_L - C_L,m)^2 of each ``fit`` (a
    ``fit_summary`` with ``inflation_mL``) through them, and its tangent from the origin,
    whose slope is 1 / (maximum L/D).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    polars = {f["inflation_mL"]: f for f in fits}
    for v in sorted({r["inflation_mL"] for r in rows}):
        pts = sorted((r for r in rows if r["inflation_mL"] == v and r["converged"]),
                     key=lambda r: r["CL"])
        if not pts:
            continue
        cl = np.array([r["CL"] for r in pts])
        (line,) = ax.plot(cl, [r["CD"] for r in pts], "o", ms=4, label=f"{v:g} mL")
        f = polars.get(v, {})
        if np.isfinite(f.get("eta_max_polar", np.nan)):
            c = np.linspace(cl.min(), cl.max(), 100)
            ax.plot(c, f["CD_min"] + f["CD_k"] * (c - f["CL_at_CD_min"]) ** 2, "-", lw=1,
                    color=line.get_color())
            c = np.array([0.0, f["CL_at_eta_max_polar"]])
            ax.plot(c, c / f["eta_max_polar"], ":", lw=0.8, color=line.get_color())
    ax.set_xlabel("CL")
    ax.set_ylabel("CD")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title + " (lines: parabolas, dotted: tangents from the origin)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_lift_fit(path, fits: list[dict]) -> None:
    """Zero-lift angle, C_M,pitch at 0 deg and aerodynamic centre against inflation (rank 0).

    ``fits`` are ``fit_summary`` results with ``speed_m_s`` and ``inflation_mL``: what the
    inflation does to the lines through the polars, one curve per speed.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("alpha_L0_deg", "zero-lift alpha [deg]"), ("CM_0", "CM pitch at 0 deg (line)"),
              ("x_ac_aft_of_ref_c", "aerodynamic centre aft of ref. [c]")]
    fig, axes = plt.subplots(1, len(panels), figsize=(12, 3.5))
    for u in sorted({f["speed_m_s"] for f in fits}):
        at = sorted((f for f in fits if f["speed_m_s"] == u), key=lambda f: f["inflation_mL"])
        for ax, (key, _) in zip(axes, panels, strict=True):
            ax.plot([f["inflation_mL"] for f in at], [f[key] for f in at],
                    "o-", ms=4, label=f"{u:.2f} m/s")
    for ax, (_, label) in zip(axes, panels, strict=True):
        ax.set_xlabel("inflation [mL]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("soft-wing glider: lines through the polars", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
