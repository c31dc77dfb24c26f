"""Stopping criteria of the genetic sequencer, after PyVRP's ``pyvrp/stop/``.

A criterion is any callable ``(best_cost: float) -> bool`` (:class:`StopCriterion`). The
sequencer calls it once per generation, before running the generation, with the best cost found
so far (s); it returns ``True`` to stop. Criteria are stateful (they count calls or start a
clock on their first call), so use a fresh instance per solve.

* :class:`MaxIterations` — at most n generations.
* :class:`MaxRuntime` — stop once the wall time since the first call exceeds a budget.
* :class:`NoImprovement` — stop after n generations without a strictly better best cost.
* :class:`MinGain` — stop once a generation shortened the best cost by less than a fraction of it.
* :class:`FirstOf` — stop as soon as any of several criteria says so (and remember which).

Each criterion carries a ``name``, the option it stands for (``"generations"``,
``"no_improvement_generations"``, ``"max_runtime_s"``, ``"min_gain"``): :func:`stopped_by` reads
which one ended a search, as the sequencer's result reports it.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

from planner.exceptions import SequencingError

__all__ = [
    "FirstOf",
    "MaxIterations",
    "MaxRuntime",
    "MinGain",
    "NoImprovement",
    "StopCriterion",
    "stopped_by",
]


@runtime_checkable
class StopCriterion(Protocol):
    """Decides, once per generation, whether the search should stop."""

    def __call__(self, best_cost: float) -> bool:
        """Return ``True`` to stop, given the best cost found so far, s."""
        ...


def _check_count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SequencingError(
            f"{name} must be an integer >= 0, got {value!r}", field=name, value=value
        )
    return value


class MaxIterations:
    """Stop after ``max_iterations`` generations (0: before the first).

    Parameters
    ----------
    max_iterations
        Number of generations allowed, >= 0.
    """

    name = "generations"

    def __init__(self, max_iterations: int) -> None:
        self.max_iterations = _check_count("max_iterations", max_iterations)
        self._calls = 0

    def __call__(self, best_cost: float) -> bool:
        self._calls += 1
        return self._calls > self.max_iterations


class MaxRuntime:
    """Stop once more than ``max_runtime_s`` s of wall time passed since the first call.

    Parameters
    ----------
    max_runtime_s
        Wall-time budget, s, >= 0.
    """

    name = "max_runtime_s"

    def __init__(self, max_runtime_s: float) -> None:
        if (
            isinstance(max_runtime_s, bool)
            or not isinstance(max_runtime_s, int | float)
            or not math.isfinite(max_runtime_s)
            or max_runtime_s < 0
        ):
            raise SequencingError(
                f"max_runtime_s must be a finite number >= 0 s, got {max_runtime_s!r}",
                field="max_runtime_s",
                value=max_runtime_s,
            )
        self.max_runtime_s = float(max_runtime_s)
        self._start: float | None = None

    def __call__(self, best_cost: float) -> bool:
        now = time.perf_counter()
        if self._start is None:
            self._start = now
        return now - self._start > self.max_runtime_s


class NoImprovement:
    """Stop after ``max_generations`` consecutive generations without a better best cost.

    The first call only records the cost; each later call without a strictly lower cost counts
    one stale generation, and the criterion fires when ``max_generations`` are counted (0: at
    the first call).

    Parameters
    ----------
    max_generations
        Generations allowed without a strict improvement, >= 0.
    """

    name = "no_improvement_generations"

    def __init__(self, max_generations: int) -> None:
        self.max_generations = _check_count("max_generations", max_generations)
        self._best = math.inf
        self._stale = 0

    def __call__(self, best_cost: float) -> bool:
        if best_cost < self._best:
            self._best = best_cost
            self._stale = 0
        else:
            self._stale += 1
        return self._stale >= self.max_generations


class MinGain:
    """Stop once the last generation shortened the best cost by less than ``fraction`` of it.

    The first call only records the cost; each later call compares it with the previous one
    and fires when ``previous - best_cost < fraction * best_cost`` (a generation that found
    nothing better fires too). Deterministic: it reads costs, never the clock. The budget then
    follows what a search can still gain: a warm-started round on a matrix that barely changed
    stops after its first quiet generation.

    Parameters
    ----------
    fraction
        Least relative gain per generation, in [0, 1); 0 fires only on a generation without
        any gain.
    """

    name = "min_gain"

    def __init__(self, fraction: float) -> None:
        if (
            isinstance(fraction, bool)
            or not isinstance(fraction, int | float)
            or not 0.0 <= fraction < 1.0
        ):
            raise SequencingError(
                f"fraction must be a number in [0, 1), got {fraction!r}",
                field="min_gain",
                value=fraction,
            )
        self.fraction = float(fraction)
        self._last: float | None = None

    def __call__(self, best_cost: float) -> bool:
        last, self._last = self._last, best_cost
        if last is None:
            return False
        if not math.isfinite(best_cost):  # nothing to measure a gain against
            return False
        gain = last - best_cost
        return gain <= 0.0 or gain < self.fraction * best_cost


class FirstOf:
    """Stop as soon as any of the criteria says so; every criterion sees every call.

    ``fired`` holds the criteria that said so at the stopping call (empty until then).

    Parameters
    ----------
    *criteria
        At least one :class:`StopCriterion`.
    """

    def __init__(self, *criteria: StopCriterion) -> None:
        if not criteria:
            raise SequencingError("FirstOf needs at least one criterion", field="criteria")
        for k, crit in enumerate(criteria):
            if not callable(crit):
                raise SequencingError(
                    f"criteria[{k}] is not callable: {crit!r}", field="criteria", index=k
                )
        self.criteria = tuple(criteria)
        self.fired: tuple[StopCriterion, ...] = ()

    def __call__(self, best_cost: float) -> bool:
        # Evaluate all (no short-circuit) so that counting criteria stay in step.
        says = [crit(best_cost) for crit in self.criteria]
        self.fired = tuple(c for c, s in zip(self.criteria, says, strict=True) if s)
        return bool(self.fired)


def stopped_by(criterion: StopCriterion) -> str:
    """The name of what stopped a search run under ``criterion``, after it said so: the
    ``name`` of the first criterion of a :class:`FirstOf` that fired (``"stop"`` for a
    criterion without a name).
    """
    if isinstance(criterion, FirstOf) and criterion.fired:
        criterion = criterion.fired[0]
    name = getattr(criterion, "name", None)
    return name if isinstance(name, str) else "stop"
