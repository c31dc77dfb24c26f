"""The generalized TSP: configurations chosen with the order (planner.sequencing.gtsp)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planner.exceptions import PlannerError
from planner.sequencing.gtsp import (
    GTSPParams,
    cluster_matrix,
    exhaustive_gtsp,
    select_configurations,
    solve_gtsp,
)


def _instance(seed: int, m: int, kmax: int) -> tuple[np.ndarray, np.ndarray]:
    """Clusters of 1..kmax candidates scattered around m centres; asymmetric costs."""
    rng = np.random.default_rng(seed)
    k = rng.integers(1, kmax + 1, size=m)
    cl = np.repeat(np.arange(m), k)
    pts = np.repeat(rng.random((m, 3)), k, axis=0) + 0.3 * rng.random((len(cl), 3))
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1) * (
        1 + 0.3 * rng.random((len(cl),) * 2)
    )
    return cost, cl


def _brute(cost: np.ndarray, cl: np.ndarray, closed: bool) -> float:
    """Every cluster order and every choice of candidates."""
    m = int(cl.max()) + 1
    groups = [np.flatnonzero(cl == c) for c in range(m)]
    best = math.inf
    for perm in itertools.permutations(range(1, m)):
        order = (0, *perm)
        for pick in itertools.product(*(groups[c] for c in order)):
            t = sum(cost[a, b] for a, b in itertools.pairwise(pick))
            if closed:
                t += cost[pick[-1], pick[0]]
            best = min(best, t)
    return best


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_heuristic_equals_exhaustive_on_tiny_instances(seed: int, closed: bool) -> None:
    # 3-4 points x 2-3 configurations: the alternating search (exhaustive off) finds the optimum
    # that brute force over orders and choices finds.
    m = 3 + seed % 2
    cost, cl = _instance(seed, m, 3)
    ref = _brute(cost, cl, closed)
    _, ex = exhaustive_gtsp(cost, cl, 0, closed)
    assert ex == pytest.approx(ref, rel=1e-12)
    r = solve_gtsp(cost, cl, start_cluster=0, closed=closed, gtsp=GTSPParams(exhaustive=False))
    assert r.cost_s == pytest.approx(ref, rel=1e-9)
    assert sorted(cl[list(r.order)].tolist()) == list(range(m))  # one node per cluster
    assert cl[r.order[0]] == 0
    r2 = solve_gtsp(cost, cl, start_cluster=0, closed=closed)
    assert r2.method == "gtsp-exhaustive" and r2.optimal
    assert r2.cost_s == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("closed", [False, True])
def test_configuration_dp_is_exact(closed: bool) -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        m = int(rng.integers(2, 6))
        k = rng.integers(1, 4, size=m)
        cl = np.repeat(np.arange(m), k)
        cost = rng.random((len(cl), len(cl)))
        groups = [np.flatnonzero(cl == c) for c in range(m)]
        order = [0, *rng.permutation(np.arange(1, m)).tolist()]
        nodes, c = select_configurations(cost, groups, order, closed)
        best = math.inf
        for pick in itertools.product(*(groups[o] for o in order)):
            t = sum(cost[a, b] for a, b in itertools.pairwise(pick))
            best = min(best, t + (cost[pick[-1], pick[0]] if closed else 0.0))
        assert c == pytest.approx(best, abs=1e-12)
        got = sum(cost[a, b] for a, b in itertools.pairwise(nodes))
        got += cost[nodes[-1], nodes[0]] if closed else 0.0
        assert got == pytest.approx(c, abs=1e-12)
        assert [int(cl[v]) for v in nodes] == order


def test_larger_instances_beat_the_cluster_bound_order_and_are_deterministic() -> None:
    cost, cl = _instance(11, 30, 6)
    a = solve_gtsp(cost, cl, start_cluster=0, closed=True)
    b = solve_gtsp(cost, cl, start_cluster=0, closed=True)
    assert a.order == b.order and a.cost_s == b.cost_s
    assert sorted(cl[list(a.order)].tolist()) == list(range(30))
    # Never worse than the configurations picked by the DP for a random cluster order.
    groups = [np.flatnonzero(cl == c) for c in range(30)]
    rng = np.random.default_rng(0)
    for _ in range(5):
        order = [0, *rng.permutation(np.arange(1, 30)).tolist()]
        assert a.cost_s <= select_configurations(cost, groups, order, True)[1] + 1e-12
    lower = cluster_matrix(cost, groups)
    assert lower[0, 1] == cost[np.ix_(groups[0], groups[1])].min()
    assert lower[3, 2] == cost[np.ix_(groups[3], groups[2])].min()


def test_start_nodes_and_bad_input() -> None:
    cost, cl = _instance(2, 5, 3)
    first = np.flatnonzero(cl == 2)[:1]
    r = solve_gtsp(cost, cl, start_cluster=2, closed=False, start_nodes=first)
    assert r.order[0] == int(first[0])
    with pytest.raises(PlannerError, match="start_cluster"):
        solve_gtsp(cost, cl, start_cluster=9, closed=False)


# ---- a cost read by blocks (planner.matrix.sparse.SparseCost) -------------------------------


def _block_instance(
    seed: int, m: int, kmax: int, barred: int = -1
) -> tuple[object, np.ndarray, np.ndarray]:
    """A :class:`~planner.matrix.sparse.SparseCost` over random configurations with a few
    stored cells, its dense equivalent and the clusters."""
    from planner.matrix.sparse import ClusterMask, SparseCost

    rng = np.random.default_rng(seed)
    cl = np.repeat(np.arange(m), rng.integers(1, kmax + 1, size=m))
    n = len(cl)
    q = rng.uniform(-2.0, 2.0, (n, 3))
    lo, hi = -rng.uniform(0.5, 2.0, 3), rng.uniform(0.5, 2.0, 3)
    keys = np.unique(rng.integers(0, n * n, size=3 * n))
    keys = keys[cl[keys // n] != cl[keys % n]]
    cost = SparseCost(
        q, lo, hi, ClusterMask(cl, barred), keys, rng.uniform(0.1, 3.0, keys.size), 1.2
    )
    dense = np.array([cost.row(i) for i in range(n)])
    return cost, dense, cl


def test_block_cost_reads_as_its_dense_matrix() -> None:
    """Cells, blocks, rows and columns of a block cost are one matrix; the cluster matrix is the
    dense one's."""
    cost, dense, cl = _block_instance(0, 7, 5)
    n = len(cl)
    idx = np.arange(n)
    assert np.array_equal(cost[np.ix_(idx, idx)], dense)  # type: ignore[index]
    assert np.array_equal(np.array([cost.col(j) for j in idx]).T, dense)  # type: ignore[attr-defined]
    groups = [np.flatnonzero(cl == c) for c in range(7)]
    assert np.allclose(cluster_matrix(cost, groups), cluster_matrix(dense, groups), rtol=1e-12)  # type: ignore[arg-type]


@pytest.mark.parametrize("closed", [False, True])
def test_configuration_dp_on_blocks_equals_the_dense_dp(closed: bool) -> None:
    """The layered DP read by blocks chooses what the dense DP chooses, at the same time."""
    cost, dense, cl = _block_instance(1, 9, 6)
    groups = [np.flatnonzero(cl == c) for c in range(9)]
    rng = np.random.default_rng(2)
    for _ in range(5):
        order = [0, *rng.permutation(np.arange(1, 9)).tolist()]
        nodes_b, c_b = select_configurations(cost, groups, order, closed)  # type: ignore[arg-type]
        nodes_d, c_d = select_configurations(dense, groups, order, closed)
        assert c_b == pytest.approx(c_d, rel=1e-12)
        assert nodes_b.tolist() == nodes_d.tolist()


@pytest.mark.parametrize("closed", [False, True])
def test_gtsp_on_blocks_is_exact_on_tiny_and_deterministic(closed: bool) -> None:
    """On a block cost: the exhaustive search equals the dense one; the alternating search is
    deterministic, its cost is its order's, and it is within 2 % of the dense search."""
    barred = -1 if closed else 0
    cost, dense, cl = _block_instance(3, 6, 4, barred)
    a = solve_gtsp(cost, cl, start_cluster=0, closed=closed)  # type: ignore[arg-type]
    b = solve_gtsp(dense, cl, start_cluster=0, closed=closed)
    assert a.method == b.method == "gtsp-exhaustive"
    assert a.cost_s == pytest.approx(b.cost_s, rel=1e-12)
    cost, dense, cl = _block_instance(4, 40, 6, barred)
    runs = [solve_gtsp(cost, cl, start_cluster=0, closed=closed) for _ in range(2)]  # type: ignore[arg-type]
    ref = solve_gtsp(dense, cl, start_cluster=0, closed=closed)
    assert runs[0].order == runs[1].order and runs[0].method == "gtsp-alternating"
    order = np.array(runs[0].order)
    legs = dense[order[:-1], order[1:]].sum() + (dense[order[-1], order[0]] if closed else 0.0)
    assert runs[0].cost_s == pytest.approx(legs, rel=1e-12)
    assert sorted(cl[order].tolist()) == list(range(40))
    assert runs[0].cost_s <= 1.02 * ref.cost_s
