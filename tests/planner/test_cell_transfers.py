"""Collision-free transfers of cell tasks (issue 22, section 3): the transfer search with
collision as a constraint (:func:`planner.timing.transfer.optimize_transfer` with a
:class:`~planner.cell.pairs.PairCollision`), failures naming the bodies, and the pair keys."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from planner.cell.clearance import CollisionWorld
from planner.cell.pairs import CollisionSpec, EndContact, PairCollision
from planner.cell.robot_geometry import robot_geometry
from planner.cell.shapes import Box, CellObject, Sphere
from planner.kinematics.robot import load_builtin_robot
from planner.matrix.fill import compute_pair, pair_key
from planner.timing.transfer import TransferParams, TransferResult, optimize_transfer

PARAMS = TransferParams(max_evaluations=200)


def _tool() -> tuple[CellObject, ...]:
    return (CellObject("tip", Sphere(0.03)),)


def _spec(cell: tuple[CellObject, ...], margin: float = 0.005) -> CollisionSpec:
    robot = load_builtin_robot("arm3")
    geometry = robot_geometry(robot, tool_geometry=_tool())
    world = CollisionWorld(geometry, cell, margin=margin)
    return CollisionSpec.from_world(
        world,
        tool_geometry=_tool(),
        package_dirs=(),
        srdf=None,
        self_collision=True,
        contact_radius=2 * margin,
    )


QA = np.array([-0.6, 0.3, -1.2])
QB = np.array([0.6, 0.3, -1.2])


def _box_between() -> tuple[CellObject, ...]:
    """A box on the straight joint line's tool path (the tool sweeps an arc at this height)."""
    from planner.kinematics.tool import forward_position

    robot = load_builtin_robot("arm3")
    mid = forward_position(robot, 0.5 * (QA + QB))
    xyz = tuple(float(v) for v in mid)
    return (CellObject("block", Box((0.12, 0.12, 0.12)), xyz),)


def _dense_min_clearance(spec: CollisionSpec, res: TransferResult, dt: float = 1e-4) -> float:
    """The smallest distance over every pair at the trajectory sampled every ``dt`` s."""
    world, _ = spec.world()
    traj = res.timing.trajectory
    q = traj.sample(dt).q
    return float(world.clearance(q).distance.min())


def test_line_through_a_box_becomes_a_clear_transfer() -> None:
    """A pair whose straight line (and unconstrained optimum) cuts through a box gets a
    transfer that an independent dense check (every 1e-4 s of its trajectory) finds clear of
    the box by the margin (5 mm, tolerance 1e-6 m for coal's GJK)."""
    spec = _spec(_box_between())
    world, _ = spec.world()
    robot = spec.robot
    line = np.linspace(QA, QB, 50)
    assert world.clearance(line).distance.min() < 0.0  # the line goes through the box
    res = optimize_transfer(robot, QA, QB, PARAMS, collision=PairCollision(spec))
    assert res.ok, res.message
    assert math.isfinite(res.duration_s)
    assert _dense_min_clearance(spec, res) > spec.margin - 1e-6


def test_enclosed_target_fails_with_reason_collision_and_bodies() -> None:
    """A target whose tool position lies inside a box (no end contact allowed) has no clear
    path: the pair is FAILED, its message starts with ``collision`` and names the bodies."""
    from planner.kinematics.tool import forward_position

    robot = load_builtin_robot("arm3")
    tip = tuple(float(v) for v in forward_position(robot, QB))
    spec = _spec((CellObject("cage", Box((0.3, 0.3, 0.3)), tip),))
    out = compute_pair(robot, QA, QB, PARAMS, collision=PairCollision(spec))
    assert out.status == "failed"
    assert out.message.startswith("collision")
    assert "cage" in out.message and ("tip" in out.message or "tool" in out.message)


def test_pair_keys_with_and_without_the_cell() -> None:
    """The key of a cell-less pair is the one it always was (no collision part); with a cell it
    differs, changes with the margin, the cell and the ends, and is stable otherwise (the same
    content, rebuilt, gives the same key; so does a spec that went through pickle)."""
    robot = load_builtin_robot("arm3")
    plain = pair_key(robot, QA, QB, PARAMS)
    assert plain == pair_key(robot, QA, QB, PARAMS, collision=None)
    spec = _spec(_box_between())
    k1 = pair_key(robot, QA, QB, PARAMS, collision=PairCollision(spec))
    assert k1 != plain
    assert k1 == pair_key(robot, QA, QB, PARAMS, collision=PairCollision(_spec(_box_between())))
    again = pickle.loads(pickle.dumps(PairCollision(spec)))
    assert pair_key(robot, QA, QB, PARAMS, collision=again) == k1
    assert (
        pair_key(robot, QA, QB, PARAMS, collision=PairCollision(_spec(_box_between(), 0.01))) != k1
    )
    end = EndContact("block", (0.5, 0.0, 0.5), (0.0, 0.1, 0.0))
    assert pair_key(robot, QA, QB, PARAMS, collision=PairCollision(spec, None, end)) != k1
    other = (CellObject("block", Box((0.1, 0.12, 0.12)), _box_between()[0].xyz),)
    assert pair_key(robot, QA, QB, PARAMS, collision=PairCollision(_spec(other))) != k1


def test_a_clear_pair_keeps_its_unconstrained_transfer() -> None:
    """A pair the cell does not touch gets exactly the transfer of the search without the cell
    (same duration to 1e-12 s and parameters), so the cell costs it only the exact check."""
    robot = load_builtin_robot("arm3")
    far = (CellObject("far", Box((0.1, 0.1, 0.1)), (-1.5, -1.5, 0.0)),)
    spec = _spec(far)
    free = optimize_transfer(robot, QA, QB, PARAMS)
    res = optimize_transfer(robot, QA, QB, PARAMS, collision=PairCollision(spec))
    assert res.ok
    assert res.duration_s == pytest.approx(free.duration_s, abs=1e-12)
    np.testing.assert_array_equal(res.params, free.params)


def test_fill_lists_a_collision_failure_and_a_rebuilt_world_agrees() -> None:
    """Through the matrix fill (the plan's path), the enclosed target's pairs are in
    ``matrix.failures`` with reason ``collision`` in both directions while the pair clear of
    the cage is finite; a spec that went through pickle, with this process's world cache
    emptied (as in a fresh worker), rebuilds a world with the same pairs and distances
    (to 1e-5 m: coal's GJK tolerance, its warm start differs between worlds)."""
    from planner.cell import pairs as pairs_mod
    from planner.cell.pairs import MatrixCollision
    from planner.kinematics.tool import forward_position
    from planner.matrix.fill import fill_transfer_matrix

    robot = load_builtin_robot("arm3")
    tip = tuple(float(v) for v in forward_position(robot, QB))
    spec = _spec((CellObject("cage", Box((0.3, 0.3, 0.3)), tip),))
    qc = np.array([-0.6, 0.5, -1.0])
    q = np.vstack([QA, QB, qc])
    m = fill_transfer_matrix(robot, q, PARAMS, collision=MatrixCollision(spec, (None, None, None)))
    failed = {(i, j): why for i, j, why in m.failures}
    assert set(failed) == {(0, 1), (1, 0), (1, 2), (2, 1)}
    assert all(why.startswith("collision") and "cage" in why for why in failed.values())
    assert math.isfinite(m.duration_s[0, 2]) and math.isfinite(m.duration_s[2, 0])

    world, tool = spec.world()
    blob = pickle.dumps(PairCollision(spec))
    saved = dict(pairs_mod._WORLD_CACHE)
    pairs_mod._WORLD_CACHE.clear()
    try:
        again = pickle.loads(blob)
        rebuilt, tool2 = again.spec.world()
        assert rebuilt is not world
        assert rebuilt.pairs == world.pairs and tool2 == tool
        np.testing.assert_allclose(rebuilt.distances(q), world.distances(q), atol=1e-5)
    finally:
        pairs_mod._WORLD_CACHE.clear()
        pairs_mod._WORLD_CACHE.update(saved)
