"""Labels of the plan picture's 3-D panels (:mod:`planner.outputs.plot`), placed where they
hide nothing, and the polyline helpers they use.

:class:`Labels` collects a panel's point ids and leg labels while the panel is drawn, and
:meth:`Labels.place` writes them once the figure is laid out (placement works in display pixels
of the final projection). The rule for leg labels is :data:`LEG_TIMES_MAX` and the font sizes in
:class:`Labels`. matplotlib is imported by the caller; this module only draws on the axes given.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.types import FloatArray

if TYPE_CHECKING:
    from matplotlib.backend_bases import RendererBase

__all__ = ["LEG_TIMES_MAX", "Labels", "along", "arc_length", "resample"]

#: Leg labels: number and time up to this many legs, the number alone above.
LEG_TIMES_MAX = 30


def arc_length(curve: FloatArray) -> float:
    """The length of a polyline ((m, 3) or (m, 2)), in its units."""
    return float(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum())


def along(curve: FloatArray, frac: float) -> tuple[FloatArray, FloatArray]:
    """The point at ``frac`` of a polyline's arc length and the direction of its segment there."""
    seg = np.diff(curve, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    if cum[-1] <= 0.0:
        return curve[0], np.zeros(3)
    target = frac * cum[-1]
    i = int(min(np.searchsorted(cum, target, side="right") - 1, len(seg) - 1))
    w = (target - cum[i]) / max(cum[i + 1] - cum[i], 1e-15)
    return curve[i] + w * seg[i], seg[i]


Box = tuple[float, float, float, float]


class _Taken:
    """Boxes already taken on a panel, in display pixels (x0, y0, x1, y1), checked at once."""

    def __init__(self) -> None:
        self._boxes = np.empty((64, 4))
        self._n = 0

    def add(self, box: Box) -> None:
        if self._n == len(self._boxes):
            self._boxes = np.vstack([self._boxes, np.empty_like(self._boxes)])
        self._boxes[self._n] = box
        self._n += 1

    def overlap(self, box: Box) -> float:
        """The area of ``box`` that taken boxes cover (summed over them), px²."""
        b = self._boxes[: self._n]
        w = np.minimum(box[2], b[:, 2]) - np.maximum(box[0], b[:, 0])
        h = np.minimum(box[3], b[:, 3]) - np.maximum(box[1], b[:, 1])
        return float(np.sum(np.clip(w, 0.0, None) * np.clip(h, 0.0, None)))

    def clear(self, box: Box) -> bool:
        b = self._boxes[: self._n]
        hit = (box[2] > b[:, 0]) & (box[0] < b[:, 2]) & (box[3] > b[:, 1]) & (box[1] < b[:, 3])
        return not bool(hit.any())


class Labels:
    """Point ids and leg labels of one 3-D panel of the plan picture, placed where they hide
    nothing.

    Placement works in display pixels of the laid-out figure; every point marker, the base and
    its frame and the legend are obstacles.

    - Point ids first: eight places around the point, the one that overlaps no marker and no
      label and crosses the fewest drawn paths; an id that finds no free place is left out.
    - Then every leg gets one label, the rule: its number and time (``"7 · 0.31 s"``) up to
      :data:`LEG_TIMES_MAX` legs, the number alone above; 6.5 pt up to 30 legs, 5.5 pt up to
      150, 4.5 pt above. The label tries places on its own path (the middle first) and beside
      the middle; when all are taken, places on rings further out from the middle, drawn with a
      thin leader line to it; when even those are taken (a crowded panel), the place that hides
      least. So no leg is left unlabelled and labels pile up only where nothing else fits.
    """

    _POINT_OFFSETS = ((0, 1), (1, 0), (-1, 0), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1))
    _LEG_FRACTIONS = (0.5, 0.38, 0.62, 0.26, 0.74, 0.14, 0.86)
    _RINGS = (1.6, 2.4, 3.4, 4.6, 6.0)  # leader ring radii, label heights
    _RING_ANGLES = np.deg2rad(np.arange(0.0, 360.0, 22.5) + 90.0)

    def __init__(self, marker_px: float, n_legs: int = 0) -> None:
        self.marker_px = marker_px
        self.font_pt = 6.5 if n_legs <= LEG_TIMES_MAX else 5.5 if n_legs <= 150 else 4.5
        self.markers: list[FloatArray] = []
        self.points: list[tuple[str, FloatArray]] = []
        self.legs: list[tuple[str, FloatArray, Any]] = []
        self.curves: list[FloatArray] = []  # drawn paths: a point id avoids them where it can
        self.placed_points = 0
        self.placed_legs = 0
        self.leaders = 0

    def place(self, ax: Any, renderer: RendererBase) -> None:
        from mpl_toolkits.mplot3d import proj3d  # type: ignore[import-untyped]

        proj = ax.get_proj()
        dpi = ax.figure.dpi

        def to_px(xyz: FloatArray) -> FloatArray:
            xyz = np.atleast_2d(xyz)
            x2, y2, _ = proj3d.proj_transform(xyz[:, 0], xyz[:, 1], xyz[:, 2], proj)
            return np.asarray(ax.transData.transform(np.column_stack([x2, y2])), dtype=float)

        def to_data(px: FloatArray) -> FloatArray:
            return np.asarray(ax.transData.inverted().transform(px), dtype=float)

        frame = ax.bbox
        taken = _Taken()
        r = self.marker_px * dpi / 72.0
        for m in to_px(np.array(self.markers)) if self.markers else []:
            taken.add((m[0] - r, m[1] - r, m[0] + r, m[1] + r))
        legend = ax.get_legend()
        if legend is not None:
            e = legend.get_window_extent(renderer)
            taken.add((e.x0, e.y0, e.x1, e.y1))
        # The drawn paths, densely sampled in pixels: a point id crosses one only if it must.
        lines = [to_px(resample(c, 6)) for c in self.curves]
        line_px = np.vstack(lines) if lines else np.empty((0, 2))
        # Label sizes as the renderer lays the text out, with their boxes' padding.
        from matplotlib.font_manager import FontProperties

        font = FontProperties(size=self.font_pt)
        pt_px = dpi / 72.0

        def text_px(text: str) -> float:
            return float(renderer.get_text_width_height_descent(text, font, ismath=False)[0])

        height = float(renderer.get_text_width_height_descent("lp", font, ismath=False)[1])
        gap = r + 1.5

        def inside(box: Box) -> bool:
            x0, y0, x1, y1 = box
            return bool(frame.x0 <= x0 and x1 <= frame.x1 and frame.y0 <= y0 and y1 <= frame.y1)

        def on_lines(box: Box) -> int:
            x0, y0, x1, y1 = box
            px, py = line_px[:, 0], line_px[:, 1]
            return int(np.count_nonzero((px > x0) & (px < x1) & (py > y0) & (py < y1)))

        def into_frame(box: Box) -> Box:
            x0, y0, x1, y1 = box
            dx = max(frame.x0 - x0, 0.0) - max(x1 - frame.x1, 0.0)
            dy = max(frame.y0 - y0, 0.0) - max(y1 - frame.y1, 0.0)
            return (x0 + dx, y0 + dy, x1 + dx, y1 + dy)

        def centred(c: FloatArray, w: float, h: float) -> Box:
            return (c[0] - w / 2.0, c[1] - h / 2.0, c[0] + w / 2.0, c[1] + h / 2.0)

        pixels = to_px(np.array([p for _, p in self.points])) if self.points else np.empty((0, 2))
        point_pad = 2.0 * 0.05 * self.font_pt * pt_px + 1.0  # the id box's padding, both sides
        for (text, _), c in zip(self.points, pixels, strict=True):
            w = text_px(text) + point_pad
            h = height + point_pad
            boxes = [
                centred(c + np.array([dx * (gap + w / 2.0), dy * (gap + h / 2.0)]), w, h)
                for dx, dy in self._POINT_OFFSETS
            ]
            ok = [(on_lines(b), i) for i, b in enumerate(boxes) if inside(b) and taken.clear(b)]
            if not ok:
                continue
            box = boxes[min(ok)[1]]
            taken.add(box)
            x, y = to_data(np.array([(box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0]))
            ax.text2D(
                x,
                y,
                text,
                transform=ax.transData,
                fontsize=self.font_pt,
                color="0.15",
                ha="center",
                va="center",
                zorder=90,
                in_layout=False,
                bbox={"boxstyle": "square,pad=0.05", "fc": "white", "ec": "none", "alpha": 0.75},
            )
            self.placed_points += 1

        pad = 0.12 * self.font_pt * pt_px + 1.0  # the box's padding and edge
        rings = [
            np.column_stack([np.cos(self._RING_ANGLES), np.sin(self._RING_ANGLES)]) * k
            for k in self._RINGS
        ]
        for text, curve, color in self.legs:
            w = text_px(text) + 2 * pad
            h = height + 2 * pad
            centres = [to_px(along(curve, f)[0])[0] for f in self._LEG_FRACTIONS]
            mid = centres[0]
            # Beside the middle of the path, when the path itself is crowded.
            near = centres + [mid + np.array(d) for d in ((0, h), (0, -h), (w, 0), (-w, 0))]
            boxes = [into_frame(centred(c, w, h)) for c in near]
            i = next((i for i, b in enumerate(boxes) if taken.clear(b)), None)
            leader = False
            if i is None:  # further out, with a leader line to the middle
                far = [
                    into_frame(centred(mid + d * np.array([0.5 * w + h, h]), w, h))
                    for ring in rings
                    for d in ring
                ]
                j = next((j for j, b in enumerate(far) if taken.clear(b)), None)
                if j is None:  # nothing free: the place that hides least, on the path
                    i = min(range(len(boxes)), key=lambda k: (taken.overlap(boxes[k]), k))
                else:
                    boxes.append(far[j])
                    i, leader = len(boxes) - 1, True
            box = boxes[i]
            taken.add(box)
            centre = np.array([(box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0])
            style: dict[str, Any] = {
                "fontsize": self.font_pt,
                "color": "black",
                "ha": "center",
                "va": "center",
                "zorder": 100,
                "annotation_clip": False,
                "bbox": {"boxstyle": "round,pad=0.12", "fc": "white", "ec": color, "lw": 0.6},
            }
            if leader:
                style["arrowprops"] = {
                    "arrowstyle": "-",
                    "color": color,
                    "lw": 0.6,
                    "shrinkA": 0.0,
                    "shrinkB": 0.0,
                }
                self.leaders += 1
            ax.annotate(
                text,
                xy=tuple(to_data(mid)),
                xytext=tuple(to_data(centre)),
                xycoords="data",
                textcoords="data",
                **style,
            ).set_in_layout(False)
            self.placed_legs += 1


def resample(curve: FloatArray, n_per_segment: int) -> FloatArray:
    """A polyline with ``n_per_segment`` points per segment (for pixel tests along it)."""
    if len(curve) < 2:
        return curve
    w = np.linspace(0.0, 1.0, n_per_segment, endpoint=False)[:, None]
    pts = [a + w * (b - a) for a, b in itertools.pairwise(curve)]
    return np.vstack([*pts, curve[-1:]])
