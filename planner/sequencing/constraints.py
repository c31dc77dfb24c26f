"""Order constraints of a visiting order: precedence, contiguous groups, an order of groups.

Real programs carry order constraints: tack or pilot holes before the rest, a group of holes
with one drill bit before the tool change, a region finished before a clamp moves. In the
sequencing literature these are the precedence-constrained (sequential ordering) TSP and the
clustered TSP. :class:`OrderConstraints` states them over the node indices ``0 .. n - 1`` of the
matrix a sequencer sees:

* ``before``: pairs ``(i, j)``, node i is visited before node j (not necessarily right before);
* ``groups``: tuples of nodes visited contiguously (the order does not leave a group before
  every node of it is visited); a node is in at most one group;
* ``group_order``: pairs ``(a, b)`` of group indices, every node of group a before every node of
  group b.

An order is read **from its start** (``order[0]``), for open paths and closed tours alike: in a
closed tour with a fixed start, "before" means along the tour from the start, and the return
arc to the start orders nothing (a group is contiguous in the order as listed, it does not wrap
around the start).

Construction validates (out-of-range indices, a node in two groups, a cycle, each a
:class:`~planner.exceptions.SequencingError` whose ``field`` and ``value`` name the constraint
and the nodes); :meth:`OrderConstraints.check_start` says whether a start node may be first.
The derived relation (:meth:`OrderConstraints.closure`) is transitive and *lifted* over groups:
with contiguity, ``i`` in group A before ``j`` outside it means all of A before ``j`` (and
likewise into a group), so an order is feasible exactly when it is contiguous on every group
and respects that relation. Feasibility checks, a repair (a stable topological sort guided by
the positions, the identity on a feasible order) and a constrained nearest-neighbour order
are the helpers the sequencers (:mod:`~planner.sequencing.sequencer`,
:mod:`~planner.sequencing.exact`, :mod:`~planner.sequencing.gtsp`) use.
"""

from __future__ import annotations

import functools
import heapq
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from planner.exceptions import SequencingError
from planner.types import IntArray

__all__ = ["OrderConstraints", "Violation"]


@dataclass(frozen=True, slots=True)
class Violation:
    """One constraint an order breaks.

    Attributes
    ----------
    field
        ``"before"``, ``"groups"`` or ``"group_order"``: the constraint list.
    index
        Index of the broken entry in that list.
    nodes
        ``(i, j)`` for ``before`` (i came after j); the group's nodes for ``groups``; the two
        group indices ``(a, b)`` for ``group_order``.
    """

    field: str
    index: int
    nodes: tuple[int, ...]

    def __str__(self) -> str:
        if self.field == "before":
            return f"before[{self.index}]: node {self.nodes[0]} must come before {self.nodes[1]}"
        if self.field == "groups":
            return f"groups[{self.index}]: nodes {list(self.nodes)} are not contiguous"
        a, b = self.nodes
        return f"group_order[{self.index}]: group {a} must come before group {b}"


class _Model:
    """The derived form of a constraint set (built once per :class:`OrderConstraints`)."""

    def __init__(self, c: OrderConstraints) -> None:
        n = c.n
        n_groups = len(c.groups)
        gid = np.full(n, -1, dtype=np.int64)
        for g, members in enumerate(c.groups):
            gid[list(members)] = g
        self.gid = gid
        # Super nodes: the groups 0 .. G-1, then every node outside a group.
        sid = np.empty(n, dtype=np.int64)
        members_of: list[list[int]] = [list(g) for g in c.groups]
        for x in range(n):
            if gid[x] >= 0:
                sid[x] = gid[x]
            else:
                sid[x] = len(members_of)
                members_of.append([x])
        self.sid = sid
        self.members = members_of
        n_super = len(members_of)
        succ: list[set[int]] = [set() for _ in range(n_super)]
        int_succ: list[list[int]] = [[] for _ in range(n)]
        int_indeg = np.zeros(n, dtype=np.int64)
        for i, j in c.before:
            a, b = int(sid[i]), int(sid[j])
            if a != b:
                succ[a].add(b)
            elif j not in int_succ[i]:
                int_succ[i].append(j)
                int_indeg[j] += 1
        for a, b in c.group_order:
            succ[a].add(b)
        cycle = _find_cycle([sorted(s) for s in succ])
        if cycle is not None:
            parts = [
                f"groups[{s}] {members_of[s]}" if s < n_groups else f"node {members_of[s][0]}"
                for s in cycle
            ]
            nodes = sorted({x for s in cycle[:-1] for x in members_of[s]})
            raise SequencingError(
                "the order constraints cannot all hold (a group is contiguous, so what one of "
                f"its nodes must precede or follow, the whole group must): {' -> '.join(parts)}",
                field="groups",
                value=nodes,
            )
        self.super_succ = [sorted(s) for s in succ]
        self.super_indeg = np.zeros(n_super, dtype=np.int64)
        for targets in self.super_succ:
            self.super_indeg[targets] += 1
        self.int_succ = int_succ
        self.int_indeg = int_indeg
        # The lifted transitive closure, as bitsets of predecessors (Python ints).
        topo = _topological(self.super_succ, self.super_indeg)
        anc = [0] * n_super  # super-node ancestors' nodes
        block = [sum(1 << x for x in members_of[s]) for s in range(n_super)]
        for s in topo:
            for t in self.super_succ[s]:
                anc[t] |= anc[s] | block[s]
        inner = [0] * n  # ancestors inside the own group
        for members in c.groups:
            local = _topological_nodes(members, int_succ, int_indeg)
            for x in local:
                for y in int_succ[x]:
                    inner[y] |= inner[x] | (1 << x)
        self.pred = [anc[int(sid[x])] | inner[x] for x in range(n)]

    def kernel_arrays(self, n: int) -> tuple[IntArray, IntArray]:
        """(n, W) int64 predecessor bitsets (W = 0 without any precedence) and (n,) group ids."""
        words = (n + 63) // 64 if any(self.pred) else 0
        bits = np.zeros((n, words), dtype=np.uint64)
        mask = (1 << 64) - 1
        for x, p in enumerate(self.pred):
            for w in range(words):
                bits[x, w] = (p >> (64 * w)) & mask
        return bits.view(np.int64), self.gid.copy()


@dataclass(frozen=True)
class OrderConstraints:
    """Precedence, contiguous groups and an order of groups over the nodes ``0 .. n - 1``.

    Attributes
    ----------
    n
        Number of nodes (the size of the matrix the sequencer sees), >= 1.
    before
        ``(i, j)`` pairs: node i is visited before node j.
    groups
        Tuples of nodes, each visited contiguously; a node is in at most one group.
    group_order
        ``(a, b)`` pairs of indices into ``groups``: group a before group b.

    Sequences of any integers are accepted and stored as tuples of ``int``.

    Raises
    ------
    SequencingError
        On a malformed entry or an index out of range (``field`` ``"before[k]"``,
        ``"groups[g]"`` or ``"group_order[k]"``), a node in two groups (``"groups[g]"``, the
        node), a cycle of ``before`` (``"before"``, ``value`` the nodes along it, the first
        repeated at the end), a cycle of ``group_order`` (``"group_order"``, the groups), or
        constraints that contradict only through a group's contiguity (``"groups"``, the
        nodes involved).
    """

    n: int
    before: tuple[tuple[int, int], ...] = ()
    groups: tuple[tuple[int, ...], ...] = ()
    group_order: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        n = self.n
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise SequencingError(f"n must be an integer >= 1, got {n!r}", field="n", value=n)
        object.__setattr__(self, "n", int(n))
        before = tuple(
            _pair(p, f"before[{k}]", n, "node") for k, p in enumerate(_seq(self.before, "before"))
        )
        groups: list[tuple[int, ...]] = []
        owner: dict[int, int] = {}
        for g, members in enumerate(_seq(self.groups, "groups")):
            name = f"groups[{g}]"
            nodes = tuple(_index(x, name, n, "node") for x in _seq(members, name))
            if not nodes:
                raise SequencingError(f"{name} is empty", field=name, index=g, value=[])
            for x in nodes:
                if x in owner:
                    where = "twice" if owner[x] == g else f"also in groups[{owner[x]}]"
                    raise SequencingError(
                        f"{name}: node {x} is {where} (a node is in at most one group)",
                        field=name,
                        index=g,
                        value=x,
                    )
                owner[x] = g
            groups.append(nodes)
        order = tuple(
            _pair(p, f"group_order[{k}]", len(groups), "group")
            for k, p in enumerate(_seq(self.group_order, "group_order"))
        )
        object.__setattr__(self, "before", before)
        object.__setattr__(self, "groups", tuple(groups))
        object.__setattr__(self, "group_order", order)
        for field, pairs, what in (("before", before, "node"), ("group_order", order, "group")):
            size = n if field == "before" else len(groups)
            adj: list[list[int]] = [[] for _ in range(size)]
            for i, j in pairs:
                adj[i].append(j)
            cycle = _find_cycle(adj)
            if cycle is not None:
                path = " -> ".join(str(x) for x in cycle)
                raise SequencingError(
                    f"{field} has a cycle: {what}s {path} (each would come before itself)",
                    field=field,
                    value=cycle,
                )
        _ = self._model  # the contracted check: contradictions through contiguity

    # ----------------------------------------------------------------------------------------
    # Derived forms

    @functools.cached_property
    def _model(self) -> _Model:
        return _Model(self)

    @property
    def is_empty(self) -> bool:
        """``True`` when nothing is constrained (no pair, no group of two or more nodes)."""
        return not self.before and not self.group_order and all(len(g) < 2 for g in self.groups)

    def predecessors(self, node: int) -> tuple[int, ...]:
        """The nodes that must come before ``node`` (the lifted transitive closure), sorted."""
        p = self._model.pred[_index(node, "node", self.n, "node")]
        return tuple(x for x in range(self.n) if p >> x & 1)

    def closure(self) -> npt.NDArray[np.bool_]:
        """(n, n) ``M[i, j]``: node i must come before node j.

        Transitive, and lifted over groups (what one node of a group must precede or follow,
        the whole group must); an order is feasible iff it respects ``M`` and every group is
        contiguous.
        """
        out = np.zeros((self.n, self.n), dtype=bool)
        for j, p in enumerate(self._model.pred):
            for i in range(self.n):
                if p >> i & 1:
                    out[i, j] = True
        return out

    def group_of(self) -> IntArray:
        """(n,) the group index of every node, -1 outside every group."""
        return self._model.gid.copy()

    def relabel(self, labels: Sequence[int] | IntArray) -> OrderConstraints:
        """The same constraints over new indices: new node k is old node ``labels[k]``.

        ``labels`` is a permutation of ``range(n)`` (e.g. the nodes of a sub-matrix in its row
        order); raises :class:`SequencingError` otherwise.
        """
        idx = self._check_order(labels, "labels")
        inv = np.empty(self.n, dtype=np.int64)
        inv[idx] = np.arange(self.n)
        return OrderConstraints(
            self.n,
            before=tuple((int(inv[i]), int(inv[j])) for i, j in self.before),
            groups=tuple(tuple(int(inv[x]) for x in g) for g in self.groups),
            group_order=self.group_order,
        )

    def kernel_arrays(self) -> tuple[IntArray, IntArray]:
        """The compiled local search's form: (n, W) int64 bitsets of every node's predecessors
        (bit ``x % 64`` of word ``x // 64``; W = 0 when nothing precedes anything) and the (n,)
        group of every node (-1: none)."""
        return self._model.kernel_arrays(self.n)

    # ----------------------------------------------------------------------------------------
    # Checks

    def check_start(self, start: int) -> None:
        """Raise :class:`SequencingError` (field ``"start"``) if ``start`` cannot be first.

        The start must have no predecessor in the lifted closure: no ``before`` into it, none
        into its group from outside, no group ordered before its group. Every other start has a
        feasible order (open or closed: an order is read from its start).
        """
        start = _index(start, "start", self.n, "node")
        pred = self.predecessors(start)
        if pred:
            g = int(self._model.gid[start])
            why = f" (node {start} is in groups[{g}])" if g >= 0 else ""
            raise SequencingError(
                f"the start node {start} cannot be visited first: nodes {list(pred)} must come "
                f"before it{why}",
                field="start",
                index=start,
                value=list(pred),
            )

    def violations(self, order: Sequence[int] | IntArray) -> tuple[Violation, ...]:
        """Every constraint ``order`` breaks (empty: feasible); ``order`` is read from
        ``order[0]`` and must be a permutation of ``range(n)``."""
        idx = self._check_order(order, "order")
        pos = np.empty(self.n, dtype=np.int64)
        pos[idx] = np.arange(self.n)
        out: list[Violation] = []
        for k, (i, j) in enumerate(self.before):
            if pos[i] > pos[j]:
                out.append(Violation("before", k, (i, j)))
        spans = []
        for g, members in enumerate(self.groups):
            p = pos[list(members)]
            lo, hi = int(p.min()), int(p.max())
            spans.append((lo, hi))
            if hi - lo != len(members) - 1:
                out.append(Violation("groups", g, members))
        for k, (a, b) in enumerate(self.group_order):
            if spans[a][1] > spans[b][0]:
                out.append(Violation("group_order", k, (a, b)))
        return tuple(out)

    def is_feasible(self, order: Sequence[int] | IntArray) -> bool:
        """Whether ``order`` (read from ``order[0]``) honours every constraint."""
        return not self.violations(order)

    # ----------------------------------------------------------------------------------------
    # Feasible orders

    def repair(self, order: Sequence[int] | IntArray) -> IntArray:
        """A feasible order close to ``order``: a stable topological sort guided by positions.

        Blocks (a group, or a node outside every group) are emitted in the order of their
        earliest position in ``order`` among those whose predecessors are all emitted, each
        group's nodes in the same way; a feasible order is returned unchanged, and
        ``order[0]`` stays first (it must be a valid start, :meth:`check_start`).

        Returns
        -------
        IntArray
            (n,) the repaired order.
        """
        idx = self._check_order(order, "order")
        self.check_start(int(idx[0]))
        pos = np.empty(self.n, dtype=np.int64)
        pos[idx] = np.arange(self.n)
        m = self._model
        key = [int(pos[members].min()) for members in m.members]
        indeg = m.super_indeg.tolist()
        heap = [(key[s], s) for s in range(len(m.members)) if indeg[s] == 0]
        heapq.heapify(heap)
        out = np.empty(self.n, dtype=np.int64)
        w = 0
        int_indeg = m.int_indeg.tolist()
        while heap:
            _, s = heapq.heappop(heap)
            members = m.members[s]
            if len(members) == 1:
                out[w] = members[0]
                w += 1
            else:
                inner = [(int(pos[x]), x) for x in members if int_indeg[x] == 0]
                heapq.heapify(inner)
                while inner:
                    _, x = heapq.heappop(inner)
                    out[w] = x
                    w += 1
                    for y in m.int_succ[x]:
                        int_indeg[y] -= 1
                        if int_indeg[y] == 0:
                            heapq.heappush(inner, (int(pos[y]), y))
            for t in m.super_succ[s]:
                indeg[t] -= 1
                if indeg[t] == 0:
                    heapq.heappush(heap, (key[t], t))
        assert w == self.n  # the super graph is acyclic (validated)
        return out

    def nearest_neighbour(self, cost_s: npt.ArrayLike, start: int) -> IntArray:
        """A feasible order from ``start``, each step to the cheapest node allowed next.

        A node is allowed when its predecessors are visited; inside a group that is not
        finished, only the group's nodes are. Ties go to the lower index. The constrained
        form of the nearest-neighbour tour (a baseline's order: pass a distance matrix).

        Parameters
        ----------
        cost_s
            (n, n) costs (the diagonal ignored; ``inf`` allowed).
        start
            The first node (:meth:`check_start`).

        Returns
        -------
        IntArray
            (n,) the order, ``start`` first.
        """
        cost = np.asarray(cost_s, dtype=np.float64)
        if cost.shape != (self.n, self.n):
            raise SequencingError(
                f"cost_s must be ({self.n}, {self.n}), got shape {cost.shape}",
                field="cost_s",
                value=cost.shape,
            )
        self.check_start(start)
        m = self._model
        n = self.n
        indeg = m.super_indeg.copy()
        int_indeg = m.int_indeg.copy()
        avail = np.zeros(n, dtype=bool)
        left = np.array([len(members) for members in m.members], dtype=np.int64)

        def open_block(s: int) -> None:
            for x in m.members[s]:
                if int_indeg[x] == 0:
                    avail[x] = True

        for ready in np.flatnonzero(indeg == 0):
            open_block(int(ready))
        out = np.empty(n, dtype=np.int64)
        x = int(start)
        inside = -1  # the super node of the unfinished group we are in
        for k in range(n):
            if k:
                allowed = avail if inside < 0 else avail & (m.sid == inside)
                cand = np.flatnonzero(allowed)
                x = int(cand[np.argmin(cost[out[k - 1], cand])])
            out[k] = x
            avail[x] = False
            s = int(m.sid[x])
            for y in m.int_succ[x]:
                int_indeg[y] -= 1
                if int_indeg[y] == 0:
                    avail[y] = True
            left[s] -= 1
            inside = s if left[s] > 0 else -1
            if left[s] == 0:
                for t in m.super_succ[s]:
                    indeg[t] -= 1
                    if indeg[t] == 0:
                        open_block(t)
        return out

    def _check_order(self, order: Sequence[int] | IntArray, field: str) -> IntArray:
        try:
            arr = np.asarray(order)
        except (TypeError, ValueError):
            arr = np.empty(0)
        ok = bool(arr.ndim == 1 and arr.size == self.n and np.issubdtype(arr.dtype, np.integer))
        idx = arr.astype(np.int64) if ok else np.empty(0, dtype=np.int64)
        if ok:
            ok = bool(idx.min() >= 0 and idx.max() < self.n and np.unique(idx).size == self.n)
        if not ok:
            raise SequencingError(
                f"{field} must be a permutation of range({self.n}), got {order!r}",
                field=field,
                value=order,
            )
        return idx


def _seq(x: Any, field: str) -> Sequence[Any]:
    if isinstance(x, str | bytes) or not isinstance(x, Sequence | np.ndarray):
        raise SequencingError(f"{field} must be a sequence, got {x!r}", field=field, value=x)
    return list(x)


def _index(x: Any, field: str, n: int, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int | np.integer) or not 0 <= x < n:
        raise SequencingError(
            f"{field}: {x!r} is not a {what} index in [0, {n})", field=field, value=x
        )
    return int(x)


def _pair(p: Any, field: str, n: int, what: str) -> tuple[int, int]:
    items = _seq(p, field)
    if len(items) != 2:
        raise SequencingError(
            f"{field} must be a pair ({what} a, {what} b), got {p!r}", field=field, value=p
        )
    a, b = (_index(x, field, n, what) for x in items)
    if a == b:
        raise SequencingError(
            f"{field}: {what} {a} cannot come before itself", field=field, value=[a, a]
        )
    return a, b


def _find_cycle(adj: Sequence[Sequence[int]]) -> list[int] | None:
    """A directed cycle of the graph ``adj`` (successor lists) as ``[v0, v1, ..., v0]``, or
    ``None``; iterative depth-first search, vertices in index order (deterministic)."""
    n = len(adj)
    colour = [0] * n  # 0 new, 1 on the stack, 2 done
    for root in range(n):
        if colour[root]:
            continue
        stack = [(root, 0)]
        path = [root]
        colour[root] = 1
        while stack:
            v, k = stack[-1]
            if k < len(adj[v]):
                stack[-1] = (v, k + 1)
                w = adj[v][k]
                if colour[w] == 1:
                    return [*path[path.index(w) :], w]
                if colour[w] == 0:
                    colour[w] = 1
                    stack.append((w, 0))
                    path.append(w)
            else:
                colour[v] = 2
                stack.pop()
                path.pop()
    return None


def _topological(succ: Sequence[Sequence[int]], indeg: IntArray) -> list[int]:
    deg = indeg.tolist()
    ready = [v for v in range(len(succ)) if deg[v] == 0]
    out = []
    while ready:
        v = ready.pop()
        out.append(v)
        for w in succ[v]:
            deg[w] -= 1
            if deg[w] == 0:
                ready.append(w)
    return out


def _topological_nodes(
    members: Sequence[int], succ: Sequence[Sequence[int]], indeg: IntArray
) -> list[int]:
    deg = {x: int(indeg[x]) for x in members}
    ready = [x for x in members if deg[x] == 0]
    out = []
    while ready:
        v = ready.pop()
        out.append(v)
        for w in succ[v]:
            deg[w] -= 1
            if deg[w] == 0:
                ready.append(w)
    return out
