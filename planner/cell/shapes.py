"""Cell objects: the static solids around the robot, read from the task document's ``cell``.

Geometry speaks URDF: metres, a pose is ``xyz`` + ``rpy`` (fixed-axis roll-pitch-yaw in rad,
``R = Rz(yaw) Ry(pitch) Rx(roll)``), a box's ``size`` is its full edge lengths, a cylinder's and
a capsule's ``length`` runs along its local z and is centred on its origin::

    {"name": "panel", "type": "box", "size": [0.7, 0.7, 0.054],
     "xyz": [0.85, 0, 0.45], "rpy": [-1.5708, 0, -1.5708]}
    {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0}
    {"name": "jig", "type": "mesh", "file": "jig.stl", "scale": 0.001, "xyz": [0.5, -0.4, 0.09]}

Shapes: ``box`` (``size``), ``sphere`` (``radius``), ``cylinder`` and ``capsule`` (``radius``,
``length``), ``halfspace`` (``normal``, ``offset``: the solid ``normal·x ≤ offset`` in the
object's frame, e.g. a floor or a table top) and ``mesh`` (``file``, resolved against a
``base_dir``, or ``mesh_id``, a stored mesh; ``scale`` a number or three; ``convex: true`` uses
its convex hull, a solid, instead of its triangles, a surface). ``xyz`` and ``rpy`` default to
zeros.

:func:`cell_from_dict` reads the ``cell`` list, :func:`tool_geometry_from_dict` the robot's
``tool_geometry`` list (the same shapes, no halfspace, names optional); every bad input raises
:class:`~planner.exceptions.TaskError` naming the field path (``cell[2].size[1]``), the object's
index and the value. Each object builds its coal geometry and ``coal.CollisionObject`` on demand
(coal is imported only then).
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeAlias

import numpy as np

from planner.cell.meshes import MAX_MESH_BYTES, MAX_TRIANGLES, Mesh, mesh_geometry, read_mesh
from planner.exceptions import TaskError
from planner.types import FloatArray

if TYPE_CHECKING:
    import coal

__all__ = [
    "SHAPE_TYPES",
    "Box",
    "Capsule",
    "CellObject",
    "Cylinder",
    "Halfspace",
    "MeshShape",
    "Shape",
    "Sphere",
    "cell_from_dict",
    "pose_matrix",
    "rpy_matrix",
    "tool_geometry_from_dict",
]

Vec3: TypeAlias = tuple[float, float, float]


def rpy_matrix(rpy: Sequence[float]) -> FloatArray:
    """The rotation of URDF fixed-axis roll-pitch-yaw angles (rad): ``Rz(y) @ Ry(p) @ Rx(r)``."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def pose_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> FloatArray:
    """The 4x4 homogeneous transform of a URDF pose."""
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(rpy)
    out[:3, 3] = np.asarray(xyz, dtype=float)
    return out


# ---- shapes ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Box:
    """A box centred on its origin; ``size`` its full edge lengths along x, y, z (m)."""

    size: Vec3

    type: ClassVar[str] = "box"

    def geometry(self) -> coal.CollisionGeometry:
        import coal

        return coal.Box(*self.size)

    def bounding_radius(self) -> float:
        """Largest distance of a point of the shape from its origin (m)."""
        return 0.5 * math.hypot(*self.size)

    def params(self) -> dict[str, Any]:
        return {"size": list(self.size)}


@dataclass(frozen=True, slots=True)
class Sphere:
    """A sphere centred on its origin."""

    radius: float

    type: ClassVar[str] = "sphere"

    def geometry(self) -> coal.CollisionGeometry:
        import coal

        return coal.Sphere(self.radius)

    def bounding_radius(self) -> float:
        return self.radius

    def params(self) -> dict[str, Any]:
        return {"radius": self.radius}


@dataclass(frozen=True, slots=True)
class Cylinder:
    """A cylinder along its local z, centred: ``length`` from end to end."""

    radius: float
    length: float

    type: ClassVar[str] = "cylinder"

    def geometry(self) -> coal.CollisionGeometry:
        import coal

        return coal.Cylinder(self.radius, self.length)

    def bounding_radius(self) -> float:
        return math.hypot(self.radius, 0.5 * self.length)

    def params(self) -> dict[str, Any]:
        return {"radius": self.radius, "length": self.length}


@dataclass(frozen=True, slots=True)
class Capsule:
    """A capsule along its local z, centred: a cylinder of ``length`` with hemispherical caps
    of ``radius`` (its whole extent along z is ``length + 2 radius``)."""

    radius: float
    length: float

    type: ClassVar[str] = "capsule"

    def geometry(self) -> coal.CollisionGeometry:
        import coal

        return coal.Capsule(self.radius, self.length)

    def bounding_radius(self) -> float:
        return self.radius + 0.5 * self.length

    def params(self) -> dict[str, Any]:
        return {"radius": self.radius, "length": self.length}


@dataclass(frozen=True, slots=True)
class Halfspace:
    """The solid ``normal·x ≤ offset`` (unbounded), in its object's frame."""

    normal: Vec3
    offset: float

    type: ClassVar[str] = "halfspace"

    def geometry(self) -> coal.CollisionGeometry:
        import coal

        n = np.asarray(self.normal, dtype=float)
        norm = float(np.linalg.norm(n))
        return coal.Halfspace(n / norm, self.offset / norm)

    def bounding_radius(self) -> float:
        return math.inf

    def params(self) -> dict[str, Any]:
        return {"normal": list(self.normal), "offset": self.offset}


@dataclass(frozen=True, slots=True)
class MeshShape:
    """A triangle mesh scaled per axis: its triangles (a surface), or its convex hull (a solid)
    with ``convex``. ``ref`` is the ``file`` as given, or the ``mesh_id``."""

    mesh: Mesh
    scale: Vec3
    ref: str
    source: str = "file"  # "file" or "mesh_id"
    convex: bool = False

    type: ClassVar[str] = "mesh"

    def geometry(self) -> coal.CollisionGeometry:
        return mesh_geometry(self.mesh, self.scale, convex=self.convex)

    def bounding_radius(self) -> float:
        v = self.mesh.vertices[np.unique(self.mesh.triangles)] * np.asarray(self.scale)
        return float(np.linalg.norm(v, axis=1).max())

    def params(self) -> dict[str, Any]:
        scale: Any = self.scale[0] if len(set(self.scale)) == 1 else list(self.scale)
        out: dict[str, Any] = {self.source: self.ref, "scale": scale}
        if self.convex:
            out["convex"] = True
        return out


Shape: TypeAlias = Box | Sphere | Cylinder | Capsule | Halfspace | MeshShape
"""Any cell or tool shape."""

SHAPE_TYPES: tuple[str, ...] = ("box", "sphere", "cylinder", "capsule", "halfspace", "mesh")
"""The ``type`` names of the shapes."""

_KEYS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "halfspace": ("normal", "offset"),
    "mesh": ("file", "mesh_id", "scale", "convex"),
}
_COMMON = ("name", "type", "xyz", "rpy")


@dataclass(frozen=True, slots=True)
class CellObject:
    """A named solid fixed in the robot's base frame (or, for tool geometry, in the TCP frame).

    Attributes
    ----------
    name
        Unique within its list (``on`` of a task point names one).
    shape
        The solid, in its own frame.
    xyz, rpy
        The pose of the shape's frame (m, rad, URDF conventions).
    """

    name: str
    shape: Shape
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    @property
    def pose(self) -> FloatArray:
        """4x4 transform of the shape's frame."""
        return pose_matrix(self.xyz, self.rpy)

    def geometry(self) -> coal.CollisionGeometry:
        """A new coal geometry of the shape (in its own frame)."""
        return self.shape.geometry()

    def transform(self) -> coal.Transform3s:
        """coal's transform of :attr:`pose`."""
        import coal

        pose = self.pose
        return coal.Transform3s(pose[:3, :3], pose[:3, 3])

    def collision_object(self) -> coal.CollisionObject:
        """A new ``coal.CollisionObject`` of the shape at its pose."""
        import coal

        return coal.CollisionObject(self.geometry(), self.transform())

    def as_dict(self) -> dict[str, Any]:
        """The task-document form: ``from_dict(as_dict())`` rebuilds it (same ``base_dir``)."""
        return {
            "name": self.name,
            "type": self.shape.type,
            **self.shape.params(),
            "xyz": list(self.xyz),
            "rpy": list(self.rpy),
        }

    @classmethod
    def from_dict(
        cls,
        doc: Any,
        *,
        base_dir: str | os.PathLike[str] | None = None,
        meshes: Mapping[str, Mesh] | None = None,
        field: str = "cell[0]",
        index: int | None = None,
        allow_halfspace: bool = True,
        default_name: str | None = None,
        max_mesh_bytes: int = MAX_MESH_BYTES,
        max_triangles: int = MAX_TRIANGLES,
    ) -> CellObject:
        """Read one object of the task document (see the module docstring).

        Parameters
        ----------
        doc
            The object's mapping.
        base_dir
            Directory a relative mesh ``file`` is resolved against (the task file's), default
            the working directory.
        meshes
            Stored meshes by id, for ``mesh_id`` (the REST store).
        field, index
            Where the object is in the document (``cell[2]``, 2), for errors.
        allow_halfspace
            False for tool geometry (a tool is bounded).
        default_name
            The name when ``doc`` has none (tool geometry); None: ``name`` is required.

        Raises
        ------
        TaskError
            Naming the field path, the index and the value.
        """
        r = _Reader(field, index)
        if not isinstance(doc, Mapping):
            raise r.error("", f"must be an object with 'type', got {_short(doc)}", doc)
        kind = doc.get("type")
        types = (
            SHAPE_TYPES if allow_halfspace else tuple(t for t in SHAPE_TYPES if t != "halfspace")
        )
        if kind is None:
            raise r.error("type", f"is missing (one of {', '.join(types)})", None)
        if not isinstance(kind, str) or kind not in types:
            close = difflib.get_close_matches(str(kind), types, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise r.error(
                "type",
                f"{_short(kind)} is not a shape type; {hint}allowed: {', '.join(types)}",
                kind,
            )
        allowed = (*_COMMON, *_KEYS[kind])
        unknown = [k for k in doc if k not in allowed]
        if unknown:
            key = unknown[0]
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise r.error(
                str(key),
                f"is not a key of a {kind}{hint}; allowed: {', '.join(allowed)}",
                key,
            )
        name = doc.get("name", default_name)
        if name is None:
            raise r.error("name", "is missing (every cell object needs a unique name)", None)
        if not isinstance(name, str) or not name.strip():
            raise r.error("name", f"must be a non-empty string, got {_short(name)}", name)
        xyz = r.vector(doc, "xyz", default=(0.0, 0.0, 0.0))
        rpy = r.vector(doc, "rpy", default=(0.0, 0.0, 0.0))
        shape: Shape
        if kind == "box":
            shape = Box(r.vector(doc, "size", positive=True))
        elif kind == "sphere":
            shape = Sphere(r.number(doc, "radius", positive=True))
        elif kind in ("cylinder", "capsule"):
            radius = r.number(doc, "radius", positive=True)
            length = r.number(doc, "length", positive=True)
            shape = Cylinder(radius, length) if kind == "cylinder" else Capsule(radius, length)
        elif kind == "halfspace":
            normal = r.vector(doc, "normal")
            if math.hypot(*normal) < 1e-12:
                raise r.error("normal", f"must not be zero, got {list(normal)}", list(normal))
            shape = Halfspace(normal, r.number(doc, "offset", default=0.0))
        else:
            shape = r.mesh(doc, base_dir, meshes, max_mesh_bytes, max_triangles)
        return cls(name, shape, xyz, rpy)


def cell_from_dict(
    doc: Any,
    *,
    base_dir: str | os.PathLike[str] | None = None,
    meshes: Mapping[str, Mesh] | None = None,
    field: str = "cell",
    max_mesh_bytes: int = MAX_MESH_BYTES,
    max_triangles: int = MAX_TRIANGLES,
) -> tuple[CellObject, ...]:
    """The objects of a task document's ``cell`` list, names unique (see :class:`CellObject`)."""
    return _objects(doc, base_dir, meshes, field, True, None, max_mesh_bytes, max_triangles)


def tool_geometry_from_dict(
    doc: Any,
    *,
    base_dir: str | os.PathLike[str] | None = None,
    meshes: Mapping[str, Mesh] | None = None,
    field: str = "robot.tool_geometry",
    max_mesh_bytes: int = MAX_MESH_BYTES,
    max_triangles: int = MAX_TRIANGLES,
) -> tuple[CellObject, ...]:
    """The shapes of a robot's ``tool_geometry`` list, posed in the tool centre point's frame
    (no halfspace; a missing name becomes ``tool<i>``)."""
    return _objects(doc, base_dir, meshes, field, False, "tool{i}", max_mesh_bytes, max_triangles)


def _objects(
    doc: Any,
    base_dir: str | os.PathLike[str] | None,
    meshes: Mapping[str, Mesh] | None,
    field: str,
    allow_halfspace: bool,
    default_name: str | None,
    max_mesh_bytes: int,
    max_triangles: int,
) -> tuple[CellObject, ...]:
    if not isinstance(doc, list | tuple):
        raise TaskError(
            f"{field} must be a list of objects, got {_short(doc)}", field=field, value=_value(doc)
        )
    out: list[CellObject] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(doc):
        obj = CellObject.from_dict(
            item,
            base_dir=base_dir,
            meshes=meshes,
            field=f"{field}[{i}]",
            index=i,
            allow_halfspace=allow_halfspace,
            default_name=default_name.format(i=i) if default_name else None,
            max_mesh_bytes=max_mesh_bytes,
            max_triangles=max_triangles,
        )
        if obj.name in seen:
            raise TaskError(
                f"{field}[{i}].name {obj.name!r} is already the name of {field}[{seen[obj.name]}]",
                field=f"{field}[{i}].name",
                index=i,
                value=obj.name,
            )
        seen[obj.name] = i
        out.append(obj)
    return tuple(out)


# ---- reading --------------------------------------------------------------------------------


def _short(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def _value(x: Any) -> Any:
    return x if isinstance(x, str | int | float | bool) or x is None else _short(x)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


class _Reader:
    """Reads the fields of one object at ``field``; errors name ``field.key[i]``."""

    def __init__(self, field: str, index: int | None) -> None:
        self.field = field
        self.index = index

    def error(self, key: str, what: str, value: Any) -> TaskError:
        path = f"{self.field}.{key}" if key else self.field
        return TaskError(f"{path} {what}", field=path, index=self.index, value=_value(value))

    def number(
        self,
        doc: Mapping[str, Any],
        key: str,
        *,
        positive: bool = False,
        default: float | None = None,
    ) -> float:
        if key not in doc:
            if default is not None:
                return default
            raise self.error(key, "is missing", None)
        return self._number(doc[key], key, positive)

    def _number(self, raw: Any, key: str, positive: bool) -> float:
        if not _is_number(raw):
            raise self.error(key, f"must be a number, got {_short(raw)}", raw)
        val = float(raw)
        if not math.isfinite(val):
            raise self.error(key, f"must be finite, got {raw!r}", raw)
        if positive and val <= 0.0:
            raise self.error(key, f"must be > 0, got {raw!r}", raw)
        return val

    def vector(
        self,
        doc: Mapping[str, Any],
        key: str,
        *,
        positive: bool = False,
        default: Vec3 | None = None,
    ) -> Vec3:
        if key not in doc:
            if default is not None:
                return default
            raise self.error(key, "is missing (3 numbers)", None)
        raw = doc[key]
        if not isinstance(raw, list | tuple) or len(raw) != 3:
            raise self.error(key, f"must be 3 numbers, got {_short(raw)}", raw)
        x, y, z = (self._number(v, f"{key}[{i}]", positive) for i, v in enumerate(raw))
        return (x, y, z)

    def mesh(
        self,
        doc: Mapping[str, Any],
        base_dir: str | os.PathLike[str] | None,
        meshes: Mapping[str, Mesh] | None,
        max_bytes: int,
        max_triangles: int,
    ) -> MeshShape:
        has_file, has_id = "file" in doc, "mesh_id" in doc
        if has_file == has_id:
            what = "both" if has_file else "neither"
            raise self.error("file", f"a mesh needs one of 'file' or 'mesh_id', got {what}", None)
        raw_scale = doc.get("scale", 1.0)
        if _is_number(raw_scale):
            s = self._number(raw_scale, "scale", True)
            scale: Vec3 = (s, s, s)
        else:
            scale = self.vector(doc, "scale", positive=True)
        convex = doc.get("convex", False)
        if not isinstance(convex, bool):
            raise self.error("convex", f"must be true or false, got {_short(convex)}", convex)
        if has_id:
            ref = doc["mesh_id"]
            if not isinstance(ref, str) or not ref:
                raise self.error("mesh_id", f"must be a mesh id (a string), got {_short(ref)}", ref)
            stored = (meshes or {}).get(ref)
            if stored is None:
                raise self.error("mesh_id", f"{ref!r} is not a stored mesh", ref)
            return MeshShape(stored, scale, ref, "mesh_id", convex)
        ref = doc["file"]
        if not isinstance(ref, str) or not ref.strip():
            raise self.error("file", f"must be a file path, got {_short(ref)}", ref)
        path = Path(ref)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        try:
            mesh = read_mesh(
                path,
                max_bytes=max_bytes,
                max_triangles=max_triangles,
                error=TaskError,
                field=f"{self.field}.file",
            )
        except TaskError as exc:
            raise TaskError(
                f"{self.field}.file: {exc.message}", field=exc.field, index=self.index, value=ref
            ) from None
        return MeshShape(mesh, scale, ref, "file", convex)
