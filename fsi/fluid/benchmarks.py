"""Laminar verification of the flow solver: manufactured solution, Schaefer-Turek, cylinder.

A manufactured solution, Schaefer-Turek 2D-1/2D-2 and the separated steady flow past an
unconfined cylinder.

Schaefer & Turek (1996) "Benchmark computations of laminar flow around a cylinder": a 2.2 x
0.41 m channel, a cylinder of diameter 0.1 m centred at (0.2, 0.2), parabolic inflow, nu = 1e-3.
Coefficients c = 2 F / (rho U_mean^2 D), delta_p = p(0.15, 0.2) - p(0.25, 0.2).

Dennis & Chang (1970): the steady flow past a cylinder in uniform flow at Re = U D / nu = 40
separates 53.8 deg from the rear stagnation point and closes its wake 2.345 D behind the
cylinder; the check of :meth:`~fsi.fluid.ns.IncompressibleFlow.reversed_flow`.
"""

import logging
import math
import time
from dataclasses import dataclass

import dolfinx
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fsi.data import benchmarks
from fsi.errors import ParameterError
from fsi.fluid.ns import (
    FlowSettings,
    IncompressibleFlow,
    Inlet,
    Outlet,
    Slip,
    Traction,
    Wall,
    grad_div_for,
)
from fsi.geometry.meshing import mesh_from_gmsh, size_growing_from
from fsi.parallel import evaluate

log = logging.getLogger("fsi.fluid")

INLET, OUTLET, WALLS, CYLINDER = 1, 2, 3, 4
FLUID = 1


# -- manufactured solution -------------------------------------------------------------------


def manufactured(n: int, nu: float = 0.01, degree: int = 2, comm=MPI.COMM_WORLD) -> dict:
    r"""Steady Navier-Stokes with a manufactured divergence-free solution on the unit square.

    :math:`\mathbf u = (\sin^2\pi x\,\sin 2\pi y,\; -\sin 2\pi x\,\sin^2\pi y)`,
    :math:`p = \cos\pi x\cos\pi y`, Re = U L / nu = 1 / nu; the body force is derived by UFL.
    Velocity is prescribed on three sides, the exact traction on x = 1 (so p is determined).

    Returns:
        dict with n, h, num_dofs and the errors u_L2, u_H1 (seminorm), p_L2.
    """
    mesh = dolfinx.mesh.create_unit_square(comm, n, n)
    fdim = mesh.topology.dim - 1
    x = ufl.SpatialCoordinate(mesh)
    pi = math.pi
    u_ex = ufl.as_vector((ufl.sin(pi * x[0]) ** 2 * ufl.sin(2 * pi * x[1]),
                          -ufl.sin(2 * pi * x[0]) * ufl.sin(pi * x[1]) ** 2))
    p_ex = ufl.cos(pi * x[0]) * ufl.cos(pi * x[1])
    sigma = -p_ex * ufl.Identity(2) + 2 * nu * ufl.sym(ufl.grad(u_ex))
    f = ufl.grad(u_ex) * u_ex - ufl.div(sigma)
    mesh.topology.create_connectivity(fdim, 2)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    mid = dolfinx.mesh.compute_midpoints(mesh, fdim, facets)
    values = np.where(np.isclose(mid[:, 0], 1.0), 2, 1).astype(np.int32)
    order = np.argsort(facets)
    tags = dolfinx.mesh.meshtags(mesh, fdim, facets[order], values[order])

    def exact_u(y):
        return np.vstack([np.sin(pi * y[0]) ** 2 * np.sin(2 * pi * y[1]),
                          -np.sin(2 * pi * y[0]) * np.sin(pi * y[1]) ** 2])

    n_vec = ufl.as_vector((1.0, 0.0))
    flow = IncompressibleFlow(
        mesh, tags, nu, [Inlet(1, exact_u), Traction(2, sigma * n_vec)],
        FlowSettings(degree=degree, cfl_initial=1e3,
                     grad_div=grad_div_for(degree)),
        body_force=f)
    # Re = 100 has more than one steady state on coarse meshes: start from the interpolant
    # of the manufactured one (this tests the discretisation, not the globalisation)
    u0 = fem.Function(flow.V)
    u0.interpolate(exact_u)
    flow.w.x.array[flow._V_to_W] = u0.x.array
    report = flow.solve_steady()
    u, p = ufl.split(flow.w)

    def norm(expr):
        return math.sqrt(comm.allreduce(fem.assemble_scalar(fem.form(
            expr * ufl.dx(metadata={"quadrature_degree": 2 * degree + 4}))), op=MPI.SUM))

    return {"n": n, "h": 1.0 / n, "num_dofs": flow.num_dofs(), "converged": report.converged,
            "u_L2": norm(ufl.inner(u - u_ex, u - u_ex)),
            "u_H1": norm(ufl.inner(ufl.grad(u - u_ex), ufl.grad(u - u_ex))),
            "p_L2": norm((p - p_ex) ** 2)}


# -- Schaefer-Turek ----------------------------------------------------------------------------


@dataclass
class CylinderMesh:
    """Mesh of the Schaefer-Turek channel: size h_m far away, h_cyl_m on the cylinder."""

    h_m: float = 0.02
    h_cyl_m: float = 0.004
    order: int = 2

    def __post_init__(self):
        if not 0 < self.h_cyl_m <= self.h_m <= 0.1:
            raise ParameterError("mesh.h_m / h_cyl_m", (self.h_m, self.h_cyl_m),
                                 "0 < h_cyl_m <= h_m <= 0.1 m")
        if self.order not in (1, 2):
            raise ParameterError("mesh.order", self.order, "1 or 2 (geometry degree)")


def cylinder_channel(mesh_opts: CylinderMesh, comm=MPI.COMM_WORLD, length_m: float = 2.2):
    """Gmsh mesh of the channel with the cylinder hole (triangles, curved edges if order 2)."""
    L, H, c, r = length_m, 0.41, (0.2, 0.2), 0.05

    def build(model):
        occ = model.occ
        rect = occ.addRectangle(0, 0, 0, L, H)
        disk = occ.addDisk(c[0], c[1], 0, r, r)
        fluid, _ = occ.cut([(2, rect)], [(2, disk)])
        occ.synchronize()
        model.addPhysicalGroup(2, [fluid[0][1]], FLUID, "fluid")
        groups = {INLET: [], OUTLET: [], WALLS: [], CYLINDER: []}
        for _, tag in model.getBoundary(fluid, oriented=False):
            com = occ.getCenterOfMass(1, tag)
            if np.isclose(com[0], 0.0):
                groups[INLET].append(tag)
            elif np.isclose(com[0], L):
                groups[OUTLET].append(tag)
            elif np.isclose(com[1], 0.0) or np.isclose(com[1], H):
                groups[WALLS].append(tag)
            else:
                groups[CYLINDER].append(tag)
        names = {INLET: "inlet", OUTLET: "outlet", WALLS: "walls", CYLINDER: "cylinder"}
        for key, tags in groups.items():
            model.addPhysicalGroup(1, tags, key, names[key])
        dist = model.mesh.field.add("Distance")
        model.mesh.field.setNumbers(dist, "CurvesList", groups[CYLINDER])
        model.mesh.field.setNumber(dist, "Sampling", 200)
        thr = model.mesh.field.add("Threshold")
        model.mesh.field.setNumber(thr, "InField", dist)
        model.mesh.field.setNumber(thr, "SizeMin", mesh_opts.h_cyl_m)
        model.mesh.field.setNumber(thr, "SizeMax", mesh_opts.h_m)
        model.mesh.field.setNumber(thr, "DistMin", 0.0)
        model.mesh.field.setNumber(thr, "DistMax", 0.25)
        model.mesh.field.setAsBackgroundMesh(thr)
        import gmsh

        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        model.mesh.generate(2)
        if mesh_opts.order == 2:
            model.mesh.setOrder(2)

    return mesh_from_gmsh(build, comm, gdim=2)


# -- unconfined cylinder: separation ------------------------------------------------------------


@dataclass
class FreeCylinderMesh:
    """Mesh of a cylinder of diameter 1 in a box with slip sides (lengths in diameters D).

    Attributes:
        upstream, downstream, half_width: box extent from the centre [D]; the blockage is
            1 / (2 half_width).
        h_wall: cell size on the cylinder [D].
        growth: cell size gained per unit distance from the cylinder.
        h_far: largest cell size [D].
    """

    upstream: float = 15.0
    downstream: float = 25.0
    half_width: float = 20.0
    h_wall: float = 0.02
    growth: float = 0.15
    h_far: float = 2.0

    def __post_init__(self):
        if not (self.upstream >= 5 and self.downstream >= 5 and self.half_width >= 5):
            raise ParameterError("free_cylinder.upstream/downstream/half_width",
                                 (self.upstream, self.downstream, self.half_width), ">= 5 D")
        if not 0 < self.h_wall <= 0.1:
            raise ParameterError("free_cylinder.h_wall", self.h_wall, "(0, 0.1] D")
        if not (self.growth > 0 and self.h_far >= self.h_wall):
            raise ParameterError("free_cylinder.growth/h_far", (self.growth, self.h_far),
                                 "growth > 0, h_far >= h_wall")


def free_cylinder_mesh(opts: FreeCylinderMesh, comm=MPI.COMM_WORLD):
    """Gmsh mesh of the box with the cylinder (centre at the origin, D = 1) as a hole.

    Tags: INLET (x = -upstream), OUTLET (x = downstream), WALLS (the slip sides), CYLINDER.
    """
    def build(model):
        import gmsh

        occ = model.occ
        w = opts.half_width
        box = occ.addRectangle(-opts.upstream, -w, 0, opts.upstream + opts.downstream, 2 * w)
        fluid, _ = occ.cut([(2, box)], [(2, occ.addDisk(0, 0, 0, 0.5, 0.5))])
        occ.synchronize()
        model.addPhysicalGroup(2, [fluid[0][1]], FLUID, "fluid")
        groups = {INLET: [], OUTLET: [], WALLS: [], CYLINDER: []}
        for _, tag in model.getBoundary(fluid, oriented=False):
            x, y, _ = occ.getCenterOfMass(1, tag)
            key = INLET if np.isclose(x, -opts.upstream) else \
                OUTLET if np.isclose(x, opts.downstream) else \
                WALLS if np.isclose(abs(y), w) else CYLINDER
            groups[key].append(tag)
        for key, name in ((INLET, "inlet"), (OUTLET, "outlet"), (WALLS, "sides"),
                          (CYLINDER, "cylinder")):
            model.addPhysicalGroup(1, groups[key], key, name)
        size_growing_from(model, groups[CYLINDER], opts.h_wall, opts.growth, opts.h_far)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        model.mesh.generate(2)
        model.mesh.setOrder(2)

    return mesh_from_gmsh(build, comm, gdim=2)


def cylinder_separation(reynolds: float = 40.0, mesh_opts: FreeCylinderMesh | None = None,
                        comm=MPI.COMM_WORLD, wall_law: str = "strong") -> dict:
    r"""Steady flow past an unconfined cylinder (U = 1, D = 1, nu = 1/Re): where it separates.

    The separation angle :math:`\theta_s`, from the rear stagnation point, follows from the
    reversed-flow fractions of the cylinder's upper and lower halves
    (:meth:`~fsi.fluid.ns.IncompressibleFlow.reversed_flow`): a half of area
    :math:`\pi D / 2` with a fraction f under backflow gives :math:`\theta_s = 180^\circ f`.
    A second, finer estimate is where the wall shear stress changes sign
    (:meth:`~fsi.fluid.ns.IncompressibleFlow.wall_distribution`): the zero of the
    tangential shear along the freestream, interpolated linearly between the facet
    midpoints (``theta_s_wall_shear_upper_deg`` / ``_lower_deg``; 0 where it has none).
    The wake length L (rear of the cylinder to where the centreline velocity turns positive,
    in D) and the drag coefficient :math:`c_D = 2F_x / (\rho U^2 D)` check the flow itself;
    ``cD_leak`` is the part of it that flows into a weak wall
    (:meth:`~fsi.fluid.ns.IncompressibleFlow.wall_inflow_force`).
    At Re = 40 the values of Dennis & Chang (1970) are ``*_ref``. ``wall_law``: how the
    cylinder's no-slip is imposed (:class:`~fsi.fluid.ns.Wall`).
    """
    if not 1 <= reynolds <= 45:
        raise ParameterError("reynolds", reynolds, "[1, 45] (steady flow)")
    opts = mesh_opts or FreeCylinderMesh()
    t0 = time.perf_counter()
    data = free_cylinder_mesh(opts, comm)
    flow = IncompressibleFlow(
        data.mesh, data.facet_tags, 1.0 / reynolds,
        [Inlet(INLET, (1.0, 0.0)), Slip(WALLS, 1), Wall(CYLINDER, wall_law), Outlet(OUTLET)],
        FlowSettings(cfl_initial=1e3))
    flow.start_uniform((1.0, 0.0))
    report = flow.solve_steady()
    back = flow.reversed_flow(CYLINDER, (1.0, 0.0), (0.0, 1.0))
    s = np.linspace(0.5, 0.5 + 6.0, 601)
    ux = evaluate(flow.velocity(), np.column_stack([s, np.zeros_like(s)]))[:, 0]
    # no-slip at s = 0.5: round-off there is no backflow (it made a wake of 1e-16 D at Re 5)
    ux = np.where(np.abs(ux) < 1e-12, 0.0, ux)
    ahead = np.flatnonzero((ux[:-1] < 0) & (ux[1:] >= 0))
    if len(ahead):
        i = ahead[-1]
        wake = s[i] - ux[i] * (s[i + 1] - s[i]) / (ux[i + 1] - ux[i]) - 0.5
    else:
        wake = 0.0
    res = {"reynolds": reynolds, "theta_s_upper_deg": 180.0 * back["upper"],
           "theta_s_lower_deg": 180.0 * back["lower"], "wake_length_D": float(wake),
           "cD": 2.0 * flow.forces(CYLINDER)["Fx"],
           "cD_leak": 2.0 * flow.wall_inflow_force(CYLINDER)[0], "converged": report.converged,
           "iterations": report.iterations, "num_dofs": flow.num_dofs(),
           "num_cells": data.mesh.topology.index_map(2).size_global,
           "blockage": 0.5 / opts.half_width, "h_wall_D": opts.h_wall, "wall_law": wall_law,
           "wall_time_s": time.perf_counter() - t0}
    res["theta_s_deg"] = 0.5 * (res["theta_s_upper_deg"] + res["theta_s_lower_deg"])
    res |= _shear_separation(flow.wall_distribution(CYLINDER, (1.0, 0.0)))
    ref = benchmarks()["dennis_chang_1970"]
    if reynolds == ref["Re"]:
        for key in ("theta_s_deg", "wake_length_D", "cD"):
            res[f"{key}_ref"] = ref[key]
    flow.destroy()
    return res


def _shear_separation(wall: dict) -> dict:
    """Separation angles from the rear [deg] where the cylinder's wall shear changes sign.

    On each half the signed wall shear along +x (backwards in the recirculation, so negative
    from the rear stagnation point up to the separation), is followed from the rear
    forwards; its last change from negative to positive, interpolated linearly between facet
    midpoints, is the separation point.
    """
    x, shear = wall["x"], wall["shear"]
    out = {}
    for side, on in (("upper", x[:, 1] > 0), ("lower", x[:, 1] <= 0)):
        theta = np.degrees(np.arctan2(np.abs(x[on, 1]), x[on, 0]))  # 0 at the rear
        order = np.argsort(theta)
        theta, c = theta[order], shear[on][order]
        turns = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0))
        if len(turns) == 0:
            out[f"theta_s_wall_shear_{side}_deg"] = 0.0
            continue
        i = turns[-1]
        out[f"theta_s_wall_shear_{side}_deg"] = float(
            theta[i] - c[i] * (theta[i + 1] - theta[i]) / (c[i + 1] - c[i]))
    return out


def _parabolic(Umax: float, H: float = 0.41):
    def u(x):
        return np.vstack([4 * Umax * x[1] * (H - x[1]) / H**2, np.zeros(x.shape[1])])
    return u


def schaefer_turek_2d1(mesh_opts: CylinderMesh | None = None, comm=MPI.COMM_WORLD) -> dict:
    """Steady 2D-1 (Re 20): cD, cL, delta_p and the relative errors to the reference values."""
    ref = benchmarks()["schaefer_turek_1996"]
    setup, case = ref["setup"], ref["2D-1"]
    mesh_opts = mesh_opts or CylinderMesh()
    t0 = time.perf_counter()
    data = cylinder_channel(mesh_opts, comm)
    flow = IncompressibleFlow(
        data.mesh, data.facet_tags, setup["nu"],
        [Inlet(INLET, _parabolic(case["Umax"])), Wall(WALLS), Wall(CYLINDER), Outlet(OUTLET)],
        FlowSettings(cfl_initial=1e3))
    report = flow.solve_steady()
    res = _cylinder_quantities(flow, case["Umean"], setup["diameter_m"])
    res.update(converged=report.converged, iterations=report.iterations,
               num_dofs=flow.num_dofs(), num_cells=data.mesh.topology.index_map(2).size_global,
               h_m=mesh_opts.h_m, h_cyl_m=mesh_opts.h_cyl_m, geometry_order=mesh_opts.order,
               wall_time_s=time.perf_counter() - t0)
    for key in ("cD", "cL", "delta_p"):
        res[f"{key}_ref"] = case[key]
        res[f"{key}_rel_error"] = res[key] / case[key] - 1.0
    return res


def _cylinder_quantities(flow: IncompressibleFlow, Umean: float, D: float) -> dict:
    f = flow.forces(CYLINDER)
    scale = 2.0 / (Umean**2 * D)
    p = evaluate(flow.pressure(), np.array([[0.15, 0.2], [0.25, 0.2]]))[:, 0]
    return {"cD": f["Fx"] * scale, "cL": f["Fy"] * scale, "delta_p": p[0] - p[1],
            "cD_pressure": f["Fx_pressure"] * scale, "cL_pressure": f["Fy_pressure"] * scale}


def schaefer_turek_2d2(mesh_opts: CylinderMesh | None = None, dt_s: float = 0.005,
                       t_end_s: float = 8.0, comm=MPI.COMM_WORLD) -> dict:
    """Unsteady 2D-2 (Re 100, BDF2): Strouhal number from the lift signal of the last cycles.

    The flow starts from the steady Stokes-like solution at a quarter of the inflow (which is
    unstable at Re 100); the shedding saturates after about 4 s. St = f D / U_mean with f from
    the zero up-crossings of cL over the second half of the run.
    """
    ref = benchmarks()["schaefer_turek_1996"]
    setup, case = ref["setup"], ref["2D-2"]
    mesh_opts = mesh_opts or CylinderMesh()
    t0 = time.perf_counter()
    data = cylinder_channel(mesh_opts, comm)
    inflow = Inlet(INLET, _parabolic(case["Umax"]))
    flow = IncompressibleFlow(
        data.mesh, data.facet_tags, setup["nu"],
        [inflow, Wall(WALLS), Wall(CYLINDER), Outlet(OUTLET)], FlowSettings())
    flow.start_unsteady()
    times, cD, cL, dp = [], [], [], []
    n_steps = int(round(t_end_s / dt_s))
    for step in range(1, n_steps + 1):
        flow.advance(dt_s)
        q = _cylinder_quantities(flow, case["Umean"], setup["diameter_m"])
        times.append(flow.time)
        cD.append(q["cD"])
        cL.append(q["cL"])
        dp.append(q["delta_p"])
        if step % 50 == 0:
            log.info("2D-2 t = %.3f s: cD %.4f, cL %+.4f", flow.time, q["cD"], q["cL"])
    times, cL_a, cD_a = np.array(times), np.array(cL), np.array(cD)
    late = times > 0.5 * t_end_s
    St = strouhal(times[late], cL_a[late], setup["diameter_m"], case["Umean"])
    return {"St": St, "St_range": case["St_range"], "cD_max": float(cD_a[late].max()),
            "cL_max": float(cL_a[late].max()), "num_dofs": flow.num_dofs(),
            "dt_s": dt_s, "t_end_s": t_end_s, "wall_time_s": time.perf_counter() - t0,
            "history": {"t": times.tolist(), "cD": cD, "cL": cL, "delta_p": dp}}


def strouhal(t: np.ndarray, signal: np.ndarray, D: float, U: float) -> float:
    """St = f D / U from the mean period between zero up-crossings of signal - mean."""
    s = signal - 0.5 * (signal.max() + signal.min())
    idx = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    if len(idx) < 2:
        return float("nan")
    crossings = t[idx] - s[idx] * (t[idx + 1] - t[idx]) / (s[idx + 1] - s[idx])
    period = np.diff(crossings).mean()
    return float(D / (period * U))
