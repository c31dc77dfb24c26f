"""Explicit conversions between the API's schemas, the store's records and planner objects."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError

import planner
from app.jobs.models import JobRecord, JobState, MeshRecord
from app.schemas.errors import ErrorDetail
from app.schemas.jobs import JobProgress, JobStatus
from app.schemas.meshes import MeshOut
from app.schemas.planning import RobotOptions, RobotSpec, TaskIn
from app.schemas.robots import BundleOut, RobotOut

__all__ = [
    "BUILTIN_PREFIX",
    "field_path",
    "job_status",
    "job_status_doc",
    "job_status_json",
    "jobs_list_json",
    "mesh_out",
    "robot_object",
    "robot_options",
    "robot_out",
    "robot_summary",
    "task_document",
    "validation_issues",
]

BUILTIN_PREFIX = "builtin:"
"""Ids of the built-in robots are ``builtin:<name>``."""

_OPTION_KEYS = ("active_joints", "locked_joints", "tool_frame", "limits", "tool_offset")
_TYPE_TAG = re.compile(r"^(constrained-\w+|function-\w+|\w+\[.*\]|float|int|str|bool|none)$")


def _finite_list(a: Any) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in a]


def robot_summary(robot: planner.Robot) -> dict[str, Any]:
    """What a loaded robot is, JSON-ready (infinite limits become ``None``)."""
    return {
        "name": robot.name,
        "dof": robot.dof,
        "joint_names": list(robot.joint_names),
        "joint_types": list(robot.joint_types),
        "q_lower": _finite_list(robot.q_lower),
        "q_upper": _finite_list(robot.q_upper),
        "v_lower": [float(x) for x in robot.v_lower],
        "v_upper": [float(x) for x in robot.v_upper],
        "tau_lower": [float(x) for x in robot.tau_lower],
        "tau_upper": [float(x) for x in robot.tau_upper],
        "a_lower": _finite_list(robot.a_lower),
        "a_upper": _finite_list(robot.a_upper),
        "tool_frame": robot.tool_frame,
        "locked_joints": {k: float(v) for k, v in robot.locked_joints.items()},
        "time_reversible": robot.is_time_reversible,
        "fingerprint": robot.fingerprint,
    }


def robot_out(
    summary: Mapping[str, Any],
    *,
    robot_id: str,
    name: str,
    builtin: bool,
    options: Mapping[str, Any],
    urdf: str,
    created_at: float | None,
    include_urdf: bool = False,
    bundle: Mapping[str, Any] | None = None,
) -> RobotOut:
    """The API view of a robot from its summary and where it comes from (``created_at``: Unix
    time, s, as stored; the view has it in ISO 8601 like every timestamp of the API;
    ``bundle``: its mesh bundle's description, :class:`~app.schemas.robots.BundleOut`'s keys)."""
    return RobotOut(
        mesh_bundle=None if bundle is None else BundleOut(**bundle),
        id=robot_id,
        name=name,
        builtin=builtin,
        options=dict(options),
        urdf_bytes=len(urdf.encode("utf-8")),
        created_at=_iso(created_at),
        urdf=urdf if include_urdf else None,
        **{k: v for k, v in summary.items() if k != "name"},
    )


def mesh_out(rec: MeshRecord) -> MeshOut:
    """The API view of a stored mesh."""
    created = _iso(rec.created_at)
    assert created is not None
    return MeshOut(
        mesh_id=rec.id,
        name=rec.name,
        format=rec.format,
        triangles=rec.triangles,
        vertices=rec.vertices,
        bounds_m=rec.bounds,
        bytes=rec.bytes,
        created_at=created,
    )


def robot_options(model: RobotOptions) -> dict[str, Any]:
    """The ``load_robot`` options a robot schema gives (unset ones and null limits left out)."""
    out: dict[str, Any] = {}
    for key in _OPTION_KEYS:
        value = getattr(model, key)
        if value is None:
            continue
        if key == "limits":
            value = {j: lim.model_dump(exclude_none=True) for j, lim in value.items()}
        out[key] = value
    return out


def task_document(task: TaskIn, robot: Mapping[str, Any]) -> dict[str, Any]:
    """The planner's task document of a request, with its robot object replaced by ``robot``."""
    doc = task.model_dump(exclude_unset=True, mode="json")
    doc["robot"] = dict(robot)
    return doc


def robot_object(spec: RobotSpec) -> dict[str, Any]:
    """The task's robot object for a ``builtin`` or ``urdf`` robot spec."""
    obj: dict[str, Any] = robot_options(spec)
    if spec.builtin is not None:
        obj["builtin"] = spec.builtin
    if spec.urdf is not None:
        obj["urdf"] = spec.urdf
    if spec.name is not None:
        obj["name"] = spec.name
    for key in ("tool_geometry", "srdf"):  # the cell's robot parts (not load options)
        if getattr(spec, key) is not None:
            obj[key] = getattr(spec, key)
    return obj


def _iso(t: float | None) -> datetime | None:
    return None if t is None else datetime.fromtimestamp(t, tz=UTC)


def _iso_z(t: float | None) -> str | None:
    """A Unix time as :class:`JobStatus` serializes it: ISO 8601 in UTC with a ``Z``."""
    if t is None:
        return None
    return datetime.fromtimestamp(t, tz=UTC).isoformat().replace("+00:00", "Z")


def job_status(job: JobRecord) -> JobStatus:
    """The API view of a job."""
    err = job.error
    return JobStatus(
        id=job.id,
        name=job.name,
        state=job.state,
        stage=job.stage,
        progress=JobProgress.model_validate(_progress(job)),
        n_points=job.n_points,
        robot=job.robot_name,
        robot_id=job.robot_id,
        attempt=job.attempt,
        cancel_requested=job.cancel_requested,
        created_at=datetime.fromtimestamp(job.created_at, tz=UTC),
        started_at=_iso(job.started_at),
        finished_at=_iso(job.finished_at),
        updated_at=datetime.fromtimestamp(job.updated_at, tz=UTC),
        error=None if err is None else str(err.get("message", "")),
        error_detail=None if err is None else _error_detail(err),
    )


def job_status_doc(job: JobRecord) -> dict[str, Any]:
    """:func:`job_status` as a JSON-ready dict, built without pydantic (the hot read path).

    Equal to ``job_status(job).model_dump(mode="json")`` (a test checks it): status polls are
    the service's most frequent request, and validating a model per poll costs more than the
    database read.
    """
    err = job.error
    return {
        "id": job.id,
        "name": job.name,
        "state": job.state.value,
        "stage": job.stage,
        "progress": _progress(job),
        "n_points": job.n_points,
        "robot": job.robot_name,
        "robot_id": job.robot_id,
        "attempt": job.attempt,
        "cancel_requested": job.cancel_requested,
        "created_at": _iso_z(job.created_at),
        "started_at": _iso_z(job.started_at),
        "finished_at": _iso_z(job.finished_at),
        "updated_at": _iso_z(job.updated_at),
        "error": None if err is None else str(err.get("message", "")),
        "error_detail": None if err is None else _error_detail(err).model_dump(mode="json"),
    }


def _progress(job: JobRecord) -> dict[str, Any]:
    """The ``progress`` of a job's status (see :class:`JobProgress`)."""
    stage = job.stage
    if job.state is JobState.QUEUED:
        stage = "queued"
    elif stage is not None:
        stage = stage.split(" ", 1)[0]  # "matrix (round 2)" -> "matrix"
    return {
        "fraction": 1.0 if job.state is JobState.SUCCEEDED else job.fraction,
        "stage": stage,
        "eta_s": 0.0 if job.state is JobState.SUCCEEDED else job.eta_s,
        "waiting_for": job.waiting if job.state is JobState.QUEUED else None,
        "pairs_done": job.pairs_done,
        "pairs_total": job.pairs_total,
    }


def _dumps(doc: Any) -> bytes:
    return json.dumps(doc, ensure_ascii=True, allow_nan=False, separators=(",", ":")).encode()


def job_status_json(job: JobRecord) -> bytes:
    """The ``JobStatus`` JSON body of a job."""
    return _dumps(job_status_doc(job))


def jobs_list_json(jobs: Iterable[JobRecord]) -> bytes:
    """The ``JobList`` JSON body of some jobs."""
    return _dumps({"jobs": [job_status_doc(j) for j in jobs]})


def _error_detail(err: Mapping[str, Any]) -> ErrorDetail:
    try:
        return ErrorDetail.model_validate(err)
    except ValidationError:  # a stored error of an unexpected shape: keep what reads
        return ErrorDetail(type=str(err.get("type", "Error")), message=str(err.get("message", "")))


def field_path(loc: Iterable[str | int]) -> str:
    """``("body", "points", 3, "q", 1)`` -> ``points[3].q[1]`` (the planner's notation)."""
    out = ""
    parts = list(loc)
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    for p in parts:
        if isinstance(p, str) and _TYPE_TAG.match(p):
            continue  # which member of a union failed: not a field
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out


def validation_issues(errors: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """FastAPI/pydantic validation errors as ``ValidationIssue`` dicts (inputs left out)."""
    out = []
    for e in errors:
        loc = [p if isinstance(p, int) else str(p) for p in e.get("loc", ())]
        msg = str(e.get("msg", "invalid"))
        if e.get("type") == "json_invalid":
            # loc is ("body", character offset): where the JSON breaks, not a field.
            at = loc[1] if len(loc) > 1 else "?"
            error = (e.get("ctx") or {}).get("error", "")
            msg = f"the body is not valid JSON: {error or msg} (at character {at})"
            out.append({"loc": loc[:1], "field": "", "msg": msg, "type": "json_invalid"})
            continue
        path = field_path(loc)
        out.append(
            {
                "loc": loc,
                "field": path,
                "msg": f"{path}: {msg}" if path else msg,
                "type": str(e.get("type", "value_error")),
            }
        )
    return out
