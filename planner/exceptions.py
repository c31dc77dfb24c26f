"""Errors and warnings raised by the planner.

::

    PlannerError (ValueError)
    ├── RobotModelError          the URDF or the robot options are unusable
    │   └── UrdfParseError       the text is not XML, or not a URDF
    ├── PathError                a path's parameters are malformed
    ├── TimingError              TOPP-RA could not time a path
    ├── IKError                  a task point has no inverse-kinematics solution
    ├── TransferError            a transfer between two configurations failed
    ├── SequencingError          the sequencer got an unusable cost matrix
    └── TaskError                a task document is malformed or inconsistent

    PlannerWarning (UserWarning)

Every error carries what it is about as attributes (``joint``, ``field``, ``index``, ``value``)
where that is known, and its message names them, so that a caller (the REST layer, the CLI) can
tell the user exactly what to fix.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "IKError",
    "PathError",
    "PlannerError",
    "PlannerWarning",
    "RobotModelError",
    "SequencingError",
    "TaskError",
    "TimingError",
    "TransferError",
    "UrdfParseError",
    "json_safe",
]


class PlannerError(ValueError):
    """Base class of every error the planner raises on bad input or an impossible request.

    Parameters
    ----------
    message
        Human-readable explanation, naming the offending field, index, joint and value.
    field
        Dotted name of the offending input field (``"limits.elbow.effort"``), if any.
    index
        Index of the offending element (a point, a joint, a gridpoint), if any.
    joint
        Name of the offending joint, if any.
    value
        The offending value, if any.
    """

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        index: int | None = None,
        joint: str | None = None,
        value: Any = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.index = index
        self.joint = joint
        self.value = value

    def as_dict(self) -> dict[str, Any]:
        """Structured form of the error, for APIs: type, message and the known context.

        Strict-JSON ready: sequences and arrays become lists, numpy scalars Python numbers,
        NaN and infinities their names (``"nan"``, ``"inf"``, ``"-inf"``), anything else its
        ``repr``.
        """
        out: dict[str, Any] = {"type": type(self).__name__, "message": self.message}
        for key in ("field", "index", "joint", "value"):
            val = getattr(self, key)
            if val is not None:
                out[key] = json_safe(val)
        return out


def json_safe(x: Any) -> Any:
    """``x`` as strict-JSON data: mappings and sequences (arrays too) with every NaN or infinite
    float replaced by its name (``"nan"``, ``"inf"``, ``"-inf"``), numpy scalars as Python
    numbers, mapping keys as strings and anything else as its ``repr``. JSON has no non-finite
    numbers, and an error about one (a NaN mass in a URDF, a point infinitely far out of reach)
    must still be stored and sent."""
    if isinstance(x, np.generic | np.ndarray):
        x = x.tolist()
    if isinstance(x, bool | int | str) or x is None:
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else repr(x)
    if isinstance(x, Mapping):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return repr(x)


class RobotModelError(PlannerError):
    """The robot description or the robot options cannot be planned with."""


class UrdfParseError(RobotModelError):
    """The text is not well-formed XML, contains a DTD, or is not a URDF ``<robot>``."""


class PathError(PlannerError):
    """A path's endpoints or parameters are malformed (shape, NaN, infinite values)."""


class TimingError(PlannerError):
    """TOPP-RA could not time-parameterize a path (infeasible or numerically failed)."""


class IKError(PlannerError):
    """One or more task points cannot be reached within the joint limits.

    ``unreachable`` lists every such point as ``{"id": ..., "index": ..., "gap_m": ...}``, where
    ``gap_m`` is the smallest tool-position error the solver reached (how far out of reach).
    """

    def __init__(
        self,
        message: str,
        *,
        unreachable: list[dict[str, Any]] | None = None,
        field: str | None = None,
        index: int | None = None,
        value: Any = None,
    ) -> None:
        super().__init__(message, field=field, index=index, value=value)
        self.unreachable = list(unreachable or [])

    def as_dict(self) -> dict[str, Any]:
        out = super().as_dict()
        if self.unreachable:
            out["unreachable"] = self.unreachable
        return out


class TransferError(PlannerError):
    """A rest-to-rest transfer could not be planned."""


class SequencingError(PlannerError):
    """The sequencer received an unusable matrix or start."""


class TaskError(PlannerError):
    """A task document is malformed: a missing or mistyped field, a duplicate id, a bad start."""


class PlannerWarning(UserWarning):
    """Something was accepted but deserves the user's attention."""
