"""Warm planning processes: long-lived children of the server that run one job after another.

A job used to get a fresh process, and its pairs a fresh pool whose workers each loaded the
compiled kernels again: ~6 s of start-up for a plan that takes half a second in a warm
process. A *runner* is started once by the job manager (:mod:`app.jobs.manager`), warms up
(imports the planner, loads the built-in arm, plans a three-point task so that every numba
kernel and toppra are loaded, in itself and in each of its pair processes) and then runs the
jobs the manager sends it, keeping its pair pool (``CYCLETIME_WORKERS`` processes) between jobs.

Isolation stays what a process per job gave:

* A runner that dies (native crash, OOM killer, a kill by the manager for a cancel, a time
  limit) costs the job it was running only: the manager requeues or fails that job as it did
  for a job process, and starts a fresh runner in its place.
* A pair process that dies fails the pairs it had (as before); the runner replaces its broken
  pool before the next job.
* The manager replaces a runner after ``CYCLETIME_RUNNER_MAX_JOBS`` jobs, or when the
  resident memory of the runner and its pair processes, reported after each job, is above
  ``CYCLETIME_RUNNER_MAX_RSS_MB``: whatever a job leaks is gone with it.
* A runner and its pair processes die with the server, even on SIGKILL
  (:func:`app.jobs.procs.die_with_parent`, :func:`app.jobs.procs.watch_parent`).

The pipe protocol (pickled tuples): the manager sends ``("run", job_id, attempt)`` or
``("stop",)``; the runner answers ``("ready", rss_kb)`` once warm, ``("stage", job_id, name,
round)`` as each stage of a job begins (:data:`app.jobs.pipeline.StageHook`) and ``("done",
job_id, state, rss_kb)`` after each job (``state`` the final state written, or ``None`` when the
run was fenced off). Everything else about a run (the stage its status shows, progress, end)
goes through the store, as it did from a job process.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import planner
from app.core.logging import configure_logging
from app.jobs import pipeline
from app.jobs.procs import LOCAL, die_with_parent, spawn_context, watch_parent
from app.jobs.store import JobStore

__all__ = ["RunnerConfig", "process_rss_kb", "runner_main", "warm_pair_worker"]

logger = logging.getLogger(__name__)

_WARM_TASK: dict[str, Any] = {
    "robot": {"builtin": "arm3"},
    "points": [
        {"id": "w1", "q": [-0.4, 0.3, -1.0]},
        {"id": "w2", "q": [0.0, 0.5, -1.2]},
        {"id": "w3", "position": [0.95, 0.0, 0.65]},
    ],
    "options": {"transfer": {"max_evaluations": 4}},
}
"""A plan that touches every stage (IK on a position and on given configurations, fill,
sequencing, baselines, legs) in well under a second once the kernels are loaded."""
_WARM_LAZY_OPTIONS: dict[str, Any] = {
    "transfer": {"max_evaluations": 4},
    "sequencer": {"exact_max_n": 2},
    "matrix": {"mode": "lazy"},
}
"""The same points through the lazy matrix's estimates and the memetic GA (a job of more than
12 points uses them: their kernels are loaded at warm-up too)."""


@dataclass(frozen=True, slots=True)
class RunnerConfig:
    """What a runner needs to know (picklable; no secrets).

    Attributes
    ----------
    db_path
        The job store's SQLite file.
    parent_pid
        The server process (the runner dies with it).
    workers
        Pair processes of its pool (1: pairs run in the runner itself).
    executor
        The ``CYCLETIME_EXECUTOR`` setting (a Dask address gets a client per run).
    progress_interval_s
        Least time between two progress writes, s.
    log_level
        Log level name.
    nice
        Niceness added to the runner (its pair processes inherit it).
    warm_up
        Plan a tiny task at start, so that the first job finds everything loaded.
    """

    db_path: str
    parent_pid: int
    workers: int
    executor: str = LOCAL
    progress_interval_s: float = 0.2
    log_level: str = "INFO"
    nice: int = 0
    warm_up: bool = True


def process_rss_kb(pid: int) -> int:
    """Resident memory of a process, kB (``VmRSS``; 0 if it is gone)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return 0


def warm_pair_worker(parent_pid: int) -> None:
    """Initializer of a runner's pair processes: die with the runner, load the kernels."""
    die_with_parent(parent_pid)
    robot = planner.load_builtin_robot("arm3")
    q = _WARM_TASK["points"]
    planner.compute_pair(
        robot,
        _array(q[0]["q"]),
        _array(q[1]["q"]),
        planner.TransferParams(max_evaluations=4),
    )


def _array(values: list[float]) -> Any:
    import numpy as np

    return np.asarray(values, dtype=float)


def _pool_pids(pool: cf.Executor | None) -> list[int]:
    procs = getattr(pool, "_processes", None) or {}
    return [int(p) for p in procs]


def _tree_rss_kb(pool: cf.Executor | None) -> int:
    return process_rss_kb(os.getpid()) + sum(process_rss_kb(p) for p in _pool_pids(pool))


def _make_pool(cfg: RunnerConfig) -> cf.Executor | None:
    """The runner's pair pool, kept across jobs (``None``: a Dask client per run instead)."""
    if cfg.executor != LOCAL:
        return None
    return planner.make_executor(
        max(1, cfg.workers),
        mp_context=spawn_context(),
        initializer=warm_pair_worker,
        initargs=(os.getpid(),),
    )


def _broken(pool: cf.Executor | None) -> bool:
    return bool(getattr(pool, "_broken", False))


def _warm(pool: cf.Executor | None, workers: int) -> None:
    t0 = time.perf_counter()
    if isinstance(pool, cf.ProcessPoolExecutor):
        # One submission per worker before any can finish: the pool starts all of them, and
        # each runs its initializer (the kernels) now, not in the first job.
        futures = [pool.submit(time.sleep, 0.05) for _ in range(workers)]
        cf.wait(futures)
    planner.plan(_WARM_TASK, executor=pool)
    planner.plan({**_WARM_TASK, "options": _WARM_LAZY_OPTIONS}, executor=pool)
    logger.info("planning process %d warm in %.2f s", os.getpid(), time.perf_counter() - t0)


def runner_main(cfg: RunnerConfig, conn: Connection) -> None:
    """Entry point of a runner: warm up, then run the jobs the manager sends until told to stop
    (or until the pipe closes)."""
    die_with_parent(cfg.parent_pid)
    watch_parent(cfg.parent_pid)
    if cfg.nice:
        os.nice(cfg.nice)
    configure_logging(cfg.log_level)
    store = JobStore(Path(cfg.db_path))
    pool = _make_pool(cfg)
    try:
        if cfg.warm_up:
            try:
                _warm(pool, cfg.workers)
            except Exception:  # a failed warm-up only costs speed
                logger.exception("the warm-up of planning process %d failed", os.getpid())
        conn.send(("ready", _tree_rss_kb(pool)))
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                return
            if msg[0] != "run":
                return
            _, job_id, attempt = msg
            if _broken(pool):
                logger.warning("the pair pool of planning process %d broke: replaced", os.getpid())
                pool = _make_pool(cfg)

            def report_stage(name: str, round_: int, job_id: str = job_id) -> None:
                conn.send(("stage", job_id, name, round_))

            state = pipeline.run(
                store,
                job_id,
                attempt,
                workers=cfg.workers,
                executor=cfg.executor,
                progress_interval_s=cfg.progress_interval_s,
                pool=pool,
                on_stage=report_stage,
            )
            conn.send(("done", job_id, None if state is None else state.value, _tree_rss_kb(pool)))
    finally:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        store.close()
