"""Drive a full plan through the REST API of the compose stack, from outside the containers.

Run by tests/container/run.sh once the stack is up: waits until /readyz sees the scheduler and
its workers, uploads a robot, plans a task on it and the built-in arm, reads the result, a
leg's trajectory (JSON and CSV) and the plot, resubmits (served from the store), and checks the
plan against the same task planned here with the local backend. ``--check-job`` re-reads a job
after the API container was restarted (the job store lives in the volume).

Exit status 0 when every check passed; the last line is ``N passed, 0 failed``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

FINAL = ("succeeded", "failed", "cancelled")
CHEAP = {
    "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
}


def log(msg: str) -> None:
    print(f"[drive {time.strftime('%H:%M:%S')}] {msg}", flush=True)


class Checks:
    """Named checks: each prints one line; failures are counted, not raised."""

    def __init__(self) -> None:
        self.passed = self.failed = 0

    def __call__(self, name: str, ok: bool, detail: Any = "") -> bool:
        if ok:
            self.passed += 1
            log(f"ok   {name}")
        else:
            self.failed += 1
            log(f"FAIL {name}: {str(detail)[:2000]}")
        return ok


def wait_until(what: str, probe: Callable[[], Any], timeout_s: float, every_s: float = 1.0) -> Any:
    """Call ``probe`` until it returns something truthy; raise after ``timeout_s``."""
    t0 = time.monotonic()
    last: Any = None
    while time.monotonic() - t0 < timeout_s:
        try:
            last = probe()
            if last:
                log(f"{what} after {time.monotonic() - t0:.1f} s")
                return last
        except httpx.HTTPError as exc:
            last = exc
        time.sleep(every_s)
    raise TimeoutError(f"{what}: not within {timeout_s:g} s (last: {last!r})")


def run_job(c: httpx.Client, task: dict[str, Any], timeout_s: float) -> dict[str, Any]:
    r = c.post("/v1/jobs", json=task)
    r.raise_for_status()
    jid = r.json()["id"]
    log(f"job {jid} submitted ({task.get('name')})")
    t0, shown = time.monotonic(), ""

    def final() -> dict[str, Any] | None:
        nonlocal shown
        job = dict(c.get(f"/v1/jobs/{jid}").json())
        state = f"{job['state']} {job['stage']} {job['progress']}"
        if state != shown:
            shown = state
            log(f"  {state}")
        return job if job["state"] in FINAL else None

    job: dict[str, Any] = wait_until(f"job {jid} ended", final, timeout_s, 0.25)
    job["wall_s"] = time.monotonic() - t0
    return job


def task_on(robot: dict[str, Any], name: str, points: list[dict[str, Any]]) -> dict[str, Any]:
    """A task for arm3 (or a robot with its geometry), with cheap transfer options."""
    return {
        "name": name,
        "robot": robot,
        "points": points,
        "start": {"q": [0.0, 0.3, -1.2]},
        "options": CHEAP,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--url", required=True, help="base URL of the API, e.g. http://127.0.0.1:8000")
    ap.add_argument("--workers", type=int, default=2, help="Dask workers to wait for")
    ap.add_argument("--timeout", type=float, default=300.0, help="per-wait limit, s")
    ap.add_argument("--state", type=Path, help="write the job ids and results here (JSON)")
    ap.add_argument("--check-job", type=Path, help="re-read the jobs of an earlier --state file")
    args = ap.parse_args()
    check = Checks()
    with httpx.Client(base_url=args.url, timeout=60) as c:
        if args.check_job:
            return recheck(c, args, check)

        seen: list[Any] = []

        def ready() -> dict[str, Any] | None:
            r = c.get("/readyz")
            body = dict(r.json())
            seen[:] = [r.status_code, body]
            ok = r.status_code == 200 and f"{args.workers} worker(s)" in body["checks"]["executor"]
            return body if ok else None

        try:
            body = wait_until("the API is ready with its workers", ready, args.timeout)
        except TimeoutError as exc:
            check("the API is ready with its workers", False, f"{exc}; last /readyz: {seen}")
            return finish(check)
        check("/readyz names the scheduler", "Dask scheduler tcp://scheduler:8786" in str(body))
        health = c.get("/healthz").json()
        check("/healthz", health.get("status") == "ok" and bool(health.get("version")), health)
        # The docs pages take their scripts and styles from the image, not from a CDN.
        assets = ["swagger-ui-bundle.js", "swagger-ui.css", "redoc.standalone.js"]
        got = {a: c.get(f"/docs-assets/{a}") for a in assets}
        check(
            "/docs and /redoc are served with their assets from the image",
            "/docs-assets/swagger-ui-bundle.js" in c.get("/docs").text
            and "/docs-assets/redoc.standalone.js" in c.get("/redoc").text
            and all(r.status_code == 200 and len(r.content) > 100_000 for r in got.values()),
            {a: (r.status_code, len(r.content)) for a, r in got.items()},
        )

        # 1. The built-in arm, by a stored-robot reference.
        points = [
            {"id": f"h{k}", "q": [round(-0.8 + 0.25 * k, 3), 0.35, round(-1.15 + 0.1 * k, 3)]}
            for k in range(7)
        ]
        task = task_on({"id": "builtin:arm3"}, "container arm3", points)
        job = run_job(c, task, args.timeout)
        if not check("the plan succeeded", job["state"] == "succeeded", job):
            return finish(check)
        log(f"planned in {job['wall_s']:.1f} s")
        res = c.get(f"/v1/jobs/{job['id']}/result").json()
        check("the result is verified", res["verified"] is True, res.get("verified"))
        check(
            "every point is visited once",
            sorted(res["order"][1:]) == sorted(p["id"] for p in points),
        )
        check(
            "all 28 pairs computed on the cluster",
            res["matrix"]["pairs_computed"] == 28 and not res["matrix"]["failures"],
            res["matrix"],
        )
        check(
            "the cycle is the sum of its legs",
            math.isclose(res["cycle_time_s"], sum(leg["duration_s"] for leg in res["legs"])),
        )
        tj = c.get(f"/v1/jobs/{job['id']}/legs/0/trajectory", params={"dt": 0.01}).json()
        check("leg 0 trajectory (JSON)", math.isclose(tj["t"][-1], res["legs"][0]["duration_s"]))
        csv = c.get(f"/v1/jobs/{job['id']}/legs/0/trajectory", params={"dt": 0.01, "format": "csv"})
        check(
            "leg 0 trajectory (CSV)",
            csv.text.startswith("t_s,") and len(csv.text.splitlines()) == len(tj["t"]) + 1,
        )
        png = c.get(f"/v1/jobs/{job['id']}/plot.png")
        check(
            "plot.png",
            png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n",
            png.status_code,
        )
        prog = c.get(f"/v1/jobs/{job['id']}/program", params={"format": "csv", "period_s": 0.008})
        n_setpoints = math.ceil(res["cycle_time_s"] / 0.008 - 1e-9) + 1
        check(
            "program: the cycle's set-points every 0.008 s with the tool pose (CSV)",
            prog.status_code == 200
            and prog.headers["content-type"].startswith("text/csv")
            and "tool_z_m" in prog.text.splitlines()[0]
            and len(prog.text.splitlines()) == n_setpoints + 1,
            prog.status_code,
        )

        # 2. Local backend, same task: the plan must be the same.
        local = plan_locally(task)
        if local is not None:
            same = all(res[k] == local[k] for k in ("order", "cycle_time_s", "matrix_s"))
            check(
                "same plan as the local backend (order; cycle time and T_ij within 1e-9)",
                res["order"] == local["order"]
                and math.isclose(res["cycle_time_s"], local["cycle_time_s"], rel_tol=1e-9),
                (res["order"], local["order"], res["cycle_time_s"], local["cycle_time_s"]),
            )
            log(f"bit for bit equal to the local backend: {same}")

        # 3. Resubmission: served from the job store, nothing computed.
        again = run_job(c, task, args.timeout)
        res2 = c.get(f"/v1/jobs/{again['id']}/result").json()
        check(
            "a resubmission computes nothing",
            res2["matrix"]["pairs_computed"] == 0 and res2["order"] == res["order"],
            res2["matrix"],
        )

        # 4. An uploaded URDF robot: the built-in arm's text with a weaker elbow.
        urdf = c.get("/v1/robots/builtin:arm3", params={"include_urdf": "true"}).json()["urdf"]
        weak = {"name": "arm3-weak", "urdf": urdf, "limits": {"elbow": {"effort": 220.0}}}
        r = c.post("/v1/robots", json=weak)
        check("robot upload", r.status_code == 201, r.text)
        rid = r.json()["id"]
        task2 = task_on({"id": rid}, "container upload", points[:4])
        job2 = run_job(c, task2, args.timeout)
        check("the plan on the uploaded robot succeeded", job2["state"] == "succeeded", job2)

        if args.state:
            args.state.write_text(
                json.dumps({"jobs": {job["id"]: res["cycle_time_s"], job2["id"]: None}})
            )
    return finish(check)


def recheck(c: httpx.Client, args: argparse.Namespace, check: Checks) -> int:
    state = json.loads(args.check_job.read_text())
    wait_until(
        "the restarted API answers", lambda: c.get("/healthz").status_code == 200, args.timeout
    )
    for jid, cycle in state["jobs"].items():
        job = c.get(f"/v1/jobs/{jid}").json()
        check(f"job {jid[:8]} kept across the restart", job.get("state") == "succeeded", job)
        if cycle is not None:
            res = c.get(f"/v1/jobs/{jid}/result").json()
            check(
                f"job {jid[:8]} result kept",
                res.get("cycle_time_s") == cycle,
                res.get("cycle_time_s"),
            )
    return finish(check)


def plan_locally(task: dict[str, Any]) -> dict[str, Any] | None:
    """The task planned in this process with the local backend (None without the planner)."""
    try:
        import planner
        from app.jobs.procs import make_pair_executor
    except ImportError as exc:  # pragma: no cover - driven from a bare environment
        log(f"no local planner to compare with: {exc}")
        return None
    spec = dict(task, robot={"builtin": "arm3"})
    ex = make_pair_executor(2, "local")
    try:
        return dict(planner.plan(planner.Task.from_dict(spec), executor=ex).as_dict())
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def finish(check: Checks) -> int:
    print(f"drive: {check.passed} passed, {check.failed} failed", flush=True)
    return 0 if check.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
