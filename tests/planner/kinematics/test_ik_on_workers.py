"""solve_positions on an executor: the same results as in this process, in order."""

from __future__ import annotations

import concurrent.futures as cf
from typing import Any

import numpy as np
import pytest

import planner
from planner.examples import panel_task
from planner.kinematics import ik
from planner.kinematics.ik import solve_positions
from planner.kinematics.robot import load_builtin_robot


class _Broken(cf.Executor):
    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        f: cf.Future[Any] = cf.Future()
        f.set_exception(RuntimeError("worker died"))
        return f


def test_points_solved_on_workers_are_the_points_solved_here(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Chunks on 2 worker processes and on an executor whose workers all fail (solved here)
    give every point's solutions exactly as the serial solve, in the points' order."""
    monkeypatch.setattr(ik, "PARALLEL_IK_MIN", 4)
    robot = load_builtin_robot("arm3")
    pts = np.array([p["position"] for p in panel_task(30, 2)["points"]], dtype=float)
    seeds = np.zeros((1, robot.dof))
    here = solve_positions(robot, pts, seeds=seeds)
    with planner.make_executor(2) as ex:
        pooled = solve_positions(robot, pts, seeds=seeds, executor=ex)
    broken = solve_positions(robot, pts, seeds=seeds, executor=_Broken())
    for got in (pooled, broken):
        assert len(got) == len(here)
        for a, b in zip(got, here, strict=True):
            assert len(a.solutions) == len(b.solutions) and a.solutions
            for sa, sb in zip(a.solutions, b.solutions, strict=True):
                assert np.array_equal(sa.q, sb.q)
            assert a.residual_m == b.residual_m
