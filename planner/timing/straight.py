"""Straight tool lines: the approach and retract of a process point, followed by IK and timed.

A process point is reached along its axis: the tool travels the straight line from the
standoff ``p - d a`` (``a`` the approach axis, pointing into the part, ``d`` the standoff) to
the point ``p`` with its orientation fixed. :func:`follow_line` finds that motion from the
point's configuration ``q_p``:

* **IK continuation**: the line is cut into equal steps (at most :data:`STEP_M`); each step's
  pose is solved by damped Newton on the 6-D pose error (position, and the rotation error
  ``log(R_target R(q)^T)`` in base axes) from the previous step's solution, with the tool's
  pinocchio Jacobian (:class:`planner.kinematics.chain.Kinematics`). A step that does not
  converge, jumps (a joint moves more than :data:`MAX_JOINT_STEP` rad in one step), crosses a
  joint limit or meets a singularity (smallest singular value of the Jacobian below
  :data:`MIN_SINGULAR`) makes the line unfollowable (``None``). Robots with fewer than six
  joints fix only the axis direction (the spin about it is free).
* **The path**: a C2 cubic spline through the joint waypoints on uniform knots (the natural
  spline), stored as a :class:`~planner.timing.path.HermitePath` whose knots are the waypoints
  and whose tangents are the spline's: the same path class as a transfer, so its parameter
  vector rebuilds it (:meth:`~planner.timing.path.HermitePath.from_vector`), and the timer,
  the verification, the exports and the views take it as they are. s = 0 is the standoff,
  s = 1 the point.
* **The check**: the spline is sampled densely (:data:`CHECK_PER_SEGMENT` per segment) and
  its tool pose compared with the line by forward kinematics: distance from the line within
  :data:`LINE_TOLERANCE_M` (0.1 mm), orientation within :data:`ANGLE_TOLERANCE_DEG`
  (0.01 deg); otherwise the steps are halved (up to :data:`MAX_SEGMENTS`).

:func:`time_straight` times such a path rest to rest with the house's
:func:`~planner.timing.timer.time_path` (the same torque and velocity limits), optionally with
a tool speed limit: ``|dp/ds| sd <= v_max`` at every gridpoint, a bound on ``x = sd^2`` like the
joint velocity bounds (:class:`ToolSpeedTimer`). The retract is the approach path reversed in
s and timed on its own (under gravity, not the approach's time).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner.kinematics.chain import Kinematics
from planner.timing.path import HermitePath
from planner.timing.timer import (
    PathTimer,
    TimingParams,
    TimingResult,
    TimingStatus,
    _Discretized,
    time_path,
)
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "ANGLE_TOLERANCE_DEG",
    "LINE_TOLERANCE_M",
    "StraightLine",
    "ToolSpeedTimer",
    "follow_line",
    "line_deviation",
    "spline_path",
    "straight_duration",
    "time_straight",
    "tool_speed_cap",
]

STEP_M = 0.002
"""Largest IK continuation step along the line, m (the line gets at least 4 steps)."""
MIN_STEPS = 4
"""Fewest continuation steps of a line."""
MAX_SEGMENTS = 128
"""Most spline segments of a line (after halving the steps for the check)."""
CHECK_PER_SEGMENT = 8
"""Forward-kinematics samples per spline segment in the check."""
LINE_TOLERANCE_M = 1e-4
"""Largest distance of the tool from the axis line along a straight move, m."""
ANGLE_TOLERANCE_DEG = 0.01
"""Largest tool rotation from the point's orientation along a straight move, deg."""
MAX_JOINT_STEP = 0.25
"""Largest joint change in one continuation step, rad: more is a jump (a singularity)."""
MIN_SINGULAR = 1e-3
"""Smallest singular value of the tool Jacobian along the line (a singularity below)."""
_NEWTON_ITERS = 30
_NEWTON_TOL = 1e-11


@dataclass(frozen=True, eq=False)
class StraightLine:
    """A followed tool line (:func:`follow_line`).

    Attributes
    ----------
    path
        The joint path, s = 0 at the standoff, s = 1 at the point.
    waypoints
        (M + 1, n_dof) the IK waypoints (the path's knots), standoff first, rad.
    max_deviation_m
        The largest distance of the sampled tool position from the axis line, m.
    max_angle_deg
        The largest sampled tool rotation from the point's orientation, deg.
    """

    path: HermitePath
    waypoints: FloatArray
    max_deviation_m: float
    max_angle_deg: float

    @property
    def q_standoff(self) -> FloatArray:
        """(n_dof,) the configuration at the standoff, rad."""
        return np.asarray(self.waypoints[0], dtype=float)


def _rotation_error(r_target: FloatArray, r: FloatArray) -> FloatArray:
    """(3,) the rotation vector w with ``exp(w) R = R_target`` (base axes), rad."""
    import pinocchio as pin

    return np.asarray(pin.log3(r_target @ r.T), dtype=float)


def _solve_step(
    kin: Kinematics,
    q0: FloatArray,
    p_target: FloatArray,
    r_target: FloatArray,
    axis: FloatArray,
    full: bool,
) -> FloatArray | None:
    """Damped Newton from ``q0`` to the pose (``p_target``, ``r_target``); ``None`` when it does
    not converge or meets a singularity."""
    q = q0.copy()
    lam = 1e-6
    for _ in range(_NEWTON_ITERS):
        r, p = kin.frame(q)
        e = np.concatenate([p_target - p, _rotation_error(r_target, r)])
        if not full:  # fewer than 6 joints: the spin about the axis is free
            e[3:] -= axis * float(axis @ e[3:])
        if float(np.max(np.abs(e))) < _NEWTON_TOL:
            return q
        _, j6 = kin.jacobian(q)
        j = np.asarray(j6, dtype=float)
        if not full:
            j = j.copy()
            j[3:] -= np.outer(axis, axis @ j[3:])
        sv = np.linalg.svd(j, compute_uv=False)
        if sv[min(5 if full else 4, len(sv) - 1)] < MIN_SINGULAR:
            return None
        dq = j.T @ np.linalg.solve(j @ j.T + lam * np.eye(6), e)
        q = q + dq
    r, p = kin.frame(q)
    e = np.concatenate([p_target - p, _rotation_error(r_target, r)])
    if not full:
        e[3:] -= axis * float(axis @ e[3:])
    return q if float(np.max(np.abs(e))) < 1e-9 else None


def spline_path(waypoints: FloatArray) -> HermitePath:
    """The C2 natural cubic spline through ``waypoints`` (M + 1, n) on uniform knots, as a
    :class:`~planner.timing.path.HermitePath` (knots at the waypoints, the spline's tangents)."""
    from scipy.interpolate import CubicSpline

    w = np.asarray(waypoints, dtype=float)
    m = w.shape[0] - 1
    knots = np.linspace(0.0, 1.0, m + 1)
    tangents = np.asarray(CubicSpline(knots, w, bc_type="natural")(knots, 1), dtype=float)
    chord = w[-1] - w[0]
    frac = knots[1:-1, None]
    offsets = w[1:-1] - (w[0] + frac * chord)
    return HermitePath(w[0], w[-1], offsets=offsets, tangent_offsets=tangents - chord)


def line_deviation(
    robot: Robot,
    path: HermitePath,
    point: FloatArray,
    axis: FloatArray,
    rotation: FloatArray,
    samples: int | None = None,
) -> tuple[float, float]:
    """The largest distance (m) of the tool from the line through ``point`` along ``axis`` and
    the largest tool rotation from ``rotation`` (deg) over ``samples`` points of ``path``
    (default :data:`CHECK_PER_SEGMENT` per segment), by forward kinematics."""
    kin = Kinematics(robot)
    n = samples if samples is not None else CHECK_PER_SEGMENT * path.n_segments + 1
    a = np.asarray(axis, dtype=float)
    p0 = np.asarray(point, dtype=float)
    dev = ang = 0.0
    for q in path(np.linspace(0.0, 1.0, n)):
        r, p = kin.frame(q)
        d = p - p0
        dev = max(dev, float(np.linalg.norm(d - a * float(a @ d))))
        ang = max(ang, float(np.linalg.norm(_rotation_error(rotation, r))))
    return dev, math.degrees(ang)


def follow_line(
    robot: Robot,
    q_point: FloatArray,
    standoff_m: float,
    approach_axis: Sequence[float] = (0.0, 0.0, 1.0),
) -> StraightLine | None:
    """The straight tool line from the standoff to the point whose configuration is
    ``q_point`` (see the module docstring); ``None`` when it cannot be followed (singular,
    joint limits, off the line beyond the tolerances).

    Parameters
    ----------
    robot
        The robot; the tool is its tool frame.
    q_point
        (n_dof,) the configuration at the point, rad.
    standoff_m
        The line's length, m (> 0).
    approach_axis
        (3,) the approach axis in the tool frame (it points into the part).
    """
    kin = Kinematics(robot)
    qp = np.asarray(q_point, dtype=float)
    r0, p0 = kin.frame(qp)
    axis = r0 @ np.asarray(approach_axis, dtype=float)
    axis = axis / float(np.linalg.norm(axis))
    full = robot.dof >= 6
    steps = max(MIN_STEPS, math.ceil(standoff_m / STEP_M - 1e-9))
    while steps <= MAX_SEGMENTS:
        rows = [qp]
        q = qp
        for k in range(1, steps + 1):
            target = p0 - axis * (standoff_m * k / steps)
            q_next = _solve_step(kin, q, target, r0, axis, full)
            if q_next is None:
                return None
            if float(np.max(np.abs(q_next - q))) > MAX_JOINT_STEP:
                return None
            if np.any(q_next < kin.lo - 1e-12) or np.any(q_next > kin.hi + 1e-12):
                return None
            rows.append(q_next)
            q = q_next
        waypoints = np.asarray(rows[::-1], dtype=float)
        path = spline_path(waypoints)
        lo, hi = path.position_bounds()
        if np.any(lo < kin.lo - 1e-12) or np.any(hi > kin.hi + 1e-12):
            return None
        dev, ang = line_deviation(robot, path, p0, axis, r0)
        if not full:
            ang = 0.0  # the spin is free: only the axis direction is held (checked by dev)
        if dev <= LINE_TOLERANCE_M and ang <= ANGLE_TOLERANCE_DEG:
            return StraightLine(path, waypoints, dev, ang)
        steps *= 2
    return None


# --------------------------------------------------------------------------------------------
# Timing


def tool_speed_cap(robot: Robot, path: HermitePath, s: FloatArray, v_max: float) -> FloatArray:
    """(len(s),) the bound on ``x = sd^2`` that keeps the tool speed ``|dp/ds| sd`` within
    ``v_max`` (m/s) at the parameters ``s`` (``inf`` where the tool does not move)."""
    kin = Kinematics(robot)
    q = path(s)
    dq = path(s, 1)
    out = np.empty(len(s))
    for i in range(len(s)):
        _, j6 = kin.jacobian(q[i])
        speed = float(np.linalg.norm(np.asarray(j6[:3]) @ dq[i]))
        out[i] = (v_max / speed) ** 2 if speed > 1e-12 else math.inf
    return out


class ToolSpeedTimer(PathTimer):
    """A :class:`~planner.timing.timer.PathTimer` whose stage rows also bound the tool speed:
    ``x <= (v_max / |dp/ds|)^2`` at every gridpoint of the parameter ranges ``limits``
    (``(s_lo, s_hi, v_max)``, m/s), beside the joint velocity bounds (the rows of
    :func:`~planner.timing.timer.time_path`'s toppra problem come from :meth:`discretize`)."""

    def __init__(
        self,
        robot: Robot,
        n_via: int,
        params: TimingParams | None,
        limits: Sequence[tuple[float, float, float]],
    ) -> None:
        super().__init__(robot, n_via, params)
        self.limits = tuple((float(a), float(b), float(v)) for a, b, v in limits)

    def discretize(self, path: HermitePath, *, one_sided: bool = False) -> _Discretized:
        disc = super().discretize(path, one_sided=one_sided)
        x_max = disc.x_max.copy()
        g = self.gridpoints
        for lo, hi, v in self.limits:
            idx = np.flatnonzero((g >= lo - 1e-12) & (g <= hi + 1e-12))
            if idx.size:
                cap = tool_speed_cap(self.robot, path, g[idx], v)
                x_max[idx] = np.minimum(x_max[idx], cap)
        return dataclasses.replace(disc, x_max=x_max)

    def time(self, path: HermitePath) -> float:
        return self.solve(path)[0]


def time_straight(
    robot: Robot,
    path: HermitePath,
    params: TimingParams | None = None,
    speed_m_s: float | None = None,
    *,
    verify: bool = True,
) -> TimingResult:
    """Time a straight move's ``path`` rest to rest (:func:`~planner.timing.timer.time_path`),
    the tool speed within ``speed_m_s`` when given (m/s)."""
    params = params or TimingParams()
    timer = (
        None
        if speed_m_s is None
        else ToolSpeedTimer(robot, path.n_via, params, [(0.0, 1.0, speed_m_s)])
    )
    return time_path(robot, path, params, timer=timer, verify=verify)


def straight_duration(
    robot: Robot,
    path: HermitePath,
    params: TimingParams | None = None,
    speed_m_s: float | None = None,
) -> float:
    """The rest-to-rest time of a straight move's ``path``, s, by the compiled TOPP-RA pass of
    :class:`~planner.timing.timer.PathTimer` on the same stage rows as :func:`time_straight`
    (no trajectory: the node costs of every candidate); ``inf`` when it cannot be timed."""
    params = params or TimingParams()
    timer = (
        PathTimer(robot, path.n_via, params)
        if speed_m_s is None
        else ToolSpeedTimer(robot, path.n_via, params, [(0.0, 1.0, speed_m_s)])
    )
    if timer.check_positions(path) > 0.0:
        return math.inf
    duration, status, _, _ = timer.solve(path)
    return float(duration) if status is TimingStatus.OK else math.inf
