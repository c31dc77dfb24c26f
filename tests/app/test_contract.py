"""The API's contract, as a generated client sees it.

``openapi-python-client`` generates a Python client from the live ``/openapi.json`` of a real
server (``cycletime serve`` in a subprocess, with an API key), and the test drives every
operation of that schema with the generated functions and models against the same server: a
robot stored, listed, read and deleted; a mesh uploaded (the file as the body), listed, read and
deleted; a task submitted, followed until it succeeds, its result, a leg's trajectory as JSON and
as CSV, the PNG picture; a job cancelled; and the error answers
(401, 404, 409, 422) parsed into the generated error models. The generator must run without a
warning: an operation or a response it could not type would be missing from the client.

Besides, the schema itself: named operation ids, exactly one media type per success answer (PNG
only for the picture, CSV only for the CSV trajectory), a JSON error model on every 4xx and 5xx,
ISO 8601 date-times for every timestamp.

The one setting the generator gets: it knows JSON, ``text/*`` and ``application/octet-stream``
answers only, and is told to read ``image/png`` as bytes (``content_type_overrides``).
"""

from __future__ import annotations

import csv
import importlib
import io
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx
import numpy as np
import pytest

from app.schemas.planning import EXAMPLE_URDF
from tests.app._hardening import Server, task
from tests.app._meshes import binary_stl

KEY = "contract-secret-key"
PACKAGE = "cycletime_contract_client"
"""The generated package's name (unique, so that it cannot shadow anything)."""

GENERATOR_CONFIG = f"""\
package_name_override: {PACKAGE}
# The generator reads JSON, text/* and application/octet-stream answers; a PNG is bytes.
content_type_overrides:
  image/png: application/octet-stream
# No formatter run on the generated code (the generator's default runs ruff from PATH).
post_hooks: []
"""

NAMED = {
    ("get", "/healthz"): "get_health",
    ("get", "/readyz"): "get_readiness",
    ("get", "/v1/robots"): "list_robots",
    ("post", "/v1/robots"): "create_robot",
    ("get", "/v1/robots/{robot_id}"): "get_robot",
    ("delete", "/v1/robots/{robot_id}"): "delete_robot",
    ("post", "/v1/meshes"): "upload_mesh",
    ("get", "/v1/meshes"): "list_meshes",
    ("get", "/v1/meshes/{mesh_id}"): "get_mesh",
    ("delete", "/v1/meshes/{mesh_id}"): "delete_mesh",
    ("post", "/v1/jobs"): "submit_job",
    ("get", "/v1/jobs"): "list_jobs",
    ("get", "/v1/jobs/{job_id}"): "get_job",
    ("delete", "/v1/jobs/{job_id}"): "cancel_job",
    ("get", "/v1/jobs/{job_id}/result"): "get_result",
    ("get", "/v1/jobs/{job_id}/legs/{k}/trajectory"): "get_leg_trajectory",
    ("get", "/v1/jobs/{job_id}/legs/{k}/trajectory.csv"): "get_leg_trajectory_csv",
    ("get", "/v1/jobs/{job_id}/plot.png"): "get_plot",
    ("get", "/v1/jobs/{job_id}/program"): "get_program",
    ("get", "/v1/jobs/{job_id}/program.csv"): "get_program_csv",
    ("get", "/v1/jobs/{job_id}/view"): "get_view",
}
"""The operation id of each operation this test knows."""

SUCCESS_MEDIA = {
    "get_plot": ["image/png"],
    "get_leg_trajectory_csv": ["text/csv"],
    "get_program": ["text/plain"],
    "get_program_csv": ["text/csv"],
    "get_view": ["text/html"],
}
"""Success answers that are not JSON (every other success is JSON or empty)."""

ERROR_REF = {"$ref": "#/components/schemas/ErrorResponse"}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A real server with an API key and a running queue."""
    root = tmp_path_factory.mktemp("contract")
    server = Server(
        root / "data",
        root / "server.log",
        CYCLETIME_API_KEY=KEY,
        CYCLETIME_LOG_LEVEL="WARNING",
        CYCLETIME_WORKERS="1",  # the pairs in the job process: no pool to start
    ).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def spec(server: Server) -> dict[str, Any]:
    """The served OpenAPI schema."""
    doc: dict[str, Any] = httpx.get(f"{server.url}/openapi.json", timeout=30).json()
    return doc


def _operations(spec: dict[str, Any]) -> dict[str, tuple[str, str, dict[str, Any]]]:
    """operation id -> (method, path, operation) of the schema."""
    return {
        op["operationId"]: (method, path, op)
        for path, ops in spec["paths"].items()
        for method, op in ops.items()
    }


@pytest.fixture(scope="module")
def client_pkg(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ModuleType]:
    """The client generated from the live /openapi.json, imported."""
    root = tmp_path_factory.mktemp("generated")
    config = root / "config.yaml"
    config.write_text(GENERATOR_CONFIG)
    generator = Path(sys.executable).with_name("openapi-python-client")
    t0 = time.perf_counter()
    out = subprocess.run(
        [
            str(generator),
            "generate",
            "--url",
            f"{server.url}/openapi.json",
            "--config",
            str(config),
            "--meta",
            "none",
            "--output-path",
            str(root / PACKAGE),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "warning" not in log.lower(), log
    print(f"client generated in {time.perf_counter() - t0:.1f} s")
    sys.path.insert(0, str(root))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(root))
        for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
            del sys.modules[name]


def test_operations_are_named_and_typed(spec: dict[str, Any]) -> None:
    """Named operation ids; one media type per success; a JSON error model on every error;
    ISO 8601 date-times for the timestamps."""
    ops = _operations(spec)
    assert len(ops) == sum(len(p) for p in spec["paths"].values())  # ids are unique
    for (method, path), name in NAMED.items():
        assert spec["paths"][path][method]["operationId"] == name, (method, path)
    for name, (_, _, op) in ops.items():
        assert re.fullmatch(r"[a-z]+(_[a-z]+)*", name) and "_v1_" not in name, name
        for code, response in op["responses"].items():
            media = list(response.get("content", {}))
            if code.startswith("2"):
                expected = [] if code == "204" else SUCCESS_MEDIA.get(name, ["application/json"])
                assert media == expected, (name, code, media)
            elif name == "get_readiness" and code == "503":
                assert response["content"]["application/json"]["schema"] == {
                    "$ref": "#/components/schemas/Readiness"
                }
            else:
                assert response["content"] == {"application/json": {"schema": ERROR_REF}}, (
                    name,
                    code,
                )
    assert ops["get_plot"][2]["responses"]["200"]["content"]["image/png"]["schema"] == {
        "type": "string",
        "format": "binary",
    }
    stamps = {
        (model, prop): schema
        for model, body in spec["components"]["schemas"].items()
        for prop, schema in body.get("properties", {}).items()
        if prop.endswith("_at")
    }
    assert {m for m, _ in stamps} >= {"JobStatus", "RobotOut", "MeshOut"}
    for (model, prop), schema in stamps.items():
        formats = {
            s.get("format") for s in schema.get("anyOf", [schema]) if s.get("type") != "null"
        }
        assert formats == {"date-time"}, (model, prop, schema)


class Driver:
    """Calls the generated operations by id and notes which were called."""

    def __init__(self, pkg: ModuleType, spec: dict[str, Any], url: str) -> None:
        self.pkg = pkg
        self.tags = {name: op["tags"][0] for name, (_, _, op) in _operations(spec).items()}
        self.called: set[str] = set()
        client_mod = importlib.import_module(f"{PACKAGE}.client")
        self.client = client_mod.AuthenticatedClient(
            base_url=url, token=KEY, prefix="", auth_header_name="X-API-Key", timeout=60
        )
        self.anonymous = client_mod.Client(base_url=url, timeout=60)

    def op(self, name: str) -> Any:
        self.called.add(name)
        return importlib.import_module(f"{PACKAGE}.api.{self.tags[name]}.{name}")

    def model(self, name: str) -> Any:
        return getattr(importlib.import_module(f"{PACKAGE}.models"), name)


def _wait(d: Driver, job_id: str, states: tuple[str, ...], timeout_s: float = 120) -> Any:
    t0 = time.monotonic()
    while True:
        job = d.op("get_job").sync(job_id, client=d.client)
        assert isinstance(job, d.model("JobStatus")), job
        if job.state.value in states:
            return job
        assert time.monotonic() - t0 < timeout_s, job
        time.sleep(0.05)


def _is_utc_datetime(value: Any) -> bool:
    return isinstance(value, datetime) and value.utcoffset() is not None


def test_a_generated_client_drives_every_operation(
    server: Server, spec: dict[str, Any], client_pkg: ModuleType
) -> None:
    """Every operation of the schema, through the generated client, typed answers included."""
    d = Driver(client_pkg, spec, server.url)
    c = d.client

    assert d.op("get_health").sync(client=d.anonymous).status == "ok"
    deadline = time.monotonic() + 120.0  # the planning processes warm up first (503)
    while True:
        ready = d.op("get_readiness").sync(client=d.anonymous)
        assert isinstance(ready, d.model("Readiness")), ready
        if ready.status == "ready" or time.monotonic() > deadline:
            break
        assert ready.status == "warming up", ready
        time.sleep(0.2)
    assert ready.status == "ready", ready

    # Robots: store one, list, read, delete.
    body = d.model("RobotIn").from_dict({"name": "demo2", "urdf": EXAMPLE_URDF})
    robot = d.op("create_robot").sync(client=c, body=body)
    assert isinstance(robot, d.model("RobotOut")) and robot.joint_names == ["j1", "j2"], robot
    assert _is_utc_datetime(robot.created_at), robot.created_at
    listed = d.op("list_robots").sync(client=c)
    ids = [r.id for r in listed.robots]
    assert ids[0] == "builtin:arm3" and robot.id in ids
    assert listed.robots[0].created_at is None  # built-in
    again = d.op("get_robot").sync(robot.id, client=c, include_urdf=True)
    assert again.urdf == EXAMPLE_URDF and again.created_at == robot.created_at

    # Meshes: upload (the body is the file), list, read, delete.
    stl = binary_stl()
    mesh = d.op("upload_mesh").sync(
        client=c, body=client_pkg.types.File(payload=io.BytesIO(stl)), name="block"
    )
    assert isinstance(mesh, d.model("MeshOut")) and mesh.triangles == 12, mesh
    assert _is_utc_datetime(mesh.created_at), mesh.created_at
    assert mesh.mesh_id in [m.mesh_id for m in d.op("list_meshes").sync(client=c).meshes]
    assert d.op("get_mesh").sync(mesh.mesh_id, client=c).bounds_m == mesh.bounds_m
    assert d.op("delete_mesh").sync_detailed(mesh.mesh_id, client=c).status_code == 204
    assert isinstance(d.op("get_mesh").sync(mesh.mesh_id, client=c), d.model("ErrorResponse"))

    # A job: submit, list, follow, and everything a succeeded job serves.
    doc = task(task()["points"][:3], name="contract")  # 3 holes, straight-line transfers
    job = d.op("submit_job").sync(client=c, body=d.model("TaskIn").from_dict(doc))
    assert isinstance(job, d.model("JobStatus")) and job.n_points == 3, job
    assert _is_utc_datetime(job.created_at) and _is_utc_datetime(job.updated_at)
    assert job.id in [j.id for j in d.op("list_jobs").sync(client=c, limit=5).jobs]
    done = _wait(d, job.id, ("succeeded", "failed", "cancelled"))
    assert done.state.value == "succeeded", done
    assert _is_utc_datetime(done.started_at) and _is_utc_datetime(done.finished_at)

    result = d.op("get_result").sync(job.id, client=c)
    assert isinstance(result, d.model("PlanResultDoc")), result
    raw = httpx.get(
        f"{server.url}/v1/jobs/{job.id}/result", headers={"X-API-Key": KEY}, timeout=30
    ).json()
    assert result.to_dict() == raw  # every field typed: nothing lost, nothing untyped
    assert sorted(result.order) == ["h0", "h1", "h2"] and result.verified is True
    assert isinstance(result.legs[0], d.model("Leg"))

    leg = d.op("get_leg_trajectory").sync(job.id, 1, client=c, dt=0.01)
    assert isinstance(leg, d.model("LegTrajectory")), leg
    assert (leg.from_, leg.to) == (result.legs[1].from_, result.legs[1].to)
    assert np.array(leg.q).shape == (len(leg.t), 3) and leg.joint_names == result.robot.joint_names
    text = d.op("get_leg_trajectory_csv").sync(job.id, 1, client=c, dt=0.01)
    assert isinstance(text, str), text
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0][0] == "t_s" and len(rows) == len(leg.t) + 1
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 0], leg.t)
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 1:4], leg.q)

    program = d.op("get_program_csv").sync(job.id, client=c, period_s=0.01)
    assert isinstance(program, str), program
    prow = list(csv.reader(io.StringIO(program)))
    assert prow[0][0] == "t_s" and float(prow[-1][0]) == pytest.approx(
        result.cycle_time_s, abs=0.011
    )
    urscript = d.op("get_program").sync(job.id, client=c)  # arm3 is no UR arm: a 422 model
    assert isinstance(urscript, error := d.model("ErrorResponse")), urscript

    png = d.op("get_plot").sync(job.id, client=c)
    assert isinstance(png, client_pkg.types.File), png
    assert png.payload.read(8) == b"\x89PNG\r\n\x1a\n"
    page = d.op("get_view").sync(job.id, client=c)
    assert isinstance(page, str) and page.startswith("<!doctype html>"), page

    # Cancel: a second job at once (queued or already running: 200 or 202, both a JobStatus).
    other = d.op("submit_job").sync(client=c, body=d.model("TaskIn").from_dict(doc))
    cancelled = d.op("cancel_job").sync_detailed(other.id, client=c)
    assert cancelled.status_code in (200, 202) and cancelled.parsed.cancel_requested is True
    assert _wait(d, other.id, ("succeeded", "cancelled")).state.value in ("succeeded", "cancelled")

    # Errors, each parsed into the generated error model.
    gone = d.op("cancel_job").sync(job.id, client=c)
    assert isinstance(gone, error) and gone.detail.message == f"job {job.id} already succeeded"
    assert (gone.detail.type_, gone.detail.field) == ("Conflict", "job_id")
    missing = d.op("get_job").sync("0" * 32, client=c)
    assert isinstance(missing, error) and missing.detail.message == f"no job with id {'0' * 32!r}"
    no_leg = d.op("get_leg_trajectory_csv").sync(job.id, 99, client=c)
    assert isinstance(no_leg, error) and "does not exist" in no_leg.detail.message
    unauthorized = d.op("list_jobs").sync(client=d.anonymous)
    assert isinstance(unauthorized, error) and "X-API-Key" in unauthorized.detail.message
    bad = dict(doc, points=[{"id": "p0", "q": [0.0, 0.0, 9.0]}])
    refused = d.op("submit_job").sync(client=c, body=d.model("TaskIn").from_dict(bad))
    assert isinstance(refused, error), refused
    assert isinstance(refused.detail, d.model("ErrorDetail")), refused.detail
    assert (refused.detail.field, refused.detail.index) == ("points[0].q[2]", 0)
    issues = d.op("list_jobs").sync_detailed(client=c, limit=0)
    assert issues.status_code == 422
    assert [i.field for i in issues.parsed.detail.issues] == ["limit"]

    deleted = d.op("delete_robot").sync_detailed(robot.id, client=c)
    assert deleted.status_code == 204
    assert isinstance(d.op("get_robot").sync(robot.id, client=c), error)

    assert d.called == set(_operations(spec)), set(_operations(spec)) - d.called
