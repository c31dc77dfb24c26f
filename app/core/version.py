"""The service's version: the installed ``cycletime`` distribution's, else ``pyproject.toml``'s.

``cycletime --version``, ``GET /healthz`` and the OpenAPI ``info.version`` all show it.
"""

from __future__ import annotations

import tomllib
from functools import cache
from importlib import metadata
from pathlib import Path

__all__ = ["DISTRIBUTION", "version"]

DISTRIBUTION = "cycletime"
"""The distribution (package) name."""

_PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


@cache
def version() -> str:
    """The version of ``cycletime``: from the installed package's metadata, or (a bare
    checkout, not installed) the ``[project] version`` of its ``pyproject.toml``; ``0.0.0`` when
    neither is there."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        pass
    try:
        with _PYPROJECT.open("rb") as f:
            return str(tomllib.load(f)["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "0.0.0"
