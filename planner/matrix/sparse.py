"""The candidate graph of a large ``gtsp`` plan without (n, n) arrays over its nodes.

A six-axis plan makes every candidate configuration of every point a node: 245 holes at the
default spin step are ~23,500 nodes, and one dense (n, n) float array over them is 4.4 GB.
Above :data:`DENSE_MAX_NODES` nodes the lazy matrix (:class:`planner.matrix.lazy.LazyMatrix`)
keeps instead:

* :class:`ClusterMask`: the pairs a plan may use (different clusters; an open path never enters
  the start's), a rule, never stored;
* the stored cells in CSR form (:class:`SparseCost`): the prefilter's estimates (each node's
  nearest nodes both ways by the velocity bound, their straight lines timed) and the exact
  outcomes over them; any other cell is the far estimate ``far_ratio * bound`` computed from the
  two configurations when asked (:mod:`planner.matrix.sparse_kernels`);
* :class:`PairTable`: the exact times of the result's matrix, a dict of the cells computed.

:class:`SparseCost` answers numpy-style indexing (``cost[i, j]``, ``cost[rows, cols]``,
``cost[np.ix_(rows, cols)]``) with the values the dense matrix would hold, so that the GTSP
(:func:`planner.sequencing.gtsp.solve_gtsp`) and the fixed-spin baseline read blocks of it as
they read the dense array, and it gives the (m, m) cluster-level matrix and each cluster's
nearest clusters (the neighbour lists of the local search). Memory grows with n * k.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.types import FloatArray, IntArray

__all__ = [
    "DENSE_MAX_NODES",
    "ClusterMask",
    "NodeCostAdded",
    "PairTable",
    "SparseCost",
    "clustered_full_computations",
]

DENSE_MAX_NODES = 6000
"""Most nodes of a ``gtsp`` plan whose lazy matrix keeps dense (n, n) arrays (the planner's
behaviour up to then is unchanged); above, the sparse graph of this module."""

Pair = tuple[int, int]


@dataclass(frozen=True, eq=False)
class ClusterMask:
    """(n, n) bool, never stored: the pairs (i, j) of a clustered plan with i and j in different
    clusters and j not in cluster ``barred`` (an open path's start; -1: none)."""

    clusters: IntArray
    barred: int = -1

    @property
    def shape(self) -> tuple[int, int]:
        """(n, n)."""
        n = len(self.clusters)
        return (n, n)

    def __getitem__(self, key: tuple[Any, ...]) -> Any:
        """Numpy-style: scalars, broadcast index arrays or ``np.ix_`` pairs."""
        i, j = key
        ci, cj = self.clusters[i], self.clusters[j]
        return (ci != cj) & (cj != self.barred)

    def row(self, i: int) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """(n,) the usable pairs from node i."""
        out: np.ndarray[Any, np.dtype[np.bool_]] = (self.clusters != self.clusters[i]) & (
            self.clusters != self.barred
        )
        return out

    def col(self, j: int) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """(n,) the usable pairs into node j."""
        if self.clusters[j] == self.barred:
            return np.zeros(len(self.clusters), dtype=bool)
        out: np.ndarray[Any, np.dtype[np.bool_]] = self.clusters != self.clusters[j]
        return out


class PairTable:
    """An (n, n) table of a few cells: ``nan`` where not set, ``diagonal`` on the diagonal; reads
    and writes one cell at a time (``t[i, j]``), like the dense matrix it stands for."""

    __slots__ = ("_cells", "_diagonal", "_n")

    def __init__(self, n: int, cells: dict[Pair, float] | None = None, diagonal: float = 0.0):
        self._n = int(n)
        self._cells: dict[Pair, float] = dict(cells or {})
        self._diagonal = float(diagonal)

    @property
    def shape(self) -> tuple[int, int]:
        """(n, n)."""
        return (self._n, self._n)

    def __getitem__(self, key: tuple[Any, Any]) -> float:
        i, j = int(key[0]), int(key[1])
        if i == j:
            return self._diagonal
        return self._cells.get((i, j), math.nan)

    def __setitem__(self, key: tuple[Any, Any], value: float) -> None:
        self._cells[(int(key[0]), int(key[1]))] = float(value)

    def __len__(self) -> int:
        return self._n

    def copy(self) -> PairTable:
        """A copy (the cells' dict copied)."""
        return PairTable(self._n, self._cells, self._diagonal)

    def items(self) -> Iterator[tuple[Pair, float]]:
        """The set off-diagonal cells, row-major."""
        for p in sorted(self._cells):
            if p[0] != p[1]:
                yield p, self._cells[p]

    def dense(self) -> FloatArray:
        """The (n, n) array (``nan`` where not set): only for small tables."""
        out = np.full((self._n, self._n), math.nan)
        np.fill_diagonal(out, self._diagonal)
        for (i, j), v in self._cells.items():
            out[i, j] = v
        return out


class SparseCost:
    """The sequencer's (n, n) times over a clustered plan's nodes, s, never stored densely.

    A cell is 0 on the diagonal, ``inf`` where the plan may not use it (:class:`ClusterMask`),
    the stored value where the CSR arrays hold it (an exact time, or the prefilter's estimate),
    and else ``far * bound(q_i, q_j)`` (the velocity bound scaled; ``far = inf``: only the
    stored cells count, as the lazy matrix's exact-only cost).

    Parameters
    ----------
    q
        (n, n_dof) node configurations.
    v_lower, v_upper
        (n_dof,) velocity limits.
    mask
        The usable pairs.
    keys, vals
        The stored cells as sorted unique keys ``i * n + j`` and their values.
    far
        Scale of the far estimate.
    near_from
        (m, m) the matrix :meth:`near_clusters` ranks by (default :meth:`cluster_matrix`): a
        lazy matrix passes its first round's, so that a later round does not walk every pair
        again for its neighbour lists.
    """

    def __init__(
        self,
        q: FloatArray,
        v_lower: FloatArray,
        v_upper: FloatArray,
        mask: ClusterMask,
        keys: IntArray,
        vals: FloatArray,
        far: float,
        near_from: FloatArray | None = None,
    ) -> None:
        n = len(q)
        self.q = np.ascontiguousarray(q, dtype=float)
        self.v_lower = np.asarray(v_lower, dtype=float)
        self.v_upper = np.asarray(v_upper, dtype=float)
        self._inv_up = 1.0 / self.v_upper
        self._inv_lo = 1.0 / self.v_lower
        self.mask = mask
        self.far = float(far)
        keys = np.asarray(keys, dtype=np.int64)
        self._rows = keys // n
        self._cols = keys % n
        self._vals = np.ascontiguousarray(vals, dtype=float)
        self._indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(self._rows, minlength=n), out=self._indptr[1:])
        by_col = np.lexsort((self._rows, self._cols))
        self._t_rows = self._rows[by_col]
        self._t_vals = self._vals[by_col]
        self._t_indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(self._cols, minlength=n), out=self._t_indptr[1:])
        self._cluster: FloatArray | None = None
        self._near_from = near_from

    @property
    def shape(self) -> tuple[int, int]:
        """(n, n)."""
        n = len(self.q)
        return (n, n)

    @property
    def computed_cluster_matrix(self) -> FloatArray | None:
        """The cluster matrix if :meth:`cluster_matrix` was asked for, else ``None``."""
        return self._cluster

    @property
    def n_stored(self) -> int:
        """Cells held (estimates and exact times)."""
        return int(self._vals.size)

    def __array__(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("a SparseCost is never made dense: index it (cost[rows, cols])")

    def __getitem__(self, key: tuple[Any, ...]) -> Any:
        """Numpy-style advanced indexing: ``cost[i, j]`` (a float), ``cost[rows, cols]``
        (broadcast, elementwise), ``cost[np.ix_(rows, cols)]`` (a block)."""
        from planner.matrix import sparse_kernels as k

        i, j = key
        scalar = np.ndim(i) == 0 and np.ndim(j) == 0
        ii, jj = np.broadcast_arrays(np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64))
        shape = ii.shape
        fi = np.ascontiguousarray(ii.ravel())
        fj = np.ascontiguousarray(jj.ravel())
        out = np.empty(fi.size)
        k.cells(self.q, self._inv_up, self._inv_lo, self.far, self.mask.clusters,
                self.mask.barred, self._indptr, self._cols, self._vals, fi, fj, out)  # fmt: skip
        if scalar:
            return float(out[0])
        return out.reshape(shape)

    def block(self, rows: IntArray, cols: IntArray) -> FloatArray:
        """(len(rows), len(cols)) the cells of ``rows`` x ``cols``."""
        out: FloatArray = self[np.ix_(np.asarray(rows), np.asarray(cols))]
        return out

    def _far(self, d: FloatArray) -> FloatArray:
        if self.far == math.inf:
            return np.full(len(d), math.inf)
        b = np.max(np.where(d >= 0.0, d * self._inv_up, d * self._inv_lo), axis=-1)
        out: FloatArray = self.far * np.maximum(b, 0.0)
        return out

    def row(self, i: int) -> FloatArray:
        """(n,) every cell from node i."""
        out = self._far(self.q - self.q[i])
        lo, hi = self._indptr[i], self._indptr[i + 1]
        out[self._cols[lo:hi]] = self._vals[lo:hi]
        out[~self.mask.row(i)] = math.inf
        out[i] = 0.0
        return out

    def col(self, j: int) -> FloatArray:
        """(n,) every cell into node j."""
        out = self._far(self.q[j] - self.q)
        lo, hi = self._t_indptr[j], self._t_indptr[j + 1]
        out[self._t_rows[lo:hi]] = self._t_vals[lo:hi]
        out[~self.mask.col(j)] = math.inf
        out[j] = 0.0
        return out

    def cluster_matrix(self) -> FloatArray:
        """(m, m) cluster-level lower bounds, s: per pair of clusters the least cell between
        their candidates (as :func:`planner.sequencing.gtsp.cluster_matrix` of the dense
        matrix; 0 on the diagonal), one compiled pass over the pairs (its rows split over
        :data:`CLUSTER_THREADS` threads, at most the machine's cores), kept."""
        if self._cluster is None:
            from planner.matrix import sparse_kernels as k
            from planner.matrix.executors import default_workers

            cl = self.mask.clusters
            m, n = int(cl.max()) + 1, len(cl)
            threads = max(1, min(CLUSTER_THREADS, default_workers())) if n >= 1000 else 1
            cuts = np.linspace(0, n, threads + 1).astype(int)

            def part(r: int) -> FloatArray:
                out: FloatArray = k.cluster_min(
                    self.q, self._inv_up, self._inv_lo, self.far, cl, self.mask.barred,
                    self._indptr, self._cols, self._vals, m, int(cuts[r]), int(cuts[r + 1]),
                )  # fmt: skip
                return out

            if threads == 1:
                self._cluster = part(0)
            else:
                from concurrent.futures import ThreadPoolExecutor

                with ThreadPoolExecutor(threads) as pool:
                    self._cluster = _min_of(pool.map(part, range(threads)))
        return self._cluster

    def near_clusters(self, count: int) -> tuple[IntArray, IntArray]:
        """(m, count) each cluster's nearest successor and predecessor clusters by
        :meth:`cluster_matrix` (or ``near_from``; nearest first, ties by index): the neighbour
        lists of the local search."""
        c = (self.cluster_matrix() if self._near_from is None else self._near_from).copy()
        np.fill_diagonal(c, math.inf)
        count = max(1, min(count, len(c) - 1))
        succ = np.argsort(c, axis=1, kind="stable")[:, :count]
        pred = np.argsort(c.T, axis=1, kind="stable")[:, :count]
        return succ.astype(np.int64), pred.astype(np.int64)


def clustered_full_computations(
    clusters: IntArray, barred: int, reversible: bool, ranks: IntArray
) -> int:
    """The computations of the full matrix of a clustered plan without an (n, n) array (as
    :func:`planner.plan._full_computations` counts them): one per unordered pair of nodes in
    different clusters for a time-reversible robot; else every usable ordered pair plus the
    cold reverses (``ranks``: :func:`planner.matrix.fill.lexicographic_ranks`) of usable pairs
    whose reverse is not usable (the moves out of a barred cluster)."""
    n = len(clusters)
    sizes = np.bincount(clusters)
    different = n * n - int((sizes.astype(np.int64) ** 2).sum())  # ordered, different clusters
    if barred < 0:
        return different // 2 if reversible else different
    kb = int(sizes[barred]) if barred < len(sizes) else 0
    into_barred = kb * (n - kb)
    if reversible:  # every unordered pair of different clusters is used one way at least
        return different // 2
    usable = different - into_barred
    inside = np.flatnonzero(clusters == barred)
    outside_ranks = np.sort(ranks[clusters != barred])
    # i in the barred cluster, j outside, rank[i] > rank[j]: its reverse (j, i) is not usable.
    extra = int(np.searchsorted(outside_ranks, ranks[inside], side="left").sum())
    return usable + extra


class NodeCostAdded:
    """A :class:`SparseCost` with per-node costs added: cell (i, j) is ``base[i, j] +
    out_s[i] + in_s[j]`` (the process moves' retract at i and approach at j, s), never made
    dense, as the dense ``cost + out_s[:, None] + in_s[None, :]``.

    :meth:`cluster_matrix` is a lower bound of the cells between two clusters (the base's
    least cell plus each cluster's least node cost), as the GTSP uses it; :meth:`near_clusters`
    ranks by the base's transfers."""

    def __init__(self, base: SparseCost, out_s: FloatArray, in_s: FloatArray) -> None:
        self.base = base
        self.out_s = np.asarray(out_s, dtype=float)
        self.in_s = np.asarray(in_s, dtype=float)
        self._cluster: FloatArray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(n, n)."""
        return self.base.shape

    def __array__(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("a NodeCostAdded is never made dense: index it (cost[rows, cols])")

    def __getitem__(self, key: tuple[Any, ...]) -> Any:
        """As :meth:`SparseCost.__getitem__`, the node costs added."""
        i, j = key
        cells = self.base[key]
        out = cells + self.out_s[np.asarray(i, dtype=np.int64)] + self.in_s[
            np.asarray(j, dtype=np.int64)
        ]
        return float(out) if np.ndim(out) == 0 else out

    def block(self, rows: IntArray, cols: IntArray) -> FloatArray:
        """(len(rows), len(cols)) the cells of ``rows`` x ``cols``."""
        out: FloatArray = self[np.ix_(np.asarray(rows), np.asarray(cols))]
        return out

    def cluster_matrix(self) -> FloatArray:
        """(m, m) lower bounds of the cells between clusters, s (0 on the diagonal)."""
        if self._cluster is None:
            cl = self.base.mask.clusters
            m = int(cl.max()) + 1
            least_out = np.full(m, math.inf)
            least_in = np.full(m, math.inf)
            np.minimum.at(least_out, cl, self.out_s)
            np.minimum.at(least_in, cl, self.in_s)
            c = self.base.cluster_matrix() + least_out[:, None] + least_in[None, :]
            np.fill_diagonal(c, 0.0)
            self._cluster = c
        return self._cluster

    def near_clusters(self, count: int) -> tuple[IntArray, IntArray]:
        """(m, count) the base's neighbour lists (nearest by transfer time)."""
        return self.base.near_clusters(count)


CLUSTER_THREADS = 4
""":meth:`SparseCost.cluster_matrix`: threads of its pass over the pairs (at most the cores)."""


def _min_of(parts: Iterator[FloatArray]) -> FloatArray:
    """The elementwise least of the partial (m, m) matrices."""
    it = iter(parts)
    out = next(it).copy()
    for p in it:
        np.minimum(out, p, out=out)
    return out


NEAREST_CHUNK = 2048
""":func:`nearest_by_bound`: the nodes queried together (memory ~ chunk x (k + cluster) x dof)."""


def _bounds_of(d: FloatArray, inv_up: FloatArray, inv_lo: FloatArray) -> FloatArray:
    """(..., dof) joint moves -> (...) their velocity bounds, s (as the compiled ``_bound``)."""
    out: FloatArray = np.max(np.where(d >= 0.0, d * inv_up, d * inv_lo), axis=-1)
    return np.maximum(out, 0.0)


def nearest_by_bound(
    q: FloatArray,
    v_lower: FloatArray,
    v_upper: FloatArray,
    clusters: IntArray,
    barred: int,
    k: int,
    *,
    workers: int = 1,
) -> tuple[IntArray, IntArray]:
    """Each node's ``k`` nearest usable nodes both ways by the velocity bound
    (``max_j dq_j / v_j``, :func:`planner.matrix.lazy.velocity_bound`), exactly as an
    exhaustive pass over the pairs finds them, in O(n k log n) instead of O(n^2).

    The bound is at least the Chebyshev distance of the configurations scaled by each joint's
    smaller inverse speed limit (equal to it where the limits are symmetric, as URDF's are), so
    a k-d tree (:class:`scipy.spatial.cKDTree`, ``p = inf``) gives every node its nearest nodes
    by that distance: k, plus room for its own cluster and the barred one. They are ranked by
    the exact bound; a node whose k-th exact bound is not below the farthest queried distance
    (a strongly asymmetric limit, or too few usable nodes among those) is completed by a ball
    query of that radius, so nothing nearer is missed.

    Parameters
    ----------
    q
        (n, dof) node configurations, rad.
    v_lower, v_upper
        (dof,) joint velocity limits, rad/s (``v_lower < 0 < v_upper``).
    clusters
        (n,) each node's cluster; a pair (a, b) is usable when their clusters differ and b's
        is not ``barred`` (-1: none).
    k
        Neighbours per node and direction.
    workers
        Threads of the tree's queries.

    Returns
    -------
    out_idx, in_idx
        (n, k) int64: the nearest usable successors and predecessors of each node, nearest
        first, ties by the lower index, -1 where fewer exist.
    """
    from scipy.spatial import cKDTree

    q = np.ascontiguousarray(q, dtype=float)
    n = q.shape[0]
    out_idx = np.full((n, k), -1, dtype=np.int64)
    in_idx = np.full((n, k), -1, dtype=np.int64)
    if n < 2 or k < 1:
        return out_idx, in_idx
    inv_up, inv_lo = 1.0 / np.asarray(v_upper, float), 1.0 / np.asarray(v_lower, float)
    x = q * np.minimum(inv_up, -inv_lo)
    tree = cKDTree(x)
    sizes = np.bincount(clusters)
    extra = int(sizes.max()) + (int(sizes[barred]) if 0 <= barred < sizes.size else 0)
    kq = min(n, k + extra)
    slack = 1.0 + 1e-9  # the scaled distance's rounding against the bound's

    for start in range(0, n, NEAREST_CHUNK):
        rows = np.arange(start, min(n, start + NEAREST_CHUNK))
        dist, idx = tree.query(x[rows], k=kq, p=np.inf, workers=workers)
        idx = idx.reshape(rows.size, kq).astype(np.int64)
        reach = dist.reshape(rows.size, kq)[:, -1] if kq < n else np.full(rows.size, np.inf)
        for dst, incoming in ((out_idx, False), (in_idx, True)):
            dst[rows], kth = _nearest_among(q, rows, idx, clusters, barred, k, inv_up, inv_lo,
                                            incoming)  # fmt: skip
            for r in np.flatnonzero(~(kth * slack < reach)).tolist():
                among = (
                    np.asarray(tree.query_ball_point(x[rows[r]], kth[r] * slack + 1e-300,
                                                     p=np.inf), dtype=np.int64)
                    if math.isfinite(kth[r]) else np.arange(n, dtype=np.int64)
                )  # fmt: skip
                one, _ = _nearest_among(q, rows[r : r + 1], among[None, :], clusters, barred,
                                        k, inv_up, inv_lo, incoming)  # fmt: skip
                dst[rows[r]] = one[0]
    return out_idx, in_idx


def _nearest_among(
    q: FloatArray,
    rows: IntArray,
    cand: IntArray,
    clusters: IntArray,
    barred: int,
    k: int,
    inv_up: FloatArray,
    inv_lo: FloatArray,
    incoming: bool,
) -> tuple[IntArray, FloatArray]:
    """(r, k) each node of ``rows`` (r,)'s ``k`` nearest usable nodes among its candidates
    ``cand`` (r, c) by the velocity bound (``incoming``: the moves into it), nearest first,
    ties by the lower index, -1 where fewer; and (r,) the k-th bound, s (``inf`` where fewer)."""
    d = q[cand] - q[rows][:, None, :]
    same = clusters[cand] == clusters[rows][:, None]
    if incoming:
        t = _bounds_of(-d, inv_up, inv_lo)
        bad = same | (clusters[rows] == barred)[:, None]
    else:
        t = _bounds_of(d, inv_up, inv_lo)
        bad = same | (clusters[cand] == barred)
    t = np.where(bad, np.inf, t)
    rank = np.lexsort((cand, t), axis=-1)[:, :k]
    best_t = np.take_along_axis(t, rank, axis=-1)
    out = np.full((rows.size, k), -1, dtype=np.int64)
    out[:, : rank.shape[1]] = np.where(
        np.isfinite(best_t), np.take_along_axis(cand, rank, axis=-1), -1
    )
    kth = best_t[:, -1] if rank.shape[1] == k else np.full(rows.size, np.inf)
    return out, kth
