"""``/v1/jobs``: submit a task, follow it, fetch its result, legs (JSON or CSV) and picture,
cancel it."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, Path, Query, Request, Response, status

import planner
from app.api.deps import HelpersDep, ManagerDep, SettingsDep, StoreDep, require_json_body
from app.api.errors import (
    HELPER_RESPONSES,
    JSON_BODY_RESPONSES,
    QUEUE_FULL_RESPONSES,
    helper_error,
    http_error,
)
from app.api.routes.common import NON_JSON, NOT_FOUND, NOT_READY, job_or_404, succeeded
from app.core.config import Settings
from app.jobs.models import JobState
from app.jobs.queue import check_room, enqueue
from app.jobs.store import JobStore
from app.schemas.errors import ErrorResponse
from app.schemas.jobs import LIST_LIMIT_DEFAULT, LIST_LIMIT_MAX, JobList, JobStatus, LegTrajectory
from app.schemas.planning import (
    CHEAP_OPTIONS,
    EXAMPLE_AXIS_TASK,
    EXAMPLE_TASK,
    PlanResultDoc,
    TaskIn,
)
from app.services import convert
from app.services.limits import check_document_limits, check_robot_limits, check_task_limits
from app.services.meshes import check_mesh_refs, stand_in_meshes
from app.services.offload import HelperPool, check_task, leg_document, render_plot
from app.services.robots import resolve_robot

__all__ = ["router"]

router = APIRouter(prefix="/jobs", tags=["jobs"])

JOB_EXAMPLES: dict[str, Any] = {
    "holes": {
        "summary": "Four holes on the built-in arm (cheap options: a few seconds)",
        "value": EXAMPLE_TASK,
    },
    "joint_space": {
        "summary": "Joint-space points, a closed tour with dwell, the robot named by id",
        "value": {
            "name": "joint-space tour",
            "robot": {"id": "builtin:arm3"},
            "points": [
                {"id": "p1", "q": [-0.5, 0.3, -1.0]},
                {"id": "p2", "q": [0.0, 0.5, -1.2]},
                {"id": "p3", "q": [0.5, 0.2, -0.8]},
            ],
            "return_to_start": True,
            "dwell_s": 0.5,
            "options": CHEAP_OPTIONS,
        },
    },
    "six_axis": {
        "summary": "Four holes with drilling axes on the built-in UR5 (spin free, one fixed)",
        "value": EXAMPLE_AXIS_TASK,
    },
    "plate": {
        "summary": "The built-in 'plate' example: 20 holes, default options (about a minute)",
        "value": planner.example_task("plate"),
    },
}


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobStatus,
    responses={
        413: {"model": ErrorResponse, "description": "The body or URDF is too large."},
        **QUEUE_FULL_RESPONSES,
        **JSON_BODY_RESPONSES,
        **HELPER_RESPONSES,
    },
    dependencies=[Depends(require_json_body)],
)
def submit_job(
    body: Annotated[TaskIn, Body(openapi_examples=JOB_EXAMPLES)],
    response: Response,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    manager: ManagerDep,
) -> JobStatus:
    """Queue a task for planning; poll the Location for its state.

    Everything about the task is checked here, before it is queued (a 422 names the field and
    the point index): the service's bounds, the planner's parse (ids, duplicates, vector
    lengths, options), the stored meshes its cell names by ``mesh_id``, the robot, every joint
    configuration against the limits, and whether every position can be reached.
    """
    check_room(store, settings)  # a flood is refused before the costly checks
    raw = convert.task_document(body, {})
    check_document_limits(raw, settings)
    robot = resolve_robot(body.robot, store=store, settings=settings)
    raw = {**raw, "robot": robot.spec}
    meshes = check_mesh_refs(raw, store)  # a mesh_id that names no stored mesh: 422
    task = planner.Task.from_dict(raw, meshes=stand_in_meshes(meshes))
    check_task_limits(task, settings)
    doc = task.as_dict()
    checked = helpers.call(check_task, doc, str(settings.db_path) if meshes else None)
    if "error" in checked:
        raise helper_error(checked)
    check_robot_limits(task, int(checked["ok"]["dof"]), settings)
    job = enqueue(
        store,
        settings,
        task=doc,
        n_points=task.n_points,
        name=task.name,
        robot_id=robot.robot_id,
        robot_name=robot.name or checked["ok"]["name"],
    )
    manager.wake()
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return convert.job_status(job)


@router.get(
    "",
    response_model=None,
    responses={200: {"model": JobList, "description": "Jobs, most recent first."}},
)
async def list_jobs(
    request: Request,
    limit: Annotated[
        int, Query(ge=1, le=LIST_LIMIT_MAX, description="Most jobs to list.")
    ] = LIST_LIMIT_DEFAULT,
    state: Annotated[JobState | None, Query(description="Only jobs in this state.")] = None,
) -> Response:
    """List recent jobs, most recent first."""
    # Normally answered by app.api.fast_reads (the same answer without the framework); this
    # route documents it and answers what the fast path hands on. One indexed read, JSON built
    # without pydantic, in the event loop (a WAL read never waits for the writers).
    store: JobStore = request.app.state.store
    body = convert.jobs_list_json(store.list_jobs(limit=limit, state=state, reader=True))
    return Response(content=body, media_type="application/json")


@router.get(
    "/{job_id}",
    response_model=None,
    responses={200: {"model": JobStatus, "description": "The job's status."}, **NOT_FOUND},
)
async def get_job(job_id: str, request: Request) -> Response:
    """A job's state, stage, progress, timestamps and error."""
    # Status polls are the most frequent request: see list_jobs (and app.api.fast_reads).
    store: JobStore = request.app.state.store
    job = store.get_job(job_id, reader=True)
    if job is None:
        raise http_error(404, f"no job with id {job_id!r}", field="job_id", value=job_id)
    return Response(content=convert.job_status_json(job), media_type="application/json")


@router.get(
    "/{job_id}/result",
    response_model=None,
    responses={200: {"model": PlanResultDoc, "description": "The result document."}, **NOT_READY},
)
def get_result(job_id: str, store: StoreDep) -> Response:
    """The result document of a succeeded job (409 until then)."""
    _, result = succeeded(store, job_id)
    return Response(content=result, media_type="application/json")


LegIndex = Annotated[int, Path(ge=0, le=1_000_000, description="Leg index in the order, from 0.")]
SamplingStep = Annotated[float, Query(ge=1e-4, le=1.0, description="Sampling step, s.")]
ToolPose = Annotated[
    bool, Query(description="Add the tool pose per sample: position (m) and approach axis.")
]

_NO_LEG: dict[int | str, dict[str, Any]] = {
    **NOT_READY,
    404: {"model": ErrorResponse, "description": "No job with this id, or no leg k in its plan."},
}


def _leg(
    job_id: str,
    k: int,
    dt: float,
    fmt: Literal["json", "csv"],
    settings: Settings,
    store: JobStore,
    helpers: HelperPool,
    tool_pose: bool = False,
) -> str:
    """Leg k of a succeeded job as JSON or CSV text, made by a helper process (with the tool
    pose per sample when ``tool_pose``)."""
    _, result = succeeded(store, job_id)
    task = store.get_task_text(job_id)
    assert task is not None
    out = helpers.call(
        leg_document, task, result, job_id, k, dt, settings.max_trajectory_samples, fmt, tool_pose
    )
    if "error" in out:
        raise helper_error(out)
    text: str = out["ok"]
    return text


@router.get(
    "/{job_id}/legs/{k}/trajectory",
    response_model=None,
    responses={
        200: {"model": LegTrajectory, "description": "Leg k of the order, as JSON."},
        **_NO_LEG,
        **HELPER_RESPONSES,
    },
)
def get_leg_trajectory(
    job_id: str,
    k: LegIndex,
    request: Request,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    dt: SamplingStep = 0.004,
    format: Annotated[Literal["json", "csv"] | None, Query(include_in_schema=False)] = None,
    tool_pose: ToolPose = False,
) -> Response:
    """Leg k re-timed exactly and sampled every dt: t, q, qd, qdd, tau, as JSON.

    The same samples as CSV: `GET /v1/jobs/{job_id}/legs/{k}/trajectory.csv`. (This route also
    answers CSV to `Accept: text/csv` or `?format=csv`, for the clients written before; a
    generated client uses the CSV route, since it parses each operation's answer one way.)
    """
    # Undocumented on purpose: one operation answering two media types is a trap for generated
    # clients (openapi-python-client parses a 200 as the first media type it lists).
    fmt = format or ("csv" if "text/csv" in request.headers.get("accept", "") else "json")
    if fmt == "csv":
        text = _leg(job_id, k, dt, "csv", settings, store, helpers, tool_pose)
        return _csv_response(job_id, k, text)
    return Response(
        content=_leg(job_id, k, dt, "json", settings, store, helpers, tool_pose),
        media_type="application/json",
    )


def _csv_response(job_id: str, k: int, text: str) -> Response:
    return Response(
        content=text,
        media_type="text/csv",
        headers={"Content-Disposition": f'inline; filename="{job_id}-leg{k}.csv"'},
    )


@router.get(
    "/{job_id}/legs/{k}/trajectory.csv",
    response_class=NON_JSON,
    responses={
        200: {
            "content": {"text/csv": {"schema": {"type": "string"}}},
            "description": "Leg k of the order as CSV: a header row (t_s, then q_, qd_, qdd_ "
            "and tau_ of each joint, in SI units), then one row per sample.",
        },
        **_NO_LEG,
        **HELPER_RESPONSES,
    },
)
def get_leg_trajectory_csv(
    job_id: str,
    k: LegIndex,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    dt: SamplingStep = 0.004,
    tool_pose: ToolPose = False,
) -> Response:
    """Leg k re-timed exactly and sampled every dt, as CSV (the JSON route's samples)."""
    text = _leg(job_id, k, dt, "csv", settings, store, helpers, tool_pose)
    return _csv_response(job_id, k, text)


@router.get(
    "/{job_id}/plot.png",
    response_class=NON_JSON,
    responses={
        200: {
            "content": {"image/png": {"schema": {"type": "string", "format": "binary"}}},
            "description": "The plan picture.",
        },
        **NOT_READY,
        **HELPER_RESPONSES,
    },
)
def get_plot(job_id: str, store: StoreDep, helpers: HelpersDep) -> Response:
    """The plan picture: both orders in 3-D and the limit usage over the cycle (PNG)."""
    _, result = succeeded(store, job_id)
    png = store.get_plot(job_id)
    if png is None:
        out = helpers.call(render_plot, result, store.get_task_text(job_id))
        if "error" in out:
            raise helper_error(out)
        png = out["ok"]
        store.set_plot(job_id, png)
    return Response(content=png, media_type="image/png")


@router.delete(
    "/{job_id}",
    response_model=JobStatus,
    responses={
        202: {"model": JobStatus, "description": "Running: it stops after the pairs in flight."},
        **NOT_FOUND,
        409: {"model": ErrorResponse, "description": "The job already succeeded or failed."},
    },
)
def cancel_job(job_id: str, response: Response, store: StoreDep, manager: ManagerDep) -> JobStatus:
    """Cancel a job: a queued one at once, a running one after the pairs in flight."""
    job = job_or_404(store, job_id)
    if job.state in (JobState.SUCCEEDED, JobState.FAILED):
        raise http_error(
            409, f"job {job_id} already {job.state.value}", field="job_id", value=job_id
        )
    after = store.request_cancel(job_id)
    assert after is not None
    if after.state is JobState.RUNNING:
        response.status_code = status.HTTP_202_ACCEPTED
        manager.wake()
    elif after.state in (JobState.SUCCEEDED, JobState.FAILED):  # it ended meanwhile
        raise http_error(
            409, f"job {job_id} already {after.state.value}", field="job_id", value=job_id
        )
    return convert.job_status(after)
