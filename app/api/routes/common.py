"""What the job routes share (:mod:`~app.api.routes.jobs`, :mod:`~app.api.routes.program`): the
job a path names, its result once it has succeeded, and their documented error answers."""

from __future__ import annotations

from typing import Any

from fastapi import Response

from app.api.errors import http_error
from app.jobs.models import JobRecord, JobState
from app.jobs.store import JobStore
from app.schemas.errors import ErrorResponse

__all__ = ["NON_JSON", "NOT_FOUND", "NOT_READY", "job_or_404", "succeeded"]

NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorResponse, "description": "No job with this id."}
}
"""The documented 404 of a route under ``/v1/jobs/{job_id}``."""
NOT_READY: dict[int | str, dict[str, Any]] = {
    **NOT_FOUND,
    409: {"model": ErrorResponse, "description": "The job has not succeeded (yet)."},
}
"""The documented 404 and 409 of a route that reads a job's result."""

NON_JSON = Response
"""The response class of the routes that answer other than JSON: Starlette's ``Response`` has
no media type, so the schema lists only the one its ``responses`` name for 200 (FastAPI would
add ``application/json`` beside it, and list the error bodies under the route's media type
instead of as JSON)."""


def job_or_404(store: JobStore, job_id: str) -> JobRecord:
    """The job ``job_id``, or a 404."""
    job = store.get_job(job_id)
    if job is None:
        raise http_error(404, f"no job with id {job_id!r}", field="job_id", value=job_id)
    return job


def succeeded(store: JobStore, job_id: str) -> tuple[JobRecord, str]:
    """The job ``job_id`` and its result document's text, or a 404 (no such job) or a 409
    saying where the job is (it has no result yet, or never will)."""
    job = job_or_404(store, job_id)
    result = store.get_result(job_id) if job.state is JobState.SUCCEEDED else None
    if result is None:
        if job.state is JobState.RUNNING:
            where = f"running (stage {job.stage or 'starting'}"
            if job.pairs_total:
                where += f", {job.pairs_done}/{job.pairs_total} pairs"
            where += ")"
        else:
            where = job.state.value
        raise http_error(
            409, f"job {job_id} is {where}: it has no result", field="job_id", value=job_id
        )
    return job, result
