"""The service under load, measured from outside: warm planning, fairness, backpressure, reads.

Run as a module from the repository root (it starts real ``cycletime serve`` processes)::

    python -m tests.benchmarks.bench_service [--parts small,throughput,fair,flood,memory,wrk]
        [--small-jobs 40] [--throughput-jobs 60] [--flood 2000] [--flood-bound 200]
        [--memory-jobs 500] [--wrk-s 20]

Parts (each prints its figures; all of them side by side at the end):

* ``small`` — a 6-point job (the first six holes of ``plate``, ``max_evaluations: 60``, each
  job's holes moved by a few millimetres so that no pair comes from the store) submitted one
  after the other on a warm server: end-to-end time from ``POST`` to ``succeeded`` seen by a
  10 ms poll, p50 and p99; beside it the same plans in this process, warm (serial, and with a
  2-process pool), as the reference.
* ``throughput`` — that many such jobs submitted at once: jobs per minute until the last ends.
* ``fair`` — a 245-point panel (lazy matrix, default options) is submitted; while it runs, small
  jobs are submitted one at a time: their end-to-end times.
* ``flood`` — ``--flood`` submissions of cheap 4-point jobs from 32 threads against
  ``CYCLETIME_MAX_QUEUED_JOBS=--flood-bound``; the server is SIGKILLed half-way and restarted:
  every answer is 202 or 429 (with Retry-After), every accepted job ends ``succeeded``, none is
  lost; the server's and its children's peak resident memory.
* ``memory`` — ``--memory-jobs`` consecutive cheap jobs (the flood's): resident memory of each
  planning process and its pair processes every 50 jobs, and the recycles.
* ``wrk`` — ``wrk -t2 -c200`` on ``GET /v1/jobs/{id}`` (no think time) while a job computes
  pairs: requests/s, latency percentiles, errors, requests over 1 s.

Speed targets (issue 15) are printed beside the figures; nothing here asserts. The machine is
shared: quote medians, and run the parts you compare in the same run. The servers run their
planning processes at the benchmark's own priority (``CYCLETIME_JOB_NICE=0``; set
``BENCH_JOB_NICE`` to change it), so that the service and the in-process reference compete
for the same share of a machine that other work also uses.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

import planner
from tests.app._hardening import LINE_ONLY, Server, descendants, family_memory

FINAL = ("succeeded", "failed", "cancelled")
SMALL_OPTIONS: dict[str, Any] = {"transfer": {"max_evaluations": 60}}


def small_task(k: int, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The k-th variant of the 6-point job: plate's first six holes, moved by <= 4 mm."""
    doc = planner.example_task("plate")
    rng = np.random.default_rng(1000 + k if k >= 0 else 10**7 - k)
    pts = doc["points"][:6]
    for p in pts:
        moves = rng.uniform(-4e-3, 4e-3, 3)
        p["position"] = [round(x + d, 6) for x, d in zip(p["position"], moves, strict=True)]
    doc["points"] = pts
    doc["name"] = f"small-{k}"
    doc["options"] = SMALL_OPTIONS if options is None else options
    return doc


def cheap_task(k: int) -> dict[str, Any]:
    """A 4-point job with straight-line transfers (the flood's and the memory run's)."""
    return small_task(k, LINE_ONLY) | {"points": small_task(k)["points"][:4]}


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def wait_final(
    c: httpx.Client, jid: str, timeout_s: float = 600, poll_s: float = 0.01
) -> dict[str, Any]:
    t0 = time.monotonic()
    while True:
        job = c.get(f"/v1/jobs/{jid}").json()
        if job["state"] in FINAL:
            return dict(job)
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(job)
        time.sleep(poll_s)


def submit(c: httpx.Client, doc: dict[str, Any]) -> str:
    r = c.post("/v1/jobs", json=doc)
    if r.status_code != 202:
        raise RuntimeError(f"{r.status_code}: {r.text[:300]}")
    return str(r.json()["id"])


def end_to_end(c: httpx.Client, doc: dict[str, Any]) -> float:
    t0 = time.perf_counter()
    job = wait_final(c, submit(c, doc))
    if job["state"] != "succeeded":
        raise RuntimeError(job)
    return time.perf_counter() - t0


def start_server(root: Path, name: str, **env: str) -> Server:
    d = root / name
    d.mkdir(parents=True, exist_ok=True)
    base = {
        "CYCLETIME_WORKERS": "2",
        "CYCLETIME_JOB_NICE": os.environ.get("BENCH_JOB_NICE", "0"),
        "CYCLETIME_LOG_LEVEL": "WARNING",
    }
    return Server(d / "data", d / "server.log", **(base | env)).start()


def wait_ready(server: Server, timeout_s: float = 120) -> None:
    """Wait until the planning processes are warm (a throwaway job ends)."""
    with server.client(key=None) as c:
        wait_final(c, submit(c, cheap_task(10**6)), timeout_s)


# ------------------------------------------------------------------------------------ parts


def part_small(root: Path, n: int) -> dict[str, Any]:
    ref_serial, ref_pool, e2e = [], [], []
    server = start_server(root, "small")
    try:
        wait_ready(server)
        planner.plan(small_task(-1))  # load everything here too
        with planner.make_executor(2) as ex, server.client(key=None) as c:
            planner.plan(small_task(-2), executor=ex)
            # Interleaved, so that the three see the same load of a shared machine.
            for k in range(n):
                t0 = time.perf_counter()
                planner.plan(small_task(-10 - k))
                ref_serial.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                planner.plan(small_task(-1000 - k), executor=ex)
                ref_pool.append(time.perf_counter() - t0)
                e2e.append(end_to_end(c, small_task(k)))
    finally:
        server.stop()
    out = {
        "service_p50_s": pct(e2e, 50),
        "service_p99_s": pct(e2e, 99),
        "service_max_s": max(e2e),
        "inprocess_serial_p50_s": pct(ref_serial, 50),
        "inprocess_pool2_p50_s": pct(ref_pool, 50),
        "n": n,
    }
    print(
        f"small job, {n} on a warm server: p50 {out['service_p50_s']:.2f} s, p99 "
        f"{out['service_p99_s']:.2f} s (target <= 1.0 / 2.0 s); in-process warm: serial "
        f"{out['inprocess_serial_p50_s']:.2f} s, 2-process pool "
        f"{out['inprocess_pool2_p50_s']:.2f} s; service / in-process serial = "
        f"{out['service_p50_s'] / out['inprocess_serial_p50_s']:.2f}",
        flush=True,
    )
    return out


def part_throughput(root: Path, n: int) -> dict[str, Any]:
    server = start_server(root, "throughput")
    try:
        wait_ready(server)
        with server.client(key=None) as c:
            t0 = time.perf_counter()
            ids = [submit(c, small_task(5000 + k)) for k in range(n)]
            t_submit = time.perf_counter() - t0
            states = [wait_final(c, jid, poll_s=0.1)["state"] for jid in ids]
            wall = time.perf_counter() - t0
    finally:
        server.stop()
    out = {
        "jobs": n,
        "submit_s": t_submit,
        "wall_s": wall,
        "per_minute": 60 * n / wall,
        "succeeded": states.count("succeeded"),
    }
    print(
        f"throughput: {n} small jobs submitted in {t_submit:.1f} s, all ended in {wall:.1f} s: "
        f"{out['per_minute']:.0f} jobs/min (target >= 60), {out['succeeded']} succeeded",
        flush=True,
    )
    return out


def part_fair(root: Path, n: int) -> dict[str, Any]:
    from planner.examples import panel_task

    server = start_server(root, "fair")
    try:
        wait_ready(server)
        with server.client(key=None) as c:
            big = submit(c, panel_task(245, 7) | {"name": "panel-245"})
            t0 = time.monotonic()
            while not (c.get(f"/v1/jobs/{big}").json()["stage"] or "").startswith(
                ("estimates", "sequencing", "matrix")
            ):
                time.sleep(0.05)
                if time.monotonic() - t0 > 120:
                    raise TimeoutError("the large job did not start")
            times, states = [], []
            for k in range(n):
                times.append(end_to_end(c, small_task(9000 + k)))
                states.append(c.get(f"/v1/jobs/{big}").json()["state"])
            big_job = c.get(f"/v1/jobs/{big}").json()
            c.delete(f"/v1/jobs/{big}")
    finally:
        server.stop()
    out = {
        "p50_s": pct(times, 50),
        "max_s": max(times),
        "n": n,
        "large_running_throughout": all(s == "running" for s in states),
        "large_stage_at_end": big_job["stage"],
    }
    print(
        f"small behind a 245-point job: {n} small jobs, p50 {out['p50_s']:.2f} s, max "
        f"{out['max_s']:.2f} s (target <= 5 s); the large job was running all along: "
        f"{out['large_running_throughout']} (at {big_job['stage']}, "
        f"{big_job['progress']['pairs_done']} pairs)",
        flush=True,
    )
    return out


def part_flood(root: Path, n: int, bound: int) -> dict[str, Any]:
    server = start_server(root, "flood", CYCLETIME_MAX_QUEUED_JOBS=str(bound))
    codes: dict[int, int] = {}
    accepted: list[str] = []
    bad: list[str] = []
    retry_after: list[int] = []
    lock = threading.Lock()
    peak_kb = [0, 0]  # the server and its children, the server process alone
    stop_sampling = threading.Event()

    def sample() -> None:
        while not stop_sampling.is_set():
            proc = server.proc
            if proc is not None and proc.poll() is None:
                mem = family_memory(proc.pid)
                peak_kb[0] = max(peak_kb[0], sum(cur for cur, _ in mem.values()))
                peak_kb[1] = max(peak_kb[1], mem.get(proc.pid, (0, 0))[0])
            time.sleep(0.2)

    def one(k: int) -> None:
        url = server.url
        try:
            r = httpx.post(f"{url}/v1/jobs", json=cheap_task(20000 + k), timeout=60)
        except httpx.HTTPError as exc:  # the server was killed under this request
            with lock:
                codes[-1] = codes.get(-1, 0) + 1
                bad.append(type(exc).__name__)
            return
        with lock:
            codes[r.status_code] = codes.get(r.status_code, 0) + 1
            if r.status_code == 202:
                accepted.append(r.json()["id"])
            elif r.status_code == 429:
                retry_after.append(int(r.headers["retry-after"]))
                assert "CYCLETIME_MAX_QUEUED_JOBS" in r.json()["detail"]["message"]
            else:
                bad.append(f"{r.status_code} {r.text[:120]}")

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t0 = time.perf_counter()
    killed_at = None
    try:
        wait_ready(server)
        with cf.ThreadPoolExecutor(32) as pool:
            futs = [pool.submit(one, k) for k in range(n)]
            for k, f in enumerate(futs):
                f.result()
                if killed_at is None and k >= n // 2:
                    killed_at = len(accepted)
                    family = server.kill9()
                    t_kill = time.monotonic()
                    while any(Path(f"/proc/{p}").exists() for p in family):
                        if time.monotonic() - t_kill > 10:
                            break
                        time.sleep(0.05)
                    server.start()
        t_flood = time.perf_counter() - t0
        with server.client(key=None) as c:
            ends = [wait_final(c, jid, timeout_s=1800, poll_s=0.2)["state"] for jid in accepted]
        wall = time.perf_counter() - t0
    finally:
        stop_sampling.set()
        server.stop()
    out = {
        "submissions": n,
        "codes": codes,
        "accepted": len(accepted),
        "succeeded": ends.count("succeeded"),
        "other_ends": len(ends) - ends.count("succeeded"),
        "connection_errors_at_kill": codes.get(-1, 0),
        "unexpected": bad[:5],
        "retry_after_s": sorted(set(retry_after))[:10],
        "peak_family_rss_mb": peak_kb[0] / 1024,
        "peak_server_rss_mb": peak_kb[1] / 1024,
        "flood_s": t_flood,
        "drained_s": wall,
    }
    print(
        f"flood: {n} submissions against a bound of {bound}, SIGKILL of the server after "
        f"{killed_at} accepted: answers {codes} (−1: connection cut by the kill), "
        f"{len(accepted)} accepted, {out['succeeded']} succeeded, {out['other_ends']} other ends "
        f"(lost: {len(accepted) - len(ends)}); Retry-After values {out['retry_after_s']}; "
        f"server + children peak {out['peak_family_rss_mb']:.0f} MB (server process "
        f"{out['peak_server_rss_mb']:.0f} MB); flood {t_flood:.0f} s, "
        f"all ended after {wall:.0f} s",
        flush=True,
    )
    return out


def _runner_rss(server: Server) -> dict[int, int]:
    """pid -> kB of each planning process plus its pair processes."""
    assert server.proc is not None
    out = {}
    for pid in descendants(server.proc.pid):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            ppid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            continue
        if ppid == server.proc.pid and b"multiprocessing" in cmd:
            mem = family_memory(pid)
            if len(mem) >= 1:
                out[pid] = sum(cur for cur, _ in mem.values())
    return out


def part_memory(root: Path, n: int) -> dict[str, Any]:
    server = start_server(root, "memory", CYCLETIME_LOG_LEVEL="INFO")
    samples: list[tuple[int, dict[int, int]]] = []
    try:
        wait_ready(server)
        with server.client(key=None) as c:
            samples.append((0, _runner_rss(server)))
            for k in range(n):
                job = wait_final(c, submit(c, cheap_task(40000 + k)))
                if job["state"] != "succeeded":
                    raise RuntimeError(job)
                if (k + 1) % 50 == 0:
                    samples.append((k + 1, _runner_rss(server)))
                    print(
                        f"  after {k + 1} jobs: "
                        + ", ".join(
                            f"pid {p}: {kb / 1024:.0f} MB"
                            for p, kb in sorted(samples[-1][1].items())
                        ),
                        flush=True,
                    )
        log = server.log_path.read_text()
    finally:
        server.stop()
    peak = max(kb for _, s in samples for kb in s.values()) / 1024
    recycles = len(re.findall(r"replaced after \d+ jobs", log)) + len(
        re.findall(r"replaced at \d+ MB", log)
    )
    out = {
        "jobs": n,
        "peak_planner_tree_mb": peak,
        "recycles_logged": recycles,
        "samples": [(k, sorted(v / 1024 for v in s.values())) for k, s in samples],
    }
    print(
        f"memory: {n} consecutive jobs, peak planning process + pair processes {peak:.0f} MB; "
        f"samples (jobs, MB per planning process): {out['samples']}",
        flush=True,
    )
    return out


def part_wrk(root: Path, seconds: int) -> dict[str, Any]:
    if shutil.which("wrk") is None:
        print("wrk: not installed (apt-get install wrk)")
        return {}
    # The service's defaults for what decides a read's latency: jobs at nice 10, INFO log with
    # uvicorn's access log.
    server = start_server(root, "wrk", CYCLETIME_LOG_LEVEL="INFO", CYCLETIME_JOB_NICE="10")
    try:
        wait_ready(server)
        with server.client(key=None) as c:
            plate = planner.example_task("plate")
            jid = submit(c, plate)  # 20 holes, default options: computes pairs on both cores
            while c.get(f"/v1/jobs/{jid}").json()["stage"] != "matrix":
                time.sleep(0.05)
            lua = root / "over1s.lua"
            lua.write_text(
                "done = function(summary, latency, requests)\n"
                "  local n = 0\n"
                "  for _, p in pairs({50, 90, 99, 99.9, 99.99}) do\n"
                "    io.write(string.format('pct %g %d\\n', p, latency:percentile(p)))\n"
                "  end\n"
                "  io.write(string.format('max %d\\n', latency.max))\n"
                "  io.write(string.format('errors %d %d %d %d %d\\n', summary.errors.connect, "
                "summary.errors.read, summary.errors.write, summary.errors.status, "
                "summary.errors.timeout))\n"
                "end\n"
            )
            proc = subprocess.run(
                [
                    "wrk",
                    "-t2",
                    "-c200",
                    f"-d{seconds}s",
                    "--timeout",
                    "10s",
                    "--latency",
                    "-s",
                    str(lua),
                    f"{server.url}/v1/jobs/{jid}",
                ],
                capture_output=True,
                text=True,
                check=False,
            )
            state = c.get(f"/v1/jobs/{jid}").json()
            c.delete(f"/v1/jobs/{jid}")
    finally:
        server.stop()
    text = proc.stdout
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text)[1])  # type: ignore[index]
    pcts = {float(m[1]): int(m[2]) / 1000 for m in re.finditer(r"pct (\S+) (\d+)", text)}
    mx = int(re.search(r"max (\d+)", text)[1]) / 1000  # type: ignore[index]
    errors = [int(x) for x in re.search(r"errors (.*)", text)[1].split()]  # type: ignore[index]
    out = {
        "rps": rps,
        "p50_ms": pcts.get(50.0),
        "p99_ms": pcts.get(99.0),
        "p99_9_ms": pcts.get(99.9),
        "max_ms": mx,
        "errors": errors,
        "job_state": state["state"],
        "job_stage": state["stage"],
    }
    print(
        f"wrk -t2 -c200 {seconds} s on a status while a job computes pairs ({state['stage']}, "
        f"{state['progress']['pairs_done']} pairs): {rps:.0f} req/s, p50 {out['p50_ms']:.1f} ms, "
        f"p99 {out['p99_ms']:.1f} ms, p99.9 {out['p99_9_ms']:.1f} ms, max {mx:.0f} ms "
        f"(target: none over 1000 ms); errors connect/read/write/status/timeout {errors}",
        flush=True,
    )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--parts", default="small,throughput,fair,flood,memory,wrk")
    ap.add_argument("--small-jobs", type=int, default=40)
    ap.add_argument("--throughput-jobs", type=int, default=60)
    ap.add_argument("--fair-jobs", type=int, default=5)
    ap.add_argument("--flood", type=int, default=2000)
    ap.add_argument("--flood-bound", type=int, default=200)
    ap.add_argument("--memory-jobs", type=int, default=500)
    ap.add_argument("--wrk-s", type=int, default=20)
    ap.add_argument("--json", type=Path, help="write the figures here too")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    print(f"load average at start: {os.getloadavg()}", flush=True)
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-service-") as tmp:
        root = Path(tmp)
        if "small" in parts:
            figures["small"] = part_small(root, args.small_jobs)
        if "throughput" in parts:
            figures["throughput"] = part_throughput(root, args.throughput_jobs)
        if "fair" in parts:
            figures["fair"] = part_fair(root, args.fair_jobs)
        if "flood" in parts:
            figures["flood"] = part_flood(root, args.flood, args.flood_bound)
        if "memory" in parts:
            figures["memory"] = part_memory(root, args.memory_jobs)
        if "wrk" in parts:
            figures["wrk"] = part_wrk(root, args.wrk_s)
    print(f"load average at end: {os.getloadavg()}")
    print(json.dumps(figures, indent=1, default=str))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
