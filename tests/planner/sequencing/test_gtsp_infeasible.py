"""A GTSP whose every schedule needs a failed pair: an order of distinct nodes, cost ``inf``
(the plan then reports the failed pairs), from the exhaustive search and the alternation alike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.sequencing.gtsp import exhaustive_gtsp, solve_gtsp


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize(("m", "k"), [(3, 2), (5, 3), (14, 2)])
def test_no_feasible_schedule_gives_distinct_nodes_at_inf(m: int, k: int, closed: bool) -> None:
    clusters = np.repeat(np.arange(m), k)
    cost = np.full((m * k, m * k), math.inf)
    np.fill_diagonal(cost, 0.0)
    result = solve_gtsp(cost, clusters, start_cluster=0, closed=closed)
    assert result.cost_s == math.inf
    order = np.asarray(result.order)
    assert len(order) == m and len(set(order.tolist())) == m
    assert sorted(clusters[order].tolist()) == list(range(m))  # one node of every cluster
    if m <= 5:
        nodes, best = exhaustive_gtsp(cost, clusters, 0, closed)
        assert best == math.inf and sorted(clusters[nodes].tolist()) == list(range(m))


def test_one_feasible_schedule_is_found() -> None:
    """Only 0 -> 3 -> 5 (clusters 0, 1, 2) is finite: the search finds exactly it."""
    clusters = np.array([0, 0, 1, 1, 2, 2])
    cost = np.full((6, 6), math.inf)
    np.fill_diagonal(cost, 0.0)
    cost[0, 3] = 0.4
    cost[3, 5] = 0.6
    result = solve_gtsp(cost, clusters, start_cluster=0, closed=False)
    assert list(result.order) == [0, 3, 5]
    assert result.cost_s == pytest.approx(1.0, abs=1e-12)
