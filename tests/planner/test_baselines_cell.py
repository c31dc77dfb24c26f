"""The conventional baseline of a task with a cell: made collision-free the way offline-
programming tools do it (:mod:`planner.baselines`): straight approach and retract at the
standoffs, rest to rest, joint lines between them, the standoffs raised along the axes until
the joint line clears."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from planner import plan
from planner.baselines import RAISE_STEP_M, RaisedLeg, RaisedStandoffs
from planner.cell.clearance import Allowance
from planner.check import collision_prelude, prelude
from planner.kinematics.tool import forward_position
from planner.nodes import resolve_nodes
from planner.plan import _point_of
from planner.result import PlanResult
from planner.task import Task
from planner.timing.path import HermitePath
from planner.timing.straight import LINE_TOLERANCE_M, time_straight
from planner.timing.timer import time_path

DRILL_M = 0.12
BOX = {"cx": 0.55, "cz": 0.25, "hx": 0.1, "hz": 0.05}


def _box_task() -> dict[str, Any]:
    """Two holes on two faces of a box in front of the UR5 (its top, drilled down, and its
    front face, drilled away from the robot), a 0.12 m drill: the straight joint line between
    their 2 cm standoffs swings the drill through the box's edge."""
    cx, cz, hx, hz = BOX["cx"], BOX["cz"], BOX["hx"], BOX["hz"]
    return {
        "robot": {
            "builtin": "ur5",
            "tool_offset": {"xyz": [0, 0, DRILL_M], "rpy": [0, 0, 0]},
            "tool_geometry": [
                {
                    "name": "drill",
                    "type": "cylinder",
                    "radius": 0.02,
                    "length": DRILL_M,
                    "xyz": [0, 0, -DRILL_M / 2],
                }
            ],
        },
        "cell": [
            {"name": "box", "type": "box", "size": [2 * hx, 0.3, 2 * hz], "xyz": [cx, 0.0, cz]}
        ],
        "points": [
            {"id": "top", "position": [cx, 0.0, cz + hz], "axis": [0, 0, -1], "on": "box"},
            {"id": "front", "position": [cx - hx, 0.0, cz], "axis": [1, 0, 0], "on": "box"},
        ],
        "start": {"point": "top"},
        "return_to_start": True,
        "options": {
            "ik": {"spin_step_deg": 120.0, "policy": "fixed"},
            "transfer": {"polish_evaluations": 0},
            "sequencer": {"seed": 0},
        },
    }


@pytest.fixture(scope="module")
def box() -> dict[str, Any]:
    """The box task's world, nodes and OLP legs (both ways)."""
    task, robot, start_q, given = prelude(Task.from_dict(_box_task()), None)
    col = collision_prelude(task, robot, start_q)
    assert col is not None
    nodes = resolve_nodes(task, robot, start_q, given, col)
    olp = RaisedStandoffs(task, robot, nodes, col, lambda v: _point_of(task, nodes, v))
    timing = task.options.transfer.timing
    legs = {}
    for i, j in ((0, 1), (1, 0)):
        line = time_path(robot, HermitePath(nodes.q[i], nodes.q[j]), timing).duration_s
        legs[i, j] = olp.leg(i, j, line)
    return {"task": task, "robot": robot, "col": col, "nodes": nodes, "olp": olp, "legs": legs}


def test_plain_joint_line_collides_and_the_raised_one_clears(box: dict[str, Any]) -> None:
    """The straight joint line between the two standoffs breaks the margin (checked first);
    the baseline's leg raises both standoffs along their axes until its joint line clears."""
    col, nodes, robot = box["col"], box["nodes"], box["robot"]
    plain = col.world.check_path(np.vstack([nodes.q[0], nodes.q[1]]))
    assert not plain.clear and plain.reason == "collision"
    for (i, j), leg in box["legs"].items():
        assert leg.failure is None, leg.failure
        assert leg.raised and leg.start is not None and leg.end is not None
        for v, st in ((i, leg.start), (j, leg.end)):
            assert st.level > 0
            assert st.height_m == pytest.approx(0.02 + st.level * RAISE_STEP_M)
            # the raised standoff lies on the point's axis, height_m back from the point
            p = np.asarray(box["task"].points[v].position)
            a = np.asarray(box["task"].points[v].axis, dtype=float)
            tip = forward_position(robot, st.q[None, :])[0]
            assert np.linalg.norm(tip - (p - st.height_m * a)) < 1e-4
        # the longer straight moves count in its time
        assert leg.process_s > float(nodes.process.retract_s[i] + nodes.process.approach_s[j])
        assert math.isfinite(leg.duration_s) and leg.duration_s > leg.line_s


def _dense_clearance(box: dict[str, Any], path: HermitePath, kind: str, k: int | None) -> float:
    """The smallest clearance of a motion timed with toppra and sampled at 1 ms, m: a straight
    move (``kind`` approach/retract at point ``k``) may touch its point's object with the tool
    while the tip is within the task's standoff of the point."""
    robot, col, task = box["robot"], box["col"], box["task"]
    timing = task.options.transfer.timing
    timed = time_path if kind == "transfer" else time_straight
    res = timed(robot, path, timing)
    assert res.ok and res.trajectory is not None
    smp = res.trajectory.sample(1e-3)
    q = smp.q
    allow: list[Allowance] = []
    if k is not None:
        tip = forward_position(robot, q)
        radius = box["nodes"].process.standoff_m + LINE_TOLERANCE_M
        near = np.flatnonzero(np.linalg.norm(tip - col.point_position(k), axis=1) <= radius)
        if len(near):
            allow.append(Allowance(col.tool_bodies, col.on[k], float(near[0]), float(near[-1])))
    c = col.world.clearance(q, allow=allow)
    return float(c.distance.min())


def test_every_baseline_leg_keeps_the_margin_densely(box: dict[str, Any]) -> None:
    """Every motion of every baseline leg (the raised retract, the joint line, the raised
    approach) keeps the margin at 1 ms samples of its toppra trajectory."""
    margin = box["col"].margin
    for (i, j), leg in box["legs"].items():
        assert isinstance(leg, RaisedLeg) and leg.start is not None and leg.end is not None
        assert leg.start.path is not None and leg.end.path is not None
        line = leg.line_path
        assert line is not None
        for path, kind, k in (
            (leg.start.path.reversed(), "retract", i),
            (line, "transfer", None),
            (leg.end.path, "approach", j),
        ):
            d = _dense_clearance(box, path, kind, k)
            assert d > margin, (i, j, kind, d)


@pytest.fixture(scope="module")
def box_plan() -> PlanResult:
    return plan(_box_task())


def test_plan_reports_the_raised_baseline_and_is_never_slower(box_plan: PlanResult) -> None:
    """The result's conventional baseline is the collision-free one with raised standoffs: its
    legs say so, its cycle is the legs' retract + line + approach, the plan is not slower."""
    conv = box_plan.baselines.conventional
    assert conv.collision_free is True and conv.failed_legs == ()
    assert conv.raised_legs == 2
    assert conv.cycle_time_s is not None and conv.straight_s is not None
    for leg in conv.legs:
        assert leg.raised and leg.failure is None
        assert leg.standoff_m is not None and leg.standoff_m > 0.02
        assert leg.duration_s is not None and leg.process_s is not None
    total = sum((leg.duration_s or 0.0) + (leg.process_s or 0.0) for leg in conv.legs)
    assert conv.cycle_time_s == pytest.approx(total + box_plan.total_dwell_s, abs=1e-12)
    assert conv.straight_s == pytest.approx(sum(leg.process_s or 0.0 for leg in conv.legs))
    assert box_plan.cycle_time_s <= conv.cycle_time_s
    pct = box_plan.baselines.saving_vs_conventional_pct
    assert pct is not None and pct >= 0.0
    assert "collision-free, 2 leg(s) raised" in box_plan.summary()
    again = PlanResult.from_dict(box_plan.as_dict())
    assert again.baselines == box_plan.baselines


def test_a_leg_that_never_clears_follows_the_transfer(monkeypatch: pytest.MonkeyPatch) -> None:
    """With no raise allowed the box's joint lines never clear: each leg follows the plan's
    collision-free transfer between the standoffs instead (``via_points``, as an OLP programmer
    teaches via points), rest to rest, so the baseline still has a cycle (the legs' transfer
    plus straight moves) and the plan is not slower."""
    import planner.baselines as baselines

    monkeypatch.setattr(baselines, "MAX_RAISE_M", 0.0)
    res = plan(_box_task())
    conv = res.baselines.conventional
    assert conv.collision_free is True and conv.failed_legs == ()
    assert conv.via_legs == 2 and conv.raised_legs == 0
    assert res.matrix_s is not None  # the full matrix (two holes)
    index = {pid: k for k, pid in enumerate(res.nodes)}
    for leg in conv.legs:
        assert leg.via_points is True and leg.failure is None and leg.raised is False
        assert leg.standoff_m == pytest.approx(0.02)
        t = res.matrix_s[index[leg.from_id]][index[leg.to_id]]
        assert t is not None and leg.duration_s == pytest.approx(t, rel=1e-12)
    total = sum((leg.duration_s or 0.0) + (leg.process_s or 0.0) for leg in conv.legs)
    assert conv.cycle_time_s == pytest.approx(total + res.total_dwell_s, abs=1e-12)
    assert res.cycle_time_s <= conv.cycle_time_s
    assert "2 via the transfer's path" in res.summary()
    assert PlanResult.from_dict(res.as_dict()).baselines == res.baselines


def test_a_leg_with_neither_a_clear_line_nor_a_transfer_is_listed(box: dict[str, Any]) -> None:
    """A leg whose joint line no raise clears and whose transfer failed is listed with its
    reason and the baseline has no cycle, never a silent n/a."""
    from planner.baselines import _olp_conventional

    task = box["task"]
    why = "collision: the joint line still collides: upper_arm_link/box (collision)"
    legs = [(0, 1), (1, 0)]
    raised = {p: RaisedLeg(*p, None, None, math.inf, why) for p in legs}
    conv, cycle = _olp_conventional(task, ["top", "front"], ("top", "front"), 0.1, legs,
                                    raised, {p: (math.inf, 0.1) for p in legs}, 0.02)  # fmt: skip
    assert conv.collision_free is False and conv.cycle_time_s is None and cycle == math.inf
    assert conv.failed_legs is not None and [f.reason for f in conv.failed_legs] == [why, why]
    assert all(leg.failure == why and leg.via_points is None for leg in conv.legs)
    assert conv.via_legs == 0 and conv.straight_s is None


def test_standoff_zero_raises_straight_moves_from_the_holes() -> None:
    """At ``standoff_m: 0`` the baseline's joint lines run between the holes (the tool may
    touch the box near them); where they collide the baseline adds straight moves from the
    holes, raised until the line clears."""
    doc = _box_task()
    doc["options"]["process"] = {"standoff_m": 0}
    res = plan(doc)
    assert res.process is None
    conv = res.baselines.conventional
    assert conv.collision_free is True and conv.raised_legs == 2
    for leg in conv.legs:
        assert leg.raised and leg.standoff_m is not None and leg.standoff_m > 0.0
        assert leg.process_s is not None and leg.process_s > 0.0
    assert conv.cycle_time_s is not None and res.cycle_time_s <= conv.cycle_time_s


def test_tasks_without_cell_keep_the_plain_baseline() -> None:
    """Without a cell the conventional baseline is the joint lines between the nodes, as
    before: none of the cell's keys, the cycle the lines' sum plus the dwells."""
    points = [{"id": f"h{k}", "position": [0.95, -0.25 + 0.1 * k, 0.5]} for k in range(4)]
    cheap = {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
    res = plan({"robot": {"builtin": "arm3"}, "points": points, "options": {"transfer": cheap}})
    conv = res.baselines.conventional
    assert conv.collision_free is None and conv.failed_legs is None
    doc = res.as_dict()["baselines"]["conventional"]
    assert set(doc) == {"order", "cycle_time_s", "tool_path_length_m", "legs"}
    assert all(set(leg) == {"from", "to", "duration_s"} for leg in doc["legs"])
    total = sum(leg.duration_s or 0.0 for leg in conv.legs)
    assert conv.cycle_time_s == pytest.approx(total + res.total_dwell_s, abs=1e-12)
