"""cycletime's planner: minimum-time rest-to-rest transfers for drilling and spot-welding robots.

The pure library behind the service. It never imports the service (``app``), FastAPI or
pydantic. Importing it loads neither pinocchio nor toppra; they are loaded on first use. Every
public name is re-exported here: callers (the service included) import from ``planner``.

The package, from the bottom up (a layer imports only the layers below it; a test enforces it):

* foundation: :mod:`planner.exceptions`, :mod:`planner.params`, :mod:`planner.types`,
  :mod:`planner.document`, :mod:`planner.chunks`;
* :mod:`planner.kinematics`: the robot model (URDF, pinocchio), tool forward kinematics,
  position and pose IK;
* :mod:`planner.timing`: Hermite paths, TOPP-RA timing and its compiled kernels, transfers;
* :mod:`planner.matrix`: the T_ij fill over any executor, the lazy matrix;
* :mod:`planner.sequencing`: the genetic algorithm, the GTSP over candidates, Held-Karp, stop
  criteria;
* the pipeline: :mod:`planner.task` (the task document) → :mod:`planner.candidates` (IK per
  point) → :mod:`planner.plan` (the stages) → :mod:`planner.result` (the typed result), with
  :mod:`planner.legs` (legs and their trajectories) and :mod:`planner.examples`;
* :mod:`planner.outputs`: controller programs (URScript, CSV) and pictures.

Units are SI throughout: rad, rad/s, rad/s², N·m, s (m, m/s, N for prismatic joints).
"""

from __future__ import annotations

import logging

from planner.cell.meshes import MAX_MESH_BYTES as MAX_MESH_BYTES
from planner.cell.meshes import MAX_TRIANGLES as MAX_MESH_TRIANGLES
from planner.cell.meshes import MESH_FORMATS as MESH_FORMATS
from planner.cell.meshes import Mesh as Mesh
from planner.cell.meshes import mesh_from_bytes as mesh_from_bytes
from planner.cell.meshes import sniff_mesh_format as sniff_mesh_format
from planner.cell.robot_geometry import robot_geometry as robot_geometry
from planner.cell.shapes import CellObject as CellObject
from planner.cell.shapes import cell_from_dict as cell_from_dict
from planner.check import SUBMIT_IK_BUDGET_S as SUBMIT_IK_BUDGET_S
from planner.check import TaskCheck as TaskCheck
from planner.check import check_task as check_task
from planner.document import Document as Document
from planner.document import DocumentField as DocumentField
from planner.document import document_fields as document_fields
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
from planner.exceptions import json_safe as json_safe
from planner.kinematics.choice import IKChoice as IKChoice
from planner.kinematics.choice import solve_points as solve_points
from planner.kinematics.ik import IKParams as IKParams
from planner.kinematics.ik import IKResult as IKResult
from planner.kinematics.ik import IKSolution as IKSolution
from planner.kinematics.ik import solve_position_ik as solve_position_ik
from planner.kinematics.inspection import JointInspection as JointInspection
from planner.kinematics.inspection import RobotInspection as RobotInspection
from planner.kinematics.inspection import inspect_robot as inspect_robot
from planner.kinematics.robot import BUILTIN_ROBOTS as BUILTIN_ROBOTS
from planner.kinematics.robot import Robot as Robot
from planner.kinematics.robot import load_builtin_robot as load_builtin_robot
from planner.kinematics.robot import load_robot as load_robot
from planner.kinematics.tool import ToolPose as ToolPose
from planner.kinematics.tool import forward_position as forward_position
from planner.kinematics.tool import tool_pose as tool_pose
from planner.legs import leg_trajectory as leg_trajectory
from planner.legs import retime_leg as retime_leg
from planner.matrix.executors import SerialExecutor as SerialExecutor
from planner.matrix.executors import default_workers as default_workers
from planner.matrix.executors import make_executor as make_executor
from planner.matrix.executors import process_pool as process_pool
from planner.matrix.fill import PairOutcome as PairOutcome
from planner.matrix.fill import PairStatus as PairStatus
from planner.matrix.fill import PairStore as PairStore
from planner.matrix.fill import TransferMatrix as TransferMatrix
from planner.matrix.fill import compute_pair as compute_pair
from planner.matrix.fill import fill_transfer_matrix as fill_transfer_matrix
from planner.matrix.fill import pair_key as pair_key
from planner.nodes import Nodes as Nodes
from planner.options import IKOptions as IKOptions
from planner.options import OutputOptions as OutputOptions
from planner.options import PlanOptions as PlanOptions
from planner.options import SequencerOptions as SequencerOptions
from planner.options import ToolOptions as ToolOptions
from planner.outputs.export import CB3_PERIOD_S as CB3_PERIOD_S
from planner.outputs.export import E_SERIES_PERIOD_S as E_SERIES_PERIOD_S
from planner.outputs.export import TOOL_POSE_COLUMNS as TOOL_POSE_COLUMNS
from planner.outputs.export import CycleSetpoints as CycleSetpoints
from planner.outputs.export import ExportParams as ExportParams
from planner.outputs.export import cycle_setpoints as cycle_setpoints
from planner.outputs.export import samples_csv as samples_csv
from planner.outputs.plot import plot_plan as plot_plan
from planner.outputs.plot import save_plan_plot as save_plan_plot
from planner.outputs.view import view_plan as view_plan
from planner.params import unknown_key_error as unknown_key_error
from planner.plan import PlanCallbacks as PlanCallbacks
from planner.plan import plan as plan
from planner.progress import STAGES as STAGES
from planner.progress import PlanProgress as PlanProgress
from planner.result import BaselineLeg as BaselineLeg
from planner.result import Baselines as Baselines
from planner.result import ConventionalBaseline as ConventionalBaseline
from planner.result import CycleStep as CycleStep
from planner.result import Leg as Leg
from planner.result import LegUsage as LegUsage
from planner.result import MatrixStats as MatrixStats
from planner.result import OrderBaseline as OrderBaseline
from planner.result import PairFailure as PairFailure
from planner.result import PlanResult as PlanResult
from planner.result import PointIK as PointIK
from planner.result import PointResult as PointResult
from planner.result import RobotInfo as RobotInfo
from planner.result import SampledTrajectory as SampledTrajectory
from planner.result import SequencerInfo as SequencerInfo
from planner.result import StartInfo as StartInfo
from planner.sequencing.constraints import OrderConstraints as OrderConstraints
from planner.sequencing.exact import held_karp as held_karp
from planner.sequencing.sequencer import GAParams as GAParams
from planner.sequencing.sequencer import SequencerCallbacks as SequencerCallbacks
from planner.sequencing.sequencer import SequenceResult as SequenceResult
from planner.sequencing.sequencer import solve_sequence as solve_sequence
from planner.sequencing.sequencer import tour_cost as tour_cost
from planner.sequencing.stop import FirstOf as FirstOf
from planner.sequencing.stop import MaxIterations as MaxIterations
from planner.sequencing.stop import MaxRuntime as MaxRuntime
from planner.sequencing.stop import NoImprovement as NoImprovement
from planner.sequencing.stop import StopCriterion as StopCriterion
from planner.task import START_ID as START_ID
from planner.task import Task as Task
from planner.task import TaskPoint as TaskPoint
from planner.task import robot_from_spec as robot_from_spec
from planner.timing.path import HermitePath as HermitePath
from planner.timing.path import PathLike as PathLike
from planner.timing.timer import PathTimer as PathTimer
from planner.timing.timer import TimingParams as TimingParams
from planner.timing.timer import TimingResult as TimingResult
from planner.timing.timer import TimingStatus as TimingStatus
from planner.timing.timer import Trajectory as Trajectory
from planner.timing.timer import TrajectorySamples as TrajectorySamples
from planner.timing.timer import Verification as Verification
from planner.timing.timer import sample_with_torques as sample_with_torques
from planner.timing.timer import time_path as time_path
from planner.timing.timer import verify_trajectory as verify_trajectory
from planner.timing.transfer import TransferParams as TransferParams
from planner.timing.transfer import TransferResult as TransferResult
from planner.timing.transfer import TransferStatus as TransferStatus
from planner.timing.transfer import optimize_transfer as optimize_transfer

__all__ = [
    "BUILTIN_ROBOTS",
    "CB3_PERIOD_S",
    "EXAMPLES",
    "E_SERIES_PERIOD_S",
    "MAX_MESH_BYTES",
    "MAX_MESH_TRIANGLES",
    "MESH_FORMATS",
    "STAGES",
    "START_ID",
    "SUBMIT_IK_BUDGET_S",
    "TOOL_POSE_COLUMNS",
    "BaselineLeg",
    "Baselines",
    "CellObject",
    "ConventionalBaseline",
    "CycleSetpoints",
    "CycleStep",
    "Document",
    "DocumentField",
    "ExportParams",
    "FirstOf",
    "GAParams",
    "HermitePath",
    "IKChoice",
    "IKError",
    "IKOptions",
    "IKParams",
    "IKResult",
    "IKSolution",
    "JointInspection",
    "Leg",
    "LegUsage",
    "MatrixStats",
    "MaxIterations",
    "MaxRuntime",
    "Mesh",
    "NoImprovement",
    "Nodes",
    "OrderBaseline",
    "OrderConstraints",
    "OutputOptions",
    "PairFailure",
    "PairOutcome",
    "PairStatus",
    "PairStore",
    "PathError",
    "PathLike",
    "PathTimer",
    "PlanCallbacks",
    "PlanOptions",
    "PlanProgress",
    "PlanResult",
    "PlannerError",
    "PlannerWarning",
    "PointIK",
    "PointResult",
    "Robot",
    "RobotInfo",
    "RobotInspection",
    "RobotModelError",
    "SampledTrajectory",
    "SequenceResult",
    "SequencerCallbacks",
    "SequencerInfo",
    "SequencerOptions",
    "SequencingError",
    "SerialExecutor",
    "StartInfo",
    "StopCriterion",
    "Task",
    "TaskCheck",
    "TaskError",
    "TaskPoint",
    "TimingError",
    "TimingParams",
    "TimingResult",
    "TimingStatus",
    "ToolOptions",
    "ToolPose",
    "Trajectory",
    "TrajectorySamples",
    "TransferError",
    "TransferMatrix",
    "TransferParams",
    "TransferResult",
    "TransferStatus",
    "UrdfParseError",
    "Verification",
    "cell_from_dict",
    "check_task",
    "compute_pair",
    "cycle_setpoints",
    "default_workers",
    "document_fields",
    "example_task",
    "fill_transfer_matrix",
    "forward_position",
    "held_karp",
    "inspect_robot",
    "json_safe",
    "leg_trajectory",
    "load_builtin_robot",
    "load_robot",
    "make_executor",
    "mesh_from_bytes",
    "optimize_transfer",
    "pair_key",
    "plan",
    "plot_plan",
    "process_pool",
    "retime_leg",
    "robot_from_spec",
    "robot_geometry",
    "sample_with_torques",
    "samples_csv",
    "save_plan_plot",
    "sniff_mesh_format",
    "solve_points",
    "solve_position_ik",
    "solve_sequence",
    "time_path",
    "tool_pose",
    "tour_cost",
    "unknown_key_error",
    "verify_trajectory",
    "view_plan",
]

logging.getLogger("planner").addHandler(logging.NullHandler())
