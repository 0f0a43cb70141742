r"""The soft morphing wing section (Giordano et al. 2024, as modelled in the paper).

A NACA0016 section of chord c = 0.230 m: an aluminium leading-edge insert (clamped, not meshed),
an EcoFlex 00-50 silicone body, a 2 mm PLA strain-limiting layer on the chord line, and two
chambers, one on the suction side (y > 0) and one on the pressure side, running the whole span::

            skin (silicone)
        ____________________________
       /|  chamber_upper          |  \\___
   LE | |_________________________|       \\____
 insert|=========== PLA ====================      TE
       | |^^^^^^^^^^^^^^^^^^^^^^^^^|  ____/
       \\|  chamber_lower          |_/
        x_insert  x_chamber_start    x_chamber_end  x_pla_end

The paper gives the profile, the chord, the materials and the PLA thickness; the insert extent,
the skin and floor thicknesses and the chamber extent are not given and are the documented
defaults below (README lists them as assumptions).
"""

from dataclasses import asdict, dataclass

import gmsh
import numpy as np

from fsi.errors import ParameterError
from fsi.geometry.naca import Profile, half_thickness

# Physical group tags of the section mesh (cells, then facets).
SILICONE, PLA = 1, 2
CLAMP, WETTED, CHAMBER_UPPER, CHAMBER_LOWER, SPAN_ROOT, SPAN_TIP = 11, 12, 13, 14, 15, 16

MESH_PRESETS_M = {"coarse": 2.0e-3, "default": 1.0e-3, "fine": 0.5e-3}
"""Target element size of the silicone body for each preset [m]."""


@dataclass(frozen=True)
class SoftWingSection:
    """Dimensions of the soft-wing section (SI units; ``*_x_over_c`` are fractions of chord).

    Attributes:
        chord_m: chord length c [m] (paper: 0.230).
        thickness_ratio: NACA 00tt thickness t/c (paper: NACA0016, 0.16).
        closed_te: sharp trailing edge (a4 = 0.1036) rather than the open NACA edge.
        insert_x_over_c: chordwise extent of the clamped aluminium leading-edge insert
            (assumption: 0.20).
        pla_thickness_m: thickness of the PLA layer centred on the chord line (paper: 0.002).
        pla_end_x_over_c: where the PLA layer ends (assumption: 0.90); it starts at the insert.
        skin_thickness_m: silicone wall between a chamber and the outer surface (assumption:
            0.005).
        floor_thickness_m: silicone between the PLA layer and a chamber (assumption: 0.001).
        chamber_start_x_over_c: chamber front wall (assumption: 0.25).
        chamber_end_x_over_c: chamber rear wall (assumption: 0.70).
        chamber_cells: each chamber is a row of this many cells separated by silicone ribs and
            held at one pressure, as in PneuNet actuators (assumption: 8). With one cell a
            few-mm skin spanning 0.1 m balloons instead of bending the section.
        rib_thickness_m: thickness of the ribs between cells (assumption: 0.003).
    """

    chord_m: float = 0.230
    thickness_ratio: float = 0.16
    closed_te: bool = True
    insert_x_over_c: float = 0.20
    pla_thickness_m: float = 0.002
    pla_end_x_over_c: float = 0.90
    skin_thickness_m: float = 0.005
    floor_thickness_m: float = 0.001
    chamber_start_x_over_c: float = 0.25
    chamber_end_x_over_c: float = 0.70
    chamber_cells: int = 8
    rib_thickness_m: float = 0.003

    def __post_init__(self):
        self.validate()

    # -- geometry ---------------------------------------------------------------------------
    def half_thickness(self, x_m: np.ndarray) -> np.ndarray:
        """Half thickness y_t of the outer profile at chordwise positions x [m]."""
        c = self.chord_m
        return c * half_thickness(np.asarray(x_m) / c, self.thickness_ratio, self.closed_te)

    def chamber_roof(self, x_m: np.ndarray) -> np.ndarray:
        """Height of the upper chamber's roof: the outer surface offset inward by the skin."""
        h = 1e-6 * self.chord_m
        slope = (self.half_thickness(x_m + h) - self.half_thickness(x_m - h)) / (2 * h)
        return self.half_thickness(x_m) - self.skin_thickness_m * np.sqrt(1.0 + slope**2)

    def cell_length_m(self) -> float:
        """Chordwise length of one chamber cell [m]."""
        span = (self.chamber_end_x_over_c - self.chamber_start_x_over_c) * self.chord_m
        return (span - (self.chamber_cells - 1) * self.rib_thickness_m) / self.chamber_cells

    def cell_extents_m(self) -> list[tuple[float, float]]:
        """(start, end) chordwise positions of the chamber cells [m]."""
        x0 = self.chamber_start_x_over_c * self.chord_m
        step = self.cell_length_m() + self.rib_thickness_m
        return [(x0 + i * step, x0 + i * step + self.cell_length_m())
                for i in range(self.chamber_cells)]

    @property
    def chamber_floor_m(self) -> float:
        """Height of the upper chamber's floor above the chord line [m]."""
        return 0.5 * self.pla_thickness_m + self.floor_thickness_m

    def profile(self, n: int = 160) -> Profile:
        """Outer profile (insert included), ``n`` cosine-spaced panels per surface."""
        x = 0.5 * (1 - np.cos(np.linspace(0, np.pi, n + 1))) * self.chord_m
        yt = self.half_thickness(x)
        if self.closed_te:
            yt[-1] = 0.0
        return Profile(np.column_stack([x, yt]), np.column_stack([x, -yt]), self.closed_te)

    # -- checks -----------------------------------------------------------------------------
    def validate(self) -> None:
        """Refuse dimensions that do not make a valid section, naming the parameter."""
        c = self.chord_m
        if not 0 < c <= 10:
            raise ParameterError("chord_m", c, "(0, 10] m")
        if not 0.04 <= self.thickness_ratio <= 0.40:
            raise ParameterError("thickness_ratio", self.thickness_ratio, "[0.04, 0.40]")
        if not 0.01 <= self.insert_x_over_c < 0.9:
            raise ParameterError("insert_x_over_c", self.insert_x_over_c, "[0.01, 0.9)")
        x0, x1 = self.chamber_start_x_over_c, self.chamber_end_x_over_c
        if not self.insert_x_over_c < x0:
            raise ParameterError(
                "chamber_start_x_over_c", x0, f"({self.insert_x_over_c}, chamber_end_x_over_c)",
                "the chambers must not overlap the leading-edge insert")
        if not x0 < x1:
            raise ParameterError("chamber_end_x_over_c", x1, f"({x0}, pla_end_x_over_c)")
        if not x1 < self.pla_end_x_over_c <= 1.0:
            raise ParameterError("pla_end_x_over_c", self.pla_end_x_over_c, f"({x1}, 1.0]",
                                 "the PLA layer must run under the whole chamber")
        if not 1 <= self.chamber_cells <= 50:
            raise ParameterError("chamber_cells", self.chamber_cells, "[1, 50]")
        if self.cell_length_m() <= 0.5 * self.rib_thickness_m:
            most = (x1 - x0) * c / max(self.chamber_cells - 1, 1)
            raise ParameterError("rib_thickness_m", self.rib_thickness_m,
                                 f"(0, {most / 1.5:.4g}) m", "the cells would vanish")
        for name in ("pla_thickness_m", "skin_thickness_m", "floor_thickness_m",
                     "rib_thickness_m"):
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), "(0, inf) m")
        xe = self.pla_end_x_over_c * c
        room = 2 * float(self.half_thickness(min(xe, 0.999 * c)))
        if not self.pla_thickness_m < room:
            raise ParameterError(
                "pla_thickness_m", self.pla_thickness_m, f"(0, {room:.4g}) m",
                f"the layer must be thinner than the section at its end x = {xe:.4g} m")
        xs = np.linspace(x0 * c, x1 * c, 200)
        height = self.chamber_roof(xs) - self.chamber_floor_m
        if height.min() <= 0.05 * self.pla_thickness_m:
            i = int(np.argmin(height))
            raise ParameterError(
                "skin_thickness_m", self.skin_thickness_m,
                "values that leave a chamber of positive height",
                f"at x = {xs[i]:.4g} m the roof is {height[i] * 1e3:.3g} mm above the floor; "
                "reduce skin/floor/PLA thickness or shorten the chamber")

    def as_dict(self) -> dict:
        """Plain dictionary of the dimensions (for result files)."""
        return asdict(self)

    # -- gmsh -------------------------------------------------------------------------------
    def build_gmsh(self, model, mesh_size_m: float, dim: int = 2, span_m: float = 0.0,
                   span_layers: int = 0) -> None:
        """Create geometry, physical groups and mesh of the section in ``model``.

        Args:
            model: ``gmsh.model`` (gmsh initialised, empty).
            mesh_size_m: element size in the silicone [m]; 3x finer at the trailing edge.
            dim: 2 (plane-strain section) or 3 (section extruded over the span along z).
            span_m: span of the 3D model [m].
            span_layers: element layers over the span (3D).
        """
        occ = model.occ
        c = self.chord_m
        xi, xe = self.insert_x_over_c * c, self.pla_end_x_over_c * c
        x0, x1 = self.chamber_start_x_over_c * c, self.chamber_end_x_over_c * c

        # Outer body aft of the insert: cut line, upper spline, (TE line), lower spline.
        beta = np.linspace(0.0, np.pi, 121)
        xs = xi + (c - xi) * 0.5 * (1 - np.cos(beta))
        ys = self.half_thickness(xs)
        if self.closed_te:
            ys[-1] = 0.0
        up = [occ.addPoint(x, y, 0) for x, y in zip(xs, ys, strict=True)]
        lo = [occ.addPoint(xs[0], -ys[0], 0)]
        lo += [occ.addPoint(x, -y, 0) for x, y in zip(xs[1:-1], ys[1:-1], strict=True)]
        lo.append(up[-1] if self.closed_te else occ.addPoint(xs[-1], -ys[-1], 0))
        curves = [occ.addLine(lo[0], up[0]), occ.addSpline(up)]
        if not self.closed_te:
            curves.append(occ.addLine(up[-1], lo[-1]))
        curves.append(occ.addSpline(lo[::-1]))
        body = occ.addPlaneSurface([occ.addCurveLoop(curves)])

        tp = self.pla_thickness_m
        pla = occ.addRectangle(xi, -tp / 2, 0, xe - xi, tp)
        cells = [self._chamber_surface(occ, a, b, sign)
                 for sign in (+1, -1) for a, b in self.cell_extents_m()]
        _, children = occ.fragment([(2, body)], [(2, pla)] + [(2, s) for s in cells])
        occ.synchronize()
        pla_tags = [t for _, t in children[1]]
        cavity = [t for child in children[2:] for _, t in child]
        silicone = [t for _, t in children[0] if t not in pla_tags + cavity]
        occ.remove([(2, t) for t in cavity], recursive=True)
        occ.synchronize()

        surfaces = [(2, t) for t in silicone + pla_tags]
        if dim == 3:
            out = occ.extrude(surfaces, 0, 0, span_m, numElements=[span_layers])
            occ.synchronize()
            volumes = [(d, t) for d, t in out if d == 3]
            pla_v = [t for _, t in volumes if self._is_pla(model, t)]
            silicone_v = [t for _, t in volumes if t not in pla_v]
            model.addPhysicalGroup(3, silicone_v, SILICONE, "silicone")
            model.addPhysicalGroup(3, pla_v, PLA, "pla")
            boundary = model.getBoundary([(3, t) for t in silicone_v + pla_v], combined=True,
                                         oriented=False)
        else:
            model.addPhysicalGroup(2, silicone, SILICONE, "silicone")
            model.addPhysicalGroup(2, pla_tags, PLA, "pla")
            boundary = model.getBoundary(surfaces, combined=True, oriented=False)

        groups = {CLAMP: [], WETTED: [], CHAMBER_UPPER: [], CHAMBER_LOWER: [],
                  SPAN_ROOT: [], SPAN_TIP: []}
        for d, tag in boundary:
            groups[self._classify(model, d, abs(tag), xi, x0, x1, span_m)].append(abs(tag))
        names = {CLAMP: "clamp", WETTED: "wetted", CHAMBER_UPPER: "chamber_upper",
                 CHAMBER_LOWER: "chamber_lower", SPAN_ROOT: "span_root", SPAN_TIP: "span_tip"}
        for gtag, tags in groups.items():
            if tags:
                model.addPhysicalGroup(dim - 1, tags, gtag, names[gtag])

        # Sizes: uniform in the body, refined towards the trailing-edge wedge.
        te = occ.addPoint(c, 0, 0) if dim == 2 else None
        occ.synchronize()
        field = model.mesh.field
        dist = field.add("Distance")
        if te is not None:
            field.setNumbers(dist, "PointsList", [te])
        else:
            te_line = occ.addLine(occ.addPoint(c, 0, 0), occ.addPoint(c, 0, span_m))
            occ.synchronize()
            field.setNumbers(dist, "CurvesList", [te_line])
        thr = field.add("Threshold")
        field.setNumber(thr, "InField", dist)
        field.setNumber(thr, "SizeMin", mesh_size_m / 3)
        field.setNumber(thr, "SizeMax", mesh_size_m)
        field.setNumber(thr, "DistMin", 0.01 * c)
        field.setNumber(thr, "DistMax", 0.08 * c)
        field.setAsBackgroundMesh(thr)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        model.mesh.generate(dim)

    def _chamber_surface(self, occ, x0: float, x1: float, sign: int) -> int:
        xs = np.linspace(x0, x1, 12)
        roof = sign * self.chamber_roof(xs)
        floor = sign * self.chamber_floor_m
        a, b = occ.addPoint(x0, floor, 0), occ.addPoint(x1, floor, 0)
        roof_pts = [occ.addPoint(x, y, 0) for x, y in zip(xs, roof, strict=True)]
        loop = [occ.addLine(a, b), occ.addLine(b, roof_pts[-1]),
                occ.addSpline(roof_pts[::-1]), occ.addLine(roof_pts[0], a)]
        return occ.addPlaneSurface([occ.addCurveLoop(loop)])

    def _is_pla(self, model, volume: int) -> bool:
        _, ymin, _, _, ymax, _ = model.getBoundingBox(3, volume)
        return ymax - ymin < 1.01 * self.pla_thickness_m

    def _classify(self, model, dim, tag, xi, x0, x1, span) -> int:
        xmin, ymin, zmin, xmax, ymax, zmax = model.getBoundingBox(dim, tag)
        tol = 1e-6 * self.chord_m
        if dim == 2 and zmax - zmin < tol:
            return SPAN_ROOT if zmax < 0.5 * span else SPAN_TIP
        if xmax - xmin < tol and abs(xmin - xi) < tol:
            return CLAMP
        # Only cavity walls lie entirely within the chambers' chordwise range.
        if xmin > x0 - tol and xmax < x1 + tol:
            return CHAMBER_UPPER if ymin > 0 else CHAMBER_LOWER
        return WETTED
