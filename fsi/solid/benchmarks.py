"""Verification problems of the solid solver, with their reference values.

- :func:`manufactured`: a manufactured solution on the unit square; L2 and H1 errors.
- :func:`cook_membrane`: Cook's tapered membrane, compressible neo-Hookean (deal.II code gallery).
- :func:`thick_cylinder`: incompressible Mooney-Rivlin cylinder under internal pressure, plane
  strain, against the closed form.

Reference values come from ``fsi/data/benchmarks.json`` (the project's copy of the published
values, with their sources).
"""

import json
from importlib import resources

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from fsi.parallel import evaluate
from fsi.solid.materials import MooneyRivlin, NeoHookean
from fsi.solid.solver import HyperelasticSolid, SolverSettings, plane_strain_3x3


def reference(name: str) -> dict:
    """Entry ``hyperelastic.<name>`` of the benchmark reference values."""
    data = json.loads(resources.files("fsi.data").joinpath("benchmarks.json").read_text())
    return data["hyperelastic"][name]


def _tag_boundary(mesh, markers: dict[int, callable]):
    fdim = mesh.topology.dim - 1
    facets, values = [], []
    for tag, where in markers.items():
        f = dmesh.locate_entities_boundary(mesh, fdim, where)
        facets.append(f)
        values.append(np.full(len(f), tag, dtype=np.int32))
    facets, values = np.concatenate(facets), np.concatenate(values)
    order = np.argsort(facets)
    return dmesh.meshtags(mesh, fdim, facets[order], values[order])


# -- manufactured solution ------------------------------------------------------------------
def manufactured(n: int, *, mu: float = 1.0, kappa: float = 3.0, formulation="displacement",
                 degree: int = 2, amplitude: float = 0.01, comm=MPI.COMM_WORLD) -> dict:
    r"""Solve with the body force that makes u_ex the exact solution; return errors.

    x -> x + u_ex is the composition of two shears, x' = x + a sin(pi y), y' = y + a sin(pi x'),
    so J = 1 exactly and p = kappa (J - 1) = 0 for every kappa: the nearly incompressible case
    is well posed, and there a displacement-only P1 discretisation locks. The body force is
    b = -Div P(F(u_ex)) (UFL differentiates the exact stress); body force and boundary values
    are ramped in together by continuation.
    """
    mesh = dmesh.create_unit_square(comm, n, n, dmesh.CellType.triangle)
    x = ufl.SpatialCoordinate(mesh)
    a = amplitude * ufl.sin(ufl.pi * x[1])
    u_ex = ufl.as_vector([a, amplitude * ufl.sin(ufl.pi * (x[0] + a))])
    mat = NeoHookean(mu, kappa)
    F_ex = ufl.variable(ufl.Identity(2) + ufl.grad(u_ex))
    P_ex = ufl.diff(mat.psi(plane_strain_3x3(F_ex)), F_ex)
    b = -ufl.div(P_ex)
    solid = HyperelasticSolid(mesh, {None: mat}, settings=SolverSettings(
        formulation=formulation, degree=degree, quadrature_degree=2 * degree + 2),
        prefix=f"fsi_mms_{formulation}_{degree}_")
    g = solid.prescribe("boundary", u_ex)
    g_full = g.x.array.copy()
    lam = fem.Constant(mesh, 0.0)
    solid.add_body_force(lam * b)

    def set_load(s):
        lam.value = s
        g.x.array[:] = s * g_full

    solid.continuation(set_load, steps=2)
    u = solid.u
    dxq = ufl.dx(domain=mesh, metadata={"quadrature_degree": 8})

    def norm(expr):
        return np.sqrt(comm.allreduce(fem.assemble_scalar(fem.form(expr * dxq))))

    e = u - u_ex
    return {"n": n, "h": 1.0 / n, "num_dofs": solid.num_dofs,
            "L2": norm(ufl.inner(e, e)) / norm(ufl.inner(u_ex, u_ex)),
            "H1": norm(ufl.inner(ufl.grad(e), ufl.grad(e)))
            / norm(ufl.inner(ufl.grad(u_ex), ufl.grad(u_ex)))}


def rates(results: list[dict], key: str) -> list[float]:
    """Observed convergence rates log(e_i/e_{i+1}) / log(h_i/h_{i+1})."""
    return [float(np.log(a[key] / b[key]) / np.log(a["h"] / b["h"]))
            for a, b in zip(results[:-1], results[1:], strict=True)]


# -- Cook's membrane --------------------------------------------------------------------------
def cook_membrane(n: int, comm=MPI.COMM_WORLD, degree: int = 2) -> dict:
    """Cook's membrane as the deal.II code gallery solves it; vertical tip displacement [m].

    Geometry in mm scaled to m (corners (0,0), (48,44), (48,60), (0,44)), 1 mm thick, clamped
    at x = 0, a dead vertical traction of total 1 N on x = 48 mm, neo-Hookean with
    mu = 422.5 kPa, nu = 0.3, U = kappa/4 (J^2 - 1 - 2 ln J). The gallery's reference values come
    from its 2D code path (its 3D path never fixes u_z: the face test reads the x coordinate),
    which equals a free 1 mm slab: here a hexahedral slab, n x n x 1, u_z free.
    """
    ref = reference("cook_membrane_neo_hookean")
    mesh = dmesh.create_box(comm, [[0, 0, 0], [1, 1, 1]], [n, n, 1], dmesh.CellType.hexahedron)
    x = mesh.geometry.x
    X, Y = x[:, 0].copy(), x[:, 1].copy()
    x[:, 0] = 48e-3 * X
    x[:, 1] = 1e-3 * (44 * X + Y * (44 - 28 * X))
    x[:, 2] *= 1e-3
    mu, nu = ref["mu_Pa"], ref["nu"]
    mat = NeoHookean(mu, 2 * mu * (1 + nu) / (3 * (1 - 2 * nu)), "ln")
    LOAD = 1
    tags = _tag_boundary(mesh, {LOAD: lambda x: np.isclose(x[0], 48e-3)})
    solid = HyperelasticSolid(mesh, {None: mat}, facet_tags=tags, settings=SolverSettings(
        formulation="displacement", degree=degree), prefix="fsi_cook_")
    solid.clamp(lambda x: np.isclose(x[0], 0.0))
    t = solid.add_traction(LOAD)
    total = 1.0 / (16e-3 * 1e-3)  # 1 N over the 16 mm x 1 mm end face [Pa]

    def set_load(s):
        t.interpolate(lambda x: np.vstack([0 * x[0], s * total + 0 * x[0], 0 * x[0]]))

    records = solid.continuation(set_load, steps=4)
    tip = evaluate(solid.displacement(), np.array([[48e-3, 60e-3, 0.5e-3]]))[0]
    return {"n": n, "uy_tip_m": float(tip[1]), "num_dofs": solid.num_dofs,
            "reference_uy_m": 1e-3 * ref["uy_48_52_mm"],
            "newton_iterations": [r.newton_iterations for r in records]}


# -- thick-walled cylinder --------------------------------------------------------------------
def thick_cylinder(n_radial: int = 8, n_theta: int = 16, comm=MPI.COMM_WORLD,
                   kappa_over_mu: float = 1e4) -> dict:
    """Quarter of a plane-strain Mooney-Rivlin tube under internal follower pressure.

    Mixed u-p (P2-P1) with kappa/mu = ``kappa_over_mu`` as the incompressible limit; returns the
    deformed inner and outer radii against the closed form's check case.
    """
    ref = reference("thick_cylinder_incompressible_mooney_rivlin_plane_strain")["check_case"]
    A, B = ref["A_m"], ref["B_m"]
    mesh = dmesh.create_rectangle(comm, [[A, 0.0], [B, 0.5 * np.pi]], [n_radial, n_theta],
                                  dmesh.CellType.triangle)
    x = mesh.geometry.x
    r, th = x[:, 0].copy(), x[:, 1].copy()
    x[:, 0], x[:, 1] = r * np.cos(th), r * np.sin(th)
    INNER = 1
    tags = _tag_boundary(mesh, {INNER: lambda x: np.isclose(np.hypot(x[0], x[1]), A)})
    mu = 2 * (ref["C10_Pa"] + ref["C01_Pa"])
    mat = MooneyRivlin(ref["C10_Pa"], ref["C01_Pa"], 2.0 / (kappa_over_mu * mu))
    solid = HyperelasticSolid(mesh, {None: mat}, facet_tags=tags, prefix="fsi_cylinder_")
    solid.clamp(lambda x: np.isclose(x[0], 0.0), components=(0,))
    solid.clamp(lambda x: np.isclose(x[1], 0.0), components=(1,))
    p = solid.add_pressure(INNER)

    def set_load(s):
        p.value = s * ref["p_Pa"]

    records = solid.continuation(set_load, steps=4)
    u = evaluate(solid.displacement(), np.array([[A, 0.0], [B, 0.0]]))
    return {"a_m": A + float(u[0, 0]), "b_m": B + float(u[1, 0]), "reference_a_m": ref["a_m"],
            "reference_b_m": ref["b_m"], "num_dofs": solid.num_dofs,
            "newton_iterations": [r.newton_iterations for r in records]}
