"""The panels under the plan picture's 3-D view (:mod:`planner.outputs.plot`): the time strip
of the legs and dwells, the binding joint of every leg (its peak torque share, coloured and
labelled by the joint), and the velocity share over the cycle.

matplotlib is imported by the caller (the figure is built there); these functions only draw on
the axes they are given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from planner.types import FloatArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap, Normalize

    from planner.outputs.plot import _Plan

__all__ = ["binding_joint", "draw_binding", "draw_strip", "draw_usage"]

_STRIP_FONT_PT = 7.0


def _fmt_s(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f} s"


def draw_strip(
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


def draw_binding(ax: Axes, plan: _Plan, ylabel: str) -> None:
    """Per leg, a bar as high as its peak torque share, coloured by the joint that reaches it
    (the binding joint), its name written in the bar where it fits."""
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if plan.dwells:
        ax.broken_barh(plan.dwells, (0.0, 1.05), facecolors="0.92", edgecolors="none", zorder=0)
    ax.axhline(1.0, color="black", linestyle="--", linewidth=0.9, zorder=2)
    missing = [
        (leg.start_s, leg.duration_s)
        for leg in plan.legs
        if leg.torque is None and leg.duration_s > 0.0
    ]
    bars = [leg for leg in plan.legs if leg.torque is not None and leg.torque.size]
    if missing and bars:
        ax.broken_barh(
            missing, (0.0, 1.05), facecolors="none", edgecolors="0.75", hatch="///", linewidth=0
        )
    if not bars:
        ax.text(
            0.5,
            0.5,
            "no torque usage samples in this result",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=8,
            color="0.35",
        )
        return
    span = max(plan.total_s, 1e-9)
    by_joint: dict[int, list[tuple[float, float, float]]] = {}  # joint -> (start, duration, peak)
    for leg in bars:
        assert leg.torque is not None
        j, peak = binding_joint(leg.torque)
        by_joint.setdefault(j, []).append((leg.start_s, leg.duration_s, peak))
    # One bar collection per joint, in the joints' order: the legend lists them that way.
    for j in sorted(by_joint):
        name = plan.joint_names[j] if j < len(plan.joint_names) else f"joint {j}"
        for k, (start_s, duration_s, peak) in enumerate(by_joint[j]):
            ax.broken_barh(
                [(start_s, duration_s)],
                (0.0, float(min(peak, 1.05))),
                facecolors=f"C{j % 10}",
                edgecolors="white",
                linewidths=0.4,
                zorder=3,
                label=name if k == 0 else None,
                gid=f"binding {name}",
            )
            text = name if peak >= 0.995 else f"{name} {peak:.2f}"
            if duration_s / span > 0.012 * max(len(text), 3) / 4:
                ax.text(
                    start_s + duration_s / 2.0,
                    min(peak, 1.0) / 2.0,
                    text,
                    rotation=90,
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="white",
                    clip_on=True,
                    zorder=4,
                )


def binding_joint(torque: FloatArray) -> tuple[int, float]:
    """The joint whose torque share peaks highest over a leg's (m, n_dof) samples, and that
    peak (``|tau| / limit``)."""
    peaks = np.abs(torque).max(axis=0)
    j = int(np.argmax(peaks))
    return j, float(peaks[j])


def draw_usage(ax: Axes, plan: _Plan, kind: str, ylabel: str) -> None:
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
