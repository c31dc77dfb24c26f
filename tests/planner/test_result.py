"""Tests of the typed plan result (planner.result): a real small plan, its document, its errors."""

from __future__ import annotations

import copy
import dataclasses
import json
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner
from planner import PlanOptions
from planner.exceptions import PlannerError
from planner.result import Leg, LegUsage, PlanResult, PointIK, SampledTrajectory

POINTS: list[dict[str, Any]] = [
    {"id": "p0", "q": [-0.9, -0.4, 0.3]},
    {"id": "p1", "q": [-0.3, -0.2, 0.6]},
    {"id": "p2", "q": [0.4, -0.5, 0.2]},
    {"id": "p3", "q": [0.9, -0.3, 0.5]},
]
OPTIONS: dict[str, Any] = {"transfer": {"max_evaluations": 40}, "sequencer": {"seed": 3}}
DWELL_S = 0.25


@pytest.fixture(scope="module")
def result() -> PlanResult:
    """A real plan of four joint-space points on the built-in arm, with a dwell."""
    task = {
        "name": "four given points",
        "robot": {"builtin": "arm3"},
        "points": POINTS,
        "dwell_s": DWELL_S,
        "options": OPTIONS,
    }
    return planner.plan(task)


@pytest.fixture(scope="module")
def with_trajectories() -> PlanResult:
    """A real two-point plan whose legs carry their sampled trajectories."""
    options = OPTIONS | {"output": {"trajectories": True}}
    return planner.plan({"robot": {"builtin": "arm3"}, "points": POINTS[:2], "options": options})


@pytest.fixture
def doc(result: PlanResult) -> dict[str, Any]:
    """A fresh copy of the result document, free to mutate."""
    return copy.deepcopy(result.as_dict())


# --------------------------------------------------------------------------------------------
# Round trips


def test_from_dict_inverts_as_dict(result: PlanResult) -> None:
    """Reading the document back gives an equal result."""
    assert PlanResult.from_dict(result.as_dict()) == result


def test_document_is_strict_json_and_round_trips_through_text(result: PlanResult) -> None:
    """The document dumps without NaN/inf and reads back from JSON text to an equal result."""
    text = json.dumps(result.as_dict(), allow_nan=False)
    back = PlanResult.from_dict(json.loads(text))
    assert back == result
    assert back.as_dict() == result.as_dict()


def test_document_holds_only_json_types(result: PlanResult) -> None:
    """as_dict writes plain lists, dicts, strings, numbers, booleans and None, nothing else."""

    def walk(value: Any, path: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                assert isinstance(k, str), path
                walk(v, f"{path}.{k}")
        elif isinstance(value, list):
            for k, v in enumerate(value):
                walk(v, f"{path}[{k}]")
        else:
            assert value is None or type(value) in (str, int, float, bool), path

    walk(result.as_dict(), "")


def test_trajectories_round_trip(with_trajectories: PlanResult) -> None:
    """With output.trajectories every leg carries a sampled trajectory, written and read back."""
    r = with_trajectories
    assert r.legs
    for k, leg in enumerate(r.legs):
        traj = leg.trajectory
        assert isinstance(traj, SampledTrajectory)
        m = len(traj.t)
        assert m >= 2
        assert all(len(rows) == m for rows in (traj.q, traj.qd, traj.qdd))
        assert_allclose(traj.t[0], 0.0, atol=1e-12)
        assert_allclose(traj.t[-1], leg.duration_s, rtol=1e-6, atol=1e-9)
        assert_allclose(traj.q[0], leg.q_from, atol=1e-9)
        assert_allclose(traj.q[-1], leg.q_to, atol=1e-9)
        assert "trajectory" in r.as_dict()["legs"][k]
    assert PlanResult.from_dict(json.loads(json.dumps(r.as_dict(), allow_nan=False))) == r


def test_result_is_frozen(result: PlanResult) -> None:
    """The result and its parts cannot be changed in place."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.cycle_time_s = 0.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.legs[0].duration_s = 0.0  # type: ignore[misc]
    assert isinstance(result.legs, tuple)
    assert isinstance(result.legs[0].usage.t_s, tuple)


# --------------------------------------------------------------------------------------------
# Typed access and the document's keys


def test_typed_access(result: PlanResult) -> None:
    """Parts are typed objects: legs, usage, options, robot."""
    leg = result.legs[0]
    assert isinstance(leg, Leg)
    assert isinstance(leg.duration_s, float) and leg.duration_s > 0.0
    assert isinstance(leg.usage, LegUsage)
    assert isinstance(result.options, PlanOptions)
    assert result.options.transfer.max_evaluations == 40
    assert result.robot.name == "arm3"
    assert result.robot.joint_names == ("waist", "shoulder", "elbow")
    assert result.name == "four given points"
    assert [p.id for p in result.points] == [p["id"] for p in POINTS]
    for p, given in zip(result.points, POINTS, strict=True):
        assert_allclose(p.q, given["q"], rtol=0.0, atol=0.0)
        assert len(p.position) == 3


def test_leg_ids_are_written_under_from_and_to(result: PlanResult) -> None:
    """Leg.from_id / to_id are the keys "from" / "to" in the document, not their Python names."""
    doc = result.as_dict()
    leg = doc["legs"][0]
    assert leg["from"] == result.legs[0].from_id
    assert leg["to"] == result.legs[0].to_id
    assert "from_id" not in leg and "to_id" not in leg
    conv = doc["baselines"]["conventional"]["legs"][0]
    assert "from" in conv and "to" in conv and "from_id" not in conv


def test_omitted_none_fields_are_absent(result: PlanResult) -> None:
    """PointIK branch/fallback/solutions of given points and Leg.trajectory are left out."""
    doc = result.as_dict()
    for ik, ik_doc in zip(result.ik, doc["ik"], strict=True):
        assert isinstance(ik, PointIK)
        assert ik.given is True
        assert ik.branch is None and ik.fallback is None and ik.solutions is None
        assert set(ik_doc) == {"id", "q", "given", "n_solutions"}
    for leg, leg_doc in zip(result.legs, doc["legs"], strict=True):
        assert leg.trajectory is None
        assert "trajectory" not in leg_doc
    # A None without OMIT_NONE is written as null.
    assert all("reversed_from" in leg_doc for leg_doc in doc["legs"])


def test_omitted_fields_read_back_as_none(doc: dict[str, Any]) -> None:
    """A document without the omittable keys reads them as None; null is accepted as well."""
    doc["ik"][0]["branch"] = None
    back = PlanResult.from_dict(doc)
    assert back.ik[0].branch is None
    assert "branch" not in back.as_dict()["ik"][0]


# --------------------------------------------------------------------------------------------
# Consistency of a real plan


def test_cycle_time_is_legs_plus_dwell(result: PlanResult) -> None:
    """cycle_time_s is the sum of the leg durations plus dwell_s at every task point."""
    assert_allclose(result.dwell_s, DWELL_S, rtol=0.0, atol=0.0)
    expected = sum(leg.duration_s for leg in result.legs) + DWELL_S * len(result.points)
    assert_allclose(result.cycle_time_s, expected, rtol=1e-12)
    assert result.baselines.minimum_time.cycle_time_s is not None
    assert_allclose(result.baselines.minimum_time.cycle_time_s, result.cycle_time_s, rtol=1e-12)


def test_legs_follow_the_order(result: PlanResult) -> None:
    """The legs chain the order from the start, one leg per step of the open path."""
    assert not result.return_to_start
    assert result.order[0] == result.start.id
    assert sorted(result.order) == sorted(p["id"] for p in POINTS)
    assert [(leg.from_id, leg.to_id) for leg in result.legs] == list(
        zip(result.order[:-1], result.order[1:], strict=True)
    )
    q = {p.id: p.q for p in result.points}
    for leg in result.legs:
        assert_allclose(leg.q_from, q[leg.from_id], atol=1e-12)
        assert_allclose(leg.q_to, q[leg.to_id], atol=1e-12)


def test_usage_shapes(result: PlanResult) -> None:
    """Every leg's usage has m times and (m, n_dof) ratio rows, spanning the leg."""
    n_dof = len(result.robot.joint_names)
    for leg in result.legs:
        u = leg.usage
        m = len(u.t_s)
        assert m >= 2
        assert np.asarray(u.torque_ratio).shape == (m, n_dof)
        assert np.asarray(u.velocity_ratio).shape == (m, n_dof)
        assert_allclose(u.t_s[-1], leg.duration_s, rtol=1e-6)
        assert np.all(np.diff(u.t_s) > 0.0)


def test_matrix_follows_the_nodes(result: PlanResult) -> None:
    """matrix_s and line_matrix_s are n x n over nodes, zero on the diagonal."""
    n = len(result.nodes)
    assert result.nodes == tuple(p["id"] for p in POINTS)
    for m in (result.matrix_s, result.line_matrix_s):
        assert len(m) == n and all(len(row) == n for row in m)
        diagonal = [m[i][i] for i in range(n)]
        assert None not in diagonal
        assert_allclose(np.array(diagonal, dtype=np.float64), 0.0, atol=1e-12)
    ids = list(result.nodes)
    for leg in result.legs:
        t = result.matrix_s[ids.index(leg.from_id)][ids.index(leg.to_id)]
        assert t is not None
        assert_allclose(leg.duration_s, t, rtol=1e-9)
    assert result.matrix.failures == ()


def test_summary_mentions_the_cycle_time(result: PlanResult) -> None:
    """summary() (and str()) give the cycle time, the point count and the robot."""
    text = result.summary()
    assert f"{result.cycle_time_s:.3f} s" in text
    assert "4 points" in text and "arm3" in text
    assert str(result) == text


# --------------------------------------------------------------------------------------------
# Errors of from_dict name the field path


def _error(doc: Any) -> PlannerError:
    with pytest.raises(PlannerError) as err:
        PlanResult.from_dict(doc)
    return err.value


def test_missing_key_is_named(doc: dict[str, Any]) -> None:
    """A missing key raises PlannerError whose field is its path, legs[0].to."""
    del doc["legs"][0]["to"]
    err = _error(doc)
    assert err.field == "legs[0].to"
    assert "legs[0].to" in str(err) and "missing" in str(err)


def test_missing_top_level_key_is_named(doc: dict[str, Any]) -> None:
    """A missing top-level part is named by its key."""
    del doc["baselines"]
    assert _error(doc).field == "baselines"


def test_unknown_key_is_named(doc: dict[str, Any]) -> None:
    """An unknown key raises PlannerError naming it with its path and listing the fields."""
    doc["legs"][1]["usage"]["jerk_ratio"] = []
    err = _error(doc)
    assert err.field == "legs[1].usage.jerk_ratio"
    assert err.value == "jerk_ratio"
    assert "torque_ratio" in str(err)


def test_unknown_top_level_key_is_named(doc: dict[str, Any]) -> None:
    """An unknown top-level key is named without a leading dot."""
    doc["comment"] = "hello"
    assert _error(doc).field == "comment"


def test_python_name_is_not_a_key(doc: dict[str, Any]) -> None:
    """The Python name from_id is not accepted in place of the JSON key "from"."""
    doc["legs"][0]["from_id"] = doc["legs"][0].pop("from")
    assert _error(doc).field == "legs[0].from_id"


def test_wrong_type_deep_inside_is_named(doc: dict[str, Any]) -> None:
    """A string among the usage times raises PlannerError at legs[0].usage.t_s[3]."""
    doc["legs"][0]["usage"]["t_s"][3] = "0.1"
    err = _error(doc)
    assert err.field == "legs[0].usage.t_s[3]"
    assert err.value == "0.1"
    assert "number" in str(err)


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("verified",), 1, "verified"),
        (("cycle_time_s",), True, "cycle_time_s"),
        (("legs", 0, "n_via"), 1.0, "legs[0].n_via"),
        (("legs", 0, "usage", "torque_ratio", 2), 0.5, "legs[0].usage.torque_ratio[2]"),
        (("matrix_s", 1, 2), "x", "matrix_s[1][2]"),
        (("points", 2, "id"), 7, "points[2].id"),
        (("timings_s", "ik"), None, "timings_s.ik"),
        (("legs", 1), 5, "legs[1]"),
    ],
)
def test_mistyped_values_are_named(
    doc: dict[str, Any], path: tuple[Any, ...], value: Any, field: str
) -> None:
    """A bool for an int/float, a float for an int, a scalar for a list or object is named."""
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    assert _error(doc).field == field


def test_int_is_accepted_for_a_float(doc: dict[str, Any]) -> None:
    """An integer where a float is expected is read as that float."""
    doc["dwell_s"] = 1
    back = PlanResult.from_dict(doc)
    assert isinstance(back.dwell_s, float)
    assert_allclose(back.dwell_s, 1.0, rtol=0.0, atol=0.0)


def test_bad_options_are_named(doc: dict[str, Any]) -> None:
    """The embedded options are checked by PlanOptions and named under options."""
    doc["options"]["transfer"]["max_evaluations"] = "many"
    err = _error(doc)
    assert err.field is not None and err.field.startswith("options.transfer")


@pytest.mark.parametrize("bad", [[1, 2], "result", None, 3.0], ids=["list", "str", "None", "num"])
def test_non_object_is_rejected(bad: Any) -> None:
    """A document that is not an object raises PlannerError saying so."""
    err = _error(bad)
    assert "must be an object" in str(err)
    assert err.field is None


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["points"][1].update(id=d["points"][0]["id"]), "points[1].id"),
        (lambda d: d.update(points=[]), "points"),
        (lambda d: d["points"][0].update(position=[0.1, 0.2]), "points[0].position"),
        (lambda d: d.update(order=[]), "order"),
        (lambda d: d["order"].__setitem__(1, "nowhere"), "order[1]"),
        (lambda d: d["legs"].pop(), "legs"),
        (lambda d: d.update(cycle_time_s=float("nan")), "cycle_time_s"),
    ],
)
def test_inconsistent_documents_are_refused_naming_the_field(
    doc: dict[str, Any], mutate: Any, field: str
) -> None:
    """A document whose parts do not fit together (duplicate ids, an order naming no node, a
    leg missing, a NaN) is refused when read, with the field named."""
    mutate(doc)
    with pytest.raises(PlannerError) as err:
        PlanResult.from_dict(doc)
    assert err.value.field == field
