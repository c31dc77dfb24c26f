"""Plan pictures: where a cycle's time goes.

:func:`plot_plan` renders a planner result document (the JSON of a whole-task plan) as one PNG:

- top left, the minimum-time visiting order in 3-D: every leg drawn from point to point, coloured
  by its transfer time, with a direction chevron and its leg number; top right, the conventional
  (shortest tool path) order on the same axes limits and colour scale (its legs timed as straight
  joint-line moves, when the baseline lists them). Titles carry the cycle times, the tool path
  lengths and the savings;
- a strip of the legs over the cycle, coloured like the 3-D legs and labelled ``from→to`` (or by
  leg number) where the label fits, with the dwell at each task point as grey gaps;
- per joint, the torque-limit share ``|tau| / limit`` and the velocity-limit share
  ``|qd| / limit`` over the same time axis, with leg boundaries, dwell bands and a dashed line at
  1.0 (the limit).

Matplotlib is imported inside the functions and used through an explicit Agg canvas
(``Figure`` + ``FigureCanvasAgg``), never through pyplot's global state, so rendering is safe
from server threads and ``import planner`` stays light.

Timeline convention: the cycle starts at the start, every task point dwells ``dwell_s`` once, when
it is first reached (the start too, if it is a task point), and the legs follow each other in the
order of ``legs``. Legs without ``usage`` keep their place on the time axis but draw no curves.
"""

from __future__ import annotations

import io
import itertools
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError
from planner.types import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap, Normalize
    from matplotlib.figure import Figure

__all__ = ["plot_plan", "save_plan_plot"]

logger = logging.getLogger(__name__)

#: Default figure size, inches (width, height); the PNG is ``figsize * dpi`` pixels.
DEFAULT_FIGSIZE: tuple[float, float] = (13.0, 10.5)

_POINT_LABELS_MAX = 25  # label point ids up to this many points
_LEG_NUMBERS_MAX = 40  # number the 3-D legs up to this many legs
_CHEVRONS_MAX = 120  # direction chevrons on the 3-D legs up to this many legs
_STRIP_FONT_PT = 7.0


@dataclass(frozen=True, slots=True)
class _Leg:
    """One leg of the cycle on the timeline."""

    number: int  # 1-based
    src: str
    dst: str
    start_s: float
    duration_s: float
    t_s: FloatArray | None  # (m,), relative to the leg start
    torque: FloatArray | None  # (m, n_dof)
    velocity: FloatArray | None  # (m, n_dof)


@dataclass(frozen=True, slots=True)
class _Plan:
    """The parts of a result document the picture uses, validated."""

    robot_name: str
    joint_names: list[str]
    positions: dict[str, FloatArray]  # id -> (3,)
    task_ids: list[str]  # ids of "points", in their order
    start_id: str
    order: list[str]
    closed: bool
    cycle_time_s: float | None
    dwell_s: float
    legs: list[_Leg]
    dwells: list[tuple[float, float]]  # (start_s, duration_s)
    total_s: float
    baselines: Mapping[str, Any]
    verified: bool | None

    @property
    def tour(self) -> list[str]:
        """The visited ids in order, ending back at the start for a closed tour."""
        return _close(self.order, self.closed)


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def plot_plan(
    result: Mapping[str, Any],
    *,
    dpi: int = 110,
    figsize: tuple[float, float] | None = None,
) -> bytes:
    """Render a plan result as a PNG: the two visiting orders in 3-D and the limit usage in time.

    Parameters
    ----------
    result
        A planner result document (parsed JSON). Uses ``points`` (``id``, ``position`` in m) and
        ``order`` (required), and, when present, ``robot`` (``name``, ``joint_names``),
        ``start``, ``return_to_start``, ``cycle_time_s``, ``dwell_s``, ``legs`` (``from``,
        ``to``, ``duration_s``, ``usage`` with ``t_s`` (m,), ``torque_ratio`` and
        ``velocity_ratio`` (m, n_dof)) and ``baselines``. Missing optional parts are left out of
        the picture (and said so where a panel would be empty).
    dpi
        Resolution, dots per inch.
    figsize
        Figure size in inches (width, height); default :data:`DEFAULT_FIGSIZE`. The image is
        exactly ``round(width * dpi)`` by ``round(height * dpi)`` pixels.

    Returns
    -------
    bytes
        The PNG file contents.

    Raises
    ------
    PlannerError
        If ``points`` or ``order`` is missing or malformed (``field`` names it, e.g. ``"order"``,
        ``"points[3].position"``, ``"order[5]"``), or ``dpi`` / ``figsize`` is not positive.
    """
    fig = _build_figure(result, dpi=dpi, figsize=figsize)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_plan_plot(
    result: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    dpi: int = 110,
    figsize: tuple[float, float] | None = None,
) -> Path:
    """Render a plan result with :func:`plot_plan` and write the PNG to ``path``.

    Parameters
    ----------
    result
        A planner result document, as for :func:`plot_plan`.
    path
        Destination file; its directory must exist. Overwritten if present.
    dpi, figsize
        As for :func:`plot_plan`.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    PlannerError
        As for :func:`plot_plan`; nothing is written then.
    """
    png = plot_plan(result, dpi=dpi, figsize=figsize)
    out = Path(path)
    out.write_bytes(png)
    return out


# --------------------------------------------------------------------------------------------
# Reading the result document
# --------------------------------------------------------------------------------------------


def _parse(result: Mapping[str, Any]) -> _Plan:
    if not isinstance(result, Mapping):
        raise PlannerError(
            f"a plan result must be a JSON object, got {type(result).__name__}", value=result
        )
    positions, task_ids = _read_points(result)
    start = result.get("start")
    start_id: str | None = None
    if isinstance(start, Mapping) and start.get("id") is not None:
        start_id = str(start["id"])
        if start.get("position") is not None:
            positions.setdefault(start_id, _position(start["position"], "start.position", None))
    order = _read_order(result, positions)
    if start_id is None or start_id not in positions:
        start_id = order[0]
    closed = bool(result.get("return_to_start", False))

    robot = result.get("robot")
    robot = robot if isinstance(robot, Mapping) else {}
    names = robot.get("joint_names")
    joint_names = [str(n) for n in names] if isinstance(names, Sequence) else []

    dwell_s = _float_or_none(result.get("dwell_s")) or 0.0
    dwell_s = max(dwell_s, 0.0)
    legs, dwells, total_s = _read_timeline(result, order, set(task_ids), dwell_s)
    n_dof = max(
        [len(joint_names)]
        + [a.shape[1] for leg in legs for a in (leg.torque, leg.velocity) if a is not None]
    )
    joint_names += [f"joint {j}" for j in range(len(joint_names), n_dof)]

    baselines = result.get("baselines")
    return _Plan(
        robot_name=str(robot.get("name", "")),
        joint_names=joint_names,
        positions=positions,
        task_ids=task_ids,
        start_id=start_id,
        order=order,
        closed=closed,
        cycle_time_s=_float_or_none(result.get("cycle_time_s")),
        dwell_s=dwell_s,
        legs=legs,
        dwells=dwells,
        total_s=total_s,
        baselines=baselines if isinstance(baselines, Mapping) else {},
        verified=result["verified"] if isinstance(result.get("verified"), bool) else None,
    )


def _read_points(result: Mapping[str, Any]) -> tuple[dict[str, FloatArray], list[str]]:
    if "points" not in result:
        raise PlannerError("the plan result has no 'points'", field="points")
    points = result["points"]
    if not isinstance(points, Sequence) or isinstance(points, str) or not points:
        raise PlannerError(
            f"'points' must be a non-empty list of points, got {points!r:.60}",
            field="points",
            value=points,
        )
    positions: dict[str, FloatArray] = {}
    ids: list[str] = []
    for i, point in enumerate(points):
        if not isinstance(point, Mapping) or point.get("id") is None:
            raise PlannerError(
                f"points[{i}].id is missing: each point is an object with an 'id'",
                field=f"points[{i}].id",
                index=i,
            )
        pid = str(point["id"])
        if pid in positions:
            raise PlannerError(
                f"points[{i}].id repeats {pid!r}", field=f"points[{i}].id", index=i, value=pid
            )
        if "position" not in point:
            raise PlannerError(
                f"points[{i}].position is missing (point {pid!r})",
                field=f"points[{i}].position",
                index=i,
            )
        positions[pid] = _position(point["position"], f"points[{i}].position", i)
        ids.append(pid)
    return positions, ids


def _position(value: Any, field: str, index: int | None) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.empty(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise PlannerError(
            f"{field} must be three finite numbers [x, y, z] in m, got {value!r:.60}",
            field=field,
            index=index,
            value=value,
        )
    return arr


def _read_order(result: Mapping[str, Any], positions: Mapping[str, FloatArray]) -> list[str]:
    if "order" not in result:
        raise PlannerError("the plan result has no 'order'", field="order")
    order = result["order"]
    if not isinstance(order, Sequence) or isinstance(order, str) or not order:
        raise PlannerError(
            f"'order' must be a non-empty list of point ids, got {order!r:.60}",
            field="order",
            value=order,
        )
    ids = [str(pid) for pid in order]
    for i, pid in enumerate(ids):
        if pid not in positions:
            raise PlannerError(
                f"order[{i}] is {pid!r}, which is neither a point nor the start",
                field=f"order[{i}]",
                index=i,
                value=pid,
            )
    return ids


def _read_timeline(
    result: Mapping[str, Any], order: list[str], task_ids: set[str], dwell_s: float
) -> tuple[list[_Leg], list[tuple[float, float]], float]:
    raw = result.get("legs")
    raw_legs = [leg for leg in raw if isinstance(leg, Mapping)] if isinstance(raw, list) else []
    legs: list[_Leg] = []
    dwells: list[tuple[float, float]] = []
    dwelled: set[str] = set()
    t = 0.0

    def dwell_at(pid: str) -> None:
        nonlocal t
        if pid in task_ids and pid not in dwelled:
            dwelled.add(pid)
            if dwell_s > 0.0:
                dwells.append((t, dwell_s))
                t += dwell_s

    for k, leg in enumerate(raw_legs):
        src = str(leg.get("from", order[k] if k < len(order) else "?"))
        dst = str(leg.get("to", order[k + 1] if k + 1 < len(order) else "?"))
        dwell_at(src)
        t_s, torque, velocity = _read_usage(leg.get("usage"), k)
        duration = _float_or_none(leg.get("duration_s"))
        if duration is None or duration < 0.0:
            duration = float(t_s[-1]) if t_s is not None and t_s.size else 0.0
        legs.append(_Leg(k + 1, src, dst, t, duration, t_s, torque, velocity))
        t += duration
    if legs:
        dwell_at(legs[-1].dst)
    else:
        dwell_at(order[0])
    return legs, dwells, t


def _read_usage(
    usage: Any, k: int
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """``(t_s, torque_ratio, velocity_ratio)`` of a leg; ``None`` for what is absent or unusable."""
    if not isinstance(usage, Mapping):
        return None, None, None
    t_s = _array(usage.get("t_s"), 1)
    ratios: list[FloatArray | None] = []
    for key in ("torque_ratio", "velocity_ratio"):
        arr = _array(usage.get(key), 2)
        if arr is not None and arr.size == 0:  # a zero-duration leg has no samples
            arr = None
        if arr is not None and (t_s is None or arr.shape[0] != t_s.shape[0]):
            logger.warning("legs[%d].usage.%s does not match t_s; not plotted", k, key)
            arr = None
        ratios.append(arr)
    return t_s, ratios[0], ratios[1]


def _array(value: Any, ndim: int) -> FloatArray | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if ndim == 2 and arr.ndim == 1:
        arr = arr[:, None]
    return arr if arr.ndim == ndim else None


def _float_or_none(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def _close(order: list[str], closed: bool) -> list[str]:
    """The order, back to its first id (the start) for a closed tour."""
    if closed and len(order) > 1 and order[-1] != order[0]:
        return [*order, order[0]]
    return list(order)


def _path_length_m(ids: Sequence[str], positions: Mapping[str, FloatArray]) -> float:
    if len(ids) < 2:
        return 0.0
    xyz = np.array([positions[i] for i in ids])
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())


# --------------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------------


def _build_figure(
    result: Mapping[str, Any], *, dpi: int, figsize: tuple[float, float] | None
) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap, Normalize
    from matplotlib.figure import Figure
    from matplotlib.layout_engine import ConstrainedLayoutEngine
    from matplotlib.patches import Patch

    if isinstance(dpi, bool) or not isinstance(dpi, int | float) or not dpi > 0:
        raise PlannerError(f"dpi must be a positive number, got {dpi!r}", field="dpi", value=dpi)
    size = DEFAULT_FIGSIZE if figsize is None else figsize
    if (
        not isinstance(size, Sequence)
        or len(size) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in size)
    ):
        raise PlannerError(
            f"figsize must be (width, height) in inches, both positive, got {figsize!r}",
            field="figsize",
            value=figsize,
        )
    plan = _parse(result)

    layout = ConstrainedLayoutEngine(h_pad=0.04, w_pad=0.04, hspace=0.02, wspace=0.02)
    fig = Figure(figsize=(float(size[0]), float(size[1])), dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    limits = _cube_limits(np.array(list(plan.positions.values())))
    extent = limits[:, 1] - limits[:, 0]
    # A flat workpiece (a plate) projects to a short box: give the 3-D row less height then.
    flatness = float(min(1.0, extent[2] / max(extent[0], extent[1])))
    grid = fig.add_gridspec(4, 2, height_ratios=[3.6 + 2.2 * flatness, 0.42, 2.0, 2.0])
    ax_min = fig.add_subplot(grid[0, 0], projection="3d")
    ax_conv = fig.add_subplot(grid[0, 1], projection="3d")
    ax_strip = fig.add_subplot(grid[1, :])
    ax_tau = fig.add_subplot(grid[2, :], sharex=ax_strip)
    ax_vel = fig.add_subplot(grid[3, :], sharex=ax_strip)

    durations = {(leg.src, leg.dst): leg.duration_s for leg in plan.legs}
    conv_durations = _conventional_durations(plan.baselines)
    base = _colormap("plasma")
    cmap = ListedColormap(base(np.linspace(0.0, 0.82, 256)), name="legs")
    # One colour scale for both panels, so that the two orders' legs compare directly.
    values = [leg.duration_s for leg in plan.legs] + list(conv_durations.values())
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    if hi - lo < 1e-9:
        lo, hi = 0.0, max(hi, 1e-3)
    norm = Normalize(vmin=lo, vmax=hi)

    _draw_tour(ax_min, plan, plan.tour, limits, cmap=cmap, norm=norm, durations=durations)
    ax_min.set_title(_title_min(plan), fontsize=10)
    if values:
        cbar = fig.colorbar(
            _mappable(cmap, norm), ax=ax_min, shrink=0.55, pad=0.06, location="left"
        )
        label = "leg time (s)" + (", both panels" if conv_durations else "")
        cbar.set_label(label, fontsize=8)
        cbar.ax.tick_params(labelsize=7)
    _draw_conventional(ax_conv, plan, limits, cmap=cmap, norm=norm, durations=conv_durations)

    _draw_strip(ax_strip, plan, cmap, norm, fig_width_in=float(size[0]), dpi=float(dpi))
    _draw_usage(ax_tau, plan, "torque", "torque share\n|τ| / limit")
    _draw_usage(ax_vel, plan, "velocity", "velocity share\n|q̇| / limit")
    ax_vel.set_xlabel("time in cycle (s)", fontsize=9)
    ax_tau.tick_params(labelbottom=False)
    ax_strip.tick_params(labelbottom=False)
    ax_strip.set_xlim(0.0, plan.total_s if plan.total_s > 0.0 else 1.0)
    handles, labels = ax_tau.get_legend_handles_labels()
    if handles:
        if plan.dwells:
            handles.append(Patch(facecolor="0.92", edgecolor="none"))
            labels.append("dwell")
        if any(
            leg.duration_s > 0.0 and (leg.torque is None or leg.velocity is None)
            for leg in plan.legs
        ):
            handles.append(Patch(facecolor="none", edgecolor="0.75", hatch="///", linewidth=0))
            labels.append("no samples")
        ax_tau.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.005, 1.0),
            fontsize=8,
            frameon=False,
        )
    fig.suptitle(_suptitle(plan), fontsize=12)
    return fig


def _colormap(name: str) -> Colormap:
    import matplotlib

    return matplotlib.colormaps[name]


def _mappable(cmap: Colormap, norm: Normalize) -> Any:
    from matplotlib.cm import ScalarMappable

    return ScalarMappable(norm=norm, cmap=cmap)


def _cube_limits(xyz: FloatArray) -> FloatArray:
    """(3, 2) axis limits around the points, same scale on all axes, flat extents padded."""
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    span = float(np.max(hi - lo))
    span = span if span > 1e-9 else 0.4
    half = np.maximum((hi - lo) / 2.0 + 0.06 * span, 0.12 * span)
    center = (lo + hi) / 2.0
    return np.stack([center - half, center + half], axis=1)


def _setup_3d(ax: Any, limits: FloatArray) -> None:
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_zlim(*limits[2])
    ax.set_box_aspect(tuple(limits[:, 1] - limits[:, 0]), zoom=1.1)
    for label, axis in zip("xyz", (ax.xaxis, ax.yaxis, ax.zaxis), strict=True):
        axis.set_label_text(f"{label} (m)", fontsize=8)
        axis.set_tick_params(labelsize=7, pad=0)
        axis.labelpad = 0
    ax.locator_params(nbins=5)
    ax.view_init(elev=32, azim=-58)


def _draw_tour(
    ax: Any,
    plan: _Plan,
    tour: list[str],
    limits: FloatArray,
    *,
    cmap: Colormap | None,
    norm: Normalize | None,
    durations: Mapping[tuple[str, str], float],
    color: str = "0.55",
    numbers: bool = True,
) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # type: ignore[import-untyped]

    _setup_3d(ax, limits)
    task = np.array([plan.positions[i] for i in plan.task_ids])
    n = len(task)
    size = 28.0 if n <= 50 else 14.0 if n <= 200 else 7.0
    ax.scatter(*task.T, s=size, c="0.3", depthshade=False, zorder=3, linewidths=0)
    if n <= _POINT_LABELS_MAX:
        offset = 0.02 * float(np.max(limits[:, 1] - limits[:, 0]))
        for pid, p in zip(plan.task_ids, task, strict=True):
            ax.text(
                p[0], p[1], p[2] + offset, pid, fontsize=6.5, color="0.3", ha="center", zorder=90
            )

    xyz = np.array([plan.positions[i] for i in tour])
    segments = np.stack([xyz[:-1], xyz[1:]], axis=1) if len(xyz) > 1 else np.empty((0, 2, 3))
    n_legs = len(segments)
    if n_legs:
        colors: list[Any] = []
        for a, b in itertools.pairwise(tour):
            d = durations.get((a, b))
            colors.append(cmap(norm(d)) if cmap and norm and d is not None else color)
        width = 2.2 if n_legs <= 60 else 1.4 if n_legs <= 200 else 0.9
        ax.add_collection3d(Line3DCollection(segments, colors=colors, linewidths=width))
        lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
        scene = float(np.max(limits[:, 1] - limits[:, 0]))
        mids = segments.mean(axis=1)
        if n_legs <= _CHEVRONS_MAX:
            keep = lengths > 1e-9
            direction = (segments[:, 1] - segments[:, 0])[keep] / lengths[keep, None]
            head = min(0.045 * scene, 0.5 * float(np.median(lengths[keep]))) if keep.any() else 0
            ax.quiver(
                *mids[keep].T,
                *(direction * head).T,
                pivot="middle",
                arrow_length_ratio=1.0,
                colors=[c for c, k in zip(colors, keep, strict=True) if k],
                linewidths=width,
            )
        if numbers and n_legs <= _LEG_NUMBERS_MAX:
            for k, m in enumerate(mids):
                ax.text(
                    *m,
                    str(k + 1),
                    fontsize=6.5,
                    color="black",
                    ha="center",
                    va="center",
                    bbox={"boxstyle": "round,pad=0.12", "fc": "white", "ec": colors[k], "lw": 0.6},
                    zorder=100,
                )

    start = plan.positions[plan.start_id]
    ax.scatter(
        *start[:, None],
        s=170,
        marker="*",
        c="tab:green",
        edgecolors="black",
        linewidths=0.6,
        depthshade=False,
        label="start",
        zorder=6,
    )
    if not plan.closed and len(tour) > 1 and tour[-1] != plan.start_id:
        end = plan.positions[tour[-1]]
        ax.scatter(
            *end[:, None],
            s=60,
            marker="s",
            c="tab:red",
            edgecolors="black",
            linewidths=0.6,
            depthshade=False,
            label="end",
            zorder=6,
        )
    ax.legend(loc="upper left", fontsize=7, frameon=False, borderaxespad=0.0)


def _conventional_durations(baselines: Mapping[str, Any]) -> dict[tuple[str, str], float]:
    """Leg times of the conventional baseline (straight joint-line moves), where given."""
    conv = baselines.get("conventional")
    legs = conv.get("legs") if isinstance(conv, Mapping) else None
    out: dict[tuple[str, str], float] = {}
    for leg in legs if isinstance(legs, list) else []:
        if isinstance(leg, Mapping) and "from" in leg and "to" in leg:
            d = _float_or_none(leg.get("duration_s"))
            if d is not None:
                out[str(leg["from"]), str(leg["to"])] = d
    return out


def _draw_conventional(
    ax: Any,
    plan: _Plan,
    limits: FloatArray,
    *,
    cmap: Colormap,
    norm: Normalize,
    durations: Mapping[tuple[str, str], float],
) -> None:
    title = "Conventional order (shortest tool path)"
    conv = plan.baselines.get("conventional")
    order = conv.get("order") if isinstance(conv, Mapping) else None
    problem = None
    if not isinstance(order, Sequence) or isinstance(order, str) or not order:
        problem = "no conventional baseline order in this result"
    else:
        ids = [str(i) for i in order]
        unknown = [i for i in ids if i not in plan.positions]
        if unknown:
            problem = f"the conventional order names unknown point {unknown[0]!r}"
    if problem is not None:
        ax.set_axis_off()
        ax.text2D(0.5, 0.5, problem, transform=ax.transAxes, ha="center", va="center", color="0.35")
        ax.set_title(title, fontsize=10)
        return
    assert isinstance(conv, Mapping)
    tour = _close(ids, plan.closed)
    _draw_tour(ax, plan, tour, limits, cmap=cmap, norm=norm, durations=durations, numbers=False)
    moves = ", line moves" if durations or conv.get("cycle_time_s") is not None else ""
    lines = [f"{title}{moves}: {_fmt_s(_float_or_none(conv.get('cycle_time_s')))}"]
    length = _float_or_none(conv.get("tool_path_length_m"))
    length = _path_length_m(tour, plan.positions) if length is None else length
    details = [f"tool path {length:.2f} m"]
    opt = plan.baselines.get("conventional_optimized")
    opt_s = _float_or_none(opt.get("cycle_time_s")) if isinstance(opt, Mapping) else None
    if opt_s is not None:
        details.append(f"with optimized transfers {opt_s:.2f} s")
    lines.append(", ".join(details))
    ax.set_title("\n".join(lines), fontsize=10)


def _title_min(plan: _Plan) -> str:
    cycle = plan.cycle_time_s
    if cycle is None:
        mt = plan.baselines.get("minimum_time")
        cycle = _float_or_none(mt.get("cycle_time_s")) if isinstance(mt, Mapping) else None
    lines = [f"Minimum-time order: {_fmt_s(cycle)}"]
    savings = []
    for key, label in (
        ("conventional", "conventional"),
        ("conventional_optimized", "conventional optimized"),
    ):
        pct = _float_or_none(plan.baselines.get(f"saving_vs_{key}_pct"))
        base = plan.baselines.get(key)
        base_s = _float_or_none(base.get("cycle_time_s")) if isinstance(base, Mapping) else None
        if pct is None and base_s and cycle is not None:
            pct = 100.0 * (base_s - cycle) / base_s
        if pct is not None:
            savings.append(f"{pct:.1f} % vs {label}")
    details = [f"tool path {_path_length_m(plan.tour, plan.positions):.2f} m"]
    if savings:
        details.append("saves " + ", ".join(savings))
    lines.append("; ".join(details))
    return "\n".join(lines)


def _suptitle(plan: _Plan) -> str:
    n = len(plan.task_ids)
    head = f"{plan.robot_name}: " if plan.robot_name else ""
    tour = "closed tour" if plan.closed else "open path"
    moving = sum(leg.duration_s for leg in plan.legs)
    dwell = sum(d for _, d in plan.dwells)
    parts = [f"{head}{n} point{'s' if n != 1 else ''}, {tour}"]
    if plan.cycle_time_s is not None:
        parts.append(f"cycle {plan.cycle_time_s:.2f} s")
    if plan.legs:
        split = f"{len(plan.legs)} leg{'s' if len(plan.legs) != 1 else ''} {moving:.2f} s"
        if dwell > 0.0:
            split += f" + dwell {dwell:.2f} s ({plan.dwell_s:g} s per point)"
        parts.append(split)
    if plan.verified is False:
        parts.append("NOT verified against the limits")
    return " — ".join(parts)


def _fmt_s(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f} s"


def _draw_strip(
    ax: Axes, plan: _Plan, cmap: Colormap, norm: Normalize, *, fig_width_in: float, dpi: float
) -> None:
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([])
    ax.set_ylabel("legs", fontsize=8, rotation=0, ha="right", va="center")
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    if plan.dwells:
        ax.broken_barh(plan.dwells, (0.1, 0.8), facecolors="0.88", edgecolors="none")
    if not plan.legs:
        ax.text(
            0.5,
            0.5,
            "no legs in this result",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=8,
            color="0.35",
        )
        return
    colors = [cmap(norm(leg.duration_s)) for leg in plan.legs]
    ax.broken_barh(
        [(leg.start_s, leg.duration_s) for leg in plan.legs],
        (0.1, 0.8),
        facecolors=colors,
        edgecolors="white",
        linewidths=0.5 if len(plan.legs) <= 150 else 0.0,
    )
    # Width of the strip in pixels is about 86 % of the figure (legend and labels take the rest).
    px_per_s = 0.86 * fig_width_in * dpi / max(plan.total_s, 1e-9)
    char_px = 0.6 * _STRIP_FONT_PT * dpi / 72.0
    # One kind of label for all legs: from→to if every one fits, else leg numbers where they fit.
    names = [f"{leg.src}→{leg.dst}" for leg in plan.legs]
    rooms = [leg.duration_s * px_per_s - 4.0 for leg in plan.legs]
    if any(len(t) * char_px > r for t, r in zip(names, rooms, strict=True)):
        names = [str(leg.number) for leg in plan.legs]
    for leg, color, text, room in zip(plan.legs, colors, names, rooms, strict=True):
        if len(text) * char_px > room:
            continue
        r, g, b = color[:3]
        ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"
        ax.text(
            leg.start_s + leg.duration_s / 2.0,
            0.5,
            text,
            ha="center",
            va="center",
            fontsize=_STRIP_FONT_PT,
            color=ink,
            clip_on=True,
        )


def _draw_usage(ax: Axes, plan: _Plan, kind: str, ylabel: str) -> None:
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if plan.dwells:
        ax.broken_barh(plan.dwells, (0.0, 1.05), facecolors="0.92", edgecolors="none", zorder=0)
    if plan.legs:
        bounds = sorted(
            {leg.start_s for leg in plan.legs} | {plan.legs[-1].start_s + plan.legs[-1].duration_s}
        )
        width = 0.6 if len(plan.legs) <= 100 else 0.3
        ax.vlines(bounds, 0.0, 1.05, colors="0.65", linewidths=width, zorder=1)
    ax.axhline(1.0, color="black", linestyle="--", linewidth=0.9, zorder=2)

    pieces: list[tuple[FloatArray, FloatArray]] = []
    missing: list[tuple[float, float]] = []
    for leg in plan.legs:
        ratio = leg.torque if kind == "torque" else leg.velocity
        if ratio is None or leg.t_s is None:
            missing.append((leg.start_s, leg.duration_s))
        else:
            pieces.append((leg.start_s + leg.t_s, ratio))
    if missing and pieces:
        # Legs without samples: hatched, so that a gap is not mistaken for an idle robot.
        ax.broken_barh(
            missing, (0.0, 1.05), facecolors="none", edgecolors="0.75", hatch="///", linewidth=0
        )
    if not pieces:
        ax.text(
            0.5,
            0.5,
            f"no {kind} usage samples in this result",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=8,
            color="0.35",
        )
        return
    width = 1.1 if len(pieces) <= 60 else 0.7
    for j, name in enumerate(plan.joint_names):
        xs: list[FloatArray] = []
        ys: list[FloatArray] = []
        for t, ratio in pieces:
            if j < ratio.shape[1]:
                xs += [t, np.array([np.nan])]
                ys += [ratio[:, j], np.array([np.nan])]
        if xs:
            ax.plot(
                np.concatenate(xs),
                np.concatenate(ys),
                linewidth=width,
                color=f"C{j % 10}",
                label=name,
                zorder=3,
            )
