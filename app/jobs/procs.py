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

With ``CYCLETIME_EXECUTOR`` set to a Dask scheduler address the pairs run on that cluster instead
(:class:`DaskPairExecutor`): the job process connects a ``distributed.Client`` for the run, and
:func:`probe_executor` tells ``/readyz`` whether the scheduler answers and has workers.
"""

from __future__ import annotations

import asyncio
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
from collections.abc import Callable
from importlib import metadata
from typing import Any, TypeVar

from app.core.version import version as cycletime_version
from planner import PlannerError, Robot, make_executor

__all__ = [
    "LOCAL",
    "DaskPairExecutor",
    "ExecutorUnavailableError",
    "die_with_parent",
    "make_pair_executor",
    "probe_executor",
    "spawn_context",
    "watch_parent",
]

logger = logging.getLogger(__name__)

T = TypeVar("T")

LOCAL = "local"
"""The ``CYCLETIME_EXECUTOR`` value of the local process pool."""
PROBE_TIMEOUT_S = 2.0
"""Longest a ``/readyz`` probe of the Dask scheduler waits, s."""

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


def make_pair_executor(workers: int, executor: str = LOCAL) -> cf.Executor:
    """The executor of a job run's T_ij pairs.

    With ``executor == "local"``: ``workers == 1`` runs pairs in the job process itself
    (:class:`planner.SerialExecutor`); more gives a ``spawn`` process pool whose workers die with
    the job process (:func:`planner.make_executor`, with that start method and initializer).
    With a Dask scheduler address: a :class:`DaskPairExecutor` on that cluster (``workers`` is
    not used: the cluster's workers decide the parallelism).

    Parameters
    ----------
    workers
        Pair worker processes (local executor).
    executor
        The ``CYCLETIME_EXECUTOR`` setting: ``local`` or ``tcp://host:port``.

    Raises
    ------
    ExecutorUnavailableError
        The Dask scheduler did not answer, or it had no usable worker in time.
    """
    if executor == LOCAL:
        return make_executor(
            max(1, workers),
            mp_context=spawn_context(),
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        )
    if "://" in executor:
        return DaskPairExecutor(executor, name=f"cycletime-job-{os.getpid()}")
    raise ValueError(f"unsupported executor {executor!r}")


class ExecutorUnavailableError(PlannerError):
    """The configured executor cannot run pairs: the Dask scheduler does not answer, it has no
    worker, or a worker cannot run cycletime.

    A :class:`planner.PlannerError` so that a job run records it as the job's structured error
    (``type``, ``message``, ``field`` = ``"CYCLETIME_EXECUTOR"``, ``value`` = the address), like
    any other reason a plan cannot be made, rather than as an internal error.
    """


def _connect_timeout_s() -> float:
    """distributed's connect timeout (``distributed.comm.timeouts.connect``, 30 s by default)."""
    import dask
    from dask.utils import parse_timedelta

    value = parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"), default="s")
    return float(value) if value is not None else 30.0


class DaskPairExecutor(cf.Executor):
    """The pair executor of one job run on a Dask cluster: ``distributed``'s ``ClientExecutor``
    (``Client.get_executor()``) with three additions the T_ij fill needs.

    * **Robots travel once per job.** Every :class:`planner.Robot` argument of a submission is
      replaced by a future of that robot, scattered to every worker once, on first use
      (``Client.scatter(robot, broadcast=True)``). The pair tasks then carry its key, not the
      model; each worker process unpickles the robot once (it pickles as its URDF text and
      options, ~3 KB, and is rebuilt once per process). If the scattered robot is lost (every
      worker holding it died), the next submission scatters it again.
    * **Pairs are not lost.** The scheduler reruns elsewhere the pairs of a worker that dies
      mid-pair (up to ``distributed.scheduler.allowed-failures`` deaths per pair); a pair whose
      task raised is rerun ``retries`` times; a pair whose task the *cluster* cancelled (its
      robot's data lost, the scheduler connection reset) is resubmitted up to ``resubmits``
      times rather than reaching the fill as a cancelled future, which the fill would skip.
      The returned futures are *running* from the start, like those a process pool's workers
      took: ``cancel()`` refuses, so a cancelled fill waits for its pairs in flight and keeps
      them, as it does with the local pool.
    * **Window.** ``_max_workers`` is the cluster's thread count at the start of the run; the
      fill keeps twice that many pairs in flight.

    The computation is the one a local worker runs (:func:`planner.compute_pair` or
    :func:`planner.matrix.fill.compute_pair_and_reverse`, same inputs),
    so the results are the same bit for bit, provided the workers run the same cycletime.

    Parameters
    ----------
    address
        The scheduler, e.g. ``tcp://scheduler:8786``.
    timeout_s
        How long to wait for the scheduler to answer and for a first worker, s; default
        distributed's ``distributed.comm.timeouts.connect`` (30 s; environment variable
        ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT``).
    retries
        Reruns of a pair whose task raised (``ClientExecutor``'s ``retries``).
    resubmits
        Resubmissions of a pair whose task the cluster cancelled.
    name
        Name of the client on the scheduler (its dashboard shows it).

    Raises
    ------
    ExecutorUnavailableError
        The scheduler did not answer, no worker came within ``timeout_s``, or a worker cannot
        import cycletime.
    """

    def __init__(
        self,
        address: str,
        *,
        timeout_s: float | None = None,
        retries: int = 2,
        resubmits: int = 3,
        name: str | None = None,
    ) -> None:
        import distributed

        client_type: Any = distributed.Client  # distributed is only partly annotated
        self.address = address
        self.timeout_s = _connect_timeout_s() if timeout_s is None else float(timeout_s)
        self.resubmits = resubmits
        try:
            client = client_type(address, timeout=self.timeout_s, set_as_default=False, name=name)
        except (OSError, ValueError) as exc:  # unreachable (a timeout is an OSError), bad address
            raise self._unavailable(
                f"the Dask scheduler at {address} (CYCLETIME_EXECUTOR) did not answer within "
                f"{self.timeout_s:g} s: {exc}"
            ) from exc
        self._client: Any = client
        try:
            self._wait_for_workers()
            self._check_workers()
            self._executor: cf.Executor = self._client.get_executor(pure=False, retries=retries)
            self._max_workers = max(1, sum(self._client.nthreads().values()))
        except BaseException:
            self._client.close()
            raise
        # _lock guards the dicts and is never held across a call into the client (the client's
        # event-loop thread takes it when a pair settles); _robot_lock serializes scatters.
        self._lock = threading.Lock()
        self._robot_lock = threading.Lock()
        self._robots: dict[str, Any] = {}  # fingerprint -> distributed.Future of the robot
        self._pending: dict[cf.Future[Any], cf.Future[Any] | None] = {}  # outer -> its task
        self._resubmitter = cf.ThreadPoolExecutor(1, thread_name_prefix="dask-resubmit")
        self._refs: dict[cf.Future[Any], list[Any]] = {}  # outer -> robot futures its task uses
        self._shutdown = False
        # A task launched with a robot future that the cluster has since lost can stay pending
        # for ever (seen after a worker's SIGKILL, the robot scattered again for later tasks):
        # the watchdog cancels such a task, which _settle then resubmits with the current one.
        self._watchdog = threading.Thread(target=self._watch, name="dask-watchdog", daemon=True)
        self._watchdog.start()
        logger.info(
            "pairs run on the Dask scheduler %s: %d worker(s), %d thread(s)",
            address,
            len(self._client.nthreads()),
            self._max_workers,
        )

    # ------------------------------------------------------------------------------- executor

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> cf.Future[T]:
        """Run ``fn(*args, **kwargs)`` on the cluster (robot arguments by reference)."""
        if self._shutdown:
            raise RuntimeError("cannot submit to a DaskPairExecutor after shutdown")
        outer: cf.Future[T] = cf.Future()
        outer.set_running_or_notify_cancel()
        with self._lock:
            self._pending[outer] = None
        outer.add_done_callback(self._forget)
        try:
            self._launch(outer, fn, args, kwargs, 0)
        except BaseException as exc:
            self._set(outer, error=exc)
            raise
        return outer

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop taking pairs and close the client; idempotent.

        ``cancel_futures`` settles every unfinished pair at once with a ``CancelledError`` and
        cancels its task (one already running on a worker runs to its end, unread); ``wait``
        waits until every submitted pair is settled.
        """
        if self._shutdown:
            return
        self._shutdown = True
        with self._lock:
            pending = dict(self._pending)
        if cancel_futures:
            for outer, inner in pending.items():
                self._set(outer, error=cf.CancelledError("the pair executor was shut down"))
                if inner is not None:
                    inner.cancel()
        if wait:
            cf.wait(list(pending))
        self._resubmitter.shutdown(wait=True, cancel_futures=True)
        self._executor.shutdown(wait=False)
        self._client.close()

    @property
    def robot_futures(self) -> dict[str, Any]:
        """Fingerprint -> the ``distributed.Future`` of each robot scattered for this run."""
        with self._lock:
            return dict(self._robots)

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` of this run."""
        return self._client

    # ------------------------------------------------------------------------------- internals

    def _launch(
        self,
        outer: cf.Future[T],
        fn: Callable[..., T],
        args: tuple[Any, ...],
        kwargs: dict[str, Any],
        resubmitted: int,
    ) -> None:
        if outer.done():
            return
        call_args = tuple(self._robot_ref(a) if isinstance(a, Robot) else a for a in args)
        refs = [r for r, a in zip(call_args, args, strict=True) if isinstance(a, Robot)]
        inner = self._executor.submit(fn, *call_args, **kwargs)
        with self._lock:
            if outer in self._pending:
                self._pending[outer] = inner
                self._refs[outer] = refs
        inner.add_done_callback(lambda f: self._settle(outer, f, fn, args, kwargs, resubmitted))

    def _settle(
        self,
        outer: cf.Future[T],
        inner: cf.Future[T],
        fn: Callable[..., T],
        args: tuple[Any, ...],
        kwargs: dict[str, Any],
        resubmitted: int,
    ) -> None:
        # Runs in the client's event-loop thread: never block here.
        if outer.done():
            return
        if inner.cancelled():  # not by shutdown (outer is not done): the cluster dropped it
            if not self._shutdown and resubmitted < self.resubmits:
                logger.warning(
                    "the Dask cluster dropped a pair task (lost data or connection); "
                    "resubmitting it (%d of %d)",
                    resubmitted + 1,
                    self.resubmits,
                )
                try:
                    self._resubmitter.submit(self._relaunch, outer, fn, args, kwargs, resubmitted)
                    return
                except RuntimeError:  # shutting down
                    pass
            self._set(
                outer,
                error=self._unavailable(
                    f"the Dask cluster at {self.address} dropped this pair's task "
                    f"{resubmitted + 1} time(s)"
                ),
            )
            return
        exc = inner.exception()
        if exc is not None:
            self._set(outer, error=exc)
        else:
            self._set(outer, result=inner.result())

    def _relaunch(
        self,
        outer: cf.Future[T],
        fn: Callable[..., T],
        args: tuple[Any, ...],
        kwargs: dict[str, Any],
        resubmitted: int,
    ) -> None:
        try:
            self._launch(outer, fn, args, kwargs, resubmitted + 1)
        except BaseException as exc:
            self._set(outer, error=exc)

    @staticmethod
    def _set(
        outer: cf.Future[T], *, result: Any = None, error: BaseException | None = None
    ) -> None:
        try:
            if error is not None:
                outer.set_exception(error)
            else:
                outer.set_result(result)
        except cf.InvalidStateError:  # already settled (by shutdown)
            pass

    def _forget(self, fut: cf.Future[Any]) -> None:
        with self._lock:
            self._pending.pop(fut, None)
            self._refs.pop(fut, None)

    def _watch(self, interval_s: float = 1.0) -> None:
        """Cancel (for _settle to resubmit) every pending task whose robot future is no longer
        the current, finished one."""
        while not self._shutdown:
            time.sleep(interval_s)
            with self._lock:
                current = set(map(id, self._robots.values()))
                stale = [
                    inner
                    for outer, inner in self._pending.items()
                    if inner is not None
                    and not inner.done()
                    and any(
                        id(r) not in current or r.status != "finished"
                        for r in self._refs.get(outer, [])
                    )
                ]
            for inner in stale:
                if inner.cancel():
                    logger.warning(
                        "a pair task waited on a robot the Dask cluster lost: resubmitting it"
                    )

    def _robot_ref(self, robot: Robot) -> Any:
        """The future of ``robot`` on the cluster, scattered to every worker on first use."""
        key = robot.fingerprint
        with self._robot_lock:
            with self._lock:
                fut = self._robots.get(key)
            if fut is not None and fut.status == "finished":
                return fut
            if fut is not None:
                logger.warning(
                    "the robot's data was lost on the cluster (%s): scattering it again", fut.status
                )
            self._wait_for_workers()
            fut = self._client.scatter(robot, broadcast=True, hash=False)
            with self._lock:
                self._robots[key] = fut
            return fut

    def _wait_for_workers(self) -> None:
        try:
            self._client.wait_for_workers(1, timeout=self.timeout_s)
        except (TimeoutError, OSError) as exc:
            raise self._unavailable(
                f"the Dask scheduler at {self.address} (CYCLETIME_EXECUTOR) has no workers "
                f"(waited {self.timeout_s:g} s): start some with `dask worker {self.address}`"
            ) from exc

    def _check_workers(self) -> None:
        """Every worker must have cycletime installed; a different version is only logged."""
        ours = cycletime_version()
        theirs = self._client.run(metadata.version, "cycletime", on_error="return")
        for worker, version in sorted(theirs.items()):
            if isinstance(version, BaseException):
                raise self._unavailable(
                    f"the Dask worker {worker} cannot run cycletime pairs: "
                    f"{type(version).__name__}: {version}"
                )
            if version != ours:
                logger.warning(
                    "the Dask worker %s runs cycletime %s, this service %s: results may differ",
                    worker,
                    version,
                    ours,
                )

    def _unavailable(self, message: str) -> ExecutorUnavailableError:
        return ExecutorUnavailableError(message, field="CYCLETIME_EXECUTOR", value=self.address)


def probe_executor(executor: str, *, workers: int, timeout_s: float = PROBE_TIMEOUT_S) -> str:
    """The readiness verdict of the pair executor: ``"ok: ..."`` or ``"error: <reason>"``.

    ``local`` is always ready. A Dask scheduler is asked for its identity (one short RPC, at
    most ``timeout_s``): unreachable, or reachable with no worker, is an error (a job would
    wait for a worker up to the connect timeout, then fail).
    """
    if executor == LOCAL:
        return f"ok: local, {workers} worker(s) per job"
    try:
        info = asyncio.run(_scheduler_identity(executor, timeout_s))
    except Exception as exc:  # OSError, TimeoutError, CommClosedError, a bad address...
        why = str(exc) or f"{type(exc).__name__}: no answer within {timeout_s:g} s"
        return f"error: the Dask scheduler at {executor} is unreachable: {why}"
    n, threads = int(info.get("n_workers", 0)), int(info.get("total_threads", 0))
    if n < 1:
        return (
            f"error: the Dask scheduler at {executor} has no workers; "
            "jobs wait for one up to the connect timeout, then fail"
        )
    return f"ok: Dask scheduler {executor}, {n} worker(s), {threads} thread(s)"


async def _scheduler_identity(address: str, timeout_s: float) -> dict[str, Any]:
    from distributed import core

    rpc: Any = core.rpc  # only partly annotated
    async with rpc(address, timeout=timeout_s) as scheduler:
        # distributed's own connect timeout (with its message) comes first; this bounds the rest.
        info = await asyncio.wait_for(scheduler.identity(n_workers=0), timeout_s + 1.0)
    return dict(info)
