"""cycletime's planner: minimum-time rest-to-rest transfers for drilling and spot-welding robots.

The pure library behind the service: robot models (URDF via pinocchio), cubic Hermite transfer
paths, TOPP-RA timing (toppra) verified against the limits, and optimized transfers. It never
imports the service (``app``), FastAPI or pydantic. Importing it loads neither pinocchio nor
toppra; they are loaded on first use.

Units are SI throughout: rad, rad/s, rad/s², N·m, s (m, m/s, N for prismatic joints).
"""

from __future__ import annotations

import logging

from planner.exact import held_karp as held_karp
from planner.examples import EXAMPLES as EXAMPLES
from planner.examples import example_task as example_task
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
from planner.executors import SerialExecutor as SerialExecutor
from planner.executors import default_workers as default_workers
from planner.executors import make_executor as make_executor
from planner.ik import IKChoice as IKChoice
from planner.ik import IKParams as IKParams
from planner.ik import IKResult as IKResult
from planner.ik import IKSolution as IKSolution
from planner.ik import forward_position as forward_position
from planner.ik import solve_points as solve_points
from planner.ik import solve_position_ik as solve_position_ik
from planner.matrix import PairOutcome as PairOutcome
from planner.matrix import PairStatus as PairStatus
from planner.matrix import PairStore as PairStore
from planner.matrix import TransferMatrix as TransferMatrix
from planner.matrix import compute_pair as compute_pair
from planner.matrix import fill_transfer_matrix as fill_transfer_matrix
from planner.matrix import pair_key as pair_key
from planner.path import HermitePath as HermitePath
from planner.path import PathLike as PathLike
from planner.plot import plot_plan as plot_plan
from planner.plot import save_plan_plot as save_plan_plot
from planner.robot import BUILTIN_ROBOTS as BUILTIN_ROBOTS
from planner.robot import Robot as Robot
from planner.robot import load_builtin_robot as load_builtin_robot
from planner.robot import load_robot as load_robot
from planner.sequencer import GAParams as GAParams
from planner.sequencer import SequencerCallbacks as SequencerCallbacks
from planner.sequencer import SequenceResult as SequenceResult
from planner.sequencer import solve_sequence as solve_sequence
from planner.sequencer import tour_cost as tour_cost
from planner.stop import FirstOf as FirstOf
from planner.stop import MaxIterations as MaxIterations
from planner.stop import MaxRuntime as MaxRuntime
from planner.stop import NoImprovement as NoImprovement
from planner.stop import StopCriterion as StopCriterion
from planner.task import START_ID as START_ID
from planner.task import PlanOptions as PlanOptions
from planner.task import PlanResult as PlanResult
from planner.task import Task as Task
from planner.task import TaskPoint as TaskPoint
from planner.task import leg_trajectory as leg_trajectory
from planner.task import plan as plan
from planner.task import robot_from_spec as robot_from_spec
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
    "EXAMPLES",
    "START_ID",
    "FirstOf",
    "GAParams",
    "HermitePath",
    "IKChoice",
    "IKError",
    "IKParams",
    "IKResult",
    "IKSolution",
    "MaxIterations",
    "MaxRuntime",
    "NoImprovement",
    "PairOutcome",
    "PairStatus",
    "PairStore",
    "PathError",
    "PathLike",
    "PathTimer",
    "PlanOptions",
    "PlanResult",
    "PlannerError",
    "PlannerWarning",
    "Robot",
    "RobotModelError",
    "SequenceResult",
    "SequencerCallbacks",
    "SequencingError",
    "SerialExecutor",
    "StopCriterion",
    "Task",
    "TaskError",
    "TaskPoint",
    "TimingError",
    "TimingParams",
    "TimingResult",
    "TimingStatus",
    "Trajectory",
    "TrajectorySamples",
    "TransferError",
    "TransferMatrix",
    "TransferParams",
    "TransferResult",
    "TransferStatus",
    "UrdfParseError",
    "Verification",
    "compute_pair",
    "default_workers",
    "example_task",
    "fill_transfer_matrix",
    "forward_position",
    "held_karp",
    "leg_trajectory",
    "load_builtin_robot",
    "load_robot",
    "make_executor",
    "optimize_transfer",
    "pair_key",
    "plan",
    "plot_plan",
    "robot_from_spec",
    "sample_with_torques",
    "save_plan_plot",
    "solve_points",
    "solve_position_ik",
    "solve_sequence",
    "time_path",
    "tour_cost",
    "verify_trajectory",
]

logging.getLogger("planner").addHandler(logging.NullHandler())
