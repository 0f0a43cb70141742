"""Import fsi (and so dolfinx_solver) before any test module imports dolfinx or petsc4py."""

import pytest

import fsi  # noqa: F401


class Stopped(Exception):
    """A run stopped from outside (a session's end, a killed job)."""


@pytest.fixture
def stop_glider_after(monkeypatch):
    """``stop_glider_after(n)``: every GliderFlow raises :class:`Stopped` (returned) after its
    n-th pseudo step (its checkpoint, if due, written first); ``monkeypatch.undo()`` lets runs
    go on."""
    from fsi.glider.flow import GliderFlow

    take_step = GliderFlow._after_step

    def stop(n):
        def after_step(self, it, cfl):
            take_step(self, it, cfl)
            if self.steps_taken == n:
                raise Stopped

        monkeypatch.setattr(GliderFlow, "_after_step", after_step)
        return Stopped

    return stop
