"""The rounds of a lazy matrix report what they pay, and may stop early on a tolerance.

Every round (sequence on exact-where-known times, confirm the pairs the order needs) is in
``matrix.rounds_detail`` and the log; ``options.matrix.round_tolerance_s`` (0: off) stops the
rounds once one changes the order's cost by less, and the final order's legs are still all exact
and verified.
"""

from __future__ import annotations

import copy
import itertools
import logging
import math
from typing import Any

import pytest
from numpy.testing import assert_allclose

import planner
from planner import PlanResult, TaskError
from planner.examples import panel_task

CHEAP = {
    "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
}


def _panel(n: int, seed: int, mode: str, **matrix: Any) -> dict[str, Any]:
    doc = panel_task(n, seed)
    doc["options"] = {**copy.deepcopy(CHEAP), "sequencer": {"seed": seed}}
    doc["options"]["matrix"] = {"mode": mode, **matrix}
    return doc


@pytest.fixture(scope="module")
def lazy24() -> tuple[PlanResult, list[str]]:
    """A lazy plan of a 24-hole panel (cheap transfer options) and its round log lines."""
    lines: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.getMessage().startswith("round"):
                lines.append(record.getMessage())

    log = logging.getLogger("planner.plan")
    handler, level = Keep(level=logging.INFO), log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        r = planner.plan(_panel(24, 3, "lazy"))
    finally:
        log.removeHandler(handler)
        log.setLevel(level)
    return r, lines


def _exact_and_verified(r: PlanResult) -> None:
    exact = {(i, j): t for i, j, t, _ in r.matrix_pairs_s or ()}
    index = {pid: k for k, pid in enumerate(r.nodes)}
    for leg in r.legs:
        t = exact[(index[leg.from_id], index[leg.to_id])]
        assert t is not None
        assert_allclose(leg.duration_s, t, rtol=1e-9)
        assert leg.verification is not None and leg.verification.ok
    assert r.verified


def test_every_round_is_reported(lazy24: tuple[PlanResult, list[str]]) -> None:
    """One entry per round: its pairs, the sequencer's cost and its change, its times."""
    r, lines = lazy24
    detail = r.matrix.rounds_detail
    assert detail is not None and len(detail) == r.matrix.rounds >= 2
    assert [d.round for d in detail] == list(range(1, r.matrix.rounds + 1))
    assert detail[0].cycle_change_s is None
    for prev, d in itertools.pairwise(detail):
        assert d.cycle_change_s is not None
        assert_allclose(d.cycle_change_s, d.cycle_s - prev.cycle_s, atol=1e-12)
    assert all(d.matrix_s >= 0.0 and d.sequencing_s >= 0.0 for d in detail)
    assert sum(d.pairs_confirmed for d in detail) <= r.matrix.pairs_computed
    assert all(d.stopped_by in (None, "generations", "no_improvement_generations") for d in detail)
    assert len(lines) == len(detail) and lines[0].startswith("round 1: ")
    doc = r.as_dict()
    assert len(doc["matrix"]["rounds_detail"]) == len(detail)
    assert set(doc["matrix"]["rounds_detail"][1]) >= {
        "round", "pairs_confirmed", "cycle_s", "cycle_change_s", "matrix_s", "sequencing_s"
    }  # fmt: skip
    assert PlanResult.from_dict(doc).matrix.rounds_detail == detail
    assert r.sequencer.method == "memetic-ga"
    assert r.sequencer.stopped_by in ("generations", "no_improvement_generations")


def test_a_full_plan_has_no_rounds_detail() -> None:
    r = planner.plan(_panel(6, 1, "full"))
    assert r.matrix.rounds_detail is None
    assert "rounds_detail" not in r.as_dict()["matrix"]


def test_a_tolerance_stops_the_rounds_early_with_exact_legs(
    lazy24: tuple[PlanResult, list[str]],
) -> None:
    """A tolerance no round can beat stops after the second round; the order's own legs are
    still made exact and verified."""
    full_rounds, _ = lazy24
    r = planner.plan(_panel(24, 3, "lazy", round_tolerance_s=1e3))
    assert r.matrix.rounds == 2 < full_rounds.matrix.rounds
    assert r.matrix.rounds_detail is not None and len(r.matrix.rounds_detail) == 2
    assert r.matrix.pairs_total <= full_rounds.matrix.pairs_total
    _exact_and_verified(r)
    assert_allclose(r.cycle_time_s, sum(leg.duration_s for leg in r.legs), rtol=1e-12)


def test_the_default_tolerance_is_off() -> None:
    assert planner.Task.from_dict(_panel(6, 1, "lazy")).options.matrix.round_tolerance_s == 0.0


@pytest.mark.parametrize("value", [-1.0, float("inf"), "1", True])
def test_a_bad_tolerance_names_the_field(value: object) -> None:
    doc = _panel(5, 1, "auto", round_tolerance_s=value)
    with pytest.raises(TaskError) as err:
        planner.Task.from_dict(doc)
    assert err.value.field == "options.matrix.round_tolerance_s"


def test_a_leg_that_fails_when_the_rounds_end_is_detoured() -> None:
    """Out of rounds (``max_rounds`` 1: the order of the estimates, then its own legs made
    exact), a leg of that order that fails cannot be mended on the exact pairs alone: the order
    is sequenced again around it (its new legs made exact), so the plan and its baselines avoid
    the pair, all exact and verified, instead of needing the failed transfer."""
    doc = _panel(8, 2, "lazy", max_rounds=1)
    first = planner.plan(doc)
    index = {pid: k for k, pid in enumerate(first.nodes)}
    a, b = first.order[3], first.order[4]  # a middle leg of the estimates' order
    i, j = index[a], index[b]
    failed = planner.PairOutcome(
        planner.PairStatus.FAILED, math.inf, math.inf, (), 1, 0, 0.0, "injected"
    )
    r = planner.plan(doc, known={(i, j): failed, (j, i): failed})
    legs = set(itertools.pairwise(r.order))
    assert (a, b) not in legs and (b, a) not in legs
    assert math.isfinite(r.cycle_time_s) and r.cycle_time_s >= first.cycle_time_s - 1e-9
    _exact_and_verified(r)
    conv = r.baselines.conventional
    assert conv.cycle_time_s is not None and math.isfinite(conv.cycle_time_s)
