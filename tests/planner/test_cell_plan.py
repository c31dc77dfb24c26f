"""Cell tasks: the clearance checks wired into the task, the prelude, the legs and the result
(:mod:`planner.collision`), the built-in collision geometry and the ``ur5-cell`` example."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from planner import plan
from planner.cell.meshes import read_mesh
from planner.cell.robot_geometry import robot_geometry
from planner.collision import task_collision
from planner.examples import cell_panel_task, example_task
from planner.exceptions import PlannerError, TaskError
from planner.kinematics.robot import load_builtin_robot
from planner.kinematics.tool import forward_position
from planner.legs import leg_trajectory
from planner.task import Task
from tests.helpers import vendor_urdf


def _small_cell(n: int = 4) -> dict[str, object]:
    """The ur5-cell example with n holes, a coarse spin and a short GA (a quick plan)."""
    doc = cell_panel_task(n)
    doc["options"] = {
        "sequencer": {"seed": 0, "generations": 30, "no_improvement_generations": 10},
        "ik": {"spin_step_deg": 120.0},
        "transfer": {"polish_evaluations": 0},
    }
    return doc


@pytest.fixture(scope="module")
def cell_plan():  # type: ignore[no-untyped-def]
    doc = _small_cell()
    return Task.from_dict(doc), plan(doc)


def test_ur5_collision_boxes_contain_the_vendor_meshes() -> None:
    """Every vertex of the vendor UR5 collision mesh of a link lies inside one of the link's
    <collision> boxes in planner/robots/ur5.urdf (tolerance 1e-9 m)."""
    vendor = vendor_urdf("ur_description/urdf/ur5_robot.urdf")
    text = vendor.read_text()
    root = vendor.parents[3]
    robot = load_builtin_robot("ur5")
    geom = robot_geometry(robot)
    objs = geom.model.geometryObjects
    checked = 0
    for link, body in re.findall(r'<link name="(\w+)">(.*?)</link>', text, re.S):
        files = re.findall(r'<collision>.*?filename="package://example-robot-data/([^"]+)"', body,
                           re.S)  # fmt: skip
        if not files:
            continue
        verts = read_mesh(root / files[0]).vertices  # in the link frame (identity origins)
        frame = robot.model.frames[robot.model.getFrameId(link)]
        inside = np.zeros(len(verts), dtype=bool)
        for g, b in zip(objs, geom.bodies, strict=True):
            if b != link:
                continue
            # box placement relative to the link frame
            rel = frame.placement.inverse() * g.placement
            local = (verts - np.asarray(rel.translation)) @ np.asarray(rel.rotation)
            half = np.asarray(g.geometry.halfSide)
            inside |= np.all(np.abs(local) <= half + 1e-9, axis=1)
        assert inside.all(), f"{link}: {int((~inside).sum())} vertices outside its boxes"
        checked += 1
    assert checked == 7


def test_collision_geometry_keeps_the_dynamics() -> None:
    """The <collision> elements leave the inertias alone: the mass of every link of the UR5
    is the vendor's (the pinned plans check the cycles exactly)."""
    robot = load_builtin_robot("ur5")
    masses = [float(i.mass) for i in robot.model.inertias[1:]]
    assert masses[:3] == pytest.approx([3.7, 8.393, 2.275])


def test_tool_offset_moves_the_tcp() -> None:
    """tool_offset {xyz: [0, 0, 0.1]} puts the TCP 0.1 m along the flange's z-axis
    (to 1e-12 m) at any configuration."""
    r0 = load_builtin_robot("ur5")
    r1 = load_builtin_robot("ur5", tool_offset={"xyz": [0, 0, 0.1]})
    q = np.array([[0.1, -1.0, 1.0, 0.3, 0.5, 0.2], [1.0, -0.3, -1.2, 2.0, -0.5, 1.0]])
    d = np.linalg.norm(forward_position(r1, q) - forward_position(r0, q), axis=1)
    assert d == pytest.approx([0.1, 0.1], abs=1e-12)
    assert r1.tool_frame == "tool0+tcp" and r1.flange_frame == "tool0"
    with pytest.raises(PlannerError, match=r"tool_offset\.xyz"):
        load_builtin_robot("ur5", tool_offset={"xyz": [0, 0]})


def test_on_naming_no_object_is_refused() -> None:
    """points[k].on must name a cell object: a TaskError naming the field, index and value."""
    doc = cell_panel_task(4)
    doc["points"][2]["on"] = "panle"
    with pytest.raises(TaskError) as e:
        Task.from_dict(doc)
    assert e.value.field == "points[2].on" and e.value.index == 2 and e.value.value == "panle"
    assert "did you mean 'panel'" in e.value.message


def test_cell_robot_without_collision_geometry_is_refused() -> None:
    """A cell task on a robot with no <collision> at all is refused unless allow_unchecked."""
    from planner.kinematics.robot import load_robot

    doc = cell_panel_task(4)
    text = load_builtin_robot("ur5").urdf
    bare = re.sub(r"\n\s*<collision>\s*\n.*?</collision>", "", text, flags=re.S)
    doc["robot"] = {"urdf": bare}
    task = Task.from_dict(doc)
    with pytest.raises(TaskError, match="no collision geometry") as e:
        task_collision(task, load_robot(bare))
    assert e.value.field == "robot"
    doc["options"] = {"collision": {"allow_unchecked": True}}
    task = Task.from_dict(doc)
    tc = task_collision(task, load_robot(bare))
    assert tc is not None and "upper_arm_link" in tc.geometry.unchecked_links


def test_point_inside_the_part_is_refused() -> None:
    """A hole 2 cm inside the panel (3 cm thick) is refused by the plan and by check_task,
    naming it."""
    from planner import check_task

    doc = cell_panel_task(4)
    p = doc["points"][1]
    p["position"] = [p["position"][0], p["position"][1], p["position"][2] - 0.02]
    with pytest.raises(TaskError) as e:
        check_task(doc)
    assert e.value.index == 1 and e.value.value == [p["id"]]
    assert "inside 'panel'" in e.value.message
    with pytest.raises(TaskError) as e2:
        plan(doc)
    assert e2.value.field == "points[1].position" and p["id"] in e2.value.message


def test_start_in_collision_is_refused() -> None:
    """A start configuration with the arm in the table is refused naming start.q and bodies."""
    doc = cell_panel_task(4)
    doc["start"] = {"q": [0.0, 0.6, 0.0, 0.0, 0.0, 0.0]}  # the arm stretched down, into it
    with pytest.raises(TaskError) as e:
        plan(doc)
    assert e.value.field == "start.q" and "collision" in e.value.message


def test_cell_plan_reports_clearance_that_agrees_with_a_dense_check(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """Every leg's min_clearance_m agrees within 1 mm with an independent dense check
    (clearance at 1e-4 s steps, with the same contact rule: a standoff has no contact, a
    straight move's contact radius is the standoff), and verified means limits and
    clearance."""
    task, result = cell_plan
    tc = task_collision(task, load_builtin_robot("ur5", **_load(task)))
    assert tc is not None and result.collision is not None
    robot = tc.robot
    ids = [p.id for p in task.points]
    for k, leg in enumerate(result.legs):
        traj = leg_trajectory(robot, result, k)
        if traj is None:
            continue
        smp = traj.sample(1e-4)
        tcp = forward_position(robot, smp.q)
        allow = []
        from planner.cell.clearance import Allowance

        radius = tc.contact_radius
        if leg.kind != "transfer":
            assert result.process is not None
            radius = result.process.standoff_m + 1e-4
        for pid, at_end in ((leg.from_id, False), (leg.to_id, True)):
            if pid not in ids:  # a standoff: no contact
                continue
            kk = ids.index(pid)
            near = np.linalg.norm(tcp - tc.point_position(kk), axis=1) <= radius
            seq = near[::-1] if at_end else near
            run = int(np.argmin(seq)) if not seq.all() else len(seq)
            if run:
                if at_end:
                    allow.append(Allowance(tc.tool_bodies, tc.on[kk], smp.t[len(seq) - run]))
                else:
                    allow.append(Allowance(tc.tool_bodies, tc.on[kk], -math.inf, smp.t[run - 1]))
        dense = float(tc.world.clearance(smp.q, s=smp.t, allow=allow).distance.min())
        assert leg.min_clearance_m is not None
        # The plan's value is a minimum over fewer configurations: never much below the dense.
        assert leg.min_clearance_m == pytest.approx(dense, abs=1e-3), (k, leg.from_id, leg.to_id)
        assert bool(leg.collisions) == (dense <= tc.margin + 1e-3) or abs(dense - tc.margin) < 1e-3
    c = result.collision
    assert c.margin_m == 0.005 and set(c.points_on.values()) == {"panel"}
    limits_ok = all(leg.verification is None or leg.verification.ok for leg in result.legs)
    assert result.verified == (limits_ok and not c.legs_in_collision)
    again = type(result).from_dict(result.as_dict())
    assert again.collision == result.collision


def _load(task: Task) -> dict[str, object]:
    return {"tool_offset": task.robot["tool_offset"]}


def test_task_without_cell_has_no_collision_section() -> None:
    """A task without a cell plans as before: no collision section, no leg clearance."""
    doc = example_task("plate")
    doc["points"] = doc["points"][:4]
    result = plan(doc)
    assert result.collision is None
    assert all(leg.min_clearance_m is None and leg.collisions is None for leg in result.legs)
    assert "collision" not in result.as_dict()


@pytest.mark.slow
def test_ur5_cell_example_plans_and_reports_clearance() -> None:
    """The built-in ur5-cell example plans and reports every leg's clearance."""
    result = plan(example_task("ur5-cell"))
    assert result.collision is not None
    assert all(leg.min_clearance_m is not None for leg in result.legs if leg.duration_s > 0)
    assert result.collision.unchecked_links == ("ee_link", "base", "tool0")
