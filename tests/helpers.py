"""Shared test helpers: paths of vendor URDFs shipped by the example-robot-data package, and an
in-memory pair store."""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.matrix.fill import PairOutcome

__all__ = ["DictStore", "vendor_urdf"]


@cache
def _erd_root() -> Path:
    from importlib import metadata

    dist = metadata.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith("robots/ur_description/urdf/ur5_robot.urdf"):
            return Path(str(dist.locate_file(f))).parents[2]
    raise RuntimeError(f"example-robot-data robots not found (python {sys.executable})")


def vendor_urdf(relpath: str) -> Path:
    """Path of a URDF in example-robot-data, e.g. ``ur_description/urdf/ur5_robot.urdf``."""
    path = _erd_root() / relpath
    if not path.is_file():
        raise FileNotFoundError(path)
    return path


class DictStore:
    """An in-memory :class:`planner.matrix.fill.PairStore` (``gets`` counts its reads)."""

    def __init__(self) -> None:
        self.data: dict[str, PairOutcome] = {}
        self.gets = 0

    def get_many(self, keys: Any) -> dict[str, PairOutcome]:
        self.gets += 1
        return {k: self.data[k] for k in keys if k in self.data}

    def put(self, key: str, outcome: PairOutcome) -> None:
        self.data[key] = outcome
