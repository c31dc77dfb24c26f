"""The assignment relaxation of an asymmetric TSP and the tour patched from it.

:func:`assignment_relaxation` solves the linear assignment of a cost matrix (scipy's
``linear_sum_assignment``): every node's successor in the cheapest set of subtours covering all
nodes, and the *reduced costs* (the costs less the dual potentials), which rank every tour as
the costs do (they differ by a constant) and point the sequencer's candidate lists at the arcs
the relaxation likes. :func:`patched_tour` joins its subtours into one tour (Karp-Steele
patching: the cheapest exchange of two arcs of different subtours, repeated). Both serve
:func:`planner.sequencing.sequencer.solve_sequence`'s memetic GA.
"""

from __future__ import annotations

import numpy as np

from planner.types import FloatArray, IntArray

__all__ = ["assignment_relaxation", "patched_tour"]


def assignment_relaxation(work: FloatArray) -> tuple[IntArray, FloatArray]:
    """The assignment relaxation of the tour: its solution and the reduced-cost matrix.

    The assignment problem (every node one successor and one predecessor, subtours allowed) is
    solved exactly with scipy; dual potentials ``u``, ``v`` are recovered by Bellman-Ford on its
    residual graph, so that ``reduced = work - u[:, None] - v[None, :]`` is >= 0 and zero on
    the assigned arcs. Every tour uses each row and column once, so its cost on ``reduced`` is
    its cost on ``work`` minus the constant ``u.sum() + v.sum()``: the local search can work on
    ``reduced`` unchanged, and its candidate lists and gain tests then favour the arcs the
    relaxation likes (markedly better tours on matrices of independent entries).

    Parameters
    ----------
    work
        (n, n) finite working matrix; the diagonal is ignored.

    Returns
    -------
    succ
        (n,) the assigned successor of each node.
    reduced
        (n, n) reduced costs, >= 0, zero diagonal.
    """
    from scipy.optimize import linear_sum_assignment

    n = work.shape[0]
    cost = work.copy()
    big = 2.0 * float(np.abs(cost).max()) * n + 1.0
    np.fill_diagonal(cost, big)
    _, succ = linear_sum_assignment(cost)
    succ = succ.astype(np.int64)
    rows = np.arange(n)
    # v_j - v_succ(i) <= cost[i, j] - cost[i, succ(i)]: shortest paths over the columns.
    slack = np.empty((n, n))
    slack[succ, :] = cost - cost[rows, succ][:, None]
    v = np.zeros(n)
    tol = 1e-12 * big
    for _ in range(n):
        nxt = np.minimum(v, (v[:, None] + slack).min(axis=0))
        if np.all(v - nxt <= tol):
            break
        v = nxt
    u = cost[rows, succ] - v[succ]
    reduced = np.maximum(work - u[:, None] - v[None, :], 0.0)
    np.fill_diagonal(reduced, 0.0)
    return succ, reduced


def patched_tour(cost: FloatArray, succ: IntArray) -> IntArray:
    """A tour from an assignment's cycles, merged greedily (Karp-Steele patching).

    While there are several cycles, the smallest is merged into another by the cheapest exchange
    of two successors. For matrices of independent entries the result is typically within a few
    percent of the optimum.

    Parameters
    ----------
    cost
        (n, n) matrix the patches are priced on.
    succ
        (n,) successor of each node (a permutation).

    Returns
    -------
    IntArray
        (n,) the tour, starting at node 0.
    """
    n = cost.shape[0]
    succ = succ.copy()
    while True:
        cycle = np.full(n, -1, dtype=np.int64)
        n_cycles = 0
        for s in range(n):
            if cycle[s] >= 0:
                continue
            x = s
            while cycle[x] < 0:
                cycle[x] = n_cycles
                x = int(succ[x])
            n_cycles += 1
        if n_cycles == 1:
            break
        sizes = np.bincount(cycle, minlength=n_cycles)
        small = int(np.argmin(sizes))
        inside = np.nonzero(cycle == small)[0]
        outside = np.nonzero(cycle != small)[0]
        delta = (
            cost[inside[:, None], succ[outside][None, :]]
            + cost[outside[None, :], succ[inside][:, None]]
            - cost[inside, succ[inside]][:, None]
            - cost[outside, succ[outside]][None, :]
        )
        i, j = np.unravel_index(int(np.argmin(delta)), delta.shape)
        a, b = int(inside[i]), int(outside[j])
        succ[a], succ[b] = succ[b], succ[a]
    tour = np.empty(n, dtype=np.int64)
    tour[0] = 0
    for k in range(1, n):
        tour[k] = succ[tour[k - 1]]
    return tour
