"""Checking a task before planning it: the prelude :func:`~planner.plan.plan` runs first, and
:func:`check_task`, which runs the same prelude and a budgeted reachability check.

The library owns validation: a service that refuses a task up front calls :func:`check_task`
and gets the very error the job would raise (the same parsing, robot, given configurations, IK
options and orientation checks, the same IK solvers).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.candidates import solve_axis_points
from planner.collision import TaskCollision, task_collision
from planner.exceptions import IKError, PlannerError, TaskError
from planner.kinematics.choice import solve_points
from planner.kinematics.ik import solve_position_ik
from planner.process import line_error, line_failure
from planner.task import Task, robot_from_spec
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "SUBMIT_IK_BUDGET_S",
    "TaskCheck",
    "check_task",
    "collision_prelude",
    "position_policy",
    "prelude",
    "task_ik_error",
    "unreachable_error",
    "uses_gtsp",
]

logger = logging.getLogger(__name__)

SUBMIT_IK_BUDGET_S = 2.0
"""Default time :func:`check_task` spends on IK runs, s."""

_QUICK_SEEDS = 3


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
        Position points (axis points included) whose reachability was checked within the
        budget.
    complete
        True when every position point was checked.
    """

    task: Task
    robot: Robot
    points_checked: int
    complete: bool


def uses_gtsp(task: Task) -> bool:
    """Whether a task's configurations are chosen with the order (``options.ik.policy``
    ``gtsp``, or ``auto`` with axis points)."""
    policy = task.options.ik_policy
    return policy == "gtsp" or (policy == "auto" and any(p.axis is not None for p in task.points))


def position_policy(task: Task) -> str:
    """The one-per-point rule of position points (``auto``, ``gtsp`` and ``fixed`` use the
    consistent branch)."""
    policy = task.options.ik_policy
    return "consistent" if policy in ("auto", "gtsp", "fixed") else policy


# --------------------------------------------------------------------------------------------
# The prelude shared by plan() and check_task()


def prelude(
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
                     policy=position_policy(task))  # fmt: skip
    except IKError as exc:
        raise task_ik_error(exc) from None
    _check_orientation(task, robot)
    return task, robot, start_q, given


def collision_prelude(task: Task, robot: Robot, start_q: FloatArray | None) -> TaskCollision | None:
    """A task with a ``cell``: its collision world (:func:`planner.collision.task_collision`),
    with the start configuration checked when it is not a point (``None`` without a cell).

    Raises
    ------
    TaskError
        A robot with no collision geometry (unless ``options.collision.allow_unchecked``), or a
        start configuration ``start.q`` within the margin (naming the bodies).
    """
    collision = task_collision(task, robot)
    if collision is not None and task.start_kind == "q" and start_q is not None:
        collision.check_start(start_q)
    return collision


def _check_orientation(task: Task, robot: Robot) -> None:
    """On a robot with more than 3 active joints every position point needs an axis, unless
    ``options.tool.orientation`` is ``"free"``."""
    policy = task.options.ik_policy
    if policy not in ("auto", "gtsp", "fixed", "consistent") and any(
        p.axis is not None for p in task.points
    ):
        raise TaskError(
            f"options.ik.policy {policy!r} chooses among position solutions; a task with axis "
            "points takes 'auto', 'gtsp' (configurations chosen with the order) or 'fixed' "
            "(the consistent branch at the reference spin)",
            field="options.ik.policy",
            value=policy,
        )
    if robot.dof <= 3 or task.options.tool.orientation == "free":
        return
    for k, p in enumerate(task.points):
        if p.position is not None and p.axis is None:
            raise TaskError(
                f"points[{k}] ({p.id!r}) has a position but no axis: {robot.name!r} has "
                f"{robot.dof} active joints, so the tool's orientation matters; give the "
                "direction the tool must point as 'axis' [nx, ny, nz] (base frame), or set "
                "options.tool.orientation to 'free' to leave it to the planner on purpose",
                field=f"points[{k}].axis",
                index=k,
                value=None,
            )


def _configuration(robot: Robot, q: Sequence[float], field: str, index: int | None) -> FloatArray:
    try:
        return robot.check_configuration(np.asarray(q, dtype=float), field=field)
    except PlannerError as exc:
        exc.index = index  # a task's index is a point's, never a joint's
        raise


def task_ik_error(exc: IKError) -> IKError:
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


def unreachable_error(
    task: Task,
    robot: Robot,
    bad: Sequence[tuple[int, float]],
    n_positions: int,
    *,
    stopped_after_s: float | None = None,
    axis_error_deg: Mapping[int, float] | None = None,
) -> IKError:
    """The error naming every unreachable position point ``(index, gap_m)`` of a task.

    When every one of them looks like a position in millimetres (out of reach by more than
    100 m, or by more than 20 times the robot's reach while within reach once divided by 1000),
    the message says so.
    """
    ids = [task.points[k].id for k, _ in bad]
    axis_err = axis_error_deg or {}

    def why(k: int, g: float) -> str:
        if k in axis_err and g <= task.options.ik.tol_m * 10:  # the position, not the axis
            return f"cannot take its axis (best axis error {axis_err[k]:.3g} deg)"
        if k in axis_err:
            return f"is {_gap(g)} out of reach (best axis error {axis_err[k]:.3g} deg)"
        return f"is {_gap(g)} out of reach"

    listing = "; ".join(f"{task.points[k].id!r} (index {k}) {why(k, g)}" for k, g in bad)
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

    k0, g0 = bad[0] if bad else (0, math.inf)
    what = "axis" if k0 in axis_err and g0 <= task.options.ik.tol_m * 10 else "position"
    if bad and all(millimetres(k, g) for k, g in bad):
        message += " (the positions look like millimetres; the task document uses metres)"
    return IKError(
        message,
        unreachable=[
            {"id": task.points[k].id, "index": k, "gap_m": g}
            | ({"axis_error_deg": axis_err[k]} if k in axis_err else {})
            for k, g in bad
        ],
        field=f"points[{bad[0][0]}].{what}",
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
    IK-option checks, then the reachability of its position points (with their tool axes,
    where they have one) within ``budget_s``.

    Each point is solved by the plan's own solver and options (the start configuration tried
    first), first with only the first three seeds of its run: a solution found from a prefix of
    the seeds is one the full run finds too, and for a reachable point three nearly always
    suffice; a point they leave open gets the full run. Position-only points are checked first,
    then axis points, each group in order, until ``budget_s`` is spent; an error then lists the
    unreachable points found so far and says so. A point with an ``axis`` is solved by the
    plan's full-pose IK (every branch, the spin sampled as ``options.ik.spin_step_deg`` says);
    one whose position is reached but no configuration takes its axis is reported with its best
    axis error
    (``field`` ``points[k].axis``).

    Raises
    ------
    TaskError, RobotModelError
        A malformed task or robot (``field`` is the task's: ``robot.limits.j1.effort``).
    IKError
        Unreachable points (``field`` ``points[k].position``, ``unreachable`` lists them) or
        unusable IK options (``options.ik.<name>``).
    """
    task, robot, start_q, given = prelude(task, robot)
    collision = collision_prelude(task, robot, start_q)
    collide: list[tuple[int, str]] = []
    if collision is not None:
        collide = collision.depth_errors()
        for k, q in given.items():
            mask, first = collision.colliding(k, q[None, :])
            if mask.all() and k not in {i for i, _ in collide}:
                collide.append((k, "collides: " + ", ".join(f"{a}/{b}" for a, b, _ in first[:5])))
    params = task.options.ik
    quick = dataclasses.replace(params, n_seeds=min(params.n_seeds, _QUICK_SEEDS))
    positions = [
        (k, p.position)
        for k, p in enumerate(task.points)
        if p.position is not None and p.axis is None
    ]
    posed = [k for k, p in enumerate(task.points) if p.axis is not None]
    deadline = time.monotonic() + budget_s
    standoff = task.options.process.standoff(task.has_cell)
    lines_bad: list[tuple[int, str]] = []
    bad: list[tuple[int, float]] = []
    axis_err: dict[int, float] = {}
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
    # Axis points: the plan's full-pose IK, one point at a time so that the budget holds.
    for k in posed:
        if time.monotonic() > deadline:
            break
        (r,) = solve_axis_points(task, robot, [k], start_q)
        if not r.reachable:
            bad.append((k, float(r.best_position_error_m)))
            axis_err[k] = float(r.best_axis_error_deg)
        elif k not in {i for i, _ in collide}:
            q = np.asarray(r.q, dtype=float)
            clear = np.ones(len(q), dtype=bool)
            if collision is not None:
                mask, first = collision.colliding(k, q)
                clear = ~mask
                if mask.all():
                    pairs = ", ".join(f"{a}/{b}" for a, b, _ in first[:5])
                    collide.append((k, f"collides in all {len(mask)} configuration(s): {pairs}"))
            if standoff > 0.0 and clear.any():  # the process moves: one line must work
                why = line_failure(task, robot, k, q[clear], collision, standoff)
                if why is not None:
                    lines_bad.append((k, f"in all {int(clear.sum())} configuration(s): {why}"))
        checked += 1
    n_solved = len(positions) + len(posed)
    complete = checked == n_solved
    if bad:
        bad.sort()
        raise unreachable_error(
            task,
            robot,
            bad,
            n_solved,
            stopped_after_s=None if complete else budget_s,
            axis_error_deg=axis_err,
        )
    if collide:
        collide.sort()
        listing = "; ".join(f"{task.points[k].id!r} (index {k}) {why}" for k, why in collide)
        k0 = collide[0][0]
        what = "position" if task.points[k0].position is not None else "q"
        assert collision is not None
        raise TaskError(
            f"{len(collide)} of {task.n_points} task points cannot be reached clear of the cell "
            f"(margin {collision.margin * 1e3:g} mm): {listing}"[:2000],
            field=f"points[{k0}].{what}",
            index=k0,
            value=[task.points[k].id for k, _ in collide],
        )
    if lines_bad:
        raise line_error(task, lines_bad, standoff)
    return TaskCheck(task, robot, checked, complete)
