"""Tests of planner.cell.shapes: the task document's ``cell`` objects and ``tool_geometry``.

Poses follow URDF (rpy fixed-axis, R = Rz Ry Rx); rotations are compared within 1e-12.
Distances through coal are checked against analytic values within 1e-6 m.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.cell.meshes import read_mesh
from planner.cell.shapes import (
    Box,
    CellObject,
    Halfspace,
    MeshShape,
    cell_from_dict,
    rpy_matrix,
    tool_geometry_from_dict,
)
from planner.exceptions import TaskError

DATA = Path(__file__).resolve().parents[2] / "data" / "cell"

ALL = [
    {
        "name": "panel",
        "type": "box",
        "size": [0.7, 0.7, 0.054],
        "xyz": [0.85, 0, 0.45],
        "rpy": [-1.5708, 0, -1.5708],
    },
    {"name": "ball", "type": "sphere", "radius": 0.1, "xyz": [1, 1, 1], "rpy": [0, 0, 0]},
    {
        "name": "post",
        "type": "cylinder",
        "radius": 0.05,
        "length": 1.0,
        "xyz": [0, 1, 0.5],
        "rpy": [0, 0, 0],
    },
    {
        "name": "rail",
        "type": "capsule",
        "radius": 0.02,
        "length": 0.5,
        "xyz": [0, -1, 0.2],
        "rpy": [0, 1.5708, 0],
    },
    {
        "name": "floor",
        "type": "halfspace",
        "normal": [0, 0, 1],
        "offset": 0.0,
        "xyz": [0, 0, 0],
        "rpy": [0, 0, 0],
    },
    {
        "name": "jig",
        "type": "mesh",
        "file": "cube.stl",
        "scale": 0.5,
        "xyz": [0.5, -0.4, 0.1],
        "rpy": [0, 0, 0],
    },
    {
        "name": "jig2",
        "type": "mesh",
        "file": "cube.obj",
        "scale": [1, 2, 3],
        "convex": True,
        "xyz": [0, 0, 0],
        "rpy": [0, 0, 0.3],
    },
]


def _distance(a: CellObject, b: CellObject) -> float:
    import coal

    return float(
        coal.distance(
            a.collision_object(),
            b.collision_object(),
            coal.DistanceRequest(),
            coal.DistanceResult(),
        )
    )


def test_rpy_is_urdf_fixed_axis() -> None:
    """rpy_matrix is Rz(yaw) Ry(pitch) Rx(roll), as pinocchio's rpyToMatrix."""
    import pinocchio as pin

    for rpy in ([0.3, -0.2, 1.1], [-1.5708, 0, -1.5708], [2.0, 1.0, -3.0]):
        assert_allclose(rpy_matrix(rpy), pin.rpy.rpyToMatrix(*rpy), atol=1e-12)


def test_every_shape_parses_and_round_trips() -> None:
    """All six types parse; as_dict() reads back to an equal object (same base_dir)."""
    objs = cell_from_dict(ALL, base_dir=DATA)
    assert [o.shape.type for o in objs] == [
        "box",
        "sphere",
        "cylinder",
        "capsule",
        "halfspace",
        "mesh",
        "mesh",
    ]
    again = cell_from_dict([o.as_dict() for o in objs], base_dir=DATA)
    for a, b in zip(objs, again, strict=True):
        assert a.as_dict() == b.as_dict()
        if not isinstance(a.shape, MeshShape):
            assert a == b
    assert objs[5].as_dict()["scale"] == 0.5 and objs[6].as_dict()["scale"] == [1, 2, 3]
    for o in objs:
        o.collision_object()  # every shape builds its coal object


def test_defaults_and_mesh_id() -> None:
    """xyz and rpy default to zeros; a mesh_id resolves in the given store."""
    mesh = read_mesh(DATA / "cube.obj")
    (obj,) = cell_from_dict(
        [{"name": "m", "type": "mesh", "mesh_id": mesh.id}], meshes={mesh.id: mesh}
    )
    assert obj.xyz == (0.0, 0.0, 0.0) and obj.rpy == (0.0, 0.0, 0.0)
    assert isinstance(obj.shape, MeshShape) and obj.shape.mesh is mesh
    assert obj.as_dict()["mesh_id"] == mesh.id


def test_sphere_vs_box_analytic() -> None:
    """A sphere facing a rotated box's face, edge and corner: the distance is the analytic
    point-to-box distance minus the radius (1e-6 m), and negative (the depth) inside."""
    box = CellObject("b", Box((0.4, 0.2, 0.1)), (1.0, 0.0, 0.5), (0.0, 0.0, 0.7))
    rot = rpy_matrix(box.rpy)
    half = np.array([0.2, 0.1, 0.05])
    for local in ([0.5, 0, 0], [0.3, 0.3, 0], [0.3, 0.2, 0.15], [0, 0, 0.3]):
        centre = np.asarray(box.xyz) + rot @ np.asarray(local)
        gap = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0))
        ball = cell_from_dict(
            [{"name": "s", "type": "sphere", "radius": 0.05, "xyz": centre.tolist()}]
        )[0]
        assert _distance(box, ball) == pytest.approx(gap - 0.05, abs=1e-6)
    inside = cell_from_dict(
        [{"name": "s", "type": "sphere", "radius": 0.03, "xyz": list(box.xyz)}]
    )[0]
    assert _distance(box, inside) == pytest.approx(-0.08, abs=1e-6)  # 0.05 half-height + 0.03


def test_halfspace_is_normal_dot_x_below_offset() -> None:
    """The halfspace is the solid normal·x ≤ offset (a non-unit normal is normalized, offset
    with it): a sphere above a table top at z = 0.8 is 0.8 - radius away within 1e-6 m."""
    (table,) = cell_from_dict(
        [{"name": "t", "type": "halfspace", "normal": [0, 0, 2], "offset": 1.6}]
    )
    assert isinstance(table.shape, Halfspace)
    (ball,) = cell_from_dict(
        [{"name": "s", "type": "sphere", "radius": 0.1, "xyz": [0.3, -2.0, 1.5]}]
    )
    assert _distance(table, ball) == pytest.approx(1.5 - 0.8 - 0.1, abs=1e-6)
    (tilted,) = cell_from_dict(
        [
            {
                "name": "t",
                "type": "halfspace",
                "normal": [0, 0, 1],
                "offset": 0.0,
                "xyz": [0, 0, 1.0],
                "rpy": [math.pi / 2, 0, 0],
            }
        ]
    )
    # rolled 90° about x the normal (0, 0, 1) becomes (0, -1, 0): the solid is y ≥ 0
    (b2,) = cell_from_dict([{"name": "s", "type": "sphere", "radius": 0.1, "xyz": [0, -0.5, 1]}])
    assert _distance(tilted, b2) == pytest.approx(0.4, abs=1e-6)


def test_scaled_mesh_box_distance() -> None:
    """A mesh cube (0.2 m at (0.1, 0.2, 0.3)) scaled 0.5 and moved: its face is where the
    scale puts it (1e-6 m)."""
    (jig,) = cell_from_dict(
        [{"name": "j", "type": "mesh", "file": "cube.stl", "scale": 0.5, "xyz": [1.0, 0.0, 0.0]}],
        base_dir=DATA,
    )
    # scaled cube spans x in [1.0, 1.1], y in [0.05, 0.15], z in [0.1, 0.2]
    (ball,) = cell_from_dict(
        [{"name": "s", "type": "sphere", "radius": 0.01, "xyz": [1.05, 0.1, 0.5]}]
    )
    assert _distance(jig, ball) == pytest.approx(0.5 - 0.2 - 0.01, abs=1e-6)


def test_tool_geometry_names_and_no_halfspace() -> None:
    """Tool shapes get default names tool<i>; a halfspace is not a tool shape."""
    tools = tool_geometry_from_dict(
        [
            {"type": "cylinder", "radius": 0.025, "length": 0.15, "xyz": [0, 0, -0.075]},
            {"name": "gun", "type": "box", "size": [0.1, 0.1, 0.1]},
        ]
    )
    assert [t.name for t in tools] == ["tool0", "gun"]
    with pytest.raises(TaskError, match="not a shape type") as info:
        tool_geometry_from_dict([{"type": "halfspace", "normal": [0, 0, 1], "offset": 0}])
    assert info.value.field == "robot.tool_geometry[0].type"


def _bad(i: int, **change: Any) -> list[dict[str, Any]]:
    doc = [dict(o) for o in ALL]
    doc[i].update(change)
    for k, v in list(doc[i].items()):
        if v is None:
            del doc[i][k]
    return doc


@pytest.mark.parametrize(
    ("doc", "field", "index", "value", "match"),
    [
        (_bad(0, size=[0.7, 0.0, 0.054]), "cell[0].size[1]", 0, 0.0, "must be > 0"),
        (_bad(0, size=[0.7, -1, 0.054]), "cell[0].size[1]", 0, -1, "must be > 0"),
        (_bad(0, size=[0.7, 0.7]), "cell[0].size", 0, None, "must be 3 numbers"),
        (_bad(0, size=None), "cell[0].size", 0, None, "is missing"),
        (_bad(1, radius=float("nan")), "cell[1].radius", 1, None, "must be finite"),
        (_bad(1, radius="0.1"), "cell[1].radius", 1, "0.1", "must be a number"),
        (_bad(1, radius=True), "cell[1].radius", 1, True, "must be a number"),
        (_bad(2, length=0), "cell[2].length", 2, 0, "must be > 0"),
        (_bad(3, xyz=[0, float("inf"), 0]), "cell[3].xyz[1]", 3, None, "must be finite"),
        (_bad(3, rpy=[0, 0]), "cell[3].rpy", 3, None, "must be 3 numbers"),
        (_bad(4, normal=[0, 0, 0]), "cell[4].normal", 4, None, "must not be zero"),
        (_bad(2, type="cylindre"), "cell[2].type", 2, "cylindre", "did you mean 'cylinder'"),
        (_bad(2, type=None), "cell[2].type", 2, None, "is missing"),
        (_bad(0, sise=[1, 1, 1]), "cell[0].sise", 0, "sise", "did you mean 'size'"),
        (_bad(0, radius=1.0), "cell[0].radius", 0, "radius", "not a key of a box"),
        (_bad(1, name="panel"), "cell[1].name", 1, "panel", "already the name of cell\\[0\\]"),
        (_bad(1, name=None), "cell[1].name", 1, None, "is missing"),
        (_bad(1, name=""), "cell[1].name", 1, "", "non-empty string"),
        (_bad(5, scale=0), "cell[5].scale", 5, 0, "must be > 0"),
        (_bad(5, scale=[1, 1, -1]), "cell[5].scale[2]", 5, None, "must be > 0"),
        (_bad(5, file="missing.stl"), "cell[5].file", 5, "missing.stl", "cannot be read"),
        (_bad(5, mesh_id="abc"), "cell[5].file", 5, None, "got both"),
        (_bad(5, file=None), "cell[5].file", 5, None, "got neither"),
        (_bad(5, file=None, mesh_id="abc"), "cell[5].mesh_id", 5, "abc", "not a stored mesh"),
        (_bad(6, convex="yes"), "cell[6].convex", 6, "yes", "true or false"),
        ([1], "cell[0]", 0, 1, "must be an object"),
    ],
)
def test_bad_input(doc: Any, field: str, index: int, value: Any, match: str) -> None:
    """Every bad input is a TaskError naming the field path, the object's index and the
    value, and the message quotes it."""
    with pytest.raises(TaskError, match=match) as info:
        cell_from_dict(doc, base_dir=DATA)
    err = info.value
    assert err.field == field and err.index == index
    if value is not None:
        assert err.value == value
    assert err.message.startswith(field) or field in err.message
    assert err.as_dict()["field"] == field


def test_not_a_list() -> None:
    """The cell must be a list."""
    with pytest.raises(TaskError, match="cell must be a list") as info:
        cell_from_dict({"name": "x"})
    assert info.value.field == "cell"


def test_import_does_not_load_coal() -> None:
    """Reading shapes and meshes loads neither coal nor pinocchio (they load on first use)."""
    import subprocess
    import sys

    code = (
        "import sys, planner.cell.shapes, planner.cell.meshes, planner.cell.clearance; "
        "print(sorted(m for m in ('coal', 'pinocchio') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
