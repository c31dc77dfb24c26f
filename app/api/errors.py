"""Error handlers: every error (4xx, 5xx) is ``{"detail": {"type", "message", ...}}``, the one
shape of :class:`app.schemas.errors.ErrorResponse`.

* request-schema errors -> 422 ``ValidationError`` with the field path of every issue
  (``issues``), the first in ``message`` (unparsable JSON too);
* planner errors -> 422 with the planner's structured detail (field, point index, joint, value);
* the service's own errors (:class:`app.core.errors.ServiceError`: service bounds, a full
  queue, a stored robot that does not exist) -> their status (422, 413, 429 with
  ``Retry-After``) and body;
* the routes' and the framework's HTTP errors -> their status, ``type`` by status
  (:data:`HTTP_ERROR_TYPES`: ``NotFound``, ``Conflict``...; :func:`http_error` raises one);
* a helper process that crashed or timed out -> 503 ``ServiceUnavailable``;
* anything else -> 500 ``InternalError`` (logged with its traceback; never for bad input).

The middlewares that answer before the application (the API key, the body limit) build the
same body with :func:`error_body`.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import planner
from app.core.errors import ServiceError
from app.jobs.queue import QueueFull
from app.jobs.store import json_safe
from app.schemas.errors import ErrorResponse
from app.services.convert import validation_issues
from app.services.offload import HelperError

__all__ = [
    "ERROR_RESPONSES",
    "HELPER_RESPONSES",
    "HTTP_ERROR_TYPES",
    "JSON_BODY_RESPONSES",
    "QUEUE_FULL_RESPONSES",
    "AsciiJSONResponse",
    "error_body",
    "helper_error",
    "http_error",
    "install_error_handlers",
    "validation_error",
]

logger = logging.getLogger(__name__)

HTTP_ERROR_TYPES: dict[int, str] = {
    400: "BadRequest",
    401: "Unauthorized",
    404: "NotFound",
    405: "MethodNotAllowed",
    409: "Conflict",
    413: "PayloadTooLarge",
    415: "UnsupportedMediaType",
    429: "TooManyRequests",
    500: "InternalError",
    503: "ServiceUnavailable",
}
"""``detail.type`` of a plain HTTP error, by status (another status: its phrase in CamelCase)."""


def _http_type(status: int) -> str:
    known = HTTP_ERROR_TYPES.get(status)
    if known is not None:
        return known
    try:
        return "".join(w.capitalize() for w in HTTPStatus(status).phrase.replace("-", " ").split())
    except ValueError:
        return "HTTPError"


def error_body(
    status: int,
    message: str,
    *,
    type: str | None = None,
    field: str | None = None,
    index: int | None = None,
    value: Any = None,
    **extra: Any,
) -> dict[str, Any]:
    """The error body ``{"detail": {...}}``: ``type`` (default: by ``status``), ``message``, and
    the ``field``, ``index``, ``value`` and extra keys that are given (not ``None``)."""
    detail: dict[str, Any] = {"type": type or _http_type(status), "message": message}
    about = {"field": field, "index": index, "value": value, **extra}
    detail.update({k: json_safe(v) for k, v in about.items() if v is not None})
    return {"detail": detail}


def http_error(
    status: int,
    message: str,
    *,
    field: str | None = None,
    index: int | None = None,
    value: Any = None,
    headers: Mapping[str, str] | None = None,
) -> HTTPException:
    """An HTTP error of a route, with the one body (``type`` by status); raise it."""
    body = error_body(status, message, field=field, index=index, value=value)
    return HTTPException(status, detail=body["detail"], headers=dict(headers or {}) or None)


def helper_error(out: Mapping[str, Any]) -> HTTPException:
    """The error a helper process answered (``{"error": detail, "status": ...}``, see
    :mod:`app.services.offload`): its status (422 by default) and detail; raise it."""
    return HTTPException(int(out.get("status", 422)), detail=dict(out["error"]))


def validation_error(issues: list[dict[str, Any]]) -> dict[str, Any]:
    """The 422 body of request-schema issues (:func:`app.services.convert.validation_issues`):
    ``ValidationError``, the first issue as ``message`` (and ``field``), all as ``issues``."""
    first = issues[0] if issues else {"field": "", "msg": "the request is invalid"}
    message = str(first["msg"])
    if len(issues) > 1:
        message += f" (and {len(issues) - 1} more issue{'s' if len(issues) > 2 else ''})"
    detail: dict[str, Any] = {"type": "ValidationError", "message": message}
    if first.get("field"):
        detail["field"] = first["field"]
    detail["issues"] = issues
    return {"detail": detail}


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {
        "model": ErrorResponse,
        "description": "The body is JSON too deeply nested or with too long a number to parse.",
    },
    401: {"model": ErrorResponse, "description": "Missing or wrong X-API-Key."},
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: a ValidationError with the field path of each issue "
        "(issues), or the planner's structured error (TaskError, RobotModelError, IKError...: "
        "field, index, joint, value), or a service bound (LimitError).",
    },
}
"""Error responses every /v1 route documents."""

JSON_BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    415: {
        "model": ErrorResponse,
        "description": "The body is not sent as JSON (Content-Type: application/json).",
    },
}
"""What the routes taking a JSON body (:func:`app.api.deps.require_json_body`) also document."""

HELPER_RESPONSES: dict[int | str, dict[str, Any]] = {
    503: {
        "model": ErrorResponse,
        "description": "A helper process crashed or timed out on this request; try again.",
    },
}
"""What the routes that hand work to a helper process (:mod:`app.services.offload`) also
document."""


QUEUE_FULL_RESPONSES: dict[int | str, dict[str, Any]] = {
    429: {
        "model": ErrorResponse,
        "description": "The queue is full (CYCLETIME_MAX_QUEUED_JOBS): nothing was queued; "
        "try again after Retry-After seconds.",
        "headers": {
            "Retry-After": {
                "description": "Seconds to wait before submitting again.",
                "schema": {"type": "integer"},
            }
        },
    }
}
"""The OpenAPI entry of the 429 of ``POST /v1/jobs`` (:class:`app.jobs.queue.QueueFull`)."""


class AsciiJSONResponse(JSONResponse):
    """JSON with non-ASCII characters escaped: an error that quotes bad input (a lone
    surrogate in a joint name, say) must still encode; non-finite numbers become their names
    (:func:`json_safe`)."""

    def render(self, content: Any) -> bytes:
        try:
            text = json.dumps(content, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
        except ValueError:
            text = json.dumps(
                json_safe(content), ensure_ascii=True, allow_nan=False, separators=(",", ":")
            )
        return text.encode("ascii")


_BODY_PARSE_ERROR = "There was an error parsing the body"  # FastAPI's 400 detail


async def _http(request: Request, exc: Exception) -> AsciiJSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    status, detail = exc.status_code, exc.detail
    if status == 400 and detail == _BODY_PARSE_ERROR:
        # JSON that the decoder gives up on: nested too deeply, or an integer too long.
        detail = (
            "the request body could not be parsed as JSON (nested too deeply, or a number with "
            "too many digits)"
        )
    if isinstance(detail, Mapping) and "message" in detail:
        body = {"detail": {"type": detail.get("type") or _http_type(status), **detail}}
    else:
        body = error_body(status, str(detail))
    return AsciiJSONResponse(body, status_code=status, headers=getattr(exc, "headers", None))


async def _validation(request: Request, exc: Exception) -> AsciiJSONResponse:
    assert isinstance(exc, RequestValidationError)
    unknown = _unknown_option(exc)
    if unknown is not None:
        return await _planner(request, unknown)
    return AsciiJSONResponse(validation_error(validation_issues(exc.errors())), status_code=422)


def _unknown_option(exc: RequestValidationError) -> planner.PlannerError | None:
    """The planner's own error for an unknown key in a task's ``options``.

    The option models are generated from the planner's parameter dataclasses, so an unknown key
    there is one the planner refuses too: its error ("unknown TransferParams option 'max_evals'
    in options.transfer (did you mean 'max_evaluations'?); allowed: ...", ``field`` the key's
    path) is the answer, word for word what the library and the CLI say.
    """
    body = getattr(exc, "body", None)
    if not isinstance(body, dict) or "options" not in body:
        return None
    if not any(
        e.get("type") == "extra_forbidden" and tuple(e.get("loc", ())[:2]) == ("body", "options")
        for e in exc.errors()
    ):
        return None
    try:
        planner.PlanOptions.from_dict(body["options"])
    except planner.PlannerError as err:
        return err
    return None


async def _planner(request: Request, exc: Exception) -> AsciiJSONResponse:
    assert isinstance(exc, planner.PlannerError)
    return AsciiJSONResponse({"detail": exc.as_dict()}, status_code=422)


async def _service(request: Request, exc: Exception) -> AsciiJSONResponse:
    assert isinstance(exc, ServiceError)
    headers = None
    if isinstance(exc, QueueFull):
        headers = {"Retry-After": str(exc.retry_after_s)}
    return AsciiJSONResponse({"detail": exc.as_dict()}, status_code=exc.status, headers=headers)


async def _helper(request: Request, exc: Exception) -> AsciiJSONResponse:
    body = error_body(503, f"the service could not finish the request: {exc}")
    return AsciiJSONResponse(body, 503)


async def _unexpected(request: Request, exc: Exception) -> AsciiJSONResponse:
    logger.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return AsciiJSONResponse(error_body(500, "internal server error"), status_code=500)


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers above on ``app``."""
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(planner.PlannerError, _planner)
    app.add_exception_handler(ServiceError, _service)
    app.add_exception_handler(HelperError, _helper)
    app.add_exception_handler(Exception, _unexpected)
