"""Import fsi (and so dolfinx_solver) before any test module imports dolfinx or petsc4py."""

import fsi  # noqa: F401
