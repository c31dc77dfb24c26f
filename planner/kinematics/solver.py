"""What the two IK solvers share: their Levenberg-Marquardt constants, seed checks, messages.

Both :mod:`planner.kinematics.ik` (position) and :mod:`planner.kinematics.pose_ik` (pose) run
damped least squares with Sugihara's error-scaled damping ``λ = μ‖e‖² + damping``: ``μ`` grows by
:data:`MU_GROW` on a rejected step (up to :data:`MU_MAX`) and shrinks on an accepted one, and a run
stalls after a number of steps that did not reduce ``‖e‖`` by more than a factor
:data:`STALL_RATIO`. The two solvers tune the shrinking and the patience differently; each
solver's values are declared here once, named for their solver, so that neither keeps a copy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "MU_GROW",
    "MU_MAX",
    "POSE_MU_MIN",
    "POSE_MU_SHRINK",
    "POSE_STALL_PATIENCE",
    "POSITION_MU_MIN",
    "POSITION_MU_SHRINK",
    "POSITION_STALL_PATIENCE",
    "STALL_RATIO",
    "check_seeds",
    "format_length",
]

STALL_RATIO = 1.0 - 1e-6
"""An accepted step that keeps more than this fraction of ``‖e‖`` counts towards a stall."""

MU_GROW = 4.0
"""Factor of ``μ`` on a rejected step (both solvers)."""

MU_MAX = 1e8
"""Largest ``μ`` (both solvers)."""

POSITION_STALL_PATIENCE = 4
"""Position IK: a run ends after this many stalled or rejected steps in a row."""

POSITION_MU_MIN = 1.0
"""Position IK: smallest ``μ`` (also its start)."""

POSITION_MU_SHRINK = 0.25
"""Position IK: factor of ``μ`` on an accepted step."""

POSE_STALL_PATIENCE = 8
"""Pose IK: a run ends after this many stalled or rejected steps in a row."""

POSE_MU_MIN = 1e-3
"""Pose IK: smallest ``μ`` (a run starts at 1, a polishing run at this)."""

POSE_MU_SHRINK = 0.1
"""Pose IK: factor of ``μ`` on an accepted step."""


def check_seeds(robot: Robot, seeds: npt.ArrayLike | None) -> FloatArray:
    """The caller's preferred start configurations as a (k, n_dof) array.

    Parameters
    ----------
    robot
        The robot.
    seeds
        None, one (n_dof,) configuration or (k, n_dof) of them, rad or m.

    Returns
    -------
    FloatArray
        (k, n_dof) the seeds, (0, n_dof) for None.

    Raises
    ------
    IKError
        A wrong shape or a non-finite value (``field`` ``"seeds"``).
    """
    if seeds is None:
        return np.empty((0, robot.dof))
    arr = np.asarray(seeds, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != robot.dof or not np.all(np.isfinite(arr)):
        raise IKError(
            f"seeds must be (k, {robot.dof}) finite joint values, got shape {arr.shape}",
            field="seeds",
        )
    return arr


def format_length(x_m: float) -> str:
    """A distance for a message: in mm below 1 m (``"12.345 mm"``), else in m (``"1.2345 m"``).

    Parameters
    ----------
    x_m
        The distance, m.
    """
    return f"{x_m * 1e3:.3f} mm" if x_m < 1.0 else f"{x_m:.4f} m"
