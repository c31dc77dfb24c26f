"""Executors for the T_ij fill: an in-process serial executor and the process-pool factory.

:func:`planner.matrix.fill.fill_transfer_matrix` accepts any :class:`concurrent.futures.Executor`
(serial, threads, processes, ``distributed``'s ``ClientExecutor``); these are the two it offers
by itself. :func:`process_pool` is the one place a process pool is built, the service's
included (its pair pools and helper processes pass their start method and initializer).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from multiprocessing.context import BaseContext
from typing import Any, TypeVar

from planner.exceptions import PlannerError

__all__ = ["SerialExecutor", "default_workers", "make_executor", "process_pool"]

T = TypeVar("T")


class SerialExecutor(Executor):
    """Runs each submitted call at once, in the calling thread.

    A call that raises gives a future holding the exception, as a pool would. After
    :meth:`shutdown`, :meth:`submit` raises ``RuntimeError``.
    """

    def __init__(self) -> None:
        self._shutdown = False

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        if self._shutdown:
            raise RuntimeError("cannot submit to a SerialExecutor after shutdown")
        fut: Future[T] = Future()
        if not fut.set_running_or_notify_cancel():  # pragma: no cover - fresh future
            return fut
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            fut.set_exception(exc)
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shutdown = True


def default_workers() -> int:
    """Worker processes to use by default: one per core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def process_pool(
    workers: int,
    *,
    mp_context: BaseContext | None = None,
    initializer: Callable[..., object] | None = None,
    initargs: Sequence[Any] = (),
) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes.

    Parameters
    ----------
    workers
        Number of worker processes (>= 1).
    mp_context
        The start method; default ``forkserver`` where available (``spawn`` elsewhere): forking
        a process that runs threads (a web server, a progress bar) is unsafe.
    initializer, initargs
        Run ``initializer(*initargs)`` in every worker as it starts.
    """
    if workers < 1:
        raise PlannerError(f"workers must be >= 1, got {workers!r}", field="workers", value=workers)
    if mp_context is None:
        methods = multiprocessing.get_all_start_methods()
        mp_context = multiprocessing.get_context(
            "forkserver" if "forkserver" in methods else "spawn"
        )
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp_context,
        initializer=initializer,
        initargs=tuple(initargs),
    )


def make_executor(
    workers: int | None = None,
    *,
    mp_context: BaseContext | None = None,
    initializer: Callable[..., object] | None = None,
    initargs: Sequence[Any] = (),
) -> Executor:
    """A serial executor for ``workers == 1``, else a :func:`process_pool` of ``workers``
    processes.

    Parameters
    ----------
    workers
        Number of worker processes; default :func:`default_workers`.
    mp_context, initializer, initargs
        Those of the pool (:func:`process_pool`; unused by the serial executor).
    """
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise PlannerError(f"workers must be >= 1, got {workers!r}", field="workers", value=workers)
    if n == 1:
        return SerialExecutor()
    return process_pool(n, mp_context=mp_context, initializer=initializer, initargs=initargs)
