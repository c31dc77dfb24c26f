"""The planner is a pure library: it never imports the service or web frameworks."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PLANNER = Path(__file__).resolve().parents[2] / "planner"
FORBIDDEN = ("app", "fastapi", "pydantic", "uvicorn", "starlette")


def test_no_forbidden_imports_in_source() -> None:
    """No module of planner/ imports app, fastapi, pydantic, uvicorn or starlette."""
    offenders = []
    for path in PLANNER.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [(path.name, n) for n in names if n.split(".")[0] in FORBIDDEN]
    assert offenders == []


def test_import_planner_is_light() -> None:
    """`import planner` loads neither pinocchio, toppra nor numba (they load on first use)."""
    code = (
        "import sys, planner; "
        "print(sorted(m for m in ('pinocchio', 'toppra', 'numba') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
