"""Sequencing of the task points: the visiting order of minimum summed transfer time.

Given the asymmetric transfer-time matrix ``T`` (s) of a robot's task points — ``T[i, j]`` the
fastest transfer from point i to point j, the diagonal ignored, ``+inf`` for a pair whose
transfer failed — :func:`solve_sequence` finds the order that minimizes ``sum(T)`` along it,
starting at a fixed node, either as an **open path** (visit every node once, end anywhere; the
default, as in Zhang & Zhao 2016) or as a **closed tour** (back to the start).

Four methods, chosen by size:

* n <= 2: ``"trivial"``;
* n <= ``exact_max_n`` (12): ``"held-karp"``, the exact dynamic program of
  :mod:`planner.sequencing.exact`;
* larger: ``"memetic-ga"``, the paper's classical genetic algorithm over permutations of the
  non-start nodes — tournament selection, order crossover (OX), mutation (two random adjacent
  segments exchange places), elitism — made *memetic*: every individual is improved by a
  compiled local search and a short iterated local search (ILS) before it competes;
* from ``GAParams.large_n`` (2000) nodes: ``"ils"``, the iterated local search alone on one
  order (the nearest-neighbour tour from the start, or the warm order), in generations of as
  many kicks as the GA would give its offspring, stopped early once a generation gains less
  than ``min_gain`` of the cost. Its moves rewrite the fewest positions of the same cycle and
  refresh the prefix sums of their region alone (a move there rewrote ~3300 of 5000 positions
  otherwise); it skips the assignment relaxation (14 s of CPU at n = 5000). At 5000 nodes of a
  panel's estimates it ends 0.09 % shorter than the GA's 10 generations in an eighth of the
  CPU, and a warm round costs a local-search sweep plus the kicks its gain pays for.

The local search (numba, first improvement, neighbour lists and don't-look bits) uses only moves
that are exact on asymmetric costs: segment exchange (or-3opt: two adjacent segments swap
places, orientation kept; it contains or-opt, a segment of 1..3 nodes moved elsewhere), or-opt
with the moved segment reversed, node swap, and segment reversal priced exactly from prefix sums
of the arcs in both directions (no symmetric 2-opt shortcut). The ILS kicks a copy locally
(three consecutive segments put back in reverse order, a move the local search cannot undo in
one step), repairs it and keeps it when it is no longer.

Two ideas from the asymmetric TSP literature make it strong on any matrix: the assignment
relaxation (scipy) seeds the population with its tour, subtours patched (Karp-Steele), and the
local search works on its *reduced costs*, which rank every tour exactly as the times do (they
differ by a constant) but point the candidate lists and gain tests at the arcs the relaxation
likes. On the benchmark this reaches the proven optimum or OR-Tools' best for n <= 100 and stays
within about 1 % of the optimum at n = 200 (see ``tests/benchmarks/bench_sequencer.py``).

A warm start (``initial``: the last round's order of a lazy matrix, on a matrix that changed a
little) joins the initial population in place of the patched tour, and every individual then
gets ``warm_ils_iterations`` kicks instead of ``ils_iterations``: on the lazy plans of the
benchmark, a quarter of the kicks cost a third of the time per round at n = 245 and 1000 and
stay within 0.15 % of LKH-3 (``warm_search = "ils"``, the local search on the warm order alone,
is faster still and slightly longer).

The open path is solved as a closed tour on a copy of the matrix whose arcs into the start cost
zero. Infinite entries become a finite penalty larger than any finite tour
(:func:`planner.sequencing.exact.penalized_matrix`); an order that still needs one is returned with
``cost_s = inf`` rather than an error. All randomness is drawn from one seeded
:class:`numpy.random.Generator` and handed to the kernels, and the default budget counts
generations (``generations``, at most ``node_generations / n`` of them, and
``no_improvement_generations``), never the clock: the same matrix, seed and settings give the
same order on any machine under any load. A wall-time cap (``max_runtime_s``) is an explicit
option only; the result's ``stopped_by`` says when it (or which criterion) ended the search.

Order constraints (``constraints``, :class:`~planner.sequencing.constraints.OrderConstraints`:
precedence, contiguous groups, an order of groups) make every method return a feasible order:
Held-Karp exactly; the GA from a feasible population (the nearest-neighbour seed respects
them, every other seed and every child of crossover and mutation is repaired by a stable
topological sort), with a local search and kicks that check every move against them. Without
constraints (``None``, or a set that constrains nothing) every step is exactly as it was.

The compiled kernels live in :mod:`planner.sequencing.kernels`. Numba is imported on the first
GA solve, not by ``import planner``; the kernels are cached on disk (compiling them takes about
15 s, once).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planner.exceptions import SequencingError
from planner.params import params_as_dict, params_from_dict
from planner.sequencing.exact import (
    HELD_KARP_MAX_N,
    check_constraints,
    check_cost_matrix,
    check_start,
    held_karp,
    order_cost,
    penalized_matrix,
)
from planner.sequencing.relaxation import assignment_relaxation, patched_tour
from planner.sequencing.stop import (
    FirstOf,
    MaxIterations,
    MaxRuntime,
    MinGain,
    NoImprovement,
    StopCriterion,
    stopped_by,
)
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.sequencing.constraints import OrderConstraints

__all__ = [
    "METHODS",
    "GAParams",
    "SequenceResult",
    "SequencerCallbacks",
    "solve_sequence",
    "tour_cost",
]

logger = logging.getLogger(__name__)

METHODS = ("trivial", "held-karp", "memetic-ga", "ils", "gtsp-exhaustive", "gtsp-alternating")
"""Values of :attr:`SequenceResult.method`."""

WARM_SEARCHES = ("ils", "ga")
"""Values of :attr:`GAParams.warm_search`."""


@dataclass(frozen=True, slots=True)
class GAParams:
    """Settings of the memetic genetic algorithm.

    The defaults are tuned on the benchmark (``tests/benchmarks/bench_sequencer.py``): robot-like
    and random asymmetric matrices of 50 to 200 nodes, open and closed.

    Attributes
    ----------
    population_size
        Individuals per generation, >= 2.
    generations
        Most generations to run, >= 0.
    tournament_size
        Individuals drawn (with replacement) per tournament; the cheapest becomes a parent.
    crossover_rate
        Probability that an offspring is the order crossover (OX) of its two parents rather than
        a copy of the first.
    mutation_rate
        Probability that an offspring is mutated: two random adjacent segments of any length
        exchange places.
    elite_count
        Best individuals that survive each generation unchanged, < ``population_size``; each
        generation breeds ``population_size - elite_count`` offspring. Survivors are the best
        distinct orders among the old population and the offspring (elitist, no copies).
    local_search
        Improve every individual with the compiled local search and iterated local search (the
        memetic part). Off, this is the paper's classical GA.
    neighbours
        Candidate successors (and predecessors) per node considered by the local search.
    greedy_starts
        Nearest-neighbour tours (from the start and other first nodes) in the initial
        population; the rest are random.
    assignment_relaxation
        Use the assignment relaxation (scipy): seed the population with its tour, subtours
        patched, and let the local search rank moves by its reduced costs (the same objective up
        to a constant; much better tours on matrices of independent entries).
    ils_iterations
        Iterated-local-search rounds on each offspring after its local search: a local kick
        (three consecutive segments put back in reverse order), repaired by the local search and
        kept when not longer (0: local search only).
    kick_length
        Longest segment of a kick, nodes.
    max_runtime_s
        Wall-time cap of the GA, s (``None``, the default: no cap, the budget is the
        generation counts alone). When it fires the result depends on the machine's speed and
        load (the other criteria do not), and :attr:`SequenceResult.stopped_by` says
        ``"max_runtime_s"``.
    node_generations
        The generation budget scaled with the size: a GA over n nodes runs at most
        ``min(generations, ceil(node_generations / n))`` generations (``None``: ``generations``
        alone). A generation costs the same kicks per offspring at any n but each kick's
        repair grows with n, so this bounds large instances deterministically; the default
        (50000) leaves every n <= 50 at ``generations`` and gives 50 at n = 1000, 10 at
        n = 5000: what the former 30-s wall cap let the cold round of a 1000-hole panel run
        on two busy cores (49 generations).
    no_improvement_generations
        Stop after this many generations without a better best order.
    seed
        Seed of the random generator; the same seed gives the same order.
    warm_search
        What a warm start (``initial`` of :func:`solve_sequence`) runs: ``"ga"`` (default), the
        GA with the warm order in its initial population, or ``"ils"``, an iterated local search
        on the warm order alone (its local search, then generations of kicks on the current
        order, under the same stopping criteria as the GA): the fastest, but it cannot leave
        the warm order's basin and ends slightly longer (see
        ``tests/benchmarks/bench_sequencer.py``). Without ``local_search`` it is ``"ga"``.
    warm_ils_iterations
        ``ils_iterations`` of a warm-started solve; its initial population then also skips the
        patched assignment tour (``None``: a warm solve runs as a cold one, the warm order
        added). A matrix that changed a little since the warm order was found (the rounds of
        a lazy matrix) needs fewer kicks per offspring: the crossover of near-optimal parents
        does the rest, at a fraction of the time.
    large_n
        From this many nodes (``None``: never) a solve runs the iterated local search of large
        instances (method ``"ils"``) instead of the GA: no assignment relaxation (its O(n^3)
        solve, Bellman-Ford and patching took 14 s of CPU at n = 5000 for a seed no better than
        the nearest neighbour's after the local search), neighbour lists in one compiled pass
        (no (n, n) temporaries), one order — the warm one, or the nearest-neighbour tour from
        the start — brought to a local optimum, then generations of kicks on it, each
        generation as many kicks as the GA gives its offspring (``ils_kicks`` times
        ``population_size - elite_count``), under the same generation counts and stopped early
        by ``min_gain``. A warm round then costs a local-search sweep (the don't-look bits of
        every node on: ~0.05 s at n = 5000) and the kicks its gain pays for, instead of a
        population of n-node tours. The default (2000) leaves every plan up to 1000 holes on
        the GA, unchanged.
    min_gain
        The large-instance search (``large_n``) stops once a generation shortened the order by
        less than this fraction of its cost (0: off): the budget follows what the round can
        still gain (:class:`~planner.sequencing.stop.MinGain`).
    """

    population_size: int = 6
    generations: int = 1000
    tournament_size: int = 2
    crossover_rate: float = 0.9
    mutation_rate: float = 0.5
    elite_count: int = 2
    local_search: bool = True
    neighbours: int = 10
    greedy_starts: int = 2
    assignment_relaxation: bool = True
    ils_iterations: int = 600
    kick_length: int = 30
    max_runtime_s: float | None = None
    node_generations: int | None = 50_000
    no_improvement_generations: int = 30
    seed: int = 0
    warm_search: str = "ga"
    warm_ils_iterations: int | None = 150
    large_n: int | None = 2000
    min_gain: float = 5e-5

    def __post_init__(self) -> None:
        def bad(name: str, what: str) -> SequencingError:
            val = getattr(self, name)
            return SequencingError(f"{name} {what}, got {val!r}", field=name, value=val)

        def is_int(val: Any) -> bool:
            return isinstance(val, int) and not isinstance(val, bool)

        def is_real(val: Any) -> bool:
            return isinstance(val, int | float) and not isinstance(val, bool) and math.isfinite(val)

        if not is_int(self.population_size) or not 2 <= self.population_size <= 10_000:
            raise bad("population_size", "must be an integer in [2, 10000]")
        if not is_int(self.generations) or not 0 <= self.generations <= 10_000_000:
            raise bad("generations", "must be an integer in [0, 10000000]")
        if not is_int(self.tournament_size) or not 1 <= self.tournament_size <= 100:
            raise bad("tournament_size", "must be an integer in [1, 100]")
        for name in ("crossover_rate", "mutation_rate"):
            val = getattr(self, name)
            if not is_real(val) or not 0.0 <= val <= 1.0:
                raise bad(name, "must be a probability in [0, 1]")
        if not is_int(self.elite_count) or not 0 <= self.elite_count < self.population_size:
            raise bad("elite_count", f"must be an integer in [0, {self.population_size - 1}]")
        if not isinstance(self.local_search, bool):
            raise bad("local_search", "must be true or false")
        if not is_int(self.neighbours) or not 1 <= self.neighbours <= 1000:
            raise bad("neighbours", "must be an integer in [1, 1000]")
        if not isinstance(self.assignment_relaxation, bool):
            raise bad("assignment_relaxation", "must be true or false")
        if not is_int(self.ils_iterations) or not 0 <= self.ils_iterations <= 1_000_000:
            raise bad("ils_iterations", "must be an integer in [0, 1000000]")
        if not is_int(self.kick_length) or not 1 <= self.kick_length <= 100_000:
            raise bad("kick_length", "must be an integer in [1, 100000]")
        if not is_int(self.greedy_starts) or not 0 <= self.greedy_starts <= self.population_size:
            raise bad("greedy_starts", f"must be an integer in [0, {self.population_size}]")
        if self.max_runtime_s is not None and (
            not is_real(self.max_runtime_s) or self.max_runtime_s <= 0
        ):
            raise bad("max_runtime_s", "must be a number > 0 s or None")
        budget = self.node_generations
        if budget is not None and (not is_int(budget) or not 1 <= budget <= 10**12):
            raise bad("node_generations", "must be an integer in [1, 10^12] or None")
        if not is_int(self.no_improvement_generations) or self.no_improvement_generations < 1:
            raise bad("no_improvement_generations", "must be an integer >= 1")
        if not is_int(self.seed) or self.seed < 0:
            raise bad("seed", "must be an integer >= 0")
        if self.warm_search not in WARM_SEARCHES:
            raise bad("warm_search", f"must be one of {', '.join(WARM_SEARCHES)}")
        warm_ils = self.warm_ils_iterations
        if warm_ils is not None and (not is_int(warm_ils) or not 0 <= warm_ils <= 1_000_000):
            raise bad("warm_ils_iterations", "must be an integer in [0, 1000000] or None")
        large = self.large_n
        if large is not None and (not is_int(large) or not 3 <= large <= 10**9):
            raise bad("large_n", "must be an integer in [3, 10^9] or None")
        if not is_real(self.min_gain) or not 0.0 <= self.min_gain < 1.0:
            raise bad("min_gain", "must be a number in [0, 1)")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GAParams:
        """Build from a plain mapping (JSON/TOML); unknown keys are an error.

        Read by :func:`planner.params.params_from_dict`, like every parameter class.

        Raises
        ------
        SequencingError
            ``data`` is not a mapping, a key is unknown (naming it and the allowed names), or a
            value is invalid (naming the field and the value).
        """
        return params_from_dict(cls, data, error=SequencingError)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready; round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)

    def ils_kicks(self, *, warm: bool = False) -> int:
        """The iterated local search's kicks per offspring: ``ils_iterations``, or for a
        warm-started solve ``warm_ils_iterations`` when it is set (0 without ``local_search``)."""
        if not self.local_search:
            return 0
        if warm and self.warm_ils_iterations is not None:
            return self.warm_ils_iterations
        return self.ils_iterations

    def generations_for(self, n: int) -> int:
        """Most generations of a GA over ``n`` nodes: ``generations``, at most
        ``ceil(node_generations / n)`` (at least 1)."""
        if self.node_generations is None or n < 1:
            return self.generations
        return min(self.generations, max(1, -(-self.node_generations // n)))

    def is_large(self, n: int) -> bool:
        """Whether a solve over ``n`` nodes runs the large-instance search (``large_n``)."""
        return self.local_search and self.large_n is not None and n >= self.large_n

    def stop_criterion(self, n: int | None = None) -> StopCriterion:
        """A fresh criterion: ``generations`` (scaled by :meth:`generations_for` when the node
        count ``n`` is given), ``no_improvement_generations``, ``max_runtime_s`` when set, and
        for a large instance (:meth:`is_large`) ``min_gain`` when > 0."""
        most = self.generations if n is None else self.generations_for(n)
        crits: list[StopCriterion] = [
            MaxIterations(most),
            NoImprovement(self.no_improvement_generations),
        ]
        if self.max_runtime_s is not None:
            crits.append(MaxRuntime(self.max_runtime_s))
        if n is not None and self.is_large(n) and self.min_gain > 0:
            crits.append(MinGain(self.min_gain))
        return FirstOf(*crits)


@dataclass(frozen=True, slots=True)
class SequenceResult:
    """The best visiting order found.

    Attributes
    ----------
    order
        (n,) node indices in visiting order; ``order[0]`` is the start and a closed tour does not
        repeat it at the end.
    cost_s
        Summed transfer time along the order, s (the return arc included for a closed tour);
        ``inf`` if the order needs a failed pair (no order avoids one).
    method
        ``"trivial"``, ``"held-karp"`` or ``"memetic-ga"``.
    optimal
        ``True`` when the order is proven optimal (trivial and exact methods).
    closed
        Whether the order is a closed tour.
    generations
        Generations the GA ran (0 otherwise).
    runtime_s
        Wall time of the solve, s.
    history
        Best cost after each generation, s, starting with the initial population's (empty for
        the exact methods). Failed pairs count as their finite penalty here.
    seed
        Seed of the GA's random generator.
    stopped_by
        What ended the GA (:func:`planner.sequencing.stop.stopped_by`): ``"generations"``,
        ``"no_improvement_generations"``, ``"max_runtime_s"`` (the wall cap bound: the order
        may depend on the machine's load) or ``"stop"`` (a caller's criterion); ``None`` for
        the exact methods.
    """

    order: tuple[int, ...]
    cost_s: float
    method: str
    optimal: bool
    closed: bool = False
    generations: int = 0
    runtime_s: float = 0.0
    history: tuple[float, ...] = ()
    seed: int = 0
    stopped_by: str | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise SequencingError(
                f"method must be one of {', '.join(METHODS)}, got {self.method!r}",
                field="method",
                value=self.method,
            )
        if not self.order or len(set(self.order)) != len(self.order):
            raise SequencingError(
                "order must list distinct node indices", field="order", value=self.order
            )
        if math.isnan(self.cost_s) or self.cost_s < 0:
            raise SequencingError(
                f"cost_s must be >= 0 or inf, got {self.cost_s!r}",
                field="cost_s",
                value=self.cost_s,
            )

    @property
    def feasible(self) -> bool:
        """``True`` when the order uses no failed pair (finite cost)."""
        return math.isfinite(self.cost_s)

    def summary(self) -> str:
        """One line: method, cost, size, generations and runtime."""
        kind = "closed tour" if self.closed else "open path"
        opt = ", optimal" if self.optimal else ""
        return (
            f"{self.method}{opt}: {kind} of {len(self.order)} nodes, {self.cost_s:.6g} s "
            f"({self.generations} generations, {self.runtime_s:.3f} s"
            + (f", stopped by {self.stopped_by})" if self.stopped_by else ")")
        )

    def __str__(self) -> str:
        return self.summary()


class SequencerCallbacks:
    """Hooks of the GA; the defaults do nothing. Subclass and override what you need."""

    def on_generation(self, generation: int, best_cost: float) -> None:
        """Called after each generation (1, 2, ...) with the best cost so far, s."""


def tour_cost(
    cost_s: npt.ArrayLike, order: Sequence[int] | IntArray, *, closed: bool = False
) -> float:
    """Summed transfer time of a visiting order.

    Parameters
    ----------
    cost_s
        (n, n) transfer times, s (validated like :func:`solve_sequence`'s).
    order
        (n,) every node index exactly once, in visiting order.
    closed
        Add the return arc from the last node to the first.

    Returns
    -------
    float
        ``sum(cost_s[order[k], order[k + 1]])`` (plus the return arc), s; ``inf`` if the order
        uses a failed pair. A single node costs 0.

    Raises
    ------
    SequencingError
        On an invalid matrix, or if ``order`` is not a permutation of ``range(n)``.
    """
    cost = check_cost_matrix(cost_s)
    n = cost.shape[0]
    idx = _check_order(order, n)
    return order_cost(cost, idx, closed=closed)


def _check_order(order: Sequence[int] | IntArray, n: int) -> IntArray:
    try:
        arr = np.asarray(order)
    except (TypeError, ValueError):
        arr = np.empty(0)
    if arr.ndim != 1 or arr.size != n or not np.issubdtype(arr.dtype, np.integer):
        raise SequencingError(
            f"order must list each of the {n} node indices once, got {order!r}",
            field="order",
            value=order,
        )
    idx = arr.astype(np.int64)
    if idx.min() < 0 or idx.max() >= n or np.unique(idx).size != n:
        raise SequencingError(
            f"order must be a permutation of range({n}), got {order!r}", field="order", value=order
        )
    return idx


def solve_sequence(
    cost_s: npt.ArrayLike,
    *,
    start: int = 0,
    closed: bool = False,
    params: GAParams | None = None,
    exact_max_n: int = 12,
    stop: StopCriterion | None = None,
    callbacks: SequencerCallbacks | None = None,
    initial: Sequence[int] | None = None,
    constraints: OrderConstraints | None = None,
) -> SequenceResult:
    """Best visiting order of the nodes of a transfer-time matrix.

    Parameters
    ----------
    cost_s
        (n, n) transfer times, s: ``cost_s[i, j]`` from node i to node j, >= 0, ``+inf`` for a
        failed pair; the diagonal is ignored.
    start
        Index of the first node.
    closed
        Minimize the closed tour (back to ``start``) instead of the open path.
    params
        GA settings (default :class:`GAParams`).
    exact_max_n
        Largest n solved exactly by Held-Karp (at most 16); 0 forces the GA for n >= 3.
    stop
        Stopping criterion of the GA, called once per generation; replaces the criteria of
        ``params`` (``generations`` scaled by ``node_generations``,
        ``no_improvement_generations``, ``max_runtime_s``).
    callbacks
        GA hooks (:class:`SequencerCallbacks`).
    initial
        (n,) an order to warm-start from (e.g. the last round's on a matrix that changed a
        little): it joins the GA's initial population (``params.warm_search = "ga"``) or the
        iterated local search starts from it (``"ils"``), with ``params.warm_ils_iterations``
        kicks per individual; either way the result is never worse than it on ``cost_s``.
        Ignored by the exact methods. With ``constraints`` an infeasible warm order is
        repaired first (:meth:`~planner.sequencing.constraints.OrderConstraints.repair`).
    constraints
        Order constraints over the n nodes (precedence, contiguous groups, group order; read
        from the start for open and closed tours alike): the result honours all of them, and
        Held-Karp's is the constrained optimum. ``None``: unconstrained (unchanged).

    Returns
    -------
    SequenceResult
        The order (starting with ``start``), its cost on ``cost_s`` (``inf`` if it needs a failed
        pair), the method and the GA statistics.

    Raises
    ------
    SequencingError
        If the matrix is not square 2-D with n >= 1, holds NaN, a negative value or ``-inf`` off
        the diagonal (the message names ``(i, j)`` and the value), ``start`` is out of range,
        ``exact_max_n`` is not an integer in [0, 16], or ``constraints`` are over another
        number of nodes or do not allow ``start`` first (field ``"start"``, the nodes that
        must precede it).
    """
    t0 = time.perf_counter()
    cost = check_cost_matrix(cost_s)
    n = cost.shape[0]
    start = check_start(start, n)
    params = GAParams() if params is None else params
    if not isinstance(params, GAParams):
        raise SequencingError(
            f"params must be a GAParams, got {type(params).__name__}", field="params"
        )
    if (
        isinstance(exact_max_n, bool)
        or not isinstance(exact_max_n, int)
        or not 0 <= exact_max_n <= HELD_KARP_MAX_N
    ):
        raise SequencingError(
            f"exact_max_n must be an integer in [0, {HELD_KARP_MAX_N}], got {exact_max_n!r}",
            field="exact_max_n",
            value=exact_max_n,
        )
    closed = bool(closed)
    cons = check_constraints(constraints, n, start)

    if n <= 2:
        order: tuple[int, ...] = (start,) if n == 1 else (start, 1 - start)
        return SequenceResult(
            order=order,
            cost_s=order_cost(cost, order, closed=closed),
            method="trivial",
            optimal=True,
            closed=closed,
            runtime_s=time.perf_counter() - t0,
            seed=params.seed,
        )
    if n <= exact_max_n:
        order, total = held_karp(cost, start=start, closed=closed, constraints=cons)
        return SequenceResult(
            order=order,
            cost_s=total,
            method="held-karp",
            optimal=True,
            closed=closed,
            runtime_s=time.perf_counter() - t0,
            seed=params.seed,
        )
    crit = params.stop_criterion(n) if stop is None else stop
    hooks = SequencerCallbacks() if callbacks is None else callbacks
    warm = None if initial is None else _check_order(initial, n)
    large = params.is_large(n)
    solve = _large_ils if large else _memetic_ga
    best, generations, history = solve(cost, start, closed, params, crit, hooks, warm, cons)
    if cons is not None and not cons.is_feasible(best):  # pragma: no cover - a safety net
        logger.warning("sequence: the GA's order broke a constraint; repaired")
        best = cons.repair(_rotated(best, start))
    result = SequenceResult(
        order=tuple(int(k) for k in best),
        cost_s=order_cost(cost, best, closed=closed),
        method="ils" if large else "memetic-ga",
        optimal=False,
        closed=closed,
        generations=generations,
        runtime_s=time.perf_counter() - t0,
        history=tuple(history),
        seed=params.seed,
        stopped_by=stopped_by(crit),
    )
    if result.stopped_by == "max_runtime_s":
        logger.info("sequence: the wall-time cap max_runtime_s = %g s bound", params.max_runtime_s)
    logger.debug("sequence: %s", result.summary())
    return result


def _memetic_ga(
    cost: FloatArray,
    start: int,
    closed: bool,
    params: GAParams,
    stop: StopCriterion,
    callbacks: SequencerCallbacks,
    initial: IntArray | None = None,
    cons: OrderConstraints | None = None,
) -> tuple[IntArray, int, list[float]]:
    """Run the GA; returns the best order (start first), the generations run and the history.

    With ``cons`` every individual is feasible: seeds and children are repaired, and the
    kernels check every move (their ``prec`` and ``gid``)."""
    kern = _kernels()
    prec, gid = (_NO_PREC, _NO_GID) if cons is None else cons.kernel_arrays()
    if cons is not None and initial is not None:
        initial = cons.repair(_rotated(initial, start))
    n = cost.shape[0]
    work = penalized_matrix(cost)
    if not closed:
        work[:, start] = 0.0  # the open path: a closed tour whose return arc is free
    np.fill_diagonal(work, 0.0)
    # The search runs on `search`, which ranks every tour as `work` does (equal up to a constant).
    if params.assignment_relaxation:
        succ, search = assignment_relaxation(work)
    else:
        succ, search = None, work
    ranked = search.copy()
    np.fill_diagonal(ranked, np.inf)
    neigh = _neighbour_lists(ranked, min(params.neighbours, n - 1))
    eps = 1e-12 * n * max(1.0, float(search.max()))
    rng = np.random.default_rng(params.seed)
    size = params.population_size
    use_ls = params.local_search
    steps = params.ils_kicks(warm=initial is not None)
    if initial is not None and use_ls and params.warm_search == "ils":
        return _warm_ils(
            kern,
            work,
            search,
            neigh,
            eps,
            start,
            initial,
            steps,
            params,
            stop,
            callbacks,
            rng,
            prec,
            gid,
        )

    # Initial population: the patched assignment tour, nearest-neighbour tours from the start
    # and from other first nodes, then random permutations of the non-start nodes.
    others = np.array([k for k in range(n) if k != start], dtype=np.int64)
    pop = np.empty((size, n), dtype=np.int64)
    seeds: list[IntArray] = []
    if initial is not None:
        seeds.append(initial.astype(np.int64).copy())
    if succ is not None and not (initial is not None and params.warm_ils_iterations is not None):
        seeds.append(patched_tour(work, succ))  # a cold start's best seed; a warm one has its own
    n_greedy = min(params.greedy_starts, n)
    firsts = [start, *rng.choice(others, size=max(0, n_greedy - 1), replace=False).tolist()]
    if cons is None:
        seeds += [kern.nearest_neighbour(work, first, start) for first in firsts[:n_greedy]]
    else:  # the nearest neighbour that respects the constraints, from the start
        seeds += [
            cons.nearest_neighbour(work, start)
            if first == start
            else kern.nearest_neighbour(work, first, start)
            for first in firsts[:n_greedy]
        ]
    buf = np.empty(n, dtype=np.int64)
    for k in range(size):
        if k < len(seeds):
            pop[k] = seeds[k]
            kern.rotate(pop[k], start, buf)
        else:
            pop[k, 0] = start
            pop[k, 1:] = rng.permutation(others)
        if cons is not None:
            pop[k] = cons.repair(pop[k])
    costs = kern.improve_all(
        search,
        neigh,
        pop,
        start,
        eps,
        use_ls,
        _draw_kicks(rng, size, steps, n, params.kick_length),
        prec,
        gid,
    )

    best_k = int(np.argmin(costs))
    best_search = float(costs[best_k])
    best = pop[best_k].copy()
    best_cost = float(kern.tour_length(work, best))
    history = [best_cost]
    m = n - 1
    n_off = size - params.elite_count
    generation = 0
    while not stop(best_cost):
        generation += 1
        draws = rng.integers(0, size, size=(n_off, 2, params.tournament_size))
        winners = np.take_along_axis(draws, costs[draws].argmin(axis=2)[:, :, None], axis=2)
        parents = np.ascontiguousarray(winners[:, :, 0])
        cuts = np.sort(rng.integers(0, m, size=(n_off, 2)), axis=1)
        do_cx = rng.random(n_off) < params.crossover_rate
        do_mut = rng.random(n_off) < params.mutation_rate
        mutations = np.sort(rng.integers(0, m + 1, size=(n_off, 3)), axis=1)
        kicks = _draw_kicks(rng, n_off, steps, n, params.kick_length)
        off = np.empty((n_off, n), dtype=np.int64)
        if cons is None:
            off_cost = kern.breed(
                search,
                neigh,
                pop,
                parents,
                cuts,
                do_cx,
                do_mut,
                mutations,
                kicks,
                start,
                eps,
                use_ls,
                off,
                prec,
                gid,
            )
        else:
            _breed_repaired(kern, cons, pop, parents, cuts, do_cx, do_mut, mutations, off)
            off_cost = kern.improve_all(search, neigh, off, start, eps, use_ls, kicks, prec, gid)
        pop, costs = _survivors(pop, costs, off, off_cost)
        k = int(np.argmin(costs))
        if costs[k] < best_search:
            best_search = float(costs[k])
            best = pop[k].copy()
            best_cost = float(kern.tour_length(work, best))
        history.append(best_cost)
        callbacks.on_generation(generation, best_cost)
    return best, generation, history


def _large_ils(
    cost: FloatArray,
    start: int,
    closed: bool,
    params: GAParams,
    stop: StopCriterion,
    callbacks: SequencerCallbacks,
    initial: IntArray | None = None,
    cons: OrderConstraints | None = None,
) -> tuple[IntArray, int, list[float]]:
    """The iterated local search of a large instance (``params.large_n``); returns what
    :func:`_memetic_ga` returns.

    One order — ``initial`` (repaired under ``cons``) or the nearest-neighbour tour from the
    start — is brought to a local optimum (every node's don't-look bit on), then each
    generation kicks it ``ils_kicks * (population_size - elite_count)`` times; a kick is kept
    when the order is not longer, so its cost never grows. The search runs on the working
    matrix itself (no assignment relaxation) and keeps no (n, n) array besides it."""
    kern = _kernels()
    prec, gid = (_NO_PREC, _NO_GID) if cons is None else cons.kernel_arrays()
    n = cost.shape[0]
    work = penalized_matrix(cost)
    if not closed:
        work[:, start] = 0.0  # the open path: a closed tour whose return arc is free
    np.fill_diagonal(work, 0.0)
    neigh = kern.neighbour_lists(work, min(params.neighbours, n - 1))
    eps = 1e-12 * n * max(1.0, float(work.max()))
    rng = np.random.default_rng(params.seed)
    buf = np.empty(n, dtype=np.int64)
    if initial is not None:
        tour = initial.astype(np.int64).copy()
        kern.rotate(tour, start, buf)
        if cons is not None:
            tour = cons.repair(tour)
    elif cons is not None:
        tour = cons.nearest_neighbour(work, start).astype(np.int64)
    else:
        tour = kern.nearest_neighbour(work, start, start)
    no_kicks = np.zeros((0, 4), dtype=np.int64)
    kern.improve(work, neigh, tour, start, eps, no_kicks, prec, gid, True)
    best_cost = float(kern.tour_length(work, tour))
    history = [best_cost]
    steps = max(1, params.ils_kicks(warm=initial is not None)) * max(
        1, params.population_size - params.elite_count
    )
    generation = 0
    while not stop(best_cost):
        generation += 1
        kicks = _draw_kicks(rng, 1, steps, n, params.kick_length)[0]
        kern.improve(work, neigh, tour, start, eps, kicks, prec, gid, True)
        best_cost = float(kern.tour_length(work, tour))
        history.append(best_cost)
        callbacks.on_generation(generation, best_cost)
    return tour, generation, history


def _warm_ils(
    kern: SimpleNamespace,
    work: FloatArray,
    search: FloatArray,
    neigh: IntArray,
    eps: float,
    start: int,
    initial: IntArray,
    steps: int,
    params: GAParams,
    stop: StopCriterion,
    callbacks: SequencerCallbacks,
    rng: np.random.Generator,
    prec: IntArray,
    gid: IntArray,
) -> tuple[IntArray, int, list[float]]:
    """The warm start's iterated local search: the order is repaired by the local search, then
    each generation kicks it ``steps`` times (a kick is kept when the order is not longer, so
    its length never grows). Returns what :func:`_memetic_ga` returns."""
    n = work.shape[0]
    steps = max(1, steps)
    tour = initial.astype(np.int64).copy()
    kern.rotate(tour, start, np.empty(n, dtype=np.int64))
    kern.improve(
        search, neigh, tour, start, eps, np.zeros((0, 4), dtype=np.int64), prec, gid, False
    )
    best_cost = float(kern.tour_length(work, tour))
    history = [best_cost]
    generation = 0
    while not stop(best_cost):
        generation += 1
        kicks = _draw_kicks(rng, 1, steps, n, params.kick_length)[0]
        kern.improve(search, neigh, tour, start, eps, kicks, prec, gid, False)
        best_cost = float(kern.tour_length(work, tour))
        history.append(best_cost)
        callbacks.on_generation(generation, best_cost)
    return tour, generation, history


_NO_PREC = np.zeros((0, 0), dtype=np.int64)
_NO_GID = np.zeros(0, dtype=np.int64)
"""The kernels' order constraints when there are none (every check skipped)."""


def _rotated(order: IntArray, first: int) -> IntArray:
    """``order`` rotated (cyclically) to begin with ``first``."""
    k = int(np.flatnonzero(order == first)[0])
    return np.roll(order, -k)


def _breed_repaired(
    kern: SimpleNamespace,
    cons: OrderConstraints,
    pop: IntArray,
    parents: IntArray,
    cuts: IntArray,
    do_cx: npt.NDArray[np.bool_],
    do_mut: npt.NDArray[np.bool_],
    mutations: IntArray,
    off: IntArray,
) -> None:
    """The constrained offspring into ``off``: the crossover and mutation of the kernels'
    breeding (the same draws), each child then repaired to a feasible order (start first)."""
    n = pop.shape[1]
    used = np.zeros(n, dtype=np.int64)
    buf = np.empty(n, dtype=np.int64)
    for o in range(parents.shape[0]):
        child = off[o]
        first = pop[parents[o, 0]]
        if do_cx[o]:
            kern.order_crossover(first, pop[parents[o, 1]], cuts[o, 0], cuts[o, 1], child, used)
        else:
            child[:] = first
        if do_mut[o]:
            kern.exchange(child, mutations[o, 0], mutations[o, 1], mutations[o, 2], buf)
        child[:] = cons.repair(child)


def _neighbour_lists(ranked: FloatArray, count: int) -> IntArray:
    """(2, n, count): each node's cheapest successors and cheapest predecessors, cheapest first.

    ``ranked`` is the (n, n) working matrix with ``inf`` on the diagonal.
    """
    return np.ascontiguousarray(np.stack([_cheapest(ranked, count), _cheapest(ranked.T, count)]))


def _cheapest(ranked: FloatArray, count: int) -> IntArray:
    """(n, count) column indices of each row's ``count`` smallest entries, smallest first, ties
    by index (as a stable sort of the rows): a partial selection, then a sort of the selected
    only, about 3 times faster at n = 1000; a row with a tie across the selection's edge is
    sorted whole."""
    n = ranked.shape[1]
    if count >= n:
        return np.argsort(ranked, axis=1, kind="stable").astype(np.int64)
    part = np.argpartition(ranked, count, axis=1)[:, : count + 1]
    vals = np.take_along_axis(ranked, part, axis=1)
    keep = np.lexsort((part, vals), axis=1)
    part = np.take_along_axis(part, keep, axis=1)
    vals = np.take_along_axis(vals, keep, axis=1)
    out = part[:, :count].astype(np.int64)
    for i in np.nonzero(vals[:, count - 1] == vals[:, count])[0]:
        out[i] = np.argsort(ranked[i], kind="stable")[:count]
    return out


def _draw_kicks(
    rng: np.random.Generator, count: int, steps: int, n: int, max_length: int, segments: int = 3
) -> IntArray:
    """(count, steps, segments + 1) increasing cut positions in ``(0, n]`` of local kicks.

    Each of the ``segments`` consecutive segments is 1..``max_length`` nodes long (fewer near
    the end of the tour), so a kick perturbs the tour locally and the local search repairs it.
    """
    need = segments + 1
    if steps == 0 or n < need + 1:
        return np.zeros((count, 0, need), dtype=np.int64)
    cuts = np.empty((count, steps, need), dtype=np.int64)
    cuts[..., 0] = rng.integers(1, n - segments + 1, size=(count, steps))
    u = rng.random((count, steps, segments))
    for k in range(1, need):
        room = n - cuts[..., k - 1] - (segments - k)  # leave one node per later segment
        cuts[..., k] = (
            cuts[..., k - 1] + 1 + (u[..., k - 1] * np.minimum(max_length, room)).astype(np.int64)
        )
    return cuts


def _survivors(
    pop: IntArray, costs: FloatArray, off: IntArray, off_cost: FloatArray
) -> tuple[IntArray, FloatArray]:
    """The next population: the best distinct orders among the old population and the offspring.

    This (mu + lambda) replacement is elitist (the best orders always survive, the
    ``elite_count`` best of the old population among them) and drops copies, so that one order
    cannot crowd the population out. If too few distinct orders exist, the best is repeated.
    """
    size = pop.shape[0]
    pool = np.concatenate([pop, off])
    vals = np.concatenate([costs, off_cost])
    keep: list[int] = []
    seen: set[bytes] = set()
    for k in np.argsort(vals, kind="stable"):
        key = pool[k].tobytes()
        if key in seen:
            continue
        seen.add(key)
        keep.append(int(k))
        if len(keep) == size:
            break
    keep += [keep[0]] * (size - len(keep))
    return pool[keep], vals[keep]


def _kernels() -> SimpleNamespace:
    """The compiled GA kernels of :mod:`planner.sequencing.kernels` (numba is imported on the
    first GA solve, not by ``import planner``)."""
    from planner.sequencing.kernels import compiled

    return compiled()
