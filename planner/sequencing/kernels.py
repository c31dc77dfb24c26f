"""Compiled kernels of the sequencer's memetic GA (numba, ``nopython``, cached on disk).

The local search and the breeding of :mod:`planner.sequencing.sequencer`, which calls them through
:func:`compiled`: on asymmetric costs, first improvement with neighbour lists and don't-look bits
over segment exchange (or-3opt, containing or-opt), or-opt with the segment reversed, node swap
and segment reversal priced exactly from prefix sums of the arcs in both directions
(``_nb_descend``); the iterated local search with local kicks (``_nb_improve``); and the
breeding of a generation — order crossover, segment-exchange mutation, local search — over the
whole population at once (``_nb_improve_all``, ``_nb_breed``). Every random draw is made by the
caller and handed in, so a seed fixes the result.

The functions are plain Python here, so that importing this module (and ``planner``) does not
load numba: :func:`compiled` compiles them on first use and rebinds this module's attributes to
the compiled dispatchers, so that the kernels call each other natively and stay cacheable on
disk (a closure over a dispatcher would not be). Compiling them takes about 15 s, once.

The kernels allocate their scratch arrays once per call (per individual), never per move, and
never call back into Python.

**Order constraints** (:class:`planner.sequencing.constraints.OrderConstraints`) enter as two
arrays, ``prec`` (n, W) int64, the bitsets of every node's predecessors (lifted transitive
closure), and ``gid`` (n,), every node's group (-1: none); without constraints both are empty
and every kernel runs exactly as before (the checks are skipped). With them, the tour holds
the start at position 0 between moves, so the tour array is the order read from the start;
every improving move and every kick is checked before it is made, so a feasible tour stays
feasible: a move inside positions 1 .. n-1 by :func:`_nb_block_ok` (precedence inside the
rewritten block by bitsets, contiguity by counting same-group neighbours), a move that wraps
around the start by :func:`_nb_tour_ok` on the whole new order (then the tour is rotated back
to the start).
"""

from __future__ import annotations

import functools
import threading
from types import SimpleNamespace

import numpy as np
import numpy.typing as npt

from planner.types import FloatArray, IntArray

__all__ = ["compiled"]

_KERNEL_NAMES = (
    "_nb_tour_length",
    "_nb_rebuild",
    "_nb_refresh",
    "_nb_refresh_cyclic",
    "_nb_copy_run",
    "_nb_build_compact",
    "_nb_seg",
    "_nb_block_ok",
    "_nb_tour_ok",
    "_nb_exchange_ok",
    "_nb_build",
    "_nb_move_ok",
    "_nb_descend",
    "_nb_local_search",
    "_nb_rotate",
    "_nb_nearest_neighbour",
    "_nb_order_crossover",
    "_nb_exchange",
    "_nb_improve",
    "_nb_improve_all",
    "_nb_breed",
    "_nb_neighbour_lists",
)


_KERNEL_LOCK = threading.Lock()


@functools.cache
def compiled() -> SimpleNamespace:
    """The compiled kernels, by name without ``_nb_`` (numba is imported here, on first use).

    Compiles every ``_nb_*`` function (or loads it from numba's disk cache) and rebinds this
    module's attribute to the dispatcher, so that the kernels call each other natively.
    Thread-safe; the namespace is built once per process.
    """
    import numba

    space = globals()
    with _KERNEL_LOCK:
        for name in _KERNEL_NAMES:
            func = space[name]
            if not hasattr(func, "py_func"):
                space[name] = numba.njit(cache=True)(func)
    return SimpleNamespace(**{name[len("_nb_") :]: space[name] for name in _KERNEL_NAMES})


# A tour is a cyclic array ``t`` (n,) of node indices with its companions: ``pos`` (n,), the
# position of each node, and the prefix sums ``F`` and ``R`` (n + 1,) of its arcs forward and
# reversed: ``F[k]`` sums ``C[t[m], t[m + 1]]`` for m < k (``F[n]`` includes the closing arc and is
# the tour length), ``R[k]`` the same arcs reversed, ``C[t[m + 1], t[m]]``.


def _nb_tour_length(C: FloatArray, t: IntArray) -> float:
    n = t.size
    total = 0.0
    for k in range(n - 1):
        total += C[t[k], t[k + 1]]
    return float(total + C[t[n - 1], t[0]])


def _nb_rebuild(C: FloatArray, t: IntArray, pos: IntArray, F: FloatArray, R: FloatArray) -> None:
    n = t.size
    F[0] = 0.0
    R[0] = 0.0
    for k in range(n):
        x = t[k]
        y = t[k + 1] if k + 1 < n else t[0]
        pos[x] = k
        F[k + 1] = F[k] + C[x, y]
        R[k + 1] = R[k] + C[y, x]


def _nb_refresh(
    C: FloatArray, t: IntArray, pos: IntArray, F: FloatArray, R: FloatArray, lo: int, length: int
) -> None:
    """Update pos, F and R after positions ``lo .. lo + length - 1`` of ``t`` changed."""
    n = t.size
    hi = lo + length - 1
    if lo == 0 or hi >= n - 1:  # the closing arc changed, or the region wraps around
        _nb_rebuild(C, t, pos, F, R)
        return
    for k in range(lo, hi + 1):
        pos[t[k]] = k
    old_f = F[hi + 1]
    old_r = R[hi + 1]
    for k in range(lo - 1, hi + 1):
        x = t[k]
        y = t[k + 1]
        F[k + 1] = F[k] + C[x, y]
        R[k + 1] = R[k] + C[y, x]
    df = F[hi + 1] - old_f
    dr = R[hi + 1] - old_r
    if df != 0.0 or dr != 0.0:
        for k in range(hi + 2, n + 1):
            F[k] += df
            R[k] += dr


def _nb_refresh_cyclic(
    C: FloatArray, t: IntArray, pos: IntArray, F: FloatArray, R: FloatArray, lo: int, length: int
) -> None:
    """:func:`_nb_refresh` for a region that may wrap around the array's end (the compact
    moves): positions ``lo .. lo + length - 1`` mod n changed. Only the changed arcs are read
    from ``C``; the others keep their values (the prefix sums carried over), so a region at
    the end or across it costs its own length in matrix reads, not a rebuild of the tour."""
    n = t.size
    if length >= n - 1:
        _nb_rebuild(C, t, pos, F, R)
        return
    for i in range(length):
        k = lo + i
        if k >= n:
            k -= n
        pos[t[k]] = k
    first = lo - 1 if lo > 0 else n - 1  # the first changed arc (arc k: position k -> k + 1)
    wraps = lo == 0 or lo + length - 1 >= n
    k0 = 0 if wraps else lo - 1
    acc_f = F[k0]
    acc_r = R[k0]
    prev_f = F[k0]
    prev_r = R[k0]
    last = lo + length - 1  # the last changed arc, unwrapped
    for k in range(k0, n):
        old_f = F[k + 1]
        old_r = R[k + 1]
        d = k - first
        if d < 0:
            d += n
        if d <= length:
            x = t[k]
            y = t[k + 1] if k + 1 < n else t[0]
            acc_f += C[x, y]
            acc_r += C[y, x]
        else:
            if not wraps and k > last:  # past the region: the rest shifts by one constant
                df = acc_f - prev_f
                dr = acc_r - prev_r
                if df != 0.0 or dr != 0.0:
                    for m in range(k + 1, n + 1):
                        F[m] += df
                        R[m] += dr
                return
            acc_f += old_f - prev_f
            acc_r += old_r - prev_r
        prev_f = old_f
        prev_r = old_r
        F[k + 1] = acc_f
        R[k + 1] = acc_r


def _nb_copy_run(t: IntArray, k: int, count: int, buf: IntArray, w: int) -> int:
    """Copy ``count`` entries of the cyclic tour ``t`` from position ``k`` on into ``buf`` at
    ``w``; returns the next free index of ``buf``."""
    n = t.size
    for _ in range(count):
        buf[w] = t[k]
        w += 1
        k = k + 1 if k + 1 < n else 0
    return w


def _nb_build_compact(
    t: IntArray, kind: int, p: int, p1: int, q: int, r: int, s1p: int, buf: IntArray
) -> tuple[int, int]:
    """A block move of :func:`_nb_descend` (kind 1 or 3) as the shortest rewrite of the same
    cycle: returns ``(lo, w)``, the new contents of positions ``lo .. lo + w - 1`` (mod n)
    in ``buf``.

    The cycle is three blocks ``A X Y`` (A ends with ``a``, X starts with ``sa``, Y is the
    moved segment) and the move makes it ``A Y X`` (kind 3: Y reversed). As a cycle that is
    also ``Y X A`` and ``X A Y``: exchanging any two adjacent blocks gives it, so the two
    shortest are exchanged (a segment moved a few places back no longer rewrites the n
    positions between). Unconstrained tours only: the tour is then read as a cycle."""
    n = t.size
    w = 0
    if kind == 1:  # X = p1 .. q-1, Y = q .. r, A = r+1 .. p
        lx = q - p1 if q >= p1 else q - p1 + n
        ly = (r - q if r >= q else r - q + n) + 1
        la = n - lx - ly
        if lx >= ly and lx >= la:  # Y A -> A Y, from q
            lo = q
            w = _nb_copy_run(t, r + 1 if r + 1 < n else 0, la, buf, w)
            w = _nb_copy_run(t, q, ly, buf, w)
            return lo, w
        if ly >= lx and ly >= la:  # A X -> X A, from r+1
            lo = r + 1 if r + 1 < n else 0
            w = _nb_copy_run(t, p1, lx, buf, w)
            w = _nb_copy_run(t, lo, la, buf, w)
            return lo, w
        w = _nb_build(t, 1, p1, q, r, s1p, buf)  # X Y -> Y X, from p1
        return p1, w
    # kind 3: X = p1 .. s1p-1, Y = s1p .. q (reversed into place), A = q+1 .. p
    lx = s1p - p1 if s1p >= p1 else s1p - p1 + n
    la = p - q if p > q else p - q + n
    if lx > la:  # Y A -> A rev(Y), from s1p
        w = _nb_copy_run(t, q + 1 if q + 1 < n else 0, la, buf, w)
        k = q
        while True:
            buf[w] = t[k]
            w += 1
            if k == s1p:
                break
            k = k - 1 if k > 0 else n - 1
        return s1p, w
    w = _nb_build(t, 3, p1, q, r, s1p, buf)
    return p1, w


def _nb_seg(P: FloatArray, i: int, j: int, n: int) -> float:
    # Sum of the arcs from position i to position j going forward (cyclic).
    if i <= j:
        return float(P[j] - P[i])
    return float(P[n] - P[i] + P[j])


def _nb_block_ok(
    t: IntArray, lo: int, w: int, blk: IntArray, prec: IntArray, gid: IntArray, mark: IntArray
) -> bool:
    """Whether positions ``lo .. lo + w - 1`` of the feasible tour ``t`` (start at position
    0) may hold ``blk[:w]`` (a permutation of them) without breaking a constraint.

    The block may not touch position 0 nor wrap. Contiguity: the block's nodes and its two
    neighbours keep as many same-group neighbour pairs as before (a feasible tour has the most
    possible; fewer means a group was split; the arc back to the start is no neighbourhood).
    Precedence: no node of the block is followed, inside it, by one of its predecessors
    (``prec`` bitsets; ``mark`` (W,) all zero is scratch, zero again on return).
    """
    n = t.size
    if lo < 1 or lo + w > n:
        return False
    prev_old = t[lo - 1]
    prev_new = prev_old
    old = 0
    new = 0
    for k in range(w):
        x = t[lo + k]
        if gid[x] >= 0 and gid[x] == gid[prev_old]:
            old += 1
        prev_old = x
        y = blk[k]
        if gid[y] >= 0 and gid[y] == gid[prev_new]:
            new += 1
        prev_new = y
    if lo + w < n:
        z = t[lo + w]
        if gid[z] >= 0:
            if gid[z] == gid[prev_old]:
                old += 1
            if gid[z] == gid[prev_new]:
                new += 1
    if new < old:
        return False
    words = prec.shape[1]
    if words == 0:
        return True
    ok = True
    for k in range(w - 1, -1, -1):
        x = blk[k]
        for q in range(words):
            if prec[x, q] & mark[q] != 0:
                ok = False
                break
        if not ok:
            break
        mark[x >> 6] |= np.int64(1) << (x & 63)
    for k in range(w):
        mark[blk[k] >> 6] = 0
    return ok


def _nb_tour_ok(
    t: IntArray,
    lo: int,
    w: int,
    blk: IntArray,
    first: int,
    gmax: int,
    prec: IntArray,
    gid: IntArray,
    mark: IntArray,
    tmp: IntArray,
) -> bool:
    """Whether the tour ``t`` with positions ``lo .. lo + w - 1`` (cyclic) replaced by
    ``blk[:w]``, read from the node ``first``, honours the constraints; ``gmax`` is the number
    of same-group neighbour pairs of a feasible order, ``tmp`` (n,) scratch."""
    n = t.size
    for k in range(n):
        tmp[k] = t[k]
    k = lo
    for i in range(w):
        tmp[k] = blk[i]
        k = k + 1 if k + 1 < n else 0
    s = 0
    while tmp[s] != first:
        s += 1
    same = 0
    prev = tmp[s]
    for i in range(1, n):
        j = s + i if s + i < n else s + i - n
        x = tmp[j]
        if gid[x] >= 0 and gid[x] == gid[prev]:
            same += 1
        prev = x
    if same < gmax:
        return False
    words = prec.shape[1]
    ok = True
    if words > 0:
        for i in range(n - 1, -1, -1):
            j = s + i if s + i < n else s + i - n
            x = tmp[j]
            for q in range(words):
                if prec[x, q] & mark[q] != 0:
                    ok = False
                    break
            if not ok:
                break
            mark[x >> 6] |= np.int64(1) << (x & 63)
        for q in range(words):
            mark[q] = 0
    return ok


def _nb_exchange_ok(
    t: IntArray, lo: int, mid: int, hi: int, prec: IntArray, gid: IntArray, mark: IntArray
) -> bool:
    """Whether the blocks ``P = t[lo:mid]`` and ``Q = t[mid:hi]`` (1 <= lo < mid < hi <= n) of
    the feasible tour ``t`` (start at position 0) may exchange places (``Q P``): contiguity by
    the three changed neighbourhoods, precedence by no node of Q having one in P before it."""
    n = t.size
    before = gid[t[lo - 1]]
    g_p0 = gid[t[lo]]
    g_pl = gid[t[mid - 1]]
    g_q0 = gid[t[mid]]
    g_ql = gid[t[hi - 1]]
    after = gid[t[hi]] if hi < n else -1
    old = 0
    new = 0
    if before >= 0:
        old += before == g_p0
        new += before == g_q0
    if g_pl >= 0:
        old += g_pl == g_q0
        new += g_pl == after
    if g_ql >= 0:
        old += g_ql == after
        new += g_ql == g_p0
    if new < old:
        return False
    words = prec.shape[1]
    if words == 0:
        return True
    for k in range(lo, mid):
        x = t[k]
        mark[x >> 6] |= np.int64(1) << (x & 63)
    ok = True
    for k in range(mid, hi):
        x = t[k]
        for q in range(words):
            if prec[x, q] & mark[q] != 0:
                ok = False
                break
        if not ok:
            break
    for k in range(lo, mid):
        mark[t[k] >> 6] = 0
    return ok


def _nb_build(t: IntArray, kind: int, p1: int, q: int, r: int, s1p: int, buf: IntArray) -> int:
    """The new contents of positions ``p1 ..`` after a move of ``_nb_descend`` into ``buf``;
    returns their number. Kind 1: ``[c..e] [sa..pc]`` (c at q, e at r); 2: ``sa .. c``
    reversed; 3: ``[c .. s1] [sa .. pr]`` (s1 at s1p); 4: ``sa`` and ``c`` swapped."""
    n = t.size
    w = 0
    if kind == 1:  # positions sa .. e become [c..e] [sa..pc]
        k = q
        while True:
            buf[w] = t[k]
            w += 1
            if k == r:
                break
            k = k + 1 if k + 1 < n else 0
        k = p1
        while k != q:
            buf[w] = t[k]
            w += 1
            k = k + 1 if k + 1 < n else 0
    elif kind == 2:  # positions sa .. c reversed
        k = q
        while True:
            buf[w] = t[k]
            w += 1
            if k == p1:
                break
            k = k - 1 if k > 0 else n - 1
    elif kind == 3:  # positions sa .. c become [c .. s1] [sa .. pr]
        k = q
        while True:
            buf[w] = t[k]
            w += 1
            if k == s1p:
                break
            k = k - 1 if k > 0 else n - 1
        k = p1
        while k != s1p:
            buf[w] = t[k]
            w += 1
            k = k + 1 if k + 1 < n else 0
    else:  # positions sa .. c with their ends swapped
        k = p1
        while True:
            buf[w] = t[k]
            w += 1
            if k == q:
                break
            k = k + 1 if k + 1 < n else 0
        x = buf[0]
        buf[0] = buf[w - 1]
        buf[w - 1] = x
    return w


def _nb_move_ok(
    t: IntArray,
    kind: int,
    p1: int,
    q: int,
    r: int,
    s1p: int,
    buf: IntArray,
    prec: IntArray,
    gid: IntArray,
    mark: IntArray,
    first: int,
    gmax: int,
    tmp: IntArray,
) -> bool:
    """Whether a move of ``_nb_descend`` keeps the order constraints (``buf`` is scratch).

    A segment exchange (kind 1) is an exchange of two blocks of the order read from the start,
    also when it wraps around the start (the start in its first segment X: Y and the rest R
    ``[se..a]`` exchange; in its second Y: R and X), checked in :func:`_nb_exchange_ok`."""
    n = t.size
    if kind == 1:
        p = p1 - 1 if p1 > 0 else n - 1
        off_start = (n - p1) % n  # offsets from p1 along the region X Y
        off_q = q - p1 if q >= p1 else q - p1 + n
        off_r = r - p1 if r >= p1 else r - p1 + n
        if off_start > off_r:  # the region misses the start: X Y -> Y X
            return _nb_exchange_ok(t, p1, q, r + 1, prec, gid, mark)
        if off_start < off_q:  # the start in X: [Y][R] -> [R][Y]
            return _nb_exchange_ok(t, q, r + 1, p + 1, prec, gid, mark)
        return _nb_exchange_ok(t, r + 1, p1, q if q > 0 else n, prec, gid, mark)  # [R][X] -> [X][R]
    w = _nb_build(t, kind, p1, q, r, s1p, buf)
    if p1 >= 1 and p1 + w <= t.size:
        return _nb_block_ok(t, p1, w, buf, prec, gid, mark)
    return _nb_tour_ok(t, p1, w, buf, first, gmax, prec, gid, mark, tmp)


def _nb_descend(
    C: FloatArray,
    neigh: IntArray,
    t: IntArray,
    pos: IntArray,
    F: FloatArray,
    R: FloatArray,
    eps: float,
    active: IntArray,
    sweep: bool,
    queue: IntArray,
    inq: npt.NDArray[np.bool_],
    buf: IntArray,
    prec: IntArray,
    gid: IntArray,
    mark: IntArray,
    compact: bool,
) -> None:
    """First-improvement local search on a tour and its companions, in place.

    Starts from the nodes in ``active`` (every node if it is empty) and re-activates the ends of
    every changed arc (don't-look bits). With ``sweep``, whenever the queue runs dry after a
    move every node is checked again, until a full sweep finds nothing: the result is then a
    true local optimum of the move set. ``queue`` (n,), ``inq`` (n,) all False and ``buf``
    (n,) are scratch; ``inq`` is all False again on return.

    The moves, for a node ``a`` followed by ``sa`` and a candidate successor ``c`` of ``a``
    (the cheapest arcs out of ``a`` first, only while ``C[a, c] < C[a, sa]``), all exact on
    asymmetric costs: (1) segment exchange ``a [sa..pc] [c..e] -> a [c..e] [sa..pc]`` (includes
    or-opt), (2) reversal of ``[sa..c]`` with its internal arcs summed exactly from ``F`` and
    ``R``, (3) or-opt of 2..3 nodes ending at ``c``, inserted reversed between ``a`` and
    ``sa``, (4) swap of ``sa`` and ``c``. A move rewrites only the positions between ``sa`` and
    its far end.

    With order constraints (``gid`` not empty; ``prec``, ``gid`` and the scratch ``mark`` as
    in :func:`_nb_block_ok`) ``t[0]`` must be the start of a feasible tour; only the moves
    that keep it feasible are made, and after each the start is back at position 0.

    With ``compact`` (unconstrained only; the large-instance search) a move rewrites the
    fewest positions of the same cycle (:func:`_nb_build_compact`) and refreshes the prefix
    sums of its region alone (:func:`_nb_refresh_cyclic`): the same moves at the same gains,
    but the array may end up rotated, so the search takes another path than without it. At
    n = 5000 a move rewrote ~3300 positions on average without it.
    """
    n = t.size
    cons = gid.size > 0
    compact = compact and not cons
    first = t[0]
    gmax = 0
    tmp = np.empty(n if cons else 0, dtype=np.int64)
    if cons:
        for k in range(1, n):
            if gid[t[k]] >= 0 and gid[t[k]] == gid[t[k - 1]]:
                gmax += 1
    count = 0
    if active.size == 0:
        for k in range(n):
            queue[k] = t[k]
            inq[t[k]] = True
        count = n
    else:
        for k in range(active.size):
            x = active[k]
            if not inq[x]:
                queue[count] = x
                inq[x] = True
                count += 1
    head = 0
    nout = neigh[0]
    nin = neigh[1]
    n_neigh = neigh.shape[2]
    touched = np.empty(8, dtype=np.int64)
    moved = active.size == 0
    while True:
        if count == 0:
            # Don't-look bits can miss a move whose anchor kept its arcs.
            if not (sweep and moved):
                break
            moved = False
            for k in range(n):
                queue[k] = t[k]
                inq[t[k]] = True
            head = 0
            count = n
        a = queue[head]
        head = head + 1 if head + 1 < n else 0
        count -= 1
        inq[a] = False
        p = pos[a]
        p1 = p + 1 if p + 1 < n else 0
        sa = t[p1]
        c_as = C[a, sa]
        kind = 0
        c = -1
        q = -1
        r = -1
        s1p = -1
        for kk in range(n_neigh):
            c = nout[a, kk]
            if c_as - C[a, c] <= eps:
                break  # sorted: no later candidate shortens the arc out of a
            if c == sa:
                continue
            q = pos[c]
            qm = q - 1 if q > 0 else n - 1
            qp = q + 1 if q + 1 < n else 0
            pc = t[qm]
            sc = t[qp]
            # (1) Segment exchange: a [sa..pc] [c..e] se  ->  a [c..e] [sa..pc] se.
            #     [c..e] of 1..3 nodes (or-opt: it moves between a and sa), or any length when
            #     the new arc e -> sa is a short one (e among the cheapest predecessors of sa).
            base = C[a, c] - c_as - C[pc, c]
            span = p - q if p > q else p - q + n  # positions q .. p-1
            r = q
            for _ in range(min(3, span)):
                rp = r + 1 if r + 1 < n else 0
                e = t[r]
                se = t[rp]
                if base + C[e, sa] + C[pc, se] - C[e, se] < -eps and (
                    not cons
                    or _nb_move_ok(t, 1, p1, q, r, -1, buf, prec, gid, mark, first, gmax, tmp)
                ):
                    kind = 1
                    break
                r = rp
            if kind:
                break
            if span > 3:
                for ke in range(n_neigh):
                    e = nin[sa, ke]
                    r = pos[e]
                    off = r - q if r >= q else r - q + n
                    if off < 3 or off >= span:
                        continue
                    rp = r + 1 if r + 1 < n else 0
                    se = t[rp]
                    if base + C[e, sa] + C[pc, se] - C[e, se] < -eps and (
                        not cons
                        or _nb_move_ok(t, 1, p1, q, r, -1, buf, prec, gid, mark, first, gmax, tmp)
                    ):
                        kind = 1
                        break
                if kind:
                    break
            # (2) Reversal of [sa..c], its internal arcs recomputed exactly.
            d = C[a, c] + C[sa, sc] - c_as - C[c, sc] + _nb_seg(R, p1, q, n) - _nb_seg(F, p1, q, n)
            if d < -eps and (
                not cons or _nb_move_ok(t, 2, p1, q, -1, -1, buf, prec, gid, mark, first, gmax, tmp)
            ):
                kind = 2
                break
            # (3) Or-opt reversed: the segment of 2..3 nodes ending at c between a and sa.
            for length in range(2, 4):
                if length > n - 3:
                    break
                s1p = q - length + 1
                if s1p < 0:
                    s1p += n
                if (p - s1p) % n < length or (p1 - s1p) % n < length:
                    continue
                s1 = t[s1p]
                pr = t[s1p - 1 if s1p > 0 else n - 1]
                d = (
                    C[a, c]
                    + C[s1, sa]
                    + C[pr, sc]
                    - c_as
                    - C[pr, s1]
                    - C[c, sc]
                    + _nb_seg(R, s1p, q, n)
                    - _nb_seg(F, s1p, q, n)
                )
                if d < -eps and (
                    not cons
                    or _nb_move_ok(t, 3, p1, q, -1, s1p, buf, prec, gid, mark, first, gmax, tmp)
                ):
                    kind = 3
                    break
            if kind:
                break
            # (4) Swap sa and c.
            if n >= 4:
                p2 = p1 + 1 if p1 + 1 < n else 0
                ssa = t[p2]
                if ssa == c:
                    d = C[a, c] + C[c, sa] + C[sa, sc] - c_as - C[sa, c] - C[c, sc]
                else:
                    d = (
                        C[a, c]
                        + C[c, ssa]
                        + C[pc, sa]
                        + C[sa, sc]
                        - c_as
                        - C[sa, ssa]
                        - C[pc, c]
                        - C[c, sc]
                    )
                if d < -eps and (
                    not cons
                    or _nb_move_ok(t, 4, p1, q, -1, -1, buf, prec, gid, mark, first, gmax, tmp)
                ):
                    kind = 4
                    break
        if kind == 0:
            continue
        moved = True
        qm = q - 1 if q > 0 else n - 1
        qp = q + 1 if q + 1 < n else 0
        n_touched = 5
        touched[0] = a
        touched[1] = sa
        touched[2] = c
        touched[3] = t[qm]
        touched[4] = t[qp]
        lo = p1
        if kind == 4:
            p2 = p1 + 1 if p1 + 1 < n else 0
            touched[5] = t[p2]
            n_touched = 6
            t[p1] = c
            t[q] = sa
            w = q - p1 + 1 if q >= p1 else q - p1 + 1 + n
            if compact and w > 2:  # two single positions changed, not the stretch between
                _nb_refresh_cyclic(C, t, pos, F, R, p1, 1)
                lo = q
                w = 1
        else:
            if kind == 1:
                rp = r + 1 if r + 1 < n else 0
                touched[5] = t[r]
                touched[6] = t[rp]
                n_touched = 7
            elif kind == 3:
                touched[5] = t[s1p]
                touched[6] = t[s1p - 1 if s1p > 0 else n - 1]
                n_touched = 7
            if compact and kind != 2:
                lo, w = _nb_build_compact(t, kind, p, p1, q, r, s1p, buf)
            else:
                w = _nb_build(t, kind, p1, q, r, s1p, buf)
            k = lo
            for i in range(w):
                t[k] = buf[i]
                k = k + 1 if k + 1 < n else 0
        if compact:
            _nb_refresh_cyclic(C, t, pos, F, R, lo, w)
        else:
            _nb_refresh(C, t, pos, F, R, p1, w)
        if cons and t[0] != first:  # a move around the start: the order is read from it
            _nb_rotate(t, first, buf)
            _nb_rebuild(C, t, pos, F, R)
        for k in range(n_touched):
            x = touched[k]
            if not inq[x]:
                tail = head + count
                if tail >= n:
                    tail -= n
                queue[tail] = x
                count += 1
                inq[x] = True


def _nb_local_search(
    C: FloatArray, neigh: IntArray, t: IntArray, eps: float, prec: IntArray, gid: IntArray
) -> float:
    """Improve the cyclic tour ``t`` in place to a local optimum; returns its length.

    With order constraints (``gid`` not empty) ``t`` must be feasible with its start at
    position 0, and stays so."""
    n = t.size
    if n < 3:
        return _nb_tour_length(C, t)
    pos = np.empty(n, dtype=np.int64)
    F = np.empty(n + 1)
    R = np.empty(n + 1)
    _nb_rebuild(C, t, pos, F, R)
    queue = np.empty(n, dtype=np.int64)
    buf = np.empty(n, dtype=np.int64)
    inq = np.zeros(n, dtype=np.bool_)
    mark = np.zeros(max(1, prec.shape[1]), dtype=np.int64)
    _nb_descend(
        C,
        neigh,
        t,
        pos,
        F,
        R,
        eps,
        np.empty(0, dtype=np.int64),
        True,
        queue,
        inq,
        buf,
        prec,
        gid,
        mark,
        False,
    )
    return _nb_tour_length(C, t)


def _nb_rotate(t: IntArray, first: int, buf: IntArray) -> None:
    n = t.size
    p = 0
    while t[p] != first:
        p += 1
    for k in range(n):
        j = p + k
        buf[k] = t[j if j < n else j - n]
    t[:] = buf


def _nb_nearest_neighbour(C: FloatArray, first: int, start: int) -> IntArray:
    n = C.shape[0]
    t = np.empty(n, dtype=np.int64)
    used = np.zeros(n, dtype=np.bool_)
    t[0] = first
    used[first] = True
    for k in range(1, n):
        x = t[k - 1]
        best = -1
        best_c = np.inf
        for y in range(n):
            if not used[y] and (best < 0 or C[x, y] < best_c):
                best = y
                best_c = C[x, y]
        t[k] = best
        used[best] = True
    _nb_rotate(t, start, np.empty(n, dtype=np.int64))
    return t


def _nb_order_crossover(
    p1: IntArray, p2: IntArray, i: int, j: int, child: IntArray, used: IntArray
) -> None:
    # OX on the genes 1..n-1 (position 0 holds the start in both parents).
    n = p1.size
    m = n - 1
    used[:] = 0
    child[0] = p1[0]
    for k in range(i, j + 1):
        child[1 + k] = p1[1 + k]
        used[p1[1 + k]] = 1
    w = j + 1 if j + 1 < m else 0
    r = w
    for _ in range(m):
        g = p2[1 + r]
        r = r + 1 if r + 1 < m else 0
        if used[g] == 0:
            child[1 + w] = g
            w = w + 1 if w + 1 < m else 0


def _nb_exchange(child: IntArray, x: int, y: int, z: int, buf: IntArray) -> None:
    # Genes g[x:y] and g[y:z] (g = child[1:]) swap places.
    if x == y or y == z:
        return
    w = 0
    for k in range(y, z):
        buf[w] = child[1 + k]
        w += 1
    for k in range(x, y):
        buf[w] = child[1 + k]
        w += 1
    for k in range(z - x):
        child[1 + x + k] = buf[k]


def _nb_improve(
    C: FloatArray,
    neigh: IntArray,
    t: IntArray,
    start: int,
    eps: float,
    kicks: IntArray,
    prec: IntArray,
    gid: IntArray,
    compact: bool,
) -> float:
    """Local search to a local optimum, then iterated local search; in place.

    Each row ``(c_0, ..., c_k)`` of ``kicks`` (increasing, ``0 < c_0``, ``c_k <= n``) cuts a
    trial copy into the segments ``t[c_0:c_1], ..., t[c_{k-1}:c_k]`` and puts them back in
    reverse order (k = 3: ``B C D -> D C B``, which no single local-search move undoes); the
    local search repairs the trial from the nodes at the cuts, and the trial replaces the tour
    when it is no longer. The tour is finally rotated to begin with ``start``; returns its
    length. With order constraints (``gid`` not empty) ``t`` must be feasible; it is rotated
    to begin with ``start`` first, and a kick that would break a constraint is skipped.
    ``compact``: the moves and kicks of :func:`_nb_descend`'s compact mode (unconstrained).
    """
    n = t.size
    buf = np.empty(n, dtype=np.int64)
    cons = gid.size > 0
    if cons:
        _nb_rotate(t, start, buf)
    mark = np.zeros(max(1, prec.shape[1]), dtype=np.int64)
    if n < 3:
        _nb_rotate(t, start, buf)
        return _nb_tour_length(C, t)
    pos = np.empty(n, dtype=np.int64)
    F = np.empty(n + 1)
    R = np.empty(n + 1)
    queue = np.empty(n, dtype=np.int64)
    inq = np.zeros(n, dtype=np.bool_)
    _nb_rebuild(C, t, pos, F, R)
    _nb_descend(
        C,
        neigh,
        t,
        pos,
        F,
        R,
        eps,
        np.empty(0, dtype=np.int64),
        True,
        queue,
        inq,
        buf,
        prec,
        gid,
        mark,
        compact,
    )
    n_cut = kicks.shape[1]
    if kicks.shape[0] > 0 and n_cut >= 3:
        cur_t, cur_pos, cur_F, cur_R = t, pos, F, R
        try_t = np.empty(n, dtype=np.int64)
        try_pos = np.empty(n, dtype=np.int64)
        try_F = np.empty(n + 1)
        try_R = np.empty(n + 1)
        active = np.empty(2 * n_cut, dtype=np.int64)
        swapped = False
        cost = cur_F[n]
        for s in range(kicks.shape[0]):
            lo = kicks[s, 0]
            hi = kicks[s, n_cut - 1]
            ok = lo > 0 and hi <= n
            for k in range(n_cut - 1):
                ok = ok and kicks[s, k] < kicks[s, k + 1]
            if not ok:
                continue
            try_t[:] = cur_t
            try_pos[:] = cur_pos
            try_F[:] = cur_F
            try_R[:] = cur_R
            for k in range(n_cut):
                x = kicks[s, k]
                active[2 * k] = cur_t[x - 1]
                active[2 * k + 1] = cur_t[x if x < n else 0]
            w = 0
            for k in range(n_cut - 1, 0, -1):
                for i in range(kicks[s, k - 1], kicks[s, k]):
                    buf[w] = cur_t[i]
                    w += 1
            if cons and not _nb_block_ok(cur_t, lo, w, buf, prec, gid, mark):
                continue
            for i in range(w):
                try_t[lo + i] = buf[i]
            if compact and not cons:
                _nb_refresh_cyclic(C, try_t, try_pos, try_F, try_R, lo, w)
            else:
                _nb_refresh(C, try_t, try_pos, try_F, try_R, lo, w)
            _nb_descend(
                C,
                neigh,
                try_t,
                try_pos,
                try_F,
                try_R,
                eps,
                active,
                False,
                queue,
                inq,
                buf,
                prec,
                gid,
                mark,
                compact,
            )
            if try_F[n] <= cost:
                cost = try_F[n]
                cur_t, try_t = try_t, cur_t
                cur_pos, try_pos = try_pos, cur_pos
                cur_F, try_F = try_F, cur_F
                cur_R, try_R = try_R, cur_R
                swapped = not swapped
        if swapped:
            t[:] = cur_t
    _nb_rotate(t, start, buf)
    return _nb_tour_length(C, t)


def _nb_improve_all(
    C: FloatArray,
    neigh: IntArray,
    pop: IntArray,
    start: int,
    eps: float,
    use_ls: bool,
    kicks: IntArray,
    prec: IntArray,
    gid: IntArray,
) -> FloatArray:
    size = pop.shape[0]
    costs = np.empty(size)
    for k in range(size):
        row = pop[k]
        if use_ls:
            costs[k] = _nb_improve(C, neigh, row, start, eps, kicks[k], prec, gid, False)
        else:
            costs[k] = _nb_tour_length(C, row)
    return costs


def _nb_breed(
    C: FloatArray,
    neigh: IntArray,
    pop: IntArray,
    parents: IntArray,
    cuts: IntArray,
    do_cx: npt.NDArray[np.bool_],
    do_mut: npt.NDArray[np.bool_],
    mutations: IntArray,
    kicks: IntArray,
    start: int,
    eps: float,
    use_ls: bool,
    off: IntArray,
    prec: IntArray,
    gid: IntArray,
) -> FloatArray:
    """Offspring into ``off`` (crossover, mutation, improvement); returns their lengths.

    Unconstrained only (the crossover and the mutation do not keep order constraints; the
    sequencer breeds a constrained population itself and repairs each child)."""
    n_off = parents.shape[0]
    n = pop.shape[1]
    costs = np.empty(n_off)
    used = np.zeros(n, dtype=np.int64)
    buf = np.empty(n, dtype=np.int64)
    for o in range(n_off):
        child = off[o]
        if do_cx[o]:
            _nb_order_crossover(
                pop[parents[o, 0]], pop[parents[o, 1]], cuts[o, 0], cuts[o, 1], child, used
            )
        else:
            child[:] = pop[parents[o, 0]]
        if do_mut[o]:
            _nb_exchange(child, mutations[o, 0], mutations[o, 1], mutations[o, 2], buf)
        if use_ls:
            costs[o] = _nb_improve(C, neigh, child, start, eps, kicks[o], prec, gid, False)
        else:
            costs[o] = _nb_tour_length(C, child)
    return costs


def _nb_neighbour_lists(C: FloatArray, count: int) -> IntArray:
    """(2, n, count): each node's ``count`` cheapest successors and predecessors on ``C``
    (the diagonal skipped), cheapest first, ties by index: what the sequencer's numpy
    selection gives, in one row-major pass and without an (n, n) temporary (the large-instance
    path: at n = 5000 the numpy selection's index and transposed copies are 0.6 GB).

    The predecessor lists are kept for every column at once while the rows are read in order,
    so that the matrix is read sequentially; an entry joins a list only when strictly cheaper
    than its last (a tie keeps the lower index, as a stable sort)."""
    n = C.shape[0]
    out = np.empty((2, n, count), dtype=np.int64)
    val = np.empty(count)
    pval = np.full((n, count), np.inf)
    pidx = np.full((n, count), -1, dtype=np.int64)
    pfill = np.zeros(n, dtype=np.int64)
    for i in range(n):
        filled = 0
        for j in range(n):
            if j == i:
                continue
            c = C[i, j]
            # successors of i
            if filled < count or c < val[count - 1]:
                k = filled if filled < count else count - 1
                while k > 0 and val[k - 1] > c:
                    if k < count:
                        val[k] = val[k - 1]
                        out[0, i, k] = out[0, i, k - 1]
                    k -= 1
                val[k] = c
                out[0, i, k] = j
                if filled < count:
                    filled += 1
            # predecessors of j
            f = pfill[j]
            if f < count or c < pval[j, count - 1]:
                k = f if f < count else count - 1
                while k > 0 and pval[j, k - 1] > c:
                    if k < count:
                        pval[j, k] = pval[j, k - 1]
                        pidx[j, k] = pidx[j, k - 1]
                    k -= 1
                pval[j, k] = c
                pidx[j, k] = i
                if f < count:
                    pfill[j] = f + 1
    for j in range(n):
        for k in range(count):
            out[1, j, k] = pidx[j, k]
    return out
