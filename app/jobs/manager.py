"""The job manager: a thread of the server that runs queued jobs in warm planning processes.

The planner's work never runs in the server process: neither in its event loop nor under its
GIL. The manager keeps ``CYCLETIME_CONCURRENT_JOBS`` long-lived planning processes (*runners*,
:mod:`app.jobs.runner`) that keep the compiled kernels and their pair pools loaded across jobs.
When a runner is free the manager claims a queued job for it (atomically, in the store; the
order is :mod:`app.jobs.queue`'s) and sends it the job; it supervises every run each
``poll_interval_s``, and at once when a runner reports or dies:

* **time limit** — a run longer than ``CYCLETIME_JOB_TIME_LIMIT_S`` is killed (with its runner,
  which is replaced) and its job ``failed`` (the stored pairs stay: a resubmission resumes);
* **cancel** — a running job flagged by ``DELETE /v1/jobs/{id}`` stops by itself once the pairs
  in flight finish (the run polls the flag during the T_ij fill, and as each stage begins); a
  run that has not stopped ``CANCEL_GRACE_S`` after the flag outside the fill is killed with its
  runner (nothing in flight there is worth keeping);
* **crash** — a runner that dies during a run without recording its end (the OOM killer, a
  segfault in a native library) costs that job only: it is requeued while it has runs left
  (``CYCLETIME_JOB_MAX_ATTEMPTS``), else ``failed`` with the exit code or signal; a fresh runner
  takes the dead one's place;
* **preemption** — while the small-job lane runs a job, the pair processes of the large jobs
  are paused (SIGSTOP, then SIGCONT), for ``PREEMPT_MAX_S`` at most and never more than half of
  the time (see :meth:`JobManager._pause_large`);
* **recycling** — a runner is replaced by a fresh one after ``CYCLETIME_RUNNER_MAX_JOBS`` jobs,
  or once a job has ended with the runner and its pair processes above
  ``CYCLETIME_RUNNER_MAX_RSS_MB`` of resident memory.

At start the manager takes an exclusive lock on the data directory (one server per store) and
requeues every job left ``running`` by a previous server: the next run resumes from the pair
store and, the computation being deterministic, ends with the same result. At stop it kills its
runners and requeues their jobs the same way. Runners are started by the manager's thread,
which lives as long as the server: they die with it, even on SIGKILL.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import IO, Any

from app.core.config import Settings
from app.jobs.models import JobState
from app.jobs.pipeline import FILL_STAGE
from app.jobs.procs import spawn_context
from app.jobs.runner import RunnerConfig, runner_main
from app.jobs.store import JobStore

__all__ = ["CANCEL_GRACE_S", "DataDirLockedError", "JobManager"]

logger = logging.getLogger(__name__)

CANCEL_GRACE_S = 0.5
"""Time a flagged run outside the fill gets to stop by itself before its runner is killed, s."""
PREEMPT_MAX_S = 5.0
"""Longest the pair processes of large jobs are paused for one small job of the lane, s."""


class DataDirLockedError(RuntimeError):
    """Another server already runs jobs from this data directory."""


@dataclass(slots=True)
class _Run:
    job_id: str
    attempt: int
    large: bool = False
    started: float = field(default_factory=time.monotonic)
    cancel_seen: float | None = None
    stage: str | None = None  # of pipeline.STAGES, as the runner reported it


@dataclass(slots=True)
class _Runner:
    """One warm planning process, as the manager sees it."""

    slot: int
    small_only: bool
    process: BaseProcess
    conn: Connection
    run: _Run | None = None
    jobs_done: int = 0
    rss_kb: int = 0
    ready: bool = False
    retiring: bool = False

    @property
    def pid(self) -> int | None:
        return self.process.pid


class JobManager:
    """Runs the store's queued jobs in warm planning processes (see the module docstring).

    Parameters
    ----------
    settings
        The service settings (workers, limits, ``concurrent_jobs``, the small-job lane...).
    store
        The job store (its connection in the manager thread is the manager's own).
    poll_interval_s
        Supervision period, s; a submission, a cancel, a runner's report or death wakes the
        manager at once.
    warm_up
        Let each runner plan a tiny task as it starts (off only in tests of the plumbing).
    """

    def __init__(
        self,
        settings: Settings,
        store: JobStore,
        *,
        poll_interval_s: float = 0.1,
        warm_up: bool = True,
    ) -> None:
        self.settings = settings
        self.store = store
        self.poll_interval_s = poll_interval_s
        self._waiting_told: str | None = None
        self._waiting_at = -1.0
        self.warm_up = warm_up
        self._runners: list[_Runner | None] = []
        self._retiring: list[tuple[BaseProcess, float]] = []
        self._spawned_at: dict[int, float] = {}
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock_file: IO[str] | None = None
        self._ctx = spawn_context()
        self.last_tick: float = 0.0
        self.recycled: int = 0
        """Runners replaced after their job count or memory bound (for tests and logs)."""
        self.preemptions: int = 0
        """Times the large jobs' pair processes were paused for the lane (for tests and logs)."""
        self._paused: list[int] = []  # pair processes of large jobs paused for the lane
        self._paused_at = 0.0
        self._no_pause_before = 0.0

    # ---------------------------------------------------------------------------- lifecycle

    def start(self) -> list[str]:
        """Lock the data directory, requeue jobs left running, start the thread.

        Returns the ids of the requeued jobs.

        Raises
        ------
        DataDirLockedError
            Another server holds the data directory.
        """
        self._take_lock(self.store.path.with_suffix(".lock"))
        requeued = self.store.requeue_running()
        for jid in requeued:
            logger.warning("job %s was running when the last server stopped: requeued", jid)
        self._thread = threading.Thread(target=self._loop, name="cycletime-jobs", daemon=True)
        self._thread.start()
        return requeued

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop the thread, kill the runners and requeue their jobs."""
        self._stopping.set()
        self.wake()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._resume_large()
        for runner in self._live_runners():
            run = runner.run
            self._kill(runner.process)
            if run is not None and self.store.requeue(run.job_id, run.attempt):
                logger.info("job %s requeued at shutdown", run.job_id)
        for proc, _ in self._retiring:
            self._kill(proc)
        self._runners.clear()
        self._retiring.clear()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    def wake(self) -> None:
        """Look at the queue now (after a submission or a cancel)."""
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wake_w, b"x")

    @property
    def alive(self) -> bool:
        """True while the manager thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def running_pids(self) -> dict[str, int | None]:
        """Job id -> pid of the planning process running it, for the runs in progress."""
        return {r.run.job_id: r.pid for r in self._live_runners() if r.run is not None}

    def runner_pids(self) -> list[int]:
        """Pids of the planning processes (busy or idle)."""
        return [int(r.pid) for r in self._live_runners() if r.pid is not None]

    def runner_stats(self) -> list[dict[str, Any]]:
        """Per planning process: slot, pid, whether it only takes small jobs, ready, jobs run,
        resident memory with its pair processes after its last job (kB), its job."""
        return [
            {
                "slot": r.slot,
                "pid": r.pid,
                "small_only": r.small_only,
                "ready": r.ready,
                "jobs_done": r.jobs_done,
                "rss_kb": r.rss_kb,
                "job_id": None if r.run is None else r.run.job_id,
            }
            for r in self._live_runners()
        ]

    def _live_runners(self) -> list[_Runner]:
        return [r for r in list(self._runners) if r is not None]

    def _take_lock(self, path: Path) -> None:
        f = path.open("a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise DataDirLockedError(
                f"another cycletime server is using the data directory {str(path.parent)!r}"
            ) from None
        self._lock_file = f

    # ---------------------------------------------------------------------------- the loop

    def _slots(self) -> list[bool]:
        """``small_only`` of each runner slot: the general ones, then the small-job lane."""
        n = self.settings.concurrent_jobs
        if n == 0:
            return []
        return [False] * n + ([True] if self.settings.small_job_lane else [])

    def _loop(self) -> None:
        self._runners = [None] * len(self._slots())
        while not self._stopping.is_set():
            try:
                self._tick()
            except Exception:  # the manager must outlive any one bad tick (e.g. a locked db)
                logger.exception("job manager tick failed")
            self.last_tick = time.time()
            waitables: list[Any] = [self._wake_r]
            for r in self._live_runners():
                waitables += [r.conn, r.process.sentinel]
            with contextlib.suppress(OSError, ValueError):
                wait(waitables, self.poll_interval_s)
            with contextlib.suppress(BlockingIOError, OSError):
                while os.read(self._wake_r, 4096):
                    pass

    def _tick(self) -> None:
        self._receive()
        self._reap()
        self._supervise()
        self._check_pause()
        if not self._stopping.is_set():
            self._spawn_missing()
            self._start_runs()
            self._tell_waiting()

    def warming(self) -> tuple[int, int]:
        """(ready, all): the planning processes warm and taking jobs, of those there should be."""
        slots = len(self._slots())
        ready = sum(1 for r in self._live_runners() if r.ready and r.process.is_alive())
        return ready, slots

    def _waiting_reason(self) -> str | None:
        ready, slots = self.warming()
        if ready < slots:
            return (
                f"the planning processes to warm up ({ready} of {slots} ready: they load the "
                "robot models and compile the timing kernels)"
            )
        busy = sum(1 for r in self._live_runners() if r.run is not None)
        if busy:
            return f"a free planning process ({busy} of {slots} are running jobs)"
        return None

    def _tell_waiting(self) -> None:
        """Write what the queued jobs wait for, when it changed or every half second (new
        submissions are told on the next write)."""
        reason = self._waiting_reason()
        now = time.monotonic()
        if reason == self._waiting_told and now - self._waiting_at < 0.5:
            return
        self._waiting_told, self._waiting_at = reason, now
        if self.store.count_jobs(JobState.QUEUED):
            self.store.set_waiting(reason)

    def _spawn_missing(self) -> None:
        now = time.monotonic()
        for slot, small_only in enumerate(self._slots()):
            if self._runners[slot] is not None:
                continue
            if now - self._spawned_at.get(slot, -10.0) < 1.0:
                continue  # a runner that dies as it starts is not restarted in a busy loop
            self._spawned_at[slot] = now
            self._runners[slot] = self._spawn(slot, small_only)

    def _spawn(self, slot: int, small_only: bool) -> _Runner | None:
        cfg = RunnerConfig(
            db_path=str(self.store.path),
            parent_pid=os.getpid(),
            workers=1 if small_only else self.settings.workers,
            executor=self.settings.executor,
            progress_interval_s=self.settings.progress_interval_s,
            log_level=self.settings.log_level,
            nice=self.settings.job_nice,
            warm_up=self.warm_up,
        )
        ours, theirs = self._ctx.Pipe(duplex=True)
        name = f"planner-{slot}{'-small' if small_only else ''}"
        proc = self._ctx.Process(target=runner_main, args=(cfg, theirs), name=name, daemon=False)
        try:
            proc.start()
        except Exception:
            logger.exception("could not start planning process %s", name)
            ours.close()
            return None
        finally:
            theirs.close()
        logger.info("planning process %s started (pid %s)", name, proc.pid)
        return _Runner(slot, small_only, proc, ours)

    def _receive(self) -> None:
        for runner in self._live_runners():
            try:
                while runner.conn.poll():
                    self._on_message(runner, runner.conn.recv())
            except (EOFError, OSError):
                continue  # it died: _reap deals with it

    def _on_message(self, runner: _Runner, msg: tuple[Any, ...]) -> None:
        if msg[0] == "stage":
            if runner.run is not None and runner.run.job_id == msg[1]:
                runner.run.stage = str(msg[2])
        elif msg[0] == "ready":
            runner.ready, runner.rss_kb = True, int(msg[1])
            logger.info("planning process %s ready (%d MB)", runner.pid, runner.rss_kb // 1024)
        elif msg[0] == "done":
            runner.run = None
            runner.jobs_done += 1
            runner.rss_kb = int(msg[3])
            limit_kb = self.settings.runner_max_rss_mb * 1024
            why = None
            if runner.jobs_done >= self.settings.runner_max_jobs:
                why = f"after {runner.jobs_done} jobs (CYCLETIME_RUNNER_MAX_JOBS)"
            elif runner.rss_kb > limit_kb:
                why = (
                    f"at {runner.rss_kb // 1024} MB, over {self.settings.runner_max_rss_mb} MB "
                    "(CYCLETIME_RUNNER_MAX_RSS_MB)"
                )
            if why is not None:
                logger.info("planning process %s replaced %s", runner.pid, why)
                self._retire(runner)
                self.recycled += 1

    def _retire(self, runner: _Runner) -> None:
        """Let an idle runner exit (its slot gets a fresh one at once)."""
        with contextlib.suppress(OSError, ValueError):
            runner.conn.send(("stop",))
        runner.conn.close()
        self._retiring.append((runner.process, time.monotonic()))
        self._runners[runner.slot] = None
        self._spawned_at.pop(runner.slot, None)

    def _reap(self) -> None:
        for proc, since in list(self._retiring):
            if not proc.is_alive() or time.monotonic() - since > 10.0:
                self._kill(proc)
                with contextlib.suppress(ValueError):
                    proc.close()
                self._retiring.remove((proc, since))
        for runner in self._live_runners():
            if runner.process.is_alive():
                continue
            runner.process.join()
            code = runner.process.exitcode
            with contextlib.suppress(ValueError):
                runner.process.close()
            runner.conn.close()
            self._runners[runner.slot] = None
            run = runner.run
            if run is None:
                if not self._stopping.is_set():
                    logger.warning(
                        "idle planning process %s %s; replaced", runner.slot, _exit_text(code)
                    )
                continue
            self._ended_without_report(run, code)

    def _ended_without_report(self, run: _Run, code: int | None) -> None:
        jid = run.job_id
        job = self.store.get_job(jid)
        if job is None or job.state is not JobState.RUNNING or job.attempt != run.attempt:
            return  # the run recorded its end (or was given up on)
        how = _exit_text(code)
        if job.cancel_requested:
            self.store.mark_cancelled(jid, run.attempt)
        elif run.attempt < self.settings.job_max_attempts:
            logger.warning("job %s: its process %s; requeued", jid, how)
            self.store.requeue(jid, run.attempt)
        else:
            logger.error("job %s: its process %s on run %d; failed", jid, how, run.attempt)
            self.store.fail(
                jid,
                run.attempt,
                {
                    "type": "JobCrashed",
                    "message": f"the job process {how} (run {run.attempt} of at most "
                    f"{self.settings.job_max_attempts}); the finished pairs are kept, so a "
                    "resubmission resumes",
                    "value": code,
                },
            )

    def _supervise(self) -> None:
        busy = [r for r in self._live_runners() if r.run is not None]
        if not busy:
            return
        now = time.monotonic()
        limit = self.settings.job_time_limit_s
        flagged = {j.id: j for j in self.store.running_jobs() if j.cancel_requested}
        for runner in busy:
            run = runner.run
            assert run is not None
            jid = run.job_id
            if now - run.started > limit:
                error = {
                    "type": "TimeLimitExceeded",
                    "message": f"the job ran longer than its time limit of {limit:g} s "
                    "(CYCLETIME_JOB_TIME_LIMIT_S) and was stopped; the finished pairs are "
                    "kept, so a resubmission resumes",
                    "value": limit,
                }
                if self.store.fail(jid, run.attempt, error):
                    logger.warning("job %s: over its time limit of %g s, killed", jid, limit)
                    self._kill(runner.process)
                continue
            job = flagged.get(jid)
            if job is None:
                continue
            if run.cancel_seen is None:
                run.cancel_seen = now
            in_fill = run.stage == FILL_STAGE  # it stops by itself after the pairs in flight
            if (
                not in_fill
                and now - run.cancel_seen >= CANCEL_GRACE_S
                and self.store.mark_cancelled(jid, run.attempt)
            ):
                logger.info("job %s: cancelled in stage %s, its process killed", jid, job.stage)
                self._kill(runner.process)

    def _start_runs(self) -> None:
        runners = self._live_runners()
        large_everywhere = all(
            r.run is not None and r.run.large for r in runners if not r.small_only
        )
        for runner in runners:
            if runner.run is not None or not runner.ready or not runner.process.is_alive():
                continue
            # The lane serves small jobs behind large ones, or a backlog of them, and only once
            # every general process is busy: a free (or still warming) one takes the next job,
            # so the lane never overtakes it (at a restart the lane is ready first).
            general_busy = all(r.run is not None for r in runners if not r.small_only)
            if runner.small_only and (
                not general_busy
                or (
                    not large_everywhere
                    and self.store.count_queued(max_points=self.settings.small_job_points) < 2
                )
            ):
                continue
            max_points = self.settings.small_job_points if runner.small_only else None
            claimed = self.store.claim_next(max_points=max_points)
            if claimed is None:
                continue
            large = claimed.n_points > self.settings.small_job_points
            try:
                runner.conn.send(("run", claimed.id, claimed.attempt))
            except (OSError, ValueError):
                logger.warning("planning process %s gone: job %s requeued", runner.pid, claimed.id)
                self.store.requeue(claimed.id, claimed.attempt)
                continue
            self.store.set_pid(claimed.id, claimed.attempt, runner.pid)
            runner.run = _Run(claimed.id, claimed.attempt, large=large)
            logger.info(
                "job %s: run %d started in planning process %s",
                claimed.id,
                claimed.attempt,
                runner.pid,
            )
            if runner.small_only:
                self._pause_large()
            else:
                large_everywhere = all(
                    r.run is not None and r.run.large for r in runners if not r.small_only
                )

    # ------------------------------------------------------------------ preemption by the lane

    def _pause_large(self) -> None:
        """Pause (SIGSTOP) the pair processes of the large jobs while the lane runs a small one.

        Only pair processes: they hold no lock of the store (their planning process writes).
        A pause lasts until the small job ends, ``PREEMPT_MAX_S`` at most, and the pauses take
        at most half of the time (a stream of small jobs slows a large one down by half, at
        worst, and never stops it). SIGKILL, which takes a paused process down too, still
        reaches them when their planning process or the server dies.
        """
        now = time.monotonic()
        if self._paused or now < self._no_pause_before:
            return
        for runner in self._live_runners():
            if runner.small_only or runner.run is None or not runner.run.large:
                continue
            for pid in _children(runner.pid):
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGSTOP)
                    self._paused.append(pid)
        if self._paused:
            self._paused_at = now
            self.preemptions += 1
            logger.info("large jobs' pair processes %s paused for a small job", self._paused)

    def _resume_large(self) -> None:
        if not self._paused:
            return
        for pid in self._paused:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGCONT)
        now = time.monotonic()
        self._no_pause_before = now + (now - self._paused_at)
        logger.info("large jobs' pair processes %s resumed", self._paused)
        self._paused = []

    def _check_pause(self) -> None:
        if not self._paused:
            return
        lane_busy = any(r.small_only and r.run is not None for r in self._live_runners())
        if not lane_busy or time.monotonic() - self._paused_at > PREEMPT_MAX_S:
            self._resume_large()

    @staticmethod
    def _kill(proc: BaseProcess) -> None:
        with contextlib.suppress(ProcessLookupError, ValueError, AttributeError):
            proc.kill()
        with contextlib.suppress(ValueError, AssertionError):
            proc.join(5.0)


def _children(pid: int | None) -> list[int]:
    """The pair processes of a planning process ``pid``: its children but multiprocessing's
    resource tracker (from ``/proc``; none if it is gone)."""
    if pid is None:
        return []
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    out = []
    for child in (int(p) for p in text.split()):
        try:
            if b"resource_tracker" in Path(f"/proc/{child}/cmdline").read_bytes():
                continue  # multiprocessing's bookkeeping, not a pair process
        except OSError:
            continue
        out.append(child)
    return out


def _exit_text(code: int | None) -> str:
    if code is None:
        return "did not report how it ended"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed by {name}"
    return f"exited with code {code} without recording a result"
