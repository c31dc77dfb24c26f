"""Error bodies: every error response (4xx, 5xx) is ``{"detail": ErrorDetail}``.

``detail.type`` says what kind of error it is: the planner's error class for planner errors
(``TaskError``, ``RobotModelError``, ``IKError``, ...), ``ValidationError`` for a body or query
that does not fit the request schema (its ``issues``: the field path of each), ``LimitError``
for a service bound, ``QueueFull`` for a submission past the queue's bound, and for the plain
HTTP errors ``BadRequest``, ``Unauthorized``, ``NotFound``, ``MethodNotAllowed``, ``Conflict``,
``PayloadTooLarge``, ``UnsupportedMediaType``, ``TooManyRequests``, ``InternalError``,
``ServiceUnavailable``. ``detail.message`` says it in one line; ``field``, ``index``, ``joint``
and ``value``, when present, say what it is about.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["ErrorDetail", "ErrorResponse", "ValidationIssue"]


class ValidationIssue(BaseModel):
    """One problem found by a request schema."""

    loc: list[str | int] = Field(description="Where: 'body', then the path into the body.")
    field: str = Field(description="The same path in the planner's notation: points[3].q[1].")
    msg: str
    type: str


class ErrorDetail(BaseModel):
    """What went wrong: its type, a message, and which field, point index, joint and value it
    is about (also a failed job's ``error_detail``)."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(
        description="Error class: a planner error (TaskError, RobotModelError, IKError...), "
        "ValidationError, LimitError, QueueFull, or the HTTP error (NotFound, Conflict, "
        "Unauthorized, PayloadTooLarge, UnsupportedMediaType, ServiceUnavailable, "
        "InternalError...); a failed job's also JobCrashed, TimeLimitExceeded."
    )
    message: str = Field(description="What went wrong, in one line.")
    field: str | None = Field(
        default=None, description="The field it is about: points[3].q[1], job_id, a setting..."
    )
    index: int | None = Field(default=None, description="The point (or leg) index.")
    joint: str | None = Field(default=None, description="The joint name.")
    value: Any = Field(default=None, description="The offending value.")
    issues: list[ValidationIssue] | None = Field(
        default=None, description="ValidationError: every issue found, with its field path."
    )
    unreachable: list[dict[str, Any]] | None = Field(
        default=None, description="IKError: the unreachable points (id, index, gap_m)."
    )


class ErrorResponse(BaseModel):
    """The body of every error response."""

    detail: ErrorDetail
