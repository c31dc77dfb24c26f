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


# ---- the layers of the package -------------------------------------------------------------

#: Layer of every part of the package, bottom up. A module imports only from its own part or
#: from lower layers; parts of one layer (the matrix and the sequencer) do not import each other.
LAYERS: dict[str, int] = {
    "exceptions": 0,
    "params": 0,
    "types": 0,
    "document": 0,
    "chunks": 0,
    "kinematics": 1,
    "cell": 2,
    "timing": 3,
    "matrix": 4,
    "sequencing": 4,
    "task": 5,
    "options": 5,
    "check": 5,
    "progress": 5,
    "nodes": 5,
    "candidates": 5,
    "plan": 5,
    "baselines": 5,
    "result": 5,
    "legs": 5,
    "collision": 5,
    "process": 5,
    "examples": 5,
    "outputs": 6,
}
#: The foundation's and the pipeline's modules sit at the top of the package side by side: each
#: group is one part.
GROUPS = {
    **dict.fromkeys(("exceptions", "params", "types", "document", "chunks"), "foundation"),
    **dict.fromkeys(
        (
            "task",
            "options",
            "candidates",
            "check",
            "progress",
            "nodes",
            "plan",
            "baselines",
            "result",
            "legs",
            "collision",
            "process",
            "examples",
        ),
        "pipeline",
    ),
}


def _part(module: str) -> str:
    """The part of ``planner.<part>[.…]`` (a subpackage, the foundation or the pipeline)."""
    part = module.split(".")[1]
    return GROUPS.get(part, part)


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, imported names, line) of every absolute ``planner.…`` import of a file, the
    type-checking and function-level ones included."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "planner":  # `from planner import kernels`-style module imports
                continue
            if node.module.startswith("planner."):
                out.append((node.module, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.startswith("planner.")]
    return out


def _module_name(path: Path) -> str:
    rel = path.relative_to(PLANNER.parent).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def _sources() -> list[Path]:
    return [p for p in sorted(PLANNER.rglob("*.py")) if p != PLANNER / "__init__.py"]


def test_every_part_has_a_layer() -> None:
    """Every module and subpackage of planner/ (the facade aside) is placed in a layer."""
    parts = {_module_name(p).split(".")[1] for p in _sources()}
    assert parts - set(LAYERS) == set()


def test_layers_point_down() -> None:
    """No module imports a higher layer, or a sibling part of its own layer."""
    offenders = []
    for path in _sources():
        me = _module_name(path)
        for module, _, line in _imports(path):
            mine, theirs = _part(me), _part(module)
            if mine == theirs:
                continue
            lo, hi = LAYERS[me.split(".")[1]], LAYERS[module.split(".")[1]]
            if hi >= lo:
                offenders.append(f"{me}:{line} imports {module}")
    assert offenders == []


def test_no_private_name_crosses_a_folder() -> None:
    """A ``_name`` (a private module or a private name) is imported only inside its own folder:
    a helper two folders need is public in the lower one."""
    offenders = []
    for path in _sources():
        me = _module_name(path)
        for module, names, line in _imports(path):
            if _part(me) == _part(module):
                continue
            private_module = any(p.startswith("_") for p in module.split("."))
            private = [n for n in names if n.startswith("_")]
            if private_module or private:
                offenders.append(f"{me}:{line} imports {private or module} from {module}")
    assert offenders == []


def test_the_app_imports_only_the_facade() -> None:
    """The service uses only names exported by ``planner/__init__.py``."""
    app = PLANNER.parent / "app"
    offenders = [
        f"{p.relative_to(app.parent)}:{line} imports {module}"
        for p in sorted(app.rglob("*.py"))
        for module, _, line in _imports(p)
    ]
    assert offenders == []


def test_no_module_is_over_a_thousand_lines() -> None:
    """A module holds one concept: at most 1000 lines (a compiled-kernel module 1200)."""
    long = []
    for path in _sources():
        limit = 1200 if path.name == "kernels.py" else 1000
        n = len(path.read_text().splitlines())
        if n > limit:
            long.append(f"{_module_name(path)}: {n} lines (at most {limit})")
    assert long == []
