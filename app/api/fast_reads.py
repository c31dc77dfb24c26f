"""Status polls and job listings served below the framework.

``GET /v1/jobs/{id}`` and ``GET /v1/jobs`` are what every client of a planning cell does in a
loop while its jobs run. Through FastAPI one such read costs about 0.7 ms of CPU, four fifths of
it routing, dependency solving and the middleware stack around a database read of a few
microseconds; under 400 polls a second that is a quarter of a core, and the tail latency grows
with it whenever the machine is busy. :class:`FastReadsMiddleware` answers exactly these two
reads itself — one indexed read on the thread's read-only WAL connection (it never waits for a
writer) and the JSON built without pydantic — and hands every other request on unchanged.

The routes stay in FastAPI, which documents them in the OpenAPI schema and answers everything
the fast path does not: a job that does not exist (the 404), a query the fast path does not
parse exactly (repeated or unknown parameters, a limit out of range: FastAPI's 422), HEAD. So
the answers are the same either way, byte for byte (a test compares the two). The API key is
checked before this middleware runs (:class:`app.api.deps.ApiKeyMiddleware` is outside it).
"""

from __future__ import annotations

from urllib.parse import parse_qsl

from starlette.types import ASGIApp, Receive, Scope, Send

from app.jobs.models import JobState
from app.jobs.store import JobStore
from app.schemas.jobs import LIST_LIMIT_DEFAULT, LIST_LIMIT_MAX
from app.services import convert

__all__ = ["FastReadsMiddleware"]

_STATES = {s.value: s for s in JobState}


def _list_query(query: bytes) -> tuple[int, JobState | None] | None:
    """``(limit, state)`` of a list query, or ``None`` for anything FastAPI should judge."""
    limit, state = LIST_LIMIT_DEFAULT, None
    seen: set[str] = set()
    try:
        pairs = parse_qsl(query.decode("latin-1"), keep_blank_values=True, strict_parsing=False)
    except ValueError:
        return None
    for name, value in pairs:
        if name in seen:
            return None
        seen.add(name)
        if name == "limit":
            if not value.isascii() or not value.isdigit() or value != str(int(value)):
                return None
            limit = int(value)
            if not 1 <= limit <= LIST_LIMIT_MAX:
                return None
        elif name == "state":
            if value not in _STATES:
                return None
            state = _STATES[value]
        else:
            return None
    return limit, state


class FastReadsMiddleware:
    """Pure ASGI middleware answering job status and job list reads under ``prefix``.

    Parameters
    ----------
    app
        The application inside (FastAPI), which gets every other request.
    prefix
        The API's path prefix.
    """

    def __init__(self, app: ASGIApp, prefix: str = "/v1") -> None:
        self.app = app
        self.jobs = prefix + "/jobs"
        self.job = self.jobs + "/"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] == "GET":
            path: str = scope["path"]
            body: bytes | None = None
            if path == self.jobs:
                query = _list_query(scope["query_string"])
                if query is not None:
                    store: JobStore = scope["app"].state.store
                    jobs = store.list_jobs(limit=query[0], state=query[1], reader=True)
                    body = convert.jobs_list_json(jobs)
            elif path.startswith(self.job) and "/" not in path[len(self.job) :]:
                job_id = path[len(self.job) :]
                if job_id:
                    store = scope["app"].state.store
                    job = store.get_job(job_id, reader=True)
                    if job is not None:
                        body = convert.job_status_json(job)
            if body is not None:
                await send(
                    {
                        "type": "http.response.start",
                        "status": 200,
                        "headers": [
                            (b"content-length", str(len(body)).encode()),
                            (b"content-type", b"application/json"),
                        ],
                    }
                )
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
