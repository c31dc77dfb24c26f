"""Logging of the service: one stderr handler on the ``app`` and ``planner`` loggers.

Only the service (and the command line) configures logging; the planner just logs. The handler
is installed once per process, whoever calls first; later calls only change the level.
"""

from __future__ import annotations

import logging
import sys

__all__ = ["configure_logging"]

_LOGGERS = ("app", "planner")
_FORMAT = "%(asctime)s %(levelname)-7s %(processName)s %(name)s: %(message)s"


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
