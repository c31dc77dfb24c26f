"""Short legs time and verify like long ones: the stock toppra pass (legs, re-timing,
verification) on paths from 1e-8 rad to a few cm of tool motion, on the built-in arms.

toppra's Seidel LP bounds its variables (x = sd², u = sdd) by 1e8 and compares row
coefficients with absolute tolerances; a short leg's rows on the unit path parameter are far
outside both (x up to 1e12, coefficients of 1e-19). Before ``time_path`` conditioned the problem
(rows normalized, the parameter stretched by a power of two when x or u would exceed 2^20), a
random sample of short lines failed with "Instance is not controllable" (arm3: 160 of 179 at
1e-6 rad, 16 of 172 at 1e-3 rad, 4 of 179 at 1e-2 rad) or came out up to 15 times too slow.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import TransferParams, compute_pair, forward_position, load_builtin_robot
from planner.kinematics.robot import Robot
from planner.timing.path import HermitePath
from planner.timing.timer import PathTimer, time_path

TOOL_STEPS_M = (1e-4, 1e-3, 5e-3, 1e-2, 2e-2)
"""Tool displacements of the pairs (0.1 mm to 2 cm), m."""


def _configurations(robot: Robot, n: int, seed: int) -> np.ndarray:
    """(n, dof) configurations inside the limits (0.1 rad from them), shoulder under load."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(np.where(np.isfinite(robot.q_lower), robot.q_lower, -3.0) + 0.1, -3.0)
    hi = np.minimum(np.where(np.isfinite(robot.q_upper), robot.q_upper, 3.0) - 0.1, 3.0)
    return rng.uniform(lo, hi, size=(n, robot.dof))


def _step_for(robot: Robot, q: np.ndarray, direction: np.ndarray, step_m: float) -> np.ndarray:
    """A joint step along ``direction`` (joint space) that moves the tool by ~``step_m``."""
    d = direction / np.linalg.norm(direction)
    probe = 1e-6
    tip = forward_position(robot, q + probe * d) - forward_position(robot, q)
    moved = float(np.linalg.norm(tip))
    return d * step_m * probe / max(moved, 1e-12)


@pytest.fixture(scope="module", params=["arm3", "ur5"])
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_builtin_robot(request.param)


@pytest.mark.parametrize("step_m", TOOL_STEPS_M)
def test_short_lines_time_and_verify_both_ways(robot: Robot, step_m: float) -> None:
    """Straight lines for 0.1 mm to 2 cm of tool motion, nearly single-joint (the waist, as the
    failing legs between neighbouring holes were) and in a mixed direction, both ways: toppra
    times every one, the trajectory verifies at 1 ms, and its duration agrees with the fused
    TOPP-RA pass within 1e-6 (relative)."""
    params = TransferParams()
    timer = PathTimer(robot, params.n_via, params.timing)
    rng = np.random.default_rng(1)
    for q in _configurations(robot, 12, seed=int(step_m * 1e5)):
        single = np.zeros(robot.dof)
        single[0] = 1.0
        single[1:] = rng.normal(0.0, 1e-3, robot.dof - 1)
        for direction in (single, rng.normal(size=robot.dof)):
            dq = _step_for(robot, q, direction, step_m)
            for a, b in ((q, q + dq), (q + dq, q)):
                path = HermitePath(a, b, n_via=params.n_via)
                fast = timer.time(path)
                res = time_path(robot, path, params.timing, timer=timer)
                assert res.ok, (step_m, a.tolist(), b.tolist(), res.message)
                assert res.verification is not None and res.verification.ok
                assert res.duration_s == pytest.approx(fast, rel=1e-6)


@pytest.mark.parametrize("exponent", [-8, -7, -6, -5, -4, -3, -2])
def test_tiny_joint_steps_are_not_clipped(robot: Robot, exponent: int) -> None:
    """A joint step of 1e-8 to 1e-2 rad times as the fused pass does (1e-6): toppra does not
    clip the path velocity (a 1e-8 rad line came out 2 to 15 times too slow before)."""
    params = TransferParams()
    timer = PathTimer(robot, params.n_via, params.timing)
    rng = np.random.default_rng(exponent + 100)
    for q in _configurations(robot, 6, seed=exponent + 50):
        dq = rng.normal(size=robot.dof)
        dq *= 10.0**exponent / np.linalg.norm(dq)
        path = HermitePath(q, q + dq, n_via=params.n_via)
        res = time_path(robot, path, params.timing, timer=timer)
        assert res.ok, res.message
        assert res.duration_s == pytest.approx(timer.time(path), rel=1e-6)


def test_short_pairs_are_transfers_like_any_other(robot: Robot) -> None:
    """compute_pair on 1 mm and 1 cm pairs gives a finite, verified transfer both ways."""
    params = TransferParams(max_evaluations=60)
    for q in _configurations(robot, 3, seed=7):
        for step_m in (1e-3, 1e-2):
            q1 = q + _step_for(robot, q, np.eye(robot.dof)[0], step_m)
            for a, b in ((q, q1), (q1, q)):
                out = compute_pair(robot, a, b, params)
                assert out.ok and math.isfinite(out.duration_s), out.message
                path = HermitePath.from_vector(a, b, np.asarray(out.params), out.n_via)
                res = time_path(robot, path, params.timing)
                assert res.ok and res.verification is not None and res.verification.ok


def test_a_zero_length_leg_is_zero_seconds(robot: Robot) -> None:
    """A path that does not move is 0 s, at rest, verified; its samples are its one point."""
    q = _configurations(robot, 1, seed=3)[0]
    res = time_path(robot, HermitePath(q, q, n_via=1))
    assert res.ok and res.duration_s == 0.0
    assert res.verification is not None and res.verification.ok
    smp = res.trajectory.sample(0.001)  # type: ignore[union-attr]
    np.testing.assert_array_equal(smp.q, q[None, :])
    np.testing.assert_array_equal(smp.qd, 0.0)
    assert compute_pair(robot, q, q, TransferParams(max_evaluations=20)).duration_s == 0.0
