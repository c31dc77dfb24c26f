"""The job manager: a thread of the server that runs queued jobs, each in its own process.

The planner's work never runs in the server process: neither in its event loop nor under its
GIL. The manager thread claims queued jobs in submission order (atomically, in the store),
starts one job process per run (:func:`app.jobs.pipeline.run_job`, ``spawn``), and supervises
it every ``poll_interval_s``:

* **time limit** — a run longer than ``CYCLETIME_JOB_TIME_LIMIT_S`` is killed and its job
  ``failed`` (the stored pairs stay: a resubmission resumes);
* **cancel** — a running job flagged by ``DELETE /v1/jobs/{id}`` stops by itself once the pairs
  in flight finish (the job process polls the flag during the T_ij fill); in any other stage
  there is nothing in flight worth keeping, so the manager kills the process at once;
* **crash** — a job process that exits without recording an end (killed by the OOM killer, a
  segfault in a native library) is requeued while it has runs left
  (``CYCLETIME_JOB_MAX_ATTEMPTS``), else ``failed`` with the exit code or signal.

At start the manager takes an exclusive lock on the data directory (one server per store) and
requeues every job left ``running`` by a previous server: the next run resumes from the pair
store and, the computation being deterministic, ends with the same result. At stop it kills its
job processes and requeues their jobs the same way.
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
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import IO

from app.core.config import Settings
from app.jobs.models import JobState
from app.jobs.pipeline import RunContext, run_job
from app.jobs.procs import spawn_context
from app.jobs.store import JobStore

__all__ = ["DataDirLockedError", "JobManager"]

logger = logging.getLogger(__name__)


class DataDirLockedError(RuntimeError):
    """Another server already runs jobs from this data directory."""


@dataclass(slots=True)
class _Run:
    job_id: str
    attempt: int
    process: BaseProcess
    started: float = field(default_factory=time.monotonic)


class JobManager:
    """Runs the store's queued jobs in job processes (see the module docstring).

    Parameters
    ----------
    settings
        The service settings (workers, limits, ``concurrent_jobs``...).
    store
        The job store (its connection in the manager thread is the manager's own).
    poll_interval_s
        Supervision period, s; a submission or a cancel wakes the manager at once.
    """

    def __init__(self, settings: Settings, store: JobStore, *, poll_interval_s: float = 0.1):
        self.settings = settings
        self.store = store
        self.poll_interval_s = poll_interval_s
        self._runs: dict[str, _Run] = {}
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock_file: IO[str] | None = None
        self._ctx = spawn_context()
        self.last_tick: float = 0.0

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
        """Stop the thread, kill the job processes and requeue their jobs."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        for run in list(self._runs.values()):
            self._kill(run)
            if self.store.requeue(run.job_id, run.attempt):
                logger.info("job %s requeued at shutdown", run.job_id)
        self._runs.clear()
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    def wake(self) -> None:
        """Look at the queue now (after a submission or a cancel)."""
        self._wake.set()

    @property
    def alive(self) -> bool:
        """True while the manager thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def running_pids(self) -> dict[str, int | None]:
        """Job id -> pid of its job process, for the runs in progress."""
        return {jid: run.process.pid for jid, run in list(self._runs.items())}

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

    def _loop(self) -> None:
        while not self._stopping.is_set():
            try:
                self._tick()
            except Exception:  # the manager must outlive any one bad tick (e.g. a locked db)
                logger.exception("job manager tick failed")
            self.last_tick = time.time()
            self._wake.wait(self.poll_interval_s)
            self._wake.clear()

    def _tick(self) -> None:
        self._reap()
        self._supervise()
        if not self._stopping.is_set():
            self._start_runs()

    def _start_runs(self) -> None:
        while len(self._runs) < self.settings.concurrent_jobs:
            claimed = self.store.claim_next()
            if claimed is None:
                return
            ctx = RunContext(
                db_path=str(self.store.path),
                job_id=claimed.id,
                attempt=claimed.attempt,
                workers=self.settings.workers,
                executor=self.settings.executor,
                parent_pid=os.getpid(),
                progress_interval_s=self.settings.progress_interval_s,
                log_level=self.settings.log_level,
                nice=self.settings.job_nice,
            )
            proc = self._ctx.Process(
                target=run_job, args=(ctx,), name=f"job-{claimed.id[:8]}", daemon=False
            )
            try:
                proc.start()
            except Exception as exc:
                logger.exception("could not start the process of job %s", claimed.id)
                self.store.fail(
                    claimed.id,
                    claimed.attempt,
                    {"type": "InternalError", "message": f"could not start the job: {exc}"},
                )
                continue
            self.store.set_pid(claimed.id, claimed.attempt, proc.pid)
            self._runs[claimed.id] = _Run(claimed.id, claimed.attempt, proc)
            logger.info("job %s: run %d started (pid %s)", claimed.id, claimed.attempt, proc.pid)

    def _reap(self) -> None:
        for jid, run in list(self._runs.items()):
            if run.process.is_alive():
                continue
            run.process.join()
            code = run.process.exitcode
            run.process.close()
            del self._runs[jid]
            job = self.store.get_job(jid)
            if job is None or job.state is not JobState.RUNNING or job.attempt != run.attempt:
                continue  # the run recorded its end (or was given up on)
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
        if not self._runs:
            return
        now = time.monotonic()
        limit = self.settings.job_time_limit_s
        flagged = {
            j.id: j for j in self.store.running_jobs() if j.cancel_requested and j.id in self._runs
        }
        for jid, run in list(self._runs.items()):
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
                    self._kill(run)
            elif (
                jid in flagged
                and flagged[jid].stage != "matrix"  # elsewhere nothing in flight is worth keeping
                and self.store.mark_cancelled(jid, run.attempt)
            ):
                logger.info("job %s: cancelled in stage %s", jid, flagged[jid].stage)
                self._kill(run)

    def _kill(self, run: _Run) -> None:
        with contextlib.suppress(ProcessLookupError, ValueError, AttributeError):
            run.process.kill()
        with contextlib.suppress(ValueError, AssertionError):
            run.process.join(5.0)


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
