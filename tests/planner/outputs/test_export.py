"""Tests of the controller programs (planner.outputs.export): URScript and CSV read back and
compared with the verified trajectories of the plan, sample by sample.

The reference is built here, independently of the exporter: the cycle's timeline (a dwell where
a task point is first reached, then the legs in order) and each leg's trajectory as
:func:`planner.leg_trajectory` rebuilds it, evaluated at n * period.

Tolerances: URScript writes rad rounded to 1e-6, so a set-point may differ from the trajectory by
5e-7 rad (plus float noise: 1e-9); CSV writes every number exactly (repr), so 1e-12.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import re
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner
from planner import (
    CB3_PERIOD_S,
    E_SERIES_PERIOD_S,
    ExportParams,
    PlannerError,
    PlanResult,
    Robot,
    cycle_setpoints,
    forward_position,
    leg_trajectory,
    tool_pose,
)
from tests.planner.outputs.conftest import UR5_ARM, UR5_WRIST
from tests.urscript import parse_urscript

UR5_JOINTS = [*UR5_ARM, *UR5_WRIST]
URSCRIPT_TOL_RAD = 5e-7 + 1e-9
CSV_TOL = 1e-12
CHEAP = {"transfer": {"max_evaluations": 30}, "sequencer": {"seed": 1}}


def _reference(robot: Robot, result: PlanResult, t: np.ndarray) -> tuple[np.ndarray, float]:
    """(m, n_dof) joint positions of the cycle at times t, and the cycle's length, s."""
    pieces: list[tuple[float, float, Any, np.ndarray]] = []
    ids = {p.id for p in result.points}
    seen: set[str] = set()
    clock = 0.0
    for k, leg in enumerate(result.legs):
        if leg.from_id in ids and leg.from_id not in seen and result.dwell_s > 0:
            pieces.append((clock, result.dwell_s, None, np.array(leg.q_from)))
            clock += result.dwell_s
        seen.add(leg.from_id)
        pieces.append((clock, leg.duration_s, leg_trajectory(robot, result, k), np.array(leg.q_to)))
        clock += leg.duration_s
    last = result.legs[-1]
    if last.to_id in ids and last.to_id not in seen and result.dwell_s > 0:
        pieces.append((clock, result.dwell_s, None, np.array(last.q_to)))
        clock += result.dwell_s
    q = np.empty((len(t), robot.dof))
    for i, ti in enumerate(t):
        for start, dur, traj, hold in pieces:
            if start <= ti <= start + dur:
                q[i] = hold if traj is None else traj.at(np.array([ti - start])).q[0]
                break
        else:
            q[i] = np.array(last.q_to)
    return q, clock


def _full(q_active: np.ndarray) -> np.ndarray:
    """UR5 joint order: the three arm joints, then the locked wrist."""
    wrist = np.broadcast_to(np.array(list(UR5_WRIST.values())), (len(q_active), 3))
    return np.hstack([q_active, wrist])


@pytest.mark.parametrize("period", [E_SERIES_PERIOD_S, CB3_PERIOD_S])
def test_urscript_replays_the_verified_trajectory(
    ur5: Robot, ur5_plan: PlanResult, period: float
) -> None:
    """Parsed back, the program's servoj set-points are the cycle's trajectory at n * period
    (n = 1..N, N periods covering the cycle, dwell included) within 5e-7 rad, its movej target
    is the start configuration and servoj runs at the period."""
    sp = cycle_setpoints(ur5, ur5_plan, ExportParams(period_s=period))
    prog = parse_urscript(sp.urscript())
    assert prog.period_s == period
    assert (prog.lookahead_time_s, prog.gain) == (0.03, 1000.0)
    n = math.ceil(ur5_plan.cycle_time_s / period - 1e-9)
    assert prog.setpoints.shape == (n, 6)
    t = np.arange(1, n + 1) * period
    ref, cycle = _reference(ur5, ur5_plan, t)
    assert cycle == pytest.approx(ur5_plan.cycle_time_s, abs=1e-9)
    err = np.abs(prog.setpoints - _full(ref))
    assert err.max() <= URSCRIPT_TOL_RAD, f"largest set-point error {err.max():.3g} rad"
    assert_allclose(prog.start, _full(np.array([ur5_plan.legs[0].q_from]))[0], atol=5e-7)


def test_urscript_dwell_is_a_counted_loop_of_the_held_point(
    ur5: Robot, ur5_plan: PlanResult
) -> None:
    """Each 0.25 s dwell is one loop of about 0.25 s / period identical set-points, at the
    point's configuration; the comments name the legs and dwells."""
    text = cycle_setpoints(ur5, ur5_plan).urscript()
    loops = [int(x) for x in re.findall(r"while i < (\d+):", text)]
    assert len(loops) == 3
    for count in loops:
        assert abs(count - 0.25 / E_SERIES_PERIOD_S) <= 2
    prog = parse_urscript(text)
    assert any(c.startswith("dwell p0") for c in prog.comments)
    assert sum(c.startswith("leg ") for c in prog.comments) == len(ur5_plan.legs)
    assert any("shoulder_pan_joint, shoulder_lift_joint, elbow_joint" in c for c in prog.comments)


def test_csv_is_the_trajectory_with_the_tool_pose(ur5: Robot, ur5_plan: PlanResult) -> None:
    """The CSV rows are t = n * period from 0, the cycle's joint positions exactly (1e-12),
    velocities zero in the dwells, and the tool position by forward kinematics with a unit
    approach axis."""
    period = 0.01
    sp = cycle_setpoints(ur5, ur5_plan, ExportParams(period_s=period))
    rows = list(csv.DictReader(io.StringIO(sp.csv())))
    n = math.ceil(ur5_plan.cycle_time_s / period - 1e-9)
    assert len(rows) == n + 1
    t = np.array([float(r["t_s"]) for r in rows])
    assert_allclose(t, np.arange(n + 1) * period, rtol=0, atol=1e-15)
    q = np.array([[float(r[f"q_{j}"]) for j in UR5_JOINTS] for r in rows])
    ref, _ = _reference(ur5, ur5_plan, t)
    assert_allclose(q, _full(ref), rtol=0, atol=CSV_TOL)
    qd = np.array([[float(r[f"qd_{j}"]) for j in UR5_JOINTS] for r in rows])
    dwell = np.array([r["segment"].startswith("dwell") for r in rows])
    assert dwell.any() and np.all(qd[dwell] == 0.0) and np.all(qd[:, 3:] == 0.0)
    pos = np.array([[float(r[k]) for k in ("tool_x_m", "tool_y_m", "tool_z_m")] for r in rows])
    assert_allclose(pos, forward_position(ur5, q[:, :3]), rtol=0, atol=1e-12)
    app = np.array(
        [[float(r[k]) for k in ("approach_x", "approach_y", "approach_z")] for r in rows]
    )
    assert_allclose(np.linalg.norm(app, axis=1), 1.0, atol=1e-12)
    assert rows[-1]["segment"] in (
        "end",
        f"dwell {ur5_plan.order[0]}",
        f"leg {len(ur5_plan.legs) - 1}",
    )


def test_tool_pose_matches_pinocchio(ur5: Robot) -> None:
    """tool_pose: position as forward_position; approach = the tool frame's z axis."""
    import pinocchio as pin

    q = np.array([[0.1, -1.2, 1.1], [-0.4, -1.0, 0.6]])
    pose = tool_pose(ur5, q)
    assert_allclose(pose.position_m, forward_position(ur5, q), atol=1e-12)
    data = ur5.model.createData()
    fid = ur5.model.getFrameId(ur5.tool_frame)
    for i in range(2):
        pin.framesForwardKinematics(ur5.model, data, ur5.to_pinocchio_q(q[i]))
        assert_allclose(pose.approach[i], data.oMf[fid].rotation[:, 2], atol=1e-12)
    with pytest.raises(PlannerError) as exc:
        tool_pose(ur5, np.zeros((2, 4)))
    assert exc.value.field == "q"


def test_setpoints_use_the_plans_approach_axis(ur5: Robot, ur5_plan: PlanResult) -> None:
    """The replayed tool axis is the one the plan was made with (``options.tool.approach_axis``),
    not always the tool frame's z axis: here its -x axis."""
    import dataclasses

    import pinocchio as pin

    from planner.options import ToolOptions

    tool = ToolOptions(approach_axis=(-1.0, 0.0, 0.0))
    result = dataclasses.replace(ur5_plan, options=dataclasses.replace(ur5_plan.options, tool=tool))
    sp = cycle_setpoints(ur5, result, ExportParams(period_s=0.05))
    data = ur5.model.createData()
    fid = ur5.model.getFrameId(ur5.tool_frame)
    for i in (0, len(sp.t_s) // 2, len(sp.t_s) - 1):
        pin.framesForwardKinematics(ur5.model, data, ur5.to_pinocchio_q(sp.q[i, :3]))
        assert_allclose(sp.tool.approach[i], -data.oMf[fid].rotation[:, 0], atol=1e-12)


def test_controller_joint_order_can_be_chosen(ur5: Robot, ur5_plan: PlanResult) -> None:
    """ExportParams.joints orders the columns; unknown names and a missing active joint are
    errors naming the field and listing the robot's joints."""
    order = ("wrist_3_joint", *UR5_ARM, "wrist_1_joint", "wrist_2_joint")
    sp = cycle_setpoints(ur5, ur5_plan, ExportParams(period_s=0.05, joints=order))
    assert sp.joint_names == order
    assert np.all(sp.q[:, 0] == 0.3)
    with pytest.raises(PlannerError) as exc:
        cycle_setpoints(ur5, ur5_plan, ExportParams(joints=("shoulder_pan_joint", "nope")))
    assert exc.value.field == "joints[1]" and "elbow_joint" in str(exc.value)
    with pytest.raises(PlannerError) as exc:
        cycle_setpoints(ur5, ur5_plan, ExportParams(joints=("shoulder_pan_joint",)))
    assert exc.value.field == "joints" and "elbow_joint" in str(exc.value)


def test_urscript_needs_six_joints(arm3: Robot) -> None:
    """A 3-joint plan exports to CSV; URScript says servoj takes a UR arm's six joints."""
    result = planner.plan(
        {
            "robot": {"builtin": "arm3"},
            "points": [{"id": "a", "q": [0.0, 0.3, -1.2]}, {"id": "b", "q": [0.4, 0.5, -0.9]}],
            "options": CHEAP,
        }
    )
    sp = cycle_setpoints(arm3, result, ExportParams(period_s=0.008))
    assert sp.csv().splitlines()[0].startswith("t_s,q_waist,q_shoulder,q_elbow,qd_waist")
    with pytest.raises(PlannerError) as exc:
        sp.urscript()
    assert exc.value.field == "joints" and "6 joints" in str(exc.value)
    assert "waist, shoulder, elbow" in str(exc.value)


def test_another_robot_is_refused(arm3: Robot, ur5_plan: PlanResult) -> None:
    """The robot must be the plan's (fingerprint), else an error on field robot."""
    with pytest.raises(PlannerError) as exc:
        cycle_setpoints(arm3, ur5_plan)
    assert exc.value.field == "robot" and "arm3" in str(exc.value)


def test_sample_bound(ur5: Robot, ur5_plan: PlanResult) -> None:
    """max_samples refuses a cycle that needs more set-points, naming period_s."""
    with pytest.raises(PlannerError) as exc:
        cycle_setpoints(ur5, ur5_plan, max_samples=100)
    assert exc.value.field == "period_s" and "100" in str(exc.value)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"period_s": 0.0}, "period_s"),
        ({"period_s": float("nan")}, "period_s"),
        ({"period_s": True}, "period_s"),
        ({"lookahead_time_s": 0.5}, "lookahead_time_s"),
        ({"gain": 50}, "gain"),
        ({"joints": "shoulder_pan_joint"}, "joints"),
        ({"joints": ["a", "a"]}, "joints"),
        ({"joints": ["a", ""]}, "joints[1]"),
        ({"perod_s": 0.002}, None),
    ],
)
def test_export_params_errors_name_the_field(options: dict[str, Any], field: str | None) -> None:
    """Bad ExportParams are PlannerErrors naming the field (an unknown key names the allowed)."""
    with pytest.raises(PlannerError) as exc:
        ExportParams.from_dict(options)
    if field is None:
        assert "period_s" in str(exc.value)
    else:
        assert exc.value.field == field


def test_export_params_round_trip() -> None:
    """as_dict / from_dict round-trip; the CB3 period is an option."""
    p = ExportParams(period_s=CB3_PERIOD_S, joints=("a", "b"))
    assert ExportParams.from_dict(p.as_dict()) == p


def test_timeline_is_the_cycle(ur5_plan: PlanResult) -> None:
    """PlanResult.timeline: each point's dwell once, where it is first reached, the legs in
    order between them; contiguous, ending at cycle_time_s; the export replays the same."""
    steps = ur5_plan.timeline()
    kinds = [s.kind for s in steps]
    assert kinds.count("leg") == len(ur5_plan.legs)
    assert kinds.count("dwell") == len(ur5_plan.points)  # a closed tour: the start once
    assert [s.leg for s in steps if s.kind == "leg"] == list(range(len(ur5_plan.legs)))
    assert sorted(s.at for s in steps if s.kind == "dwell") == sorted(p.id for p in ur5_plan.points)
    assert steps[0].kind == "dwell" and steps[0].at == ur5_plan.order[0]
    for a, b in itertools.pairwise(steps):
        assert a.end_s == b.start_s
    assert all(abs(s.duration_s - 0.25) < 1e-12 for s in steps if s.kind == "dwell")
    assert abs(steps[-1].end_s - ur5_plan.cycle_time_s) < 1e-9
