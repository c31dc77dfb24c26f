"""Forward kinematics of the tool frame: the tool's position and approach axis.

:func:`tool_pose` is the one tool-frame forward kinematics of the planner, for any (m, n_dof)
array of configurations: the plan (approach axes of the candidates), the set-point export and the
service's trajectories use it. Units: m; the approach axis is a unit vector in the base frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError
from planner.kinematics.robot import frame_id
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = ["ToolPose", "tool_pose"]


@dataclass(frozen=True, slots=True)
class ToolPose:
    """Tool poses of m configurations (:func:`tool_pose`).

    Attributes
    ----------
    position_m
        (m, 3) origin of the tool frame in the base frame, m.
    approach
        (m, 3) the approach axis in the base frame (unit vectors): the tool frame's z axis by
        default, by the usual TCP convention (the direction the tool points).
    """

    position_m: FloatArray
    approach: FloatArray


def tool_pose(
    robot: Robot, q: Any, *, approach_axis: Sequence[float] = (0.0, 0.0, 1.0)
) -> ToolPose:
    """Forward kinematics of the tool frame: position and approach axis per configuration.

    Parameters
    ----------
    robot
        The robot; the tool is ``robot.tool_frame``.
    q
        (m, n_dof) or (n_dof,) joint coordinates of the active joints, rad or m.
    approach_axis
        (3,) the approach axis in the tool frame (default its z axis).

    Returns
    -------
    ToolPose
        (m, 3) arrays (m = 1 for a single configuration).

    Raises
    ------
    PlannerError
        ``q`` has the wrong shape or a non-finite value (``field`` ``"q"``).
    """
    import pinocchio as pin

    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != robot.dof:
        raise PlannerError(
            f"q: expected shape (m, {robot.dof}) for the joints {list(robot.joint_names)}, "
            f"got {np.shape(q)}",
            field="q",
        )
    if not np.all(np.isfinite(arr)):
        raise PlannerError("q contains a non-finite value", field="q")
    model = robot.model
    data = model.createData()
    fid = frame_id(model, robot.tool_frame)
    qp = robot.to_pinocchio_q(arr)
    axis = np.asarray(approach_axis, dtype=np.float64)
    pos = np.empty((arr.shape[0], 3))
    app = np.empty((arr.shape[0], 3))
    for i in range(arr.shape[0]):
        pin.forwardKinematics(model, data, qp[i])
        frame = pin.updateFramePlacement(model, data, fid)
        pos[i] = frame.translation
        app[i] = frame.rotation @ axis
    return ToolPose(position_m=pos, approach=app)
