"""Triangle meshes: reading and hardening STL (binary and ASCII) and OBJ files.

One idea: bytes in, a checked :class:`Mesh` (vertices and triangles) out. The parsers are our own,
small and bounded, written with numpy: a mesh comes from a user (a task's ``cell``, a URDF's
``<collision>``, a REST upload later) and must never crash, hang or exhaust the process. Every
problem is a :class:`~planner.exceptions.PlannerError` (the caller's class, default
:class:`~planner.exceptions.TaskError`) whose message names the file and the reason:

* the file is missing, unreadable or larger than ``max_bytes`` (default :data:`MAX_MESH_BYTES`);
* it is empty, or its format is not recognized (``.stl`` or ``.obj``, else sniffed);
* a binary STL whose header announces more triangles than the file holds (truncated), or more
  than ``max_triangles`` (default :data:`MAX_TRIANGLES`);
* an ASCII STL or OBJ line that is not numbers where numbers belong, a face index out of range;
* a non-finite vertex (NaN, inf), no triangle at all, or a mesh whose triangles all have zero
  area (a degenerate whole mesh). Individual zero-area triangles are dropped.

A mesh's :attr:`Mesh.id` is the SHA-256 of its bytes (content-addressed, for the REST store).
Building coal's collision geometry from a mesh (a BVH of its triangles, or its convex hull) is
:func:`mesh_geometry`; coal is imported only there.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError, TaskError
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    import coal

__all__ = [
    "MAX_MESH_BYTES",
    "MAX_TRIANGLES",
    "MESH_FORMATS",
    "Mesh",
    "mesh_from_bytes",
    "mesh_geometry",
    "read_mesh",
    "sniff_mesh_format",
]

MAX_MESH_BYTES = 50 * 1024 * 1024
"""Largest mesh file read, bytes (50 MB: a binary STL of a million triangles)."""

MAX_TRIANGLES = 1_000_000
"""Most triangles a mesh may have by default."""

MESH_FORMATS = ("stl", "obj")
"""Mesh formats read (by file suffix, else sniffed from the content)."""

_STL_HEADER = 84
_STL_RECORD = 50
_STL_DTYPE = np.dtype(
    [("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]
)  # 50 bytes per triangle, little-endian


@dataclass(frozen=True, slots=True, eq=False)
class Mesh:
    """A checked triangle mesh, in the units of its file (scaled when it is placed).

    Attributes
    ----------
    name
        Where it came from (a file path or an upload's name), for messages.
    vertices
        (n, 3) float64, finite, read-only.
    triangles
        (k, 3) int64 vertex indices, k ≥ 1, every triangle of nonzero area, read-only.
    id
        SHA-256 hex digest of the file's bytes.
    """

    name: str
    vertices: FloatArray = field(repr=False)
    triangles: IntArray = field(repr=False)
    id: str

    @property
    def n_triangles(self) -> int:
        """Number of triangles."""
        return int(self.triangles.shape[0])

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) corners of the axis-aligned box of the vertices that triangles use."""
        used = self.vertices[np.unique(self.triangles)]
        return used.min(axis=0), used.max(axis=0)

    def volume(self) -> float:
        """Signed volume enclosed by the triangles (divergence theorem), positive for a closed
        mesh with outward (counter-clockwise) triangles; meaningless for an open surface."""
        a, b, c = (self.vertices[self.triangles[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def read_mesh(
    path: str | os.PathLike[str],
    *,
    max_bytes: int = MAX_MESH_BYTES,
    max_triangles: int = MAX_TRIANGLES,
    error: type[PlannerError] = TaskError,
    field: str | None = None,
) -> Mesh:
    """Read an STL (binary or ASCII) or OBJ file into a checked :class:`Mesh`.

    Parameters
    ----------
    path
        The file. Its suffix (``.stl``, ``.obj``, any case) picks the format, else the content.
    max_bytes, max_triangles
        Bounds of the file size and of the triangle count.
    error, field
        Class and ``field`` of the errors raised (the caller's field path, e.g. ``cell[2].file``).

    Raises
    ------
    PlannerError
        Of class ``error``, naming the file and the reason (see the module docstring).
    """
    p = Path(path)
    where = str(p)
    try:
        size = p.stat().st_size
        if not p.is_file():
            raise _fail(error, where, "is not a file", field)
    except OSError as exc:
        raise _fail(error, where, f"cannot be read ({exc.strerror or exc})", field) from None
    if size > max_bytes:
        raise _fail(error, where, f"is {size} bytes, more than the {max_bytes} allowed", field)
    try:
        data = p.read_bytes()[: max_bytes + 1]
    except OSError as exc:
        raise _fail(error, where, f"cannot be read ({exc.strerror or exc})", field) from None
    fmt = p.suffix.lower().lstrip(".")
    return mesh_from_bytes(
        data,
        where,
        fmt=fmt if fmt in MESH_FORMATS else None,
        max_bytes=max_bytes,
        max_triangles=max_triangles,
        error=error,
        field=field,
    )


def mesh_from_bytes(
    data: bytes,
    name: str,
    *,
    fmt: str | None = None,
    max_bytes: int = MAX_MESH_BYTES,
    max_triangles: int = MAX_TRIANGLES,
    error: type[PlannerError] = TaskError,
    field: str | None = None,
) -> Mesh:
    """A checked :class:`Mesh` from the bytes of an STL or OBJ file (an upload).

    ``fmt`` is ``"stl"`` or ``"obj"``, or None to sniff it (binary STL by its exact size, ASCII
    STL by ``solid``/``facet``, OBJ by ``v``/``f`` lines). The mesh's id is the SHA-256 of
    ``data``. Raises like :func:`read_mesh`.
    """
    if fmt is not None and fmt not in MESH_FORMATS:
        raise _fail(error, name, f"format {fmt!r} is not one of {', '.join(MESH_FORMATS)}", field)
    if len(data) > max_bytes:
        raise _fail(error, name, f"is {len(data)} bytes, more than the {max_bytes} allowed", field)
    if not data.strip():
        raise _fail(error, name, "is empty", field)
    fmt = fmt or _sniff(data)
    if fmt is None:
        raise _fail(error, name, "is neither an STL nor an OBJ mesh", field)
    try:
        if fmt == "stl":
            vertices, triangles = _parse_stl(data, max_triangles)
        else:
            vertices, triangles = _parse_obj(data, max_triangles)
        vertices, triangles = _checked(vertices, triangles)
    except _MeshProblemError as exc:
        raise _fail(error, name, str(exc), field) from None
    vertices.setflags(write=False)
    triangles.setflags(write=False)
    return Mesh(name, vertices, triangles, hashlib.sha256(data).hexdigest())


def sniff_mesh_format(data: bytes) -> str | None:
    """The format (``"stl"`` or ``"obj"``) :func:`mesh_from_bytes` reads ``data`` as when it
    is not told, or None when it recognizes neither."""
    return _sniff(data)


def mesh_geometry(
    mesh: Mesh, scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *, convex: bool = False
) -> coal.CollisionGeometry:
    """coal's collision geometry of ``mesh`` scaled per axis: a ``BVHModelOBBRSS`` of its
    triangles (a surface: a body entirely inside it is not in contact with it), or with
    ``convex`` its convex hull as a ``coal.Convex`` (a solid; needs scipy's qhull)."""
    import coal

    vertices = np.ascontiguousarray(mesh.vertices * np.asarray(scale, dtype=float))
    if convex:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(vertices)
        points = vertices[hull.vertices]
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[hull.vertices] = np.arange(len(hull.vertices))
        tris = coal.StdVec_Triangle()
        for simplex, eq in zip(hull.simplices, hull.equations, strict=True):
            a, b, c = (vertices[i] for i in simplex)
            if np.dot(np.cross(b - a, c - a), eq[:3]) < 0.0:  # outward, counter-clockwise
                simplex = simplex[[0, 2, 1]]
            tris.append(coal.Triangle(*(int(remap[i]) for i in simplex)))
        return coal.Convex(_vec3s(points), tris)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(mesh.n_triangles, len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(np.ascontiguousarray(mesh.triangles))
    bvh.endModel()
    return bvh


# --------------------------------------------------------------------------------------------


class _MeshProblemError(Exception):
    """A parse problem, turned into the caller's error class with the file's name."""


def _fail(error: type[PlannerError], where: str, reason: str, field: str | None) -> PlannerError:
    return error(f"mesh {where!r} {reason}", field=field, value=where)


def _vec3s(points: FloatArray) -> Any:
    import coal

    out = coal.StdVec_Vec3s()
    out.extend(np.asarray(p, dtype=float) for p in points)
    return out


def _sniff(data: bytes) -> str | None:
    if len(data) >= _STL_HEADER:
        count = int.from_bytes(data[80:84], "little")
        if len(data) == _STL_HEADER + _STL_RECORD * count:
            return "stl"
    head = data[:4096].lstrip().lower()
    if head.startswith(b"solid") or b"facet" in head:
        return "stl"
    if re.search(rb"(^|\n)\s*(v|f)\s", head):
        return "obj"
    if len(data) >= _STL_HEADER and not _is_text(data[:4096]):
        return "stl"  # binary: let the STL reader say what is wrong with it
    return None


def _is_text(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return b"\x00" not in data


def _parse_stl(data: bytes, max_triangles: int) -> tuple[FloatArray, IntArray]:
    """STL: binary when its size matches its header's count (or it is not text), else ASCII."""
    head = data[:4096].lstrip().lower()
    binary_size = (
        _STL_HEADER + _STL_RECORD * int.from_bytes(data[80:84], "little")
        if len(data) >= _STL_HEADER
        else -1
    )
    if len(data) == binary_size or not (head.startswith(b"solid") and _is_text(data[:4096])):
        return _parse_binary_stl(data, max_triangles)
    return _parse_ascii_stl(data, max_triangles)


def _parse_binary_stl(data: bytes, max_triangles: int) -> tuple[FloatArray, IntArray]:
    if len(data) < _STL_HEADER:
        raise _MeshProblemError(f"is a truncated binary STL ({len(data)} bytes, the header is 84)")
    count = int.from_bytes(data[80:84], "little")
    if count > max_triangles:
        raise _MeshProblemError(
            f"announces {count} triangles, more than the {max_triangles} allowed"
        )
    need = _STL_HEADER + _STL_RECORD * count
    if len(data) < need:
        raise _MeshProblemError(
            f"is a truncated binary STL: its header announces {count} triangles "
            f"({need} bytes), the file has {len(data)} bytes"
        )
    records = np.frombuffer(data, dtype=_STL_DTYPE, count=count, offset=_STL_HEADER)
    vertices = records["v"].reshape(-1, 3).astype(np.float64)
    return vertices, np.arange(3 * count, dtype=np.int64).reshape(-1, 3)


_FLOAT = rb"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|nan|inf(?:inity)?)"
_VERTEX_RE = re.compile(
    rb"^[ \t]*vertex[ \t]+(%s)[ \t]+(%s)[ \t]+(%s)[ \t]*\r?$" % (_FLOAT, _FLOAT, _FLOAT),
    re.MULTILINE | re.IGNORECASE,
)


def _parse_ascii_stl(data: bytes, max_triangles: int) -> tuple[FloatArray, IntArray]:
    coords: list[bytes] = []
    n_vertex_lines = 0
    for m in _VERTEX_RE.finditer(data):
        n_vertex_lines += 1
        if n_vertex_lines > 3 * max_triangles:
            raise _MeshProblemError(f"has more than the {max_triangles} triangles allowed")
        coords.extend(m.groups())
    # Every 'vertex' token must have been a well-formed line (a garbled one is an error).
    stated = len(re.findall(rb"^\s*vertex\b", data, re.MULTILINE | re.IGNORECASE))
    if stated != n_vertex_lines:
        line = _first_bad_line(data, rb"vertex")
        raise _MeshProblemError(f"has a malformed ASCII STL vertex line: {line!r}")
    if n_vertex_lines == 0:
        raise _MeshProblemError("has no triangle (no 'vertex' line in an ASCII STL)")
    if n_vertex_lines % 3:
        raise _MeshProblemError(f"has {n_vertex_lines} vertex lines, not a multiple of 3")
    vertices = _floats(coords).reshape(-1, 3)
    return vertices, np.arange(len(vertices), dtype=np.int64).reshape(-1, 3)


def _first_bad_line(data: bytes, keyword: bytes) -> str:
    for line in data.splitlines():
        parts = line.split()
        if not parts or parts[0].lower() != keyword:
            continue
        if len(parts) != 4 or not all(re.fullmatch(_FLOAT, p, re.IGNORECASE) for p in parts[1:]):
            return line[:120].decode("utf-8", "replace")
    return ""


def _floats(tokens: list[bytes]) -> FloatArray:
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not re.fullmatch(_FLOAT, t, re.IGNORECASE))
        raise _MeshProblemError(f"has a coordinate that is not a number: {bad[:40]!r}") from None


def _parse_obj(data: bytes, max_triangles: int) -> tuple[FloatArray, IntArray]:
    coords: list[bytes] = []
    faces: list[list[int]] = []
    n_vertices = 0
    for lineno, raw in enumerate(data.splitlines(), start=1):
        parts = raw.split()
        if not parts:
            continue
        key = parts[0]
        if key == b"v":
            if len(parts) < 4:
                raise _MeshProblemError(
                    f"line {lineno}: a vertex needs 3 coordinates: {raw[:80]!r}"
                )
            coords.extend(parts[1:4])
            n_vertices += 1
        elif key == b"f":
            if len(parts) < 4:
                raise _MeshProblemError(f"line {lineno}: a face needs 3 vertices: {raw[:80]!r}")
            idx: list[int] = []
            for token in parts[1:]:
                head = token.split(b"/", 1)[0]
                try:
                    i = int(head)
                except ValueError:
                    raise _MeshProblemError(
                        f"line {lineno}: face index {token[:40]!r} is not an integer"
                    ) from None
                i = i - 1 if i > 0 else n_vertices + i  # 1-based, negative = relative
                if i < 0 or i >= n_vertices or head in (b"0", b"-0"):
                    raise _MeshProblemError(
                        f"line {lineno}: face index {int(head)} refers to no vertex "
                        f"({n_vertices} defined so far)"
                    )
                idx.append(i)
            # a polygon becomes a fan of triangles
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
            if len(faces) > max_triangles:
                raise _MeshProblemError(f"has more than the {max_triangles} triangles allowed")
        elif key.startswith(b"#") or key.isalpha() or key in (b"vn", b"vt", b"vp"):
            continue  # comments, normals, texture coordinates, groups, materials: ignored
        else:
            raise _MeshProblemError(f"line {lineno} is not OBJ: {raw[:80]!r}")
    if not faces:
        raise _MeshProblemError("has no triangle (no 'f' line in an OBJ)")
    vertices = _floats(coords).reshape(-1, 3)
    return vertices, np.array(faces, dtype=np.int64).reshape(-1, 3)


def _checked(vertices: FloatArray, triangles: IntArray) -> tuple[FloatArray, IntArray]:
    """Finite vertices (of the ones triangles use), degenerate triangles dropped, some left."""
    if triangles.shape[0] == 0:
        raise _MeshProblemError("has no triangle")
    used = np.unique(triangles)
    bad = ~np.isfinite(vertices[used]).all(axis=1)
    if bad.any():
        i = int(used[np.argmax(bad)])
        raise _MeshProblemError(f"has a non-finite vertex {i}: {vertices[i].tolist()}")
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    extent = float(np.ptp(vertices[used], axis=0).max())
    keep = area2 > (1e-12 * extent * extent if extent > 0 else math.inf)
    if not keep.any():
        raise _MeshProblemError(
            f"is degenerate: all its {triangles.shape[0]} triangles have zero area"
        )
    return vertices, np.ascontiguousarray(triangles[keep])
