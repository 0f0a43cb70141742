"""The paper's study as cached cases: ``fsi study paper --preset coarse --out DIR``.

Stages, in dependency order (each case's directory holds the files of the command that makes
it, with its resolved ``case.toml``):

1. ``solid``: pressure-inflation calibration: the soft wing inflated through the paper's
   pressures (its Table II and the fit's 15 mL), deformed profiles (``fsi solid``).
2. ``wing``: the 2D soft wing at each wing speed and angle, every inflation one-way (chamber
   pressure only) and two-way coupled (``fsi couple``): one case per speed and angle.
3. ``glider``: the rigid validation glider polar at each speed (``fsi glider polar``; 0.26 m/s
   scaled up to the laboratory Reynolds number).
4. ``soft``: the soft-wing glider polar of each inflation at the soft-glider speed.
5. ``roll``: the soft-wing glider at alpha 0 with +V on the right wing and -V on the left.

The ``[study]`` table of a case file sets the lists; a key left out takes the preset's value
(``tiny``: seconds per case, for tests; ``coarse``: 2 cores; ``default``: finer meshes).
The report (``report.md``, ``report.html``) is written from the case records at the end.
"""

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

from fsi.errors import ParameterError, check_ranges
from fsi.study.pipeline import Case

log = logging.getLogger("fsi.study")

STAGES = ("solid", "wing", "glider", "soft", "roll")

_COARSE = {
    "solid_mesh": "coarse",
    "wing_mesh": "coarse",
    "wing_speeds_m_s": [0.25, 0.40],
    "wing_aoa_deg": [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0],
    "wing_inflations_mL": [0.0, 30.0, 60.0, 90.0, 120.0],
    "wing_model": "sst",
    "wing_nu_m2_s": 1.0e-6,
    "wing_max_flow_iterations": 300,
    "glider_preset": "coarse",
    "glider_model": "sst",
    "glider_speeds_m_s": [0.50, 0.26],
    "glider_aoa_deg": [-8.0, -6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0, 8.0],
    "glider_max_iterations": 200,
    "glider_cfl_max": 100.0,
    "soft_speed_m_s": 0.26,
    "soft_inflations_mL": [0.0, 15.0, 30.0, 60.0, 90.0, 120.0],
    # the paper's -8..8 every 4 deg, with 6 and 10 deg to bracket the efficiency peak near 8 deg
    "soft_aoa_deg": [-8.0, -4.0, 0.0, 4.0, 6.0, 8.0, 10.0],
    "roll_inflations_mL": [30.0, 60.0, 90.0, 120.0],
}

PRESETS = {
    "tiny": _COARSE | {
        "wing_mesh": "tiny", "wing_speeds_m_s": [0.40], "wing_aoa_deg": [4.0],
        "wing_inflations_mL": [0.0, 30.0], "wing_model": "laminar", "wing_nu_m2_s": 1.0e-4,
        "glider_preset": "tiny", "glider_model": "laminar", "glider_aoa_deg": [0.0, 4.0],
        "glider_max_iterations": 60,
        "soft_inflations_mL": [0.0, 30.0], "soft_aoa_deg": [0.0, 4.0],
        "roll_inflations_mL": [30.0]},
    "coarse": _COARSE,
    "default": _COARSE | {"solid_mesh": "default", "wing_mesh": "default",
                          "glider_preset": "default",
                          "soft_aoa_deg": _COARSE["glider_aoa_deg"] + [10.0]},
}
"""Values of the keys a case file leaves out. ``coarse`` runs the soft glider at every
second angle of the paper's -8..8 deg (its 54 points would take about 2.5 h alone) and at 6
and 10 deg: our efficiency peaks near 8 deg, and a maximum is only measured where converged
neighbours on both sides bracket it (the report's gain of maxima)."""

# expected wall time per case on 2 cores [s] (coarse), used until a case of the stage is timed:
# the 0.4.2 SST study as measured on an idle machine (wing: mean over the 14 angles, 3.7-5.6
# min for one converging at every inflation; glider: the 9-angle polar, 16.5 and 19.3 min;
# soft: 6.7-7.7 min for 5 angles; roll: one point, 3.9-4.9 min)
ESTIMATES_S = {"solid": 10.0, "wing": 190.0, "glider": 1070.0, "soft": 440.0, "roll": 250.0}
PRESET_COST = {"tiny": 0.02, "coarse": 1.0, "default": 5.0}


@dataclass
class PaperStudy:
    """The ``[study]`` table: what the paper study runs. SI units; lists in the units named.

    Attributes:
        preset: tiny | coarse | default: the values of the keys left unset (None).
        stages: the stages to run, a subset of solid, wing, glider, soft, roll (None: all).
        solid_mesh: solid mesh preset coarse | default | fine (2, 1, 0.5 mm).
        wing_mesh: 2D wing flow mesh: tiny | coarse (20 chords, 80 cells per side) | default.
        wing_speeds_m_s: freestream speeds of the 2D wing [m/s] (paper: 0.25, 0.40).
        wing_aoa_deg: angles of the 2D wing [deg], each in [-15, 15].
        wing_inflations_mL: inflations of the 2D wing [mL], each in [0, 120].
        wing_model: sst | laminar.
        wing_nu_m2_s: kinematic viscosity of the 2D wing case [m^2/s] (water: 1e-6).
        wing_max_flow_iterations: pseudo steps per 2D flow solve (coarse: 300; some points
            that stop there only drift: an 800-step trial converged one after 616 steps).
        glider_preset: glider mesh preset tiny | coarse | default | fine | xfine (beyond
            coarse the flow is solved with ILU: ``ILU_PRESETS``).
        glider_model: laminar | sst.
        glider_speeds_m_s: speeds of the rigid validation glider [m/s] (paper: 0.50, 0.26).
        glider_aoa_deg: its angles [deg].
        glider_max_iterations: pseudo time steps per glider angle.
        glider_cfl_max: pseudo-time CFL cap of the glider solves.
        soft_speed_m_s: speed of the soft-wing glider study and the roll study [m/s].
        soft_inflations_mL: inflations of the soft-wing glider polars [mL], in [0, 120].
        soft_aoa_deg: angles of the soft-wing glider polars [deg].
        roll_inflations_mL: differential inflations for the roll moment [mL], in (0, 120].
    """

    preset: str = "coarse"
    stages: list | None = None
    solid_mesh: str | None = None
    wing_mesh: str | None = None
    wing_speeds_m_s: list | None = None
    wing_aoa_deg: list | None = None
    wing_inflations_mL: list | None = None
    wing_model: str | None = None
    wing_nu_m2_s: float | None = None
    wing_max_flow_iterations: int | None = None
    glider_preset: str | None = None
    glider_model: str | None = None
    glider_speeds_m_s: list | None = None
    glider_aoa_deg: list | None = None
    glider_max_iterations: int | None = None
    glider_cfl_max: float | None = None
    soft_speed_m_s: float | None = None
    soft_inflations_mL: list | None = None
    soft_aoa_deg: list | None = None
    roll_inflations_mL: list | None = None

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ParameterError("study.preset", self.preset, "|".join(PRESETS))
        for key, value in PRESETS[self.preset].items():
            if getattr(self, key) is None:
                setattr(self, key, list(value) if isinstance(value, list) else value)
        if self.stages is None:
            self.stages = list(STAGES)
        self._check()

    def _check(self) -> None:
        from fsi.geometry.softwing import MESH_PRESETS_M
        from fsi.glider.geometry import MESH_PRESETS

        def floats(v, lo, hi):
            return isinstance(v, list) and all(
                isinstance(x, (int, float)) and lo <= x <= hi for x in v)

        check_ranges("study", self, {
            "stages": (isinstance(self.stages, list) and bool(self.stages)
                       and all(s in STAGES for s in self.stages), "a list of " + "|".join(STAGES)),
            "solid_mesh": (self.solid_mesh in MESH_PRESETS_M, "|".join(MESH_PRESETS_M)),
            "wing_mesh": (self.wing_mesh in WING_MESHES, "|".join(WING_MESHES)),
            "wing_speeds_m_s": (floats(self.wing_speeds_m_s, 1e-3, 5), "speeds in (0, 5] m/s"),
            "wing_aoa_deg": (floats(self.wing_aoa_deg, -15, 15), "angles in [-15, 15] deg"),
            "wing_inflations_mL": (floats(self.wing_inflations_mL, 0, 120),
                                   "volumes in [0, 120] mL"),
            "wing_model": (self.wing_model in ("sst", "laminar"), "sst|laminar"),
            "wing_nu_m2_s": (0 < self.wing_nu_m2_s < 1, "(0, 1) m^2/s"),
            "wing_max_flow_iterations": (isinstance(self.wing_max_flow_iterations, int)
                                         and self.wing_max_flow_iterations >= 1, ">= 1"),
            "glider_preset": (self.glider_preset in MESH_PRESETS, "|".join(MESH_PRESETS)),
            "glider_model": (self.glider_model in ("sst", "laminar"), "laminar|sst"),
            "glider_speeds_m_s": (floats(self.glider_speeds_m_s, 1e-3, 5),
                                  "speeds in (0, 5] m/s"),
            "glider_aoa_deg": (floats(self.glider_aoa_deg, -20, 20), "angles in [-20, 20] deg"),
            "glider_max_iterations": (self.glider_max_iterations >= 1, ">= 1"),
            "glider_cfl_max": (self.glider_cfl_max >= 2, ">= 2"),
            "soft_speed_m_s": (0 < self.soft_speed_m_s <= 5, "(0, 5] m/s"),
            "soft_inflations_mL": (floats(self.soft_inflations_mL, 0, 120),
                                   "volumes in [0, 120] mL"),
            "soft_aoa_deg": (floats(self.soft_aoa_deg, -20, 20), "angles in [-20, 20] deg"),
            "roll_inflations_mL": (floats(self.roll_inflations_mL, 1e-9, 120),
                                   "volumes in (0, 120] mL"),
        })


def wing_mesh(name: str):
    """The 2D wing flow mesh of a preset."""
    from fsi.coupling.softwing import coarse_fluid_mesh
    from fsi.fluid.airfoil import AirfoilMesh

    return {"tiny": lambda: AirfoilMesh(farfield_chords=10, surface_cells=40, h_far=2.0),
            "coarse": coarse_fluid_mesh, "default": AirfoilMesh}[name]()


WING_MESHES = ("tiny", "coarse", "default")


def _estimate(study: PaperStudy, stage: str, points: float = 1.0) -> float:
    return ESTIMATES_S[stage] * PRESET_COST[study.preset] * points
CASE_TABLES = {"study": PaperStudy}


# -- the cases ---------------------------------------------------------------------------------


def _solid_case(study: PaperStudy, comm) -> Case:
    from fsi.geometry.softwing import SoftWingSection
    from fsi.solid.solver import SolverSettings
    from fsi.solid.study import SiliconeCase, SolidCase, paper_pressures_Pa, run_inflation

    parts = {"solid": SolidCase(mesh=study.solid_mesh), "section": SoftWingSection(),
             "silicone": SiliconeCase(), "solver": SolverSettings()}
    pressures = paper_pressures_Pa()

    def run(directory: Path, force: bool, retry: bool) -> dict:
        records = run_inflation(parts, directory, pressures, comm)
        keep = ("pressure_Pa", "converged", "te_displacement_m", "max_camber_m",
                "max_camber_x_over_c", "chord_angle_deg", "chamber_area_change_m2",
                "num_dofs", "num_cells", "wall_time_s", "profile_upper_m", "profile_lower_m",
                "camber_line_m")
        return {"converged": all(r["converged"] for r in records),
                "records": [{k: r[k] for k in keep} for r in records],
                "command": f"fsi solid --case {directory}/case.toml --paper-sweep "
                           f"--out {directory}"}

    inputs = {"parts": {k: dataclasses.asdict(v) for k, v in parts.items()},
              "pressures_Pa": pressures}
    # Newton's start changes its path, not the equilibrium it converges to
    del inputs["parts"]["solver"]["predictor"]
    return Case("solid", "solid", inputs, run, _estimate(study, "solid"))


def _wing_cases(study: PaperStudy, comm) -> list[Case]:
    from fsi.coupling.softwing import CoupleCase, default_coupling, run_couple

    cases = []
    for speed in study.wing_speeds_m_s:
        for alpha in study.wing_aoa_deg:
            parts = {"couple": CoupleCase(
                speed_m_s=speed, nu_m2_s=study.wing_nu_m2_s, aoa_deg=[alpha],
                inflation_mL=list(study.wing_inflations_mL), model=study.wing_model,
                solid_mesh=study.solid_mesh, max_flow_iterations=study.wing_max_flow_iterations),
                "mesh": wing_mesh(study.wing_mesh), "coupling": default_coupling()}

            def run(directory: Path, force: bool, retry: bool, parts=parts) -> dict:
                records = run_couple(parts, directory, comm)
                comm.barrier()  # couple.json is written by rank 0
                sizes = comm.bcast(_couple_sizes(directory) if comm.rank == 0 else None)
                return {"converged": all(r["converged"] for r in records), **sizes,
                        "records": [_wing_record(r) for r in records],
                        "command": f"fsi couple {directory}/case.toml --out {directory}"}

            inputs = {k: dataclasses.asdict(v) for k, v in parts.items()}
            cases.append(Case(f"wing/U{speed:.2f}_a{alpha:+05.1f}", "wing", inputs, run,
                              _estimate(study, "wing", len(study.wing_inflations_mL) / 5)))
    return cases


def _couple_sizes(directory: Path) -> dict:
    import json

    data = json.loads((directory / "couple.json").read_text())
    sizes = {"num_dofs": data["fluid_dofs"] + data["solid_dofs"],
             "fluid_dofs": data["fluid_dofs"], "solid_dofs": data["solid_dofs"]}
    if "fluid_cells" in data:  # a couple.json written before the cell counts were kept has none
        sizes.update(num_cells=data["fluid_cells"] + data["solid_cells"],
                     fluid_cells=data["fluid_cells"], solid_cells=data["solid_cells"])
    return sizes


def _wing_record(r: dict) -> dict:
    """The numbers of a coupled point the report uses (couple.json keeps everything)."""
    keep = ("te_dy_m", "max_camber_m", "CL", "CD", "CM", "CL_CD")
    out = {k: r.get(k) for k in ("alpha_deg", "inflation_mL", "pressure_Pa", "converged",
                                 "coupling_iterations", "error")}
    for side in ("one_way", "two_way"):
        if side in r:
            out[side] = {k: r[side].get(k) for k in keep}
    out["residuals"] = [h["relative"] for h in r.get("coupling_history", [])]
    return out


def _glider_cases(study: PaperStudy, comm) -> list[Case]:
    from fsi.glider.flow import ILU_PRESETS, GliderCase
    from fsi.glider.geometry import GliderDomain, GliderGeometry
    from fsi.glider.polar import fit_summary, run_glider_polar

    cases = []
    for speed in study.glider_speeds_m_s:
        case = GliderCase(speed_m_s=speed, aoa_deg=list(study.glider_aoa_deg),
                          preset=study.glider_preset, model=study.glider_model,
                          max_iterations=study.glider_max_iterations,
                          cfl_max=study.glider_cfl_max,
                          linear_solver="ilu" if study.glider_preset in ILU_PRESETS else "lu")

        def run(directory: Path, force: bool, retry: bool, case=case) -> dict:
            rows = run_glider_polar(case, directory, force=force, comm=comm, fields=False,
                                    retry=retry)
            return {"converged": all(r["converged"] for r in rows), "rows": rows,
                    "fit": fit_summary(rows),
                    "command": f"fsi glider polar --case {directory}/case.toml "
                               f"--out {directory}"}

        inputs = {"case": _result_inputs(case), "glider": dataclasses.asdict(
            GliderGeometry()), "domain": dataclasses.asdict(GliderDomain())}
        cases.append(Case(f"glider/U{speed:.2f}", "glider", inputs, run,
                          _estimate(study, "glider", len(study.glider_aoa_deg) / 9)))
    return cases


def _soft_run(study: PaperStudy):
    from fsi.glider.flow import ILU_PRESETS
    from fsi.glider.softwing import SoftGliderRun

    return SoftGliderRun(preset=study.glider_preset, model=study.glider_model,
                         cfl_max=study.glider_cfl_max,
                         max_iterations=study.glider_max_iterations,
                         solid_mesh=study.solid_mesh,
                         linear_solver="ilu" if study.glider_preset in ILU_PRESETS else "lu")


def _result_inputs(settings) -> dict:
    """A glider case's or soft run's fields that its result depends on (not SOLVER_ONLY)."""
    from fsi.glider.flow import SOLVER_ONLY

    return {k: v for k, v in dataclasses.asdict(settings).items() if k not in SOLVER_ONLY}


def _soft_cases(study: PaperStudy, out: Path, comm) -> list[Case]:
    from fsi.glider.softwing import soft_polar

    run_opts, speed = _soft_run(study), study.soft_speed_m_s
    cases = []
    for v in study.soft_inflations_mL:
        def run(directory: Path, force: bool, retry: bool, v=v) -> dict:
            rows = soft_polar(run_opts, speed, v, study.soft_aoa_deg, directory,
                              out / "sections", comm, force=force, retry=retry)
            return {"converged": all(r["converged"] for r in rows), "rows": rows,
                    "command": f"{launcher(comm)}python demos/soft_wing_glider.py "
                               f"--speed {speed:g} --inflation {v:g} --aoa "
                               f"{','.join(f'{a:g}' for a in study.soft_aoa_deg)} "
                               f"--preset {run_opts.preset} --model {run_opts.model} "
                               f"--out DIR"}

        inputs = {"run": _result_inputs(run_opts), "speed_m_s": speed, "inflation_mL": v,
                  "aoa_deg": list(study.soft_aoa_deg)}
        cases.append(Case(f"soft/U{speed:.2f}_{v:05.1f}mL", "soft", inputs, run,
                          _estimate(study, "soft", len(study.soft_aoa_deg) / 5)))
    return cases


def _roll_cases(study: PaperStudy, out: Path, comm) -> list[Case]:
    from fsi.glider.softwing import roll_point

    run_opts, speed = _soft_run(study), study.soft_speed_m_s
    cases = []
    for v in study.roll_inflations_mL:
        def run(directory: Path, force: bool, retry: bool, v=v) -> dict:
            row = roll_point(run_opts, speed, v, out / "sections", comm)
            return {**row, "command": f"{launcher(comm)}python demos/"
                    f"soft_wing_glider.py --speed {speed:g} --inflation 0 --aoa 0 --roll {v:g} "
                    f"--preset {run_opts.preset} --model {run_opts.model} --out DIR"}

        inputs = {"run": _result_inputs(run_opts), "speed_m_s": speed,
                  "delta_inflation_mL": v}
        cases.append(Case(f"roll/U{speed:.2f}_{v:05.1f}mL", "roll", inputs, run,
                          _estimate(study, "roll")))
    return cases


def launcher(comm) -> str:
    """How a command of this run is started ("mpiexec -n N " under MPI)."""
    return f"mpiexec -n {comm.size} " if comm.size > 1 else ""


def paper_cases(study: PaperStudy, out: str | Path, comm=MPI.COMM_WORLD) -> list[Case]:
    """The cases of the study's stages, in dependency order."""
    out = Path(out)
    build = {"solid": lambda: [_solid_case(study, comm)],
             "wing": lambda: _wing_cases(study, comm),
             "glider": lambda: _glider_cases(study, comm),
             "soft": lambda: _soft_cases(study, out, comm),
             "roll": lambda: _roll_cases(study, out, comm)}
    return [c for stage in STAGES if stage in study.stages for c in build[stage]()]
