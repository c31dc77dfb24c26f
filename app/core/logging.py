"""Logging of the service: one stderr handler on the ``app`` and ``planner`` loggers.

Only the service (and the command line) configures logging; the planner just logs. The handler
is installed once per process, whoever calls first; later calls only change the level.

In the server, :func:`log_in_background` moves the writing of log records (uvicorn's access
log among them: one line per request) to a thread of its own, so that the event loop never
waits for a write to stderr — a slow disk or a full pipe to a log collector would otherwise
stall every request in flight.
"""

from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence

__all__ = ["SERVER_LOGGERS", "configure_logging", "log_in_background"]

_LOGGERS = ("app", "planner")
_FORMAT = "%(asctime)s %(levelname)-7s %(processName)s %(name)s: %(message)s"

SERVER_LOGGERS = ("app", "planner", "uvicorn", "uvicorn.error", "uvicorn.access")
"""The loggers whose handlers the server runs in the background."""


class _ServiceHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Marker class: the handler this module installed."""


def configure_logging(level: int | str = logging.INFO) -> None:
    """Send ``app.*`` and ``planner.*`` records at ``level`` and above to stderr."""
    for name in _LOGGERS:
        logger = logging.getLogger(name)
        logger.setLevel(level)
        if not any(isinstance(h, _ServiceHandler) for h in logger.handlers):
            handler = _ServiceHandler(sys.stderr)
            handler.setFormatter(logging.Formatter(_FORMAT))
            logger.addHandler(handler)
        logger.propagate = False


_Item = tuple[Sequence[logging.Handler], logging.LogRecord] | None


class _Enqueue(logging.Handler):
    """Stands in for a logger's handlers: queues each record for them (nothing is formatted
    here, so formatters that read ``record.args``, like uvicorn's, still work)."""

    def __init__(self, q: queue.SimpleQueue[_Item], targets: Sequence[logging.Handler]) -> None:
        super().__init__()
        self.queue, self.targets = q, tuple(targets)

    def emit(self, record: logging.LogRecord) -> None:
        self.queue.put((self.targets, record))


def log_in_background(
    names: Sequence[str] = SERVER_LOGGERS, interval_s: float = 0.05
) -> Callable[[], None]:
    """Have the handlers of the loggers ``names`` run in one background thread, which writes
    what has come in every ``interval_s``.

    Returns a function that writes what is still queued, stops the thread and puts the
    handlers back (idempotent).
    """
    q: queue.SimpleQueue[_Item] = queue.SimpleQueue()
    swapped: list[tuple[logging.Logger, list[logging.Handler]]] = []
    for name in names:
        logger = logging.getLogger(name)
        if logger.handlers and not any(isinstance(h, _Enqueue) for h in logger.handlers):
            swapped.append((logger, list(logger.handlers)))
            logger.handlers = [_Enqueue(q, logger.handlers)]

    def write() -> None:
        # In batches: waking up for every record (one per request) would cost the event loop
        # a thread switch each time.
        while True:
            items = [q.get()]
            time.sleep(interval_s)
            while not q.empty():
                items.append(q.get_nowait())
            for item in items:
                if item is None:
                    return
                targets, record = item
                for handler in targets:
                    if record.levelno >= handler.level:
                        handler.handle(record)

    thread = threading.Thread(target=write, name="log-writer", daemon=True)
    thread.start()

    def stop() -> None:
        if not thread.is_alive():
            return
        q.put(None)
        thread.join(5.0)
        for logger, handlers in swapped:
            logger.handlers = handlers

    return stop
