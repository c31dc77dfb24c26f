"""End to end: the service as a real uvicorn server in a subprocess, driven over HTTP.

One server (A, with an API key) plans a vendor arm's task uninterrupted and serves the result,
legs, resubmissions, concurrent polls and the error cases. Another (B) is killed with SIGKILL in
the middle of the same task's T_ij fill and restarted on its data directory: the job finishes
with every pair stored before the kill reused and the same result as A's run.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import math
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.app.conftest import UR5_ARM, UR5_WRIST
from tests.helpers import wait_job

ROOT = Path(__file__).resolve().parents[2]
KEY = "e2e-secret-key"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _proc_table() -> dict[int, tuple[int, str]]:
    """pid -> (ppid, state) of every process, from /proc."""
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            out[int(entry.name)] = (int(fields[1]), fields[0])
    return out


def _descendants(pid: int) -> set[int]:
    table = _proc_table()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, (pp, _) in table.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    table = _proc_table()
    return {p for p in pids if p in table and table[p][1] != "Z"}


class Server:
    """``cycletime serve`` (:func:`app.serve.serve`) in a subprocess on a free port."""

    def __init__(self, data_dir: Path, log: Path, **env: str) -> None:
        self.data_dir, self.log_path, self.env = data_dir, log, env
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0

    def start(self) -> Server:
        self.port = _free_port()
        env = {
            **os.environ,
            "CYCLETIME_DATA_DIR": str(self.data_dir),
            "CYCLETIME_WORKERS": "2",
            "CYCLETIME_HELPER_PROCESSES": "1",
            "CYCLETIME_PROGRESS_INTERVAL_S": "0.05",
            "CYCLETIME_LOG_LEVEL": "INFO",
            "CYCLETIME_JOB_NICE": "0",  # see tests/app/conftest.py::make_settings
            **self.env,
        }
        code = f"from app.serve import serve; raise SystemExit(serve('127.0.0.1', {self.port}))"
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", code], cwd=ROOT, env=env, stdout=log, stderr=log
            )
        t0 = time.monotonic()
        while True:  # up, then past the planning processes' warm-up (/readyz 'warming up')
            try:
                # longer than the executor probe (a Dask connect timeout, 2 s by default)
                r = httpx.get(f"{self.url}/readyz", timeout=15)
                if r.status_code == 200 or r.json().get("status") != "warming up":
                    return self
            except (httpx.HTTPError, ValueError):
                pass
            if self.proc.poll() is not None or time.monotonic() - t0 > 180:
                raise RuntimeError(f"server did not start:\n{self.log_path.read_text()[-3000:]}")
            time.sleep(0.05)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def client(self, key: str | None = KEY) -> httpx.Client:
        headers = {"X-API-Key": key} if key else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60)

    def kill9(self) -> set[int]:
        """SIGKILL the server; returns the pids of its descendants at that moment."""
        assert self.proc is not None
        family = _descendants(self.proc.pid)
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()
        return family

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _ur5_task(robot_id: str) -> dict[str, Any]:
    """Eight joint-space points for the 3-axis UR5: 28 pairs, a few seconds on two workers."""
    points = [
        {
            "id": f"p{k}",
            "q": [
                round(-1.2 + 0.27 * k, 3),
                round(-1.6 + 0.5 * math.sin(k), 3),
                round(1.0 + 0.8 * math.cos(1.3 * k), 3),
            ],
        }
        for k in range(8)
    ]
    return {"name": "ur5 e2e", "robot": {"id": robot_id}, "points": points}


def _upload_ur5(c: httpx.Client, urdf: str) -> str:
    r = c.post(
        "/v1/robots",
        json={
            "name": "ur5-3axis",
            "urdf": urdf,
            "active_joints": UR5_ARM,
            "locked_joints": UR5_WRIST,
        },
    )
    assert r.status_code == 201, r.text
    assert r.json()["joint_names"] == UR5_ARM
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def server_a(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """Server A: API key set, URDFs up to 100 kB, bodies up to 1 MB."""
    root = tmp_path_factory.mktemp("server_a")
    server = Server(
        root / "data",
        root / "server.log",
        CYCLETIME_API_KEY=KEY,
        CYCLETIME_MAX_URDF_BYTES="100000",
        CYCLETIME_MAX_BODY_BYTES="1000000",
    ).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def planned(server_a: Server, ur5_urdf: str) -> dict[str, Any]:
    """The UR5 task planned uninterrupted on server A: robot id, job id, result."""
    with server_a.client() as c:
        rid = _upload_ur5(c, ur5_urdf)
        r = c.post("/v1/jobs", json=_ur5_task(rid))
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"/v1/jobs/{r.json()['id']}"
        jid = r.json()["id"]
        job = wait_job(c, jid)
        assert job["state"] == "succeeded", job
        result = c.get(f"/v1/jobs/{jid}/result").json()
    return {"robot_id": rid, "job_id": jid, "job": job, "result": result}


def test_plan_result_and_legs(server_a: Server, planned: dict[str, Any]) -> None:
    """The result of the vendor arm's task, and a leg's trajectory as JSON and as CSV."""
    res = planned["result"]
    assert res["verified"] is True and sorted(res["order"]) == [f"p{k}" for k in range(8)]
    assert res["matrix"]["pairs_total"] == 28 and res["matrix"]["pairs_computed"] == 28
    assert planned["job"]["robot"] == "ur5-3axis" and planned["job"]["attempt"] == 1
    jid = planned["job_id"]
    with server_a.client() as c:
        js = c.get(f"/v1/jobs/{jid}/legs/3/trajectory", params={"dt": 0.01}).json()
        r = c.get(
            f"/v1/jobs/{jid}/legs/3/trajectory", params={"dt": 0.01}, headers={"Accept": "text/csv"}
        )
    leg = res["legs"][3]
    assert (js["from"], js["to"]) == (leg["from"], leg["to"])
    assert js["joint_names"] == UR5_ARM and math.isclose(js["t"][-1], leg["duration_s"])
    for key in ("q", "qd", "qdd", "tau"):
        assert np.array(js[key]).shape == (len(js["t"]), 3)
    assert np.abs(np.array(js["tau"])).max() <= 150.0 * 1.005  # UR5 effort limits
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0][0] == "t_s" and len(rows[0]) == 13 and len(rows) == len(js["t"]) + 1
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 1:4], js["q"])


def test_resubmission_is_served_from_the_store(server_a: Server, planned: dict[str, Any]) -> None:
    """The same task again computes no pair and gives the same plan."""
    with server_a.client() as c:
        jid = c.post("/v1/jobs", json=_ur5_task(planned["robot_id"])).json()["id"]
        assert wait_job(c, jid)["state"] == "succeeded"
        res = c.get(f"/v1/jobs/{jid}/result").json()
    assert res["matrix"]["pairs_computed"] == 0 and res["matrix"]["pairs_reused"] == 28
    for key in ("order", "cycle_time_s", "matrix_s"):
        assert res[key] == planned["result"][key]


def test_concurrent_status_polls_while_a_job_runs(server_a: Server) -> None:
    """50 concurrent status reads while a job runs all succeed."""
    task = {
        "robot": {"builtin": "arm3"},
        "points": [{"id": f"q{k}", "q": [-0.6 + 0.2 * k, 0.3, -1.0 + 0.1 * k]} for k in range(5)],
        "options": {"transfer": {"max_evaluations": 120}},
    }
    with server_a.client() as c:
        jid = c.post("/v1/jobs", json=task).json()["id"]
        wait_job(c, jid, lambda j: j["state"] == "running")

        def poll(_: int) -> tuple[int, str, float]:
            with server_a.client() as mine:
                t0 = time.perf_counter()
                r = mine.get(f"/v1/jobs/{jid}")
                return r.status_code, r.json()["state"], time.perf_counter() - t0

        with cf.ThreadPoolExecutor(50) as pool:
            got = list(pool.map(poll, range(50)))
        running_after = c.get(f"/v1/jobs/{jid}").json()["state"]
        c.delete(f"/v1/jobs/{jid}")  # done with it
        assert wait_job(c, jid)["state"] in (
            "succeeded",
            "cancelled",
        )
    assert [code for code, _, _ in got] == [200] * 50
    assert {state for _, state, _ in got} <= {"running", "succeeded"}
    assert running_after in ("running", "succeeded")
    latencies = sorted(t for _, _, t in got)
    median, worst = latencies[25] * 1e3, latencies[-1] * 1e3
    print(f"50 concurrent polls: median {median:.1f} ms, max {worst:.1f} ms")


def test_error_cases(server_a: Server, planned: dict[str, Any], ur5_urdf: str) -> None:
    """Each error case answers its status and message over the wire."""
    with server_a.client(key=None) as anon, server_a.client("wrong-key-123") as wrong:
        for c in (anon, wrong):
            r = c.get("/v1/jobs")
            assert r.status_code == 401
            assert r.json()["detail"] == {
                "type": "Unauthorized",
                "message": "missing or wrong API key: send it in the X-API-Key header",
                "field": "X-API-Key",
            }
        assert anon.get("/healthz").status_code == 200 and anon.get("/readyz").status_code == 200
    with server_a.client() as c:
        r = c.get("/v1/jobs/" + "0" * 32)
        assert r.status_code == 404 and r.json()["detail"] == {
            "type": "NotFound",
            "message": f"no job with id {'0' * 32!r}",
            "field": "job_id",
            "value": "0" * 32,
        }
        assert c.get("/v1/robots/" + "0" * 32).status_code == 404
        task = _ur5_task(planned["robot_id"])
        task["points"][4]["q"] = [0.0, 0.0, 4.0]
        r = c.post("/v1/jobs", json=task)
        assert r.status_code == 422
        assert {k: r.json()["detail"][k] for k in ("field", "index", "joint", "value")} == {
            "field": "points[4].q[2]",
            "index": 4,
            "joint": "elbow_joint",
            "value": 4.0,
        }
        task["points"][4]["q"] = [0.0, 0.0]
        task["points"][5] = {"id": "p5", "position": [1.0, "x", 0.0]}
        r = c.post("/v1/jobs", json=task)
        assert r.status_code == 422
        assert r.json()["detail"]["type"] == "ValidationError"
        assert [i["field"] for i in r.json()["detail"]["issues"]] == ["points[5].position[1]"]
        big = ur5_urdf + "<!--" + "x" * 100_000 + "-->"
        r = c.post("/v1/robots", json={"urdf": big})
        assert r.status_code == 413 and "CYCLETIME_MAX_URDF_BYTES" in r.json()["detail"]["message"]
        r = c.post("/v1/robots", json={"urdf": big * 10})
        assert r.status_code == 413 and "CYCLETIME_MAX_BODY_BYTES" in r.json()["detail"]["message"]
        r = c.get(f"/v1/jobs/{planned['job_id']}/legs/99/trajectory")
        assert r.status_code == 404 and "does not exist" in r.json()["detail"]["message"]
        assert r.json()["detail"]["index"] == 99
        r = c.delete(f"/v1/jobs/{planned['job_id']}")
        assert r.status_code == 409 and r.json()["detail"]["type"] == "Conflict"
        assert r.json()["detail"]["message"].endswith("already succeeded")
        # A job cancelled right away has no result.
        jid = c.post("/v1/jobs", json=_ur5_task(planned["robot_id"]) | {"name": "x"}).json()["id"]
        assert c.delete(f"/v1/jobs/{jid}").status_code in (200, 202)
        assert wait_job(c, jid)["state"] == "cancelled"
        r = c.get(f"/v1/jobs/{jid}/result")
        assert (
            r.status_code == 409
            and r.json()["detail"]["message"] == f"job {jid} is cancelled: it has no result"
        )


def test_kill9_mid_fill_resumes_with_the_same_result(
    tmp_path: Path, planned: dict[str, Any], ur5_urdf: str
) -> None:
    """SIGKILL mid-fill takes the job processes along; the restart reuses every stored pair."""
    server = Server(tmp_path / "data", tmp_path / "server.log").start()
    try:
        with server.client(key=None) as c:
            rid = _upload_ur5(c, ur5_urdf)
            jid = c.post("/v1/jobs", json=_ur5_task(rid)).json()["id"]
            job = wait_job(c, jid, lambda j: 0 < j["progress"]["pairs_done"] < 24)
        family = server.kill9()
        assert family, "the server had no job processes"
        t0 = time.monotonic()
        while _alive(family):  # the job process and its pair workers die with the server
            assert time.monotonic() - t0 < 10, _alive(family)
            time.sleep(0.02)
        con = sqlite3.connect(tmp_path / "data" / "cycletime.sqlite3")
        stored = con.execute("SELECT COUNT(*) FROM pairs").fetchone()[0]
        state = con.execute("SELECT state FROM jobs WHERE id = ?", (jid,)).fetchone()[0]
        con.close()
        assert state == "running" and job["progress"]["pairs_done"] <= stored < 28

        server.start()
        with server.client(key=None) as c:
            job = wait_job(c, jid)
            assert job["state"] == "succeeded" and job["attempt"] == 2
            res = c.get(f"/v1/jobs/{jid}/result").json()
    finally:
        server.stop()
    assert res["matrix"]["pairs_reused"] == stored
    assert res["matrix"]["pairs_computed"] == 28 - stored
    for key in ("order", "cycle_time_s", "matrix_s"):
        assert res[key] == planned["result"][key], key


def _lazy_task() -> dict[str, Any]:
    from planner.examples import panel_task

    doc = panel_task(18, 7)
    doc["options"] = {
        "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}},
        "matrix": {"mode": "lazy"},
    }
    return doc


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_lazy_job_resumes_after_kill9_reusing_its_pairs(tmp_path: Path) -> None:
    """A lazy-matrix job killed with the server in a later round resumes: every pair stored
    before the kill is reused, and the plan equals an uninterrupted run's."""
    server = Server(tmp_path / "data", tmp_path / "server.log").start()
    try:
        with server.client(key=None) as c:
            ref_id = c.post("/v1/jobs", json=_lazy_task() | {"name": "reference"}).json()["id"]
            ref_job = wait_job(c, ref_id)
            assert ref_job["state"] == "succeeded", ref_job
            ref = c.get(f"/v1/jobs/{ref_id}/result").json()
            assert ref["matrix"]["mode"] == "lazy" and ref["matrix"]["rounds"] >= 2
        # A fresh data directory: the second job must compute its pairs itself.
        server.stop()
        # The first run holds after 6 exact pairs (the test hook), and is killed there.
        server = Server(
            tmp_path / "data2", tmp_path / "server2.log", CYCLETIME_TEST_PAUSE_AT="matrix:6@1"
        ).start()
        with server.client(key=None) as c:
            jid = c.post("/v1/jobs", json=_lazy_task()).json()["id"]
            job = wait_job(c, jid, lambda j: j["progress"]["pairs_done"] >= 6)
            assert job["state"] == "running" and "round" in job["stage"], job
        family = server.kill9()
        t0 = time.monotonic()
        while _alive(family):  # the job process and its pair workers die with the server
            assert time.monotonic() - t0 < 10, _alive(family)
            time.sleep(0.02)
        con = sqlite3.connect(tmp_path / "data2" / "cycletime.sqlite3")
        stored = con.execute("SELECT COUNT(*) FROM pairs").fetchone()[0]
        con.close()
        assert stored > 0
        server.start()
        with server.client(key=None) as c:
            job = wait_job(c, jid)
            assert job["state"] == "succeeded", job
            res = c.get(f"/v1/jobs/{jid}/result").json()
    finally:
        server.stop()
    assert res["matrix"]["pairs_reused"] >= stored
    assert res["matrix"]["pairs_total"] == ref["matrix"]["pairs_total"]
    for key in ("order", "cycle_time_s", "matrix_pairs_s"):
        assert res[key] == ref[key], key
