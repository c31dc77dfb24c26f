"""Tests of the task document and the whole-task planner."""

from __future__ import annotations

import concurrent.futures as cf
import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner import (
    EXAMPLES,
    STAGES,
    START_ID,
    IKError,
    PlanCallbacks,
    PlannerError,
    PlanResult,
    Robot,
    Task,
    TaskError,
    check_task,
    example_task,
    plan,
    robot_from_spec,
)
from planner.kinematics.tool import forward_position

FAST_OPTIONS: dict[str, Any] = {
    "transfer": {"max_evaluations": 60},
    "sequencer": {"seed": 3},
}
Q_POINTS = [
    [-0.9, -0.4, 0.3],
    [1.0, 0.7, -0.8],
    [0.2, 0.1, -1.6],
    [-0.3, 0.9, -0.2],
    [0.6, -0.2, -1.0],
]


def q_task(**extra: Any) -> dict[str, Any]:
    """A 5-point task given in joint space (no IK), fast transfer options."""
    doc: dict[str, Any] = {
        "robot": {"builtin": "arm3"},
        "points": [{"id": f"p{k}", "q": q} for k, q in enumerate(Q_POINTS)],
        "options": copy.deepcopy(FAST_OPTIONS),
    }
    doc.update(extra)
    return doc


@pytest.fixture(scope="module")
def open_plan() -> PlanResult:
    """The 5-point open path from the first point."""
    return plan(q_task(dwell_s=0.25))


def legs_sum(doc: dict[str, Any]) -> float:
    return float(sum(leg["duration_s"] for leg in doc["legs"]))


def test_cycle_time_is_the_sum_of_the_legs_plus_dwell(open_plan: PlanResult) -> None:
    """cycle_time_s = sum of leg durations + dwell_s at each of the n points."""
    d = open_plan.as_dict()
    assert len(d["legs"]) == 4
    assert d["cycle_time_s"] == pytest.approx(legs_sum(d) + 0.25 * 5, rel=1e-12)
    assert d["baselines"]["minimum_time"]["cycle_time_s"] == d["cycle_time_s"]


def test_order_starts_at_the_start_and_visits_every_point_once(open_plan: PlanResult) -> None:
    """The order begins at the first point (default start) and is a permutation of the ids."""
    d = open_plan.as_dict()
    assert d["order"][0] == "p0" and d["start"]["id"] == "p0"
    assert sorted(d["order"]) == sorted(p["id"] for p in d["points"])
    assert [leg["from"] for leg in d["legs"]] == d["order"][:-1]
    assert [leg["to"] for leg in d["legs"]] == d["order"][1:]


def test_legs_are_verified_and_match_the_matrix(open_plan: PlanResult) -> None:
    """Every leg was re-timed, verified against the limits, and equals its matrix entry."""
    d = open_plan.as_dict()
    assert d["verified"] is True
    idx = {nid: k for k, nid in enumerate(d["nodes"])}
    for leg in d["legs"]:
        ver = leg["verification"]
        assert ver["ok"] and ver["max_torque_ratio"] <= 1.005 and ver["dt_s"] == 1e-3
        assert leg["duration_s"] == d["matrix_s"][idx[leg["from"]]][idx[leg["to"]]]
        assert leg["duration_s"] <= leg["line_duration_s"]
        u = leg["usage"]
        assert len(u["t_s"]) >= 2 and len(u["torque_ratio"][0]) == 3
        assert max(max(r) for r in u["torque_ratio"]) <= 1.005
        assert u["t_s"][-1] == pytest.approx(leg["duration_s"], rel=1e-9)


def test_minimum_time_plan_beats_both_baselines(open_plan: PlanResult) -> None:
    """Held-Karp (n <= 12) gives the optimum on T: no worse than the tool-path order."""
    d = open_plan.as_dict()
    b = d["baselines"]
    assert d["sequencer"]["method"] == "held-karp" and d["sequencer"]["optimal"]
    assert b["minimum_time"]["cycle_time_s"] <= b["conventional_optimized"]["cycle_time_s"]
    assert b["conventional_optimized"]["cycle_time_s"] <= b["conventional"]["cycle_time_s"]
    assert b["saving_vs_conventional_pct"] >= b["saving_vs_conventional_optimized_pct"] >= 0.0
    conv = b["conventional"]
    assert conv["order"][0] == "p0" and len(conv["legs"]) == 4
    assert conv["cycle_time_s"] == pytest.approx(
        sum(leg["duration_s"] for leg in conv["legs"]) + 0.25 * 5, rel=1e-12
    )


def test_result_is_json_and_has_the_required_fields(open_plan: PlanResult) -> None:
    """The document serializes with allow_nan=False and carries every documented field."""
    d = json.loads(json.dumps(open_plan.as_dict(), allow_nan=False))
    for key in ("order", "cycle_time_s", "legs", "matrix_s", "ik", "baselines", "timings_s"):
        assert key in d
    for leg in d["legs"]:
        assert {"from", "to", "duration_s", "line_duration_s", "params"} <= set(leg)
    assert set(d["timings_s"]) >= {"ik", "matrix", "sequencing", "baselines", "legs", "total"}
    assert np.array(d["matrix_s"], dtype=float).shape == (5, 5)
    assert "trajectory" not in d["legs"][0]


def test_closed_tour_returns_to_the_start() -> None:
    """return_to_start adds the leg back; its cost is the closed-tour cost of T."""
    r = plan(q_task(return_to_start=True))
    d = r.as_dict()
    assert len(d["legs"]) == 5 and d["legs"][-1]["to"] == d["order"][0]
    assert d["cycle_time_s"] == pytest.approx(legs_sum(d), rel=1e-12)
    t = np.array(d["matrix_s"], dtype=float)
    assert np.all(np.isfinite(t))  # the closed tour needs every pair


def test_open_path_does_not_compute_pairs_into_the_start() -> None:
    """Nothing enters the start of an open path, so those cells stay empty (non-reversible)."""
    doc = q_task(
        robot={"builtin": "arm3", "limits": {"waist": {"velocity": [-2.5, 3.0]}}},
    )
    r = plan(doc)
    d = r.as_dict()
    assert d["robot"]["time_reversible"] is False
    assert d["matrix"]["pairs_total"] == 5 * 4 - 4
    assert all(d["matrix_s"][i][0] is None for i in range(1, 5))


def test_start_configuration_is_a_separate_node() -> None:
    """start.q adds the node 'start' (no dwell there) and the order begins with it."""
    r = plan(q_task(start={"q": [0.0, 0.3, -1.2]}, dwell_s=0.1))
    d = r.as_dict()
    assert d["nodes"][0] == START_ID and d["order"][0] == START_ID
    assert len(d["legs"]) == 5
    assert d["cycle_time_s"] == pytest.approx(legs_sum(d) + 0.1 * 5, rel=1e-12)


def test_start_point_by_id() -> None:
    """start.point makes that point the first of the order."""
    d = plan(q_task(start={"point": "p3"})).as_dict()
    assert d["order"][0] == "p3"


def test_trajectories_on_request() -> None:
    """options.output.trajectories adds sampled t, q, qd, qdd, tau per leg."""
    doc = q_task()
    doc["points"] = doc["points"][:3]
    doc["options"]["output"] = {"trajectories": True, "trajectory_dt_s": 0.01}
    d = plan(doc).as_dict()
    for leg in d["legs"]:
        tr = leg["trajectory"]
        assert set(tr) == {"t", "q", "qd", "qdd", "tau"}
        assert tr["t"][-1] == pytest.approx(leg["duration_s"], rel=1e-9)
        assert_allclose(tr["qd"][0], 0.0, atol=1e-9)
        assert_allclose(tr["qd"][-1], 0.0, atol=1e-9)


def test_a_single_point_is_a_trivial_plan() -> None:
    """One point: no legs, the cycle is its dwell."""
    doc = q_task(dwell_s=0.5)
    doc["points"] = doc["points"][:1]
    d = plan(doc).as_dict()
    assert d["order"] == ["p0"] and d["legs"] == [] and d["cycle_time_s"] == 0.5


def test_positions_are_solved_by_ik(arm3: Robot) -> None:
    """Points given as positions get IK configurations whose FK is the position (1e-6 m)."""
    pos = [[0.95, y, z] for y, z in ((-0.2, 0.45), (0.2, 0.45), (0.0, 0.65), (0.2, 0.85))]
    doc = {
        "robot": {"builtin": "arm3"},
        "points": [{"id": f"h{k}", "position": p} for k, p in enumerate(pos)],
        "start": {"q": [0.0, 0.3, -1.2]},
        "options": FAST_OPTIONS,
    }
    d = plan(doc).as_dict()
    for k, info in enumerate(d["ik"]):
        assert info["id"] == f"h{k}" and info["n_solutions"] >= 1
        assert_allclose(forward_position(arm3, np.array(info["q"])), pos[k], atol=1e-6)
        assert_allclose(d["points"][k]["position"], pos[k], atol=1e-6)
    assert len({info["branch"] for info in d["ik"]}) == 1  # one consistent branch


def test_unreachable_points_fail_the_task_naming_every_id() -> None:
    """Two points out of reach: one IKError listing both ids."""
    doc = {
        "robot": {"builtin": "arm3"},
        "points": [
            {"id": "ok1", "position": [0.95, 0.0, 0.45]},
            {"id": "far", "position": [3.0, 0.0, 0.45]},
            {"id": "ok2", "position": [0.95, 0.2, 0.45]},
            {"id": "high", "position": [0.0, 0.0, 2.5]},
        ],
        "options": FAST_OPTIONS,
    }
    with pytest.raises(IKError) as info:
        plan(doc)
    err = info.value
    assert "far" in str(err) and "high" in str(err) and "ok1" not in str(err)
    assert {u["id"] for u in err.unreachable} == {"far", "high"}
    assert {u["index"] for u in err.unreachable} == {1, 3}
    assert all(u["gap_m"] > 0.5 for u in err.unreachable)


def test_out_of_limit_configuration_is_named() -> None:
    """A point q outside the limits raises naming points[k].q[j]."""
    doc = q_task()
    doc["points"][2]["q"] = [0.2, 2.5, -1.6]
    with pytest.raises(PlannerError, match=r"points\[2\]\.q\[1\]"):
        plan(doc)


class _Cancel(PlanCallbacks):
    def should_cancel(self) -> bool:
        return True


class _Record(PlanCallbacks):
    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []
        self.stages: list[str] = []

    def on_progress(self, done: int, total: int) -> None:
        self.calls.append((done, total))

    def on_stage(self, name: str) -> None:
        self.stages.append(name)


def test_cancel_raises_cancelled_error() -> None:
    """A cancel during the fill stops the plan."""
    with pytest.raises(cf.CancelledError):
        plan(q_task(), callbacks=_Cancel())


def test_progress_and_stages_are_reported() -> None:
    """progress ends at (total, total); stages come in order."""
    rec = _Record()
    doc = q_task()
    doc["points"] = doc["points"][:3]
    plan(doc, callbacks=rec)
    assert rec.calls[-1] == (3, 3)
    assert rec.stages == ["ik", "matrix", "sequencing", "baselines", "legs"]
    assert set(rec.stages) <= set(STAGES)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("points"), "points"),
        (lambda d: d.update(points=[]), "points"),
        (lambda d: d["points"][1].update(id="p0"), "points[1].id"),
        (lambda d: d["points"][2].update(q=[0.1, 0.2]), "points[2].q"),
        (lambda d: d["points"][2].update(q=[0.1, math.nan, 0.0]), "points[2].q[1]"),
        (lambda d: d["points"][3].update(position=[1.0, 0.0, 0.4]), "points[3]"),
        (lambda d: d["points"][0].update(colour="red"), "points[0].colour"),
        (lambda d: d.update(dwell_s=-1.0), "dwell_s"),
        (lambda d: d.update(return_to_start="yes"), "return_to_start"),
        (lambda d: d.update(start={"point": "nope"}), "start.point"),
        (lambda d: d.update(start={"q": [0.0, 0.0]}), "start.q"),
        (lambda d: d.update(robot={}), "robot"),
        (lambda d: d.update(bogus=1), "bogus"),
        (lambda d: d["options"].update(transfer={"max_evaluations": -5}), "options.transfer"),
        (lambda d: d["options"].update(sequencer={"population_size": 0}), "options.sequencer"),
        (lambda d: d["options"].update(sequencer={"exact_max_n": 99}), "exact_max_n"),
        (lambda d: d["options"].update(ik={"policy": "widest"}), "options.ik.policy"),
        (lambda d: d["options"].update(output={"trajectory_dt_s": 0.0}), "trajectory_dt_s"),
        (
            lambda d: d["options"].update(transfer={"timing": {"n_intervals": 2}}),
            "options.transfer.timing.n_intervals",
        ),
    ],
)
def test_bad_task_documents_name_the_field(mutate: Any, field: str) -> None:
    """Every malformed document raises TaskError whose field names what is wrong."""
    doc = q_task()
    mutate(doc)
    with pytest.raises(TaskError) as info:
        Task.from_dict(doc)
    assert info.value.field is not None and field in info.value.field
    assert field.split(".")[-1].split("[")[0] in str(info.value)


def test_error_dicts_are_strict_json() -> None:
    """``as_dict`` gives JSON data: lists stay lists, numpy becomes Python, non-finite numbers
    are sent by name."""
    err = TaskError("bad", field="points[1].q", index=np.int64(1), value=np.array([0.5, np.nan]))
    assert err.as_dict() == {
        "type": "TaskError",
        "message": "bad",
        "field": "points[1].q",
        "index": 1,
        "value": [0.5, "nan"],
    }
    odd = TaskError("odd", value={"gap_m": (math.inf, -math.inf), 2: object})
    doc = json.loads(json.dumps(odd.as_dict(), allow_nan=False))
    assert doc["value"] == {"gap_m": ["inf", "-inf"], "2": repr(object)}


def test_duplicate_positions_are_rejected() -> None:
    """Two points at the same position name both indices."""
    doc = {
        "robot": {"builtin": "arm3"},
        "points": [
            {"id": "a", "position": [0.9, 0.0, 0.4]},
            {"id": "b", "position": [0.9, 0.1, 0.4]},
            {"id": "c", "position": [0.9, 0.0, 0.4]},
        ],
    }
    with pytest.raises(TaskError, match=r"points\[2\]\.position .* points\[0\]"):
        Task.from_dict(doc)


def test_task_round_trips_with_defaults() -> None:
    """as_dict fills every default and parses back to an equal task."""
    t = Task.from_dict(q_task(start={"q": [0.0, 0.3, -1.2]}))
    again = Task.from_dict(json.loads(json.dumps(t.as_dict())))
    assert again == t
    assert again.as_dict()["options"]["transfer"]["max_evaluations"] == 60


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_parse(name: str) -> None:
    """The built-in examples are valid task documents of the advertised sizes."""
    t = Task.from_dict(example_task(name))
    assert t.n_points == {"plate": 20, "door": 40, "ur5-panel": 40, "ur5-cell": 16}[name]


# --------------------------------------------------------------------------------------------
# robot.urdf_file


def _arm3_text() -> str:
    from importlib import resources

    return resources.files("planner").joinpath("robots/arm3.urdf").read_text("utf-8")


def _file_task(urdf_file: Any, **robot: Any) -> dict[str, Any]:
    doc = q_task()
    doc["robot"] = {"urdf_file": urdf_file, **robot}
    return doc


def test_urdf_file_is_read_relative_to_base_dir(tmp_path: Path) -> None:
    """A relative robot.urdf_file is read from base_dir (the task file's directory), not the
    current one; the parsed task holds the text as robot.urdf and no path, so it equals the
    same task given the text inline and round-trips without the file."""
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.urdf").write_text(_arm3_text())
    task = Task.from_dict(_file_task("robots/arm.urdf", tool_frame="tool0"), base_dir=tmp_path)
    assert "urdf_file" not in task.robot
    assert task.robot == {"urdf": _arm3_text(), "tool_frame": "tool0"}
    inline = q_task()
    inline["robot"] = {"urdf": _arm3_text(), "tool_frame": "tool0"}
    assert task == Task.from_dict(inline)
    (tmp_path / "robots" / "arm.urdf").unlink()
    assert Task.from_dict(task.as_dict()) == task
    assert robot_from_spec(task.robot).joint_names == ("waist", "shoulder", "elbow")


def test_urdf_file_absolute_or_relative_to_the_current_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An absolute urdf_file ignores base_dir; without base_dir a relative one is read from the
    current directory (like open())."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_arm3_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    task = Task.from_dict(_file_task(str(urdf)), base_dir=elsewhere)
    assert task.robot["urdf"] == _arm3_text()
    monkeypatch.chdir(tmp_path)
    assert Task.from_dict(_file_task("arm.urdf")).robot["urdf"] == _arm3_text()


def test_robot_from_spec_reads_urdf_file(tmp_path: Path) -> None:
    """robot_from_spec loads a urdf_file robot (relative to base_dir) with its load options."""
    (tmp_path / "arm.urdf").write_text(_arm3_text())
    robot = robot_from_spec(
        {"urdf_file": "arm.urdf", "active_joints": ["waist", "shoulder"]}, base_dir=tmp_path
    )
    assert robot.joint_names == ("waist", "shoulder") and robot.urdf == _arm3_text()
    with pytest.raises(TaskError, match="not found") as err:
        robot_from_spec({"urdf_file": "gone.urdf"}, base_dir=tmp_path)
    assert err.value.field == "robot.urdf_file"
    assert str(tmp_path / "gone.urdf") in str(err.value)


def test_missing_urdf_file_names_the_path(tmp_path: Path) -> None:
    """A urdf_file that does not exist is a TaskError on robot.urdf_file naming the path as
    given and as resolved against the task file's directory."""
    with pytest.raises(TaskError) as err:
        Task.from_dict(_file_task("robots/nope.urdf"), base_dir=tmp_path)
    msg = str(err.value)
    assert err.value.field == "robot.urdf_file" and err.value.value == "robots/nope.urdf"
    assert "URDF file not found" in msg
    assert repr(str(tmp_path / "robots" / "nope.urdf")) in msg
    assert f"'robots/nope.urdf' relative to {str(tmp_path)!r}" in msg
    with pytest.raises(TaskError, match=r"/no/such/arm\.urdf") as absolute:
        Task.from_dict(_file_task("/no/such/arm.urdf"), base_dir=tmp_path)
    assert "relative" not in str(absolute.value)


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("adir", "is not a file"),
        ("latin1.urdf", "cannot read the URDF file"),
        (42, "must be the path of a URDF file"),
        ("", "must be the path of a URDF file"),
    ],
    ids=["directory", "not-utf8", "number", "empty"],
)
def test_unusable_urdf_file_is_a_task_error(tmp_path: Path, value: Any, needle: str) -> None:
    """A directory, a file that is not UTF-8 text or a path that is not a string: a TaskError on
    robot.urdf_file, never an OSError or a traceback."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "latin1.urdf").write_bytes(b"<robot name='\xe9'/>")
    with pytest.raises(TaskError, match=needle) as err:
        Task.from_dict(_file_task(value), base_dir=tmp_path)
    assert err.value.field == "robot.urdf_file"


def test_urdf_file_is_one_robot_kind_among_the_others(tmp_path: Path) -> None:
    """urdf_file with urdf (or builtin) is ambiguous: 'exactly one of' lists the four kinds."""
    with pytest.raises(TaskError, match="exactly one of 'builtin', 'urdf', 'urdf_file' or 'id'"):
        Task.from_dict(_file_task("arm.urdf", urdf=_arm3_text()), base_dir=tmp_path)


# --------------------------------------------------------------------------------------------
# Unit hint of unreachable points

MM_HINT = "(the positions look like millimetres; the task document uses metres)"
REACHABLE_M = [[0.95, -0.2, 0.45], [0.95, 0.2, 0.45], [0.95, 0.0, 0.65], [0.6, 0.1, 0.3]]


def _position_task(positions: list[list[float]]) -> dict[str, Any]:
    return {
        "robot": {"builtin": "arm3"},
        "points": [{"id": f"h{k}", "position": p} for k, p in enumerate(positions)],
        "start": {"q": [0.0, 0.3, -1.2]},
        "options": FAST_OPTIONS,
    }


def test_positions_in_millimetres_get_a_unit_hint() -> None:
    """Reachable positions written in millimetres: plan and check_task both fail listing every
    point, and the message ends with the hint that the document uses metres."""
    doc = _position_task([[1000.0 * x for x in p] for p in REACHABLE_M])
    for run in (plan, check_task):
        with pytest.raises(IKError) as info:
            run(doc)
        msg = str(info.value)
        assert msg.endswith(MM_HINT), msg
        assert msg.startswith("4 of 4 task points cannot be reached")
        assert {u["id"] for u in info.value.unreachable} == {"h0", "h1", "h2", "h3"}


@pytest.mark.parametrize(
    ("positions", "hint"),
    [
        ([[3.0, 0.0, 0.45], [0.0, 0.0, 2.5]], False),  # metres, a bit too far
        ([[10.0, 0.0, 0.0]], False),  # 8 m out: no more than a few reaches
        ([[60.0, 0.0, 0.0]], True),  # ~58 m out (> 20 reaches), 0.06 m if millimetres
        ([[5000.0, 0.0, 0.0]], True),  # > 100 m out: millimetres, even if 5 m is too far
        ([[950.0, 0.0, 450.0], [3.0, 0.0, 0.45]], False),  # not every point looks like mm
    ],
    ids=["metres", "ten-metres", "sixty", "five-km", "mixed"],
)
def test_unit_hint_only_when_every_unreachable_point_looks_like_mm(
    positions: list[list[float]], hint: bool
) -> None:
    """The hint needs every unreachable point out of reach by more than 100 m, or by more than
    20 times the robot's reach while within it once divided by 1000; a point a few metres too
    far is a point too far, not a unit mistake."""
    with pytest.raises(IKError) as info:
        check_task(_position_task([REACHABLE_M[0], *positions]))
    assert len(info.value.unreachable) == len(positions)
    assert str(info.value).endswith(MM_HINT) is hint, str(info.value)
