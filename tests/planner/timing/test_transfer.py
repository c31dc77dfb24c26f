"""Tests of optimized rest-to-rest transfers."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner import (
    Robot,
    RobotModelError,
    TransferError,
    TransferParams,
    load_builtin_robot,
    load_robot,
    optimize_transfer,
    verify_trajectory,
)
from tests.helpers import vendor_urdf

QA = np.array([-0.9, -0.4, 0.3])
QB = np.array([1.0, 0.7, -0.8])
FAST = TransferParams(n_via=1, max_evaluations=150)


def test_optimized_is_never_slower_than_the_line(arm3: Robot) -> None:
    """The optimized time is <= the straight line's on the same grid, and verified."""
    rng = np.random.default_rng(3)
    for _ in range(4):
        qa = rng.uniform(arm3.q_lower * 0.8, arm3.q_upper * 0.8)
        qb = rng.uniform(arm3.q_lower * 0.8, arm3.q_upper * 0.8)
        res = optimize_transfer(arm3, qa, qb, FAST)
        assert res.ok
        assert res.duration_s <= res.line_duration_s
        assert res.timing.verification is not None and res.timing.verification.ok
        assert res.evaluations <= FAST.max_evaluations
        assert_allclose(res.timing.trajectory.sample(0.01).q[[0, -1]], [qa, qb], atol=1e-9)


def test_optimization_gains_time_on_a_gravity_loaded_move(arm3: Robot) -> None:
    """On a gravity-loaded move (free-path optimum ~14 % below the line) the default
    optimizer finds a path >= 8 % faster than the straight line."""
    qa, qb = np.array([-0.95, 0.0, -1.98]), np.array([-1.78, 0.65, 0.2])
    res = optimize_transfer(arm3, qa, qb, TransferParams())
    assert res.saving >= 0.08, res.saving
    assert not res.path.is_straight()


def test_transfer_is_deterministic(arm3: Robot) -> None:
    """Two runs give bit-identical parameters and durations."""
    a = optimize_transfer(arm3, QA, QB, FAST)
    b = optimize_transfer(arm3, QA, QB, FAST)
    assert a.duration_s == b.duration_s
    assert_allclose(a.params, b.params, rtol=0, atol=0)


def test_reversal_symmetry(arm3: Robot) -> None:
    """Without friction, j->i is i->j played backwards: same time, verified, and the direct
    j->i line time agrees with the i->j one within the discretization (0.3 %)."""
    assert arm3.is_time_reversible
    fwd = optimize_transfer(arm3, QA, QB, FAST)
    back = fwd.reversed(arm3)
    assert back.reversed_from
    assert back.duration_s == pytest.approx(fwd.duration_s, rel=1e-12)
    assert_allclose(back.q_start, QB)
    assert_allclose(back.q_end, QA)
    assert back.timing.verification is not None and back.timing.verification.ok
    traj_f = fwd.timing.trajectory
    traj_b = back.timing.trajectory
    t = np.linspace(0, fwd.duration_s, 50)
    assert_allclose(traj_b.at(t).q, traj_f.at(fwd.duration_s - t).q, atol=1e-9)
    # The same torques, time-reversed.
    ver_f = verify_trajectory(arm3, traj_f)
    assert back.timing.verification.max_torque_ratio == pytest.approx(
        ver_f.max_torque_ratio, rel=1e-3
    )
    direct = optimize_transfer(arm3, QB, QA, TransferParams(optimizer="none"))
    assert direct.line_duration_s == pytest.approx(fwd.line_duration_s, rel=3e-3)


def test_friction_breaks_reversal() -> None:
    """With friction the robot is not time-reversible and reversed() refuses."""
    robot = load_builtin_robot("arm3", limits={"shoulder": {"friction": 20.0, "damping": 5.0}})
    assert not robot.is_time_reversible
    res = optimize_transfer(robot, QA, QB, FAST)
    assert res.ok and res.timing.verification.ok
    with pytest.raises(TransferError, match="friction"):
        res.reversed(robot)


def test_vendor_arm_with_locked_wrist_plans() -> None:
    """UR5 reduced to its first three axes (wrist locked) plans a verified transfer."""
    ur5 = load_robot(
        vendor_urdf("ur_description/urdf/ur5_robot.urdf"),
        active_joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"],
        locked_joints={"wrist_1_joint": -1.57, "wrist_2_joint": 1.57, "wrist_3_joint": 0.0},
    )
    assert ur5.dof == 3
    res = optimize_transfer(ur5, np.array([0.0, -1.5, 1.0]), np.array([1.2, -0.7, 0.3]), FAST)
    assert res.ok and res.duration_s <= res.line_duration_s
    assert res.timing.verification.ok


def test_zero_length_transfer(arm3: Robot) -> None:
    """A transfer to the same configuration is ok and takes no time."""
    res = optimize_transfer(arm3, QA, QA, FAST)
    assert res.ok and res.duration_s == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("qa", "field"),
    [([0.0, 0.0], "q_start"), ([0.0, np.nan, 0.0], "q_start[1]"), ([0.0, 2.5, 0.0], "q_start[1]")],
)
def test_bad_configurations_are_named(arm3: Robot, qa: list[float], field: str) -> None:
    """Wrong length, NaN or out-of-limit configurations raise RobotModelError naming them."""
    with pytest.raises(RobotModelError) as err:
        optimize_transfer(arm3, np.array(qa), QB, FAST)
    assert err.value.field == field


def test_params_are_validated() -> None:
    """Absurd transfer settings raise TransferError naming the field."""
    with pytest.raises(TransferError, match="max_evaluations"):
        TransferParams(max_evaluations=0)
    with pytest.raises(TransferError, match="optimizer"):
        TransferParams(optimizer="magic")
    with pytest.raises(TransferError, match="unknown"):
        TransferParams.from_dict({"budget": 3})
    assert (
        TransferParams.from_dict({"n_via": 1, "timing": {"n_intervals": 200}}).timing.n_intervals
        == 200
    )


def test_line_time_is_toppras_on_the_final_grid(arm3: Robot) -> None:
    """The line's time (from the compiled pass unless the line is the answer) equals toppra's."""
    res = optimize_transfer(arm3, QA, QB, FAST)
    line = optimize_transfer(arm3, QA, QB, TransferParams(n_via=1, optimizer="none"))
    assert res.line_duration_s == pytest.approx(line.duration_s, rel=1e-12)
    assert res.duration_s < res.line_duration_s


def test_warm_start_from_a_nearby_pair(arm3: Robot) -> None:
    """``initial`` starts the search at another pair's solution: deterministic, never worse
    than the line, and, from a near neighbour, at least as good as the cold search."""
    near = optimize_transfer(arm3, QA + 0.03, QB - 0.02, FAST)
    cold = optimize_transfer(arm3, QA, QB, FAST)
    warm = optimize_transfer(arm3, QA, QB, FAST, initial=near.params)
    again = optimize_transfer(arm3, QA, QB, FAST, initial=near.params)
    assert warm.duration_s == again.duration_s
    assert warm.duration_s <= warm.line_duration_s
    assert warm.duration_s <= cold.duration_s * (1 + 1e-3)
    assert warm.evaluations <= FAST.max_evaluations
    with pytest.raises(TransferError, match="initial"):
        optimize_transfer(arm3, QA, QB, FAST, initial=np.zeros(4))
    with pytest.raises(TransferError, match="initial"):
        optimize_transfer(arm3, QA, QB, FAST, initial=np.full(near.params.shape, np.nan))


def test_coarse_phase(arm3: Robot) -> None:
    """``coarse-nelder-mead``: verified, never slower than the line, its coarse evaluations
    counted, deterministic."""
    params = TransferParams(n_via=1, max_evaluations=100, optimizer="coarse-nelder-mead")
    res = optimize_transfer(arm3, QA, QB, params)
    again = optimize_transfer(arm3, QA, QB, params)
    assert res.ok and res.duration_s <= res.line_duration_s
    assert res.timing.verification is not None and res.timing.verification.ok
    assert res.duration_s == again.duration_s
    assert params.max_evaluations < res.evaluations <= 3 * params.max_evaluations
    assert TransferParams.from_dict(params.as_dict()) == params


def test_auto_optimizer_and_polish_budget_follow_the_search_dimension() -> None:
    """``auto``: Nelder-Mead up to 12 search parameters (3 joints at K = 1), the coarse variant
    above; the final legs' polish is 5 x max_evaluations above 12 parameters, else none."""
    p = TransferParams()
    assert p.optimizer == "auto"
    assert (p.method(3), p.method(6)) == ("nelder-mead", "coarse-nelder-mead")
    assert (p.polish_budget(3), p.polish_budget(6)) == (0, 3000)
    assert TransferParams(polish_evaluations=7).polish_budget(3) == 7
    assert TransferParams(optimizer="none", polish_evaluations=7).polish_budget(6) == 0
    assert TransferParams(optimizer="nelder-mead").method(6) == "nelder-mead"
    for bad in (-1, 1.5, True, 100_001):
        with pytest.raises(TransferError) as info:
            TransferParams(polish_evaluations=bad)  # type: ignore[arg-type]
        assert info.value.field == "polish_evaluations"
