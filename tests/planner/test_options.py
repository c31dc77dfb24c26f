"""Tests of planner.options: every task option is a field of a parameter dataclass, read by
planner.params (one mechanism: the same unknown-key error everywhere)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from planner import PlanOptions, TaskError
from planner.options import IKOptions, OutputOptions, SequencerOptions, ToolOptions


def test_every_section_is_a_parameter_dataclass() -> None:
    """Each field of PlanOptions is a frozen dataclass with defaults: nothing is read by hand."""
    for f in dataclasses.fields(PlanOptions):
        value = getattr(PlanOptions(), f.name)
        assert dataclasses.is_dataclass(value), f.name
        assert type(value)() == value  # its defaults are the parsed defaults


def test_round_trip() -> None:
    """from_dict(as_dict()) is the identity, for defaults and for set values."""
    doc = {
        "sequencer": {"exact_max_n": 5, "seed": 3},
        "ik": {"policy": "gtsp", "spin_step_deg": 45, "n_seeds": 8},
        "output": {"trajectories": True, "usage_samples": 10},
        "tool": {"approach_axis": "-z", "spin_deg": 10.0},
        "matrix": {"mode": "lazy"},
        "transfer": {"timing": {"n_intervals": 100}},
    }
    opts = PlanOptions.from_dict(doc)
    assert PlanOptions.from_dict(opts.as_dict()) == opts
    assert PlanOptions.from_dict(PlanOptions().as_dict()) == PlanOptions.from_dict(None)
    assert opts.exact_max_n == 5 and opts.ik_policy == "gtsp" and opts.spin_step_deg == 45.0
    assert opts.trajectories and opts.usage_samples == 10
    assert opts.tool.approach_axis == (0.0, 0.0, -1.0)
    assert opts.tool.spin == "fixed"  # inferred from spin_deg


@pytest.mark.parametrize(
    ("doc", "field", "meant"),
    [
        ({"transfr": {}}, "options.transfr", "transfer"),
        ({"transfer": {"max_evals": 1}}, "options.transfer.max_evals", "max_evaluations"),
        ({"transfer": {"timing": {"n_interval": 1}}}, "options.transfer.timing.n_interval",
         "n_intervals"),
        ({"sequencer": {"exact_max": 3}}, "options.sequencer.exact_max", "exact_max_n"),
        ({"ik": {"spin_step": 3}}, "options.ik.spin_step", "spin_step_deg"),
        ({"output": {"trajectory": True}}, "options.output.trajectory", "trajectories"),
        ({"matrix": {"moed": "lazy"}}, "options.matrix.moed", "mode"),
        ({"tool": {"approach": "z"}}, "options.tool.approach", "approach_axis"),
    ],
)  # fmt: skip
def test_an_unknown_key_is_named_with_the_closest_name_and_the_allowed_ones(
    doc: dict[str, Any], field: str, meant: str
) -> None:
    """Every section answers an unknown key alike: its path, 'did you mean', the allowed keys."""
    with pytest.raises(TaskError) as err:
        PlanOptions.from_dict(doc)
    assert err.value.field == field
    assert f"did you mean {meant!r}?" in err.value.message
    assert "; allowed: " in err.value.message


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"sequencer": {"exact_max_n": 17}}, "options.sequencer.exact_max_n"),
        ({"sequencer": {"population_size": 1}}, "options.sequencer.population_size"),
        ({"ik": {"policy": "best"}}, "options.ik.policy"),
        ({"ik": {"spin_step_deg": 0.5}}, "options.ik.spin_step_deg"),
        ({"ik": {"n_seeds": 0}}, "options.ik.n_seeds"),
        ({"output": {"trajectory_dt_s": 2.0}}, "options.output.trajectory_dt_s"),
        ({"output": {"dense_matrix": 1}}, "options.output.dense_matrix"),
        ({"tool": {"approach_axis": [0, 0, 0]}}, "options.tool.approach_axis"),
        ({"tool": {"orientation": "any"}}, "options.tool.orientation"),
        ({"tool": {"spin_deg": 1.0, "spin_range_deg": [0, 1]}}, "options.tool.spin_deg"),
        ({"transfer": []}, "options.transfer"),
        ([], "options"),
    ],
)
def test_a_bad_value_is_a_task_error_naming_its_path(doc: Any, field: str) -> None:
    """Whatever section raises, the error is a TaskError whose field is the full path."""
    with pytest.raises(TaskError) as err:
        PlanOptions.from_dict(doc)
    assert err.value.field == field


def test_sections_validate_themselves() -> None:
    """Built directly, the sections check their values too (no parser needed)."""
    with pytest.raises(Exception, match="exact_max_n"):
        SequencerOptions(exact_max_n=-1)
    with pytest.raises(Exception, match="policy"):
        IKOptions(policy="x")
    with pytest.raises(TaskError, match="usage_samples"):
        OutputOptions(usage_samples=1)
    assert ToolOptions(approach_axis="x").approach_axis == (1.0, 0.0, 0.0)  # type: ignore[arg-type]
