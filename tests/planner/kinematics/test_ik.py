"""Tests of planner.kinematics.ik: forward position, IK solutions, branch labels, choices."""

from __future__ import annotations

import functools
import math
import subprocess
import sys
import time
from importlib import resources
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planner import IKError, Robot, RobotModelError, load_robot
from planner.kinematics.branches import BRANCH_LABELS, branch_label, branch_labels
from planner.kinematics.choice import choose_configurations, solve_points
from planner.kinematics.ik import IKParams, IKResult, solve_position_ik, solve_positions
from planner.kinematics.tool import forward_position
from tests.helpers import vendor_urdf

UR5 = "ur_description/urdf/ur5_robot.urdf"
UR5_ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_WRIST = {"wrist_1_joint": -1.2, "wrist_2_joint": 0.7, "wrist_3_joint": 0.3}

TOL_M = 1e-6  # m: required tool position accuracy of every solution
ATOL_FK = 1e-12  # m: pinocchio forward position against the closed form
ATOL_Q = 2e-3  # rad: a known configuration is "among the solutions" (loose near singularities)
ATOL_Q_GENERIC = 1e-6  # rad: solution against the closed form, away from singularities

# arm3 geometry (planner/robots/arm3.urdf): shoulder 0.15 m forward and 0.45 m up, upper arm
# 0.60 m along z, forearm 0.65 m along x; waist about z, shoulder and elbow about y.
_OFFSET, _HEIGHT, _UPPER, _FORE = 0.15, 0.45, 0.60, 0.65
# The corners, edge and face centres of a cube of ±3 cm (m).
_CUBE = np.array(np.meshgrid(*[np.linspace(-0.03, 0.03, 3)] * 3)).reshape(3, -1).T


# --------------------------------------------------------------------------------------------
# Helpers


def _arm3_fk(q: np.ndarray) -> np.ndarray:
    """(m, 3) closed-form tool position of arm3 for (m, 3) configurations."""
    q = np.atleast_2d(q)
    w, s, e = q[:, 0], q[:, 1], q[:, 2]
    u = _OFFSET + _UPPER * np.sin(s) + _FORE * np.cos(s + e)
    z = _HEIGHT + _UPPER * np.cos(s) - _FORE * np.sin(s + e)
    return np.stack([u * np.cos(w), u * np.sin(w), z], axis=1)


def _arm3_ik(robot: Robot, p: np.ndarray) -> list[np.ndarray]:
    """Every arm3 solution of p within robot's limits, in closed form (waist mod 2π if free)."""
    x, y, z = (float(v) for v in p)
    rho, phi = math.hypot(x, y), math.atan2(y, x)
    lo, hi = robot.q_lower, robot.q_upper
    out: list[np.ndarray] = []
    for waist, u in ((phi, rho), (math.remainder(phi + math.pi, 2 * math.pi), -rho)):
        du, dz = u - _OFFSET, z - _HEIGHT
        # |shoulder -> tool|² = l1² + l2² - 2 l1 l2 sin(elbow)
        v = (_UPPER**2 + _FORE**2 - du * du - dz * dz) / (2 * _UPPER * _FORE)
        if abs(v) > 1.0:
            continue
        a = math.asin(v)
        for elbow0 in (a, math.pi - a):
            big_a = _UPPER - _FORE * math.sin(elbow0)
            big_b = _FORE * math.cos(elbow0)
            shoulder0 = math.atan2(du, dz) - math.atan2(big_b, big_a)
            for k2 in (-1, 0, 1):
                for k3 in (-1, 0, 1):
                    q = np.array([waist, shoulder0 + 2 * math.pi * k2, elbow0 + 2 * math.pi * k3])
                    inside = bool(np.all(q >= lo) and np.all(q <= hi))
                    if inside and not any(np.max(np.abs(q - o)) < 1e-9 for o in out):
                        out.append(q)
    return out


def _random_q(robot: Robot, rng: np.random.Generator, m: int) -> np.ndarray:
    """(m, dof) configurations uniformly inside the limits (continuous joints in (-π, π])."""
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -math.pi)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, math.pi)
    return rng.uniform(lo, hi, size=(m, robot.dof))


def _wrapped_diff(robot: Robot, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b with continuous joints compared modulo 2π."""
    d = np.asarray(a - b, dtype=float)
    cont = robot.continuous
    d[..., cont] = np.remainder(d[..., cont] + math.pi, 2 * math.pi) - math.pi
    return d


def _contains(robot: Robot, result: IKResult, q: np.ndarray, atol: float) -> bool:
    return any(np.max(np.abs(_wrapped_diff(robot, s.q, q))) <= atol for s in result.solutions)


def _generic(robot: Robot, q_sets: list[np.ndarray], margin: float = 0.1) -> bool:
    """True when every solution is ``margin`` away from singularities and limits, and apart."""
    for q in q_sets:
        if abs(math.cos(q[2])) < margin:  # elbow stretched or folded
            return False
        if abs(_arm3_fk(q)[0, :2] @ [math.cos(q[0]), math.sin(q[0])]) < margin:  # on the waist
            return False
        if np.any(q - robot.q_lower < margin) or np.any(robot.q_upper - q < margin):
            return False
    return all(
        np.max(np.abs(a - b)) > margin for i, a in enumerate(q_sets) for b in q_sets[i + 1 :]
    )


@functools.cache
def _four_branch_point_cached(urdf: str) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    robot = load_robot(urdf)
    rng = np.random.default_rng(42)
    for q in _random_q(robot, rng, 5000):
        p = _arm3_fk(q)[0]
        ref = _arm3_ik(robot, p)
        # All four branches must also exist throughout the 3 cm cube around the point.
        if (
            len(ref) == 4
            and _generic(robot, ref, margin=0.2)
            and all(len(_arm3_ik(robot, p + dp)) == 4 for dp in _CUBE)
        ):
            return p, tuple(ref)
    raise AssertionError("no generic four-solution point found")


def _four_branch_point(robot: Robot) -> tuple[np.ndarray, list[np.ndarray]]:
    """A generic arm3 point (fixed seed) with four in-limit solutions well inside, and them."""
    p, ref = _four_branch_point_cached(robot.urdf)
    return p.copy(), list(ref)


@pytest.fixture(scope="module")
def ur5_arm() -> Robot:
    """UR5 reduced to its first three axes, wrist locked."""
    return load_robot(vendor_urdf(UR5), active_joints=UR5_ARM, locked_joints=UR5_WRIST)


@pytest.fixture(scope="module")
def arm3_continuous_waist() -> Robot:
    """arm3 with its waist made a continuous (unlimited) joint."""
    text = resources.files("planner").joinpath("robots/arm3.urdf").read_text("utf-8")
    text = text.replace('name="waist" type="revolute"', 'name="waist" type="continuous"')
    robot = load_robot(text)
    assert robot.joint_types[0] == "continuous"
    return robot


# --------------------------------------------------------------------------------------------
# Forward position


def test_forward_position_matches_closed_form(arm3: Robot, rng: np.random.Generator) -> None:
    """forward_position equals arm3's closed form to 1e-12 m, single and batched alike."""
    q = _random_q(arm3, rng, 50)
    batch = forward_position(arm3, q)
    assert batch.shape == (50, 3)
    assert_allclose(batch, _arm3_fk(q), rtol=0, atol=ATOL_FK)
    for i in (0, 17, 49):
        assert_allclose(forward_position(arm3, q[i]), batch[i], rtol=0, atol=0)


def test_forward_position_matches_pinocchio_frame(ur5_arm: Robot) -> None:
    """On reduced UR5 the tool position is pinocchio's tool0 placement to 1e-12 m."""
    model = ur5_arm.model
    data = model.createData()
    q = np.array([0.3, -1.1, 0.9])
    pin.framesForwardKinematics(model, data, q)
    expected = data.oMf[model.getFrameId("tool0")].translation
    assert_allclose(forward_position(ur5_arm, q), expected, rtol=0, atol=ATOL_FK)


@pytest.mark.parametrize(
    "q", [[0.0, 0.0], [[0.0, 0.0, math.nan]], np.zeros((2, 2, 3))], ids=["short", "nan", "3d"]
)
def test_forward_position_bad_input(arm3: Robot, q: Any) -> None:
    """A malformed or non-finite q raises IKError naming the field q."""
    with pytest.raises(IKError) as err:
        forward_position(arm3, np.asarray(q, dtype=float))
    assert err.value.field == "q"


# --------------------------------------------------------------------------------------------
# Solutions of one point


def test_solve_positions_is_solve_position_ik_per_point(arm3: Robot) -> None:
    """solve_positions gives each point exactly the result of solve_position_ik (same seeds)."""
    rng = np.random.default_rng(11)
    points = forward_position(arm3, _random_q(arm3, rng, 8))
    start = np.array([0.1, 0.4, -0.3])
    many = solve_positions(arm3, points, seeds=start)
    assert len(many) == len(points)
    for p, res in zip(points, many, strict=True):
        one = solve_position_ik(arm3, p, seeds=start)
        assert res.residual_m == one.residual_m
        assert [s.branch for s in res.solutions] == [s.branch for s in one.solutions]
        for a, b in zip(res.solutions, one.solutions, strict=True):
            assert_array_equal(a.q, b.q)
    with pytest.raises(IKError) as err:
        solve_positions(arm3, np.zeros((2, 2)))
    assert err.value.field == "positions"


def test_roundtrip_random_points(arm3: Robot) -> None:
    """FK(IK(p)) = p to 1e-6 m for 60 random reachable points; the generating q is among them."""
    rng = np.random.default_rng(7)
    q = _random_q(arm3, rng, 60)
    points = forward_position(arm3, q)
    for qi, p in zip(q, points, strict=True):
        res = solve_position_ik(arm3, p)
        assert res.reachable
        assert res.residual_m <= TOL_M
        sols = np.array([s.q for s in res.solutions])
        assert_allclose(forward_position(arm3, sols), np.tile(p, (len(sols), 1)), atol=TOL_M)
        assert all(s.error_m <= TOL_M for s in res.solutions)
        assert _contains(arm3, res, qi, ATOL_Q)


def test_all_solutions_match_closed_form(arm3: Robot) -> None:
    """At 80 generic points IK finds exactly the closed-form in-limit solutions (1e-6 rad)."""
    rng = np.random.default_rng(3)
    checked = 0
    for qi in _random_q(arm3, rng, 200):
        p = _arm3_fk(qi)[0]
        ref = _arm3_ik(arm3, p)
        if not _generic(arm3, ref):
            continue
        res = solve_position_ik(arm3, p)
        assert len(res.solutions) == len(ref), (p, ref, res.solutions)
        for q in ref:
            assert _contains(arm3, res, q, ATOL_Q_GENERIC), (p, q, res.solutions)
        checked += 1
        if checked == 80:
            break
    assert checked == 80


def test_four_branches_distinct(arm3: Robot) -> None:
    """A generic point has four solutions with the four labels, pairwise far apart."""
    p, ref = _four_branch_point(arm3)
    res = solve_position_ik(arm3, p)
    assert [s.branch for s in res.solutions] == list(BRANCH_LABELS)
    assert res.branches == BRANCH_LABELS
    for i, a in enumerate(res.solutions):
        for b in res.solutions[i + 1 :]:
            assert np.max(np.abs(a.q - b.q)) > 0.1
    for q in ref:
        assert _contains(arm3, res, q, ATOL_Q_GENERIC)


def test_labels_have_arm3_meaning(arm3: Robot) -> None:
    """On arm3, front = waist facing the point, elbow-up = cos(elbow) > 0, at 100 points."""
    rng = np.random.default_rng(5)
    n = 0
    for p in forward_position(arm3, _random_q(arm3, rng, 100)):
        phi = math.atan2(p[1], p[0])
        for s in solve_position_ik(arm3, p).solutions:
            front = abs(math.remainder(s.q[0] - phi, 2 * math.pi)) < math.pi / 2
            up = math.cos(s.q[2]) > 0
            assert s.branch == f"{'front' if front else 'back'}/elbow-{'up' if up else 'down'}"
            assert branch_label(arm3, s.q) == s.branch
            n += 1
    assert n > 150


def test_labels_consistent_over_region(arm3: Robot) -> None:
    """Within 3 cm of a generic point each label follows its solution continuously.

    At every neighbour the solution nearest (in joint space, max-norm) to the centre's solution
    of a label carries that label and moved less than half the smallest distance between the
    centre's solutions.
    """
    p0, _ = _four_branch_point(arm3)
    base = {s.branch: s.q for s in solve_position_ik(arm3, p0).solutions}
    qs = list(base.values())
    half_gap = 0.5 * min(
        float(np.max(np.abs(a - b))) for i, a in enumerate(qs) for b in qs[i + 1 :]
    )
    for dp in _CUBE:
        res = solve_position_ik(arm3, p0 + dp)
        assert res.branches == BRANCH_LABELS
        for label, q0 in base.items():
            dist = [float(np.max(np.abs(s.q - q0))) for s in res.solutions]
            k = int(np.argmin(dist))
            assert res.solutions[k].branch == label, (dp, label, res.solutions)
            assert dist[k] < half_gap, (dp, label, dist, half_gap)


def test_solutions_within_limits(arm3: Robot) -> None:
    """Every solution lies within the joint limits, also where the limits exclude branches."""
    rng = np.random.default_rng(9)
    points = rng.uniform([-1.4, -1.4, -0.6], [1.4, 1.4, 1.8], size=(40, 3))
    n = 0
    for p in points:
        for s in solve_position_ik(arm3, p).solutions:
            assert np.all(s.q >= arm3.q_lower) and np.all(s.q <= arm3.q_upper)
            n += 1
    assert n > 20


def test_continuous_waist(arm3_continuous_waist: Robot) -> None:
    """A continuous waist is solved modulo 2π: waist in (-π, π], the closed-form set, FK exact."""
    robot = arm3_continuous_waist
    rng = np.random.default_rng(4)
    for qi in _random_q(robot, rng, 20):
        p = _arm3_fk(qi)[0]
        res = solve_position_ik(robot, p)
        ref = _arm3_ik(robot, p)
        assert len(res.solutions) == len(ref)
        for s in res.solutions:
            assert -math.pi < s.q[0] <= math.pi
            assert_allclose(forward_position(robot, s.q), p, rtol=0, atol=TOL_M)
        for q in ref:
            assert _contains(robot, res, q, ATOL_Q)


def test_preferred_seeds_and_determinism(arm3: Robot) -> None:
    """Same params give identical solutions; another seed the same set; bad seeds raise."""
    p, _ = _four_branch_point(arm3)
    a = solve_position_ik(arm3, p)
    b = solve_position_ik(arm3, p, IKParams())
    assert [s.branch for s in a.solutions] == [s.branch for s in b.solutions]
    for sa, sb in zip(a.solutions, b.solutions, strict=True):
        assert_array_equal(sa.q, sb.q)
    c = solve_position_ik(arm3, p, IKParams(seed=123), seeds=[a.solutions[2].q + 0.01])
    assert [s.branch for s in c.solutions] == [s.branch for s in a.solutions]
    for sa, sc in zip(a.solutions, c.solutions, strict=True):
        assert_allclose(sa.q, sc.q, rtol=0, atol=ATOL_Q_GENERIC)
    with pytest.raises(IKError) as err:
        solve_position_ik(arm3, p, seeds=[[0.0, 0.0]])
    assert err.value.field == "seeds"


def test_ur5_reduced(ur5_arm: Robot) -> None:
    """UR5 on three axes: 16 solutions (4 branches × whole-turn copies of ±2π joints), exact."""
    rng = np.random.default_rng(2)
    q = _random_q(ur5_arm, rng, 10)
    for qi, p in zip(q, forward_position(ur5_arm, q), strict=True):
        res = solve_position_ik(ur5_arm, p)
        assert len(res.solutions) == 16
        assert set(res.branches) == set(BRANCH_LABELS)
        sols = np.array([s.q for s in res.solutions])
        assert np.all(sols >= ur5_arm.q_lower) and np.all(sols <= ur5_arm.q_upper)
        assert_allclose(forward_position(ur5_arm, sols), np.tile(p, (16, 1)), atol=TOL_M)
        assert _contains(ur5_arm, res, qi, ATOL_Q)


def test_redundant_arm_local_solutions() -> None:
    """UR5 on four axes: several distinct in-limit solutions, shoulder-only labels, exact."""
    robot = load_robot(
        vendor_urdf(UR5),
        active_joints=[*UR5_ARM, "wrist_1_joint"],
        locked_joints={"wrist_2_joint": 0.7, "wrist_3_joint": 0.3},
    )
    assert branch_labels(robot) == ("front", "back")
    q = np.array([0.4, -1.2, 1.0, -0.5])
    p = forward_position(robot, q)
    res = solve_position_ik(robot, p)
    assert len(res.solutions) >= 4
    for s in res.solutions:
        assert s.branch in ("front", "back")
        assert np.all(s.q >= robot.q_lower) and np.all(s.q <= robot.q_upper)
        assert_allclose(forward_position(robot, s.q), p, rtol=0, atol=TOL_M)


def test_far_point_residual(arm3: Robot) -> None:
    """A point 1.6 m beyond the stretched arm has no solution and residual 1.6 m (1e-5 m)."""
    res = solve_position_ik(arm3, np.array([_OFFSET + _UPPER + _FORE + 1.6, 0.0, _HEIGHT]))
    assert not res.reachable
    assert_allclose(res.residual_m, 1.6, rtol=0, atol=1e-5)


def test_limit_excluded_residual(arm3: Robot) -> None:
    """A point within reach but excluded by the limits: no solution, residual = min over a grid.

    Below the shoulder, 1.05 m away: the upper arm would have to point down, which the shoulder's
    [-1.40, 1.90] rad range forbids. The residual is at most the smallest distance over a 60³ grid
    of in-limit configurations (a local search must not be worse than brute force).
    """
    p = np.array([_OFFSET, 0.0, _HEIGHT - 1.05])
    assert _arm3_ik(arm3, p) == []
    res = solve_position_ik(arm3, p)
    assert not res.reachable
    axes = [np.linspace(lo, hi, 60) for lo, hi in zip(arm3.q_lower, arm3.q_upper, strict=True)]
    grid = np.array(np.meshgrid(*axes)).reshape(3, -1).T
    brute = float(np.min(np.linalg.norm(_arm3_fk(grid) - p, axis=1)))
    assert 0.01 < res.residual_m <= brute + 1e-9


def test_bad_position(arm3: Robot) -> None:
    """A non-finite or malformed position raises IKError naming the field position."""
    for bad in ([0.1, math.nan, 0.2], [0.1, 0.2]):
        with pytest.raises(IKError) as err:
            solve_position_ik(arm3, np.array(bad))
        assert err.value.field == "position"


# --------------------------------------------------------------------------------------------
# Whole tasks: unreachable points and choices


def _cluster(arm3: Robot, n: int = 8) -> np.ndarray:
    """n points within 3 cm of a generic four-solution point."""
    p0, _ = _four_branch_point(arm3)
    rng = np.random.default_rng(1)
    return np.asarray(p0 + rng.uniform(-0.03, 0.03, size=(n, 3)))


def test_unreachable_points_one_error(arm3: Robot) -> None:
    """Every unreachable point is listed, with its id, index and gap, in one IKError."""
    good = _cluster(arm3, 3)
    far = np.array([3.0, 0.0, 0.45])
    excluded = np.array([_OFFSET, 0.0, _HEIGHT - 1.05])
    positions = np.vstack([good[0], far, good[1], excluded, good[2]])
    ids = ["a", "far", "b", "below", "c"]
    with pytest.raises(IKError) as err:
        solve_points(arm3, positions, ids)
    e = err.value
    assert [u["id"] for u in e.unreachable] == ["far", "below"]
    assert [u["index"] for u in e.unreachable] == [1, 3]
    assert all(u["gap_m"] > 0.01 for u in e.unreachable)
    assert_allclose(e.unreachable[0]["gap_m"], 3.0 - _OFFSET - _UPPER - _FORE, atol=1e-5)
    msg = str(e)
    assert "'far'" in msg and "'below'" in msg and "'a'" not in msg
    assert "1.6000 m" in msg and " mm " in msg
    assert e.as_dict()["unreachable"] == e.unreachable
    with pytest.raises(IKError) as err:
        solve_points(arm3, positions, ids, index_offsets=[10, 11, 12, 13, 14])
    assert [u["index"] for u in err.value.unreachable] == [11, 13]


def test_nonfinite_position_names_point(arm3: Robot) -> None:
    """A NaN/inf position raises IKError naming the point id, its index and the value."""
    positions = np.array([[0.8, 0.0, 1.0], [0.7, math.inf, 1.0]])
    with pytest.raises(IKError, match="'hole-2'") as err:
        solve_points(arm3, positions, ["hole-1", "hole-2"])
    assert err.value.index == 1
    assert err.value.field == "positions[1]"
    assert err.value.value == [0.7, math.inf, 1.0]
    with pytest.raises(IKError) as err:
        solve_points(arm3, np.zeros((2, 2)), ["x", "y"])
    assert err.value.field == "positions"
    with pytest.raises(IKError) as err:
        solve_points(arm3, positions[:1], ["x", "y"])
    assert err.value.field == "ids"


def test_consistent_policy_one_branch(arm3: Robot) -> None:
    """Without a start, nearby points all get the same branch (all four tie; distance decides)."""
    out = solve_points(arm3, _cluster(arm3), [f"p{i}" for i in range(8)])
    assert len(out) == 8 and len(out.results) == 8
    assert len({c.branch for c in out}) == 1
    assert not any(c.fallback for c in out)
    assert out.n_fallback == 0
    for c, res in zip(out, out.results, strict=True):
        assert c.n_solutions == 4
        assert_array_equal(c.q, res.solutions[c.index].q)
        assert len(c.all_q) == 4
    assert out.q.shape == (8, 3)


def test_consistent_policy_majority_and_fallback(arm3: Robot) -> None:
    """The branch available at most points wins; a point without it falls back to its nearest."""
    results = [solve_position_ik(arm3, p) for p in _cluster(arm3, 4)]
    keep = ["back/elbow-down"] * 3 + ["front/elbow-up"]
    trimmed = [
        IKResult(r.position, tuple(s for s in r.solutions if s.branch == k), r.residual_m)
        for r, k in zip(results, keep, strict=True)
    ]
    choices = choose_configurations(arm3, trimmed)
    assert [c.branch for c in choices] == keep
    assert [c.fallback for c in choices] == [False, False, False, True]
    assert all(c.n_solutions == 1 and c.index == 0 for c in choices)


def test_start_branch_respected(arm3: Robot) -> None:
    """The start's own branch is used at every point, with its solution nearest the start."""
    positions = _cluster(arm3)
    p0, _ = _four_branch_point(arm3)
    for label in BRANCH_LABELS:
        start = next(s.q for s in solve_position_ik(arm3, p0).solutions if s.branch == label)
        start = start + np.array([0.05, -0.04, 0.03])  # off the points, same branch
        assert branch_label(arm3, start) == label
        out = solve_points(arm3, positions, list(range(8)), start_q=start)
        assert {c.branch for c in out} == {label}
        for c in out:
            assert np.max(np.abs(c.q - start)) < 0.3


def test_start_branch_on_ur5_copies(ur5_arm: Robot) -> None:
    """On UR5 the start's branch and, among its whole-turn copies, the nearest copy are used."""
    start = np.array([4.0, -4.5, 1.2])  # pan and lift beyond ±π
    rng = np.random.default_rng(8)
    q = start + rng.uniform(-0.2, 0.2, size=(6, 3))
    out = solve_points(ur5_arm, forward_position(ur5_arm, q), list("abcdef"), start_q=start)
    assert {c.branch for c in out} == {branch_label(ur5_arm, start)}
    assert_allclose(out.q, q, rtol=0, atol=ATOL_Q)


def test_nearest_and_forced_policies(arm3: Robot) -> None:
    """'nearest' takes each point's solution closest to the start; 'branch:X' forces X."""
    positions = _cluster(arm3)
    start = np.array([0.5, 0.2, -0.3])
    out = solve_points(arm3, positions, list(range(8)), start_q=start, policy="nearest")
    for c, res in zip(out, out.results, strict=True):
        d = [np.linalg.norm(s.q - start) for s in res.solutions]
        assert c.index == int(np.argmin(d))
    forced = solve_points(arm3, positions, list(range(8)), policy="branch:back/elbow-up")
    assert {c.branch for c in forced} == {"back/elbow-up"}


@pytest.mark.parametrize("policy", ["fastest", "branch:sideways", "", "Consistent"])
def test_unknown_policy(arm3: Robot, policy: str) -> None:
    """An unknown policy or branch label raises IKError naming the field policy and value."""
    with pytest.raises(IKError) as err:
        solve_points(arm3, np.array([[0.8, 0.0, 1.0]]), ["p"], policy=policy)
    assert err.value.field == "policy"
    assert err.value.value == policy
    assert repr(policy) in str(err.value)


def test_start_outside_limits(arm3: Robot) -> None:
    """A start configuration outside the limits raises RobotModelError naming start_q."""
    with pytest.raises(RobotModelError) as err:
        solve_points(arm3, np.array([[0.8, 0.0, 1.0]]), ["p"], start_q=[0.0, 2.5, 0.0])
    assert err.value.field == "start_q[1]"


def test_speed_40_points(arm3: Robot) -> None:
    """The IK of 40 random reachable points takes well under 2 s (measured ~0.1 s)."""
    rng = np.random.default_rng(12)
    positions = forward_position(arm3, _random_q(arm3, rng, 40))
    t0 = time.perf_counter()
    out = solve_points(arm3, positions, list(range(40)))
    elapsed = time.perf_counter() - t0
    assert len(out) == 40
    assert elapsed < 2.0, elapsed


# --------------------------------------------------------------------------------------------
# Parameters and import weight


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("tol_m", 0.0),
        ("tol_m", -1e-6),
        ("tol_m", math.nan),
        ("converge_tol_m", 1e-3),
        ("n_seeds", 0),
        ("n_seeds", 2.5),
        ("n_seeds", True),
        ("max_iterations", 0),
        ("damping", -1.0),
        ("damping", math.inf),
        ("distinct_tol_rad", 0.0),
        ("seed", -1),
        ("seed", "0"),
    ],
)
def test_bad_params(name: str, value: Any) -> None:
    """A bad IKParams value raises IKError naming the field and quoting the value."""
    with pytest.raises(IKError) as err:
        IKParams(**{name: value})
    assert err.value.field == name
    assert repr(value) in str(err.value)


def test_params_dict_roundtrip() -> None:
    """as_dict/from_dict round-trip; an unknown key raises IKError naming it."""
    params = IKParams(n_seeds=30, seed=4, tol_m=2e-6)
    assert IKParams.from_dict(params.as_dict()) == params
    assert IKParams.from_dict({}) == IKParams()
    with pytest.raises(IKError, match="'n_seed'") as err:
        IKParams.from_dict({"n_seed": 3})
    assert err.value.field == "n_seed"
    with pytest.raises(IKError) as err:
        IKParams.from_dict({"max_iterations": -3})
    assert err.value.field == "max_iterations"


def test_import_ik_is_light() -> None:
    """`import planner.kinematics.ik` loads no pinocchio (it is imported on first use)."""
    code = "import sys, planner.kinematics.ik; print('pinocchio' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
