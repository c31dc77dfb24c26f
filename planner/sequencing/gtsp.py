"""Choosing configurations with the order: the generalized TSP over clusters of configurations.

A task point that a robot reaches in several ways (arm branches, and for a drilling axis every
spin angle about it) is a *cluster* of candidate configurations. A schedule visits one
configuration of every cluster; :func:`solve_gtsp` minimizes the summed transfer time over the
order *and* the choice, on an (N, N) matrix over all candidates (N = sum of the cluster sizes).
One configuration per point chosen first and a TSP on those afterwards is the conventional way
(RoboTSP's "one IK solution per target" was 42 % slower on its benchmark); here both are chosen
together, as in the GTSP literature (Gutin & Karapetyan's memetic algorithm, GLNS), built from
two exact pieces that alternate:

* **Configurations for an order** (:func:`select_configurations`): with the cluster order fixed,
  the best candidate of every cluster is a shortest path through the layers of candidates, an
  exact dynamic program (min-plus products, vectorized; a closed tour is solved once per
  candidate of the first cluster, all at once). This is RoboTSP's configuration DP, with the
  planner's transfer times as the metric.
* **An order for configurations**: with every cluster's candidate fixed, the order is an ATSP on
  the (m, m) sub-matrix, solved by the planner's memetic GA (:func:`planner.sequencing.sequencer.
  solve_sequence`), warm-started from the current order.
* **Cluster re-insertion**: every cluster in turn is taken out and put back at the gap and with
  the candidate of least added time (the move that changes order and configuration at once).

The start is the cluster order of the ATSP on the cluster-level matrix ``C[a, b] = min`` over
the candidates (a lower bound of every leg), or the caller's order (a warm start). The loop
runs until an iteration improves nothing, then restarts from a seeded double-bridge kick of the
best cluster order ``restarts`` times (deterministic for a seed). Tiny instances are solved by
exhaustive search (:func:`exhaustive_gtsp`), which the tests also use as the reference.

Order constraints (``constraints``, :class:`~planner.sequencing.constraints.OrderConstraints`
over the *clusters*, i.e. the task points) are kept by every piece: the exhaustive search
enumerates feasible cluster orders only, the first order is the constrained ATSP's, the
ATSP polish is the constrained local search, a re-insertion goes only to a gap that keeps the
order feasible, and a kicked restart is repaired. Without them every step is as before.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from planner.exceptions import PlannerError
from planner.sequencing.constraints import OrderConstraints
from planner.sequencing.exact import check_constraints, feasible_rows, order_cost, penalized_matrix
from planner.sequencing.sequencer import (
    _NO_GID,
    _NO_PREC,
    GAParams,
    SequenceResult,
    _neighbour_lists,
    solve_sequence,
)
from planner.types import FloatArray, IntArray

__all__ = [
    "EXHAUSTIVE_MAX_ORDERS",
    "BlockCost",
    "GTSPParams",
    "cluster_matrix",
    "exhaustive_gtsp",
    "select_configurations",
    "solve_gtsp",
]

EXHAUSTIVE_MAX_ORDERS = 40_320
"""Largest number of cluster orders (8!) below which :func:`solve_gtsp` searches exhaustively
(every order, configurations by the exact DP)."""

EXHAUSTIVE_MAX_WORK = 3e7
"""Largest work (orders × DP multiply-adds) of an exhaustive search."""

_ANCHOR_MIN_CANDIDATES = 8  # smallest cluster size from which closed DPs keep their start

_NEIGHBOURS = 10  # candidate successors / predecessors of the local search

NEAR_CLUSTERS = 10
"""Nearest clusters (each way, by the cluster-level matrix) whose gaps a re-insertion tries on
a :class:`BlockCost` (the dense matrix tries every gap)."""


class BlockCost(Protocol):
    """An (N, N) cost over the candidates that is read by blocks and never made dense
    (:class:`planner.matrix.sparse.SparseCost`): numpy-style indexing (``cost[i, j]``,
    broadcast index arrays, ``cost[np.ix_(rows, cols)]``), the (m, m) cluster-level matrix and
    each cluster's nearest clusters."""

    @property
    def shape(self) -> tuple[int, int]:
        """(N, N)."""
        ...

    def __getitem__(self, key: tuple[Any, ...]) -> Any:
        """The cells, as the dense array would give them."""
        ...

    def cluster_matrix(self) -> FloatArray:
        """(m, m) the least cost between the candidates of each pair of clusters."""
        ...

    def near_clusters(self, count: int) -> tuple[IntArray, IntArray]:
        """(m, count) each cluster's nearest successor and predecessor clusters."""
        ...


Cost = FloatArray | BlockCost
"""What :func:`solve_gtsp` takes: the dense (N, N) array or a :class:`BlockCost`."""


def _is_blocks(cost: Any) -> bool:
    return not isinstance(cost, np.ndarray) and hasattr(cost, "cluster_matrix")


def _order_cost(cost: Cost, nodes: IntArray, closed: bool) -> float:
    """:func:`~planner.sequencing.exact.order_cost` on either kind of cost."""
    if isinstance(cost, np.ndarray):
        return order_cost(cost, nodes, closed=closed)
    idx = np.asarray(nodes, dtype=np.int64)
    if idx.size < 2:
        return 0.0
    total = float(np.sum(cost[idx[:-1], idx[1:]]))
    if closed:
        total += float(cost[idx[-1], idx[0]])
    return total


@dataclass(frozen=True, slots=True)
class GTSPParams:
    """Settings of :func:`solve_gtsp`.

    Attributes
    ----------
    restarts
        Kicked restarts after the first local optimum.
    warm_restarts
        The same for a warm start (a later lazy round: a few costs changed).
    max_iterations
        Most alternations (DP, ATSP, re-insertion) per start.
    exhaustive
        Search tiny instances exhaustively (at most :data:`EXHAUSTIVE_MAX_ORDERS` orders).
    work_budget
        Multiply-adds of configuration DPs the restarts of a cold solve may spend (a warm one
        a quarter): on a 40-point task with 96 candidates per point about 15 restarts.
    """

    restarts: int = 30
    warm_restarts: int = 8
    max_iterations: int = 50
    exhaustive: bool = True
    work_budget: float = 2e9


def _groups(clusters: IntArray) -> list[IntArray]:
    m = int(clusters.max()) + 1 if len(clusters) else 0
    groups = [np.flatnonzero(clusters == c) for c in range(m)]
    for c, g in enumerate(groups):
        if len(g) == 0:
            raise PlannerError(f"cluster {c} has no configuration", field="clusters", value=c)
    return groups


def cluster_matrix(cost: Cost, groups: Sequence[IntArray]) -> FloatArray:
    """(m, m) cluster-level lower bounds: ``C[a, b] = min`` of ``cost`` over the candidates of
    a and b, s (0 on the diagonal); a :class:`BlockCost` gives its own."""
    if not isinstance(cost, np.ndarray):
        return cost.cluster_matrix()
    m = len(groups)
    rows = np.empty((m, cost.shape[1]))
    for a, g in enumerate(groups):
        rows[a] = cost[g].min(axis=0)
    out = np.empty((m, m))
    for b, g in enumerate(groups):
        out[:, b] = rows[:, g].min(axis=1)
    np.fill_diagonal(out, 0.0)
    return out


def select_configurations(
    cost: Cost,
    groups: Sequence[IntArray],
    cluster_order: Sequence[int],
    closed: bool,
    start_nodes: IntArray | None = None,
) -> tuple[IntArray, float]:
    """The best candidate of every cluster for a fixed cluster order (exact DP).

    Parameters
    ----------
    cost
        (N, N) transfer times between candidates, s (or a :class:`BlockCost`: the blocks of
        consecutive clusters are read from it).
    groups
        The candidates (node indices) of each cluster.
    cluster_order
        (m,) cluster visiting order; ``cluster_order[0]`` is the start's cluster.
    closed
        Closed tour (back to the first cluster's chosen candidate) or open path.
    start_nodes
        The candidates the schedule may start from (default: every candidate of the first
        cluster).

    Returns
    -------
    nodes, cost_s
        (m,) the chosen node of each cluster in visiting order, and the summed time, s.
    """
    if closed and start_nodes is None and len(cluster_order) > 2:
        # A cycle: run the DP from its smallest cluster (k0 DPs at once), rotate back after.
        sizes = [len(groups[c]) for c in cluster_order]
        r = int(np.argmin(sizes))
        if r:
            rot = [*cluster_order[r:], *cluster_order[:r]]
            nodes, best = select_configurations(cost, groups, rot, closed, None)
            m = len(cluster_order)
            return np.roll(nodes, r - m if r else 0), best
    layers = [groups[c] for c in cluster_order]
    first = layers[0] if start_nodes is None else np.asarray(start_nodes, dtype=np.int64)
    layers[0] = first
    if len(layers) == 1:
        return first[:1].copy(), 0.0
    if not isinstance(cost, np.ndarray):
        return _select_blocks(cost, layers, closed)
    flat = np.concatenate(layers).astype(np.int64)
    counts = np.array([len(g) for g in layers], dtype=np.int64)
    offsets = np.zeros(len(layers) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(counts)
    kernels = _dp_kernels()
    blocks, boff = kernels.gather(np.ascontiguousarray(cost, dtype=np.float64), flat, offsets,
                                  closed)  # fmt: skip
    idx = np.empty(len(layers), dtype=np.int64)
    best = kernels.dp(blocks, boff, counts, closed, idx)
    return flat[offsets[:-1] + idx], float(best)


def _gather_blocks(
    cost: FloatArray, flat: IntArray, offsets: IntArray, closed: bool
) -> tuple[FloatArray, IntArray]:
    """The blocks of consecutive layers of a dense (N, N) ``cost`` (numba), laid out as
    :func:`_dp_blocks` reads them: layer ``t`` holds the nodes ``flat[offsets[t]:offsets[t+1]]``;
    returns the blocks and their offsets."""
    m = offsets.size - 1
    last = m if closed else m - 1  # block t: layer t-1 -> layer t (t = m: m-1 -> 0)
    boff = np.zeros(m + 1, dtype=np.int64)
    total = 0
    for t in range(1, last + 1):
        src, dst = t - 1, t % m
        boff[t] = total
        total += (offsets[src + 1] - offsets[src]) * (offsets[dst + 1] - offsets[dst])
    blocks = np.empty(total, dtype=np.float64)
    for t in range(1, last + 1):
        src, dst = t - 1, t % m
        k = boff[t]
        for u in range(offsets[src], offsets[src + 1]):
            row = cost[flat[u]]
            for v in range(offsets[dst], offsets[dst + 1]):
                blocks[k] = row[flat[v]]
                k += 1
    return blocks, boff


def _select_blocks(
    cost: BlockCost, layers: Sequence[IntArray], closed: bool
) -> tuple[IntArray, float]:
    """The layered DP of :func:`select_configurations` on the blocks of consecutive layers
    read from a :class:`BlockCost` (one read for all of them)."""
    m = len(layers)
    sizes = np.array([len(g) for g in layers], dtype=np.int64)
    pairs = [(layers[t - 1], layers[t]) for t in range(1, m)]
    if closed:
        pairs.append((layers[-1], layers[0]))
    ii = np.concatenate([np.repeat(a, len(b)) for a, b in pairs]).astype(np.int64)
    jj = np.concatenate([np.tile(b, len(a)) for a, b in pairs]).astype(np.int64)
    blocks = np.ascontiguousarray(cost[ii, jj], dtype=np.float64)
    boff = np.zeros(m + 1, dtype=np.int64)
    boff[1 : len(pairs) + 1] = np.cumsum([0] + [len(a) * len(b) for a, b in pairs])[:-1]
    idx = np.empty(m, dtype=np.int64)
    best = _dp_blocks_kernel()(blocks, boff, sizes, closed, idx)
    out = np.array([int(layers[t][idx[t]]) for t in range(m)], dtype=np.int64)
    return out, float(best)


_DP_BLOCKS: Any = None
_DP_GATHER: Any = None


def _dp_blocks(
    blocks: FloatArray, boff: IntArray, sizes: IntArray, closed: bool, out: IntArray
) -> float:
    """The layered shortest path over the blocks of consecutive layers: ``out`` gets the index
    of the chosen candidate in every layer; returns the time.

    Block t (1 <= t < m) holds the (sizes[t-1], sizes[t]) costs from layer t-1 to layer t,
    row-major at ``boff[t]``; a closed path's return block (sizes[m-1], sizes[0]) at
    ``boff[m]``. Closed: one DP per candidate of the first layer (as
    :func:`planner.sequencing.gtsp.select_configurations`)."""
    m = sizes.size
    k0 = sizes[0]
    kmax = 0
    for t in range(m):
        kmax = max(kmax, sizes[t])
    starts = k0 if closed else 1
    back = np.zeros((m, kmax), dtype=np.int64)
    best_total = np.inf
    best_s = 0
    best_back = np.zeros((m, kmax), dtype=np.int64)
    best_last = 0
    d = np.empty(kmax)
    nd = np.empty(kmax)
    for s in range(starts):
        k_prev = k0
        for i in range(k0):
            d[i] = np.inf
        if closed:
            d[s] = 0.0
        else:
            for i in range(k0):
                d[i] = 0.0
        for t in range(1, m):
            kt = sizes[t]
            base = boff[t]
            for v in range(kt):
                nd[v] = np.inf
                back[t, v] = 0
            for u in range(k_prev):
                du = d[u]
                if du == np.inf:
                    continue
                r = base + u * kt
                for v in range(kt):
                    c = du + blocks[r + v]
                    if c < nd[v]:
                        nd[v] = c
                        back[t, v] = u
            for v in range(kt):
                d[v] = nd[v]
            k_prev = kt
        last = 0
        tot = np.inf
        for v in range(k_prev):
            c = d[v]
            if closed:
                c += blocks[boff[m] + v * k0 + s]
            if c < tot:
                tot = c
                last = v
        if tot < best_total:
            best_total = tot
            best_s = s
            best_last = last
            best_back[:, :] = back
    idx = best_last
    for t in range(m - 1, 0, -1):
        out[t] = idx
        idx = best_back[t, idx]
    out[0] = best_s if closed else idx
    return best_total


def _dp_blocks_kernel() -> Any:
    """The compiled :func:`_dp_blocks` (numba, cached on disk; compiled on first use)."""
    global _DP_BLOCKS
    if _DP_BLOCKS is None:
        import numba

        _DP_BLOCKS = numba.njit(cache=True, nogil=True)(_dp_blocks)
    return _DP_BLOCKS


def _dp_kernels() -> SimpleNamespace:
    """The compiled block DP and :func:`_gather_blocks` (a dense matrix's blocks)."""
    global _DP_GATHER
    if _DP_GATHER is None:
        import numba

        _DP_GATHER = numba.njit(cache=True, nogil=True)(_gather_blocks)
    return SimpleNamespace(dp=_dp_blocks_kernel(), gather=_DP_GATHER)


def exhaustive_gtsp(
    cost: Cost,
    clusters: npt.ArrayLike,
    start_cluster: int,
    closed: bool,
    start_nodes: IntArray | None = None,
    constraints: OrderConstraints | None = None,
) -> tuple[IntArray, float]:
    """The optimal schedule by exhaustive search over cluster orders (configurations by the
    exact DP): the reference of the tests. Returns the node order and its time, s.

    With ``constraints`` (over the clusters) only the feasible cluster orders are searched."""
    cl = np.asarray(clusters, dtype=np.int64)
    groups = _groups(cl)
    cons = check_constraints(constraints, len(groups), start_cluster)
    rest = [c for c in range(len(groups)) if c != start_cluster]
    orders = [(start_cluster, *perm) for perm in itertools.permutations(rest)]
    if cons is not None:
        ok = feasible_rows(cons, np.array(orders, dtype=np.int64))
        orders = [o for o, keep in zip(orders, ok, strict=True) if keep]
    best_nodes, best = np.empty(0, dtype=np.int64), math.inf
    for order in orders:
        nodes, c = select_configurations(cost, groups, order, closed, start_nodes)
        if c < best or not len(best_nodes):  # the first order stands when none is finite
            best, best_nodes = c, nodes
    return best_nodes, best


def solve_gtsp(
    cost: Cost,
    clusters: npt.ArrayLike,
    *,
    start_cluster: int,
    closed: bool,
    params: GAParams | None = None,
    gtsp: GTSPParams | None = None,
    exact_max_n: int = 12,
    start_nodes: IntArray | None = None,
    initial: Sequence[int] | None = None,
    constraints: OrderConstraints | None = None,
) -> SequenceResult:
    """The schedule visiting one candidate of every cluster in least summed time.

    Parameters
    ----------
    cost
        (N, N) times between candidates, s (``inf``: not allowed; the diagonal ignored), or a
        :class:`BlockCost` (a large candidate graph: read by blocks, the cluster matrix its
        own, re-insertions at the gaps of the :data:`NEAR_CLUSTERS` nearest clusters).
    clusters
        (N,) the cluster (task point) of every candidate, 0..m-1, each present.
    start_cluster
        The cluster the schedule starts at.
    closed
        Closed tour or open path.
    params, exact_max_n
        Settings of the ATSP solves on fixed configurations (:func:`solve_sequence`).
    gtsp
        Settings of the alternation (:class:`GTSPParams`).
    start_nodes
        The candidates of ``start_cluster`` the schedule may start from (default: any).
    initial
        A node order to start from (a warm start: one node per cluster, the start's first);
        with ``constraints`` its cluster order is repaired if it breaks one.
    constraints
        Order constraints over the m clusters (the task points): the schedule's cluster order
        honours them (``None``: unconstrained, unchanged).

    Returns
    -------
    SequenceResult
        ``order`` lists node indices (one per cluster; ``order[0]`` in ``start_cluster``);
        ``method`` is ``"gtsp-exhaustive"``, ``"gtsp-alternating"`` or ``"trivial"``.

    Raises
    ------
    PlannerError
        A cluster without candidates, ``start_cluster`` out of range, a bad ``initial``;
        :class:`~planner.exceptions.SequencingError` (a subclass) for constraints over another
        number of clusters or that do not allow ``start_cluster`` first.
    """
    t0 = time.perf_counter()
    params = params or GAParams()
    gtsp = gtsp or GTSPParams()
    cl = np.asarray(clusters, dtype=np.int64)
    if not _is_blocks(cost):
        cost = np.asarray(cost, dtype=float)
    groups = _groups(cl)
    m = len(groups)
    if not 0 <= start_cluster < m:
        raise PlannerError(
            f"start_cluster {start_cluster} is not a cluster (0..{m - 1})",
            field="start_cluster",
            value=start_cluster,
        )
    starts = groups[start_cluster] if start_nodes is None else np.asarray(start_nodes)
    cons = check_constraints(constraints, m, start_cluster)
    before = None if cons is None else cons.closure()

    def result(nodes: IntArray, c: float, method: str, optimal: bool) -> SequenceResult:
        return SequenceResult(
            order=tuple(int(v) for v in nodes),
            cost_s=float(c),
            method=method,
            optimal=optimal,
            closed=closed,
            generations=0,
            runtime_s=time.perf_counter() - t0,
            history=(),
            seed=params.seed,
        )

    if m == 1:
        return result(starts[:1], 0.0, "trivial", True)
    sizes = np.array([len(g) for g in groups])
    k0 = len(starts) if not closed else int(sizes.min())
    dp_work = m * k0 * float(sizes.max()) ** 2  # multiply-adds of one DP
    if (
        gtsp.exhaustive
        and math.factorial(m - 1) <= EXHAUSTIVE_MAX_ORDERS
        and math.factorial(m - 1) * dp_work <= EXHAUSTIVE_MAX_WORK
    ):
        nodes, c = exhaustive_gtsp(cost, cl, start_cluster, closed, start_nodes, cons)
        return result(nodes, c, "gtsp-exhaustive", True)

    rng = np.random.default_rng(params.seed)
    near = None if isinstance(cost, np.ndarray) else cost.near_clusters(NEAR_CLUSTERS)

    cheap = int(sizes.min()) <= _ANCHOR_MIN_CANDIDATES  # closed DPs cost little: never anchor

    def select(order: list[int], anchor: int | None) -> tuple[IntArray, float]:
        # Inside the loop a closed tour keeps its start candidate (``anchor``: one DP instead
        # of one per start candidate); the first and the last DP of a start free it.
        if anchor is None or cheap or not closed:
            return select_configurations(cost, groups, order, closed, start_nodes)
        return select_configurations(cost, groups, order, closed, np.array([anchor]))

    best_c = math.inf

    def improve(order: list[int], anchor: int | None = None) -> tuple[IntArray, float]:
        """Alternate DP / ATSP local search / re-insertion until nothing improves."""
        nodes, c = select(order, anchor)
        for _ in range(gtsp.max_iterations):
            improved = False
            anchor = int(nodes[0])
            sub_cons = None if cons is None else cons.relabel(cl[nodes])
            perm = _atsp_polish(cost[np.ix_(nodes, nodes)], closed, sub_cons)
            c1 = _order_cost(cost, nodes[perm], closed)
            if c1 < c - 1e-12:
                order = [int(cl[v]) for v in nodes[perm]]
                nodes, c = select(order, anchor)
                improved = True
            if near is None:
                nodes2, c2 = _reinsert(cost, groups, cl, nodes, closed, c, cons, before)  # type: ignore[arg-type]
            else:
                nodes2, c2 = _reinsert_near(cost, groups, cl, nodes, closed, c, near, cons, before)
            if c2 < c - 1e-12:
                order = [int(cl[v]) for v in nodes2]
                nodes, c = select(order, anchor)
                improved = True
            if not improved:
                if closed and c <= 1.02 * best_c:  # a promising tour: free its start candidate
                    nodes3, c3 = select([int(cl[v]) for v in nodes], None)
                    if c3 < c - 1e-12:
                        nodes, c = nodes3, c3
                        continue
                break
        return nodes, c

    if initial is not None:
        first = [int(cl[v]) for v in initial]
        if sorted(first) != list(range(m)) or first[0] != start_cluster:
            raise PlannerError(
                "initial must visit every cluster once, the start's first",
                field="initial",
                value=len(first),
            )
        if cons is not None and not cons.is_feasible(first):
            first = cons.repair(first).tolist()
    else:
        cm = cluster_matrix(cost, groups)
        seq = solve_sequence(
            cm,
            start=start_cluster,
            closed=closed,
            params=params,
            exact_max_n=exact_max_n,
            constraints=cons,
        )
        first = list(seq.order)
    best_nodes, best = improve(first)
    best_c = best
    # Restarts within a work budget (multiply-adds of the DPs: deterministic, unlike a clock).
    budget = gtsp.work_budget if initial is None else gtsp.work_budget / 4
    n_restarts = gtsp.restarts if initial is None else gtsp.warm_restarts
    n_restarts = max(1, min(n_restarts, int(budget // max(1.0, 4.0 * dp_work))))
    for _ in range(n_restarts):
        order = [int(cl[v]) for v in best_nodes]
        kicked = _double_bridge(order, rng)
        if cons is not None:
            kicked = cons.repair(kicked).tolist()
        nodes, c = improve(kicked)
        if c < best - 1e-12:
            best_nodes, best = nodes, c
            best_c = best
    return result(best_nodes, best, "gtsp-alternating", False)


def _reinsert_near(
    cost: Cost,
    groups: Sequence[IntArray],
    cl: IntArray,
    nodes: IntArray,
    closed: bool,
    c: float,
    near: tuple[IntArray, IntArray],
    cons: OrderConstraints | None = None,
    before: npt.NDArray[np.bool_] | None = None,
) -> tuple[IntArray, float]:
    """:func:`_reinsert` on a :class:`BlockCost`: each cluster tried only at the gaps after one
    of its nearest predecessor clusters or before one of its nearest successors (``near``:
    :meth:`BlockCost.near_clusters`), and at the end of an open path."""
    succ, pred = near
    nodes = nodes.copy()
    m = len(nodes)
    for pos in range(1, m):
        v = int(nodes[pos])
        cv = int(cl[v])
        prev = int(nodes[pos - 1])
        nxt = int(nodes[pos + 1]) if pos + 1 < m else (int(nodes[0]) if closed else -1)
        with np.errstate(invalid="ignore"):
            removed = cost[prev, v] + (cost[v, nxt] - cost[prev, nxt] if nxt >= 0 else 0.0)
        rest = np.delete(nodes, pos)
        u = rest
        w = np.roll(rest, -1)
        if not closed:
            w = w[:-1]
            u = u[:-1]
        gaps = np.flatnonzero(np.isin(cl[u], pred[cv]) | np.isin(cl[w], succ[cv]))
        if not closed:
            gaps = np.append(gaps, len(rest) - 1)  # the end of the path
        if cons is not None and before is not None:
            gaps = gaps[_feasible_gaps(cons, before, cl[rest], cv)[gaps]]
        if gaps.size == 0:
            continue
        cand = groups[cv]
        inner = gaps[gaps < len(u)]
        gu, gw = u[inner], w[inner]
        with np.errstate(invalid="ignore"):
            luw = np.asarray(cost[gu, gw], dtype=float)
            add = cost[np.ix_(gu, cand)] + cost[np.ix_(cand, gw)].T - luw[:, None]
        add[~np.isfinite(add) | ~np.isfinite(luw)[:, None]] = math.inf
        if inner.size < gaps.size:  # the end of an open path
            add = np.vstack([add, np.asarray(cost[rest[-1], cand], dtype=float)[None, :]])
        g, x = np.unravel_index(int(np.argmin(add)), add.shape)
        best_add = float(add[g, x])
        if not math.isfinite(best_add):
            continue
        gain = removed - best_add
        if not math.isnan(gain) and gain > 1e-12:
            nodes = np.insert(rest, int(gaps[g]) + 1, int(cand[x]))
            c = c - gain if math.isfinite(gain) else _order_cost(cost, nodes, closed)
    return nodes, _order_cost(cost, nodes, closed) if math.isfinite(c) else c


def _atsp_polish(
    sub: FloatArray, closed: bool, constraints: OrderConstraints | None = None
) -> IntArray:
    """(m,) a locally optimal order of the nodes of ``sub`` (start 0 first), from the identity:
    the sequencer's compiled local search (asymmetric-exact moves) on the fixed candidates;
    with ``constraints`` (over the rows of ``sub``; the identity is feasible) it keeps them."""
    from planner.sequencing.kernels import compiled

    m = sub.shape[0]
    if m < 4:
        return np.arange(m, dtype=np.int64)
    kern = compiled()
    work = penalized_matrix(sub)
    if not closed:
        work[:, 0] = 0.0  # an open path: a closed tour whose return arc is free
    np.fill_diagonal(work, 0.0)
    ranked = work.copy()
    np.fill_diagonal(ranked, np.inf)
    neigh = _neighbour_lists(ranked, min(_NEIGHBOURS, m - 1))
    t = np.arange(m, dtype=np.int64)
    eps = 1e-12 * m * max(1.0, float(work.max()))
    prec, gid = (_NO_PREC, _NO_GID) if constraints is None else constraints.kernel_arrays()
    kern.local_search(work, neigh, t, eps, prec, gid)
    kern.rotate(t, 0, np.empty(m, dtype=np.int64))
    return t


def _double_bridge(order: list[int], rng: np.random.Generator) -> list[int]:
    """A double-bridge kick of a cluster order (the start kept first)."""
    body = order[1:]
    if len(body) < 8:
        rng.shuffle(body)
        return [order[0], *body]
    a, b, c = sorted(rng.choice(np.arange(1, len(body)), size=3, replace=False).tolist())
    return [order[0], *body[:a], *body[b:c], *body[a:b], *body[c:]]


def _reinsert(
    cost: FloatArray,
    groups: Sequence[IntArray],
    cl: IntArray,
    nodes: IntArray,
    closed: bool,
    c: float,
    cons: OrderConstraints | None = None,
    before: npt.NDArray[np.bool_] | None = None,
) -> tuple[IntArray, float]:
    """First-improvement cluster re-insertion: each non-start cluster taken out and put back at
    the gap and with the candidate of least added time. Returns the nodes and their time.

    With order constraints (``cons`` over the clusters, ``before`` its closure) only the gaps
    that keep the cluster order feasible are tried."""
    nodes = nodes.copy()
    m = len(nodes)
    for pos in range(1, m):
        v = int(nodes[pos])
        prev = int(nodes[pos - 1])
        nxt = int(nodes[pos + 1]) if pos + 1 < m else (int(nodes[0]) if closed else -1)
        with np.errstate(invalid="ignore"):  # inf - inf: a move through an unusable pair
            removed = cost[prev, v] + (cost[v, nxt] - cost[prev, nxt] if nxt >= 0 else 0.0)
        rest = np.delete(nodes, pos)
        u = rest
        w = np.roll(rest, -1)
        if not closed:
            w = w[:-1]
            u = u[:-1]
        cand = groups[int(cl[v])]
        # Inserting candidate x between u and w adds cost[u, x] + cost[x, w] - cost[u, w]; a
        # gap whose own leg is unusable (inf) or that needs an unusable leg is no place.
        with np.errstate(invalid="ignore"):
            add = cost[np.ix_(u, cand)] + cost[np.ix_(cand, w)].T - cost[u, w][:, None]
        add[~np.isfinite(add) | ~np.isfinite(cost[u, w])[:, None]] = math.inf
        if not closed:  # or at the end of an open path
            tail = cost[rest[-1], cand][None, :]
            add = np.vstack([add, tail])
        if cons is not None and before is not None:  # row g: inserted at index g + 1 of rest
            add[~_feasible_gaps(cons, before, cl[rest], int(cl[v]))] = math.inf
        g, x = np.unravel_index(int(np.argmin(add)), add.shape)
        best_add = float(add[g, x])
        if not math.isfinite(best_add):
            continue
        gain = removed - best_add  # inf when the node's own legs are unusable: always repair
        if not math.isnan(gain) and gain > 1e-12:
            nodes = np.insert(rest, int(g) + 1, int(cand[x]))
            c = c - gain if math.isfinite(gain) else order_cost(cost, nodes, closed=closed)
    return nodes, float(order_cost(cost, nodes, closed=closed)) if math.isfinite(c) else c


def _feasible_gaps(
    cons: OrderConstraints, before: npt.NDArray[np.bool_], rest: IntArray, c: int
) -> npt.NDArray[np.bool_]:
    """(L,) where cluster ``c`` may go back into the feasible cluster order ``rest`` (L
    clusters, the start first): entry g is the insertion at index g + 1 (after ``rest[g]``)."""
    size = rest.size
    ins = np.arange(1, size + 1)  # insertion indices
    ok = np.ones(size, dtype=bool)
    preds = np.flatnonzero(before[rest, c])
    if preds.size:
        ok &= ins > preds.max()
    succs = np.flatnonzero(before[c, rest])
    if succs.size:
        ok &= ins <= succs.min()
    gid = cons.group_of()
    g = gid[rest]
    mine = np.flatnonzero(g == gid[c]) if gid[c] >= 0 else np.empty(0, dtype=np.int64)
    if mine.size:  # next to or inside the rest of its group
        ok &= (ins >= mine.min()) & (ins <= mine.max() + 1)
    else:  # never inside a group's block
        inside = np.zeros(size, dtype=bool)
        inside[:-1] = (g[:-1] >= 0) & (g[:-1] == g[1:])
        ok &= ~inside
    return ok
