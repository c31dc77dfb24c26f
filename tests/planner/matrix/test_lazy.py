"""Tests of the lazy T_ij (planner.matrix.lazy): estimates, rounds, agreement with the full one."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner
from planner import PairOutcome, PlanResult, TaskError
from planner.examples import panel_task
from planner.matrix.lazy import MatrixParams, velocity_bound

CHEAP = {
    "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
}


def _panel(n: int, seed: int, mode: str, **matrix: Any) -> dict[str, Any]:
    doc = panel_task(n, seed)
    doc["options"] = {**copy.deepcopy(CHEAP), "sequencer": {"seed": seed}}
    doc["options"]["matrix"] = {"mode": mode, **matrix}
    return doc


class _MemoryStore:
    """An in-memory PairStore that counts what it serves."""

    def __init__(self) -> None:
        self.pairs: dict[str, PairOutcome] = {}
        self.served = 0

    def get_many(self, keys: Sequence[str]) -> Mapping[str, PairOutcome]:
        out = {k: self.pairs[k] for k in keys if k in self.pairs}
        self.served += len(out)
        return out

    def put(self, key: str, outcome: PairOutcome) -> None:
        self.pairs[key] = outcome


@pytest.fixture(scope="module")
def lazy24() -> PlanResult:
    """A lazy plan of a 24-hole panel (cheap transfer options)."""
    return planner.plan(_panel(24, 3, "lazy"))


def test_velocity_bound_is_the_slowest_joint_at_full_speed() -> None:
    """The bound of a pair is max_j |dq_j| / v_j, with the lower limit for a joint moving down."""
    qa = np.array([[0.0, 0.0], [1.0, -1.0]])
    qb = np.array([[0.5, -2.0]])
    b = velocity_bound(qa, qb, np.array([-1.0, -4.0]), np.array([2.0, 1.0]))
    assert b.shape == (2, 1)
    assert_allclose(b[:, 0], [max(0.5 / 2.0, 2.0 / 4.0), max(0.5 / 1.0, 1.0 / 4.0)], rtol=1e-12)


def test_bounds_and_nearest_match_numpy() -> None:
    """The one-pass kernel: the same bounds as :func:`velocity_bound`, and per node the k
    nearest needed pairs out and in (as sets; ties broken by the lower index)."""
    from planner.timing import kernels as _kernels

    rng = np.random.default_rng(3)
    q = rng.uniform(-2.0, 2.0, (40, 3))
    lo, hi = np.array([-1.0, -2.0, -0.5]), np.array([1.5, 2.0, 0.7])
    needed = rng.random((40, 40)) < 0.7
    bound, out_i, in_i = _kernels.bounds_and_nearest(q, lo, hi, needed, 5)
    ref = velocity_bound(q, q, lo, hi)
    assert_allclose(bound, ref, rtol=0, atol=1e-15)
    usable = np.where(needed, ref, np.inf)
    np.fill_diagonal(usable, np.inf)
    for a in range(40):
        out_ref = np.argsort(usable[a], kind="stable")[:5]
        in_ref = np.argsort(usable[:, a], kind="stable")[:5]
        assert out_i[a].tolist() == [j for j in out_ref.tolist() if np.isfinite(usable[a, j])]
        assert in_i[a].tolist() == [j for j in in_ref.tolist() if np.isfinite(usable[j, a])]


def test_line_times_equal_one_call_per_line() -> None:
    """The batched, threaded straight-line timing equals :meth:`PathTimer.time_knots` per
    line, infeasible lines included."""
    from planner.timing.path import HermitePath
    from planner.timing.timer import PathTimer, TimingParams

    robot = planner.load_builtin_robot("ur5")
    rng = np.random.default_rng(4)
    a = rng.uniform(-2.5, 2.5, (64, 6))
    b = np.clip(a + rng.normal(0.0, 0.6, a.shape), -3.0, 3.0)
    b[:3, 2] = 9.0  # outside the elbow's limits: not timable
    timer = PathTimer(robot, 0, TimingParams(n_intervals=40))
    ref = [timer.time_knots(p.points, p.tangents) for p in map(HermitePath, a, b)]
    for threads in (1, 3):
        assert_allclose(timer.line_times(a, b, threads=threads), ref, rtol=0, atol=0)
    assert np.isinf(ref[:3]).all() and np.isfinite(ref[3:]).all()
    with pytest.raises(planner.TimingError, match=r"\(P, 6\)"):
        timer.line_times(a, b[:-1])
    with pytest.raises(planner.TimingError, match=r"\(P, 6\)"):
        timer.line_times(a[:, :3], b[:, :3])


def test_estimates_fit_the_line_time_and_the_velocity_bound() -> None:
    """Once enough pairs are exact, a cluster's estimate is a * line + b * bound fitted to them
    (never under the bound); with few pairs, or without clusters, the line time times the
    measured ratio (its quantile)."""
    from planner.matrix.lazy import MODEL_MIN_PAIRS, LazyMatrix
    from planner.timing.transfer import TransferParams

    robot = planner.load_builtin_robot("arm3")
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.0, 1.0, (30, 3))
    needed = ~np.eye(30, dtype=bool)
    lm = LazyMatrix(robot, q, TransferParams(), MatrixParams(prefilter=8), needed, clustered=True)
    lm.estimate()
    bound = velocity_bound(q, q, robot.v_lower, robot.v_upper)
    pre = sorted(lm._lines)
    pre = [p for p in pre if p[0] < p[1]]  # arm3 is time-reversible: one direction each
    assert len(pre) > MODEL_MIN_PAIRS + 10

    def outcome(i: int, j: int, t: float) -> PairOutcome:
        return PairOutcome("ok", t, lm._lines[i, j], (), 1, 1, 0.0)

    truth = {p: 0.7 * lm._lines[p] + 0.35 * bound[p] for p in pre}
    lm.outcomes.update({p: outcome(*p, truth[p]) for p in pre[:MODEL_MIN_PAIRS]})
    lm._refresh()
    est = lm.cost_matrix()
    for p in pre[MODEL_MIN_PAIRS:]:  # the model is exact on this synthetic truth
        assert est[p] == pytest.approx(max(truth[p], bound[p]), rel=1e-9)
        assert est[p[1], p[0]] == est[p]
    lm.outcomes = {p: outcome(*p, 0.9 * lm._lines[p]) for p in pre[:8]}
    lm._refresh()
    est = lm.cost_matrix()
    for p in pre[8:]:  # few pairs: the ratio alone
        assert est[p] == pytest.approx(max(0.9 * lm._lines[p], bound[p]), rel=1e-9)
    lm.clustered = False  # one configuration per point: the ratio alone, at its 25 % quantile
    lm.outcomes = {p: outcome(*p, truth[p]) for p in pre[:MODEL_MIN_PAIRS]}
    lm._refresh()
    est = lm.cost_matrix()
    ratio = np.quantile([truth[p] / lm._lines[p] for p in pre[:MODEL_MIN_PAIRS]], 0.25)
    for p in pre[MODEL_MIN_PAIRS:]:
        assert est[p] == pytest.approx(max(ratio * lm._lines[p], bound[p]), rel=1e-9)


def test_estimates_stay_infinite_where_the_plan_may_not_go() -> None:
    """An open path never enters its start: on a time-reversible robot the mirrored line times
    and exact outcomes must not give those cells a finite estimate."""
    from planner.matrix.lazy import LazyMatrix
    from planner.timing.transfer import TransferParams

    robot = planner.load_builtin_robot("arm3")
    assert robot.is_time_reversible
    q = np.random.default_rng(6).uniform(-1.0, 1.0, (20, 3))
    needed = ~np.eye(20, dtype=bool)
    needed[:, 0] = False  # node 0 is the start of an open path
    lm = LazyMatrix(robot, q, TransferParams(), MatrixParams(prefilter=6), needed)
    lm.estimate()
    lm.outcomes[(0, 1)] = PairOutcome("ok", 0.5, lm._lines.get((0, 1), np.nan), (), 1, 1, 0.0)
    lm._refresh()
    est = lm.cost_matrix()
    assert np.isinf(est[1:, 0]).all() and est[0, 0] == 0.0
    assert est[0, 1] == 0.5 and np.isfinite(est[0, 2:]).all()
    assert lm.next_pairs([0, 1, 2], closed=False) == [(1, 2)]


def test_lazy_tour_uses_only_exact_verified_legs(lazy24: PlanResult) -> None:
    """Every leg of a lazy plan is an exact pair of the sparse matrix, verified, and the cycle
    time is their sum."""
    r = lazy24
    assert r.matrix.mode == "lazy" and r.matrix_s is None and r.matrix_pairs_s is not None
    exact = {(i, j): t for i, j, t, _ in r.matrix_pairs_s}
    index = {pid: k for k, pid in enumerate(r.nodes)}
    for leg in r.legs:
        t = exact[(index[leg.from_id], index[leg.to_id])]
        assert t is not None
        assert_allclose(leg.duration_s, t, rtol=1e-9)
        assert leg.verification is not None and leg.verification.ok
    assert_allclose(r.cycle_time_s, sum(leg.duration_s for leg in r.legs), rtol=1e-12)
    assert r.verified


def test_lazy_computes_a_small_share_and_reports_it(lazy24: PlanResult) -> None:
    """The matrix block reports the estimated and exact pairs, the rounds and the share."""
    m = lazy24.matrix
    full = 24 * 23 // 2  # arm3 is time-reversible: one computation per unordered pair
    assert m.pairs_total == m.pairs_computed + m.pairs_reused
    assert m.pairs_total < 0.6 * full
    assert_allclose(m.exact_share, m.pairs_total / full, rtol=1e-12)
    assert m.pairs_estimated > 0 and m.rounds >= 2
    assert len(lazy24.matrix_pairs_s or ()) == 2 * m.pairs_total  # both directions listed


def test_lazy_is_close_to_full_on_a_small_panel(lazy24: PlanResult) -> None:
    """On a 24-hole panel the lazy plan's cycle is within 0.5 % of the full matrix's plan."""
    full = planner.plan(_panel(24, 3, "full"))
    assert full.matrix.mode == "full" and full.matrix_pairs_s is None
    assert lazy24.cycle_time_s <= full.cycle_time_s * 1.005


def test_lazy_equals_full_when_held_karp_solves_it() -> None:
    """Seven holes (Held-Karp, exact): lazy confirms pairs until its optimal order uses exact
    legs only; with optimistic estimates that order is the full matrix's optimum."""
    lazy = planner.plan(_panel(7, 5, "lazy", estimate_quantile=0.0))
    full = planner.plan(_panel(7, 5, "full"))
    assert lazy.sequencer.method == full.sequencer.method == "held-karp"
    assert_allclose(lazy.cycle_time_s, full.cycle_time_s, rtol=1e-12)
    assert lazy.order == full.order


def test_lazy_reuses_the_pair_store_and_recomputes_nothing() -> None:
    """A second lazy plan of the same task takes every exact pair from the store (the same
    content keys as the full matrix) and gives the same plan."""
    store = _MemoryStore()
    first = planner.plan(_panel(16, 4, "lazy"), store=store)
    again = planner.plan(_panel(16, 4, "lazy"), store=store)
    assert first.matrix.pairs_computed > 0
    assert again.matrix.pairs_computed == 0
    assert again.matrix.pairs_reused == first.matrix.pairs_total
    assert again.order == first.order
    assert_allclose(again.cycle_time_s, first.cycle_time_s, rtol=1e-12)


def test_full_mode_reuses_lazy_pairs() -> None:
    """Pairs a lazy plan computed are served to a full plan of the same points (same keys)."""
    store = _MemoryStore()
    lazy = planner.plan(_panel(10, 6, "lazy"), store=store)
    full = planner.plan(_panel(10, 6, "full"), store=store)
    assert full.matrix.pairs_reused == lazy.matrix.pairs_total


def test_auto_is_full_up_to_its_threshold() -> None:
    """auto plans n <= auto_max_n nodes with the full matrix and more with the lazy one."""
    p = MatrixParams(auto_max_n=10)
    assert not p.lazy_for(10) and p.lazy_for(11)
    assert not MatrixParams(mode="full").lazy_for(10_000)
    assert MatrixParams(mode="lazy").lazy_for(2)
    r = planner.plan(_panel(6, 2, "auto"))
    assert r.matrix.mode == "full" and r.matrix_s is not None


def test_dense_matrix_on_request() -> None:
    """options.output.dense_matrix writes the (n, n) matrices of a lazy plan, null where not
    exact."""
    doc = _panel(8, 2, "lazy")
    doc["options"]["output"] = {"dense_matrix": True}
    r = planner.plan(doc)
    assert r.matrix_s is not None and len(r.matrix_s) == 8
    known = sum(v is not None for row in r.matrix_s for v in row) - 8  # minus the diagonal
    assert known == len(r.matrix_pairs_s or ())


def test_rounds_are_reported_to_the_callbacks() -> None:
    """on_round counts the rounds; progress counts exact pairs done and planned so far."""

    class Record(planner.PlanCallbacks):
        def __init__(self) -> None:
            self.rounds: list[int] = []
            self.progress: list[tuple[int, int]] = []
            self.stages: list[str] = []

        def on_round(self, round_: int) -> None:
            self.rounds.append(round_)

        def on_progress(self, done: int, total: int) -> None:
            self.progress.append((done, total))

        def on_stage(self, name: str) -> None:
            self.stages.append(name)

    rec = Record()
    r = planner.plan(_panel(12, 1, "lazy"), callbacks=rec)
    assert rec.rounds == list(range(1, r.matrix.rounds + 1))
    assert rec.stages[:3] == ["ik", "estimates", "sequencing"]
    assert set(rec.stages) <= set(planner.STAGES)
    totals = [t for _, t in rec.progress]
    assert totals == sorted(totals) and rec.progress[-1][0] == rec.progress[-1][1]
    assert rec.progress[-1][1] == r.matrix.pairs_total


@pytest.mark.parametrize(
    ("matrix", "field"),
    [
        ({"mode": "sometimes"}, "options.matrix.mode"),
        ({"candidates": 0}, "options.matrix.candidates"),
        ({"candidates": 8, "prefilter": 4}, "options.matrix.prefilter"),
        ({"max_rounds": 0}, "options.matrix.max_rounds"),
        ({"estimate_quantile": 1.5}, "options.matrix.estimate_quantile"),
        ({"k": 5}, "options.matrix.k"),
    ],
)
def test_bad_matrix_options_name_the_field(matrix: dict[str, Any], field: str) -> None:
    """A bad options.matrix value or an unknown key is a TaskError naming the field."""
    doc = _panel(5, 1, "auto")
    doc["options"]["matrix"] = matrix
    with pytest.raises(TaskError) as err:
        planner.Task.from_dict(doc)
    assert err.value.field == field


@pytest.mark.slow
def test_a_1000_point_lazy_plan() -> None:
    """1000 holes plan lazily with default options, every leg exact and verified, computing a
    few per cent of the pairs."""
    doc = panel_task(1000, 1)
    with planner.make_executor() as ex:
        r = planner.plan(doc, executor=ex)
    assert r.matrix.mode == "lazy" and r.verified
    assert len(r.order) == 1000
    assert r.matrix.exact_share < 0.02
    assert r.baselines.saving_vs_conventional_pct is not None


def test_dense_panel_keeps_its_spacing() -> None:
    """Above 1100 holes the panel is a rivet field: holes >= 9 mm apart, all distinct, seeded."""
    from scipy.spatial import cKDTree

    from planner.examples import DENSE_PANEL_SPACING_M, panel_task

    doc = panel_task(3000, 4)
    pts = np.array([p["position"] for p in doc["points"]])
    assert pts.shape == (3000, 3)
    nearest, _ = cKDTree(pts).query(pts, 2)
    assert nearest[:, 1].min() >= DENSE_PANEL_SPACING_M - 1e-6
    assert panel_task(3000, 4) == doc
    with pytest.raises(TaskError, match="min_spacing_m"):
        panel_task(10, min_spacing_m=0.001)
    with pytest.raises(TaskError, match="fit the panel"):
        panel_task(2000, min_spacing_m=0.03)
