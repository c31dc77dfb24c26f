"""The URDF format as the planner reads it: text or file in, a checked joint table out.

Everything here concerns the URDF document itself, before any model is built: reading the text
(from a string or a file, with a size bound), parsing the XML defensively (no DTD or entity
declarations, bounded size and nesting, a ``<robot>`` root), checking the tree (named links and
joints, known joint types, existing parent/child links, no kinematic loop, finite origins and
axes, physical inertias, numeric ``<limit>`` and ``<dynamics>`` attributes) and extracting each
joint's limits and friction as :class:`JointInfo`. Every problem is a
:class:`~planner.exceptions.UrdfParseError` or :class:`~planner.exceptions.RobotModelError` naming
the element, the attribute and the value.

:func:`pinocchio_text` then gives pinocchio a copy in which unusable ``<limit>``/``<dynamics>``
values are neutralized (the planner reports them itself, with names). Building the robot model
from the result is :mod:`planner.kinematics.robot`'s job.
"""

from __future__ import annotations

import copy
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.exceptions import RobotModelError, UrdfParseError

__all__ = [
    "MAX_URDF_BYTES",
    "MAX_XML_DEPTH",
    "MOVABLE_JOINT_TYPES",
    "JointInfo",
    "check_urdf_tree",
    "parse_urdf_xml",
    "pinocchio_text",
    "read_urdf_text",
]

MAX_URDF_BYTES = 8 * 1024 * 1024
"""Hard upper bound of a URDF text the library parses (the service sets a lower one)."""

MAX_XML_DEPTH = 100
"""Deepest element nesting accepted (a URDF needs about six levels; deeper trees would overflow
recursive XML code, and pinocchio's own parser stops at 500 with a message naming nothing)."""

MOVABLE_JOINT_TYPES = ("revolute", "continuous", "prismatic")
"""URDF joint types the planner can move (one coordinate each)."""

_ALL_JOINT_TYPES = (*MOVABLE_JOINT_TYPES, "fixed", "floating", "planar")
_DTD_RE = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


def read_urdf_text(urdf: str | os.PathLike[str]) -> str:
    """The URDF text of ``urdf``: the string itself, or the file it names.

    A string counts as a path when it does not start with ``<``, is one line and shorter than
    4096 characters.

    Raises
    ------
    RobotModelError
        The path is not a file.
    UrdfParseError
        The file is larger than :data:`MAX_URDF_BYTES`, or ``urdf`` is neither text nor a path.
    """
    if isinstance(urdf, os.PathLike) or (
        isinstance(urdf, str)
        and not urdf.lstrip().startswith("<")
        and len(urdf) < 4096
        and "\n" not in urdf
    ):
        path = Path(urdf)
        try:
            is_file = path.is_file()
        except (OSError, ValueError):  # e.g. ENAMETOOLONG: not a usable path either
            is_file = False
        if not is_file:
            raise RobotModelError(f"URDF file not found: {str(path)!r}", field="urdf")
        if path.stat().st_size > MAX_URDF_BYTES:
            raise UrdfParseError(
                f"URDF file {str(path)!r} is larger than {MAX_URDF_BYTES} bytes", field="urdf"
            )
        return path.read_text("utf-8")
    if not isinstance(urdf, str):
        raise UrdfParseError(f"URDF must be text or a path, got {type(urdf).__name__}")
    return urdf


def parse_urdf_xml(text: str) -> ET.Element:
    """Parse URDF text into its ``<robot>`` element, refusing what could hurt the parser.

    Raises
    ------
    UrdfParseError
        Larger than :data:`MAX_URDF_BYTES`, a DTD or entity declaration, not well-formed XML, a
        root other than ``<robot>``, or elements nested deeper than :data:`MAX_XML_DEPTH`.
    """
    raw = text.encode("utf-8", errors="replace")
    if len(raw) > MAX_URDF_BYTES:
        raise UrdfParseError(
            f"URDF text is {len(raw)} bytes, more than {MAX_URDF_BYTES}", field="urdf"
        )
    if _DTD_RE.search(raw):
        raise UrdfParseError(
            "URDF must not contain a DTD or entity declarations (<!DOCTYPE>/<!ENTITY>)",
            field="urdf",
        )
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfParseError(f"URDF is not well-formed XML: {exc}", field="urdf") from None
    if root.tag != "robot":
        raise UrdfParseError(
            f"not a URDF: the root element is <{root.tag}>, expected <robot>",
            field="urdf",
            value=root.tag,
        )
    stack = [(root, 1)]
    while stack:
        el, depth = stack.pop()
        if depth > MAX_XML_DEPTH:
            raise UrdfParseError(
                f"URDF elements are nested more than {MAX_XML_DEPTH} levels deep (at <{el.tag}>)",
                field="urdf",
                value=depth,
            )
        stack.extend((child, depth + 1) for child in el)
    return root


@dataclass(slots=True)
class JointInfo:
    """One ``<joint>`` as read from the URDF: type, links, ``<limit>``, ``<dynamics>``, mimic.

    Limits not given in the URDF are ``None``; friction and damping default to 0.
    """

    name: str
    type: str
    parent: str
    child: str
    effort: float | None
    velocity: float | None
    lower: float | None
    upper: float | None
    friction: float
    damping: float
    mimic: bool


def _attr_float(el: ET.Element | None, attr: str, where: str) -> float | None:
    if el is None or attr not in el.attrib:
        return None
    raw = el.attrib[attr]
    try:
        return float(raw)
    except ValueError:
        raise RobotModelError(
            f"{where}: attribute {attr}={raw!r} is not a number", field=where, value=raw
        ) from None


def _vector(el: ET.Element | None, attr: str, where: str, n: int = 3) -> list[float] | None:
    if el is None or attr not in el.attrib:
        return None
    raw = el.attrib[attr].split()
    try:
        vals = [float(x) for x in raw]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise RobotModelError(
            f"{where}: attribute {attr}={el.attrib[attr]!r} must be {n} finite numbers",
            field=where,
            value=el.attrib[attr],
        )
    return vals


def _check_inertial(link: ET.Element, lname: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"link {lname!r} inertial"
    mass = _attr_float(inertial.find("mass"), "value", f"{where} mass")
    if mass is None or not math.isfinite(mass) or mass < 0.0:
        raise RobotModelError(
            f"link {lname!r}: non-physical mass {mass!r} (must be finite and >= 0 kg)",
            field=f"links.{lname}.mass",
            value=mass,
        )
    _vector(inertial.find("origin"), "xyz", f"{where} origin")
    _vector(inertial.find("origin"), "rpy", f"{where} origin")
    iel = inertial.find("inertia")
    comps = {}
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        v = _attr_float(iel, key, f"{where} inertia")
        comps[key] = 0.0 if v is None else v
    if not all(math.isfinite(v) for v in comps.values()):
        raise RobotModelError(
            f"link {lname!r}: inertia has a non-finite entry {comps}",
            field=f"links.{lname}.inertia",
            value=str(comps),
        )
    mat = np.array(
        [
            [comps["ixx"], comps["ixy"], comps["ixz"]],
            [comps["ixy"], comps["iyy"], comps["iyz"]],
            [comps["ixz"], comps["iyz"], comps["izz"]],
        ]
    )
    eig = np.linalg.eigvalsh(mat)
    scale = max(1e-12, float(np.max(np.abs(eig))))
    tol = 1e-9 * scale
    if eig[0] < -tol or (mass > 0 and eig[0] < 0):
        raise RobotModelError(
            f"link {lname!r}: inertia is not positive semi-definite "
            f"(principal moments {np.round(eig, 9).tolist()} kg·m²)",
            field=f"links.{lname}.inertia",
            value=eig.tolist(),
        )
    e1, e2, e3 = eig
    if e1 + e2 < e3 - tol:
        raise RobotModelError(
            f"link {lname!r}: inertia violates the triangle inequality "
            f"(principal moments {np.round(eig, 9).tolist()} kg·m²: no rigid body has them)",
            field=f"links.{lname}.inertia",
            value=eig.tolist(),
        )
    if mass == 0.0 and eig[2] > tol:
        raise RobotModelError(
            f"link {lname!r}: zero mass with non-zero inertia", field=f"links.{lname}.mass"
        )


def check_urdf_tree(root: ET.Element) -> dict[str, JointInfo]:
    """Check the links and joints of a parsed URDF and read every joint, by name.

    Raises
    ------
    RobotModelError
        No ``<link>``; unnamed or duplicate links or joints; an unknown joint type; a joint
        naming a missing link; a link with two parents or any other kinematic loop; more than
        one root link; a non-numeric or non-finite origin or axis; a zero axis; a non-numeric
        ``<limit>`` or ``<dynamics>`` attribute; a non-physical mass or inertia.
    """
    links: dict[str, ET.Element] = {}
    for link in root.findall("link"):
        lname = link.attrib.get("name")
        if not lname:
            raise RobotModelError("a <link> has no name", field="links")
        if lname in links:
            raise RobotModelError(f"duplicate link name {lname!r}", field="links", value=lname)
        links[lname] = link
        _check_inertial(link, lname)
    if not links:
        raise RobotModelError("URDF has no <link>", field="links")
    joints: dict[str, JointInfo] = {}
    child_of: dict[str, str] = {}
    for jel in root.findall("joint"):
        jname = jel.attrib.get("name")
        if not jname:
            raise RobotModelError("a <joint> has no name", field="joints")
        if jname in joints:
            raise RobotModelError(f"duplicate joint name {jname!r}", joint=jname, value=jname)
        jtype = jel.attrib.get("type", "")
        if jtype not in _ALL_JOINT_TYPES:
            raise RobotModelError(
                f"joint {jname!r}: unknown type {jtype!r} (expected one of "
                f"{', '.join(_ALL_JOINT_TYPES)})",
                joint=jname,
                value=jtype,
            )
        pel, cel = jel.find("parent"), jel.find("child")
        parent = pel.attrib.get("link", "") if pel is not None else ""
        child = cel.attrib.get("link", "") if cel is not None else ""
        for role, lk in (("parent", parent), ("child", child)):
            if lk not in links:
                raise RobotModelError(
                    f"joint {jname!r}: {role} link {lk!r} does not exist",
                    joint=jname,
                    field=f"joints.{jname}.{role}",
                    value=lk,
                )
        if child in child_of:
            raise RobotModelError(
                f"kinematic loop: link {child!r} is the child of both joint "
                f"{child_of[child]!r} and joint {jname!r} (URDF describes trees only)",
                joint=jname,
                value=child,
            )
        child_of[child] = jname
        _vector(jel.find("origin"), "xyz", f"joint {jname!r} origin")
        _vector(jel.find("origin"), "rpy", f"joint {jname!r} origin")
        axis = _vector(jel.find("axis"), "xyz", f"joint {jname!r} axis")
        if axis is not None and jtype in MOVABLE_JOINT_TYPES and math.hypot(*axis) < 1e-9:
            raise RobotModelError(f"joint {jname!r}: zero axis", joint=jname, value=axis)
        lim = jel.find("limit")
        dyn = jel.find("dynamics")
        where = f"joint {jname!r}"
        info = JointInfo(
            name=jname,
            type=jtype,
            parent=parent,
            child=child,
            effort=_attr_float(lim, "effort", f"{where} limit"),
            velocity=_attr_float(lim, "velocity", f"{where} limit"),
            lower=_attr_float(lim, "lower", f"{where} limit"),
            upper=_attr_float(lim, "upper", f"{where} limit"),
            friction=_attr_float(dyn, "friction", f"{where} dynamics") or 0.0,
            damping=_attr_float(dyn, "damping", f"{where} dynamics") or 0.0,
            mimic=jel.find("mimic") is not None,
        )
        joints[jname] = info
    roots = [lk for lk in links if lk not in child_of]
    if len(roots) != 1:
        # With unique parents, a tree has exactly one root; zero roots means a cycle.
        if not roots:
            raise RobotModelError("kinematic loop: every link has a parent joint", field="joints")
        raise RobotModelError(
            f"URDF links do not form one tree: {len(roots)} root links {roots[:10]}",
            field="links",
            value=roots[:10],
        )
    # One root and unique parents still allow a cycle apart from the root: its links all have
    # a parent. Every link must be reached from the root.
    children: dict[str, list[str]] = {}
    for info in joints.values():
        children.setdefault(info.parent, []).append(info.child)
    reached, frontier = {roots[0]}, [roots[0]]
    while frontier:
        for child in children.get(frontier.pop(), ()):
            if child not in reached:
                reached.add(child)
                frontier.append(child)
    if len(reached) != len(links):
        lk, path = next(lk for lk in links if lk not in reached), []
        while lk not in path:  # up the parents: an unreached link hangs from a cycle
            path.append(lk)
            lk = joints[child_of[lk]].parent
        cycle = path[path.index(lk) :][::-1]
        raise RobotModelError(
            f"kinematic loop: the joints {[child_of[c] for c in cycle]} connect the links "
            f"{cycle} in a cycle, apart from the root link {roots[0]!r} (URDF describes trees "
            "only)",
            joint=child_of[cycle[0]],
            field="joints",
            value=cycle,
        )
    return joints


def pinocchio_text(root: ET.Element, text: str) -> str:
    """The URDF text for pinocchio, with unusable limit/dynamics values neutralized.

    urdfdom rejects a movable joint whose ``<limit>`` lacks effort or velocity, or holds a NaN,
    infinite or negative value (and a revolute/prismatic joint without ``<limit>``) with a message
    that names nothing. The planner takes limits and friction from its own parse (and the
    overrides) and reports such values itself, so pinocchio gets harmless placeholders instead.
    """

    def usable(raw: str | None, *, nonneg: bool) -> bool:
        try:
            val = float(raw) if raw is not None else math.nan
        except ValueError:
            return False
        return math.isfinite(val) and (val >= 0.0 or not nonneg)

    root = copy.deepcopy(root)
    changed = False
    for jel in root.findall("joint"):
        jtype = jel.attrib.get("type")
        if jtype not in MOVABLE_JOINT_TYPES:
            continue
        lim = jel.find("limit")
        if lim is None:
            if jtype == "continuous":
                continue
            lim = ET.SubElement(jel, "limit")
            changed = True
        for key in ("effort", "velocity"):
            if not usable(lim.attrib.get(key), nonneg=True):
                lim.set(key, "0")
                changed = True
        for key in ("lower", "upper"):
            if key in lim.attrib and not usable(lim.attrib[key], nonneg=False):
                del lim.attrib[key]
                changed = True
        dyn = jel.find("dynamics")
        for key in ("friction", "damping"):
            if dyn is not None and key in dyn.attrib and not usable(dyn.attrib[key], nonneg=True):
                dyn.set(key, "0")
                changed = True
    return ET.tostring(root, encoding="unicode") if changed else text
