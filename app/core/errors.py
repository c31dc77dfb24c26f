"""The service's own errors: what the jobs and services layers raise, with no HTTP in them.

A :class:`ServiceError` carries the one error body of the API (``type``, ``message`` and what it
is about: ``field``, ``index``, ``joint``, ``value``, plus any extra keys) and the status the
API answers it with; :mod:`app.api.errors` maps it to the response. The planner's own errors
(:class:`planner.PlannerError`) have the same :meth:`~ServiceError.as_dict` shape.
"""

from __future__ import annotations

from typing import Any, ClassVar

from planner import json_safe

__all__ = ["NotFoundError", "ServiceError"]


class ServiceError(Exception):
    """An error of the service, answered with :attr:`status` and the body :meth:`as_dict`.

    Parameters
    ----------
    message
        What went wrong, in one line, with the bound or the setting when there is one.
    field, index, joint, value
        What it is about (the planner's notation of a field path, a point index, a joint
        name, the offending value); ``None``: not said.
    status
        The HTTP status the API answers with (default: the class's :attr:`default_status`).
    **extra
        More keys of the body (e.g. ``queued`` and ``retry_after_s`` of a full queue).
    """

    default_status: ClassVar[int] = 422
    """The status of this class of error."""
    error_type: ClassVar[str | None] = None
    """The body's ``type``; ``None``: the class name."""

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        index: int | None = None,
        joint: str | None = None,
        value: Any = None,
        status: int | None = None,
        **extra: Any,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.field, self.index, self.joint, self.value = field, index, joint, value
        self.status = self.default_status if status is None else status
        self.extra = extra

    @property
    def type(self) -> str:
        """The body's ``type``: :attr:`error_type`, or the class name."""
        return self.error_type or type(self).__name__

    def as_dict(self) -> dict[str, Any]:
        """The body's ``detail``: type, message, the known context, the extra keys (strict
        JSON, like :meth:`planner.PlannerError.as_dict`)."""
        out: dict[str, Any] = {"type": self.type, "message": self.message}
        for key in ("field", "index", "joint", "value"):
            val = getattr(self, key)
            if val is not None:
                out[key] = json_safe(val)
        out.update({k: json_safe(v) for k, v in self.extra.items()})
        return out


class NotFoundError(ServiceError):
    """Something a request names does not exist (``type`` ``NotFound``). A thing named in a
    request's body (a stored robot's id) is a 422; a path that names nothing is a 404."""

    default_status = 404
    error_type = "NotFound"
