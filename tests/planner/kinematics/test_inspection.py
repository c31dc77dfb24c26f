"""Tests of planner.inspect_robot: joints, frames, tool chain, active set and mass of a URDF."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from planner import RobotModelError, inspect_robot, load_robot
from planner.kinematics.robot import Robot
from tests.helpers import vendor_urdf

PANDA = "panda_description/urdf/panda.urdf"
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]

ONE_ARM = """<robot name="bare">
  <link name="base"/>
  <link name="l1"><inertial><mass value="2.5"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="tip"><inertial><mass value="0.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="nan"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l1"/><child link="tip"/>
    <origin xyz="0.4 0 0"/></joint>
</robot>"""
"""A one-joint arm whose velocity limit is NaN and effort missing: it needs overrides to load."""


def test_arm3_joints_limits_frames_and_mass(arm3: Robot) -> None:
    """arm3: every joint in tree order with the URDF's limits, all on the chain to the default
    tool frame (the one load_robot chooses), the frames, the default active set, 155 kg."""
    info = inspect_robot(arm3.urdf)
    assert info.name == "arm3" and info.root_link == "base_link"
    assert [j.name for j in info.joints] == ["waist", "shoulder", "elbow", "wrist_fixed"]
    root = ET.fromstring(arm3.urdf)
    for j in info.joints:
        el = root.find(f"joint[@name='{j.name}']")
        assert el is not None and j.type == el.attrib["type"]
        lim = el.find("limit")
        for key in ("lower", "upper", "effort", "velocity"):
            expected = None if lim is None else float(lim.attrib[key])
            assert getattr(j, key) == expected, (j.name, key)
        assert j.on_tool_chain
        assert j.active == j.movable == (j.type == "revolute")
    assert info.tool_frame == arm3.tool_frame == "tool0"
    assert info.tool_chain == ("waist", "shoulder", "elbow", "wrist_fixed")
    assert info.default_active_joints == info.active_joints == arm3.joint_names
    assert set(info.frames) == {
        "base_link", "waist", "turret", "shoulder", "upper_arm", "elbow", "forearm",
        "wrist_fixed", "tool0",
    }  # fmt: skip
    assert info.total_mass_kg == pytest.approx(60 + 45 + 22 + 16 + 12)
    assert info.active_off_chain == ()


def test_tool_frame_and_active_set_mark_the_chain(arm3: Robot) -> None:
    """A tool frame on the forearm leaves the fixed wrist joint off the chain; a joint's name
    as the tool frame ends the chain at that joint; a given active set is checked, put in
    model order and marked, and the default one is still reported."""
    info = inspect_robot(arm3.urdf, tool_frame="forearm", active_joints=["elbow", "waist"])
    chain = {j.name: j.on_tool_chain for j in info.joints}
    assert chain == {"waist": True, "shoulder": True, "elbow": True, "wrist_fixed": False}
    assert info.active_joints == ("waist", "elbow")
    assert {j.name for j in info.joints if j.active} == {"waist", "elbow"}
    assert info.default_active_joints == ("waist", "shoulder", "elbow")
    at_joint = inspect_robot(arm3.urdf, tool_frame="shoulder")
    assert at_joint.tool_chain == ("waist", "shoulder")
    assert at_joint.default_active_joints == ("waist", "shoulder")  # the chain, as load_robot
    assert at_joint.active_off_chain == ()
    given = inspect_robot(arm3.urdf, tool_frame="shoulder", active_joints=["waist", "elbow"])
    assert given.active_off_chain == ("elbow",)


def test_panda_mimic_finger_and_joints_off_the_chain() -> None:
    """Panda: the default tool frame is load_robot's (the hand, where the trunk branches into
    the fingers); the default active set is the arm, the chain to it: the fingers (one a mimic)
    are off the chain and locked; an active set with a finger has one joint off the chain."""
    path = vendor_urdf(PANDA)
    info = inspect_robot(path)
    assert info.tool_frame == load_robot(path).tool_frame
    joints = {j.name: j for j in info.joints}
    assert joints["panda_finger_joint2"].mimic and not joints["panda_finger_joint2"].active
    assert info.default_active_joints == tuple(PANDA_ARM)
    assert info.default_active_joints == load_robot(path).joint_names
    assert not joints["panda_finger_joint1"].on_tool_chain
    assert all(joints[n].on_tool_chain for n in PANDA_ARM)
    assert info.active_off_chain == ()
    with_finger = inspect_robot(path, active_joints=[*PANDA_ARM, "panda_finger_joint1"])
    assert with_finger.active_off_chain == ("panda_finger_joint1",)


def test_a_urdf_that_needs_overrides_is_inspected_as_it_is(tmp_path: Path) -> None:
    """load_robot refuses a URDF with a missing effort and a NaN velocity limit; inspection
    reports them (None, and 'nan' by name in the JSON-ready dict) from text or a file."""
    with pytest.raises(RobotModelError, match="effort limit is missing"):
        load_robot(ONE_ARM)
    (tmp_path / "bare.urdf").write_text(ONE_ARM)
    info = inspect_robot(tmp_path / "bare.urdf")
    assert info.as_dict() == inspect_robot(ONE_ARM).as_dict()  # (NaN != NaN in the objects)
    j1 = info.joints[0]
    assert j1.effort is None and j1.velocity != j1.velocity  # NaN
    assert info.tool_frame == "tip" and info.tool_chain == ("j1", "tip_joint")
    assert info.total_mass_kg == pytest.approx(3.0)
    doc = json.loads(json.dumps(info.as_dict(), allow_nan=False))
    assert doc["joints"][0] | {"velocity": None} == {
        "name": "j1", "type": "revolute", "parent": "base", "child": "l1", "lower": -1.0,
        "upper": 1.0, "effort": None, "velocity": None, "mimic": False, "movable": True,
        "active": True, "on_tool_chain": True,
    }  # fmt: skip
    assert doc["joints"][0]["velocity"] == "nan"
    assert doc["tool_chain"] == ["j1", "tip_joint"] and doc["active_off_chain"] == []


def test_bad_tool_frame_and_active_joints_list_the_alternatives(arm3: Robot) -> None:
    """A misspelt tool frame lists the frames, a misspelt active joint the movable joints
    (closest first); a fixed joint cannot be active."""
    with pytest.raises(RobotModelError, match="did you mean 'tool0'\\? frames: base_link"):
        inspect_robot(arm3.urdf, tool_frame="tool1")
    with pytest.raises(RobotModelError, match="did you mean 'elbow'\\? movable joints: waist"):
        inspect_robot(arm3.urdf, active_joints=["waist", "elbw"])
    with pytest.raises(RobotModelError, match="'wrist_fixed' is fixed, not movable"):
        inspect_robot(arm3.urdf, active_joints=["wrist_fixed"])
