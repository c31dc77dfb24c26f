"""Tool axes on a six-axis robot: the task fields, the default active joints, and a plan whose
configurations are chosen with the order (policy gtsp) against its fixed-spin baseline."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import planner
from planner import PlannerError, TaskError
from planner.examples import example_task, oriented_panel_task
from planner.kinematics.robot import load_builtin_robot, load_robot
from planner.plan import plan
from planner.result import PlanResult
from planner.task import Task
from tests.helpers import DictStore, vendor_urdf

PANDA = vendor_urdf("panda_description/urdf/panda.urdf")


def _doc(points: list[dict[str, Any]], **options: Any) -> dict[str, Any]:
    return {"robot": {"builtin": "ur5"}, "points": points, "options": options}


# ---- the task document -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("point", "field", "words"),
    [
        ({"axis": [0, 0, 0]}, "points[0].axis", "non-zero"),
        ({"axis": [0, 0, float("nan")]}, "points[0].axis[2]", "finite"),
        ({"axis": [0, 0, -1], "spin": "fixed"}, "points[0].spin_deg", "needs"),
        ({"axis": [0, 0, -1], "spin": "sideways"}, "points[0].spin", "one of"),
        ({"axis": [0, 0, -1], "spin_range_deg": [30, 10]}, "points[0].spin_range_deg", "lo"),
        ({"axis": [0, 0, -1], "spin_deg": 5, "spin_range_deg": [0, 9]}, "points[0].spin_deg",
         "both"),
        ({"axis": [0, 0, -1], "axis_tolerance_deg": 120}, "points[0].axis_tolerance_deg", "90"),
        ({"spin_deg": 10}, "points[0].axis", "no axis"),
    ],
)  # fmt: skip
def test_bad_axis_fields_name_the_field(point: dict[str, Any], field: str, words: str) -> None:
    doc = _doc([{"id": "a", "position": [0.45, 0.0, 0.0], **point}])
    with pytest.raises(PlannerError) as info:
        Task.from_dict(doc)
    assert info.value.field == field
    assert words in str(info.value)


def test_axis_is_normalized_and_spin_inferred() -> None:
    t = Task.from_dict(
        _doc(
            [
                {"id": "a", "position": [0.45, 0, 0], "axis": [0, 0, -2]},
                {"id": "b", "position": [0.5, 0, 0], "axis": [0, 0, -1], "spin_deg": 30},
                {"id": "c", "position": [0.55, 0, 0], "axis": [0, 0, -1],
                 "spin_range_deg": [0, 90]},
            ],
            tool={"approach_axis": "-z"},
        )
    )  # fmt: skip
    assert t.points[0].axis == (0.0, 0.0, -1.0)
    assert (t.points[1].spin, t.points[2].spin) == ("fixed", "range")
    assert t.options.tool.approach_axis == (0.0, 0.0, -1.0)
    again = Task.from_dict(t.as_dict())
    assert again.points == t.points and again.options.tool == t.options.tool


def test_position_point_on_a_six_axis_robot_needs_an_axis_or_free_orientation() -> None:
    doc = _doc([{"id": "a", "position": [0.45, 0.1, 0.05]}])
    with pytest.raises(PlannerError) as info:
        plan(doc)
    assert info.value.field == "points[0].axis"
    assert "orientation" in str(info.value)


def test_bad_tool_options() -> None:
    for tool, field in (
        ({"approach_axis": "w"}, "options.tool.approach_axis"),
        ({"approach_axis": [0, 0, 0]}, "options.tool.approach_axis"),
        ({"orientation": "any"}, "options.tool.orientation"),
        ({"colour": 1}, "options.tool.colour"),
    ):
        with pytest.raises(PlannerError) as info:
            Task.from_dict(_doc([{"id": "a", "position": [0.45, 0, 0], "axis": [0, 0, -1]}],
                                tool=tool))  # fmt: skip
        assert info.value.field == field


# ---- active joints -------------------------------------------------------------------------


def test_gripper_fingers_are_locked_and_reported() -> None:
    r = load_robot(str(PANDA))
    assert r.dof == 7 and all(n.startswith("panda_joint") for n in r.joint_names)
    assert r.tool_frame == "panda_hand_tcp"
    assert set(r.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert all(v == 0.0 for v in r.locked_joints.values())


def test_ur5_builtin_has_six_active_joints_and_tool0() -> None:
    r = load_builtin_robot("ur5")
    assert r.dof == 6 and r.tool_frame == "tool0" and not r.locked_joints
    assert np.all(r.v_upper < 3.3) and r.tau_upper[3] == 28.0


# ---- planning with axes --------------------------------------------------------------------


def _fk(robot_name: str, q: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    robot = load_builtin_robot(robot_name)
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, robot.to_pinocchio_q(np.asarray(q)))
    f = d.oMf[m.getFrameId(robot.tool_frame)]
    return np.array(f.translation), np.array(f.rotation)


@pytest.fixture(scope="module")
def oriented_plan() -> tuple[dict[str, Any], PlanResult]:
    doc = oriented_panel_task(5, seed=3)
    doc["options"]["transfer"] = {"max_evaluations": 40}
    doc["options"]["ik"] = {"spin_step_deg": 90}
    return doc, plan(doc)


def test_chosen_configurations_meet_position_and_axis(
    oriented_plan: tuple[dict[str, Any], PlanResult],
) -> None:
    doc, r = oriented_plan
    for p, res, ik in zip(doc["points"], r.points, r.ik, strict=True):
        pos, rot = _fk("ur5", res.q)
        assert np.linalg.norm(pos - p["position"]) <= 1e-6
        axis = rot[:, 2]
        err = math.degrees(math.acos(min(1.0, float(axis @ np.asarray(p["axis"])))))
        assert err <= 0.01
        assert res.axis is not None and np.allclose(res.axis, axis, atol=1e-9)
        assert ik.spin_deg in (0.0, 90.0, 180.0, 270.0)
        assert ik.n_candidates is not None and 1 <= ik.n_candidates <= 8 * 4
        assert ik.axis_error_deg is not None and ik.axis_error_deg <= 0.01


def test_one_position_with_two_axes_is_two_poses() -> None:
    """A position may carry two axes (each pose visited once, each reached); a position-only
    point may not repeat, nor may a pose."""
    doc = oriented_panel_task(4, seed=3)
    doc["options"]["transfer"] = {"max_evaluations": 40}
    doc["options"]["ik"] = {"spin_step_deg": 90}
    p = doc["points"][1]
    tilted = np.asarray(p["axis"]) + np.array([0.3, 0.0, 0.0])
    doc["points"].append({"id": "again", "position": p["position"], "axis": tilted.tolist()})
    r = plan(doc)
    assert r.verified and len(r.legs) == 5
    for q_point, res in zip(doc["points"], r.points, strict=True):
        pos, rot = _fk("ur5", res.q)
        want = np.asarray(q_point["axis"]) / np.linalg.norm(q_point["axis"])
        assert np.linalg.norm(pos - q_point["position"]) <= 1e-6
        assert math.degrees(math.acos(min(1.0, float(rot[:, 2] @ want)))) <= 0.01
    doc["points"].append({"id": "twice", "position": p["position"], "axis": p["axis"]})
    with pytest.raises(TaskError, match=r"points\[5\].position .* repeats points\[1\]"):
        plan(doc)


def test_gtsp_plan_is_never_slower_than_its_fixed_spin_baseline(
    oriented_plan: tuple[dict[str, Any], PlanResult],
) -> None:
    _, r = oriented_plan
    fixed = r.baselines.fixed_spin
    assert fixed is not None and fixed.cycle_time_s is not None
    assert r.cycle_time_s <= fixed.cycle_time_s + 1e-9
    assert r.baselines.saving_vs_fixed_spin_pct is not None
    assert r.verified
    assert r.robot.tool_frame == "tool0" and r.robot.locked_joints == {}
    # The legs join the chosen configurations, in the order.
    by_id = {p.id: p.q for p in r.points}
    for leg in r.legs:
        assert leg.q_from == by_id[leg.from_id] and leg.q_to == by_id[leg.to_id]
    again = PlanResult.from_dict(r.as_dict())
    assert again.as_dict() == r.as_dict()


def test_fixed_spin_restricts_the_candidates() -> None:
    doc = oriented_panel_task(3, seed=1)
    for p in doc["points"]:
        p["spin_deg"] = 45.0
    doc["options"]["transfer"] = {"max_evaluations": 30}
    r = plan(doc)
    for ik in r.ik:
        assert ik.spin_deg == 45.0
        assert ik.n_candidates is not None and ik.n_candidates <= 8


def test_ur5_panel_example_is_reachable() -> None:
    task = Task.from_dict(example_task("ur5-panel"))
    assert task.n_points == 40 and all(p.axis is not None for p in task.points)


def test_position_only_plan_keeps_every_ik_solution() -> None:
    # The one-per-point policies report every solution found, not only the chosen one.
    doc = example_task("plate")
    doc["points"] = doc["points"][:3]
    doc["options"]["transfer"] = {"max_evaluations": 20}
    r = plan(doc)
    assert r.sequencer.method != "gtsp-alternating"
    for ik in r.ik:
        assert ik.solutions is not None and len(ik.solutions) == ik.n_solutions >= 1
        assert ik.q in ik.solutions


def test_axis_points_refuse_position_only_policies() -> None:
    doc = oriented_panel_task(2, seed=0)
    doc["options"]["ik"] = {"policy": "nearest"}
    with pytest.raises(PlannerError) as info:
        plan(doc)
    assert info.value.field == "options.ik.policy"


def test_candidate_node_ids_never_collide_with_point_ids() -> None:
    doc = oriented_panel_task(3, seed=2)
    doc["points"][1]["id"] = doc["points"][0]["id"] + "#1"
    doc["options"]["transfer"] = {"max_evaluations": 20}
    doc["options"]["ik"] = {"spin_step_deg": 120}
    r = plan(doc)
    assert len(set(r.nodes)) == len(r.nodes)
    assert sorted(r.order) == sorted(p["id"] for p in doc["points"])


def test_check_task_reports_an_axis_no_configuration_takes() -> None:
    """check_task solves axis points with the plan's full-pose IK: a reachable position whose
    axis is out of the joint limits' reach (a UR5 boxed to +-1 mrad around q0, the axis tilted
    by 20 deg) is reported by id with its best axis error, as plan reports it."""
    from planner import check_task
    from planner.kinematics.tool import tool_pose

    q0 = np.array([0.3, -1.2, 1.4, -1.5, -1.3, 0.4])
    ur5 = load_builtin_robot("ur5")
    limits = {
        n: {"lower": q0[i] - 1e-3, "upper": q0[i] + 1e-3} for i, n in enumerate(ur5.joint_names)
    }
    pose = tool_pose(ur5, q0[None, :])
    p, a = pose.position_m[0], pose.approach[0]
    perp = np.cross(a, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    tilted = math.cos(math.radians(20.0)) * a + math.sin(math.radians(20.0)) * perp
    doc = {
        "robot": {"builtin": "ur5", "limits": limits},
        "points": [
            {"id": "fine", "q": q0.tolist()},
            {"id": "hole-7", "position": p.tolist(), "axis": tilted.tolist()},
        ],
        "options": {"transfer": {"max_evaluations": 20}},
    }
    for run in (check_task, plan):
        with pytest.raises(PlannerError) as info:
            run(doc)
        err = info.value
        assert err.field == "points[1].axis", run
        assert "'hole-7' (index 1) cannot take its axis" in str(err)
        assert "fine" not in str(err).split("reached within")[1]
        (u,) = err.unreachable  # type: ignore[attr-defined]
        assert u["id"] == "hole-7" and 18.0 <= u["axis_error_deg"] <= 20.0 + 1e-6
    ok = check_task(example_task("ur5-panel"), budget_s=60.0)  # a loaded machine: no deadline
    assert ok.complete and ok.points_checked == 40


def test_six_axis_plans_polish_their_legs() -> None:
    """On a six-axis robot (24 search parameters) the legs of the final order are searched
    further from their solutions (the ``polish`` stage): never slower than without, every leg
    verified and equal to its matrix cell, and a stored polish is reused, not recomputed."""
    from planner.matrix.fill import PairOutcome, polish_pair

    doc = oriented_panel_task(4, seed=2)
    doc["options"]["transfer"] = {"max_evaluations": 40}

    class Stages(planner.PlanCallbacks):
        def __init__(self) -> None:
            self.names: list[str] = []

        def on_stage(self, name: str) -> None:
            self.names.append(name)

    cheap = {"max_evaluations": 40, "polish_evaluations": 0}
    unpolished = dict(doc, options={**doc["options"], "transfer": cheap})
    s0 = Stages()
    plain = plan(unpolished, callbacks=s0)
    assert "polish" not in s0.names
    store, s1 = DictStore(), Stages()
    polished = plan(doc, callbacks=s1, store=store)
    assert s1.names[-2:] == ["polish", "legs"]
    assert polished.verified
    assert polished.cycle_time_s < plain.cycle_time_s
    # The matrix and the baselines keep the sequencer's times: the same with or without polish.
    assert polished.matrix_pairs_s == plain.matrix_pairs_s
    assert polished.baselines.fixed_spin == plain.baselines.fixed_spin
    assert polished.baselines.conventional_optimized == plain.baselines.conventional_optimized
    assert polished.baselines.minimum_time.cycle_time_s == polished.cycle_time_s
    assert polished.order == plain.order
    for leg, before in zip(polished.legs, plain.legs, strict=True):
        assert leg.verification is not None and leg.verification.ok
        assert leg.duration_s <= before.duration_s
    n_stored = len(store.data)
    again = plan(doc, store=store)
    assert len(store.data) == n_stored and again.cycle_time_s == polished.cycle_time_s
    # polish_pair never returns anything slower than its base.
    leg = polished.legs[0]
    ur5 = load_builtin_robot("ur5")
    base = PairOutcome("ok", leg.duration_s, leg.line_duration_s, tuple(leg.params), leg.n_via,
                       leg.evaluations, 0.0)  # fmt: skip
    from planner import TransferParams

    out = polish_pair(ur5, np.array(leg.q_from), np.array(leg.q_to),
                      TransferParams(max_evaluations=40), base)  # fmt: skip
    assert out.duration_s <= base.duration_s and out.evaluations > base.evaluations
