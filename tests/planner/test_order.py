"""Per-point process times and order constraints in the task and the plan (issue 24, item 1).

Random small tasks on the built-in arm (6-8 points, a cheap transfer budget) with per-point
dwells, precedences (``after``) and groups: every plan and every baseline honours every
constraint, the cycle is the legs plus the dwells, and the order is the Held-Karp optimum of the
plan's own matrix under the same constraints. Each bad constraint is a ``TaskError`` naming the
field and the ids; a task without them is unchanged.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from planner import OrderConstraints, PlanResult, Task, held_karp, load_builtin_robot, plan
from planner.exceptions import TaskError
from planner.outputs.export import cycle_setpoints
from planner.sequencing.exact import order_cost

CHEAP: dict[str, Any] = {
    "transfer": {"max_evaluations": 6, "search_intervals": 30, "timing": {"n_intervals": 60}},
    "sequencer": {"seed": 1},
}


def _random_doc(seed: int) -> dict[str, Any]:
    """A random reachable task on arm3 with dwells, precedences and a group or two."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 9))
    ys = rng.permutation(np.linspace(-0.35, 0.35, n))
    pts: list[dict[str, Any]] = [
        {"id": f"p{k}", "position": [0.9, float(ys[k]), float(rng.uniform(0.4, 0.65))]}
        for k in range(n)
    ]
    for p in pts:
        if rng.random() < 0.6:
            p["dwell_s"] = float(np.round(rng.uniform(0.0, 0.8), 3))
    # Precedences along a random rank (acyclic), never into the start point p0.
    rank = [0, *rng.permutation(np.arange(1, n)).tolist()]
    for _ in range(int(rng.integers(1, 4))):
        a, b = sorted(rng.choice(n, 2, replace=False).tolist(), key=rank.index)
        if b != 0 and f"p{a}" not in pts[b].get("after", []):
            pts[b].setdefault("after", []).append(f"p{a}")
    doc: dict[str, Any] = {
        "robot": {"builtin": "arm3"},
        "points": pts,
        "dwell_s": 0.1,
        "return_to_start": bool(seed % 2),
        "options": CHEAP,
    }
    if seed % 3 == 0:
        doc["start"] = {"q": [0.0, 0.3, -1.2]}
    # One contiguous group, and a named set ordered before it.
    rest = [k for k in range(1, n)]
    members = rng.choice(rest, 3, replace=False).tolist()
    others = [k for k in rest if k not in members][:2]
    doc["groups"] = [
        {"id": "g", "points": [f"p{k}" for k in members]},
        {"id": "s", "points": [f"p{k}" for k in others], "contiguous": False},
    ]
    doc["group_order"] = [["s", "g"]]
    return doc


def _feasible_doc(seed: int) -> dict[str, Any]:
    """:func:`_random_doc`, with constraints dropped until the task is valid."""
    doc = _random_doc(seed)
    for drop in ("group_order", "groups", "after"):
        try:
            Task.from_dict(doc)
            return doc
        except TaskError:
            if drop == "after":
                for p in doc["points"]:
                    p.pop("after", None)
            else:
                doc.pop(drop)
    Task.from_dict(doc)
    return doc


def _cost_matrix(result: PlanResult) -> np.ndarray[Any, np.dtype[np.float64]]:
    assert result.matrix_s is not None
    return np.array([[math.inf if v is None else v for v in row] for row in result.matrix_s])


def _order_idx(result: PlanResult, order: tuple[str, ...]) -> list[int]:
    return [result.nodes.index(i) for i in order]


@pytest.fixture(scope="module", params=[0, 1, 2, 3])
def planned(request: pytest.FixtureRequest) -> tuple[Task, PlanResult]:
    """A random constrained task and its plan."""
    task = Task.from_dict(_feasible_doc(request.param))
    return task, plan(task)


def _constraints(task: Task) -> OrderConstraints:
    cons = task.order_constraints(1 if task.start_kind == "q" else 0)
    assert cons is not None
    return cons


def test_plan_honours_every_constraint(planned: tuple[Task, PlanResult]) -> None:
    """The plan's order is feasible under the task's constraints (over the result's nodes)."""
    task, r = planned
    cons = _constraints(task)
    assert cons.violations(_order_idx(r, r.order)) == ()


def test_baselines_honour_every_constraint(planned: tuple[Task, PlanResult]) -> None:
    """The tool-path baselines keep the same constraints, so savings stay comparable."""
    task, r = planned
    cons = _constraints(task)
    for order in (r.baselines.conventional.order, r.baselines.conventional_optimized.order):
        assert cons.is_feasible(_order_idx(r, order))


def test_cycle_is_legs_plus_dwells(planned: tuple[Task, PlanResult]) -> None:
    """cycle = legs + every point's own dwell (else the task's), 1e-9; each visit reports it."""
    task, r = planned
    want = {p.id: task.dwell_s if p.dwell_s is None else p.dwell_s for p in task.points}
    assert {p.id: p.dwell_s for p in r.points} == want
    assert r.dwell_total_s == pytest.approx(sum(want.values()), abs=1e-12)
    legs = sum(leg.duration_s for leg in r.legs)
    assert r.cycle_time_s == pytest.approx(legs + sum(want.values()), abs=1e-9)
    assert r.baselines.minimum_time.cycle_time_s == pytest.approx(r.cycle_time_s, abs=1e-9)


def test_order_is_the_constrained_held_karp_optimum(planned: tuple[Task, PlanResult]) -> None:
    """The plan's order costs what Held-Karp finds on its own matrix under the constraints."""
    task, r = planned
    cost = _cost_matrix(r)
    start = r.nodes.index(r.start.id)
    _, best = held_karp(cost, start=start, closed=r.return_to_start, constraints=_constraints(task))
    got = order_cost(cost, _order_idx(r, r.order), closed=r.return_to_start)
    assert got == pytest.approx(best, abs=1e-9)


def test_result_document_keeps_the_dwells(planned: tuple[Task, PlanResult]) -> None:
    """The result document round-trips the per-point dwells and the total; the exported cycle
    (set-points) holds each point's own dwell and lasts the plan's cycle."""
    _, r = planned
    back = PlanResult.from_dict(r.as_dict())
    assert [p.dwell_s for p in back.points] == [p.dwell_s for p in r.points]
    assert back.dwell_total_s == r.dwell_total_s
    sp = cycle_setpoints(load_builtin_robot("arm3"), r)
    assert sp.cycle_time_s == pytest.approx(r.cycle_time_s, abs=1e-6)


def test_task_round_trips(planned: tuple[Task, PlanResult]) -> None:
    """Task.as_dict holds the constraints and dwells and reads back to the same task."""
    task, _ = planned
    assert Task.from_dict(task.as_dict()) == task


def test_task_without_constraints_is_unchanged() -> None:
    """No per-point dwell, ``after`` or group: no constraints, the dwell total as before, and
    the document gains no key."""
    doc = _feasible_doc(0)
    doc.pop("groups", None)
    doc.pop("group_order", None)
    for p in doc["points"]:
        p.pop("after", None)
        p.pop("dwell_s", None)
    task = Task.from_dict(doc)
    assert task.order_constraints() is None and not task.has_order_constraints
    assert task.dwell_total_s == task.dwell_s * task.n_points
    out = task.as_dict()
    assert "groups" not in out and "group_order" not in out
    assert all(set(p) == {"id", "position"} for p in out["points"])


def _base() -> dict[str, Any]:
    return {
        "robot": {"builtin": "arm3"},
        "points": [{"id": f"h{k}", "position": [0.9, -0.3 + 0.1 * k, 0.5]} for k in range(5)],
        "groups": [{"id": "left", "points": ["h1", "h2"]}, {"id": "right", "points": ["h3"]}],
    }


def _bad(edit: Any) -> TaskError:
    doc = copy.deepcopy(_base())
    edit(doc)
    with pytest.raises(TaskError) as info:
        Task.from_dict(doc)
    return info.value


def _after(doc: dict[str, Any], k: int, ids: list[str]) -> None:
    doc["points"][k]["after"] = ids


@pytest.mark.parametrize(
    ("edit", "field", "ids"),
    [
        (lambda d: _after(d, 1, ["h9"]), "points[1].after", ["h9"]),
        (lambda d: _after(d, 1, ["h1"]), "points[1].after", ["h1"]),
        (
            lambda d: (_after(d, 3, ["h4"]), _after(d, 4, ["h3"])),
            "points[",
            ["h3", "h4"],
        ),
        (
            lambda d: d["groups"].append({"id": "x", "points": ["h2", "h4"]}),
            "groups[2].points",
            ["h2", "left", "x"],
        ),
        (
            lambda d: d["groups"].append({"id": "x", "points": ["h7"]}),
            "groups[2].points",
            ["h7"],
        ),
        (lambda d: d.update(group_order=[["left", "rihgt"]]), "group_order[0]", ["rihgt"]),
        (
            lambda d: d.update(group_order=[["left", "right"], ["right", "left"]]),
            "group_order",
            ["left", "right"],
        ),
        (lambda d: _after(d, 0, ["h4"]), "start.point", ["h0", "h4"]),
        (  # h3 after h1 and h2 after h3: the group {h1, h2} cannot stay contiguous
            lambda d: (_after(d, 3, ["h1"]), _after(d, 2, ["h3"])),
            "groups",
            ["h1", "h2", "h3"],
        ),
        (lambda d: d["points"][2].update(dwell_s=-1.0), "points[2].dwell_s", []),
        (lambda d: d["points"][2].update(dwell_s=4000.0), "points[2].dwell_s", []),
    ],
)
def test_bad_constraints_name_the_field_and_ids(edit: Any, field: str, ids: list[str]) -> None:
    """Unknown ids (with the closest), a point after itself, a cycle, a point in two contiguous
    groups, a group cycle, a start that cannot be first, a contradiction through contiguity, a
    dwell out of range: each a TaskError whose field and value/message name them."""
    err = _bad(edit)
    assert err.field is not None and err.field.startswith(field)
    text = f"{err} {err.value}"
    for i in ids:
        assert repr(i) in str(err) or i in str(err.value), text


def test_unknown_group_suggests_the_closest() -> None:
    """A misspelt group id in group_order gets a "did you mean"."""
    err = _bad(lambda d: d.update(group_order=[["left", "rihgt"]]))
    assert "did you mean 'right'" in str(err)


def test_lazy_matrix_honours_the_constraints() -> None:
    """A lazy matrix's rounds (sequence on estimates, confirm the order's pairs) keep every
    constraint, and the cycle is the legs plus the dwells."""
    doc = _feasible_doc(3)
    doc["options"] = {**CHEAP, "matrix": {"mode": "lazy"}}
    task = Task.from_dict(doc)
    r = plan(task)
    assert r.matrix.mode == "lazy"
    assert _constraints(task).violations(_order_idx(r, r.order)) == ()
    assert _constraints(task).is_feasible(_order_idx(r, r.baselines.conventional.order))
    legs = sum(leg.duration_s for leg in r.legs)
    assert r.cycle_time_s == pytest.approx(legs + task.dwell_total_s, abs=1e-9)
