"""Tests of planner.kinematics.pose_ik: full-pose IK (position + approach axis, spin sampled).

Completeness is checked against a closed-form inverse kinematics of the UR geometry written here
(standard UR DH parameters, Hawkins' decomposition), independent of the solver under test.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner import IKError, Robot, load_robot
from planner.kinematics.branches import POSE_BRANCH_LABELS
from planner.kinematics.chain import Chain, Kinematics
from planner.kinematics.pose_ik import solve_pose_ik, solve_poses
from planner.kinematics.pose_target import PoseIKParams, PoseIKResult, PoseTarget
from planner.kinematics.spin import (
    approach_vectors,
    measure_spin_deg,
    spin_reference,
    target_rotation,
)
from planner.kinematics.tool import forward_pose
from tests.helpers import vendor_urdf

UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]

TOL_M = 1e-6  # m: required tool position accuracy
TOL_AXIS_DEG = 0.01  # deg: required axis (and spin) accuracy
ATOL_Q = 1e-5  # rad: a closed-form solution is "found" (modulo 2π)

# --------------------------------------------------------------------------------------------
# Closed-form UR inverse kinematics (standard DH: T_{i-1,i} = Rz(θ) Tz(d) Tx(a) Rx(α))

UR5_D1, UR5_A2, UR5_A3, UR5_D4, UR5_D5, UR5_D6 = (
    0.089159,
    -0.425,
    -0.39225,
    0.10915,
    0.09465,
    0.0823,
)
_DH_A = (0.0, UR5_A2, UR5_A3, 0.0, 0.0, 0.0)
_DH_D = (UR5_D1, 0.0, 0.0, UR5_D4, UR5_D5, UR5_D6)
_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
# The URDF's base_link is the DH base turned half a turn about z; tool0 is the DH flange, and the
# joint values are the same (checked by test_closed_form_matches_the_urdf).
_BASE = np.diag([-1.0, -1.0, 1.0, 1.0])


def _dh(i: int, theta: float) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(_DH_ALPHA[i]), math.sin(_DH_ALPHA[i])
    a, d = _DH_A[i], _DH_D[i]
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )


def ur_fk(q: np.ndarray) -> np.ndarray:
    """4×4 pose of the DH flange in the DH base."""
    T = np.eye(4)
    for i in range(6):
        T = T @ _dh(i, float(q[i]))
    return T


def _wrap(x: np.ndarray) -> np.ndarray:
    return np.asarray(math.pi - np.mod(math.pi - x, 2 * math.pi))


def ur_ik(T: np.ndarray) -> list[tuple[np.ndarray, tuple[int, int, int]]]:
    """Every solution (modulo 2π) of a DH flange pose, with its (shoulder, wrist, elbow) signs.

    θ1 from the wrist point p5 = p6 - d6 z6 (two choices), θ5 from cos θ5 = z1 · z6 (±), θ6 from
    the third row of T16, then the planar two-link problem of joints 2 and 3 (±) and θ4.
    """
    out: list[tuple[np.ndarray, tuple[int, int, int]]] = []
    p5 = T[:3, 3] - UR5_D6 * T[:3, 2]
    r = math.hypot(p5[0], p5[1])
    if r < abs(UR5_D4):
        return out
    phi, al = math.atan2(p5[1], p5[0]), math.asin(UR5_D4 / r)
    for s_shoulder, t1 in ((1, phi + al), (-1, phi + math.pi - al)):
        T16 = np.linalg.inv(_dh(0, t1)) @ T
        c5 = T16[2, 2]
        if abs(c5) > 1.0:
            continue
        for s_wrist in (1, -1):
            t5 = s_wrist * math.acos(c5)
            s5 = math.sin(t5)
            t6 = math.atan2(-T16[2, 1] / s5, T16[2, 0] / s5)
            T14 = T16 @ np.linalg.inv(_dh(5, t6)) @ np.linalg.inv(_dh(4, t5))
            x, y = T14[0, 3], T14[1, 3]
            c3 = (x * x + y * y - UR5_A2**2 - UR5_A3**2) / (2 * UR5_A2 * UR5_A3)
            if abs(c3) > 1.0:
                continue
            for s_elbow in (1, -1):
                t3 = s_elbow * math.acos(c3)
                t2 = math.atan2(y, x) - math.atan2(
                    UR5_A3 * math.sin(t3), UR5_A2 + UR5_A3 * math.cos(t3)
                )
                t4 = math.atan2(T14[1, 0], T14[0, 0]) - t2 - t3
                q = _wrap(np.array([t1, t2, t3, t4, t5, t6]))
                out.append((q, (s_shoulder, s_wrist, s_elbow)))
    return out


def _closed_form(target: PoseTarget, spin_deg: float) -> list[tuple[np.ndarray, Any]]:
    T = np.eye(4)
    T[:3, :3] = target_rotation(target, spin_deg)
    T[:3, 3] = target.position
    return ur_ik(np.linalg.inv(_BASE) @ T)


def _generic(sols: list[tuple[np.ndarray, Any]]) -> bool:
    """Away from singularities: sin θ3, sin θ5 not small, solutions far apart."""
    for q, _ in sols:
        if abs(math.sin(q[2])) < 0.05 or abs(math.sin(q[4])) < 0.05:
            return False
    qs = [q for q, _ in sols]
    return all(np.max(np.abs(_wrap(a - b))) > 0.05 for i, a in enumerate(qs) for b in qs[i + 1 :])


# --------------------------------------------------------------------------------------------
# Fixtures


@pytest.fixture(scope="module")
def ur5() -> Robot:
    """UR5 of example-robot-data, all six joints active, tool frame tool0."""
    return load_robot(vendor_urdf(UR5), tool_frame="tool0")


@functools.cache
def _random_targets(n: int, seed: int) -> tuple[PoseTarget, ...]:
    """n generic reachable pose targets (free spin) of the UR5, from random configurations."""
    robot = load_robot(vendor_urdf(UR5), tool_frame="tool0")
    rng = np.random.default_rng(seed)
    out: list[PoseTarget] = []
    while len(out) < n:
        q = rng.uniform(-math.pi, math.pi, 6)
        R, p = forward_pose(robot, q)
        t = PoseTarget(p, R[:, 2])
        if all(_generic(_closed_form(t, s)) for s in t.spin_samples_deg(30.0)):
            out.append(t)
    return tuple(out)


@pytest.fixture(scope="module")
def ur5_solved(ur5: Robot) -> tuple[tuple[PoseTarget, ...], tuple[PoseIKResult, ...]]:
    targets = _random_targets(8, 7)
    return targets, tuple(solve_poses(ur5, targets))


def _families(res: PoseIKResult, spin: float) -> dict[int, tuple[np.ndarray, str]]:
    out: dict[int, tuple[np.ndarray, str]] = {}
    for k in res.at_spin(spin):
        out.setdefault(int(res.family[k]), (res.q[k], res.branch[k]))
    return out


def _check_fk(robot: Robot, res: PoseIKResult, approach: str = "z") -> None:
    """Every solution is within the limits, and meets its pose by pinocchio FK, within the cone
    (FK of the first copy of every configuration and of 64 random others: copies differ by
    whole turns, checked by test_every_in_limit_copy)."""
    a, _ = approach_vectors(approach)
    t = res.target
    cone = t.axis_tolerance_deg
    assert np.all(res.q >= robot.q_lower) and np.all(res.q <= robot.q_upper)
    _, first = np.unique(res.family, return_index=True)
    rng = np.random.default_rng(0)
    extra = rng.choice(len(res.q), size=min(64, len(res.q)), replace=False)
    for k in np.union1d(first, extra):
        q = res.q[k]
        R, p = forward_pose(robot, q)
        ep = float(np.linalg.norm(p - t.position))
        aw = R @ a
        ea = math.degrees(math.atan2(float(np.linalg.norm(np.cross(aw, t.axis))), aw @ t.axis))
        assert ep <= TOL_M
        assert ea <= cone + TOL_AXIS_DEG
        assert ep == pytest.approx(res.position_error_m[k], abs=1e-12)
        assert ea == pytest.approx(res.axis_error_deg[k], abs=1e-6)
        spin = measure_spin_deg(t, R, approach)
        d = (spin - res.spin_deg[k] + 180.0) % 360.0 - 180.0
        assert abs(d) <= TOL_AXIS_DEG


# --------------------------------------------------------------------------------------------
# The closed form and the batched kinematics


def test_closed_form_matches_the_urdf(ur5: Robot) -> None:
    """The DH model written here is example-robot-data's UR5 (base_link = DH base turned by π)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        R, p = forward_pose(ur5, q)
        T = _BASE @ ur_fk(q)
        assert_allclose(T[:3, :3], R, atol=1e-9)
        assert_allclose(T[:3, 3], p, atol=1e-9)
        sols = ur_ik(ur_fk(q))
        assert len(sols) in (2, 4, 6, 8)  # a branch pair may be out of reach at this pose
        assert len({signs for _, signs in sols}) == len(sols)
        assert any(np.max(np.abs(_wrap(s - q))) < 1e-9 for s, _ in sols)
        for s, _ in sols:
            assert_allclose(ur_fk(s), ur_fk(q), atol=1e-9)


@pytest.mark.parametrize("which", ["ur5", "panda"])
def test_batched_chain_matches_pinocchio(ur5: Robot, which: str) -> None:
    """The numpy chain kinematics and Jacobian equal pinocchio's (finite differences)."""
    robot = ur5 if which == "ur5" else load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM)
    kin = Kinematics(robot)
    chain = Chain(robot, kin)
    rng = np.random.default_rng(1)
    lo, hi = np.maximum(robot.q_lower, -3.0), np.minimum(robot.q_upper, 3.0)
    q = lo + rng.random((10, robot.dof)) * (hi - lo)
    R, p, J, _, _ = chain.jacobian(q)
    h = 1e-6
    for i in range(len(q)):
        Ri, pi = forward_pose(robot, q[i])
        assert_allclose(R[i], Ri, atol=1e-12)
        assert_allclose(p[i], pi, atol=1e-12)
        for j in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[j] = h
            Rp, pp = forward_pose(robot, q[i] + dq)
            assert_allclose((pp - pi) / h, J[i, :3, j], atol=1e-5)
            w = Rp @ Ri.T  # ≈ I + [ω h]×
            assert_allclose(np.array([w[2, 1], w[0, 2], w[1, 0]]) / h, J[i, 3:, j], atol=1e-5)


# --------------------------------------------------------------------------------------------
# Completeness and accuracy on the UR5


def test_every_branch_against_closed_form(ur5: Robot, ur5_solved: Any) -> None:
    """At every spin sample of random generic poses, the solutions modulo 2π are exactly the
    closed-form ones (none missing, none extra), one per branch label, and the labels are the
    closed-form branches (shoulder choice, sign of θ5, sign of θ3) under one fixed mapping."""
    targets, results = ur5_solved
    mapping: dict[tuple[int, int, int], str] = {}
    n_checked = 0
    for t, res in zip(targets, results, strict=True):
        assert not res.sampled
        assert len(res.spin_samples_deg) == 12
        n_cf = 0
        for spin in res.spin_samples_deg:
            cf = _closed_form(t, float(spin))
            n_cf += len(cf)
            mine = _families(res, float(spin))
            assert len(mine) == len(cf), (t, spin)
            labels = [b for _, b in mine.values()]
            assert len(set(labels)) == len(labels)
            for q_cf, signs in cf:
                match = [b for q, b in mine.values() if np.max(np.abs(_wrap(q - q_cf))) < ATOL_Q]
                assert len(match) == 1, (t.position, spin, q_cf)
                assert mapping.setdefault(signs, match[0]) == match[0]
                n_checked += 1
        assert res.n_candidates == n_cf
        assert res.n_configurations == n_cf
    assert set(mapping.values()) <= set(POSE_BRANCH_LABELS)
    assert len(set(mapping.values())) == len(mapping) == 8
    assert n_checked >= 8 * 12 * 6


def test_every_in_limit_copy(ur5: Robot, ur5_solved: Any) -> None:
    """Each configuration comes with all its in-limit ±2π copies (UR5: 5 joints span ±2π, the
    elbow ±π, so 2⁵ = 32 copies of a generic configuration), and only those."""
    _, results = ur5_solved
    res = results[0]
    for fam in np.unique(res.family):
        qs = res.q[res.family == fam]
        assert len(qs) == 32
        assert len({tuple(np.round(q, 9)) for q in qs}) == 32
        assert_allclose(_wrap(qs - qs[0]), 0.0, atol=1e-12)
    off = solve_pose_ik(ur5, res.target, PoseIKParams(include_copies=False))
    assert len(off.q) == res.n_configurations
    assert off.n_candidates == res.n_candidates


def test_fk_meets_the_pose(ur5: Robot, ur5_solved: Any) -> None:
    """Every solution's tool position is within 1e-6 m, its axis within 0.01° and its spin
    within 0.01° of its sample, by pinocchio FK, within the joint limits."""
    _, results = ur5_solved
    for res in results:
        _check_fk(ur5, res)
        assert res.best_position_error_m <= TOL_M
        assert res.best_axis_error_deg <= TOL_AXIS_DEG


def test_single_target_equals_batch(ur5: Robot, ur5_solved: Any) -> None:
    """solve_pose_ik on one target finds the same configurations as the batched solve."""
    targets, results = ur5_solved
    one = solve_pose_ik(ur5, targets[3])
    assert one.n_candidates == results[3].n_candidates
    assert len(one.q) == len(results[3].q)


# --------------------------------------------------------------------------------------------
# Spin


def test_spin_reference_direction() -> None:
    """Spin 0 puts the tool x-axis on base x projected normal to the axis (base y when the
    axis is closer to x); spin turns right-handed about the axis."""
    t = PoseTarget([0.4, 0.1, 0.2], [0, 0, -1])
    R0 = target_rotation(t, 0.0)
    assert_allclose(R0[:, 2], [0, 0, -1], atol=1e-15)
    assert_allclose(R0[:, 0], [1, 0, 0], atol=1e-15)
    R90 = target_rotation(t, 90.0)
    assert_allclose(R90[:, 0], np.cross([0, 0, -1], [1, 0, 0]), atol=1e-15)
    n = np.array([0.9, 0.1, 0.0]) / math.hypot(0.9, 0.1)
    y_perp = np.array([0.0, 1.0, 0.0]) - n[1] * n
    assert_allclose(spin_reference(n), y_perp / np.linalg.norm(y_perp), atol=1e-15)
    tilted = np.array([1.0, 0.2, -1.0]) / math.sqrt(2.04)  # closer to x: y is the reference
    y_perp = np.array([0.0, 1.0, 0.0]) - tilted[1] * tilted
    assert_allclose(spin_reference(tilted), y_perp / np.linalg.norm(y_perp), atol=1e-15)
    # A user reference: base y for a downward axis is the default's spin 270.
    ty = PoseTarget([0.4, 0.1, 0.2], [0, 0, -1], spin_reference=[0, 1, 0])
    assert_allclose(target_rotation(ty, 0.0), target_rotation(t, 270.0), atol=1e-15)
    for spin in (-170.0, -30.0, 0.0, 45.0, 179.0):
        assert measure_spin_deg(t, target_rotation(t, spin)) == pytest.approx(spin, abs=1e-9)
    # Other approach axes: tool y is the reference of approach x, tool x that of approach y.
    assert_allclose(approach_vectors("x")[1], [0, 1, 0])
    assert_allclose(approach_vectors("y")[1], [1, 0, 0])
    a, b = approach_vectors([0, 0.6, 0.8])
    assert_allclose(b, [1, 0, 0])
    R = target_rotation(t, 30.0, [0, 0.6, 0.8])
    assert_allclose(R @ a, t.axis, atol=1e-15)


def test_spin_samples() -> None:
    t = PoseTarget([0.4, 0, 0.2], [0, 0, -1])
    assert_allclose(t.spin_samples_deg(), np.arange(12) * 30.0)
    assert_allclose(t.spin_samples_deg(90.0), [0, 90, 180, 270])
    assert_allclose(t.spin_samples_deg(50.0), np.arange(8) * 45.0)  # no step above 50
    f = PoseTarget([0.4, 0, 0.2], [0, 0, -1], spin_deg=60.0)
    assert f.spin == "fixed" and list(f.spin_samples_deg()) == [60.0]
    r = PoseTarget([0.4, 0, 0.2], [0, 0, -1], spin_range_deg=(-45.0, 45.0))
    assert r.spin == "range"
    assert_allclose(r.spin_samples_deg(), [-45, -15, 15, 45])
    assert_allclose(r.spin_samples_deg(100.0), [-45, 45])
    z = PoseTarget([0.4, 0, 0.2], [0, 0, -1], spin_range_deg=(10.0, 10.0))
    assert list(z.spin_samples_deg()) == [10.0]


def test_spin_options_restrict_the_candidates(ur5: Robot, ur5_solved: Any) -> None:
    """Fixed spin: only that spin, the free result's configurations at that sample; a range:
    only its samples, each the free result's configurations there."""
    targets, results = ur5_solved
    t, free = targets[1], results[1]
    fixed = solve_pose_ik(ur5, PoseTarget(t.position, t.axis, spin="fixed", spin_deg=60.0))
    assert set(fixed.spin_deg.tolist()) == {60.0}
    _check_fk(ur5, fixed)
    at60 = free.at_spin(60.0)
    assert fixed.n_candidates == len(set(free.branch[k] for k in at60))
    assert len(fixed.q) == len(at60)
    gaps = np.abs(fixed.q[:, None, :] - free.q[at60][None, :, :]).max(axis=2)
    assert np.all(gaps.min(axis=1) < 1e-6) and np.all(gaps.min(axis=0) < 1e-6)
    rng_t = PoseTarget(t.position, t.axis, spin_range_deg=(-30.0, 60.0))
    ranged = solve_pose_ik(ur5, rng_t)
    assert set(ranged.spin_deg.tolist()) <= {-30.0, 0.0, 30.0, 60.0}
    _check_fk(ur5, ranged)
    for s in (-30.0, 0.0, 30.0, 60.0):
        k_free = free.at_spin(s % 360.0)
        k_rng = np.flatnonzero(ranged.spin_deg == s)
        assert len(k_rng) == len(k_free), s
    assert ranged.n_candidates <= free.n_candidates
    coarse = solve_pose_ik(ur5, t, PoseIKParams(spin_step_deg=90.0))
    assert set(coarse.spin_deg.tolist()) <= {0.0, 90.0, 180.0, 270.0}
    for s in (0.0, 90.0, 180.0, 270.0):
        assert len(coarse.at_spin(s)) == len(free.at_spin(s))


# --------------------------------------------------------------------------------------------
# Unreachable poses and the cone


@functools.cache
def _boxed_ur5() -> tuple[Robot, np.ndarray]:
    """UR5 with every joint limited to ±1 mrad about a configuration q0 (and q0)."""
    q0 = np.array([0.3, -1.2, 1.4, -1.5, -1.3, 0.4])
    names = load_robot(vendor_urdf(UR5), tool_frame="tool0").joint_names
    limits = {n: {"lower": q0[i] - 1e-3, "upper": q0[i] + 1e-3} for i, n in enumerate(names)}
    return load_robot(vendor_urdf(UR5), tool_frame="tool0", limits=limits), q0


def _tilted_target(robot: Robot, q0: np.ndarray, tilt_deg: float, **kw: Any) -> PoseTarget:
    """The pose of q0 with its axis tilted by tilt_deg, at the spin of q0 (fixed)."""
    R, p = forward_pose(robot, q0)
    a = R[:, 2]
    perp = np.cross(a, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    th = math.radians(tilt_deg)
    n = math.cos(th) * a + math.sin(th) * perp
    probe = PoseTarget(p, n)
    return PoseTarget(p, n, spin_deg=measure_spin_deg(probe, R), **kw)


def test_unreachable_axis_reported_with_best_axis_error() -> None:
    """A reachable position whose axis no configuration within the limits reaches: the error
    names the point and gives the best axis error (about the 20° tilt, the box being tiny)."""
    robot, q0 = _boxed_ur5()
    t = _tilted_target(robot, q0, 20.0)
    res = solve_pose_ik(robot, t)
    assert not res.reachable and res.n_candidates == 0
    assert res.best_position_error_m <= TOL_M
    assert 18.0 <= res.best_axis_error_deg <= 20.0 + 1e-6
    ok = _tilted_target(robot, q0, 0.0)
    with pytest.raises(IKError) as info:
        solve_poses(robot, [ok, t], ids=["fine", "hole-7"])
    err = info.value
    assert "hole-7" in str(err) and "fine" not in str(err) and "axis error" in str(err)
    (u,) = err.unreachable
    assert u["id"] == "hole-7" and u["index"] == 1
    assert u["gap_m"] <= TOL_M
    assert u["axis_error_deg"] == pytest.approx(res.best_axis_error_deg, abs=0.05)
    kept = solve_poses(robot, [ok, t], raise_unreachable=False)
    assert kept[0].reachable and not kept[1].reachable


def test_out_of_reach_position(ur5: Robot) -> None:
    res = solve_pose_ik(ur5, PoseTarget([2.0, 0.0, 0.3], [0, 0, -1]))
    assert not res.reachable
    assert 1.0 < res.best_position_error_m < 1.3
    assert math.isfinite(res.best_axis_error_deg)


def test_tolerance_cone_respected() -> None:
    """With a 25° cone the 20°-tilted target is reachable: the axis lands inside the cone (not
    on it), at the fixed spin; with a 10° cone it is not."""
    robot, q0 = _boxed_ur5()
    t = _tilted_target(robot, q0, 20.0, axis_tolerance_deg=25.0)
    res = solve_pose_ik(robot, t)
    assert res.reachable
    _check_fk(robot, res)
    assert np.all(res.axis_error_deg <= 25.0 + TOL_AXIS_DEG)
    assert np.all(res.axis_error_deg >= 18.0)
    narrow = _tilted_target(robot, q0, 20.0, axis_tolerance_deg=10.0)
    res10 = solve_pose_ik(robot, narrow)
    assert not res10.reachable or np.all(res10.axis_error_deg <= 10.0 + TOL_AXIS_DEG)
    assert not res10.reachable


def test_cone_prefers_the_exact_axis(ur5: Robot, ur5_solved: Any) -> None:
    """On a pose reachable with the exact axis, a cone changes nothing: the axis error is ~0."""
    targets, results = ur5_solved
    t = targets[0]
    res = solve_pose_ik(ur5, PoseTarget(t.position, t.axis, axis_tolerance_deg=5.0))
    assert res.n_candidates == results[0].n_candidates
    assert np.all(res.axis_error_deg <= TOL_AXIS_DEG)


# --------------------------------------------------------------------------------------------
# Other arms and options


def test_redundant_panda_is_a_sample() -> None:
    """A 7-DOF Panda: solutions meet the pose within the limits, flagged as a sample."""
    robot = load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM, tool_frame="panda_hand")
    rng = np.random.default_rng(3)
    q = robot.q_lower + rng.random(7) * (robot.q_upper - robot.q_lower)
    R, p = forward_pose(robot, q)
    params = PoseIKParams(max_redundant_solutions=6)
    res = solve_pose_ik(robot, PoseTarget(p, R[:, 2]), params)
    assert res.sampled and res.reachable
    _check_fk(robot, res)
    for s in res.spin_samples_deg:
        assert len(res.at_spin(float(s))) <= 6
    assert set(res.branches) <= {"front", "back"}


def test_approach_axis_x_of_ee_link(ur5: Robot) -> None:
    """ee_link's x-axis is tool0's z-axis: approach 'x' on ee_link finds the same candidates."""
    ee = load_robot(vendor_urdf(UR5), tool_frame="ee_link")
    t = _random_targets(8, 7)[2]
    res = solve_pose_ik(ee, t, approach_axis="x")
    ref = solve_pose_ik(ur5, t)
    _check_fk(ee, res, "x")
    assert res.n_configurations == ref.n_configurations
    assert len(res.branches) == 8


def test_preferred_seeds(ur5: Robot) -> None:
    """A caller's seed is tried first: with one random seed and none at the other samples, the
    configuration a fixed-spin pose was made from is still found (modulo 2π)."""
    q0 = np.array([0.4, -1.1, 1.3, -1.6, -1.2, 0.5])
    R, p = forward_pose(ur5, q0)
    probe = PoseTarget(p, R[:, 2])
    t = PoseTarget(p, R[:, 2], spin_deg=measure_spin_deg(probe, R))
    res = solve_pose_ik(ur5, t, PoseIKParams(n_seeds=1, n_follow_seeds=0), seeds=q0)
    assert np.any(np.max(np.abs(_wrap(res.q - q0)), axis=1) < 1e-8)
    with pytest.raises(IKError):
        solve_pose_ik(ur5, t, seeds=np.zeros(5))


def test_solutions_records(ur5_solved: Any) -> None:
    _, results = ur5_solved
    res = results[0]
    sols = res.solutions
    assert len(sols) == len(res.q)
    s = sols[5]
    assert_allclose(s.q, res.q[5])
    assert s.branch == res.branch[5] and s.spin_deg == res.spin_deg[5] and s.family == res.family[5]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"axis": [0, 0, 0]}, "axis"),
        ({"axis": [0, float("nan"), 1]}, "axis"),
        ({"position": [0, 1]}, "position"),
        ({"spin": "fixed"}, "spin_deg"),
        ({"spin": "sideways"}, "spin"),
        ({"spin": "free", "spin_deg": 3.0}, "spin_deg"),
        ({"spin_range_deg": (10.0, 0.0)}, "spin_range_deg"),
        ({"spin_range_deg": (0.0, 400.0)}, "spin_range_deg"),
        ({"axis_tolerance_deg": -1.0}, "axis_tolerance_deg"),
        ({"axis_tolerance_deg": 90.0}, "axis_tolerance_deg"),
        ({"spin_reference": [0, 0, 2]}, "spin_reference"),
    ],
)
def test_target_validation(kwargs: dict[str, Any], field: str) -> None:
    args: dict[str, Any] = {"position": [0.4, 0, 0.2], "axis": [0, 0, -1], **kwargs}
    with pytest.raises(IKError) as info:
        PoseTarget(**args)
    assert info.value.field == field


def test_params_validation() -> None:
    assert PoseIKParams.from_dict({"spin_step_deg": 15}).spin_step_deg == 15
    p = PoseIKParams(n_seeds=10)
    assert PoseIKParams.from_dict(p.as_dict()) == p
    with pytest.raises(IKError, match="spin_step"):
        PoseIKParams.from_dict({"spin_stepdeg": 15})
    with pytest.raises(IKError):
        PoseIKParams(spin_step_deg=0.0)
    with pytest.raises(IKError):
        approach_vectors("w")


SPHERICAL_WRIST_URDF = Path(__file__).resolve().parents[2] / "data" / "spherical_wrist6.urdf"


@pytest.mark.parametrize("approach", ["z", "-z"])
def test_spherical_wrist_has_the_same_configurations_at_every_spin(approach: str) -> None:
    """A generic six-axis arm with a spherical wrist and the tool on the last joint's axis: the
    wrist centre does not move with the spin, so every spin sample of a pose has the same
    configurations (8 where the back-shoulder ones reach). Continuation seeds the next sample
    with the last joint turned by the spin step: a run from the previous solution alone spread
    the spin over three joints and missed whole families at some samples (point 17 here). With
    the approach axis -z the spin joint turns the other way."""
    robot = load_robot(SPHERICAL_WRIST_URDF, tool_frame="tool")
    rng = np.random.default_rng(1)
    targets = []
    for _ in range(40):
        R, p = forward_pose(robot, rng.uniform(-math.pi, math.pi, 6))
        targets.append(PoseTarget(p, R[:, 2] if approach == "z" else -R[:, 2]))
    res = solve_poses(
        robot, targets, params=PoseIKParams(include_copies=False), approach_axis=approach
    )
    counts = [[len(r.at_spin(float(s))) for s in r.spin_samples_deg] for r in res]
    assert all(min(c) == max(c) for c in counts), counts
    assert sum(c[0] == 8 for c in counts) >= 36 and all(c[0] in (4, 8) for c in counts)
    assert counts[17] == [8] * 12
