"""The service's layers point down: api -> services -> schemas -> jobs -> core (-> planner).

Only app/api (and the application factory, app/main.py) speaks HTTP; no ``_private`` name is
imported from another module of the service.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parents[2] / "app"
WEB = ("fastapi", "starlette", "uvicorn")

#: What each part of the service must not import.
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "core": ("app.jobs", "app.schemas", "app.services", "app.api", "app.main", *WEB),
    "jobs": ("app.schemas", "app.services", "app.api", "app.main", *WEB),
    "schemas": ("app.services", "app.api", "app.main", *WEB),
    "services": ("app.api", "app.main", *WEB),
}


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, imported names) of every absolute import of a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, [a.name for a in node.names]))
    return out


@pytest.mark.parametrize("part", sorted(FORBIDDEN))
def test_layers_point_down(part: str) -> None:
    """No module of a layer imports a layer above it, or a web framework below app/api."""
    offenders = []
    for path in sorted((APP / part).rglob("*.py")):
        for module, _ in _imports(path):
            bad = [f for f in FORBIDDEN[part] if module == f or module.startswith(f + ".")]
            offenders += [(path.name, module) for _ in bad]
    assert offenders == []


def test_no_private_names_across_modules() -> None:
    """A ``_name`` of the service is used only in its own module."""
    offenders = []
    for path in sorted(APP.rglob("*.py")):
        for module, names in _imports(path):
            if module.split(".")[0] == "app":
                offenders += [(path.name, module, n) for n in names if n.startswith("_")]
    assert offenders == []
