"""SIGKILL the server at precise points of a job and restart it, again and again.

Job A (the API's example task: four holes from a start configuration) is killed with its server
during IK, in the middle of the T_ij fill, during sequencing and while its result is being
written (inside the transaction, before it commits), restarting the server on the same data
directory after each kill; job B waits in the queue all along. The test-only hook
``CYCLETIME_TEST_PAUSE_AT`` (see :mod:`app.jobs.pipeline`) holds the job process at each point
until the kill, so the kills land exactly there instead of racing timers.

After every kill the store passes SQLite's integrity check, the job is still ``running`` (a
result half-written was rolled back) and no process of the old server survives. In the end
both jobs succeed with the results of uninterrupted runs, and the pause log of each run shows
that it took every stored pair from the store and computed only the missing ones.
"""

from __future__ import annotations

import re
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

import planner
from app.jobs.pipeline import TEST_PAUSE_ENV
from app.schemas.planning import EXAMPLE_TASK
from tests.app._hardening import LINE_ONLY, Server, alive, store_of, wait_job

PAUSE = re.compile(
    r"TEST PAUSE of job (\w+) at (\S+) \(run (\d+)\): (\d+) pair\(s\) reused from the store, "
    r"(\d+) computed"
)

TASK_B: dict[str, Any] = {
    "name": "queued behind",
    "robot": {"builtin": "arm3"},
    "points": [
        {"id": "q1", "q": [-0.5, 0.3, -1.0]},
        {"id": "q2", "q": [0.0, 0.5, -1.2]},
        {"id": "q3", "q": [0.5, 0.2, -0.8]},
    ],
    "return_to_start": True,
    "options": LINE_ONLY,
}


def _pauses(log: Path) -> list[tuple[str, str, int, int, int]]:
    """(job, point, run, reused, computed) of every pause in the server log."""
    return [(m[1], m[2], int(m[3]), int(m[4]), int(m[5])) for m in PAUSE.finditer(log.read_text())]


def _wait_pause(server: Server, n: int, timeout_s: float = 120.0) -> tuple[str, str, int, int, int]:
    t0 = time.monotonic()
    while len(pauses := _pauses(server.log_path)) < n:
        assert server.proc is not None and server.proc.poll() is None, "the server died"
        assert time.monotonic() - t0 < timeout_s, server.log_path.read_text()[-3000:]
        time.sleep(0.05)
    return pauses[n - 1]


def _db(server: Server) -> sqlite3.Connection:
    return sqlite3.connect(server.data_dir / "cycletime.sqlite3")


@pytest.fixture(scope="module")
def reference(example_result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The uninterrupted results of both tasks, planned in this process."""
    return {"A": example_result, "B": planner.plan(TASK_B).as_dict()}


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Server]:
    s = Server(tmp_path / "data", tmp_path / "server.log", CYCLETIME_WORKERS="1")
    yield s
    s.stop()


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_kill9_at_every_stage_loses_nothing(
    server: Server, reference: dict[str, dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    """Kills during IK, mid-fill, during sequencing and while writing the result: both jobs
    end succeeded with the uninterrupted results, no stored pair is ever recomputed."""
    total = reference["A"]["matrix"]["pairs_total"]
    half = total // 2
    # (pause spec of the server start, stage the status shows, point in the pause log)
    kills = [
        ("ik@1", "ik", "ik"),
        (f"matrix:{half}@2", "matrix", f"matrix:{half}"),
        ("sequencing@3", "sequencing", "sequencing"),
        ("finish@4", "legs", "finish"),
    ]
    stored_at_kill: list[int] = []
    t0 = time.perf_counter()
    for n, (spec, stage, point) in enumerate(kills, start=1):
        server.env[TEST_PAUSE_ENV] = spec
        server.start()
        with httpx.Client(base_url=server.url, timeout=60) as c:
            if n == 1:
                a = c.post("/v1/jobs", json=EXAMPLE_TASK).json()["id"]
                b = c.post("/v1/jobs", json=TASK_B).json()["id"]
            job, got_point, run, _, _ = _wait_pause(server, n)
            assert (job, got_point, run) == (a, point, n)
            status = c.get(f"/v1/jobs/{a}").json()
            assert (status["state"], status["stage"], status["attempt"]) == ("running", stage, n)
            assert c.get(f"/v1/jobs/{b}").json()["state"] == "queued"
        family = server.kill9()
        t_kill = time.monotonic()
        while alive(family):  # the job process dies with its server
            assert time.monotonic() - t_kill < 10, alive(family)
            time.sleep(0.02)
        store = store_of(server)
        try:
            assert store.integrity_check() == "ok"
            job_a = store.get_job(a)
            assert job_a is not None and job_a.state.value == "running"
            assert store.get_result(a) is None  # a result being written was rolled back
            stored_at_kill.append(store.count_pairs())
        finally:
            store.close()
        with _db(server) as con:
            assert con.execute("PRAGMA foreign_key_check").fetchall() == []
    server.env.pop(TEST_PAUSE_ENV)
    server.start()
    with httpx.Client(base_url=server.url, timeout=60) as c:
        job_a = wait_job(c, a, timeout_s=180)
        job_b = wait_job(c, b, timeout_s=180)
        results = {
            "A": c.get(f"/v1/jobs/{a}/result").json(),
            "B": c.get(f"/v1/jobs/{b}/result").json(),
        }
    elapsed = time.perf_counter() - t0
    assert (job_a["state"], job_a["attempt"]) == ("succeeded", 5)
    assert (job_b["state"], job_b["attempt"]) == ("succeeded", 1)
    for name, res in results.items():
        ref = reference[name]
        for key in ("order", "cycle_time_s", "matrix_s", "line_matrix_s", "verified"):
            assert res[key] == ref[key], (name, key)
        assert [leg["duration_s"] for leg in res["legs"]] == [
            leg["duration_s"] for leg in ref["legs"]
        ]
    # Pairs: none before the fill; the run killed mid-fill stored `half`; the next took them
    # from the store and computed only the rest; later runs computed nothing.
    pauses = {p[1]: p for p in _pauses(server.log_path)}
    assert stored_at_kill[0] == 0
    assert pauses[f"matrix:{half}"][3:] == (0, half) and stored_at_kill[1] == half
    assert pauses["sequencing"][3:] == (half, total - half) and stored_at_kill[2] == total
    assert pauses["finish"][3:] == (total, 0) and stored_at_kill[3] == total
    assert results["A"]["matrix"]["pairs_reused"] == total
    assert results["A"]["matrix"]["pairs_computed"] == 0
    store = store_of(server)
    try:
        assert store.integrity_check() == "ok"
        assert store.count_pairs() == total + results["B"]["matrix"]["pairs_computed"]
    finally:
        store.close()
    with capsys.disabled():
        print(
            f"\ncrashes: 4 kills and 5 starts in {elapsed:.0f} s; pairs stored at each kill "
            f"{stored_at_kill} of {total}"
        )
