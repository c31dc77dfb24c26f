"""The robot's collision geometry: its URDF ``<collision>`` elements, the tool, the self pairs.

:func:`robot_geometry` builds, for a :class:`~planner.kinematics.robot.Robot`, a pinocchio
``GeometryModel`` on the robot's *reduced* model (locked joints' links ride on the joint they are
fixed to):

* every link's ``<collision>`` elements: ``box``, ``cylinder``, ``sphere``, ``capsule`` and
  ``mesh`` (STL or OBJ, read by :mod:`planner.cell.meshes`, ``scale`` honoured; by default its
  convex hull, see ``link_meshes``);
  ``package://pkg/rest`` resolves as ``<dir>/pkg/rest`` (or ``<dir>/rest`` when ``<dir>`` is
  named ``pkg``) for each of ``package_dirs``, ``file://`` and absolute paths as given, a
  relative path against ``urdf_dir`` and then ``package_dirs``. A path that escapes its package
  folder (``..``) is refused;
* the tool's shapes (``tool_geometry``), fixed to the tool centre point: the robot's tool frame
  with an optional ``tool_offset`` (``xyz``, ``rpy``). They form one body named ``"tool"``.

Links with a ``<visual>`` or ``<inertial>`` but no ``<collision>`` are listed in
:attr:`RobotGeometry.unchecked_links` (pure frames such as ``world`` or ``tool0`` are not).

Self-collision pairs are all pairs of geometries of different bodies minus, with the reason kept
in :attr:`RobotGeometry.excluded_pairs`: bodies on the same joint of the reduced model (rigidly
attached through fixed or locked joints: ``"rigid"``), bodies on a joint and its parent joint
(``"adjacent"``), bodies that do not move (both on the base: ``"static"``), pairs an SRDF's
``<disable_collisions>`` names (``"srdf"``), and pairs in contact (distance ≤ 0) at the reference
configuration (``"reference"``).

It also bounds how far each geometry can move: :attr:`RobotGeometry.lever` (see there), which
:mod:`planner.cell.clearance` uses for its continuous guarantee.

May raise :class:`~planner.exceptions.RobotModelError` (a bad ``<collision>``, a missing or bad
mesh, naming the link and the file).
"""

from __future__ import annotations

import dataclasses
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.cell.meshes import MAX_MESH_BYTES, MAX_TRIANGLES, read_mesh
from planner.cell.shapes import (
    Box,
    Capsule,
    CellObject,
    Cylinder,
    MeshShape,
    Shape,
    Sphere,
    pose_matrix,
)
from planner.exceptions import RobotModelError, TaskError
from planner.kinematics.robot import Robot, frame_id
from planner.kinematics.urdf import parse_urdf_xml
from planner.types import FloatArray

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = [
    "TOOL_BODY",
    "RobotGeometry",
    "parse_srdf_disabled",
    "robot_geometry",
    "shape_radius_about",
]

TOOL_BODY = "tool"
"""The body name of the tool's shapes."""


@dataclass(frozen=True, eq=False)
class RobotGeometry:
    """The robot's collision geometry on its reduced model. Build with :func:`robot_geometry`.

    Attributes
    ----------
    robot
        The robot.
    model
        pinocchio's ``GeometryModel``: one ``GeometryObject`` per collision element (named
        ``<link>/<k>``) and per tool shape (``tool/<name>``), attached to the reduced model's
        joints; its collision pairs are :attr:`self_pairs`.
    bodies
        The body of each geometry: its link's name, or :data:`TOOL_BODY`.
    self_pairs
        (i, j) geometry indices, i < j, of the self-collision pairs checked.
    excluded_pairs
        {(body_a, body_b): reason} of the body pairs not checked (see the module docstring).
    unchecked_links
        Links with a visual or inertial but no collision geometry.
    lever
        (n_geoms, n_dof) m per rad (or m per m): no point of geometry g moves farther than
        ``sum_j lever[g, j] * |Δq_j|`` when the joints move by Δq along a straight joint line.
        For a revolute joint j on g's chain it is the sum of the joint offsets from j down to
        g's joint, plus the travel of the prismatic joints between, plus g's radius about its
        joint's origin (it bounds the distance of any point of g from j's axis); 1 for a
        prismatic joint on the chain; 0 off the chain.
    reference_q
        The configuration at which touching pairs were excluded.
    exact
        Per geometry, the link mesh itself (coal's BVH of its triangles) where the model holds
        its convex hull, else ``None``: the self pairs' hull distances are refined on it where
        they decide (:class:`~planner.cell.clearance.CollisionWorld`), since the hulls of
        links that wrap around a joint overlap where the links do not.
    """

    robot: Robot
    model: pin.GeometryModel = field(repr=False)
    bodies: tuple[str, ...]
    self_pairs: tuple[tuple[int, int], ...]
    excluded_pairs: Mapping[tuple[str, str], str]
    unchecked_links: tuple[str, ...]
    lever: FloatArray = field(repr=False)
    reference_q: FloatArray = field(repr=False)
    exact: tuple[Any, ...] = field(default=(), repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        """Geometry names, in model order."""
        return tuple(g.name for g in self.model.geometryObjects)

    @property
    def has_robot_geometry(self) -> bool:
        """True when at least one link has collision geometry (the tool aside)."""
        return any(b != TOOL_BODY for b in self.bodies)


def robot_geometry(
    robot: Robot,
    *,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    urdf_dir: str | os.PathLike[str] | None = None,
    tool_geometry: Sequence[CellObject] = (),
    tool_offset: tuple[Sequence[float], Sequence[float]] | None = None,
    srdf: str | None = None,
    reference_q: Sequence[float] | None = None,
    link_meshes: str = "hull",
    max_mesh_bytes: int = MAX_MESH_BYTES,
    max_triangles: int = MAX_TRIANGLES,
) -> RobotGeometry:
    """The collision geometry of ``robot`` (see the module docstring).

    Parameters
    ----------
    robot
        The robot (its URDF text is re-read for the ``<collision>`` elements).
    package_dirs
        Folders that ``package://`` (and relative) mesh paths resolve against.
    urdf_dir
        The URDF file's folder, for relative mesh paths (tried first).
    tool_geometry
        Shapes posed in the tool centre point's frame
        (:func:`~planner.cell.shapes.tool_geometry_from_dict`).
    tool_offset
        (xyz, rpy) of the tool centre point in the robot's tool frame; default identity.
    srdf
        SRDF text whose ``<disable_collisions link1 link2>`` pairs are not checked.
    reference_q
        Configuration at which touching pairs are excluded, default 0 clipped to the limits.
    link_meshes
        ``"hull"`` (default): a link's collision mesh is replaced by its convex hull, a solid
        that contains it (distances never larger than the mesh's: conservative), about 50x
        faster to query (GJK on ~200 hull points instead of a BVH of ~1000 triangles: about
        8 µs per pair instead of 0.2-1 ms on the UR5); ``"mesh"``: the triangles themselves
        (exact, a surface).
    """
    if link_meshes not in ("hull", "mesh"):
        raise RobotModelError(
            f"link_meshes must be 'hull' or 'mesh', got {link_meshes!r}",
            field="link_meshes",
            value=link_meshes,
        )
    import pinocchio as pin

    model = robot.model
    root = parse_urdf_xml(robot.urdf)
    dirs = [Path(d) for d in package_dirs]
    geom = pin.GeometryModel()
    bodies: list[str] = []
    exact: list[Any] = []  # the link mesh where the model holds its hull
    unchecked: list[str] = []
    for link in root.findall("link"):
        lname = link.attrib.get("name", "")
        collisions = link.findall("collision")
        if not collisions:
            if link.find("visual") is not None or link.find("inertial") is not None:
                unchecked.append(lname)
            continue
        fid = frame_id(model, lname)
        if fid >= len(model.frames):
            raise RobotModelError(f"link {lname!r} is not a frame of the model", field="links")
        frame = model.frames[fid]
        for k, col in enumerate(collisions):
            where = f"link {lname!r} <collision> {k}"
            shape = _urdf_shape(
                col, where, dirs, urdf_dir, max_mesh_bytes, max_triangles, link_meshes == "hull"
            )
            origin = col.find("origin")
            xyz = _floats3(origin, "xyz", where) if origin is not None else (0.0, 0.0, 0.0)
            rpy = _floats3(origin, "rpy", where) if origin is not None else (0.0, 0.0, 0.0)
            placement = frame.placement * _se3(pose_matrix(xyz, rpy))
            obj = pin.GeometryObject(
                f"{lname}/{k}", int(frame.parentJoint), fid, placement, shape.geometry()
            )
            geom.addGeometryObject(obj)
            bodies.append(lname)
            exact.append(
                dataclasses.replace(shape, convex=False).geometry()
                if isinstance(shape, MeshShape) and shape.convex
                else None
            )
    if tool_geometry:
        fid = frame_id(model, robot.tool_frame)
        frame = model.frames[fid]
        tcp = frame.placement
        if tool_offset is not None:
            tcp = tcp * _se3(pose_matrix(*tool_offset))
        for obj_spec in tool_geometry:
            placement = tcp * _se3(obj_spec.pose)
            obj = pin.GeometryObject(
                f"{TOOL_BODY}/{obj_spec.name}",
                int(frame.parentJoint),
                fid,
                placement,
                obj_spec.geometry(),
            )
            geom.addGeometryObject(obj)
            bodies.append(TOOL_BODY)
            exact.append(None)
    shapes = _shapes_for_radius(geom)
    lever = _lever(robot, geom, shapes)
    q_ref = _reference_q(robot, reference_q)
    excluded: dict[tuple[str, str], str] = {}
    disabled = parse_srdf_disabled(srdf) if srdf is not None else set()
    candidates: list[tuple[int, int]] = []
    parents = model.parents
    objs = geom.geometryObjects
    for i in range(len(objs)):
        for j in range(i + 1, len(objs)):
            bi, bj = bodies[i], bodies[j]
            if bi == bj:
                continue
            key = (bi, bj) if bi < bj else (bj, bi)
            ji, jj = int(objs[i].parentJoint), int(objs[j].parentJoint)
            reason = None
            if ji == 0 and jj == 0:
                reason = "static"
            elif ji == jj:
                reason = "rigid"
            elif int(parents[ji]) == jj or int(parents[jj]) == ji:
                reason = "adjacent"
            elif key in disabled:
                reason = "srdf"
            if reason is not None:
                excluded.setdefault(key, reason)
                continue
            candidates.append((i, j))
    # Pairs in contact at the reference configuration: excluded for the whole body pair.
    if candidates:
        distances = _pair_distances(robot, geom, candidates, q_ref)
        touching = {
            (bodies[i], bodies[j])
            for (i, j), d in zip(candidates, distances, strict=True)
            if d <= 0.0
        }
        for bi, bj in touching:
            excluded.setdefault((bi, bj) if bi < bj else (bj, bi), "reference")
    pairs = tuple(
        (i, j)
        for i, j in candidates
        if ((bodies[i], bodies[j]) if bodies[i] < bodies[j] else (bodies[j], bodies[i]))
        not in excluded
    )
    for i, j in pairs:
        geom.addCollisionPair(pin.CollisionPair(i, j))
    lever.setflags(write=False)
    q_ref.setflags(write=False)
    return RobotGeometry(
        robot=robot,
        model=geom,
        bodies=tuple(bodies),
        self_pairs=pairs,
        excluded_pairs=dict(sorted(excluded.items())),
        unchecked_links=tuple(unchecked),
        lever=lever,
        reference_q=q_ref,
        exact=tuple(exact),
    )


def parse_srdf_disabled(text: str) -> set[tuple[str, str]]:
    """The ``<disable_collisions link1 link2>`` pairs of an SRDF, each as a sorted name pair.

    Raises
    ------
    RobotModelError
        Not XML, a DTD/entity declaration, or not a ``<robot>``.
    """
    if len(text) > 8 * 1024 * 1024:
        raise RobotModelError("the SRDF is larger than 8 MB", field="srdf")
    if "<!DOCTYPE" in text.upper() or "<!ENTITY" in text.upper():
        raise RobotModelError("the SRDF contains a DTD or entity declaration", field="srdf")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotModelError(f"the SRDF is not well-formed XML: {exc}", field="srdf") from None
    if root.tag != "robot":
        raise RobotModelError(
            f"the SRDF's root element is <{root.tag}>, not <robot>", field="srdf", value=root.tag
        )
    out: set[tuple[str, str]] = set()
    for el in root.iter("disable_collisions"):
        a, b = el.attrib.get("link1"), el.attrib.get("link2")
        if a and b:
            out.add((a, b) if a < b else (b, a))
    return out


def shape_radius_about(geometry: Any, placement: Any) -> float:
    """Largest distance from the joint origin of a point of a coal ``geometry`` placed at
    ``placement`` (a pinocchio ``SE3`` in the joint's frame): exact over a mesh's vertices, the
    placement's offset plus the shape's bounding radius for a primitive."""
    import coal

    if isinstance(geometry, coal.BVHModelBase | coal.ConvexBase):
        raw = geometry.points() if isinstance(geometry, coal.ConvexBase) else geometry.vertices()
        verts = np.asarray(raw, dtype=float).reshape(-1, 3)
        world = verts @ np.asarray(placement.rotation).T + np.asarray(placement.translation)
        return float(np.linalg.norm(world, axis=1).max())
    offset = float(np.linalg.norm(placement.translation))
    if isinstance(geometry, coal.Box):
        return offset + float(np.linalg.norm(geometry.halfSide))
    if isinstance(geometry, coal.Sphere):
        return offset + float(geometry.radius)
    if isinstance(geometry, coal.Cylinder):
        return offset + math.hypot(float(geometry.radius), float(geometry.halfLength))
    if isinstance(geometry, coal.Capsule):
        return offset + float(geometry.radius) + float(geometry.halfLength)
    return math.inf


# --------------------------------------------------------------------------------------------


def _se3(pose: FloatArray) -> pin.SE3:
    import pinocchio as pin

    return pin.SE3(np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3]))


def _floats3(el: ET.Element, attr: str, where: str) -> tuple[float, float, float]:
    raw = el.attrib.get(attr)
    if raw is None:
        return (0.0, 0.0, 0.0)
    try:
        vals = [float(v) for v in raw.split()]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise RobotModelError(
            f"{where}: {attr}={raw!r} is not three finite numbers", field="collision", value=raw
        )
    return (vals[0], vals[1], vals[2])


def _positive(el: ET.Element, attr: str, where: str) -> float:
    raw = el.attrib.get(attr)
    try:
        val = float(raw) if raw is not None else math.nan
    except ValueError:
        val = math.nan
    if not (math.isfinite(val) and val > 0.0):
        raise RobotModelError(
            f"{where}: <{el.tag} {attr}> must be a finite number > 0, got {raw!r}",
            field="collision",
            value=raw,
        )
    return val


def _urdf_shape(
    col: ET.Element,
    where: str,
    dirs: list[Path],
    urdf_dir: str | os.PathLike[str] | None,
    max_bytes: int,
    max_triangles: int,
    hull: bool,
) -> Shape:
    geometry = col.find("geometry")
    kids = list(geometry) if geometry is not None else []
    if len(kids) != 1:
        raise RobotModelError(f"{where}: <geometry> must hold one shape", field="collision")
    el = kids[0]
    if el.tag == "box":
        size = _floats3(el, "size", where)
        if min(size) <= 0.0:
            raise RobotModelError(f"{where}: box size {size} must be > 0", field="collision")
        return Box(size)
    if el.tag == "sphere":
        return Sphere(_positive(el, "radius", where))
    if el.tag in ("cylinder", "capsule"):
        r, length = _positive(el, "radius", where), _positive(el, "length", where)
        return Cylinder(r, length) if el.tag == "cylinder" else Capsule(r, length)
    if el.tag == "mesh":
        filename = el.attrib.get("filename", "")
        path = _resolve(filename, dirs, urdf_dir, where)
        scale = _floats3(el, "scale", where) if "scale" in el.attrib else (1.0, 1.0, 1.0)
        if min(scale) <= 0.0:
            raise RobotModelError(f"{where}: mesh scale {scale} must be > 0", field="collision")
        suffix = path.suffix.lower()
        if suffix not in (".stl", ".obj"):
            raise RobotModelError(
                f"{where}: mesh {filename!r} is {suffix or 'of unknown format'}; "
                "collision meshes must be STL or OBJ",
                field="collision",
                value=filename,
            )
        try:
            mesh = read_mesh(
                path, max_bytes=max_bytes, max_triangles=max_triangles, error=TaskError
            )
        except TaskError as exc:
            raise RobotModelError(
                f"{where}: {exc.message}", field="collision", value=filename
            ) from None
        return MeshShape(mesh, scale, filename, convex=hull)
    raise RobotModelError(
        f"{where}: unsupported collision shape <{el.tag}> (box, cylinder, sphere, capsule, mesh)",
        field="collision",
        value=el.tag,
    )


def _resolve(
    filename: str, dirs: list[Path], urdf_dir: str | os.PathLike[str] | None, where: str
) -> Path:
    """The file a URDF mesh ``filename`` names (see the module docstring)."""
    tried: list[str] = []
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        pkg, _, rel = rest.partition("/")
        for d in dirs:
            for base in (d / pkg, d) if d.name == pkg else (d / pkg,):
                cand = (base / rel).resolve()
                tried.append(str(cand))
                if not cand.is_relative_to(base.resolve()):
                    raise RobotModelError(
                        f"{where}: mesh {filename!r} escapes its package folder",
                        field="collision",
                        value=filename,
                    )
                if cand.is_file():
                    return cand
    else:
        raw = filename[len("file://") :] if filename.startswith("file://") else filename
        p = Path(raw)
        if p.is_absolute():
            if p.is_file():
                return p
            tried.append(str(p))
        else:
            bases = ([Path(urdf_dir)] if urdf_dir is not None else []) + dirs
            for base in bases:
                cand = (base / p).resolve()
                tried.append(str(cand))
                if cand.is_file():
                    return cand
    hint = f" (tried {', '.join(tried[:6])})" if tried else " (no package_dirs given)"
    raise RobotModelError(
        f"{where}: mesh {filename!r} not found{hint}", field="collision", value=filename
    )


def _shapes_for_radius(geom: pin.GeometryModel) -> list[float]:
    """Each geometry's largest distance from its joint's origin."""
    return [shape_radius_about(g.geometry, g.placement) for g in geom.geometryObjects]


def _lever(robot: Robot, geom: pin.GeometryModel, radii: list[float]) -> FloatArray:
    """See :attr:`RobotGeometry.lever`. Joint ``j`` of the reduced model is active joint
    ``j - 1`` (the reduced model has exactly the active joints, one coordinate each)."""
    model = robot.model
    kind = robot.kernel.kind
    travel = np.maximum(np.abs(robot.q_lower), np.abs(robot.q_upper))
    out = np.zeros((len(geom.geometryObjects), robot.dof))
    for g, obj in enumerate(geom.geometryObjects):
        joint = int(obj.parentJoint)
        reach = radii[g]  # distance from the current joint's origin, walking up the chain
        while joint > 0:
            a = joint - 1
            out[g, a] = 1.0 if kind[a] == 1 else reach
            reach += float(np.linalg.norm(model.jointPlacements[joint].translation))
            if kind[a] == 1:
                reach += float(travel[a])
            joint = int(model.parents[joint])
    return out


def _reference_q(robot: Robot, q: Sequence[float] | None) -> FloatArray:
    if q is not None:
        return robot.check_configuration(np.asarray(q, dtype=float), field="reference_q").copy()
    return np.clip(np.zeros(robot.dof), robot.q_lower, robot.q_upper)


def _pair_distances(
    robot: Robot, geom: pin.GeometryModel, pairs: list[tuple[int, int]], q: FloatArray
) -> list[float]:
    import pinocchio as pin

    gm = geom.copy()
    gm.removeAllCollisionPairs()
    for i, j in pairs:
        gm.addCollisionPair(pin.CollisionPair(i, j))
    data = robot.model.createData()
    gd = gm.createData()
    pin.computeDistances(robot.model, data, gm, gd, robot.to_pinocchio_q(q))
    return [float(r.min_distance) for r in gd.distanceResults]
