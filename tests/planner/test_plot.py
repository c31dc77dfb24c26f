"""Tests of the plan picture (planner.plot), on synthetic result documents."""

from __future__ import annotations

import io
import itertools
import logging
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread
from numpy.testing import assert_allclose

from planner.exceptions import PlannerError
from planner.plot import DEFAULT_FIGSIZE, _parse, plot_plan, save_plan_plot

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _small(doc: Any) -> bytes:
    """Render at 400 x 320 px: fast, and still draws every element."""
    return plot_plan(doc, dpi=40, figsize=(10.0, 8.0))


def _result(
    n: int,
    rng: np.random.Generator,
    *,
    closed: bool = False,
    dwell_s: float = 0.5,
    usage: bool = True,
    baselines: bool = True,
    m: int = 20,
) -> dict[str, Any]:
    """A result document shaped like the planner's: n points on a plate, random usage curves."""
    xy = rng.uniform([-0.4, 0.6], [0.4, 1.1], (n, 2))
    points = [
        {"id": f"h{k + 1}", "position": [float(x), float(y), 0.35], "q": [0.0, 0.5, -0.5]}
        for k, (x, y) in enumerate(xy)
    ]
    ids = [f"h{k + 1}" for k in range(n)]
    order = [ids[0], *rng.permutation(ids[1:]).tolist()]
    conventional = [ids[0], *sorted(ids[1:], key=lambda i: float(xy[ids.index(i), 0]))]
    tour = [*order, order[0]] if closed and n > 1 else order
    legs = []
    for a, b in itertools.pairwise(tour):
        duration = 0.3 + float(rng.uniform(0.0, 0.5))
        leg: dict[str, Any] = {
            "from": a,
            "to": b,
            "duration_s": duration,
            "line_duration_s": 1.1 * duration,
        }
        if usage:
            t = np.linspace(0.0, duration, m)
            leg["usage"] = {
                "t_s": t.tolist(),
                "torque_ratio": rng.uniform(0.0, 1.0, (m, 3)).tolist(),
                "velocity_ratio": np.abs(np.sin(np.pi * t / duration))[:, None]
                .repeat(3, axis=1)
                .tolist(),
            }
        legs.append(leg)
    cycle = sum(leg["duration_s"] for leg in legs) + dwell_s * n
    doc: dict[str, Any] = {
        "robot": {"name": "arm3", "joint_names": ["waist", "shoulder", "elbow"]},
        "points": points,
        "start": dict(points[0]),
        "return_to_start": closed,
        "order": order,
        "cycle_time_s": cycle,
        "dwell_s": dwell_s,
        "legs": legs,
    }
    if baselines:
        doc["baselines"] = {
            "conventional": {"order": conventional, "cycle_time_s": 1.15 * cycle},
            "conventional_optimized": {"order": conventional, "cycle_time_s": 1.05 * cycle},
            "minimum_time": {"order": order, "cycle_time_s": cycle},
            "saving_vs_conventional_pct": 13.0,
            "saving_vs_conventional_optimized_pct": 4.8,
        }
    return doc


def _image(png: bytes) -> np.ndarray[Any, np.dtype[np.float32]]:
    """Decode PNG bytes to an (h, w, channels) array, checking the signature first."""
    assert png[:8] == PNG_SIGNATURE
    return np.asarray(imread(io.BytesIO(png), format="png"))


def _assert_picture(png: bytes, width_px: int, height_px: int) -> None:
    """The PNG decodes to the expected size and is not blank."""
    img = _image(png)
    assert img.shape[:2] == (height_px, width_px)
    assert float(img[..., :3].std()) > 0.05


def test_png_has_the_requested_size(rng: np.random.Generator) -> None:
    """20 points: a valid PNG of exactly figsize * dpi pixels, not blank."""
    png = plot_plan(_result(20, rng), dpi=50, figsize=(8.0, 6.0))
    _assert_picture(png, 400, 300)


def test_default_size(rng: np.random.Generator) -> None:
    """Without options the picture is DEFAULT_FIGSIZE at 110 dpi."""
    png = plot_plan(_result(20, rng))
    w, h = DEFAULT_FIGSIZE
    _assert_picture(png, round(w * 110), round(h * 110))


def _single(rng: np.random.Generator) -> dict[str, Any]:
    return _result(1, rng)


def _many(rng: np.random.Generator) -> dict[str, Any]:
    return _result(300, rng, m=8)


def _closed(rng: np.random.Generator) -> dict[str, Any]:
    return _result(8, rng, closed=True, dwell_s=0.0)


def _some_usage_missing(rng: np.random.Generator) -> dict[str, Any]:
    doc = _result(12, rng)
    for k in (0, 4, 5):
        del doc["legs"][k]["usage"]
    return doc


def _no_usage(rng: np.random.Generator) -> dict[str, Any]:
    return _result(12, rng, usage=False)


def _no_baselines(rng: np.random.Generator) -> dict[str, Any]:
    return _result(12, rng, baselines=False)


def _conventional_without_order(rng: np.random.Generator) -> dict[str, Any]:
    doc = _result(12, rng)
    del doc["baselines"]["conventional"]["order"]
    del doc["baselines"]["saving_vs_conventional_pct"]
    return doc


def _minimal(rng: np.random.Generator) -> dict[str, Any]:
    doc = _result(6, rng)
    return {"points": doc["points"], "order": doc["order"]}


def _separate_start(rng: np.random.Generator) -> dict[str, Any]:
    doc = _result(10, rng, closed=True)
    doc["start"] = {"id": "start", "position": [0.0, 0.3, 0.6], "q": [0.0, 0.0, 0.0]}
    first, last = doc["order"][0], doc["order"][-1]
    doc["order"].insert(0, "start")
    doc["legs"].insert(0, {"from": "start", "to": first, "duration_s": 0.8})
    doc["legs"][-1] = {**doc["legs"][-1], "from": last, "to": "start"}
    doc["baselines"]["conventional"]["order"].insert(0, "start")
    return doc


def _zero_duration_leg(rng: np.random.Generator) -> dict[str, Any]:
    doc = _result(5, rng)
    doc["legs"][1]["duration_s"] = 0.0
    doc["legs"][1]["usage"] = {"t_s": [], "torque_ratio": [], "velocity_ratio": []}
    return doc


CASES = {
    "single point": _single,
    "300 points": _many,
    "closed tour": _closed,
    "some usage missing": _some_usage_missing,
    "no usage": _no_usage,
    "no baselines": _no_baselines,
    "conventional without order": _conventional_without_order,
    "points and order only": _minimal,
    "separate start": _separate_start,
    "zero-duration leg": _zero_duration_leg,
}


@pytest.mark.parametrize("case", list(CASES))
def test_renders_every_shape_of_result(case: str, rng: np.random.Generator) -> None:
    """From 1 to 300 points, with optional parts missing, the picture renders at full size."""
    png = _small(CASES[case](rng))
    _assert_picture(png, 400, 320)


def test_save_plan_plot_writes_the_png(tmp_path: Path, rng: np.random.Generator) -> None:
    """save_plan_plot writes a PNG of the requested size and returns its path."""
    out = save_plan_plot(_result(20, rng), tmp_path / "plan.png", dpi=30, figsize=(10.0, 9.0))
    assert out == tmp_path / "plan.png"
    _assert_picture(out.read_bytes(), 300, 270)


def test_save_plan_plot_accepts_a_string_path(tmp_path: Path, rng: np.random.Generator) -> None:
    """A str path works too."""
    out = save_plan_plot(_result(3, rng), str(tmp_path / "plan.png"), dpi=20)
    assert out.read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.parametrize("field", ["points", "order"])
def test_missing_required_field_is_named(field: str, rng: np.random.Generator) -> None:
    """A result without points or order raises PlannerError naming the field."""
    doc = _result(5, rng)
    del doc[field]
    with pytest.raises(PlannerError, match=field) as err:
        plot_plan(doc)
    assert err.value.field == field


def _bad_position(doc: dict[str, Any]) -> None:
    doc["points"][3]["position"] = [0.1, float("nan"), 0.2]


def _no_position(doc: dict[str, Any]) -> None:
    del doc["points"][3]["position"]


def _unknown_in_order(doc: dict[str, Any]) -> None:
    doc["order"][2] = "nowhere"


def _empty_points(doc: dict[str, Any]) -> None:
    doc["points"] = []


def _empty_order(doc: dict[str, Any]) -> None:
    doc["order"] = []


def _duplicate_id(doc: dict[str, Any]) -> None:
    doc["points"][4]["id"] = doc["points"][1]["id"]


MALFORMED = [
    pytest.param(_bad_position, "points[3].position", id="nan position"),
    pytest.param(_no_position, "points[3].position", id="no position"),
    pytest.param(_unknown_in_order, "order[2]", id="unknown id in order"),
    pytest.param(_empty_points, "points", id="empty points"),
    pytest.param(_empty_order, "order", id="empty order"),
    pytest.param(_duplicate_id, "points[4].id", id="duplicate id"),
]


@pytest.mark.parametrize(("mutate", "field"), MALFORMED)
def test_malformed_field_is_named(
    mutate: Callable[[dict[str, Any]], None], field: str, rng: np.random.Generator
) -> None:
    """Malformed points or order raise PlannerError whose field names the offending element."""
    doc = _result(6, rng)
    mutate(doc)
    with pytest.raises(PlannerError) as err:
        plot_plan(doc)
    assert err.value.field == field
    assert field in str(err.value)


def test_not_a_mapping_is_rejected() -> None:
    """A result that is not a JSON object raises PlannerError."""
    with pytest.raises(PlannerError, match="JSON object"):
        plot_plan([1, 2, 3])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("options", "field"),
    [({"dpi": 0}, "dpi"), ({"figsize": (8.0, -1.0)}, "figsize"), ({"figsize": (8.0,)}, "figsize")],
)
def test_bad_render_options_are_named(
    options: dict[str, Any], field: str, rng: np.random.Generator
) -> None:
    """A non-positive dpi or a malformed figsize raises PlannerError naming it."""
    with pytest.raises(PlannerError) as err:
        plot_plan(_result(3, rng), **options)
    assert err.value.field == field


def test_mismatched_usage_is_skipped_with_a_warning(
    rng: np.random.Generator, caplog: pytest.LogCaptureFixture
) -> None:
    """Usage whose rows do not match t_s is left out (logged), and the picture still renders."""
    doc = _result(6, rng)
    doc["legs"][2]["usage"]["torque_ratio"] = doc["legs"][2]["usage"]["torque_ratio"][:-3]
    with caplog.at_level(logging.WARNING, logger="planner.plot"):
        png = _small(doc)
    _assert_picture(png, 400, 320)
    assert "legs[2].usage.torque_ratio" in caplog.text


@pytest.mark.parametrize("closed", [False, True])
def test_timeline_matches_the_planner_cycle_time(closed: bool, rng: np.random.Generator) -> None:
    """Legs plus one dwell per task point add up to cycle_time_s, open or closed."""
    doc = _result(9, rng, closed=closed, dwell_s=0.4)
    plan = _parse(doc)
    assert len(plan.dwells) == 9
    assert len(plan.legs) == (9 if closed else 8)
    assert_allclose(plan.total_s, doc["cycle_time_s"], rtol=1e-12)
    starts = [leg.start_s for leg in plan.legs]
    assert starts == sorted(starts)


def test_renders_concurrently_from_threads(rng: np.random.Generator) -> None:
    """Pictures rendered from several threads at once are all valid (no pyplot global state)."""
    docs = [_result(n, rng) for n in (2, 10, 30, 60)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        pngs = list(pool.map(_small, docs))
    for png in pngs:
        _assert_picture(png, 400, 320)


def test_import_is_light_and_pyplot_is_never_used() -> None:
    """Importing planner.plot loads no matplotlib; rendering never imports matplotlib.pyplot."""
    code = (
        "import sys, planner.plot as p; "
        "light = 'matplotlib' not in sys.modules; "
        "png = p.plot_plan({'points': [{'id': 'a', 'position': [0, 0, 0]}], 'order': ['a']}, "
        "dpi=20); "
        "print(light, 'matplotlib.pyplot' in sys.modules, png[:4] == b'\\x89PNG')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False", "True"]
