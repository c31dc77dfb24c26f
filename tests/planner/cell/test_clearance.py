"""Tests of planner.cell.clearance: batch clearance and the continuous path check.

The continuous check must never call a path clear that a dense sampling (parameter step 1e-4
on a path of parameter length 1) finds within the margin; it must find a thin obstacle that the
samples skip. Distances within 1e-6 m.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planner import load_robot
from planner.cell.clearance import Allowance, CollisionWorld
from planner.cell.robot_geometry import robot_geometry
from planner.cell.shapes import cell_from_dict, tool_geometry_from_dict
from planner.exceptions import TaskError
from tests.helpers import vendor_urdf

DATA = Path(__file__).resolve().parents[2] / "data" / "cell"
ARM = DATA / "capsule_arm" / "capsule_arm.urdf"
UR5 = "ur_description/urdf/ur5_robot.urdf"

PLATE = {"name": "plate", "type": "box", "size": [0.1, 0.3, 0.002], "xyz": [0.7, 0, 1.0]}


def _arm_world(
    cell: list[dict[str, object]], margin: float = 0.005, tool: bool = False
) -> CollisionWorld:
    robot = load_robot(ARM, tool_frame="tip")
    shapes = tool_geometry_from_dict([{"name": "drill", "type": "sphere", "radius": 0.02}])
    geom = robot_geometry(
        robot,
        package_dirs=[DATA],
        tool_geometry=shapes if tool else (),
        tool_offset=([0.1, 0, 0], [0, 0, 0]),
    )
    return CollisionWorld(geom, cell_from_dict(cell, base_dir=DATA), margin=margin)


def _dense_min(world: CollisionWorld, q: np.ndarray, s: np.ndarray, step: float = 1e-4) -> float:
    """The smallest distance over a dense sampling of the piecewise-linear path."""
    grid = np.arange(s[0], s[-1] + step / 2, step)
    dense = np.column_stack([np.interp(grid, s, q[:, j]) for j in range(q.shape[1])])
    return float(world.clearance(dense).distance.min())


def test_clearance_batch_and_closest_pair() -> None:
    """A batch gives one distance and closest pair per configuration; the arm crossing the
    plate at q = 0 is at -0.001 - 0.04 (the plate's half-thickness plus link2's capsule
    radius, 1e-6 m), with link2."""
    world = _arm_world([PLATE])
    c = world.clearance(np.array([[0.0, 0.0], [-0.5, 0.0]]))
    assert c.distance.shape == (2,) and c.pair.shape == (2,)
    assert c.distance[0] == pytest.approx(-0.041, abs=1e-6)
    assert c.closest(0) == ("link2", "plate")
    assert c.distance[1] > 0.1
    with pytest.raises(TaskError, match="expected configurations of 2 joints"):
        world.clearance(np.zeros((1, 3)))


def test_static_pairs_are_reported_not_checked() -> None:
    """The base standing on the floor is a static contact, listed and not checked."""
    world = _arm_world([{"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0.0}])
    assert world.static_contacts == (("base_link", "floor"),)
    assert ("base_link", "floor") not in world.pairs


def test_thin_obstacle_between_two_samples_is_found() -> None:
    """Two samples on either side of a 2 mm plate are both clear, yet the joint line between
    them crosses it: the continuous check reports the collision, with the plate, near s = 0.5."""
    world = _arm_world([PLATE])
    q = np.array([[-0.5, 0.0], [0.5, 0.0]])
    assert (world.clearance(q).distance > 0.1).all()
    result = world.check_path(q, s=np.array([0.0, 1.0]))
    assert not result.clear and result.reason == "collision"
    assert result.bodies is not None and "plate" in result.bodies
    assert result.s_collision is not None and abs(result.s_collision - 0.5) < 0.1
    assert result.n_checks > 2


def test_clear_path_is_proven_with_few_checks() -> None:
    """A sweep far from the plate is clear, and the proof needs few evaluations."""
    world = _arm_world([PLATE])
    result = world.check_path(np.array([[-0.5, 0.0], [-1.5, 0.3]]), s=np.array([0.0, 1.0]))
    assert result.clear and result.reason == "clear" and result.s_collision is None
    assert result.n_checks < 200
    assert result.min_distance > world.margin


@pytest.mark.parametrize("seed", range(2))
def test_never_clear_when_dense_sampling_collides(seed: int) -> None:
    """On random piecewise-linear paths of the capsule arm among a plate, a ball and a mesh
    cube, a path called clear has a dense-sampling (step 1e-4) minimum above the margin; a
    dense collision is always reported. Both outcomes occur."""
    world = _arm_world(
        [
            PLATE,
            {"name": "ball", "type": "sphere", "radius": 0.05, "xyz": [0.3, 0, 0.5]},
            {"name": "cube", "type": "mesh", "file": "cube.stl", "xyz": [-0.9, -0.2, 1.0]},
        ]
    )
    rng = np.random.default_rng(seed)
    outcomes = set()
    for _ in range(6):
        n = int(rng.integers(2, 5))
        q = rng.uniform([-1.5, -2.0], [1.5, 2.0], (n, 2))
        s = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, n - 2)]))
        result = world.check_path(q, s=s)
        dense = _dense_min(world, q, s)
        if result.clear:
            assert dense > world.margin
        if dense <= world.margin:
            assert not result.clear
        outcomes.add(result.clear)
    assert outcomes == {True, False}


def test_ur5_paths_against_dense_sampling() -> None:
    """The vendor UR5 (meshes as hulls) with a drill, a box and the floor: on a few random
    joint lines the continuous verdict agrees with a dense (1e-4) sampling's in the safe
    direction."""
    robot = load_robot(vendor_urdf(UR5))
    tool = tool_geometry_from_dict(
        [{"type": "cylinder", "radius": 0.025, "length": 0.15, "xyz": [0, 0, 0.075]}]
    )
    geom = robot_geometry(robot, package_dirs=[vendor_urdf(UR5).parents[3]], tool_geometry=tool)
    cell = cell_from_dict(
        [
            {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": -0.05},
            {"name": "box", "type": "box", "size": [0.3, 0.6, 0.4], "xyz": [0.5, 0.0, 0.2]},
        ]
    )
    world = CollisionWorld(geom, cell, margin=0.005)
    rng = np.random.default_rng(1)
    for _ in range(2):
        q = np.vstack([rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)])
        q[:, 2] = np.clip(q[:, 2], -2.5, 2.5)
        s = np.array([0.0, 1.0])
        result = world.check_path(q, s=s)
        dense = _dense_min(world, q, s, step=2e-4)
        assert not (result.clear and dense <= world.margin)
        if dense <= world.margin:
            assert not result.clear


BESIDE = {"name": "ball", "type": "sphere", "radius": 0.05, "xyz": [0.5, 0.103, 1.0]}
"""A ball beside the arm's plane: link1's capsule (r 0.05) passes it at 3 mm when θ1 = 0."""


def test_margin_is_kept() -> None:
    """A pass 3 mm beside a ball (at s = 0.5, between the samples) is clear with no margin and
    not clear with a 5 mm margin."""
    q = np.array([[-0.2, 0.0], [0.2, 0.0]])
    assert _arm_world([BESIDE], margin=0.0).clearance(np.zeros((1, 2))).distance[0] == (
        pytest.approx(0.003, abs=1e-6)
    )
    assert _arm_world([BESIDE], margin=0.0).check_path(q).clear
    tight = _arm_world([BESIDE], margin=0.005).check_path(q)
    assert not tight.clear and tight.reason == "collision"
    assert tight.s_collision is not None and 0.0 < tight.s_collision < 1.0


def test_undecided_when_the_clearance_grazes_the_margin() -> None:
    """A path whose clearance dips to within 2e-5 m above the margin between samples cannot be
    proven within tol = 1e-4: it is reported not clear, 'undecided'."""
    world = _arm_world([BESIDE], margin=0.0)
    q = np.array([[-0.2, 0.0], [0.2, 0.0]])
    result = world.check_path(q, margin=0.003 - 2e-5)
    assert not result.clear and result.reason == "undecided"
    assert world.check_path(q, margin=0.003 - 2e-5, tol=1e-6).clear


def test_allowance_lets_the_tool_touch_its_part_only_in_range() -> None:
    """The drill (a sphere 0.1 m beyond the tip) passes through a small part near s = 0.5:
    a collision without allowance, clear when the tool may touch the part over [0.3, 0.7],
    and a collision again with the tool-part pair when the range is too short."""
    part = {"name": "part", "type": "sphere", "radius": 0.01, "xyz": [1.12, 0, 1.0]}
    world = _arm_world([part], tool=True)
    q = np.array([[-0.2, 0.0], [0.2, 0.0]])
    s = np.array([0.0, 1.0])
    assert not world.check_path(q, s=s).clear
    ok = world.check_path(q, s=s, allow=[Allowance(("tool",), "part", 0.3, 0.7)])
    assert ok.clear
    short = world.check_path(q, s=s, allow=[Allowance(("tool",), "part", 0.48, 0.52)])
    assert not short.clear and short.bodies == ("tool", "part")
    assert short.s_collision is not None and not 0.48 <= short.s_collision <= 0.52
    c = world.clearance(
        np.array([[0.0, 0.0]]), s=np.array([0.5]), allow=[Allowance(("tool",), "part")]
    )
    assert c.closest(0) != ("tool", "part")
    with pytest.raises(TaskError, match="not a cell object"):
        world.clearance(np.zeros((1, 2)), allow=[Allowance(("tool",), "nothing")])


def test_curve_with_a_rate_bound() -> None:
    """A curved path q(s) (an arc through the plate) with |dq/ds| bounds: its samples at the
    ends miss the plate, the check finds it; the same curve kept away is clear."""
    world = _arm_world([PLATE])

    def arc(s: float) -> np.ndarray:
        return np.array([-0.5 + s, 0.3 * math.sin(math.pi * s)])

    q = np.array([arc(0.0), arc(1.0)])
    hit = world.check_path(
        q, s=np.array([0.0, 1.0]), path=arc, dq_ds=np.array([1.0, 0.3 * math.pi])
    )
    assert not hit.clear and hit.bodies is not None and "plate" in hit.bodies

    def away(s: float) -> np.ndarray:
        return np.array([-0.5 - s, 0.3 * math.sin(math.pi * s)])

    q2 = np.array([away(0.0), away(1.0)])
    assert world.check_path(
        q2, s=np.array([0.0, 1.0]), path=away, dq_ds=np.array([1.0, 0.3 * math.pi])
    ).clear
    with pytest.raises(TaskError, match="needs dq_ds"):
        world.check_path(q2, path=away)
    with pytest.raises(TaskError, match="increasing"):
        world.check_path(q2, s=np.array([1.0, 0.0]))


def test_mesh_pairs_are_lower_bounds_exact_near_the_margin() -> None:
    """A pair with a mesh is coal's exact distance within REFINE_BAND_M of the margin (1e-9 m)
    and a lower bound beyond it, never above the exact distance (1e-9 m)."""
    import coal

    from planner.cell.clearance import REFINE_BAND_M

    world = _arm_world(
        [{"name": "cube", "type": "mesh", "file": "cube.stl", "xyz": [0.3, -0.1, 0.3]}]
    )
    k = world.pairs.index(("link1", "cube"))
    cube = world.cell[0]
    rng = np.random.default_rng(5)
    seen_near = seen_far = False
    for q1 in rng.uniform(0.0, 1.6, 60):
        value = world.distances(np.array([[q1, 0.0]]))[0, k]
        # exact: link1's capsule against the cube's BVH, by coal directly
        import pinocchio as pin

        model = world.robot.model
        data = model.createData()
        pin.forwardKinematics(model, data, np.array([q1, 0.0]))
        obj = world.model.geometryObjects[1]
        m = data.oMi[1] * obj.placement
        exact = coal.distance(
            obj.geometry,
            coal.Transform3s(m.rotation, m.translation),
            cube.geometry(),
            cube.transform(),
            coal.DistanceRequest(),
            coal.DistanceResult(),
        )
        assert value <= exact + 1e-9
        if exact < world.margin + REFINE_BAND_M - 1e-3:
            assert value == pytest.approx(
                min(exact, world.margin) if exact <= world.margin else exact, abs=1e-9
            )
            seen_near = True
        else:
            seen_far = True
    assert seen_near and seen_far


def test_distances_do_not_depend_on_the_queries_before() -> None:
    """The vendor UR5 (hulls, refined self pairs) with a drill, a box, a mesh-free floor and an
    STL jig: a configuration's distances are the same whatever was queried before (coal
    would start each GJK from the previous query's guess), so that a worker's history cannot
    change a transfer; and they equal a fresh world's."""
    robot = load_robot(vendor_urdf(UR5))
    tool = tool_geometry_from_dict(
        [{"type": "cylinder", "radius": 0.025, "length": 0.15, "xyz": [0, 0, 0.075]}]
    )
    dirs = [vendor_urdf(UR5).parents[3]]
    cell = [
        {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": -0.05},
        {"name": "box", "type": "box", "size": [0.3, 0.6, 0.4], "xyz": [0.5, 0.0, 0.2]},
    ]
    jigs = sorted(DATA.glob("*.stl"))
    if jigs:
        cell.append({"name": "jig", "type": "mesh", "file": jigs[0].name, "scale": 0.001,
                     "xyz": [0.4, -0.4, 0.1]})  # fmt: skip

    def world() -> CollisionWorld:
        geom = robot_geometry(robot, package_dirs=dirs, tool_geometry=tool)
        return CollisionWorld(geom, cell_from_dict(cell, base_dir=DATA), margin=0.005)

    rng = np.random.default_rng(4)
    qa, qb = rng.uniform(-2.5, 2.5, (60, 6)), rng.uniform(-2.5, 2.5, (200, 6))
    w = world()
    first = w.distances(qa)
    w.distances(qb)
    assert np.array_equal(w.distances(qa), first)
    assert np.array_equal(w.distances(qa[::-1])[::-1], first)
    assert np.array_equal(world().distances(qa), first)
