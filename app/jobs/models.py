"""Job states and the records the job store returns.

::

    queued ──claim──> running ──> succeeded
      │                 │ │ └───> failed
      │                 │ └─────> cancelled
      │                 └─requeue─> queued     (server restart, crashed job process)
      └─────cancel────────────────> cancelled

``succeeded``, ``failed`` and ``cancelled`` are final.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ClaimedJob",
    "InvalidTransitionError",
    "JobRecord",
    "JobState",
    "MeshRecord",
    "RobotRecord",
]


class InvalidTransitionError(RuntimeError):
    """A job state change that the state machine does not allow."""


class JobState(enum.StrEnum):
    """Where a job is in its life (see the module docstring)."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def is_final(self) -> bool:
        """True for ``succeeded``, ``failed`` and ``cancelled``."""
        return not _TRANSITIONS[self]

    def can_become(self, new: JobState) -> bool:
        """True when a job in this state may move to ``new``."""
        return new in _TRANSITIONS[self]

    def check(self, new: JobState) -> JobState:
        """Return ``new`` if this state may move to it.

        Raises
        ------
        InvalidTransitionError
            The state machine forbids the move.
        """
        if not self.can_become(new):
            raise InvalidTransitionError(f"a {self.value} job cannot become {new.value}")
        return new

    @classmethod
    def sources(cls, new: JobState) -> tuple[JobState, ...]:
        """The states from which a job may move to ``new``."""
        return tuple(s for s in cls if new in _TRANSITIONS[s])


_TRANSITIONS: dict[JobState, frozenset[JobState]] = {
    JobState.QUEUED: frozenset({JobState.RUNNING, JobState.CANCELLED}),
    JobState.RUNNING: frozenset(
        {JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED, JobState.QUEUED}
    ),
    JobState.SUCCEEDED: frozenset(),
    JobState.FAILED: frozenset(),
    JobState.CANCELLED: frozenset(),
}


@dataclass(frozen=True, slots=True)
class JobRecord:
    """One job as stored (without its task document and result).

    Attributes
    ----------
    id
        Random, unguessable id (32 hex digits).
    seq
        Submission order.
    state
        The :class:`JobState`.
    stage
        The planner stage of the current run (``ik``, ``matrix``, ...), ``done`` once it
        succeeded, or ``None``.
    pairs_done, pairs_total
        Progress of the T_ij fill (``pairs_total`` is 0 until the fill starts).
    attempt
        Runs started so far; a run writes only while the job is ``running`` with its attempt.
    cancel_requested
        A cancel was asked for while the job ran.
    error
        Structured error of a failed job (``type``, ``message`` and what is known: ``field``,
        ``index``, ``joint``, ``value``), else ``None``.
    name, n_points, robot_id, robot_name
        What the job plans: the task name, its points, the stored robot it names (if any).
    created_at, started_at, finished_at, updated_at
        Unix times, s (``None`` until they happen).
    pid
        Process id of the current run's job process.
    fraction, eta_s
        The plan's progress (:class:`planner.PlanProgress`): the share of its estimated work
        done (0 to 1, never decreasing within a run) and the time left, s (``None`` until
        known).
    waiting
        What a queued job waits for (the job manager's view), else ``None``.
    """

    id: str
    seq: int
    state: JobState
    stage: str | None
    pairs_done: int
    pairs_total: int
    attempt: int
    cancel_requested: bool
    error: dict[str, Any] | None
    name: str
    n_points: int
    robot_id: str | None
    robot_name: str
    created_at: float
    started_at: float | None
    finished_at: float | None
    updated_at: float
    pid: int | None
    fraction: float = 0.0
    eta_s: float | None = None
    waiting: str | None = None


@dataclass(frozen=True, slots=True)
class ClaimedJob:
    """A job just claimed to run: its id, the attempt number of this run and its task's number
    of points (the run reads the task itself)."""

    id: str
    attempt: int
    n_points: int


@dataclass(frozen=True, slots=True)
class RobotRecord:
    """A stored robot.

    Attributes
    ----------
    id
        Random id (32 hex digits).
    name
        Given name, or the URDF's robot name.
    urdf
        The URDF text.
    options
        Load options: ``active_joints``, ``locked_joints``, ``tool_frame``, ``limits``.
    summary
        What loading it gave: joint names, types and limits, dof, tool frame, fingerprint.
    created_at
        Unix time, s.
    bundle
        The robot's mesh bundle, or ``None``: ``{"id": sha256 of its extracted files,
        "files": [relative paths], "bytes": total size}``; its files are in
        ``Settings.bundles_dir / id``.
    """

    id: str
    name: str
    urdf: str
    options: dict[str, Any]
    summary: dict[str, Any]
    created_at: float
    bundle: dict[str, Any] | None = None


@dataclass(frozen=True, slots=True)
class MeshRecord:
    """A stored mesh (its bytes are read apart: :meth:`app.jobs.store.JobStore.mesh_data`).

    Attributes
    ----------
    id
        SHA-256 hex digest of the file's bytes (content-addressed).
    name
        The upload's name (``?name=``), or ``""``.
    format
        ``"stl"`` or ``"obj"``.
    bytes
        Size of the file.
    triangles, vertices
        Counts, as the planner reads the mesh (zero-area triangles dropped).
    bounds
        ``[[x, y, z] lower, [x, y, z] upper]`` of the vertices used, in the file's units.
    created_at
        Unix time of the first upload, s.
    """

    id: str
    name: str
    format: str
    bytes: int
    triangles: int
    vertices: int
    bounds: list[list[float]]
    created_at: float
