"""The FastAPI application: :func:`create_app` builds it, its lifespan owns the job machinery.

The lifespan opens the job store, starts the helper processes and the job manager (which
requeues jobs a previous server left running), and stops them in reverse order at shutdown.
``uvicorn --factory app.main:create_app`` or :func:`app.serve.serve` run it.

The interactive docs (Swagger UI at ``/docs``, ReDoc at ``/redoc``) load everything from this
server, never from the internet (:mod:`app.api.docs`).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.routing import APIRoute

from app.api.body_limit import BodyLimitMiddleware
from app.api.deps import ApiKeyMiddleware
from app.api.docs import install_docs
from app.api.errors import install_error_handlers
from app.api.fast_reads import FastReadsMiddleware
from app.api.main import api_router
from app.api.routes import health
from app.core.config import Settings, get_settings
from app.core.logging import configure_logging, log_in_background
from app.core.version import version
from app.jobs.manager import JobManager
from app.jobs.store import JobStore
from app.services.offload import HelperPool
from app.services.robots import BuiltinRobots

__all__ = ["create_app"]

logger = logging.getLogger(__name__)

API_PREFIX = "/v1"

SEPARATORS_PER_POINT = 70
"""JSON separators a task point may need: a joint configuration of 64 values has 66."""
SEPARATORS_SLACK = 65_536
"""Separators allowed besides the points': options, limits, and those inside a URDF's text."""

DESCRIPTION = """
Minimum cycle time planning for drilling and spot-welding robots.

Submit a task (a robot and its points) to `POST /v1/jobs`; the service finds, for every ordered
pair of points, the fastest rest-to-rest transfer under the joint torque and velocity limits,
then the visiting order of minimum cycle time. Follow the job at `GET /v1/jobs/{id}` and fetch
the result, each leg's trajectory and a picture when it has succeeded.

Units are SI: rad, rad/s, rad/s², N·m, m, s. When the service has an API key, send it in the
`X-API-Key` header (the **Authorize** button) on every `/v1` route.
"""

TAGS = [
    {"name": "jobs", "description": "Plan tasks: submit, follow, fetch results, cancel."},
    {"name": "robots", "description": "Robots from URDF, stored for jobs to name by id."},
    {
        "name": "meshes",
        "description": "STL and OBJ meshes, stored for cell objects to name by mesh_id.",
    },
    {"name": "health", "description": "Liveness and readiness probes (never need a key)."},
]


def _operation_id(route: APIRoute) -> str:
    """An operation's id is its route's name (the function's: ``submit_job``, ``get_plot``),
    not FastAPI's default of name, path and method (``submit_job_v1_jobs_post``): generated
    clients name their functions and types after it."""
    return route.name


def create_app(settings: Settings | None = None, *, fast_reads: bool = True) -> FastAPI:
    """Build the application.

    Parameters
    ----------
    settings
        The configuration; default :func:`app.core.config.get_settings` (the environment).
    fast_reads
        Answer job status and list reads below the framework
        (:class:`app.api.fast_reads.FastReadsMiddleware`; the same answers, a fifth of the CPU).
        Off only to compare the two.
    """
    settings = settings or get_settings()
    configure_logging(settings.log_level)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = JobStore(settings.db_path)
        manager = JobManager(settings, store)
        helpers = HelperPool(
            settings.helper_processes, settings.helper_timeout_s, settings.log_level
        )
        try:
            manager.start()
        except BaseException:
            store.close()
            raise
        helpers.start()
        app.state.store, app.state.manager, app.state.helpers = store, manager, helpers
        app.state.builtins = BuiltinRobots()
        logger.info(
            "cycletime %s: data in %s, %d worker(s) per job, API key %s",
            version(),
            settings.data_dir,
            settings.workers,
            "required" if settings.api_key else "not required",
        )
        stop_logging = log_in_background()  # no request waits for a write to stderr
        try:
            yield
        finally:
            manager.stop()
            helpers.close()
            store.close()
            logger.info("cycletime stopped")
            stop_logging()

    app = FastAPI(
        generate_unique_id_function=_operation_id,
        title="cycletime",
        version=version(),
        summary="Minimum cycle time planning for drilling and spot-welding robots.",
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        docs_url=None,  # app.api.docs serves them, without the internet
        redoc_url=None,
    )
    app.state.settings = settings
    app.add_middleware(
        BodyLimitMiddleware,
        max_bytes=settings.max_body_bytes,
        max_separators=SEPARATORS_PER_POINT * settings.max_points + SEPARATORS_SLACK,
        separators_bound=f" ({SEPARATORS_PER_POINT} per point of CYCLETIME_MAX_POINTS, plus "
        f"{SEPARATORS_SLACK})",
        # A mesh upload is a file, not JSON: its own size bound, no separator count.
        raw_bodies={
            ("POST", f"{API_PREFIX}/meshes"): (
                settings.max_mesh_bytes,
                "the mesh is larger than this service's bound of {bound} bytes "
                "(CYCLETIME_MAX_MESH_BYTES)",
            )
        },
    )
    if fast_reads:
        app.add_middleware(FastReadsMiddleware, prefix=API_PREFIX)
    # Added last, so outermost: a /v1 request without the key never gets its body read.
    app.add_middleware(ApiKeyMiddleware, settings=settings, prefix=API_PREFIX)
    install_error_handlers(app)
    install_docs(app)
    app.include_router(health.router)
    app.include_router(api_router, prefix=API_PREFIX)
    return app
