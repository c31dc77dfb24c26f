"""Tests of the sequencer: methods, optimality, open vs closed tours, failed pairs, errors."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.exceptions import SequencingError
from planner.sequencing.exact import held_karp
from planner.sequencing.sequencer import (
    GAParams,
    SequencerCallbacks,
    SequenceResult,
    solve_sequence,
    tour_cost,
)
from planner.sequencing.stop import FirstOf, MaxIterations, MaxRuntime, NoImprovement, StopCriterion

# A short GA for the tests: the defaults are tuned for n = 50..200 (see the benchmark).
FAST = GAParams(population_size=8, no_improvement_generations=15, ils_iterations=20)


def _robot_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """Times of a robot-like task: sqrt of distance plus a gravity-like asymmetric term, s."""
    pts = rng.uniform(0.0, 1.0, size=(n, 3))
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    return 0.3 + 0.5 * np.sqrt(d) + 0.1 * np.maximum(0.0, pts[None, :, 2] - pts[:, None, 2])


def _uniform(rng: np.random.Generator, n: int) -> np.ndarray:
    """Independent U(0, 1) s entries."""
    return rng.uniform(0.0, 1.0, size=(n, n))


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("n", [8, 9, 10, 11])
def test_ga_finds_the_exact_optimum(rng: np.random.Generator, n: int, closed: bool) -> None:
    """The GA, forced on small instances, reaches Held-Karp's optimum (1e-9 relative)."""
    for make in (_uniform, _robot_like):
        cost = make(rng, n)
        start = int(rng.integers(n))
        res = solve_sequence(cost, start=start, closed=closed, exact_max_n=0, params=FAST)
        _, best = held_karp(cost, start=start, closed=closed)
        assert res.method == "memetic-ga" and not res.optimal
        assert res.order[0] == start and sorted(res.order) == list(range(n))
        assert_allclose(res.cost_s, best, rtol=1e-9)


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_ga_handles_tiny_instances(rng: np.random.Generator, n: int) -> None:
    """Forced on 3..6 nodes (too few for kicks), the GA still returns the optimum."""
    cost = _uniform(rng, n)
    for closed in (False, True):
        res = solve_sequence(cost, closed=closed, exact_max_n=0, params=FAST)
        assert_allclose(res.cost_s, held_karp(cost, closed=closed)[1], rtol=1e-9)


def test_methods_by_size(rng: np.random.Generator) -> None:
    """n <= 2 is trivial, n <= exact_max_n is Held-Karp (optimal), larger n the GA."""
    assert solve_sequence(_uniform(rng, 2)).method == "trivial"
    res = solve_sequence(_uniform(rng, 12))
    assert res.method == "held-karp" and res.optimal and res.generations == 0
    res = solve_sequence(_uniform(rng, 13), params=FAST)
    assert res.method == "memetic-ga" and not res.optimal and res.generations >= 1
    assert solve_sequence(_uniform(rng, 13), exact_max_n=13).method == "held-karp"


def test_trivial_cases() -> None:
    """n = 1 costs 0 (open or closed); n = 2 is start -> other (and back when closed)."""
    for closed in (False, True):
        res = solve_sequence([[7.0]], closed=closed)
        assert res.order == (0,) and res.cost_s == 0.0 and res.optimal
    cost = np.array([[0.0, 1.5], [2.5, 0.0]])
    assert solve_sequence(cost, start=1).order == (1, 0)
    assert_allclose(solve_sequence(cost, start=1).cost_s, 2.5)
    assert_allclose(solve_sequence(cost, closed=True).cost_s, 4.0)
    inf = np.array([[0.0, np.inf], [1.0, 0.0]])
    assert solve_sequence(inf).cost_s == math.inf
    assert solve_sequence(inf, start=1).cost_s == 1.0


def test_open_and_closed_differ_correctly(rng: np.random.Generator) -> None:
    """A closed tour's cost includes the return arc; tour_cost agrees with both results."""
    for n, exact in ((9, 12), (30, 0)):
        cost = _robot_like(rng, n)
        open_res = solve_sequence(cost, exact_max_n=exact, params=FAST)
        closed_res = solve_sequence(cost, closed=True, exact_max_n=exact, params=FAST)
        assert open_res.order[0] == 0 and closed_res.order[0] == 0
        assert len(closed_res.order) == n  # the start is not repeated
        assert_allclose(open_res.cost_s, tour_cost(cost, open_res.order), rtol=1e-12)
        assert_allclose(
            closed_res.cost_s, tour_cost(cost, closed_res.order, closed=True), rtol=1e-12
        )
        last = closed_res.order[-1]
        assert_allclose(
            tour_cost(cost, closed_res.order, closed=True),
            tour_cost(cost, closed_res.order) + cost[last, 0],
            rtol=1e-12,
        )
        # The open path is never longer than the closed tour minus its return arc.
        assert open_res.cost_s <= closed_res.cost_s - cost[last, 0] + 1e-9


def test_open_path_may_end_anywhere() -> None:
    """With expensive returns the closed tour's order differs from the open path's."""
    # The chain 0 -> 1 -> 2 -> 3 is the cheapest path, but only node 1 returns cheaply to 0.
    cost = np.full((4, 4), 5.0)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        cost[a, b] = 1.0
    cost[1, 0] = 0.5
    cost[0, 2], cost[3, 1] = 1.2, 1.0
    open_res = solve_sequence(cost)
    closed_res = solve_sequence(cost, closed=True)
    assert open_res.order == (0, 1, 2, 3)
    assert_allclose(open_res.cost_s, 3.0)
    assert closed_res.order == (0, 2, 3, 1)
    assert_allclose(closed_res.cost_s, 1.2 + 1.0 + 1.0 + 0.5)


def test_determinism(rng: np.random.Generator) -> None:
    """The same seed gives the same order, cost and history; the seed is recorded."""
    cost = _uniform(rng, 40)
    a = solve_sequence(cost, params=FAST)
    b = solve_sequence(cost, params=FAST)
    assert a.order == b.order and a.cost_s == b.cost_s and a.history == b.history
    assert a.seed == 0
    other = GAParams(**{**FAST.as_dict(), "seed": 7})
    assert solve_sequence(cost, params=other).seed == 7


def test_history_and_callbacks(rng: np.random.Generator) -> None:
    """History is non-increasing, one entry per generation plus the initial population's."""

    class Recorder(SequencerCallbacks):
        def __init__(self) -> None:
            self.calls: list[tuple[int, float]] = []

        def on_generation(self, generation: int, best_cost: float) -> None:
            self.calls.append((generation, best_cost))

    hooks = Recorder()
    res = solve_sequence(_uniform(rng, 30), params=FAST, callbacks=hooks)
    assert len(res.history) == res.generations + 1
    assert all(b <= a for a, b in itertools.pairwise(res.history))
    assert [g for g, _ in hooks.calls] == list(range(1, res.generations + 1))
    assert [c for _, c in hooks.calls] == list(res.history[1:])
    assert_allclose(res.history[-1], res.cost_s, rtol=1e-9)
    assert res.runtime_s > 0


def test_infinite_entries_avoided(rng: np.random.Generator) -> None:
    """Failed pairs are avoided when a finite order exists (GA and Held-Karp)."""
    for n, exact in ((10, 12), (40, 0)):
        cost = _uniform(rng, n)
        mask = rng.random((n, n)) < 0.5
        cost[mask] = np.inf
        path = rng.permutation(n)
        for a, b in itertools.pairwise(path):
            cost[a, b] = rng.uniform(0.5, 1.0)  # a finite path exists, through expensive arcs
        start = int(path[0])
        res = solve_sequence(cost, start=start, exact_max_n=exact, params=FAST)
        assert math.isfinite(res.cost_s) and res.feasible
        assert_allclose(res.cost_s, tour_cost(cost, res.order), rtol=1e-12)


def test_unavoidable_infinite_entry_gives_inf(rng: np.random.Generator) -> None:
    """When every order needs a failed pair the result's cost is inf, with no error."""
    cost = _uniform(rng, 20)
    cost[:, 7] = np.inf  # node 7 cannot be reached from anywhere
    res = solve_sequence(cost, params=FAST, exact_max_n=0)
    assert res.cost_s == math.inf and not res.feasible
    # Only one failed pair is used: the arc into node 7.
    arcs = [cost[a, b] for a, b in itertools.pairwise(res.order)]
    assert sum(math.isinf(x) for x in arcs) == 1


def test_matrix_validation_names_index_and_value() -> None:
    """Bad entries, shapes and starts raise SequencingError naming where and what."""
    cost = np.ones((5, 5))
    cost[3, 1] = -2.0
    with pytest.raises(SequencingError, match=r"cost_s\[3, 1\] is -2\.0") as info:
        solve_sequence(cost)
    assert info.value.field == "cost_s[3, 1]" and info.value.value == -2.0
    cost[3, 1] = np.nan
    with pytest.raises(SequencingError, match=r"cost_s\[3, 1\] is nan"):
        solve_sequence(cost)
    diag = np.ones((5, 5))
    np.fill_diagonal(diag, np.nan)
    assert solve_sequence(diag).cost_s == 4.0  # the diagonal is ignored
    with pytest.raises(SequencingError, match=r"shape \(2, 3\)"):
        solve_sequence(np.ones((2, 3)))
    with pytest.raises(SequencingError, match=r"\[0, 5\), got 5") as info:
        solve_sequence(np.ones((5, 5)), start=5)
    assert info.value.field == "start" and info.value.value == 5
    with pytest.raises(SequencingError, match="exact_max_n") as info:
        solve_sequence(np.ones((5, 5)), exact_max_n=17)
    assert info.value.field == "exact_max_n"


def test_tour_cost() -> None:
    """tour_cost sums the arcs (plus the return when closed) and checks the order."""
    cost = np.arange(16, dtype=float).reshape(4, 4)
    assert_allclose(tour_cost(cost, [0, 2, 1, 3]), 2.0 + 9.0 + 7.0)
    assert_allclose(tour_cost(cost, (0, 2, 1, 3), closed=True), 2.0 + 9.0 + 7.0 + 12.0)
    assert tour_cost(np.array([[3.0]]), [0], closed=True) == 0.0
    for bad in ([0, 1, 2], [0, 1, 2, 2], [0, 1, 2, 4], [0.0, 1.0, 2.0, 3.0]):
        with pytest.raises(SequencingError, match="order") as info:
            tour_cost(cost, bad)  # type: ignore[arg-type]
        assert info.value.field == "order"


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("population_size", 1),
        ("population_size", 2.5),
        ("generations", -1),
        ("tournament_size", 0),
        ("crossover_rate", 1.5),
        ("mutation_rate", float("nan")),
        ("elite_count", 12),
        ("local_search", 1),
        ("neighbours", 0),
        ("ils_iterations", -1),
        ("kick_length", 0),
        ("greedy_starts", 99),
        ("max_runtime_s", 0.0),
        ("no_improvement_generations", 0),
        ("seed", -1),
        ("seed", True),
        ("warm_search", "lkh"),
        ("warm_ils_iterations", -1),
        ("warm_ils_iterations", 2.0),
    ],
)
def test_params_validation_names_field_and_value(field: str, value: object) -> None:
    """Every invalid GA option raises SequencingError naming the field and the value."""
    with pytest.raises(SequencingError, match=field) as info:
        GAParams(**{field: value})  # type: ignore[arg-type]
    assert info.value.field == field
    assert info.value.value is value or (
        isinstance(value, float) and math.isnan(value) and math.isnan(info.value.value)
    )


def test_params_round_trip() -> None:
    """as_dict / from_dict round-trip; unknown keys raise naming the key."""
    params = GAParams(population_size=20, seed=3, max_runtime_s=None)
    assert GAParams.from_dict(params.as_dict()) == params
    assert GAParams.from_dict({}) == GAParams()
    with pytest.raises(SequencingError, match="popsize") as info:
        GAParams.from_dict({"popsize": 10})
    assert info.value.field == "popsize"


def test_result_validates() -> None:
    """SequenceResult rejects an unknown method, repeated nodes and a negative cost."""
    with pytest.raises(SequencingError, match="method"):
        SequenceResult(order=(0, 1), cost_s=1.0, method="magic", optimal=False)
    with pytest.raises(SequencingError, match="order"):
        SequenceResult(order=(0, 0), cost_s=1.0, method="trivial", optimal=True)
    with pytest.raises(SequencingError, match="cost_s"):
        SequenceResult(order=(0, 1), cost_s=-1.0, method="trivial", optimal=True)
    res = SequenceResult(order=(0, 1), cost_s=1.0, method="held-karp", optimal=True)
    assert "held-karp" in str(res) and "open path" in res.summary()


def test_stop_criteria() -> None:
    """MaxIterations, NoImprovement, MaxRuntime and FirstOf fire when they should."""
    crit = MaxIterations(3)
    assert [crit(1.0) for _ in range(5)] == [False, False, False, True, True]
    assert MaxIterations(0)(1.0)
    crit = NoImprovement(2)
    assert [crit(c) for c in (5.0, 4.0, 4.0, 3.0, 3.0, 3.0)] == [
        False,
        False,
        False,
        False,
        False,
        True,
    ]
    assert MaxRuntime(1e-9)(1.0) is False  # the clock starts at the first call
    timer = MaxRuntime(1e-6)
    timer(1.0)
    for _ in range(10_000):
        if timer(1.0):
            break
    else:
        pytest.fail("MaxRuntime never fired")
    first = FirstOf(MaxIterations(10), NoImprovement(1))
    assert [first(c) for c in (2.0, 2.0)] == [False, True]
    assert isinstance(first, StopCriterion)
    for make in (lambda: MaxIterations(-1), lambda: NoImprovement(1.5), lambda: MaxRuntime(-1)):
        with pytest.raises(SequencingError):
            make()
    with pytest.raises(SequencingError, match="at least one"):
        FirstOf()


def test_stop_criterion_drives_the_ga(rng: np.random.Generator) -> None:
    """An explicit stop replaces the params' criteria: MaxIterations(4) runs 4 generations."""
    res = solve_sequence(_uniform(rng, 30), params=FAST, stop=MaxIterations(4))
    assert res.generations == 4 and len(res.history) == 5
    res = solve_sequence(_uniform(rng, 30), params=GAParams(generations=2, ils_iterations=5))
    assert res.generations == 2
    res = solve_sequence(_uniform(rng, 30), params=FAST, stop=MaxIterations(0))
    assert res.generations == 0 and len(res.history) == 1
    assert_allclose(res.cost_s, res.history[0], rtol=1e-9)


def test_plain_ga_runs(rng: np.random.Generator) -> None:
    """Without local search (the classical GA) the result is a valid order of finite cost."""
    cost = _uniform(rng, 25)
    params = GAParams(local_search=False, population_size=20, generations=30)
    res = solve_sequence(cost, params=params)
    assert sorted(res.order) == list(range(25)) and res.generations == 30
    assert_allclose(res.cost_s, tour_cost(cost, res.order), rtol=1e-12)


def test_local_search_reaches_a_local_optimum(rng: np.random.Generator) -> None:
    """The compiled local search keeps a permutation, reports its exact length (1e-9) and, with
    complete candidate lists, leaves no improving segment exchange (brute-force check)."""
    from planner.sequencing.sequencer import _NO_GID, _NO_PREC, _kernels, _neighbour_lists

    kernels = _kernels()
    for trial in range(60):
        n = int(rng.integers(3, 16))
        cost = _uniform(rng, n) if trial % 2 else _robot_like(rng, n)
        np.fill_diagonal(cost, 0.0)
        ranked = cost.copy()
        np.fill_diagonal(ranked, np.inf)
        neigh = _neighbour_lists(ranked, n - 1)
        tour = rng.permutation(n).astype(np.int64)
        before = tour_cost(cost, tour, closed=True)
        after = kernels.local_search(cost, neigh, tour, 1e-12, _NO_PREC, _NO_GID)
        assert sorted(tour.tolist()) == list(range(n))
        assert_allclose(after, tour_cost(cost, tour, closed=True), rtol=1e-9)
        assert after <= before + 1e-12
        for i, j, k in itertools.combinations(range(1, n + 1), 3):
            moved = np.concatenate([tour[:i], tour[j:k], tour[i:j], tour[k:]])
            assert tour_cost(cost, moved, closed=True) >= after - 1e-9


@pytest.mark.parametrize("warm_search", ["ils", "ga"])
@pytest.mark.parametrize("closed", [False, True])
def test_warm_start_never_worse_and_deterministic(
    rng: np.random.Generator, warm_search: str, closed: bool
) -> None:
    """A warm start (either search) returns an order no longer than the warm one, from the
    start node, the same for the same seed; its history is non-increasing."""
    n = 60
    cost = _robot_like(rng, n)
    params = GAParams(**{**FAST.as_dict(), "warm_search": warm_search})
    cold = solve_sequence(cost, start=3, closed=closed, params=params)
    changed = cost * rng.uniform(0.97, 1.03, size=cost.shape)  # the next round's matrix
    warm = rng.permutation(n).tolist()  # a poor warm order, rotated by the solver
    a = solve_sequence(changed, start=3, closed=closed, params=params, initial=warm)
    b = solve_sequence(changed, start=3, closed=closed, params=params, initial=warm)
    assert a.order == b.order and a.history == b.history
    assert a.order[0] == 3 and sorted(a.order) == list(range(n))
    assert all(y <= x for x, y in itertools.pairwise(a.history))
    assert len(a.history) == a.generations + 1
    for start_order in (warm, cold.order):
        res = solve_sequence(changed, start=3, closed=closed, params=params, initial=start_order)
        assert res.cost_s <= tour_cost(changed, start_order, closed=closed) + 1e-12
        assert_allclose(res.cost_s, tour_cost(changed, res.order, closed=closed), rtol=1e-12)


def test_warm_ils_matches_the_ga_on_a_changed_matrix(rng: np.random.Generator) -> None:
    """Warm-started from the last optimum on a slightly changed matrix, the iterated local
    search finds an order as short as a cold GA's (within 0.5 %), in fewer kicks."""
    n = 80
    cost = _robot_like(rng, n)
    first = solve_sequence(cost, closed=True, params=FAST)
    changed = cost * rng.uniform(0.95, 1.05, size=cost.shape)
    cold = solve_sequence(changed, closed=True, params=FAST)
    warm = solve_sequence(changed, closed=True, params=FAST, initial=first.order)
    assert warm.cost_s <= cold.cost_s * 1.005
    offspring = FAST.population_size - FAST.elite_count
    cold_kicks = (FAST.population_size + offspring * cold.generations) * FAST.ils_iterations
    assert warm.generations * FAST.ils_iterations < cold_kicks


def test_warm_search_without_local_search_is_the_ga(rng: np.random.Generator) -> None:
    """Without the local search, a warm start joins the plain GA's population either way."""
    cost = _uniform(rng, 30)
    plain = GAParams(local_search=False, generations=20, population_size=10)
    warm = list(range(30))
    a = solve_sequence(cost, params=plain, initial=warm)
    b = solve_sequence(
        cost, params=GAParams(**{**plain.as_dict(), "warm_search": "ga"}), initial=warm
    )
    assert a.order == b.order and a.history == b.history


def test_warm_ils_iterations_replace_ils_iterations_when_warm(rng: np.random.Generator) -> None:
    """A warm-started solve runs ``warm_ils_iterations`` kicks per individual, whatever the
    cold ``ils_iterations``; a cold solve ignores it."""
    cost = _robot_like(rng, 40)
    warm = rng.permutation(40).tolist()
    base = FAST.as_dict()
    no_kicks = GAParams(**{**base, "ils_iterations": 0, "warm_ils_iterations": 0})
    warm_zero = GAParams(**{**base, "ils_iterations": 50, "warm_ils_iterations": 0})
    a = solve_sequence(cost, params=no_kicks, initial=warm)
    b = solve_sequence(cost, params=warm_zero, initial=warm)
    assert a.order == b.order and a.history == b.history
    cold_a = solve_sequence(cost, params=GAParams(**{**base, "ils_iterations": 50}))
    cold_b = solve_sequence(cost, params=warm_zero)
    assert cold_a.order == cold_b.order and cold_a.history == cold_b.history


def test_neighbour_lists_equal_a_stable_sort(rng: np.random.Generator) -> None:
    """The partial selection of the candidate lists gives a stable sort's first entries, ties
    across the selection's edge included."""
    from planner.sequencing.sequencer import _neighbour_lists

    for trial in range(100):
        n = int(rng.integers(3, 50))
        k = int(rng.integers(1, n))
        ranked = rng.integers(0, 3 if trial % 2 else 1000, size=(n, n)).astype(float)
        np.fill_diagonal(ranked, np.inf)
        got = _neighbour_lists(ranked, k)
        assert np.array_equal(got[0], np.argsort(ranked, axis=1, kind="stable")[:, :k])
        assert np.array_equal(got[1], np.argsort(ranked.T, axis=1, kind="stable")[:, :k])
