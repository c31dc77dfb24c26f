"""Response models of the job routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

import planner
from app.jobs.models import JobState
from app.schemas.errors import ErrorDetail

__all__ = [
    "LIST_LIMIT_DEFAULT",
    "LIST_LIMIT_MAX",
    "JobList",
    "JobProgress",
    "JobStatus",
    "LegTrajectory",
]

LIST_LIMIT_DEFAULT = 50
"""Jobs ``GET /v1/jobs`` lists when no ``limit`` is given."""
LIST_LIMIT_MAX = 500
"""The most jobs one ``GET /v1/jobs`` lists."""


class JobProgress(BaseModel):
    """Progress of the job: the share of the whole plan done (weighted by the stages' measured
    and estimated costs; it never goes back, across lazy rounds too), the stage, the time left,
    and the T_ij fill's pairs. A lazy matrix counts the exact pairs done and planned so far over
    its rounds: pairs_total grows by round."""

    fraction: float = Field(description="Share of the plan done, 0 to 1 (1 once succeeded).")
    stage: str | None = Field(
        description=f"The planner stage ({', '.join(planner.STAGES)}), 'done' once succeeded, "
        "'queued' while waiting; null before the run begins."
    )
    eta_s: float | None = Field(description="Estimated time left, s; null until estimated.")
    waiting_for: str | None = Field(
        description="What a queued job waits for (a warm-up of the planning processes, the "
        "jobs ahead of it); null otherwise."
    )
    pairs_done: int
    pairs_total: int


class JobStatus(BaseModel):
    """Where a job is: state, planner stage, fill progress, timestamps, and the error if any."""

    id: str = Field(description="Random job id (32 hex digits).")
    name: str
    state: JobState
    stage: str | None = Field(
        description=f"Planner stage of the current run: {', '.join(planner.STAGES)}; a lazy "
        "matrix shows its round, e.g. 'matrix (round 2)'."
    )
    progress: JobProgress
    n_points: int
    robot: str = Field(description="Robot name.")
    robot_id: str | None = Field(description="The stored robot the task named, if any.")
    attempt: int = Field(description="Runs started so far (a restart resumes with the next).")
    cancel_requested: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime
    error: str | None = Field(description="What went wrong, when failed.")
    error_detail: ErrorDetail | None = Field(
        description="The same, structured: type, message, field, index, joint, value."
    )


class JobList(BaseModel):
    """Jobs, most recent first."""

    jobs: list[JobStatus]


class LegTrajectory(BaseModel):
    """Leg k of the plan, sampled every dt (both ends included): arrays (m,) and (m, n_dof)."""

    job_id: str
    leg: int
    from_: str = Field(alias="from")
    to: str
    duration_s: float
    dt_s: float
    joint_names: list[str]
    t: list[float] = Field(description="Time, s.")
    q: list[list[float]] = Field(description="Joint positions, rad or m.")
    qd: list[list[float]] = Field(description="Velocities, rad/s or m/s.")
    qdd: list[list[float]] = Field(description="Accelerations, rad/s² or m/s².")
    tau: list[list[float]] | None = Field(
        description="Joint torques (inverse dynamics plus friction), N·m or N; null for a "
        "zero-length leg."
    )
    tool_position_m: list[list[float]] | None = Field(
        default=None,
        description="With tool_pose=true: the tool frame's origin per sample, (m, 3), m.",
    )
    tool_approach: list[list[float]] | None = Field(
        default=None,
        description="With tool_pose=true: the tool's approach axis per sample (the plan's "
        "options.tool.approach_axis, by default the tool frame's z axis), (m, 3) unit vectors "
        "in the base frame.",
    )
