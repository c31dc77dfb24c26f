"""Tests of the plan picture (planner.outputs.plot) on synthetic results from complete documents."""

from __future__ import annotations

import io
import itertools
import json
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

from planner import PlanOptions, Robot
from planner.exceptions import PlannerError
from planner.outputs.plot import DEFAULT_FIGSIZE, _view, plot_plan, save_plan_plot
from planner.result import PlanResult

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JOINTS = ["waist", "shoulder", "elbow"]
OPTIONS_DOC: dict[str, Any] = PlanOptions.from_dict({}).as_dict()

Doc = dict[str, Any]


def _small(result: PlanResult) -> bytes:
    """Render at 400 x 320 px: fast, and still draws every element."""
    return plot_plan(result, dpi=40, figsize=(10.0, 8.0))


def _leg(a: Doc, b: Doc, duration: float, usage: Doc) -> Doc:
    """A leg document between two node documents (each with id and q)."""
    return {
        "from": a["id"],
        "to": b["id"],
        "q_from": list(a["q"]),
        "q_to": list(b["q"]),
        "duration_s": duration,
        "line_duration_s": 1.1 * duration,
        "saving_pct": 100.0 / 11.0 if duration > 0.0 else None,
        "n_via": 1,
        "params": [0.01] * 12,
        "evaluations": 40,
        "reversed_from": None,
        "verification": None
        if duration == 0.0
        else {
            "dt_s": 0.001,
            "n_samples": max(2, int(duration / 0.001) + 1),
            "max_torque_ratio": 0.99,
            "max_velocity_ratio": 1.0,
            "max_acceleration_ratio": 0.0,
            "max_position_excess": 0.0,
            "ok": True,
        },
        "usage": usage,
        "kind": "transfer",
    }


def _usage(duration: float, rng: np.random.Generator, m: int) -> Doc:
    """Usage samples of a leg: m times, random torque shares, a sine velocity profile."""
    t = np.linspace(0.0, duration, m)
    vel = np.abs(np.sin(np.pi * t / duration))[:, None].repeat(3, axis=1)
    return {
        "t_s": t.tolist(),
        "torque_ratio": rng.uniform(0.0, 1.0, (m, 3)).tolist(),
        "velocity_ratio": vel.tolist(),
    }


def _no_usage() -> Doc:
    return {"t_s": [], "torque_ratio": [], "velocity_ratio": []}


def _document(
    n: int,
    rng: np.random.Generator,
    *,
    closed: bool = False,
    dwell_s: float = 0.5,
    usage: bool = True,
    m: int = 20,
) -> Doc:
    """A complete result document (every key PlanResult.as_dict writes): n points on a plate."""
    xy = rng.uniform([-0.4, 0.6], [0.4, 1.1], (n, 2))
    qs = rng.uniform(-1.0, 1.0, (n, 3))
    points = [
        {"id": f"h{k + 1}", "position": [float(x), float(y), 0.35], "q": qs[k].tolist()}
        for k, (x, y) in enumerate(xy)
    ]
    by_id = {p["id"]: p for p in points}
    ids = [p["id"] for p in points]
    order = [ids[0], *rng.permutation(ids[1:]).tolist()]
    conventional = [ids[0], *sorted(ids[1:], key=lambda i: by_id[i]["position"][0])]
    tour = [*order, order[0]] if closed and n > 1 else order
    legs = []
    for a, b in itertools.pairwise(tour):
        duration = 0.3 + float(rng.uniform(0.0, 0.5))
        samples = _usage(duration, rng, m) if usage else _no_usage()
        legs.append(_leg(by_id[a], by_id[b], duration, samples))
    cycle = sum(leg["duration_s"] for leg in legs) + dwell_s * n
    conv_tour = [*conventional, conventional[0]] if closed and n > 1 else conventional
    conv_legs = [
        {"from": a, "to": b, "duration_s": 0.4 + float(rng.uniform(0.0, 0.5))}
        for a, b in itertools.pairwise(conv_tour)
    ]
    conv_cycle = sum(leg["duration_s"] for leg in conv_legs) + dwell_s * n
    matrix = rng.uniform(0.3, 0.8, (n, n))
    np.fill_diagonal(matrix, 0.0)
    path = np.array([by_id[i]["position"] for i in conv_tour])
    return {
        "name": f"{n} holes",
        "robot": {
            "name": "arm3",
            "fingerprint": "0" * 64,
            "joint_names": list(JOINTS),
            "tau_lower": [-500.0, -650.0, -260.0],
            "tau_upper": [500.0, 650.0, 260.0],
            "v_lower": [-3.0, -2.8, -3.2],
            "v_upper": [3.0, 2.8, 3.2],
            "time_reversible": True,
        },
        "points": points,
        "start": {"id": ids[0], "q": list(points[0]["q"]), "position": list(points[0]["position"])},
        "return_to_start": closed,
        "dwell_s": dwell_s,
        "order": order,
        "cycle_time_s": cycle,
        "verified": True,
        "legs": legs,
        "nodes": list(ids),
        "matrix_s": matrix.tolist(),
        "line_matrix_s": (1.1 * matrix).tolist(),
        "matrix": {
            "pairs_total": n * (n - 1),
            "pairs_computed": n * (n - 1) // 2,
            "pairs_reused": 0,
            "reversible": True,
            "failures": [],
            "mode": "full",
            "pairs_estimated": 0,
            "rounds": 1,
            "exact_share": 1.0,
        },
        "ik": [{"id": p["id"], "q": list(p["q"]), "given": True, "n_solutions": 1} for p in points],
        "sequencer": {
            "method": "held-karp" if n <= 12 else "ga",
            "optimal": n <= 12,
            "generations": 0 if n <= 12 else 40,
            "runtime_s": 0.01,
            "seed": 0,
        },
        "baselines": {
            "conventional": {
                "order": conventional,
                "cycle_time_s": conv_cycle,
                "tool_path_length_m": float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()),
                "legs": conv_legs,
            },
            "conventional_optimized": {"order": conventional, "cycle_time_s": 1.05 * cycle},
            "minimum_time": {"order": order, "cycle_time_s": cycle},
            "saving_vs_conventional_pct": 100.0 * (1.0 - cycle / conv_cycle),
            "saving_vs_conventional_optimized_pct": 100.0 * (1.0 - 1.0 / 1.05),
        },
        "timings_s": {"ik": 0.1, "matrix": 1.0, "sequencing": 0.01, "legs": 0.2, "total": 1.31},
        "options": OPTIONS_DOC,
    }


def _result(n: int, rng: np.random.Generator, **kwargs: Any) -> PlanResult:
    """The typed result of :func:`_document`."""
    return PlanResult.from_dict(_document(n, rng, **kwargs))


def _image(png: bytes) -> np.ndarray[Any, np.dtype[np.float32]]:
    """Decode PNG bytes to an (h, w, channels) array, checking the signature first."""
    assert png[:8] == PNG_SIGNATURE
    return np.asarray(imread(io.BytesIO(png), format="png"))


def _assert_picture(png: bytes, width_px: int, height_px: int) -> None:
    """The PNG decodes to the expected size and is not blank."""
    img = _image(png)
    assert img.shape[:2] == (height_px, width_px)
    assert float(img[..., :3].std()) > 0.05


def test_synthetic_document_is_complete(rng: np.random.Generator) -> None:
    """The synthetic document has exactly the keys PlanResult.as_dict writes, and round trips."""
    doc = _document(6, rng)
    result = PlanResult.from_dict(doc)
    assert result.as_dict() == doc
    assert PlanResult.from_dict(json.loads(json.dumps(doc, allow_nan=False))) == result


def test_png_has_the_requested_size(rng: np.random.Generator) -> None:
    """20 points: a valid PNG of exactly figsize * dpi pixels, not blank."""
    png = plot_plan(_result(20, rng), dpi=50, figsize=(8.0, 6.0))
    _assert_picture(png, 400, 300)


def test_default_size(rng: np.random.Generator) -> None:
    """Without options the picture is DEFAULT_FIGSIZE at 110 dpi."""
    png = plot_plan(_result(20, rng))
    w, h = DEFAULT_FIGSIZE
    _assert_picture(png, round(w * 110), round(h * 110))


# --------------------------------------------------------------------------------------------
# Every shape of result


def _single(rng: np.random.Generator) -> Doc:
    return _document(1, rng)


def _many(rng: np.random.Generator) -> Doc:
    return _document(300, rng, m=8)


def _closed(rng: np.random.Generator) -> Doc:
    return _document(8, rng, closed=True, dwell_s=0.0)


def _some_usage_missing(rng: np.random.Generator) -> Doc:
    doc = _document(12, rng)
    for k in (0, 4, 5):
        doc["legs"][k]["usage"] = _no_usage()
    return doc


def _no_usage_at_all(rng: np.random.Generator) -> Doc:
    return _document(12, rng, usage=False)


def _no_conventional_legs(rng: np.random.Generator) -> Doc:
    doc = _document(12, rng)
    doc["baselines"]["conventional"]["legs"] = []
    return doc


def _failed_baselines(rng: np.random.Generator) -> Doc:
    doc = _document(12, rng)
    b = doc["baselines"]
    b["conventional"]["cycle_time_s"] = None
    b["conventional"]["legs"][3]["duration_s"] = None
    b["conventional_optimized"]["cycle_time_s"] = None
    b["saving_vs_conventional_pct"] = None
    b["saving_vs_conventional_optimized_pct"] = None
    return doc


def _conventional_without_order(rng: np.random.Generator) -> Doc:
    doc = _document(12, rng)
    doc["baselines"]["conventional"] |= {"order": [], "legs": [], "cycle_time_s": None}
    doc["baselines"]["saving_vs_conventional_pct"] = None
    return doc


def _conventional_unknown_point(rng: np.random.Generator) -> Doc:
    doc = _document(12, rng)
    doc["baselines"]["conventional"]["order"][4] = "elsewhere"
    return doc


def _separate_start(rng: np.random.Generator) -> Doc:
    doc = _document(10, rng, closed=True)
    start = {"id": "start", "q": [0.0, 0.0, 0.0], "position": [0.0, 0.3, 0.6]}
    doc["start"] = start
    by_id = {p["id"]: p for p in doc["points"]}
    first, last = doc["order"][0], doc["order"][-1]
    doc["order"].insert(0, "start")
    doc["nodes"].insert(0, "start")
    doc["legs"].insert(0, _leg(start, by_id[first], 0.8, _usage(0.8, rng, 20)))
    doc["legs"][-1] = _leg(by_id[last], start, 0.6, _usage(0.6, rng, 20))
    doc["cycle_time_s"] = sum(leg["duration_s"] for leg in doc["legs"]) + 0.5 * 10
    n = len(doc["nodes"])
    doc["matrix_s"] = np.full((n, n), 0.5).tolist()
    doc["line_matrix_s"] = np.full((n, n), 0.6).tolist()
    doc["baselines"]["conventional"]["order"].insert(0, "start")
    doc["baselines"]["minimum_time"]["order"] = list(doc["order"])
    return doc


def _zero_duration_leg(rng: np.random.Generator) -> Doc:
    doc = _document(5, rng)
    leg = doc["legs"][1]
    leg |= {"duration_s": 0.0, "saving_pct": None, "verification": None, "usage": _no_usage()}
    return doc


def _not_verified(rng: np.random.Generator) -> Doc:
    doc = _document(7, rng)
    doc["verified"] = False
    doc["legs"][2]["verification"]["ok"] = False
    return doc


def _failed_pair(rng: np.random.Generator) -> Doc:
    doc = _document(7, rng)
    doc["matrix_s"][2][5] = None
    doc["matrix"]["failures"] = [{"from": "h3", "to": "h6", "reason": "timing failed"}]
    return doc


def _with_trajectories(rng: np.random.Generator) -> Doc:
    doc = _document(4, rng)
    for leg in doc["legs"]:
        t = leg["usage"]["t_s"]
        rows = [[0.0, 0.0, 0.0] for _ in t]
        leg["trajectory"] = {"t": t, "q": rows, "qd": rows, "qdd": rows, "tau": rows}
    return doc


CASES: dict[str, Callable[[np.random.Generator], Doc]] = {
    "single point": _single,
    "300 points": _many,
    "closed tour": _closed,
    "some usage missing": _some_usage_missing,
    "no usage": _no_usage_at_all,
    "no conventional legs": _no_conventional_legs,
    "failed baselines": _failed_baselines,
    "conventional without order": _conventional_without_order,
    "conventional names an unknown point": _conventional_unknown_point,
    "separate start": _separate_start,
    "zero-duration leg": _zero_duration_leg,
    "not verified": _not_verified,
    "failed pair": _failed_pair,
    "with trajectories": _with_trajectories,
}


@pytest.mark.parametrize("case", list(CASES))
def test_renders_every_shape_of_result(case: str, rng: np.random.Generator) -> None:
    """From 1 to 300 points, with empty or failed optional parts, the picture renders full size."""
    png = _small(PlanResult.from_dict(CASES[case](rng)))
    _assert_picture(png, 400, 320)


def test_legs_without_samples_keep_their_place(rng: np.random.Generator) -> None:
    """A leg with empty usage stays on the timeline with its duration but carries no curves."""
    plan = _view(PlanResult.from_dict(_some_usage_missing(rng)))
    assert len(plan.legs) == 11
    for k, leg in enumerate(plan.legs):
        assert leg.number == k + 1
        has_samples = k not in (0, 4, 5)
        assert (leg.t_s is not None) == has_samples
        assert (leg.torque is not None) == has_samples
        assert (leg.velocity is not None) == has_samples
        assert leg.duration_s > 0.0


def test_zero_duration_leg_is_on_the_timeline(rng: np.random.Generator) -> None:
    """A zero-length leg takes no time and no samples; the next leg starts where it is."""
    plan = _view(PlanResult.from_dict(_zero_duration_leg(rng)))
    zero = plan.legs[1]
    assert zero.duration_s == 0.0
    assert zero.t_s is None and zero.torque is None and zero.velocity is None
    assert plan.legs[2].start_s == zero.start_s + plan.dwell_s


def test_separate_start_has_no_dwell(rng: np.random.Generator) -> None:
    """A start that is not a task point does not dwell; every task point dwells once."""
    result = PlanResult.from_dict(_separate_start(rng))
    plan = _view(result)
    assert plan.start_id == "start"
    assert "start" not in plan.task_ids
    assert plan.legs[0].start_s == 0.0
    assert len(plan.dwells) == 10
    assert_allclose(plan.total_s, result.cycle_time_s, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# The timeline


@pytest.mark.parametrize("closed", [False, True])
def test_timeline_matches_the_planner_cycle_time(closed: bool, rng: np.random.Generator) -> None:
    """Legs plus one dwell per task point add up to cycle_time_s, open or closed."""
    result = _result(9, rng, closed=closed, dwell_s=0.4)
    plan = _view(result)
    assert len(plan.dwells) == 9
    assert len(plan.legs) == (9 if closed else 8)
    assert_allclose(plan.total_s, result.cycle_time_s, rtol=1e-12)
    assert_allclose([d for _, d in plan.dwells], 0.4, rtol=0.0, atol=0.0)
    starts = [leg.start_s for leg in plan.legs]
    assert starts == sorted(starts)
    for leg, typed in zip(plan.legs, result.legs, strict=True):
        assert (leg.src, leg.dst, leg.duration_s) == (typed.from_id, typed.to_id, typed.duration_s)


def test_view_fills_in_joint_names_for_wider_usage(rng: np.random.Generator) -> None:
    """Usage rows wider than the robot's joint list get generic names for the extra joints."""
    doc = _document(4, rng)
    doc["robot"]["joint_names"] = ["waist"]
    plan = _view(PlanResult.from_dict(doc))
    assert plan.joint_names == ["waist", "joint 1", "joint 2"]


def test_mismatched_usage_is_skipped_with_a_warning(
    rng: np.random.Generator, caplog: pytest.LogCaptureFixture
) -> None:
    """Usage whose rows do not match t_s is left out (logged), and the picture still renders."""
    doc = _document(6, rng)
    doc["legs"][2]["usage"]["torque_ratio"] = doc["legs"][2]["usage"]["torque_ratio"][:-3]
    result = PlanResult.from_dict(doc)
    with caplog.at_level(logging.WARNING, logger="planner.outputs.plot"):
        png = _small(result)
    _assert_picture(png, 400, 320)
    assert "legs[2].usage.torque_ratio" in caplog.text
    plan = _view(result)
    assert plan.legs[2].torque is None
    assert plan.legs[2].velocity is not None


# --------------------------------------------------------------------------------------------
# Threads, files, import


def test_renders_concurrently_from_threads(rng: np.random.Generator) -> None:
    """Pictures rendered from several threads at once are all valid (no pyplot global state)."""
    results = [_result(n, rng) for n in (2, 10, 30, 60)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        pngs = list(pool.map(_small, results))
    for png in pngs:
        _assert_picture(png, 400, 320)


def test_save_plan_plot_writes_the_png(tmp_path: Path, rng: np.random.Generator) -> None:
    """save_plan_plot writes a PNG of the requested size and returns its path."""
    out = save_plan_plot(_result(20, rng), tmp_path / "plan.png", dpi=30, figsize=(10.0, 9.0))
    assert out == tmp_path / "plan.png"
    _assert_picture(out.read_bytes(), 300, 270)


def test_save_plan_plot_accepts_a_string_path(tmp_path: Path, rng: np.random.Generator) -> None:
    """A str path works too, and the returned value is a Path."""
    out = save_plan_plot(_result(3, rng), str(tmp_path / "plan.png"), dpi=20)
    assert isinstance(out, Path)
    assert out.read_bytes()[:8] == PNG_SIGNATURE


def test_save_plan_plot_overwrites(tmp_path: Path, rng: np.random.Generator) -> None:
    """An existing file at the path is replaced by the PNG."""
    target = tmp_path / "plan.png"
    target.write_bytes(b"old contents")
    save_plan_plot(_result(3, rng), target, dpi=20)
    assert target.read_bytes()[:8] == PNG_SIGNATURE


def test_save_plan_plot_writes_nothing_on_error(tmp_path: Path, rng: np.random.Generator) -> None:
    """A rejected render raises PlannerError and leaves no file behind."""
    target = tmp_path / "plan.png"
    with pytest.raises(PlannerError):
        save_plan_plot(_result(3, rng), target, dpi=0)
    assert not target.exists()


def test_import_is_light_and_pyplot_is_never_used(tmp_path: Path, rng: np.random.Generator) -> None:
    """Importing planner.outputs.plot loads no matplotlib; rendering never imports pyplot."""
    doc_path = tmp_path / "result.json"
    doc_path.write_text(json.dumps(_document(1, rng)))
    code = (
        "import json, sys, planner.outputs.plot as p; "
        "light = 'matplotlib' not in sys.modules; "
        "from planner.result import PlanResult; "
        f"r = PlanResult.from_dict(json.loads(open({str(doc_path)!r}).read())); "
        "png = p.plot_plan(r, dpi=20); "
        "print(light, 'matplotlib.pyplot' in sys.modules, png[:4] == b'\\x89PNG')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False", "True"]


# --------------------------------------------------------------------------------------------
# Errors


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"dpi": 0}, "dpi"),
        ({"dpi": -10}, "dpi"),
        ({"dpi": True}, "dpi"),
        ({"figsize": (8.0, -1.0)}, "figsize"),
        ({"figsize": (8.0,)}, "figsize"),
        ({"figsize": (8.0, True)}, "figsize"),
        ({"figsize": "8x6"}, "figsize"),
    ],
)
def test_bad_render_options_are_named(
    options: dict[str, Any], field: str, rng: np.random.Generator
) -> None:
    """A non-positive dpi or a malformed figsize raises PlannerError naming it."""
    with pytest.raises(PlannerError, match=field) as err:
        plot_plan(_result(3, rng), **options)
    assert err.value.field == field


def test_order_naming_an_unknown_node_is_named(rng: np.random.Generator) -> None:
    """An order entry that is neither a point nor the start is refused when the result is read
    (PlanResult validates itself), naming order[2]: the picture never sees it."""
    doc = _document(6, rng)
    doc["order"][2] = "nowhere"
    with pytest.raises(PlannerError, match=r"order\[2\]") as err:
        PlanResult.from_dict(doc)
    assert err.value.field == "order[2]"
    assert err.value.value == "nowhere"


@pytest.mark.parametrize("bad", [[1, 2, 3], None, "result.json"], ids=["list", "None", "str"])
def test_not_a_plan_result_is_rejected(bad: Any) -> None:
    """Anything but a PlanResult raises PlannerError pointing at PlanResult.from_dict."""
    with pytest.raises(PlannerError, match="PlanResult") as err:
        plot_plan(bad)
    assert err.value.value == type(bad).__name__


def test_a_result_document_is_not_a_plan_result(rng: np.random.Generator) -> None:
    """A result document (dict) must be read with PlanResult.from_dict first."""
    with pytest.raises(PlannerError, match="from_dict"):
        plot_plan(_document(3, rng))  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# Swept tool paths, labels, clipping, title


def _planned_with(robot: Robot, n: int, rng: np.random.Generator, **kwargs: Any) -> PlanResult:
    """A synthetic result that names ``robot`` (its fingerprint), so that it can be swept."""
    from planner import forward_position

    doc = _document(n, rng, **kwargs)
    doc["robot"]["fingerprint"] = robot.fingerprint
    # Points where the robot puts the tool, on a panel of the arm's workspace.
    for p in doc["points"]:
        p["q"] = [float(rng.uniform(-0.6, 0.6)), float(rng.uniform(0.2, 0.6)), -1.0]
        p["position"] = forward_position(robot, np.array(p["q"])).tolist()
    by_id = {p["id"]: p for p in doc["points"]}
    for leg in doc["legs"]:
        leg["q_from"], leg["q_to"] = by_id[leg["from"]]["q"], by_id[leg["to"]]["q"]
    doc["start"].update(
        q=by_id[doc["start"]["id"]]["q"], position=by_id[doc["start"]["id"]]["position"]
    )
    return PlanResult.from_dict(doc)


def test_swept_paths_are_the_forward_kinematics_of_the_legs(
    arm3: Robot, rng: np.random.Generator
) -> None:
    """With the robot, each leg is drawn as the tool path of its Hermite joint path and each
    conventional move as that of its straight joint line: their ends are the tool positions of
    the end configurations, their middles those of the paths' middles (1e-12 m)."""
    from planner import HermitePath, forward_position

    result = _planned_with(arm3, 6, rng, closed=True)
    view = _view(result, arm3)
    assert len(view.swept) == len(result.legs)
    for leg, swept in zip(result.legs, view.swept, strict=True):
        assert swept is not None and swept.shape[1] == 3
        path = HermitePath.from_vector(
            np.array(leg.q_from), np.array(leg.q_to), np.array(leg.params), leg.n_via
        )
        ends = forward_position(arm3, np.array([leg.q_from, path(0.5), leg.q_to]))
        assert_allclose(swept[[0, len(swept) // 2, -1]], ends, rtol=0, atol=1e-12)
    q = {p.id: np.array(p.q) for p in result.points}
    conv = list(result.baselines.conventional.order)
    for a, b in itertools.pairwise([*conv, conv[0]]):
        line = view.conv_swept[(a, b)]
        mid = forward_position(arm3, (q[a] + q[b]) / 2.0)
        assert_allclose(line[len(line) // 2], mid, rtol=0, atol=1e-12)
    assert all(p is None for p in _view(result).swept) and not _view(result).conv_swept


def test_another_robot_is_refused(arm3: Robot, rng: np.random.Generator) -> None:
    """A robot whose fingerprint is not the plan's is an error on field robot."""
    with pytest.raises(PlannerError) as exc:
        plot_plan(_result(3, rng), robot=arm3, dpi=20)
    assert exc.value.field == "robot"


def _boxes(ax: Any, renderer: Any) -> list[Any]:
    out = []
    for t in ax.texts:
        patch = t.get_bbox_patch()
        out.append(patch.get_window_extent(renderer) if patch else t.get_window_extent(renderer))
    return out


@pytest.mark.parametrize("n", [12, 45])
def test_labels_do_not_overlap_and_nothing_is_clipped(
    arm3: Robot, rng: np.random.Generator, n: int
) -> None:
    """At 12 and 45 points: point ids and leg labels overlap no other label, most points and
    every leg are labelled, every text is inside the figure, and the 3-D panels' axis labels
    clear the strip below them (the x label used to hang into it)."""
    from matplotlib.text import Text

    from planner.outputs.plot import _build_figure

    fig = _build_figure(_planned_with(arm3, n, rng), robot=arm3, dpi=80, figsize=None)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    ax_min, ax_conv, ax_strip = fig.axes[:3]
    for ax in (ax_min, ax_conv):
        boxes = _boxes(ax, renderer)
        for a, b in itertools.combinations(boxes, 2):
            assert not a.overlaps(b), (a, b)
        ids = [t.get_text() for t in ax.texts if t.get_text().startswith("h")]
        assert len(ids) >= 0.6 * n and len(set(ids)) == len(ids)
        assert ax.get_tightbbox(renderer).y0 >= ax_strip.bbox.y1
    numbers = [t.get_text() for t in ax_min.texts if t.get_text().split(" ")[0].isdigit()]
    assert len(numbers) == n - 1  # every leg, even where a random order crosses itself
    frame = fig.bbox
    texts: list[Text] = [fig._suptitle] if fig._suptitle else []  # type: ignore[attr-defined]
    for ax in fig.axes:
        texts += [*ax.texts, ax.title, ax.xaxis.label, ax.yaxis.label]
        if hasattr(ax, "zaxis"):
            texts.append(ax.zaxis.label)
        legend = ax.get_legend()
        if legend is not None:
            texts += legend.get_texts()
    for t in texts:
        if t.get_visible() and t.get_text().strip():
            e = t.get_window_extent(renderer)
            assert frame.x0 - 1 <= e.x0 and e.x1 <= frame.x1 + 1, t.get_text()
            assert frame.y0 - 1 <= e.y0 and e.y1 <= frame.y1 + 1, t.get_text()


def test_one_title_carries_the_cycle_time(arm3: Robot, rng: np.random.Generator) -> None:
    """The cycle time and the savings are written once, in the figure's title; the panels
    carry their tool path lengths (swept and by chords)."""
    from planner.outputs.plot import _build_figure

    result = _planned_with(arm3, 8, rng)
    fig = _build_figure(result, robot=arm3, dpi=40, figsize=None)
    titles = [fig.get_suptitle(), *(ax.get_title() for ax in fig.axes)]
    cycle = f"{result.cycle_time_s:.2f} s"
    assert sum(t.count(cycle) for t in titles) == 1 and cycle in fig.get_suptitle()
    pct = f"{result.baselines.saving_vs_conventional_pct:.1f} %"
    assert sum(t.count(pct) for t in titles) == 1
    assert "tool path length" in fig.axes[0].get_title()
    assert "tool path length" in fig.axes[1].get_title()
    assert "swept" not in " ".join(titles) and "chords" not in " ".join(titles)


def _figure(result: PlanResult, robot: Robot | None = None, dpi: int = 40) -> Any:
    from planner.outputs.plot import _build_figure

    return _build_figure(result, robot=robot, dpi=dpi, figsize=None)


def _labelled(result: PlanResult, **changes: Any) -> PlanResult:
    """The result with every point given an approach axis (and other document changes)."""
    doc = result.as_dict()
    for p in doc["points"]:
        p["axis"] = [1.0, 0.0, 0.0]
    doc.update(changes)
    return PlanResult.from_dict(doc)


@pytest.mark.parametrize("robot", [False, True])
def test_the_base_is_always_drawn_inside_the_view(
    arm3: Robot, rng: np.random.Generator, robot: bool
) -> None:
    """Both 3-D panels draw the robot base at the base frame's origin and its x, y, z axes
    (red, green, blue), inside the axes' limits, even when every point lies far from it (these
    points are 0.6 m or more from it along y, 1 m or more along z with the robot)."""
    from matplotlib.colors import to_rgba

    result = _planned_with(arm3, 6, rng) if robot else _result(6, rng)
    positions = np.array([p.position for p in result.points])
    assert np.all(positions[:, 1] > 0.55) or np.all(positions[:, 2] > 0.9)
    fig = _figure(result, arm3 if robot else None)
    for ax in fig.axes[:2]:
        (base,) = [c for c in ax.collections if c.get_label() == "robot base"]
        assert_allclose(np.ravel(base._offsets3d), 0.0, atol=1e-12)
        for lo, hi in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim()):
            assert lo < 0.0 < hi
        frames = [
            c
            for c in ax.collections
            if hasattr(c, "_segments3d")
            and len(c._segments3d) == 3
            and [tuple(col) for col in c.get_colors()]
            == [to_rgba(x) for x in ("tab:red", "tab:green", "tab:blue")]
        ]
        assert len(frames) == 1
        segments = np.asarray(frames[0]._segments3d)
        assert_allclose(segments[:, 0], 0.0, atol=1e-12)  # from the origin
        tips = segments[:, 1]
        assert_allclose(tips / np.linalg.norm(tips, axis=1)[:, None], np.eye(3), atol=1e-12)
        for axis, (lo, hi) in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
            assert lo <= tips[axis, axis] <= hi


def test_the_3d_panels_have_equal_scale(arm3: Robot, rng: np.random.Generator) -> None:
    """Aspect equal on both 3-D panels: the box's sides are in the limits' proportions, so a
    metre is as long along x as along y and z (the x axis was squashed)."""
    fig = _figure(_planned_with(arm3, 8, rng), arm3)
    for ax in fig.axes[:2]:
        assert ax.get_aspect() == "equal"
        extents = np.array([np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())])
        box = np.asarray(ax.get_box_aspect(), dtype=float)
        assert_allclose(box / box[0], extents / extents[0], rtol=1e-9)


@pytest.mark.parametrize(("n", "closed"), [(8, False), (12, True), (45, False)])
def test_every_leg_has_one_label_with_its_number(
    arm3: Robot, rng: np.random.Generator, n: int, closed: bool
) -> None:
    """The minimum-time panel labels every leg once: ``"k · t s"`` (its number and time) up to
    LEG_TIMES_MAX legs, the number alone above, even where the legs are crowded; the labels
    overlap no other text (a crowded label moves out on a leader line)."""
    from planner.outputs.plot import LEG_TIMES_MAX

    result = _planned_with(arm3, n, rng, closed=closed)
    fig = _figure(result, arm3, dpi=80)
    fig.canvas.draw()
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    for k, leg in enumerate(result.legs, start=1):
        want = f"{k} · {leg.duration_s:.2f} s" if len(result.legs) <= LEG_TIMES_MAX else str(k)
        assert texts.count(want) == 1, (want, texts)
    numbered = [t for t in texts if t.split(" ")[0].isdigit()]
    assert len(numbered) == len(result.legs)
    renderer = fig.canvas.get_renderer()
    for a, b in itertools.combinations(_boxes(ax, renderer), 2):
        assert not a.overlaps(b), (a, b)


def test_legend_names_points_axes_base_and_ends(arm3: Robot, rng: np.random.Generator) -> None:
    """The minimum-time panel's legend names every kind of mark: the task points, the approach
    axis stubs, the robot base and its frame axes, the start and (open path) the end."""
    fig = _figure(_labelled(_planned_with(arm3, 6, rng)), arm3)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    for entry in ("task point", "approach axis", "robot base", "base frame x, y, z", "start"):
        assert entry in legend
    assert "end" in legend  # an open path


def test_leg_colours_separate_close_leg_times(rng: np.random.Generator) -> None:
    """Colours go by the legs' ranks: with one long leg (a far start) and the others close in
    time, the short legs still spread over most of the colour scale, in the order of their
    times; the colour bar is labelled in leg times."""
    doc = _document(12, rng)
    for k, leg in enumerate(doc["legs"]):
        leg["duration_s"] = 1.5 if k == 0 else 0.20 + 0.001 * k
    for k, leg in enumerate(doc["baselines"]["conventional"]["legs"]):
        leg["duration_s"] = 0.2005 + 0.001 * k
    result = PlanResult.from_dict(doc)
    fig = _figure(result)
    from planner.outputs.plot import _leg_time_norm

    times = [leg.duration_s for leg in result.legs] + [
        leg.duration_s for leg in result.baselines.conventional.legs if leg.duration_s
    ]
    norm = _leg_time_norm(times)
    short = np.array([float(norm(leg.duration_s)) for leg in result.legs[1:]])
    assert np.all(np.diff(short) > 0.0)  # distinct and in the order of the times
    assert short.max() - short.min() >= 0.5
    cbar_label = [ax.get_ylabel() for ax in fig.axes if "leg time" in ax.get_ylabel()]
    assert cbar_label == ["leg time (s), both panels"]


def test_torque_panel_shows_the_binding_joint_of_each_leg(
    arm3: Robot, rng: np.random.Generator
) -> None:
    """The torque panel has one bar per leg, over the leg's time, as high as its peak torque
    share and coloured and named by the joint whose share peaks there: the argmax of the leg's
    torque usage in the result; the legend lists those joints (in joint order) under "binding
    joint"."""
    from matplotlib.colors import to_rgba

    result = _planned_with(arm3, 7, rng)
    fig = _figure(result, arm3)
    ax_tau = fig.axes[3]
    bars = [
        (c.get_gid().removeprefix("binding "), c)
        for c in ax_tau.collections
        if (c.get_gid() or "").startswith("binding ")
    ]
    assert len(bars) == len(result.legs)
    view = _view(result, arm3)
    names = result.robot.joint_names
    want_joints = []
    for leg, drawn in zip(result.legs, view.legs, strict=True):
        torque = np.abs(np.array(leg.usage.torque_ratio))
        j = int(np.argmax(torque.max(axis=0)))
        want_joints.append(j)
        mid = drawn.start_s + drawn.duration_s / 2.0
        hits = []
        for name, c in bars:
            (path,) = c.get_paths()
            x0 = path.vertices[:, 0].min()
            x1, y1 = path.vertices.max(axis=0)
            if x0 < mid < x1:
                hits.append((name, c, y1))
        ((name, c, top),) = hits
        assert name == names[j]
        assert tuple(c.get_facecolor()[0]) == to_rgba(f"C{j}")
        assert top == pytest.approx(torque.max(), abs=1e-9)
    legend = ax_tau.get_legend()
    assert legend.get_title().get_text() == "binding joint"
    entries = [t.get_text() for t in legend.get_texts()]
    assert entries[: len(set(want_joints))] == [names[j] for j in sorted(set(want_joints))]


def test_no_jargon_in_the_picture(arm3: Robot, rng: np.random.Generator) -> None:
    """No text of the figure says "swept" or "chords": the panels speak of tool path length."""
    fig = _figure(_labelled(_planned_with(arm3, 6, rng)), arm3)
    texts = [fig.get_suptitle()]
    for ax in fig.axes:
        texts += [
            ax.get_title(),
            ax.get_xlabel(),
            ax.get_ylabel(),
            *(t.get_text() for t in ax.texts),
        ]
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    words = " ".join(texts)
    assert "swept" not in words and "chords" not in words
    assert "tool path length" in fig.axes[0].get_title()


def test_legs_with_a_kind_still_plot(arm3: Robot, rng: np.random.Generator) -> None:
    """Legs that carry a kind ("retract", "transfer", "approach") plot: every leg on the
    timeline and labelled, the straight moves dashed and named in the legend."""
    import dataclasses

    result = _planned_with(arm3, 5, rng)
    first, *rest = result.legs
    legs = (
        dataclasses.replace(first, kind="retract"),
        first,
        dataclasses.replace(first, kind="approach"),
        *rest,
    )
    kinds = ["retract", "transfer", "approach", "transfer", "transfer", "transfer"]
    with_kinds = dataclasses.replace(result, legs=legs)
    assert [leg.kind for leg in _view(with_kinds).legs] == kinds
    fig = _figure(with_kinds, arm3)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert all(any(t.startswith(f"{k} ·") for t in texts) for k in range(1, 7))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "approach / retract" in legend
    assert plot_plan(with_kinds, robot=arm3, dpi=20)[:8] == PNG_SIGNATURE


def test_process_moves_plot_without_a_robot() -> None:
    """A plan with approach/retract moves, plotted without its robot: every leg (retract,
    transfer between standoffs, approach) is drawn, from the standoffs back along the axes."""
    import planner
    from planner.examples import example_task
    from planner.outputs.plot import _minimum_time_moves

    doc = example_task("ur5-cell-3")
    doc.setdefault("options", {}).setdefault("transfer", {})["optimizer"] = "none"
    result = planner.plan(planner.Task.from_dict(doc))
    assert result.process is not None and result.process.standoff_m > 0
    assert {leg.kind for leg in result.legs} == {"retract", "transfer", "approach"}
    view = _view(result)
    moves = _minimum_time_moves(view)
    assert len(moves) == len(result.legs)
    for p in result.points:  # the standoff lies the standoff back along the reached axis
        axis = np.asarray(p.axis, dtype=float)
        standoff = view.positions[f"{p.id}@standoff"]
        assert_allclose(standoff, np.asarray(p.position) - result.process.standoff_m * axis)
    assert plot_plan(result, dpi=20)[:8] == PNG_SIGNATURE
