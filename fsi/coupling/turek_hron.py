r"""Turek & Hron (2006) FSI benchmark: an elastic flap behind a cylinder in a channel.

Channel 2.5 x 0.41 m, cylinder of radius 0.05 m at (0.2, 0.2), flap 0.35 x 0.02 m clamped to
the cylinder, point A = (0.6, 0.2) at its free end; St Venant-Kirchhoff solid (the benchmark's
law), parabolic inflow :math:`U(y) = 1.5\,\bar U\,y(H - y)/(H/2)^2`. Drag and lift are the
forces on cylinder and flap together [N/m]. Reference values: ``benchmarks.json``.

* CSM1: the flap alone under gravity :math:`g = 2` m/s^2 (static, large deflection).
* CFD1: the rigid geometry, steady flow at Re 20.
* FSI1: the steady coupled problem at Re 20 (static aeroelastic equilibrium).

The fluid and solid meshes are built separately and do not match on the interface.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from fsi.coupling.accelerators import CouplingSettings
from fsi.coupling.meshmotion import MeshMotion
from fsi.coupling.partitioned import CouplingError, CouplingResult, PartitionedFSI
from fsi.data import benchmarks
from fsi.errors import ParameterError
from fsi.fluid.interface import FlowInterface
from fsi.fluid.ns import FlowSettings, IncompressibleFlow, Inlet, Outlet, Wall
from fsi.geometry.meshing import mesh_from_gmsh
from fsi.parallel import evaluate
from fsi.solid.interface import SolidInterface
from fsi.solid.materials import StVenantKirchhoff
from fsi.solid.solver import HyperelasticSolid, SolverSettings

log = logging.getLogger("fsi.coupling")

L, H = 2.5, 0.41
CENTRE, RADIUS = (0.2, 0.2), 0.05
FLAP_END, FLAP_HALF = 0.6, 0.01
POINT_A = (0.6, 0.2)
INLET, OUTLET, WALLS, CYLINDER, FLAP = 1, 2, 3, 4, 5  # fluid facets
CLAMP, WET = 1, 2  # solid facets

MESHES = {  # (fluid far, fluid at the body, solid) cell sizes [m]
    "coarse": (0.04, 0.006, 0.005),
    "default": (0.02, 0.003, 0.0025),
    "fine": (0.01, 0.0015, 0.00125),
}


@dataclass
class TurekHronMesh:
    """Cell sizes [m] of the fluid far away, of the fluid at cylinder and flap, of the solid."""

    h_far_m: float = 0.02
    h_body_m: float = 0.003
    h_solid_m: float = 0.0025

    @classmethod
    def preset(cls, name: str) -> "TurekHronMesh":
        if name not in MESHES:
            raise ParameterError("--mesh", name, "|".join(MESHES))
        return cls(*MESHES[name])

    def __post_init__(self):
        if not 0 < self.h_body_m <= self.h_far_m <= 0.1:
            raise ParameterError("mesh.h_body_m / h_far_m", (self.h_body_m, self.h_far_m),
                                 "0 < h_body_m <= h_far_m <= 0.1 m")
        if not 0 < self.h_solid_m <= 0.01:
            raise ParameterError("mesh.h_solid_m", self.h_solid_m, "(0, 0.01] m")


def _flap(occ):
    rect = occ.addRectangle(CENTRE[0], CENTRE[1] - FLAP_HALF, 0, FLAP_END - CENTRE[0],
                            2 * FLAP_HALF)
    disk = occ.addDisk(*CENTRE, 0, RADIUS, RADIUS)
    return rect, disk


def _size_field(model, curves, h_min, h_max, dist_max):
    import gmsh

    dist = model.mesh.field.add("Distance")
    model.mesh.field.setNumbers(dist, "CurvesList", curves)
    model.mesh.field.setNumber(dist, "Sampling", 400)
    thr = model.mesh.field.add("Threshold")
    model.mesh.field.setNumber(thr, "InField", dist)
    model.mesh.field.setNumber(thr, "SizeMin", h_min)
    model.mesh.field.setNumber(thr, "SizeMax", h_max)
    model.mesh.field.setNumber(thr, "DistMin", 0.0)
    model.mesh.field.setNumber(thr, "DistMax", dist_max)
    model.mesh.field.setAsBackgroundMesh(thr)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.Algorithm", 6)


def fluid_mesh(opts: TurekHronMesh, comm=MPI.COMM_WORLD):
    """Channel minus cylinder and flap; quadratic geometry (curved cylinder)."""

    def build(model):
        occ = model.occ
        channel = occ.addRectangle(0, 0, 0, L, H)
        rect, disk = _flap(occ)
        body, _ = occ.fuse([(2, rect)], [(2, disk)])
        fluid, _ = occ.cut([(2, channel)], body)
        occ.synchronize()
        model.addPhysicalGroup(2, [fluid[0][1]], 1, "fluid")
        groups = {INLET: [], OUTLET: [], WALLS: [], CYLINDER: [], FLAP: []}
        for _, tag in model.getBoundary(fluid, oriented=False):
            x, y, _ = occ.getCenterOfMass(1, tag)
            if np.isclose(x, 0.0):
                groups[INLET].append(tag)
            elif np.isclose(x, L):
                groups[OUTLET].append(tag)
            elif np.isclose(y, 0.0) or np.isclose(y, H):
                groups[WALLS].append(tag)
            elif x > CENTRE[0] + RADIUS - 1e-3 and (np.isclose(abs(y - CENTRE[1]), FLAP_HALF)
                                                      or np.isclose(x, FLAP_END)):
                groups[FLAP].append(tag)
            else:
                groups[CYLINDER].append(tag)
        names = {INLET: "inlet", OUTLET: "outlet", WALLS: "walls", CYLINDER: "cylinder",
                 FLAP: "flap"}
        for key, tags in groups.items():
            model.addPhysicalGroup(1, tags, key, names[key])
        _size_field(model, groups[CYLINDER] + groups[FLAP], opts.h_body_m, opts.h_far_m, 0.3)
        model.mesh.generate(2)
        model.mesh.setOrder(2)

    return mesh_from_gmsh(build, comm, gdim=2)


def solid_mesh(opts: TurekHronMesh, comm=MPI.COMM_WORLD):
    """The flap: rectangle minus the cylinder (its clamped end is the cylinder's arc)."""

    def build(model):
        occ = model.occ
        rect, disk = _flap(occ)
        flap, _ = occ.cut([(2, rect)], [(2, disk)])
        occ.synchronize()
        model.addPhysicalGroup(2, [flap[0][1]], 1, "flap")
        clamp, wet = [], []
        for _, tag in model.getBoundary(flap, oriented=False):
            x, _, _ = occ.getCenterOfMass(1, tag)
            (clamp if x < CENTRE[0] + RADIUS else wet).append(tag)
        model.addPhysicalGroup(1, clamp, CLAMP, "clamp")
        model.addPhysicalGroup(1, wet, WET, "wet")
        import gmsh

        gmsh.option.setNumber("Mesh.MeshSizeMin", opts.h_solid_m)
        gmsh.option.setNumber("Mesh.MeshSizeMax", opts.h_solid_m)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        model.mesh.generate(2)
        model.mesh.setOrder(2)

    return mesh_from_gmsh(build, comm, gdim=2)


def _parameters(case: str) -> tuple[dict, dict]:
    """(parameters, reference results) of a case; CFD1 is FSI1's fluid at its own U_mean."""
    ref = benchmarks()["turek_hron_2006"]
    if case == "CFD1":
        return {**ref["parameters"]["FSI1"], "Umean": ref["results"]["CFD1"]["Umean"]}, \
            ref["results"]["CFD1"]
    return ref["parameters"][case], ref["results"][case]


def _solid(opts: TurekHronMesh, params: dict, comm):
    data = solid_mesh(opts, comm)
    E = 2 * params["mu_s"] * (1 + params["nu_s"])
    solid = HyperelasticSolid(data.mesh, {None: StVenantKirchhoff(E, params["nu_s"])},
                              facet_tags=data.facet_tags,
                              settings=SolverSettings(formulation="displacement", degree=2,
                                                      load_steps=4, atol_factor=1e-14))
    solid.clamp(CLAMP)
    return solid, data


def _point_A(solid: HyperelasticSolid) -> np.ndarray:
    # a hair inside the flap's end, so the point is found in a cell on every partition
    return evaluate(solid.displacement(), np.array([[POINT_A[0] - 1e-9, POINT_A[1]]]))[0]


def csm1(opts: TurekHronMesh | None = None, comm=MPI.COMM_WORLD) -> dict:
    """CSM1: the flap under its own weight, rho_s g = 1000 * 2 N/m^3 downwards."""
    opts = opts or TurekHronMesh()
    params, ref = _parameters("CSM1")
    t0 = time.perf_counter()
    solid, _ = _solid(opts, params, comm)
    gravity = fem.Constant(solid.mesh, np.zeros(2))
    solid.add_body_force(gravity)
    rho_g = params["rho_s"] * params["g"]

    def set_load(s):
        gravity.value[:] = (0.0, -s * rho_g)

    records = solid.continuation(set_load, label="gravity")
    uA = _point_A(solid)
    return {"case": "CSM1", "ux_A_m": float(uA[0]), "uy_A_m": float(uA[1]),
            "ux_A_ref_m": ref["ux_A_m"], "uy_A_ref_m": ref["uy_A_m"],
            "uy_A_rel_error": float(uA[1] / ref["uy_A_m"] - 1),
            "ux_A_rel_error": float(uA[0] / ref["ux_A_m"] - 1),
            "load_steps": len(records), "solid_dofs": solid.num_dofs,
            "coupling_iterations": 0, "accelerator": None,
            "wall_time_s": time.perf_counter() - t0}


def _flow(opts: TurekHronMesh, params: dict, comm):
    data = fluid_mesh(opts, comm)
    Umean = params["Umean"]

    def inflow(x):
        return np.vstack([1.5 * Umean * x[1] * (H - x[1]) / (H / 2) ** 2, np.zeros(x.shape[1])])

    flow = IncompressibleFlow(
        data.mesh, data.facet_tags, params["nu_f"],
        [Inlet(INLET, inflow), Wall(WALLS), Wall(CYLINDER), Wall(FLAP), Outlet(OUTLET)],
        FlowSettings(cfl_initial=1e3, steady_rtol=1e-11, steady_atol=1e-13))
    return flow, data


def _body_forces(flow, rho):
    f = flow.forces((CYLINDER, FLAP), rho=rho)
    return f["Fx"], f["Fy"]


def cfd1(opts: TurekHronMesh | None = None, comm=MPI.COMM_WORLD) -> dict:
    """CFD1: steady flow at Re 20 around the rigid cylinder and flap."""
    opts = opts or TurekHronMesh()
    params, ref = _parameters("CFD1")
    t0 = time.perf_counter()
    flow, _ = _flow(opts, params, comm)
    report = flow.solve_steady()
    drag, lift = _body_forces(flow, params["rho_f"])
    return {"case": "CFD1", "drag": drag, "lift": lift, "drag_ref": ref["drag"],
            "lift_ref": ref["lift"], "drag_rel_error": drag / ref["drag"] - 1,
            "lift_rel_error": lift / ref["lift"] - 1, "converged": report.converged,
            "fluid_dofs": flow.num_dofs(), "coupling_iterations": 0, "accelerator": None,
            "wall_time_s": time.perf_counter() - t0}


def build_fsi1(opts: TurekHronMesh, coupling: CouplingSettings, comm=MPI.COMM_WORLD):
    """The FSI1 flow, structure and driver, the rigid steady flow solved (the first iterate).

    Returns:
        (driver, flow, solid).
    """
    params, _ = _parameters("FSI1")
    flow, fdata = _flow(opts, params, comm)
    solid, _ = _solid(opts, params, comm)
    traction = solid.add_traction(WET)
    motion = MeshMotion(fdata.mesh, fdata.facet_tags, (FLAP,))
    log.info("FSI1: fluid %d dofs, solid %d dofs, %s", flow.num_dofs(), solid.num_dofs,
             coupling.accelerator)
    flow.solve_steady()
    driver = PartitionedFSI(FlowInterface(flow, motion, (FLAP,), params["rho_f"]),
                            SolidInterface(solid, traction, (WET,)), coupling, comm)
    return driver, flow, solid


def fsi1(opts: TurekHronMesh | None = None, coupling: CouplingSettings | None = None,
         comm=MPI.COMM_WORLD) -> dict:
    """FSI1: steady coupled flap at Re 20, Dirichlet-Neumann with the chosen accelerator."""
    opts = opts or TurekHronMesh()
    coupling = coupling or CouplingSettings()
    params, ref = _parameters("FSI1")
    t0 = time.perf_counter()
    driver, flow, solid = build_fsi1(opts, coupling, comm)
    try:
        result = driver.solve_static(flow_is_current=True)
    except CouplingError as exc:  # report what was reached: the last iterate is kept
        log.error("FSI1: %s", exc)
        result = CouplingResult(False, len(exc.history), exc.history)
    uA = _point_A(solid)
    drag, lift = _body_forces(flow, params["rho_f"])
    out = {"case": "FSI1", "ux_A_m": float(uA[0]), "uy_A_m": float(uA[1]), "drag": drag,
           "lift": lift, "coupling_iterations": result.iterations,
           "accelerator": coupling.accelerator, "omega": coupling.omega,
           "converged": result.converged,
           "relative_residual": result.history[-1]["relative"],
           "fluid_dofs": flow.num_dofs(), "solid_dofs": solid.num_dofs,
           "interface_points": {"solid": driver.to_fluid.n_solid,
                                "fluid": comm.allreduce(len(driver.flow.force_points))},
           "force_balance": driver.balance(),
           "history": result.history, "wall_time_s": time.perf_counter() - t0}
    for key in ("ux_A_m", "uy_A_m", "drag", "lift"):
        out[f"{key}_ref"] = ref[key]
        out[f"{key}_rel_error"] = out[key] / ref[key] - 1
    return out
