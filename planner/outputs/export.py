"""Programs a controller can run: a plan's whole cycle as joint set-points at a fixed period.

:func:`cycle_setpoints` replays a :class:`~planner.result.PlanResult` on the controller's clock:
from the start, each leg's trajectory exactly as the plan timed and verified it (rebuilt by
:func:`~planner.legs.leg_trajectory`), with each point's ``dwell_s`` held at it where it is first
reached (the start too, if it is a task point; the timeline of :mod:`planner.outputs.plot`), sampled
every ``period_s`` on one uniform grid t_n = n * period_s from 0 until the cycle has ended. The
result, :class:`CycleSetpoints`, carries per sample the controller's joint positions (the active
joints from the trajectory, the locked ones at their values), velocities and the tool pose
(position and approach axis, forward kinematics with pinocchio).

It writes itself as

* a URScript program (:meth:`CycleSetpoints.urscript`): a ``movej`` to the start configuration
  (not part of the timed cycle), then one ``servoj`` per controller period, 0.002 s on the
  e-Series (:data:`E_SERIES_PERIOD_S`), 0.008 s on the CB3 (:data:`CB3_PERIOD_S`); runs of
  identical set-points (the dwells) become counted loops;
* CSV (:meth:`CycleSetpoints.csv`): time, joint positions and velocities, tool pose and the
  segment of every sample, for any other controller.

The tool pose is :func:`planner.kinematics.tool.tool_pose`.

Units: s, rad (m for prismatic joints), rad/s (m/s), m; the approach axis is a unit vector in
the base frame.
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError
from planner.kinematics.tool import ToolPose, tool_pose
from planner.params import params_as_dict, params_from_dict
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot
    from planner.result import PlanResult
    from planner.timing.timer import Trajectory

__all__ = [
    "CB3_PERIOD_S",
    "E_SERIES_PERIOD_S",
    "TOOL_POSE_COLUMNS",
    "CycleSetpoints",
    "ExportParams",
    "cycle_setpoints",
    "samples_csv",
]

logger = logging.getLogger(__name__)

#: Controller period of Universal Robots' e-Series (500 Hz), s.
E_SERIES_PERIOD_S = 0.002
#: Controller period of Universal Robots' CB3 (125 Hz), s.
CB3_PERIOD_S = 0.008

_URSCRIPT_DOF = 6
_DECIMALS = 6  # set-points in the URScript program: rad, rounded to 1e-6 (1 µm at 1 m)
_MIN_LOOP = 4  # identical consecutive set-points written as a counted loop from this many


@dataclass(frozen=True, slots=True)
class ExportParams:
    """How a plan becomes controller set-points (:func:`cycle_setpoints`).

    Attributes
    ----------
    period_s
        Set-point period, s: the controller period for URScript (:data:`E_SERIES_PERIOD_S`,
        0.002, default; :data:`CB3_PERIOD_S`, 0.008), any step for CSV. Within [0.0001, 1].
    joints
        The controller's joints, in its order: each an active joint of the robot (taken from
        the trajectory) or a locked one (held at its value). Default: every movable joint of
        the URDF that is not a mimic joint, in the kinematic tree's depth-first order (UR
        arms: base, shoulder, elbow, wrist 1, 2, 3).
    lookahead_time_s
        ``servoj``'s lookahead time, s, within [0.03, 0.2]: it smooths the set-points and
        delays the motion by about that much; the default 0.03 s is the least smoothing.
    gain
        ``servoj``'s proportional gain, within [100, 2000].
    approach_velocity_rad_s, approach_acceleration_rad_s2
        Joint speed (rad/s) and acceleration (rad/s²) of the ``movej`` that brings the robot
        to the start configuration before the timed cycle.
    """

    period_s: float = E_SERIES_PERIOD_S
    joints: tuple[str, ...] | None = None
    lookahead_time_s: float = 0.03
    gain: float = 1000.0
    approach_velocity_rad_s: float = 0.5
    approach_acceleration_rad_s2: float = 1.0

    def __post_init__(self) -> None:
        _check_range("period_s", self.period_s, 1e-4, 1.0)
        _check_range("lookahead_time_s", self.lookahead_time_s, 0.03, 0.2)
        _check_range("gain", self.gain, 100.0, 2000.0)
        _check_range("approach_velocity_rad_s", self.approach_velocity_rad_s, 1e-3, 3.2)
        _check_range("approach_acceleration_rad_s2", self.approach_acceleration_rad_s2, 1e-3, 40.0)
        if self.joints is not None:
            if isinstance(self.joints, str) or not isinstance(self.joints, Sequence):
                raise PlannerError(
                    f"joints must be a list of joint names, got {self.joints!r}",
                    field="joints",
                    value=repr(self.joints),
                )
            for i, name in enumerate(self.joints):
                if not isinstance(name, str) or not name:
                    raise PlannerError(
                        f"joints[{i}] must be a joint name, got {name!r}",
                        field=f"joints[{i}]",
                        index=i,
                        value=repr(name),
                    )
            if len(set(self.joints)) != len(self.joints):
                raise PlannerError(
                    f"joints lists a joint twice: {list(self.joints)}",
                    field="joints",
                    value=list(self.joints),
                )
            object.__setattr__(self, "joints", tuple(self.joints))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExportParams:
        """Build from a plain mapping; unknown keys are an error naming the allowed ones."""
        return params_from_dict(cls, data)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)


@dataclass(frozen=True, eq=False)
class CycleSetpoints:
    """A plan's whole cycle sampled every ``period_s`` on the controller's clock.

    Sample n is at ``t_s[n] = n * period_s``; the last one is the first at or after the end of
    the cycle (the robot is at rest there). Build it with :func:`cycle_setpoints`.

    Attributes
    ----------
    name
        The task's name.
    robot_name, robot_fingerprint
        The robot planned with.
    period_s
        Set-point period, s.
    joint_names
        (n,) the controller's joints, in its order.
    joint_types
        (n,) their URDF types (``revolute``, ``continuous``, ``prismatic``).
    t_s
        (m,) sample times from the start of the cycle, s.
    q, qd
        (m, n) joint positions (rad or m) and velocities (rad/s or m/s).
    tool
        Tool pose per sample.
    segment
        (m,) what each sample belongs to: ``"leg K"`` (K from 0, the plan's leg index),
        ``"dwell ID"`` (a task point's dwell) or ``"end"`` (at rest after the cycle).
    cycle_time_s
        Length of the replayed cycle, s (legs plus dwells; the plan's ``cycle_time_s``).
    params
        The options used.
    """

    name: str
    robot_name: str
    robot_fingerprint: str
    period_s: float
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    t_s: FloatArray
    q: FloatArray
    qd: FloatArray
    tool: ToolPose
    segment: tuple[str, ...]
    cycle_time_s: float
    params: ExportParams

    @property
    def n_samples(self) -> int:
        """Number of samples m (the start configuration included)."""
        return int(self.t_s.shape[0])

    def csv(self) -> str:
        """CSV text, one row per sample.

        Columns: ``t_s``; ``q_<joint>`` (rad or m) and ``qd_<joint>`` (rad/s or m/s) per
        controller joint; ``tool_x_m``, ``tool_y_m``, ``tool_z_m``; ``approach_x``,
        ``approach_y``, ``approach_z``; ``segment``. Numbers are written exactly (``repr``).
        """
        return samples_csv(
            self.joint_names,
            self.t_s,
            {"q": self.q, "qd": self.qd},
            tool_position_m=self.tool.position_m,
            tool_approach=self.tool.approach,
            segment=self.segment,
        )

    def urscript(self) -> str:
        """A URScript program that replays the cycle with ``servoj`` every ``period_s``.

        The program first moves the robot to the start configuration with ``movej`` (at
        ``params.approach_*``; not part of the timed cycle), then sends set-points 1 to m-1,
        one ``servoj`` per period (``t = period_s``, blocking for one period), and stops with
        ``stopj``. Joint positions are rad, rounded to 1e-6 rad. A run of identical set-points
        (a dwell) is one counted ``while`` loop. Comments mark where each leg and dwell starts.

        Raises
        ------
        PlannerError
            The controller joints are not six (URScript's ``servoj`` drives a 6-joint UR arm)
            or one is prismatic (``field`` is ``"joints"``).
        """
        n = len(self.joint_names)
        if n != _URSCRIPT_DOF:
            raise PlannerError(
                f"joints: URScript's servoj takes the {_URSCRIPT_DOF} joints of a UR arm, this "
                f"export has {n} ({', '.join(self.joint_names)}); use the CSV for other "
                "controllers, or plan with a 6-joint robot (lock the joints you do not plan)",
                field="joints",
                value=list(self.joint_names),
            )
        prismatic = [
            j
            for j, kind in zip(self.joint_names, self.joint_types, strict=True)
            if kind == "prismatic"
        ]
        if prismatic:
            raise PlannerError(
                f"joints: URScript's servoj drives revolute joints, {prismatic} are prismatic",
                field="joints",
                value=prismatic,
            )
        p = self.params
        fmt = f"{{:.{_DECIMALS}f}}"

        def vec(row: FloatArray) -> str:
            return "[" + ", ".join(fmt.format(v) for v in row.tolist()) + "]"

        lines = [
            f"# cycletime: {_comment(self.name)}",
            f"# robot {_comment(self.robot_name)} (fingerprint {self.robot_fingerprint})",
            f"# cycle {self.cycle_time_s:.6f} s replayed as {self.n_samples - 1} servoj "
            f"set-points every {self.period_s:g} s ({(self.n_samples - 1) * self.period_s:.6f} s)",
            f"# joints (rad): {', '.join(self.joint_names)}",
            f"# servoj lookahead_time {p.lookahead_time_s:g} s, gain {p.gain:g}: the robot "
            "follows the set-points about lookahead_time late",
            "def cycletime_cycle():",
            "  def sp(q):",
            f"    servoj(q, 0, 0, {self.period_s!r}, {p.lookahead_time_s!r}, {p.gain!r})",
            "  end",
            "  # to the start configuration (not part of the timed cycle)",
            f"  movej({vec(self.q[0])}, a={p.approach_acceleration_rad_s2!r}, "
            f"v={p.approach_velocity_rad_s!r})",
        ]
        rows = [vec(r) for r in self.q]
        seg = self.segment
        k = 1
        m = len(rows)
        while k < m:
            if seg[k] != seg[k - 1] or k == 1:
                lines.append(f"  # {_comment(seg[k])} from t = {self.t_s[k - 1]:.6f} s")
            run = 1
            while k + run < m and rows[k + run] == rows[k] and seg[k + run] == seg[k]:
                run += 1
            if run >= _MIN_LOOP:
                lines += [
                    "  i = 0",
                    f"  while i < {run}:",
                    f"    sp({rows[k]})",
                    "    i = i + 1",
                    "  end",
                ]
            else:
                lines += [f"  sp({rows[k + r]})" for r in range(run)]
            k += run
        lines += [
            f"  stopj({p.approach_acceleration_rad_s2!r})",
            "end",
            "cycletime_cycle()",
        ]
        return "\n".join(lines) + "\n"


def cycle_setpoints(
    robot: Robot,
    result: PlanResult,
    params: ExportParams | None = None,
    *,
    max_samples: int | None = None,
) -> CycleSetpoints:
    """Replay a plan's cycle on a controller's clock (see the module docstring).

    Parameters
    ----------
    robot
        The robot the plan was made with (its fingerprint must match ``result.robot``).
    result
        The plan.
    params
        Period, controller joints and ``servoj`` options; default :class:`ExportParams`.
    max_samples
        Refuse a cycle that needs more samples than this (``None``: no bound).

    Returns
    -------
    CycleSetpoints

    Raises
    ------
    PlannerError
        Another robot than the plan's (``field`` ``"robot"``); an unknown or unusable controller
        joint (``field`` ``"joints[i]"``, the message lists the robot's joints); more samples
        than ``max_samples`` (``field`` ``"period_s"``); a leg that cannot be re-timed
        (``field`` ``"k"``).
    """
    from planner.legs import leg_trajectory

    p = ExportParams() if params is None else params
    if not isinstance(p, ExportParams):
        raise PlannerError(f"params must be ExportParams, got {type(p).__name__}", field="params")
    if robot.fingerprint != result.robot.fingerprint:
        raise PlannerError(
            f"robot: {robot.name!r} (fingerprint {robot.fingerprint[:12]}...) is not the robot "
            f"the plan was made with, {result.robot.name!r} (fingerprint "
            f"{result.robot.fingerprint[:12]}...): load it with the same URDF, joints and limits",
            field="robot",
            value=robot.name,
        )
    joints, types, source = _controller_joints(robot, p.joints)

    # The timeline: (start_s, duration_s, segment label, trajectory or hold configuration).
    events: list[tuple[float, float, str, Trajectory | None, FloatArray]] = []
    if result.legs:
        q_end = np.asarray(result.legs[-1].q_to, dtype=float)
    else:
        first = next((pt for pt in result.points if pt.id == result.order[0]), None)
        q_end = np.asarray(first.q if first is not None else result.start.q, dtype=float)
    t = 0.0
    for step in result.timeline():
        t = step.end_s
        if step.kind == "dwell":  # held where the leg it precedes starts (or the cycle ends)
            q = result.legs[step.leg].q_from if step.leg < len(result.legs) else q_end
            events.append((step.start_s, step.duration_s, f"dwell {step.at}", None,
                           np.asarray(q, dtype=float)))  # fmt: skip
            continue
        k, leg = step.leg, result.legs[step.leg]
        traj = leg_trajectory(robot, result, k)
        if traj is not None and not math.isclose(
            traj.duration_s, leg.duration_s, rel_tol=1e-9, abs_tol=1e-9
        ):
            logger.warning(
                "leg %d re-timed to %.9f s, the plan has %.9f s", k, traj.duration_s, leg.duration_s
            )
        if leg.duration_s > 0.0:
            events.append((step.start_s, leg.duration_s, f"leg {k}", traj,
                           np.asarray(leg.q_to, dtype=float)))  # fmt: skip
    total = t
    if abs(total - result.cycle_time_s) > 1e-6:
        logger.warning(
            "replayed cycle %.6f s differs from the plan's cycle_time_s %.6f s",
            total,
            result.cycle_time_s,
        )

    n_steps = max(0, math.ceil(total / p.period_s - 1e-9))
    if max_samples is not None and n_steps + 1 > max_samples:
        raise PlannerError(
            f"period_s = {p.period_s:g} s gives {n_steps + 1} set-points for the "
            f"{total:.4g} s cycle, more than the bound of {max_samples}; use a longer period",
            field="period_s",
            value=p.period_s,
        )
    ts = np.arange(n_steps + 1, dtype=np.float64) * p.period_s
    n_dof = robot.dof
    q = np.empty((ts.shape[0], n_dof))
    qd = np.zeros((ts.shape[0], n_dof))
    labels = ["end"] * ts.shape[0]
    q[:] = q_end
    starts = np.array([e[0] for e in events], dtype=np.float64)
    which = np.searchsorted(starts, ts, side="right") - 1 if events else np.full(ts.shape, -1)
    for e, (start, duration, label, traj, hold) in enumerate(events):
        idx = np.nonzero((which == e) & (ts <= start + duration + 1e-12))[0]
        if not idx.size:
            continue
        for i in idx.tolist():
            labels[i] = label
        if traj is None:
            q[idx] = hold
            continue
        local = np.clip(ts[idx] - start, 0.0, traj.duration_s)
        smp = traj.at(local)
        q[idx] = smp.q
        qd[idx] = smp.qd
        qd[idx[local >= traj.duration_s]] = 0.0  # at rest at the leg's end
    q_out = np.empty((ts.shape[0], len(joints)))
    qd_out = np.zeros((ts.shape[0], len(joints)))
    for c, src in enumerate(source):
        if isinstance(src, int):
            q_out[:, c] = q[:, src]
            qd_out[:, c] = qd[:, src]
        else:
            q_out[:, c] = src
    return CycleSetpoints(
        name=result.name,
        robot_name=result.robot.name,
        robot_fingerprint=result.robot.fingerprint,
        period_s=p.period_s,
        joint_names=joints,
        joint_types=types,
        t_s=ts,
        q=q_out,
        qd=qd_out,
        tool=tool_pose(robot, q, approach_axis=result.options.tool.approach_axis),
        segment=tuple(labels),
        cycle_time_s=total,
        params=p,
    )


# --------------------------------------------------------------------------------------------
# Helpers


TOOL_POSE_COLUMNS = ("tool_x_m", "tool_y_m", "tool_z_m", "approach_x", "approach_y", "approach_z")
"""The CSV columns of the tool pose: position (m), then approach axis (unit vector, base frame)."""


def samples_csv(
    joint_names: Sequence[str],
    t_s: Sequence[float] | FloatArray,
    per_joint: Mapping[str, Any],
    *,
    tool_position_m: Any = None,
    tool_approach: Any = None,
    segment: Sequence[str] | None = None,
) -> str:
    """The one CSV writer of sampled trajectories: a cycle's set-points
    (:meth:`CycleSetpoints.csv`) and a leg's samples (the service's leg CSV).

    Columns: ``t_s``; ``<kind>_<joint>`` for each kind of ``per_joint`` in its order (``q``,
    ``qd``, ``qdd``, ``tau``...), each joint in ``joint_names``' order; with a tool pose,
    :data:`TOOL_POSE_COLUMNS`; with ``segment``, ``segment``. Numbers are written exactly
    (``repr`` of the float), one row per sample, ``\n`` line ends.

    Parameters
    ----------
    joint_names
        (n,) joint names.
    t_s
        (m,) sample times, s.
    per_joint
        Kind -> (m, n) values per sample and joint (arrays or nested lists).
    tool_position_m, tool_approach
        (m, 3) the tool pose per sample (both or neither).
    segment
        (m,) a label per sample.
    """
    kinds = list(per_joint)
    tool = [] if tool_position_m is None else [tool_position_m, tool_approach]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "t_s",
            *(f"{k}_{j}" for k in kinds for j in joint_names),
            *(TOOL_POSE_COLUMNS if tool else ()),
            *(("segment",) if segment is not None else ()),
        ]
    )
    columns = [np.asarray(per_joint[k], dtype=float).tolist() for k in kinds]
    columns += [np.asarray(a, dtype=float).tolist() for a in tool]
    for n, t in enumerate(np.asarray(t_s, dtype=float).tolist()):
        row = [repr(t)]
        for col in columns:
            row.extend(repr(v) for v in col[n])
        if segment is not None:
            row.append(segment[n])
        w.writerow(row)
    return buf.getvalue()


def _check_range(name: str, value: Any, lo: float, hi: float) -> None:
    ok = (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and lo <= value <= hi
    )
    if not ok:
        raise PlannerError(
            f"{name} must be a number within [{lo:g}, {hi:g}], got {value!r}",
            field=name,
            value=value,
        )


def _comment(text: str) -> str:
    """Text safe in a one-line URScript comment."""
    return " ".join(str(text).split())[:200]


def _controller_joints(
    robot: Robot, requested: tuple[str, ...] | None
) -> tuple[tuple[str, ...], tuple[str, ...], list[int | float]]:
    """The controller joints, their URDF types and, per joint, its active index or its locked
    value."""
    from planner.kinematics.inspection import inspect_robot

    info = inspect_robot(robot.urdf, tool_frame=robot.flange_frame or robot.tool_frame)
    kinds = {j.name: j.type for j in info.joints}
    active = {name: i for i, name in enumerate(robot.joint_names)}
    locked = dict(robot.locked_joints)
    if requested is None:
        names = tuple(n for n in info.default_active_joints if n in active or n in locked)
    else:
        names = requested
    known = [*robot.joint_names, *locked]
    source: list[int | float] = []
    for i, name in enumerate(names):
        if name in active:
            source.append(active[name])
        elif name in locked:
            source.append(float(locked[name]))
        else:
            raise PlannerError(
                f"joints[{i}]: {name!r} is neither an active nor a locked joint of "
                f"{robot.name!r}; its joints are {known}",
                field=f"joints[{i}]",
                index=i,
                joint=name,
                value=name,
            )
    missing = [n for n in robot.joint_names if n not in names]
    if missing:
        raise PlannerError(
            f"joints must include every active joint of the plan, missing {missing}",
            field="joints",
            value=list(names),
        )
    return names, tuple(kinds.get(n, "revolute") for n in names), source
