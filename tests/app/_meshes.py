"""Mesh files and mesh bundles for the mesh tests, built in memory (no committed files)."""

from __future__ import annotations

import io
import re
import struct
import tarfile
import zipfile
from collections.abc import Sequence
from pathlib import Path

from tests.helpers import vendor_urdf

__all__ = [
    "UR5_URDF",
    "ascii_stl",
    "binary_stl",
    "box_triangles",
    "obj_text",
    "ur5_bundle_files",
    "ur5_collision_files",
    "ur5_tar_gz",
    "ur5_zip",
    "zip_of",
]

UR5_URDF = "ur_description/urdf/ur5_robot.urdf"
_PACKAGE = re.compile(r'filename="package://([^"]+)"')


def box_triangles(
    size: Sequence[float] = (0.1, 0.1, 0.1),
) -> list[tuple[tuple[float, float, float], ...]]:
    """The 12 outward triangles of a box centred on the origin (full edge lengths ``size``)."""
    hx, hy, hz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    faces = [(0, 1, 2), (1, 3, 2), (4, 6, 5), (5, 6, 7), (0, 4, 1), (1, 4, 5),
             (2, 3, 6), (3, 7, 6), (0, 2, 4), (2, 6, 4), (1, 5, 3), (3, 5, 7)]  # fmt: skip
    return [tuple(v[i] for i in f) for f in faces]


def binary_stl(
    triangles: Sequence[Sequence[Sequence[float]]] | None = None, *, count: int | None = None
) -> bytes:
    """A binary STL of ``triangles`` (default: a 0.1 m box); ``count`` overrides the header's
    triangle count (a lie)."""
    tris = box_triangles() if triangles is None else triangles
    out = bytearray(b"cycletime test".ljust(80, b" "))
    out += struct.pack("<I", len(tris) if count is None else count)
    for t in tris:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)
        for p in t:
            out += struct.pack("<3f", *p)
        out += b"\0\0"
    return bytes(out)


def ascii_stl(triangles: Sequence[Sequence[Sequence[float]]] | None = None) -> bytes:
    """An ASCII STL of ``triangles`` (default: a 0.1 m box)."""
    tris = box_triangles() if triangles is None else triangles
    lines = ["solid box"]
    for t in tris:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {p[0]!r} {p[1]!r} {p[2]!r}" for p in t]
        lines += ["    endloop", "  endfacet"]
    lines.append("endsolid box")
    return ("\n".join(lines) + "\n").encode()


def obj_text(size: Sequence[float] = (0.2, 0.1, 0.05)) -> bytes:
    """An OBJ box (8 vertices, 6 quads: 12 triangles)."""
    hx, hy, hz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    lines = ["# a box", *(f"v {x} {y} {z}" for x, y, z in v)]
    lines += [f"f {a} {b} {c} {d}" for a, b, c, d in quads]
    return ("\n".join(lines) + "\n").encode()


def ur5_collision_files() -> list[str]:
    """The ``package://`` paths (without the scheme) of the UR5's collision meshes."""
    text = vendor_urdf(UR5_URDF).read_text()
    return sorted({p for p in _PACKAGE.findall(text) if "/collision/" in p})


def ur5_bundle_files() -> dict[str, bytes]:
    """Archive path -> bytes of the UR5's collision meshes, as its package folder holds them
    (``example-robot-data/robots/ur_description/meshes/ur5/collision/base.stl`` ...)."""
    share = vendor_urdf(UR5_URDF).parents[4]  # .../share: holds example-robot-data/
    return {p: (share / p).read_bytes() for p in ur5_collision_files()}


def zip_of(files: dict[str, bytes], *, level: int = zipfile.ZIP_DEFLATED) -> bytes:
    """A zip archive of ``files`` (archive path -> bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", level) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


def ur5_zip(extra: dict[str, bytes] | None = None) -> bytes:
    """The UR5's collision meshes zipped (plus ``extra`` files)."""
    return zip_of({**ur5_bundle_files(), **(extra or {})})


def ur5_tar_gz() -> bytes:
    """The UR5's collision meshes as a .tar.gz."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as t:
        for name, data in ur5_bundle_files().items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            t.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def ur5_urdf_text() -> str:
    """The UR5 URDF text of example-robot-data."""
    return Path(vendor_urdf(UR5_URDF)).read_text()
