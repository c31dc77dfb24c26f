"""One run of a job: task -> robot -> IK -> T_ij (through the pair store) -> sequence -> result.

A run goes through the planner's stages, :data:`STAGES` (:data:`planner.STAGES`): ``ik``,
``estimates``, ``matrix``, ``sequencing``, ``baselines``, ``polish``, ``legs`` (a lazy
matrix repeats ``matrix`` and ``sequencing`` by round; a stage a plan does not need is
skipped). The job's status shows the stage, with the round of a lazy matrix
(``matrix (round 2)``); the run also reports it, structured, to ``on_stage`` (the job manager
learns there whether a run is in the T_ij fill, :data:`FILL_STAGE`).

:func:`run` does the work; a warm planning process (:mod:`app.jobs.runner`) calls it for each
job the manager sends it, and it can be called in-process as well.
Everything a run writes is fenced by its attempt number (see :mod:`app.jobs.store`), and every
pair outcome goes to the shared pair store as it arrives, so a run that is killed at any point
is resumed by the next one without recomputing a stored pair.

Test hook (never set it in production): ``CYCLETIME_TEST_PAUSE_AT`` makes a planning process stop
and sleep (``CYCLETIME_TEST_PAUSE_S`` seconds, default 600) at given points of a run, so that a
test can kill the server exactly there. It is a comma-separated list of ``POINT`` or
``POINT@RUN`` (only on that attempt), where ``POINT`` is a stage of :data:`STAGES` (``ik``,
``estimates``, ``matrix``, ``sequencing``, ``baselines``, ``polish``, ``legs``: as the stage
begins, once it is recorded),
``matrix:N`` (once N pairs of the fill are done) or ``finish`` (inside the transaction that
stores the result, before it commits). Each pause logs a warning with the pairs this run took
from the store and the ones it computed.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import time
from collections.abc import Callable

import planner
from app.jobs.meshes import load_meshes, mesh_refs
from app.jobs.models import JobState
from app.jobs.procs import make_pair_executor
from app.jobs.store import JobStore, SqlitePairStore, dumps_result

__all__ = ["FILL_STAGE", "STAGES", "TEST_PAUSE_ENV", "StageHook", "run", "stage_label"]

logger = logging.getLogger(__name__)

STAGES: tuple[str, ...] = planner.STAGES
"""The stages of a run, in order: the planner's."""
FILL_STAGE = "matrix"
"""The stage of the T_ij fill: a cancel there stops the run once the pairs in flight finish."""
assert FILL_STAGE in STAGES

StageHook = Callable[[str, int], None]
"""``on_stage(name, round)``: a stage of :data:`STAGES` begins (``round`` of a lazy matrix, from
1; 0 for a full matrix)."""


def stage_label(name: str, round_: int = 0) -> str:
    """The stage as the job's status shows it: ``matrix``, or ``matrix (round 2)``."""
    return f"{name} (round {round_})" if round_ else name


TEST_PAUSE_ENV = "CYCLETIME_TEST_PAUSE_AT"
"""The test hook's variable (see the module docstring)."""


class _TestPause:
    """The ``CYCLETIME_TEST_PAUSE_AT`` hook of one run (a no-op when the variable is unset)."""

    def __init__(self, spec: str, job_id: str, attempt: int, pairs: SqlitePairStore) -> None:
        self.job_id, self.attempt, self.pairs = job_id, attempt, pairs
        self.points: set[str] = set()
        self.after_pairs: int | None = None
        for item in filter(None, (x.strip() for x in spec.split(","))):
            point, _, run = item.partition("@")
            if run and int(run) != attempt:
                continue
            if point.startswith("matrix:"):
                self.after_pairs = int(point[len("matrix:") :])
            else:
                self.points.add(point)

    def at(self, point: str) -> None:
        if point in self.points:
            self._pause(point)

    def due(self, done: int) -> bool:
        return self.after_pairs is not None and done >= self.after_pairs

    def progress(self, done: int) -> None:
        if self.due(done):
            self.after_pairs = None
            self._pause(f"matrix:{done}")

    def _pause(self, point: str) -> None:
        logger.warning(
            "TEST PAUSE of job %s at %s (run %d): %d pair(s) reused from the store, %d computed",
            self.job_id,
            point,
            self.attempt,
            self.pairs.found,
            self.pairs.stored,
        )
        time.sleep(float(os.environ.get("CYCLETIME_TEST_PAUSE_S", "600")))


class _Reporter(planner.PlanCallbacks):
    """The plan's callbacks: stage and throttled progress writes, a throttled cancel poll."""

    def __init__(
        self,
        store: JobStore,
        job_id: str,
        attempt: int,
        interval_s: float,
        pause: _TestPause | None = None,
        on_stage: StageHook | None = None,
    ) -> None:
        self.store, self.job_id, self.attempt = store, job_id, attempt
        self.interval_s = interval_s
        self.pause = pause
        self.hook = on_stage
        self._last_write = 0.0
        self._last_poll = 0.0
        self._pending: tuple[int, int] | None = None
        self._pending_plan: planner.PlanProgress | None = None
        self._last_plan_write = 0.0
        self._stop = False
        self.round = 0  # the lazy matrix's round, 0 for a full matrix

    def on_round(self, round_: int) -> None:
        self.round = round_

    def on_stage(self, name: str) -> None:
        self.flush()
        shown = stage_label(name, self.round)
        if not self.store.set_stage(self.job_id, self.attempt, shown):
            self._stop = True
        if self.hook is not None:
            self.hook(name, self.round)
        logger.info("job %s (run %d): %s", self.job_id, self.attempt, shown)
        if self.pause is not None:
            self.pause.at(name)
        # A cancel between stages stops the run here, so that a warm planning process need not
        # be killed for it (the manager kills it only if a stage takes too long to end).
        self._last_poll = 0.0
        if self.should_cancel():
            raise cf.CancelledError(f"the job was cancelled before its {name} stage")

    def on_progress(self, done: int, total: int) -> None:
        self._pending = (done, total)
        now = time.monotonic()
        if done >= total or now - self._last_write >= self.interval_s:
            self.flush()
        if self.pause is not None and self.pause.due(done):
            self.flush()  # the pause shows in the job's status
            self.pause.progress(done)

    def on_plan_progress(self, progress: planner.PlanProgress) -> None:
        self._pending_plan = progress
        now = time.monotonic()
        if now - self._last_plan_write >= self.interval_s:
            self._write_plan(now)

    def _write_plan(self, now: float) -> None:
        p, self._pending_plan = self._pending_plan, None
        if p is None:
            return
        self._last_plan_write = now
        if not self.store.set_plan_progress(self.job_id, self.attempt, p.fraction, p.eta_s):
            self._stop = True

    def flush(self) -> None:
        self._write_plan(time.monotonic())
        if self._pending is not None:
            done, total = self._pending
            self._pending = None
            self._last_write = time.monotonic()
            if not self.store.set_progress(self.job_id, self.attempt, done, total):
                self._stop = True

    def should_cancel(self) -> bool:
        now = time.monotonic()
        if not self._stop and now - self._last_poll >= min(self.interval_s, 0.25):
            self._last_poll = now
            self._stop = self.store.run_should_stop(self.job_id, self.attempt)
        return self._stop


def run(
    store: JobStore,
    job_id: str,
    attempt: int,
    *,
    workers: int = 1,
    executor: str = "local",
    progress_interval_s: float = 0.2,
    pool: cf.Executor | None = None,
    on_stage: StageHook | None = None,
) -> JobState | None:
    """Run a claimed job to its end and record that end.

    Returns the state written (``succeeded``, ``failed`` or ``cancelled``), or ``None`` when the
    run was fenced off (the job is no longer this run's) and wrote nothing final.

    ``pool`` is the pair executor of a warm planning process (:mod:`app.jobs.runner`), used
    and left running; without it the run makes its own from ``workers`` and ``executor`` and
    shuts it down at its end. ``on_stage`` is told each stage as it begins (see
    :data:`StageHook`).
    """
    task = store.get_task(job_id)
    if task is None:
        logger.error("job %s does not exist", job_id)
        return None
    pairs = SqlitePairStore(store)
    spec = os.environ.get(TEST_PAUSE_ENV, "")
    pause = _TestPause(spec, job_id, attempt, pairs) if spec else None
    rep = _Reporter(store, job_id, attempt, progress_interval_s, pause, on_stage)
    own_pool = pool is None
    t0 = time.perf_counter()
    try:
        if pool is None:
            pool = make_pair_executor(workers, executor)
        refs = [m for _, m in mesh_refs(task)]
        meshes = load_meshes(store.mesh_data, refs) if refs else None
        result = planner.plan(
            planner.Task.from_dict(task, meshes=meshes),
            executor=pool,
            callbacks=rep,
            store=pairs,
        )
        rep.flush()
        doc = result.as_dict()
        before_commit = None if pause is None else (lambda: pause.at("finish"))
        ok = store.finish(job_id, attempt, dumps_result(doc), before_commit=before_commit)
        logger.info(
            "job %s (run %d) %s in %.2f s: cycle %.4f s, %d pairs computed, %d reused",
            job_id,
            attempt,
            "succeeded" if ok else "finished but was fenced off",
            time.perf_counter() - t0,
            result.cycle_time_s,
            result.matrix.pairs_computed,
            result.matrix.pairs_reused,
        )
        return JobState.SUCCEEDED if ok else None
    except cf.CancelledError:
        rep.flush()
        ok = store.mark_cancelled(job_id, attempt)
        logger.info("job %s (run %d) stopped on request", job_id, attempt)
        return JobState.CANCELLED if ok else None
    except planner.PlannerError as exc:
        logger.info("job %s (run %d) failed: %s", job_id, attempt, exc)
        ok = store.fail(job_id, attempt, exc.as_dict())
        return JobState.FAILED if ok else None
    except Exception as exc:  # a bug, not bad input: fail the job, keep the traceback in the log
        logger.exception("job %s (run %d) raised", job_id, attempt)
        error = {
            "type": "InternalError",
            "message": f"the planner failed unexpectedly: {type(exc).__name__}: {exc}"[:2000],
        }
        ok = store.fail(job_id, attempt, error)
        return JobState.FAILED if ok else None
    finally:
        if own_pool and pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
