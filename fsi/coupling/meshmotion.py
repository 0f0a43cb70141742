r"""Mesh motion for the ALE fluid: pseudo-elastic extension of the interface displacement.

The fluid mesh displacement :math:`\mathbf d` (in the mesh's own coordinate space, so every
geometry node moves) solves linear elasticity on the reference mesh with a stiffness that grows
as cells get small, so the fine cells of a boundary layer move almost rigidly with the wall and
the large cells far away absorb the deformation:

.. math::
    \int_\Omega \frac{\bar A}{|K|}\,\Big[2\boldsymbol\varepsilon(\mathbf d):
        \boldsymbol\varepsilon(\mathbf e) + \lambda_r\,(\nabla\cdot\mathbf d)
        (\nabla\cdot\mathbf e)\Big]\,\mathrm d\Omega = 0
    \quad\forall\mathbf e,

:math:`\mathbf d = \hat{\mathbf d}` on the moving walls and :math:`\mathbf 0` on the rest of
the boundary (|K| the reference cell area, :math:`\bar A` its mean, :math:`\lambda_r = 1`). The
operator does not change, so it is factorised once (MUMPS) and every move is one solve.

After a move the Jacobian determinant is checked at the nodes of every cell against its
reference value: a ratio <= 0 (an inverted cell) or below ``min_jacobian_ratio`` stops with
:class:`MeshMotionError`, naming the place, and the mesh is left where it was.

The mesh velocity for the ALE terms is the time scheme's derivative of the node positions
(:meth:`MeshMotion.velocity`: BDF1 for the first step, BDF2 after).
"""

import logging

import basix
import dolfinx.mesh
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from fsi.errors import ConvergenceError, ParameterError

log = logging.getLogger("fsi.coupling")


class MeshMotionError(ConvergenceError):
    """The moved mesh has inverted or badly distorted cells."""


class MeshMotion:
    """Pseudo-elastic mesh motion of a (fluid) mesh.

    Args:
        mesh: the mesh to move (its current node positions are the reference).
        facet_tags: boundary markers.
        moving_tags: tags of the boundary whose displacement is prescribed by :meth:`move`.
        min_jacobian_ratio: smallest allowed det J / det J_ref at any cell node, in (0, 1).
        stiffening: exponent of the inverse cell area in the stiffness, >= 0.
        prefix: PETSc options prefix.
    """

    def __init__(self, mesh, facet_tags, moving_tags: tuple[int, ...],
                 min_jacobian_ratio: float = 0.05, stiffening: float = 1.0,
                 prefix: str = "fsi_mesh_"):
        if not 0.0 < min_jacobian_ratio < 1.0:
            raise ParameterError("mesh_motion.min_jacobian_ratio", min_jacobian_ratio, "(0, 1)")
        if stiffening < 0:
            raise ParameterError("mesh_motion.stiffening", stiffening, ">= 0")
        self.mesh, self.min_ratio = mesh, min_jacobian_ratio
        comm = mesh.comm
        tdim = mesh.topology.dim
        fdim = tdim - 1
        self.V = fem.functionspace(mesh, mesh.ufl_domain().ufl_coordinate_element())
        self.d = fem.Function(self.V, name="mesh_displacement")
        self.wall = fem.Function(self.V)  # prescribed wall displacement
        self._history = [np.zeros_like(self.d.x.array), np.zeros_like(self.d.x.array)]
        # V dof -> geometry node (same element, same local layout per cell)
        ncells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(
            tdim).num_ghosts
        geo = mesh.geometry.dofmaps[0][:ncells]
        dofs = self.V.dofmap.list[:ncells]
        self._node = np.empty(self.V.dofmap.index_map.size_local
                              + self.V.dofmap.index_map.num_ghosts, dtype=np.int64)
        self._node[dofs.ravel()] = geo.ravel()
        self.gdim = mesh.geometry.dim
        self.x_ref = mesh.geometry.x[:, : self.gdim].copy()
        assert np.allclose(self.V.tabulate_dof_coordinates()[:, : self.gdim],
                           self.x_ref[self._node]), "coordinate space and geometry differ"
        # boundary conditions: moving walls get `wall`, the rest of the boundary is fixed
        mesh.topology.create_connectivity(fdim, tdim)
        moving = np.unique(np.concatenate([facet_tags.find(t) for t in moving_tags]))
        boundary = dolfinx.mesh.exterior_facet_indices(mesh.topology)
        fixed = np.setdiff1d(boundary, moving)
        self.moving_dofs = fem.locate_dofs_topological(self.V, fdim, moving)
        fixed_dofs = np.setdiff1d(fem.locate_dofs_topological(self.V, fdim, fixed),
                                  self.moving_dofs)
        self._bcs = [fem.dirichletbc(self.wall, self.moving_dofs),
                     fem.dirichletbc(fem.Function(self.V), fixed_dofs)]
        # stiffness ~ 1 / |K|^stiffening (reference cell size)
        DG0 = fem.functionspace(mesh, ("DG", 0))
        area = fem.Function(DG0)
        # |det J| at the cell midpoint: proportional to the area, also on curved cells
        area.interpolate(fem.Expression(abs(ufl.JacobianDeterminant(mesh)),
                                        DG0.element.interpolation_points))
        nloc = DG0.dofmap.index_map.size_local
        mean = comm.allreduce(area.x.array[:nloc].sum(), op=MPI.SUM) / comm.allreduce(
            nloc, op=MPI.SUM)
        stiff = fem.Function(DG0)
        stiff.x.array[:] = (mean / area.x.array) ** stiffening
        d, e = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)

        def eps(a):
            return ufl.sym(ufl.grad(a))

        a = stiff * (2 * ufl.inner(eps(d), eps(e)) + ufl.div(d) * ufl.div(e)) * ufl.dx
        # Both matrices belong to the reference mesh: the lifting of the wall values must not
        # be re-assembled on the moved mesh (that made d depend on the previous position).
        a = fem.form(a)
        self._A_free = fem_petsc.assemble_matrix(a)  # no boundary conditions: for the lifting
        self._A_free.assemble()
        self.A = fem_petsc.assemble_matrix(a, bcs=self._bcs)
        self.A.assemble()
        self.b = self.A.createVecRight()
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setOperators(self.A)
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        self.ksp.setFromOptions()
        # Jacobian determinants at the geometry nodes of each cell, reference values
        points = _reference_nodes(mesh)
        self._detJ = fem.Expression(ufl.JacobianDeterminant(mesh), points)
        self._cells = np.arange(mesh.topology.index_map(tdim).size_local, dtype=np.int32)
        self._detJ_ref = self._jacobians()

    # -- motion --------------------------------------------------------------------------------
    def _jacobians(self) -> np.ndarray:
        return self._detJ.eval(self.mesh, self._cells).reshape(len(self._cells), -1)

    def wall_points(self) -> np.ndarray:
        """Reference coordinates of the moving-wall dofs on this rank (owned and ghost)."""
        return self.x_ref[self._node[self.moving_dofs]]

    def move(self, wall_displacement: np.ndarray) -> dict:
        """Move the mesh to ``x_ref + d`` with ``d = wall_displacement`` at :meth:`wall_points`.

        Returns:
            dict with min_jacobian_ratio (smallest det J / det J_ref over all cell nodes).

        Raises:
            MeshMotionError: inverted or too distorted cells; the mesh stays where it was.
        """
        bs = self.gdim
        values = np.asarray(wall_displacement, dtype=float).reshape(-1, bs)
        for i in range(bs):
            self.wall.x.array[self.moving_dofs * bs + i] = values[:, i]
        self.wall.x.scatter_forward()
        # b = -A g off the walls, b = g on them
        self._A_free.mult(self.wall.x.petsc_vec, self.b)
        self.b.scale(-1.0)
        fem_petsc.set_bc(self.b, self._bcs)
        previous = self.d.x.array.copy()
        self.ksp.solve(self.b, self.d.x.petsc_vec)
        if self.ksp.getConvergedReason() < 0:
            raise MeshMotionError(f"mesh motion: linear solve failed "
                                  f"(KSP reason {self.ksp.getConvergedReason()})")
        self.d.x.scatter_forward()
        self._place(self.d.x.array)
        ratio = self._jacobians() / self._detJ_ref
        local_min = ratio.min() if ratio.size else np.inf
        worst = self.mesh.comm.allreduce((local_min, self.mesh.comm.rank), op=MPI.MINLOC)
        if worst[0] <= self.min_ratio:
            where = None
            if self.mesh.comm.rank == worst[1]:
                cell = int(np.argmin(ratio.min(axis=1)))
                where = self.x_ref[self.mesh.geometry.dofmaps[0][cell]].mean(axis=0)
            where = self.mesh.comm.bcast(where, root=worst[1])
            self.d.x.array[:] = previous
            self._place(previous)
            kind = "inverted" if worst[0] <= 0 else "badly distorted"
            raise MeshMotionError(
                f"mesh motion: {kind} cell near ({where[0]:.4g}, {where[1]:.4g}) m: det J / "
                f"det J_ref = {worst[0]:.3g} (limit {self.min_ratio}); the mesh was not moved; "
                f"largest wall displacement {self._max_wall():.4g} m")
        return {"min_jacobian_ratio": float(worst[0])}

    def state(self) -> np.ndarray:
        """The current mesh displacement (a copy), for :meth:`set_state`."""
        return self.d.x.array.copy()

    def set_state(self, d_array: np.ndarray) -> None:
        """Put the mesh back at a displacement returned by :meth:`state`."""
        self.d.x.array[:] = d_array
        self._place(d_array)

    def destroy(self) -> None:
        """Free the PETSc matrices and the LU factor now (collective).

        See :meth:`fsi.fluid.ns.IncompressibleFlow.destroy`.
        """
        for obj in (self.ksp, self.A, self._A_free, self.b):
            obj.destroy()

    def _max_wall(self) -> float:
        bs = self.gdim
        w = self.wall.x.array.reshape(-1, bs)
        return self.mesh.comm.allreduce(float(np.linalg.norm(w, axis=1).max(initial=0.0)),
                                        op=MPI.MAX)

    def _place(self, d_array: np.ndarray) -> None:
        bs = self.gdim
        x = self.mesh.geometry.x
        x[self._node, :bs] = self.x_ref[self._node] + d_array.reshape(-1, bs)

    # -- time levels ---------------------------------------------------------------------------
    def velocity(self, dt: float, bdf2: bool) -> fem.Function:
        """Mesh velocity of the current positions relative to the accepted time levels."""
        w = fem.Function(self.V, name="mesh_velocity")
        d, dn, dnn = self.d.x.array, self._history[0], self._history[1]
        if bdf2:
            w.x.array[:] = (1.5 * d - 2.0 * dn + 0.5 * dnn) / dt
        else:
            w.x.array[:] = (d - dn) / dt
        return w

    def start_unsteady(self) -> None:
        """The current positions are both earlier time levels (a mesh at rest)."""
        self._history = [self.d.x.array.copy(), self.d.x.array.copy()]

    def accept_step(self) -> None:
        """The current positions become the newest time level."""
        self._history = [self.d.x.array.copy(), self._history[0]]


def _reference_nodes(mesh) -> np.ndarray:
    """Reference coordinates of the geometry nodes of a cell (where det J is checked)."""
    cmap = mesh.geometry.cmaps[0]
    cell = {2: basix.CellType.triangle, 3: basix.CellType.tetrahedron}[mesh.topology.dim]
    if mesh.topology.cell_name() == "quadrilateral":
        cell = basix.CellType.quadrilateral
    el = basix.create_element(basix.ElementFamily.P, cell, cmap.degree,
                              basix.LagrangeVariant.equispaced)
    return el.points
