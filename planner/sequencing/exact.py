"""Exact sequencing for small task sets: Held-Karp dynamic programming and brute force.

Both solve the same problem as :func:`planner.sequencing.sequencer.solve_sequence`: the order of the
task points that minimizes the summed transfer time ``sum(T[order[k], order[k + 1]])`` on an
asymmetric time matrix ``T`` (s), starting at a fixed node, either as an open path (visit every
node once, end anywhere) or as a closed tour (return to the start). The diagonal of ``T`` is
ignored; ``+inf`` marks a pair whose transfer failed.

* :func:`held_karp` — the O(2^n n^2) dynamic program, vectorized with numpy over each layer of
  subsets of equal size; about 0.1 s and 40 MB at n = 16, its limit (:data:`HELD_KARP_MAX_N`).
* :func:`brute_force` — every permutation, n <= :data:`BRUTE_FORCE_MAX_N`; for tests.

Both take order constraints (:class:`~planner.sequencing.constraints.OrderConstraints`:
precedence, contiguous groups, an order of groups) and then return the optimum over the
feasible orders: the dynamic program extends a subset only by a node whose predecessors are
all in it, and a path that ends inside an unfinished group only by a node of that group.

Infinite entries are replaced by a finite penalty larger than any finite tour, so an order that
uses the fewest failed pairs is preferred; if even the best order needs one, its returned cost
is ``inf`` (no error: the caller reports it).

The matrix checks shared with the sequencer live here too (:func:`check_cost_matrix`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planner.exceptions import SequencingError
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.sequencing.constraints import OrderConstraints

__all__ = [
    "BRUTE_FORCE_MAX_N",
    "HELD_KARP_MAX_N",
    "brute_force",
    "check_constraints",
    "check_cost_matrix",
    "check_start",
    "feasible_rows",
    "held_karp",
    "order_cost",
    "penalized_matrix",
]

HELD_KARP_MAX_N = 16
"""Largest number of nodes :func:`held_karp` accepts (2^15 subsets of the non-start nodes)."""

BRUTE_FORCE_MAX_N = 9
"""Largest number of nodes :func:`brute_force` accepts (8! = 40320 orders)."""


def check_cost_matrix(cost_s: npt.ArrayLike) -> FloatArray:
    """Validate a transfer-time matrix and return it as a float64 array (a copy).

    Parameters
    ----------
    cost_s
        (n, n) transfer times, s: ``cost_s[i, j]`` is the time from node i to node j. Entries off
        the diagonal must be >= 0 and finite, or ``+inf`` for a failed pair; the diagonal is
        ignored (it may hold anything, NaN included).

    Returns
    -------
    FloatArray
        (n, n) copy of the matrix with a zero diagonal.

    Raises
    ------
    SequencingError
        If the input is not a square 2-D numeric array with n >= 1, or an off-diagonal entry is
        NaN, negative or ``-inf`` (the message names the index ``(i, j)`` and the value).
    """
    try:
        arr = np.array(cost_s, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SequencingError(
            f"cost_s must be a square numeric matrix: {exc}", field="cost_s"
        ) from None
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] < 1:
        raise SequencingError(
            f"cost_s must be a square (n, n) matrix with n >= 1, got shape {arr.shape}",
            field="cost_s",
            value=arr.shape,
        )
    n = arr.shape[0]
    np.fill_diagonal(arr, 0.0)
    bad = np.isnan(arr) | (arr < 0.0)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        val = float(arr[i, j])
        raise SequencingError(
            f"cost_s[{i}, {j}] is {val!r}: transfer times must be >= 0 s, or +inf for a failed "
            f"pair ({int(bad.sum())} bad entr{'y' if bad.sum() == 1 else 'ies'} of {n}x{n})",
            field=f"cost_s[{i}, {j}]",
            index=i,
            value=val,
        )
    return arr


def check_start(start: Any, n: int) -> int:
    """Validate a start node index for an (n, n) matrix and return it as ``int``.

    Raises
    ------
    SequencingError
        If ``start`` is not an integer in ``[0, n)``.
    """
    if isinstance(start, bool) or not isinstance(start, int | np.integer) or not 0 <= start < n:
        raise SequencingError(
            f"start must be a node index in [0, {n}), got {start!r}", field="start", value=start
        )
    return int(start)


def penalized_matrix(cost_s: FloatArray) -> FloatArray:
    """Replace ``+inf`` entries by a finite penalty larger than any tour of finite entries.

    Parameters
    ----------
    cost_s
        (n, n) validated matrix (:func:`check_cost_matrix`).

    Returns
    -------
    FloatArray
        (n, n) copy where each infinite entry is ``2 n max_finite + 1`` s, so that an order with
        fewer infinite entries always costs less than one with more.
    """
    out = np.array(cost_s, dtype=np.float64)
    inf = np.isinf(out)
    if inf.any():
        finite = out[~inf]
        top = float(finite.max()) if finite.size else 0.0
        out[inf] = 2.0 * out.shape[0] * top + 1.0
    return out


def order_cost(cost_s: FloatArray, order: Sequence[int] | IntArray, *, closed: bool) -> float:
    """Summed cost of a visiting order on a validated matrix, without checking the order.

    Parameters
    ----------
    cost_s
        (n, n) matrix, s.
    order
        (m,) node indices in visiting order.
    closed
        Add the arc from the last node back to the first (not for a single node).

    Returns
    -------
    float
        Summed cost, s (``inf`` if any arc is infinite).
    """
    idx = np.asarray(order, dtype=np.int64)
    if idx.size < 2:
        return 0.0
    total = float(cost_s[idx[:-1], idx[1:]].sum())
    if closed:
        total += float(cost_s[idx[-1], idx[0]])
    return total


def _prepare(cost_s: npt.ArrayLike, start: Any, max_n: int, name: str) -> tuple[FloatArray, int]:
    cost = check_cost_matrix(cost_s)
    n = cost.shape[0]
    start = check_start(start, n)
    if n > max_n:
        raise SequencingError(
            f"{name} is limited to n <= {max_n} nodes, got n = {n} "
            "(use planner.sequencing.sequencer.solve_sequence, which switches to the genetic "
            "algorithm)",
            field="cost_s",
            value=n,
        )
    return cost, start


def held_karp(
    cost_s: npt.ArrayLike,
    *,
    start: int = 0,
    closed: bool = False,
    constraints: OrderConstraints | None = None,
) -> tuple[tuple[int, ...], float]:
    """Optimal visiting order by Held-Karp dynamic programming.

    ``dp[S, j]`` is the cheapest path that leaves ``start``, visits exactly the non-start nodes
    in subset ``S`` and ends at ``j`` in ``S``; the subsets are processed in layers of equal size,
    each layer one vectorized numpy step. Ties are broken towards lower node indices, so the
    result is deterministic.

    Parameters
    ----------
    cost_s
        (n, n) transfer times, s (see :func:`check_cost_matrix`), n <= :data:`HELD_KARP_MAX_N`.
    start
        Index of the first node.
    closed
        Minimize the closed tour (return arc to ``start`` included) instead of the open path.
    constraints
        Order constraints over the n nodes (read from the start; the return arc orders
        nothing): the optimum over the feasible orders. ``None``: unconstrained.

    Returns
    -------
    order
        n node indices, ``order[0] == start``; a closed tour does not repeat the start.
    cost_s
        Its cost on the input matrix, s; ``inf`` if every order uses an infinite entry.

    Raises
    ------
    SequencingError
        On an invalid matrix or start, n > :data:`HELD_KARP_MAX_N`, constraints over another
        number of nodes, or a start that the constraints do not allow first (field
        ``"start"``).
    """
    cost, start = _prepare(cost_s, start, HELD_KARP_MAX_N, "held_karp")
    n = cost.shape[0]
    constraints = check_constraints(constraints, n, start)
    if n == 1:
        return (start,), 0.0
    work = penalized_matrix(cost)
    others = np.array([k for k in range(n) if k != start], dtype=np.int64)
    m = n - 1
    inner = work[np.ix_(others, others)]
    n_sets = 1 << m
    dp = np.full((n_sets, m), np.inf)
    parent = np.full((n_sets, m), -1, dtype=np.int8)
    singles = 1 << np.arange(m, dtype=np.int64)
    dp[singles, np.arange(m)] = work[start, others]

    masks = np.arange(n_sets, dtype=np.int64)
    members = (masks[:, None] >> np.arange(m, dtype=np.int64)) & 1
    size = members.sum(axis=1)
    rules = None if constraints is None else _DPRules(constraints, start, others)
    if rules is not None:
        dp[singles[~rules.first_ok], np.flatnonzero(~rules.first_ok)] = np.inf
    for k in range(1, m):
        layer = masks[size == k]
        cur = dp[layer]  # (L, m): inf where the end node is not in the subset
        cand = cur[:, :, None] + inner[None, :, :]  # (L, m_from, m_to)
        if rules is not None:
            cand[rules.blocked(layer)] = np.inf
        best_from = cand.argmin(axis=1)
        best = np.take_along_axis(cand, best_from[:, None, :], axis=1)[:, 0, :]
        rows, ends = np.nonzero(members[layer] == 0)
        grown = layer[rows] | singles[ends]
        dp[grown, ends] = best[rows, ends]
        parent[grown, ends] = best_from[rows, ends]

    full = n_sets - 1
    final = dp[full] + (work[others, start] if closed else 0.0)
    end = int(np.argmin(final))
    path = [end]
    mask = full
    while parent[mask, end] >= 0:
        prev = int(parent[mask, end])
        mask ^= 1 << end
        end = prev
        path.append(end)
    order = (start, *(int(others[j]) for j in reversed(path)))
    return order, order_cost(cost, order, closed=closed)


def brute_force(
    cost_s: npt.ArrayLike,
    *,
    start: int = 0,
    closed: bool = False,
    constraints: OrderConstraints | None = None,
) -> tuple[tuple[int, ...], float]:
    """Optimal visiting order by enumerating every permutation (a test oracle).

    Parameters
    ----------
    cost_s
        (n, n) transfer times, s, n <= :data:`BRUTE_FORCE_MAX_N`.
    start
        Index of the first node.
    closed
        Minimize the closed tour instead of the open path.
    constraints
        Order constraints: only the feasible permutations are enumerated.

    Returns
    -------
    order
        n node indices starting with ``start`` (the lexicographically first optimum).
    cost_s
        Its cost on the input matrix, s (``inf`` if every order uses an infinite entry).

    Raises
    ------
    SequencingError
        On an invalid matrix or start, n > :data:`BRUTE_FORCE_MAX_N`, or constraints that do
        not fit (as :func:`held_karp`).
    """
    cost, start = _prepare(cost_s, start, BRUTE_FORCE_MAX_N, "brute_force")
    n = cost.shape[0]
    constraints = check_constraints(constraints, n, start)
    if n == 1:
        return (start,), 0.0
    work = penalized_matrix(cost)
    others = [k for k in range(n) if k != start]
    perms = np.array(list(itertools.permutations(others)), dtype=np.int64)
    full = np.concatenate([np.full((perms.shape[0], 1), start, dtype=np.int64), perms], axis=1)
    if constraints is not None:
        full = full[feasible_rows(constraints, full)]
    totals = work[full[:, :-1], full[:, 1:]].sum(axis=1)
    if closed:
        totals = totals + work[full[:, -1], start]
    best = int(np.argmin(totals))
    order = tuple(int(k) for k in full[best])
    total = order_cost(cost, order, closed=closed)
    return order, (total if math.isfinite(total) else math.inf)


def check_constraints(
    constraints: OrderConstraints | None, n: int, start: int
) -> OrderConstraints | None:
    """Validate a solver's ``constraints`` argument for an (n, n) matrix and a start.

    Returns ``None`` for ``None`` or a set that constrains nothing (the unconstrained path,
    unchanged), else the constraints.

    Raises
    ------
    SequencingError
        Not an :class:`~planner.sequencing.constraints.OrderConstraints` (field
        ``"constraints"``), over another number of nodes (``"constraints.n"``), or the start
        cannot be first (``"start"``, naming the nodes that must precede it).
    """
    if constraints is None:
        return None
    from planner.sequencing.constraints import OrderConstraints

    if not isinstance(constraints, OrderConstraints):
        raise SequencingError(
            f"constraints must be an OrderConstraints, got {type(constraints).__name__}",
            field="constraints",
        )
    if constraints.n != n:
        raise SequencingError(
            f"constraints are over {constraints.n} nodes, the matrix has {n}",
            field="constraints.n",
            value=constraints.n,
        )
    constraints.check_start(start)
    return None if constraints.is_empty else constraints


def feasible_rows(constraints: OrderConstraints, orders: IntArray) -> npt.NDArray[np.bool_]:
    """(P,) which rows of the (P, n) ``orders`` (each a permutation, read from its first
    node) honour every constraint: vectorized, for exhaustive searches."""
    pos = np.empty_like(orders)
    rows = np.arange(orders.shape[0])[:, None]
    pos[rows, orders] = np.arange(orders.shape[1])[None, :]
    ok = np.ones(orders.shape[0], dtype=bool)
    for i, j in constraints.before:
        ok &= pos[:, i] < pos[:, j]
    spans = []
    for members in constraints.groups:
        p = pos[:, list(members)]
        lo, hi = p.min(axis=1), p.max(axis=1)
        spans.append((lo, hi))
        ok &= hi - lo == len(members) - 1
    for a, b in constraints.group_order:
        ok &= spans[a][1] < spans[b][0]
    return ok


class _DPRules:
    """The constraints as masks over Held-Karp's subsets of the non-start nodes ``others``."""

    def __init__(self, constraints: OrderConstraints, start: int, others: IntArray) -> None:
        m = others.size
        local = {int(x): k for k, x in enumerate(others)}
        pred = constraints.closure()
        # pred_mask[j]: the non-start nodes that must precede others[j], as a bitmask.
        self.pred_mask = np.zeros(m, dtype=np.int64)
        for j, x in enumerate(others):
            for i in np.flatnonzero(pred[:, x]):
                if int(i) != start:
                    self.pred_mask[j] |= 1 << local[int(i)]
        gid = constraints.group_of()
        g_others = gid[others]
        # group_mask[j]: the non-start nodes of others[j]'s group (0 outside every group).
        self.group_mask = np.zeros(m, dtype=np.int64)
        for j in range(m):
            if g_others[j] >= 0:
                same = np.flatnonzero(g_others == g_others[j])
                self.group_mask[j] = int(sum(1 << int(k) for k in same))
        self.same = (g_others[:, None] == g_others[None, :]) & (g_others[:, None] >= 0)
        # The first node after the start: its predecessors are the start only, and if the
        # start's group has other nodes, it is one of them.
        self.first_ok = self.pred_mask == 0
        g0 = int(gid[start])
        if g0 >= 0 and np.any(g_others == g0):
            self.first_ok &= g_others == g0

    def blocked(self, layer: IntArray) -> npt.NDArray[np.bool_]:
        """(L, m_from, m_to): extensions of the subsets ``layer`` that break a constraint."""
        missing = ~layer[:, None]  # (L, 1) the nodes not yet visited
        pred_ok = (self.pred_mask[None, :] & missing) == 0  # (L, m_to)
        unfinished = (self.group_mask[None, :] & missing) != 0  # (L, m_from): group left open
        out: npt.NDArray[np.bool_] = ~pred_ok[:, None, :] | (
            unfinished[:, :, None] & ~self.same[None, :, :]
        )
        return out
