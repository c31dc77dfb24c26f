"""Liveness and readiness (open even when an API key is configured)."""

from __future__ import annotations

import sqlite3

from fastapi import APIRouter, Response

from app.api.deps import HelpersDep, ManagerDep, SettingsDep, StoreDep
from app.core.version import version
from app.jobs.models import JobState
from app.jobs.procs import probe_executor
from app.schemas.health import Health, Readiness

__all__ = ["router"]

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def get_health() -> Health:
    """Liveness: the process answers (with its version)."""
    return Health(status="ok", version=version())


@router.get("/readyz", response_model=Readiness, responses={503: {"model": Readiness}})
def get_readiness(
    response: Response,
    settings: SettingsDep,
    store: StoreDep,
    manager: ManagerDep,
    helpers: HelpersDep,
) -> Readiness:
    """Readiness: the store answers, the job manager and the helpers run, every planning process
    is warm, and the pair executor is usable (a configured Dask scheduler answers and has
    workers); 503 otherwise, saying what it waits for."""
    checks: dict[str, str] = {}
    queued = running = 0
    try:
        store.ping()
        queued, running = store.count_jobs(JobState.QUEUED), store.count_jobs(JobState.RUNNING)
        checks["store"] = "ok"
    except sqlite3.Error as exc:
        checks["store"] = f"error: {exc}"
    checks["jobs"] = "ok" if manager.alive else "error: the job manager is not running"
    checks["helpers"] = "ok" if helpers.running else "error: the helper processes are stopped"
    warm, slots = manager.warming()
    checks["planning"] = (
        f"ok: {warm} of {slots} planning processes warm"
        if warm >= slots
        else f"warming up: {warm} of {slots} planning processes warm (they load the robot "
        "models and compile the timing kernels; jobs wait until one is)"
    )
    checks["executor"] = probe_executor(settings.executor, workers=settings.workers)
    ready = all(v.startswith("ok") for v in checks.values())
    if not ready:
        response.status_code = 503
    warming = not ready and all(v.startswith("ok") for k, v in checks.items() if k != "planning")
    status = "ready" if ready else "warming up" if warming else "not ready"
    return Readiness(status=status, checks=checks, queued=queued, running=running)
