"""The queue under load: the bound (429), the small-job lane, warm runners' recycling, cancel.

Real planning processes (TestClient apps with a running job manager). No timing targets here
(those are in ``tests/benchmarks/bench_service.py``): the tolerances are generous, for a shared
machine.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.jobs.pipeline import TEST_PAUSE_ENV
from app.jobs.store import JobStore, QueueFullError
from tests.app._hardening import LINE_ONLY
from tests.helpers import submit_job, wait_job

MakeClient = Callable[..., TestClient]


def _task(n: int, k: int = 0, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """n joint-space points on the built-in arm (variant k: no pair shared with another k)."""
    points = [
        {
            "id": f"p{i}",
            "q": [-0.9 + 1.8 * i / max(1, n - 1), 0.3 + 0.01 * k, -1.0 + 0.02 * (i % 5)],
        }
        for i in range(n)
    ]
    return {"robot": {"builtin": "arm3"}, "points": points, "options": options or LINE_ONLY}


def _state(pid: int) -> str:
    """A process's state letter (R, S, T = stopped...), from /proc ("gone" when it is)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return "gone"
    return stat[stat.rindex(")") + 2]


def _pair_processes(pid: int | None) -> list[int]:
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [
        int(c)
        for c in children
        if b"resource_tracker" not in Path(f"/proc/{c}/cmdline").read_bytes()
    ]


def _pid(client: TestClient, jid: str) -> int | None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = store.get_job(jid)
    assert job is not None
    return job.pid


def test_submissions_past_the_bound_get_429_with_retry_after(make_client: MakeClient) -> None:
    """With the queue at CYCLETIME_MAX_QUEUED_JOBS, POST /v1/jobs answers 429, Retry-After and
    a body naming the bound; nothing more is queued; once a job leaves the queue, 202 again."""
    client = make_client(concurrent_jobs=0, max_queued_jobs=2)
    ids = [submit_job(client, _task(3, k))["id"] for k in range(2)]
    for _ in range(2):
        r = client.post("/v1/jobs", json=_task(3, 7))
        assert r.status_code == 429, r.text
        assert 1 <= int(r.headers["retry-after"]) <= 600
        detail = r.json()["detail"]
        assert detail["type"] == "QueueFull" and detail["value"] == 2 and detail["queued"] == 2
        assert "CYCLETIME_MAX_QUEUED_JOBS" in detail["message"] and "is 2" in detail["message"]
    listed = client.get("/v1/jobs", params={"state": "queued"}).json()
    assert sorted(j["id"] for j in listed["jobs"]) == sorted(ids)
    assert client.delete(f"/v1/jobs/{ids[0]}").status_code == 200
    submit_job(client, _task(3, 8))["id"]


def test_the_bound_holds_in_the_insert(tmp_path: Any) -> None:
    """The store refuses the insert itself at the bound (concurrent submissions that all passed
    the route's early check cannot exceed it)."""
    store = JobStore(tmp_path / "db.sqlite3")
    try:
        for k in range(3):
            store.create_job(task=_task(2, k), n_points=2, max_queued=3)
        with pytest.raises(QueueFullError) as err:
            store.create_job(task=_task(2, 9), n_points=2, max_queued=3)
        assert (err.value.queued, err.value.bound) == (3, 3)
        assert store.claim_next() is not None
        store.create_job(task=_task(2, 9), n_points=2, max_queued=3)
    finally:
        store.close()


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_a_small_job_does_not_wait_behind_a_large_one(
    make_client: MakeClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A large job held in its T_ij fill (the test hook) keeps the only general planning
    process; a small job submitted then runs in the small-job lane and succeeds meanwhile, the
    large job's pair processes paused while it runs and resumed after."""
    monkeypatch.setenv(TEST_PAUSE_ENV, "matrix:40")  # small jobs have fewer pairs than 40
    monkeypatch.setenv("CYCLETIME_TEST_PAUSE_S", "60")
    client = make_client(small_job_points=6, workers=2)
    large = submit_job(client, _task(14, 1))["id"]
    wait_job(client, large, lambda j: j["progress"]["pairs_done"] >= 40)
    t0 = time.monotonic()
    small = submit_job(client, _task(4, 2))["id"]
    job = wait_job(client, small, timeout_s=60)
    elapsed = time.monotonic() - t0
    assert job["state"] == "succeeded", job
    big = client.get(f"/v1/jobs/{large}").json()
    assert big["state"] == "running" and big["progress"]["pairs_done"] == 40
    assert _pid(client, small) != _pid(client, large)
    manager = client.app.state.manager  # type: ignore[attr-defined]
    assert manager.preemptions == 1
    t1 = time.monotonic()
    while True:  # resumed once the small job has ended (the next tick)
        states = [_state(p) for p in _pair_processes(_pid(client, large))]
        if states and "T" not in states:
            break
        assert time.monotonic() - t1 < 5, states
        time.sleep(0.05)
    print(f"small job behind a held large one: {elapsed:.2f} s")


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_runners_are_recycled_after_n_jobs_and_above_the_memory_bound(
    make_client: MakeClient,
) -> None:
    """A planning process runs CYCLETIME_RUNNER_MAX_JOBS jobs, then a fresh one takes over;
    with a memory bound below any process's size, every job gets a fresh one."""
    client = make_client(runner_max_jobs=2, small_job_lane=False)
    pids = []
    for k in range(3):
        jid = submit_job(client, _task(3, k))["id"]
        assert wait_job(client, jid)["state"] == "succeeded"
        pids.append(_pid(client, jid))
    assert pids[0] == pids[1] != pids[2]
    manager = client.app.state.manager  # type: ignore[attr-defined]
    assert manager.recycled == 1

    tight = make_client(runner_max_rss_mb=50, small_job_lane=False)
    pids = []
    for k in range(2):
        jid = submit_job(tight, _task(3, 10 + k))["id"]
        assert wait_job(tight, jid)["state"] == "succeeded"
        pids.append(_pid(tight, jid))
    assert pids[0] != pids[1]
    assert tight.app.state.manager.recycled >= 1  # type: ignore[attr-defined]


def test_cancel_on_a_warm_runner(make_client: MakeClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """Cancel during the fill: the warm planning process stops the job after the pairs in
    flight and runs the next job. Cancel in a stage that does not stop by itself (held by the
    test hook): the process is killed within about a second and replaced."""
    monkeypatch.setenv(TEST_PAUSE_ENV, "sequencing@1")
    monkeypatch.setenv("CYCLETIME_TEST_PAUSE_S", "60")
    client = make_client(small_job_lane=False)
    slow = _task(9, 3, {"transfer": {"max_evaluations": 300}})
    jid = submit_job(client, slow)["id"]
    wait_job(client, jid, lambda j: j["stage"] == "matrix" and j["progress"]["pairs_done"] > 0)
    pid = _pid(client, jid)
    t0 = time.monotonic()
    assert client.delete(f"/v1/jobs/{jid}").status_code == 202
    job = wait_job(client, jid, timeout_s=30)
    in_fill_s = time.monotonic() - t0
    assert job["state"] == "cancelled"
    nxt = submit_job(client, _task(3, 4))["id"]  # held at sequencing (its first run)
    wait_job(client, nxt, lambda j: j["stage"] == "sequencing")
    assert _pid(client, nxt) == pid  # the same warm process
    t0 = time.monotonic()
    assert client.delete(f"/v1/jobs/{nxt}").status_code == 202
    job = wait_job(client, nxt, timeout_s=30)
    held_s = time.monotonic() - t0
    assert job["state"] == "cancelled"
    assert held_s < 5.0, held_s  # the grace (0.5 s) and a kill; generous for a loaded machine
    manager = client.app.state.manager  # type: ignore[attr-defined]
    t1 = time.monotonic()
    while manager.runner_pids() in ([], [pid]):  # a fresh process takes the killed one's place
        assert time.monotonic() - t1 < 10
        time.sleep(0.05)
    print(f"cancel on a warm runner: in the fill {in_fill_s:.2f} s, held elsewhere {held_s:.2f} s")
