"""A whole task: from a robot and its drilling / spot-welding points to the minimum-cycle-time plan.

The task document (JSON; the CLI reads it from a file, the REST API takes it as a request body)::

    {
      "robot":  {"builtin": "arm3"}  or  {"urdf": "<robot ...>", "active_joints": [...],
                 "locked_joints": {"name": value}, "tool_frame": "...", "limits": {...}}
                 or {"urdf_file": "arm.urdf", ...},   # read by the library / CLI, not the API
                 # and optionally: "tool_offset": {"xyz": [...], "rpy": [...]} (the TCP in
                 # tool_frame), "tool_geometry": [shapes], "package_dirs": [...],
                 # "srdf": "<robot ...>" or "srdf_file": "arm.srdf"
      "cell":   [{"name": "panel", "type": "box", ...}],  # planner.cell.shapes; optional
      "points": [{"id": "h1", "position": [x, y, z]},     # tool-frame origin, base frame, m
                 {"id": "h2", "q": [q1, q2, q3]}],        # a joint configuration, rad
                 # a point may name the cell object it lies on: "on": "panel"
      "start":  {"q": [...]} or {"point": "h1"} or null,  # default: the first point
      "return_to_start": false,                           # open path (default) or closed tour
      "dwell_s": 0.0,                                     # process time at each point, s
                 # (a point may override it: "dwell_s": 1.5)
      "groups": [{"id": "g1", "points": ["h1", "h2"], "contiguous": true}],   # optional
      "group_order": [["g1", "g2"]],                      # optional: every point of g1 first
      "options": {"transfer": {...}, "sequencer": {...}, "ik": {...}, "output": {...}}
    }

:class:`Task` parses and validates the document (:class:`PlanOptions` its ``options``);
:func:`robot_from_spec` loads its robot. The pipeline that plans a task is
:func:`planner.plan.plan`; its result is :class:`planner.result.PlanResult`.

A ``robot.urdf_file`` is a path relative to the task file's directory (``base_dir``) or
absolute; :meth:`Task.from_dict` reads it and keeps the text as ``robot.urdf``, so a parsed task
holds no path (it plans the same on any machine). The REST API takes the text (or a stored
robot's id) and never reads a file on the server. The same holds for ``robot.srdf_file`` (kept
as ``robot.srdf``) and for the ``cell`` and ``tool_geometry`` mesh files (read at parse, relative
to ``base_dir``); ``robot.package_dirs`` (where the URDF's collision meshes are found) are kept
as absolute paths, and the URDF file's own folder is tried first for relative mesh paths.

A task with a ``cell`` is checked for clearance (:mod:`planner.collision`); one without plans
exactly as before.

Order constraints (all optional; a task without them plans exactly as before): a point's
``after`` lists the ids of points visited before it (not necessarily right before); a group
with ``contiguous: true`` (the default) is visited without leaving it (a point is in at most
one contiguous group); a group with ``contiguous: false`` only names a set of points;
``group_order`` is a list of pairs ``[g, h]`` of group ids: every point of group g is visited
before every point of group h. :meth:`Task.order_constraints` states them over node indices
for the sequencers (:class:`~planner.sequencing.constraints.OrderConstraints`). A separate
start configuration (``start.q``) comes first and is unconstrained; a start point must be
allowed first (nothing ordered before it). Every bad constraint is a :class:`TaskError` naming
the field and the ids (an unknown id with the closest one, a cycle with the ids along it).
"""

from __future__ import annotations

import difflib
import itertools
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.cell.files import read_text_file
from planner.cell.meshes import Mesh
from planner.cell.shapes import CellObject, cell_from_dict, tool_geometry_from_dict
from planner.exceptions import PlannerError, SequencingError, TaskError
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
from planner.sequencing.constraints import OrderConstraints

__all__ = ["START_ID", "Task", "TaskGroup", "TaskPoint", "robot_from_spec"]

logger = logging.getLogger(__name__)

START_ID = "start"
"""Node id of a start given as a joint configuration (no point may use it then)."""

MAX_ID_LENGTH = 128
_TASK_KEYS = {"robot", "points", "start", "return_to_start", "dwell_s", "options", "name", "cell",
              "groups", "group_order"}  # fmt: skip
_GROUP_KEYS = {"id", "points", "contiguous"}
MAX_DWELL_S = 3600.0
_ROBOT_KINDS = ("builtin", "urdf", "urdf_file", "id")
_LOAD_KEYS = ("active_joints", "locked_joints", "tool_frame", "limits", "tool_offset")
_CELL_ROBOT_KEYS = ("tool_geometry", "package_dirs", "srdf", "srdf_file")
_ROBOT_KEYS = {*_ROBOT_KINDS, "name", *_LOAD_KEYS, *_CELL_ROBOT_KEYS}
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
        The fixed spin, deg, from the reference direction (see :mod:`planner.kinematics.spin`).
    spin_range_deg
        ``(lo, hi)`` the allowed spins, deg, ``lo <= hi``, at most one turn wide.
    axis_tolerance_deg
        Half-angle of the cone the approach axis may lie in, deg (``None``: the task default).
    on
        The name of the cell object the point lies on (``None``: the nearest object, found when
        the task is checked).
    dwell_s
        The process time at this point, s (``None``: the task's ``dwell_s``).
    after
        Ids of the points visited before this one (precedence).
    """

    id: str
    position: tuple[float, float, float] | None = None
    q: tuple[float, ...] | None = None
    axis: tuple[float, float, float] | None = None
    spin: str | None = None
    spin_deg: float | None = None
    spin_range_deg: tuple[float, float] | None = None
    axis_tolerance_deg: float | None = None
    on: str | None = None
    dwell_s: float | None = None
    after: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class TaskGroup:
    """A named set of task points.

    Attributes
    ----------
    id
        The group's id (``group_order`` names it).
    points
        The ids of its points.
    contiguous
        True: the order visits the group without leaving it; False: the group only names the
        set (for ``group_order``).
    """

    id: str
    points: tuple[str, ...]
    contiguous: bool = True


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
        Process time at each point, s (a point's own ``dwell_s`` overrides it).
    options
        :class:`PlanOptions`.
    name
        Optional task name.
    cell
        The cell's objects (:func:`~planner.cell.shapes.cell_from_dict`); empty: no clearance
        checks at all.
    tool_geometry
        The tool's shapes, posed in the tool centre point's frame (``robot.tool_geometry``).
    package_dirs
        Absolute folders the URDF's ``package://`` and relative collision meshes resolve
        against (``robot.package_dirs``), the URDF file's folder first when it was a file
        (empty for a task without a cell: they serve the clearance checks only).
    srdf
        The SRDF text (``robot.srdf``, or the file ``robot.srdf_file``), or ``None``.
    groups
        The groups of points (:class:`TaskGroup`).
    group_order
        ``(g, h)`` pairs of group ids: every point of g before every point of h.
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
    cell: tuple[CellObject, ...] = ()
    tool_geometry: tuple[CellObject, ...] = ()
    package_dirs: tuple[str, ...] = ()
    srdf: str | None = None
    groups: tuple[TaskGroup, ...] = ()
    group_order: tuple[tuple[str, str], ...] = ()

    @property
    def has_cell(self) -> bool:
        """True when the task has a cell (its plans are checked for clearance)."""
        return bool(self.cell)

    @classmethod
    def from_dict(
        cls,
        doc: Mapping[str, Any],
        *,
        base_dir: str | os.PathLike[str] | None = None,
        meshes: Mapping[str, Mesh] | None = None,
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
        meshes
            Stored meshes by id, for cell and tool objects given by ``mesh_id`` (the service's
            store; :func:`~planner.cell.shapes.cell_from_dict`).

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
        dirs: list[str] = []
        if "urdf_file" in robot:
            text = _read_urdf_file(robot["urdf_file"], base_dir)
            urdf_path = Path(robot["urdf_file"])
            if not urdf_path.is_absolute() and base_dir is not None:
                urdf_path = Path(base_dir) / urdf_path
            dirs.append(os.path.abspath(urdf_path.parent))
            robot = {**{k: v for k, v in robot.items() if k != "urdf_file"}, "urdf": text}
        cell, tool_geometry, package_dirs, srdf, robot = _cell_parts(
            doc, robot, base_dir, dirs, meshes
        )
        if not cell:  # the folders only serve the clearance checks
            package_dirs = ()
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
            _no_unknown(p, {"id", "position", "q", "axis", "on", "dwell_s", "after",
                            *_ORIENT_KEYS}, where)  # fmt: skip
            on = _point_on(p, where, k, cell)
            process = _point_process(p, where, k)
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
                              spin_range, tol, on, *process)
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
                points.append(TaskPoint(pid, None, q, on=on, dwell_s=process[0],
                                        after=process[1]))  # fmt: skip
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
        dwell = _read_dwell(doc.get("dwell_s", 0.0), "dwell_s", None)
        groups, group_order = _read_groups(doc, ids)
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
            cell=cell,
            tool_geometry=tool_geometry,
            package_dirs=package_dirs,
            srdf=srdf,
            groups=groups,
            group_order=group_order,
        )._checked_order()

    @property
    def n_points(self) -> int:
        """Number of task points."""
        return len(self.points)

    def point_dwell_s(self, k: int) -> float:
        """The process time at point ``k``, s: its own ``dwell_s``, else the task's."""
        own = self.points[k].dwell_s
        return self.dwell_s if own is None else own

    @property
    def dwell_total_s(self) -> float:
        """The process time of the cycle, s: every point's dwell once."""
        if all(p.dwell_s is None for p in self.points):
            return self.dwell_s * self.n_points  # as before per-point dwells
        return math.fsum(self.point_dwell_s(k) for k in range(self.n_points))

    @property
    def has_order_constraints(self) -> bool:
        """True when the task constrains the visiting order (``after``, ``groups``)."""
        return self.order_constraints() is not None

    def order_constraints(self, shift: int = 0) -> OrderConstraints | None:
        """The task's order constraints over node indices: point k is node ``k + shift``
        (``shift`` 1: a separate start is node 0, unconstrained), or ``None`` when the task
        constrains nothing (then every sequencer runs exactly as without constraints)."""
        return _order_model(self, shift)

    def _checked_order(self) -> Task:
        """Validate the order constraints (the sequencer's node errors translated into ids)
        and that a start point may come first; ``self``."""
        try:
            cons = _order_model(self, 0)
        except SequencingError as exc:
            raise _order_error(self, exc) from None
        if cons is None or self.start_kind != "point":
            return self
        try:
            cons.check_start(self.start_point)
        except SequencingError as exc:
            ids = [self.points[int(i)].id for i in exc.value]
            sid = self.points[self.start_point].id
            raise TaskError(
                f"start.point {sid!r} cannot be visited first: the order constraints (points[k]"
                f".after, groups, group_order) put {_id_list(ids)} before it"[:600],
                field="start.point",
                value=[sid, *ids],
            ) from None
        return self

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
        if self.cell:
            out["cell"] = [o.as_dict() for o in self.cell]
        if self.groups:
            out["groups"] = [
                {"id": g.id, "points": list(g.points), "contiguous": g.contiguous}
                for g in self.groups
            ]
        if self.group_order:
            out["group_order"] = [list(pair) for pair in self.group_order]
        return out


def _point_dict(p: TaskPoint) -> dict[str, Any]:
    """A point of the task document."""
    process: dict[str, Any] = {}
    if p.dwell_s is not None:
        process["dwell_s"] = p.dwell_s
    if p.after:
        process["after"] = list(p.after)
    if p.position is None:
        out_q = {"id": p.id, "q": list(p.q or ())} | ({"on": p.on} if p.on is not None else {})
        return out_q | process
    out: dict[str, Any] = {"id": p.id, "position": list(p.position)}
    if p.axis is not None:
        out["axis"] = list(p.axis)
    for key in ("spin", "spin_deg", "axis_tolerance_deg", "on"):
        if getattr(p, key) is not None:
            out[key] = getattr(p, key)
    if p.spin_range_deg is not None:
        out["spin_range_deg"] = list(p.spin_range_deg)
    return out | process


def robot_from_spec(
    spec: Mapping[str, Any], *, base_dir: str | os.PathLike[str] | None = None
) -> Robot:
    """Load the robot a task's ``robot`` object describes (``builtin``, ``urdf`` or
    ``urdf_file``: a path relative to ``base_dir``, default the current directory, or absolute).

    ``{"id": ...}`` (a robot stored by the service) must be resolved by the caller first.
    """
    spec = _mapping(spec, "robot")
    opts: dict[str, Any] = {}
    for key in _LOAD_KEYS:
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


def _cell_parts(
    doc: Mapping[str, Any],
    robot: Mapping[str, Any],
    base_dir: str | os.PathLike[str] | None,
    dirs: list[str],
    meshes: Mapping[str, Mesh] | None = None,
) -> tuple[
    tuple[CellObject, ...], tuple[CellObject, ...], tuple[str, ...], str | None, dict[str, Any]
]:
    """The cell, the tool's shapes, the package folders and the SRDF of a task document; the
    robot object with ``srdf_file`` replaced by the text and ``package_dirs`` made absolute."""
    robot = dict(robot)
    cell: tuple[CellObject, ...] = ()
    if doc.get("cell") is not None:
        cell = cell_from_dict(doc["cell"], base_dir=base_dir, meshes=meshes)
    tool: tuple[CellObject, ...] = ()
    if robot.get("tool_geometry") is not None:
        tool = tool_geometry_from_dict(robot["tool_geometry"], base_dir=base_dir, meshes=meshes)
    raw_dirs = robot.get("package_dirs")
    if raw_dirs is not None:
        if not isinstance(raw_dirs, list | tuple) or len(raw_dirs) > 64:
            raise TaskError(
                f"robot.package_dirs must be a list of folders, got {raw_dirs!r}"[:200],
                field="robot.package_dirs",
                value=repr(raw_dirs)[:80],
            )
        given: list[str] = []
        for i, d in enumerate(raw_dirs):
            if not isinstance(d, str) or not d.strip():
                raise TaskError(
                    f"robot.package_dirs[{i}] must be a folder path, got {d!r}"[:200],
                    field=f"robot.package_dirs[{i}]",
                    index=i,
                    value=repr(d)[:80],
                )
            full = Path(d) if Path(d).is_absolute() or base_dir is None else Path(base_dir) / d
            given.append(os.path.abspath(full))
        robot["package_dirs"] = given
        dirs.extend(given)
    if "srdf" in robot and "srdf_file" in robot:
        raise TaskError(
            "robot takes one of 'srdf' (the text) or 'srdf_file', not both",
            field="robot.srdf_file",
            value="srdf_file",
        )
    srdf = robot.get("srdf")
    if "srdf_file" in robot:
        srdf = read_text_file(robot.pop("srdf_file"), base_dir, "robot.srdf_file", "SRDF")
        robot["srdf"] = srdf
    if srdf is not None and (not isinstance(srdf, str) or "<" not in srdf):
        raise TaskError(
            "robot.srdf must be the SRDF XML text", field="robot.srdf", value=repr(srdf)[:80]
        )
    return cell, tool, tuple(dirs), srdf, robot


def _point_on(
    p: Mapping[str, Any], where: str, index: int, cell: tuple[CellObject, ...]
) -> str | None:
    """A point's ``on``: the name of one of the cell's objects, or None."""
    on = p.get("on")
    if on is None:
        return None
    names = [o.name for o in cell]
    if not isinstance(on, str) or on not in names:
        if not cell:
            why = "the task has no cell"
        else:
            close = difflib.get_close_matches(str(on), names, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            why = f"{hint}the cell's objects are {', '.join(map(repr, names[:20]))}"
        raise TaskError(
            f"{where}.on {on!r} names no cell object: {why}"[:400],
            field=f"{where}.on",
            index=index,
            value=on if isinstance(on, str) else repr(on),
        )
    return on


# --------------------------------------------------------------------------------------------
# Process times and order constraints


def _read_dwell(x: Any, where: str, index: int | None) -> float:
    """A dwell, s, in [0, :data:`MAX_DWELL_S`]."""
    dwell = read_number(x, where)
    if not 0.0 <= dwell <= MAX_DWELL_S:
        raise TaskError(
            f"{where} must be in [0, {MAX_DWELL_S:g}] s, got {dwell!r}",
            field=where,
            index=index,
            value=dwell,
        )
    return dwell


def _id_strings(x: Any, where: str, index: int | None) -> tuple[str, ...]:
    """A list of ids (strings), as given (checked against the points later)."""
    if not isinstance(x, list | tuple) or not all(isinstance(v, str) for v in x):
        raise TaskError(
            f"{where} must be a list of point ids, got {x!r}"[:200],
            field=where,
            index=index,
            value=repr(x)[:80],
        )
    seen: set[str] = set()
    for v in x:
        if v in seen:
            raise TaskError(f"{where} lists {v!r} twice", field=where, index=index, value=v)
        seen.add(v)
    return tuple(x)


def _point_process(
    p: Mapping[str, Any], where: str, index: int
) -> tuple[float | None, tuple[str, ...]]:
    """A point's own ``dwell_s`` (or None) and its ``after`` ids (unchecked yet)."""
    dwell = None
    if p.get("dwell_s") is not None:
        dwell = _read_dwell(p["dwell_s"], f"{where}.dwell_s", index)
    after: tuple[str, ...] = ()
    if p.get("after") is not None:
        after = _id_strings(p["after"], f"{where}.after", index)
    return dwell, after


def _unknown_id(where: str, index: int | None, name: str, known: Sequence[str], what: str
                ) -> TaskError:  # fmt: skip
    """An id that names no point (or group), with the closest one."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.5)
    hint = f": did you mean {close[0]!r}?" if close else ""
    return TaskError(
        f"{where} {name!r} is not the id of a {what}{hint}"[:400],
        field=where,
        index=index,
        value=name,
    )


def _read_groups(
    doc: Mapping[str, Any], ids: Mapping[str, int]
) -> tuple[tuple[TaskGroup, ...], tuple[tuple[str, str], ...]]:
    """The task's ``groups`` and ``group_order`` (every id checked; a point in two contiguous
    groups refused)."""
    raw = doc.get("groups")
    groups: list[TaskGroup] = []
    if raw is not None:
        if not isinstance(raw, list) or len(raw) > 10_000:
            raise TaskError(
                "groups must be a list of {id, points, contiguous} objects",
                field="groups",
                value=repr(raw)[:80],
            )
        gids: dict[str, int] = {}
        owner: dict[str, int] = {}
        for g, item in enumerate(raw):
            where = f"groups[{g}]"
            m = _mapping(item, where)
            _no_unknown(m, _GROUP_KEYS, where)
            gid = m.get("id")
            if not isinstance(gid, str) or not gid or len(gid) > MAX_ID_LENGTH:
                raise TaskError(
                    f"{where}.id must be a non-empty string of at most {MAX_ID_LENGTH} "
                    f"characters, got {gid!r}"[:200],
                    field=f"{where}.id",
                    index=g,
                    value=repr(gid)[:80],
                )
            if gid in gids:
                raise TaskError(f"{where}.id {gid!r} repeats groups[{gids[gid]}].id",
                                field=f"{where}.id", index=g, value=gid)  # fmt: skip
            gids[gid] = g
            members = _id_strings(m.get("points"), f"{where}.points", g)
            if not members:
                raise TaskError(f"{where}.points is empty", field=f"{where}.points", index=g,
                                value=[])  # fmt: skip
            for pid in members:
                if pid not in ids:
                    raise _unknown_id(f"{where}.points", g, pid, list(ids), "point")
            contiguous = m.get("contiguous", True)
            if not isinstance(contiguous, bool):
                raise TaskError(
                    f"{where}.contiguous must be true or false, got {contiguous!r}"[:200],
                    field=f"{where}.contiguous",
                    index=g,
                    value=repr(contiguous)[:80],
                )
            if contiguous:
                for pid in members:
                    if pid in owner:
                        other = raw[owner[pid]]["id"]
                        raise TaskError(
                            f"{where}.points: point {pid!r} is also in groups[{owner[pid]}] "
                            f"({other!r}); a point is in at most one contiguous group",
                            field=f"{where}.points",
                            index=g,
                            value=[pid, other, gid],
                        )
                    owner[pid] = g
            groups.append(TaskGroup(gid, members, contiguous))
    order: list[tuple[str, str]] = []
    raw_order = doc.get("group_order")
    if raw_order is not None:
        if not isinstance(raw_order, list):
            raise TaskError(
                "group_order must be a list of [group id, group id] pairs (the first group's "
                "points before the second's)",
                field="group_order",
                value=repr(raw_order)[:80],
            )
        names = [g.id for g in groups]
        for k, pair in enumerate(raw_order):
            where = f"group_order[{k}]"
            if (not isinstance(pair, list | tuple) or len(pair) != 2
                    or not all(isinstance(v, str) for v in pair)):  # fmt: skip
                raise TaskError(
                    f"{where} must be a pair [group id, group id], got {pair!r}"[:200],
                    field=where,
                    index=k,
                    value=repr(pair)[:80],
                )
            for v in pair:
                if v not in names:
                    if not names:
                        raise TaskError(f"{where} names group {v!r} but the task has no groups",
                                        field=where, index=k, value=v)  # fmt: skip
                    raise _unknown_id(where, k, v, names, "group")
            if pair[0] == pair[1]:
                raise TaskError(f"{where}: group {pair[0]!r} cannot come before itself",
                                field=where, index=k, value=list(pair))  # fmt: skip
            order.append((pair[0], pair[1]))
    return tuple(groups), tuple(order)


def _order_parts(task: Task) -> tuple[
    list[tuple[int, int]], list[str], list[tuple[int, ...]], list[int], list[tuple[int, int]]
]:  # fmt: skip
    """The constraints over point indices: ``before`` pairs with the field each came from, the
    contiguous groups (with their index in ``task.groups``) and their order pairs; a
    ``group_order`` pair with a non-contiguous group becomes ``before`` pairs."""
    ids = {p.id: k for k, p in enumerate(task.points)}
    before: list[tuple[int, int]] = []
    origin: list[str] = []
    for k, p in enumerate(task.points):
        for a in p.after:
            where = f"points[{k}].after"
            if a not in ids:
                raise _unknown_id(where, k, a, list(ids), "point")
            if a == p.id:
                raise TaskError(f"{where}: point {a!r} cannot come after itself", field=where,
                                index=k, value=a)  # fmt: skip
            before.append((ids[a], k))
            origin.append(where)
    contiguous = [g for g, grp in enumerate(task.groups) if grp.contiguous]
    local = {task.groups[g].id: c for c, g in enumerate(contiguous)}
    groups = [tuple(ids[pid] for pid in task.groups[g].points) for g in contiguous]
    members = {g.id: [ids[pid] for pid in g.points] for g in task.groups}
    order: list[tuple[int, int]] = []
    for k, (a, b) in enumerate(task.group_order):
        if a in local and b in local:
            order.append((local[a], local[b]))
            continue
        for i in members[a]:
            for j in members[b]:
                if i != j:
                    before.append((i, j))
                    origin.append(f"group_order[{k}]")
    return before, origin, groups, contiguous, order


def _order_model(task: Task, shift: int) -> OrderConstraints | None:
    """:meth:`Task.order_constraints`."""
    if not task.groups and not any(p.after for p in task.points):
        return None
    before, _, groups, _, order = _order_parts(task)
    cons = OrderConstraints(
        task.n_points + shift,
        before=tuple((i + shift, j + shift) for i, j in before),
        groups=tuple(tuple(x + shift for x in g) for g in groups),
        group_order=tuple(order),
    )
    return None if cons.is_empty else cons


def _id_list(ids: Sequence[str]) -> str:
    return ", ".join(repr(i) for i in ids[:20]) + (" ..." if len(ids) > 20 else "")


def _order_error(task: Task, exc: SequencingError) -> TaskError:
    """A :class:`SequencingError` of the task's constraints (over point indices) as a
    :class:`TaskError` naming the task's fields and ids."""
    before, origin, _, contiguous, _ = _order_parts(task)
    pid = [p.id for p in task.points]
    value = exc.value if isinstance(exc.value, list) else []
    if exc.field == "before":  # a cycle of points: a -> b -> ... -> a
        edges = {pair: origin[k] for k, pair in reversed(list(enumerate(before)))}
        steps = [edges.get((int(a), int(b)), "?") for a, b in itertools.pairwise(value)]
        ids = [pid[int(i)] for i in value]
        field = steps[0] if steps else "points"
        index = int(field[7 : field.index("]")]) if field.startswith("points[") else None
        return TaskError(
            f"the order constraints have a cycle: {' -> '.join(map(repr, ids))} (from "
            f"{', '.join(dict.fromkeys(steps))}); each point would come before itself"[:600],
            field=field,
            index=index,
            value=ids,
        )
    if exc.field == "group_order":  # a cycle of contiguous groups
        gids = [task.groups[contiguous[int(g)]].id for g in value]
        return TaskError(
            f"group_order has a cycle: groups {' -> '.join(map(repr, gids))}; each would come "
            "before itself"[:600],
            field="group_order",
            value=gids,
        )
    ids = [pid[int(i)] for i in value]  # a contradiction through a group's contiguity
    return TaskError(
        "the order constraints cannot all hold: a contiguous group is visited without leaving "
        "it, so what one of its points must precede or follow, the whole group must; the "
        f"points involved: {_id_list(ids)}"[:600],
        field="groups",
        value=ids,
    )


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
