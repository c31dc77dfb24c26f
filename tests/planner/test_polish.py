"""The ``polish`` stage in proportion: every leg of a short order, the legs with the largest
expected gain of a long one (``options.transfer.polish_legs``), reported in ``result.polish``."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from planner import PlanResult, TransferParams, plan
from planner.examples import oriented_panel_task
from planner.exceptions import TransferError
from planner.kinematics.robot import load_builtin_robot
from planner.matrix.fill import pair_key
from planner.result import PolishInfo
from planner.timing.transfer import POLISH_LEGS


def test_polish_plan_polishes_short_orders_whole_and_shares_a_long_ones_budget() -> None:
    """Up to ``polish_legs`` legs every leg gets the full budget; a longer order of n legs
    shares ``polish_legs`` legs' worth times ``polish_legs / n``, each leg at least
    ``max_evaluations`` (then only the legs of the largest expected gain)."""
    p = TransferParams()  # 600 evaluations, 3000 per polished leg on six joints
    assert p.polish_plan(6, 0) == (0, 0)
    assert p.polish_plan(6, 40) == (40, 3000)
    assert p.polish_plan(6, POLISH_LEGS) == (POLISH_LEGS, 3000)
    assert p.polish_plan(6, 49) == (49, POLISH_LEGS * 3000 * POLISH_LEGS // 49 // 49)
    total_121 = POLISH_LEGS * 3000 * POLISH_LEGS // 121
    assert p.polish_plan(6, 121) == (total_121 // 600, 600)  # the best legs only
    assert p.polish_plan(6, 245) == (47, 600)
    assert p.polish_plan(6, 1000) == (11, 600)
    assert p.polish_plan(3, 40) == (0, 0)  # no polish below four joints
    assert TransferParams(polish_legs=0).polish_plan(6, 10) == (0, 0)
    assert TransferParams(polish_legs=1000).polish_plan(6, 500) == (500, 3000)
    cheap = TransferParams(max_evaluations=40, polish_evaluations=100, polish_legs=2)
    assert cheap.polish_plan(6, 2) == (2, 100)
    assert cheap.polish_plan(6, 3) == (3, 44)  # 200 * 2 // 3 = 133 over 3 legs
    assert cheap.polish_plan(6, 4) == (2, 40)
    assert replace(cheap, polish_evaluations=70).polish_plan(6, 4) == (1, 40)
    spent = []
    for n in (1, 7, 48, 49, 121, 245, 1000, 5000):
        legs, each = p.polish_plan(6, n)
        assert legs <= n and legs * each <= POLISH_LEGS * 3000 * min(1.0, POLISH_LEGS / n)
        spent.append(legs * each)
    assert spent[2:] == sorted(spent[2:], reverse=True)  # a longer order, less polish


@pytest.mark.parametrize("bad", [-1, 100_001, 1.5, True, "7", None])
def test_polish_legs_is_checked(bad: Any) -> None:
    with pytest.raises(TransferError) as info:
        TransferParams(polish_legs=bad)
    assert info.value.field == "polish_legs"


def test_polish_legs_is_no_part_of_a_pair_key() -> None:
    """Which legs are polished changes no pair: stored pairs and polished legs are reused."""
    ur5 = load_builtin_robot("ur5")
    qa, qb = np.zeros(6), np.full(6, 0.3)
    for rule in ("pair", "polish"):
        kw = {} if rule == "pair" else {"rule": "polish"}
        assert pair_key(ur5, qa, qb, TransferParams(), **kw) == pair_key(
            ur5, qa, qb, TransferParams(polish_legs=2), **kw
        )


def _doc(polish_legs: int | None) -> dict[str, Any]:
    doc = oriented_panel_task(4, seed=2)
    doc["options"]["transfer"] = {"max_evaluations": 40, "polish_evaluations": 40}
    if polish_legs is not None:
        doc["options"]["transfer"]["polish_legs"] = polish_legs
    return doc


@pytest.fixture(scope="module")
def polished() -> dict[str, PlanResult]:
    return {str(k): plan(_doc(k)) for k in (None, 3, 0)}


def test_a_short_order_polishes_every_leg(polished: dict[str, PlanResult]) -> None:
    r = polished["None"]
    info = r.polish
    assert isinstance(info, PolishInfo)
    assert info.legs == len(r.legs) and info.polished == info.legs
    assert info.evaluations_per_leg == 40
    assert 0 < info.evaluations <= info.polished * 40 * 3  # the coarse phase on top
    assert 0 <= info.improved <= info.polished
    assert info.gain_s >= 0.0
    unpolished = polished["0"]
    assert unpolished.polish is not None and unpolished.polish.polished == 0
    assert unpolished.polish.legs == info.legs
    assert unpolished.polish.gain_s == 0.0 and unpolished.polish.evaluations == 0
    assert r.order == unpolished.order
    assert r.cycle_time_s == pytest.approx(unpolished.cycle_time_s - info.gain_s, abs=1e-9)


def test_a_limited_polish_searches_the_legs_with_the_largest_expected_gain(
    polished: dict[str, PlanResult],
) -> None:
    full, some, none = polished["None"], polished["3"], polished["0"]
    info = some.polish
    assert info is not None and info.polished == 2 and info.legs == full.polish.legs  # type: ignore[union-attr]
    assert some.order == full.order
    # A polished leg is the same as under the full polish; the others keep their search.
    changed = [
        k for k, (a, b) in enumerate(zip(some.legs, none.legs, strict=True))
        if a.duration_s != b.duration_s
    ]  # fmt: skip
    assert len(changed) == info.improved <= 2
    for k in changed:
        assert some.legs[k].duration_s == full.legs[k].duration_s

    # Three legs' worth, scaled by 3/4 for four legs (90 evaluations), cannot give them the
    # search's own 40 each: the two chosen are the longest moves, by their velocity bounds.
    ur5 = load_builtin_robot("ur5")

    def gain(leg: Any) -> float:
        d = np.array(leg.q_to) - np.array(leg.q_from)
        return float(np.max(np.where(d >= 0, d / ur5.v_upper, d / ur5.v_lower)))

    top = sorted(range(len(none.legs)), key=lambda k: -gain(none.legs[k]))[:2]
    assert set(changed) <= set(top)
    assert some.cycle_time_s <= none.cycle_time_s
    assert some.cycle_time_s >= full.cycle_time_s - 1e-12 or info.improved == 0


def test_the_polish_info_round_trips(polished: dict[str, PlanResult]) -> None:
    r = polished["3"]
    doc = r.as_dict()
    assert doc["polish"]["polished"] == 2
    assert PlanResult.from_dict(doc).polish == r.polish
    again = plan(_doc(3))
    assert again.polish == replace(r.polish)  # deterministic
    assert again.cycle_time_s == r.cycle_time_s


def test_plans_without_a_polish_report_none() -> None:
    doc = oriented_panel_task(3, seed=1)
    doc["options"]["transfer"] = {"max_evaluations": 40, "polish_evaluations": 0}
    r = plan(doc)
    assert r.polish is None and "polish" not in r.as_dict()


def test_the_service_bounds_a_given_polish_legs() -> None:
    from app.core.config import Settings
    from app.services.limits import LimitError, check_document_limits, check_task_limits
    from planner import Task

    settings = Settings(max_points=10)
    doc = _doc(11)
    with pytest.raises(LimitError) as info:
        check_document_limits(doc, settings)
    assert info.value.field == "options.transfer.polish_legs"
    assert "CYCLETIME_MAX_POINTS" in str(info.value)
    check_document_limits(_doc(10), settings)
    check_task_limits(Task.from_dict(_doc(None)), settings)  # the default is not refused


def test_search_points_is_no_part_of_a_pair_key_and_a_large_plan_searches_less() -> None:
    """A plan over ``search_points`` points searches each pair with a scaled budget from a
    leg-scaled simplex, and its pairs are keyed by those (not by ``search_points``); up to it
    the settings and the keys are the plain ones."""
    ur5 = load_builtin_robot("ur5")
    qa, qb = np.zeros(6), np.full(6, 0.3)
    p = TransferParams()
    assert p.for_plan(p.search_points) is p
    assert pair_key(ur5, qa, qb, p) == pair_key(ur5, qa, qb, TransferParams(search_points=7))
    big = p.for_plan(5000)
    assert big.max_evaluations == max(150, 600 * p.search_points // 5000)
    assert big.step_scale == 0.5
    assert pair_key(ur5, qa, qb, big) != pair_key(ur5, qa, qb, p)
    assert p.for_plan(10**6).max_evaluations == 150  # the floor
    assert TransferParams(max_evaluations=40).for_plan(10**6).max_evaluations == 40
    chord = np.array([0.01, -0.02, 0.0])
    assert big.initial_steps(chord) == (0.01, 0.01)
    assert p.initial_steps(chord) == (0.3, 1.0)
    assert big.initial_steps(np.full(3, 4.0)) == (0.3, 1.0)  # capped at the fixed steps


@pytest.mark.parametrize(
    "bad", [{"search_points": 0}, {"search_points": 2.5}, {"step_scale": 0}, {"step_scale": 11}]
)
def test_search_points_and_step_scale_are_checked(bad: dict[str, Any]) -> None:
    with pytest.raises(TransferError) as err:
        TransferParams(**bad)
    assert err.value.field == next(iter(bad))
