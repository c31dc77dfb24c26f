"""The status and list reads served below the framework answer exactly as the FastAPI routes do,
and hand everything else on."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.api.fast_reads import FastReadsMiddleware
from app.jobs.models import JobState
from app.jobs.store import JobStore, dumps_result, json_safe
from app.main import create_app
from tests.app.conftest import make_settings

KEY = "fast-reads-key"
QUERIES = [
    "",
    "limit=1",
    "limit=3",
    "limit=500",
    "limit=501",
    "limit=0",
    "limit=-1",
    "limit=abc",
    "limit=050",
    "limit=",
    "limit=2&limit=3",
    "state=queued",
    "state=running",
    "state=failed",
    "state=succeeded",
    "state=cancelled",
    "state=bogus",
    "state=",
    "state=queued&limit=1",
    "limit=2&state=failed",
    "foo=1",
    "limit=%31",
    "%zz",
    "&&",
]


@pytest.fixture(scope="module")
def apps(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, TestClient]]:
    """A running app with fast reads and the same store behind one without them, holding jobs
    in every state (one failed with non-finite numbers in its error)."""
    settings = make_settings(tmp_path_factory.mktemp("fast"), concurrent_jobs=0, api_key=KEY)
    fast = create_app(settings)
    with TestClient(fast, headers={"X-API-Key": KEY}) as client:
        store: JobStore = fast.state.store
        task = {"robot": {"builtin": "arm3"}, "points": []}
        ids = [
            store.create_job(task=task, n_points=k + 2, name=f"job {k}", robot_name="arm3").id
            for k in range(5)
        ]
        attempt = {}
        for _ in range(4):
            claimed = store.claim_next()
            assert claimed is not None
            attempt[claimed.id] = claimed.attempt
        assert store.set_stage(ids[0], attempt[ids[0]], "matrix")
        assert store.set_progress(ids[0], attempt[ids[0]], 3, 10)
        assert store.finish(ids[1], attempt[ids[1]], dumps_result({"order": []}))
        error = {
            "type": "IKError",
            "message": "1 of 2 task points cannot be reached",
            "field": "points[1].position",
            "index": 1,
            "unreachable": [{"id": "far", "index": 1, "gap_m": math.inf}],
        }
        assert store.fail(ids[2], attempt[ids[2]], json_safe(error))
        store.request_cancel(ids[3])
        assert store.mark_cancelled(ids[3], attempt[ids[3]])
        assert {j.state for j in store.list_jobs()} == set(JobState)
        slow = create_app(settings, fast_reads=False)  # no lifespan: it borrows the store
        slow.state.store = store
        yield client, TestClient(slow, headers={"X-API-Key": KEY})


@pytest.mark.parametrize("query", QUERIES)
def test_list_reads_are_the_routes(apps: tuple[TestClient, TestClient], query: str) -> None:
    fast, slow = apps
    a, b = fast.get(f"/v1/jobs?{query}"), slow.get(f"/v1/jobs?{query}")
    assert (a.status_code, a.headers["content-type"], a.content) == (
        b.status_code,
        b.headers["content-type"],
        b.content,
    )


def test_status_reads_are_the_routes(apps: tuple[TestClient, TestClient]) -> None:
    fast, slow = apps
    ids = [j["id"] for j in slow.get("/v1/jobs").json()["jobs"]]
    for path in [*(f"/v1/jobs/{i}" for i in ids), "/v1/jobs/" + "0" * 32, "/v1/jobs/x%2Fy"]:
        a, b = fast.get(path), slow.get(path)
        assert a.status_code == b.status_code and a.content == b.content, path
        assert a.headers["content-type"] == b.headers["content-type"]
        assert a.headers["content-length"] == b.headers["content-length"]
    states = {fast.get(f"/v1/jobs/{i}").json()["state"] for i in ids}
    assert states == {s.value for s in JobState}


def test_the_key_is_still_required(apps: tuple[TestClient, TestClient]) -> None:
    fast, _ = apps
    job_id = fast.get("/v1/jobs").json()["jobs"][0]["id"]
    for path in ["/v1/jobs", f"/v1/jobs/{job_id}"]:
        assert fast.get(path, headers={"X-API-Key": ""}).status_code == 401
        assert fast.get(path, headers={"X-API-Key": KEY + "x"}).status_code == 401


def _through(path: str, query: bytes, store: JobStore, method: str = "GET") -> tuple[bool, int]:
    """Whether the middleware handed the request on, and the status it answered."""
    inner: list[str] = []
    sent: list[dict[str, Any]] = []

    async def app(scope: Any, receive: Any, send: Any) -> None:
        inner.append(scope["path"])

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    scope = {
        "type": "http",
        "method": method,
        "path": path,
        "query_string": query,
        "app": SimpleNamespace(state=SimpleNamespace(store=store)),
    }
    asyncio.run(FastReadsMiddleware(app, prefix="/v1")(scope, receive, send))
    return bool(inner), (sent[0]["status"] if sent else 0)


def test_what_the_fast_path_answers_and_what_it_hands_on(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "jobs.sqlite")
    try:
        job = store.create_job(task={}, n_points=2, name="j", robot_name="arm3")
        served = [
            ("/v1/jobs", b""),
            ("/v1/jobs", b"limit=20"),
            ("/v1/jobs", b"state=queued&limit=500"),
            (f"/v1/jobs/{job.id}", b""),
        ]
        handed_on = [
            ("/v1/jobs", b"limit=0"),
            ("/v1/jobs", b"limit=20&limit=20"),
            ("/v1/jobs", b"state=done"),
            ("/v1/jobs", b"x=1"),
            ("/v1/jobs/", b""),
            ("/v1/jobs/" + "f" * 32, b""),  # unknown: FastAPI's 404
            (f"/v1/jobs/{job.id}/result", b""),
            ("/v1/robots", b""),
            ("/healthz", b""),
        ]
        for path, query in served:
            assert _through(path, query, store) == (False, 200), (path, query)
        for path, query in handed_on:
            assert _through(path, query, store) == (True, 0), (path, query)
        assert _through(f"/v1/jobs/{job.id}", b"", store, method="HEAD") == (True, 0)
        assert _through("/v1/jobs", b"", store, method="POST") == (True, 0)
    finally:
        store.close()
