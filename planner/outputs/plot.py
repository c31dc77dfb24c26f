"""Plan pictures: where a cycle's time goes.

:func:`plot_plan` renders a :class:`~planner.result.PlanResult` (read a stored result document
with :meth:`PlanResult.from_dict`) as one PNG:

- top left, the minimum-time visiting order in 3-D at equal scale on x, y and z: every leg
  drawn as the path the tool sweeps (forward kinematics of the leg's joint path, the curve its
  trajectory follows) when the robot is given, else as a chord from point to point, coloured by
  its transfer time, with a direction chevron and one label (its number and time); the robot
  base and its frame's x, y, z axes always in view (the limits take them in); a legend of every
  mark (task point, approach axis, robot base, base frame, start, end, approach / retract).
  Top right, the conventional (shortest tool path) order on the same axes limits and colour
  scale, its straight joint-line moves swept the same way (timed, when the baseline lists
  them). The one title carries the cycle times and the savings, the panels their tool path
  lengths. Leg colours go by rank of leg time (:func:`_leg_time_norm`), one scale for both;
- a strip of the legs over the cycle, coloured like the 3-D legs and labelled ``from→to`` (or by
  leg number) where the label fits, with the dwell at each task point as grey gaps;
- the binding joint of every leg: a bar as high as its peak torque share ``|tau| / limit``,
  coloured by the joint that reaches it; the velocity-limit share ``|qd| / limit`` of every
  joint over the same time axis, with leg boundaries, dwell bands and a dashed line at 1.0 (the
  limit).

Legs may carry a ``kind`` (``"transfer"``, or a straight ``"approach"`` / ``"retract"`` move,
read with ``getattr``): such straight moves are drawn dashed and labelled like the others.

Matplotlib is imported inside the functions and used through an explicit Agg canvas
(``Figure`` + ``FigureCanvasAgg``), never through pyplot's global state, so rendering is safe
from server threads and ``import planner`` stays light.

Labels (:class:`Labels`): point ids go where they overlap no marker and no other label, and
are left out where there is no room; every leg then gets one label, on its path, beside it or
out on a leader line, and only where nothing is free the place that hides least.

Timeline convention: the cycle starts at the start, every task point dwells once (its
``dwell_s``, else the task's), when it is first reached (the start too, if it is a task point),
and the legs follow each other in the order of ``legs``. Legs without ``usage`` keep their place
on the time axis but draw no curves.
"""

from __future__ import annotations

import io
import itertools
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError
from planner.outputs.labels import LEG_TIMES_MAX, Labels, along, arc_length
from planner.outputs.panels import draw_binding, draw_strip, draw_usage
from planner.process import standoff_of
from planner.result import Baselines, Leg, PlanResult
from planner.types import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.backend_bases import RendererBase
    from matplotlib.colors import Colormap, Normalize
    from matplotlib.figure import Figure

    from planner.kinematics.robot import Robot

__all__ = ["LEG_TIMES_MAX", "plot_plan", "save_plan_plot"]

logger = logging.getLogger(__name__)

#: Default figure size, inches (width, height); the PNG is ``figsize * dpi`` pixels.
DEFAULT_FIGSIZE: tuple[float, float] = (13.0, 10.5)

_POINT_LABELS_MAX = 400  # try to label point ids up to this many points
_PATH_SAMPLES = 41  # forward-kinematics samples per swept leg
_CHEVRONS_MAX = 120  # direction chevrons on the 3-D legs up to this many legs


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
    kind: str = "transfer"  # "transfer", or a straight "approach" / "retract" move

    @property
    def label(self) -> str:
        """The leg's label in the 3-D view: its number and time, e.g. ``"7 · 0.31 s"``."""
        return f"{self.number} · {self.duration_s:.2f} s"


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
    cycle_time_s: float
    dwell_s: float
    legs: list[_Leg]
    dwells: list[tuple[float, float]]  # (start_s, duration_s)
    total_s: float
    baselines: Baselines
    verified: bool
    swept: list[FloatArray | None]  # per leg: (m, 3) swept tool path, None: draw a chord
    conv_swept: dict[tuple[str, str], FloatArray]  # conventional moves' swept tool paths
    axes: dict[str, FloatArray]  # id -> (3,) the reached tool approach axis (axis points)

    @property
    def tour(self) -> list[str]:
        """The visited ids in order, ending back at the start for a closed tour."""
        return _close(self.order, self.closed)


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def plot_plan(
    result: PlanResult,
    *,
    robot: Robot | None = None,
    dpi: int = 110,
    figsize: tuple[float, float] | None = None,
) -> bytes:
    """Render a plan result as a PNG: the two visiting orders in 3-D and the limit usage in time.

    Parameters
    ----------
    result
        The plan. Legs without usage samples (zero-length legs) keep their place on the time
        axis but draw no curves.
    robot
        The robot the plan was made with: the 3-D views then draw the tool path each leg
        sweeps (forward kinematics); without it, chords between the points.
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
        ``result`` is not a :class:`PlanResult`, its order names an unknown node (``field``
        ``"order[5]"``), ``dpi`` / ``figsize`` is not positive, or ``robot`` is not the
        plan's (``field`` ``"robot"``).
    """
    fig = _build_figure(result, robot=robot, dpi=dpi, figsize=figsize)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_plan_plot(
    result: PlanResult,
    path: str | os.PathLike[str],
    *,
    robot: Robot | None = None,
    dpi: int = 110,
    figsize: tuple[float, float] | None = None,
) -> Path:
    """Render a plan result with :func:`plot_plan` and write the PNG to ``path``.

    Parameters
    ----------
    result
        The plan, as for :func:`plot_plan`.
    path
        Destination file; its directory must exist. Overwritten if present.
    robot, dpi, figsize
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
    png = plot_plan(result, robot=robot, dpi=dpi, figsize=figsize)
    out = Path(path)
    out.write_bytes(png)
    return out


# --------------------------------------------------------------------------------------------
# The picture's view of a result
# --------------------------------------------------------------------------------------------


def _view(result: PlanResult, robot: Robot | None = None) -> _Plan:
    """What the picture draws: positions by id, the timeline of legs and dwells, swept paths."""
    if not isinstance(result, PlanResult):
        raise PlannerError(
            f"plot_plan takes a PlanResult (PlanResult.from_dict reads a result document), "
            f"got {type(result).__name__}",
            value=type(result).__name__,
        )
    positions = {p.id: np.asarray(p.position, dtype=np.float64) for p in result.points}
    task_ids = [p.id for p in result.points]
    positions.setdefault(result.start.id, np.asarray(result.start.position, dtype=np.float64))
    standoff_m = result.process.standoff_m if result.process is not None else 0.0
    for p in result.points:  # the standoffs of the process moves: back along the axis
        if standoff_m > 0.0 and p.axis is not None:
            axis = np.asarray(p.axis, dtype=np.float64)
            positions[standoff_of(p.id)] = positions[p.id] - standoff_m * axis
    legs, dwells, total_s = _timeline(result)
    joint_names = list(result.robot.joint_names)
    n_dof = max(
        [len(joint_names)]
        + [a.shape[1] for leg in legs for a in (leg.torque, leg.velocity) if a is not None]
    )
    joint_names += [f"joint {j}" for j in range(len(joint_names), n_dof)]
    return _Plan(
        robot_name=result.robot.name,
        joint_names=joint_names,
        positions=positions,
        task_ids=task_ids,
        start_id=result.start.id,
        order=list(result.order),
        closed=result.return_to_start,
        cycle_time_s=result.cycle_time_s,
        dwell_s=max(result.dwell_s, 0.0),
        legs=legs,
        dwells=dwells,
        total_s=total_s,
        baselines=result.baselines,
        verified=result.verified,
        swept=_swept_legs(result, robot),
        conv_swept=_swept_conventional(result, robot),
        axes={p.id: np.asarray(p.axis, dtype=np.float64) for p in result.points if p.axis},
    )


def _check_robot(result: PlanResult, robot: Robot) -> None:
    if getattr(robot, "fingerprint", None) != result.robot.fingerprint:
        raise PlannerError(
            f"robot: {getattr(robot, 'name', type(robot).__name__)!r} is not the robot the plan "
            f"was made with ({result.robot.name!r}, fingerprint "
            f"{result.robot.fingerprint[:12]}...)",
            field="robot",
        )


def _swept_legs(result: PlanResult, robot: Robot | None) -> list[FloatArray | None]:
    """Per leg, the (m, 3) tool path of its joint path; ``None`` without a robot or a path."""
    if robot is None:
        return [None] * len(result.legs)
    from planner.kinematics.tool import forward_position

    _check_robot(result, robot)
    out: list[FloatArray | None] = []
    s = np.linspace(0.0, 1.0, _PATH_SAMPLES)
    for leg in result.legs:
        path = leg.path() if leg.params else None
        out.append(None if path is None else forward_position(robot, path(s)))
    return out


def _swept_conventional(
    result: PlanResult, robot: Robot | None
) -> dict[tuple[str, str], FloatArray]:
    """The conventional order's straight joint-line moves as (m, 3) tool paths, by (from, to)."""
    if robot is None:
        return {}
    from planner.kinematics.tool import forward_position

    _check_robot(result, robot)
    q = {p.id: np.asarray(p.q, dtype=float) for p in result.points}
    q.setdefault(result.start.id, np.asarray(result.start.q, dtype=float))
    order = list(result.baselines.conventional.order)
    if any(i not in q for i in order):
        return {}
    s = np.linspace(0.0, 1.0, _PATH_SAMPLES)[:, None]
    out: dict[tuple[str, str], FloatArray] = {}
    for a, b in itertools.pairwise(_close(order, result.return_to_start)):
        if a != b:
            out[(a, b)] = forward_position(robot, q[a] + s * (q[b] - q[a]))
    return out


def _timeline(result: PlanResult) -> tuple[list[_Leg], list[tuple[float, float]], float]:
    """The legs on the cycle's time axis (:meth:`PlanResult.timeline`) and the dwells
    ``(start_s, duration_s)``."""
    legs: list[_Leg] = []
    dwells: list[tuple[float, float]] = []
    t = 0.0
    for step in result.timeline():
        t = step.end_s
        if step.kind == "dwell":
            dwells.append((step.start_s, step.duration_s))
            continue
        leg = result.legs[step.leg]
        t_s, torque, velocity = _usage_arrays(leg, step.leg)
        legs.append(_Leg(step.leg + 1, leg.from_id, leg.to_id, step.start_s, leg.duration_s,
                         t_s, torque, velocity, leg.kind))  # fmt: skip
    return legs, dwells, t


def _usage_arrays(
    leg: Leg, k: int
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """``(t_s, torque_ratio, velocity_ratio)`` of a leg; ``None`` for what is absent or unusable."""
    if not leg.usage.t_s:
        return None, None, None
    t_s = np.asarray(leg.usage.t_s, dtype=np.float64)
    ratios: list[FloatArray | None] = []
    for key in ("torque_ratio", "velocity_ratio"):
        rows = getattr(leg.usage, key)
        try:
            arr: FloatArray | None = np.asarray(rows, dtype=np.float64) if rows else None
        except ValueError:  # ragged rows
            arr = np.empty((0, 0))
        if arr is not None and (arr.ndim != 2 or arr.shape[0] != t_s.shape[0]):
            logger.warning("legs[%d].usage.%s does not match t_s; not plotted", k, key)
            arr = None
        ratios.append(arr)
    return t_s, ratios[0], ratios[1]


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
    result: PlanResult, *, robot: Robot | None, dpi: int, figsize: tuple[float, float] | None
) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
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
    plan = _view(result, robot)

    layout = ConstrainedLayoutEngine(h_pad=0.04, w_pad=0.04, hspace=0.02, wspace=0.02)
    fig = Figure(figsize=(float(size[0]), float(size[1])), dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    limits, frame_m = _scene_limits(plan)
    extent = limits[:, 1] - limits[:, 0]
    # A flat scene (a plate beside the base) projects to a short box: give the 3-D row less
    # height then.
    flatness = float(min(1.0, extent[2] / max(extent[0], extent[1])))
    grid = fig.add_gridspec(4, 2, height_ratios=[3.6 + 2.2 * flatness, 0.42, 2.0, 2.0])
    ax_min = fig.add_subplot(grid[0, 0], projection="3d")
    ax_conv = fig.add_subplot(grid[0, 1], projection="3d")
    ax_strip = fig.add_subplot(grid[1, :])
    ax_tau = fig.add_subplot(grid[2, :], sharex=ax_strip)
    ax_vel = fig.add_subplot(grid[3, :], sharex=ax_strip)

    conv_durations = _conventional_durations(plan.baselines)
    base = _colormap("viridis")
    cmap = ListedColormap(base(np.linspace(0.0, 1.0, 256)), name="legs")
    # One colour scale for both panels, so that the two orders' legs compare directly.
    values = [leg.duration_s for leg in plan.legs] + list(conv_durations.values())
    norm = _leg_time_norm(values)

    labels_min = _draw_tour(
        ax_min,
        plan,
        _minimum_time_moves(plan),
        limits,
        frame_m,
        cmap=cmap,
        norm=norm,
        end_id=plan.legs[-1].dst if plan.legs else plan.order[-1],
        legend=True,
    )
    ax_min.set_title(_title_min(plan), fontsize=9)
    if values:
        cbar = fig.colorbar(
            _mappable(cmap, norm), ax=ax_min, shrink=0.55, pad=0.06, location="left"
        )
        ticks = _norm_ticks(values)
        cbar.set_ticks(ticks, labels=[f"{v:.2f}" for v in ticks])
        cbar.set_label(
            "leg time (s), both panels" if conv_durations else "leg time (s)", fontsize=8
        )
        cbar.ax.tick_params(labelsize=7)
    labels_conv = _draw_conventional(
        ax_conv, plan, limits, frame_m, cmap=cmap, norm=norm, durations=conv_durations
    )

    draw_strip(ax_strip, plan, cmap, norm, fig_width_in=float(size[0]), dpi=float(dpi))
    draw_binding(ax_tau, plan, "peak torque share\nper leg, |τ| / limit")
    draw_usage(ax_vel, plan, "velocity", "velocity share\n|q̇| / limit")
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
        legend = ax_tau.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.005, 1.0),
            fontsize=8,
            frameon=False,
            title="binding joint",
            title_fontsize=8,
        )
        legend._legend_box.align = "left"  # type: ignore[attr-defined]
    fig.suptitle(_suptitle(plan), fontsize=11)
    # Labels go where they are free in the final projection: lay the figure out first.
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    _unclip_3d(fig, (ax_min, ax_conv), ax_strip, renderer)
    panels: tuple[tuple[Any, Labels | None], ...] = ((ax_min, labels_min), (ax_conv, labels_conv))
    for ax, panel_labels in panels:
        if panel_labels is not None:
            panel_labels.place(ax, renderer)
    return fig


def _unclip_3d(fig: Figure, axes3d: Sequence[Any], below: Axes, renderer: RendererBase) -> None:
    """Raise the 3-D panels' bottom edge until their axis labels clear the strip below.

    The constrained layout reserves room for a 3-D panel's box but not for the axis labels
    drawn outside it (the x label hung into the strip); once laid out, the layout is frozen and
    the panels are shortened from below by the overlap.
    """
    lowest = min(ax.get_tightbbox(renderer).y0 for ax in axes3d)
    need = below.bbox.y1 + 4.0 - lowest
    if need <= 0.0:
        return
    fig.set_layout_engine("none")
    dy = need / fig.bbox.height
    for ax in axes3d:
        pos = ax.get_position(original=True)
        ax.set_position((pos.x0, pos.y0 + dy, pos.width, max(pos.height - dy, 0.05)))
    fig.draw_without_rendering()


def _colormap(name: str) -> Colormap:
    import matplotlib

    return matplotlib.colormaps[name]


def _mappable(cmap: Colormap, norm: Normalize) -> Any:
    from matplotlib.cm import ScalarMappable

    return ScalarMappable(norm=norm, cmap=cmap)


def _leg_time_knots(values: Sequence[float]) -> FloatArray:
    """The leg times at every tenth of their ranks (0, 10, ..., 100 %), without repeats."""
    knots = np.unique(np.quantile(np.asarray(values, dtype=np.float64), np.linspace(0, 1, 11)))
    # Times equal to print precision are one step: the colour scale needs increasing knots.
    keep = np.concatenate([[True], np.diff(knots) > 1e-9 * max(1.0, float(knots[-1]))])
    return np.asarray(knots[keep], dtype=np.float64)


def _leg_time_norm(values: Sequence[float]) -> Normalize:
    """The leg colour scale: leg time to colour by rank, linear between the deciles.

    A linear scale from the shortest to the longest leg gives a plan whose legs are all short
    but one (the first leg from a far start) one colour; spreading the colours by rank gives
    legs of close times distinct colours, and the colour bar's ticks (the deciles' times) say
    which time a colour is.
    """
    from matplotlib.colors import FuncNorm, Normalize

    if not values:
        return Normalize(vmin=0.0, vmax=1.0)
    knots = _leg_time_knots(values)
    if len(knots) < 2:  # every leg takes the same time
        hi = float(knots[0])
        return Normalize(vmin=hi - max(1e-3, 0.05 * abs(hi)), vmax=hi + max(1e-3, 0.05 * abs(hi)))
    steps = np.linspace(0.0, 1.0, len(knots))

    def forward(x: Any) -> Any:
        return np.interp(x, knots, steps)

    def inverse(y: Any) -> Any:
        return np.interp(y, steps, knots)

    return FuncNorm((forward, inverse), vmin=float(knots[0]), vmax=float(knots[-1]))


def _norm_ticks(values: Sequence[float]) -> list[float]:
    """Colour bar ticks: the shortest, the quartiles' and the longest leg time (distinct)."""
    arr = np.asarray(values, dtype=np.float64)
    ticks = np.quantile(arr, [0.0, 0.25, 0.5, 0.75, 1.0])
    out: list[float] = []
    for v in ticks:
        if not out or f"{v:.2f}" != f"{out[-1]:.2f}":
            out.append(float(v))
    return out


#: The base frame's axes: x, y, z drawn red, green, blue (as robot software draws frames).
_FRAME_COLORS = ("tab:red", "tab:green", "tab:blue")
_APPROACH_COLOR = "tab:orange"


def _scene_limits(plan: _Plan) -> tuple[FloatArray, float]:
    """(3, 2) axis limits that take in the points, the drawn paths, the robot base (the base
    frame's origin) and its frame axes, with the frame axes' length, m."""
    swept = [p for p in plan.swept if p is not None] + list(plan.conv_swept.values())
    xyz = np.vstack([np.array(list(plan.positions.values())), *swept, np.zeros((1, 3))])
    span = float(np.max(xyz.max(axis=0) - xyz.min(axis=0)))
    frame_m = 0.15 * (span if span > 1e-9 else 0.4)
    return _cube_limits(np.vstack([xyz, frame_m * np.eye(3)])), frame_m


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
    # Equal scale on x, y and z: a metre is as long on every axis (the box takes the limits'
    # proportions).
    ax.set_aspect("equal")
    ax.set_box_aspect(tuple(limits[:, 1] - limits[:, 0]), zoom=1.1)
    # Draw in the zorder given (points over legs, labels over everything), not by depth.
    ax.computed_zorder = False
    for label, axis in zip("xyz", (ax.xaxis, ax.yaxis, ax.zaxis), strict=True):
        axis.set_label_text(f"{label} (m)", fontsize=8)
        axis.set_tick_params(labelsize=7, pad=0)
        axis.labelpad = 0
    ax.locator_params(nbins=5)
    ax.view_init(elev=32, azim=-58)


@dataclass(frozen=True, slots=True)
class _Move:
    """One drawn leg of a 3-D panel: its tool path, its time (colour) and its label."""

    curve: FloatArray  # (m, 3), m >= 2
    duration_s: float | None
    label: str | None
    kind: str = "transfer"


def _minimum_time_moves(plan: _Plan) -> list[_Move]:
    """The plan's legs as drawn: the swept tool path where known, else the chord between the
    two ends (a leg whose ends are not known points, if any, is not drawn)."""
    detailed = len(plan.legs) <= LEG_TIMES_MAX
    moves = []
    for leg, path in zip(plan.legs, plan.swept, strict=True):
        if path is None:
            if leg.src not in plan.positions or leg.dst not in plan.positions:
                continue
            path = np.array([plan.positions[leg.src], plan.positions[leg.dst]])
        text = leg.label if detailed else str(leg.number)
        moves.append(_Move(path, leg.duration_s, text, leg.kind))
    return moves


def _draw_tour(
    ax: Any,
    plan: _Plan,
    moves: Sequence[_Move],
    limits: FloatArray,
    frame_m: float,
    *,
    cmap: Colormap,
    norm: Normalize,
    end_id: str | None,
    legend: bool,
    color: str = "0.55",
) -> Labels:
    """Points with their approach axes, the legs (``moves``) with chevrons, the robot base
    with its frame, start and end markers. Returns the labels to place once the figure is
    laid out."""
    from matplotlib.legend_handler import HandlerTuple
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # type: ignore[import-untyped]

    _setup_3d(ax, limits)
    task = np.array([plan.positions[i] for i in plan.task_ids])
    n = len(task)
    size = 28.0 if n <= 50 else 14.0 if n <= 200 else 7.0
    ax.scatter(
        *task.T, s=size, c="0.3", depthshade=False, zorder=3, linewidths=0, label="task point"
    )
    if plan.axes:  # the tool axis at each point: a stub from where the tool comes in
        length = 0.1 * float(np.max(limits[:, 1] - limits[:, 0]))
        ends = np.array([plan.positions[i] for i in plan.axes])
        dirs = np.array(list(plan.axes.values()))
        stubs = np.stack([ends - length * dirs, ends], axis=1)
        ax.add_collection3d(
            Line3DCollection(
                stubs, colors=_APPROACH_COLOR, linewidths=1.6, zorder=2, label="approach axis"
            )
        )
    n_legs = len(moves)
    labels = Labels(marker_px=max(3.0, 0.5 * float(np.sqrt(size))), n_legs=n_legs)
    labels.markers += [p for p in task]
    if n <= _POINT_LABELS_MAX:
        labels.points += list(zip(plan.task_ids, task, strict=True))

    curves = [m.curve for m in moves]
    labels.curves += curves
    if n_legs:
        colors: list[Any] = [
            cmap(norm(m.duration_s)) if m.duration_s is not None else color for m in moves
        ]
        width = 2.2 if n_legs <= 60 else 1.4 if n_legs <= 200 else 0.9
        segments = [np.stack([c[:-1], c[1:]], axis=1) for c in curves]
        seg_colors = [col for c, col in zip(segments, colors, strict=True) for _ in range(len(c))]
        straight = [m.kind != "transfer" for m in moves for _ in range(len(m.curve) - 1)]
        styles = ["dashed" if s else "solid" for s in straight]
        ax.add_collection3d(
            Line3DCollection(
                np.concatenate(segments), colors=seg_colors, linewidths=width, linestyles=styles
            )
        )
        scene = float(np.max(limits[:, 1] - limits[:, 0]))
        mids = np.array([along(c, 0.5)[0] for c in curves])
        tangents = np.array([along(c, 0.5)[1] for c in curves])
        lengths = np.array([arc_length(c) for c in curves])
        if n_legs <= _CHEVRONS_MAX:
            keep = (lengths > 1e-9) & (np.linalg.norm(tangents, axis=1) > 1e-12)
            if keep.any():
                direction = tangents[keep] / np.linalg.norm(tangents[keep], axis=1)[:, None]
                head = min(0.045 * scene, 0.5 * float(np.median(lengths[keep])))
                ax.quiver(
                    *mids[keep].T,
                    *(direction * head).T,
                    pivot="middle",
                    arrow_length_ratio=1.0,
                    colors=[c for c, k in zip(colors, keep, strict=True) if k],
                    linewidths=width,
                )
        labels.legs += [
            (m.label, m.curve, col) for m, col in zip(moves, colors, strict=True) if m.label
        ]

    # The robot's base (the base frame's origin) with its x, y, z axes: always in the view.
    ax.scatter(
        [0.0],
        [0.0],
        [0.0],
        s=150,
        marker="s",
        c="0.25",
        edgecolors="black",
        depthshade=False,
        label="robot base",
        zorder=6,
    )
    frame = np.stack([np.zeros((3, 3)), frame_m * np.eye(3)], axis=1)
    ax.add_collection3d(Line3DCollection(frame, colors=_FRAME_COLORS, linewidths=2.0, zorder=5))
    labels.markers += [np.zeros(3), *(frame_m * np.eye(3))]
    labels.curves += list(frame)
    start = plan.positions[plan.start_id]
    labels.markers.append(start)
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
    if not plan.closed and end_id is not None and end_id != plan.start_id:
        end = plan.positions.get(end_id)
        if end is not None:
            labels.markers.append(end)
            ax.scatter(
                *end[:, None],
                s=60,
                marker="D",
                c="tab:red",
                edgecolors="black",
                linewidths=0.6,
                depthshade=False,
                label="end",
                zorder=6,
            )
    if legend:
        handles, texts = ax.get_legend_handles_labels()
        frame_handle = tuple(Line2D([], [], color=c, linewidth=2.0) for c in _FRAME_COLORS)
        at = texts.index("robot base") + 1
        handles.insert(at, frame_handle)
        texts.insert(at, "base frame x, y, z")
        if any(m.kind != "transfer" for m in moves):
            handles.append(Line2D([], [], color="0.3", linestyle="dashed"))
            texts.append("approach / retract")
        ax.legend(
            handles,
            texts,
            loc="upper left",
            fontsize=7,
            frameon=False,
            borderaxespad=0.0,
            handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)},
        )
    return labels


def _conventional_durations(baselines: Baselines) -> dict[tuple[str, str], float]:
    """Leg times of the conventional baseline (straight joint-line moves), where known."""
    return {
        (leg.from_id, leg.to_id): leg.duration_s
        for leg in baselines.conventional.legs
        if leg.duration_s is not None
    }


def _draw_conventional(
    ax: Any,
    plan: _Plan,
    limits: FloatArray,
    frame_m: float,
    *,
    cmap: Colormap,
    norm: Normalize,
    durations: Mapping[tuple[str, str], float],
) -> Labels | None:
    title = "Conventional order (shortest tool path)"
    conv = plan.baselines.conventional
    ids = list(conv.order)
    unknown = [i for i in ids if i not in plan.positions]
    if not ids or unknown:
        problem = (
            f"the conventional order names unknown point {unknown[0]!r}"
            if unknown
            else "no conventional baseline order in this result"
        )
        ax.set_axis_off()
        ax.text2D(0.5, 0.5, problem, transform=ax.transAxes, ha="center", va="center", color="0.35")
        ax.set_title(title, fontsize=9)
        return None
    tour = _close(ids, plan.closed)
    moves = []
    for a, b in itertools.pairwise(tour):
        path = plan.conv_swept.get((a, b))
        curve = path if path is not None else np.array([plan.positions[a], plan.positions[b]])
        moves.append(_Move(curve, durations.get((a, b)), None))
    labels = _draw_tour(
        ax,
        plan,
        moves,
        limits,
        frame_m,
        cmap=cmap,
        norm=norm,
        end_id=tour[-1],
        legend=False,
    )
    moves_s = ", line moves" if durations or conv.cycle_time_s is not None else ""
    swept = [
        plan.conv_swept[(a, b)] for a, b in itertools.pairwise(tour) if (a, b) in plan.conv_swept
    ]
    ax.set_title(f"{title}{moves_s}\n{_lengths(conv.tool_path_length_m, swept)}", fontsize=9)
    return labels


def _lengths(chords_m: float, swept: Sequence[FloatArray]) -> str:
    """The tool path length: along the drawn paths when the robot is given, else point to
    point (straight lines), m."""
    if not swept:
        return f"tool path length {chords_m:.2f} m point to point (no robot given)"
    return (
        f"tool path length {sum(arc_length(c) for c in swept):.2f} m "
        f"({chords_m:.2f} m in straight lines)"
    )


def _title_min(plan: _Plan) -> str:
    swept = [p for p in plan.swept if p is not None]
    legs = "legs: number · time" if len(plan.legs) <= LEG_TIMES_MAX else "legs: number"
    length = _lengths(_path_length_m(plan.tour, plan.positions), swept)
    return f"Minimum-time order ({legs})\n{length}"


def _suptitle(plan: _Plan) -> str:
    """The one title: what was planned, its cycle time and what it saves (each figure once)."""
    n = len(plan.task_ids)
    head = f"{plan.robot_name}: " if plan.robot_name else ""
    tour = "closed tour" if plan.closed else "open path"
    moving = sum(leg.duration_s for leg in plan.legs)
    dwell = sum(d for _, d in plan.dwells)
    first = (
        f"{head}{n} point{'s' if n != 1 else ''}, {tour}: "
        f"minimum-time cycle {plan.cycle_time_s:.2f} s"
    )
    if plan.legs:
        split = f"{len(plan.legs)} leg{'s' if len(plan.legs) != 1 else ''} {moving:.2f} s"
        if dwell > 0.0:
            split += f" + dwell {dwell:.2f} s"
            if len(plan.dwells) == len(plan.task_ids) and all(
                abs(d - plan.dwell_s) <= 1e-12 for _, d in plan.dwells
            ):
                split += f" ({plan.dwell_s:g} s per point)"
        first += f" ({split})"
    if not plan.verified:
        first += " — NOT verified against the limits"
    b = plan.baselines
    conv_s = b.conventional.cycle_time_s
    opt_s = b.conventional_optimized.cycle_time_s
    parts = []
    if conv_s is not None:
        pct = b.saving_vs_conventional_pct
        parts.append(
            f"conventional order, line moves {conv_s:.2f} s"
            + (f" (saves {pct:.1f} %)" if pct is not None else "")
        )
    if opt_s is not None:
        pct = b.saving_vs_conventional_optimized_pct
        parts.append(
            f"conventional order, optimized transfers {opt_s:.2f} s"
            + (f" (saves {pct:.1f} %)" if pct is not None else "")
        )
    fixed = b.fixed_spin
    if fixed is not None and fixed.cycle_time_s is not None:
        pct = b.saving_vs_fixed_spin_pct
        parts.append(
            f"fixed spin, one configuration per point {fixed.cycle_time_s:.2f} s"
            + (f" (saves {pct:.1f} %)" if pct is not None else "")
        )
    if len(parts) > 2:  # three comparisons do not fit one line
        return first + "\nagainst: " + "; ".join(parts[:2]) + ";\n" + "; ".join(parts[2:])
    return first + ("\nagainst: " + "; ".join(parts) if parts else "")
