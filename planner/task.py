"""A whole task: from a robot and its drilling / spot-welding points to the minimum-cycle-time plan.

The task document (JSON; the CLI reads it from a file, the REST API takes it as a request body)::

    {
      "robot":  {"builtin": "arm3"}  or  {"urdf": "<robot ...>", "active_joints": [...],
                 "locked_joints": {"name": value}, "tool_frame": "...", "limits": {...}}
                 or {"urdf_file": "arm.urdf", ...},   # read by the library / CLI, not the API
      "points": [{"id": "h1", "position": [x, y, z]},     # tool-frame origin, base frame, m
                 {"id": "h2", "q": [q1, q2, q3]}],        # a joint configuration, rad
      "start":  {"q": [...]} or {"point": "h1"} or null,  # default: the first point
      "return_to_start": false,                           # open path (default) or closed tour
      "dwell_s": 0.0,                                     # process time at each point, s
      "options": {"transfer": {...}, "sequencer": {...}, "ik": {...}, "output": {...}}
    }

:class:`Task` parses and validates the document (:class:`PlanOptions` its ``options``);
:func:`robot_from_spec` loads its robot. The pipeline that plans a task is
:func:`planner.plan.plan`; its result is :class:`planner.result.PlanResult`.

A ``robot.urdf_file`` is a path relative to the task file's directory (``base_dir``) or
absolute; :meth:`Task.from_dict` reads it and keeps the text as ``robot.urdf``, so a parsed task
holds no path (it plans the same on any machine). The REST API takes the text (or a stored
robot's id) and never reads a file on the server.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.exceptions import PlannerError, TaskError
from planner.kinematics.robot import Robot, load_builtin_robot, load_robot
from planner.kinematics.urdf import read_urdf_text
from planner.options import (
    PlanOptions,
    read_number,
    read_orientation,
    read_unit,
    read_vector,
)
from planner.params import unknown_key_error

__all__ = ["START_ID", "Task", "TaskPoint", "robot_from_spec"]

logger = logging.getLogger(__name__)

START_ID = "start"
"""Node id of a start given as a joint configuration (no point may use it then)."""

MAX_ID_LENGTH = 128
_TASK_KEYS = {"robot", "points", "start", "return_to_start", "dwell_s", "options", "name"}
_ROBOT_KINDS = ("builtin", "urdf", "urdf_file", "id")
_ROBOT_KEYS = {*_ROBOT_KINDS, "name", "active_joints", "locked_joints", "tool_frame", "limits"}
_ORIENT_KEYS = {"spin", "spin_deg", "spin_range_deg", "axis_tolerance_deg"}


# --------------------------------------------------------------------------------------------
# The task document




@dataclass(frozen=True, slots=True)
class TaskPoint:
    """One task point: a tool position (m), with an optional tool axis, or a joint
    configuration (rad).

    Attributes
    ----------
    id
        The point's id.
    position
        (3,) tool-frame origin, base frame, m.
    q
        (n_dof,) a joint configuration, rad.
    axis
        (3,) unit vector, base frame: the direction the tool's approach axis must point
        (into the surface); ``None`` for a position-only point.
    spin
        ``"free"`` (the rotation about the axis is chosen by the planner, sampled every
        ``options.ik.spin_step_deg``), ``"fixed"`` (``spin_deg``) or ``"range"``
        (``spin_range_deg``); ``None``: the task default (``options.tool.spin``).
    spin_deg
        The fixed spin, deg, from the reference direction (see :mod:`planner.kinematics.pose_ik`).
    spin_range_deg
        ``(lo, hi)`` the allowed spins, deg, ``lo <= hi``, at most one turn wide.
    axis_tolerance_deg
        Half-angle of the cone the approach axis may lie in, deg (``None``: the task default).
    """

    id: str
    position: tuple[float, float, float] | None = None
    q: tuple[float, ...] | None = None
    axis: tuple[float, float, float] | None = None
    spin: str | None = None
    spin_deg: float | None = None
    spin_range_deg: tuple[float, float] | None = None
    axis_tolerance_deg: float | None = None


@dataclass(frozen=True, slots=True)
class Task:
    """A parsed, validated task document (see the module docstring).

    Attributes
    ----------
    robot
        The robot object as given (``builtin`` or ``urdf`` plus load options, or ``id``); a
        ``urdf_file`` is replaced by the file's text as ``urdf``.
    points
        The task points, in input order.
    start_kind
        ``"point"`` (the start is one of the points) or ``"q"`` (a separate configuration).
    start_point
        Index of the start point when ``start_kind == "point"``.
    start_q
        (n_dof,) start configuration when ``start_kind == "q"``, rad.
    return_to_start
        Closed tour (True) or open path (False).
    dwell_s
        Process time at each point, s.
    options
        :class:`PlanOptions`.
    name
        Optional task name.
    """

    robot: Mapping[str, Any]
    points: tuple[TaskPoint, ...]
    start_kind: str
    start_point: int
    start_q: tuple[float, ...] | None
    return_to_start: bool
    dwell_s: float
    options: PlanOptions
    name: str = ""

    @classmethod
    def from_dict(
        cls, doc: Mapping[str, Any], *, base_dir: str | os.PathLike[str] | None = None
    ) -> Task:
        """Parse and validate a task document.

        Parameters
        ----------
        doc
            The task document.
        base_dir
            The directory a relative ``robot.urdf_file`` is read from: the task file's
            (default: the current directory). The file's text replaces ``urdf_file`` by
            ``urdf`` in :attr:`robot`.

        Raises
        ------
        TaskError
            A missing, unknown or mistyped field; the message and ``field`` name it (with the
            point index, e.g. ``points[3].position``) and give the value. A ``robot.urdf_file``
            that cannot be read names the path.
        """
        doc = _mapping(doc, "task")
        _no_unknown(doc, _TASK_KEYS, "task")
        robot = _mapping(doc.get("robot"), "robot")
        _no_unknown(robot, _ROBOT_KEYS, "robot")
        kinds = [k for k in _ROBOT_KINDS if k in robot]
        if len(kinds) != 1:
            raise TaskError(
                "robot must have exactly one of 'builtin', 'urdf', 'urdf_file' or 'id'",
                field="robot",
                value=sorted(robot),
            )
        if "urdf_file" in robot:
            text = _read_urdf_file(robot["urdf_file"], base_dir)
            robot = {**{k: v for k, v in robot.items() if k != "urdf_file"}, "urdf": text}
        raw_points = doc.get("points")
        if not isinstance(raw_points, list) or not raw_points:
            raise TaskError(
                "points must be a non-empty list of {id, position} or {id, q} objects",
                field="points",
                value=type(raw_points).__name__ if not isinstance(raw_points, list) else [],
            )
        points: list[TaskPoint] = []
        ids: dict[str, int] = {}
        positions: dict[tuple[float, ...], int] = {}
        configs: dict[tuple[float, ...], int] = {}
        q_len: tuple[int, str] | None = None  # every q has the robot's dof: the first one's
        for k, raw in enumerate(raw_points):
            where = f"points[{k}]"
            p = _mapping(raw, where)
            _no_unknown(p, {"id", "position", "q", "axis", *_ORIENT_KEYS}, where)
            pid = p.get("id")
            if not isinstance(pid, str) or not pid or len(pid) > MAX_ID_LENGTH:
                raise TaskError(
                    f"{where}.id must be a non-empty string of at most {MAX_ID_LENGTH} characters,"
                    f" got {pid!r}",
                    field=f"{where}.id",
                    index=k,
                    value=pid if isinstance(pid, str | int | float) else repr(pid),
                )
            if pid in ids:
                raise TaskError(
                    f"{where}.id {pid!r} repeats points[{ids[pid]}].id",
                    field=f"{where}.id",
                    index=k,
                    value=pid,
                )
            ids[pid] = k
            has_pos, has_q = p.get("position") is not None, p.get("q") is not None
            if has_pos == has_q:
                raise TaskError(
                    f"{where} ({pid!r}) needs exactly one of 'position' (m) or 'q' (rad)",
                    field=where,
                    index=k,
                    value=pid,
                )
            if has_pos:
                pos = read_vector(p["position"], f"{where}.position", k, length=3)
                axis = None
                if p.get("axis") is not None:
                    axis = read_unit(p["axis"], f"{where}.axis", k)
                # One position may carry several axes (a hole drilled, then countersunk at an
                # angle; a weld reached from two sides): each pose is visited once.
                key = tuple(round(x, 9) for x in (*pos, *(axis or ())))
                if key in positions:
                    j = positions[key]
                    what = "position and axis" if axis is not None else "position"
                    raise TaskError(
                        f"{where}.position {list(pos)} repeats points[{j}].{what} "
                        f"({points[j].id!r}); each point is visited once",
                        field=f"{where}.position",
                        index=k,
                        value=list(pos),
                    )
                positions[key] = k
                spin, spin_deg, spin_range, tol = read_orientation(p, where, k)
                if axis is None and (spin or spin_deg is not None or spin_range or tol):
                    raise TaskError(
                        f"{where} ({pid!r}) sets a spin or an axis tolerance but has no axis",
                        field=f"{where}.axis",
                        index=k,
                        value=None,
                    )
                points.append(
                    TaskPoint(pid, (pos[0], pos[1], pos[2]), None, axis, spin, spin_deg,
                              spin_range, tol)
                )  # fmt: skip
            else:
                extra = sorted(set(p) & {"axis", *_ORIENT_KEYS})
                if extra:
                    raise TaskError(
                        f"{where} ({pid!r}) is a configuration (q): it takes no {extra[0]}",
                        field=f"{where}.{extra[0]}",
                        index=k,
                        value=extra[0],
                    )
                q = read_vector(p["q"], f"{where}.q", k)
                _same_length(q, q_len, f"{where}.q", k)
                q_len = q_len or (len(q), f"{where}.q")
                if q in configs:
                    j = configs[q]
                    raise TaskError(
                        f"{where}.q repeats points[{j}].q ({points[j].id!r})",
                        field=f"{where}.q",
                        index=k,
                        value=list(q),
                    )
                configs[q] = k
                points.append(TaskPoint(pid, None, q))
        start = doc.get("start")
        start_kind, start_point, start_q = "point", 0, None
        if start is not None:
            start = _mapping(start, "start")
            _no_unknown(start, {"q", "point"}, "start")
            if ("q" in start) == ("point" in start):
                raise TaskError(
                    "start must be {'q': [...]} or {'point': id} (or null for the first point)",
                    field="start",
                    value=sorted(start),
                )
            if "point" in start:
                sid = start["point"]
                if sid not in ids:
                    raise TaskError(
                        f"start.point {sid!r} is not the id of a point",
                        field="start.point",
                        value=sid if isinstance(sid, str) else repr(sid),
                    )
                start_point = ids[sid]
            else:
                if START_ID in ids:
                    raise TaskError(
                        f"points[{ids[START_ID]}].id {START_ID!r} is reserved for a start "
                        "configuration given as start.q",
                        field=f"points[{ids[START_ID]}].id",
                        index=ids[START_ID],
                        value=START_ID,
                    )
                start_kind = "q"
                start_q = read_vector(start["q"], "start.q", None)
                _same_length(start_q, q_len, "start.q", None)
        closed = doc.get("return_to_start", False)
        if not isinstance(closed, bool):
            raise TaskError(
                f"return_to_start must be true or false, got {closed!r}",
                field="return_to_start",
                value=repr(closed),
            )
        dwell = read_number(doc.get("dwell_s", 0.0), "dwell_s")
        if not 0.0 <= dwell <= 3600.0:
            raise TaskError(
                f"dwell_s must be in [0, 3600] s, got {dwell!r}", field="dwell_s", value=dwell
            )
        name = doc.get("name", "")
        if not isinstance(name, str):
            raise TaskError(f"name must be a string, got {name!r}", field="name", value=repr(name))
        return cls(
            robot=dict(robot),
            points=tuple(points),
            start_kind=start_kind,
            start_point=start_point,
            start_q=start_q,
            return_to_start=closed,
            dwell_s=dwell,
            options=PlanOptions.from_dict(doc.get("options")),
            name=name,
        )

    @property
    def n_points(self) -> int:
        """Number of task points."""
        return len(self.points)

    def as_dict(self) -> dict[str, Any]:
        """The task document, every default filled in."""
        start: dict[str, Any]
        if self.start_kind == "q":
            start = {"q": list(self.start_q or ())}
        else:
            start = {"point": self.points[self.start_point].id}
        pts = [_point_dict(p) for p in self.points]
        out: dict[str, Any] = {
            "robot": dict(self.robot),
            "points": pts,
            "start": start,
            "return_to_start": self.return_to_start,
            "dwell_s": self.dwell_s,
            "options": self.options.as_dict(),
        }
        if self.name:
            out["name"] = self.name
        return out


def _point_dict(p: TaskPoint) -> dict[str, Any]:
    """A point of the task document."""
    if p.position is None:
        return {"id": p.id, "q": list(p.q or ())}
    out: dict[str, Any] = {"id": p.id, "position": list(p.position)}
    if p.axis is not None:
        out["axis"] = list(p.axis)
    for key in ("spin", "spin_deg", "axis_tolerance_deg"):
        if getattr(p, key) is not None:
            out[key] = getattr(p, key)
    if p.spin_range_deg is not None:
        out["spin_range_deg"] = list(p.spin_range_deg)
    return out


def robot_from_spec(
    spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str] | None = None
) -> Robot:
    """Load the robot a task's ``robot`` object describes (``builtin``, ``urdf`` or
    ``urdf_file``: a path relative to ``base_dir``, default the current directory, or absolute).

    ``{"id": ...}`` (a robot stored by the service) must be resolved by the caller first.
    """
    spec = _mapping(spec, "robot")
    opts: dict[str, Any] = {}
    for key in ("active_joints", "locked_joints", "tool_frame", "limits"):
        if spec.get(key) is not None:
            opts[key] = spec[key]
    if "builtin" in spec:
        name = spec["builtin"]
        if not isinstance(name, str):
            raise TaskError(
                f"robot.builtin must be a string, got {name!r}",
                field="robot.builtin",
                value=repr(name),
            )
        return load_builtin_robot(name, **opts)
    if "urdf" in spec:
        text = spec["urdf"]
        if not isinstance(text, str) or "<" not in text:
            raise TaskError(
                "robot.urdf must be the URDF XML text", field="robot.urdf", value=repr(text)[:80]
            )
        return load_robot(text, **opts)
    if "urdf_file" in spec:
        return load_robot(_read_urdf_file(spec["urdf_file"], base_dir), **opts)
    raise TaskError(
        "robot must have 'builtin', 'urdf' or 'urdf_file' (a stored robot 'id' is resolved by "
        "the service)",
        field="robot",
        value=sorted(spec),
    )


def _read_urdf_file(path: Any, base_dir: str | os.PathLike[str] | None) -> str:
    """The text of a task's ``robot.urdf_file``: ``path`` relative to ``base_dir`` (default the
    current directory) or absolute.

    Raises
    ------
    TaskError
        ``path`` is not a non-empty string, or the file is missing, unreadable, not UTF-8 or
        too large; ``field`` is ``robot.urdf_file`` and the message names the path (as given and
        as resolved).
    """
    where = "robot.urdf_file"
    if not isinstance(path, str) or not path.strip():
        raise TaskError(
            f"{where} must be the path of a URDF file, got {path!r}"[:200],
            field=where,
            value=repr(path)[:80],
        )
    given = Path(path)
    if given.is_absolute():
        full, shown = given, repr(path)
    else:
        full = given if base_dir is None else Path(base_dir) / given
        origin = "the current directory" if base_dir is None else repr(str(base_dir))
        shown = f"{os.path.abspath(full)!r} ({path!r} relative to {origin})"
    try:
        is_file = full.is_file()
    except OSError:
        is_file = False
    if not is_file:
        what = "is not a file" if full.exists() else "not found"
        raise TaskError(f"{where}: URDF file {what}: {shown}", field=where, value=path)
    try:
        return read_urdf_text(full)
    except PlannerError as exc:  # larger than the bound (the message names the file)
        raise TaskError(f"{where}: {exc.message}", field=where, value=path) from None
    except (OSError, ValueError) as exc:  # no permission, not UTF-8
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise TaskError(
            f"{where}: cannot read the URDF file {shown}: {reason}", field=where, value=path
        ) from None


# --------------------------------------------------------------------------------------------
# Validation helpers


def _mapping(x: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(x, Mapping):
        raise TaskError(
            f"{where} must be an object, got {type(x).__name__}",
            field=where,
            value=type(x).__name__,
        )
    return x


def _no_unknown(x: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = [k for k in x if k not in allowed]
    if extra:
        prefix = "" if where == "task" else where
        raise unknown_key_error("field", extra, allowed, TaskError, prefix)


def _same_length(
    q: tuple[float, ...], first: tuple[int, str] | None, where: str, index: int | None
) -> None:
    if first is not None and len(q) != first[0]:
        raise TaskError(
            f"{where} has {len(q)} joint values but {first[1]} has {first[0]}",
            field=where,
            index=index,
            value=len(q),
        )
