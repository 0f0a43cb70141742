"""Result writers: JSON/CSV numbers and PNG figures from rank 0, VTX fields from all ranks."""

import json
from pathlib import Path

import numpy as np
from mpi4py import MPI


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


def write_json(path: str | Path, data: dict, comm=MPI.COMM_WORLD) -> None:
    """Write ``data`` as indented JSON (rank 0 of ``comm`` only)."""
    if comm.rank == 0:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(_plain(data), indent=1) + "\n")


def read_json(path: str | Path, comm=MPI.COMM_WORLD) -> dict | None:
    """``path``'s JSON as rank 0 of ``comm`` read it, on every rank (None: missing or bad).

    Ranks that each looked for the file could disagree (one finds a file that another, racing
    rank 0's write, does not) and then take different, collective branches.
    """
    data = None
    if comm.rank == 0:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError):
            data = None
    return comm.bcast(data, root=0)


def write_csv(path: str | Path, header: list[str], rows: list[list], comm=MPI.COMM_WORLD) -> None:
    """Write rows of numbers as CSV (rank 0 only)."""
    if comm.rank == 0:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        lines = [",".join(header)]
        fmt = lambda v: f"{v:.10g}" if isinstance(v, float) else str(v)  # noqa: E731
        lines += [",".join(fmt(v) for v in r) for r in rows]
        Path(path).write_text("\n".join(lines) + "\n")


def write_vtx(path: str | Path, functions: list, t: float = 0.0) -> None:
    """Write functions of one space to a VTX (ADIOS2 .bp) directory that ParaView opens."""
    from dolfinx.io import VTXWriter

    mesh = functions[0].function_space.mesh
    with VTXWriter(mesh.comm, str(path), functions, engine="BP4") as vtx:
        vtx.write(t)
