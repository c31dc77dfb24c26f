"""The queue's policy: which jobs run where, and when a submission is refused.

**Order.** The job manager keeps ``CYCLETIME_CONCURRENT_JOBS`` warm planning processes
(:mod:`app.jobs.runner`) that take the oldest queued job, whatever its size, when they are
free. With ``CYCLETIME_SMALL_JOB_LANE`` there is one more (its pairs run in itself): it takes
the oldest *small* job (at most ``CYCLETIME_SMALL_JOB_POINTS`` points) whenever every other
planning process is running a large job, or two or more small jobs are waiting. So a small
job never waits behind a large one (at worst behind the small jobs queued before it), and large
jobs run in submission order without being starved by a stream of small ones.

While the lane runs a small job, the pair processes of the large jobs are paused (at most
5 s per small job, and at most half of the time: a stream of small jobs slows a large job down
by half at worst, and never stops it), so that the small job has the cores.

**Bound.** At most ``CYCLETIME_MAX_QUEUED_JOBS`` jobs wait in the queue. Past it
``POST /v1/jobs`` answers 429 with ``Retry-After`` (the time a queued job takes to start,
estimated from recent runs) and a body naming the bound; a job that was accepted (202) is in
the store and is never dropped. The bound is checked before the submission's checks (a flood
is refused cheaply) and again in the insert's transaction (never exceeded).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from app.core.config import Settings
from app.core.errors import ServiceError
from app.jobs.models import JobRecord, JobState
from app.jobs.store import JobStore, QueueFullError

__all__ = [
    "QueueFull",
    "check_room",
    "enqueue",
    "refusal",
    "retry_after_s",
]

RETRY_AFTER_MIN_S = 1
RETRY_AFTER_MAX_S = 600

_cache_lock = threading.Lock()
_cache: dict[str, tuple[float, float | None]] = {}  # db path -> (read at, median run time)


class QueueFull(ServiceError):  # noqa: N818 - the error body's documented type
    """A submission past the bound: a 429 (:mod:`app.api.errors` adds ``Retry-After`` from
    :attr:`retry_after_s`), its body naming the bound (:func:`refusal`)."""

    default_status = 429

    def __init__(self, exc: QueueFullError, retry_after: int) -> None:
        body = refusal(exc, retry_after)
        super().__init__(
            body["message"],
            field=body["field"],
            value=body["value"],
            queued=body["queued"],
            retry_after_s=body["retry_after_s"],
        )
        self.retry_after_s = retry_after


def check_room(store: JobStore, settings: Settings) -> None:
    """Refuse (:class:`QueueFull`) when the queue holds its bound: one cheap indexed count."""
    queued = store.count_jobs(JobState.QUEUED, reader=True)
    if queued >= settings.max_queued_jobs:
        exc = QueueFullError(queued, settings.max_queued_jobs)
        raise QueueFull(exc, retry_after_s(store, settings))


def enqueue(store: JobStore, settings: Settings, **job: Any) -> JobRecord:
    """Queue a job (:meth:`JobStore.create_job` with ``job``), or refuse it with
    :class:`QueueFull` when the queue holds its bound at the insert."""
    try:
        return store.create_job(max_queued=settings.max_queued_jobs, **job)
    except QueueFullError as exc:
        raise QueueFull(exc, retry_after_s(store, settings)) from None


def retry_after_s(store: JobStore, settings: Settings) -> int:
    """When to try again, s: about the time until a queued job starts (median recent run time
    over the processes running jobs), between 1 and 600."""
    key = str(store.path)
    now = time.monotonic()
    with _cache_lock:
        hit = _cache.get(key)
    if hit is None or now - hit[0] > 1.0:
        hit = (now, store.recent_run_time_s())
        with _cache_lock:
            _cache[key] = hit
    run_s = hit[1] if hit[1] is not None else 1.0
    per_slot = run_s / max(1, settings.concurrent_jobs)
    return int(min(RETRY_AFTER_MAX_S, max(RETRY_AFTER_MIN_S, math.ceil(per_slot))))


def refusal(exc: QueueFullError, retry_after: int) -> dict[str, Any]:
    """The 429 body's ``detail``: what was refused, the bound, its setting."""
    return {
        "type": "QueueFull",
        "message": f"the queue is full: {exc.queued} jobs are waiting, this service's bound "
        f"(CYCLETIME_MAX_QUEUED_JOBS) is {exc.bound}; nothing was queued, try again in "
        f"{retry_after} s",
        "field": "CYCLETIME_MAX_QUEUED_JOBS",
        "value": exc.bound,
        "queued": exc.queued,
        "retry_after_s": retry_after,
    }
