r"""Quasi-static finite-strain solid on a reference mesh: mixed u-p or displacement formulation.

Mixed (Taylor-Hood P2-P1, perturbed Lagrangian), for nearly incompressible materials :math:`m`
(:math:`\kappa \ge 20\mu`) on :math:`\Omega_m`; compressible ones (a stiff layer) use their full
:math:`\psi(\mathbf F)` and carry no pressure, so p is discontinuous across their interface:

.. math::
    \Pi(\mathbf u, p) = \sum_m \int_{\Omega_m}
        \Big[\psi^m_\mathrm{iso}(\mathbf F) + p\,(J - 1) - \frac{p^2}{2\kappa_m}\Big]
        \,\mathrm d\Omega,

    R(\mathbf u, p; \delta\mathbf u, \delta p) = D\Pi[\delta\mathbf u, \delta p]
        + \sum_c \int_{\Gamma_c} p_c\, J\mathbf F^{-T}\mathbf N\cdot\delta\mathbf u\,\mathrm d\Gamma
        - \int_{\Gamma_t} \hat{\mathbf t}\cdot\delta\mathbf u\,\mathrm d\Gamma
        - \int_\Omega \mathbf b\cdot\delta\mathbf u\,\mathrm d\Omega = 0,

so that :math:`p = \kappa (J - 1)` is the volumetric stress and the discrete problem does not
lock as :math:`\kappa/\mu \to \infty`. :math:`p_c` is a follower pressure on a cavity wall
:math:`\Gamma_c` (:math:`\mathbf N` the outward normal of the solid, so the load is
:math:`-p_c \mathbf n\,\mathrm da` in the deformed state), :math:`\hat{\mathbf t}` a nominal
traction
(force per reference area, a dead load: what the fluid coupling sets), :math:`\mathbf b` a body
force per reference volume. The displacement formulation uses :math:`\psi(\mathbf F)` in place of
the bracket. Plane strain embeds the 2x2 deformation gradient with :math:`F_{33} = 1`.

Newton (PETSc SNES, LU by MUMPS) is run inside a load continuation that cuts the step back on
failure.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import basix.ufl
import dolfinx
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem.petsc import NonlinearProblem
from mpi4py import MPI
from petsc4py import PETSc

from fsi.errors import ConvergenceError, ParameterError
from fsi.solid.materials import Material

log = logging.getLogger("fsi.solid")

NEARLY_INCOMPRESSIBLE = 20.0
"""kappa/mu from which a material carries the pressure field of the mixed formulation."""


@dataclass
class SolverSettings:
    """Numerical settings of the solid solver.

    Attributes:
        formulation: "mixed" (Taylor-Hood u-p, for nearly incompressible materials) or
            "displacement".
        degree: polynomial degree of the displacement (mixed: >= 2, pressure one lower).
        quadrature_degree: quadrature degree of the stiffness terms; 0 means 2 * degree.
        linear_solver: "mumps" (LU). An iterative option (GAMG for 3D) is planned; a first
            CG + GAMG trial did not converge on Cook's membrane and was removed.
        newton_rtol: relative residual tolerance of Newton.
        newton_stol: relative step tolerance of Newton.
        newton_max_it: Newton iterations per load step, >= 1.
        load_steps: initial number of load steps of a continuation, >= 1.
        predictor: Newton's start in a continuation step: "secant" (extrapolated from the
            last two converged steps) or "none" (the last converged state).
        max_cutbacks: step halvings allowed before a continuation gives up, >= 0.
        atol_factor: absolute Newton tolerance as a fraction of the largest initial residual
            seen (a state already converged to round-off is accepted as is), (0, 1). Coupled
            problems need a small one: a load change below it would not move the solid.
    """

    formulation: str = "mixed"
    degree: int = 2
    quadrature_degree: int = 0
    linear_solver: str = "mumps"
    newton_rtol: float = 1e-10
    newton_stol: float = 1e-10
    newton_max_it: int = 20
    load_steps: int = 4
    predictor: str = "secant"
    max_cutbacks: int = 10
    atol_factor: float = 1e-9

    def __post_init__(self):
        if self.formulation not in ("mixed", "displacement"):
            raise ParameterError("formulation", self.formulation, "mixed|displacement")
        if self.linear_solver != "mumps":
            raise ParameterError("linear_solver", self.linear_solver, "mumps")
        lowest = 2 if self.formulation == "mixed" else 1
        if not lowest <= self.degree <= 4:
            raise ParameterError("degree", self.degree, f"[{lowest}, 4] ({self.formulation})")
        if not 0 < self.newton_rtol < 1:
            raise ParameterError("newton_rtol", self.newton_rtol, "(0, 1)")
        if self.newton_max_it < 1:
            raise ParameterError("newton_max_it", self.newton_max_it, "[1, inf)")
        if self.load_steps < 1:
            raise ParameterError("load_steps", self.load_steps, "[1, inf)")
        if self.predictor not in ("secant", "none"):
            raise ParameterError("predictor", self.predictor, "secant|none")
        if self.max_cutbacks < 0:
            raise ParameterError("max_cutbacks", self.max_cutbacks, "[0, inf)")
        if not 0 < self.atol_factor < 1:
            raise ParameterError("atol_factor", self.atol_factor, "(0, 1)")


@dataclass
class StepRecord:
    """One converged load step: continuation parameter reached and Newton iterations used."""

    load: float
    newton_iterations: int


class ContinuationError(ConvergenceError):
    """A continuation stopped: ``last_converged`` is the load parameter of the kept state."""

    def __init__(self, message: str, last_converged: float, records: list[StepRecord]):
        super().__init__(message)
        self.last_converged = last_converged
        self.records = records


def plane_strain_3x3(F):
    """Embed a 2x2 deformation gradient in 3x3 with F33 = 1 (a 3x3 one is returned as is)."""
    if F.ufl_shape == (3, 3):
        return F
    return ufl.as_matrix([[F[0, 0], F[0, 1], 0], [F[1, 0], F[1, 1], 0], [0, 0, 1]])


@dataclass
class _Loads:
    pressures: list = field(default_factory=list)  # (facet tag, Constant)
    tractions: list = field(default_factory=list)  # (facet tag, Function)
    body_forces: list = field(default_factory=list)  # UFL vectors


class HyperelasticSolid:
    """Finite-strain solid with materials per cell tag, Dirichlet conditions and loads.

    Build it, add boundary conditions and loads, then call :meth:`newton` or
    :meth:`continuation`. The forms are compiled at the first solve.

    Args:
        mesh: reference mesh (2D means plane strain).
        materials: cell tag -> material; the key ``None`` means the whole mesh.
        cell_tags: cell markers (needed for more than one material).
        facet_tags: facet markers used by :meth:`clamp`, :meth:`add_pressure` and friends.
        settings: numerical settings.
        prefix: PETSc options prefix.
    """

    def __init__(self, mesh, materials: dict, cell_tags=None, facet_tags=None,
                 settings: SolverSettings | None = None, prefix: str = "fsi_solid_"):
        self.mesh, self.cell_tags, self.facet_tags = mesh, cell_tags, facet_tags
        self.settings = s = settings or SolverSettings()
        self.materials = materials
        self.prefix = prefix
        self.mixed = s.formulation == "mixed"
        for m in materials.values():
            if self.mixed and not m.split:
                raise ParameterError("formulation", "mixed",
                                     f"displacement ({type(m).__name__} has no volumetric split)")
        gdim = mesh.geometry.dim
        cell = mesh.basix_cell()
        Pu = basix.ufl.element("Lagrange", cell, s.degree, shape=(gdim,))
        if self.mixed:
            Pp = basix.ufl.element("Lagrange", cell, s.degree - 1)
            self.W = fem.functionspace(mesh, basix.ufl.mixed_element([Pu, Pp]))
            self.U = self.W.sub(0)
        else:
            self.W = fem.functionspace(mesh, Pu)
            self.U = self.W
        self.V = self.U.collapse()[0] if self.mixed else self.W
        self.w = fem.Function(self.W, name="state")
        self._bcs: list = []
        self._loads = _Loads()
        self._problem: NonlinearProblem | None = None
        q = s.quadrature_degree or 2 * s.degree
        md = {"quadrature_degree": q}
        self.dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_tags, metadata=md)
        self.ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, metadata=md)
        self._saved: np.ndarray | None = None
        self._pressure_pins: list = []
        self._residual_scale = 0.0  # largest initial Newton residual seen (sets the atol floor)

    # -- kinematics -------------------------------------------------------------------------
    @property
    def u(self):
        """Displacement as a UFL expression of the state."""
        return ufl.split(self.w)[0] if self.mixed else self.w

    def deformation_gradient(self):
        """F = I + grad u (gdim x gdim)."""
        return ufl.Identity(self.mesh.geometry.dim) + ufl.grad(self.u)

    # -- boundary conditions and loads --------------------------------------------------------
    def _facets(self, where) -> np.ndarray:
        fdim = self.mesh.topology.dim - 1
        if isinstance(where, (int, np.integer)):
            return self.facet_tags.find(int(where))
        if where == "boundary":
            self.mesh.topology.create_connectivity(fdim, fdim + 1)
            return dolfinx.mesh.exterior_facet_indices(self.mesh.topology)
        return dolfinx.mesh.locate_entities_boundary(self.mesh, fdim, where)

    def _dirichlet(self, sub, facets, value=None) -> fem.DirichletBC:
        fdim = self.mesh.topology.dim - 1
        if sub is self.W:
            g = fem.Function(self.W)
            if value is not None:
                g.interpolate(fem.Expression(value, self.W.element.interpolation_points))
            dofs = fem.locate_dofs_topological(self.W, fdim, facets)
            return fem.dirichletbc(g, dofs)
        V, _ = sub.collapse()
        g = fem.Function(V)
        if value is not None:
            g.interpolate(fem.Expression(value, V.element.interpolation_points))
        dofs = fem.locate_dofs_topological((sub, V), fdim, facets)
        return fem.dirichletbc(g, dofs, sub)

    def clamp(self, where, components: tuple[int, ...] | None = None) -> None:
        """Clamp: u = 0 (or only the given components) on a facet tag, "boundary" or a marker."""
        facets = self._facets(where)
        if components is None:
            self._bcs.append(self._dirichlet(self.U, facets))
        else:
            self._bcs += [self._dirichlet(self.U.sub(i), facets) for i in components]
        self._problem = None

    def prescribe(self, where, value) -> fem.Function:
        """Prescribe u = value (UFL vector of x) on facets; returns the boundary-value Function."""
        bc = self._dirichlet(self.U, self._facets(where), value)
        self._bcs.append(bc)
        self._problem = None
        return bc.g

    def add_pressure(self, tag: int, value_Pa: float = 0.0) -> fem.Constant:
        """Follower pressure on facets ``tag`` (pushing into the solid); returns its Constant."""
        c = fem.Constant(self.mesh, PETSc.ScalarType(value_Pa))
        self._loads.pressures.append((tag, c))
        self._problem = None
        return c

    def add_traction(self, tag: int) -> fem.Function:
        """Nominal traction (force per reference area, dead load) on ``tag``; returns it, zero."""
        t = fem.Function(self.V, name="traction")
        self._loads.tractions.append((tag, t))
        self._problem = None
        return t

    def add_body_force(self, b) -> None:
        """Body force per unit reference volume (UFL vector)."""
        self._loads.body_forces.append(b)
        self._problem = None

    # -- forms --------------------------------------------------------------------------------
    def _residual(self):
        F = ufl.variable(self.deformation_gradient())
        F3 = plane_strain_3x3(F)
        J = ufl.det(F)
        if self.mixed:
            _, p = ufl.split(self.w)
            v, _ = ufl.TestFunctions(self.W)
        else:
            v = ufl.TestFunction(self.W)
        energy = 0
        for tag, mat in self.materials.items():
            dx = self.dx if tag is None else self.dx(tag)
            if self.mixed and self._uses_pressure(mat):
                energy += (mat.psi_iso(F3) + p * (J - 1) - p**2 / (2 * mat.kappa)) * dx
            else:
                energy += mat.psi(F3) * dx
        R = ufl.derivative(energy, self.w, ufl.TestFunction(self.W))
        for tag, pc in self._loads.pressures:
            n0 = ufl.FacetNormal(self.mesh)
            R += pc * J * ufl.dot(ufl.inv(F).T * n0, v) * self.ds(tag)
        for tag, t in self._loads.tractions:
            R -= ufl.dot(t, v) * self.ds(tag)
        for b in self._loads.body_forces:
            R -= ufl.dot(b, v) * self.dx
        return R

    def _petsc_options(self) -> dict:
        s = self.settings
        opts = {
            "snes_type": "newtonls",
            "snes_linesearch_type": "basic",
            "snes_rtol": s.newton_rtol,
            "snes_atol": 1e-14,
            "snes_stol": s.newton_stol,
            "snes_max_it": s.newton_max_it,
            "snes_divergence_tolerance": 1e8,
        }
        opts |= {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                 "mat_mumps_icntl_14": 200}
        return opts

    @staticmethod
    def _uses_pressure(mat: Material) -> bool:
        """Nearly incompressible materials carry the pressure field; the others do not."""
        return mat.kappa >= NEARLY_INCOMPRESSIBLE * mat.mu

    def _pin_unused_pressure(self) -> list:
        """Pin p = 0 at pressure dofs that touch no pressure-carrying cell.

        So the pressure is discontinuous across the interface between a nearly incompressible
        and a compressible material (a stiff layer): the compressible side has no pressure. A
        continuous p across such an interface ties the two volumetric stresses together and
        pollutes the solution (wing TE deflection 70 % too large on the coarse mesh).
        """
        if not self.mixed:
            return []
        if None in self.materials:
            if not self._uses_pressure(self.materials[None]):
                raise ParameterError("formulation", "mixed", "displacement",
                                     "the material is compressible (kappa < 20 mu)")
            return []
        tdim = self.mesh.topology.dim
        Q, _ = self.W.sub(1).collapse()
        with_p, without_p = [], []
        for tag, mat in self.materials.items():
            (with_p if self._uses_pressure(mat) else without_p).append(self.cell_tags.find(tag))
        if not without_p:
            return []
        keep = fem.locate_dofs_topological((self.W.sub(1), Q), tdim, np.concatenate(with_p))
        free = fem.locate_dofs_topological((self.W.sub(1), Q), tdim, np.concatenate(without_p))
        unused = ~np.isin(free[0], keep[0])
        dofs = [free[0][unused], free[1][unused]]
        return [fem.dirichletbc(fem.Function(Q), dofs, self.W.sub(1))]

    def _build(self) -> NonlinearProblem:
        self._bcs = [bc for bc in self._bcs if bc not in self._pressure_pins]
        self._pressure_pins = self._pin_unused_pressure()
        self._bcs += self._pressure_pins
        R = self._residual()
        Jac = ufl.derivative(R, self.w, ufl.TrialFunction(self.W))
        problem = NonlinearProblem(R, self.w, bcs=self._bcs, J=Jac,
                                   petsc_options_prefix=self.prefix,
                                   petsc_options=self._petsc_options())

        def monitor(snes, it, norm):
            if it == 0:
                self._residual_scale = max(self._residual_scale, norm)
            log.debug("    newton %2d  |R| = %.3e", it, norm)

        problem.solver.setMonitor(monitor)
        return problem

    # -- solves -------------------------------------------------------------------------------
    def newton(self) -> int:
        """One Newton solve at the current loads; returns iterations, restores state on failure."""
        if self._problem is None:
            self._problem = self._build()
        backup = self.w.x.array.copy()
        snes = self._problem.solver
        # Absolute floor: a state already converged (round-off residual) is accepted as is.
        snes.setTolerances(atol=self.settings.atol_factor * self._residual_scale)
        try:
            self._problem.solve()
            reason = snes.getConvergedReason()
        except PETSc.Error:
            reason = -100
        finite = self.mesh.comm.allreduce(bool(np.isfinite(self.w.x.array).all()), op=MPI.LAND)
        its = snes.getIterationNumber()
        if reason <= 0 or not finite:
            self.w.x.array[:] = backup
            raise ConvergenceError(f"Newton failed after {its} iterations (SNES reason {reason})")
        return its

    def continuation(self, set_load: Callable[[float], None], steps: int | None = None,
                     label: str = "load") -> list[StepRecord]:
        """Drive ``set_load(s)`` from s = 0 (the current, converged state) to s = 1.

        Steps start at 1/steps, grow by 1.5 after an easy step, halve after a failure. After
        ``max_cutbacks`` halvings the last converged state is kept and :class:`ContinuationError`
        says where it stopped.

        With ``settings.predictor == "secant"`` Newton starts each step after the first from
        the line through the last two converged states,

            w_0(s) = w(s_k) + (s - s_k) / (s_k - s_{k-1}) (w(s_k) - w(s_{k-1})),

        instead of from w(s_k); a failed step goes back to w(s_k) before it is cut.
        """
        s = self.settings
        ds = 1.0 / (steps or s.load_steps)
        min_ds = ds / 2**s.max_cutbacks
        done, records = 0.0, []
        w = self.w.x.array
        w_done, w_before, before = w.copy(), None, None
        while done < 1.0 - 1e-12:
            trial = min(1.0, done + ds)
            set_load(trial)
            if s.predictor == "secant" and w_before is not None:
                w[:] = w_done + (trial - done) / (done - before) * (w_done - w_before)
            try:
                its = self.newton()
            except ConvergenceError as exc:
                w[:] = w_done
                ds /= 2
                log.info("  %s %.4f: %s; cutting the step back to %.4g", label, trial, exc, ds)
                if ds < min_ds:
                    set_load(done)
                    raise ContinuationError(
                        f"{label} continuation stopped at {done:.6g} of 1 after "
                        f"{s.max_cutbacks} cut-backs", done, records) from exc
                continue
            w_before, before = w_done, done
            w_done = w.copy()
            done = trial
            records.append(StepRecord(done, its))
            log.info("  %s %.4f converged in %d Newton iterations", label, done, its)
            if its <= 5:
                ds *= 1.5
        return records

    # -- state --------------------------------------------------------------------------------
    def displacement(self) -> fem.Function:
        """A copy of the displacement field (in the collapsed space V)."""
        if not self.mixed:
            u = fem.Function(self.V, name="displacement")
            u.x.array[:] = self.w.x.array
            return u
        u = self.w.sub(0).collapse()
        u.name = "displacement"
        return u

    def pressure(self) -> fem.Function | None:
        """A copy of the volumetric stress field p (mixed formulation only)."""
        if not self.mixed:
            return None
        p = self.w.sub(1).collapse()
        p.name = "pressure"
        return p

    def save_state(self) -> None:
        """Remember the current state (for the coupling's checkpoint/restore)."""
        self._saved = self.w.x.array.copy()

    def restore_state(self) -> None:
        """Go back to the last saved state."""
        if self._saved is not None:
            self.w.x.array[:] = self._saved
            self.w.x.scatter_forward()

    @property
    def num_dofs(self) -> int:
        """Global number of degrees of freedom."""
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs
