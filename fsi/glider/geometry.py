r"""A parametric underwater glider and the water box around it (gmsh OpenCASCADE).

Body axes: x from the nose (x = 0) to the tail along the hull axis, y to the right wing,
z up. The hull is an ellipsoidal nose, a cylinder and a cone to a blunt base; the wings are a
section lofted from the hull centre plane to each tip (each wing may carry its own section, a
soft wing inflated differently on each side); an optional vertical fin sits on the tail cone::

                    z
                    |      wing (y > 0)
        nose  ______|________________________ tail cone
          ___/      |                        \____
         (__________|________________________ ____]   -> x (flow)
             \______|________________________/
              0    x_wing_le                  L

The angle of attack pitches the body (nose up for alpha > 0) about the moment reference point
``x_ref`` on the hull axis; the freestream stays along +x, so the box walls stay parallel to the
flow (slip walls) and lift and drag are the z and x force components.

Defaults describe the laboratory glider of Singh et al. (2017) / Ichihashi et al. (2008) as far
as public sources give it: the length scale 0.213 m (the paper's Re = 1.06e5 at 0.50 m/s) is read
as the hull length, and the span 0.372 m is the soft-wing glider's 0.714 m scaled back by
0.213 / 0.409. Hull diameter, nose and tail shapes, chord, wing position and the moment
reference point are assumptions (README lists them).
"""

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from fsi.errors import ParameterError, check_ranges
from fsi.geometry.naca import Profile, naca4, parse_naca

# Physical group tags: the water volume, then the boundary surfaces.
FLUID = 1
INLET, OUTLET, SIDE, TOP_BOTTOM, SYMMETRY = 11, 12, 13, 14, 15
HULL, WING_RIGHT, WING_LEFT, FIN = 21, 22, 23, 24
BODY_TAGS = (HULL, WING_RIGHT, WING_LEFT, FIN)

PAPER_DOMAIN = {"upstream": 1.5, "side": 1.5, "vertical": 1.5, "downstream": 5.0}
"""The paper's box around the glider, in hull lengths (La = Lb = Lh = 1.5 L, Lf = 5 L)."""


@dataclass
class GliderGeometry:
    """Dimensions of the glider [m, deg]; fractions are of the hull length L.

    Attributes:
        hull_length_m: L, nose to base (0.213: the paper's Re length at 0.50 m/s).
        hull_diameter_m: D (assumption: 0.030, fineness ratio 7.1).
        nose_fraction: length of the ellipsoidal nose / L (assumption: 0.20).
        tail_fraction: length of the tail cone / L (assumption: 0.30).
        base_diameter_fraction: diameter of the blunt base / D (assumption: 0.30).
        span_m: wing span b, tip to tip through the hull (0.372 = 0.714 x 0.213 / 0.409).
        chord_m: wing chord c (assumption: 0.060).
        wing_section: NACA 4-digit code of both wings (validation glider: naca0009).
        wing_le_fraction: x of the root leading edge / L (assumption: 0.35).
        sweep_deg: leading-edge sweep, >= 0 backwards (0).
        incidence_deg: wing incidence to the hull axis, nose up > 0 (paper: 0).
        fin: a vertical fin on the tail cone (off: the glider is then up-down symmetric).
        fin_height_m: fin height above the hull top (assumption: 0.030).
        fin_chord_m: fin chord (assumption: 0.040), section naca0009, trailing edge at the base.
        moment_ref_fraction: pitching-moment reference point on the hull axis / L (assumption:
            0.50; the paper gives no centre of gravity).
    """

    hull_length_m: float = 0.213
    hull_diameter_m: float = 0.030
    nose_fraction: float = 0.20
    tail_fraction: float = 0.30
    base_diameter_fraction: float = 0.30
    span_m: float = 0.372
    chord_m: float = 0.060
    wing_section: str = "naca0009"
    wing_le_fraction: float = 0.35
    sweep_deg: float = 0.0
    incidence_deg: float = 0.0
    fin: bool = False
    fin_height_m: float = 0.030
    fin_chord_m: float = 0.040
    moment_ref_fraction: float = 0.50

    def __post_init__(self):
        L, D = self.hull_length_m, self.hull_diameter_m
        tip_le = self.wing_le_fraction * L + 0.5 * self.span_m * math.tan(
            math.radians(self.sweep_deg))
        check_ranges("glider", self, {
            "hull_length_m": (L > 0, "> 0 m"),
            "hull_diameter_m": (0 < D < L, f"(0, hull_length_m = {L}) m"),
            "nose_fraction": (0 < self.nose_fraction < 0.5, "(0, 0.5)"),
            "tail_fraction": (0 < self.tail_fraction < 1 - self.nose_fraction,
                              f"(0, 1 - nose_fraction = {1 - self.nose_fraction:.3g})"),
            "base_diameter_fraction": (0 < self.base_diameter_fraction < 1, "(0, 1)"),
            "span_m": (self.span_m > D, f"> hull_diameter_m = {D} m (wings outside the hull)"),
            "chord_m": (0 < self.chord_m < L, f"(0, hull_length_m = {L}) m"),
            "wing_le_fraction": (0 <= self.wing_le_fraction
                                 and self.wing_le_fraction * L + self.chord_m <= L,
                                 f"[0, 1 - chord_m / L = {1 - self.chord_m / L:.3g}] (the root "
                                 "chord on the hull)"),
            "sweep_deg": (0 <= self.sweep_deg < 60, "[0, 60) deg"),
            "incidence_deg": (abs(self.incidence_deg) <= 10, "[-10, 10] deg"),
            "fin_height_m": (self.fin_height_m > 0, "> 0 m"),
            "fin_chord_m": (0 < self.fin_chord_m <= self.tail_fraction * L,
                            f"(0, tail cone length {self.tail_fraction * L:.4g}] m"),
            "moment_ref_fraction": (0 <= self.moment_ref_fraction <= 1, "[0, 1]"),
        })
        if tip_le > 2 * L:
            raise ParameterError("glider.sweep_deg", self.sweep_deg,
                                 "a tip leading edge within 2 hull lengths of the nose")
        naca4(self.wing_section, n=8)  # a valid NACA code

    # -- derived quantities ---------------------------------------------------------------

    @property
    def reference_area_m2(self) -> float:
        """S = b c, the wing planform through the hull (the coefficients' area)."""
        return self.span_m * self.chord_m

    @property
    def up_down_symmetric(self) -> bool:
        """Whether the glider is its own mirror image in the plane z = 0 of its body axes.

        It is without a fin, at zero incidence and with an uncambered section; then its flow
        at -alpha is that at alpha mirrored: C_L and C_M odd in alpha, C_D even.
        """
        return not self.fin and self.incidence_deg == 0 and parse_naca(self.wing_section)[0] == 0

    @property
    def moment_ref(self) -> np.ndarray:
        """Moment reference point (on the hull axis) in body axes [m]."""
        return np.array([self.moment_ref_fraction * self.hull_length_m, 0.0, 0.0])

    def scaled(self, factor: float) -> "GliderGeometry":
        """The same glider with every length multiplied by ``factor``."""
        if not factor > 0:
            raise ParameterError("scale", factor, "> 0")
        d = asdict(self)
        for key in ("hull_length_m", "hull_diameter_m", "span_m", "chord_m", "fin_height_m",
                    "fin_chord_m"):
            d[key] *= factor
        return GliderGeometry(**d)

    def hull_radius(self, x: np.ndarray) -> np.ndarray:
        """Hull radius at body x [m] (0 outside the hull)."""
        x = np.asarray(x, dtype=float)
        L, R = self.hull_length_m, 0.5 * self.hull_diameter_m
        a, t = self.nose_fraction * L, self.tail_fraction * L
        rb = self.base_diameter_fraction * R
        nose = R * np.sqrt(np.clip(1 - ((x - a) / a) ** 2, 0, 1))
        tail = R + (rb - R) * (x - (L - t)) / t
        r = np.where(x < a, nose, np.where(x > L - t, tail, R))
        return np.where((x >= 0) & (x <= L), r, 0.0)


@dataclass
class GliderDomain:
    """The water box in hull lengths L, measured from the body's extent.

    ``upstream`` from the nose, ``downstream`` from the base, ``side`` from the wing tips,
    ``vertical`` from the hull (or fin) top and bottom. The paper's box is the smallest allowed:
    1.5, 5, 1.5, 1.5.
    """

    upstream: float = 1.5
    downstream: float = 5.0
    side: float = 1.5
    vertical: float = 1.5

    def __post_init__(self):
        check_ranges("domain", self, {
            key: (getattr(self, key) >= minimum, f">= {minimum} hull lengths (the paper's box)")
            for key, minimum in PAPER_DOMAIN.items()})


@dataclass
class GliderMesh:
    """Tetrahedral mesh sizes, as fractions of the chord c (near the wings) or of L.

    Attributes:
        wing_size: cell size on the wings / c.
        edge_size: cell size at the wings' leading and trailing edges / c (0: the wing
            size). The leading-edge radius of a 9 % section is 0.009 c, under one coarse
            wing cell.
        hull_size: cell size on the hull / L.
        wake_size: cell size in the wake box behind the wings and hull / c.
        far_size: cell size at the box walls / L.
        growth: cell-size growth per unit distance from the body (dimensionless slope).
        wake_length: length of the refined wake behind the base / L.
    """

    wing_size: float = 0.03
    edge_size: float = 0.0
    hull_size: float = 0.02
    wake_size: float = 0.3
    far_size: float = 0.5
    growth: float = 0.25
    wake_length: float = 1.0

    def __post_init__(self):
        check_ranges("mesh", self, {
            "wing_size": (0 < self.wing_size <= 1, "(0, 1] chords"),
            "edge_size": (0 <= self.edge_size <= self.wing_size,
                          "[0, wing_size] chords (0: the wing size)"),
            "hull_size": (0 < self.hull_size <= 0.5, "(0, 0.5] hull lengths"),
            "wake_size": (self.wake_size > 0, "> 0 chords"),
            "far_size": (self.far_size > 0, "> 0 hull lengths"),
            "growth": (0 < self.growth <= 2, "(0, 2]"),
            "wake_length": (self.wake_length >= 0, ">= 0 hull lengths"),
        })


MESH_PRESETS = {
    "tiny": GliderMesh(wing_size=0.35, hull_size=0.10, wake_size=1.2, far_size=1.0,
                       growth=0.5, wake_length=0.0),
    "coarse": GliderMesh(edge_size=0.01),
    "default": GliderMesh(wing_size=0.02, edge_size=0.007, hull_size=0.014, wake_size=0.2,
                          far_size=0.4, growth=0.2),
    "fine": GliderMesh(wing_size=0.014, edge_size=0.005, hull_size=0.01, wake_size=0.14,
                       far_size=0.3, growth=0.15),
    "xfine": GliderMesh(wing_size=0.01, edge_size=0.0035, hull_size=0.007, wake_size=0.1,
                        far_size=0.25, growth=0.11),
}
"""``tiny`` is for tests only; ``coarse`` runs on 2 cores with the LU solver; ``default``,
``fine`` and ``xfine`` (each about 0.7 times the sizes of the one before) run on 2 cores with
the ILU solver (``GliderCase.linear_solver``) or the LU out of core, or on larger machines
under ``mpiexec -n N``."""


def mesh_preset(name: str) -> GliderMesh:
    """The mesh sizes of a preset (``tiny``, ``coarse``, ``default``, ``fine``, ``xfine``)."""
    if name not in MESH_PRESETS:
        raise ParameterError("preset", name, "|".join(MESH_PRESETS))
    return MESH_PRESETS[name]


@dataclass
class GliderModel:
    """What is meshed: the glider, its wing sections, the pitch and the box.

    Attributes:
        glider: dimensions.
        alpha_deg: angle of attack (body pitched nose up about the moment reference point).
        sections: optional (right, left) wing sections replacing ``glider.wing_section``, each a
            :class:`~fsi.geometry.naca.Profile` with its leading edge at (0, 0) and chord along
            +x (e.g. deformed soft-wing profiles); a profile's y is the body z.
        half: mesh only y >= 0 with a symmetry plane (both wings alike, no sideslip).
        domain: the box.
    """

    glider: GliderGeometry = field(default_factory=GliderGeometry)
    alpha_deg: float = 0.0
    sections: tuple | None = None
    half: bool = True
    domain: GliderDomain = field(default_factory=GliderDomain)

    def __post_init__(self):
        if not -20 <= self.alpha_deg <= 20:
            raise ParameterError("alpha_deg", self.alpha_deg, "[-20, 20] deg")
        if self.half and self.sections is not None and not _same_profile(*self.sections):
            raise ParameterError("half", True, "False when the two wings differ",
                                 "a symmetry plane needs mirror-image wings")
        self.check_sections()

    def scaled(self, factor: float) -> "GliderModel":
        """The same model with the glider and its sections scaled by ``factor``."""
        sections = None if self.sections is None else tuple(
            Profile(p.upper * factor, p.lower * factor, p.closed_te) for p in self.sections)
        return GliderModel(self.glider.scaled(factor), self.alpha_deg, sections, self.half,
                           self.domain)

    def wing_profiles(self) -> tuple[Profile, Profile]:
        if self.sections is not None:
            return self.sections
        p = naca4(self.glider.wing_section, n=60, chord=self.glider.chord_m)
        return p, p

    def check_sections(self) -> None:
        """Wing sections must have the glider's chord (the reference length) within 1 %."""
        for side, p in zip(("right", "left"), self.wing_profiles(), strict=True):
            if abs(p.chord / self.glider.chord_m - 1) > 0.01:
                raise ParameterError(f"sections.{side}.chord", p.chord,
                                     f"glider.chord_m = {self.glider.chord_m} m within 1 %")


def _same_profile(a: Profile, b: Profile) -> bool:
    return (a.upper.shape == b.upper.shape and a.lower.shape == b.lower.shape
            and np.allclose(a.upper, b.upper) and np.allclose(a.lower, b.lower))


# -- OpenCASCADE construction ------------------------------------------------------------------

def _section_wire(occ, profile: Profile, x_le: float, y: float, incidence_deg: float,
                  x_pivot: float) -> int:
    """A closed wire of ``profile`` in the plane y = const, pitched by the incidence."""
    a = math.radians(incidence_deg)
    pitched = []
    for surface in (profile.upper, profile.lower):
        # nose up about (x_pivot, 0): x' = x0 + (x - x0) cos a + z sin a, z' = ...
        dx, zs = x_le + surface[:, 0] - x_pivot, surface[:, 1]
        pitched.append(np.column_stack([x_pivot + dx * math.cos(a) + zs * math.sin(a),
                                        -dx * math.sin(a) + zs * math.cos(a)]))
    upper, lower = pitched
    le = occ.addPoint(upper[0, 0], y, upper[0, 1])
    te_u = occ.addPoint(upper[-1, 0], y, upper[-1, 1])
    up = [le] + [occ.addPoint(px, y, pz) for px, pz in upper[1:-1]] + [te_u]
    if profile.closed_te:
        te_l = te_u
    else:
        te_l = occ.addPoint(lower[-1, 0], y, lower[-1, 1])
    lo = [le] + [occ.addPoint(px, y, pz) for px, pz in lower[1:-1]] + [te_l]
    curves = [occ.addSpline(up)]
    if not profile.closed_te:
        curves.append(occ.addLine(te_u, te_l))
    curves.append(occ.addSpline(lo[::-1]))
    return occ.addWire(curves)


def _wing(occ, g: GliderGeometry, profile: Profile, side: int) -> list:
    """One wing from the centre plane to the tip at y = side * b / 2, as OCC volumes."""
    x_le = g.wing_le_fraction * g.hull_length_m
    x_pivot = x_le + 0.25 * profile.chord
    tip_dx = 0.5 * g.span_m * math.tan(math.radians(g.sweep_deg))
    root = _section_wire(occ, profile, x_le, 0.0, g.incidence_deg, x_pivot)
    tip = _section_wire(occ, profile, x_le + tip_dx, side * 0.5 * g.span_m, g.incidence_deg,
                        x_pivot + tip_dx)
    return occ.addThruSections([root, tip], makeSolid=True, makeRuled=True)


def _hull(occ, g: GliderGeometry) -> list:
    L, R = g.hull_length_m, 0.5 * g.hull_diameter_m
    a, t = g.nose_fraction * L, g.tail_fraction * L
    nose = occ.addSphere(a, 0, 0, R)
    occ.dilate([(3, nose)], a, 0, 0, a / R, 1, 1)
    mid = occ.addCylinder(a, 0, 0, L - t - a, 0, 0, R)
    tail = occ.addCone(L - t, 0, 0, t, 0, 0, R, g.base_diameter_fraction * R)
    return [(3, nose), (3, mid), (3, tail)]


def _fin(occ, g: GliderGeometry) -> list:
    L, R = g.hull_length_m, 0.5 * g.hull_diameter_m
    p = naca4("naca0009", n=40, chord=g.fin_chord_m)
    x_le = L - g.fin_chord_m
    wires = []
    for z in (0.0, R + g.fin_height_m):
        pts_u = [occ.addPoint(x_le + x, y, z) for x, y in p.upper]
        pts_l = [pts_u[0]] + [occ.addPoint(x_le + x, y, z) for x, y in p.lower[1:-1]] \
            + [pts_u[-1]]
        wires.append(occ.addWire([occ.addSpline(pts_u), occ.addSpline(pts_l[::-1])]))
    return occ.addThruSections(wires, makeSolid=True, makeRuled=True)


def body_extent(model: GliderModel) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lo, hi) of the pitched body [m] (from its defining points)."""
    g = model.glider
    L, R = g.hull_length_m, 0.5 * g.hull_diameter_m
    tip_dx = 0.5 * g.span_m * math.tan(math.radians(g.sweep_deg))
    x_le = g.wing_le_fraction * L
    pts = [(0, 0, -R), (0, 0, R), (L, 0, -R), (L, 0, R), (x_le, 0, 0),
           (x_le + tip_dx + g.chord_m, 0, 0), (x_le + tip_dx, 0, 0.1 * g.chord_m),
           (x_le + tip_dx, 0, -0.1 * g.chord_m)]
    if g.fin:
        pts += [(L - g.fin_chord_m, 0, R + g.fin_height_m), (L, 0, R + g.fin_height_m)]
    pts = np.array(pts, dtype=float)
    a = math.radians(model.alpha_deg)
    x0 = g.moment_ref
    d = pts - x0
    rot = np.column_stack([x0[0] + d[:, 0] * math.cos(a) + d[:, 2] * math.sin(a),
                           np.zeros(len(pts)),
                           x0[2] - d[:, 0] * math.sin(a) + d[:, 2] * math.cos(a)])
    lo = rot.min(axis=0)
    hi = rot.max(axis=0)
    lo[1], hi[1] = -0.5 * g.span_m, 0.5 * g.span_m
    return lo, hi


def build_glider(gmsh_model, model: GliderModel, mesh: GliderMesh) -> dict:
    """Create the water box minus the pitched glider, its physical groups and its mesh.

    Returns:
        what was meshed: {"box_lo_m", "box_hi_m", "surfaces": {tag: count}}.
    """
    import gmsh

    occ = gmsh_model.occ
    g, dom = model.glider, model.domain
    L = g.hull_length_m
    right, left = model.wing_profiles()
    parts = _hull(occ, g) + _wing(occ, g, right, +1)
    if not model.half:
        parts += _wing(occ, g, left, -1)
    if g.fin:
        parts += _fin(occ, g)
    body, _ = occ.fuse(parts[:1], parts[1:])
    occ.rotate(body, *g.moment_ref, 0, 1, 0, math.radians(model.alpha_deg))
    lo, hi = body_extent(model)
    box_lo = np.array([lo[0] - dom.upstream * L, lo[1] - dom.side * L, lo[2] - dom.vertical * L])
    box_hi = np.array([hi[0] + dom.downstream * L, hi[1] + dom.side * L,
                       hi[2] + dom.vertical * L])
    if model.half:
        box_lo[1] = 0.0
    box = occ.addBox(*box_lo, *(box_hi - box_lo))
    fluid, _ = occ.cut([(3, box)], body)
    occ.synchronize()
    if len(fluid) != 1:
        raise ParameterError("glider", "geometry", "one connected water volume",
                             f"the boolean cut gave {len(fluid)} volumes")
    groups = _classify(gmsh_model, model, box_lo, box_hi)
    gmsh_model.addPhysicalGroup(3, [fluid[0][1]], FLUID, "water")
    names = {INLET: "inlet", OUTLET: "outlet", SIDE: "side", TOP_BOTTOM: "top_bottom",
             SYMMETRY: "symmetry", HULL: "hull", WING_RIGHT: "wing_right",
             WING_LEFT: "wing_left", FIN: "fin"}
    for tag, surfaces in groups.items():
        if surfaces:
            gmsh_model.addPhysicalGroup(2, surfaces, tag, names[tag])
    _size_field(gmsh_model, model, mesh, groups, box_hi)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Algorithm", 6)
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)
    gmsh.option.setNumber("Mesh.Optimize", 1)
    gmsh_model.mesh.generate(3)
    return {"box_lo_m": box_lo.tolist(), "box_hi_m": box_hi.tolist(),
            "surfaces": {names[t]: len(s) for t, s in groups.items() if s}}


def _classify(gmsh_model, model: GliderModel, box_lo, box_hi) -> dict:
    """Tag each boundary surface of the water volume.

    Box faces by their plane, body parts by where their centre lies in body axes.
    """
    g = model.glider
    tol = 1e-4 * g.hull_length_m  # OCC bounding boxes are padded by the shape tolerance
    groups = {t: [] for t in (INLET, OUTLET, SIDE, TOP_BOTTOM, SYMMETRY, *BODY_TAGS)}
    for _, s in gmsh_model.getEntities(2):
        lo = np.array(gmsh_model.getBoundingBox(2, s)[:3])
        hi = np.array(gmsh_model.getBoundingBox(2, s)[3:])
        if hi[0] - lo[0] < tol and abs(lo[0] - box_lo[0]) < tol:
            groups[INLET].append(s)
        elif hi[0] - lo[0] < tol and abs(lo[0] - box_hi[0]) < tol:
            groups[OUTLET].append(s)
        elif hi[1] - lo[1] < tol and abs(lo[1]) < tol and model.half:
            groups[SYMMETRY].append(s)
        elif hi[1] - lo[1] < tol and (abs(lo[1] - box_lo[1]) < tol
                                      or abs(lo[1] - box_hi[1]) < tol):
            groups[SIDE].append(s)
        elif hi[2] - lo[2] < tol and (abs(lo[2] - box_lo[2]) < tol
                                      or abs(lo[2] - box_hi[2]) < tol):
            groups[TOP_BOTTOM].append(s)
        else:
            groups[_body_part(gmsh_model, g, model.alpha_deg, s)].append(s)
    return groups


def _body_part(gmsh_model, g: GliderGeometry, alpha_deg: float, surface: int) -> int:
    """HULL, WING_RIGHT, WING_LEFT or FIN: the part a body surface belongs to, by its centre."""
    R = 0.5 * g.hull_diameter_m
    a = math.radians(alpha_deg)
    c = np.array(gmsh_model.occ.getCenterOfMass(2, surface)) - g.moment_ref
    z_body = c[0] * math.sin(a) + c[2] * math.cos(a)  # back to body axes (undo the pitch)
    bounds = gmsh_model.getBoundingBox(2, surface)
    if abs(c[1]) > 1.02 * R:
        return WING_RIGHT if c[1] > 0 else WING_LEFT
    if g.fin and z_body > 1.02 * R and bounds[4] - bounds[1] < 0.5 * R:
        return FIN
    return HULL


def wetted_areas_m2(model: GliderModel) -> dict[str, float]:
    """The wetted area of each part of the whole glider [m^2], from its OpenCASCADE faces.

    The body is fused as for meshing, so the wing roots inside the hull and the hull under
    the roots are not counted, and the wing tips are; faces are assigned to parts by the rule
    that tags the mesh. Both wings are counted whether or not ``model.half`` is set.

    Returns:
        {"hull", "wing_right", "wing_left"[, "fin"], "total"}.
    """
    from fsi.geometry.meshing import gmsh_session

    g = model.glider
    right, left = model.wing_profiles()
    names = {HULL: "hull", WING_RIGHT: "wing_right", WING_LEFT: "wing_left", FIN: "fin"}
    with gmsh_session() as gm:
        occ = gm.occ
        parts = _hull(occ, g) + _wing(occ, g, right, +1) + _wing(occ, g, left, -1)
        if g.fin:
            parts += _fin(occ, g)
        body, _ = occ.fuse(parts[:1], parts[1:])
        occ.synchronize()
        areas = {names[t]: 0.0 for t in BODY_TAGS if t != FIN or g.fin}
        for _, s in gm.getBoundary(body, oriented=False):
            areas[names[_body_part(gm, g, 0.0, s)]] += occ.getMass(2, s)
    areas["total"] = sum(areas.values())
    return areas


def _wing_edges(gmsh_model, surfaces: list[int]) -> list[int]:
    """The spanwise curves of the wing surfaces: their leading and trailing edges.

    A curve whose bounding box is longer in y than 10 times its extent in x and z.
    """
    curves = {abs(c) for _, c in gmsh_model.getBoundary([(2, s) for s in surfaces],
                                                          combined=False, oriented=False)}
    edges = []
    for c in sorted(curves):
        x0, y0, z0, x1, y1, z1 = gmsh_model.getBoundingBox(1, c)
        if y1 - y0 > 10 * max(x1 - x0, z1 - z0):
            edges.append(c)
    return edges


def _size_field(gmsh_model, model: GliderModel, mesh: GliderMesh, groups: dict, box_hi):
    """Cell size: fine on the body, growing linearly with the distance, refined in the wake."""
    from fsi.geometry.meshing import distance_size_field

    g = model.glider
    L, c = g.hull_length_m, g.chord_m
    f = gmsh_model.mesh.field
    h_far = mesh.far_size * L
    fields = []
    for tags, h in (((WING_RIGHT, WING_LEFT), mesh.wing_size * c),
                    ((HULL, FIN), mesh.hull_size * L)):
        surfaces = [s for t in tags for s in groups[t]]
        if surfaces:
            fields.append(distance_size_field(gmsh_model, "SurfacesList", surfaces, h,
                                              mesh.growth, h_far, sampling=30))
    if 0 < mesh.edge_size < mesh.wing_size:
        edges = _wing_edges(gmsh_model, [s for t in (WING_RIGHT, WING_LEFT) for s in groups[t]])
        if edges:
            fields.append(distance_size_field(gmsh_model, "CurvesList", edges,
                                              mesh.edge_size * c, mesh.growth, h_far))
    if mesh.wake_length > 0:
        lo, hi = body_extent(model)
        wake = f.add("Box")
        f.setNumber(wake, "VIn", mesh.wake_size * c)
        f.setNumber(wake, "VOut", h_far)
        f.setNumber(wake, "XMin", lo[0] + 0.5 * L)
        f.setNumber(wake, "XMax", hi[0] + mesh.wake_length * L)
        f.setNumber(wake, "YMin", -0.5 * g.span_m - 0.5 * c)
        f.setNumber(wake, "YMax", 0.5 * g.span_m + 0.5 * c)
        f.setNumber(wake, "ZMin", lo[2] - 0.5 * c)
        f.setNumber(wake, "ZMax", hi[2] + 0.5 * c)
        f.setNumber(wake, "Thickness", 0.5 * L)
        fields.append(wake)
    both = f.add("Min")
    f.setNumbers(both, "FieldsList", fields)
    f.setAsBackgroundMesh(both)
