"""The sequencer's default budget is deterministic: counts of generations, never the clock.

A wall-time cap (``max_runtime_s``) is an explicit option only, and the result says when it
bound (``stopped_by``).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from planner.exceptions import SequencingError
from planner.sequencing.sequencer import GAParams, solve_sequence
from planner.sequencing.stop import (
    FirstOf,
    MaxIterations,
    MaxRuntime,
    NoImprovement,
    stopped_by,
)


def _robot_like(n: int, seed: int = 1) -> np.ndarray:
    """(n, n) a robot-like asymmetric matrix: the slowest joint's time between random
    configurations of a 3-joint arm, a little of the others, a settling constant."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, [2.0, 1.0, 1.5], size=(n, 3))
    d = q[None, :, :] - q[:, None, :]
    v = np.where(d >= 0.0, [2.0, 1.5, 1.8], [1.8, 1.2, 2.0])
    t = np.abs(d) / v
    return np.asarray(t.max(axis=2) + 0.05 * np.sqrt((t**2).sum(axis=2)) + 0.1)


def test_the_default_has_no_wall_cap() -> None:
    """The default budget is generation counts only: no MaxRuntime among its criteria."""
    params = GAParams()
    assert params.max_runtime_s is None
    crit = params.stop_criterion(1000)
    assert isinstance(crit, FirstOf)
    assert not any(isinstance(c, MaxRuntime) for c in crit.criteria)
    capped = GAParams(max_runtime_s=5.0).stop_criterion(1000)
    assert isinstance(capped, FirstOf)
    assert any(isinstance(c, MaxRuntime) for c in capped.criteria)


def test_generations_scale_with_the_size() -> None:
    """At most ceil(node_generations / n) generations: small tasks keep ``generations``."""
    params = GAParams()
    assert params.generations_for(12) == params.generations_for(50) == 1000
    assert params.generations_for(100) == 500
    assert params.generations_for(1000) == 50
    assert params.generations_for(5000) == 10
    assert params.generations_for(10**7) == 1
    assert GAParams(node_generations=None).generations_for(5000) == 1000
    assert GAParams(generations=50).generations_for(10) == 50


@pytest.mark.parametrize("value", [0, -1, 1.5, True])
def test_a_bad_node_budget_names_the_field(value: object) -> None:
    with pytest.raises(SequencingError) as err:
        GAParams(node_generations=value)  # type: ignore[arg-type]
    assert err.value.field == "node_generations"


def test_stopped_by_names_the_first_criterion_that_fired() -> None:
    crit = FirstOf(MaxIterations(2), NoImprovement(5))
    assert not crit(1.0) and not crit(1.0)
    assert crit(1.0)
    assert stopped_by(crit) == "generations"
    crit = FirstOf(MaxIterations(100), NoImprovement(1))
    assert not crit(1.0)
    assert crit(1.0)
    assert stopped_by(crit) == "no_improvement_generations"
    assert stopped_by(lambda cost: True) == "stop"


def test_the_result_reports_what_stopped_the_search() -> None:
    """The GA names its stopping criterion; an explicit tiny wall cap shows ``max_runtime_s``;
    the exact methods name none."""
    cost = _robot_like(60)
    fast = GAParams(ils_iterations=20, warm_ils_iterations=None)
    r = solve_sequence(cost, params=fast)
    assert r.stopped_by in ("generations", "no_improvement_generations")
    assert "stopped by" in r.summary()
    few = solve_sequence(cost, params=GAParams(generations=3, ils_iterations=20))
    assert few.stopped_by == "generations" and few.generations == 3
    capped = solve_sequence(cost, params=GAParams(ils_iterations=200, max_runtime_s=1e-6))
    assert capped.stopped_by == "max_runtime_s"
    assert solve_sequence(cost[:8, :8]).stopped_by is None  # Held-Karp
    assert solve_sequence(cost, stop=MaxIterations(1), params=fast).stopped_by == "generations"


def _burn() -> subprocess.Popen[bytes]:
    """A side process that keeps one core busy until it is ended."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_same_request_same_plan_under_load() -> None:
    """The same 300-node round (a cold solve, then a warm one on a changed matrix, as a lazy
    plan runs them) gives the identical order and cost with a busy core beside it; a wall cap
    would make them depend on the load (its run reports ``stopped_by: max_runtime_s``)."""
    cost = _robot_like(300)
    rng = np.random.default_rng(7)
    changed = cost * rng.uniform(0.97, 1.03, size=cost.shape)
    params = GAParams(ils_iterations=60, warm_ils_iterations=20, no_improvement_generations=8)

    def rounds() -> tuple[tuple[int, ...], float, tuple[int, ...], float, str | None]:
        cold = solve_sequence(cost, closed=True, params=params)
        warm = solve_sequence(changed, closed=True, params=params, initial=cold.order)
        assert warm.stopped_by != "max_runtime_s"
        return cold.order, cold.cost_s, warm.order, warm.cost_s, warm.stopped_by

    t0 = time.perf_counter()
    quiet = rounds()
    quiet_s = time.perf_counter() - t0
    burner = _burn()
    try:
        t0 = time.perf_counter()
        busy = rounds()
        busy_s = time.perf_counter() - t0
        # With a wall cap just under the quiet run's, the busy run would stop elsewhere: the
        # explicit cap is reported as what ended the search.
        capped = solve_sequence(
            cost, closed=True, params=GAParams(ils_iterations=60, max_runtime_s=1e-3)
        )
    finally:
        burner.kill()
        burner.wait()
    assert busy == quiet
    assert capped.stopped_by == "max_runtime_s"
    assert quiet_s < 30.0 and busy_s < 60.0
