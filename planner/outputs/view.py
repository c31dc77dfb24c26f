"""The cycle in 3-D: one self-contained HTML page that replays a plan in the browser.

:func:`view_plan` renders a :class:`~planner.result.PlanResult` and its
:class:`~planner.kinematics.robot.Robot` as one HTML page that works offline (it loads nothing:
three.js, vendored under ``viewer/``, is inlined and imported from ``blob:`` URLs the page makes
itself). It shows

- the robot: its URDF ``<visual>`` meshes when they can be read, else its ``<collision>``
  shapes, else capsules between its joint origins (and a base column);
- the cell's objects, when given (:mod:`planner.cell.shapes`);
- the task points with their ids and approach axes, the start;
- the tool path of every leg (the forward kinematics of its joint path), coloured by the leg's
  time on one colour scale with its legend;
- the robot moving through the cycle in real time: play/pause, speed, a scrubber, the current
  leg (or dwell) and the time in the cycle.

The motion is the cycle of :func:`~planner.outputs.export.cycle_setpoints`: every leg's verified
trajectory (rebuilt by :func:`~planner.legs.leg_trajectory`) with each point's ``dwell_s`` held
where a task point is first reached, sampled every ``1 / rate_hz`` seconds (a longer period for
long cycles, so that at most ``max_frames`` samples are sent) as the pose of every joint of the
robot; the page interpolates between samples (positions linearly, rotations by slerp). Its
duration is the replayed cycle's, the plan's ``cycle_time_s`` (``window.cycleDuration`` in the
page).

Meshes are read only from ``package_dirs`` and the URDF's folder ``urdf_dir`` (``package://pkg/
rest`` as ``<dir>/pkg/rest``, or ``<dir>/rest`` for a ``<dir>`` named ``pkg``, also for the
URDF folder's ancestors named ``pkg``; a relative path against ``urdf_dir`` then the package
dirs); a mesh elsewhere is not read and the page falls back to the next kind of geometry. Each
mesh is decimated (vertex clustering) so that the robot and the cell stay within
``max_triangles`` each.

The page is bounded: about 0.8 MB of three.js, plus 28 bytes per joint per frame, 12 bytes per
mesh vertex and per tool path sample.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.cell.shapes import CellObject, cell_from_dict
from planner.exceptions import PlannerError
from planner.result import PlanResult
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = ["view_plan"]

logger = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 30.0
"""Animation samples per second of cycle."""
DEFAULT_MAX_FRAMES = 4000
"""Most animation samples per page (a longer cycle is sampled more sparsely)."""
DEFAULT_MAX_TRIANGLES = 30000
"""Most triangles of the robot's meshes, and of the cell's, per page."""

_PATH_SAMPLES = 41  # tool path samples per leg
_VIEWER = "viewer"
_THREE_FILES = ("three.core.min.js", "three.module.min.js", "OrbitControls.js")
_PAGE_FILES = ("cycle_view.js", "cycle_view.css")

# Viridis at nine stops: the leg-time colour scale (perceptually uniform, legible in grey).
_VIRIDIS = (
    (0.267, 0.005, 0.329),
    (0.282, 0.141, 0.458),
    (0.231, 0.322, 0.545),
    (0.173, 0.447, 0.557),
    (0.129, 0.565, 0.553),
    (0.153, 0.682, 0.502),
    (0.369, 0.788, 0.384),
    (0.678, 0.863, 0.188),
    (0.992, 0.906, 0.145),
)

_ROBOT_COLOR = "#9aa4b1"
_LINK_COLOR = "#8d99ab"
_JOINT_COLOR = "#4d596b"
_CELL_COLOR = "#c9b48a"
_PLANE_COLOR = "#d8d8d8"


# --------------------------------------------------------------------------------------------
# Public API


def view_plan(
    result: PlanResult,
    robot: Robot,
    *,
    cell: Sequence[CellObject] | Sequence[Mapping[str, Any]] = (),
    cell_dir: str | PathLike[str] | None = None,
    package_dirs: Sequence[str | PathLike[str]] = (),
    urdf_dir: str | PathLike[str] | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_frames: int = DEFAULT_MAX_FRAMES,
    max_triangles: int = DEFAULT_MAX_TRIANGLES,
) -> str:
    """The plan's cycle as a self-contained HTML page (see the module docstring).

    Parameters
    ----------
    result
        The plan.
    robot
        The robot the plan was made with (its fingerprint must match ``result.robot``).
    cell
        The cell's objects to draw, fixed in the robot's base frame: ``CellObject`` values
        (:func:`planner.cell.shapes.cell_from_dict`), or the task document's ``cell`` list,
        read here.
    cell_dir
        The folder a ``cell`` list's mesh files are read from (the task file's).
    package_dirs
        Folders that the URDF's ``package://`` (and relative) mesh paths resolve against.
    urdf_dir
        The URDF file's folder, for relative mesh paths (and ancestors named after a package).
    rate_hz
        Animation samples per second of cycle, within [1, 200].
    max_frames
        Most animation samples (at least 2): a longer cycle is sampled more sparsely.
    max_triangles
        Triangle budget of the robot's meshes and, separately, of the cell's (at least 100).

    Returns
    -------
    str
        The HTML text (UTF-8), to write to a ``.html`` file or serve as ``text/html``.

    Raises
    ------
    PlannerError
        ``result`` is not a :class:`PlanResult`; ``robot`` is not the plan's (``field``
        ``"robot"``); a bad ``rate_hz``, ``max_frames`` or ``max_triangles`` (named); a leg that
        cannot be re-timed (``field`` ``"k"``).
    """
    if not isinstance(result, PlanResult):
        raise PlannerError(
            f"view_plan takes a PlanResult (PlanResult.from_dict reads a result document), "
            f"got {type(result).__name__}",
            value=type(result).__name__,
        )
    if getattr(robot, "fingerprint", None) != result.robot.fingerprint:
        raise PlannerError(
            f"robot: {getattr(robot, 'name', type(robot).__name__)!r} is not the robot the plan "
            f"was made with ({result.robot.name!r}, fingerprint "
            f"{result.robot.fingerprint[:12]}...)",
            field="robot",
        )
    _check_number("rate_hz", rate_hz, 1.0, 200.0)
    _check_number("max_frames", max_frames, 2, 10**7, integer=True)
    _check_number("max_triangles", max_triangles, 100, 10**8, integer=True)
    given = tuple(cell)
    objects: tuple[CellObject, ...]
    if all(isinstance(o, CellObject) for o in given):
        objects = tuple(o for o in given if isinstance(o, CellObject))
    else:
        objects = cell_from_dict(list(given), base_dir=cell_dir)
    data = _scene(
        result,
        robot,
        cell=objects,
        dirs=[Path(d) for d in package_dirs],
        urdf_dir=Path(urdf_dir) if urdf_dir is not None else None,
        rate_hz=float(rate_hz),
        max_frames=int(max_frames),
        max_triangles=int(max_triangles),
    )
    return _page(data)


# --------------------------------------------------------------------------------------------
# The scene


def _check_number(name: str, value: Any, lo: float, hi: float, *, integer: bool = False) -> None:
    kinds = (int,) if integer else (int, float)
    ok = (
        isinstance(value, kinds)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and lo <= value <= hi
    )
    if not ok:
        what = "an integer" if integer else "a number"
        raise PlannerError(
            f"{name} must be {what} within [{lo:g}, {hi:g}], got {value!r}",
            field=name,
            value=repr(value),
        )


def _b64(arr: Any, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(arr, dtype=dtype).tobytes()).decode("ascii")


def _matrix(rotation: FloatArray, translation: FloatArray) -> list[float]:
    """A 4x4 transform, column-major (three.js ``Matrix4.fromArray``)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return [float(x) for x in m.T.ravel()]


def _se3_matrix(placement: Any) -> list[float]:
    return _matrix(np.asarray(placement.rotation), np.asarray(placement.translation))


def _colour(frac: float) -> str:
    """Viridis at ``frac`` in [0, 1], as ``#rrggbb``."""
    x = min(max(frac, 0.0), 1.0) * (len(_VIRIDIS) - 1)
    i = min(int(x), len(_VIRIDIS) - 2)
    w = x - i
    rgb = [(1.0 - w) * a + w * b for a, b in zip(_VIRIDIS[i], _VIRIDIS[i + 1], strict=True)]
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb)


def _segments(result: PlanResult) -> tuple[list[dict[str, Any]], float]:
    """The cycle's timeline (:meth:`PlanResult.timeline`, as
    :func:`~planner.outputs.export.cycle_setpoints` replays it), as the page's JSON."""
    out: list[dict[str, Any]] = []
    t = 0.0
    for step in result.timeline():
        t = step.end_s
        if step.kind == "dwell":
            out.append({"kind": "dwell", "at": step.at, "start": step.start_s, "end": t})
        else:
            leg = result.legs[step.leg]
            out.append({"kind": "leg", "leg": step.leg, "from": leg.from_id, "to": leg.to_id,
                        "start": step.start_s, "end": t})  # fmt: skip
    return out, t


def _scene(
    result: PlanResult,
    robot: Robot,
    *,
    cell: tuple[CellObject, ...],
    dirs: list[Path],
    urdf_dir: Path | None,
    rate_hz: float,
    max_frames: int,
    max_triangles: int,
) -> dict[str, Any]:
    from planner.kinematics.tool import forward_position
    from planner.outputs.export import ExportParams, cycle_setpoints

    segments, total = _segments(result)
    period = max(1.0 / rate_hz, total / (max_frames - 1))
    period = min(period, 1.0)
    setpoints = cycle_setpoints(
        robot, result, ExportParams(period_s=period, joints=tuple(robot.joint_names))
    )
    poses = _joint_poses(robot, setpoints.q)
    tool = setpoints.tool.position_m

    # Legs: the tool path of each, coloured by its time.
    durations = [leg.duration_s for leg in result.legs]
    lo, hi = (min(durations), max(durations)) if durations else (0.0, 0.0)
    span = hi - lo
    s = np.linspace(0.0, 1.0, _PATH_SAMPLES)
    legs: list[dict[str, Any]] = []
    extent: list[FloatArray] = [tool]
    for k, leg in enumerate(result.legs):
        path = leg.path() if leg.params else None
        if path is not None:
            xyz = forward_position(robot, path(s))
        else:
            xyz = forward_position(robot, np.array([leg.q_from, leg.q_to], dtype=float))
        extent.append(xyz)
        legs.append(
            {
                "k": k,
                "from": leg.from_id,
                "to": leg.to_id,
                "duration_s": leg.duration_s,
                "color": _colour((leg.duration_s - lo) / span if span > 1e-12 else 0.5),
                "path": _b64(xyz, "<f4"),
                "n": int(xyz.shape[0]),
            }
        )
    points = [
        {
            "id": p.id,
            "position": [float(v) for v in p.position],
            "axis": [float(v) for v in p.axis] if p.axis else None,
        }
        for p in result.points
    ]
    extent.append(np.array([p["position"] for p in points] + [[0.0, 0.0, 0.0]]))
    joint_origins = poses[:, :, :3].reshape(-1, 3).astype(np.float64)
    extent.append(joint_origins)
    reach = max(float(robot.reach_m), 1e-3)

    bodies, source, notes = _robot_parts(robot, dirs, urdf_dir, max_triangles, reach)
    cell_parts, cell_notes = _cell_parts(cell, max_triangles)
    notes += cell_notes
    cloud = np.vstack(extent)
    lo_xyz, hi_xyz = cloud.min(axis=0), cloud.max(axis=0)
    for obj in cell:
        r = obj.shape.bounding_radius()
        if math.isfinite(r):
            c = np.asarray(obj.xyz, dtype=float)
            lo_xyz, hi_xyz = np.minimum(lo_xyz, c - r), np.maximum(hi_xyz, c + r)
    center = (lo_xyz + hi_xyz) / 2.0
    radius = max(float(np.linalg.norm(hi_xyz - lo_xyz)) / 2.0, 0.1)
    for part in cell_parts:
        if part["type"] == "plane":
            part["size"] = 4.0 * radius
    start = result.start
    return {
        "name": result.name,
        "robot": result.robot.name,
        "joints": list(robot.joint_names),
        "cycle_time_s": result.cycle_time_s,
        "duration_s": setpoints.cycle_time_s,
        "verified": result.verified,
        "closed": result.return_to_start,
        "dwell_s": result.dwell_s,
        "geometry": source,
        "notes": notes,
        "frames": {
            "period_s": period,
            "n": int(setpoints.n_samples),
            "n_joints": int(poses.shape[1]),
            "poses": _b64(poses, "<f4"),
            "tool": _b64(tool, "<f4"),
        },
        "segments": segments,
        "legs": legs,
        "leg_time_s": [lo, hi],
        "scale": [_colour(i / 8.0) for i in range(9)],
        "points": points,
        "start": {
            "id": start.id,
            "position": [float(v) for v in start.position],
            "task_point": any(p.id == start.id for p in result.points),
        },
        "robot_parts": bodies,
        "cell": cell_parts,
        "scene": {"center": [float(c) for c in center], "radius": radius, "reach": reach},
    }


def _joint_poses(robot: Robot, q: FloatArray) -> FloatArray:
    """(m, njoints - 1, 7) world pose of every moving joint per sample: x, y, z, qx, qy, qz, qw."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    n = model.njoints - 1
    out = np.empty((q.shape[0], n, 7), dtype=np.float64)
    for i, qi in enumerate(robot.to_pinocchio_q(q)):
        pin.forwardKinematics(model, data, qi)
        for j in range(1, model.njoints):
            m = data.oMi[j]
            out[i, j - 1, :3] = m.translation
            out[i, j - 1, 3:] = pin.Quaternion(m.rotation).coeffs()
    return out


# --------------------------------------------------------------------------------------------
# Geometry


def _robot_parts(
    robot: Robot, dirs: list[Path], urdf_dir: Path | None, max_triangles: int, reach: float
) -> tuple[list[dict[str, Any]], str, list[str]]:
    """The robot's parts (each on a joint: 0 the base), the kind of geometry and notes."""
    notes: list[str] = []
    root = _parse(robot.urdf)
    if root is not None and root.find("link/visual") is not None:
        parts = _urdf_geometry(robot, root, "visual", dirs, urdf_dir, max_triangles, notes)
        if parts:
            return parts, "visual meshes", notes
    if root is not None and root.find("link/collision") is not None:
        parts = _urdf_geometry(robot, root, "collision", dirs, urdf_dir, max_triangles, notes)
        if parts:
            return parts, "collision shapes", notes
    return _capsules(robot, reach), "link capsules", notes


def _parse(text: str) -> ET.Element | None:
    from planner.kinematics.urdf import parse_urdf_xml

    try:
        return parse_urdf_xml(text)
    except PlannerError:
        return None


def _resolve(filename: str, dirs: list[Path], urdf_dir: Path | None) -> Path | None:
    """The mesh file a URDF ``filename`` names, inside ``dirs`` or ``urdf_dir``; else None."""
    bases: list[tuple[Path, Path]] = []  # (candidate, the folder it must stay in)
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://") :].partition("/")
        roots = list(dirs)
        if urdf_dir is not None:
            roots += [a for a in (urdf_dir, *urdf_dir.parents) if a.name == pkg]
        for d in roots:
            for base in (d / pkg, d) if d.name == pkg else (d / pkg,):
                bases.append((base / rel, base))
    else:
        raw = filename[len("file://") :] if filename.startswith("file://") else filename
        p = Path(raw)
        folders = ([urdf_dir] if urdf_dir is not None else []) + dirs
        for base in folders:
            bases.append((p if p.is_absolute() else base / p, base))
    for cand, base in bases:
        try:
            path = cand.resolve()
            if path.is_relative_to(base.resolve()) and path.is_file():
                return path
        except OSError:
            continue
    return None


def _urdf_geometry(
    robot: Robot,
    root: ET.Element,
    kind: str,
    dirs: list[Path],
    urdf_dir: Path | None,
    max_triangles: int,
    notes: list[str],
) -> list[dict[str, Any]]:
    """The URDF's ``<visual>`` or ``<collision>`` geometry on the robot's (reduced) model, its
    meshes resolved here (pinocchio reads exactly those files); [] when a mesh is missing or
    pinocchio cannot build it."""
    import pinocchio as pin

    root = ET.fromstring(ET.tostring(root))  # a copy to rewrite
    for el in root.iterfind(f"link/{kind}/geometry/mesh"):  # only this kind's files matter
        filename = el.attrib.get("filename", "")
        path = _resolve(filename, dirs, urdf_dir)
        if path is None:
            notes.append(
                f"{kind} mesh {filename!r} not found in the package folders given: "
                f"{kind} geometry not drawn"
            )
            return []
        el.set("filename", str(path))
    gtype = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
    try:
        geom = pin.buildGeomFromUrdfString(robot.model, ET.tostring(root, "unicode"), gtype)
    except Exception as exc:  # pinocchio / assimp: any failure falls back
        notes.append(f"{kind} geometry could not be built ({type(exc).__name__}: {exc})"[:300])
        return []
    raw: list[tuple[dict[str, Any], FloatArray | None, Any]] = []
    for obj in geom.geometryObjects:
        part, mesh = _coal_part(obj.geometry)
        if part is None:
            continue
        color = np.asarray(obj.meshColor, dtype=float)
        part["color"] = _hex(color[:3]) if kind == "visual" else _ROBOT_COLOR
        part["opacity"] = float(color[3]) if kind == "visual" else 1.0
        part["body"] = int(obj.parentJoint)
        part["matrix"] = _se3_matrix(obj.placement)
        raw.append((part, mesh, None))
    _fill_meshes(raw, max_triangles, notes, f"robot {kind}")
    return [p for p, _, _ in raw]


def _hex(rgb: FloatArray) -> str:
    return "#" + "".join(f"{round(255 * min(max(float(c), 0.0), 1.0)):02x}" for c in rgb)


def _coal_part(geometry: Any) -> tuple[dict[str, Any] | None, Any]:
    """A part of a coal geometry, and its (vertices, triangles) when it is a mesh."""
    name = type(geometry).__name__
    if name == "Box":
        return {"type": "box", "size": [float(2 * h) for h in geometry.halfSide]}, None
    if name == "Sphere":
        return {"type": "sphere", "radius": float(geometry.radius)}, None
    if name in ("Cylinder", "Capsule"):
        part = {
            "type": name.lower(),
            "radius": float(geometry.radius),
            "length": float(2 * geometry.halfLength),
        }
        return part, None
    if name.startswith("BVHModel"):
        v = np.asarray(geometry.vertices(), dtype=np.float64)
        tris = geometry.tri_indices
        t = np.array([[tris(i)[0], tris(i)[1], tris(i)[2]] for i in range(geometry.num_tris)])
        if v.size == 0 or t.size == 0:
            return None, None
        return {"type": "mesh"}, (v, t.astype(np.int64))
    logger.info("view: a %s geometry is not drawn", name)
    return None, None


def _fill_meshes(
    raw: list[tuple[dict[str, Any], Any, Any]], budget: int, notes: list[str], what: str
) -> None:
    """Put each mesh's (decimated) vertices and triangles in its part, within ``budget``."""
    total = sum(int(m[1].shape[0]) for _, m, _ in raw if m is not None)
    scale = min(1.0, budget / total) if total else 1.0
    if scale < 1.0:
        notes.append(f"{what} meshes decimated from {total} triangles to about {budget}")
    for part, mesh, _ in raw:
        if mesh is None:
            continue
        v, t = mesh
        if scale < 1.0:
            v, t = _decimate(v, t, max(12, int(scale * t.shape[0])))
        part["positions"] = _b64(v, "<f4")
        part["indices"] = _b64(t, "<u4")
        part["n_triangles"] = int(t.shape[0])


def _decimate(v: FloatArray, t: Any, target: int) -> tuple[FloatArray, Any]:
    """Vertex clustering: merge vertices on a grid, coarser until at most ``target`` triangles
    are left (degenerate and repeated triangles dropped)."""
    lo, hi = v.min(axis=0), v.max(axis=0)
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    cells = 256.0
    best = (v, t)
    while cells >= 2.0:
        key = np.floor((v - lo) / (diag / cells)).astype(np.int64)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        nt = inverse[t]
        keep = (nt[:, 0] != nt[:, 1]) & (nt[:, 1] != nt[:, 2]) & (nt[:, 0] != nt[:, 2])
        nt = nt[keep]
        if nt.size:
            srt = np.sort(nt, axis=1)
            _, idx = np.unique(srt, axis=0, return_index=True)
            nt = nt[np.sort(idx)]
        counts = np.bincount(inverse, minlength=first.shape[0]).astype(np.float64)
        nv = np.zeros((first.shape[0], 3))
        np.add.at(nv, inverse, v)
        nv /= np.maximum(counts, 1.0)[:, None]
        best = (nv, nt)
        if nt.shape[0] <= target:
            break
        cells *= 0.75
    return best


def _capsules(robot: Robot, reach: float) -> list[dict[str, Any]]:
    """Links as capsules between the joint origins, a ball per joint, a base column."""
    from planner.kinematics.robot import frame_id

    model = robot.model
    r = min(max(0.03 * reach, 0.012), 0.06)
    parts: list[dict[str, Any]] = []

    def link(body: int, a: FloatArray, b: FloatArray, radius: float, color: str) -> None:
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-6:
            return
        z = d / length
        parts.append(
            {
                "type": "capsule",
                "radius": radius,
                "length": length,
                "body": body,
                "matrix": _matrix(_rotation_to(z), (a + b) / 2.0),
                "color": color,
                "opacity": 1.0,
            }
        )

    # The base: a column under the first joint, down to the floor of the base frame.
    parts.append(
        {
            "type": "cylinder",
            "radius": 2.2 * r,
            "length": 0.4 * r,
            "body": 0,
            "matrix": _matrix(np.eye(3), np.array([0.0, 0.0, 0.2 * r])),
            "color": _JOINT_COLOR,
            "opacity": 1.0,
        }
    )
    for j in range(1, model.njoints):
        p = int(model.parents[j])
        offset = np.asarray(model.jointPlacements[j].translation, dtype=float)
        link(p, np.zeros(3), offset, 1.6 * r if p == 0 else r, _LINK_COLOR)
        parts.append(
            {
                "type": "sphere",
                "radius": 1.25 * r,
                "body": j,
                "matrix": _matrix(np.eye(3), np.zeros(3)),
                "color": _JOINT_COLOR,
                "opacity": 1.0,
            }
        )
    frame = model.frames[frame_id(model, robot.tool_frame)]
    tcp = np.asarray(frame.placement.translation, dtype=float)
    link(int(frame.parentJoint), np.zeros(3), tcp, 0.7 * r, _LINK_COLOR)
    return parts


def _rotation_to(z: FloatArray) -> FloatArray:
    """A rotation whose z axis is the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _cell_parts(
    cell: tuple[CellObject, ...], max_triangles: int
) -> tuple[list[dict[str, Any]], list[str]]:
    from planner.cell.shapes import Box, Capsule, Cylinder, Halfspace, MeshShape, Sphere

    notes: list[str] = []
    raw: list[tuple[dict[str, Any], Any, Any]] = []
    for obj in cell:
        shape = obj.shape
        pose = obj.pose
        part: dict[str, Any]
        mesh = None
        if isinstance(shape, Box):
            part = {"type": "box", "size": list(shape.size)}
        elif isinstance(shape, Sphere):
            part = {"type": "sphere", "radius": shape.radius}
        elif isinstance(shape, Cylinder | Capsule):
            part = {"type": shape.type, "radius": shape.radius, "length": shape.length}
        elif isinstance(shape, Halfspace):
            n = np.asarray(shape.normal, dtype=float)
            n /= np.linalg.norm(n)
            offset = shape.offset / float(np.linalg.norm(shape.normal))
            local = np.eye(4)
            local[:3, :3] = _rotation_to(n)
            local[:3, 3] = n * offset
            pose = pose @ local
            part = {"type": "plane", "size": 1.0}
        elif isinstance(shape, MeshShape):
            part = {"type": "mesh"}
            mesh = (
                np.asarray(shape.mesh.vertices, dtype=float) * np.asarray(shape.scale),
                np.asarray(shape.mesh.triangles, dtype=np.int64),
            )
        else:  # pragma: no cover - every shape type is handled above
            continue
        part |= {
            "name": obj.name,
            "body": 0,
            "matrix": _matrix(pose[:3, :3], pose[:3, 3]),
            "color": _PLANE_COLOR if part["type"] == "plane" else _CELL_COLOR,
            "opacity": 0.55 if part["type"] == "plane" else 0.9,
        }
        raw.append((part, mesh, None))
    _fill_meshes(raw, max_triangles, notes, "cell")
    return [p for p, _, _ in raw], notes


# --------------------------------------------------------------------------------------------
# The page


@functools.cache
def _asset(name: str) -> str:
    text = (resources.files("planner.outputs") / _VIEWER / name).read_text(encoding="utf-8")
    if "</script" in text.lower():  # pragma: no cover - checked when vendoring
        raise RuntimeError(f"{name} cannot be inlined: it contains '</script'")
    return text


def _script_id(name: str) -> str:
    """``three.core.min.js`` -> ``three-core``: the id of a vendored script's text element."""
    return name.removesuffix(".js").removesuffix(".min").replace(".", "-").lower()


def _page(data: dict[str, Any]) -> str:
    payload = json.dumps(data, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    title = html.escape(f"{data['name'] or 'plan'}: {data['cycle_time_s']:.3f} s cycle")
    scripts = "\n".join(
        f'<script type="text/plain" id="src-{_script_id(name)}">{_asset(name)}</script>'
        for name in _THREE_FILES
    )
    return (
        "<!doctype html>\n"
        '<html lang="en"><head><meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{title}</title>\n"
        f"<style>{_asset('cycle_view.css')}</style>\n"
        "</head><body>\n"
        '<div id="viewport"></div>\n'
        f"{_HUD}\n"
        f'<script type="application/json" id="cycle-data">{payload}</script>\n'
        f"{scripts}\n"
        f"<script>{_asset('cycle_view.js')}</script>\n"
        "</body></html>\n"
    )


_HUD = """<div id="hud">
<div id="title"></div>
<div class="row">
<button id="play" type="button">Pause</button>
<label>speed <select id="speed">
<option value="0.1">0.1×</option><option value="0.25">0.25×</option>
<option value="0.5">0.5×</option><option value="1" selected>1×</option>
<option value="2">2×</option><option value="4">4×</option></select></label>
<label><input type="checkbox" id="labels" checked> point ids</label>
<label><input type="checkbox" id="paths" checked> tool paths</label>
</div>
<input id="scrub" type="range" min="0" max="1" step="any" value="0" aria-label="time in cycle">
<div id="now"></div>
<div id="notes"></div>
</div>
<div id="legend"></div>
<div id="labels-layer"></div>"""
