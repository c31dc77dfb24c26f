"""The baselines of a plan around transfers that cannot be timed: the tool-path order is solved
again without them (the next-best order a cell could run), never reported n/a silently."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planner import PairOutcome, PairStatus, Task, plan

CHEAP = {
    "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
}


def _row_task() -> Task:
    """Six holes in a row in front of arm3, the start at the first: the shortest tool path is
    the row in order."""
    points = [
        {"id": f"h{k}", "position": [0.95, -0.25 + 0.1 * k, 0.5 + 0.02 * (k % 2)]} for k in range(6)
    ]
    return Task.from_dict({"robot": {"builtin": "arm3"}, "points": points,
                           "start": {"point": "h0"}, "options": CHEAP})  # fmt: skip


def _length(task: Task, order: tuple[str, ...]) -> float:
    pos = {p.id: np.asarray(p.position) for p in task.points}
    return float(sum(np.linalg.norm(pos[b] - pos[a]) for a, b in itertools.pairwise(order)))


def test_the_tool_path_order_goes_around_a_failed_transfer() -> None:
    """With h2 <-> h3 impossible (both ways), the conventional baselines are present, their
    order avoids the pair and is the shortest tool path that does (brute force, 1e-9 m), and
    the plan itself avoids it too."""
    task = _row_task()
    free = plan(task)
    assert free.baselines.conventional.order == ("h0", "h1", "h2", "h3", "h4", "h5")
    failed = PairOutcome(PairStatus.FAILED, math.inf, math.inf, (), 1, 0, 0.0, "injected")
    result = plan(task, known={(2, 3): failed, (3, 2): failed})
    conv = result.baselines.conventional
    assert conv.cycle_time_s is not None and math.isfinite(conv.cycle_time_s)
    assert result.baselines.conventional_optimized.cycle_time_s is not None
    legs = set(itertools.pairwise(conv.order))
    assert not legs & {("h2", "h3"), ("h3", "h2")}
    assert not set(itertools.pairwise(result.order)) & {("h2", "h3"), ("h3", "h2")}
    best = min(
        _length(task, ("h0", *rest))
        for rest in itertools.permutations(("h1", "h2", "h3", "h4", "h5"))
        if not set(itertools.pairwise(("h0", *rest))) & {("h2", "h3"), ("h3", "h2")}
    )
    assert _length(task, conv.order) == pytest.approx(best, abs=1e-9)
    assert conv.tool_path_length_m == pytest.approx(best, abs=1e-9)
