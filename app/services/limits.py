"""The service's bounds on a job (``CYCLETIME_MAX_*``), beyond what the planner itself accepts.

The planner accepts e.g. up to 10 million GA generations; a shared service should not. A task
over a bound gets a 422 naming the field, the bound and the setting that sets it.
"""

from __future__ import annotations

from typing import Any

import planner
from app.core.config import Settings

__all__ = ["LimitError", "check_task_limits"]


class LimitError(ValueError):
    """A request exceeds one of the service's bounds.

    Parameters
    ----------
    message
        What is too large, the bound and the setting.
    field
        The offending field (``points``, ``options.sequencer.generations``...).
    value
        The offending value.
    status
        HTTP status: 422 (too many points, absurd options) or 413 (too large).
    """

    def __init__(self, message: str, *, field: str, value: Any = None, status: int = 422):
        super().__init__(message)
        self.message, self.field, self.value, self.status = message, field, value, status

    def as_dict(self) -> dict[str, Any]:
        """Structured form, like :meth:`planner.PlannerError.as_dict`."""
        out: dict[str, Any] = {"type": "LimitError", "message": self.message, "field": self.field}
        if self.value is not None:
            out["value"] = self.value
        return out


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _at_most(field: str, value: float | None, bound: float, setting: str) -> None:
    if value is None or value > bound:
        shown = "null (unbounded)" if value is None else _num(value)
        raise LimitError(
            f"{field} = {shown} exceeds this service's bound of {_num(bound)} ({setting})",
            field=field,
            value=value,
        )


def check_task_limits(task: planner.Task, settings: Settings) -> None:
    """Raise :class:`LimitError` for the first bound the parsed task exceeds."""
    if task.n_points > settings.max_points:
        raise LimitError(
            f"points: a job may have at most {settings.max_points} points "
            f"(CYCLETIME_MAX_POINTS), got {task.n_points}",
            field="points",
            value=task.n_points,
        )
    o = task.options
    checks: list[tuple[str, float | None, float, str]] = [
        ("options.transfer.max_evaluations", o.transfer.max_evaluations,
         settings.max_evaluations, "CYCLETIME_MAX_EVALUATIONS"),
        ("options.transfer.search_intervals", o.transfer.search_intervals,
         settings.max_intervals, "CYCLETIME_MAX_INTERVALS"),
        ("options.transfer.timing.n_intervals", o.transfer.timing.n_intervals,
         settings.max_intervals, "CYCLETIME_MAX_INTERVALS"),
        ("options.sequencer.generations", o.sequencer.generations,
         settings.max_generations, "CYCLETIME_MAX_GENERATIONS"),
        ("options.sequencer.population_size", o.sequencer.population_size,
         settings.max_population, "CYCLETIME_MAX_POPULATION"),
        ("options.sequencer.ils_iterations", o.sequencer.ils_iterations,
         settings.max_ils_iterations, "CYCLETIME_MAX_ILS_ITERATIONS"),
        ("options.sequencer.max_runtime_s", o.sequencer.max_runtime_s,
         settings.max_sequencer_runtime_s, "CYCLETIME_MAX_SEQUENCER_RUNTIME_S"),
        ("options.ik.n_seeds", o.ik.n_seeds, settings.max_ik_seeds, "CYCLETIME_MAX_IK_SEEDS"),
        ("options.ik.max_iterations", o.ik.max_iterations,
         settings.max_ik_iterations, "CYCLETIME_MAX_IK_ITERATIONS"),
    ]  # fmt: skip
    for field, value, bound, setting in checks:
        _at_most(field, value, bound, setting)
    if o.trajectories:
        # Legs last about a second: the embedded trajectories hold ~n / dt samples in all.
        estimate = task.n_points / o.trajectory_dt_s
        if estimate > settings.max_trajectory_samples:
            raise LimitError(
                f"options.output.trajectories: about {estimate:.0f} samples at "
                f"trajectory_dt_s = {o.trajectory_dt_s:g} s exceed this service's bound of "
                f"{settings.max_trajectory_samples} (CYCLETIME_MAX_TRAJECTORY_SAMPLES); use a "
                "larger trajectory_dt_s or fetch legs from /v1/jobs/{id}/legs/{k}/trajectory",
                field="options.output.trajectory_dt_s",
                value=o.trajectory_dt_s,
            )
