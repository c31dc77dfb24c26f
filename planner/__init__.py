"""cycletime's planner: minimum-time rest-to-rest transfers for drilling and spot-welding robots.

The pure library behind the service: robot models (URDF via pinocchio), cubic Hermite transfer
paths, TOPP-RA timing (toppra) verified against the limits, and optimized transfers. It never
imports the service (``app``), FastAPI or pydantic. Importing it loads neither pinocchio nor
toppra; they are loaded on first use.

Units are SI throughout: rad, rad/s, rad/s², N·m, s (m, m/s, N for prismatic joints).
"""

from __future__ import annotations

import logging

from planner.exceptions import (
    IKError as IKError,
)
from planner.exceptions import (
    PathError as PathError,
)
from planner.exceptions import (
    PlannerError as PlannerError,
)
from planner.exceptions import (
    PlannerWarning as PlannerWarning,
)
from planner.exceptions import (
    RobotModelError as RobotModelError,
)
from planner.exceptions import (
    SequencingError as SequencingError,
)
from planner.exceptions import (
    TaskError as TaskError,
)
from planner.exceptions import (
    TimingError as TimingError,
)
from planner.exceptions import (
    TransferError as TransferError,
)
from planner.exceptions import (
    UrdfParseError as UrdfParseError,
)
from planner.path import HermitePath as HermitePath
from planner.path import PathLike as PathLike
from planner.robot import BUILTIN_ROBOTS as BUILTIN_ROBOTS
from planner.robot import Robot as Robot
from planner.robot import load_builtin_robot as load_builtin_robot
from planner.robot import load_robot as load_robot
from planner.timing import PathTimer as PathTimer
from planner.timing import TimingParams as TimingParams
from planner.timing import TimingResult as TimingResult
from planner.timing import TimingStatus as TimingStatus
from planner.timing import Trajectory as Trajectory
from planner.timing import TrajectorySamples as TrajectorySamples
from planner.timing import Verification as Verification
from planner.timing import sample_with_torques as sample_with_torques
from planner.timing import time_path as time_path
from planner.timing import verify_trajectory as verify_trajectory
from planner.transfer import TransferParams as TransferParams
from planner.transfer import TransferResult as TransferResult
from planner.transfer import TransferStatus as TransferStatus
from planner.transfer import optimize_transfer as optimize_transfer

__all__ = [
    "BUILTIN_ROBOTS",
    "HermitePath",
    "IKError",
    "PathError",
    "PathLike",
    "PathTimer",
    "PlannerError",
    "PlannerWarning",
    "Robot",
    "RobotModelError",
    "SequencingError",
    "TaskError",
    "TimingError",
    "TimingParams",
    "TimingResult",
    "TimingStatus",
    "Trajectory",
    "TrajectorySamples",
    "TransferError",
    "TransferParams",
    "TransferResult",
    "TransferStatus",
    "UrdfParseError",
    "Verification",
    "load_builtin_robot",
    "load_robot",
    "optimize_transfer",
    "sample_with_torques",
    "time_path",
    "verify_trajectory",
]

logging.getLogger("planner").addHandler(logging.NullHandler())
