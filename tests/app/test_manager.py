"""Tests of the job manager (:mod:`app.jobs.manager`) with real planning processes
(TestClient apps, one pair worker)."""

from __future__ import annotations

import copy
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import planner
from app.jobs.store import JobStore
from app.main import create_app
from app.schemas.planning import EXAMPLE_AXIS_TASK, EXAMPLE_TASK
from tests.app.conftest import make_settings
from tests.helpers import FINAL, submit_job, wait_job

MakeClient = Callable[..., TestClient]


def _slow_task() -> dict[str, Any]:
    """8 plate holes from a start pose: 36 pairs of ~0.05 s each (plus start-up, ~3 s)."""
    doc = planner.example_task("plate")
    doc["points"] = doc["points"][:8]
    doc["options"]["transfer"] = {"max_evaluations": 200}
    return doc


def test_run_resubmit_and_extend(make_client: MakeClient, example_result: dict[str, Any]) -> None:
    """A job runs to the planner's result; resubmitting it, or adding a point, reuses pairs."""
    client = make_client()
    jid = submit_job(client, EXAMPLE_TASK)["id"]
    job = wait_job(client, jid)
    assert job["state"] == "succeeded", job
    assert job["attempt"] == 1 and job["started_at"] and job["finished_at"]
    total = example_result["matrix"]["pairs_total"]
    progress = job["progress"]
    assert (progress["pairs_done"], progress["pairs_total"]) == (total, total)
    assert progress["fraction"] == 1.0 and progress["stage"] == "done" and job["stage"] == "done"
    assert progress["eta_s"] == 0.0 and progress["waiting_for"] is None
    res = client.get(f"/v1/jobs/{jid}/result").json()
    for key in ("order", "cycle_time_s", "matrix_s"):
        assert res[key] == example_result[key], key

    again = wait_job(client, submit_job(client, EXAMPLE_TASK)["id"])
    res2 = client.get(f"/v1/jobs/{again['id']}/result").json()
    assert res2["matrix"]["pairs_computed"] == 0 and res2["matrix"]["pairs_reused"] == total
    assert res2["cycle_time_s"] == res["cycle_time_s"]

    bigger = copy.deepcopy(EXAMPLE_TASK)
    bigger["points"].append({"id": "h5", "position": [0.95, -0.2, 0.65]})
    res3 = client.get(
        f"/v1/jobs/{wait_job(client, submit_job(client, bigger)['id'])['id']}/result"
    ).json()
    n_new = len(bigger["points"])  # one new node: a pair with each other node (T_ij = T_ji)
    assert res3["matrix"]["pairs_reused"] == total
    assert res3["matrix"]["pairs_computed"] == n_new


def test_progress_never_goes_back_and_ends_done(make_client: MakeClient) -> None:
    """Polled while it runs, a job's progress.fraction never decreases, its stage is one of the
    planner's (or queued), it reports a time left once something is measured, and it ends at
    fraction 1 in stage 'done'; a job queued behind it says what it waits for."""
    client = make_client()
    first = submit_job(client, _slow_task())["id"]
    second = submit_job(client, EXAMPLE_TASK)["id"]
    seen: list[dict[str, Any]] = []
    waits: list[str] = []

    def record(job: dict[str, Any]) -> bool:
        seen.append(job["progress"])
        other = client.get(f"/v1/jobs/{second}").json()
        if other["state"] == "queued" and other["progress"]["waiting_for"]:
            waits.append(other["progress"]["waiting_for"])
        return job["state"] in FINAL

    job = wait_job(client, first, until=record, poll_s=0.05)
    assert job["state"] == "succeeded", job
    fractions = [p["fraction"] for p in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert {p["stage"] for p in seen} <= {*planner.STAGES, "queued", "done", None}
    assert any(p["eta_s"] is not None and p["eta_s"] > 0 for p in seen if p["stage"] != "done")
    assert waits and all(
        w.startswith(("a free planning process", "the planning processes to warm up"))
        for w in waits
    )
    wait_job(client, second)


def test_cancel_running_job_after_pairs_in_flight(make_client: MakeClient) -> None:
    """DELETE during the fill: 202, then cancelled once the pair in flight is done; it is kept."""
    client = make_client()
    jid = submit_job(client, _slow_task())["id"]
    job = wait_job(
        client, jid, lambda j: j["stage"] == "matrix" and j["progress"]["pairs_done"] > 0
    )
    r = client.delete(f"/v1/jobs/{jid}")
    assert r.status_code == 202 and r.json()["cancel_requested"] is True
    job = wait_job(client, jid)
    assert job["state"] == "cancelled"
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    stored = store.count_pairs()
    assert job["progress"]["pairs_done"] <= stored < job["progress"]["pairs_total"]
    assert client.get(f"/v1/jobs/{jid}/result").status_code == 409


def test_cancel_before_the_fill_stops_at_once(make_client: MakeClient) -> None:
    """A cancel while the job process starts kills it: cancelled within a second or so."""
    client = make_client()
    jid = submit_job(client, _slow_task())["id"]
    wait_job(client, jid, lambda j: j["state"] == "running")
    t0 = time.monotonic()
    r = client.delete(f"/v1/jobs/{jid}")
    assert r.status_code in (200, 202)
    job = wait_job(client, jid)
    assert job["state"] == "cancelled" and time.monotonic() - t0 < 5


def test_time_limit(make_client: MakeClient) -> None:
    """A run over CYCLETIME_JOB_TIME_LIMIT_S is stopped and failed with a clear message."""
    client = make_client(job_time_limit_s=0.5)
    jid = submit_job(client, _slow_task())["id"]
    job = wait_job(client, jid)
    assert job["state"] == "failed"
    assert job["error_detail"]["type"] == "TimeLimitExceeded"
    assert job["error"].startswith("the job ran longer than its time limit of 0.5 s")
    assert "CYCLETIME_JOB_TIME_LIMIT_S" in job["error"]
    manager = client.app.state.manager  # type: ignore[attr-defined]
    t0 = time.monotonic()
    while manager.running_pids():  # the killed process is reaped at the next tick
        assert time.monotonic() - t0 < 5
        time.sleep(0.02)


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_crashed_job_process_is_retried_then_failed(make_client: MakeClient) -> None:
    """A killed job process is requeued while runs are left, then the job fails naming it."""
    client = make_client(job_max_attempts=2)
    manager = client.app.state.manager  # type: ignore[attr-defined]
    jid = submit_job(client, _slow_task())["id"]
    for attempt in (1, 2):
        wait_job(client, jid, lambda j, a=attempt: j["state"] == "running" and j["attempt"] == a)
        pid = _wait_pid(manager, jid)
        os.kill(pid, signal.SIGKILL)
        if attempt == 1:
            wait_job(client, jid, lambda j: j["attempt"] == 2 or j["state"] in FINAL)
    job = wait_job(client, jid)
    assert job["state"] == "failed" and job["attempt"] == 2
    assert job["error_detail"]["type"] == "JobCrashed"
    assert job["error"].startswith("the job process was killed by SIGKILL (run 2 of at most 2)")


def _wait_pid(manager: Any, jid: str) -> int:
    t0 = time.monotonic()
    while (pid := manager.running_pids().get(jid)) is None:
        assert time.monotonic() - t0 < 10
        time.sleep(0.01)
    return int(pid)


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_shutdown_requeues_and_restart_resumes(tmp_path: Path) -> None:
    """Stopping the server mid-fill requeues the job; the next start resumes from the store."""
    settings = make_settings(tmp_path / "data")
    with TestClient(create_app(settings)) as client:
        jid = submit_job(client, _slow_task())["id"]
        wait_job(client, jid, lambda j: j["stage"] == "matrix" and j["progress"]["pairs_done"] >= 2)
    store = JobStore(settings.db_path)
    job = store.get_job(jid)
    assert job is not None and job.state.value == "queued" and job.attempt == 1
    stored = store.count_pairs()
    store.close()
    assert stored >= 2
    with TestClient(create_app(settings)) as again:
        job2 = wait_job(again, jid)
        assert job2["state"] == "succeeded" and job2["attempt"] == 2
        res = again.get(f"/v1/jobs/{jid}/result").json()
    assert res["matrix"]["pairs_reused"] == stored
    assert res["matrix"]["pairs_computed"] == res["matrix"]["pairs_total"] - stored


def test_job_process_is_niced(make_client: MakeClient) -> None:
    """Job processes run at CYCLETIME_JOB_NICE above the server's niceness."""
    client = make_client(job_nice=7)
    manager = client.app.state.manager  # type: ignore[attr-defined]
    jid = submit_job(client, _slow_task())["id"]
    pid = _wait_pid(manager, jid)
    t0 = time.monotonic()
    while True:  # the process renices itself as it starts
        stat = Path(f"/proc/{pid}/stat").read_text()
        nice = int(stat[stat.rindex(")") + 2 :].split()[16])
        if nice == os.nice(0) + 7 or time.monotonic() - t0 > 10:
            break
        time.sleep(0.02)
    assert nice == os.nice(0) + 7
    client.delete(f"/v1/jobs/{jid}")
    wait_job(client, jid)


def test_six_axis_example_runs_and_returns_the_orientation(make_client: MakeClient) -> None:
    """The six-axis OpenAPI example plans through the service: every point gets its chosen
    spin, branch and reached axis, and the fixed-spin baseline is reported."""
    client = make_client()
    job = wait_job(client, submit_job(client, EXAMPLE_AXIS_TASK)["id"], timeout_s=300)
    assert job["state"] == "succeeded", job
    res = client.get(f"/v1/jobs/{job['id']}/result").json()
    assert res["robot"]["tool_frame"] == "tool0" and res["robot"]["locked_joints"] == {}
    for given, point, ik in zip(EXAMPLE_AXIS_TASK["points"], res["points"], res["ik"], strict=True):
        axis = given["axis"]
        norm = sum(c * c for c in axis) ** 0.5
        assert sum(a * b / norm for a, b in zip(axis, point["axis"], strict=True)) > 1 - 1e-9
        assert ik["spin_deg"] in (0.0, 90.0, 180.0, 270.0) and ik["n_candidates"] >= 1
    assert res["ik"][3]["spin_deg"] == 90.0
    fixed = res["baselines"]["fixed_spin"]
    assert res["cycle_time_s"] <= fixed["cycle_time_s"] + 1e-9
    assert res["options"]["tool"]["approach_axis"] == [0.0, 0.0, 1.0]
