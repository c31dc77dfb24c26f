"""The ``legs`` stage on the plan's workers, and the matrix's pair times (the compiled pass).

The legs of an order are a function of their stored outcomes: timed and verified on workers,
or here when a worker fails, they are the legs :func:`planner.legs.build_leg` gives in the
plan's process. The matrix keeps a pair's time from the compiled TOPP-RA pass on the final grid
(``optimize_transfer(retime=False)``), which equals toppra's on the same path.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
from typing import Any

import numpy as np
import pytest

import planner
from planner import TransferParams
from planner.kinematics.robot import load_builtin_robot
from planner.legs import _leg_cell, _legs_on, build_leg
from planner.matrix.fill import fill_transfer_matrix
from planner.options import PlanOptions
from planner.result import Leg
from planner.timing.timer import time_path
from planner.timing.transfer import optimize_transfer


class _Broken(cf.Executor):
    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        f: cf.Future[Any] = cf.Future()
        f.set_exception(RuntimeError("worker died"))
        return f


def _configurations(n: int, seed: int) -> np.ndarray:
    robot = load_builtin_robot("arm3")
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.q_lower + 0.2, -2.5)
    hi = np.minimum(robot.q_upper - 0.2, 2.5)
    return rng.uniform(lo, hi, size=(n, robot.dof))


def _same(a: Leg, b: Leg) -> None:
    assert (a.from_id, a.to_id, a.duration_s, a.params) == (
        b.from_id,
        b.to_id,
        b.duration_s,
        b.params,
    )
    assert a.verification == b.verification
    assert a.usage == b.usage
    assert a.trajectory == b.trajectory


def test_legs_timed_on_workers_are_the_legs_timed_here() -> None:
    """Chunks on 2 worker processes, and on an executor whose every worker fails (timed here),
    give exactly the legs of build_leg, in order; a zero-length leg stays 0 s."""
    robot = load_builtin_robot("arm3")
    q = _configurations(5, seed=3)
    q[4] = q[0]  # a zero-length leg 0 -> 4
    legs_ij = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (2, 1)]
    matrix = fill_transfer_matrix(robot, q, TransferParams(max_evaluations=40), pairs=legs_ij)
    ids = [f"p{v}" for v in range(5)]
    opts = PlanOptions()
    here = [build_leg(robot, matrix, ids, i, j, opts) for i, j in legs_ij]
    assert here[4].duration_s == 0.0
    assert all(leg.verification is None or leg.verification.ok for leg in here)
    cells = [_leg_cell(matrix, ids, i, j) for i, j in legs_ij]
    with planner.make_executor(2) as ex:
        pooled = _legs_on(ex, robot, cells, opts)
    broken = _legs_on(_Broken(), robot, cells, opts)
    for got in (pooled, broken):
        assert len(got) == len(here)
        for a, b in zip(got, here, strict=True):
            _same(a, b)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_matrix_time_of_a_pair_is_toppras(seed: int) -> None:
    """retime=False (the plan's matrix) returns the same path as the default, its time from the
    compiled pass within 1e-12 of toppra's timing of that path, and no trajectory."""
    robot = load_builtin_robot("arm3")
    qa, qb = _configurations(2, seed=seed)
    params = TransferParams(max_evaluations=60)
    full = optimize_transfer(robot, qa, qb, params)
    fast = optimize_transfer(robot, qa, qb, params, retime=False)
    assert fast.ok and full.ok
    assert np.array_equal(fast.params, full.params)
    assert math.isclose(fast.duration_s, full.duration_s, rel_tol=1e-12)
    assert math.isclose(fast.line_duration_s, full.line_duration_s, rel_tol=1e-12)
    assert fast.timing.trajectory is None and full.timing.trajectory is not None
    again = time_path(robot, fast.path, params.timing)
    assert math.isclose(again.duration_s, fast.duration_s, rel_tol=1e-12)


def test_a_plan_over_search_points_searches_each_pair_with_the_scaled_budget() -> None:
    """search_points below the task's size: every exact pair of the plan searched at most the
    scaled budget (the floor of 150 here, under max_evaluations 600), its legs verified."""
    doc = planner.example_task("panel-8")
    doc["options"] = {"transfer": {"search_points": 2}, "sequencer": {"seed": 0}}
    res = planner.plan(doc)
    assert res.verified
    assert res.legs and all(leg.evaluations <= 150 for leg in res.legs)
    full = planner.plan({**doc, "options": {"sequencer": {"seed": 0}}})
    assert max(leg.evaluations for leg in full.legs) > 150
