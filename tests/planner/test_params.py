"""Tests of the one reading of parameter dataclasses from mappings (planner.params)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import pytest

from planner import (
    GAParams,
    IKError,
    IKParams,
    PlannerError,
    SequencingError,
    TaskError,
    TimingError,
    TransferError,
    TransferParams,
)
from planner.params import params_as_dict, params_from_dict
from planner.timing.timer import TimingParams

# Each class, the error its from_dict raises, and an instance far from the defaults.
CLASSES: list[tuple[type[Any], type[PlannerError], Any]] = [
    (TimingParams, TimingError, TimingParams(n_intervals=96, verify_dt_s=2e-3, viscous_passes=0)),
    (
        TransferParams,
        TransferError,
        TransferParams(
            n_via=3,
            free_tangents=False,
            optimizer="none",
            max_evaluations=7,
            offset_step_rad=0.25,
            tangent_step=1.5,
            search_intervals=64,
            timing=TimingParams(n_intervals=200, verify_dt_s=5e-4, viscous_passes=2),
        ),
    ),
    (
        GAParams,
        SequencingError,
        GAParams(population_size=20, elite_count=5, local_search=False, max_runtime_s=None, seed=9),
    ),
    (IKParams, IKError, IKParams(tol_m=2e-6, n_seeds=30, max_iterations=50, seed=4)),
]
IDS = [c[0].__name__ for c in CLASSES]


@pytest.mark.parametrize(("cls", "error", "params"), CLASSES, ids=IDS)
def test_round_trip(cls: type[Any], error: type[PlannerError], params: Any) -> None:
    """from_dict(as_dict()) gives the instance back, through JSON too; {} gives the defaults."""
    doc = params.as_dict()
    assert doc == params_as_dict(params)
    assert cls.from_dict(doc) == params
    assert cls.from_dict(json.loads(json.dumps(doc))) == params
    assert cls.from_dict({}) == cls()
    assert cls.from_dict(cls().as_dict()) == cls()


@pytest.mark.parametrize(("cls", "error", "params"), CLASSES, ids=IDS)
def test_unknown_key_at_top_level(cls: type[Any], error: type[PlannerError], params: Any) -> None:
    """An unknown key raises the class's error naming the key and every allowed name."""
    with pytest.raises(error) as info:
        cls.from_dict({"bogus_option": 1})
    err = info.value
    assert err.field == "bogus_option" and err.value == "bogus_option"
    assert f"unknown {cls.__name__} option 'bogus_option'" in err.message
    allowed = err.message.split("allowed: ", 1)[1]
    assert allowed.split(", ") == sorted(params.as_dict())


@pytest.mark.parametrize(
    ("cls", "typo", "meant"),
    [
        (TimingParams, "n_interval", "n_intervals"),
        (TransferParams, "max_evaluation", "max_evaluations"),
        (GAParams, "popsize", "population_size"),
        (IKParams, "n_seed", "n_seeds"),
    ],
)
def test_unknown_key_suggests_the_closest_name(cls: type[Any], typo: str, meant: str) -> None:
    """A near miss is answered with the allowed name it resembles."""
    with pytest.raises(PlannerError, match=f"did you mean '{meant}'"):
        cls.from_dict({typo: 1})


def test_every_unknown_key_is_listed() -> None:
    """With several unknown keys, the first (sorted) is the field and the others are named."""
    with pytest.raises(SequencingError) as info:
        GAParams.from_dict({"zeta": 1, "alpha": 2, "seed": 1})
    assert info.value.field == "alpha"
    assert "also unknown: 'zeta'" in info.value.message


def test_unknown_nested_key_names_the_full_path() -> None:
    """An unknown key of TransferParams.timing is named by its path, under a caller's prefix."""
    with pytest.raises(TransferError) as info:
        TransferParams.from_dict({"n_via": 1, "timing": {"n_interval": 200}})
    err = info.value
    assert err.field == "timing.n_interval" and err.value == "n_interval"
    assert "unknown TimingParams option 'n_interval' in timing" in err.message
    assert "did you mean 'n_intervals'" in err.message
    assert "allowed: n_intervals, verify_dt_s, viscous_passes" in err.message

    with pytest.raises(TaskError) as info:
        params_from_dict(
            TransferParams,
            {"timing": {"nope": 1}},
            error=TaskError,
            prefix="options.transfer",
        )
    assert info.value.field == "options.transfer.timing.nope"
    assert "in options.transfer.timing" in info.value.message


@pytest.mark.parametrize("value", [5, "fast", [480], None])
def test_nested_non_mapping_is_rejected(value: Any) -> None:
    """A nested params field takes a mapping (or an instance), nothing else."""
    with pytest.raises(TransferError) as info:
        TransferParams.from_dict({"timing": value})
    err = info.value
    assert err.field == "timing" and err.value == value
    assert err.message == (
        f"timing must be a mapping of TimingParams options, got {type(value).__name__}"
    )
    with pytest.raises(TaskError) as task_info:
        params_from_dict(TransferParams, {"timing": value}, error=TaskError, prefix="options.t")
    assert task_info.value.field == "options.t.timing"


def test_nested_instance_is_accepted() -> None:
    """A TimingParams instance for ``timing`` is taken as it is."""
    timing = TimingParams(n_intervals=100)
    assert TransferParams.from_dict({"timing": timing}).timing is timing


@pytest.mark.parametrize(("cls", "error", "params"), CLASSES, ids=IDS)
def test_non_mapping_is_rejected(cls: type[Any], error: type[PlannerError], params: Any) -> None:
    """The document itself must be a mapping; with a prefix, the error is named by it."""
    with pytest.raises(error, match=f"{cls.__name__} options must be a mapping, got list"):
        cls.from_dict([1, 2])
    with pytest.raises(TaskError) as info:
        params_from_dict(cls, "x", error=TaskError, prefix="options.here")
    assert info.value.field == "options.here" and info.value.value == "x"
    assert info.value.message.startswith("options.here must be a mapping of")


def test_bad_nested_value_names_the_full_path() -> None:
    """A value the nested class rejects is named by its path, with the value, as the caller's
    error class."""
    with pytest.raises(TransferError) as info:
        TransferParams.from_dict({"timing": {"n_intervals": 2}})
    err = info.value
    assert err.field == "timing.n_intervals" and err.value == 2
    assert err.message == "timing.n_intervals must be an integer in [4, 100000], got 2"
    assert isinstance(err.__cause__, TimingError)

    with pytest.raises(TaskError) as task_info:
        params_from_dict(
            TransferParams,
            {"timing": {"verify_dt_s": 1.0}},
            error=TaskError,
            prefix="options.transfer",
        )
    assert task_info.value.field == "options.transfer.timing.verify_dt_s"
    assert task_info.value.value == 1.0
    assert task_info.value.message.startswith("options.transfer.timing.verify_dt_s must be in")


@pytest.mark.parametrize(
    ("cls", "error", "doc", "field", "value"),
    [
        (TimingParams, TimingError, {"viscous_passes": 11}, "viscous_passes", 11),
        (TransferParams, TransferError, {"n_via": 11}, "n_via", 11),
        (GAParams, SequencingError, {"population_size": 1}, "population_size", 1),
        (IKParams, IKError, {"max_iterations": -3}, "max_iterations", -3),
    ],
    ids=IDS,
)
def test_bad_top_level_value_is_the_class_error_itself(
    cls: type[Any], error: type[PlannerError], doc: dict[str, Any], field: str, value: Any
) -> None:
    """Without a prefix, the constructor's own error is raised unchanged (same message); under a
    prefix it is named by its full path."""
    with pytest.raises(error) as info:
        cls.from_dict(doc)
    assert type(info.value) is error
    assert info.value.field == field and info.value.value == value
    assert info.value.__cause__ is None
    with pytest.raises(TaskError) as task_info:
        params_from_dict(cls, doc, error=TaskError, prefix="options.x")
    assert task_info.value.field == f"options.x.{field}"
    assert task_info.value.value == value
    assert info.value.message in task_info.value.message or task_info.value.message.startswith(
        f"options.x.{field} "
    )


@dataclass(frozen=True, slots=True)
class _Inner:
    size: int = 1

    def __post_init__(self) -> None:
        if self.size < 1:
            raise TimingError("too small", field="size", value=self.size)


@dataclass(frozen=True, slots=True)
class _Outer:
    inner: _Inner = _Inner()
    other: _Inner = _Inner()

    def __post_init__(self) -> None:
        if self.inner.size > self.other.size:
            raise TimingError("inner must not exceed other")


def test_messages_not_starting_with_the_field_get_the_path_in_front() -> None:
    """A message that does not start with its field's name is prefixed with the full path; an
    error without a field is named by the prefix."""
    with pytest.raises(TransferError) as info:
        params_from_dict(_Outer, {"other": {"size": 0}}, error=TransferError, prefix="p")
    assert info.value.field == "p.other.size"
    assert info.value.message == "p.other.size: too small"
    with pytest.raises(TransferError) as info:
        params_from_dict(_Outer, {"inner": {"size": 3}}, error=TransferError, prefix="p")
    assert info.value.field == "p"
    assert info.value.message == "p: inner must not exceed other"
    with pytest.raises(TimingError) as timing_info:
        params_from_dict(_Outer, {"inner": {"size": 3}}, error=TimingError)
    assert timing_info.value.field is None
    assert timing_info.value.message == "inner must not exceed other"
    assert params_from_dict(_Outer, {"inner": {"size": 2}, "other": {"size": 2}}) == _Outer(
        _Inner(2), _Inner(2)
    )
