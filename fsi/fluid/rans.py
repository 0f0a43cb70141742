r"""RANS transport equations (k and W = ln omega) solved segregated from Navier-Stokes.

The model object (e.g. :class:`fsi.fluid.sst.KOmegaSST`) supplies coefficients and sources;
this solver owns the P1 forms, the boundary values and the iteration. Per outer (pseudo time)
iteration, after one Newton step of the flow:

* k: one linear solve, destruction implicit, production lagged,

  .. math::
      \int_\Omega \Big[\frac{k - k^n}{\Delta\tau}\phi + (\mathbf c\cdot\nabla k)\phi
        + \beta^*\omega k\phi - \tilde P\phi\Big] + \mu_k\nabla k\cdot\nabla\phi
        \,\mathrm d\Omega + \mathrm{SUPG} = 0,

  then clipped to :math:`k \ge k_{min}`;
* W: one Newton step on

  .. math::
      \int_\Omega \Big[\frac{W - W^n}{\Delta\tau} + \mathbf c\cdot\nabla W
        - s_W(W)\Big]\phi + \mu_\omega\nabla W\cdot\nabla\phi\,\mathrm d\Omega
        + \mathrm{SUPG} = 0,

  with the update clamped to :math:`|\delta W| \le 1`.

The local pseudo time step is :math:`\Delta\tau = \mathrm{CFL}\,\tau` with the SUPG time scale
:math:`\tau = (\mathbf c\cdot G\mathbf c + C_I\mu^2 G:G + s^2)^{-1/2}` (s the linear reaction
rate). :math:`\nu_t` is an expression of (u, k, W, d) at quadrature points, with u lagged by one
iteration, so it is never interpolated (and does not depend on the partition).

Unsteady RANS (physical time, :meth:`IncompressibleFlow.advance`): the time terms become the
flow's BDF1/BDF2 difference :math:`(a_0 k - a_1 k^n - a_2 k^{n-1})/\Delta t`, the pseudo time
term stays as a relaxation between two iterates of the same step (dual time stepping), and the
flow's Newton iterations and the k, W iterations alternate until both have converged. The
pseudo-time start (frozen iterations, eddy-viscosity floor) does not apply: a time integration
starts from developed fields, e.g. a steady solution.

Walls: on a resolved wall (strong or Nitsche no-slip, y+ ~ 1) k = 0 and W is the model's
:meth:`wall_W`. On a wall-function wall (``Wall(tag, "spalding")``, P1 only) the first cell is
the near-wall layer: W at the wall nodes is the model's :meth:`wall_function` value for the
friction velocity of Spalding's law at y = h_n, updated every iteration, and k has zero flux
through the wall (no boundary condition).
"""

import logging
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem, la
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from fsi.errors import ConvergenceError, ParameterError, check_ranges
from fsi.fluid.ns import (
    LINEAR_SOLVERS,
    Farfield,
    Inlet,
    Wall,
    farfield_dirichlet_mask,
    reproducible_gmres,
)
from fsi.fluid.walldistance import wall_distance

log = logging.getLogger("fsi.fluid")

BOUNDARY_LAYER_GRAD_DIV = 50.0
"""grad-div factor c_C of the flow on RANS boundary-layer meshes. On the TMR flat plate
(64 x 48 cells) the laminar default 5 let cf(x) alternate in sign between stations, 20 left
+-3 % wiggles, 50 and 100 give smooth and equal (0.4 %) cf(x). Laminar flows keep 5: 50 cost
accuracy on Schaefer-Turek 2D-1 (coarse mesh cL -59 %)."""

ILU_RTOL = 1e-6
"""Relative tolerance of the k and ln omega solves with ``linear_solver = "ilu"`` (k is solved
for its new value, ln omega for its change over the pseudo step; a residual of 1e-6 of the
right-hand side is far below what one pseudo step changes)."""
ILU_MAX_IT = 200

NO_WALL_DISTANCE_M = 1e30
"""The wall distance of a flow without walls: F1 and F2 vanish (SST's outer branch)."""


@dataclass
class RANSSettings:
    """Numerical settings of the turbulence transport solve.

    Attributes:
        C_I: inverse-estimate constant of the P1 SUPG time scale.
        max_dW: largest change of ln omega per iteration (clamp).
        k_min_factor: k is clipped to >= k_min_factor * U^2.
        d_floor_factor: the closure uses max(d, d_floor_factor * d1) (d1: first-node distance).
        rtol: the model counts as converged when max |dW| and |dk|/|k| per iteration are below.
        cfl_max: cap of the pseudo CFL number seen by k and W (the flow's may be higher).
        streamline_supg: measure diffusion along the flow in the SUPG time scale of k and W
            (on boundary-layer cells the isotropic measure switches upwinding off).
        initial_viscosity_ratio: initial interior nu_t / nu (k raised at the freestream omega)
            when larger than the freestream one; a viscous start damps the laminar transient
            at high Reynolds numbers. 0 starts from the freestream values.
        frozen_iterations: outer iterations at the start during which k and W are not
            solved (the flow develops at the initial eddy viscosity first).
        release_factor: after the frozen phase the eddy viscosity is bounded below by a floor
            that starts at the initial one and shrinks by this factor per iteration (an
            abrupt release diverged on a 240k-DOF NACA 0012 mesh at Re 6e6).
        linear_solver: "lu" (MUMPS) or "ilu": GMRES to ``ILU_RTOL`` with additive Schwarz,
            one block per rank, ILU(0) in each (the flow's ``FlowSettings.linear_solver``).
        step_rtol: in a physical time step (unsteady RANS) the k and W iterations have
            converged when max |dW| and |dk|/|k| of the last one are below this. On the
            NACA 0016 section at Re 9.2e4 (33k-50k DOFs, steps of 0.01-0.05 c/U) the
            segregated iteration reaches 1e-4 in 5-25 iterations and then wanders between
            1e-6 and 1e-4 (the flow's residual at a floor near 1e-8).
        time_subiterations: k and W iterations after each flow iteration of a time step
            (with the flow held); ``step_rtol`` is judged on the first, the change the new
            flow iterate caused. The segregated iteration of a step is limited by k and W
            (their change falls by about 0.9 per flow iteration on the separated NACA 0016
            at 12 deg): with 3 the step of 0.01 c/U there met the tolerances in 6 flow
            iterations instead of 12, 7.0 s instead of 10.1 s (a k and W iteration costs a
            quarter of a flow iteration).
    """

    C_I: float = 4.0
    max_dW: float = 1.0
    k_min_factor: float = 1e-16
    d_floor_factor: float = 0.1
    rtol: float = 1e-5
    cfl_max: float = 200.0
    streamline_supg: bool = True
    initial_viscosity_ratio: float = 0.0
    frozen_iterations: int = 0
    release_factor: float = 0.85
    linear_solver: str = "lu"
    step_rtol: float = 1e-4
    time_subiterations: int = 3

    def __post_init__(self):
        check_ranges("rans", self, {
            "C_I": (self.C_I > 0, "> 0"),
            "max_dW": (self.max_dW > 0, "> 0"),
            "k_min_factor": (self.k_min_factor > 0, "> 0"),
            "d_floor_factor": (0 < self.d_floor_factor <= 1, "(0, 1]"),
            "rtol": (0 < self.rtol < 1, "(0, 1)"),
            "cfl_max": (self.cfl_max > 0, "> 0"),
            "initial_viscosity_ratio": (self.initial_viscosity_ratio >= 0, ">= 0"),
            "frozen_iterations": (self.frozen_iterations >= 0, ">= 0"),
            "release_factor": (0 <= self.release_factor < 1, "[0, 1)"),
            "linear_solver": (self.linear_solver in LINEAR_SOLVERS, "|".join(LINEAR_SOLVERS)),
            "step_rtol": (0 < self.step_rtol < 1, "(0, 1)"),
            "time_subiterations": (isinstance(self.time_subiterations, int)
                                   and 1 <= self.time_subiterations <= 10, "1..10"),
        })


def _halve_where_reversed(factor: np.ndarray, last: np.ndarray, update: np.ndarray):
    """Halve ``factor`` where ``update`` has the opposite sign of ``last``; return it.

    ``factor`` is a per-node bound or relaxation of a time step's updates; ``last`` becomes
    ``update``.
    """
    factor[update * last < 0.0] *= 0.5
    last[:] = update
    return factor


class RANSSolver:
    """k and ln(omega) on P1, coupled to an :class:`~fsi.fluid.ns.IncompressibleFlow`.

    Create it first (its :attr:`nu_t` expression goes into the flow's viscosity), then pass it
    to the flow as ``turbulence=``; the flow calls :meth:`attach` and, after each of its
    nonlinear iterations, :meth:`step`.

    Args:
        mesh, facet_tags: the flow mesh and its facet markers.
        nu: kinematic viscosity [m^2/s].
        model: the closure (coefficients and sources), e.g. ``KOmegaSST()``.
        freestream: (k_inf, omega_inf) imposed where the flow enters and used as initial field.
        U_ref: reference speed [m/s] (for k_min).
        settings: numerical settings.
        velocity_degree: degree of the flow's velocity (the lagged copy used by the closure).
    """

    def __init__(self, mesh, facet_tags, nu: float, model, freestream: tuple[float, float],
                 U_ref: float, settings: RANSSettings | None = None, prefix: str = "fsi_rans_",
                 velocity_degree: int = 2):
        self.mesh, self.facet_tags, self.nu = mesh, facet_tags, float(nu)
        self.model = model
        self.settings = settings or RANSSettings()
        self.k_inf, self.omega_inf = freestream
        if not (self.k_inf > 0 and self.omega_inf > 0):
            raise ParameterError("freestream (k, omega)", freestream, "both > 0")
        self.k_min = self.settings.k_min_factor * U_ref**2
        self.S1 = fem.functionspace(mesh, ("Lagrange", 1))
        gdim = mesh.geometry.dim
        self.k = fem.Function(self.S1, name="k")
        self.W = fem.Function(self.S1, name="ln_omega")
        self.k_n = fem.Function(self.S1)
        self.W_n = fem.Function(self.S1)
        self._set_initial_fields()
        self.u_lag = fem.Function(fem.functionspace(mesh, ("Lagrange", velocity_degree,
                                                           (gdim,))))
        self.d = None  # wall distance, set by attach()
        self._d_closure = None
        self.nu_t = None
        self._prefix = prefix
        self.last_update = {"dW": np.inf, "dk": np.inf}
        self._cfl = fem.Constant(mesh, PETSc.ScalarType(5.0))
        self._calls = 0  # outer iterations seen (the frozen start counts them)
        # physical time (unsteady RANS): d_t k = (a0 k - a1 k^n - a2 k^{n-1}) * inv_dt
        self._bdf = [fem.Constant(mesh, PETSc.ScalarType(c)) for c in (1.0, 1.0, 0.0)]
        self._inv_dt = fem.Constant(mesh, PETSc.ScalarType(0.0))
        self._levels = None  # (k^n, W^n, k^{n-1}, W^{n-1}) once a time integration starts
        self._time_forms = None

    def _set_initial_fields(self) -> None:
        self.k.x.array[:] = max(self.k_inf,
                                self.settings.initial_viscosity_ratio * self.nu * self.omega_inf)
        self.W.x.array[:] = np.log(self.omega_inf)

    def restart(self) -> None:
        """Back to the start: freestream k and omega, the frozen iterations, the initial floor.

        For a restart of the flow from uniform flow (the flow's velocity already set). The
        wall function's ln(omega) wall values are set again from that flow, as at the start:
        otherwise they stay those of the solve before, and a restart after a diverged solve
        is not the cold start (the P1 section at 6 deg, restarted after its warm start from
        0 deg had diverged, failed again at pseudo step 121 where a fresh start converges).
        """
        self._set_initial_fields()
        if self._W_wf is not None:
            self.update_wall_function(self.flow)
        self._begin(self._floor0, 0)

    def start_from(self, k: np.ndarray, W: np.ndarray) -> None:
        """Start from given k and ln(omega) nodal values (a converged neighbour's flow).

        The fields are developed already: no frozen iterations and no eddy-viscosity floor.
        The wall values are set again and k is clipped at its floor.
        """
        self.k.x.array[:] = np.maximum(k, self.k_min)
        self.W.x.array[:] = W
        self._begin(0.0, self.settings.frozen_iterations)

    def _begin(self, floor: float, calls: int) -> None:
        """The wall values on the current fields, the floor and the outer iterations seen."""
        for bc in self._bcs_k:
            bc.set(self.k.x.array)
        for bc in self._bcs_W:
            bc.set(self.W.x.array)
        self._floor.value = floor
        self._calls = calls
        self.last_update = {"dW": np.inf, "dk": np.inf}
        self.u_lag.interpolate(self.flow.velocity())

    # -- set-up ---------------------------------------------------------------------------

    def prepare(self, wall_tags: list[int]):
        """Wall distance and the eddy-viscosity expression (before the flow is built)."""
        self._wall_tags = list(wall_tags)
        if self._wall_tags:
            self.d = wall_distance(self.S1, self.facet_tags, wall_tags)
        else:  # no wall anywhere: F1 = F2 = 0, the outer (k-epsilon) branch of SST
            self.d = fem.Function(self.S1, name="wall_distance")
            self.d.x.array[:] = NO_WALL_DISTANCE_M
        positive = self.d.x.array[self.d.x.array > 1e-14 * max(self.d.x.array.max(), 1e-300)]
        local = positive.min() if len(positive) else np.inf
        self.d1 = self.mesh.comm.allreduce(local, op=MPI.MIN)
        d_floor = self.settings.d_floor_factor * self.d1
        self._d_closure = ufl.max_value(self.d, d_floor)
        floor0 = self.settings.initial_viscosity_ratio * self.nu \
            if self.settings.frozen_iterations > 0 else 0.0
        self._floor0 = floor0
        self._floor = fem.Constant(self.mesh, PETSc.ScalarType(floor0))
        self.nu_t = ufl.max_value(
            self.model.nu_t(self.u_lag, self.k, self.W, self._d_closure, self.nu), self._floor)
        self._nu_t_W_lagged = ufl.max_value(
            self.model.nu_t(self.u_lag, self.k, self.W_n, self._d_closure, self.nu),
            self._floor)
        self.W_wall = self.model.wall_W(self.nu, self.d1)

    def update_wall_distance(self):
        """Recompute the wall distance on the current (moved) mesh.

        The first-cell distance d1 of the wall value of ln omega is kept: the mesh motion moves
        boundary-layer cells almost rigidly.
        """
        if not self._wall_tags:
            return
        self.d.x.array[:] = wall_distance(self.S1, self.facet_tags, self._wall_tags).x.array

    def attach(self, flow):
        """Build the k and W forms and boundary conditions for ``flow``."""
        self.flow = flow
        fdim = self.mesh.topology.dim - 1
        self._steady_forms = self._transport_forms(unsteady=False)

        # boundary conditions: resolved walls (k = 0, W = W_wall), wall-function walls (W
        # from the wall law's friction velocity, updated every iteration; k free), inflow
        def dofs_of(tags):
            found = [fem.locate_dofs_topological(self.S1, fdim, flow.facet_tags.find(t))
                     for t in tags]
            return np.unique(np.concatenate(found)).astype(np.int32) if found else \
                np.zeros(0, np.int32)

        walls = [b for b in flow.boundaries if isinstance(b, Wall)]
        resolved = dofs_of([b.tag for b in walls if b.law != "spalding"])
        self._wf_dofs = dofs_of([b.tag for b in walls if b.law == "spalding"])
        self._wall_dofs = np.union1d(resolved, self._wf_dofs).astype(np.int32)
        inflow_dofs = self._inflow_dofs(flow)
        inflow_dofs = np.setdiff1d(inflow_dofs, self._wall_dofs).astype(np.int32)
        zero = PETSc.ScalarType(0.0)
        self._bcs_k = [fem.dirichletbc(zero, resolved, self.S1),
                       fem.dirichletbc(PETSc.ScalarType(self.k_inf), inflow_dofs, self.S1)]
        self._bcs_W = [fem.dirichletbc(PETSc.ScalarType(self.W_wall), resolved, self.S1),
                       fem.dirichletbc(PETSc.ScalarType(np.log(self.omega_inf)), inflow_dofs,
                                       self.S1)]
        self._W_wf = None
        if any(b.law == "spalding" for b in walls) and flow.settings.degree != 1:
            raise ParameterError("Wall.law", "spalding", "strong or nitsche walls with RANS "
                                 "on P2 velocities; the wall function is made for P1 (on the "
                                 "TMR plate, y+ 180, P2 gave cf +124 %)")
        if self.mesh.comm.allreduce(len(self._wf_dofs), op=MPI.SUM):
            self._W_wf = fem.Function(self.S1)
            self._wf_map, self._wf_count = self._wall_function_map(flow)
            self.update_wall_function(flow)
            self._bcs_W.append(fem.dirichletbc(self._W_wf, self._wf_dofs))
        for bc in self._bcs_k:
            bc.set(self.k.x.array)
        for bc in self._bcs_W:
            bc.set(self.W.x.array)
        # linear algebra
        ak, _, _, Jw = self._steady_forms
        self._Ak = fem_petsc.create_matrix(ak)
        self._bk = fem_petsc.create_vector(self.S1)
        self._Aw = fem_petsc.create_matrix(Jw)
        self._bw = fem_petsc.create_vector(self.S1)
        self._dW = fem_petsc.create_vector(self.S1)
        self._ksp_k = self._ksp(self._Ak, self._prefix + "k_")
        self._ksp_w = self._ksp(self._Aw, self._prefix + "w_")
        self.u_lag.interpolate(flow.velocity())

    def _transport_forms(self, unsteady: bool) -> tuple:
        r"""The compiled (a_k, L_k, F_W, J_W) of one k solve and one W Newton step.

        Steady (pseudo time): the time terms are :math:`(k - k^n)/\Delta\tau` and
        :math:`(W - W^n)/\Delta\tau` with the local step :math:`\Delta\tau = CFL\,\tau`,
        :math:`k^n, W^n` the previous iterate. Unsteady (physical time, BDF1/BDF2 as the flow):
        :math:`(a_0 k - a_1 k^n - a_2 k^{n-1})/\Delta t` with the time levels plus the pseudo
        time term of the steady iteration, now between two iterates of the same step (dual time
        stepping: it vanishes when the step has converged), and the SUPG time scale gains the
        term :math:`(2/\Delta t)^2` when the flow's does (``FlowSettings.tau_time_term``).
        Without the pseudo term the first step of the SMALL_PLATE flat plate (dt 0.05 s) did
        not converge: at the nodes upstream of the leading edge, where k is at its floor and W
        falls steeply towards the freestream, one Newton step of W hit the clamp (|dW| = 1) in
        each of 15 iterations.
        """
        s, m, flow = self.settings, self.model, self.flow
        mesh = self.mesh
        u = self.u_lag
        c = u - flow.mesh_velocity
        d, nu, nu_t = self._d_closure, self.nu, self.nu_t
        G = flow._G
        qdeg = flow.settings.quadrature_degree or 2 * flow.settings.degree + 1
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": qdeg})
        rate = 2.0 * flow._tau_inv_dt if unsteady else None

        def tau(mu, react, streamline=False):
            cGc = ufl.dot(c, G * c)
            if streamline:  # diffusion measured along the flow (boundary-layer cells)
                GG = ufl.min_value(ufl.inner(G, G), (cGc / (ufl.dot(c, c) + 1e-24)) ** 2)
            else:
                GG = ufl.inner(G, G)
            rates = react**2 if rate is None else react**2 + rate**2
            return 1.0 / ufl.sqrt(cGc + s.C_I * mu**2 * GG + rates + 1e-30)

        def time_term(new, lagged, pseudo_rate, level_1, level_2):
            pseudo = (new - lagged) * pseudo_rate
            if not unsteady:
                return pseudo
            a0, a1, a2 = self._bdf
            return (a0 * new - a1 * level_1 - a2 * level_2) * self._inv_dt + pseudo

        k1, W1, k2, W2 = self._levels if unsteady else (None,) * 4
        # k: linear in k
        kt, phi = ufl.TrialFunction(self.S1), ufl.TestFunction(self.S1)
        mu_k, dest, prod = m.k_terms(u, self.k_n, self.W, d, nu, nu_t)
        tk = tau(mu_k, dest, s.streamline_supg)
        inv_dtk = 1.0 / (self._cfl * tau(mu_k, dest))
        r_k = time_term(kt, self.k_n, inv_dtk, k1, k2) + ufl.dot(c, ufl.grad(kt)) \
            + dest * kt - prod
        Fk = (r_k * phi + mu_k * ufl.dot(ufl.grad(kt), ufl.grad(phi))) * dx
        Fk += tk * r_k * ufl.dot(c, ufl.grad(phi)) * dx

        # W: nonlinear, one Newton step
        psi = ufl.TestFunction(self.S1)
        mu_w, src = m.W_terms(u, self.k, self.W, self.W_n, d, nu, self._nu_t_W_lagged)
        react = ufl.exp(self.W_n) * m.blend(m.F1(self.k, self.W_n, d, nu), m.c.beta1, m.c.beta2)
        tw = tau(mu_w, react, s.streamline_supg)
        inv_dtw = 1.0 / (self._cfl * tau(mu_w, react))
        r_w = time_term(self.W, self.W_n, inv_dtw, W1, W2) + ufl.dot(c, ufl.grad(self.W)) - src
        Fw = (r_w * psi + mu_w * ufl.dot(ufl.grad(self.W), ufl.grad(psi))) * dx
        Fw += tw * r_w * ufl.dot(c, ufl.grad(psi)) * dx
        return (fem.form(ufl.lhs(Fk)), fem.form(ufl.rhs(Fk)), fem.form(Fw),
                fem.form(ufl.derivative(Fw, self.W)))

    def _wall_function_map(self, flow) -> tuple[np.ndarray, np.ndarray]:
        """P1 dofs of each wall-function facet, and the facet count around each P1 dof.

        A row is -1 for a facet of a ghost cell (each facet counts once over the ranks); the
        count is over all ranks. Rows follow
        :meth:`~fsi.fluid.ns.IncompressibleFlow.wall_friction`. Local facet i of a simplex
        lies opposite its vertex i, the P1 dof i.
        """
        tdim = self.mesh.topology.dim
        wf = flow.wall_friction()
        self.mesh.topology.create_connectivity(tdim, tdim - 1)
        c2f = self.mesh.topology.connectivity(tdim, tdim - 1)
        n_owned = self.mesh.topology.index_map(tdim).size_local
        rows = np.full((len(wf["facets"]), tdim), -1, dtype=np.int32)
        for i, (f, c) in enumerate(zip(wf["facets"], wf["cells"], strict=True)):
            if c < n_owned:  # each wall facet once over the ranks
                opposite = int(np.flatnonzero(c2f.links(c) == f)[0])
                rows[i] = np.delete(self.S1.dofmap.cell_dofs(c), opposite)
        return rows, self._sum_over_facets(rows, np.ones(len(rows)))

    def _sum_over_facets(self, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Per P1 dof (owned and ghost), the sum of ``values`` of the facets around it.

        Each rank adds its owned facets' values; the partial sums go to the owner of the
        dof and back to the ranks that ghost it.
        """
        keep = rows[:, 0] >= 0
        acc = fem.Function(self.S1)
        np.add.at(acc.x.array, rows[keep].ravel(), np.repeat(values[keep], rows.shape[1]))
        acc.x.scatter_reverse(la.InsertMode.add)
        acc.x.scatter_forward()
        return acc.x.array

    def update_wall_function(self, flow) -> None:
        """Set ln omega at the wall-function nodes from the flow's current friction.

        The model's :meth:`wall_function` values of the facets around a node are averaged
        (over the ranks: partial sums of owned facets are added into the owner of the node).
        """
        wf = flow.wall_friction()
        omega_f = self.model.wall_function(wf["u_star"], wf["y"], self.nu)
        count = self._wf_count
        hit = count > 0
        omega_sum = self._sum_over_facets(self._wf_map, omega_f)
        self._W_wf.x.array[hit] = np.log(np.maximum(omega_sum[hit] / count[hit], 1e-300))

    def refresh_inflow(self, flow):
        """Recompute the freestream (inflow) dofs after a change of the flow direction."""
        inflow = np.setdiff1d(self._inflow_dofs(flow), self._wall_dofs).astype(np.int32)
        self._bcs_k[1] = fem.dirichletbc(PETSc.ScalarType(self.k_inf), inflow, self.S1)
        self._bcs_W[1] = fem.dirichletbc(PETSc.ScalarType(np.log(self.omega_inf)), inflow,
                                         self.S1)

    def reset_factorisations(self) -> None:
        """Forget the LU factorisations of the k and W solves (see the flow's)."""
        for ksp, A in ((self._ksp_k, self._Ak), (self._ksp_w, self._Aw)):
            ksp.reset()
            ksp.setOperators(A)

    def destroy(self) -> None:
        """Free the PETSc matrices, vectors and LU factors now (collective; see the flow's)."""
        for obj in (self._ksp_k, self._ksp_w, self._Ak, self._Aw, self._bk, self._bw,
                    self._dW):
            obj.destroy()

    def _ksp(self, A, prefix):
        ksp = PETSc.KSP().create(self.mesh.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(A)
        if self.settings.linear_solver == "ilu":
            ksp.setType("gmres")
            ksp.setTolerances(rtol=ILU_RTOL, atol=0.0, max_it=ILU_MAX_IT)
            reproducible_gmres(ksp)
            ksp.getPC().setType("asm")
        else:
            ksp.setType("preonly")
            ksp.getPC().setType("lu")
            ksp.getPC().setFactorSolverType("mumps")
        ksp.setFromOptions()
        return ksp

    def _inflow_dofs(self, flow) -> np.ndarray:
        fdim = self.mesh.topology.dim - 1
        out = []
        for b in flow.boundaries:
            facets = flow.facet_tags.find(b.tag)
            if isinstance(b, Inlet):
                out.append(fem.locate_dofs_topological(self.S1, fdim, facets))
            elif isinstance(b, Farfield):
                dofs = fem.locate_dofs_topological(self.S1, fdim, facets)
                x = self.S1.tabulate_dof_coordinates()[dofs, : flow.gdim]
                u = b.velocity(x.T).T
                out.append(dofs[farfield_dirichlet_mask(u, x - flow._farfield_centre())])
        return np.concatenate(out) if out else np.zeros(0, np.int32)

    # -- iteration ------------------------------------------------------------------------

    def step(self, flow, cfl: float):
        """One outer (pseudo time) iteration of k and W with the flow's current velocity."""
        self._calls += 1
        if self._calls <= self.settings.frozen_iterations:
            self.last_update = {"dW": np.inf, "dk": np.inf}
            return
        floor = float(self._floor.value) * self.settings.release_factor
        self._floor.value = floor if floor > 1e-3 * self.nu else 0.0
        self._cfl.value = min(cfl, self.settings.cfl_max)
        self._update(flow, self._steady_forms)

    # -- physical time (unsteady RANS) -----------------------------------------------------

    def start_time_integration(self) -> None:
        """The current k and W are the initial condition of a time integration.

        The turbulence counts as developed: what is left of the pseudo-time start's frozen
        iterations and eddy-viscosity floor is dropped.
        """
        if self._levels is None:
            self._levels = tuple(fem.Function(self.S1) for _ in range(4))
            self._time_forms = self._transport_forms(unsteady=True)
        for level, field in zip(self._levels, (self.k, self.W, self.k, self.W), strict=True):
            level.x.array[:] = field.x.array
        self._floor.value = 0.0
        self._calls = max(self._calls, self.settings.frozen_iterations)
        self._cfl.value = self.settings.cfl_max

    def set_time_step(self, dt: float, bdf2: bool) -> None:
        """The step to come: length ``dt`` [s], BDF2 (else BDF1), as the flow's."""
        coeffs = (1.5, 2.0, -0.5) if bdf2 else (1.0, 1.0, 0.0)
        for c, v in zip(self._bdf, coeffs, strict=True):
            c.value = v
        self._inv_dt.value = 1.0 / dt
        self._dW_limit = np.full(len(self._dW.array), self.settings.max_dW)
        self._dW_last = np.zeros(len(self._dW.array))
        self._k_relax = np.ones(len(self.k.x.array))
        self._dk_last = np.zeros(len(self.k.x.array))

    def _damp_oscillations(self, dW: np.ndarray) -> np.ndarray:
        """The per-node bound of the W update in a time step: halved where it changed sign.

        At the nodes upstream of a flat plate's leading edge, where k is at its floor and W
        falls steeply towards the freestream, the clamped Newton step of W alternated between
        +1 and -1 (a two-cycle, 40 iterations in the first step of SMALL_PLATE at dt 0.05 s);
        halving the bound at each reversal lets the iteration settle where the update changes
        sign. Nodes that do not oscillate keep ``max_dW``.
        """
        return _halve_where_reversed(self._dW_limit, self._dW_last, dW)

    def _relax_k(self, dk: np.ndarray) -> np.ndarray:
        """The per-node relaxation of the k update in a time step: halved where it changed sign.

        On the 8 deg soft wing at 30 mL (dt 0.02 c/U, from its steady flow) the k update of
        thousands of nodes alternated sign with a constant amplitude (2.4e-6 where k is
        6e-3, over the suction side behind the rigid insert): a two-cycle of the segregated
        flow / k iteration that kept the flow's Newton correction at 3e-6 and failed the
        step. As for W (:meth:`_damp_oscillations`), the nodes that reverse are relaxed.
        """
        return _halve_where_reversed(self._k_relax, self._dk_last, dk)

    def step_in_time(self, flow) -> None:
        """Iterations of k and W towards the end of the current time step, at the held flow.

        ``settings.time_subiterations`` of them; :attr:`last_update` is the first one's
        change (the change the flow's last iterate caused), which the step's convergence test
        reads.
        """
        if self._levels is None:
            raise RuntimeError("start_time_integration() before step_in_time()")
        self._update(flow, self._time_forms)
        first = self.last_update
        for _ in range(self.settings.time_subiterations - 1):
            self._update(flow, self._time_forms)
        self.last_update = first

    def converged_in_step(self) -> bool:
        """The last :meth:`step_in_time` changed k and W by less than ``step_rtol``."""
        u, tol = self.last_update, self.settings.step_rtol
        return u["dW"] < tol and u["dk"] < tol

    def end_time_step(self) -> None:
        """The step converged: k and W become the newest time level."""
        k1, W1, k2, W2 = self._levels
        k2.x.array[:], W2.x.array[:] = k1.x.array, W1.x.array
        k1.x.array[:], W1.x.array[:] = self.k.x.array, self.W.x.array

    # -- one update ---------------------------------------------------------------------------

    def _update(self, flow, forms) -> None:
        """One k solve and one clamped Newton step of W with ``forms``; sets last_update."""
        ak, Lk, Fw, Jw = forms
        self.u_lag.interpolate(flow.velocity())
        self.k_n.x.array[:] = self.k.x.array
        self.W_n.x.array[:] = self.W.x.array
        if self._W_wf is not None:
            self.update_wall_function(flow)
        # k
        A, b = self._Ak, self._bk
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, ak, bcs=self._bcs_k)
        A.assemble()
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, Lk)
        fem_petsc.apply_lifting(b, [ak], bcs=[self._bcs_k])
        b.ghostUpdate(PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(b, self._bcs_k)
        self._solve(self._ksp_k, b, self.k.x.petsc_vec, "k")
        self.k.x.scatter_forward()
        np.maximum(self.k.x.array, self.k_min, out=self.k.x.array)
        if forms is self._time_forms:
            proposed = self.k.x.array - self.k_n.x.array
            self.k.x.array[:] = self.k_n.x.array + self._relax_k(proposed) * proposed
        for bc in self._bcs_k:  # the wall values again after the clip
            bc.set(self.k.x.array)
        # W: one Newton step, clamped
        A, b = self._Aw, self._bw
        x = self.W.x.petsc_vec
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, Fw)
        fem_petsc.apply_lifting(b, [Jw], bcs=[self._bcs_W], x0=[x], alpha=-1.0)
        b.ghostUpdate(PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(b, self._bcs_W, x0=x, alpha=-1.0)
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, Jw, bcs=self._bcs_W, diag=1.0)
        A.assemble()
        self._solve(self._ksp_w, b, self._dW, "ln omega")
        dW = self._dW.array
        if forms is self._time_forms:
            dW_limit = self._damp_oscillations(dW)
        else:
            dW_limit = self.settings.max_dW
        np.clip(dW, -dW_limit, dW_limit, out=dW)
        x.axpy(-1.0, self._dW)
        self.W.x.scatter_forward()
        comm = self.mesh.comm
        n_own = self.S1.dofmap.index_map.size_local
        dk = self.k.x.array[:n_own] - self.k_n.x.array[:n_own]
        self.last_update = {
            "dW": comm.allreduce(float(np.abs(dW).max(initial=0.0)), op=MPI.MAX),
            "dk": np.sqrt(comm.allreduce(float(dk @ dk), op=MPI.SUM)
                          / max(comm.allreduce(float(self.k.x.array[:n_own]
                                                     @ self.k.x.array[:n_own]), op=MPI.SUM),
                                1e-300)),
        }
        if not (np.isfinite(self.last_update["dW"]) and np.isfinite(self.last_update["dk"])):
            raise ConvergenceError("rans: k or ln(omega) is not finite")

    def _solve(self, ksp, b, x, what):
        """Solve; on a failure reset the LU factorisations (a failed one keeps failing)."""
        try:
            ksp.solve(b, x)
        except PETSc.Error as exc:
            self.reset_factorisations()
            raise ConvergenceError(f"rans: linear solve of {what} failed ({exc})") from exc
        reason = ksp.getConvergedReason()
        if reason < 0:
            self.reset_factorisations()
            raise ConvergenceError(f"rans: linear solve of {what} failed (KSP reason {reason})")

    def frozen(self) -> bool:
        """True while k and W are frozen or the eddy-viscosity floor is still being released."""
        return self._calls <= self.settings.frozen_iterations or \
            float(self._floor.value) > 0.0

    def converged(self) -> bool:
        if self.frozen():
            return False
        u = self.last_update
        return u["dW"] < self.settings.rtol and u["dk"] < self.settings.rtol

    def residual_summary(self) -> str:
        u = self.last_update
        return f"|dW|max {u['dW']:.2e} |dk|/|k| {u['dk']:.2e}"

    def snapshot(self) -> tuple:
        """A copy of k, ln(omega), the lagged velocity, the floor and the time levels.

        Also the wall function's ln(omega) wall values: they are set again only when k and
        omega are next updated, so a restored state carries its own (without them the first
        steps after a restore see the wall values of the solve in between; :meth:`restart`
        sets them from the uniform flow).
        """
        levels = None if self._levels is None else [f.x.array.copy() for f in self._levels]
        wall = None if self._W_wf is None else self._W_wf.x.array.copy()
        return (self.k.x.array.copy(), self.W.x.array.copy(), self.u_lag.x.array.copy(),
                float(self._floor.value), levels, wall)

    def restore(self, snap: tuple) -> None:
        k, W, u, floor, levels, wall = snap
        self.k.x.array[:], self.W.x.array[:], self.u_lag.x.array[:] = k, W, u
        self._floor.value = floor
        if wall is not None:
            self._W_wf.x.array[:] = wall
        if levels is not None and self._levels is not None:
            for f, a in zip(self._levels, levels, strict=True):
                f.x.array[:] = a

    def save_state(self):
        self._saved = self.snapshot()

    def restore_state(self):
        self.restore(self._saved)

    def eddy_viscosity(self) -> fem.Function:
        """nu_t interpolated into P1 (for output only; the solver uses the exact expression)."""
        f = fem.Function(self.S1, name="nu_t")
        f.interpolate(fem.Expression(self.nu_t, self.S1.element.interpolation_points))
        return f
