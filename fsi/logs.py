"""Logging set-up: progress lines from MPI rank 0 only, quiet with ``-q``."""

import logging

from mpi4py import MPI


class _RankZeroFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return MPI.COMM_WORLD.rank == 0


def setup_logging(verbosity: int = 0) -> None:
    """Configure the ``fsi`` logger.

    Args:
        verbosity: -1 quiet (warnings only), 0 progress (info), 1 debug.
    """
    level = {-1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG)
    logger = logging.getLogger("fsi")
    logger.setLevel(level)
    logger.handlers.clear()
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S"))
    handler.addFilter(_RankZeroFilter())
    logger.addHandler(handler)
    logger.propagate = False
