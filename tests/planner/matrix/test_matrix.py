"""Tests of the T_ij fill over executors."""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner
from planner import (
    PairOutcome,
    PairStatus,
    PlannerError,
    Robot,
    SerialExecutor,
    TransferParams,
    fill_transfer_matrix,
    load_builtin_robot,
    make_executor,
    pair_key,
)
from tests.helpers import DictStore

FAST = TransferParams(max_evaluations=60)
Q4 = np.array(
    [
        [-0.9, -0.4, 0.3],
        [1.0, 0.7, -0.8],
        [0.2, 0.1, -1.6],
        [-0.3, 0.9, -0.2],
    ]
)


@pytest.fixture(scope="module")
def serial_matrix(arm3: Robot) -> Any:
    """The 4-configuration fill, serially."""
    return fill_transfer_matrix(arm3, Q4, FAST)


def test_reversible_robot_computes_each_unordered_pair_once(
    arm3: Robot, serial_matrix: Any
) -> None:
    """arm3 is time-reversible: 6 computations fill all 12 cells, and T is symmetric."""
    m = serial_matrix
    assert arm3.is_time_reversible
    assert m.pairs_total == 6 and m.pairs_computed == 6 and m.pairs_reused == 0
    assert sorted(m.outcomes) == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    assert np.all(np.isfinite(m.duration_s))
    assert_allclose(m.duration_s, m.duration_s.T, rtol=0, atol=0)
    assert np.all(np.diag(m.duration_s) == 0.0)
    off = ~np.eye(4, dtype=bool)
    assert np.all(m.duration_s[off] > 0)
    assert np.all(m.duration_s[off] <= m.line_duration_s[off])
    assert m.outcome(2, 0) == (m.outcomes[(0, 2)], True)
    assert m.outcome(0, 2) == (m.outcomes[(0, 2)], False)
    assert not m.failures and not m.cancelled


def test_non_reversible_fill_computes_every_ordered_pair(arm3: Robot) -> None:
    """With reversible=False both directions are computed separately (12 for 4 nodes)."""
    m = fill_transfer_matrix(arm3, Q4[:3], FAST, reversible=False)
    assert m.pairs_total == 6 and sorted(m.outcomes) == [
        (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)
    ]  # fmt: skip
    assert all(not rev for _, rev in m.source.values())
    # Played backwards the transfer is as fast; optimized independently it agrees within the
    # optimizer's tolerance (the search is not direction-symmetric).
    assert_allclose(m.duration_s, m.duration_s.T, rtol=0.05)


def test_process_pool_gives_the_same_matrix_as_serial(arm3: Robot, serial_matrix: Any) -> None:
    """A two-process pool fills exactly (bit for bit) the serial matrix and parameters."""
    ex = make_executor(2)
    try:
        m = fill_transfer_matrix(arm3, Q4, FAST, executor=ex)
    finally:
        ex.shutdown()
    assert np.array_equal(m.duration_s, serial_matrix.duration_s)
    assert np.array_equal(m.line_duration_s, serial_matrix.line_duration_s)
    for p, out in serial_matrix.outcomes.items():
        assert m.outcomes[p].params == out.params


def test_thread_pool_gives_the_same_matrix_as_serial(arm3: Robot, serial_matrix: Any) -> None:
    """Any concurrent.futures executor works: threads too."""
    with cf.ThreadPoolExecutor(2) as ex:
        m = fill_transfer_matrix(arm3, Q4, FAST, executor=ex)
    assert np.array_equal(m.duration_s, serial_matrix.duration_s)


def test_only_the_requested_pairs_are_computed(arm3: Robot) -> None:
    """pairs= restricts the fill; the other cells are nan (not needed)."""
    m = fill_transfer_matrix(arm3, Q4, FAST, pairs=[(0, 1), (1, 0), (2, 3)])
    assert m.pairs_total == 2
    assert math.isfinite(m.duration_s[0, 1]) and m.duration_s[0, 1] == m.duration_s[1, 0]
    assert np.isnan(m.duration_s[3, 2]) and np.isnan(m.duration_s[0, 2])
    assert m.cost_matrix()[0, 2] == math.inf


def test_progress_reports_every_pair(arm3: Robot) -> None:
    """progress(done, total) starts at 0 and ends at total, monotonically."""
    calls: list[tuple[int, int]] = []
    fill_transfer_matrix(arm3, Q4[:3], FAST, progress=lambda d, t: calls.append((d, t)))
    assert calls[0] == (0, 3) and calls[-1] == (3, 3)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


def test_cancel_stops_the_fill(arm3: Robot) -> None:
    """A cancel after the second pair stops the fill there; those pairs are kept."""
    done: list[int] = []
    m = fill_transfer_matrix(
        arm3,
        Q4,
        FAST,
        progress=lambda d, t: done.append(d),
        cancel=lambda: done[-1] >= 2,
    )
    assert m.cancelled
    assert len(m.outcomes) == 2
    assert np.isnan(m.duration_s).sum() == 12 - 4


def test_cancel_with_a_process_pool_waits_for_pairs_in_flight(arm3: Robot) -> None:
    """With a pool, cancel keeps every pair that finished and leaves the rest unfilled."""
    ex = make_executor(2)
    seen: list[int] = []
    try:
        m = fill_transfer_matrix(
            arm3,
            Q4,
            FAST,
            executor=ex,
            reversible=False,
            max_in_flight=2,
            progress=lambda d, t: seen.append(d),
            cancel=lambda: seen[-1] >= 1,
        )
    finally:
        ex.shutdown()
    assert m.cancelled
    assert 1 <= len(m.outcomes) < 12
    assert len(m.source) == len(m.outcomes)


def test_known_outcomes_are_reused_and_new_ones_reported(arm3: Robot, serial_matrix: Any) -> None:
    """known= skips stored pairs; on_pair sees exactly the new ones."""
    known = {p: o for p, o in serial_matrix.outcomes.items() if p != (1, 3)}
    new: list[tuple[int, int]] = []
    m = fill_transfer_matrix(
        arm3, Q4, FAST, known=known, on_pair=lambda i, j, o: new.append((i, j))
    )
    assert new == [(1, 3)]
    assert m.pairs_reused == 5 and m.pairs_computed == 1
    assert np.array_equal(m.duration_s, serial_matrix.duration_s)


def test_failed_pairs_are_recorded_not_raised() -> None:
    """A configuration the shoulder cannot hold against gravity fails its pairs with a reason."""
    weak = load_builtin_robot("arm3", limits={"shoulder": {"effort": 200.0}})
    q = np.array([[0.0, 0.2, 0.3], [0.5, 0.1, 0.2], [0.0, 1.5, 0.0]])  # the last needs 241 N·m
    m = fill_transfer_matrix(weak, q, FAST)
    assert math.isfinite(m.duration_s[0, 1])
    assert m.duration_s[0, 2] == math.inf and m.duration_s[2, 1] == math.inf
    assert {(i, j) for i, j, _ in m.failures} == {(0, 2), (2, 0), (1, 2), (2, 1)}
    assert all("line" in why for _, _, why in m.failures)


class _BrokenExecutor(SerialExecutor):
    """Fails the second submitted call as a dying worker would."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        self.calls += 1
        if self.calls == 2:
            fut: cf.Future[Any] = cf.Future()
            fut.set_exception(cf.process.BrokenProcessPool("worker died"))
            return fut
        return super().submit(fn, *args, **kwargs)


def test_a_worker_error_fails_that_pair_only(arm3: Robot) -> None:
    """An exception from the executor fails its pair (inf + reason); the fill completes."""
    m = fill_transfer_matrix(arm3, Q4[:3], FAST, executor=_BrokenExecutor())
    assert len(m.outcomes) == 3
    assert len(m.failures) == 2  # the failed unordered pair, both directions
    assert all("worker died" in why for _, _, why in m.failures)


def test_bad_configurations_are_named(arm3: Robot) -> None:
    """Wrong shapes, out-of-limit rows and bad pair indices raise naming the field."""
    with pytest.raises(PlannerError, match="configurations"):
        fill_transfer_matrix(arm3, Q4[:, :2], FAST)
    bad = Q4.copy()
    bad[2, 1] = 5.0
    with pytest.raises(PlannerError, match=r"configurations\[2\]\[1\]"):
        fill_transfer_matrix(arm3, bad, FAST)
    with pytest.raises(PlannerError, match=r"pairs\[1\]"):
        fill_transfer_matrix(arm3, Q4, FAST, pairs=[(0, 1), (0, 9)])


def test_pair_key_and_outcome_round_trip(arm3: Robot, serial_matrix: Any) -> None:
    """pair_key depends on robot, endpoints and options; outcomes survive JSON."""
    k1 = pair_key(arm3, Q4[0], Q4[1], FAST)
    assert k1 == pair_key(load_builtin_robot("arm3"), Q4[0].copy(), Q4[1].copy(), FAST)
    assert k1 != pair_key(arm3, Q4[1], Q4[0], FAST)
    assert k1 != pair_key(arm3, Q4[0], Q4[1], TransferParams(max_evaluations=61))
    other = load_builtin_robot("arm3", limits={"elbow": {"effort": 250.0}})
    assert k1 != pair_key(other, Q4[0], Q4[1], FAST)
    # The polish budget is not part of a pair's key, but a polished leg's key holds the
    # effective budget (a null default is keyed by what it resolves to).
    assert k1 == pair_key(arm3, Q4[0], Q4[1], replace(FAST, polish_evaluations=5))
    ur5 = load_builtin_robot("ur5")
    qa, qb = np.zeros(6), np.full(6, 0.3)
    default, explicit = TransferParams(), TransferParams(polish_evaluations=3000)
    assert default.polish_budget(6) == 3000
    assert pair_key(ur5, qa, qb, default, rule="polish") == pair_key(
        ur5, qa, qb, explicit, rule="polish"
    )
    assert pair_key(ur5, qa, qb, default, rule="polish") != pair_key(
        ur5, qa, qb, TransferParams(polish_evaluations=1500), rule="polish"
    )
    out = serial_matrix.outcomes[(0, 1)]
    assert PairOutcome.from_dict(out.as_dict()) == out
    failed = PairOutcome(PairStatus.FAILED, math.inf, math.inf, (), 1, 0, 0.0, "why")
    assert failed.as_dict()["duration_s"] is None
    assert PairOutcome.from_dict(failed.as_dict()) == failed


def test_pair_status_keeps_the_stored_json() -> None:
    """PairOutcome.status is a PairStatus; the JSON document is the one of string statuses, and
    documents stored before read back (string values still build an outcome)."""
    doc = {
        "status": "failed",
        "duration_s": None,
        "line_duration_s": None,
        "params": [],
        "n_via": 1,
        "evaluations": 0,
        "wall_time_s": 0.0,
        "message": "why",
    }
    failed = PairOutcome(PairStatus.FAILED, math.inf, math.inf, (), 1, 0, 0.0, "why")
    assert failed.as_dict() == doc and type(failed.as_dict()["status"]) is str
    assert json.dumps(failed.as_dict()) == json.dumps(doc)
    back = PairOutcome.from_dict(doc)
    assert back == failed and back.status is PairStatus.FAILED
    assert PairOutcome("failed", math.inf, math.inf, (), 1, 0, 0.0, "why") == failed
    assert PairOutcome("ok", 1.0, 1.0, (), 1, 0, 0.0).status is PairStatus.OK
    assert [s.value for s in PairStatus] == ["ok", "failed", "error"]
    assert PairStatus.ERROR == "error"


def test_a_pair_store_serves_repeated_and_grown_fills(arm3: Robot, serial_matrix: Any) -> None:
    """Stored outcomes are reused by content: the same fill recomputes nothing, one more
    configuration computes only its new pairs."""
    store = DictStore()
    m1 = fill_transfer_matrix(arm3, Q4[:3], FAST, store=store)
    assert m1.pairs_computed == 3 and len(store.data) == 3
    m2 = fill_transfer_matrix(arm3, Q4[:3], FAST, store=store)
    assert m2.pairs_computed == 0 and m2.pairs_reused == 3
    assert np.array_equal(m1.duration_s, m2.duration_s)
    m3 = fill_transfer_matrix(arm3, Q4, FAST, store=store)
    assert m3.pairs_computed == 3 and m3.pairs_reused == 3
    assert np.array_equal(m3.duration_s, serial_matrix.duration_s)
    # Worker errors are not stored (they are worth retrying).
    fresh = DictStore()
    errs = fill_transfer_matrix(arm3, Q4[1:], FAST, store=fresh, executor=_BrokenExecutor())
    n_err = sum(o.status is PairStatus.ERROR for o in errs.outcomes.values())
    assert n_err == 1 and len(fresh.data) == len(errs.outcomes) - n_err


def _same(a: PairOutcome, b: PairOutcome) -> bool:
    """Equal outcomes but for the wall time."""
    return (a.status, a.duration_s, a.params, a.evaluations) == (
        b.status, b.duration_s, b.params, b.evaluations
    )  # fmt: skip


def _rough_limits() -> dict[str, dict[str, float]]:
    """arm3's limit overrides with Coulomb (8 % of each effort) and viscous friction."""
    base = load_builtin_robot("arm3")
    return {
        name: {"friction": 0.08 * float(base.tau_upper[j]), "damping": 2.0}
        for j, name in enumerate(base.joint_names)
    }


@pytest.fixture(scope="module")
def rough3() -> Robot:
    """arm3 with Coulomb and viscous friction: not time-reversible."""
    robot = load_builtin_robot("arm3", limits=_rough_limits())
    assert not robot.is_time_reversible
    return robot


def test_the_warm_direction_is_a_function_of_the_pair_alone(rough3: Robot) -> None:
    """Without time reversibility the direction that is not searched cold starts from its
    reverse's solution with half the budget: its outcome is the same whether the fill computes
    every pair, only that one, or finds the reverse in a store; compute_pair alone agrees."""
    from planner.matrix.fill import WARM_REVERSE_BUDGET_DIVISOR, compute_pair, searched_cold

    q = Q4[:3]
    full = fill_transfer_matrix(rough3, q, FAST)
    assert full.pairs_total == 6 and sorted(full.outcomes) == [
        (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)
    ]  # fmt: skip
    warm = [(i, j) for (i, j) in full.outcomes if not searched_cold(q[i], q[j])]
    assert len(warm) == 3
    for i, j in full.outcomes:
        alone = compute_pair(rough3, q[i], q[j], FAST)
        assert alone.duration_s == full.outcomes[(i, j)].duration_s
        assert alone.params == full.outcomes[(i, j)].params
    for i, j in warm:
        budget = FAST.max_evaluations // WARM_REVERSE_BUDGET_DIVISOR
        assert full.outcomes[(i, j)].evaluations <= budget + 1
        assert full.outcomes[(j, i)].evaluations > budget + 1
    # Only a warm pair needed: its cold partner is computed too, and kept.
    i, j = warm[0]
    one = fill_transfer_matrix(rough3, q, FAST, pairs=[(i, j)])
    assert sorted(one.outcomes) == sorted([(i, j), (j, i)]) and one.pairs_computed == 2
    assert _same(one.outcomes[(i, j)], full.outcomes[(i, j)])
    assert math.isnan(one.duration_s[j, i])  # not needed: not in the matrix
    # The partner from a store: only the warm pair is searched, with the same outcome.
    store = DictStore()
    fill_transfer_matrix(rough3, q, FAST, pairs=[(j, i)], store=store)
    assert len(store.data) == 1
    again = fill_transfer_matrix(rough3, q, FAST, pairs=[(i, j)], store=store)
    assert again.pairs_computed == 1 and _same(again.outcomes[(i, j)], full.outcomes[(i, j)])
    # A resubmission recomputes nothing.
    assert fill_transfer_matrix(rough3, q, FAST, store=store).pairs_computed == 4
    assert fill_transfer_matrix(rough3, q, FAST, store=store).pairs_computed == 0


def test_errored_known_outcomes_are_computed_again(rough3: Robot) -> None:
    """A known ERROR outcome (a worker that died) is retried, not reused: counted as computed,
    and a warm pair never starts from it."""
    from planner.matrix.fill import searched_cold

    q = Q4[:2]
    i, j = (0, 1) if searched_cold(q[0], q[1]) else (1, 0)  # (i, j) cold, (j, i) warm
    err = PairOutcome(PairStatus.ERROR, math.inf, math.inf, (), 1, 0, 0.0, "worker died")
    m = fill_transfer_matrix(rough3, q, FAST, known={(i, j): err})
    assert m.pairs_reused == 0 and m.pairs_computed == 2 == m.pairs_total
    assert all(o.ok for o in m.outcomes.values())
    ref = fill_transfer_matrix(rough3, q, FAST)
    assert _same(m.outcomes[(j, i)], ref.outcomes[(j, i)])


def test_full_share_counts_the_warm_pairs_partners(rough3: Robot) -> None:
    """An open path never enters its start, yet a warm move out of it brings its cold reverse
    along: the full matrix's share stays exactly 1."""
    doc = {
        "robot": {"builtin": "arm3", "limits": _rough_limits()},
        "points": [{"id": f"p{k}", "q": Q4[k].tolist()} for k in range(4)],
        "options": {"transfer": {"max_evaluations": 30}, "matrix": {"mode": "full"}},
    }  # fmt: skip
    r = planner.plan(doc)
    assert not r.robot.time_reversible
    assert r.matrix.exact_share == pytest.approx(1.0)
    assert r.matrix.pairs_total >= 4 * 3 - 3  # every ordered pair but those into the start
