"""Error bodies: every error response is ``{"detail": ...}``.

``detail`` is a message (401, 404, 409, 413, 503), a list of validation issues (422 from the
request schemas: the field path of each), or a planner error (422: its type, message and what
it is about: ``field``, ``index``, ``joint``, ``value``).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["ErrorResponse", "PlannerErrorDetail", "ValidationIssue"]


class ValidationIssue(BaseModel):
    """One problem found by a request schema."""

    loc: list[str | int] = Field(description="Where: 'body', then the path into the body.")
    field: str = Field(description="The same path in the planner's notation: points[3].q[1].")
    msg: str
    type: str


class PlannerErrorDetail(BaseModel):
    """A planner error: what it is, and which field, point index, joint and value it is about."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="Error class, e.g. TaskError, RobotModelError, IKError.")
    message: str
    field: str | None = None
    index: int | None = None
    joint: str | None = None
    value: Any = None
    unreachable: list[dict[str, Any]] | None = None


class ErrorResponse(BaseModel):
    """The body of every error response."""

    detail: str | PlannerErrorDetail | list[ValidationIssue]
