"""The planning pipeline: a task in, a :class:`~planner.result.PlanResult` out, in named stages.

:func:`plan` runs :data:`STAGES` in order, each a function from what the earlier ones made to
what the later ones need:

- ``ik`` (:func:`resolve_nodes`): the configurations of the points (given, or one IK solution
  per position by the task's policy) and the node list (the start first when it is a separate
  configuration);
- ``matrix``: T_ij over the pairs the plan can use, over any executor and pair store;
- ``sequencing``: the visiting order on T;
- ``baselines`` (:mod:`planner.baselines`): the shortest tool path's order, with line moves
  and with optimized transfers (and the fixed-spin plan for configuration-choosing plans); for
  a task with a ``cell`` the line moves are made collision-free the way offline-programming
  tools do it (joint lines between standoffs raised along the axes until clear);
- ``polish`` (six-axis robots, ``options.transfer.polish_evaluations``): the search of the
  order's legs continued from their solutions (every leg of a short order; a long one shares a
  budget of ``options.transfer.polish_legs`` legs);
- ``legs``: every leg of the order re-timed with toppra, verified at a fine step (for a task
  with a ``cell``, its clearance too: :mod:`planner.collision`).

With process moves (``options.process.standoff_m`` > 0 and axis points, :mod:`planner.process`)
the ``ik`` stage also follows every candidate's straight tool line; the nodes are then the
standoff configurations, the sequencer sees T_ij plus the straight moves' times, and the
``legs`` stage lists each transfer between its retract and its approach, joined into one
motion where that is faster and verified (:func:`planner.legs.join_legs`).

A task with a ``cell`` builds its collision world in the ``ik`` stage; colliding start and point
configurations are refused or dropped there (:mod:`planner.collision`). Every exact pair of the
matrix (and the polish) is then searched with collision as a constraint
(:meth:`planner.collision.TaskCollision.matrix_collision`): a pair with no clear path found is
a failure (``matrix.failures``, reason ``collision``) the sequencer goes around. The legs are
verified independently; one that still collides is returned with ``verified`` false and
``collision.legs_in_collision`` naming it.

:func:`planner.check.check_task` runs the same prelude (:func:`planner.check.prelude`: task,
robot, given configurations, IK options) and a budgeted reachability check, so a service can
refuse a task up front with the error the job would raise. Progress, stage changes and
cancellation reach the caller through one :class:`PlanCallbacks` object.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.baselines import (
    RaisedLeg,
    RaisedStandoffs,
    build_baselines,
    euclidean_order,
    olp_failed,
    process_s,
)
from planner.check import (
    collision_prelude,
    prelude,
)
from planner.exceptions import TransferError
from planner.legs import collision_info, legs_on_workers, plan_legs, process_info
from planner.matrix.fill import fill_transfer_matrix, lexicographic_ranks
from planner.matrix.lazy import FullMatrix, LazyMatrix, MatrixSource, leg_pairs, velocity_bound
from planner.matrix.sparse import (
    DENSE_MAX_NODES,
    ClusterMask,
    NodeCostAdded,
    PairTable,
    SparseCost,
    clustered_full_computations,
)
from planner.nodes import Nodes, point_ik, resolve_nodes
from planner.progress import STAGES, PlanProgress, ProgressModel, StageCosts
from planner.result import (
    Baselines,
    CollisionInfo,
    Leg,
    MatrixStats,
    PairFailure,
    PlanResult,
    PointResult,
    PolishInfo,
    ProcessInfo,
    RobotInfo,
    RoundStats,
    SequencerInfo,
    StartInfo,
)
from planner.sequencing.gtsp import solve_gtsp
from planner.sequencing.sequencer import GAParams, SequenceResult, solve_sequence
from planner.task import Task
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.cell.pairs import MatrixCollision
    from planner.kinematics.robot import Robot
    from planner.matrix.fill import PairOutcome, PairStore, TransferMatrix
    from planner.timing.transfer import TransferParams

__all__ = ["STAGES", "PlanCallbacks", "plan"]

logger = logging.getLogger(__name__)

_BASELINE_DETOURS = 8
"""Most times the tool-path order is solved again around failed transfers."""


class PlanCallbacks:
    """Hooks of :func:`plan`; the defaults do nothing. Subclass and override what you need."""

    def on_stage(self, name: str) -> None:
        """Called as each of :data:`STAGES` begins."""

    def on_progress(self, done: int, total: int) -> None:
        """Called as pairs of the T_ij fill complete: ``done`` of ``total``."""

    def on_plan_progress(self, progress: PlanProgress) -> None:
        """Called as the whole plan moves on (:mod:`planner.progress`): one fraction that never
        goes back, weighted by the stages' estimated costs, the stage and the time left; last
        with fraction 1 and stage ``"done"``."""

    def on_pair(self, i: int, j: int, outcome: PairOutcome) -> None:
        """Called with every pair outcome computed by this run (node indices i, j)."""

    def on_round(self, round_: int) -> None:
        """Called as each round of a lazy matrix begins (1, 2, ...): sequence on exact times
        where known and estimates elsewhere, then confirm the pairs the order needs."""

    def should_cancel(self) -> bool:
        """Polled between pairs; True stops the plan with a ``CancelledError``."""
        return False


def _round_params(task: Task, warm: SequenceResult | None) -> GAParams:
    """The GA settings of a round: the task's, or for a later round of a lazy matrix (a few
    changed pairs, a warm start) stopped after ``options.matrix.warm_generations`` quiet ones."""
    params = task.options.sequencer
    if warm is None:
        return params
    quiet = min(params.no_improvement_generations, task.options.matrix.warm_generations)
    return dataclasses.replace(params, no_improvement_generations=quiet)


def _sequence(
    task: Task,
    nodes: Nodes,
    cost: FloatArray | SparseCost,
    failures: Callable[[], Sequence[tuple[int, int, str]]],
    warm: SequenceResult | None,
) -> SequenceResult:
    """The ``sequencing`` stage: the order on T; an error naming the failed pairs (read from
    ``failures`` only then) if every order needs one."""
    opts = task.options
    params = _round_params(task, warm)
    if nodes.clusters is not None:
        seq = solve_gtsp(
            cost,
            nodes.clusters,
            start_cluster=nodes.cluster_of(nodes.start),
            closed=task.return_to_start,
            params=params,
            exact_max_n=opts.exact_max_n,
            initial=None if warm is None else warm.order,
            constraints=nodes.constraints,
        )
    else:
        assert isinstance(cost, np.ndarray)  # sparse only over clusters
        seq = solve_sequence(
            cost,
            start=nodes.start,
            closed=task.return_to_start,
            params=params,
            exact_max_n=opts.exact_max_n,
            initial=None if warm is None else warm.order,
            constraints=nodes.constraints,
        )
    if not math.isfinite(seq.cost_s):
        failed = failures()
        fails = "; ".join(f"{nodes.ids[i]}->{nodes.ids[j]}: {why}" for i, j, why in failed[:10])
        raise TransferError(
            f"no visiting order avoids the {len(failed)} transfer(s) that failed: {fails}",
            field="points",
            value=len(failed),
        )
    return seq


def _needed(task: Task, nodes: Nodes) -> np.ndarray[Any, np.dtype[np.bool_]]:
    """(n, n) the ordered pairs a plan may use: no pair within a cluster, and an open path
    never enters the start (its cluster)."""
    n = nodes.n
    if nodes.clusters is None:
        needed = ~np.eye(n, dtype=bool)
        if not task.return_to_start:
            needed[:, nodes.start] = False
        return needed
    cl = nodes.clusters
    needed = np.asarray(cl[:, None] != cl[None, :], dtype=bool)
    if not task.return_to_start:
        needed[:, cl == cl[nodes.start]] = False
    return needed


def _matrix_source(
    task: Task, robot: Robot, nodes: Nodes, collision: MatrixCollision | None = None
) -> MatrixSource:
    """The full matrix, or the lazy one (``options.matrix``); ``collision`` (a task with a
    cell) makes its exact pairs collision-free."""
    n, opts = nodes.n, task.options
    transfer = opts.transfer.for_plan(task.n_points)  # a smaller search in a very large plan
    if nodes.clusters is not None and n > DENSE_MAX_NODES and opts.matrix.lazy_for(n):
        barred = -1 if task.return_to_start else nodes.cluster_of(nodes.start)
        return LazyMatrix(robot, nodes.q, transfer, opts.matrix,
                          ClusterMask(nodes.clusters, barred), True, collision=collision,
                          sparse=True)  # fmt: skip
    needed = _needed(task, nodes)
    if opts.matrix.lazy_for(n):
        return LazyMatrix(
            robot, nodes.q, transfer, opts.matrix, needed, nodes.gtsp, collision=collision
        )
    return FullMatrix(robot, nodes.q, transfer, needed, collision=collision)


def _point_of(task: Task, nodes: Nodes, v: int) -> int | None:
    """The task point of node ``v`` (``None`` for a start configuration)."""
    k = nodes.cluster_of(v) - (1 if task.start_kind == "q" else 0)
    return k if k >= 0 else None


class _Cumulative:
    """Progress over the rounds: pairs done and planned so far."""

    def __init__(self, cb: PlanCallbacks, model: ProgressModel | None = None) -> None:
        self.cb = cb
        self.model = model
        self.base_done = 0
        self.base_total = 0
        self.done = 0
        self.total = 0

    def begin(self) -> None:
        self.base_done += self.done
        self.base_total += self.total
        self.done = self.total = 0

    def __call__(self, done: int, total: int) -> None:
        self.done, self.total = done, total
        self.cb.on_progress(self.base_done + done, self.base_total + total)
        if self.model is not None:
            self.model.pairs(self.base_done + done, self.base_total + total)


def _workers(executor: cf.Executor | None) -> int:
    """How many pairs ``executor`` computes at once (1 for none or an unknown kind)."""
    n = getattr(executor, "_max_workers", None)
    return n if isinstance(n, int) and n > 0 else 1


def _compute(
    source: MatrixSource,
    pairs: Sequence[tuple[int, int]],
    stage: Callable[[str], AbstractContextManager[None]] | None,
    progress: _Cumulative,
    cb: PlanCallbacks,
    executor: cf.Executor | None,
    known: Mapping[tuple[int, int], PairOutcome] | None,
    store: PairStore | None,
) -> None:
    """The ``matrix`` stage of a round (inside the current stage when ``stage`` is None): make
    ``pairs`` exact, or stop on a cancel."""
    if not pairs:
        return
    with stage("matrix") if stage is not None else contextlib.nullcontext():
        progress.begin()
        ok = source.compute(
            pairs,
            executor=executor,
            progress=progress,
            cancel=cb.should_cancel,
            known=known,
            on_pair=cb.on_pair,
            store=store,
        )
    if not ok:
        raise cf.CancelledError("the plan was cancelled during the T_ij fill")


def _known(source: MatrixSource, p: tuple[int, int]) -> bool:
    return not isinstance(source, LazyMatrix) or source.exact(*p)  # no (n, n) matrix built


def _exact_pairs(source: MatrixSource) -> set[tuple[int, int]]:
    """The pairs a lazy matrix holds exact so far (none for a full one: it has them all)."""
    return set(source.outcomes) if isinstance(source, LazyMatrix) else set()


_ROUND_DETOURS = 16
"""Most times :func:`_rounds`, out of rounds with a failed leg in its order that the exact pairs
cannot mend, sequences again on the estimates around it (each time only the new order's own
legs are made exact)."""

_BASELINE_ROUNDS = 3
"""Most sequence-and-confirm rounds of the fixed-spin baseline (its own; the plan's are
``options.matrix.max_rounds``): on estimates, on its legs made exact, and once on the candidates
around them; its own legs are then made exact (:func:`_rounds`). On the UR5's 40-hole panel its
later rounds confirmed 57 more pairs and left its cycle where the third had put it."""


def _baseline_task(task: Task) -> Task:
    """``task`` with the fixed-spin baseline's rounds (:data:`_BASELINE_ROUNDS` at most)."""
    m = task.options.matrix
    if m.max_rounds <= _BASELINE_ROUNDS:
        return task
    matrix = dataclasses.replace(m, max_rounds=_BASELINE_ROUNDS)
    return dataclasses.replace(task, options=dataclasses.replace(task.options, matrix=matrix))


@dataclass(eq=False)
class _Run:
    """What every ``matrix`` step of a plan shares: the source, stages, progress, executor."""

    source: MatrixSource
    stage: Callable[[str], AbstractContextManager[None]]
    progress: _Cumulative
    cb: PlanCallbacks
    executor: cf.Executor | None
    known: Mapping[tuple[int, int], PairOutcome] | None
    store: PairStore | None

    def compute(
        self,
        pairs: Sequence[tuple[int, int]],
        stage: Callable[[str], AbstractContextManager[None]] | None,
    ) -> None:
        _compute(self.source, pairs, stage, self.progress, self.cb, self.executor, self.known,
                 self.store)  # fmt: skip


def _rounds(
    run: _Run,
    task: Task,
    sequence: Callable[[FloatArray | SparseCost, SequenceResult | None], SequenceResult],
    *,
    rounds: bool,
    allowed: np.ndarray[Any, np.dtype[np.bool_]] | None = None,
    detail: list[RoundStats] | None = None,
) -> SequenceResult:
    """Sequence and confirm until the order needs no new exact pair (or out of rounds, or, with
    ``rounds``, a round changed the order's cost by less than
    ``options.matrix.round_tolerance_s``; a baseline's rounds run to the end).

    ``rounds`` reports each round (stages ``matrix`` / ``sequencing``, :meth:`PlanCallbacks.
    on_round`, a log line); otherwise the work runs inside the caller's stage. ``allowed`` (n,)
    restricts the confirmed candidates to those nodes (a baseline on a subset of them).
    ``detail`` collects a :class:`RoundStats` per round. However the rounds end, the returned
    order's own legs are exact; a failed one is detoured (:data:`_ROUND_DETOURS`), so that the
    order needs a failed pair only where no detour found an order without.
    """
    source, closed, opts = run.source, task.return_to_start, task.options
    lazy = isinstance(source, LazyMatrix)
    stage = run.stage if rounds else None
    tolerance = opts.matrix.round_tolerance_s if rounds else 0.0  # the plan's rounds only

    def in_stage(name: str) -> AbstractContextManager[None]:
        return stage(name) if stage is not None else contextlib.nullcontext()

    seq: SequenceResult | None = None
    n_rounds = detours = 0
    settled = False  # the last round changed the cost by less than the tolerance
    while True:
        order = None if seq is None else seq.order
        pairs = source.next_pairs(order, closed, allowed=allowed)
        last = n_rounds >= opts.matrix.max_rounds
        if seq is not None and (not pairs or last or settled):
            leg_set = set(leg_pairs(seq.order, closed))
            own = [p for p in pairs if p in leg_set or (p[1], p[0]) in leg_set]
            t0 = time.perf_counter()
            if own:  # out of rounds or settled: the order's own legs are made exact
                run.compute(own, stage)
            if isinstance(source, LazyMatrix) and detours < _ROUND_DETOURS and any(
                source.failed(i, j) for i, j in leg_pairs(seq.order, closed)
            ):
                # A failed leg the exact pairs cannot mend: sequence again on the estimates
                # (failed pairs inf) and confirm that order, unless it is the same order.
                detours += 1
                before_order = seq.order
                with in_stage("sequencing"):
                    seq = sequence(source.cost_matrix(), seq)
                if seq.order != before_order:
                    continue
            if own:
                with in_stage("sequencing"):  # the order kept, or mended on exact pairs
                    seq = sequence(source.cost_matrix(exact_only=True), seq)
            if rounds and lazy and pairs:
                logger.info(
                    "rounds: %s after %d, %d pairs left; %d own legs made exact, %d detour(s), "
                    "cost %.6g s (%.1f s)", "settled" if settled else "out of rounds", n_rounds,
                    len(pairs), len(own), detours, seq.cost_s, time.perf_counter() - t0,
                )  # fmt: skip
            break
        n_rounds += 1
        if rounds:
            source.rounds += 1
            if lazy:
                run.cb.on_round(source.rounds)
                if run.progress.model is not None:
                    run.progress.model.round(source.rounds)
        t0 = time.perf_counter()
        if pairs:
            run.compute(pairs, stage)
        t1 = time.perf_counter()
        before = None if seq is None else seq.cost_s
        with in_stage("sequencing"):
            seq = sequence(source.cost_matrix(), seq)
        change = None if before is None else seq.cost_s - before
        settled = change is not None and tolerance > 0 and abs(change) < tolerance
        info = RoundStats(
            round=n_rounds,
            pairs_confirmed=len(pairs),
            cycle_s=seq.cost_s,
            cycle_change_s=change,
            matrix_s=t1 - t0,
            sequencing_s=time.perf_counter() - t1,
            stopped_by=seq.stopped_by,
        )
        if detail is not None:
            detail.append(info)
        if rounds and lazy:
            logger.info(
                "round %d: %d pairs confirmed, cost %.6g s (%s), matrix %.1f s, "
                "sequencing %.1f s%s",
                info.round, info.pairs_confirmed, info.cycle_s,
                "first" if change is None else f"{change:+.4g} s", info.matrix_s,
                info.sequencing_s, f", GA stopped by {seq.stopped_by}" if seq.stopped_by else "",
            )  # fmt: skip
    assert seq is not None
    return seq


def _moving(
    matrix: TransferMatrix, seq: SequenceResult, closed: bool, nodes: Nodes | None = None
) -> float:
    """The exact moving time of an order, s (``inf`` if a leg is not exact or failed), its
    straight moves included (``nodes`` with process moves)."""
    legs = leg_pairs(seq.order, closed)
    t = sum(float(matrix.duration_s[i, j]) for i, j in legs)
    if nodes is not None:
        t += process_s(nodes, legs)
    return t if math.isfinite(t) else math.inf


def _with_process(
    nodes: Nodes,
    sequence: Callable[[FloatArray | SparseCost, SequenceResult | None], SequenceResult],
) -> Callable[[FloatArray | SparseCost, SequenceResult | None], SequenceResult]:
    """``sequence`` on T_ij plus the straight moves' node costs (retract_i + approach_j):
    the sequencer and the configuration choice see them beside the transfers (a sparse cost
    gets them per node, never as an (n, n) array)."""
    if nodes.process is None:
        return sequence
    process = nodes.process

    def with_cost(cost: FloatArray | SparseCost, warm: SequenceResult | None) -> SequenceResult:
        if isinstance(cost, SparseCost):
            added: Any = NodeCostAdded(cost, process.retract_s, process.approach_s)
            return sequence(added, warm)
        return sequence(cost + process.pair_cost(), warm)

    return with_cost


def _node_mask(n: int, nodes: IntArray | None) -> np.ndarray[Any, np.dtype[np.bool_]]:
    mask = np.zeros(n, dtype=bool)
    if nodes is not None:
        mask[nodes] = True
    return mask


def _fixed_sequencer(
    task: Task,
    nodes: Nodes,
    source: MatrixSource,
    plan_seq: SequenceResult | None = None,
    costs: list[float] | None = None,
) -> Callable[[FloatArray | SparseCost, SequenceResult | None], SequenceResult]:
    """The sequencer of the one-configuration-per-point baseline: the ATSP on the fixed
    nodes' sub-matrix, its order mapped back to node indices.

    ``plan_seq`` (the plan's order) starts its first round warm: the plan's order of the points
    on the fixed nodes (always a valid order of them: the same clusters, the same constraints),
    searched with a warm round's settings (:func:`_round_params`); later rounds start from the
    last, as the plan's do. ``costs`` collects each sequencing's cost, s."""
    assert nodes.fixed is not None
    fixed = nodes.fixed
    where = {int(v): k for k, v in enumerate(fixed.tolist())}
    start = where[int(fixed[nodes.cluster_of(nodes.start)])]
    opts = task.options
    first: list[int] | None = None
    if plan_seq is not None:  # the fixed node of each cluster is its row of the sub-matrix
        first = [nodes.cluster_of(v) for v in plan_seq.order]

    def sequence(cost: FloatArray | SparseCost, warm: SequenceResult | None) -> SequenceResult:
        sub = np.asarray(cost[np.ix_(fixed, fixed)], dtype=float)
        params = _round_params(task, warm if warm is not None else plan_seq)
        initial = first if warm is None else [where[v] for v in warm.order]
        seq = solve_sequence(
            sub,
            start=start,
            closed=task.return_to_start,
            params=params,
            exact_max_n=opts.exact_max_n,
            initial=initial,
            constraints=nodes.constraints,  # over the clusters: the rows of sub
        )
        if costs is not None:
            costs.append(seq.cost_s)
        return dataclasses.replace(seq, order=tuple(int(fixed[i]) for i in seq.order))

    return sequence


# --------------------------------------------------------------------------------------------
# The pipeline


def plan(
    task: Task | Mapping[str, Any],
    *,
    robot: Robot | None = None,
    executor: cf.Executor | None = None,
    callbacks: PlanCallbacks | None = None,
    known: Mapping[tuple[int, int], PairOutcome] | None = None,
    store: PairStore | None = None,
) -> PlanResult:
    """Plan a task: IK, T_ij, sequencing, baselines and verified legs.

    Parameters
    ----------
    task
        A :class:`~planner.task.Task` or a task document.
    robot
        The robot, if already loaded (default: loaded from ``task.robot``).
    executor
        Where the transfer pairs run (default serially in this thread).
    callbacks
        Stage, progress, pair and cancellation hooks (:class:`PlanCallbacks`).
    known, store
        Outcomes already computed, keyed by node pair, and a durable
        :class:`~planner.matrix.fill.PairStore` keyed by content (see
        :func:`planner.matrix.fill.fill_transfer_matrix`).

    Returns
    -------
    PlanResult

    Raises
    ------
    TaskError, RobotModelError, IKError
        Bad task, bad robot, unreachable points (one error listing all of them).
    TransferError
        No order avoids the pairs that failed.
    concurrent.futures.CancelledError
        :meth:`PlanCallbacks.should_cancel` returned True.
    """
    cb = callbacks or PlanCallbacks()
    timings: dict[str, float] = {}
    t_total = time.perf_counter()
    t_start = time.monotonic()
    model: ProgressModel | None = None

    @contextmanager
    def stage(name: str) -> Iterator[None]:
        cb.on_stage(name)
        if model is not None:
            model.stage(name)
        t0 = time.perf_counter()
        yield
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    cb.on_plan_progress(PlanProgress(0.0, "ik", None, 0.0))
    with stage("ik"):
        task, robot, start_q, given = prelude(task, robot)
        collision = collision_prelude(task, robot, start_q)
        nodes = resolve_nodes(task, robot, start_q, given, collision, executor)
    opts, closed = task.options, task.return_to_start
    # T_ij and the order, in rounds: every pair then one sequence (full), or sequence on
    # estimates and confirm the pairs the order needs until it needs no new one (lazy).
    pairs_collision = (
        None
        if collision is None
        else collision.matrix_collision(
            nodes.q,
            [_point_of(task, nodes, v) for v in range(nodes.n)],
            nodes.axes,
            None if nodes.process is None else [nodes.process.has_line(v) for v in range(nodes.n)],
        )
    )
    source = _matrix_source(task, robot, nodes, pairs_collision)
    lazy = isinstance(source, LazyMatrix)
    full = max(opts.transfer.max_evaluations, 1)  # a pair's budget; a very large plan's is less
    costs = StageCosts(n_points=task.n_points, n_nodes=nodes.n, workers=_workers(executor),
                       lazy=lazy, polish_share=opts.transfer.polish_budget(robot.dof) / full,
                       search_share=opts.transfer.for_plan(task.n_points).max_evaluations / full,
                       legs_on_workers=legs_on_workers(nodes.process, collision, executor,
                                                       task.n_points))  # fmt: skip
    model = ProgressModel(costs, cb.on_plan_progress, started_at=t_start)
    if isinstance(source, LazyMatrix):
        with stage("estimates"):
            source.estimate()
    progress = _Cumulative(cb, model)
    run = _Run(source, stage, progress, cb, executor, known, store)

    def sequence(cost: FloatArray | SparseCost, warm: SequenceResult | None) -> SequenceResult:
        # The failed pairs only for the error: the exact matrix is dense over the nodes.
        return _sequence(task, nodes, cost, lambda: source.matrix().failures, warm)

    rounds_detail: list[RoundStats] = []
    seq = _rounds(run, task, _with_process(nodes, sequence), rounds=True, detail=rounds_detail)

    # The baselines compare against the plan's own legs' sum: the matrix times of its order.
    with stage("baselines"):
        fixed_seq = None
        t0, known0 = time.perf_counter(), _exact_pairs(source)
        if nodes.gtsp:  # the one-configuration-per-point plan, sequenced the same way
            calls: list[float] = []
            fixed = _with_process(nodes, _fixed_sequencer(task, nodes, source, seq, calls))
            fixed_seq = _rounds(run, _baseline_task(task), fixed, rounds=False,
                                allowed=_node_mask(nodes.n, nodes.fixed))  # fmt: skip
            fixed_legs = leg_pairs(fixed_seq.order, closed)
            rev = robot.is_time_reversible
            logger.info(
                "baselines: the fixed-spin plan in %d sequencings, %d new exact pairs (%d of "
                "its %d legs were exact in the plan's matrix), cost by round %s s (%.1f s)",
                len(calls), len(_exact_pairs(source) - known0),
                sum(1 for i, j in fixed_legs if (i, j) in known0 or (rev and (j, i) in known0)),
                len(fixed_legs), ", ".join(f"{c:.4f}" for c in calls), time.perf_counter() - t0,
            )  # fmt: skip
        known1, t1 = _exact_pairs(source), time.perf_counter()
        base = nodes.fixed if nodes.gtsp else None
        # The shortest tool path's order, around the transfers that failed: a leg that cannot
        # be timed (line or transfer) is forbidden and the order solved again, so that the
        # baselines compare against the next-best order a cell could run.
        # With a cell the conventional baseline is the OLP one (planner.baselines): a leg no
        # raised joint line clears is forbidden the same way.
        olp = (
            None
            if collision is None
            else RaisedStandoffs(task, robot, nodes, collision, lambda v: _point_of(task, nodes, v))
        )
        raised: dict[tuple[int, int], RaisedLeg] = {}
        forbidden: frozenset[tuple[int, int]] = frozenset()
        detours = 0
        for _ in range(_BASELINE_DETOURS):
            euclid = euclidean_order(task, nodes, base, forbidden)
            missing = [p for p in leg_pairs(euclid.order, closed) if not _known(source, p)]
            if missing:  # a lazy matrix: the conventional order's legs, exact too (this stage)
                run.compute(missing, None)
            matrix = source.matrix()
            failed = frozenset(
                (i, j)
                for i, j in leg_pairs(euclid.order, closed)
                if not (
                    math.isfinite(matrix.duration_s[i, j])
                    and math.isfinite(matrix.line_duration_s[i, j])
                )
            )
            if olp is not None:  # every leg whose joint line can be timed (not the transfer's)
                for i, j in leg_pairs(euclid.order, closed):
                    if (i, j) not in raised and math.isfinite(matrix.line_duration_s[i, j]):
                        raised[i, j] = olp.leg(i, j, float(matrix.line_duration_s[i, j]))
                # A leg no raise clears follows the matrix's transfer; without one it fails
                # both ways (the same joint line).
                failed |= {q for i, j in leg_pairs(euclid.order, closed)
                           if (i, j) in raised
                           and olp_failed(raised[i, j], float(matrix.duration_s[i, j]))
                           for q in ((i, j), (j, i))}  # fmt: skip
            if not failed or failed <= forbidden:
                break
            forbidden |= failed
            detours += 1
        logger.info(
            "baselines: the tool-path order, %d new exact pairs for its %d legs, %d detour(s), "
            "%d OLP legs (%.1f s)",
            len(_exact_pairs(source) - known1), len(leg_pairs(euclid.order, closed)), detours,
            len(raised),
            time.perf_counter() - t1,
        )  # fmt: skip
        failed = frozenset(p for p in leg_pairs(euclid.order, closed) if p in failed)
        if failed:
            ids = [nodes.point_id(v) for v in range(nodes.n)]
            logger.warning(
                "the tool-path order needs %d transfer(s) that failed after %d detour(s) (%s; "
                "with a cell also a joint line no raised standoff clears): its baselines are "
                "not available",
                len(failed), detours,
                ", ".join(f"{ids[i]} -> {ids[j]}" for i, j in sorted(failed)),
            )  # fmt: skip
        if fixed_seq is not None and _moving(matrix, fixed_seq, closed, nodes) < _moving(
            matrix, seq, closed, nodes
        ):  # the search missed the one-per-point plan: never return worse than it
            seq = dataclasses.replace(fixed_seq, method=seq.method, optimal=False)
        legs_ij = leg_pairs(seq.order, closed)
        for what, order in (("plan's", seq), ("tool-path", euclid), ("fixed-spin", fixed_seq)):
            if order is not None:
                nodes.check_order(order.order, what)

    # The legs' own matrix: the final order's cells polished (six-axis robots). The result's
    # matrix and the baselines keep the times the sequencer saw, so that every baseline is a
    # function of its own order; the plan's cycle is the sum of its (polished) legs.
    legs_matrix = matrix
    polish_info: PolishInfo | None = None
    if opts.transfer.polish_budget(robot.dof) > 0:
        with stage("polish"):
            legs_matrix, polish_info = _polish(
                run, robot, nodes, opts.transfer, matrix, legs_ij, pairs_collision
            )

    with stage("legs"):
        point_ids = tuple(nodes.point_id(v) for v in range(nodes.n))
        shift = 1 if task.start_kind == "q" else 0

        def point_of(v: int) -> int | None:
            k = nodes.cluster_of(v) - shift
            return k if k >= 0 else None

        stops: list[float] = []
        legs = plan_legs(task, robot, nodes, legs_matrix, legs_ij, point_ids, point_of,
                         collision, stops, executor)  # fmt: skip
        moving = float(sum(legs_matrix.duration_s[i, j] for i, j in legs_ij))
        minimum = moving + task.dwell_total_s
        if nodes.process is not None:  # the straight moves, joined where faster: its legs
            minimum = float(sum(leg.duration_s for leg in legs)) + task.dwell_total_s
        baselines = build_baselines(task, nodes, matrix, minimum, seq.order, euclid, fixed_seq,
                                    None if olp is None else raised)  # fmt: skip
    timings["total"] = time.perf_counter() - t_total

    info = None if collision is None else collision_info(collision, legs)
    result = _result(task, robot, nodes, source, matrix, seq, baselines, legs, timings, info,
                     process_info(task, nodes, legs, stops), rounds_detail,
                     polish_info)  # fmt: skip
    model.finish()
    return result


def _polish_gain(robot: Robot, nodes: Nodes, pair: tuple[int, int]) -> float:
    """A leg's expected polish gain, for ranking: its velocity lower bound, s (the slowest joint
    at full speed, :func:`planner.matrix.lazy.velocity_bound`: a longer move has more to gain;
    of the cheap predictors measured, the only one that did not rank the gains backwards on
    either the 40- or the 120-hole UR5 panel)."""
    i, j = pair
    q = nodes.q
    return float(velocity_bound(q[i : i + 1], q[j : j + 1], robot.v_lower, robot.v_upper)[0, 0])


def _polish(
    run: _Run,
    robot: Robot,
    nodes: Nodes,
    transfer: TransferParams,
    matrix: TransferMatrix,
    legs_ij: Sequence[tuple[int, int]],
    collision: MatrixCollision | None = None,
) -> tuple[TransferMatrix, PolishInfo]:
    """The ``polish`` stage: the search of the order's legs continued from their solutions
    (:func:`planner.matrix.fill.polish_pair`, ``options.transfer.polish_evaluations``), through the
    same executor and pair store (under the polish rule); a copy of the matrix with those cells
    faster, for the legs only, and what it did.

    The plan's budget is :meth:`~planner.timing.transfer.TransferParams.polish_plan`'s: every leg
    of a short order with ``polish_evaluations``, a long order's legs with an even share of
    ``polish_legs`` legs' worth scaled down by its length, and below ``max_evaluations`` only
    the legs with the largest expected gain (:func:`_polish_gain`; ties by node pair). Each
    polished pair is a function of that pair and its budget alone (its content key has the
    budget), so the result stays a deterministic function of the request."""
    computed = sorted({matrix.source[p][0] for p in legs_ij if p in matrix.source})
    base = {p: matrix.outcomes[p] for p in computed if matrix.outcomes[p].ok}
    count, budget = transfer.polish_plan(robot.dof, len(base))
    if count < len(base):
        ranked = sorted(base, key=lambda p: (-_polish_gain(robot, nodes, p), p))
        base = {p: base[p] for p in sorted(ranked[:count])}
    info = PolishInfo(len(computed), count, 0, budget, 0, 0.0)
    if not base or budget < 1:
        return matrix, info
    run.progress.begin()
    polished = fill_transfer_matrix(
        robot,
        nodes.q,
        dataclasses.replace(transfer, polish_evaluations=budget),
        pairs=list(base),
        executor=run.executor,
        progress=run.progress,
        cancel=run.cb.should_cancel,
        store=run.store,
        polish_from=base,
        collision=collision,
    )
    if polished.cancelled:
        raise cf.CancelledError("the plan was cancelled while polishing its legs")
    spent = sum(
        max(0, o.evaluations - base[p].evaluations)
        for p, o in polished.outcomes.items()
        if p in base
    )
    better = {
        p: o for p, o in polished.outcomes.items() if o.ok and o.duration_s < base[p].duration_s
    }
    if not better:
        info = dataclasses.replace(info, evaluations=spent)
        logger.info("polish: %d of %d legs searched, none faster", info.polished, info.legs)
        return matrix, info
    dur = matrix.duration_s.copy()
    gain = 0.0
    legs = set(legs_ij)
    for cell, (src, _) in matrix.source.items():
        if src in better:
            if cell in legs:
                gain += float(dur[cell]) - better[src].duration_s
            dur[cell] = better[src].duration_s
    info = dataclasses.replace(info, improved=len(better), evaluations=spent, gain_s=gain)
    logger.info(
        "polish: %d of %d legs searched (%d evaluations each), %d faster, %.4g s gained",
        info.polished, info.legs, budget, info.improved, gain,
    )  # fmt: skip
    out = dataclasses.replace(matrix, outcomes={**matrix.outcomes, **better}, duration_s=dur)
    return out, info


def _result(
    task: Task,
    robot: Robot,
    nodes: Nodes,
    source: MatrixSource,
    matrix: TransferMatrix,
    seq: SequenceResult,
    baselines: Baselines,
    legs: tuple[Leg, ...],
    timings: dict[str, float],
    collision: CollisionInfo | None = None,
    process: ProcessInfo | None = None,
    rounds_detail: Sequence[RoundStats] = (),
    polish: PolishInfo | None = None,
) -> PlanResult:
    """Assemble the result of the stages."""
    ids, q, pos = nodes.ids, nodes.q_point, nodes.positions
    lazy = isinstance(source, LazyMatrix)
    sparse = isinstance(source, LazyMatrix) and source.sparse  # never an (n, n) document
    dense = (not lazy or task.options.dense_matrix) and not sparse
    shift = 1 if task.start_kind == "q" else 0
    cycle = float(sum(leg.duration_s for leg in legs)) + task.dwell_total_s
    # The node of every point (and of the start): the order's where chosen with it.
    if nodes.gtsp:
        chosen = {nodes.cluster_of(v): v for v in seq.order}
        at = [chosen[c] for c in range(len(nodes.cluster_ids))]
        s = seq.order[0]
        ik = tuple(
            point_ik(task, k, c, _candidate_index(nodes, k + shift, at[k + shift]))
            for k, c in enumerate(nodes.candidates)
        )
    else:
        at = list(range(nodes.n))
        s = nodes.start
        ik = nodes.ik
    axes = nodes.axes
    point_ids = tuple(nodes.point_id(v) for v in range(nodes.n))
    return PlanResult(
        name=task.name,
        robot=RobotInfo(
            name=robot.name,
            fingerprint=robot.fingerprint,
            joint_names=tuple(robot.joint_names),
            tau_lower=_vec(robot.tau_lower),
            tau_upper=_vec(robot.tau_upper),
            v_lower=_vec(robot.v_lower),
            v_upper=_vec(robot.v_upper),
            time_reversible=robot.is_time_reversible,
            tool_frame=robot.tool_frame,
            locked_joints=dict(robot.locked_joints),
        ),
        points=tuple(
            PointResult(
                p.id,
                _vec(pos[at[k + shift]]),
                _vec(q[at[k + shift]]),
                _vec(axes[at[k + shift]]) if axes is not None and p.axis is not None else None,
                dwell_s=task.point_dwell_s(k),
            )
            for k, p in enumerate(task.points)
        ),
        start=StartInfo(point_ids[s], _vec(q[s]), _vec(pos[s])),
        return_to_start=task.return_to_start,
        dwell_s=task.dwell_s,
        dwell_total_s=task.dwell_total_s,
        order=tuple(point_ids[i] for i in seq.order),
        cycle_time_s=cycle,
        verified=all(leg.verification is None or leg.verification.ok for leg in legs)
        and (collision is None or collision.clear),
        legs=legs,
        nodes=ids,
        matrix_s=_json_matrix(_dense(matrix.duration_s)) if dense else None,
        line_matrix_s=_json_matrix(_dense(matrix.line_duration_s)) if dense else None,
        matrix_pairs_s=None if not lazy else _json_pairs(matrix),
        matrix=MatrixStats(
            pairs_total=matrix.pairs_total,
            pairs_computed=matrix.pairs_computed,
            pairs_reused=matrix.pairs_reused,
            reversible=robot.is_time_reversible,
            failures=tuple(
                PairFailure(point_ids[i], point_ids[j], why) for i, j, why in matrix.failures
            ),
            mode="lazy" if lazy else "full",
            pairs_estimated=source.pairs_estimated if isinstance(source, LazyMatrix) else 0,
            rounds=source.rounds,
            exact_share=matrix.pairs_total / max(1, _full_computations(task, nodes, robot)),
            rounds_detail=tuple(rounds_detail) if lazy else None,
        ),
        ik=ik,
        sequencer=SequencerInfo(
            method=seq.method,
            optimal=seq.optimal,
            generations=seq.generations,
            runtime_s=seq.runtime_s,
            seed=seq.seed,
            stopped_by=seq.stopped_by,
        ),
        baselines=baselines,
        timings_s=timings,
        options=task.options,
        collision=collision,
        process=process,
        polish=polish,
    )


def _vec(a: FloatArray) -> tuple[float, ...]:
    return tuple(a.tolist())


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _full_computations(task: Task, nodes: Nodes, robot: Robot) -> int:
    """Computations of the full matrix: the ordered pairs a plan may use (an open path never
    enters the start; no pair within a point's candidates), one per unordered pair for a
    time-reversible robot, and the cold partners of warm-started pairs (see
    :mod:`planner.matrix.fill`) otherwise."""
    if nodes.clusters is not None and nodes.n > DENSE_MAX_NODES:  # counted, not as an array
        barred = -1 if task.return_to_start else nodes.cluster_of(nodes.start)
        return clustered_full_computations(nodes.clusters, barred, robot.is_time_reversible,
                                           lexicographic_ranks(nodes.q))  # fmt: skip
    needed = _needed(task, nodes)
    if robot.is_time_reversible:
        return int(np.triu(needed | needed.T, 1).sum())
    # A needed pair searched warm brings its cold reverse along (planner.matrix.fill): count those
    # reverses that are not needed themselves (an open path's moves into the start).
    rank = lexicographic_ranks(nodes.q)
    warm = rank[:, None] > rank[None, :]
    return int(needed.sum() + (needed & warm & ~needed.T).sum())


def _candidate_index(nodes: Nodes, cluster: int, node: int) -> int:
    """The index of ``node`` among its cluster's candidates."""
    assert nodes.clusters is not None
    return int(node - int(np.flatnonzero(nodes.clusters == cluster)[0]))


def _json_pairs(m: TransferMatrix) -> tuple[tuple[int, int, float | None, float | None], ...]:
    """The filled cells ``(i, j, T, line T)`` of a sparse matrix, row-major."""
    if isinstance(m.duration_s, PairTable):  # a large candidate graph: its cells as stored
        return tuple((i, j, _finite_or_none(t), _finite_or_none(m.line_duration_s[i, j]))
                     for (i, j), t in m.duration_s.items())  # fmt: skip
    ii, jj = np.nonzero(~np.isnan(m.duration_s) & ~np.eye(m.n, dtype=bool))
    return tuple(
        (i, j, _finite_or_none(float(m.duration_s[i, j])),
         _finite_or_none(float(m.line_duration_s[i, j])))
        for i, j in zip(ii.tolist(), jj.tolist(), strict=True)
    )  # fmt: skip


def _dense(m: FloatArray | PairTable) -> FloatArray:
    return m.dense() if isinstance(m, PairTable) else m


def _json_matrix(m: FloatArray) -> tuple[tuple[float | None, ...], ...]:
    return tuple(tuple(float(v) if math.isfinite(v) else None for v in row) for row in m)
