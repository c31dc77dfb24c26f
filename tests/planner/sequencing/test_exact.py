"""Tests of the exact sequencers: Held-Karp against brute force, limits and matrix checks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.exceptions import SequencingError
from planner.sequencing.exact import (
    BRUTE_FORCE_MAX_N,
    HELD_KARP_MAX_N,
    brute_force,
    check_cost_matrix,
    held_karp,
    order_cost,
    penalized_matrix,
)


def _random_matrix(rng: np.random.Generator, n: int) -> np.ndarray:
    """An asymmetric matrix of U(0.1, 2) s entries with a NaN diagonal (which must be ignored)."""
    cost = rng.uniform(0.1, 2.0, size=(n, n))
    np.fill_diagonal(cost, np.nan)
    return cost


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7, 8])
def test_held_karp_equals_brute_force(rng: np.random.Generator, n: int, closed: bool) -> None:
    """Held-Karp's cost equals the brute-force optimum (1e-12 relative) for every start node."""
    for _ in range(3):
        cost = _random_matrix(rng, n)
        for start in range(n):
            order, total = held_karp(cost, start=start, closed=closed)
            bf_order, bf_total = brute_force(cost, start=start, closed=closed)
            assert order[0] == start and bf_order[0] == start
            assert sorted(order) == list(range(n))
            assert_allclose(total, bf_total, rtol=1e-12)
            assert_allclose(total, order_cost(check_cost_matrix(cost), order, closed=closed))


def test_brute_force_is_exhaustive(rng: np.random.Generator) -> None:
    """brute_force's cost is the minimum over every permutation, enumerated independently."""
    cost = _random_matrix(rng, 6)
    np.fill_diagonal(cost, 0.0)
    for closed in (False, True):
        best = math.inf
        for perm in itertools.permutations(range(1, 6)):
            order = (0, *perm)
            total = sum(cost[a, b] for a, b in itertools.pairwise(order))
            if closed:
                total += cost[order[-1], 0]
            best = min(best, total)
        assert_allclose(brute_force(cost, closed=closed)[1], best, rtol=1e-12)


def test_held_karp_largest_size_is_fast(rng: np.random.Generator) -> None:
    """At n = 16 Held-Karp returns a valid order whose cost agrees with its own order."""
    cost = _random_matrix(rng, HELD_KARP_MAX_N)
    order, total = held_karp(cost, start=5, closed=True)
    assert order[0] == 5 and sorted(order) == list(range(HELD_KARP_MAX_N))
    assert_allclose(total, order_cost(check_cost_matrix(cost), order, closed=True), rtol=1e-12)


def test_size_limits_raise() -> None:
    """Above their limits both exact methods raise SequencingError naming the limit."""
    with pytest.raises(SequencingError, match=f"n <= {HELD_KARP_MAX_N}"):
        held_karp(np.ones((HELD_KARP_MAX_N + 1, HELD_KARP_MAX_N + 1)))
    with pytest.raises(SequencingError, match=f"n <= {BRUTE_FORCE_MAX_N}"):
        brute_force(np.ones((BRUTE_FORCE_MAX_N + 1, BRUTE_FORCE_MAX_N + 1)))


def test_infinite_entries_are_avoided(rng: np.random.Generator) -> None:
    """A failed pair is not used when a finite order exists; if none exists the cost is inf."""
    cost = _random_matrix(rng, 6)
    np.fill_diagonal(cost, 0.0)
    cheap = np.full((6, 6), np.inf)
    np.fill_diagonal(cheap, 0.0)
    for a, b in itertools.pairwise((0, 3, 1, 5, 2, 4)):
        cheap[a, b] = 10.0  # the only finite path: expensive, but it is the only feasible one
    order, total = held_karp(cheap)
    assert order == (0, 3, 1, 5, 2, 4)
    assert_allclose(total, 50.0)
    # No finite closed tour (no arc back to 0): the best order needs one failed pair.
    order, total = held_karp(cheap, closed=True)
    assert order == (0, 3, 1, 5, 2, 4) and total == math.inf
    assert brute_force(cheap, closed=True)[1] == math.inf


def test_penalty_exceeds_any_finite_tour(rng: np.random.Generator) -> None:
    """The penalty of an infinite entry exceeds n times the largest finite entry."""
    cost = _random_matrix(rng, 5)
    np.fill_diagonal(cost, 0.0)
    cost[1, 2] = np.inf
    work = penalized_matrix(cost)
    assert np.isfinite(work).all()
    assert work[1, 2] > 5 * np.nanmax(np.where(np.isinf(cost), np.nan, cost))


@pytest.mark.parametrize(
    ("bad", "where"),
    [(np.nan, "cost_s[1, 2]"), (-0.5, "cost_s[1, 2]"), (-np.inf, "cost_s[1, 2]")],
)
def test_bad_entries_name_index_and_value(bad: float, where: str) -> None:
    """NaN, negative and -inf entries off the diagonal raise, naming (i, j) and the value."""
    cost = np.ones((4, 4))
    cost[1, 2] = bad
    with pytest.raises(SequencingError) as info:
        held_karp(cost)
    assert where in str(info.value) and repr(bad) in str(info.value)
    assert info.value.field == where and info.value.index == 1
    assert info.value.value is not None and (
        math.isnan(info.value.value) if math.isnan(bad) else info.value.value == bad
    )


@pytest.mark.parametrize(
    "matrix", [np.ones(3), np.ones((2, 3)), np.ones((0, 0)), [[1.0, 2.0], [3.0]], "abc"]
)
def test_bad_shapes_raise(matrix: object) -> None:
    """Non-square, empty, ragged and non-numeric inputs raise SequencingError."""
    with pytest.raises(SequencingError, match="cost_s"):
        check_cost_matrix(matrix)  # type: ignore[arg-type]


@pytest.mark.parametrize("start", [-1, 4, 1.0, True, "0"])
def test_bad_start_raises(start: object) -> None:
    """A start that is not an integer node index raises, naming the field and value."""
    with pytest.raises(SequencingError, match="start") as info:
        held_karp(np.ones((4, 4)), start=start)  # type: ignore[arg-type]
    assert info.value.field == "start"
