"""Forward kinematics of the tool frame: the tool's position, rotation and approach axis.

The planner's tool-frame forward kinematics, in one place. The three functions are thin wrappers
of one evaluation, pinocchio's through :class:`~planner.kinematics.chain.Kinematics` (the one the
IK solvers check their solutions with), and differ only in what they take and return:

* :func:`tool_pose`: position and approach axis of (m, n_dof) configurations; the plan (approach
  axes of the candidates), the set-point export and the service's trajectories use it;
* :func:`forward_position`: the tool position of one (n_dof,) or many (m, n_dof) configurations
  (the plan, the plots, the position IK's callers);
* :func:`forward_pose`: the tool rotation and position of one configuration (the pose IK's
  callers).

Units: m, base frame; rotations are (3, 3) matrices, the approach axis a unit vector.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError, PlannerError
from planner.kinematics.chain import Kinematics
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = ["ToolPose", "forward_pose", "forward_position", "tool_pose"]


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
    kin = Kinematics(robot)
    axis = np.asarray(approach_axis, dtype=np.float64)
    pos = np.empty((arr.shape[0], 3))
    app = np.empty((arr.shape[0], 3))
    for i in range(arr.shape[0]):
        rot, pos[i] = kin.frame(arr[i])
        app[i] = rot @ axis
    return ToolPose(position_m=pos, approach=app)


def forward_position(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    """Tool position for one or many configurations.

    Parameters
    ----------
    robot
        The robot; the tool point is the origin of ``robot.tool_frame``.
    q
        (n_dof,) or (m, n_dof) joint coordinates, rad or m.

    Returns
    -------
    (3,) or (m, 3) tool positions in the base frame, m.

    Raises
    ------
    IKError
        ``q`` has the wrong shape or a non-finite value (field ``"q"``).
    """
    arr = np.asarray(q, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != robot.dof:
        raise IKError(
            f"q: expected shape ({robot.dof},) or (m, {robot.dof}), got {arr.shape}", field="q"
        )
    if not np.all(np.isfinite(arr)):
        raise IKError("q contains a non-finite value", field="q", value=arr.tolist())
    kin = Kinematics(robot)
    if arr.ndim == 1:
        return kin.position(arr)
    out = np.empty((arr.shape[0], 3))
    for i, row in enumerate(arr):
        out[i] = kin.position(row)
    return out


def forward_pose(robot: Robot, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Tool rotation and position of one configuration.

    Parameters
    ----------
    robot
        The robot; the tool is ``robot.tool_frame``.
    q
        (n_dof,) joint coordinates, rad or m.

    Returns
    -------
    tuple[FloatArray, FloatArray]
        The (3, 3) rotation of the tool frame and the (3,) position of its origin, base frame, m.

    Raises
    ------
    IKError
        ``q`` has the wrong length or a non-finite value (field ``"q"``).
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (robot.dof,) or not np.all(np.isfinite(arr)):
        raise IKError(f"q: expected {robot.dof} finite joint values", field="q")
    return Kinematics(robot).frame(arr)
