"""Logging set-up: progress lines from MPI rank 0 only, quiet with ``-q``.

Long studies add a :class:`~fsi.study.pipeline.Progress` filter (case i of n, elapsed, time
left) with :func:`show_progress`: on a terminal the latest solver line (angle, iteration,
residual) then stays on one status line that is rewritten in place, while case results and
warnings scroll above it; elsewhere (a log file, CI) every record is a plain line.
"""

import logging
import shutil
import sys

from mpi4py import MPI


class _RankZeroFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return MPI.COMM_WORLD.rank == 0


FORMAT = "%(asctime)s %(name)s: %(message)s"
STUDY_FORMAT = "%(asctime)s %(study)s%(name)s: %(message)s"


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
    handler.setFormatter(logging.Formatter(FORMAT, "%H:%M:%S"))
    handler.addFilter(_RankZeroFilter())
    logger.addHandler(handler)
    logger.propagate = False


class _StatusLineHandler(logging.StreamHandler):
    """Solver progress on one rewritten line; the study's own records and warnings scroll."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = self.format(record)
            width = shutil.get_terminal_size((120, 20)).columns - 1
            keep = record.name == "fsi.study" or record.levelno >= logging.WARNING
            if keep:
                self.stream.write("\r\x1b[K" + text + "\n")
            else:
                self.stream.write("\r\x1b[K" + text[:width])
            self.flush()
        except Exception:  # noqa: BLE001 (logging must not raise)
            self.handleError(record)


def show_progress(progress: logging.Filter, stream=None) -> None:
    """Prefix every ``fsi`` record with the study's progress; a status line on a terminal."""
    stream = stream or sys.stderr
    logger = logging.getLogger("fsi")
    level = logger.level
    logger.handlers.clear()
    tty = hasattr(stream, "isatty") and stream.isatty()
    handler = _StatusLineHandler(stream) if tty else logging.StreamHandler(stream)
    handler.setFormatter(logging.Formatter(STUDY_FORMAT, "%H:%M:%S"))
    handler.addFilter(_RankZeroFilter())
    handler.addFilter(progress)
    logger.addHandler(handler)
    logger.setLevel(level)
