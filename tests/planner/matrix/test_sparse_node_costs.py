"""The process moves' node costs on a sparse cost (:class:`NodeCostAdded`): every cell is the
dense ``cost + retract_i + approach_j``, the cluster matrix a lower bound of the cells between
two clusters, and the GTSP on it finds what it finds on the dense sum."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal

from planner.matrix.sparse import ClusterMask, NodeCostAdded, SparseCost
from planner.sequencing.gtsp import solve_gtsp


def _instance(barred: int) -> tuple[SparseCost, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    cl = np.repeat(np.arange(7), rng.integers(1, 5, size=7))
    n = len(cl)
    q = rng.uniform(-2.0, 2.0, (n, 3))
    lo, hi = np.array([-1.0, -2.0, -0.5]), np.array([1.5, 2.0, 0.7])
    keys = np.sort(rng.choice(n * n, size=n, replace=False)).astype(np.int64)
    vals = rng.uniform(0.5, 3.0, size=n)
    cost = SparseCost(q, lo, hi, ClusterMask(cl, barred), keys, vals, 1.2)
    return cost, rng.uniform(0.0, 0.3, n), rng.uniform(0.0, 0.3, n), cl


def test_cells_are_the_dense_sum() -> None:
    for barred in (-1, 2):
        cost, out_s, in_s, cl = _instance(barred)
        n = len(cl)
        idx = np.arange(n)
        dense = cost[np.ix_(idx, idx)] + out_s[:, None] + in_s[None, :]
        added = NodeCostAdded(cost, out_s, in_s)
        assert_array_equal(added[np.ix_(idx, idx)], dense)
        assert_array_equal(added.block(idx[:4], idx[2:]), dense[np.ix_(idx[:4], idx[2:])])
        assert added[1, 3] == dense[1, 3]
        assert_array_equal(added[idx, idx[::-1]], dense[idx, idx[::-1]])
        cm = added.cluster_matrix()
        for a in range(7):
            for b in range(7):
                cells = dense[np.ix_(cl == a, cl == b)]
                if a == b:
                    assert cm[a, b] == 0.0
                else:  # a lower bound of every cell between the two clusters
                    assert cm[a, b] <= cells.min() + 1e-12


def test_gtsp_on_it_equals_the_dense_sum() -> None:
    cost, out_s, in_s, cl = _instance(-1)
    idx = np.arange(len(cl))
    dense = cost[np.ix_(idx, idx)] + out_s[:, None] + in_s[None, :]
    sparse = solve_gtsp(NodeCostAdded(cost, out_s, in_s), cl, start_cluster=0, closed=True)  # type: ignore[arg-type]
    ref = solve_gtsp(dense, cl, start_cluster=0, closed=True)
    assert_allclose(sparse.cost_s, ref.cost_s, rtol=1e-12)  # 7 clusters: exhaustive, exact
