"""The service's bounds on a job (``CYCLETIME_MAX_*``), beyond what the planner itself accepts.

The planner accepts e.g. up to 10 million GA generations; a shared service should not. A task
over a bound gets a 422 naming the field, the bound and the setting that sets it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import planner
from app.core.config import Settings
from app.core.errors import ServiceError

__all__ = ["LimitError", "check_document_limits", "check_robot_limits", "check_task_limits"]


class LimitError(ServiceError, ValueError):
    """A request exceeds one of the service's bounds (a 422, or a 413 for sizes).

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
        super().__init__(message, field=field, value=value, status=status)


def _num(x: float) -> str:
    if isinstance(x, int):
        text = str(x)
        return text if len(text) <= 15 else f"a {len(text)}-digit integer"
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else f"{x:g}"


def _at_most(field: str, value: float | None, bound: float, setting: str) -> None:
    if value is None or value > bound:
        shown = "null (unbounded)" if value is None else _num(value)
        raise LimitError(
            f"{field} = {shown} exceeds this service's bound of {_num(bound)} ({setting})",
            field=field,
            value=value,
        )


# (field, path in the task document, Settings attribute, variable): the bounded options.
_BOUNDS: tuple[tuple[str, tuple[str, ...], str, str], ...] = (
    ("options.transfer.max_evaluations", ("transfer", "max_evaluations"),
     "max_evaluations", "CYCLETIME_MAX_EVALUATIONS"),
    ("options.transfer.polish_evaluations", ("transfer", "polish_evaluations"),
     "max_evaluations", "CYCLETIME_MAX_EVALUATIONS"),
    ("options.process.join_evaluations", ("process", "join_evaluations"),
     "max_evaluations", "CYCLETIME_MAX_EVALUATIONS"),
    # The plan's polish budget in legs, where given (its default is below any order's work).
    ("options.transfer.polish_legs", ("transfer", "polish_legs"),
     "max_points", "CYCLETIME_MAX_POINTS"),
    ("options.transfer.search_intervals", ("transfer", "search_intervals"),
     "max_intervals", "CYCLETIME_MAX_INTERVALS"),
    ("options.transfer.timing.n_intervals", ("transfer", "timing", "n_intervals"),
     "max_intervals", "CYCLETIME_MAX_INTERVALS"),
    ("options.sequencer.generations", ("sequencer", "generations"),
     "max_generations", "CYCLETIME_MAX_GENERATIONS"),
    ("options.sequencer.population_size", ("sequencer", "population_size"),
     "max_population", "CYCLETIME_MAX_POPULATION"),
    ("options.sequencer.ils_iterations", ("sequencer", "ils_iterations"),
     "max_ils_iterations", "CYCLETIME_MAX_ILS_ITERATIONS"),
    ("options.sequencer.warm_ils_iterations", ("sequencer", "warm_ils_iterations"),
     "max_ils_iterations", "CYCLETIME_MAX_ILS_ITERATIONS"),
    ("options.sequencer.max_runtime_s", ("sequencer", "max_runtime_s"),
     "max_sequencer_runtime_s", "CYCLETIME_MAX_SEQUENCER_RUNTIME_S"),
    ("options.ik.n_seeds", ("ik", "n_seeds"), "max_ik_seeds", "CYCLETIME_MAX_IK_SEEDS"),
    ("options.ik.max_iterations", ("ik", "max_iterations"),
     "max_ik_iterations", "CYCLETIME_MAX_IK_ITERATIONS"),
)  # fmt: skip


def _too_many_points(n: int, settings: Settings) -> None:
    if n > settings.max_points:
        raise LimitError(
            f"points: a job may have at most {settings.max_points} points "
            f"(CYCLETIME_MAX_POINTS), got {n}",
            field="points",
            value=n,
        )


def check_document_limits(doc: Mapping[str, Any], settings: Settings) -> None:
    """Raise :class:`LimitError` for the first bound a task document's given values exceed.

    Runs before the planner parses the document: a million points or generations get the
    service's bound in the answer (not the planner's wider range), and cost nothing to refuse.
    Values that are not numbers are left to the planner's own checks.
    """
    points = doc.get("points")
    if isinstance(points, list):
        _too_many_points(len(points), settings)
    options = doc.get("options")
    for field, path, attr, setting in _BOUNDS:
        value: Any = options
        for key in path:
            value = value.get(key) if isinstance(value, Mapping) else None
        if isinstance(value, int | float) and not isinstance(value, bool):
            _at_most(field, value, getattr(settings, attr), setting)


def check_task_limits(task: planner.Task, settings: Settings) -> None:
    """Raise :class:`LimitError` for the first bound the parsed task exceeds (defaults
    included, as the planner resolves them; ``null`` is refused where the planner would take it
    as unbounded). The bounds that depend on the robot are :func:`check_robot_limits`'s."""
    _too_many_points(task.n_points, settings)
    o = task.options
    values = {
        ("transfer", "max_evaluations"): o.transfer.max_evaluations,
        ("transfer", "search_intervals"): o.transfer.search_intervals,
        ("process", "join_evaluations"): o.process.join_evaluations,
        ("transfer", "timing", "n_intervals"): o.transfer.timing.n_intervals,
        ("sequencer", "generations"): o.sequencer.generations,
        ("sequencer", "population_size"): o.sequencer.population_size,
        ("sequencer", "ils_iterations"): o.sequencer.ils_iterations,
        # What a warm-started solve runs (the planner resolves a null).
        ("sequencer", "warm_ils_iterations"): o.sequencer.ils_kicks(warm=True),
        # An explicit wall cap only: null (the default) is no cap, the generation counts
        # above bound the sequencer deterministically.
        ("sequencer", "max_runtime_s"): o.sequencer.max_runtime_s,
        ("ik", "n_seeds"): o.ik.n_seeds,
        ("ik", "max_iterations"): o.ik.max_iterations,
    }
    for field, path, attr, setting in _BOUNDS:
        if path in values:  # the polish budget needs the robot: check_robot_limits
            if path == ("sequencer", "max_runtime_s") and values[path] is None:
                continue
            _at_most(field, values[path], getattr(settings, attr), setting)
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


def check_robot_limits(task: planner.Task, dof: int, settings: Settings) -> None:
    """Raise :class:`LimitError` when a bound that depends on the robot (``dof`` joints) is
    exceeded: the evaluations of the final legs' polish, as the planner resolves them
    (:meth:`planner.TransferParams.polish_budget`), are bounded like ``max_evaluations``."""
    transfer = task.options.transfer
    budget = transfer.polish_budget(dof)
    if budget <= settings.max_evaluations:
        return
    given = transfer.polish_evaluations
    shown = (
        _num(given)
        if given is not None
        else f"null ({_num(budget)} evaluations for this {dof}-joint robot with "
        f"options.transfer.max_evaluations = {_num(transfer.max_evaluations)})"
    )
    raise LimitError(
        f"options.transfer.polish_evaluations = {shown} exceeds this service's bound of "
        f"{_num(settings.max_evaluations)} (CYCLETIME_MAX_EVALUATIONS)",
        field="options.transfer.polish_evaluations",
        value=budget if given is None else given,
    )
