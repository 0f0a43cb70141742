r"""The structure's side of the coupling: nodal forces in, interface displacement out.

The fluid hands over *nodal forces* :math:`\mathbf f_i` at the solid's interface dofs (after
the conservative map). The solid turns them into the nominal traction :math:`\hat{\mathbf t}`
of its weak form, :math:`-\int_{\Gamma}\hat{\mathbf t}\cdot\delta\mathbf u\,\mathrm d\Gamma`,
by solving with the interface mass matrix,

.. math:: \sum_j \Big(\int_\Gamma \phi_i\phi_j\,\mathrm d\Gamma\Big)\,\hat{\mathbf t}_j
    = \mathbf f_i,

so the load vector assembled from :math:`\hat{\mathbf t}` is exactly the given nodal forces
(to the round-off of one LU solve) and the traction field is a plottable, mesh-independent
quantity in Pa. Forces are dead loads during one solid solve (they change between coupling
iterations).
"""

import logging

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from fsi.errors import ConvergenceError
from fsi.solid.solver import ContinuationError, HyperelasticSolid

log = logging.getLogger("fsi.solid")


class SolidInterface:
    """Coupling adapter of a :class:`HyperelasticSolid`.

    Args:
        solid: the solid; its loads and boundary conditions are already set.
        traction: the nominal traction Function registered by ``solid.add_traction(tags)``.
        tags: facet tags of the wetted interface.
    """

    def __init__(self, solid: HyperelasticSolid, traction: fem.Function, tags: tuple[int, ...]):
        self.solid, self.traction = solid, traction
        V = traction.function_space
        mesh = solid.mesh
        self.gdim = mesh.geometry.dim
        fdim = mesh.topology.dim - 1
        facets = np.unique(np.concatenate([solid.facet_tags.find(t) for t in tags]))
        nodes = fem.locate_dofs_topological(V, fdim, facets)
        self.nodes = nodes[nodes < V.dofmap.index_map.size_local]
        self.points = V.tabulate_dof_coordinates()[self.nodes, : self.gdim]
        # interface mass matrix, identity on every other dof
        others = np.setdiff1d(np.arange(V.dofmap.index_map.size_local
                                        + V.dofmap.index_map.num_ghosts, dtype=np.int32), nodes)
        bc = fem.dirichletbc(fem.Function(V), others)
        t, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=solid.facet_tags)
        self._ds = ds(tuple(tags))
        # the zero cell term only gives every dof a diagonal entry in the sparsity pattern
        zero = fem.Constant(mesh, PETSc.ScalarType(0.0))
        M = fem_petsc.assemble_matrix(
            fem.form(ufl.inner(t, v) * self._ds + zero * ufl.inner(t, v) * ufl.dx), bcs=[bc])
        M.assemble()
        self._ksp = PETSc.KSP().create(mesh.comm)
        self._ksp.setOptionsPrefix(solid.prefix + "interface_")
        self._ksp.setOperators(M)
        self._ksp.setType("preonly")
        self._ksp.getPC().setType("lu")
        self._ksp.getPC().setFactorSolverType("mumps")
        self._rhs = M.createVecRight()
        self._saved_traction = traction.x.array.copy()

    def set_forces(self, forces: np.ndarray) -> None:
        """Nodal forces at the owned interface dofs, (n, gdim) [N (per m of span in 2D)]."""
        bs = self.gdim
        f = np.asarray(forces, dtype=float).reshape(-1, bs)
        arr = np.zeros(self._rhs.getLocalSize())  # owned entries (not a ghosted vector)
        for i in range(bs):
            arr[self.nodes * bs + i] = f[:, i]
        self._rhs.setArray(arr)
        self._ksp.solve(self._rhs, self.traction.x.petsc_vec)
        self.traction.x.scatter_forward()

    def load_total(self) -> np.ndarray:
        """Total force of the traction load, the integral of t over the interface [N/m]."""
        comm = self.solid.mesh.comm
        return np.array([comm.allreduce(fem.assemble_scalar(fem.form(
            self.traction[i] * self._ds)), op=MPI.SUM) for i in range(self.gdim)])

    def displacement(self) -> np.ndarray:
        """Displacement at the owned interface dofs, (n, gdim) [m]."""
        u = self.solid.displacement()
        bs = self.gdim
        return u.x.array.reshape(-1, bs)[self.nodes].copy()

    def solve(self, forces: np.ndarray) -> np.ndarray:
        """Equilibrium under the other loads plus ``forces``; returns :meth:`displacement`.

        Newton from the current state; if it fails, the load goes from the previous forces to
        the new ones by continuation.

        Raises:
            ConvergenceError: the solid could not take the new load (state kept at the last
                converged load).
        """
        old = self.traction.x.array.copy()
        self.set_forces(forces)
        new = self.traction.x.array.copy()
        try:
            self.solid.newton()
        except ConvergenceError:
            log.info("  solid: Newton failed under the new interface load; continuation")

            def set_load(s):
                self.traction.x.array[:] = old + s * (new - old)

            set_load(0.0)
            try:
                self.solid.continuation(set_load, label="interface load")
            except ContinuationError as exc:
                raise ConvergenceError(f"solid: {exc}") from exc
        return self.displacement()

    def save_state(self) -> None:
        self.solid.save_state()
        self._saved_traction = self.traction.x.array.copy()

    def restore_state(self) -> None:
        self.solid.restore_state()
        self.traction.x.array[:] = self._saved_traction
