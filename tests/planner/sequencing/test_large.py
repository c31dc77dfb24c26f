"""Tests of the large-instance search (``GAParams.large_n``): the iterated local search on one
order, its compact moves, its compiled neighbour lists and the ``min_gain`` stop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.exceptions import SequencingError
from planner.sequencing.constraints import OrderConstraints
from planner.sequencing.sequencer import (
    GAParams,
    _kernels,
    _neighbour_lists,
    solve_sequence,
    tour_cost,
)
from planner.sequencing.stop import FirstOf, MaxIterations, MinGain, stopped_by

# The large path forced at test sizes, a short budget.
LARGE = GAParams(large_n=40, ils_iterations=20, warm_ils_iterations=10)

_NO_PREC = np.zeros((0, 0), dtype=np.int64)
_NO_GID = np.zeros(0, dtype=np.int64)


def _robot_like(n: int, seed: int) -> np.ndarray:
    """Times of a robot-like task: sqrt of distance plus a gravity-like asymmetric term, s."""
    pts = np.random.default_rng(seed).uniform(0.0, 1.0, size=(n, 3))
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    return 0.3 + 0.5 * np.sqrt(d) + 0.1 * np.maximum(0.0, pts[None, :, 2] - pts[:, None, 2])


def test_the_defaults_keep_plans_up_to_1000_holes_on_the_ga() -> None:
    """``large_n`` 2000: smaller instances run the GA as before; larger ones the ILS."""
    p = GAParams()
    assert p.large_n == 2000 and not p.is_large(1999) and p.is_large(2000)
    assert not dataclasses.replace(p, large_n=None).is_large(10**6)
    assert not dataclasses.replace(p, local_search=False).is_large(10**6)  # the classical GA
    assert solve_sequence(_robot_like(30, 1), params=GAParams(generations=3)).method == (
        "memetic-ga"
    )


@pytest.mark.parametrize("closed", [False, True])
def test_the_large_search_returns_a_valid_deterministic_order(closed: bool) -> None:
    cost = _robot_like(120, 2)
    a = solve_sequence(cost, start=7, closed=closed, params=LARGE)
    b = solve_sequence(cost, start=7, closed=closed, params=LARGE)
    assert a.method == "ils" and not a.optimal and a.generations >= 1
    assert a.order[0] == 7 and sorted(a.order) == list(range(120))
    assert a.order == b.order and a.cost_s == b.cost_s  # same matrix and seed, same order
    assert a.cost_s == pytest.approx(tour_cost(cost, a.order, closed=closed), rel=1e-12)
    assert list(a.history) == sorted(a.history, reverse=True)  # never longer
    assert a.stopped_by in ("generations", "no_improvement_generations", "min_gain")


def test_the_large_search_is_close_to_the_ga() -> None:
    """On a robot-like 150-node matrix the ILS ends within 1 % of the GA."""
    cost = _robot_like(150, 3)
    ga = solve_sequence(cost, closed=True, params=GAParams(generations=30))
    ils = solve_sequence(cost, closed=True, params=dataclasses.replace(LARGE, large_n=100))
    assert ils.method == "ils" and ils.cost_s <= 1.01 * ga.cost_s


def test_a_warm_start_is_never_worse_and_a_settled_one_stops_at_once() -> None:
    cost = _robot_like(100, 4)
    first = solve_sequence(cost, closed=True, params=LARGE)
    changed = cost.copy()
    changed[first.order[10], first.order[11]] *= 1.5  # one leg of the order got longer
    warm_order = first.order
    warm = solve_sequence(changed, closed=True, params=LARGE, initial=warm_order)
    assert warm.cost_s <= tour_cost(changed, warm_order, closed=True) + 1e-12
    again = solve_sequence(changed, closed=True, params=LARGE, initial=warm.order)
    assert again.cost_s <= warm.cost_s + 1e-12
    # min_gain 0.5: the first generation gains less than half the cost, so it stops there
    quick = solve_sequence(
        changed,
        closed=True,
        params=dataclasses.replace(LARGE, min_gain=0.5),
        initial=warm.order,
    )
    assert quick.generations == 1 and quick.stopped_by == "min_gain"


def test_the_large_search_keeps_order_constraints() -> None:
    n = 80
    cost = _robot_like(n, 5)
    cons = OrderConstraints(n, before=((5, 3), (3, 40), (60, 2)), groups=((10, 11, 12),))
    res = solve_sequence(cost, start=0, closed=False, params=LARGE, constraints=cons)
    assert res.method == "ils" and cons.is_feasible(np.array(res.order))
    warm = solve_sequence(
        cost, start=0, closed=False, params=LARGE, constraints=cons, initial=res.order
    )
    assert cons.is_feasible(np.array(warm.order)) and warm.cost_s <= res.cost_s + 1e-12


def test_the_compiled_neighbour_lists_equal_the_numpy_selection() -> None:
    """Same lists, ties by index included (coarse values make many ties)."""
    kern = _kernels()
    rng = np.random.default_rng(6)
    for n, count in ((40, 10), (200, 10), (12, 11), (30, 3)):
        cost = np.round(rng.uniform(0.0, 1.0, size=(n, n)) * 10.0) / 10.0
        ranked = cost.copy()
        np.fill_diagonal(ranked, np.inf)
        assert np.array_equal(kern.neighbour_lists(cost, count), _neighbour_lists(ranked, count))


def test_compact_moves_reach_a_true_local_optimum() -> None:
    """The compact local search (shortest rewrite of each move, prefix sums refreshed by
    region) ends where the plain local search finds nothing more, from any rotation."""
    kern = _kernels()
    rng = np.random.default_rng(7)
    empty = np.zeros((0, 4), dtype=np.int64)
    for _ in range(30):
        n = int(rng.integers(8, 250))
        cost = _robot_like(n, int(rng.integers(1000))) + 0.2 * rng.uniform(size=(n, n))
        np.fill_diagonal(cost, 0.0)
        neigh = kern.neighbour_lists(cost, min(10, n - 1))
        t = rng.permutation(n)
        kern.rotate(t, 0, np.empty(n, dtype=np.int64))
        length = kern.improve(cost, neigh, t, 0, 1e-12, empty, _NO_PREC, _NO_GID, True)
        assert sorted(t.tolist()) == list(range(n)) and t[0] == 0
        assert length == pytest.approx(kern.tour_length(cost, t), abs=1e-9)
        for shift in (0, n // 3):
            t2 = np.roll(t, -shift).copy()
            assert kern.local_search(cost, neigh, t2, 1e-12, _NO_PREC, _NO_GID) >= length - 1e-9


def test_min_gain_fires_on_a_small_gain() -> None:
    crit = MinGain(0.01)
    assert not crit(100.0)  # the first call records
    assert not crit(98.0)  # 2 % gained
    assert crit(97.5)  # 0.5 % < 1 %
    zero = MinGain(0.0)
    assert not zero(10.0) and not zero(9.0) and zero(9.0)  # no gain at all
    both = FirstOf(MaxIterations(10), MinGain(0.5))
    both(10.0)
    assert both(9.0) and stopped_by(both) == "min_gain"


@pytest.mark.parametrize("value", [-0.1, 1.0, True, "x"])
def test_a_bad_min_gain_names_the_field(value: object) -> None:
    with pytest.raises(SequencingError) as err:
        GAParams(min_gain=value)  # type: ignore[arg-type]
    assert err.value.field == "min_gain"
    with pytest.raises(SequencingError):
        MinGain(value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [2, 0, 1.5, True])
def test_a_bad_large_n_names_the_field(value: object) -> None:
    with pytest.raises(SequencingError) as err:
        GAParams(large_n=value)  # type: ignore[arg-type]
    assert err.value.field == "large_n"
