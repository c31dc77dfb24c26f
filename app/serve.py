"""``cycletime serve``: run the service with uvicorn (one process; jobs run in children)."""

from __future__ import annotations

import gc

import uvicorn

from app.core.config import get_settings
from app.core.logging import configure_logging
from app.main import create_app

__all__ = ["serve"]


def serve(host: str = "127.0.0.1", port: int = 8000) -> int:
    """Serve the API on ``host:port`` until interrupted; returns the exit status (0).

    Settings come from the ``CYCLETIME_*`` environment. A single server process per data
    directory: the job manager locks it.
    """
    settings = get_settings()
    configure_logging(settings.log_level)
    app = create_app(settings)
    # Everything loaded by now (FastAPI, pydantic, the planner's modules) lives as long as the
    # process: keep it out of the cyclic garbage collector's full passes, which would otherwise
    # walk those objects in the middle of requests (pauses of tens of ms).
    gc.freeze()
    uvicorn.run(
        app,
        host=host,
        port=port,
        log_level=settings.log_level.lower(),
        timeout_graceful_shutdown=10,
        loop=settings.event_loop,
    )
    return 0
