"""Error handlers: every error is ``{"detail": ...}`` (see :mod:`app.schemas.errors`).

* request-schema errors -> 422 with the field path of every issue;
* planner errors -> 422 with the planner's structured detail (field, point index, joint, value);
* the service's own errors (:class:`app.core.errors.ServiceError`: service bounds, a full
  queue, a stored robot that does not exist) -> their status (422, 413, 429 with
  ``Retry-After``) and body;
* a helper process that crashed or timed out -> 503;
* anything else -> 500 ``internal server error`` (logged with its traceback; never for bad input).
"""

from __future__ import annotations

import json
import logging
from typing import Any

from fastapi import FastAPI, Request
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
    "JSON_BODY_RESPONSES",
    "QUEUE_FULL_RESPONSES",
    "AsciiJSONResponse",
    "install_error_handlers",
]

logger = logging.getLogger(__name__)

ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {
        "model": ErrorResponse,
        "description": "The body is JSON too deeply nested or with too long a number to parse.",
    },
    401: {"model": ErrorResponse, "description": "Missing or wrong X-API-Key."},
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: the field path of each issue, or the planner's "
        "structured error (field, index, joint, value), or a service bound.",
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
    detail = exc.detail
    if exc.status_code == 400 and detail == _BODY_PARSE_ERROR:
        # JSON that the decoder gives up on: nested too deeply, or an integer too long.
        detail = (
            "the request body could not be parsed as JSON (nested too deeply, or a number with "
            "too many digits)"
        )
    return AsciiJSONResponse(
        {"detail": detail}, status_code=exc.status_code, headers=getattr(exc, "headers", None)
    )


async def _validation(request: Request, exc: Exception) -> AsciiJSONResponse:
    assert isinstance(exc, RequestValidationError)
    return AsciiJSONResponse({"detail": validation_issues(exc.errors())}, status_code=422)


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
    return AsciiJSONResponse({"detail": f"the service could not finish the request: {exc}"}, 503)


async def _unexpected(request: Request, exc: Exception) -> AsciiJSONResponse:
    logger.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return AsciiJSONResponse({"detail": "internal server error"}, status_code=500)


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers above on ``app``."""
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(planner.PlannerError, _planner)
    app.add_exception_handler(ServiceError, _service)
    app.add_exception_handler(HelperError, _helper)
    app.add_exception_handler(Exception, _unexpected)
