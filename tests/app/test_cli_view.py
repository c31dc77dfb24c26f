"""Tests of `cycletime view`: a plan result as the 3-D page, with the robot and a cell."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

import planner
from app.cli import main

CHEAP = {"transfer": {"max_evaluations": 30}, "sequencer": {"seed": 1}}


def _data(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="cycle-data">(.*?)</script>', page, re.S)
    assert m is not None
    out: dict[str, Any] = json.loads(m.group(1))
    return out


@pytest.fixture(scope="module")
def result_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three points on the built-in arm, planned cheaply, as a result file."""
    result = planner.plan(
        {
            "name": "cli view",
            "robot": {"builtin": "arm3"},
            "points": [
                {"id": "a", "q": [0.0, 0.3, -1.2]},
                {"id": "b", "q": [0.4, 0.5, -0.9]},
                {"id": "c", "q": [-0.3, 0.4, -1.0]},
            ],
            "dwell_s": 0.2,
            "options": CHEAP,
        }
    )
    path = tmp_path_factory.mktemp("view") / "result.json"
    path.write_text(json.dumps(result.as_dict()))
    return path


def test_view_writes_the_page(
    result_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`cycletime view RESULT -o cycle.html` writes the page of the built-in robot's plan."""
    out = tmp_path / "cycle.html"
    assert main(["view", str(result_file), "-o", str(out)]) == 0
    data = _data(out.read_text(encoding="utf-8"))
    cycle = json.loads(result_file.read_text())["cycle_time_s"]
    assert abs(data["duration_s"] - cycle) < 1e-6
    assert data["geometry"] == "collision shapes" and data["cell"] == []
    assert "written to" in capsys.readouterr().err


def test_view_with_a_cell_file(result_file: Path, tmp_path: Path) -> None:
    """--cell draws the objects of a JSON list (or of a task document's 'cell')."""
    cell = [
        {"name": "plate", "type": "box", "size": [0.05, 1.0, 0.6], "xyz": [1.0, 0.0, 0.45]},
        {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0},
    ]
    (tmp_path / "cell.json").write_text(json.dumps(cell))
    (tmp_path / "task.json").write_text(json.dumps({"cell": cell}))
    for source in ("cell.json", "task.json"):
        out = tmp_path / f"{source}.html"
        assert (
            main(["view", str(result_file), "--cell", str(tmp_path / source), "-o", str(out)]) == 0
        )
        names = [p["name"] for p in _data(out.read_text(encoding="utf-8"))["cell"]]
        assert names == ["plate", "floor"]


def test_bad_input_is_one_line(
    result_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad cell or another robot exits with 2 and a one-line message, no page written."""
    (tmp_path / "cell.json").write_text(json.dumps([{"name": "x", "type": "cone"}]))
    out = tmp_path / "cycle.html"
    rc = main(["view", str(result_file), "--cell", str(tmp_path / "cell.json"), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "cell[0].type" in err and len(err.strip().splitlines()) == 1
    rc = main(["view", str(result_file), "--robot", "ur5", "-o", str(out)])
    assert rc == 2 and "robot" in capsys.readouterr().err
    assert not out.exists()
