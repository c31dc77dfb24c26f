"""Robot models: pinocchio models built from a URDF, active/locked joints, limits and friction.

A :class:`Robot` is the planner's view of an arm: the *active* joints that the planner moves (in
pinocchio's depth-first order), their limits in SI units, their friction, a tool frame, and the
pinocchio model reduced to those joints (every other movable joint locked at a given value).

Joint coordinates are always one number per active joint: an angle in rad for revolute and
continuous joints, a displacement in m for prismatic joints. (Pinocchio stores a continuous joint as
(cos, sin); :meth:`Robot.to_pinocchio_q` converts.)

Reading and checking the URDF document itself (size, nesting, DTDs, the link/joint tree, the
``<limit>`` and ``<dynamics>`` values) is :mod:`planner.kinematics.urdf`; this module builds the
model from what it reads, with the load options (active and locked joints, limit overrides, tool
frame).
"""

from __future__ import annotations

import difflib
import functools
import hashlib
import json
import logging
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import RobotModelError, UrdfParseError
from planner.kinematics.urdf import MAX_URDF_BYTES as MAX_URDF_BYTES
from planner.kinematics.urdf import MAX_XML_DEPTH as MAX_XML_DEPTH
from planner.kinematics.urdf import (
    MOVABLE_JOINT_TYPES,
    JointInfo,
    check_urdf_tree,
    parse_urdf_xml,
    pinocchio_text,
    read_urdf_text,
)
from planner.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = [
    "BUILTIN_ROBOTS",
    "KernelModel",
    "Robot",
    "check_tool_frame",
    "full_model",
    "load_builtin_robot",
    "load_robot",
    "select_active_joints",
]

logger = logging.getLogger(__name__)

BUILTIN_ROBOTS: tuple[str, ...] = ("arm3", "ur5")
"""Names of the robots shipped with the planner (``planner/robots/<name>.urdf``)."""

_LIMIT_KEYS = ("effort", "velocity", "acceleration", "lower", "upper", "friction", "damping")
_MAX_LISTED = 60  # names an error lists at most (a URDF may have thousands of links)


def _alternatives(name: Any, names: Sequence[str], what: str) -> str:
    """``did you mean 'x'? <what>: a, b, c`` for an unknown ``name``: the closest of ``names``
    (difflib) first, then all of them (at most :data:`_MAX_LISTED`)."""
    close = difflib.get_close_matches(name, names, n=1) if isinstance(name, str) else []
    shown = ", ".join(names[:_MAX_LISTED]) or "none"
    if len(names) > _MAX_LISTED:
        shown += f", ... ({len(names) - _MAX_LISTED} more)"
    head = f"did you mean {close[0]!r}? " if close else ""
    return f"{head}{what}: {shown}"


@dataclass(frozen=True, slots=True)
class KernelModel:
    """Flat arrays describing the reduced kinematic tree, for the compiled dynamics kernel.

    All arrays are indexed by active joint ``j`` (0-based, parents before children).

    Attributes
    ----------
    parent
        (n,) int64: index of the parent joint, -1 for the root.
    kind
        (n,) int64: 0 revolute (incl. continuous), 1 prismatic.
    axis
        (n, 3): unit joint axis in the joint frame.
    rotation
        (n, 3, 3): rotation of the joint frame in the parent joint frame at q = 0.
    translation
        (n, 3) m: origin of the joint frame in the parent joint frame.
    mass
        (n,) kg: mass of the body carried by the joint (fixed children merged).
    com
        (n, 3) m: centre of mass in the joint frame.
    inertia
        (n, 3, 3) kg·m²: rotational inertia about the centre of mass, joint-frame axes.
    armature
        (n,) kg·m² (or kg): rotor inertia added on the joint's diagonal.
    gravity
        (3,) m/s²: gravity in the base frame.
    """

    parent: IntArray
    kind: IntArray
    axis: FloatArray
    rotation: FloatArray
    translation: FloatArray
    mass: FloatArray
    com: FloatArray
    inertia: FloatArray
    armature: FloatArray
    gravity: FloatArray


@dataclass(frozen=True, eq=False)
class Robot:
    """An arm reduced to its active joints, with limits in SI units.

    Build one with :func:`load_robot` or :func:`load_builtin_robot`; do not call the constructor.
    Arrays have shape (n_dof,) in the order of :attr:`joint_names`. Limits that are not set are
    ``-inf`` / ``+inf``. Velocity and effort limits are always finite and straddle zero.

    Attributes
    ----------
    name
        The URDF ``<robot name>``.
    joint_names, joint_types
        Active joints and their URDF types (``revolute``, ``continuous``, ``prismatic``).
    q_lower, q_upper
        Position limits, rad or m (``∓inf`` for continuous joints).
    v_lower, v_upper
        Velocity limits, rad/s or m/s.
    tau_lower, tau_upper
        Effort limits, N·m or N.
    a_lower, a_upper
        Optional acceleration limits, rad/s² or m/s² (``∓inf`` when not set).
    coulomb
        Coulomb (dry) friction, N·m or N, from ``<dynamics friction>``.
    viscous
        Viscous friction, N·m·s/rad or N·s/m, from ``<dynamics damping>``.
    tool_frame
        Name of the frame whose origin is the tool point (for IK, forward kinematics, the plan
        and the export). With a ``tool_offset`` it is a frame added to the model at load,
        ``<flange>+tcp``, fixed to the URDF frame :attr:`flange_frame`.
    locked_joints
        The other movable joints and the values they are locked at.
    flange_frame
        The URDF frame the tool centre point is given relative to (``tool_frame`` without an
        offset).
    tool_offset
        ``(xyz, rpy)`` of the tool centre point in :attr:`flange_frame` (m, rad, URDF
        conventions), or ``None``.
    """

    name: str
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    q_lower: FloatArray
    q_upper: FloatArray
    v_lower: FloatArray
    v_upper: FloatArray
    tau_lower: FloatArray
    tau_upper: FloatArray
    a_lower: FloatArray
    a_upper: FloatArray
    coulomb: FloatArray
    viscous: FloatArray
    tool_frame: str
    locked_joints: Mapping[str, float]
    model: pin.Model = field(repr=False)
    kernel: KernelModel = field(repr=False)
    _source: tuple[str, dict[str, Any]] = field(repr=False)
    flange_frame: str = ""
    tool_offset: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    @property
    def dof(self) -> int:
        """Number of active joints."""
        return len(self.joint_names)

    @property
    def has_friction(self) -> bool:
        """True when any active joint has Coulomb or viscous friction."""
        return bool(np.any(self.coulomb != 0.0) or np.any(self.viscous != 0.0))

    @property
    def has_acceleration_limits(self) -> bool:
        """True when any active joint has a finite acceleration limit."""
        return bool(np.any(np.isfinite(self.a_lower)) or np.any(np.isfinite(self.a_upper)))

    @property
    def is_time_reversible(self) -> bool:
        """True when a rest-to-rest trajectory played backwards is feasible with the same times.

        That holds without friction and with velocity, effort and acceleration limits symmetric
        about zero: then the j→i transfer is the i→j one reversed, and T_ij = T_ji.
        """
        symmetric = (
            np.array_equal(self.v_lower, -self.v_upper)
            and np.array_equal(self.tau_lower, -self.tau_upper)
            and np.array_equal(self.a_lower, -self.a_upper)
        )
        return bool(symmetric and not self.has_friction)

    @functools.cached_property
    def reach_m(self) -> float:
        """An upper bound of the tool point's distance from the base-frame origin, m.

        The sum, along the chain from the base to the tool frame, of every joint's offset from
        its parent, the tool frame's offset from its joint and the largest travel of each
        prismatic joint: no configuration puts the tool point farther out.
        """
        model = self.model
        frame = model.frames[frame_id(model, self.tool_frame)]
        total = float(np.linalg.norm(frame.placement.translation))
        j = int(frame.parentJoint)
        while j > 0:
            total += float(np.linalg.norm(model.jointPlacements[j].translation))
            if self.kernel.kind[j - 1] == 1:  # prismatic: its travel adds to the reach
                total += max(abs(float(self.q_lower[j - 1])), abs(float(self.q_upper[j - 1])))
            j = int(model.parents[j])
        return total

    @property
    def continuous(self) -> BoolArray:
        """(n_dof,) bool mask of continuous (unbounded revolute) joints."""
        return np.array([t == "continuous" for t in self.joint_types], dtype=bool)

    @property
    def urdf(self) -> str:
        """The URDF text this robot was built from."""
        return self._source[0]

    @property
    def options(self) -> dict[str, Any]:
        """The keyword options of :func:`load_robot` this robot was built with."""
        return dict(self._source[1])

    @property
    def fingerprint(self) -> str:
        """SHA-256 hex digest of the URDF text and the load options: equal for equal models.

        Two robots with the same fingerprint give the same transfers (it keys cached results).
        """
        blob = json.dumps([self._source[0], self._source[1]], sort_keys=True, default=repr)
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickle by source: workers rebuild the pinocchio model instead of shipping it, and
        # rebuild it only once per process (a worker unpickles the same robot for every pair).
        return (_load_cached, (self.fingerprint, self._source[0], self._source[1]))

    def to_pinocchio_q(self, q: FloatArray) -> FloatArray:
        """Convert joint coordinates to pinocchio's configuration vector.

        Parameters
        ----------
        q
            (n_dof,) or (m, n_dof) joint coordinates, rad or m.

        Returns
        -------
        (nq,) or (m, nq) configuration, with (cos, sin) for continuous joints.
        """
        q = np.asarray(q, dtype=float)
        mask = self.continuous
        if not mask.any():
            return q.copy()
        cols: list[FloatArray] = []
        for j in range(self.dof):
            if mask[j]:
                cols.extend((np.cos(q[..., j]), np.sin(q[..., j])))
            else:
                cols.append(q[..., j])
        return np.stack(cols, axis=-1)

    def check_configuration(self, q: FloatArray, *, field: str = "q") -> FloatArray:
        """Validate one joint configuration and return it as a float array.

        Raises
        ------
        RobotModelError
            Wrong length, a non-finite value, or a value outside the position limits; the message
            names the field, the joint index, the joint and the value.
        """
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.dof,):
            raise RobotModelError(
                f"{field}: expected {self.dof} joint values ({', '.join(self.joint_names)}), "
                f"got shape {arr.shape}",
                field=field,
                value=list(np.ravel(arr))[:20],
            )
        for j, v in enumerate(arr):
            name = self.joint_names[j]
            if not math.isfinite(v):
                raise RobotModelError(
                    f"{field}[{j}] ({name}) is not finite: {v!r}",
                    field=f"{field}[{j}]",
                    index=j,
                    joint=name,
                    value=float(v),
                )
            if v < self.q_lower[j] - 1e-9 or v > self.q_upper[j] + 1e-9:
                raise RobotModelError(
                    f"{field}[{j}] = {v:.6g} is outside the limits of joint {name!r} "
                    f"[{self.q_lower[j]:.6g}, {self.q_upper[j]:.6g}]",
                    field=f"{field}[{j}]",
                    index=j,
                    joint=name,
                    value=float(v),
                )
        return arr


# --------------------------------------------------------------------------------------------
# Loading


_ROBOT_CACHE: dict[str, Robot] = {}
_ROBOT_CACHE_SIZE = 8


def _load_cached(fingerprint: str, urdf: str, options: dict[str, Any]) -> Robot:
    """Unpickle target: the process's robot with this fingerprint, loaded on first use."""
    robot = _ROBOT_CACHE.get(fingerprint)
    if robot is None:
        robot = load_robot(urdf, **options)
        if len(_ROBOT_CACHE) >= _ROBOT_CACHE_SIZE:
            _ROBOT_CACHE.pop(next(iter(_ROBOT_CACHE)))
        _ROBOT_CACHE[fingerprint] = robot
    return robot


def load_builtin_robot(name: str = "arm3", **options: Any) -> Robot:
    """Load one of :data:`BUILTIN_ROBOTS` with the options of :func:`load_robot`."""
    if name not in BUILTIN_ROBOTS:
        raise RobotModelError(
            f"unknown built-in robot {name!r}; available: {', '.join(BUILTIN_ROBOTS)}",
            field="builtin",
            value=name,
        )
    text = resources.files("planner").joinpath(f"robots/{name}.urdf").read_text("utf-8")
    return load_robot(text, **options)


def load_robot(
    urdf: str | os.PathLike[str],
    *,
    active_joints: Sequence[str] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    tool_frame: str | None = None,
    limits: Mapping[str, Mapping[str, Any]] | None = None,
    tool_offset: Mapping[str, Any] | None = None,
) -> Robot:
    """Load a robot from URDF text or a URDF file.

    Parameters
    ----------
    urdf
        URDF XML text, or the path of a URDF file. Meshes are never loaded (planning needs none).
    active_joints
        Names of the joints to plan with, default every movable (revolute, continuous, prismatic)
        joint. They are kept in the model's depth-first order, whatever order is given.
    locked_joints
        Values (rad or m) at which the other movable joints are locked; unlisted ones are locked at
        0 (which must then lie within their limits).
    tool_frame
        Frame (link or joint name) whose origin is the tool point; default the last link.
    limits
        Per-joint overrides: ``{joint: {"effort": 300.0, "velocity": [-2.0, 3.0],
        "acceleration": 10.0, "lower": -1.0, "upper": 1.0, "friction": 2.0, "damping": 0.5}}``.
        A scalar effort/velocity/acceleration ``x`` means ``[-x, x]``.
    tool_offset
        ``{"xyz": [x, y, z], "rpy": [r, p, y]}`` (m, rad; each default zeros): the tool centre
        point relative to ``tool_frame``. A fixed frame ``<tool_frame>+tcp`` is added to the
        model there and becomes :attr:`Robot.tool_frame`, so that IK, forward kinematics and
        everything downstream use the offset TCP. The dynamics are unchanged (a frame has no
        inertia).

    Returns
    -------
    Robot

    Raises
    ------
    UrdfParseError
        Not XML, contains a DTD or entity declaration, or not a ``<robot>``.
    RobotModelError
        No movable joint, unknown joint names, missing/zero/NaN limits with no override, locked
        values outside the limits, non-physical inertia, a kinematic loop, joints that refer to
        missing links, an unsupported joint type among the active joints.
    """
    text = read_urdf_text(urdf)
    options: dict[str, Any] = {
        "active_joints": list(active_joints) if active_joints is not None else None,
        "locked_joints": dict(locked_joints) if locked_joints is not None else None,
        "tool_frame": tool_frame,
        "limits": {k: dict(v) for k, v in limits.items()} if limits is not None else None,
    }
    if tool_offset is not None:  # only when given: the fingerprints of other robots stay
        options["tool_offset"] = _read_tool_offset(tool_offset)
    root = parse_urdf_xml(text)
    info = check_urdf_tree(root)
    return _build(text, info, options, pinocchio_text(root, text))


def _pair(raw: Any, key: str, jname: str, *, positive_scalar: bool = True) -> tuple[float, float]:
    where = f"limits.{jname}.{key}"
    if isinstance(raw, int | float):
        val = float(raw)
        if not math.isfinite(val) or val <= 0.0:
            raise RobotModelError(
                f"{where}: must be a finite number > 0, got {raw!r}",
                field=where,
                joint=jname,
                value=raw,
            )
        return -val, val
    try:
        lo, hi = (float(x) for x in raw)
    except (TypeError, ValueError):
        raise RobotModelError(
            f"{where}: expected a number or [lower, upper], got {raw!r}",
            field=where,
            joint=jname,
            value=repr(raw),
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0.0 < hi):
        raise RobotModelError(
            f"{where}: [lower, upper] must be finite with lower < 0 < upper, got {[lo, hi]}",
            field=where,
            joint=jname,
            value=[lo, hi],
        )
    return lo, hi


def _build(text: str, info: dict[str, JointInfo], options: dict[str, Any], pin_text: str) -> Robot:
    """The :class:`Robot` of a checked URDF (``info``, ``pin_text``) and the load options."""
    full = full_model(pin_text)
    movable = _movable_joints(full, info)
    on_chain = None
    if options["active_joints"] is None:  # default: the joints that move the tool frame
        on_chain = _tool_chain(full, options["tool_frame"], movable)
    active = select_active_joints(options["active_joints"], movable, info, on_chain)
    overrides: dict[str, dict[str, Any]] = options["limits"] or {}
    _check_overrides(overrides, info)
    locked = _locked_joints(options["locked_joints"] or {}, movable, set(active), info, overrides)
    model = _reduced_model(full, locked)
    arrays, types = _joint_limits(active, info, overrides)
    # The default tool frame is chosen on the whole joint tree (a locked gripper joint's jaw
    # would otherwise become the end of the trunk).
    tool = check_tool_frame(model, options["tool_frame"] or _default_tool_frame(full))
    flange = tool
    offset = options.get("tool_offset")
    if offset is not None:
        tool = _add_tcp_frame(model, flange, offset)
    kernel = _kernel_model(model, active)
    for a in arrays.values():
        a.setflags(write=False)
    return Robot(
        name=model.name or "robot",
        joint_names=tuple(active),
        joint_types=tuple(types),
        q_lower=arrays["ql"],
        q_upper=arrays["qu"],
        v_lower=arrays["vl"],
        v_upper=arrays["vu"],
        tau_lower=arrays["tl"],
        tau_upper=arrays["tu"],
        a_lower=arrays["al"],
        a_upper=arrays["au"],
        coulomb=arrays["fc"],
        viscous=arrays["fv"],
        tool_frame=tool,
        locked_joints=locked,
        model=model,
        kernel=kernel,
        _source=(text, options),
        flange_frame=flange,
        tool_offset=None if offset is None else (tuple(offset["xyz"]), tuple(offset["rpy"])),
    )


def _read_tool_offset(raw: Any) -> dict[str, list[float]]:
    """``tool_offset`` as ``{"xyz": [3 floats], "rpy": [3 floats]}``; else RobotModelError."""
    if not isinstance(raw, Mapping):
        raise RobotModelError(
            f"tool_offset must be an object {{xyz, rpy}}, got {raw!r}"[:200],
            field="tool_offset",
            value=repr(raw)[:80],
        )
    extra = sorted(set(raw) - {"xyz", "rpy"})
    if extra:
        raise RobotModelError(
            f"tool_offset: unknown key {extra[0]!r}; allowed: xyz, rpy",
            field=f"tool_offset.{extra[0]}",
            value=extra[0],
        )
    out: dict[str, list[float]] = {}
    for key in ("xyz", "rpy"):
        v = raw.get(key, [0.0, 0.0, 0.0])
        ok = isinstance(v, list | tuple) and len(v) == 3
        vals = (
            [float(x) for x in v]
            if ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
            else []
        )
        if len(vals) != 3 or not all(math.isfinite(x) for x in vals):
            raise RobotModelError(
                f"tool_offset.{key} must be 3 finite numbers, got {v!r}"[:200],
                field=f"tool_offset.{key}",
                value=repr(v)[:80],
            )
        out[key] = vals
    return out


def _add_tcp_frame(model: pin.Model, flange: str, offset: Mapping[str, Any]) -> str:
    """Add the fixed frame ``<flange>+tcp`` at ``offset`` from ``flange``; its name."""
    import pinocchio as pin

    fid = frame_id(model, flange)
    parent = model.frames[fid]
    rot = pin.rpy.rpyToMatrix(*(float(v) for v in offset["rpy"]))  # Rz(yaw) Ry(pitch) Rx(roll)
    local = pin.SE3(np.ascontiguousarray(rot), np.asarray(offset["xyz"], dtype=float))
    name = f"{flange}+tcp"
    while model.existFrame(name):
        name += "+"
    model.addFrame(
        pin.Frame(name, int(parent.parentJoint), fid, parent.placement * local,
                  pin.FrameType.OP_FRAME)
    )  # fmt: skip
    return name


def full_model(pin_text: str) -> pin.Model:
    """Pinocchio's model of the whole URDF, every movable joint free.

    Parameters
    ----------
    pin_text
        The URDF text as pinocchio reads it (``urdf.pinocchio_text``).

    Raises
    ------
    UrdfParseError
        pinocchio cannot build the model.
    """
    import pinocchio as pin

    try:
        return pin.buildModelFromXML(pin_text)
    except (RuntimeError, ValueError) as exc:
        raise UrdfParseError(f"pinocchio could not build the URDF model: {exc}") from None


def _movable_joints(full: pin.Model, info: dict[str, JointInfo]) -> list[str]:
    """The movable joints of the full model in depth-first order; all must be plannable."""
    movable = [full.names[j] for j in range(1, full.njoints)]
    for name in movable:
        if name not in info or info[name].type not in MOVABLE_JOINT_TYPES:
            raise RobotModelError(
                f"joint {name!r}: unsupported joint type for planning "
                f"({info[name].type if name in info else 'unknown'})",
                joint=name,
            )
    if not movable:
        raise RobotModelError("the URDF has no movable joint", field="joints")
    return movable


def _tool_chain(full: pin.Model, tool: str | None, movable: list[str]) -> set[str]:
    """The movable joints on the chain from the root to the tool frame.

    Without a requested tool frame the tool is the default one (:func:`_default_tool_frame`):
    the end of the trunk, before the tree branches into fingers.
    """
    name = check_tool_frame(full, tool) if tool is not None else _default_tool_frame(full)
    joint = full.frames[frame_id(full, name)].parentJoint
    chain: set[str] = set()
    while joint > 0:
        chain.add(full.names[joint])
        joint = full.parents[joint]
    return chain & set(movable)


_GRIPPER_JOINT = re.compile(r"gripper|finger|jaw", re.IGNORECASE)
"""Names of end-effector joints (a gripper's jaws): where the trunk of the default tool frame
stops, so that they are locked rather than planned with."""
_TOOL_FRAME_NAMES = tuple(
    re.compile(p, re.IGNORECASE) for p in (r"tcp", r"tool", r"end_?effector", r"(^|_)ee($|_)")
)
"""Preferred names of the default tool frame, best first (the TCP, the tool flange, the end
effector), among the body frames of the trunk's last joint."""


def frame_id(model: pin.Model, name: str) -> int:
    """The index of the frame ``name`` in ``model``: its body frame where a fixed joint and a
    link share the name (common in URDFs, and ambiguous to ``getFrameId`` alone), else the first
    frame of that name."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        return int(model.getFrameId(name))  # pinocchio's answer for a missing name
    import pinocchio as pin

    body = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return int((body or ids)[0])


def _default_tool_frame(model: pin.Model) -> str:
    """The default tool frame: a body frame on the trunk's last joint.

    The trunk runs from the root down the joint tree while each joint has a single child joint
    that is not a gripper's (``gripper``, ``finger`` or ``jaw`` in its name); where it branches
    (a gripper's fingers), ends, or reaches a gripper joint, its last joint carries the tool.
    Among that joint's body frames the first whose name says TCP, tool, end effector or ee (in
    that order of preference; the last such frame) is the tool frame, else the last one. On a
    serial arm that is the last body frame, or its ``tool0``; on an arm with a gripper it is
    the hand's TCP or the wrist, not a finger or a jaw.
    """
    import pinocchio as pin

    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)
    joint = 0
    while len(children[joint]) == 1 and not _GRIPPER_JOINT.search(model.names[children[joint][0]]):
        joint = children[joint][0]
    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    on_joint = [
        f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == joint
    ]
    for pattern in _TOOL_FRAME_NAMES:
        named = [n for n in on_joint if pattern.search(n)]
        if named:
            return str(named[-1])
    return str(on_joint[-1] if on_joint else bodies[-1])


def select_active_joints(
    active_req: list[str] | None,
    movable: list[str],
    info: dict[str, JointInfo],
    on_chain: set[str] | None = None,
) -> list[str]:
    """The joints to plan with, in depth-first order: the requested ones, or by default every
    non-mimic one on the chain to the tool frame (``on_chain``; all of them when None).

    Parameters
    ----------
    active_req
        The requested joint names, or None for the default.
    movable
        The URDF's movable joints, in pinocchio's (depth-first) order.
    info
        The URDF's joints by name.
    on_chain
        The joints on the chain to the tool frame, or None for all.

    Raises
    ------
    RobotModelError
        An unknown, fixed, mimic or repeated requested joint, or an empty request (the message
        lists the movable joints).
    """
    if active_req is None:
        active_set = {
            n for n in movable if not info[n].mimic and (on_chain is None or n in on_chain)
        }
    else:
        for i, name in enumerate(active_req):
            if name not in info:
                raise RobotModelError(
                    f"active_joints[{i}]: unknown joint {name!r}; "
                    + _alternatives(name, movable, "movable joints"),
                    field=f"active_joints[{i}]",
                    index=i,
                    joint=name,
                    value=name,
                )
            if name not in movable:
                raise RobotModelError(
                    f"active_joints[{i}]: joint {name!r} is {info[name].type}, not movable",
                    field=f"active_joints[{i}]",
                    index=i,
                    joint=name,
                    value=name,
                )
        if len(set(active_req)) != len(active_req):
            raise RobotModelError("active_joints lists a joint twice", field="active_joints")
        if not active_req:
            raise RobotModelError("active_joints is empty", field="active_joints")
        active_set = set(active_req)
    active = [n for n in movable if n in active_set]
    for name in active:
        if info[name].mimic:
            raise RobotModelError(
                f"joint {name!r} is a mimic joint and cannot be active", joint=name
            )
    return active


def _check_overrides(overrides: dict[str, dict[str, Any]], info: dict[str, JointInfo]) -> None:
    """Every ``limits`` override names a known joint and known limit keys."""
    for jname, ov in overrides.items():
        if jname not in info:
            raise RobotModelError(
                f"limits: unknown joint {jname!r}; " + _alternatives(jname, list(info), "joints"),
                field=f"limits.{jname}",
                joint=jname,
            )
        if not isinstance(ov, Mapping):
            raise RobotModelError(
                f"limits.{jname}: expected a mapping of limit names", field=f"limits.{jname}"
            )
        for key in ov:
            if key not in _LIMIT_KEYS:
                raise RobotModelError(
                    f"limits.{jname}: unknown key {key!r} (expected {', '.join(_LIMIT_KEYS)})",
                    field=f"limits.{jname}.{key}",
                    joint=jname,
                )


def _position_limits(name: str, ji: JointInfo, ov: Mapping[str, Any]) -> tuple[float, float]:
    """Position limits of one joint from the URDF and its overrides; they must be an interval."""
    if ji.type == "continuous":
        lo, hi = -math.inf, math.inf
    else:
        lo = ji.lower if ji.lower is not None else 0.0
        hi = ji.upper if ji.upper is not None else 0.0
    if "lower" in ov:
        lo = float(ov["lower"])
    if "upper" in ov:
        hi = float(ov["upper"])
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise RobotModelError(
            f"joint {name!r}: position limits [{lo}, {hi}] are not an interval "
            "(set <limit lower upper> or override limits.<joint>.lower/upper)",
            field=f"limits.{name}",
            joint=name,
            value=[lo, hi],
        )
    return lo, hi


def _locked_joints(
    locked_req: Mapping[str, float],
    movable: list[str],
    active_set: set[str],
    info: dict[str, JointInfo],
    overrides: dict[str, dict[str, Any]],
) -> dict[str, float]:
    """The value of every movable joint that is not active, within its limits: the requested
    one, else the URDF neutral 0 (the limit nearest 0 when 0 is outside them)."""
    for name in locked_req:
        if name not in info or name not in movable:
            kind = "non-movable" if name in info else "unknown"
            raise RobotModelError(
                f"locked_joints: {kind} joint {name!r}; "
                + _alternatives(name, movable, "movable joints"),
                field=f"locked_joints.{name}",
                joint=name,
                value=name,
            )
        if name in active_set:
            raise RobotModelError(
                f"locked_joints: joint {name!r} is also active",
                field=f"locked_joints.{name}",
                joint=name,
            )
    locked: dict[str, float] = {}
    for name in movable:
        if name in active_set:
            continue
        lo, hi = _position_limits(name, info[name], overrides.get(name, {}))
        # Not requested: the URDF neutral (0), or the limit nearest it when 0 is outside.
        value = float(locked_req.get(name, min(max(0.0, lo), hi)))
        if not math.isfinite(value) or value < lo or value > hi:
            raise RobotModelError(
                f"locked_joints.{name} = {value!r} is outside the joint's limits [{lo}, {hi}]",
                field=f"locked_joints.{name}",
                joint=name,
                value=value,
            )
        locked[name] = value
    return locked


def _reduced_model(full: pin.Model, locked: dict[str, float]) -> pin.Model:
    """The full model with the locked joints fixed at their values (the full one if none)."""
    import pinocchio as pin

    if not locked:
        return full
    q_ref = pin.neutral(full)
    for name, value in locked.items():
        jid = full.getJointId(name)
        jm = full.joints[jid]
        if jm.nq == 2:
            q_ref[jm.idx_q : jm.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q_ref[jm.idx_q] = value
    return pin.buildReducedModel(full, [full.getJointId(n) for n in locked], q_ref)


def _joint_limits(
    active: list[str], info: dict[str, JointInfo], overrides: dict[str, dict[str, Any]]
) -> tuple[dict[str, FloatArray], list[str]]:
    """Limit and friction arrays of the active joints, from the URDF and the overrides, and their
    types.

    The arrays are keyed ``ql``/``qu`` (position), ``vl``/``vu`` (velocity), ``tl``/``tu``
    (effort), ``al``/``au`` (acceleration), ``fc`` (Coulomb) and ``fv`` (viscous friction).
    """
    n = len(active)
    arrays = {k: np.empty(n) for k in ("ql", "qu", "vl", "vu", "tl", "tu", "al", "au", "fc", "fv")}
    types: list[str] = []
    for j, name in enumerate(active):
        ji, ov = info[name], overrides.get(name, {})
        types.append(ji.type)
        arrays["ql"][j], arrays["qu"][j] = _position_limits(name, ji, ov)
        for key, urdf_val, lo_key, hi_key in (
            ("effort", ji.effort, "tl", "tu"),
            ("velocity", ji.velocity, "vl", "vu"),
        ):
            if key in ov:
                lo, hi = _pair(ov[key], key, name)
            else:
                if urdf_val is None or not math.isfinite(urdf_val) or urdf_val <= 0.0:
                    what = "missing" if urdf_val is None else f"{urdf_val!r}"
                    raise RobotModelError(
                        f"joint {name!r}: {key} limit is {what}; a positive <limit {key}=...> "
                        f"or an override limits.{name}.{key} is required",
                        field=f"limits.{name}.{key}",
                        joint=name,
                        value=urdf_val,
                    )
                lo, hi = -urdf_val, urdf_val
            arrays[lo_key][j], arrays[hi_key][j] = lo, hi
        if "acceleration" in ov:
            arrays["al"][j], arrays["au"][j] = _pair(ov["acceleration"], "acceleration", name)
        else:
            arrays["al"][j], arrays["au"][j] = -math.inf, math.inf
        for key, urdf_val, dst in (("friction", ji.friction, "fc"), ("damping", ji.damping, "fv")):
            val = float(ov.get(key, urdf_val))
            if not math.isfinite(val) or val < 0.0:
                raise RobotModelError(
                    f"joint {name!r}: {key} must be finite and >= 0, got {val!r}",
                    field=f"limits.{name}.{key}",
                    joint=name,
                    value=val,
                )
            arrays[dst][j] = val
        if arrays["fc"][j] >= min(-arrays["tl"][j], arrays["tu"][j]):
            raise RobotModelError(
                f"joint {name!r}: Coulomb friction {arrays['fc'][j]} is not below the effort "
                "limit: the joint cannot move",
                field=f"limits.{name}.friction",
                joint=name,
                value=float(arrays["fc"][j]),
            )
    return arrays, types


def check_tool_frame(model: pin.Model, tool: str | None) -> str:
    """The tool frame: the one requested (it must exist) or the default one.

    Parameters
    ----------
    model
        pinocchio's model of the whole URDF.
    tool
        The requested frame name, or None.

    Raises
    ------
    RobotModelError
        No frame of that name (the message lists the frames, the closest first).
    """

    if tool is None:
        return _default_tool_frame(model)
    if not isinstance(tool, str) or not model.existFrame(tool):
        frames = [f.name for f in model.frames if f.name != "universe"]
        raise RobotModelError(
            f"tool_frame: no frame named {tool!r}; " + _alternatives(tool, frames, "frames"),
            field="tool_frame",
            value=tool if isinstance(tool, str) else repr(tool),
        )
    return tool


def _kernel_model(model: pin.Model, active: list[str]) -> KernelModel:
    import pinocchio as pin

    n = model.njoints - 1
    if [model.names[j] for j in range(1, model.njoints)] != active:
        raise RobotModelError(
            "internal: reduced model joints do not match the active joints "
            f"{list(model.names)[1:]} != {active}"
        )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    parent = np.empty(n, dtype=np.int64)
    kind = np.empty(n, dtype=np.int64)
    axis = np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    trans = np.empty((n, 3))
    mass = np.empty(n)
    com = np.empty((n, 3))
    inertia = np.empty((n, 3, 3))
    armature = np.asarray(model.armature, dtype=float).copy()
    for j in range(1, model.njoints):
        k = j - 1
        jm = model.joints[j]
        if jm.nv != 1:
            raise RobotModelError(f"joint {active[k]!r}: only 1-DoF joints are supported")
        parent[k] = model.parents[j] - 1
        placement = model.jointPlacements[j]
        rot[k] = placement.rotation
        trans[k] = placement.translation
        s = np.asarray(data.joints[j].S).reshape(6)
        lin, ang = s[:3], s[3:]
        if np.linalg.norm(lin) < 1e-12 and np.linalg.norm(ang) > 0.5:
            kind[k], axis[k] = 0, ang / np.linalg.norm(ang)
        elif np.linalg.norm(ang) < 1e-12 and np.linalg.norm(lin) > 0.5:
            kind[k], axis[k] = 1, lin / np.linalg.norm(lin)
        else:
            raise RobotModelError(
                f"joint {active[k]!r}: unsupported motion subspace {s.tolist()}",
                joint=active[k],
            )
        inert = model.inertias[j]
        mass[k] = inert.mass
        com[k] = inert.lever
        inertia[k] = inert.inertia
    return KernelModel(
        parent=parent,
        kind=kind,
        axis=axis,
        rotation=rot,
        translation=trans,
        mass=mass,
        com=com,
        inertia=inertia,
        armature=armature,
        gravity=np.asarray(model.gravity.linear, dtype=float).copy(),
    )
