"""The legs of a plan: each transfer of the chosen order re-timed, verified and described.

:func:`build_leg` turns a T_ij cell into a :class:`~planner.result.Leg` (the trajectory re-timed
with toppra from the stored Hermite parameters, verified against the limits at a fine step, its
limit usage sampled; for a task with a cell, its clearance proven at the same step by
:meth:`planner.collision.TaskCollision.verify_leg`); :func:`leg_trajectory` rebuilds that
trajectory from a result, exactly as the plan timed it (the same duration, the same samples).

Process moves (:mod:`planner.process`): :func:`build_straight_leg` makes an approach or a
retract leg (its path the spline through its IK waypoints, timed with its tool speed limit);
:func:`join_legs` joins a retract, a transfer and an approach into one motion
(:mod:`planner.timing.joined`) when that is faster and verified, each part keeping its leg
(``Leg.joined``); :func:`leg_trajectory` re-times a joined motion whole and returns the part's
piece.

:func:`plan_legs` makes every leg of a plan's order in time order (the ``legs`` stage of
:func:`planner.plan.plan`), and :func:`process_info` and :func:`collision_info` the result's
``process`` and ``collision`` sections from them.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.chunks import executor_workers, map_chunks
from planner.exceptions import PlannerError, TransferError
from planner.process import standoff_of
from planner.result import (
    CollisionInfo,
    Leg,
    LegCollision,
    LegUsage,
    PlanResult,
    ProcessInfo,
    SampledTrajectory,
)
from planner.timing.joined import join_paths, joined_duration, split_trajectory, time_joined
from planner.timing.path import HermitePath
from planner.timing.straight import LINE_TOLERANCE_M, time_straight
from planner.timing.timer import (
    TimingParams,
    Trajectory,
    sample_with_torques,
    time_path,
    verify_trajectory,
)
from planner.types import FloatArray

if TYPE_CHECKING:
    import concurrent.futures as cf
    from collections.abc import Callable, Sequence

    from planner.collision import LegClearance, TaskCollision
    from planner.kinematics.robot import Robot
    from planner.matrix.fill import PairOutcome, TransferMatrix
    from planner.nodes import Nodes
    from planner.options import PlanOptions
    from planner.task import Task

__all__ = [
    "build_leg",
    "build_straight_leg",
    "collision_info",
    "join_legs",
    "leg_trajectory",
    "plan_legs",
    "process_info",
    "retime_leg",
    "saving_pct",
]

LEG_CHUNKS_PER_WORKER = 4
"""The ``legs`` stage on workers: chunks of consecutive legs per worker."""
PARALLEL_LEGS_MIN = 64
"""Fewest transfers that the ``legs`` stage times on the plan's workers (fewer: here)."""
JOIN_STRETCHES = (0.125, 0.25, 0.5, 1.0)
"""The lengths (times the transfer's own) tried for a joined transfer's end tangents turned
along the straight moves (:func:`planner.timing.joined.join_paths`); the fastest by the
compiled pass is timed with toppra."""

logger = logging.getLogger(__name__)


def build_leg(
    robot: Robot,
    matrix: TransferMatrix,
    nodes: Sequence[str],
    i: int,
    j: int,
    opts: PlanOptions,
    collision: TaskCollision | None = None,
    ends: tuple[int | None, int | None] = (None, None),
) -> Leg:
    """Re-time leg i -> j from its stored parameters, verify it, and describe it.

    With ``collision`` (a task with a cell) the trajectory's clearance is verified too;
    ``ends`` are the task indices of the leg's two points (``None`` for a start configuration),
    for the contact rule.

    Raises
    ------
    TransferError
        The stored path cannot be re-timed (it was timed when stored: a bug if it happens).
    """
    return _timed_leg(robot, _leg_cell(matrix, nodes, i, j), opts, collision, ends)


_LegCell = tuple["Leg", "PairOutcome", bool, FloatArray, FloatArray]
"""A leg to time, as :func:`_leg_cell` reads it from the matrix: (the leg described without its
trajectory, the stored outcome, whether it is the reverse direction's, the outcome's start and
end configurations). Picklable: the ``legs`` stage sends these to its workers."""


def _leg_cell(matrix: TransferMatrix, nodes: Sequence[str], i: int, j: int) -> _LegCell:
    out, rev = matrix.outcome(i, j)
    (a, b) = (j, i) if rev else (i, j)
    duration = float(matrix.duration_s[i, j])
    leg = Leg(
        from_id=nodes[i],
        to_id=nodes[j],
        q_from=_vec(matrix.configurations[i]),
        q_to=_vec(matrix.configurations[j]),
        duration_s=duration,
        line_duration_s=out.line_duration_s,
        saving_pct=saving_pct(out.line_duration_s, duration),
        n_via=out.n_via,
        params=(),
        evaluations=out.evaluations,
        reversed_from=nodes[j] + "->" + nodes[i] if rev else None,
        verification=None,
        usage=LegUsage((), (), ()),
    )
    return leg, out, rev, matrix.configurations[a], matrix.configurations[b]


def _timed_leg(
    robot: Robot,
    cell: _LegCell,
    opts: PlanOptions,
    collision: TaskCollision | None,
    ends: tuple[int | None, int | None],
) -> Leg:
    """:func:`build_leg` of a leg read from the matrix (:func:`_leg_cell`)."""
    leg, out, rev, qa, qb = cell
    duration = leg.duration_s
    if duration == 0.0:
        return leg
    path = out.path(qa, qb)
    timing = time_path(robot, path, opts.transfer.timing)
    if not timing.ok or timing.trajectory is None:  # cannot happen for a stored ok outcome
        raise TransferError(
            f"leg {leg.from_id} -> {leg.to_id} could not be re-timed: {timing.message}",
            field="legs",
        )
    traj = timing.trajectory
    ver = timing.verification
    if rev:
        traj = traj.reversed()
        path = traj.path
        ver = verify_trajectory(robot, traj, opts.transfer.timing.verify_dt_s)
    if not math.isclose(traj.duration_s, duration, rel_tol=1e-9, abs_tol=1e-12):
        logger.warning(
            "leg %s -> %s re-timed to %.9f s, matrix has %.9f s",
            leg.from_id,
            leg.to_id,
            traj.duration_s,
            duration,
        )
    usage, trajectory = _sampled(robot, traj, opts)
    extra = {}
    if collision is not None:
        lc = collision.verify_leg(traj, ends[0], ends[1], opts.transfer.timing.verify_dt_s)
        extra = _clearance_fields(lc)
    return dataclasses.replace(
        leg,
        params=_vec(path.to_vector()),
        verification=ver,
        usage=usage,
        trajectory=trajectory,
        **extra,
    )


def legs_on_workers(
    process: object | None,
    collision: TaskCollision | None,
    executor: cf.Executor | None,
    n_legs: int,
) -> bool:
    """Whether :func:`plan_legs` times ``n_legs`` transfers on ``executor``: from
    :data:`PARALLEL_LEGS_MIN` of them, for a task without process moves (``process``, the
    nodes') or a cell (``collision``; their clearance is verified in the plan's process)."""
    return (
        executor is not None
        and process is None
        and collision is None
        and n_legs >= PARALLEL_LEGS_MIN
    )


def legs_on_worker(robot: Robot, opts: PlanOptions, cells: Sequence[_LegCell]) -> list[Leg]:
    """The ``legs`` stage's work on one of its workers: :func:`_timed_leg` of every leg of a
    chunk (no cell; top-level and picklable, the robot rebuilt once per worker process)."""
    return [_timed_leg(robot, cell, opts, None, (None, None)) for cell in cells]


def _legs_on(
    executor: cf.Executor, robot: Robot, cells: Sequence[_LegCell], opts: PlanOptions
) -> tuple[Leg, ...]:
    """Every leg of ``cells`` timed and verified on ``executor``, in chunks of consecutive legs
    (:data:`LEG_CHUNKS_PER_WORKER` per worker); a chunk whose worker fails is timed here."""
    n_chunks = min(len(cells), LEG_CHUNKS_PER_WORKER * executor_workers(executor))
    bounds = np.linspace(0, len(cells), n_chunks + 1).astype(int)
    chunks = [cells[a:b] for a, b in itertools.pairwise(bounds.tolist()) if b > a]
    done = map_chunks(executor, legs_on_worker, chunks, robot, opts, keep=(TransferError,),
                      what=lambda ch: f"legs {ch[0][0].from_id} -> {ch[-1][0].to_id}")  # fmt: skip
    return tuple(leg for part in done for leg in part)


def build_straight_leg(
    robot: Robot,
    path: HermitePath,
    kind: str,
    ids: tuple[str, str],
    opts: PlanOptions,
    collision: TaskCollision | None = None,
    ends: tuple[int | None, int | None] = (None, None),
    standoff_m: float = 0.0,
) -> Leg:
    """A straight move (``kind`` ``"approach"`` or ``"retract"``) along ``path`` (in its own
    direction: standoff to point for an approach, point to standoff for a retract), timed
    rest to rest with toppra (the tool speed limit of ``options.process`` for its kind),
    verified, described like :func:`build_leg`'s transfers. ``ends`` are the task indices at
    its two ends (the point's, ``None`` at the standoff): with ``collision`` the tool may touch
    the point's object within ``standoff_m`` of the point.

    Raises
    ------
    TransferError
        The path cannot be timed (it was timed when its node was made: a bug if it happens).
    """
    proc = opts.process
    speed = proc.approach_speed_m_s if kind == "approach" else proc.retract_speed_m_s
    timing = opts.transfer.timing
    res = time_straight(robot, path, timing, speed)
    if not res.ok or res.trajectory is None:
        raise TransferError(
            f"{kind} {ids[0]} -> {ids[1]} could not be timed: {res.message}", field="legs"
        )
    traj = res.trajectory
    usage, trajectory = _sampled(robot, traj, opts)
    extra = {}
    if collision is not None:
        radius = standoff_m + LINE_TOLERANCE_M
        lc = collision.verify_leg(traj, ends[0], ends[1], timing.verify_dt_s, radius)
        extra = _clearance_fields(lc)
    return Leg(
        from_id=ids[0],
        to_id=ids[1],
        q_from=_vec(path.q_start),
        q_to=_vec(path.q_end),
        duration_s=traj.duration_s,
        line_duration_s=traj.duration_s,
        saving_pct=None,
        n_via=path.n_via,
        params=_vec(path.to_vector()),
        evaluations=0,
        reversed_from=None,
        verification=res.verification,
        usage=usage,
        trajectory=trajectory,
        kind=kind,
        tool_speed_m_s=speed,
        **extra,
    )


def _joined_path(legs: Sequence[Leg], stretch: float = 1.0) -> Any:
    paths: list[HermitePath] = []
    for leg in legs:
        p = leg.path()
        assert p is not None
        paths.append(p)
    return join_paths(paths, [leg.straight for leg in legs], stretch)


def _speeds(legs: Sequence[Leg]) -> list[float | None]:
    return [leg.tool_speed_m_s if leg.straight else None for leg in legs]


def join_legs(
    robot: Robot,
    legs: Sequence[Leg],
    opts: PlanOptions,
    collision: TaskCollision | None,
    ends: Sequence[tuple[int | None, int | None, float | None]],
    first: int,
    evaluations: int = 0,
) -> tuple[Leg, ...] | None:
    """The rest-to-rest ``legs`` of one motion (a retract, a transfer, an approach: at least
    one straight) joined into one (:mod:`planner.timing.joined`), or ``None`` when that is not
    faster, fails the limits or, with ``collision``, a part does not keep the margin.
    ``ends[k]`` are leg k's end points' task indices and contact radius (see
    :meth:`planner.collision.TaskCollision.verify_leg`); ``first`` is the index of the
    motion's first leg in the plan's legs (``Leg.joined``).

    The transfer's ends are turned onto the straight moves at each of :data:`JOIN_STRETCHES`;
    with ``evaluations`` > 0 its via-point offsets are then searched (Nelder-Mead from the
    rest-to-rest solution, on the search grid) for the joined time. The faster of the two that
    is verified (limits, clearance) is kept."""
    timing = opts.transfer.timing
    if any(leg.duration_s == 0.0 for leg in legs):  # a zero-length part: nothing to join
        return None
    stops = float(sum(leg.duration_s for leg in legs))
    speeds = _speeds(legs)
    best, best_t, stretch_best, coarse_best = None, stops, 1.0, math.inf
    coarse = dataclasses.replace(timing, n_intervals=opts.transfer.search_intervals)
    for stretch in JOIN_STRETCHES:
        jp = _joined_path(legs, stretch)
        t = joined_duration(robot, jp, timing, speeds)
        if t < best_t:
            best, best_t = jp, t
        if evaluations > 0:  # the search starts from the stretch the search grid likes best
            tc = joined_duration(robot, jp, coarse, speeds)
            if tc < coarse_best:
                stretch_best, coarse_best = stretch, tc
    tries = [] if best is None else [best]
    if evaluations > 0 and math.isfinite(coarse_best):
        searched = _searched_join(robot, legs, coarse, speeds, stretch_best, evaluations)
        if searched is not None:
            t = joined_duration(robot, searched, timing, speeds)
            if t < best_t:
                tries.insert(0, searched)
    for jp in tries:
        got = _verified_join(robot, legs, jp, opts, collision, ends, first, stops)
        if got is not None:
            return got
    return None


def _searched_join(
    robot: Robot,
    legs: Sequence[Leg],
    coarse: TimingParams,
    speeds: Sequence[float | None],
    stretch: float,
    evaluations: int,
) -> Any:
    """The joined path whose transfer's via-point offsets minimise the joined time on the
    ``coarse`` grid (Nelder-Mead, ``evaluations`` path evaluations, deterministic), or
    ``None`` when the search finds nothing faster than its start."""
    from scipy.optimize import minimize

    k = next((i for i, leg in enumerate(legs) if not leg.straight), None)
    if k is None:
        return None
    leg = legs[k]
    x0 = np.asarray(leg.params, dtype=float)
    n_off = leg.n_via * len(leg.q_from)

    def joined(y: FloatArray) -> Any:
        x = x0.copy()
        x[:n_off] = y
        trial = list(legs)
        trial[k] = dataclasses.replace(leg, params=_vec(x))
        return _joined_path(trial, stretch)

    def cost(y: FloatArray) -> float:
        return joined_duration(robot, joined(y), coarse, speeds)

    start = cost(x0[:n_off])
    res = minimize(cost, x0[:n_off], method="Nelder-Mead",
                   options={"maxfev": evaluations, "adaptive": True, "xatol": 1e-4,
                            "fatol": 1e-5})  # fmt: skip
    if not float(res.fun) < start:
        return None
    return joined(np.asarray(res.x, dtype=float))


def _verified_join(
    robot: Robot,
    legs: Sequence[Leg],
    best: Any,
    opts: PlanOptions,
    collision: TaskCollision | None,
    ends: Sequence[tuple[int | None, int | None, float | None]],
    first: int,
    stops: float,
) -> tuple[Leg, ...] | None:
    """The legs of the joined path ``best``, re-timed with toppra and verified (limits and,
    with ``collision``, clearance), or ``None`` when it is not faster than ``stops`` (s) or
    fails a check."""
    timing = opts.transfer.timing
    speeds = _speeds(legs)
    # The parts as stored (their params) rebuild the very path timed here (leg_trajectory).
    parts = [
        dataclasses.replace(leg, params=_vec(piece.to_vector()), joined=first, reversed_from=None)
        for leg, piece in zip(legs, best.pieces, strict=True)
    ]
    jp = _joined_path(parts)
    res = time_joined(robot, jp, timing, speeds)
    if not res.ok or res.trajectory is None or res.verification is None:
        return None
    if not res.verification.ok or not res.duration_s < stops:
        return None
    out: list[Leg] = []
    for leg, piece, (k_from, k_to, radius) in zip(
        parts, split_trajectory(jp, res.trajectory), ends, strict=True
    ):
        extra = {}
        if collision is not None:
            lc = collision.verify_leg(piece, k_from, k_to, timing.verify_dt_s, radius)
            if not lc.clear:
                return None
            extra = _clearance_fields(lc)
        usage, trajectory = _sampled(robot, piece, opts)
        out.append(
            dataclasses.replace(
                leg,
                duration_s=piece.duration_s,
                verification=res.verification,
                usage=usage,
                trajectory=trajectory,
                **extra,
            )
        )
    return tuple(out)


def retime_leg(robot: Robot, leg: Leg, timing: TimingParams) -> Trajectory | None:
    """The trajectory of ``leg`` re-timed from its Hermite parameters (``None`` if zero-length).

    Raises
    ------
    PlannerError
        The leg cannot be re-timed (``field`` is ``"k"``).
    """
    path = leg.path()
    if path is None:
        return None
    if leg.straight:
        res = time_straight(robot, path, timing, leg.tool_speed_m_s, verify=False)
        if res.trajectory is None:
            raise PlannerError(f"cannot be re-timed: {res.message}", field="k")
        return res.trajectory
    rev = leg.reversed_from is not None
    res = time_path(robot, path.reversed() if rev else path, timing, verify=False)
    if res.trajectory is None:
        raise PlannerError(f"cannot be re-timed: {res.message}", field="k")
    return res.trajectory.reversed() if rev else res.trajectory


def leg_trajectory(robot: Robot, result: PlanResult, k: int) -> Trajectory | None:
    """Rebuild the trajectory of leg ``k`` of a plan (``None`` for a zero-length leg).

    The leg is re-timed from its stored Hermite parameters with the result's own timing options,
    exactly as :func:`planner.plan` timed it: the same duration, the same samples.

    Raises
    ------
    PlannerError
        ``k`` is not a leg index of the result, or the leg cannot be re-timed.
    """
    legs = result.legs
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(legs):
        raise PlannerError(
            f"leg {k!r} does not exist: the plan has {len(legs)} leg(s), 0 to {len(legs) - 1}",
            field="k",
            index=k if isinstance(k, int) else None,
            value=k,
        )
    try:
        g = legs[k].joined
        if g is not None:  # a part of a joined motion: the whole re-timed, its piece
            group = [m for m in range(g, len(legs)) if legs[m].joined == g]
            parts = [legs[m] for m in group]
            jp = _joined_path(parts)
            res = time_joined(robot, jp, result.options.transfer.timing, _speeds(parts),
                              verify=False)  # fmt: skip
            if res.trajectory is None:
                raise PlannerError(f"cannot be re-timed: {res.message}", field="k")
            return split_trajectory(jp, res.trajectory)[group.index(k)]
        return retime_leg(robot, legs[k], result.options.transfer.timing)
    except PlannerError as exc:
        raise PlannerError(f"leg {k} {exc.message}", field="k", index=k) from exc


def _sampled(
    robot: Robot, traj: Trajectory, opts: PlanOptions
) -> tuple[LegUsage, SampledTrajectory | None]:
    """A leg's limit usage at ``opts.usage_samples`` samples, and its sampled trajectory at
    ``opts.trajectory_dt_s`` when the output options ask for it."""
    dt = max(traj.duration_s / (opts.usage_samples - 1), 1e-4)
    smp = sample_with_torques(robot, traj, dt)
    assert smp.tau is not None
    usage = LegUsage(
        t_s=_vec(smp.t),
        torque_ratio=_rows(_usage(smp.tau, robot.tau_lower, robot.tau_upper)),
        velocity_ratio=_rows(_usage(smp.qd, robot.v_lower, robot.v_upper)),
    )
    trajectory = None
    if opts.trajectories:
        trajectory = SampledTrajectory.from_samples(
            sample_with_torques(robot, traj, opts.trajectory_dt_s)
        )
    return usage, trajectory


def _clearance_fields(lc: LegClearance) -> dict[str, Any]:
    """A leg's clearance fields from its check (``min_clearance_m`` ``None`` when no pair
    was checked)."""
    return {
        "min_clearance_m": lc.min_clearance_m if math.isfinite(lc.min_clearance_m) else None,
        "closest_pair": lc.closest_pair,
        "collisions": lc.collisions,
    }


def saving_pct(baseline: float, ours: float) -> float | None:
    """Saving of ``ours`` over ``baseline``, %; ``None`` when either is not a finite time."""
    if not (math.isfinite(baseline) and baseline > 0 and math.isfinite(ours)):
        return None
    return 100.0 * (baseline - ours) / baseline


def _usage(x: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """|x| / limit per sample and joint (lower limit for negative values), rounded for JSON."""
    ratio = np.where(x >= 0.0, x / hi, x / lo)
    return np.asarray(np.round(np.abs(ratio), 5), dtype=np.float64)


def _vec(a: FloatArray) -> tuple[float, ...]:
    return tuple(a.tolist())


def _rows(a: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(r) for r in a.tolist())


def plan_legs(
    task: Task,
    robot: Robot,
    nodes: Nodes,
    matrix: TransferMatrix,
    legs_ij: Sequence[tuple[int, int]],
    point_ids: Sequence[str],
    point_of: Callable[[int], int | None],
    collision: TaskCollision | None,
    stops: list[float],
    executor: cf.Executor | None = None,
) -> tuple[Leg, ...]:
    """The plan's legs: every motion of the order in time order, re-timed and verified: each
    transfer (``legs_ij``, node pairs of ``matrix``; ``point_of`` a node's task index), and
    with process moves the retract before it and the approach after it
    (:mod:`planner.process`). A transfer between standoffs keeps the margin everywhere; a
    straight move may touch its point's object with the tool within the standoff. Unless
    ``options.process.stop_at_standoff``, each retract-transfer-approach is joined into one
    motion where that is faster and verified (:func:`planner.legs.join_legs`); ``stops``
    receives every motion's rest-to-rest time. ``executor`` (the plan's): the transfers of a
    task without a cell or process moves, from :data:`PARALLEL_LEGS_MIN` of them, are timed
    and verified there (the same legs: each is a function of its stored outcome)."""
    opts, proc = task.options, nodes.process
    if executor is not None and legs_on_workers(proc, collision, executor, len(legs_ij)):
        cells = [_leg_cell(matrix, point_ids, i, j) for i, j in legs_ij]
        return _legs_on(executor, robot, cells, opts)
    if proc is None:
        return tuple(
            build_leg(robot, matrix, point_ids, i, j, opts, collision, (point_of(i), point_of(j)))
            for i, j in legs_ij
        )
    ids = [standoff_of(point_ids[v]) if proc.has_line(v) else point_ids[v] for v in range(nodes.n)]
    radius = proc.standoff_m + LINE_TOLERANCE_M
    evaluations = opts.process.join_budget(len(legs_ij))
    out: list[Leg] = []
    for i, j in legs_ij:
        pi, pj = proc.paths[i], proc.paths[j]
        group: list[Leg] = []
        ends: list[tuple[int | None, int | None, float | None]] = []
        if pi is not None:
            group.append(
                build_straight_leg(
                    robot,
                    pi.reversed(),
                    "retract",
                    (point_ids[i], ids[i]),
                    opts,
                    collision,
                    (point_of(i), None),
                    proc.standoff_m,
                )
            )
            ends.append((point_of(i), None, radius))
        ends_t = (None if pi is not None else point_of(i), None if pj is not None else point_of(j))
        group.append(build_leg(robot, matrix, ids, i, j, opts, collision, ends_t))
        ends.append((*ends_t, None))
        if pj is not None:
            group.append(
                build_straight_leg(
                    robot,
                    pj,
                    "approach",
                    (ids[j], point_ids[j]),
                    opts,
                    collision,
                    (None, point_of(j)),
                    proc.standoff_m,
                )
            )
            ends.append((None, point_of(j), radius))
        stops.append(sum(leg.duration_s for leg in group))
        if len(group) > 1 and not opts.process.stop_at_standoff:
            joined = join_legs(robot, group, opts, collision, ends, len(out), evaluations)
            if joined is not None:
                group = list(joined)
        out += group
    return tuple(out)  # fmt: skip


def process_info(
    task: Task, nodes: Nodes, legs: Sequence[Leg], stops: Sequence[float]
) -> ProcessInfo | None:
    """The result's ``process`` section (``None`` without process moves)."""
    if nodes.process is None:
        return None
    app = float(sum(leg.duration_s for leg in legs if leg.kind == "approach"))
    ret = float(sum(leg.duration_s for leg in legs if leg.kind == "retract"))
    with_stops = float(sum(stops)) + task.dwell_total_s
    cycle = float(sum(leg.duration_s for leg in legs)) + task.dwell_total_s
    return ProcessInfo(
        standoff_m=nodes.process.standoff_m,
        stop_at_standoff=task.options.process.stop_at_standoff,
        cycle_with_stops_s=with_stops,
        cycle_joined_s=None if task.options.process.stop_at_standoff else cycle,
        approach_total_s=app,
        retract_total_s=ret,
        n_straight=sum(1 for leg in legs if leg.straight),
    )


def collision_info(collision: TaskCollision, legs: Sequence[Leg]) -> CollisionInfo:
    """The result's ``collision`` section."""
    hits = tuple(
        LegCollision(k, leg.from_id, leg.to_id, tuple(leg.collisions), leg.min_clearance_m)
        for k, leg in enumerate(legs)
        if leg.collisions
    )
    finite = [leg for leg in legs if leg.min_clearance_m is not None]
    worst = min(finite, key=lambda leg: leg.min_clearance_m or 0.0) if finite else None
    task = collision.task
    return CollisionInfo(
        margin_m=collision.margin,
        contact_radius_m=collision.contact_radius,
        unchecked_links=tuple(collision.geometry.unchecked_links),
        tool_bodies=collision.tool_bodies,
        points_on={p.id: on for p, on in zip(task.points, collision.on, strict=True)},
        pairs_checked=len(collision.world.pairs),
        clear=not hits,
        legs_in_collision=hits,
        min_clearance_m=None if worst is None else worst.min_clearance_m,
        closest_pair=None if worst is None else worst.closest_pair,
        verification_s=collision.verify_s,
    )
