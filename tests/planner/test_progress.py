"""Tests of planner.progress: one fraction that never goes back, over stages and lazy rounds."""

from __future__ import annotations

import pytest

from planner import STAGES, PlanCallbacks, PlanProgress, Task, plan
from planner.progress import ProgressModel, StageCosts


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_the_fraction_never_decreases_across_rounds() -> None:
    """A lazy plan's second round adds pairs: the fraction holds, then moves on; the time left
    follows the measured seconds per pair; finish() reports 1.0 and 'done'."""
    clock, seen = _Clock(), []
    model = ProgressModel(StageCosts(n_points=40, n_nodes=40, lazy=True), seen.append, clock)
    clock.t = 0.5
    model.stage("estimates")
    clock.t = 1.0
    model.stage("matrix")
    for k in range(1, 101):  # 100 pairs at 0.1 s each
        clock.t = 1.0 + 0.1 * k
        model.pairs(k, 100)
    clock.t = 12.0
    model.stage("sequencing")
    clock.t = 13.0
    model.round(2)
    model.stage("matrix")
    for k in range(1, 31):  # the second round: 30 more pairs
        clock.t = 13.0 + 0.1 * k
        model.pairs(100 + k, 130)
    clock.t = 17.0
    for name in ("sequencing", "baselines", "legs"):
        model.stage(name)
        clock.t += 0.5
    last = model.finish()
    fractions = [p.fraction for p in seen]
    assert fractions == sorted(fractions)
    assert all(0.0 <= f <= 1.0 for f in fractions)
    assert last.fraction == 1.0 and last.stage == "done" and last.eta_s == 0.0
    assert last.pairs_done == 130 and last.round == 2
    # Half-way through the first fill the time left counts its 50 pairs at 0.1 s at least.
    mid = next(p for p in seen if p.pairs_done == 50)
    assert mid.eta_s is not None and mid.eta_s >= 5.0 - 1e-9
    assert mid.stage == "matrix"


def test_a_plan_reports_its_progress_to_the_end() -> None:
    """A real plan: progress from 0 in stage 'ik' to 1.0 in 'done', never decreasing, every
    stage one of STAGES, and the pairs of the fill counted."""

    class Seen(PlanCallbacks):
        def __init__(self) -> None:
            self.log: list[PlanProgress] = []

        def on_plan_progress(self, progress: PlanProgress) -> None:
            self.log.append(progress)

    points = [{"id": f"h{k}", "position": [0.95, -0.2 + 0.1 * k, 0.5]} for k in range(5)]
    task = Task.from_dict({
        "robot": {"builtin": "arm3"}, "points": points,
        "options": {"transfer": {"max_evaluations": 30, "search_intervals": 60,
                                 "timing": {"n_intervals": 120}}},
    })  # fmt: skip
    seen = Seen()
    plan(task, callbacks=seen)
    log = seen.log
    assert log[0].fraction == 0.0 and log[0].stage == "ik"
    assert log[-1].fraction == 1.0 and log[-1].stage == "done"
    assert [p.fraction for p in log] == sorted(p.fraction for p in log)
    assert {p.stage for p in log[:-1]} <= set(STAGES)
    assert max(p.pairs_total for p in log) > 0
    assert log[-1].elapsed_s == pytest.approx(max(p.elapsed_s for p in log))


def test_the_legs_stage_is_priced_at_the_full_budget_and_on_its_workers() -> None:
    """A leg costs the same whatever the pairs' search budget (a plan over search_points has
    cheaper pairs, not cheaper legs), and legs timed on the workers take a share each."""

    def legs_s(**kw: object) -> float:
        model = ProgressModel(StageCosts(n_points=101, n_nodes=101, workers=2, **kw), print)
        return model._estimate("legs")

    serial = legs_s()
    assert legs_s(search_share=0.25) == pytest.approx(4.0 * serial)
    assert legs_s(legs_on_workers=True) == pytest.approx(serial / 2.0)
