"""Shared fixtures of the output tests: example-robot-data's UR5 and a small plan on it."""

from __future__ import annotations

from typing import Any

import pytest

import planner
from planner import PlanResult, Robot
from tests.helpers import vendor_urdf

UR5_ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_WRIST = {"wrist_1_joint": -1.2, "wrist_2_joint": 0.7, "wrist_3_joint": 0.3}
UR5_CHEAP = {"transfer": {"max_evaluations": 30}, "sequencer": {"seed": 1}}


@pytest.fixture(scope="module")
def ur5_spec() -> dict[str, Any]:
    """The UR5 of example-robot-data (visual DAE meshes), planned on its arm joints with the
    wrist locked."""
    return {
        "urdf": vendor_urdf("ur_description/urdf/ur5_robot.urdf").read_text(),
        "active_joints": UR5_ARM,
        "locked_joints": UR5_WRIST,
    }


@pytest.fixture(scope="module")
def ur5(ur5_spec: dict[str, Any]) -> Robot:
    return planner.robot_from_spec(ur5_spec)


@pytest.fixture(scope="module")
def ur5_plan(ur5_spec: dict[str, Any]) -> PlanResult:
    """Three joint-space points, a closed tour with a 0.25 s dwell at each."""
    return planner.plan(
        {
            "name": "ur5 three points",
            "robot": ur5_spec,
            "points": [
                {"id": f"p{k}", "q": [-1.2 + 0.4 * k, -1.6 + 0.3 * k, 1.0 - 0.2 * k]}
                for k in range(3)
            ],
            "return_to_start": True,
            "dwell_s": 0.25,
            "options": UR5_CHEAP,
        }
    )
