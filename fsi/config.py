"""Case files: TOML tables read into typed dataclasses, checked, and written back resolved.

A table ``[name]`` maps onto one dataclass; an unknown key, a value of the wrong type or one out
of range is refused with a :class:`~fsi.errors.ParameterError` that names ``table.key``. SI units
throughout; the unit is part of each key's name (``pressure_Pa``, ``chord_m``) or its docs.
"""

import copy
import dataclasses
import tomllib
import types
import typing
from pathlib import Path

import tomli_w

from fsi.errors import ParameterError


def _accepts(tp, value) -> bool:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return any(_accepts(t, value) for t in typing.get_args(tp))
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp in (str, bool):
        return isinstance(value, tp)
    if origin is list:
        return isinstance(value, list)
    return True


def from_table(cls, table: dict, where: str, default=None):
    """Build dataclass ``cls`` from a TOML table, naming ``where.key`` in every error.

    ``default``: an instance of ``cls`` whose values fill the keys the table leaves out
    (else the dataclass defaults).
    """
    if not isinstance(table, dict):
        raise ParameterError(where, table, "a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs = {} if default is None else {
        f.name: copy.deepcopy(getattr(default, f.name)) for f in dataclasses.fields(cls) if f.init}
    for key, value in table.items():
        if key not in fields:
            raise ParameterError(f"{where}.{key}", value, "one of " + ", ".join(fields),
                                 "unknown key")
        if not _accepts(hints[key], value):
            raise ParameterError(f"{where}.{key}", value, f"a value of type {hints[key]}")
        kwargs[key] = float(value) if hints[key] is float else value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ParameterError(f"{where}.{exc.name}", exc.value, exc.allowed) from None


def to_table(obj) -> dict:
    """Dataclass -> TOML-ready dict (None dropped)."""
    return {k: v for k, v in dataclasses.asdict(obj).items() if v is not None}


def read_case(path: str | Path, tables: dict[str, type], defaults: dict | None = None,
              raw: tuple[str, ...] = ()) -> dict:
    """Read a case file; return ``{table: dataclass instance}`` for every known table.

    Missing tables and keys get the values of ``defaults[table]`` (the instances the command
    uses without a case file) or else the dataclass defaults; an unknown table is refused.
    The tables named in ``raw`` are returned as they are (``{}`` if absent), for the caller
    to build once it knows their defaults (a glider's ``[mesh]`` overrides its preset).
    """
    defaults = defaults or {}
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ParameterError("--case", str(path), "an existing TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("--case", str(path), "valid TOML", str(exc)) from None
    for name in data:
        if name not in tables and name not in raw and name != "results":
            raise ParameterError(name, "[table]", "tables " + ", ".join((*tables, *raw)),
                                 "unknown table")
    parts = {name: from_table(cls, data.get(name, {}), name, defaults.get(name))
             for name, cls in tables.items()}
    for name in raw:
        parts[name] = data.get(name, {})
        if not isinstance(parts[name], dict):
            raise ParameterError(name, parts[name], "a table")
    return parts


def write_case(path: str | Path, parts: dict, results: dict | None = None) -> None:
    """Write the resolved case (every default filled in), optionally with a results table.

    ``parts``: table name -> dataclass instance, or a plain dict written as it is (an empty
    one is left out).
    """
    data = {name: obj if isinstance(obj, dict) else to_table(obj)
            for name, obj in parts.items() if not (isinstance(obj, dict) and not obj)}
    if results:
        data["results"] = results
    Path(path).write_text(tomli_w.dumps(data))
