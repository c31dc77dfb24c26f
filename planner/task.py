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
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.exceptions import PlannerError, TaskError
from planner.kinematics.ik import IKParams
from planner.kinematics.robot import Robot, load_builtin_robot, load_robot
from planner.kinematics.urdf import read_urdf_text
from planner.matrix.lazy import MatrixParams
from planner.sequencing.sequencer import GAParams
from planner.timing.transfer import TransferParams

__all__ = [
    "IK_POLICIES",
    "SPIN_MODES",
    "START_ID",
    "PlanOptions",
    "Task",
    "TaskPoint",
    "ToolOptions",
    "robot_from_spec",
]

logger = logging.getLogger(__name__)

START_ID = "start"
"""Node id of a start given as a joint configuration (no point may use it then)."""

MAX_ID_LENGTH = 128
_TASK_KEYS = {"robot", "points", "start", "return_to_start", "dwell_s", "options", "name"}
_ROBOT_KINDS = ("builtin", "urdf", "urdf_file", "id")
_ROBOT_KEYS = {*_ROBOT_KINDS, "name", "active_joints", "locked_joints", "tool_frame", "limits"}
_OPTION_KEYS = {"transfer", "sequencer", "ik", "output", "matrix", "tool"}
_ORIENT_KEYS = {"spin", "spin_deg", "spin_range_deg", "axis_tolerance_deg"}
_TOOL_KEYS = {"approach_axis", "orientation", *_ORIENT_KEYS}
_AXIS_NAMES = {"x": 0, "y": 1, "z": 2}
IK_POLICIES = ("auto", "gtsp", "fixed", "consistent", "nearest")
"""``options.ik.policy``: ``gtsp`` chooses every point's configuration (arm branch, spin)
together with the order; ``fixed`` one per point first (the consistent branch at the reference
spin); ``consistent`` / ``nearest`` / ``branch:<label>`` one per point by that rule; ``auto``
(default) is ``gtsp`` for a task with axis points and ``consistent`` otherwise."""
_OUTPUT_KEYS = {"trajectories", "trajectory_dt_s", "usage_samples", "dense_matrix"}


# --------------------------------------------------------------------------------------------
# The task document


SPIN_MODES = ("free", "fixed", "range")
"""How a point's spin about its axis is chosen: sampled over the turn, given, or bounded."""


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
class ToolOptions:
    """The tool's approach axis and the task-wide orientation defaults (``options.tool``).

    Attributes
    ----------
    approach_axis
        (3,) unit vector in the tool frame that must point along each point's ``axis``
        (given as ``"x"``, ``"y"``, ``"z"``, ``"-z"``... or a vector; default the z-axis).
    orientation
        ``"axis"`` (default): on a robot with more than 3 active joints every position point
        needs an ``axis``; ``"free"``: position-only points are planned on purpose with the
        orientation left free.
    spin, spin_deg, spin_range_deg, axis_tolerance_deg
        Defaults of the points' fields of these names.
    """

    approach_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    orientation: str = "axis"
    spin: str = "free"
    spin_deg: float | None = None
    spin_range_deg: tuple[float, float] | None = None
    axis_tolerance_deg: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """The ``options.tool`` object."""
        return {
            "approach_axis": list(self.approach_axis),
            "orientation": self.orientation,
            "spin": self.spin,
            "spin_deg": self.spin_deg,
            "spin_range_deg": None if self.spin_range_deg is None else list(self.spin_range_deg),
            "axis_tolerance_deg": self.axis_tolerance_deg,
        }


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Everything in a task's ``options``, with defaults.

    Attributes
    ----------
    transfer
        Settings of every transfer (``options.transfer``).
    sequencer
        Genetic-algorithm settings (``options.sequencer``; its ``exact_max_n`` is kept apart).
    exact_max_n
        Largest node count solved exactly by Held-Karp instead of the GA.
    ik
        IK settings (``options.ik``; its ``policy`` is kept apart).
    ik_policy
        How each point's configuration is chosen (:data:`IK_POLICIES`): ``"auto"``,
        ``"gtsp"`` (with the order), ``"fixed"``, ``"consistent"`` (one branch, nearest the
        start), ``"nearest"``, or ``"branch:<label>"``.
    trajectories
        Include every leg's sampled trajectory in the result (``options.output``).
    trajectory_dt_s
        Sampling step of those trajectories, s.
    usage_samples
        Samples per leg of the torque/velocity usage profile in the result.
    matrix
        How T_ij is computed: every pair, or only where the schedule needs it
        (``options.matrix``).
    dense_matrix
        Write ``matrix_s`` and ``line_matrix_s`` as dense (n, n) arrays even for a lazy matrix
        (``options.output``; default: a lazy plan lists its exact pairs only).
    tool
        The approach axis and the orientation defaults (``options.tool``).
    spin_step_deg
        Sampling step of a free (or bounded) spin about a point's axis, deg
        (``options.ik.spin_step_deg``).
    """

    transfer: TransferParams
    sequencer: GAParams
    exact_max_n: int
    ik: IKParams
    ik_policy: str = "consistent"
    trajectories: bool = False
    trajectory_dt_s: float = 0.004
    usage_samples: int = 60
    matrix: MatrixParams = field(default_factory=MatrixParams)
    dense_matrix: bool = False
    tool: ToolOptions = field(default_factory=ToolOptions)
    spin_step_deg: float = 30.0

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> PlanOptions:
        """Parse ``options``; unknown keys and bad values raise :class:`TaskError`."""
        data = _mapping(data or {}, "options")
        _no_unknown(data, _OPTION_KEYS, "options")
        transfer = _sub(data, "transfer", TransferParams.from_dict)
        seq = dict(_mapping(data.get("sequencer") or {}, "options.sequencer"))
        exact_max_n = seq.pop("exact_max_n", 12)
        if (
            not isinstance(exact_max_n, int)
            or isinstance(exact_max_n, bool)
            or not (0 <= exact_max_n <= 16)
        ):
            raise TaskError(
                f"options.sequencer.exact_max_n must be an integer in [0, 16], got {exact_max_n!r}",
                field="options.sequencer.exact_max_n",
                value=exact_max_n,
            )
        sequencer = _sub({"sequencer": seq}, "sequencer", GAParams.from_dict, "options.sequencer")
        ik_doc = dict(_mapping(data.get("ik") or {}, "options.ik"))
        policy = ik_doc.pop("policy", "auto")
        if not isinstance(policy, str) or not (
            policy in IK_POLICIES or policy.startswith("branch:")
        ):
            raise TaskError(
                "options.ik.policy must be one of "
                f"{', '.join(repr(p) for p in IK_POLICIES)} or 'branch:<label>', got {policy!r}",
                field="options.ik.policy",
                value=policy,
            )
        step = _number(ik_doc.pop("spin_step_deg", 30.0), "options.ik.spin_step_deg")
        if not 1.0 <= step <= 360.0:
            raise TaskError(
                f"options.ik.spin_step_deg must be in [1, 360] deg, got {step!r}",
                field="options.ik.spin_step_deg",
                value=step,
            )
        ik = _sub({"ik": ik_doc}, "ik", IKParams.from_dict, "options.ik")
        out = _mapping(data.get("output") or {}, "options.output")
        _no_unknown(out, _OUTPUT_KEYS, "options.output")
        traj = out.get("trajectories", False)
        if not isinstance(traj, bool):
            raise TaskError(
                f"options.output.trajectories must be true or false, got {traj!r}",
                field="options.output.trajectories",
                value=traj,
            )
        dt = _number(out.get("trajectory_dt_s", 0.004), "options.output.trajectory_dt_s")
        if not 1e-4 <= dt <= 1.0:
            raise TaskError(
                f"options.output.trajectory_dt_s must be in [0.0001, 1] s, got {dt!r}",
                field="options.output.trajectory_dt_s",
                value=dt,
            )
        usage = out.get("usage_samples", 60)
        if not isinstance(usage, int) or isinstance(usage, bool) or not 2 <= usage <= 2000:
            raise TaskError(
                f"options.output.usage_samples must be an integer in [2, 2000], got {usage!r}",
                field="options.output.usage_samples",
                value=usage,
            )
        dense = out.get("dense_matrix", False)
        if not isinstance(dense, bool):
            raise TaskError(
                f"options.output.dense_matrix must be true or false, got {dense!r}",
                field="options.output.dense_matrix",
                value=dense,
            )
        matrix = MatrixParams.from_dict(
            _mapping(data.get("matrix") or {}, "options.matrix"), prefix="options.matrix"
        )
        tool = _tool_options(_mapping(data.get("tool") or {}, "options.tool"))
        return cls(
            transfer, sequencer, exact_max_n, ik, policy, traj, dt, usage, matrix, dense, tool,
            step,
        )  # fmt: skip

    def as_dict(self) -> dict[str, Any]:
        """The ``options`` object, every default filled in."""
        return {
            "transfer": self.transfer.as_dict(),
            "sequencer": {**self.sequencer.as_dict(), "exact_max_n": self.exact_max_n},
            "ik": {
                **self.ik.as_dict(),
                "policy": self.ik_policy,
                "spin_step_deg": self.spin_step_deg,
            },
            "output": {
                "trajectories": self.trajectories,
                "trajectory_dt_s": self.trajectory_dt_s,
                "usage_samples": self.usage_samples,
                "dense_matrix": self.dense_matrix,
            },
            "matrix": self.matrix.as_dict(),
            "tool": self.tool.as_dict(),
        }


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
                pos = _vector(p["position"], f"{where}.position", k, length=3)
                axis = None
                if p.get("axis") is not None:
                    axis = _unit(p["axis"], f"{where}.axis", k)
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
                spin, spin_deg, spin_range, tol = _orientation(p, where, k)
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
                q = _vector(p["q"], f"{where}.q", k)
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
                start_q = _vector(start["q"], "start.q", None)
                _same_length(start_q, q_len, "start.q", None)
        closed = doc.get("return_to_start", False)
        if not isinstance(closed, bool):
            raise TaskError(
                f"return_to_start must be true or false, got {closed!r}",
                field="return_to_start",
                value=repr(closed),
            )
        dwell = _number(doc.get("dwell_s", 0.0), "dwell_s")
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
    extra = sorted(str(k) for k in x if k not in allowed)
    if extra:
        raise TaskError(
            f"{where}: unknown field(s) {', '.join(map(repr, extra))}; "
            f"allowed: {', '.join(sorted(allowed))}",
            field=f"{where}.{extra[0]}" if where != "task" else extra[0],
            value=extra[0],
        )


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise TaskError(f"{where} must be a finite number, got {x!r}", field=where, value=repr(x))
    return float(x)


def _vector(x: Any, where: str, index: int | None, length: int | None = None) -> tuple[float, ...]:
    if not isinstance(x, list | tuple) or not x or len(x) > 64:
        raise TaskError(
            f"{where} must be a list of numbers, got {x!r}"[:200],
            field=where,
            index=index,
            value=repr(x)[:80],
        )
    if length is not None and len(x) != length:
        raise TaskError(
            f"{where} must have {length} values, got {len(x)}",
            field=where,
            index=index,
            value=len(x),
        )
    out = []
    for k, v in enumerate(x):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise TaskError(
                f"{where}[{k}] must be a finite number, got {v!r}",
                field=f"{where}[{k}]",
                index=index,
                value=repr(v),
            )
        out.append(float(v))
    return tuple(out)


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


def _sub(
    data: Mapping[str, Any], key: str, parse: Callable[[Mapping[str, Any]], Any], where: str = ""
) -> Any:
    where = where or f"options.{key}"
    raw = _mapping(data.get(key) or {}, where)
    try:
        return parse(raw)
    except TaskError:
        raise
    except PlannerError as exc:
        fld = f"{where}.{exc.field}" if exc.field else where
        raise TaskError(f"{where}: {exc.message}", field=fld, value=exc.value) from exc


def _unit(x: Any, where: str, index: int | None) -> tuple[float, float, float]:
    """A 3-vector normalized; zero or non-finite raises :class:`TaskError` naming ``where``."""
    v = _vector(x, where, index, length=3)
    norm = math.sqrt(sum(c * c for c in v))
    if abs(norm - 1.0) <= 1e-15:  # already unit: kept as given (documents round-trip exactly)
        return (v[0], v[1], v[2])
    if not math.isfinite(norm) or norm < 1e-9:
        raise TaskError(
            f"{where} must be a non-zero direction, got {list(v)}",
            field=where,
            index=index,
            value=list(v),
        )
    return (v[0] / norm, v[1] / norm, v[2] / norm)


def _orientation(
    p: Mapping[str, Any], where: str, index: int | None
) -> tuple[str | None, float | None, tuple[float, float] | None, float | None]:
    """The spin mode, spin, spin range and axis tolerance of a point or of ``options.tool``
    (``None`` where not given); the mode is inferred from ``spin_deg`` / ``spin_range_deg``."""
    spin = p.get("spin")
    if spin is not None and spin not in SPIN_MODES:
        raise TaskError(
            f"{where}.spin must be one of {', '.join(map(repr, SPIN_MODES))}, got {spin!r}",
            field=f"{where}.spin",
            index=index,
            value=repr(spin),
        )
    spin_deg = None
    if p.get("spin_deg") is not None:
        spin_deg = _number(p["spin_deg"], f"{where}.spin_deg")
    spin_range = None
    if p.get("spin_range_deg") is not None:
        lo, hi = _vector(p["spin_range_deg"], f"{where}.spin_range_deg", index, length=2)
        if not lo <= hi or hi - lo > 360.0:
            raise TaskError(
                f"{where}.spin_range_deg must be [lo, hi] with lo <= hi <= lo + 360, got "
                f"{[lo, hi]}",
                field=f"{where}.spin_range_deg",
                index=index,
                value=[lo, hi],
            )
        spin_range = (lo, hi)
    if spin_deg is not None and spin_range is not None:
        raise TaskError(
            f"{where} gives both spin_deg and spin_range_deg; give one",
            field=f"{where}.spin_deg",
            index=index,
            value=spin_deg,
        )
    if spin is None:
        spin = "fixed" if spin_deg is not None else "range" if spin_range is not None else None
    need = {"fixed": (spin_deg, "spin_deg"), "range": (spin_range, "spin_range_deg")}
    if spin in need and need[spin][0] is None:
        raise TaskError(
            f"{where}.spin {spin!r} needs {where}.{need[spin][1]}",
            field=f"{where}.{need[spin][1]}",
            index=index,
            value=None,
        )
    if spin == "free" and (spin_deg is not None or spin_range is not None):
        raise TaskError(
            f"{where}.spin 'free' takes no spin_deg or spin_range_deg",
            field=f"{where}.spin",
            index=index,
            value=spin,
        )
    tol = None
    if p.get("axis_tolerance_deg") is not None:
        tol = _number(p["axis_tolerance_deg"], f"{where}.axis_tolerance_deg")
        if not 0.0 <= tol <= 90.0:
            raise TaskError(
                f"{where}.axis_tolerance_deg must be in [0, 90] deg, got {tol!r}",
                field=f"{where}.axis_tolerance_deg",
                index=index,
                value=tol,
            )
    return spin, spin_deg, spin_range, tol


def _tool_options(data: Mapping[str, Any]) -> ToolOptions:
    """Parse ``options.tool``."""
    where = "options.tool"
    _no_unknown(data, _TOOL_KEYS, where)
    raw = data.get("approach_axis", "z")
    if isinstance(raw, str):
        name = raw.strip().lower()
        sign = -1.0 if name.startswith("-") else 1.0
        key = name.lstrip("+-")
        if key not in _AXIS_NAMES:
            raise TaskError(
                f"{where}.approach_axis must be 'x', 'y', 'z' (optionally signed, '-z') or a "
                f"vector in the tool frame, got {raw!r}",
                field=f"{where}.approach_axis",
                value=raw,
            )
        vec = [0.0, 0.0, 0.0]
        vec[_AXIS_NAMES[key]] = sign
        axis = (vec[0], vec[1], vec[2])
    else:
        axis = _unit(raw, f"{where}.approach_axis", None)
    orientation = data.get("orientation", "axis")
    if orientation not in ("axis", "free"):
        raise TaskError(
            f"{where}.orientation must be 'axis' or 'free', got {orientation!r}",
            field=f"{where}.orientation",
            value=repr(orientation),
        )
    spin, spin_deg, spin_range, tol = _orientation(data, where, None)
    return ToolOptions(axis, orientation, spin or "free", spin_deg, spin_range, tol or 0.0)
