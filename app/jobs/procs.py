"""Process plumbing of job runs: children that die with their parent, and the pair executor.

A job runs in a child process of the server, and its pairs in grandchildren (a process pool).
If the server is killed (even with SIGKILL) none of them may live on, computing and writing for
a job that the next server start will resume. On Linux each of them asks the kernel for SIGKILL
when its parent dies (``prctl(PR_SET_PDEATHSIG)``), then checks that the parent is still the
one it expects (it may have died before the request); a thread watching the parent's pid backs
this up (:func:`watch_parent`).

The kernel's "parent" is the *thread* that started the process: the death signal also fires
when that thread ends. It suits processes started by a thread that lives as long as their
parent (the job manager's thread, a job process's main thread), not the helper processes that a
request thread may start; those rely on :func:`watch_parent` alone.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time

from planner import SerialExecutor

__all__ = ["die_with_parent", "make_pair_executor", "spawn_context", "watch_parent"]

logger = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


def spawn_context() -> multiprocessing.context.SpawnContext:
    """The ``spawn`` start method: a fresh interpreter, never a fork of a threaded server."""
    return multiprocessing.get_context("spawn")


def die_with_parent(parent_pid: int) -> None:
    """Make this process die with SIGKILL when its parent dies; exit now if it already has.

    Parameters
    ----------
    parent_pid
        The process that started this one. If the parent is not it any more (the original
        parent died and this process was re-parented), exit at once.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
                logger.warning("prctl(PR_SET_PDEATHSIG) failed: errno %d", ctypes.get_errno())
        except OSError as exc:  # pragma: no cover - no libc
            logger.warning("prctl unavailable: %s", exc)
    if os.getppid() != parent_pid:
        os._exit(1)


def watch_parent(parent_pid: int, interval_s: float = 0.5) -> threading.Thread:
    """Exit this process (status 1) as soon as its parent is not ``parent_pid`` any more.

    Checks at once, then every ``interval_s`` in a daemon thread (which it returns).
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval_s)
        os._exit(1)

    if os.getppid() != parent_pid:
        os._exit(1)
    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread


def make_pair_executor(workers: int, executor: str = "local") -> cf.Executor:
    """The executor of a job run's T_ij pairs.

    ``workers == 1`` runs pairs in the job process itself (:class:`planner.SerialExecutor`);
    more gives a ``spawn`` process pool whose workers die with the job process (the planner's
    :func:`planner.make_executor` builds the same pool, but without that initializer).

    Parameters
    ----------
    workers
        Pair worker processes.
    executor
        The ``CYCLETIME_EXECUTOR`` setting (only ``local`` for now).
    """
    if executor != "local":
        raise ValueError(f"unsupported executor {executor!r}")
    if workers <= 1:
        return SerialExecutor()
    return cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=spawn_context(),
        initializer=die_with_parent,
        initargs=(os.getpid(),),
    )
