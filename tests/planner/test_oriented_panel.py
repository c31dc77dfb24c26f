"""planner.examples.oriented_panel_task: its spacing option and the larger panels it allows."""

from __future__ import annotations

import numpy as np
import pytest

from planner.examples import (
    DENSE_PANEL_SPACING_M,
    PANEL_MIN_SPACING_M,
    example_task,
    oriented_panel_task,
)
from planner.exceptions import TaskError


def _positions(doc: dict[str, object]) -> np.ndarray:
    return np.array([p["position"] for p in doc["points"]], dtype=float)  # type: ignore[attr-defined]


def _min_distance(pos: np.ndarray) -> float:
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def test_default_unchanged() -> None:
    """The default spacing is the explicit 3 cm one, for every size that fits it."""
    for n in (1, 2, 40, 120, 170):
        assert oriented_panel_task(n, 3) == oriented_panel_task(n, 3, min_spacing_m=0.03)
    assert example_task("ur5-panel") == oriented_panel_task(40, 0)
    assert _min_distance(_positions(oriented_panel_task(170, 0))) >= PANEL_MIN_SPACING_M - 1e-5


@pytest.mark.parametrize(("n", "spacing"), [(245, None), (245, 0.02), (1000, None), (1000, 0.01)])
def test_large_panels_fit(n: int, spacing: float | None) -> None:
    doc = oriented_panel_task(n, 1, min_spacing_m=spacing)
    pos = _positions(doc)
    assert len(pos) == n
    assert len({p["id"] for p in doc["points"]}) == n
    want = DENSE_PANEL_SPACING_M if spacing is None else spacing
    assert _min_distance(pos) >= want - 1e-5  # rounded to the micrometre
    assert pos[:, 0].min() >= 0.28 and pos[:, 0].max() <= 0.62
    assert pos[:, 1].min() >= -0.32 and pos[:, 1].max() <= 0.32
    axes = np.array([p["axis"] for p in doc["points"]], dtype=float)
    assert np.allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-8)
    assert (axes[:, 2] < 0).all()  # drilled into the surface, from above
    assert oriented_panel_task(n, 1, min_spacing_m=spacing) == doc  # reproducible


def test_example_names_reach_the_larger_panels() -> None:
    assert len(example_task("ur5-panel-245")["points"]) == 245


def test_dense_cells_fill_the_panel() -> None:
    doc = oriented_panel_task(2000, 0)
    assert _min_distance(_positions(doc)) >= DENSE_PANEL_SPACING_M - 1e-5


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_points": 245, "min_spacing_m": 0.03}, "n_points"),
        ({"n_points": 1000, "min_spacing_m": 0.02}, "n_points"),
        ({"n_points": 2001}, "n_points"),
        ({"n_points": 0}, "n_points"),
        ({"n_points": 40, "min_spacing_m": 0.001}, "min_spacing_m"),
        ({"n_points": 40, "min_spacing_m": 0.5}, "min_spacing_m"),
        ({"n_points": 40, "min_spacing_m": True}, "min_spacing_m"),
    ],
)
def test_errors_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(TaskError) as err:
        oriented_panel_task(**kwargs)  # type: ignore[arg-type]
    assert err.value.field == field
