"""The soft morphing wing as a structure: chamber pressure and traction in, displacement out.

``SoftWingSolid`` builds the section mesh (2D plane strain or 3D extruded span), assigns
EcoFlex 00-50 (Mooney-Rivlin) to the body and PLA (neo-Hookean) to the layer, clamps the faces
bonded to the aluminium insert, and applies a follower pressure in one chamber. The sign of the
pressure follows the paper's inflation: ``pressure_Pa > 0`` pressurises the suction-side chamber,
which bends the trailing edge towards the pressure side (positive camber, more lift);
``pressure_Pa < 0`` pressurises the pressure-side chamber with ``|pressure_Pa|`` (negative
inflation, the mirror image).
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import ufl
from dolfinx import fem

from fsi.errors import ParameterError
from fsi.geometry import softwing as sw
from fsi.geometry.meshing import mesh_from_gmsh
from fsi.parallel import evaluate, gather_boundary_dofs
from fsi.solid.materials import ECOFLEX_00_50, PLA, Material
from fsi.solid.solver import ContinuationError, HyperelasticSolid, SolverSettings, StepRecord

log = logging.getLogger("fsi.solid")

PRESSURE_RANGE_PA = (-100e3, 200e3)


@dataclass
class WingSolidOptions:
    """How the wing structure is modelled.

    Attributes:
        mesh: preset, one of ``coarse``, ``default``, ``fine`` (element sizes in
            ``softwing.MESH_PRESETS_M``), or a number: the element size [m].
        dim: 2 (plane strain section) or 3 (section extruded over ``span_m``).
        span_m: span of the 3D model [m].
        span_layers: element layers over the span (3D).
        span_ends: "free" (open span ends) or "plane" (u_z = 0 at both ends: plane strain in 3D).
        silicone: material of the body.
        pla: material of the strain-limiting layer.
    """

    mesh: str | float = "default"
    dim: int = 2
    span_m: float = 0.02
    span_layers: int = 2
    span_ends: str = "free"
    silicone: Material = field(default=ECOFLEX_00_50)
    pla: Material = field(default=PLA)

    def mesh_size_m(self) -> float:
        """Element size [m] of the chosen preset."""
        if isinstance(self.mesh, str):
            if self.mesh not in sw.MESH_PRESETS_M:
                allowed = "|".join(sw.MESH_PRESETS_M) + " or a size in m"
                raise ParameterError("mesh", self.mesh, allowed)
            return sw.MESH_PRESETS_M[self.mesh]
        if not 1e-5 <= float(self.mesh) <= 0.02:
            raise ParameterError("mesh", self.mesh, "[1e-5, 0.02] m")
        return float(self.mesh)

    def __post_init__(self):
        self.mesh_size_m()
        if self.dim not in (2, 3):
            raise ParameterError("dim", self.dim, "2|3")
        if self.dim == 3 and not self.span_m > 0:
            raise ParameterError("span_m", self.span_m, "(0, inf) m")
        if self.dim == 3 and self.span_layers < 1:
            raise ParameterError("span_layers", self.span_layers, "[1, inf)")
        if self.span_ends not in ("free", "plane"):
            raise ParameterError("span_ends", self.span_ends, "free|plane")


def check_pressure(pressure_Pa: float) -> None:
    """Refuse chamber pressures outside [-100, 200] kPa."""
    lo, hi = PRESSURE_RANGE_PA
    if not lo <= pressure_Pa <= hi:
        raise ParameterError("pressure_Pa", pressure_Pa, f"[{lo:g}, {hi:g}] Pa")


@dataclass
class InflationResult:
    """What one inflation (a pressure ramp) gave. Lengths in m, pressure in Pa."""

    pressure_Pa: float
    converged: bool
    reached_pressure_Pa: float
    steps: list[StepRecord]
    wall_time_s: float
    message: str = ""


class SoftWingSolid:
    """Structural model of the soft-wing section (the coupling's structure solver).

    Args:
        section: the section's dimensions.
        options: mesh, dimension and materials.
        settings: numerical settings of the solid solver.
        comm: MPI communicator.
    """

    def __init__(self, section: sw.SoftWingSection | None = None,
                 options: WingSolidOptions | None = None,
                 settings: SolverSettings | None = None, comm=None):
        from mpi4py import MPI

        self.section = section or sw.SoftWingSection()
        self.options = o = options or WingSolidOptions()
        self.comm = comm or MPI.COMM_WORLD
        h = o.mesh_size_m()
        t0 = time.perf_counter()
        md = mesh_from_gmsh(
            lambda model: self.section.build_gmsh(model, h, o.dim, o.span_m, o.span_layers),
            self.comm, o.dim)
        self.mesh, self.cell_tags, self.facet_tags = md.mesh, md.cell_tags, md.facet_tags
        self.solid = HyperelasticSolid(
            self.mesh, {sw.SILICONE: o.silicone, sw.PLA: o.pla}, self.cell_tags,
            self.facet_tags, settings, prefix="fsi_solid_")
        self.solid.clamp(sw.CLAMP)
        if o.dim == 3 and o.span_ends == "plane":
            self.solid.clamp(sw.SPAN_ROOT, components=(2,))
            self.solid.clamp(sw.SPAN_TIP, components=(2,))
        self._p_upper = self.solid.add_pressure(sw.CHAMBER_UPPER)
        self._p_lower = self.solid.add_pressure(sw.CHAMBER_LOWER)
        self.traction = self.solid.add_traction(sw.WETTED)
        self.pressure_Pa = 0.0
        self.num_cells = self.mesh.topology.index_map(o.dim).size_global
        log.info("soft-wing mesh: %d cells, h = %.2g m, %d dofs (%.1f s)", self.num_cells, h,
                 self.solid.num_dofs, time.perf_counter() - t0)

    # -- loads --------------------------------------------------------------------------------
    def _apply_pressure(self, pressure_Pa: float) -> None:
        self._p_upper.value = max(pressure_Pa, 0.0)
        self._p_lower.value = max(-pressure_Pa, 0.0)

    def inflate(self, pressure_Pa: float, steps: int | None = None) -> InflationResult:
        """Ramp the chamber pressure from its current value to ``pressure_Pa``.

        On a Newton failure after all cut-backs the last converged state is kept and the result
        says which pressure was reached.
        """
        check_pressure(pressure_Pa)
        start = self.pressure_Pa
        t0 = time.perf_counter()
        if pressure_Pa == start:  # the current (converged) state is the answer
            return InflationResult(pressure_Pa, True, pressure_Pa, [], 0.0, "")
        log.info("inflating from %.4g to %.4g kPa", start / 1e3, pressure_Pa / 1e3)

        def set_load(s: float) -> None:
            self._apply_pressure(start + s * (pressure_Pa - start))

        try:
            steps_done = self.solid.continuation(set_load, steps, label="pressure fraction")
            converged, reached, msg = True, pressure_Pa, ""
        except ContinuationError as exc:
            steps_done = exc.records
            reached = start + exc.last_converged * (pressure_Pa - start)
            converged, msg = False, f"{exc}; last converged pressure {reached:.6g} Pa"
            log.warning(msg)
        for r in steps_done:
            r.load = start + r.load * (pressure_Pa - start)
        self.pressure_Pa = reached
        self._apply_pressure(reached)
        return InflationResult(pressure_Pa, converged, reached, steps_done,
                               time.perf_counter() - t0, msg)

    # -- coupling interface -------------------------------------------------------------------
    def save_state(self) -> None:
        """Checkpoint the state (coupling)."""
        self.solid.save_state()
        self._saved_pressure = self.pressure_Pa

    def restore_state(self) -> None:
        """Return to the checkpoint (coupling)."""
        self.solid.restore_state()
        self.pressure_Pa = getattr(self, "_saved_pressure", self.pressure_Pa)
        self._apply_pressure(self.pressure_Pa)

    # -- outputs ------------------------------------------------------------------------------
    def displacement(self) -> fem.Function:
        """Displacement field (copy)."""
        return self.solid.displacement()

    def te_displacement(self) -> np.ndarray:
        """Displacement [dx, dy] of the trailing edge (mid-span in 3D) [m]."""
        c = self.section.chord_m
        p = [c, 0.0] if self.options.dim == 2 else [c, 0.0, 0.5 * self.options.span_m]
        if not self.section.closed_te:
            p[0] -= 1e-9 * c
        return evaluate(self.displacement(), np.array([p]))[0][:2]

    def deformed_profile(self) -> dict:
        """Deformed outer surfaces (mid-span in 3D) from the mesh nodes, insert included.

        Returns:
            dict with ``upper`` and ``lower``: (n, 2) arrays ordered from LE to TE [m], and
            ``reference_upper``/``reference_lower``: the same material points undeformed.
        """
        u = self.displacement()
        x, d = gather_boundary_dofs(u, self.facet_tags.find(sw.WETTED))
        if self.options.dim == 3:
            zmid = 0.5 * self.options.span_m
            zs = np.unique(np.round(x[:, 2], 12))
            keep = np.isclose(x[:, 2], zs[np.argmin(abs(zs - zmid))])
            x, d = x[keep], d[keep]
        x, d = x[:, :2], d[:, :2]
        prof = self.section.profile(120)
        xi = self.section.insert_x_over_c * self.section.chord_m
        out = {}
        for name, sign, ref in (("upper", 1, prof.upper), ("lower", -1, prof.lower)):
            on_side = sign * x[:, 1] >= -1e-12
            if self.section.closed_te:
                on_side |= np.isclose(x[:, 0], self.section.chord_m)
            xs, ds = x[on_side], d[on_side]
            order = np.argsort(xs[:, 0], kind="stable")
            xs, ds = xs[order], ds[order]
            front = ref[ref[:, 0] < xi - 1e-9]  # the rigid insert
            out[f"reference_{name}"] = np.vstack([front, xs])
            out[name] = np.vstack([front, xs + ds])
        return out

    def camber(self, profile: dict | None = None, n: int = 201) -> dict:
        """Camber line of the deformed section in its own chord frame.

        The chord runs from the leading edge (fixed, in the insert) to the displaced trailing
        edge; the camber line is the mid line between the two surfaces, interpolated at ``n``
        chord stations. Positive camber is towards the suction side.
        """
        prof = profile or self.deformed_profile()
        le = prof["upper"][0]
        te = 0.5 * (prof["upper"][-1] + prof["lower"][-1])
        chord = te - le
        length = float(np.linalg.norm(chord))
        ex = chord / length
        ey = np.array([-ex[1], ex[0]])

        def local(pts):
            rel = pts - le
            return np.column_stack([rel @ ex, rel @ ey]) / length

        up, lo = local(prof["upper"]), local(prof["lower"])
        xi = 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))
        yu = np.interp(xi, *_monotone(up))
        yl = np.interp(xi, *_monotone(lo))
        yc = 0.5 * (yu + yl)
        i = int(np.argmax(np.abs(yc)))
        return {
            "x_over_c": xi, "camber_over_c": yc, "chord_m": length,
            "chord_angle_deg": float(np.degrees(np.arctan2(chord[1], chord[0]))),
            "max_camber_m": float(yc[i] * length), "max_camber_x_over_c": float(xi[i]),
            "points_m": le + np.outer(xi * length, ex) + np.outer(yc * length, ey),
        }

    def chamber_area_change(self) -> float:
        """Change of the pressurised chamber's cross-section area [m^2] (per unit span).

        The area of a cavity in the deformed state is, with the solid's outward normal N,
        A = -1/2 int_Gamma (X + u) . (J F^-T N) dGamma (in-plane components; in 3D divided
        by the span).
        """
        tag = sw.CHAMBER_UPPER if self.pressure_Pa >= 0 else sw.CHAMBER_LOWER
        return self._cavity_area(tag, deformed=True) - self._cavity_area(tag, deformed=False)

    def _cavity_area(self, tag: int, deformed: bool) -> float:
        X = ufl.SpatialCoordinate(self.mesh)
        N = ufl.FacetNormal(self.mesh)
        if deformed:
            F = self.solid.deformation_gradient()
            x = X + self.solid.u
            n_da = ufl.det(F) * ufl.inv(F).T * N
        else:
            x, n_da = X, N
        integrand = -0.5 * (x[0] * n_da[0] + x[1] * n_da[1])
        local = fem.assemble_scalar(fem.form(integrand * self.solid.ds(tag)))
        area = self.comm.allreduce(local)
        return area / self.options.span_m if self.options.dim == 3 else area

    def summary(self, result: InflationResult) -> dict:
        """The ``solid.json`` record of an inflation (SI units)."""
        prof = self.deformed_profile()
        cam = self.camber(prof)
        return {
            "pressure_Pa": result.pressure_Pa,
            "converged": result.converged,
            "reached_pressure_Pa": result.reached_pressure_Pa,
            "message": result.message,
            "te_displacement_m": [float(v) for v in self.te_displacement()],
            "max_camber_m": cam["max_camber_m"],
            "max_camber_x_over_c": cam["max_camber_x_over_c"],
            "chord_angle_deg": cam["chord_angle_deg"],
            "chamber_area_change_m2": self.chamber_area_change(),
            "newton_iterations": [r.newton_iterations for r in result.steps],
            "load_steps_Pa": [r.load for r in result.steps],
            "num_dofs": self.solid.num_dofs,
            "num_cells": self.num_cells,
            "mesh_size_m": self.options.mesh_size_m(),
            "dim": self.options.dim,
            "mpi_ranks": self.comm.size,
            "wall_time_s": result.wall_time_s,
            "profile_upper_m": prof["upper"].tolist(),
            "profile_lower_m": prof["lower"].tolist(),
            "camber_line_m": cam["points_m"].tolist(),
        }


def _monotone(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort points by x and drop repeated abscissae (for np.interp)."""
    order = np.argsort(pts[:, 0], kind="stable")
    x, y = pts[order, 0], pts[order, 1]
    keep = np.concatenate([[True], np.diff(x) > 1e-12])
    return x[keep], y[keep]
