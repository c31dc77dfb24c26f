"""Tests of GET /v1/jobs/{job_id}/program on a paused app: URScript and CSV of a job's cycle.

The module's app holds the arm3 job of the ``paused`` fixture and a UR5 job (arm joints active,
wrist locked) planned in-process and stored as succeeded.
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any

import numpy as np
import pytest

import planner
from app.jobs.store import dumps_result
from tests.app.conftest import UR5_ARM, UR5_WRIST, Paused
from tests.urscript import parse_urscript


@pytest.fixture(scope="module")
def ur5_job(paused: Paused, ur5_urdf: str) -> tuple[str, dict[str, Any], planner.PlanResult]:
    """A succeeded UR5 job: its id, its task document and its result."""
    task = planner.Task.from_dict(
        {
            "name": "ur5 program",
            "robot": {"urdf": ur5_urdf, "active_joints": UR5_ARM, "locked_joints": UR5_WRIST},
            "points": [
                {"id": "p0", "q": [-1.2, -1.6, 1.0]},
                {"id": "p1", "q": [-0.7, -1.2, 0.7]},
                {"id": "p2", "q": [-0.2, -1.0, 0.5]},
            ],
            "return_to_start": True,
            "dwell_s": 0.3,
            "options": {"transfer": {"max_evaluations": 30}},
        }
    ).as_dict()
    result = planner.plan(task)
    job = paused.store.create_job(task=task, n_points=3, name="ur5 program", robot_name="ur5")
    claimed = paused.store.claim_next()
    assert claimed is not None and claimed.id == job.id
    assert paused.store.finish(job.id, claimed.attempt, dumps_result(result.as_dict()))
    return job.id, task, result


def test_urscript_of_a_ur5_job(api: Paused, ur5_job: tuple[str, Any, planner.PlanResult]) -> None:
    """format=urscript (the default) is text/plain: the program of planner.cycle_setpoints,
    one servoj per 0.002 s covering the cycle, dwell included, as a .script attachment."""
    jid, task, result = ur5_job
    r = api.client.get(f"/v1/jobs/{jid}/program")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].split(";")[0] == "text/plain"
    assert r.headers["content-disposition"] == f'attachment; filename="{jid}.script"'
    robot = planner.robot_from_spec(task["robot"])
    assert r.text == planner.cycle_setpoints(robot, result).urscript()
    prog = parse_urscript(r.text)
    assert prog.period_s == 0.002
    assert len(prog.setpoints) == math.ceil(result.cycle_time_s / 0.002 - 1e-9)
    assert np.all(prog.setpoints[:, 3:] == list(UR5_WRIST.values()))
    cb3 = parse_urscript(api.client.get(f"/v1/jobs/{jid}/program", params={"period_s": 0.008}).text)
    assert cb3.period_s == 0.008
    assert len(cb3.setpoints) == math.ceil(result.cycle_time_s / 0.008 - 1e-9)


def test_csv_of_a_job(api: Paused, ur5_job: tuple[str, Any, planner.PlanResult]) -> None:
    """format=csv is text/csv: t_s from 0 every period_s, the controller's joints, tool pose."""
    jid, _, result = ur5_job
    r = api.client.get(f"/v1/jobs/{jid}/program", params={"format": "csv", "period_s": 0.01})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].split(";")[0] == "text/csv"
    assert r.headers["content-disposition"] == f'attachment; filename="{jid}.csv"'
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == math.ceil(result.cycle_time_s / 0.01 - 1e-9) + 1
    assert [float(rows[k]["t_s"]) for k in (0, 1)] == [0.0, 0.01]
    assert set(rows[0]) >= {f"q_{j}" for j in [*UR5_ARM, *UR5_WRIST]} | {"tool_z_m", "segment"}
    # The arm3 job of the fixture: CSV for any joint count.
    r = api.client.get(f"/v1/jobs/{api.finished_id}/program", params={"format": "csv"})
    assert r.status_code == 200 and r.text.startswith("t_s,q_waist,q_shoulder,q_elbow,")


def test_program_errors(api: Paused, ur5_job: tuple[str, Any, planner.PlanResult]) -> None:
    """404 for an unknown job, 409 before it succeeded, 422 naming the field for a 3-joint
    URScript, a bad period or format, and more set-points than the service's bound."""
    jid, _, _ = ur5_job
    assert api.client.get("/v1/jobs/nope/program").status_code == 404
    queued = api.client.post(
        "/v1/jobs", json=json.loads(json.dumps(api.store.get_task(api.finished_id)))
    ).json()["id"]
    assert api.client.get(f"/v1/jobs/{queued}/program").status_code == 409
    r = api.client.get(f"/v1/jobs/{api.finished_id}/program")
    assert r.status_code == 422 and r.json()["detail"]["field"] == "joints"
    assert "6 joints" in r.json()["detail"]["message"]
    for params in ({"period_s": 0}, {"period_s": 2}, {"format": "gcode"}):
        assert api.client.get(f"/v1/jobs/{jid}/program", params=params).status_code == 422
    api.override(max_trajectory_samples=50)
    r = api.client.get(f"/v1/jobs/{jid}/program")
    assert r.status_code == 422 and r.json()["detail"]["field"] == "period_s"


def test_program_contract(api: Paused) -> None:
    """get_program documents text/plain (URScript) only, get_program_csv text/csv only; the
    first's ?format=csv stays for the URL the issue names, out of the schema."""
    paths = api.client.get("/openapi.json").json()["paths"]
    op = paths["/v1/jobs/{job_id}/program"]["get"]
    assert op["operationId"] == "get_program"
    assert set(op["responses"]["200"]["content"]) == {"text/plain"}
    assert {p["name"] for p in op["parameters"]} == {"job_id", "period_s"}
    csv_op = paths["/v1/jobs/{job_id}/program.csv"]["get"]
    assert csv_op["operationId"] == "get_program_csv"
    assert set(csv_op["responses"]["200"]["content"]) == {"text/csv"}


def test_leg_trajectory_with_the_tool_pose(
    api: Paused, ur5_job: tuple[str, Any, planner.PlanResult]
) -> None:
    """tool_pose=true adds per sample the tool position (forward kinematics, m) and the unit
    approach axis, to the JSON and as six CSV columns; without it the documents are unchanged."""
    jid, task, _ = ur5_job
    url = f"/v1/jobs/{jid}/legs/0/trajectory"
    plain = api.client.get(url, params={"dt": 0.02}).json()
    assert "tool_position_m" not in plain
    doc = api.client.get(url, params={"dt": 0.02, "tool_pose": True}).json()
    robot = planner.robot_from_spec(task["robot"])
    pos = np.array(doc["tool_position_m"])
    np.testing.assert_allclose(pos, planner.forward_position(robot, np.array(doc["q"])), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(doc["tool_approach"], axis=1), 1.0, atol=1e-12)
    r = api.client.get(url, params={"dt": 0.02, "tool_pose": True, "format": "csv"})
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0][-6:] == [
        "tool_x_m",
        "tool_y_m",
        "tool_z_m",
        "approach_x",
        "approach_y",
        "approach_z",
    ]
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, -6:-3], pos)
