"""Tests of access and limits: the API key, the body-size limit, the OpenAPI docs and examples."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import planner
from app.main import create_app
from app.schemas.planning import EXAMPLE_TASK, OptionsIn, RobotIn, TaskIn
from tests.app.conftest import Paused, make_settings

KEY = "a-long-enough-key"


def _v1_routes(api: Paused) -> list[tuple[str, str]]:
    spec = api.app.openapi()
    return [
        (method.upper(), re.sub(r"\{[^}]+\}", "0", path))
        for path, ops in spec["paths"].items()
        if path.startswith("/v1")
        for method in ops
    ]


@pytest.fixture(scope="module")
def keyed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """An app configured with an API key (and one job, so that its status route has a job)."""
    settings = make_settings(tmp_path_factory.mktemp("keyed"), concurrent_jobs=0, api_key=KEY)
    with TestClient(create_app(settings)) as client:
        job = client.app.state.store.create_job(  # type: ignore[attr-defined]
            task={}, n_points=2, name="j", robot_name="arm3"
        )
        client.app.state.job_id = job.id  # type: ignore[attr-defined]
        yield client


def test_api_key_guards_every_v1_route(api: Paused, keyed: TestClient) -> None:
    """With a key configured, every /v1 route is 401 without it or with a wrong one (the
    status route asked about a job that exists)."""
    job_id = keyed.app.state.job_id  # type: ignore[attr-defined]
    routes = _v1_routes(api)
    assert len(routes) == 19
    for method, path in routes:
        path = path.replace("/jobs/0", f"/jobs/{job_id}")
        for headers in ({}, {"X-API-Key": "wrong-key-value"}):
            r = keyed.request(method, path, headers=headers, json={})
            assert r.status_code == 401, (method, path)
            assert r.json() == {
                "detail": {
                    "type": "Unauthorized",
                    "message": "missing or wrong API key: send it in the X-API-Key header",
                    "field": "X-API-Key",
                }
            }
            assert r.headers["www-authenticate"] == "ApiKey"


def test_api_key_lets_the_holder_in(keyed: TestClient) -> None:
    """The right key opens the routes; health routes never need it."""
    job_id = keyed.app.state.job_id  # type: ignore[attr-defined]
    assert keyed.get("/v1/jobs", headers={"X-API-Key": KEY}).status_code == 200
    assert keyed.get(f"/v1/jobs/{job_id}", headers={"X-API-Key": KEY}).status_code == 200
    assert keyed.get("/v1/robots", headers={"X-API-Key": KEY}).status_code == 200
    assert keyed.get("/healthz").status_code == 200
    assert keyed.get("/readyz").status_code == 200
    assert keyed.get("/openapi.json").status_code == 200


@pytest.fixture(scope="module")
def small_body(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """An app that takes request bodies of at most 2000 bytes."""
    settings = make_settings(
        tmp_path_factory.mktemp("small"), max_body_bytes=2000, concurrent_jobs=0
    )
    with TestClient(create_app(settings)) as client:
        yield client


def test_body_over_the_limit_is_413(small_body: TestClient) -> None:
    """A declared Content-Length over the limit is refused before the body is read."""
    body = b'{"urdf": "' + b"x" * 5000 + b'"}'
    r = small_body.post("/v1/robots", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert r.json() == {
        "detail": {
            "type": "LimitError",
            "message": "the request body is larger than this service's bound of 2000 bytes "
            "(CYCLETIME_MAX_BODY_BYTES)",
            "field": "body",
            "value": len(body),
        }
    }


def test_streamed_body_over_the_limit_is_413(small_body: TestClient) -> None:
    """A chunked body (no Content-Length) is counted as it arrives and refused past the limit."""

    def chunks() -> Iterator[bytes]:
        yield b'{"urdf": "'
        for _ in range(100):
            yield b"x" * 500
        yield b'"}'

    r = small_body.post(
        "/v1/robots", content=chunks(), headers={"content-type": "application/json"}
    )
    assert r.status_code == 413


def test_body_within_the_limit_passes(small_body: TestClient) -> None:
    """Bodies within the limit reach the routes (here: a schema error, not a 413)."""
    r = small_body.post("/v1/jobs", json={"robot": {"builtin": "arm3"}})
    assert r.status_code == 422


def test_docs_are_served(api: Paused) -> None:
    """/docs, /redoc and /openapi.json answer; every route is documented with its errors."""
    assert "swagger" in api.client.get("/docs").text.lower()
    assert "redoc" in api.client.get("/redoc").text.lower()
    spec = api.client.get("/openapi.json").json()
    paths = spec["paths"]
    assert set(paths) >= {
        "/healthz",
        "/readyz",
        "/v1/robots",
        "/v1/robots/{robot_id}",
        "/v1/jobs",
        "/v1/jobs/{job_id}",
        "/v1/jobs/{job_id}/result",
        "/v1/jobs/{job_id}/legs/{k}/trajectory",
        "/v1/jobs/{job_id}/plot.png",
    }
    for path, ops in paths.items():
        for method, op in ops.items():
            assert op.get("summary") and op.get("description"), (method, path)
            if path.startswith("/v1"):
                assert {"401", "422"} <= set(op["responses"]), (method, path)
    assert "APIKeyHeader" in spec["components"]["securitySchemes"]


def _examples(spec: dict[str, Any], path: str) -> dict[str, Any]:
    body = spec["paths"][path]["post"]["requestBody"]["content"]["application/json"]
    return dict(body["examples"])


def test_every_request_body_example_works(api: Paused) -> None:
    """'Try it out' succeeds for each documented example of each request body."""
    spec = api.client.get("/openapi.json").json()
    bodies = [
        (path, method)
        for path, ops in spec["paths"].items()
        for method, op in ops.items()
        if "requestBody" in op
    ]
    assert sorted(bodies) == [("/v1/jobs", "post"), ("/v1/meshes", "post"), ("/v1/robots", "post")]
    robots = _examples(spec, "/v1/robots")
    jobs = _examples(spec, "/v1/jobs")
    assert len(robots) >= 2 and len(jobs) >= 3
    for name, ex in robots.items():
        r = api.client.post("/v1/robots", json=ex["value"])
        assert r.status_code == 201, (name, r.text)
        RobotIn.model_validate(ex["value"])
    for name, ex in jobs.items():
        r = api.client.post("/v1/jobs", json=ex["value"])
        assert r.status_code == 202, (name, r.text)
        TaskIn.model_validate(ex["value"])


def test_option_models_mirror_the_planner() -> None:
    """The generated option schemas have the planner's fields and defaults, exactly."""
    defaults = planner.PlanOptions.from_dict({}).as_dict()
    assert OptionsIn().model_dump() == defaults
    schema = OptionsIn.model_json_schema()
    transfer = schema["$defs"]["TransferOptions"]["properties"]
    assert transfer["max_evaluations"]["description"].startswith("Budget of path evaluations")
    assert schema["$defs"]["SequencerOptions"]["additionalProperties"] is False


def test_example_task_is_cheap_and_valid() -> None:
    """The job example parses in the planner and uses the cheap transfer options."""
    task = planner.Task.from_dict(EXAMPLE_TASK)
    assert task.n_points == 4 and task.options.transfer.max_evaluations == 40


def test_second_server_on_the_same_data_dir_is_refused(tmp_path: Path) -> None:
    """The job manager locks the data directory: a second app on it fails to start."""
    settings = make_settings(tmp_path, concurrent_jobs=0)
    with (
        TestClient(create_app(settings)),
        pytest.raises(RuntimeError, match="another cycletime server"),
        TestClient(create_app(settings)),
    ):
        pass


def test_version_in_healthz_and_openapi(api: Paused) -> None:
    """/healthz and the OpenAPI info name the same version as `cycletime --version`."""
    from app.core.version import version

    r = api.client.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok", "version": version()}
    assert api.app.openapi()["info"]["version"] == version() != "0.0.0"
