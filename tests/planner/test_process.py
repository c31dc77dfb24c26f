"""Process moves: the straight tool lines (:mod:`planner.timing.straight`), the standoff nodes
(:mod:`planner.process`) and their legs in the plan (kinds, timing, verification, result)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import planner
from planner import plan
from planner.examples import cell_panel_task, example_task
from planner.exceptions import IKError, TaskError
from planner.kinematics.chain import Kinematics
from planner.kinematics.robot import load_builtin_robot
from planner.legs import leg_trajectory
from planner.options import PlanOptions, ProcessOptions
from planner.result import PlanResult
from planner.timing.path import HermitePath
from planner.timing.straight import (
    follow_line,
    line_deviation,
    straight_duration,
    time_straight,
)
from planner.timing.timer import time_path

Q_UR5 = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.4])


def _small_cell(n: int = 4, **process: Any) -> dict[str, Any]:
    """The ur5-cell example with n holes, a coarse spin and a short GA (a quick plan)."""
    doc = cell_panel_task(n)
    doc["options"] = {
        "sequencer": {"seed": 0, "generations": 30, "no_improvement_generations": 10},
        "ik": {"spin_step_deg": 120.0},
        "transfer": {"polish_evaluations": 0},
    }
    if process:
        doc["options"]["process"] = process
    return doc


@pytest.fixture(scope="module")
def ur5():  # type: ignore[no-untyped-def]
    return load_builtin_robot("ur5")


@pytest.fixture(scope="module")
def cell_plan() -> tuple[dict[str, Any], PlanResult]:
    doc = _small_cell()
    return doc, plan(doc)


# ---- options ---------------------------------------------------------------------------------


def test_process_options_defaults_and_validation() -> None:
    """standoff_m defaults to 0.02 m with a cell, 0 without; bad values name their field."""
    p = PlanOptions.from_dict(None).process
    assert p == ProcessOptions() and p.standoff(True) == 0.02 and p.standoff(False) == 0.0
    assert PlanOptions.from_dict({"process": {"standoff_m": 0}}).process.standoff(True) == 0.0
    for bad, where in (
        ({"standoff_m": -0.01}, "options.process.standoff_m"),
        ({"standoff_m": float("nan")}, "options.process.standoff_m"),
        ({"approach_speed_m_s": 0.0}, "options.process.approach_speed_m_s"),
        ({"retract_speed_m_s": "fast"}, "options.process.retract_speed_m_s"),
        ({"stop_at_standoff": 1}, "options.process.stop_at_standoff"),
    ):
        with pytest.raises(TaskError) as e:
            PlanOptions.from_dict({"process": bad})
        assert e.value.field == where, bad
    with pytest.raises(TaskError, match="did you mean 'standoff_m'"):
        PlanOptions.from_dict({"process": {"standof_m": 0.02}})


def test_rest_option_model_has_process() -> None:
    """The REST option models are generated from the dataclasses: process is one of them."""
    from app.schemas.planning import OptionsIn

    m = OptionsIn.model_validate({"process": {"standoff_m": 0.03, "stop_at_standoff": True}})
    assert m.process.standoff_m == 0.03  # type: ignore[attr-defined]
    with pytest.raises(Exception, match="standof_m"):
        OptionsIn.model_validate({"process": {"standof_m": 0.03}})


# ---- the straight line -----------------------------------------------------------------------


@pytest.mark.parametrize("standoff", [0.02, 0.1])
def test_followed_line_stays_on_the_axis(ur5, standoff: float) -> None:  # type: ignore[no-untyped-def]
    """The path starts at the standoff p - d a (1e-9 m, orientation 1e-9 rad) and ends at the
    point's own configuration exactly; densely resampled (2000 points) its tool stays within
    0.1 mm of the axis line and 0.01 deg of the orientation; the joint-space line between
    the same ends does not (more than 0.1 mm off), so the check has teeth."""
    kin = Kinematics(ur5)
    r0, p0 = kin.frame(Q_UR5)
    axis = r0[:, 2]
    line = follow_line(ur5, Q_UR5, standoff)
    assert line is not None
    assert np.array_equal(line.path(1.0), Q_UR5) or np.allclose(line.path(1.0), Q_UR5, atol=1e-15)
    rs, ps = kin.frame(line.path(0.0))
    assert np.linalg.norm(ps - (p0 - standoff * axis)) < 1e-9
    assert np.allclose(rs, r0, atol=1e-9)
    dev, ang = line_deviation(ur5, line.path, p0, axis, r0, samples=2000)
    assert dev <= 1e-4 and ang <= 0.01
    joint_line = HermitePath(line.q_standoff, Q_UR5)
    dev_j, _ = line_deviation(ur5, joint_line, p0, axis, r0, samples=2000)
    assert dev_j > 1e-4
    # the sampled positions run monotonically from the standoff to the point
    s = np.linspace(0, 1, 200)
    along = np.array([(kin.position(q) - p0) @ axis for q in line.path(s)])
    assert along[0] == pytest.approx(-standoff, abs=1e-9) and along[-1] == pytest.approx(0.0)
    assert np.all(np.diff(along) > 0)


def test_line_beyond_reach_is_not_followed(ur5) -> None:  # type: ignore[no-untyped-def]
    """A line that would leave the workspace (0.5 m back from a stretched arm) is None."""
    q = np.array([0.0, -0.05, 0.05, 0.0, 0.0, 0.0])  # nearly straight: singular
    assert follow_line(ur5, q, 0.5, (1.0, 0.0, 0.0)) is None


def test_retract_is_timed_on_the_reversed_path(ur5) -> None:  # type: ignore[no-untyped-def]
    """The retract runs from the point to the standoff and is timed on its own path (the same
    time as time_path of the reversed path, 1e-9 s); the compiled node time agrees with
    toppra's to 1e-6 relative; both are verified."""
    line = follow_line(ur5, Q_UR5, 0.05)
    assert line is not None
    app = time_straight(ur5, line.path)
    ret = time_straight(ur5, line.path.reversed())
    assert app.ok and ret.ok and app.verification.ok and ret.verification.ok  # type: ignore[union-attr]
    tr = ret.trajectory
    assert tr is not None
    smp = tr.sample(1e-3)
    assert np.allclose(smp.q[0], Q_UR5, atol=1e-12)
    assert np.allclose(smp.q[-1], line.q_standoff, atol=1e-12)
    assert ret.duration_s == pytest.approx(
        time_path(ur5, line.path.reversed()).duration_s, abs=1e-9
    )
    for path, res in ((line.path, app), (line.path.reversed(), ret)):
        assert straight_duration(ur5, path) == pytest.approx(res.duration_s, rel=1e-6)


def test_retract_with_friction_is_not_the_approach_reversed() -> None:
    """With Coulomb friction (10 % of the torque limits, half the torque limits) the reversal
    of the approach's trajectory is not feasible for the retract: its own time differs
    (0.122 s approach against 0.150 s retract over 10 cm, measured); timing the retract as
    the approach's time would be off by more than 10 %."""
    r0 = load_builtin_robot("ur5")
    lim = {
        j: {"velocity": 50.0, "effort": 0.5 * float(r0.tau_upper[k]),
            "friction": 0.1 * float(r0.tau_upper[k])}
        for k, j in enumerate(r0.joint_names)
    }  # fmt: skip
    robot = load_builtin_robot("ur5", limits=lim)
    assert not robot.is_time_reversible
    line = follow_line(robot, Q_UR5, 0.1)
    assert line is not None
    app = time_straight(robot, line.path)
    ret = time_straight(robot, line.path.reversed())
    assert app.verification is not None and app.verification.ok
    assert ret.verification is not None and ret.verification.ok
    assert abs(ret.duration_s - app.duration_s) > 0.1 * app.duration_s
    assert straight_duration(robot, line.path.reversed()) == pytest.approx(ret.duration_s, rel=1e-6)


def test_tool_speed_limit(ur5) -> None:  # type: ignore[no-untyped-def]
    """With a 0.05 m/s limit the sampled tool speed stays within 0.05 m/s (+0.5 %) and the 2 cm
    approach takes at least 0.4 s; without it the tool is faster than 0.05 m/s."""
    line = follow_line(ur5, Q_UR5, 0.02)
    assert line is not None
    kin = Kinematics(ur5)
    for limit in (0.05, None):
        res = time_straight(ur5, line.path, speed_m_s=limit)
        assert res.trajectory is not None
        smp = res.trajectory.sample(1e-3)
        speed = []
        for q, qd in zip(smp.q, smp.qd, strict=True):
            _, j6 = kin.jacobian(q)
            speed.append(float(np.linalg.norm(np.asarray(j6)[:3] @ qd)))
        if limit is not None:
            assert max(speed) <= limit * 1.005
            assert res.duration_s >= 0.02 / limit
        else:
            assert max(speed) > 0.05


# ---- the plan --------------------------------------------------------------------------------


def test_cell_plan_visits_every_hole_along_its_axis(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """Legs in time order retract / transfer / approach; every approach ends at its hole (FK
    1e-6 m) and every straight leg, re-timed from the result and sampled at 1 ms, keeps its
    tool within 0.1 mm of the hole's axis line; the cycle is the sum of the legs plus the
    dwells (1e-9 s); every leg is verified (limits and clearance)."""
    doc, result = cell_plan
    ur5 = load_builtin_robot("ur5", tool_offset=doc["robot"]["tool_offset"])
    kin = Kinematics(ur5)
    kinds = [leg.kind for leg in result.legs]
    n = len(result.order)
    # the start is a point: the cycle begins with its retract, and returns (closed tour)
    assert kinds == ["retract", "transfer", "approach"] * n
    assert result.process is not None and result.process.n_straight == 2 * n
    points = {p["id"]: p for p in doc["points"]}
    for k, leg in enumerate(result.legs):
        assert leg.verification is not None and leg.verification.ok
        assert not leg.collisions and leg.min_clearance_m is not None
        if leg.kind == "transfer":
            assert leg.from_id.endswith("@standoff") and leg.to_id.endswith("@standoff")
            continue
        pid = leg.to_id if leg.kind == "approach" else leg.from_id
        hole = np.asarray(points[pid]["position"], dtype=float)
        q_hole = leg.q_to if leg.kind == "approach" else leg.q_from
        r, p = kin.frame(np.asarray(q_hole))
        assert np.linalg.norm(p - hole) < 1e-6
        axis = r[:, 2]
        traj = leg_trajectory(ur5, result, k)
        assert traj is not None and traj.duration_s == pytest.approx(leg.duration_s, abs=1e-12)
        for q in traj.sample(1e-3).q:
            d = kin.position(q) - hole
            assert np.linalg.norm(d - axis * (axis @ d)) <= 1e-4
            assert -0.02 - 1e-4 <= axis @ d <= 1e-6
    moving = sum(leg.duration_s for leg in result.legs)
    assert result.cycle_time_s == pytest.approx(moving + result.total_dwell_s, abs=1e-9)
    straight = sum(leg.duration_s for leg in result.legs if leg.kind != "transfer")
    assert straight == pytest.approx(
        result.process.approach_total_s + result.process.retract_total_s, abs=1e-12
    )
    assert straight > 0.02 * n  # a cycle missing the straight moves would fail
    assert result.verified
    assert result.baselines.minimum_time.cycle_time_s == pytest.approx(
        result.cycle_time_s, rel=1e-5
    )


def test_cell_plan_result_round_trips(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """The result document keeps kinds, speeds and the process section."""
    _, result = cell_plan
    again = PlanResult.from_dict(result.as_dict())
    assert again == result or again.as_dict() == result.as_dict()
    assert [leg["kind"] for leg in result.as_dict()["legs"]][:3] == [
        "retract",
        "transfer",
        "approach",
    ]
    assert "process moves" in result.summary()


def test_cell_plan_is_deterministic(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """The same task plans the same: order, legs' ends and cycle (1e-12 s)."""
    doc, result = cell_plan
    again = plan(doc)
    assert again.order == result.order
    assert [(leg.kind, leg.q_from, leg.q_to) for leg in again.legs] == [
        (leg.kind, leg.q_from, leg.q_to) for leg in result.legs
    ]
    assert again.cycle_time_s == pytest.approx(result.cycle_time_s, abs=1e-12)


def test_standoff_zero_has_no_process_moves() -> None:
    """standoff_m 0 on a cell task: transfers only, point to point, no process section."""
    result = plan(_small_cell(standoff_m=0.0))
    assert result.process is None and "process" not in result.as_dict()
    assert all(leg.kind == "transfer" and "@" not in leg.from_id for leg in result.legs)


def test_position_only_points_get_no_straight_moves() -> None:
    """A 3-axis arm's position points get no straight moves, even with a standoff asked for:
    the plan is the plan without the option (the same cycle, 1e-12 s)."""
    doc = example_task("plate")
    doc["points"] = doc["points"][:4]
    base = plan(doc)
    doc["options"] = {**doc.get("options", {}), "process": {"standoff_m": 0.02}}
    with_opt = plan(doc)
    assert with_opt.process is None
    assert with_opt.cycle_time_s == pytest.approx(base.cycle_time_s, abs=1e-12)
    assert with_opt.order == base.order


@pytest.mark.parametrize("how", ["plan", "check_task"])
def test_unfollowable_lines_refuse_the_point(how: str) -> None:
    """A standoff no candidate can back out to (0.5 m: beyond the arm's reach for the holes)
    is refused with one IKError naming every point, the first one's field and the option;
    the up-front check (what the service runs at submission) raises the same error."""
    doc = _small_cell(2, standoff_m=0.5)
    with pytest.raises(IKError) as e:
        plan(doc) if how == "plan" else planner.check_task(doc, budget_s=60.0)
    ids = [p["id"] for p in doc["points"]]
    assert e.value.field == "points[0].position" and e.value.index == 0
    assert sorted(e.value.value) == sorted(ids)
    assert "options.process.standoff_m" in e.value.message
    assert all(repr(i) in e.value.message for i in ids)
    if how == "check_task":  # a standoff the lines can reach passes the same check
        planner.check_task(_small_cell(2), budget_s=60.0)


# ---- joined motions --------------------------------------------------------------------------


def test_join_paths_is_c1_and_keeps_the_straight_pieces(ur5) -> None:  # type: ignore[no-untyped-def]
    """A retract, a joint-line transfer and an approach joined: q and dq/ds continuous at the
    breaks (1e-6 relative to the tangent's size, from either side 1e-9 apart), the straight
    pieces unchanged (the joined path on a piece's range equals the piece, 1e-12 rad)."""
    from planner.timing.joined import join_paths

    q2 = Q_UR5 + np.array([0.4, 0.2, -0.3, 0.1, 0.2, -0.5])
    a = follow_line(ur5, Q_UR5, 0.02)
    b = follow_line(ur5, q2, 0.02)
    assert a is not None and b is not None
    transfer = HermitePath(a.q_standoff, b.q_standoff, n_via=2)
    jp = join_paths([a.path.reversed(), transfer, b.path], [True, False, True], 0.5)
    p = jp.path
    for s in jp.breaks[1:-1]:
        left, right = p(s - 1e-9, 1), p(s + 1e-9, 1)
        assert np.abs(left - right).max() <= 1e-6 * np.abs(left).max()
        assert np.abs(p(s - 1e-9) - p(s + 1e-9)).max() <= 1e-6
    u = np.linspace(0.0, 1.0, 50)
    b0, b1 = jp.breaks[0], jp.breaks[1]
    assert np.abs(p(b0 + u * (b1 - b0)) - a.path.reversed()(u)).max() <= 1e-12
    b2, b3 = jp.breaks[2], jp.breaks[3]
    assert np.abs(p(b2 + u * (b3 - b2)) - b.path(u)).max() <= 1e-12


def test_joined_plan_passes_the_standoffs_at_speed(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """By default (stop_at_standoff false) some motions are joined: their parts share one
    motion (Leg.joined), pass the standoffs with a joint speed above 0.1 rad/s, and every
    part re-timed from the result has the leg's duration (1e-12 s); the joined cycle is below
    the cycle with stops and is the plan's."""
    doc, result = cell_plan
    ur5 = load_builtin_robot("ur5", tool_offset=doc["robot"]["tool_offset"])
    pr = result.process
    assert pr is not None and not pr.stop_at_standoff and pr.cycle_joined_s is not None
    assert pr.cycle_joined_s < pr.cycle_with_stops_s
    assert result.cycle_time_s == pytest.approx(pr.cycle_joined_s, abs=1e-12)
    joined = [k for k, leg in enumerate(result.legs) if leg.joined is not None]
    assert joined
    for k in joined:
        leg = result.legs[k]
        traj = leg_trajectory(ur5, result, k)
        assert traj is not None and traj.duration_s == pytest.approx(leg.duration_s, abs=1e-12)
        ends = traj.at(np.array([0.0, traj.duration_s]))
        if leg.kind == "retract":
            assert np.linalg.norm(ends.qd[1]) > 0.1 and np.linalg.norm(ends.qd[0]) == 0.0
        elif leg.kind == "approach":
            assert np.linalg.norm(ends.qd[0]) > 0.1 and np.linalg.norm(ends.qd[1]) == 0.0
        else:
            assert np.linalg.norm(ends.qd).min() > 0.1


def test_stops_are_never_faster_than_the_joined_plan() -> None:
    """stop_at_standoff true: no part is joined, the cycle is the cycle with stops, and it is
    not below the default's (joined where faster) on the same task."""
    doc = _small_cell(stop_at_standoff=True)
    stops = plan(doc)
    assert stops.process is not None and stops.process.cycle_joined_s is None
    assert all(leg.joined is None for leg in stops.legs)
    assert stops.cycle_time_s == pytest.approx(stops.process.cycle_with_stops_s, abs=1e-12)
    joined = plan(_small_cell())
    assert joined.order == stops.order
    assert joined.cycle_time_s <= stops.cycle_time_s + 1e-12


def test_join_search_makes_joined_motions_faster(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """The joined motions' search (options.process.join_evaluations, default 300) gives the
    same order a cycle no slower than turning the transfer's ends alone (0), faster on some
    motion; every joined motion stays verified and faster than its stops."""
    _, searched = cell_plan
    plain = plan(_small_cell(join_evaluations=0))
    assert plain.order == searched.order
    assert searched.cycle_time_s <= plain.cycle_time_s + 1e-12
    assert searched.cycle_time_s < plain.cycle_time_s - 1e-4
    assert searched.verified and plain.verified
    assert searched.process is not None and plain.process is not None
    assert searched.process.cycle_with_stops_s == pytest.approx(
        plain.process.cycle_with_stops_s, abs=1e-12
    )


def test_join_budget_is_shared_out() -> None:
    """Each motion's evaluations: the option, within the plan's budget, never below the floor."""
    from planner.options import JOIN_MIN_EVALUATIONS, JOIN_PLAN_EVALUATIONS

    p = ProcessOptions()
    assert p.join_budget(24) == 300
    assert p.join_budget(245) == max(JOIN_MIN_EVALUATIONS, JOIN_PLAN_EVALUATIONS // 245)
    assert p.join_budget(10**6) == JOIN_MIN_EVALUATIONS
    assert ProcessOptions(join_evaluations=0).join_budget(24) == 0
    with pytest.raises(TaskError, match="join_evaluations"):
        ProcessOptions(join_evaluations=-1)


def test_export_covers_every_leg_kind(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """The set-point export replays the whole cycle (straight moves and joined parts):
    its length is the plan's cycle (1e-6 s) and it ends at the last leg's configuration."""
    from planner.outputs.export import ExportParams, cycle_setpoints

    doc, result = cell_plan
    ur5 = load_builtin_robot("ur5", tool_offset=doc["robot"]["tool_offset"])
    sp = cycle_setpoints(ur5, result, ExportParams(period_s=0.008))
    assert sp.cycle_time_s == pytest.approx(result.cycle_time_s, abs=1e-6)
    assert np.allclose(np.asarray(sp.q)[-1], result.legs[-1].q_to, atol=1e-6)


def test_lines_on_workers_are_the_lines_here() -> None:
    """The candidates' straight lines followed on 2 worker processes (the collision world
    rebuilt there from its spec) are exactly those followed in this process, candidates and
    refusals included; a chunk whose worker fails is followed here instead."""
    import concurrent.futures as cf

    from planner.candidates import point_candidates
    from planner.check import collision_prelude, position_policy, prelude
    from planner.collision import TaskCollision
    from planner.process import process_candidates
    from planner.task import Task

    doc = _small_cell(6)
    doc["options"]["ik"] = {"spin_step_deg": 90.0}
    task, robot, start_q, given = prelude(Task.from_dict(doc), None)
    collision = collision_prelude(task, robot, start_q)
    assert isinstance(collision, TaskCollision)
    cands = collision.filter_candidates(
        point_candidates(
            task, robot, start_q, given, all_solutions=True, ik_policy=position_policy(task)
        )
    )
    here_c, here_l = process_candidates(task, robot, cands, collision, 0.02)

    class Broken(cf.Executor):
        def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
            f: cf.Future[Any] = cf.Future()
            f.set_exception(RuntimeError("worker died"))
            return f

    with planner.make_executor(2) as ex:
        runs = [process_candidates(task, robot, cands, collision, 0.02, ex)]
    runs.append(process_candidates(task, robot, cands, collision, 0.02, Broken()))
    for got_c, got_l in runs:
        assert [c.n for c in got_c] == [c.n for c in here_c]
        for a, b in zip(got_c, here_c, strict=True):
            assert np.array_equal(a.q, b.q) and a.fixed == b.fixed
        for a, b in zip(got_l, here_l, strict=True):
            assert np.array_equal(a.approach_s, b.approach_s)
            assert np.array_equal(a.retract_s, b.retract_s)
            for pa, pb in zip(a.paths, b.paths, strict=True):
                assert (pa is None) == (pb is None)
                if pa is not None and pb is not None:
                    assert np.array_equal(pa(np.linspace(0, 1, 7)), pb(np.linspace(0, 1, 7)))


def test_a_cell_plan_is_the_same_serially_and_on_workers() -> None:
    """The same cell task planned in this process and on 2 worker processes gives the same
    plan to the last digit: the workers' lines and collision world are the plan process's
    (the history-free distances themselves: tests/planner/cell/test_clearance.py)."""
    doc = _small_cell(5)
    serial = plan(doc)
    with planner.make_executor(2) as ex:
        pooled = plan(doc, executor=ex)
    assert pooled.order == serial.order
    assert pooled.cycle_time_s == serial.cycle_time_s
    assert [leg.duration_s for leg in pooled.legs] == [leg.duration_s for leg in serial.legs]
