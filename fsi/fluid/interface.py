"""The flow's side of the coupling: wall displacement in, nodal forces out.

:class:`FlowInterface` wraps an :class:`~fsi.fluid.ns.IncompressibleFlow` and a mesh motion
(see :mod:`fsi.coupling.meshmotion`): it moves the fluid mesh with the wall displacement, sets
the mesh velocity of the ALE terms (and so the velocity of the moving walls), solves (steady, or
one time step), and returns the fluid's nodal forces on the wet walls: the reaction of the
discrete momentum equation at the wall velocity nodes, times the density, in N (per m of span in
2D). Their sum is the force of :meth:`IncompressibleFlow.forces`. Where a steady flow does not
settle, a static solve can return the time mean of the forces of an unsteady march instead.
"""

from collections.abc import Callable

import numpy as np

from fsi.errors import ConvergenceError
from fsi.fluid.ns import IncompressibleFlow, StepReport


class FlowInterface:
    """Coupling adapter of a flow solver on a moving mesh.

    Args:
        flow: the flow solver, boundary conditions set (moving walls are :class:`Wall`).
        motion: mesh motion with ``wall_points()``, ``move(d)``, ``velocity(dt, bdf2)``,
            ``accept_step()`` (:class:`fsi.coupling.meshmotion.MeshMotion`).
        tags: facet tags of the wet, moving walls.
        rho_kg_m3: fluid density (the flow's pressure is kinematic).
        steady: the steady solve to use, returning a StepReport (default
            ``flow.solve_steady``; a section flow passes its lift-monitored solve).
        time_mean: where a steady flow does not settle, its time mean instead: called with
            :meth:`nodal_forces`, it marches the flow on the fixed mesh and returns their
            mean and a summary of the march (kept as :attr:`mean_summary`; a section flow's
            :meth:`~fsi.fluid.polar.SectionFlow.march`), or raises ConvergenceError. Once
            used, the static solves go on with it until :meth:`try_steady_again` (a coupled
            point is iterated on one kind of load).
            None: a steady solve that does not converge is an error.
    """

    def __init__(self, flow: IncompressibleFlow, motion, tags: tuple[int, ...],
                 rho_kg_m3: float, steady: Callable[[], StepReport] | None = None,
                 time_mean: Callable[[Callable[[], np.ndarray]], tuple[np.ndarray, dict]]
                 | None = None):
        self.flow, self.motion, self.tags, self.rho = flow, motion, tuple(tags), rho_kg_m3
        self._steady = steady or flow.solve_steady
        self._time_mean = time_mean
        self.force_points = flow.wall_nodes(self.tags)[0].copy()
        self.motion_points = motion.wall_points()
        self.last_report = None
        self._mean_forces = None  # the nodal forces of the last solve if a time mean
        self.mean_summary = None  # time_mean's summary of the last march of this point

    def solve(self, displacement: np.ndarray, dt: float | None = None) -> np.ndarray:
        """Move the walls to ``displacement`` (at :attr:`motion_points`), solve the flow.

        ``dt`` None: steady flow on the moved mesh (mesh velocity zero); else one time step of
        length ``dt`` [s] with the mesh velocity of the time scheme.

        Returns:
            nodal forces at :attr:`force_points`, (n, gdim) [N/m].
        """
        self.motion.move(displacement)
        self._mean_forces = None
        if self.flow.turbulence is not None:  # RANS: the walls moved
            self.flow.turbulence.update_wall_distance()
        if dt is None:
            self.flow.mesh_velocity.x.array[:] = 0.0
            self.flow.update_boundary_values()
            report = None if self.marching else self._steady()
            if report is not None and report.converged:
                self.last_report = report
                return self.forces()
            if self._time_mean is None:
                raise ConvergenceError(
                    f"flow: steady solve not converged after {report.iterations} iterations "
                    f"(|R| = {report.residual:.3e})")
            self._mean_forces, self.mean_summary = self._time_mean(self.nodal_forces)
            self.last_report = report
            return self.forces()
        else:
            w = self.motion.velocity(dt, bdf2=self.flow._steps_taken > 0)
            self.flow.mesh_velocity.interpolate(w)
            self.flow.update_boundary_values()
            report = self.flow.advance(dt)
        self.last_report = report
        return self.forces()

    def forces(self) -> np.ndarray:
        """Nodal forces of the last solve at :attr:`force_points`, (n, gdim) [N/m].

        Of the current flow, or their time mean if the solve was one (``time_mean``).
        """
        if self._mean_forces is not None:
            return self._mean_forces.copy()
        return self.nodal_forces()

    def nodal_forces(self) -> np.ndarray:
        """Nodal forces of the current (instantaneous) flow, (n, gdim) [N/m]."""
        return self.flow.nodal_forces(self.tags, self.rho)

    @property
    def marching(self) -> bool:
        """The static solves are time means: ``time_mean`` was used since the last reset.

        :meth:`try_steady_again` resets it.
        """
        return self.mean_summary is not None

    def try_steady_again(self) -> None:
        """The next static solve is steady again (a new coupled point)."""
        self.mean_summary = None

    def save_state(self) -> None:
        self.flow.save_state()
        self._saved_d = self.motion.state()
        self._saved_mean = (self._mean_forces, self.mean_summary)

    def restore_state(self) -> None:
        self.flow.restore_state()
        self.motion.set_state(self._saved_d)
        self._mean_forces, self.mean_summary = self._saved_mean

    def start_unsteady(self) -> None:
        """The current flow and mesh are the initial condition of a time integration."""
        self.flow.start_unsteady()
        self.motion.start_unsteady()

    def accept_step(self) -> None:
        """The time window converged: the mesh positions become a time level."""
        self.motion.accept_step()
