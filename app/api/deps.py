"""Dependencies of the routes, as ``Annotated`` aliases, and the API-key guard.

The objects live on ``app.state`` (created by the application's lifespan); tests replace any of
them with ``app.dependency_overrides[get_x] = ...``. The dependencies are ``async``: they only
read attributes, and FastAPI would run a plain ``def`` dependency in a worker thread, a thread
hop per dependency per request.

The API key is checked twice: by :class:`ApiKeyMiddleware` before anything else happens to a
``/v1`` request (FastAPI reads and parses a body before it runs the dependencies, so a malformed
body would otherwise get its 400/422 without the key), and by :func:`require_api_key` on the
``/v1`` router, which documents the header in the OpenAPI schema and follows
``dependency_overrides``.

:func:`require_json_body` guards the routes that take a JSON body: any other content type is a
415 naming it (FastAPI itself would hand the raw bytes to the schema, and answer a puzzling 422).
"""

from __future__ import annotations

import email.message
import hmac
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader
from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.api.errors import error_body, http_error
from app.core.config import Settings
from app.jobs.manager import JobManager
from app.jobs.store import JobStore
from app.services.offload import HelperPool
from app.services.robots import BuiltinRobots

__all__ = [
    "API_KEY_HEADER",
    "ApiKeyDep",
    "ApiKeyMiddleware",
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
    "require_json_body",
]

API_KEY_HEADER = "X-API-Key"
_UNAUTHORIZED = "missing or wrong API key: send it in the X-API-Key header"

api_key_header = APIKeyHeader(
    name=API_KEY_HEADER,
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


def _key_ok(settings: Settings, key: str | None) -> bool:
    if settings.api_key is None:
        return True
    expected = settings.api_key.get_secret_value().encode("utf-8")
    # surrogateescape: a header is bytes; any of them compare, none raise.
    given = None if key is None else key.encode("utf-8", "surrogateescape")
    return given is not None and hmac.compare_digest(given, expected)


async def require_api_key(
    settings: SettingsDep, key: Annotated[str | None, Security(api_key_header)] = None
) -> None:
    """401 unless the request carries the configured API key (no key configured: open)."""
    if not _key_ok(settings, key):
        raise http_error(
            401, _UNAUTHORIZED, field=API_KEY_HEADER, headers={"WWW-Authenticate": "ApiKey"}
        )


class ApiKeyMiddleware:
    """Pure ASGI middleware: a request under ``prefix`` without the configured key gets the 401
    at once, before its body is read, its route looked up or its parameters parsed.

    Parameters
    ----------
    app
        The application inside.
    settings
        Where the key is configured (``CYCLETIME_API_KEY``; none: every request passes).
    prefix
        The guarded path prefix.
    """

    def __init__(self, app: ASGIApp, settings: Settings, prefix: str = "/v1") -> None:
        self.app, self.settings, self.prefix = app, settings, prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] == "http"
            and self.settings.api_key is not None
            and (scope["path"] == self.prefix or scope["path"].startswith(self.prefix + "/"))
        ):
            raw = Headers(scope=scope).get(API_KEY_HEADER)
            if not _key_ok(self.settings, raw):
                response = JSONResponse(
                    error_body(401, _UNAUTHORIZED, field=API_KEY_HEADER),
                    status_code=401,
                    headers={"WWW-Authenticate": "ApiKey"},
                )
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


ApiKeyDep = Annotated[None, Depends(require_api_key)]


def _is_json(content_type: str) -> bool:
    """``application/json`` or ``application/<anything>+json``, parameters (charset) aside."""
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


async def require_json_body(request: Request) -> None:
    """415 unless the request's body is JSON by its ``Content-Type`` (a request without a body
    and without the header passes: the route then says the body is missing)."""
    raw = request.headers.get("content-type")
    if raw is None:
        if not await request.body():
            return
        message = (
            "the request has a body but no Content-Type header; this route takes JSON: send "
            "Content-Type: application/json"
        )
    elif _is_json(raw):
        return
    else:
        message = (
            f"unsupported content type {raw[:100]!r}: this route takes a JSON body, sent as "
            "Content-Type: application/json (curl -d sends application/x-www-form-urlencoded "
            "unless told otherwise with -H)"
        )
    raise http_error(415, message, field="Content-Type", value=None if raw is None else raw[:100])
