"""Dependencies of the routes, as ``Annotated`` aliases.

The objects live on ``app.state`` (created by the application's lifespan); tests replace any of
them with ``app.dependency_overrides[get_x] = ...``. The dependencies are ``async``: they only
read attributes, and FastAPI would run a plain ``def`` dependency in a worker thread, a thread
hop per dependency per request.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, Security
from fastapi.security import APIKeyHeader

from app.core.config import Settings
from app.jobs.store import JobStore
from app.jobs.worker import JobManager
from app.services.offload import HelperPool
from app.services.robots import BuiltinRobots

__all__ = [
    "ApiKeyDep",
    "BuiltinsDep",
    "HelpersDep",
    "ManagerDep",
    "SettingsDep",
    "StoreDep",
    "get_builtins",
    "get_helpers",
    "get_manager",
    "get_settings",
    "get_store",
    "require_api_key",
]

api_key_header = APIKeyHeader(
    name="X-API-Key",
    auto_error=False,
    description="Required on every /v1 route when the service has CYCLETIME_API_KEY set.",
)


async def get_settings(request: Request) -> Settings:
    """The application's settings."""
    settings: Settings = request.app.state.settings
    return settings


async def get_store(request: Request) -> JobStore:
    """The job store."""
    store: JobStore = request.app.state.store
    return store


async def get_manager(request: Request) -> JobManager:
    """The job manager."""
    manager: JobManager = request.app.state.manager
    return manager


async def get_helpers(request: Request) -> HelperPool:
    """The helper processes."""
    helpers: HelperPool = request.app.state.helpers
    return helpers


async def get_builtins(request: Request) -> BuiltinRobots:
    """The built-in robots' summaries."""
    builtins: BuiltinRobots = request.app.state.builtins
    return builtins


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
ManagerDep = Annotated[JobManager, Depends(get_manager)]
HelpersDep = Annotated[HelperPool, Depends(get_helpers)]
BuiltinsDep = Annotated[BuiltinRobots, Depends(get_builtins)]


async def require_api_key(
    settings: SettingsDep, key: Annotated[str | None, Security(api_key_header)] = None
) -> None:
    """401 unless the request carries the configured API key (no key configured: open)."""
    if settings.api_key is None:
        return
    expected = settings.api_key.get_secret_value().encode("utf-8")
    if key is None or not hmac.compare_digest(key.encode("utf-8"), expected):
        raise HTTPException(
            401,
            detail="missing or wrong API key: send it in the X-API-Key header",
            headers={"WWW-Authenticate": "ApiKey"},
        )


ApiKeyDep = Annotated[None, Depends(require_api_key)]
