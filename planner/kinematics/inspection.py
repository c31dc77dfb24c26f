"""What a URDF holds, for the engineer writing a task: its joints, frames, tool chain and mass.

:func:`inspect_robot` reads a URDF with the checks of :func:`planner.load_robot` (the document,
the link/joint tree, pinocchio's model) but reports what it finds instead of building a robot to
plan with. So a URDF that still needs limit overrides to load (a missing effort limit, say) can
be inspected as it is, to see what to override. The tool frame and the active joints are checked
as :func:`~planner.load_robot` checks them, with the same errors (which list the alternatives).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

from planner.kinematics.robot import check_tool_frame, full_model, select_active_joints
from planner.kinematics.urdf import (
    MOVABLE_JOINT_TYPES,
    JointInfo,
    check_urdf_tree,
    parse_urdf_xml,
    pinocchio_text,
    read_urdf_text,
)

__all__ = ["JointInspection", "RobotInspection", "inspect_robot"]


def _json_number(x: float | None) -> float | str | None:
    """A number for JSON: non-finite ones by name (``"nan"``, ``"inf"``), as planner errors do."""
    if x is None or math.isfinite(x):
        return x
    return str(x)


@dataclass(frozen=True, slots=True)
class JointInspection:
    """One ``<joint>`` of the URDF.

    Attributes
    ----------
    name, type
        The joint's name and URDF type (``revolute``, ``continuous``, ``prismatic``, ``fixed``,
        ...).
    parent, child
        Its parent and child links.
    lower, upper
        Position limits as the URDF gives them, rad or m (``None`` where it gives none).
    effort, velocity
        Effort (N·m or N) and velocity (rad/s or m/s) limits as the URDF gives them.
    mimic
        The joint mimics another one (it is never active by default).
    movable
        Revolute, continuous or prismatic: a joint the planner can move.
    active
        In the active set (the one given, or the default).
    on_tool_chain
        On the chain of joints from the root link to the tool frame: only these move the tool.
    """

    name: str
    type: str
    parent: str
    child: str
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    mimic: bool
    movable: bool
    active: bool
    on_tool_chain: bool

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite limits by name)."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        for key in ("lower", "upper", "effort", "velocity"):
            out[key] = _json_number(out[key])
        return out


@dataclass(frozen=True, slots=True)
class RobotInspection:
    """A URDF as :func:`inspect_robot` reports it.

    Attributes
    ----------
    name
        The URDF ``<robot name>``.
    root_link
        The link at the root of the tree (the base frame of task positions).
    joints
        Every joint, depth first from the root link (children in document order).
    frames
        Every frame name a ``tool_frame`` may be: the links and the joints, in pinocchio's order.
    tool_frame
        The tool frame given, or the default (as :func:`~planner.load_robot` chooses it: the
        last body frame on the trunk's last joint).
    tool_chain
        The joints from the root link to the tool frame, in order.
    default_active_joints
        The active joints when ``active_joints`` is not given: the movable joints on the chain
        to the tool frame that are not mimic joints, in pinocchio's depth-first order.
    active_joints
        The active set inspected: the one given (checked and put in that order), or the default.
    total_mass_kg
        The sum of every link's ``<inertial><mass>``, kg.
    """

    name: str
    root_link: str
    joints: tuple[JointInspection, ...]
    frames: tuple[str, ...]
    tool_frame: str
    tool_chain: tuple[str, ...]
    default_active_joints: tuple[str, ...]
    active_joints: tuple[str, ...]
    total_mass_kg: float

    @property
    def active_off_chain(self) -> tuple[str, ...]:
        """Active joints that are not on the tool chain: they move no task point."""
        chain = set(self.tool_chain)
        return tuple(n for n in self.active_joints if n not in chain)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: one object with every attribute (the joints as objects)."""
        return {
            "name": self.name,
            "root_link": self.root_link,
            "joints": [j.as_dict() for j in self.joints],
            "frames": list(self.frames),
            "tool_frame": self.tool_frame,
            "tool_chain": list(self.tool_chain),
            "default_active_joints": list(self.default_active_joints),
            "active_joints": list(self.active_joints),
            "active_off_chain": list(self.active_off_chain),
            "total_mass_kg": self.total_mass_kg,
        }


def _tree_order(info: dict[str, JointInfo], root_link: str) -> list[str]:
    """Joint names depth first from the root link, children in document order."""
    below: dict[str, list[str]] = {}
    for ji in info.values():
        below.setdefault(ji.parent, []).append(ji.name)
    order: list[str] = []
    stack = list(reversed(below.get(root_link, [])))
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(reversed(below.get(info[name].child, [])))
    return order


def _chain(info: dict[str, JointInfo], links: Sequence[str], frame: str) -> list[str]:
    """The joints from the root link to ``frame``: a link, or a joint (which ends the chain)."""
    parent_joint = {ji.child: ji.name for ji in info.values()}
    chain: list[str] = []
    link = frame
    if frame not in links and frame in info:
        chain.append(frame)
        link = info[frame].parent
    while link in parent_joint:
        name = parent_joint[link]
        chain.append(name)
        link = info[name].parent
    return chain[::-1]


def inspect_robot(
    urdf: str | os.PathLike[str],
    *,
    tool_frame: str | None = None,
    active_joints: Sequence[str] | None = None,
) -> RobotInspection:
    """Inspect a URDF: joints and their limits, frames, the tool chain, active set and mass.

    Parameters
    ----------
    urdf
        URDF XML text, or the path of a URDF file (as :func:`planner.load_robot` takes it).
    tool_frame
        The tool frame whose chain to report (default: the one :func:`~planner.load_robot`
        would choose: the last body frame on the trunk's last joint, the hand of an arm with a
        gripper rather than a finger).
    active_joints
        An active set to check and report (default: the default one).

    Raises
    ------
    UrdfParseError, RobotModelError
        The URDF does not parse or its tree is malformed; an unknown tool frame (the message
        lists the frames, the closest first); an unknown, fixed, mimic or repeated active joint
        (the message lists the movable joints).
    """
    text = read_urdf_text(urdf)
    root = parse_urdf_xml(text)
    info = check_urdf_tree(root)
    full = full_model(pinocchio_text(root, text))
    tool = check_tool_frame(full, tool_frame)
    movable = [
        n
        for n in (str(full.names[j]) for j in range(1, full.njoints))
        if n in info and info[n].type in MOVABLE_JOINT_TYPES
    ]
    links = [el.attrib["name"] for el in root.findall("link")]
    children = {ji.child for ji in info.values()}
    root_link = next(lk for lk in links if lk not in children)
    chain = _chain(info, links, tool)
    on_chain = set(chain)
    # As load_robot: the movable joints on the chain to the tool frame, mimic joints excepted.
    default_active = [n for n in movable if not info[n].mimic and n in on_chain]
    active = (
        default_active
        if active_joints is None
        else select_active_joints(list(active_joints), movable, info)
    )
    is_active = set(active)
    joints = tuple(
        JointInspection(
            name=ji.name,
            type=ji.type,
            parent=ji.parent,
            child=ji.child,
            lower=ji.lower,
            upper=ji.upper,
            effort=ji.effort,
            velocity=ji.velocity,
            mimic=ji.mimic,
            movable=ji.type in MOVABLE_JOINT_TYPES,
            active=ji.name in is_active,
            on_tool_chain=ji.name in on_chain,
        )
        for ji in (info[n] for n in _tree_order(info, root_link))
    )
    mass = 0.0
    for link in root.findall("link"):
        el = link.find("inertial/mass")
        if el is not None:
            mass += float(el.attrib.get("value", 0.0))
    return RobotInspection(
        name=root.attrib.get("name") or "robot",
        root_link=root_link,
        joints=joints,
        frames=tuple(str(f.name) for f in full.frames if f.name != "universe"),
        tool_frame=tool,
        tool_chain=tuple(chain),
        default_active_joints=tuple(default_active),
        active_joints=tuple(active),
        total_mass_kg=mass,
    )
