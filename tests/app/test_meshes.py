"""Stored meshes and robot mesh bundles: ``/v1/meshes``, tasks naming meshes by ``mesh_id``,
``POST /v1/robots`` with a ``mesh_bundle``, and jobs that plan with them."""

from __future__ import annotations

import base64
import hashlib
import json
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from tests.app._meshes import (
    ascii_stl,
    binary_stl,
    box_triangles,
    obj_text,
    ur5_bundle_files,
    ur5_tar_gz,
    ur5_urdf_text,
    ur5_zip,
    zip_of,
)
from tests.app.conftest import Paused, make_settings
from tests.helpers import wait_job

STL = {"content-type": "model/stl"}
UR5_Q = [
    {"id": "a", "q": [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]},
    {"id": "b", "q": [0.8, -1.2, 1.5, -1.9, -1.57, 0.0]},
    {"id": "c", "q": [-0.8, -1.0, 1.3, -1.9, -1.57, 0.0]},
]
"""Three joint configurations of a UR5 around a block at x = 0.45 m (no IK: a quick plan)."""
MESHED_LINKS = {"base_link", "shoulder_link", "upper_arm_link", "forearm_link",
                "wrist_1_link", "wrist_2_link", "wrist_3_link"}  # fmt: skip
"""The UR5's links whose <collision> is an STL mesh."""
CHEAP_CELL: dict[str, Any] = {
    "sequencer": {"seed": 0, "generations": 10, "no_improvement_generations": 5},
    "transfer": {
        "max_evaluations": 12,
        "search_intervals": 40,
        "polish_evaluations": 0,
        "timing": {"n_intervals": 40},
    },
}


def _upload(client: TestClient, data: bytes, headers: dict[str, str] | None = None,
            **params: str) -> Any:  # fmt: skip
    return client.post("/v1/meshes", content=data, headers=headers or STL, params=params)


def _detail(r: Any) -> dict[str, Any]:
    return dict(r.json()["detail"])


# --------------------------------------------------------------------------------- uploads


@pytest.mark.parametrize(
    ("data", "headers", "params", "fmt", "triangles"),
    [
        (binary_stl(), STL, {}, "stl", 12),
        (ascii_stl(), {"content-type": "application/sla"}, {}, "stl", 12),
        (obj_text(), {"content-type": "model/obj"}, {}, "obj", 12),
        (obj_text((0.3, 0.3, 0.3)), {"content-type": "application/octet-stream"}, {}, "obj", 12),
        (ascii_stl(box_triangles((0.5, 0.5, 0.5))), {"content-type": "text/plain"},
         {"format": "stl"}, "stl", 12),
    ],
)  # fmt: skip
def test_upload_mesh(
    api: Paused,
    data: bytes,
    headers: dict[str, str],
    params: dict[str, str],
    fmt: str,
    triangles: int,
) -> None:
    """An STL (binary, ASCII) or OBJ upload answers 201 with its SHA-256 as id, its format,
    counts and bounds; the same bytes again answer 200 with the same id; it is listed and read
    back by id."""
    r = _upload(api.client, data, headers, name="block", **params)
    assert r.status_code in (200, 201), r.text
    body = r.json()
    assert body["mesh_id"] == hashlib.sha256(data).hexdigest()
    assert r.headers["location"] == f"/v1/meshes/{body['mesh_id']}"
    assert body["format"] == fmt
    assert body["triangles"] == triangles
    assert body["bytes"] == len(data)
    lo, hi = body["bounds_m"]
    assert all(a < b for a, b in zip(lo, hi, strict=True))
    again = _upload(api.client, data, headers, **params)
    assert again.status_code == 200, again.text
    assert again.json()["mesh_id"] == body["mesh_id"]
    assert again.json()["name"] == body["name"]  # the first upload's record is kept
    got = api.client.get(f"/v1/meshes/{body['mesh_id']}")
    assert got.status_code == 200 and got.json() == body
    listed = api.client.get("/v1/meshes", params={"limit": 500}).json()
    assert body["mesh_id"] in [m["mesh_id"] for m in listed["meshes"]]
    assert listed["total"] >= 1


def test_binary_stl_bounds(api: Paused) -> None:
    """The bounds are the box's corners."""
    body = _upload(api.client, binary_stl(box_triangles((0.2, 0.4, 0.6)))).json()
    assert body["bounds_m"] == [pytest.approx([-0.1, -0.2, -0.3]), pytest.approx([0.1, 0.2, 0.3])]


def test_list_meshes_pages(api: Paused) -> None:
    """limit and offset page the listing (most recent first)."""
    for k in range(3):
        _upload(api.client, binary_stl(box_triangles((0.1 + 0.01 * k, 0.1, 0.1))))
    first = api.client.get("/v1/meshes", params={"limit": 2}).json()
    second = api.client.get("/v1/meshes", params={"limit": 2, "offset": 2}).json()
    assert len(first["meshes"]) == 2 and first["limit"] == 2
    ids = [m["mesh_id"] for m in first["meshes"] + second["meshes"]]
    assert len(ids) == len(set(ids))
    assert api.client.get("/v1/meshes", params={"limit": 0}).status_code == 422


def test_unknown_mesh_is_404(api: Paused) -> None:
    r = api.client.get("/v1/meshes/" + "0" * 64)
    assert r.status_code == 404
    assert _detail(r)["field"] == "mesh_id"
    assert api.client.delete("/v1/meshes/" + "0" * 64).status_code == 404


def test_delete_mesh_unless_a_job_uses_it(api: Paused) -> None:
    """A mesh named by a queued job cannot be deleted (409); an unused one can (204, then
    404)."""
    used = _upload(api.client, binary_stl(box_triangles((0.11, 0.12, 0.13)))).json()["mesh_id"]
    task = {
        "robot": {"builtin": "ur5"},
        "points": UR5_Q,
        "cell": [{"name": "jig", "type": "mesh", "mesh_id": used, "xyz": [0.45, 0, 0]}],
        "options": CHEAP_CELL,
    }
    r = api.client.post("/v1/jobs", json=task)
    assert r.status_code == 202, r.text
    refused = api.client.delete(f"/v1/meshes/{used}")
    assert refused.status_code == 409
    assert r.json()["id"] in _detail(refused)["message"]
    free = _upload(api.client, binary_stl(box_triangles((0.31, 0.1, 0.1)))).json()["mesh_id"]
    assert api.client.delete(f"/v1/meshes/{free}").status_code == 204
    assert api.client.get(f"/v1/meshes/{free}").status_code == 404


@pytest.mark.parametrize(
    ("data", "headers", "params", "status", "field", "words"),
    [
        (b"", STL, {}, 422, "body", "empty"),
        (b"   \n", STL, {}, 422, "body", "empty"),
        (binary_stl([[(0, 0, 0), (1, 0, 0), (math.nan, 1, 0)]]), STL, {}, 422, "body",
         "non-finite"),
        (ascii_stl([[(0, 0, 0), (1, 0, 0), (0, math.inf, 0)]]), STL, {}, 422, "body",
         "non-finite"),
        (b"solid x\n facet normal 0 0 0\n outer loop\n vertex 1 2\n", STL, {}, 422, "body",
         "malformed"),
        (binary_stl(count=1000), STL, {}, 422, "body", "truncated"),
        (b"\x89PNG\r\n\x1a\n" + bytes(200), {"content-type": "application/octet-stream"}, {},
         422, "body", "no triangle"),
        (b"hello, world", {"content-type": "application/octet-stream"}, {}, 422, "body",
         "neither an STL nor an OBJ"),
        (b"v 0 0 0\nv 1 0 0\nf 1 2 3\n", {"content-type": "model/obj"}, {}, 422, "body",
         "refers to no vertex"),
        (binary_stl(), {"content-type": "application/json"}, {}, 415, "Content-Type",
         "unsupported content type"),
        (binary_stl(), {"content-type": "image/png"}, {}, 415, "Content-Type", "model/stl"),
        (binary_stl(), STL, {"format": "ply"}, 415, "format", "not one of stl, obj"),
    ],
)  # fmt: skip
def test_bad_uploads(
    api: Paused,
    data: bytes,
    headers: dict[str, str],
    params: dict[str, str],
    status: int,
    field: str,
    words: str,
) -> None:
    """Bad meshes get a 4xx in the one error body naming the field and the reason."""
    r = _upload(api.client, data, headers, **params)
    assert r.status_code == status, r.text
    detail = _detail(r)
    assert detail["field"] == field
    assert words in detail["message"]


def test_triangle_bound(api: Paused) -> None:
    """More triangles than CYCLETIME_MAX_MESH_TRIANGLES: 422 saying so."""
    api.override(max_mesh_triangles=10)
    r = _upload(api.client, binary_stl())
    assert r.status_code == 422
    assert "more than the 10 allowed" in _detail(r)["message"]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """A paused app with a mesh bound of 1,000 bytes (the body limit is set at start)."""
    settings = make_settings(
        tmp_path_factory.mktemp("small"), concurrent_jobs=0, max_mesh_bytes=1_000
    )
    with TestClient(create_app(settings)) as client:
        yield client


def test_mesh_size_bound(small: TestClient) -> None:
    """A mesh over CYCLETIME_MAX_MESH_BYTES is a 413 before its body is read (declared size)
    or as soon as the count passes the bound (a chunked body); the JSON bound does not apply
    to uploads (a 684-byte STL passes, a binary one has commas)."""
    big = binary_stl(box_triangles() * 2)  # 1,284 bytes
    r = _upload(small, big)
    assert r.status_code == 413
    assert _detail(r)["field"] == "body"
    assert "CYCLETIME_MAX_MESH_BYTES" in _detail(r)["message"]

    def chunks() -> Iterator[bytes]:
        for k in range(0, len(big), 100):
            yield big[k : k + 100]

    r = small.post("/v1/meshes", content=chunks(), headers=STL)
    assert r.status_code == 413
    assert "CYCLETIME_MAX_MESH_BYTES" in _detail(r)["message"]
    assert _upload(small, binary_stl()).status_code == 201


def test_meshes_and_bundles_survive_a_restart(tmp_path: Path) -> None:
    """A stored mesh and a robot's bundle are there after the service restarts on the same data
    directory (the mesh in SQLite, the bundle's files under bundles/)."""
    settings = make_settings(tmp_path, concurrent_jobs=0)
    with TestClient(create_app(settings)) as client:
        mesh = _upload(client, obj_text(), {"content-type": "model/obj"}).json()
        robot = client.post("/v1/robots", json=_robot_body(ur5_zip())).json()
    with TestClient(create_app(settings)) as client:
        assert client.get(f"/v1/meshes/{mesh['mesh_id']}").json() == mesh
        again = client.get(f"/v1/robots/{robot['id']}").json()
        assert again["mesh_bundle"]["id"] == robot["mesh_bundle"]["id"]
        assert (settings.bundles_dir / again["mesh_bundle"]["id"]).is_dir()
        r = client.post("/v1/jobs", json={"robot": {"id": robot["id"]}, "points": UR5_Q,
                                          "cell": [{"name": "m", "type": "mesh",
                                                    "mesh_id": mesh["mesh_id"],
                                                    "xyz": [0.45, 0, 0]}]})  # fmt: skip
        assert r.status_code == 202, r.text
        assert client.delete(f"/v1/robots/{robot['id']}").status_code == 204
        # a queued job uses the bundle: its files stay until no job or robot needs them
        assert (settings.bundles_dir / again["mesh_bundle"]["id"]).is_dir()


def test_deleting_the_last_robot_of_a_bundle_deletes_its_files(api: Paused) -> None:
    files = {"pkg/meshes/base.stl": binary_stl(box_triangles((0.2, 0.2, 0.2)))}
    urdf = (
        '<?xml version="1.0"?><robot name="one"><link name="base_link"><collision><geometry>'
        '<mesh filename="package://pkg/meshes/base.stl"/></geometry></collision></link>'
        '<joint name="j" type="revolute"><parent link="base_link"/><child link="arm"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
        '<link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" '
        'iyy="0.01" iyz="0" izz="0.01"/></inertial></link></robot>'
    )
    body = {"urdf": urdf, "mesh_bundle": base64.b64encode(zip_of(files)).decode()}
    first, second = (api.client.post("/v1/robots", json=body).json() for _ in range(2))
    assert first["mesh_bundle"]["checked_links"] == ["base_link"]
    folder = api.settings.bundles_dir / first["mesh_bundle"]["id"]
    assert second["mesh_bundle"]["id"] == first["mesh_bundle"]["id"]
    assert api.client.delete(f"/v1/robots/{first['id']}").status_code == 204
    assert folder.is_dir()  # the second robot still uses it
    assert api.client.delete(f"/v1/robots/{second['id']}").status_code == 204
    assert not folder.exists()


# --------------------------------------------------------------------------- tasks by mesh_id


def _jig_task(mesh_id: str, **robot: Any) -> dict[str, Any]:
    return {
        "robot": {"builtin": "ur5", **robot},
        "points": UR5_Q,
        "cell": [
            {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": -0.3},
            {"name": "jig", "type": "mesh", "mesh_id": mesh_id, "xyz": [0.45, 0.0, 0.0]},
        ],
        "options": CHEAP_CELL,
    }


def test_unknown_mesh_id_names_the_field(api: Paused) -> None:
    """A mesh_id that names no stored mesh: 422 naming the field path and the id."""
    bad = "f" * 64
    r = api.client.post("/v1/jobs", json=_jig_task(bad))
    assert r.status_code == 422
    d = _detail(r)
    assert d["field"] == "cell[1].mesh_id" and d["value"] == bad
    assert "POST /v1/meshes" in d["message"]
    known = _upload(api.client, binary_stl()).json()["mesh_id"]
    tool = [{"type": "mesh", "mesh_id": bad}]
    r = api.client.post("/v1/jobs", json=_jig_task(known, tool_geometry=tool))
    assert r.status_code == 422
    assert _detail(r)["field"] == "robot.tool_geometry[0].mesh_id"


def test_the_check_uses_the_real_mesh(api: Paused) -> None:
    """The submission check reads the stored mesh itself: two blocks either side of the robot,
    whose bounding box holds the robot's base, are clear of its configurations (202); one block
    over the base collides (422 naming the points and the bodies)."""

    def shifted(dx: float) -> list[Any]:
        return [tuple((p[0] + dx, p[1], p[2]) for p in t) for t in box_triangles()]

    two = _upload(api.client, binary_stl(shifted(0.6) + shifted(-0.6))).json()["mesh_id"]
    doc = _jig_task(two)
    doc["cell"][1]["xyz"] = [0.0, 0.0, 0.0]
    assert api.client.post("/v1/jobs", json=doc).status_code == 202
    one = _upload(api.client, binary_stl(shifted(0.0))).json()["mesh_id"]
    doc["cell"][1]["mesh_id"] = one
    r = api.client.post("/v1/jobs", json=doc)
    assert r.status_code == 422
    assert "collides" in _detail(r)["message"] and "jig" in _detail(r)["message"]


@pytest.mark.parametrize("where", ["cell", "tool"])
def test_mesh_file_is_refused(api: Paused, where: str) -> None:
    """A mesh 'file' stays refused: the service reads no files; the message says to upload it
    with POST /v1/meshes (and no longer that uploads are not available)."""
    mesh = {"type": "mesh", "file": "jig.stl"}
    doc = _jig_task("x")
    if where == "cell":
        doc["cell"][1] = {"name": "jig", **mesh}
    else:
        doc["robot"]["tool_geometry"] = [mesh]
    r = api.client.post("/v1/jobs", json=doc)
    assert r.status_code == 422
    message = _detail(r)["message"]
    assert "POST /v1/meshes" in message and "not available" not in message


def test_stored_task_keeps_the_mesh_id(api: Paused) -> None:
    """The job's task document names the mesh by id (self-describing, content-addressed),
    with the object's scale and pose; a tool mesh too."""
    mid = _upload(api.client, binary_stl(box_triangles((0.05, 0.05, 0.2)))).json()["mesh_id"]
    tool = [{"name": "gun", "type": "mesh", "mesh_id": mid, "scale": 0.5}]
    r = api.client.post("/v1/jobs", json=_jig_task(mid, tool_geometry=tool))
    assert r.status_code == 202, r.text
    task = api.store.get_task(r.json()["id"])
    assert task is not None
    assert task["cell"][1]["mesh_id"] == mid and task["cell"][1]["xyz"] == [0.45, 0.0, 0.0]
    assert task["robot"]["tool_geometry"][0]["mesh_id"] == mid
    assert task["robot"]["tool_geometry"][0]["scale"] == 0.5


# ------------------------------------------------------------------------------------ bundles


def _robot_body(bundle: bytes | None, **extra: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"name": "ur5 vendor", "urdf": ur5_urdf_text(), **extra}
    if bundle is not None:
        body["mesh_bundle"] = base64.b64encode(bundle).decode()
    return body


@pytest.mark.parametrize("kind", ["zip", "tar.gz"])
def test_robot_with_bundle(api: Paused, kind: str) -> None:
    """The vendor UR5 with its collision meshes as a zip or a tar.gz: stored, every
    <collision> mesh found (the 7 meshed links checked), other files skipped; its folder is
    content-addressed (the same files in either archive give the same bundle id)."""
    readme = {"example-robot-data/README.md": b"not a mesh"} if kind == "zip" else {}
    archive = ur5_zip(readme) if kind == "zip" else ur5_tar_gz()
    r = api.client.post("/v1/robots", json=_robot_body(archive))
    assert r.status_code == 201, r.text
    bundle = r.json()["mesh_bundle"]
    assert sorted(bundle["files"]) == sorted(ur5_bundle_files())
    assert set(bundle["checked_links"]) >= MESHED_LINKS  # and ee_link, a box
    assert bundle["bytes"] == sum(len(b) for b in ur5_bundle_files().values())
    assert bundle["skipped"] == (["example-robot-data/README.md"] if readme else [])
    folder = api.settings.bundles_dir / bundle["id"]
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*.stl")) == sorted(
        bundle["files"]
    )
    got = api.client.get(f"/v1/robots/{r.json()['id']}").json()["mesh_bundle"]
    assert got["id"] == bundle["id"] and got["files"] == bundle["files"]
    other = api.client.post("/v1/robots", json=_robot_body(ur5_tar_gz() if kind == "zip"
                                                           else ur5_zip()))  # fmt: skip
    assert other.json()["mesh_bundle"]["id"] == bundle["id"]


def test_robot_without_bundle_is_unchanged(api: Paused) -> None:
    """A robot stored without a bundle answers as before (no mesh_bundle)."""
    r = api.client.post("/v1/robots", json=_robot_body(None))
    assert r.status_code == 201, r.text
    assert r.json()["mesh_bundle"] is None


def test_bundle_missing_a_collision_mesh(api: Paused) -> None:
    """A bundle without one of the URDF's collision meshes: 422 naming the link and the
    file; nothing is stored (no robot, no folder left)."""
    files = ur5_bundle_files()
    gone = next(p for p in files if p.endswith("forearm.stl"))
    del files[gone]
    before = set(api.settings.bundles_dir.glob("*")) if api.settings.bundles_dir.exists() else set()
    n = len(api.client.get("/v1/robots").json()["robots"])
    r = api.client.post("/v1/robots", json=_robot_body(zip_of(files)))
    assert r.status_code == 422, r.text
    d = _detail(r)
    assert d["field"] == "mesh_bundle"
    assert "forearm_link" in d["message"] and "forearm.stl" in d["message"]
    assert "not found" in d["message"]
    assert str(api.settings.data_dir) not in d["message"]  # no server path
    assert len(api.client.get("/v1/robots").json()["robots"]) == n
    assert set(api.settings.bundles_dir.glob("*")) == before


def test_bundle_with_a_dae_collision_mesh(api: Paused) -> None:
    """A <collision> mesh the planner does not read (COLLADA): 422 naming link and file."""
    urdf = ur5_urdf_text().replace("collision/wrist2.stl", "collision/wrist2.dae", 1)
    body = _robot_body(ur5_zip({"example-robot-data/robots/ur_description/meshes/ur5/"
                                "collision/wrist2.dae": b"<COLLADA/>"}), urdf=urdf)  # fmt: skip
    r = api.client.post("/v1/robots", json=body)
    assert r.status_code == 422, r.text
    d = _detail(r)
    assert d["field"] == "mesh_bundle" and d["value"].endswith("wrist2.dae")
    assert "wrist_2_link" in d["message"] and ".dae" in d["message"]


def test_bundle_is_not_base64(api: Paused) -> None:
    r = api.client.post("/v1/robots", json=_robot_body(None, mesh_bundle="not base64!"))
    assert r.status_code == 422
    assert _detail(r)["field"] == "mesh_bundle" and "base64" in _detail(r)["message"]


def test_robot_task_package_dirs_stays_refused(api: Paused) -> None:
    """A task still cannot name server folders: the message points at mesh bundles."""
    doc = _jig_task("x", package_dirs=["/etc"])
    r = api.client.post("/v1/jobs", json=doc)
    assert r.status_code == 422
    assert "mesh_bundle" in r.text and "not available" not in r.text


# ------------------------------------------------------------------------------- jobs that plan


@pytest.fixture(scope="module")
def running(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """An app with a running job manager (one planning process, no small-job lane)."""
    settings = make_settings(tmp_path_factory.mktemp("running"), small_job_lane=False)
    with TestClient(create_app(settings)) as client:
        yield client


def _view(client: TestClient, job_id: str) -> dict[str, Any]:
    """The scene data of a job's 3-D page."""
    r = client.get(f"/v1/jobs/{job_id}/view")
    assert r.status_code == 200, r.text
    m = re.search(r'<script type="application/json" id="cycle-data">(.*?)</script>', r.text, re.S)
    assert m is not None
    return dict(json.loads(m.group(1)))


def _planned(client: TestClient, doc: dict[str, Any]) -> dict[str, Any]:
    return _planned_job(client, doc)[1]


def _planned_job(client: TestClient, doc: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """A job of ``doc`` run to success: its id and result."""
    r = client.post("/v1/jobs", json=doc)
    assert r.status_code == 202, r.text
    job = wait_job(client, r.json()["id"], timeout_s=600.0)
    assert job["state"] == "succeeded", job
    return job["id"], dict(client.get(f"/v1/jobs/{job['id']}/result").json())


def test_job_with_a_cell_mesh(running: TestClient) -> None:
    """A job whose cell holds a stored mesh by id plans with it: every leg keeps the margin
    and the clearance's closest body is the mesh."""
    mid = _upload(running, binary_stl(box_triangles((0.1, 0.1, 0.1)))).json()["mesh_id"]
    job_id, result = _planned_job(running, _jig_task(mid))
    c = result["collision"]
    assert c["clear"] and result["verified"]
    assert "jig" in c["closest_pair"]
    assert c["min_clearance_m"] >= c["margin_m"]
    assert set(c["points_on"].values()) == {"jig"}
    # The job's 3-D page draws the stored mesh (12 triangles of the box) beside the floor.
    page = _view(running, job_id)
    parts = {p["name"]: p for p in page["cell"]}
    assert parts["jig"]["type"] == "mesh" and parts["jig"]["n_triangles"] == 12
    assert parts["floor"]["type"] == "plane"


def test_job_on_a_robot_with_its_bundle(running: TestClient, tmp_path: Path) -> None:
    """The vendor UR5 stored with its collision meshes: a cell job on it checks every link
    that has a <collision> mesh (only the frames without one are unchecked), and a robot
    stored without the bundle cannot find them."""
    r = running.post("/v1/robots", json=_robot_body(ur5_zip()))
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    doc = {
        "robot": {"id": rid},
        "points": UR5_Q,
        "cell": [{"name": "block", "type": "box", "size": [0.1, 0.1, 0.1], "xyz": [0.45, 0, 0]}],
        "options": CHEAP_CELL,
    }
    job_id, result = _planned_job(running, doc)
    c = result["collision"]
    assert c["clear"] and result["verified"]
    assert not MESHED_LINKS & set(c["unchecked_links"])
    assert set(c["unchecked_links"]) <= {"base", "tool0", "world", "ee_link"}
    # Its 3-D page draws the robot from the bundle's meshes, not as capsules.
    page = _view(running, job_id)
    assert page["geometry"] in {"visual meshes", "collision shapes"}, page.get("notes")
    drawn = [p for p in page["robot_parts"] if p["type"] == "mesh"]
    assert len(drawn) >= len(MESHED_LINKS) and all(p["n_triangles"] > 0 for p in drawn)

    bare = running.post("/v1/robots", json=_robot_body(None)).json()["id"]
    r = running.post("/v1/jobs", json={**doc, "robot": {"id": bare}})
    if r.status_code == 202:  # refused by the run, not at submission
        job = wait_job(running, r.json()["id"], timeout_s=600.0)
        assert job["state"] == "failed"
        message = job["error"]["message"]
    else:
        assert r.status_code == 422
        message = _detail(r)["message"]
    assert "base_link" in message and "base.stl" in message and "not found" in message
    assert "mesh_bundle" in message
