"""Tests of TOPP-RA timing: analytic cases, agreement with toppra, verification, convergence."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner import (
    HermitePath,
    PathTimer,
    Robot,
    TimingError,
    TimingParams,
    TimingStatus,
    load_robot,
    time_path,
)
from planner.timing import kernels
from planner.timing.timer import _ToppraPath

DATA = Path(__file__).resolve().parents[2] / "data"


def one_joint(
    effort: float,
    velocity: float,
    izz: float = 2.0,
    friction: float = 0.0,
    damping: float = 0.0,
    **kw: object,
) -> Robot:
    """A single revolute joint about the vertical axis (gravity does no work)."""
    text = (
        (DATA / "one_joint.urdf.in")
        .read_text()
        .format(effort=effort, velocity=velocity, izz=izz, friction=friction, damping=damping)
    )
    return load_robot(text, **kw)  # type: ignore[arg-type]


def random_path(
    robot: Robot, rng: np.random.Generator, k: int = 2, scale: float = 1.0
) -> HermitePath:
    """A random Hermite path well inside the limits of ``robot``."""
    lo, hi = robot.q_lower * 0.6, robot.q_upper * 0.6
    qa, qb = rng.uniform(lo, hi), rng.uniform(lo, hi)
    return HermitePath(
        qa,
        qb,
        offsets=rng.normal(0, 0.05 * scale, (k, robot.dof)),
        tangent_offsets=rng.normal(0, 0.15 * scale, (k + 2, robot.dof)),
    )


def test_bang_bang_time_of_one_inertia() -> None:
    """One joint, inertia I, torque tau, no velocity bound: T = 2 sqrt(dq I / tau) (0.1 %)."""
    izz, tau, dq = 2.0, 40.0, 1.5
    robot = one_joint(effort=tau, velocity=100.0, izz=izz)
    inertia = izz + 5.0 * 0.0  # mass on the axis: no parallel-axis term
    res = time_path(robot, HermitePath(np.array([-0.5]), np.array([-0.5 + dq])))
    expected = 2 * math.sqrt(dq * inertia / tau)
    assert res.ok
    assert res.duration_s == pytest.approx(expected, rel=1e-3)
    assert res.verification is not None and res.verification.ok


def test_trapezoid_time_when_velocity_binds() -> None:
    """With a velocity bound reached, T = dq / v + v / a, a = tau / I (0.3 %)."""
    izz, tau, v, dq = 2.0, 40.0, 1.0, 2.0
    robot = one_joint(effort=tau, velocity=v, izz=izz)
    res = time_path(robot, HermitePath(np.array([-1.0]), np.array([1.0])))
    a = tau / izz
    assert v * v / a < dq  # the velocity bound is reached
    assert res.duration_s == pytest.approx(dq / v + v / a, rel=3e-3)
    assert res.verification is not None
    assert res.verification.max_velocity_ratio == pytest.approx(1.0, abs=5e-3)


def test_time_only_pass_equals_toppra(arm3: Robot, rng: np.random.Generator) -> None:
    """The compiled time-only pass gives toppra's duration on the same rows (rel 1e-9)."""
    for _ in range(5):
        path = random_path(arm3, rng)
        timer = PathTimer(arm3, path.n_via)
        res = time_path(arm3, path, timer=timer, verify=False)
        assert res.ok
        assert timer.time(path) == pytest.approx(res.duration_s, rel=1e-9)


def test_time_only_pass_matches_stock_toppra(arm3: Robot, rng: np.random.Generator) -> None:
    """On toppra's own discretization, the kernels reproduce the stock pipeline (rel 1e-6).

    Stock: JointTorqueConstraint over pinocchio.rnea (interpolation scheme) +
    JointVelocityConstraint + TOPPRA(seidel) + ParametrizeConstAccel.
    """
    import pinocchio as pin
    import toppra
    import toppra.constraint as tc

    model, data = arm3.model, arm3.model.createData()
    for _ in range(3):
        path = random_path(arm3, rng)
        timer = PathTimer(arm3, path.n_via, TimingParams(n_intervals=100))
        disc = timer.discretize(path, one_sided=True)
        ours = kernels.toppra_time(disc.alpha, disc.beta, disc.gamma, disc.x_max, disc.delta)[0]
        cons = [
            tc.JointTorqueConstraint(
                lambda q, v, a: pin.rnea(model, data, q, v, a),
                np.column_stack([arm3.tau_lower, arm3.tau_upper]),
                np.zeros(3),
                discretization_scheme=tc.DiscretizationType.Interpolation,
            ),
            tc.JointVelocityConstraint(np.column_stack([arm3.v_lower, arm3.v_upper])),
        ]
        algo = toppra.algorithm.TOPPRA(
            cons,
            _ToppraPath(path),
            gridpoints=timer.gridpoints,
            solver_wrapper="seidel",
            parametrizer="ParametrizeConstAccel",
        )
        traj = algo.compute_trajectory(0, 0)
        assert traj is not None
        assert ours == pytest.approx(traj.duration, rel=1e-6)


@pytest.mark.parametrize("n_rows", [4, 12, 24, 26])
def test_newton_projection_equals_all_pairs(n_rows: int, rng: np.random.Generator) -> None:
    """The backward pass's Newton projection gives the all-pairs (Fourier-Motzkin) x range.

    Random stage rows (some x-only, some infeasible) and random next-stage sets: both routes
    agree on emptiness and on the bounds to 1e-12 relative.
    """
    n_empty = 0
    for _ in range(400):
        alpha = rng.normal(0.0, 1.0, n_rows)
        alpha[rng.random(n_rows) < 0.1] = 0.0
        beta = rng.normal(0.0, 1.0, n_rows)
        gamma = rng.normal(1.0, 1.0, n_rows)
        d2 = 2.0 / rng.integers(20, 500)
        k_hi = rng.uniform(0.0, 5.0)
        k_lo = k_hi * rng.uniform(0.0, 0.8)
        x_hi = rng.uniform(0.5, 20.0)
        ref = kernels._x_range(alpha, beta, gamma, d2, k_lo, k_hi, x_hi)
        got = kernels._x_range_newton(alpha, beta, gamma, d2, k_lo, k_hi, x_hi)
        assert math.isnan(ref[0]) == math.isnan(got[0])
        if math.isnan(ref[0]):
            n_empty += 1
            continue
        scale = 1.0 + abs(ref[1])
        assert abs(got[0] - ref[0]) <= 1e-12 * scale
        assert abs(got[1] - ref[1]) <= 1e-12 * scale
    assert 0 < n_empty < 400


@pytest.mark.parametrize("seed", range(6))
def test_trajectories_are_verified_within_half_a_percent(arm3: Robot, seed: int) -> None:
    """Re-checked with pinocchio.rnea every 1 ms, torques and velocities stay within 0.5 %."""
    rng = np.random.default_rng(seed)
    path = (
        random_path(arm3, rng)
        if seed % 2
        else HermitePath(
            rng.uniform(arm3.q_lower * 0.8, arm3.q_upper * 0.8),
            rng.uniform(arm3.q_lower * 0.8, arm3.q_upper * 0.8),
            n_via=2,
        )
    )
    res = time_path(arm3, path, TimingParams(n_intervals=480))
    ver = res.verification
    assert res.ok and ver is not None
    assert ver.dt_s == 1e-3 and ver.n_samples >= res.duration_s / 1e-3
    assert ver.max_torque_ratio <= 1.005
    assert ver.max_velocity_ratio <= 1.005
    assert ver.ok
    # Time-optimal: some limit is actually reached.
    assert max(ver.max_torque_ratio, ver.max_velocity_ratio) > 0.98


@pytest.mark.parametrize("seed", range(4))
def test_duration_is_converged(arm3: Robot, seed: int) -> None:
    """The default final grid is within 0.3 % of the same path's time on a grid 8x finer."""
    rng = np.random.default_rng(100 + seed)
    path = random_path(arm3, rng, scale=1.0)
    params = TimingParams(n_intervals=480)
    coarse = PathTimer(arm3, path.n_via, params).time(path)
    fine = PathTimer(arm3, path.n_via, TimingParams(n_intervals=8 * 480)).time(path)
    assert coarse >= fine * (1 - 1e-6)  # interpolation discretization is conservative
    assert (coarse - fine) / fine <= 3e-3


def test_torque_limited_over_much_of_the_path(arm3: Robot) -> None:
    """On the reference arm a typical move spends a good share of its time on torque limits."""
    path = HermitePath(np.array([-0.8, -0.3, 0.2]), np.array([0.9, 0.6, -0.6]), n_via=2)
    res = time_path(arm3, path)
    assert res.ok and res.trajectory is not None
    from planner import sample_with_torques

    smp = sample_with_torques(arm3, res.trajectory, 1e-3)
    ratio = np.max(np.abs(smp.tau) / arm3.tau_upper, axis=1)
    share = float(np.mean(ratio > 0.97))
    assert share > 0.3, share


def test_path_outside_position_limits_is_infeasible(arm3: Robot) -> None:
    """A path bulging past a position limit gets status POSITION_LIMITS, not a crash."""
    qa = np.array([0.0, 1.8, 0.0])
    qb = np.array([0.5, 1.8, 0.3])
    path = HermitePath(qa, qb, offsets=np.array([[0.0, 0.5, 0.0]]))
    res = time_path(arm3, path)
    assert res.status is TimingStatus.POSITION_LIMITS
    assert math.isinf(res.duration_s) and res.trajectory is None
    assert "position limits" in res.message
    assert math.isinf(PathTimer(arm3, 1).time(path))
    with pytest.raises(TimingError):
        res.raise_for_status()


def test_gravity_beyond_the_torque_limit_is_uncontrollable() -> None:
    """When holding the arm still needs more torque than allowed, status is UNCONTROLLABLE."""
    from planner import load_builtin_robot

    weak = load_builtin_robot("arm3", limits={"shoulder": {"effort": 50.0}})
    path = HermitePath(np.array([0.0, 1.2, 0.0]), np.array([0.3, 1.0, 0.2]))
    res = time_path(weak, path)
    assert res.status is TimingStatus.UNCONTROLLABLE
    assert math.isinf(res.duration_s)


def test_coulomb_and_viscous_friction_are_respected() -> None:
    """With friction the verified torque (rnea + friction) stays within 0.5 % of the limits."""
    robot = one_joint(effort=40.0, velocity=2.0, friction=4.0, damping=6.0)
    assert robot.has_friction and not robot.is_time_reversible
    res = time_path(robot, HermitePath(np.array([-1.0]), np.array([1.2])))
    assert res.ok and res.verification is not None
    assert res.verification.max_torque_ratio <= 1.005
    # Friction costs time compared with the frictionless joint.
    bare = time_path(
        one_joint(effort=40.0, velocity=2.0), HermitePath(np.array([-1.0]), np.array([1.2]))
    )
    assert res.duration_s > bare.duration_s * 1.001


def test_acceleration_limits_are_respected(arm3: Robot) -> None:
    """Optional joint acceleration limits bind and are verified."""
    from planner import load_builtin_robot

    slow = load_builtin_robot("arm3", limits={j: {"acceleration": 3.0} for j in arm3.joint_names})
    path = HermitePath(np.array([-0.8, -0.3, 0.2]), np.array([0.9, 0.6, -0.6]), n_via=1)
    res = time_path(slow, path)
    free = time_path(arm3, path)
    assert res.ok and res.verification is not None
    assert res.verification.max_acceleration_ratio <= 1.005
    assert res.verification.max_acceleration_ratio > 0.98
    assert res.duration_s > free.duration_s


def test_trajectory_sampling_includes_both_ends(arm3: Robot) -> None:
    """sample(dt) starts at 0, ends at the duration, at rest, at the endpoints."""
    path = HermitePath(np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.2, 0.6]), n_via=1)
    traj = time_path(arm3, path).trajectory
    assert traj is not None
    smp = traj.sample(0.004)
    assert smp.t[0] == 0.0 and smp.t[-1] == pytest.approx(traj.duration_s, abs=1e-12)
    assert np.all(np.diff(smp.t) > 0) and np.all(np.diff(smp.t) <= 0.004 + 1e-12)
    assert_allclose(smp.q[0], path.q_start, atol=1e-12)
    assert_allclose(smp.q[-1], path.q_end, atol=1e-9)
    assert_allclose(smp.qd[[0, -1]], 0.0, atol=1e-12)


def test_timing_params_are_validated() -> None:
    """Absurd discretization settings raise TimingError naming the field."""
    with pytest.raises(TimingError, match="n_intervals"):
        TimingParams(n_intervals=2)
    with pytest.raises(TimingError, match="verify_dt_s"):
        TimingParams(verify_dt_s=0.0)
