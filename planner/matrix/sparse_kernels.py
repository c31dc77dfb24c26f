"""Compiled kernels of the sparse candidate graph (:mod:`planner.matrix.sparse`), numba.

Imported on first use (numba compiles them then, cached on disk). Every kernel works on the
node configurations and a few arrays over the stored cells; none allocates an (n, n) array.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.types import FloatArray, IntArray


@njit(cache=True, inline="always")
def _bound(q: FloatArray, a: int, b: int, inv_up: FloatArray, inv_lo: FloatArray) -> float:
    """The velocity bound of the move from node a to node b, s."""
    t = 0.0
    for j in range(q.shape[1]):
        d = q[b, j] - q[a, j]
        x = d * inv_up[j] if d >= 0.0 else d * inv_lo[j]
        if x > t:
            t = x
    return t


@njit(cache=True, nogil=True)
def cells(
    q: FloatArray,
    inv_up: FloatArray,
    inv_lo: FloatArray,
    far: float,
    clusters: IntArray,
    barred: int,
    indptr: IntArray,
    cols: IntArray,
    vals: FloatArray,
    ii: IntArray,
    jj: IntArray,
    out: FloatArray,
) -> None:
    """``out[t]`` = the cost of cell (ii[t], jj[t]): 0 on the diagonal, ``inf`` where unusable,
    the stored value where the row's sorted ``cols`` hold it (CSR: ``indptr``), else the far
    estimate ``far * bound`` (``inf`` when ``far`` is)."""
    for t in range(ii.size):
        i = ii[t]
        j = jj[t]
        if i == j:
            out[t] = 0.0
            continue
        if clusters[i] == clusters[j] or clusters[j] == barred:
            out[t] = np.inf
            continue
        lo = indptr[i]
        hi = indptr[i + 1]
        while lo < hi:  # binary search of j in the row's columns
            mid = (lo + hi) >> 1
            if cols[mid] < j:
                lo = mid + 1
            else:
                hi = mid
        if lo < indptr[i + 1] and cols[lo] == j:
            out[t] = vals[lo]
        elif far == np.inf:
            out[t] = np.inf
        else:
            out[t] = far * _bound(q, i, j, inv_up, inv_lo)


@njit(cache=True, nogil=True)
def cluster_min(
    q: FloatArray,
    inv_up: FloatArray,
    inv_lo: FloatArray,
    far: float,
    clusters: IntArray,
    barred: int,
    indptr: IntArray,
    cols: IntArray,
    vals: FloatArray,
    m: int,
    row_lo: int,
    row_hi: int,
) -> FloatArray:
    """(m, m) per pair of clusters the least cell between their candidates (the cells of
    :func:`cells`) from the rows ``row_lo:row_hi``, in one pass over their pairs (threads
    take disjoint row ranges: it releases the GIL); ``inf`` where none is usable, 0 on the
    diagonal. Each row's stored cells are walked in step with its columns."""
    n = q.shape[0]
    out = np.full((m, m), np.inf)
    for i in range(row_lo, row_hi):
        ci = clusters[i]
        p = indptr[i]
        end = indptr[i + 1]
        for j in range(n):
            while p < end and cols[p] < j:
                p += 1
            cj = clusters[j]
            if ci == cj or cj == barred:
                continue
            if p < end and cols[p] == j:
                v = vals[p]
            elif far == np.inf:
                continue
            else:
                v = far * _bound(q, i, j, inv_up, inv_lo)
            if v < out[ci, cj]:
                out[ci, cj] = v
    for c in range(m):
        out[c, c] = 0.0
    return out
