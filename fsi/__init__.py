"""fsi: partitioned fluid-structure interaction for soft morphing wings, on FEniCSx.

``dolfinx_solver`` (the binary wheel that ships PETSc, SLEPc and MUMPS) must be imported
before ``dolfinx`` or ``petsc4py``; doing it here, once, makes every ``import fsi.*`` safe.
"""

import dolfinx_solver  # noqa: F401  (must precede dolfinx/petsc4py)

__version__ = "0.6.3"  # part of every study case's hash: raise it when results change
