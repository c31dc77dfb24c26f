"""Tests of /v1/jobs on a paused app: submission, status, results, legs, plot, cancel, errors."""

from __future__ import annotations

import copy
import csv
import io
import json
import math
from typing import Any

import numpy as np
import pytest

import planner
from app.jobs.models import JobState
from app.schemas.planning import EXAMPLE_AXIS_TASK, EXAMPLE_TASK, EXAMPLE_URDF
from tests.app.conftest import Paused
from tests.helpers import submit_job


def _task(**changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(EXAMPLE_TASK)
    doc.update(changes)
    return doc


def test_submit_queues_the_job(api: Paused, example_task: dict[str, Any]) -> None:
    """202 with the job's id and Location; it is queued, its task stored with defaults filled."""
    r = api.client.post("/v1/jobs", json=EXAMPLE_TASK)
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert len(job["id"]) == 32
    assert job["state"] == "queued" and job["stage"] is None and job["attempt"] == 0
    progress = job["progress"]
    assert (progress["pairs_done"], progress["pairs_total"], progress["fraction"]) == (0, 0, 0.0)
    assert progress["stage"] == "queued" and progress["eta_s"] is None
    assert job["name"] == "four holes" and job["robot"] == "arm3" and job["n_points"] == 4
    assert job["error"] is None and job["created_at"].endswith("Z")
    assert api.store.get_task(job["id"]) == example_task
    status = api.client.get(f"/v1/jobs/{job['id']}").json()
    assert status == job


def test_stored_robot_is_snapshotted(api: Paused) -> None:
    """A job naming a stored robot gets a copy of its URDF and options."""
    rid = api.client.post(
        "/v1/robots", json={"name": "demo2", "urdf": EXAMPLE_URDF, "tool_frame": "tool0"}
    ).json()["id"]
    doc = _task(robot={"id": rid}, points=[{"id": "a", "q": [0.1, 0.2]}, {"id": "b", "q": [1, 1]}])
    doc.pop("start")
    job = submit_job(api.client, doc)
    assert job["robot_id"] == rid and job["robot"] == "demo2"
    api.client.delete(f"/v1/robots/{rid}")
    robot = api.store.get_task(job["id"])["robot"]  # type: ignore[index]
    assert robot == {"urdf": EXAMPLE_URDF, "tool_frame": "tool0", "name": "demo2"}


def test_builtin_by_id(api: Paused) -> None:
    """{"id": "builtin:arm3"} names the built-in arm."""
    job = submit_job(api.client, _task(robot={"id": "builtin:arm3"}))
    assert job["robot_id"] == "builtin:arm3"
    assert api.store.get_task(job["id"])["robot"] == {"builtin": "arm3"}  # type: ignore[index]


def test_list_jobs(api: Paused) -> None:
    """Most recent first, with a limit and a state filter."""
    a, b = submit_job(api.client, EXAMPLE_TASK), submit_job(api.client, EXAMPLE_TASK)
    jobs = api.client.get("/v1/jobs", params={"limit": 2}).json()["jobs"]
    assert [j["id"] for j in jobs] == [b["id"], a["id"]]
    done = api.client.get("/v1/jobs", params={"state": "succeeded"}).json()["jobs"]
    assert api.finished_id in [j["id"] for j in done]
    assert all(j["state"] == "succeeded" for j in done)
    assert api.client.get("/v1/jobs", params={"state": "bogus"}).status_code == 422
    assert api.client.get("/v1/jobs", params={"limit": 0}).status_code == 422


def test_unknown_job_is_404(api: Paused) -> None:
    """Every job route answers 404 for an unknown id."""
    jid = "0" * 32
    for path in ("", "/result", "/legs/0/trajectory", "/plot.png"):
        r = api.client.get(f"/v1/jobs/{jid}{path}")
        assert r.status_code == 404, path
        assert r.json() == {
            "detail": {
                "type": "NotFound",
                "message": f"no job with id {jid!r}",
                "field": "job_id",
                "value": jid,
            }
        }
    assert api.client.delete(f"/v1/jobs/{jid}").status_code == 404


def test_unfinished_job_has_no_result(api: Paused) -> None:
    """Result, legs and plot answer 409 while the job is queued."""
    jid = submit_job(api.client, EXAMPLE_TASK)["id"]
    for path in ("/result", "/legs/0/trajectory", "/plot.png"):
        r = api.client.get(f"/v1/jobs/{jid}{path}")
        assert r.status_code == 409
        assert r.json()["detail"] == {
            "type": "Conflict",
            "message": f"job {jid} is queued: it has no result",
            "field": "job_id",
            "value": jid,
        }


def test_cancel_queued(api: Paused) -> None:
    """A queued job is cancelled at once (200); cancelling again is harmless; no result."""
    jid = submit_job(api.client, EXAMPLE_TASK)["id"]
    r = api.client.delete(f"/v1/jobs/{jid}")
    assert r.status_code == 200
    assert r.json()["state"] == "cancelled" and r.json()["finished_at"] is not None
    assert api.client.delete(f"/v1/jobs/{jid}").json()["state"] == "cancelled"
    assert api.client.get(f"/v1/jobs/{jid}/result").status_code == 409


def test_cancel_finished_is_409(api: Paused) -> None:
    """A succeeded job cannot be cancelled."""
    r = api.client.delete(f"/v1/jobs/{api.finished_id}")
    assert r.status_code == 409
    assert r.json()["detail"]["message"] == f"job {api.finished_id} already succeeded"


def test_result(api: Paused) -> None:
    """The result document is served as stored."""
    r = api.client.get(f"/v1/jobs/{api.finished_id}/result")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    assert r.json() == json.loads(json.dumps(api.result))


def test_leg_trajectory_json(api: Paused) -> None:
    """Leg k sampled every dt: both ends, shapes (m, n_dof), at rest at the ends, in the limits."""
    leg = api.result["legs"][1]
    r = api.client.get(f"/v1/jobs/{api.finished_id}/legs/1/trajectory", params={"dt": 0.01})
    assert r.status_code == 200, r.text
    tr = r.json()
    assert (tr["leg"], tr["from"], tr["to"]) == (1, leg["from"], leg["to"])
    assert tr["joint_names"] == ["waist", "shoulder", "elbow"] and tr["dt_s"] == 0.01
    t = np.array(tr["t"])
    assert t[0] == 0.0 and math.isclose(t[-1], leg["duration_s"], rel_tol=1e-12)
    assert math.isclose(tr["duration_s"], leg["duration_s"])
    assert (
        len(t) == math.floor(leg["duration_s"] / 0.01) + 2
        or len(t) == math.ceil(leg["duration_s"] / 0.01) + 1
    )
    for key in ("q", "qd", "qdd", "tau"):
        assert np.array(tr[key]).shape == (len(t), 3), key
    q = np.array(tr["q"])
    np.testing.assert_allclose(q[0], leg["q_from"], atol=1e-12)
    np.testing.assert_allclose(q[-1], leg["q_to"], atol=1e-9)
    np.testing.assert_allclose(np.array(tr["qd"])[[0, -1]], 0.0, atol=1e-9)
    tau_max = np.abs(np.array(tr["tau"])).max(axis=0)
    assert np.all(tau_max <= np.array([500.0, 650.0, 260.0]) * 1.005)


def test_leg_trajectory_csv(api: Paused) -> None:
    """Accept: text/csv (or ?format=csv) gives the same samples as CSV with a header."""
    url = f"/v1/jobs/{api.finished_id}/legs/0/trajectory"
    js = api.client.get(url, params={"dt": 0.02}).json()
    r = api.client.get(url, params={"dt": 0.02}, headers={"Accept": "text/csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0][:4] == ["t_s", "q_waist", "q_shoulder", "q_elbow"]
    assert rows[0][-1] == "tau_elbow" and len(rows[0]) == 13
    assert len(rows) - 1 == len(js["t"])
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 0], js["t"])
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 10:], js["tau"])
    assert api.client.get(url, params={"dt": 0.02, "format": "csv"}).text == r.text


def test_leg_trajectory_errors(api: Paused) -> None:
    """A leg out of range is 404; dt out of bounds or too many samples is 422."""
    url = f"/v1/jobs/{api.finished_id}/legs"
    n = len(api.result["legs"])
    r = api.client.get(f"{url}/{n}/trajectory")
    assert r.status_code == 404
    assert r.json()["detail"] == {
        "type": "NotFound",
        "message": f"leg {n} does not exist: the plan has {n} leg(s), 0 to {n - 1}",
        "field": "k",
        "index": n,
    }
    for dt in (0, -1, 2.0, "x"):
        r = api.client.get(f"{url}/0/trajectory", params={"dt": dt})
        assert r.status_code == 422 and r.json()["detail"]["issues"][0]["field"] == "dt"
        assert r.json()["detail"]["type"] == "ValidationError"
        assert r.json()["detail"]["field"] == "dt"
    assert api.client.get(f"{url}/-1/trajectory").status_code == 422
    api.override(max_trajectory_samples=10)
    r = api.client.get(f"{url}/0/trajectory", params={"dt": 0.001})
    assert r.status_code == 422
    assert "CYCLETIME_MAX_TRAJECTORY_SAMPLES" in r.json()["detail"]["message"]


def test_plot_png(api: Paused) -> None:
    """The plan picture is a PNG, drawn once and then served from the store."""
    r = api.client.get(f"/v1/jobs/{api.finished_id}/plot.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
    assert api.store.get_plot(api.finished_id) == r.content
    assert api.client.get(f"/v1/jobs/{api.finished_id}/plot.png").content == r.content


# ---------------------------------------------------------------------------------------------
# Bad tasks


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"points": []}, "points"),
        ({"points": [{"id": "a", "position": [1.0, 2.0]}]}, "points[0].position"),
        ({"points": [{"id": "a"}]}, "points[0]"),
        ({"points": [{"id": "a", "position": [1, 2, 3], "q": [0, 0, 0]}]}, "points[0]"),
        ({"points": [{"id": "", "q": [0, 0, 0]}]}, "points[0].id"),
        ({"points": [{"id": "a", "q": ["0", 0, 0]}]}, "points[0].q[0]"),
        ({"robot": {}}, "robot"),
        ({"robot": {"builtin": "arm3", "urdf": "<robot/>"}}, "robot"),
        ({"robot": {"id": "builtin:arm3", "tool_frame": "x"}}, "robot"),
        ({"dwell_s": -1}, "dwell_s"),
        ({"return_to_start": "yes"}, "return_to_start"),
        ({"colour": "red"}, "colour"),
        ({"options": {"transfer": {"max_evaluations": 1.5}}}, "options.transfer.max_evaluations"),
        ({"options": {"sequencer": {"seed": True}}}, "options.sequencer.seed"),
        ({"options": {"matrix": {"mode": "sometimes"}}}, "options.matrix.mode"),
        ({"options": {"matrix": {"candidates": 2.5}}}, "options.matrix.candidates"),
        ({"start": {"q": [0, 0, 0], "point": "h1"}}, "start"),
    ],
)
def test_schema_errors_name_the_field(api: Paused, change: dict[str, Any], field: str) -> None:
    """Schema violations are 422 listing each issue with its field path."""
    r = api.client.post("/v1/jobs", json=_task(**change))
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    issues = detail["issues"]
    assert field in [i["field"] for i in issues], issues
    assert all(i["loc"][0] == "body" and i["msg"] for i in issues)
    assert detail["type"] == "ValidationError" and detail["message"].startswith(issues[0]["msg"])
    if len(issues) > 1:
        assert f"(and {len(issues) - 1} more issue" in detail["message"]


@pytest.mark.parametrize(
    ("options", "field", "meant"),
    [
        ({"transfer": {"max_evals": 3}}, "options.transfer.max_evals", "max_evaluations"),
        ({"transfer": {"timing": {"nope": 1}}}, "options.transfer.timing.nope", None),
        ({"matrix": {"k": 5}}, "options.matrix.k", None),
        ({"sequencr": {}}, "options.sequencr", "sequencer"),
        ({"ik": {"polcy": "gtsp"}}, "options.ik.polcy", "policy"),
    ],
)
def test_unknown_options_are_named_as_the_planner_names_them(
    api: Paused, options: dict[str, Any], field: str, meant: str | None
) -> None:
    """An unknown option key is a 422 with the planner's own error, word for word what the
    library (and so the CLI) says: the key's path, the closest name, the allowed names."""
    r = api.client.post("/v1/jobs", json=_task(options=options))
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    with pytest.raises(planner.TaskError) as err:
        planner.PlanOptions.from_dict(options)
    assert detail["type"] == "TaskError"
    assert detail["field"] == field == err.value.field
    assert detail["message"] == err.value.message
    assert "allowed: " in detail["message"]
    if meant is not None:
        assert f"did you mean {meant!r}?" in detail["message"]


def test_nan_and_inf_are_rejected(api: Paused) -> None:
    """JSON extensions NaN / Infinity never reach the planner."""
    body = json.dumps(_task()).replace("0.95", "NaN", 1).replace("0.2", "Infinity", 1)
    r = api.client.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422
    fields = [i["field"] for i in r.json()["detail"]["issues"]]
    assert "points[0].position[0]" in fields and "points[0].position[1]" in fields


def test_malformed_json_is_422(api: Paused) -> None:
    """A body that is not JSON is a 422 pointing at the body."""
    r = api.client.post("/v1/jobs", content=b"{nope", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"]["issues"][0]["type"] == "json_invalid"
    assert r.json()["detail"]["type"] == "ValidationError"
    assert r.json()["detail"]["message"].startswith("the body is not valid JSON")


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        (
            {"points": [{"id": "a", "q": [0, 0, 0]}, {"id": "a", "q": [0, 0.1, 0]}]},
            {"type": "TaskError", "field": "points[1].id", "index": 1},
        ),
        (
            {"points": [{"id": "a", "q": [0, 2.5, 0]}]},
            {"field": "points[0].q[1]", "index": 0, "joint": "shoulder", "value": 2.5},
        ),
        (
            {"points": [{"id": "a", "q": [0, 0]}]},
            {"type": "RobotModelError", "field": "points[0].q", "index": 0},
        ),
        ({"start": {"point": "zz"}}, {"type": "TaskError", "field": "start.point"}),
        ({"start": {"q": [9.0, 0, 0]}}, {"field": "start.q[0]", "joint": "waist"}),
        ({"robot": {"builtin": "arm9"}}, {"type": "RobotModelError", "field": "robot.builtin"}),
        ({"robot": {"id": "f" * 32}}, {"type": "NotFound", "field": "robot.id"}),
        (
            {"robot": {"urdf": "<robot name='x'/>"}},
            {"type": "RobotModelError", "field": "robot.links"},
        ),
        (
            {"options": {"transfer": {"n_via": 11}}},
            {"type": "TaskError", "field": "options.transfer.n_via", "value": 11},
        ),
        (
            {"options": {"ik": {"policy": "any"}}},
            {"type": "TaskError", "field": "options.ik.policy"},
        ),
        (
            {"options": {"matrix": {"candidates": 0}}},
            {"type": "TaskError", "field": "options.matrix.candidates", "value": 0},
        ),
        (
            {"options": {"matrix": {"candidates": 9, "prefilter": 3}}},
            {"type": "TaskError", "field": "options.matrix.prefilter", "value": 3},
        ),
    ],
)
def test_planner_errors_are_structured(
    api: Paused, change: dict[str, Any], expect: dict[str, Any]
) -> None:
    """The planner's errors are 422 with its detail: which field, point, joint and value."""
    doc = _task(**change)
    if "start" not in change:
        doc.pop("start")
    r = api.client.post("/v1/jobs", json=doc)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert {k: detail.get(k) for k in expect} == expect, detail
    assert detail["message"]


@pytest.mark.parametrize(
    ("options", "setting"),
    [
        ({"sequencer": {"generations": 5_000_000}}, "CYCLETIME_MAX_GENERATIONS"),
        ({"sequencer": {"population_size": 5000}}, "CYCLETIME_MAX_POPULATION"),
        ({"sequencer": {"max_runtime_s": 1e6}}, "CYCLETIME_MAX_SEQUENCER_RUNTIME_S"),
        ({"transfer": {"max_evaluations": 90_000}}, "CYCLETIME_MAX_EVALUATIONS"),
        ({"transfer": {"timing": {"n_intervals": 50_000}}}, "CYCLETIME_MAX_INTERVALS"),
        ({"ik": {"n_seeds": 100_000}}, "CYCLETIME_MAX_IK_SEEDS"),
        ({"ik": {"max_iterations": 100_000}}, "CYCLETIME_MAX_IK_ITERATIONS"),
        (
            {"output": {"trajectories": True, "trajectory_dt_s": 0.001}},
            "CYCLETIME_MAX_TRAJECTORY_SAMPLES",
        ),
    ],
)
def test_absurd_options_are_bounded(api: Paused, options: dict[str, Any], setting: str) -> None:
    """Options the planner would take but a shared service should not: 422 with the bound."""
    api.override(max_trajectory_samples=1000)
    r = api.client.post("/v1/jobs", json=_task(options=options))
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail["type"] == "LimitError" and setting in detail["message"]
    assert "bound" in detail["message"]


def test_the_polish_budget_is_bounded_as_the_planner_resolves_it(api: Paused) -> None:
    """A null polish_evaluations is the planner's budget for the robot: bounded like
    max_evaluations once the robot is known (a six-axis arm polishes, the built-in arm3 not)."""
    api.override(max_evaluations=3000)
    doc = copy.deepcopy(EXAMPLE_AXIS_TASK)
    doc["options"]["transfer"] = {"max_evaluations": 2000}
    r = api.client.post("/v1/jobs", json=doc)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    budget = planner.TransferParams(max_evaluations=2000).polish_budget(6)
    assert budget > 3000
    assert (detail["type"], detail["field"], detail["value"]) == (
        "LimitError",
        "options.transfer.polish_evaluations",
        budget,
    )
    assert "null" in detail["message"] and "CYCLETIME_MAX_EVALUATIONS" in detail["message"]
    small = _task(options={"transfer": {"max_evaluations": 2000}})
    assert planner.TransferParams(max_evaluations=2000).polish_budget(3) == 0
    assert api.client.post("/v1/jobs", json=small).status_code == 202


def test_too_many_points(api: Paused) -> None:
    """More points than CYCLETIME_MAX_POINTS: 422 naming the bound."""
    api.override(max_points=3)
    r = api.client.post("/v1/jobs", json=EXAMPLE_TASK)
    assert r.status_code == 422
    assert r.json()["detail"] == {
        "type": "LimitError",
        "message": "points: a job may have at most 3 points (CYCLETIME_MAX_POINTS), got 4",
        "field": "points",
        "value": 4,
    }


def test_inline_urdf_too_large(api: Paused) -> None:
    """An inline URDF over the bound is 413."""
    api.override(max_urdf_bytes=500)
    r = api.client.post("/v1/jobs", json=_task(robot={"urdf": EXAMPLE_URDF}))
    assert r.status_code == 413 and r.json()["detail"]["field"] == "robot.urdf"


def test_bad_input_leaves_the_queue_alone(api: Paused) -> None:
    """Rejected submissions create no job."""
    before = api.store.count_jobs(JobState.QUEUED)
    api.client.post("/v1/jobs", json=_task(points=[{"id": "a", "q": [0, 9, 0]}]))
    api.client.post("/v1/jobs", json={"robot": {"builtin": "arm3"}})
    assert api.store.count_jobs(JobState.QUEUED) == before


@pytest.mark.parametrize(
    "robot",
    [
        {"urdf_file": "/etc/passwd"},
        {"urdf_file": "arm.urdf", "tool_frame": "tool0"},
        {"builtin": "arm3", "urdf_file": "arm.urdf"},
    ],
)
def test_urdf_file_is_refused_naming_the_field(api: Paused, robot: dict[str, Any]) -> None:
    """A task naming robot.urdf_file is a 422 on exactly that field, saying the API takes the
    URDF text or a stored robot id: the service never reads its own files. Nothing is queued,
    and the OpenAPI schema does not offer the field."""
    before = len(api.store.list_jobs(limit=1000))
    r = api.client.post("/v1/jobs", json=_task(robot=robot))
    assert r.status_code == 422, r.text
    issues = r.json()["detail"]["issues"]
    assert [i["field"] for i in issues] == ["robot.urdf_file"], issues
    msg = issues[0]["msg"]
    assert msg.startswith("robot.urdf_file: the API does not read files on the server")
    assert "URDF text as 'robot.urdf'" in msg and "'id' of a robot stored" in msg
    assert issues[0]["type"] == "urdf_file_not_accepted"
    assert len(api.store.list_jobs(limit=1000)) == before
    assert "urdf_file" not in json.dumps(api.app.openapi())


@pytest.mark.parametrize(
    "content_type",
    ["application/x-www-form-urlencoded", "text/plain", "text/plain; charset=utf-8", "text/json"],
)
def test_non_json_bodies_are_415_naming_the_content_type(api: Paused, content_type: str) -> None:
    """A task sent as form data or plain text (curl -d without -H) is a 415 whose detail names
    the content type and says the route takes application/json; nothing is queued."""
    before = len(api.store.list_jobs(limit=1000))
    body = json.dumps(EXAMPLE_TASK).encode()
    r = api.client.post("/v1/jobs", content=body, headers={"content-type": content_type})
    assert r.status_code == 415, r.text
    detail = r.json()["detail"]
    assert detail["type"] == "UnsupportedMediaType"
    assert f"unsupported content type {content_type!r}" in detail["message"]
    assert "Content-Type: application/json" in detail["message"]
    assert len(api.store.list_jobs(limit=1000)) == before


def test_json_content_types_and_a_missing_header(api: Paused) -> None:
    """application/json with a charset parameter (any case) is accepted; a body without any
    Content-Type is a 415 saying the header is missing; no body and no header is the schema's
    422 (the body is required)."""
    body = json.dumps(EXAMPLE_TASK).encode()
    for ct in ("application/json; charset=utf-8", "Application/JSON"):
        r = api.client.post("/v1/jobs", content=body, headers={"content-type": ct})
        assert r.status_code == 202, (ct, r.text)
    r = api.client.post("/v1/jobs", content=body)
    assert r.status_code == 415 and "no Content-Type header" in r.json()["detail"]["message"]
    r = api.client.post("/v1/jobs")
    assert r.status_code == 422, r.text
    assert "415" in api.app.openapi()["paths"]["/v1/jobs"]["post"]["responses"]
