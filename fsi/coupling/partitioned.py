r"""Dirichlet-Neumann partitioned coupling: the driver.

One coupling iteration of a window, with the interface displacement :math:`\mathbf x` of the
solid's interface dofs as the unknown:

1. map :math:`\mathbf x` to the fluid's moving-wall nodes (consistent map :math:`H_d`), move the
   fluid mesh, solve the flow (steady, or one time step on the moving mesh);
2. map the fluid's nodal forces to the solid's interface dofs (conservative map
   :math:`H_f^T`);
3. solve the solid: :math:`\tilde{\mathbf x} = S(F(\mathbf x))`;
4. measure :math:`\mathbf r = \tilde{\mathbf x} - \mathbf x` (:mod:`fsi.coupling.convergence`),
   stop if the relative measure (or, if set, the absolute one) is met, else
   :math:`\mathbf x \leftarrow` accelerator (:mod:`fsi.coupling.accelerators`).

Both solvers start every iteration from their last iterate (warm start); a steady problem
keeps iterating on them, a time window restores both to the checkpoint taken at its start.
If a solver fails, or the iteration limit is reached, both solvers are put back to their last
good state and :class:`CouplingError` carries the residual history.
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from fsi.coupling.accelerators import CouplingSettings, norm
from fsi.coupling.convergence import Absolute, Relative
from fsi.coupling.transfer import InterfaceMap
from fsi.errors import ConvergenceError

log = logging.getLogger("fsi.coupling")


class CouplingError(ConvergenceError):
    """The coupling iteration did not converge; ``history`` holds its iterations."""

    def __init__(self, message: str, history: list[dict]):
        super().__init__(message)
        self.history = history


@dataclass
class CouplingResult:
    """What one window (or the static problem) took."""

    converged: bool
    iterations: int
    history: list = field(default_factory=list)
    wall_time_s: float = 0.0


class PartitionedFSI:
    """Dirichlet-Neumann coupling of a flow adapter and a structure adapter.

    Args:
        flow: :class:`fsi.fluid.interface.FlowInterface` (``motion_points``,
            ``force_points``, ``solve(d, dt)``, ``save_state``, ``restore_state``,
            ``accept_step``).
        structure: :class:`fsi.solid.interface.SolidInterface` (``points``,
            ``solve(forces)``, ``displacement()``, ``save_state``, ``restore_state``).
        settings: accelerator and convergence limits.
        comm: the communicator both run on.
    """

    def __init__(self, flow, structure, settings: CouplingSettings | None = None,
                 comm: MPI.Comm = MPI.COMM_WORLD):
        self.flow, self.structure = flow, structure
        self.settings = s = settings or CouplingSettings()
        self.comm = comm
        self.to_fluid = InterfaceMap(structure.points, flow.motion_points, comm)
        self.forces_map = InterfaceMap(structure.points, flow.force_points, comm)
        self.accelerator = s.make(comm)
        self.measures = [Relative(s.rel_tol, comm)]
        if s.abs_tol > 0:
            self.measures.append(Absolute(s.abs_tol, comm))
        self.x = structure.displacement().ravel()
        self.gdim = structure.points.shape[1]
        self.window = 0
        self.solid_forces = np.zeros_like(structure.points)
        self.fluid_forces = np.zeros_like(flow.force_points)

    def balance(self) -> dict:
        """Force and moment balance across the interface.

        Total force and moment (about the origin, at the deformed positions) of the last
        iteration's nodal forces on the fluid side and on the solid side, and their relative
        differences.
        """
        comm, g = self.comm, self.gdim

        def totals(points, forces):
            F = comm.allreduce(forces.sum(axis=0), op=MPI.SUM)
            M = comm.allreduce(float(np.sum(points[:, 0] * forces[:, 1]
                                            - points[:, 1] * forces[:, 0])), op=MPI.SUM)
            return F, M

        x = self.x.reshape(-1, g)
        Fs, Ms = totals(self.structure.points + x, self.solid_forces)
        Ff, Mf = totals(self.flow.force_points + self.forces_map.consistent(x),
                        self.fluid_forces)
        scale = max(np.abs(Ff).max(), 1e-300)
        return {"fluid_force": Ff.tolist(), "solid_force": Fs.tolist(), "fluid_moment": Mf,
                "solid_moment": Ms,
                "force_rel_difference": float(np.abs(Fs - Ff).max() / scale),
                "moment_rel_difference": float(abs(Ms - Mf) / max(abs(Mf), 1e-300))}

    def restart_from_structure(self) -> None:
        """Take the structure's current interface displacement as the next first iterate.

        For a load the coupling does not see (a chamber pressure) that changed it.
        """
        self.x = self.structure.displacement().ravel()

    def solve_static(self, flow_is_current: bool = False) -> CouplingResult:
        """Static aeroelastic equilibrium (steady flow, quasi-static solid).

        ``flow_is_current``: the flow was just converged on the mesh of the first iterate
        (a one-way solve of the same shape); the first iteration takes its forces instead of
        solving it again.
        """
        return self._window(dt=None, flow_is_current=flow_is_current)

    def advance(self, dt: float) -> CouplingResult:
        """One time window of length ``dt`` [s]."""
        return self._window(dt=dt)

    def _window(self, dt: float | None, flow_is_current: bool = False) -> CouplingResult:
        s = self.settings
        t0 = time.perf_counter()
        self.window += 1
        for m in self.measures:
            m.reset()
        self.flow.save_state()
        self.structure.save_state()
        x = self.x.copy()
        history = []
        for k in range(1, s.max_iterations + 1):
            if dt is not None and k > 1:
                self.flow.restore_state()
                self.structure.restore_state()
            ti = time.perf_counter()
            try:
                d_f = self.to_fluid.consistent(x.reshape(-1, self.gdim))
                if k == 1 and flow_is_current:
                    f_f = self.flow.forces()
                else:
                    f_f = self.flow.solve(d_f, dt)
                f_s = self.forces_map.conservative(f_f)
                x_tilde = self.structure.solve(f_s).ravel()
            except ConvergenceError as exc:
                self.flow.restore_state()
                self.structure.restore_state()
                raise CouplingError(
                    f"coupling window {self.window} stopped in iteration {k}: {exc}; both "
                    f"solvers are back at the start of the window", history) from exc
            self.fluid_forces, self.solid_forces = f_f, f_s
            met = [m.check(x, x_tilde) for m in self.measures]
            r_abs = norm(x_tilde - x, self.comm)
            record = {"window": self.window, "iteration": k, "residual_m": r_abs,
                      "relative": self.measures[0].value,
                      "displacement_m": norm(x_tilde, self.comm),
                      "wall_time_s": time.perf_counter() - ti}
            if any(met):
                record["omega"] = float("nan")
                history.append(record)
                log.info("coupling %d.%d: |r| = %.3e m, |r|/|x~| = %.3e  converged",
                         self.window, k, r_abs, record["relative"])
                self.x = x_tilde
                self.accelerator.next_window()
                if dt is not None:
                    self.flow.accept_step()
                return CouplingResult(True, k, history, time.perf_counter() - t0)
            x = self.accelerator.update(x, x_tilde)
            record["omega"] = float(self.accelerator.omega)
            columns = getattr(self.accelerator, "columns_used", None)
            if columns is not None:
                record["columns"] = columns
            history.append(record)
            log.info("coupling %d.%d: |r| = %.3e m, |r|/|x~| = %.3e, omega %s", self.window, k,
                     r_abs, record["relative"],
                     f"{record['omega']:.4f}" if np.isfinite(record["omega"])
                     else f"(IQN-ILS, {columns} columns)")
        self.x = x_tilde  # the last iterate: the structure's state matches it
        raise CouplingError(
            f"coupling window {self.window} not converged in {s.max_iterations} iterations "
            f"(|r|/|x~| = {history[-1]['relative']:.3e} > {s.rel_tol}); the last iterate is "
            f"kept", history)
