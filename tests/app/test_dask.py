"""The Dask backend: a real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1.

A real uvicorn server (``CYCLETIME_EXECUTOR=tcp://127.0.0.1:<port>``) plans through the cluster,
and its results are compared bit for bit with the local backend's (a process pool, in this
process). One worker is killed with SIGKILL while it computes a pair: the job completes, with
the same result. A scheduler that does not answer makes ``/readyz`` 503 and jobs fail with
``ExecutorUnavailableError``. The executor itself: the robot is scattered once to every worker
and the pair tasks only reference it; a task the cluster drops is resubmitted.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from distributed import Client, Future

import planner
from app.core.config import Settings
from app.jobs.procs import DaskPairExecutor, ExecutorUnavailableError, make_pair_executor
from app.schemas.planning import CHEAP_OPTIONS
from tests.app.test_e2e import Server, _free_port
from tests.helpers import submit_job, wait_job

DASK = str(Path(sys.executable).with_name("dask"))
# Run a command so that it dies with this process (PR_SET_PDEATHSIG survives exec).
_DIE_WITH_US = (
    "import os, sys; from app.jobs.procs import die_with_parent; "
    "die_with_parent(int(sys.argv[1])); os.execv(sys.argv[2], sys.argv[2:])"
)
ROOT = Path(__file__).resolve().parents[2]


def _points(n: int, shift: float) -> list[dict[str, Any]]:
    """``n`` joint-space points of arm3 in front of the robot."""
    return [
        {"id": f"p{k}", "q": [round(-0.7 + 0.3 * k + shift, 4), 0.35, round(-1.1 + 0.12 * k, 4)]}
        for k in range(n)
    ]


def _task(n: int, shift: float = 0.0) -> dict[str, Any]:
    return {
        "name": f"dask {n}",
        "robot": {"builtin": "arm3"},
        "points": _points(n, shift),
        "start": {"q": [0.0, 0.3, -1.2]},
        "options": CHEAP_OPTIONS,
    }


TASK_A = _task(5)
TASK_B = _task(8, shift=0.05)  # other pairs: none of them is in the server's pair store


class Cluster:
    """A scheduler and named workers (``--nthreads 1 --no-nanny``) as subprocesses."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def _spawn(self, name: str, *args: str) -> None:
        with (self.root / f"{name}.log").open("ab") as log:
            self.procs[name] = subprocess.Popen(
                [sys.executable, "-c", _DIE_WITH_US, str(os.getpid()), DASK, *args],
                cwd=ROOT,
                stdout=log,
                stderr=log,
            )

    def start(self, n_workers: int = 2) -> Cluster:
        self._spawn("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                    "--no-dashboard")  # fmt: skip
        for k in range(n_workers):
            self.add_worker(f"w{k}")
        with Client(self.address, timeout=60) as c:
            c.wait_for_workers(n_workers, timeout=60)
        return self

    def add_worker(self, name: str) -> None:
        self._spawn(
            name, "worker", self.address, "--name", name, "--nthreads", "1", "--no-nanny",
            "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(self.root / name),
        )  # fmt: skip

    def log(self, name: str) -> str:
        return (self.root / f"{name}.log").read_text(errors="replace")[-3000:]

    def kill(self, name: str) -> None:
        self.procs[name].send_signal(signal.SIGKILL)
        self.procs[name].wait()

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """Scheduler + two workers for this module."""
    c = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        yield c.start()
    finally:
        c.stop()


@pytest.fixture(scope="module")
def server(cluster: Cluster, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """``cycletime serve`` with its pairs on the cluster."""
    root = tmp_path_factory.mktemp("dask_server")
    s = Server(root / "data", root / "server.log", CYCLETIME_EXECUTOR=cluster.address).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def observer(cluster: Cluster) -> Iterator[Client]:
    """A client of the test's own, to watch the scheduler (which records every pair task's
    dependencies as it starts)."""
    with Client(cluster.address, timeout=30) as c:
        _record_pair_dependencies(c)
        yield c


def _local(task: dict[str, Any]) -> dict[str, Any]:
    """The task planned with the local backend (a 2-process pool)."""
    ex = make_pair_executor(2, "local")
    try:
        return planner.plan(planner.Task.from_dict(task), executor=ex).as_dict()
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _run(
    s: Server, task: dict[str, Any], while_running: Callable[[str], None] | None = None
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Submit, optionally act while it runs, wait for the end: (job, result or None)."""
    with s.client(key=None) as c:
        jid = submit_job(c, task)["id"]
        if while_running is not None:
            while_running(jid)
        job = wait_job(c, jid, poll_s=0.05)
        result = c.get(f"/v1/jobs/{jid}/result").json() if job["state"] == "succeeded" else None
    return job, result


def _assert_same_plan(got: dict[str, Any], ref: dict[str, Any]) -> None:
    """Bit for bit: order, cycle time, both matrices, every leg's path and time, baselines."""
    for key in ("order", "cycle_time_s", "matrix_s", "line_matrix_s", "nodes", "baselines", "ik"):
        assert got[key] == ref[key], key
    for mine, theirs in zip(got["legs"], ref["legs"], strict=True):
        for key in ("from", "to", "duration_s", "line_duration_s", "params", "verification"):
            assert mine[key] == theirs[key], key


def test_settings_accept_a_scheduler_address() -> None:
    """CYCLETIME_EXECUTOR takes a Dask scheduler address."""
    s = Settings(executor=" tcp://scheduler:8786 ")
    assert s.executor == "tcp://scheduler:8786"


def test_readyz_reports_the_cluster(server: Server) -> None:
    """/readyz names the scheduler and its workers."""
    r = httpx.get(f"{server.url}/readyz", timeout=10)
    assert r.status_code == 200, r.text
    assert r.json()["checks"]["executor"].startswith("ok: Dask scheduler tcp://127.0.0.1:")
    assert "2 worker(s), 2 thread(s)" in r.json()["checks"]["executor"]


def test_plan_on_dask_is_the_local_plan(server: Server, observer: Client) -> None:
    """A job planned on the cluster equals the local backend's plan bit for bit; its robot was
    scattered once, by the job's client."""
    _pair_dependencies(observer)
    job, result = _run(server, TASK_A)
    assert job["state"] == "succeeded", job
    assert result is not None and result["matrix"]["pairs_computed"] == 15
    _assert_same_plan(result, _local(TASK_A))
    scatters = [e for e in _events(observer, "scatter") if "cycletime-job" in e["client"]]
    assert [e["count"] for e in scatters] == [1]
    # Each of the 15 pair tasks depended on one and the same scattered robot, nothing else.
    deps = _pair_dependencies(observer)
    assert len(deps) == 15 and len({tuple(d) for d in deps.values()}) == 1
    (robot_key,) = next(iter(deps.values()))
    assert robot_key.startswith("Robot-")


def test_worker_killed_mid_job(server: Server, cluster: Cluster, observer: Client) -> None:
    """SIGKILL a worker while it computes a pair: the job completes with the local result."""
    victim = next(
        a for a, info in observer.scheduler_info()["workers"].items() if info["name"] == "w1"
    )
    killed_with: list[str] = []

    def kill_mid_pair(_: str) -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            busy = [k for k in observer.processing(victim)[victim] if "compute_pair" in str(k)]
            if busy:
                cluster.kill("w1")
                killed_with.extend(map(str, busy))
                return
            time.sleep(0.01)
        raise AssertionError(f"w1 never ran a pair:\n{cluster.log('w1')}")

    job, result = _run(server, TASK_B, kill_mid_pair)
    assert killed_with, "the worker was not killed"
    assert job["state"] == "succeeded", (job, server.log_path.read_text()[-3000:])
    assert result is not None and result["matrix"]["pairs_computed"] == 36
    assert result["matrix"]["failures"] == []
    removed = _events(observer, "remove-worker")
    assert removed and set(killed_with) <= set(removed[-1]["processing"])
    _assert_same_plan(result, _local(TASK_B))


def test_executor_ships_the_robot_once(cluster: Cluster, observer: Client) -> None:
    """The pair tasks depend on one scattered robot held by every worker; the window is the
    cluster's threads; a task the cluster drops is resubmitted, not lost."""
    robot = planner.load_builtin_robot("arm3")
    params = planner.TransferParams.from_dict(CHEAP_OPTIONS["transfer"])
    qs = np.array([p["q"] for p in _points(4, shift=0.11)])
    ex = DaskPairExecutor(cluster.address, timeout_s=10)
    try:
        n_workers = len(observer.scheduler_info()["workers"])
        assert ex._max_workers == n_workers  # the fill's window reads it
        _pair_dependencies(observer)
        futs = [ex.submit(planner.compute_pair, robot, qs[0], q, params) for q in qs[1:]]
        futs.append(ex.submit(planner.compute_pair, robot, qs[1], qs[2], params))
        (scattered,) = ex.robot_futures.values()
        robot_key = scattered.key
        assert len(ex.client.who_has([scattered])[robot_key]) == n_workers  # on every worker
        outcomes = [f.result(timeout=60) for f in futs]
        deps = _pair_dependencies(observer)
        assert len(deps) == 4 and all(d == [robot_key] for d in deps.values()), deps
        assert all(o.ok for o in outcomes)
        ref = planner.compute_pair(robot, qs[0], qs[1], params)
        assert (outcomes[0].duration_s, outcomes[0].params) == (ref.duration_s, ref.params)

        dropped = ex.submit(time.sleep, 1.0)
        key = _wait_for_task(observer, "sleep")
        Future(key, client=ex.client).cancel(force=True)  # as the cluster would on lost data
        assert dropped.result(timeout=30) is None and not dropped.cancelled()
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
    with pytest.raises(RuntimeError, match="after shutdown"):
        ex.submit(time.sleep, 0)


def test_cancelled_fill_keeps_the_pairs_in_flight(cluster: Cluster) -> None:
    """A fill cancelled on the cluster waits for its pairs in flight and keeps them (as with the
    local pool): none of them ends as an error."""
    robot = planner.load_builtin_robot("arm3")
    params = planner.TransferParams.from_dict(CHEAP_OPTIONS["transfer"])
    qs = np.array([p["q"] for p in _points(6, shift=-0.07)])
    done = [0]

    def progress(n: int, total: int) -> None:
        done[0] = n

    ex = DaskPairExecutor(cluster.address, timeout_s=10)
    try:
        m = planner.fill_transfer_matrix(
            robot, qs, params, executor=ex, progress=progress, cancel=lambda: done[0] >= 1
        )
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
    assert m.cancelled and 2 <= m.pairs_computed < m.pairs_total  # the first + those in flight
    assert all(o.status is planner.PairStatus.OK for o in m.outcomes.values()), m.outcomes


FILL_DEADLINE_S = 180.0
"""A fill through a cluster whose worker is killed must end within this (it takes seconds)."""


def _fill_within(
    deadline_s: float,
    ex: DaskPairExecutor,
    robot: planner.Robot,
    qs: np.ndarray,
    params: planner.TransferParams,
    progress: Callable[[int, int], None],
) -> planner.TransferMatrix:
    """The fill in a thread: a fill that does not end within ``deadline_s`` fails the test with
    the state of its pairs and of the cluster, instead of hanging the run (seen once in a full
    suite, never reproduced alone; the shutdown in the caller's ``finally`` releases it)."""
    import threading

    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["m"] = planner.fill_transfer_matrix(
                robot, qs, params, executor=ex, progress=progress
            )
        except BaseException as exc:  # re-raised in the test's thread
            out["exc"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(deadline_s)
    if t.is_alive():
        pending = {repr(o): repr(i) for o, i in ex._pending.items()}
        robots = {k: f.status for k, f in ex.robot_futures.items()}
        workers = list(ex.client.scheduler_info().get("workers", {}))
        pytest.fail(
            f"the fill did not end within {deadline_s:g} s: pending {pending}, robots {robots}, "
            f"workers {workers}"
        )
    if "exc" in out:
        raise out["exc"]
    return out["m"]  # type: ignore[no-any-return]


def test_lost_robot_is_scattered_again(tmp_path: Path) -> None:
    """The only worker holding the robot dies mid-fill and another joins: the scheduler drops the
    pairs that needed the lost robot, the executor scatters it again and resubmits them, and the
    fill completes with the serial result."""
    small = Cluster(tmp_path).start(n_workers=1)
    robot = planner.load_builtin_robot("arm3")
    params = planner.TransferParams.from_dict(CHEAP_OPTIONS["transfer"])
    qs = np.array([p["q"] for p in _points(5, shift=0.03)])

    def progress(done: int, total: int) -> None:
        if done == 2:
            small.kill("w0")
            small.add_worker("w1")

    try:
        ex = DaskPairExecutor(small.address, timeout_s=30)
        try:
            m = _fill_within(FILL_DEADLINE_S, ex, robot, qs, params, progress)
            scatters = [e for e in _events(ex.client, "scatter") if e["client"] == ex.client.id]
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
    finally:
        small.stop()
    assert len(scatters) == 2, scatters  # the first one, and again after the loss
    assert m.pairs_computed == m.pairs_total and not m.failures
    ref = planner.fill_transfer_matrix(robot, qs, params)
    np.testing.assert_array_equal(m.duration_s, ref.duration_s)


# Functions run on the scheduler are nested, so that cloudpickle ships them by value (the
# scheduler does not import this module).


def _events(observer: Client, action: str) -> list[dict[str, Any]]:
    """The scheduler's events of one kind, reduced to plain data."""

    def pick(dask_scheduler: Any) -> list[dict[str, Any]]:
        return [
            {
                "client": str(e.get("client")),
                "count": e.get("count"),
                "processing": sorted(str(k) for k in e.get("processing-tasks", ())),
            }
            for _, e in dask_scheduler.get_events("all")
            if isinstance(e, dict) and e.get("action") == action
        ]

    return list(observer.run_on_scheduler(pick))


def _record_pair_dependencies(observer: Client) -> None:
    """Make the scheduler note the dependencies of every pair task that starts processing."""
    from distributed.diagnostics.plugin import SchedulerPlugin

    class PairDependencies(SchedulerPlugin):
        name = "pair-dependencies"

        def __init__(self) -> None:
            self.seen: dict[str, list[str]] = {}

        async def start(self, scheduler: Any) -> None:
            self.scheduler = scheduler

        def transition(self, key: Any, start: str, finish: str, *args: Any, **kw: Any) -> None:
            if finish == "processing" and "compute_pair" in str(key):
                deps = self.scheduler.tasks[key].dependencies
                self.seen[str(key)] = sorted(str(d.key) for d in deps)

    observer.register_plugin(PairDependencies())


def _pair_dependencies(observer: Client) -> dict[str, list[str]]:
    """Pair task -> the keys it depended on, for the pair tasks started since the last call."""

    def take(dask_scheduler: Any) -> dict[str, list[str]]:
        plugin = dask_scheduler.plugins["pair-dependencies"]
        seen, plugin.seen = plugin.seen, {}
        return dict(seen)

    return dict(observer.run_on_scheduler(take))


def _wait_for_task(observer: Client, prefix: str) -> str:
    """The key of the first task named ``prefix...`` once the scheduler has it."""

    def keys(dask_scheduler: Any) -> list[str]:
        return [str(k) for k in dask_scheduler.tasks if str(k).startswith(prefix)]

    t0 = time.monotonic()
    while time.monotonic() - t0 < 10:
        if found := observer.run_on_scheduler(keys):
            return str(found[0])
        time.sleep(0.02)
    raise AssertionError(f"no {prefix} task reached the scheduler")


def test_scheduler_unreachable(tmp_path: Path) -> None:
    """No scheduler: /readyz is 503 and says so; a job fails with ExecutorUnavailableError."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    s = Server(
        tmp_path / "data",
        tmp_path / "server.log",
        CYCLETIME_EXECUTOR=address,
        DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s",
    ).start()
    try:
        r = httpx.get(f"{s.url}/readyz", timeout=10)
        assert r.status_code == 503 and r.json()["status"] == "not ready"
        assert r.json()["checks"]["executor"] == (
            f"error: the Dask scheduler at {address} is unreachable: "
            f"Timed out trying to connect to {address} after 2 s"
        )
        job, _ = _run(s, TASK_A)
    finally:
        s.stop()
    assert job["state"] == "failed"
    assert job["error_detail"]["type"] == "ExecutorUnavailableError"
    assert job["error_detail"]["value"] == address
    assert job["error"].startswith(f"the Dask scheduler at {address} (CYCLETIME_EXECUTOR) did not")


def test_executor_unavailable_is_a_planner_error() -> None:
    """The job run records it as the job's structured error (its PlannerError branch)."""
    exc = ExecutorUnavailableError("x", field="CYCLETIME_EXECUTOR", value="tcp://h:1")
    assert isinstance(exc, planner.PlannerError)
    assert exc.as_dict() == {
        "type": "ExecutorUnavailableError",
        "message": "x",
        "field": "CYCLETIME_EXECUTOR",
        "value": "tcp://h:1",
    }
