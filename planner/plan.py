"""The planning pipeline: a task in, a :class:`~planner.result.PlanResult` out, in named stages.

:func:`plan` runs :data:`STAGES` in order, each a function from what the earlier ones made to
what the later ones need:

- ``ik`` (:func:`resolve_nodes`): the configurations of the points (given, or one IK solution
  per position by the task's policy) and the node list (the start first when it is a separate
  configuration);
- ``matrix``: T_ij over the pairs the plan can use, over any executor and pair store;
- ``sequencing``: the visiting order on T;
- ``baselines``: the shortest tool path's order, with line moves and with optimized transfers;
- ``legs``: every leg of the order re-timed with toppra, verified at a fine step.

:func:`check_task` runs the same prelude (task, robot, given configurations, IK options) and a
budgeted reachability check, so a service can refuse a task up front with the error the job
would raise. Progress, stage changes and cancellation reach the caller through one
:class:`PlanCallbacks` object.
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

from planner.exceptions import IKError, PlannerError, TransferError
from planner.ik import forward_position, solve_points, solve_position_ik
from planner.lazy import FullMatrix, LazyMatrix, MatrixSource, leg_pairs
from planner.legs import build_leg, saving_pct
from planner.result import (
    BaselineLeg,
    Baselines,
    ConventionalBaseline,
    Leg,
    MatrixStats,
    OrderBaseline,
    PairFailure,
    PlanResult,
    PointIK,
    PointResult,
    RobotInfo,
    SequencerInfo,
    StartInfo,
)
from planner.sequencer import SequenceResult, solve_sequence
from planner.task import START_ID, Task, robot_from_spec
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.matrix import PairOutcome, PairStore, TransferMatrix
    from planner.robot import Robot

__all__ = [
    "STAGES",
    "SUBMIT_IK_BUDGET_S",
    "Nodes",
    "PlanCallbacks",
    "TaskCheck",
    "check_task",
    "plan",
    "resolve_nodes",
]

logger = logging.getLogger(__name__)

STAGES = ("ik", "estimates", "matrix", "sequencing", "baselines", "legs")
"""The stages of :func:`plan`, in order (reported to :meth:`PlanCallbacks.on_stage`). A full
matrix skips ``estimates``; a lazy one repeats ``matrix`` and ``sequencing`` once per round
(:meth:`PlanCallbacks.on_round`), and the conventional baseline may add a last ``matrix``."""

SUBMIT_IK_BUDGET_S = 2.0
"""Default time :func:`check_task` spends on IK runs, s."""

_QUICK_SEEDS = 3


class PlanCallbacks:
    """Hooks of :func:`plan`; the defaults do nothing. Subclass and override what you need."""

    def on_stage(self, name: str) -> None:
        """Called as each of :data:`STAGES` begins."""

    def on_progress(self, done: int, total: int) -> None:
        """Called as pairs of the T_ij fill complete: ``done`` of ``total``."""

    def on_pair(self, i: int, j: int, outcome: PairOutcome) -> None:
        """Called with every pair outcome computed by this run (node indices i, j)."""

    def on_round(self, round_: int) -> None:
        """Called as each round of a lazy matrix begins (1, 2, ...): sequence on exact times
        where known and estimates elsewhere, then confirm the pairs the order needs."""

    def should_cancel(self) -> bool:
        """Polled between pairs; True stops the plan with a ``CancelledError``."""
        return False


@dataclass(frozen=True, slots=True, eq=False)
class Nodes:
    """The nodes of a plan: every point's configuration, and the start.

    Attributes
    ----------
    ids
        (n,) node ids: the points in input order, preceded by :data:`~planner.task.START_ID`
        when the start is a separate configuration.
    q
        (n, n_dof) configurations, rad.
    positions
        (n, 3) tool positions, m.
    start
        Index of the start node.
    ik
        The IK choice of every task point, in input order.
    """

    ids: tuple[str, ...]
    q: FloatArray
    positions: FloatArray
    start: int
    ik: tuple[PointIK, ...]

    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.ids)


@dataclass(frozen=True, slots=True, eq=False)
class TaskCheck:
    """What :func:`check_task` found: the parsed task, its robot, how far IK was checked.

    Attributes
    ----------
    task
        The parsed task.
    robot
        Its robot, loaded.
    points_checked
        Position points whose reachability was checked within the budget.
    complete
        True when every position point was checked.
    """

    task: Task
    robot: Robot
    points_checked: int
    complete: bool


# --------------------------------------------------------------------------------------------
# The prelude shared by plan() and check_task()


def _prelude(
    task: Task | Mapping[str, Any], robot: Robot | None
) -> tuple[Task, Robot, FloatArray | None, dict[int, FloatArray]]:
    """Parse the task, load the robot, check the given configurations and the IK options.

    Returns the task, the robot, the start configuration if known before IK (rad), and the
    given configuration of every point that has one, by point index.
    """
    if not isinstance(task, Task):
        task = Task.from_dict(task)
    if robot is None:
        try:
            robot = robot_from_spec(task.robot)
        except PlannerError as exc:
            if exc.field and not exc.field.startswith("robot"):
                exc.field = f"robot.{exc.field}"
            raise
    given: dict[int, FloatArray] = {}
    for k, p in enumerate(task.points):
        if p.q is not None:
            given[k] = _configuration(robot, p.q, f"points[{k}].q", k)
    start_q: FloatArray | None = None
    if task.start_kind == "q":
        assert task.start_q is not None
        start_q = _configuration(robot, task.start_q, "start.q", None)
    elif task.start_point in given:
        start_q = given[task.start_point]
    try:  # the options and the policy, on no points
        solve_points(robot, np.empty((0, 3)), [], task.options.ik, start_q=start_q,
                     policy=task.options.ik_policy)  # fmt: skip
    except IKError as exc:
        raise _task_ik_error(exc) from None
    return task, robot, start_q, given


def _configuration(robot: Robot, q: Sequence[float], field: str, index: int | None) -> FloatArray:
    try:
        return robot.check_configuration(np.asarray(q, dtype=float), field=field)
    except PlannerError as exc:
        exc.index = index  # a task's index is a point's, never a joint's
        raise


def _task_ik_error(exc: IKError) -> IKError:
    """An IK solver error in the task's terms (``options.ik.<name>``, ``points[k].position``)."""
    field = exc.field
    if field == "policy" or (field and not field.startswith(("points", "positions", "start"))):
        exc.field = f"options.ik.{field}"
    elif field == "positions" and exc.index is not None:
        exc.field = f"points[{exc.index}].position"
    return exc


def _gap(x_m: float) -> str:
    if not math.isfinite(x_m):
        return "infinitely far"
    return f"{x_m * 1e3:.3f} mm" if x_m < 1.0 else f"{x_m:.4g} m"


def _unreachable(
    task: Task,
    robot: Robot,
    bad: Sequence[tuple[int, float]],
    n_positions: int,
    *,
    stopped_after_s: float | None = None,
) -> IKError:
    """The error naming every unreachable position point ``(index, gap_m)`` of a task.

    When every one of them looks like a position in millimetres (out of reach by more than
    100 m, or by more than 20 times the robot's reach while within reach once divided by 1000),
    the message says so.
    """
    ids = [task.points[k].id for k, _ in bad]
    listing = "; ".join(
        f"{task.points[k].id!r} (index {k}) is {_gap(g)} out of reach" for k, g in bad
    )
    head = f"{len(bad)} of {n_positions}"
    if stopped_after_s is not None:
        head = f"at least {head}"
    message = (
        f"{head} task points cannot be reached within the joint limits of {robot.name!r}: {listing}"
    )
    if stopped_after_s is not None:
        message += (
            f" (the check stopped after {stopped_after_s:g} s; others may be out of reach too)"
        )
    reach = robot.reach_m

    def millimetres(k: int, gap: float) -> bool:
        pos = task.points[k].position
        if pos is None or not math.isfinite(gap):
            return False
        return gap > 100.0 or (math.hypot(*pos) / 1000.0 <= reach and gap > 20.0 * reach)

    if bad and all(millimetres(k, g) for k, g in bad):
        message += " (the positions look like millimetres; the task document uses metres)"
    return IKError(
        message,
        unreachable=[{"id": task.points[k].id, "index": k, "gap_m": g} for k, g in bad],
        field=f"points[{bad[0][0]}].position",
        index=bad[0][0],
        value=ids,
    )


def check_task(
    task: Task | Mapping[str, Any],
    *,
    robot: Robot | None = None,
    budget_s: float = SUBMIT_IK_BUDGET_S,
) -> TaskCheck:
    """Check a task up front, as :func:`plan` would: the same parsing, robot, configuration and
    IK-option checks, then the reachability of its position points within ``budget_s``.

    Each point is solved by the plan's own solver and options (the start configuration tried
    first), first with only the first three seeds of its run: a solution found from a prefix of
    the seeds is one the full run finds too, and for a reachable point three nearly always
    suffice; a point they leave open gets the full run. Points are checked in order until
    ``budget_s`` is spent; an error then lists the unreachable points found so far and says so.

    Raises
    ------
    TaskError, RobotModelError
        A malformed task or robot (``field`` is the task's: ``robot.limits.j1.effort``).
    IKError
        Unreachable points (``field`` ``points[k].position``, ``unreachable`` lists them) or
        unusable IK options (``options.ik.<name>``).
    """
    task, robot, start_q, _ = _prelude(task, robot)
    params = task.options.ik
    quick = dataclasses.replace(params, n_seeds=min(params.n_seeds, _QUICK_SEEDS))
    positions = [(k, p.position) for k, p in enumerate(task.points) if p.position is not None]
    deadline = time.monotonic() + budget_s
    bad: list[tuple[int, float]] = []
    checked = 0
    for k, pos in positions:
        if time.monotonic() > deadline:
            break
        res = solve_position_ik(robot, pos, quick, seeds=start_q)
        if not res.solutions and params.n_seeds > quick.n_seeds:
            res = solve_position_ik(robot, pos, params, seeds=start_q)
        if not res.solutions:
            bad.append((k, float(res.residual_m)))
        checked += 1
    complete = checked == len(positions)
    if bad:
        raise _unreachable(
            task, robot, bad, len(positions), stopped_after_s=None if complete else budget_s
        )
    return TaskCheck(task, robot, checked, complete)


# --------------------------------------------------------------------------------------------
# Stages


def resolve_nodes(
    task: Task,
    robot: Robot,
    start_q: FloatArray | None,
    given: Mapping[int, FloatArray],
) -> Nodes:
    """The ``ik`` stage: one configuration per point, then the nodes.

    Raises
    ------
    IKError
        Unreachable points, all of them in one error (``field`` ``points[k].position``).
    """
    q_pts = np.zeros((task.n_points, robot.dof))
    ik: list[PointIK | None] = [None] * task.n_points
    for k, q in given.items():
        q_pts[k] = q
        ik[k] = PointIK(id=task.points[k].id, q=tuple(q.tolist()), given=True, n_solutions=1)
    by_pos = [k for k, p in enumerate(task.points) if p.position is not None]
    if by_pos:
        positions = np.array([task.points[k].position for k in by_pos], dtype=float)
        try:
            choices = solve_points(
                robot,
                positions,
                [task.points[k].id for k in by_pos],
                task.options.ik,
                start_q=start_q,
                policy=task.options.ik_policy,
                index_offsets=by_pos,
            )
        except IKError as exc:
            if exc.unreachable:
                bad = [(int(u["index"]), float(u["gap_m"])) for u in exc.unreachable]
                raise _unreachable(task, robot, bad, len(by_pos)) from None
            raise _task_ik_error(exc) from None
        for k, ch in zip(by_pos, choices, strict=True):
            q_pts[k] = ch.q
            ik[k] = PointIK(
                id=task.points[k].id,
                q=tuple(ch.q.tolist()),
                given=False,
                n_solutions=ch.n_solutions,
                branch=ch.branch,
                fallback=ch.fallback,
                solutions=tuple(tuple(s.tolist()) for s in ch.all_q),
            )
    if task.start_kind == "q":
        assert start_q is not None
        q_nodes = np.vstack([start_q[None, :], q_pts])
        ids: tuple[str, ...] = (START_ID, *(p.id for p in task.points))
        start = 0
    else:
        q_nodes = q_pts
        ids = tuple(p.id for p in task.points)
        start = task.start_point
    assert all(c is not None for c in ik)
    return Nodes(ids, q_nodes, forward_position(robot, q_nodes), start, tuple(ik))  # type: ignore[arg-type]


def _needed_pairs(nodes: Nodes, closed: bool) -> list[tuple[int, int]]:
    """The ordered pairs a plan can use: an open path never enters the start."""
    n, s = nodes.n, nodes.start
    return [(i, j) for i in range(n) for j in range(n) if i != j and (closed or j != s)]


def _sequence(
    task: Task,
    nodes: Nodes,
    cost: FloatArray,
    failures: Sequence[tuple[int, int, str]],
    warm: SequenceResult | None,
) -> SequenceResult:
    """The ``sequencing`` stage: the order on T; an error if every order needs a failed pair."""
    opts = task.options
    params = opts.sequencer
    if warm is not None:  # a later round of a lazy matrix: a few changed pairs, a warm start
        quiet = min(params.no_improvement_generations, opts.matrix.warm_generations)
        params = dataclasses.replace(params, no_improvement_generations=quiet)
    seq = solve_sequence(
        cost,
        start=nodes.start,
        closed=task.return_to_start,
        params=params,
        exact_max_n=opts.exact_max_n,
        initial=None if warm is None else warm.order,
    )
    if not math.isfinite(seq.cost_s):
        fails = "; ".join(f"{nodes.ids[i]}->{nodes.ids[j]}: {why}" for i, j, why in failures[:10])
        raise TransferError(
            f"no visiting order avoids the {len(failures)} transfer(s) that failed: {fails}",
            field="points",
            value=len(failures),
        )
    return seq


def _matrix_source(task: Task, robot: Robot, nodes: Nodes) -> MatrixSource:
    """The full matrix, or the lazy one (``options.matrix``)."""
    n, s, closed = nodes.n, nodes.start, task.return_to_start
    needed = ~np.eye(n, dtype=bool)
    if not closed:
        needed[:, s] = False  # an open path never enters the start
    opts = task.options
    if opts.matrix.lazy_for(n):
        return LazyMatrix(robot, nodes.q, opts.transfer, opts.matrix, needed)
    return FullMatrix(robot, nodes.q, opts.transfer, needed)


class _Cumulative:
    """Progress over the rounds: pairs done and planned so far."""

    def __init__(self, cb: PlanCallbacks) -> None:
        self.cb = cb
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


def _known(matrix: TransferMatrix, p: tuple[int, int]) -> bool:
    return not math.isnan(matrix.duration_s[p])


def _euclidean_order(task: Task, nodes: Nodes) -> SequenceResult:
    """The conventional order: the shortest tool path (a Euclidean TSP, the same solver)."""
    opts = task.options
    pos = nodes.positions
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    return solve_sequence(
        dist,
        start=nodes.start,
        closed=task.return_to_start,
        params=opts.sequencer,
        exact_max_n=opts.exact_max_n,
    )


def _baselines(
    task: Task,
    nodes: Nodes,
    matrix: TransferMatrix,
    minimum_s: float,
    order: Sequence[int],
    euclid: SequenceResult,
) -> Baselines:
    """The ``baselines`` stage: the shortest tool path's order, line moves and optimized."""
    closed = task.return_to_start
    legs = leg_pairs(euclid.order, closed)
    dwell = task.dwell_s * task.n_points
    line = float(sum(matrix.line_duration_s[i, j] for i, j in legs)) + dwell
    optimized = float(sum(matrix.duration_s[i, j] for i, j in legs)) + dwell
    ids = nodes.ids
    conv_order = tuple(ids[i] for i in euclid.order)
    return Baselines(
        conventional=ConventionalBaseline(
            order=conv_order,
            cycle_time_s=_finite_or_none(line),
            tool_path_length_m=float(euclid.cost_s),
            legs=tuple(
                BaselineLeg(ids[i], ids[j], _finite_or_none(float(matrix.line_duration_s[i, j])))
                for i, j in legs
            ),
        ),
        conventional_optimized=OrderBaseline(conv_order, _finite_or_none(optimized)),
        minimum_time=OrderBaseline(tuple(ids[i] for i in order), minimum_s),
        saving_vs_conventional_pct=saving_pct(line, minimum_s),
        saving_vs_conventional_optimized_pct=saving_pct(optimized, minimum_s),
    )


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
        :class:`~planner.matrix.PairStore` keyed by content (see
        :func:`planner.matrix.fill_transfer_matrix`).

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

    @contextmanager
    def stage(name: str) -> Iterator[None]:
        cb.on_stage(name)
        t0 = time.perf_counter()
        yield
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    with stage("ik"):
        task, robot, start_q, given = _prelude(task, robot)
        nodes = resolve_nodes(task, robot, start_q, given)
    opts, closed = task.options, task.return_to_start

    # T_ij and the order, in rounds: every pair then one sequence (full), or sequence on
    # estimates and confirm the pairs the order needs until it needs no new one (lazy).
    source = _matrix_source(task, robot, nodes)
    lazy = isinstance(source, LazyMatrix)
    if lazy:
        with stage("estimates"):
            source.estimate()
    progress = _Cumulative(cb)
    seq: SequenceResult | None = None
    while True:
        order = None if seq is None else seq.order
        pairs = source.next_pairs(order, closed)
        last = source.rounds >= opts.matrix.max_rounds
        if seq is not None and (not pairs or last):
            leg_set = set(leg_pairs(seq.order, closed))
            own = [p for p in pairs if p in leg_set or (p[1], p[0]) in leg_set]
            if own:  # out of rounds: the order's own legs are made exact
                _compute(source, own, stage, progress, cb, executor, known, store)
                with stage("sequencing"):  # and the order kept, or mended on exact pairs only
                    seq = _sequence(task, nodes, source.cost_matrix(exact_only=True),
                                    source.matrix().failures, seq)  # fmt: skip
            break
        source.rounds += 1
        if lazy:
            cb.on_round(source.rounds)
        if pairs:
            _compute(source, pairs, stage, progress, cb, executor, known, store)
        with stage("sequencing"):
            seq = _sequence(task, nodes, source.cost_matrix(), source.matrix().failures, seq)
    matrix = source.matrix()
    assert seq is not None

    # The baselines compare against the plan's own legs' sum: the matrix times of its order.
    with stage("baselines"):
        euclid = _euclidean_order(task, nodes)
        missing = [p for p in leg_pairs(euclid.order, closed) if not _known(matrix, p)]
        if missing:  # a lazy matrix: the conventional order's legs, exact too (in this stage)
            _compute(source, missing, None, progress, cb, executor, known, store)
            matrix = source.matrix()
        legs_ij = leg_pairs(seq.order, closed)
        moving = float(sum(matrix.duration_s[i, j] for i, j in legs_ij))
        minimum = moving + task.dwell_s * task.n_points
        baselines = _baselines(task, nodes, matrix, minimum, seq.order, euclid)

    with stage("legs"):
        legs = tuple(build_leg(robot, matrix, nodes.ids, i, j, opts) for i, j in legs_ij)
    timings["total"] = time.perf_counter() - t_total

    return _result(task, robot, nodes, source, matrix, seq, baselines, legs, timings)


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
) -> PlanResult:
    """Assemble the result of the stages."""
    ids, q, pos, s = nodes.ids, nodes.q, nodes.positions, nodes.start
    lazy = isinstance(source, LazyMatrix)
    dense = not lazy or task.options.dense_matrix
    shift = 1 if task.start_kind == "q" else 0
    cycle = float(sum(leg.duration_s for leg in legs)) + task.dwell_s * task.n_points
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
        ),
        points=tuple(
            PointResult(p.id, _vec(pos[k + shift]), _vec(q[k + shift]))
            for k, p in enumerate(task.points)
        ),
        start=StartInfo(ids[s], _vec(q[s]), _vec(pos[s])),
        return_to_start=task.return_to_start,
        dwell_s=task.dwell_s,
        order=tuple(ids[i] for i in seq.order),
        cycle_time_s=cycle,
        verified=all(leg.verification is None or leg.verification.ok for leg in legs),
        legs=legs,
        nodes=ids,
        matrix_s=_json_matrix(matrix.duration_s) if dense else None,
        line_matrix_s=_json_matrix(matrix.line_duration_s) if dense else None,
        matrix_pairs_s=None if not lazy else _json_pairs(matrix),
        matrix=MatrixStats(
            pairs_total=matrix.pairs_total,
            pairs_computed=matrix.pairs_computed,
            pairs_reused=matrix.pairs_reused,
            reversible=robot.is_time_reversible,
            failures=tuple(PairFailure(ids[i], ids[j], why) for i, j, why in matrix.failures),
            mode="lazy" if lazy else "full",
            pairs_estimated=source.pairs_estimated if isinstance(source, LazyMatrix) else 0,
            rounds=source.rounds,
            exact_share=matrix.pairs_total / max(1, _full_computations(task, nodes, robot)),
        ),
        ik=nodes.ik,
        sequencer=SequencerInfo(
            method=seq.method,
            optimal=seq.optimal,
            generations=seq.generations,
            runtime_s=seq.runtime_s,
            seed=seq.seed,
        ),
        baselines=baselines,
        timings_s=timings,
        options=task.options,
    )


def _vec(a: FloatArray) -> tuple[float, ...]:
    return tuple(a.tolist())


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _full_computations(task: Task, nodes: Nodes, robot: Robot) -> int:
    """Computations of the full matrix: ordered pairs (an open path never enters the start),
    one per unordered pair for a time-reversible robot."""
    n = nodes.n
    if robot.is_time_reversible:
        return n * (n - 1) // 2
    return n * (n - 1) if task.return_to_start else (n - 1) * (n - 1)


def _json_pairs(m: TransferMatrix) -> tuple[tuple[int, int, float | None, float | None], ...]:
    """The filled cells ``(i, j, T, line T)`` of a sparse matrix, row-major."""
    ii, jj = np.nonzero(~np.isnan(m.duration_s) & ~np.eye(m.n, dtype=bool))
    return tuple(
        (i, j, _finite_or_none(float(m.duration_s[i, j])),
         _finite_or_none(float(m.line_duration_s[i, j])))
        for i, j in zip(ii.tolist(), jj.tolist(), strict=True)
    )  # fmt: skip


def _json_matrix(m: FloatArray) -> tuple[tuple[float | None, ...], ...]:
    return tuple(tuple(float(v) if math.isfinite(v) else None for v in row) for row in m)
