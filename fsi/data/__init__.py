"""Data files: the paper's numbers and published benchmark values, with their sources."""

import json
from functools import cache
from importlib import resources


@cache
def _load(name: str) -> dict:
    return json.loads(resources.files("fsi.data").joinpath(name).read_text())


def benchmarks() -> dict:
    """Published benchmark reference values (``benchmarks.json``)."""
    return _load("benchmarks.json")


def paper() -> dict:
    """The paper's numbers (``paper.json``)."""
    return _load("paper.json")
