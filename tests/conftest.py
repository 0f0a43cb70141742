"""Test set-up: under mpiexec only rank 0 prints (a failure on another rank still fails the run)."""

import os

from mpi4py import MPI

if MPI.COMM_WORLD.rank > 0:
    _devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(_devnull, 1)
