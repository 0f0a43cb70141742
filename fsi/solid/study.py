"""Inflation studies of the soft wing: one pressure (``fsi solid``) or the paper's sweep.

Each pressure is reached by continuation from the previous one, so a sweep costs little more
than its highest pressure. Results: ``solid.json`` (the output contract), ``case.toml`` (the
resolved case), ``profile.png`` and ``displacement.bp`` (VTX, one step per pressure).
"""

import json
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fsi.config import write_case
from fsi.errors import ParameterError
from fsi.geometry.softwing import SoftWingSection
from fsi.results import write_csv, write_json
from fsi.solid.materials import MooneyRivlin
from fsi.solid.solver import SolverSettings
from fsi.solid.wing import SoftWingSolid, WingSolidOptions, check_pressure

log = logging.getLogger("fsi.solid")


@dataclass
class SolidCase:
    """The ``[solid]`` table of a case file.

    Attributes:
        pressure_Pa: chamber pressure [Pa], in [-100e3, 200e3]; > 0 inflates the suction-side
            chamber (positive camber), < 0 the pressure-side chamber.
        mesh: ``coarse`` (2 mm), ``default`` (1 mm) or ``fine`` (0.5 mm).
        dim: 2 (plane strain) or 3 (extruded span).
        span_m: span of the 3D model [m].
        span_layers: element layers over the span (3D).
        span_ends: ``free`` or ``plane`` (u_z = 0 at both span ends).
    """

    pressure_Pa: float = 35.5e3
    mesh: str = "default"
    dim: int = 2
    span_m: float = 0.02
    span_layers: int = 2
    span_ends: str = "free"

    def __post_init__(self):
        check_pressure(self.pressure_Pa)
        self.options()

    def options(self, silicone: MooneyRivlin | None = None) -> WingSolidOptions:
        """Model options for this case."""
        kw = {} if silicone is None else {"silicone": silicone}
        return WingSolidOptions(self.mesh, self.dim, self.span_m, self.span_layers,
                                self.span_ends, **kw)


@dataclass
class SiliconeCase:
    """The ``[silicone]`` table: Mooney-Rivlin constants of the body (paper: EcoFlex 00-50).

    Attributes:
        C10_Pa: [Pa], > 0.
        C01_Pa: [Pa], >= 0.
        D1_per_Pa: incompressibility parameter [1/Pa], > 0.
    """

    C10_Pa: float = 4.76e4
    C01_Pa: float = 1.19e4
    D1_per_Pa: float = 1.0e-8

    def __post_init__(self):
        self.material()

    def material(self) -> MooneyRivlin:
        """The material object."""
        return MooneyRivlin(self.C10_Pa, self.C01_Pa, self.D1_per_Pa)


CASE_TABLES = {"solid": SolidCase, "section": SoftWingSection, "silicone": SiliconeCase,
               "solver": SolverSettings}


def paper_data() -> dict:
    """The paper's numbers (``fsi/data/paper.json``, from the paper's text and tables)."""
    return json.loads(resources.files("fsi.data").joinpath("paper.json").read_text())


def paper_pressures_Pa() -> list[float]:
    """Pressures of the paper's Table II plus its fit's 8.80 kPa for 15 mL, ascending [Pa]."""
    wing = paper_data()["soft_wing"]
    table = [1e3 * p for p in wing["inflation_table"]["pressure_kPa"]]
    fit = 1e3 * wing["pressure_fit"]["interpolated_15mL_kPa_from_fit"]
    return sorted(set(table + [fit]))


def run_inflation(parts: dict, out: str | Path, pressures_Pa: list[float] | None = None,
                  comm=MPI.COMM_WORLD, write_fields: bool = True) -> list[dict]:
    """Inflate the wing through ``pressures_Pa`` (default: the case's one pressure).

    Writes ``solid.json`` (last pressure, the output contract) and, for a sweep, ``sweep.json``
    and ``sweep.csv`` with one row per pressure. Stops at the first pressure that does not
    converge, keeping what converged.
    """
    case, section = parts["solid"], parts["section"]
    pressures = pressures_Pa or [case.pressure_Pa]
    for p in pressures:
        check_pressure(p)
    if any(np.diff(np.abs(pressures)) < 0) or len({np.sign(p) for p in pressures if p}) > 1:
        raise ParameterError("pressures", pressures, "one sign, increasing in magnitude")
    out = Path(out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    model = SoftWingSolid(section, case.options(parts["silicone"].material()),
                          parts["solver"], comm)
    records, fields = [], []
    for p in pressures:
        result = model.inflate(p)
        rec = model.summary(result)
        records.append(rec)
        log.info("p = %6.2f kPa: TE (%.2f, %.2f) mm, max camber %.2f mm at x/c %.3f, "
                 "dA = %.1f mm^2, %s", p / 1e3, *(1e3 * np.array(rec["te_displacement_m"])),
                 1e3 * rec["max_camber_m"], rec["max_camber_x_over_c"],
                 1e6 * rec["chamber_area_change_m2"],
                 "converged" if rec["converged"] else "NOT converged")
        if write_fields:
            fields.append((p, model.displacement()))
        if not result.converged:
            break
    write_json(out / "solid.json", records[-1] | {"section": section.as_dict()}, comm)
    if len(pressures) > 1:
        keys = ["pressure_Pa", "converged", "te_dx_m", "te_dy_m", "max_camber_m",
                "max_camber_x_over_c", "chamber_area_change_m2", "newton_iterations_total",
                "wall_time_s"]
        rows = [[r["pressure_Pa"], r["converged"], *r["te_displacement_m"], r["max_camber_m"],
                 r["max_camber_x_over_c"], r["chamber_area_change_m2"],
                 sum(r["newton_iterations"]), r["wall_time_s"]] for r in records]
        write_csv(out / "sweep.csv", keys, rows, comm)
        write_json(out / "sweep.json", {"records": records, "section": section.as_dict()}, comm)
    if comm.rank == 0:
        write_case(out / "case.toml", parts, {
            "converged": all(r["converged"] for r in records),
            "te_displacement_m": records[-1]["te_displacement_m"],
            "max_camber_m": records[-1]["max_camber_m"]})
        _figures(out, records, section)
    if write_fields and fields:
        _write_fields(out / "displacement.bp", fields)
    return records


def _figures(out: Path, records: list[dict], section: SoftWingSection) -> None:
    from fsi.plotting import plot_curves, plot_profiles

    ref = section.profile(120)
    profs = [{"label": "undeformed", "color": "k", "ls": "--", "upper": ref.upper,
              "lower": ref.lower}]
    for k, r in enumerate(records):
        profs.append({"label": f"{r['pressure_Pa'] / 1e3:.1f} kPa", "color": f"C{k}",
                      "upper": np.array(r["profile_upper_m"]),
                      "lower": np.array(r["profile_lower_m"]),
                      "camber": np.array(r["camber_line_m"])})
    plot_profiles(out / "profile.png", profs, "soft wing: deformed sections (dotted: camber lines)")
    if len(records) > 1:
        p = [r["pressure_Pa"] / 1e3 for r in records]
        plot_curves(out / "sweep.png", p, [
            {"y": [-1e3 * r["te_displacement_m"][1] for r in records],
             "ylabel": "TE deflection towards pressure side [mm]"},
            {"y": [1e3 * r["max_camber_m"] for r in records], "ylabel": "max camber [mm]"},
            {"y": [1e6 * r["chamber_area_change_m2"] for r in records],
             "ylabel": "chamber area change [mm^2]"}], "chamber pressure [kPa]")


def _write_fields(path: Path, fields: list) -> None:
    from dolfinx import fem
    from dolfinx.io import VTXWriter

    u = fem.Function(fields[0][1].function_space, name="displacement")
    with VTXWriter(u.function_space.mesh.comm, str(path), [u], engine="BP4") as vtx:
        for p, field in fields:
            u.x.array[:] = field.x.array
            vtx.write(p)
