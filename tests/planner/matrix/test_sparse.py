"""The sparse candidate graph (planner.matrix.sparse): the same values as the dense matrices,
never an (n, n) array, and plans above the old node cap."""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import planner.matrix.fill
from planner.check import prelude
from planner.examples import oriented_panel_task
from planner.matrix.fill import lexicographic_ranks
from planner.matrix.lazy import LazyMatrix, MatrixParams
from planner.matrix.sparse import (
    ClusterMask,
    PairTable,
    SparseCost,
    clustered_full_computations,
    nearest_by_bound,
)
from planner.nodes import MAX_CANDIDATE_NODES, resolve_nodes
from planner.sequencing.gtsp import cluster_matrix
from planner.task import Task

PLAN = importlib.import_module("planner.plan")  # the module (planner.plan is the function)

CHEAP = {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}


def _oriented(n: int, step: float, closed: bool = True) -> dict[str, Any]:
    doc = oriented_panel_task(n, 0)
    doc["options"]["ik"] = {"spin_step_deg": step}
    doc["options"]["transfer"] = dict(CHEAP)
    doc["return_to_start"] = closed
    return doc


def _lazy_pair(closed: bool) -> tuple[LazyMatrix, LazyMatrix, Any]:
    """The dense and the sparse lazy matrix of one small oriented task, estimated."""
    task, robot, start_q, given = prelude(Task.from_dict(_oriented(5, 90.0, closed)), None)
    nodes = resolve_nodes(task, robot, start_q, given)
    assert nodes.clusters is not None
    needed = PLAN._needed(task, nodes)
    barred = -1 if closed else nodes.cluster_of(nodes.start)
    params = MatrixParams(mode="lazy")
    dense = LazyMatrix(robot, nodes.q, task.options.transfer, params, needed, True)
    sparse = LazyMatrix(robot, nodes.q, task.options.transfer, params,
                        ClusterMask(nodes.clusters, barred), True, sparse=True)  # fmt: skip
    dense.estimate()
    sparse.estimate()
    return dense, sparse, needed


@pytest.fixture(scope="module", params=[True, False], ids=["closed", "open"])
def lazy_pair(request: pytest.FixtureRequest) -> tuple[LazyMatrix, LazyMatrix, Any]:
    return _lazy_pair(request.param)


def _all(cost: SparseCost) -> np.ndarray:
    idx = np.arange(cost.shape[0])
    return np.asarray(cost[np.ix_(idx, idx)])


def test_cluster_mask_is_the_needed_matrix(lazy_pair: tuple[LazyMatrix, LazyMatrix, Any]) -> None:
    """The rule gives the dense needed pairs, by cell, by block, by row and by column."""
    _, sparse, needed = lazy_pair
    mask = sparse.needed
    assert isinstance(mask, ClusterMask)
    idx = np.arange(len(needed))
    assert_array_equal(mask[np.ix_(idx, idx)], needed)
    for v in (0, 7, len(needed) - 1):
        assert_array_equal(mask.row(v), needed[v])
        assert_array_equal(mask.col(v), needed[:, v])


def test_sparse_cost_equals_the_dense_estimates(
    lazy_pair: tuple[LazyMatrix, LazyMatrix, Any],
) -> None:
    """Every cell, block, row and column of the sparse cost is the dense lazy matrix's
    (estimates, far estimates, inf where unusable, 0 on the diagonal), and so is what it
    confirms next."""
    dense, sparse, _ = lazy_pair
    ref = dense.cost_matrix()
    cost = sparse.cost_matrix()
    assert isinstance(cost, SparseCost) and isinstance(ref, np.ndarray)
    assert sparse.pairs_estimated == dense.pairs_estimated
    assert cost.n_stored < ref.size / 4
    assert_allclose(_all(cost), ref, rtol=1e-12, atol=0)
    rows = np.array([3, 0, 11])
    cols = np.array([40, 2, 5, 17])
    assert_allclose(cost[np.ix_(rows, cols)], ref[np.ix_(rows, cols)], rtol=1e-12)
    assert_allclose(cost[rows, cols[:3]], ref[rows, cols[:3]], rtol=1e-12)
    assert cost[3, 40] == pytest.approx(ref[3, 40], rel=1e-12)
    groups = [
        np.flatnonzero(_clusters(sparse) == c) for c in range(int(_clusters(sparse).max()) + 1)
    ]
    assert_allclose(cost.cluster_matrix(), cluster_matrix(ref, groups), rtol=1e-12)
    for v in (1, 30):
        assert_allclose(cost.row(v), ref[v], rtol=1e-12)
        assert_allclose(cost.col(v), ref[:, v], rtol=1e-12)
    cl = _clusters(sparse)
    order = [int(np.flatnonzero(cl == c)[-1]) for c in range(int(cl.max()) + 1)]
    assert sparse.next_pairs(order, True) == dense.next_pairs(order, True)
    allowed = np.zeros(dense.n, dtype=bool)
    allowed[order] = True
    assert sparse.next_pairs(order, True, allowed=allowed) == dense.next_pairs(
        order, True, allowed=allowed
    )


def _clusters(lazy: LazyMatrix) -> np.ndarray:
    assert isinstance(lazy.needed, ClusterMask)
    return lazy.needed.clusters


def test_exact_cells_override_the_estimates() -> None:
    """After a round of exact pairs both matrices agree again, the exact-only cost too, and the
    exact matrix of the sparse one is a table of the computed cells."""
    dense, sparse, _ = _lazy_pair(True)
    cl = _clusters(sparse)
    first = [int(np.flatnonzero(cl == c)[0]) for c in range(int(cl.max()) + 1)]
    pairs = dense.next_pairs(first, True)
    assert pairs
    assert dense.compute(pairs) and sparse.compute(pairs)
    assert_allclose(_all(sparse.cost_matrix()), dense.cost_matrix(), rtol=1e-12)  # type: ignore[arg-type]
    exact = sparse.cost_matrix(exact_only=True)
    assert isinstance(exact, SparseCost)
    assert_array_equal(_all(exact), dense.cost_matrix(exact_only=True))
    m_dense, m_sparse = dense.matrix(), sparse.matrix()
    assert isinstance(m_sparse.duration_s, PairTable)
    cells = dict(m_sparse.duration_s.items())
    assert len(cells) == int((~np.isnan(m_dense.duration_s)).sum()) - m_dense.n
    for (i, j), t in cells.items():
        assert t == m_dense.duration_s[i, j]
        assert m_sparse.line_duration_s[i, j] == m_dense.line_duration_s[i, j]
    assert math.isnan(m_sparse.duration_s[0, 1]) or (0, 1) in cells
    assert m_sparse.failures == m_dense.failures
    assert m_sparse.source == m_dense.source


def test_neighbour_lists_are_the_nearest_by_the_bound() -> None:
    """The k-d tree keeps per node the k nearest usable nodes both ways (as the dense kernel
    finds them on the same mask), and the cluster matrix is the least cell of every pair of
    clusters."""
    from planner.matrix.lazy import velocity_bound
    from planner.timing import kernels

    rng = np.random.default_rng(5)
    cl = np.repeat(np.arange(9), rng.integers(1, 7, size=9))
    q = rng.uniform(-2.0, 2.0, (len(cl), 4))
    lo, hi = np.array([-1.0, -2.0, -0.5, -3.0]), np.array([1.5, 2.0, 0.7, 3.0])
    for barred in (-1, 2):
        mask = ClusterMask(cl, barred)
        idx = np.arange(len(cl))
        needed = np.ascontiguousarray(mask[np.ix_(idx, idx)])
        _, out_ref, in_ref = kernels.bounds_and_nearest(q, lo, hi, needed, 6)
        out_i, in_i = nearest_by_bound(q, lo, hi, cl, barred, 6)
        assert_array_equal(out_i, out_ref)
        assert_array_equal(in_i, in_ref)
        b = np.where(needed, velocity_bound(q, q, lo, hi), np.inf)
        ref = np.array([[b[np.ix_(cl == a, cl == c)].min() for c in range(9)] for a in range(9)])
        cost = SparseCost(q, lo, hi, mask, np.zeros(0, dtype=np.int64), np.zeros(0), 1.5)
        cm = cost.cluster_matrix()
        ref_cm = 1.5 * ref
        np.fill_diagonal(ref_cm, 0.0)
        assert_allclose(cm, ref_cm, rtol=1e-12)
        succ, pred = cost.near_clusters(3)
        off = cm + np.diag(np.full(9, np.inf))
        assert_array_equal(succ, np.argsort(off, axis=1, kind="stable")[:, :3])
        assert_array_equal(pred, np.argsort(off.T, axis=1, kind="stable")[:, :3])


@pytest.mark.parametrize("symmetric", [True, False])
@pytest.mark.parametrize("ties", [True, False])
def test_the_tree_finds_what_an_exhaustive_pass_finds(
    symmetric: bool, ties: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On random clustered nodes (asymmetric limits, where the tree's distance is only a lower
    bound; ties; a barred cluster; fewer usable nodes than k; chunks of any size) the k-d tree's
    neighbour lists equal those of the exhaustive pass over all pairs, nearest first, ties by
    the lower index."""
    from planner.matrix import sparse
    from planner.timing import kernels

    rng = np.random.default_rng(11 + 2 * symmetric + ties)
    for trial in range(40):
        m = int(rng.integers(2, 25))
        cl = np.repeat(np.arange(m), rng.integers(1, 10, size=m))
        dof = int(rng.integers(1, 7))
        q = rng.uniform(-2.0, 2.0, (len(cl), dof))
        if ties:
            q = np.round(q * 2.0) / 2.0
        hi = rng.uniform(0.3, 3.0, dof)
        lo = -hi if symmetric else -rng.uniform(0.3, 3.0, dof)
        barred, k = int(rng.integers(-1, m)), int(rng.integers(1, 20))
        monkeypatch.setattr(sparse, "NEAREST_CHUNK", int(rng.integers(1, 40)))
        idx = np.arange(len(cl))
        needed = np.ascontiguousarray(ClusterMask(cl, barred)[np.ix_(idx, idx)])
        _, out_ref, in_ref = kernels.bounds_and_nearest(q, lo, hi, needed, k)
        out_i, in_i = nearest_by_bound(q, lo, hi, cl, barred, k)
        assert_array_equal(out_i, out_ref, err_msg=f"trial {trial}")
        assert_array_equal(in_i, in_ref, err_msg=f"trial {trial}")


def test_the_cluster_matrix_is_the_same_from_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cluster matrix of 1200 nodes from threads over row ranges equals one pass's, and
    the least cell of every pair of clusters (stored cells and far estimates)."""
    from planner.matrix import executors, sparse

    rng = np.random.default_rng(3)
    cl = np.sort(rng.integers(0, 60, size=1200))
    cl = np.unique(cl, return_inverse=True)[1]
    q = rng.uniform(-2.0, 2.0, (cl.size, 3))
    lo, hi = np.array([-1.0, -2.0, -0.5]), np.array([1.5, 2.0, 0.7])
    mask = ClusterMask(cl, 4)
    n = cl.size
    keys = np.unique(rng.integers(0, n * n, size=5000))
    keys = keys[np.asarray(mask[keys // n, keys % n], dtype=bool)]
    vals = rng.uniform(0.0, 3.0, keys.size)
    monkeypatch.setattr(executors, "default_workers", lambda: 4)
    monkeypatch.setattr(sparse, "CLUSTER_THREADS", 1)
    one = SparseCost(q, lo, hi, mask, keys, vals, 1.3).cluster_matrix()
    monkeypatch.setattr(sparse, "CLUSTER_THREADS", 3)
    three = SparseCost(q, lo, hi, mask, keys, vals, 1.3).cluster_matrix()
    assert_array_equal(one, three)
    idx = np.arange(n)
    dense = SparseCost(q, lo, hi, mask, keys, vals, 1.3)[np.ix_(idx, idx)]
    groups = [np.flatnonzero(cl == c) for c in range(int(cl.max()) + 1)]
    assert_array_equal(three, cluster_matrix(dense, groups))


@pytest.mark.parametrize("reversible", [True, False])
@pytest.mark.parametrize("barred", [-1, 0, 3])
def test_full_computations_are_counted_without_the_matrix(reversible: bool, barred: int) -> None:
    """The count of the full matrix's computations equals the dense formula's."""
    rng = np.random.default_rng(barred + 7)
    cl = np.repeat(np.arange(6), rng.integers(1, 6, size=6))
    q = rng.normal(size=(len(cl), 3))
    needed = cl[:, None] != cl[None, :]
    if barred >= 0:
        needed[:, cl == barred] = False
    rank = lexicographic_ranks(q)
    if reversible:
        ref = int(np.triu(needed | needed.T, 1).sum())
    else:
        warm = rank[:, None] > rank[None, :]
        ref = int(needed.sum() + (needed & warm & ~needed.T).sum())
    assert clustered_full_computations(cl, barred, reversible, rank) == ref


def test_pair_table_reads_like_the_dense_matrix() -> None:
    """nan where not set, 0 on the diagonal, one cell at a time; copies are independent."""
    t = PairTable(4, {(0, 1): 1.5, (2, 3): math.inf})
    assert t.shape == (4, 4)
    assert t[0, 1] == 1.5 and t[2, 3] == math.inf and t[1, 1] == 0.0
    assert math.isnan(t[1, 0])
    c = t.copy()
    c[1, 0] = 2.0
    assert math.isnan(t[1, 0]) and c[1, 0] == 2.0
    assert list(c.items()) == [((0, 1), 1.5), ((1, 0), 2.0), ((2, 3), math.inf)]
    d = c.dense()
    assert d[1, 0] == 2.0 and np.isnan(d[3, 2]) and d[2, 2] == 0.0


def test_sparse_plan_matches_the_dense_one_on_a_small_task(monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole plan on the sparse graph (forced on a small task) equals the dense plan, and
    its result holds no (n, n) matrix."""
    doc = _oriented(8, 90.0)
    dense = PLAN.plan(doc)
    monkeypatch.setattr(PLAN, "DENSE_MAX_NODES", 0)
    monkeypatch.setattr(planner.matrix.fill, "DENSE_MAX_NODES", 0)
    sparse = PLAN.plan(doc)
    assert sparse.order == dense.order
    assert sparse.cycle_time_s == pytest.approx(dense.cycle_time_s, abs=1e-9)
    assert sparse.matrix.pairs_total == dense.matrix.pairs_total
    assert sparse.matrix.exact_share == pytest.approx(dense.matrix.exact_share)
    assert sparse.matrix_pairs_s == dense.matrix_pairs_s
    assert sparse.matrix_s is None and sparse.verified
    fs, fd = sparse.baselines.fixed_spin, dense.baselines.fixed_spin
    assert fs is not None and fd is not None and fs.cycle_time_s == fd.cycle_time_s


@pytest.mark.slow
def test_a_plan_above_the_old_node_cap() -> None:
    """More candidates than the old cap (6000: the dense matrices' limit) plan on the sparse
    graph: a spin sampled every degree on three holes (an open path: a closed tour's DP runs
    once per candidate of its smallest cluster, here 2880)."""
    doc = _oriented(3, 1.0, closed=False)
    result = PLAN.plan(doc)
    assert len(result.nodes) > 6000
    assert len(result.nodes) <= MAX_CANDIDATE_NODES
    assert result.verified and math.isfinite(result.cycle_time_s)
    assert result.matrix_s is None and result.matrix_pairs_s is not None
    assert 0 < len(result.matrix_pairs_s) <= 2 * result.matrix.pairs_total
    fixed = result.baselines.fixed_spin
    assert fixed is not None and fixed.cycle_time_s is not None
    assert result.cycle_time_s <= fixed.cycle_time_s + 1e-9
