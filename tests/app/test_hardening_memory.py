"""Memory under the largest task: 500 points (``CYCLETIME_MAX_POINTS``) with the cheapest
transfer options (straight joint lines, a coarse timing grid), on a real server.

The resident memory of the server process, of the job process and of its pair workers is
sampled every 0.2 s from ``/proc`` while the job runs (with status polls and listings going
on), and the peaks (``VmHWM``) are read at the end; the result is then fetched, as a client
would. Bounds: ``SERVER_MB`` for the server, ``JOB_MB`` for the job process, ``WORKER_MB`` for
each pair worker.

The whole plan of 500 points (124,750 pairs) takes several minutes on two cores: it is marked
``slow`` and run with ``python -m pytest -q -s -m slow tests/app/test_hardening_memory.py``.
The default run submits a 500-point task (the server's share: parsing, checks, polls) and
plans 100 points the whole way (4,950 pairs), under the same bounds.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

import planner
from tests.app._hardening import Server, descendants, memory_kb, store_of, wait_job

SERVER_MB = 200
JOB_MB = 800
WORKER_MB = 400
OPTIONS: dict[str, Any] = {
    "transfer": {"optimizer": "none", "timing": {"n_intervals": 20, "verify_dt_s": 0.05}},
    "sequencer": {"max_runtime_s": 20.0},
    "output": {"usage_samples": 2},
    # The full matrix: n^2 pairs in flight and in the result are what these bounds are about.
    "matrix": {"mode": "full"},
}


def _points(n: int) -> list[dict[str, Any]]:
    """n distinct reachable positions in front of the arm, m."""
    rng = np.random.default_rng(5)
    xyz = np.column_stack(
        [rng.uniform(0.75, 1.05, n), rng.uniform(-0.45, 0.45, n), rng.uniform(0.35, 0.85, n)]
    )
    return [{"id": f"p{k}", "position": [round(float(v), 6) for v in p]} for k, p in enumerate(xyz)]


class Sampler:
    """Samples the resident memory of a server's process tree every ``interval_s`` in a thread.

    Processes are told apart by where they appear: the planning process that runs the job (its
    pid, read from the job store: :meth:`watch_job`) is the job process, its children are pair
    workers, the server's other children are helpers (and the idle planning process of the
    small-job lane), and multiprocessing's resource trackers are left out.
    """

    def __init__(self, pid: int, interval_s: float = 0.2) -> None:
        self.pid, self.interval_s = pid, interval_s
        self.job_pid: int | None = None
        self.peak_kb: dict[int, int] = {}
        self.roles: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def _role(self, pid: int) -> str:
        if pid == self.pid:
            return "server"
        try:
            ppid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            return "gone"
        if b"resource_tracker" in cmd:
            return "resource tracker"
        if pid == self.job_pid:
            return "job"
        if ppid == self.pid:
            return "helper"
        return "pair worker" if ppid == self.job_pid else "helper's child"

    def watch_job(self, server: Server, jid: str) -> None:
        """Wait until the job runs, and tell its planning process apart from then on."""
        t0 = time.monotonic()
        while True:
            store = store_of(server)
            try:
                job = store.get_job(jid)
            finally:
                store.close()
            if job is not None and job.pid is not None:
                self.job_pid = job.pid
                self.roles = {p: r for p, r in self.roles.items() if r == "server"}
                return
            assert time.monotonic() - t0 < 120, job
            time.sleep(0.05)

    def _run(self) -> None:
        while not self._stop.is_set():
            for p in {self.pid, *descendants(self.pid)}:
                rss, hwm = memory_kb(p)
                self.peak_kb[p] = max(self.peak_kb.get(p, 0), rss, hwm)
                if self.roles.get(p, "gone") == "gone":
                    self.roles[p] = self._role(p)
            self._stop.wait(self.interval_s)

    def peaks_mb(self, role: str) -> list[float]:
        """Peak resident memory of each process of ``role``, MB."""
        return [kb / 1024 for p, kb in self.peak_kb.items() if self.roles.get(p) == role]


def _run(server: Server, n: int, capsys: pytest.CaptureFixture[str]) -> None:
    pid = server.proc.pid  # type: ignore[union-attr]
    doc = {"name": f"{n} points", "robot": {"builtin": "arm3"}, "points": _points(n)}
    doc["options"] = OPTIONS
    with httpx.Client(base_url=server.url, timeout=120) as c, Sampler(pid) as sampler:
        t0 = time.perf_counter()
        r = c.post("/v1/jobs", json=doc)
        assert r.status_code == 202, r.text[:2000]
        t_submit = time.perf_counter() - t0
        jid = r.json()["id"]
        sampler.watch_job(server, jid)
        while (job := c.get(f"/v1/jobs/{jid}").json())["state"] in ("queued", "running"):
            assert c.get("/v1/jobs").status_code == 200
            assert time.perf_counter() - t0 < 3600, job
            time.sleep(0.5)
        assert job["state"] == "succeeded", job
        t_plan = time.perf_counter() - t0
        r = c.get(f"/v1/jobs/{jid}/result")
        assert r.status_code == 200
        result = r.json()
        time.sleep(0.5)  # a last sample with the result served
    assert len(result["order"]) == n and result["verified"], result["order"][:5]
    server_mb = sampler.peaks_mb("server")[0]
    job_mb = sampler.peaks_mb("job")
    worker_mb = sampler.peaks_mb("pair worker")
    helper_mb = sampler.peaks_mb("helper")
    with capsys.disabled():
        print(
            f"\nmemory, {n} points ({result['matrix']['pairs_total']} pairs): submission "
            f"{t_submit:.1f} s, plan {t_plan:.0f} s, result {len(r.content) / 1e6:.1f} MB; peak "
            f"RSS: server {server_mb:.0f} MB, job process {max(job_mb):.0f} MB, pair workers "
            f"{', '.join(f'{mb:.0f}' for mb in worker_mb)} MB, helpers "
            f"{', '.join(f'{mb:.0f}' for mb in helper_mb)} MB"
        )
    assert server_mb < SERVER_MB
    assert len(job_mb) == 1 and job_mb[0] < JOB_MB
    assert all(mb < WORKER_MB for mb in worker_mb + helper_mb)


@pytest.fixture
def server(tmp_path: Path) -> Any:
    s = Server(
        tmp_path / "data",
        tmp_path / "server.log",
        CYCLETIME_WORKERS=str(planner.default_workers()),
        CYCLETIME_LOG_LEVEL="WARNING",
    ).start()
    yield s
    s.stop()


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_memory_500_point_submission(server: Server, capsys: pytest.CaptureFixture[str]) -> None:
    """Submitting and following a 500-point task keeps the server under its bound."""
    pid = server.proc.pid  # type: ignore[union-attr]
    doc = {"robot": {"builtin": "arm3"}, "points": _points(500), "options": OPTIONS}
    with httpx.Client(base_url=server.url, timeout=120) as c, Sampler(pid) as sampler:
        r = c.post("/v1/jobs", json=doc)
        assert r.status_code == 202, r.text[:2000]
        jid = r.json()["id"]
        wait_job(c, jid, lambda j: j["stage"] == "matrix", timeout_s=120)
        for _ in range(20):
            assert c.get("/v1/jobs", params={"limit": 500}).status_code == 200
        c.delete(f"/v1/jobs/{jid}")
        assert wait_job(c, jid, timeout_s=120)["state"] == "cancelled"
    server_mb = sampler.peaks_mb("server")[0]
    with capsys.disabled():
        print(f"\nmemory, 500-point submission: server peak RSS {server_mb:.0f} MB")
    assert server_mb < SERVER_MB


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_memory_100_points(server: Server, capsys: pytest.CaptureFixture[str]) -> None:
    """100 points: the server, the job process and each pair worker stay under their bounds."""
    _run(server, 100, capsys)


@pytest.mark.slow
def test_memory_500_points(server: Server, capsys: pytest.CaptureFixture[str]) -> None:
    """500 points, the most a job may have: the same bounds."""
    _run(server, 500, capsys)
