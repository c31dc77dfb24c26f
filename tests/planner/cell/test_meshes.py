"""Tests of planner.cell.meshes: the STL (binary, ASCII) and OBJ readers and their hardening.

The known geometry is a cube of edge 0.2 m centred at (0.1, 0.2, 0.3) in three files
(tests/data/cell/cube.stl, cube_ascii.stl, cube.obj): bounds within 1e-6 m (float32 in binary
STL), volume 0.008 m³ within 1e-6 m³.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.cell.meshes import Mesh, mesh_from_bytes, mesh_geometry, read_mesh
from planner.exceptions import RobotModelError, TaskError

DATA = Path(__file__).resolve().parents[2] / "data" / "cell"
CUBES = ("cube.stl", "cube_ascii.stl", "cube.obj")


def _binary_stl(triangles: np.ndarray, count: int | None = None, header: bytes = b"") -> bytes:
    """A binary STL of (k, 3, 3) triangles; ``count`` overrides the header's triangle count."""
    out = header.ljust(80, b" ")[:80] + struct.pack(
        "<I", len(triangles) if count is None else count
    )
    for tri in triangles:
        out += struct.pack("<12fH", 0, 0, 0, *np.ravel(tri), 0)
    return out


@pytest.mark.parametrize("name", CUBES)
def test_cube_bounds_volume_and_triangles(name: str) -> None:
    """Each format of the cube reads as 12 triangles with its bounds (1e-6 m) and its volume
    0.008 m³ (1e-6), outward triangles giving a positive volume."""
    mesh = read_mesh(DATA / name)
    assert mesh.n_triangles == 12
    lo, hi = mesh.bounds
    assert_allclose(lo, [0.0, 0.1, 0.2], atol=1e-6)
    assert_allclose(hi, [0.2, 0.3, 0.4], atol=1e-6)
    assert mesh.volume() == pytest.approx(0.008, abs=1e-6)
    assert mesh.id == hashlib.sha256((DATA / name).read_bytes()).hexdigest()
    assert not mesh.vertices.flags.writeable and not mesh.triangles.flags.writeable


def test_binary_stl_whose_header_starts_with_solid() -> None:
    """A binary STL whose 80-byte header begins with 'solid' is read as binary (its size
    matches its triangle count), not as ASCII (the test file's header does so)."""
    assert (DATA / "cube.stl").read_bytes().startswith(b"solid")
    assert read_mesh(DATA / "cube.stl").n_triangles == 12


def test_mesh_from_bytes_sniffs_the_format_and_is_content_addressed() -> None:
    """Without a suffix the format is sniffed; the id is the SHA-256 of the bytes, equal for
    equal bytes whatever the name."""
    for name in CUBES:
        data = (DATA / name).read_bytes()
        a = mesh_from_bytes(data, "upload")
        b = mesh_from_bytes(data, "other name")
        assert a.n_triangles == 12 and a.id == b.id == hashlib.sha256(data).hexdigest()


def test_obj_polygons_negative_indices_and_ignored_lines() -> None:
    """OBJ quads become triangle fans; negative (relative) indices, v/vt/vn face tokens,
    comments, groups and normals are handled (the capsule arm's hand.obj uses negative ones)."""
    mesh = read_mesh(DATA / "capsule_arm" / "meshes" / "hand.obj")
    assert mesh.n_triangles == 12
    assert mesh.volume() == pytest.approx(0.008, abs=1e-9)
    text = (
        b"# c\no x\ng g\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
        b"usemtl m\ns 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\n"
    )
    assert mesh_from_bytes(text, "quad.obj", fmt="obj").n_triangles == 2


def test_degenerate_triangles_are_dropped() -> None:
    """A zero-area triangle among good ones is dropped; the rest is kept."""
    good = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], dtype=float)
    flat = np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0]]], dtype=float)
    mesh = mesh_from_bytes(_binary_stl(np.concatenate([good, flat])), "m.stl", fmt="stl")
    assert mesh.n_triangles == 1


@pytest.mark.parametrize(
    ("data", "fmt", "reason"),
    [
        (b"", None, "is empty"),
        (b"   \n\t ", "stl", "is empty"),
        (b"hello world, this is not a mesh\n" * 4, None, "neither an STL nor an OBJ"),
        (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\n", "stl", "malformed"),
        (b"solid x\nendsolid x\n", "stl", "no triangle"),
        (b"solid x\n" + b"vertex 0 0 0\n" * 4, "stl", "not a multiple of 3"),
        (b"v 0 0 0\nv 1 0 0\nf 1 2 3\n", "obj", "refers to no vertex"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "obj", "not an integer"),
        (b"v 0 0\nf 1 2 3\n", "obj", "needs 3 coordinates"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "obj", "no triangle"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n%%% garbage\n", "obj", "is not OBJ"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "obj", "refers to no vertex"),
        (b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "obj", "degenerate"),
        (b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj", "non-finite vertex"),
        (b"solid x\nvertex 0 0 0\nvertex inf 0 0\nvertex 0 1 0\n", "stl", "non-finite vertex"),
        (b"\x00\x01" * 30, "stl", "truncated binary STL"),
    ],
)
def test_hostile_bytes(data: bytes, fmt: str | None, reason: str) -> None:
    """Empty, garbage, malformed, out-of-range, non-finite and degenerate meshes are a
    TaskError naming the mesh and the reason."""
    with pytest.raises(TaskError, match=reason) as info:
        mesh_from_bytes(data, "upload.bin", fmt=fmt)
    assert "'upload.bin'" in info.value.message and info.value.value == "upload.bin"


def test_binary_stl_nan_vertex() -> None:
    """A NaN coordinate in a binary STL is refused, naming the vertex."""
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, np.nan]]], dtype=float)
    with pytest.raises(TaskError, match="non-finite vertex 2"):
        mesh_from_bytes(_binary_stl(tri), "nan.stl", fmt="stl")


def test_truncated_binary_stl() -> None:
    """A binary STL cut short of its header's triangle count says how many bytes it needed."""
    data = (DATA / "cube.stl").read_bytes()[:-7]
    with pytest.raises(
        TaskError,
        match=r"truncated binary STL: its header announces 12 triangles \(684 bytes\), "
        r"the file has 677",
    ):
        mesh_from_bytes(data, "cut.stl", fmt="stl")


def test_huge_triangle_count_in_a_short_file_is_refused_before_allocating() -> None:
    """A 134-byte file whose header announces 4e9 triangles is refused at once by the triangle
    bound (nothing of that size is allocated), and under a larger bound as truncated."""
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], dtype=float)
    data = _binary_stl(tri, count=4_000_000_000)
    with pytest.raises(TaskError, match="announces 4000000000 triangles, more than the 1000000"):
        mesh_from_bytes(data, "bomb.stl")
    with pytest.raises(TaskError, match="truncated"):
        mesh_from_bytes(data, "bomb.stl", max_triangles=2**33)


def test_size_and_triangle_bounds(tmp_path: Path) -> None:
    """A file above max_bytes and a mesh above max_triangles are refused, naming the bound;
    the error class and field are the caller's."""
    path = tmp_path / "big.stl"
    path.write_bytes((DATA / "cube.stl").read_bytes())
    with pytest.raises(TaskError, match="684 bytes, more than the 100 allowed"):
        read_mesh(path, max_bytes=100)
    with pytest.raises(RobotModelError, match="more than the 10 triangles allowed") as info:
        read_mesh(DATA / "cube_ascii.stl", max_triangles=10, error=RobotModelError, field="x.file")
    assert info.value.field == "x.file"
    with pytest.raises(TaskError, match="more than the 5 triangles allowed"):
        read_mesh(DATA / "cube.obj", max_triangles=5)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    """A missing file and a directory are refused, naming the path."""
    with pytest.raises(TaskError, match="cannot be read") as info:
        read_mesh(tmp_path / "nope.stl")
    assert "nope.stl" in info.value.message
    with pytest.raises(TaskError, match="is not a file"):
        read_mesh(tmp_path)


def test_unknown_format_name() -> None:
    """An explicit format other than stl/obj is refused."""
    with pytest.raises(TaskError, match="format 'dae'"):
        mesh_from_bytes(b"x", "a.dae", fmt="dae")


def test_bvh_and_convex_geometry_distances() -> None:
    """The cube's BVH and its convex hull give the same distance to a sphere outside it
    (0.1 m from the face minus the radius 0.05, within 1e-6 m); the hull has 8 points."""
    import coal

    mesh: Mesh = read_mesh(DATA / "cube.obj")
    sphere = coal.Sphere(0.05)
    eye = np.eye(3)
    for convex in (False, True):
        geom = mesh_geometry(mesh, convex=convex)
        res = coal.DistanceResult()
        d = coal.distance(
            geom,
            coal.Transform3s(eye, np.zeros(3)),
            sphere,
            coal.Transform3s(eye, np.array([0.1, 0.2, 0.5])),
            coal.DistanceRequest(),
            res,
        )
        assert d == pytest.approx(0.05, abs=1e-6)
    assert mesh_geometry(mesh, convex=True).num_points == 8
    scaled = mesh_geometry(mesh, (2.0, 2.0, 2.0))
    assert np.asarray(scaled.vertices()).max() == pytest.approx(0.8, abs=1e-9)
