"""Pinned plans: the built-in examples and the benchmark tasks plan exactly as they did.

``tests/data/pinned_plans.json`` holds, per task, the cycle time (s) and the visiting order of the
plan made before the package was regrouped into subpackages. A change that is meant to change
plans rewrites the file on purpose (``python -m tests.planner.test_pinned_plans --write``) and
says why in its commit; any other change must leave every plan as it was (cycle to 1e-9 s, the
same order).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from planner import Task, example_task, plan
from planner.examples import panel_task

PINNED = Path(__file__).resolve().parents[1] / "data" / "pinned_plans.json"

#: name -> (task document, slow?)
TASKS: dict[str, tuple[Callable[[], dict[str, Any]], bool]] = {
    "example:plate": (lambda: example_task("plate"), False),
    "example:door": (lambda: example_task("door"), False),
    "example:ur5-panel": (lambda: example_task("ur5-panel"), True),
    "panel-40-seed-1": (lambda: panel_task(40, seed=1), True),
}


def _plan(name: str) -> dict[str, Any]:
    result = plan(Task.from_dict(TASKS[name][0]()))
    return {"cycle_time_s": result.cycle_time_s, "order": list(result.order)}


def _check(name: str) -> None:
    pinned = json.loads(PINNED.read_text())[name]
    got = _plan(name)
    assert got["order"] == pinned["order"]
    assert got["cycle_time_s"] == pytest.approx(pinned["cycle_time_s"], abs=1e-9)


@pytest.mark.parametrize("name", [n for n, (_, slow) in TASKS.items() if not slow])
def test_pinned_plan(name: str) -> None:
    """The task plans to its pinned cycle (1e-9 s) and order."""
    _check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n, (_, slow) in TASKS.items() if slow])
def test_pinned_plan_slow(name: str) -> None:
    """The larger tasks (a six-axis GTSP plan, a lazy 40-hole plan) plan as pinned too."""
    _check(name)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="rewrite tests/data/pinned_plans.json")
    args = parser.parse_args()
    figures = {name: _plan(name) for name in TASKS}
    text = json.dumps(figures, indent=1)
    if args.write:
        PINNED.write_text(text + "\n")
    print(text)
