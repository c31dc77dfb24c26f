"""Tests of /v1/robots and the health routes (TestClient on a paused app)."""

from __future__ import annotations

import json

import pytest

from app.schemas.planning import EXAMPLE_URDF
from tests.app.conftest import UR5_ARM, UR5_WRIST, Paused


def test_healthz_and_readyz(api: Paused) -> None:
    """Liveness answers ok; readiness checks the store, the manager and the helpers."""
    assert api.client.get("/healthz").json()["status"] == "ok"
    r = api.client.get("/readyz")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ready"
    assert set(body["checks"]) == {"store", "jobs", "helpers", "executor", "planning"}
    assert body["queued"] >= 0


def test_readyz_reports_a_stopped_manager(api: Paused) -> None:
    """A job manager that is not running makes /readyz answer 503 with the reason."""

    class Stopped:
        alive = False

        def warming(self) -> tuple[int, int]:
            return 0, 0

    from app.api.deps import get_manager

    api.app.dependency_overrides[get_manager] = lambda: Stopped()
    r = api.client.get("/readyz")
    assert r.status_code == 503
    assert r.json()["checks"]["jobs"] == "error: the job manager is not running"


def test_readyz_waits_for_the_planning_processes(api: Paused) -> None:
    """While the planning processes warm up, /readyz answers 503 'warming up' and says what it
    waits for; once they are warm, 200."""

    class Warming:
        alive = True

        def __init__(self, ready: int) -> None:
            self.ready = ready

        def warming(self) -> tuple[int, int]:
            return self.ready, 2

    from app.api.deps import get_manager

    api.app.dependency_overrides[get_manager] = lambda: Warming(1)
    r = api.client.get("/readyz")
    assert r.status_code == 503
    assert r.json()["status"] == "warming up"
    assert r.json()["checks"]["planning"].startswith("warming up: 1 of 2 planning processes warm")
    api.app.dependency_overrides[get_manager] = lambda: Warming(2)
    r = api.client.get("/readyz")
    assert r.status_code == 200 and r.json()["status"] == "ready"


def test_builtins_are_listed(api: Paused) -> None:
    """The built-in arm is listed first, with its joints and limits, and can be fetched."""
    r = api.client.get("/v1/robots")
    assert r.status_code == 200
    first = r.json()["robots"][0]
    assert first["id"] == "builtin:arm3" and first["builtin"] is True
    assert first["joint_names"] == ["waist", "shoulder", "elbow"]
    assert first["tau_upper"] == [500.0, 650.0, 260.0]
    one = api.client.get("/v1/robots/builtin:arm3", params={"include_urdf": True}).json()
    assert one["urdf"].lstrip().startswith("<?xml") and one["urdf_bytes"] > 1000
    assert api.client.get("/v1/robots/builtin:nope").status_code == 404


def test_create_get_delete(api: Paused) -> None:
    """POST stores a robot (201, Location, joints, limits); GET finds it; DELETE removes it."""
    body = {"name": "demo", "urdf": EXAMPLE_URDF, "limits": {"j2": {"effort": 40.0}}}
    r = api.client.post("/v1/robots", json=body)
    assert r.status_code == 201, r.text
    robot = r.json()
    rid = robot["id"]
    assert len(rid) == 32 and r.headers["location"] == f"/v1/robots/{rid}"
    assert robot["name"] == "demo" and robot["builtin"] is False
    assert robot["joint_names"] == ["j1", "j2"] and robot["tau_upper"] == [120.0, 40.0]
    assert robot["options"] == {"limits": {"j2": {"effort": 40.0}}}
    assert robot["urdf"] is None
    got = api.client.get(f"/v1/robots/{rid}", params={"include_urdf": "true"}).json()
    assert got["urdf"] == EXAMPLE_URDF and got["fingerprint"] == robot["fingerprint"]
    assert rid in [x["id"] for x in api.client.get("/v1/robots").json()["robots"]]
    assert api.client.delete(f"/v1/robots/{rid}").status_code == 204
    r = api.client.get(f"/v1/robots/{rid}")
    assert r.status_code == 404 and r.json() == {
        "detail": {
            "type": "NotFound",
            "message": f"no robot with id {rid!r}",
            "field": "robot_id",
            "value": rid,
        }
    }
    assert api.client.delete(f"/v1/robots/{rid}").status_code == 404


def test_builtin_cannot_be_deleted(api: Paused) -> None:
    """DELETE of a built-in robot answers 409."""
    r = api.client.delete("/v1/robots/builtin:arm3")
    assert r.status_code == 409
    assert r.json()["detail"]["type"] == "Conflict"
    assert "built-in robot" in r.json()["detail"]["message"]


def test_vendor_urdf_reduced_to_three_axes(api: Paused, ur5_urdf: str) -> None:
    """The UR5 with its wrist locked is a 3-DOF robot named after the URDF."""
    body = {"urdf": ur5_urdf, "active_joints": UR5_ARM, "locked_joints": UR5_WRIST}
    r = api.client.post("/v1/robots", json=body)
    assert r.status_code == 201, r.text
    robot = r.json()
    assert robot["name"] == "ur5" and robot["dof"] == 3 and robot["joint_names"] == UR5_ARM
    assert robot["locked_joints"] == UR5_WRIST


@pytest.mark.parametrize(
    ("body", "field", "message"),
    [
        ({"urdf": "<robot name='x'><link name='a'/></robot>"}, "joints", "no movable joint"),
        ({"urdf": "<robot><link"}, "urdf", "not well-formed XML"),
        (
            {"urdf": '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "b">]><robot/>'},
            "urdf",
            "must not contain a DTD",
        ),
        ({"urdf": EXAMPLE_URDF, "active_joints": ["j9"]}, "active_joints", "j9"),
        ({"urdf": EXAMPLE_URDF, "limits": {"nope": {"effort": 1.0}}}, "limits.nope", "unknown"),
        ({"urdf": EXAMPLE_URDF, "limits": {"j1": {"lower": 1.0, "upper": -1.0}}}, "limits.j1", ""),
    ],
)
def test_bad_robots_are_422_with_planner_detail(
    api: Paused, body: dict[str, object], field: str, message: str
) -> None:
    """Unusable URDFs and options answer 422 with the planner's structured detail."""
    r = api.client.post("/v1/robots", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail["type"] in ("RobotModelError", "UrdfParseError")
    assert detail.get("field", "").startswith(field), detail
    assert message in detail["message"]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"urdf": "/etc/passwd"}, "urdf"),  # a path: never read
        ({}, "urdf"),
        ({"urdf": EXAMPLE_URDF, "limits": {"j1": {"effort": -3.0}}}, "limits.j1.effort"),
        ({"urdf": EXAMPLE_URDF, "colour": "red"}, "colour"),
        ({"urdf": EXAMPLE_URDF, "locked_joints": {"j1": "x"}}, "locked_joints.j1"),
    ],
)
def test_bad_bodies_are_422_with_field_path(
    api: Paused, body: dict[str, object], field: str
) -> None:
    """Schema violations answer 422 naming the field path."""
    r = api.client.post("/v1/robots", json=body)
    assert r.status_code == 422, r.text
    fields = [i["field"] for i in r.json()["detail"]["issues"]]
    assert any(f.startswith(field) for f in fields), fields


def test_urdf_too_large_is_413(api: Paused) -> None:
    """A URDF over CYCLETIME_MAX_URDF_BYTES answers 413 naming the bound."""
    api.override(max_urdf_bytes=500)
    r = api.client.post("/v1/robots", json={"urdf": EXAMPLE_URDF})
    assert r.status_code == 413
    assert "CYCLETIME_MAX_URDF_BYTES" in r.json()["detail"]["message"]


def test_undecodable_text_is_422_not_500(api: Paused) -> None:
    """Lone surrogates (valid JSON escapes, invalid text) anywhere in a body give a 422."""
    for body in (
        {"urdf": EXAMPLE_URDF, "locked_joints": {"KEY": 1.0}},
        {"urdf": EXAMPLE_URDF, "limits": {"KEY": {"effort": 1.0}}},
        {"urdf": EXAMPLE_URDF, "name": "KEY"},
        {"urdf": EXAMPLE_URDF.replace("demo2", "KEY")},
    ):
        raw = json.dumps(body).replace("KEY", "\\ud800")
        r = api.client.post("/v1/robots", content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 422, raw[:80]


def test_urdf_file_is_refused_naming_the_field(api: Paused) -> None:
    """POST /v1/robots with a urdf_file (even of a file that exists on the server) is a 422
    naming urdf_file and saying the API takes the URDF text; the file is never read."""
    r = api.client.post("/v1/robots", json={"urdf_file": "/etc/hostname"})
    assert r.status_code == 422, r.text
    issues = {i["field"]: i for i in r.json()["detail"]["issues"]}
    assert issues["urdf_file"]["type"] == "urdf_file_not_accepted"
    assert "does not read files on the server" in issues["urdf_file"]["msg"]
    assert "URDF text as 'urdf'" in issues["urdf_file"]["msg"]
    r = api.client.post("/v1/robots", json={"urdf": EXAMPLE_URDF, "urdf_file": "x.urdf"})
    assert r.status_code == 422
    assert [i["field"] for i in r.json()["detail"]["issues"]] == ["urdf_file"]


@pytest.mark.parametrize("content_type", ["application/x-www-form-urlencoded", "text/plain"])
def test_non_json_bodies_are_415_naming_the_content_type(api: Paused, content_type: str) -> None:
    """A robot sent as form data or plain text is a 415 naming the content type and saying the
    route takes application/json (documented in the OpenAPI schema); JSON is still a 201."""
    body = json.dumps({"urdf": EXAMPLE_URDF}).encode()
    r = api.client.post("/v1/robots", content=body, headers={"content-type": content_type})
    assert r.status_code == 415, r.text
    detail = r.json()["detail"]
    assert (detail["type"], detail["field"], detail["value"]) == (
        "UnsupportedMediaType",
        "Content-Type",
        content_type,
    )
    assert repr(content_type) in detail["message"] and "application/json" in detail["message"]
    assert "415" in api.app.openapi()["paths"]["/v1/robots"]["post"]["responses"]
    r = api.client.post("/v1/robots", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 201, r.text
