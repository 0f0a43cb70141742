"""Exceptions shared by all packages, mapped to exit codes by the CLI."""


class ParameterError(ValueError):
    """A parameter is outside its allowed range (CLI exit code 2).

    Args:
        name: Dotted name of the parameter, as in a case file (``solid.pressure_Pa``).
        value: The value given.
        allowed: Human-readable allowed range, e.g. ``"(0, inf)"`` or ``"coarse|default|fine"``.
        reason: Optional extra sentence.
    """

    def __init__(self, name: str, value, allowed: str, reason: str = ""):
        self.name, self.value, self.allowed = name, value, allowed
        msg = f"{name} = {value!r} is not allowed; allowed: {allowed}"
        if reason:
            msg += f" ({reason})"
        super().__init__(msg)


def check_ranges(where: str, obj, checks: dict[str, tuple[bool, str]]) -> None:
    """Raise a ParameterError for the first ``name: (ok, allowed)`` of ``checks`` that fails.

    The parameter is named ``where.name`` and its value read from ``obj``.
    """
    for name, (ok, allowed) in checks.items():
        if not ok:
            raise ParameterError(f"{where}.{name}", getattr(obj, name), allowed)


class ConvergenceError(RuntimeError):
    """A nonlinear solve failed for good (CLI exit code 3); what converged is kept by the caller."""
