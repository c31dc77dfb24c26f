"""Tests of planner.kinematics.tool: the one tool-frame forward kinematics and its wrappers."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from planner import IKError, PlannerError, Robot, load_robot
from planner.kinematics.chain import Chain, Kinematics
from planner.kinematics.tool import forward_pose, forward_position, tool_pose


def _arm3_continuous_waist() -> Robot:
    text = resources.files("planner").joinpath("robots/arm3.urdf").read_text("utf-8")
    text = text.replace('name="waist" type="revolute"', 'name="waist" type="continuous"')
    return load_robot(text)


@pytest.mark.parametrize("which", ["arm3", "arm3-continuous"])
def test_the_three_wrappers_give_the_same_numbers(arm3: Robot, which: str) -> None:
    """tool_pose, forward_position and forward_pose are one evaluation: equal to the last bit,
    batched and one at a time, continuous joints included."""
    robot = arm3 if which == "arm3" else _arm3_continuous_waist()
    rng = np.random.default_rng(4)
    lo, hi = np.maximum(robot.q_lower, -3.0), np.minimum(robot.q_upper, 3.0)
    q = lo + rng.random((20, robot.dof)) * (hi - lo)
    pose = tool_pose(robot, q, approach_axis=(1.0, 0.0, 0.0))
    assert_array_equal(forward_position(robot, q), pose.position_m)
    for i in range(len(q)):
        R, p = forward_pose(robot, q[i])
        assert_array_equal(p, pose.position_m[i])
        assert_array_equal(forward_position(robot, q[i]), p)
        assert_array_equal(R[:, 0], pose.approach[i])


def test_batched_chain_matches_the_tool_kinematics(arm3: Robot) -> None:
    """The numpy chain reproduces the pinocchio evaluation to 1e-12 (rotation and position)."""
    rng = np.random.default_rng(5)
    q = arm3.q_lower + rng.random((10, 3)) * (arm3.q_upper - arm3.q_lower)
    kin = Kinematics(arm3)
    R, p, _, _ = Chain(arm3, kin).frames(q)
    for i in range(len(q)):
        Ri, pi = forward_pose(arm3, q[i])
        np.testing.assert_allclose(R[i], Ri, rtol=0, atol=1e-12)
        np.testing.assert_allclose(p[i], pi, rtol=0, atol=1e-12)


def test_bad_input_names_q(arm3: Robot) -> None:
    """Each wrapper rejects a malformed q with its error, field q."""
    for call in (
        lambda: tool_pose(arm3, np.zeros((2, 4))),
        lambda: forward_position(arm3, np.zeros(2)),
        lambda: forward_pose(arm3, np.array([0.0, np.nan, 0.0])),
    ):
        with pytest.raises(PlannerError) as err:
            call()
        assert err.value.field == "q"
    with pytest.raises(IKError):
        forward_pose(arm3, np.zeros((1, 3)))
