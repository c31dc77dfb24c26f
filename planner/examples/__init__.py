"""Built-in example tasks for the reference arm (``arm3``): ``plate`` and ``door``.

* ``plate`` — drilling: a vertical flat plate 0.95 m in front of the arm, 5 x 4 = 20 holes on a
  0.2 m x 0.2 m grid (y from -0.4 to 0.4 m, z from 0.25 to 0.85 m), starting from a home pose.
  Moving up and down the plate works against and with gravity, so T_ij is markedly asymmetric in
  effort, although arm3 itself is time-reversible.
* ``panel-N`` — drilling N holes (1 to 1100) on an irregular, doubly curved panel, at least
  3 cm apart (:func:`panel_task` with seed 0): the large-cell example.
* ``ur5-panel`` (``ur5-panel-N``) — six-axis drilling: 40 (N) holes on a doubly curved panel
  lying in front of the built-in UR5, each drilled along the surface normal (into the surface),
  the spin about the drill free (:func:`oriented_panel_task` with seed 0; at least 3 cm apart
  up to about 170 holes, 9 mm above, up to 2000).
* ``ur5-cell`` (``ur5-cell-N``) — ``ur5-panel-N`` (16 holes by default) in a cell
  (:func:`cell_panel_task`): the panel as a part (the slab under the dome, its top face at the
  dome's lowest edge, so every hole lies on or above it), the table it rests on as a
  halfspace, and a 0.12 m drill: ``robot.tool_offset`` puts the TCP at the drill's tip and
  ``robot.tool_geometry`` gives its body as a cylinder. Every plan is checked for clearance.
* ``door`` — spot welding: 40 welds on a curved door-like panel (it bulges 0.18 m towards the arm
  at its middle), 28 along the outer flange and 12 around the window opening, 0.3 s dwell each.

The tasks are generated, not stored, so that they are exactly reproducible: :func:`example_task`
returns a fresh task document.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from planner.exceptions import TaskError

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "EXAMPLES",
    "cell_panel_task",
    "drilled_ur5",
    "example_task",
    "oriented_panel_task",
    "panel_task",
]

EXAMPLES: tuple[str, ...] = ("plate", "door", "ur5-panel", "ur5-cell")
"""Names of the built-in example tasks."""


def example_task(name: str) -> dict[str, Any]:
    """The task document of a built-in example (see the module docstring).

    Raises
    ------
    TaskError
        ``name`` is not one of :data:`EXAMPLES`.
    """
    if name == "plate":
        return _plate()
    if name == "door":
        return _door()
    if isinstance(name, str) and name.startswith("panel-") and name[6:].isdigit():
        return panel_task(int(name[6:]))
    if name == "ur5-panel":
        return oriented_panel_task(40)
    if isinstance(name, str) and name.startswith("ur5-panel-") and name[10:].isdigit():
        return oriented_panel_task(int(name[10:]))
    if name == "ur5-cell":
        return cell_panel_task(CELL_EXAMPLE_POINTS)
    if isinstance(name, str) and name.startswith("ur5-cell-") and name[9:].isdigit():
        return cell_panel_task(int(name[9:]))
    raise TaskError(
        f"unknown example {name!r}; available: {', '.join(EXAMPLES)}, panel-N (N holes), "
        "ur5-panel-N, ur5-cell-N",
        field="name",
        value=name,
    )


def _plate() -> dict[str, Any]:
    points = []
    for r, z in enumerate((0.25, 0.45, 0.65, 0.85)):
        for c, y in enumerate((-0.4, -0.2, 0.0, 0.2, 0.4)):
            points.append({"id": f"h{r + 1}{c + 1}", "position": [0.95, y, z]})
    return {
        "name": "plate",
        "robot": {"builtin": "arm3"},
        "points": points,
        "start": {"q": [0.0, 0.3, -1.2]},
        "return_to_start": False,
        "dwell_s": 0.0,
        "options": {"sequencer": {"seed": 0}},
    }


def _door_x(y: float) -> float:
    """Panel surface: x (m) as a function of y (m), bulging towards the arm at y = 0."""
    return round(0.98 - 0.18 * (y / 0.65) ** 2, 6)


def _rectangle(y0: float, y1: float, z0: float, z1: float, n: int) -> list[tuple[float, float]]:
    """``n`` points equally spaced along the perimeter of a rectangle in the (y, z) plane."""
    w, h = y1 - y0, z1 - z0
    per = 2 * (w + h)
    out = []
    for k in range(n):
        d = per * k / n
        if d < w:
            out.append((y0 + d, z0))
        elif d < w + h:
            out.append((y1, z0 + d - w))
        elif d < 2 * w + h:
            out.append((y1 - (d - w - h), z1))
        else:
            out.append((y0, z1 - (d - 2 * w - h)))
    return out


def _door() -> dict[str, Any]:
    points = []
    outer = _rectangle(-0.65, 0.65, 0.15, 1.10, 28)
    window = _rectangle(-0.45, 0.45, 0.62, 0.95, 12)
    for tag, ring in (("f", outer), ("w", window)):
        for k, (y, z) in enumerate(ring):
            y, z = round(y, 6), round(z, 6)
            assert math.isfinite(y) and math.isfinite(z)
            points.append({"id": f"{tag}{k + 1}", "position": [_door_x(y), y, z]})
    return {
        "name": "door",
        "robot": {"builtin": "arm3"},
        "points": points,
        "start": None,
        "return_to_start": True,
        "dwell_s": 0.3,
        "options": {"sequencer": {"seed": 0}},
    }


PANEL_MIN_SPACING_M = 0.03
"""Least distance between two holes of :func:`panel_task` up to 1100 holes, m."""

DENSE_PANEL_SPACING_M = 0.009
"""Least distance between two holes of :func:`panel_task` above 1100 holes, m (a rivet row)."""

_PANEL_Y = (-0.62, 0.62)
_PANEL_Z = (0.18, 1.06)


def _panel_x(y: float, z: float) -> float:
    """Curved panel surface: x (m) of the point (y, z), doubly curved towards the arm."""
    return 0.98 - 0.18 * (y / 0.65) ** 2 - 0.06 * ((z - 0.62) / 0.44) ** 2


def _grid(n_points: int, width: float, height: float) -> tuple[int, int, float, float]:
    """Cells of a patch (m) for ``n_points`` holes, about 1.3 cells per hole, as square as the
    patch allows: their counts along the two sides and their sizes, m."""
    want = max(n_points, math.ceil(1.3 * n_points))
    nu = max(1, round(width * math.sqrt(want / (width * height))))
    nv = max(1, math.ceil(want / nu))
    return nu, nv, width / nu, height / nv  # the cells fill the patch


def _jittered_cells(
    rng: np.random.Generator,
    origin: tuple[float, float],
    counts: tuple[int, int],
    sizes: tuple[float, float],
    n_points: int,
    min_spacing_m: float = 0.03,
) -> list[tuple[float, float]]:
    """``n_points`` (fewer if the grid is smaller) random cells of a grid, each a hole at its
    centre jittered so that neighbours stay ``min_spacing_m`` (m) apart, in cell order,
    rounded to the micrometre (m)."""
    (u0, v0), (nu, nv), (cu, cv) = origin, counts, sizes
    jitter = max(0.0, (min(cu, cv) - min_spacing_m) / 2.0)
    cells = [(a, b) for a in range(nu) for b in range(nv)]
    pick = rng.choice(len(cells), size=min(n_points, len(cells)), replace=False)
    out = []
    for c in sorted(int(i) for i in pick):
        a, b = cells[c]
        u = u0 + (a + 0.5) * cu + float(rng.uniform(-jitter, jitter))
        v = v0 + (b + 0.5) * cv + float(rng.uniform(-jitter, jitter))
        out.append((round(u, 6), round(v, 6)))
    return out


def panel_task(
    n_points: int, seed: int = 0, *, dwell_s: float = 0.0, min_spacing_m: float | None = None
) -> dict[str, Any]:
    """An irregular drilling panel for the reference arm: ``n_points`` holes on a doubly curved
    patch (1.24 m wide, 0.88 m high, bulging towards the arm), at least ``min_spacing_m`` apart,
    reproducible from ``seed``.

    The holes are a random subset of a jittered grid whose cells are as large as the count
    allows (about 1.3 cells per hole), so that small panels are irregular and large ones dense.
    A closed tour from the first hole. ``min_spacing_m`` (m) defaults to
    :data:`PANEL_MIN_SPACING_M` up to 1100 holes (about as many as fit at that spacing) and to
    :data:`DENSE_PANEL_SPACING_M` above (a rivet field: up to 10000 holes).

    Raises
    ------
    TaskError
        ``n_points`` is not an integer in [1, 10000], ``min_spacing_m`` is not in [0.005, 0.1] m,
        or the holes do not fit the patch at that spacing.
    """
    import numpy as np

    if isinstance(n_points, bool) or not isinstance(n_points, int) or not 1 <= n_points <= 10000:
        raise TaskError(
            f"n_points must be an integer in [1, 10000], got {n_points!r}",
            field="n_points",
            value=n_points,
        )
    if min_spacing_m is None:
        min_spacing_m = PANEL_MIN_SPACING_M if n_points <= 1100 else DENSE_PANEL_SPACING_M
    if not 0.005 <= min_spacing_m <= 0.1:
        raise TaskError(
            f"min_spacing_m must be in [0.005, 0.1] m, got {min_spacing_m!r}",
            field="min_spacing_m",
            value=min_spacing_m,
        )
    rng = np.random.default_rng(seed)
    (y0, y1), (z0, z1) = _PANEL_Y, _PANEL_Z
    width, height = y1 - y0, z1 - z0
    ny, nz, cy, cz = _grid(n_points, width, height)
    if min(cy, cz) < min_spacing_m + 1e-3:  # dense: cells at the spacing
        cy = cz = min_spacing_m + 1e-3
        ny, nz = int(width // cy), int(height // cz)
    cells = _jittered_cells(rng, (y0, z0), (ny, nz), (cy, cz), n_points, min_spacing_m)
    points = [
        {"id": f"p{k + 1}", "position": [round(_panel_x(y, z), 6), y, z]}
        for k, (y, z) in enumerate(cells)
    ]
    if len(points) < n_points:
        raise TaskError(
            f"only {len(points)} holes fit the panel at {min_spacing_m} m spacing",
            field="n_points",
            value=n_points,
        )
    order = rng.permutation(len(points))
    points = [points[i] for i in order]
    return {
        "name": f"panel-{n_points}-seed{seed}",
        "robot": {"builtin": "arm3"},
        "points": points,
        "start": None,
        "return_to_start": True,
        "dwell_s": dwell_s,
        "options": {"sequencer": {"seed": seed}},
    }


_OPANEL_X = (0.28, 0.62)
_OPANEL_Y = (-0.32, 0.32)


def _opanel_surface(x: float, y: float) -> tuple[float, tuple[float, float, float]]:
    """The oriented panel: height z (m) at (x, y) and the unit normal (out of the surface, up).

    A doubly curved dome 0.34 m x 0.64 m in front of the UR5, its crown at x = 0.45 m, 4 cm
    below the base: z = -0.04 - 0.35 (x - 0.45)^2 - 0.25 y^2.
    """
    z = -0.04 - 0.35 * (x - 0.45) ** 2 - 0.25 * y**2
    dzdx, dzdy = -0.7 * (x - 0.45), -0.5 * y
    norm = math.sqrt(dzdx**2 + dzdy**2 + 1.0)
    return z, (-dzdx / norm, -dzdy / norm, 1.0 / norm)


def oriented_panel_task(
    n_points: int, seed: int = 0, *, dwell_s: float = 0.0, min_spacing_m: float | None = None
) -> dict[str, Any]:
    """Six-axis drilling on the built-in UR5: ``n_points`` holes on a doubly curved panel in
    front of it, each with its drilling axis (into the surface, along the normal) and a free
    spin, at least ``min_spacing_m`` apart, reproducible from ``seed``. A closed tour from the
    first hole.

    The holes are a random subset of a jittered grid, as in :func:`panel_task`.
    ``min_spacing_m`` (m) defaults to :data:`PANEL_MIN_SPACING_M` while the holes fit the panel
    at that spacing (up to about 170) and to :data:`DENSE_PANEL_SPACING_M` above (up to 2000
    holes); where the grid's cells would be smaller than the spacing, the cells are the spacing
    plus 1 mm.

    Raises
    ------
    TaskError
        ``n_points`` is not an integer in [1, 2000], ``min_spacing_m`` is not in [0.005, 0.1] m,
        or the holes do not fit the panel at that spacing.
    """
    import numpy as np

    if isinstance(n_points, bool) or not isinstance(n_points, int) or not 1 <= n_points <= 2000:
        raise TaskError(
            f"n_points must be an integer in [1, 2000], got {n_points!r}",
            field="n_points",
            value=n_points,
        )
    (x0, x1), (y0, y1) = _OPANEL_X, _OPANEL_Y
    width, height = x1 - x0, y1 - y0
    nx, ny, cx, cy = _grid(n_points, width, height)
    if min_spacing_m is None:
        fits = min(cx, cy) >= PANEL_MIN_SPACING_M and nx * ny >= n_points
        min_spacing_m = PANEL_MIN_SPACING_M if fits else DENSE_PANEL_SPACING_M
    if (
        isinstance(min_spacing_m, bool)
        or not isinstance(min_spacing_m, (int, float))
        or not (0.005 <= min_spacing_m <= 0.1)
    ):
        raise TaskError(
            f"min_spacing_m must be in [0.005, 0.1] m, got {min_spacing_m!r}",
            field="min_spacing_m",
            value=min_spacing_m,
        )
    if min(cx, cy) < min_spacing_m:  # dense: cells at the spacing
        cx = cy = min_spacing_m + 1e-3
        nx, ny = int(width // cx), int(height // cy)
    if nx * ny < n_points:
        raise TaskError(
            f"{n_points} holes do not fit the panel at {min_spacing_m} m spacing (at most "
            f"{nx * ny})",
            field="n_points",
            value=n_points,
        )
    rng = np.random.default_rng(seed)
    cells = _jittered_cells(rng, (x0, y0), (nx, ny), (cx, cy), n_points, min_spacing_m)
    points = []
    for k, (x, y) in enumerate(cells):
        z, normal = _opanel_surface(x, y)
        points.append({
            "id": f"p{k + 1}",
            "position": [x, y, round(z, 6)],
            "axis": [round(-c, 9) for c in normal],
        })  # fmt: skip
    order = rng.permutation(len(points))
    points = [points[i] for i in order]
    return {
        "name": f"ur5-panel-{n_points}-seed{seed}",
        "robot": {"builtin": "ur5"},
        "points": points,
        "start": None,
        "return_to_start": True,
        "dwell_s": dwell_s,
        "options": {"sequencer": {"seed": seed}},
    }


CELL_EXAMPLE_POINTS = 16
"""Holes of the ``ur5-cell`` example."""

CELL_TOOL_LENGTH_M = 0.12
"""The ``ur5-cell`` drill: its length from the flange to the tip, m."""


def drilled_ur5(length_m: float = CELL_TOOL_LENGTH_M) -> dict[str, Any]:
    """The ``robot`` block of the built-in UR5 with a drill ``length_m`` long (m) along the
    flange's z-axis: ``tool_offset`` puts the TCP at its tip, ``tool_geometry`` is a cylinder of
    radius 2 cm from the flange to the tip."""
    return {
        "builtin": "ur5",
        "tool_offset": {"xyz": [0.0, 0.0, length_m], "rpy": [0.0, 0.0, 0.0]},
        "tool_geometry": [
            {
                "name": "drill",
                "type": "cylinder",
                "radius": 0.02,
                "length": length_m,
                "xyz": [0.0, 0.0, -length_m / 2],
            }
        ],
    }


def cell_panel_task(n_points: int, seed: int = 0, *, dwell_s: float = 0.0) -> dict[str, Any]:
    """:func:`oriented_panel_task` in a cell: the panel as a part, its table, a drill.

    The part is the slab under the dome of the panel: a box covering the holes' footprint
    (2 cm beyond it on every side), its top face at the lowest hole (the dome's edge), 3 cm
    thick, named ``panel``; every hole lies on it (``on``), on or above its top face. The table
    is the halfspace below the part's bottom face. The tool is a drill of
    :data:`CELL_TOOL_LENGTH_M` along the flange's z-axis: ``tool_offset`` puts the TCP at its
    tip, ``tool_geometry`` is a cylinder of radius 2 cm from the flange to the tip. The spin is
    sampled every 60° (``options.ik.spin_step_deg``) and the legs are not polished
    (``options.transfer.polish_evaluations`` 0) so that the example plans in about a minute.

    Raises
    ------
    TaskError
        As :func:`oriented_panel_task`.
    """
    doc = oriented_panel_task(n_points, seed, dwell_s=dwell_s)
    pts = doc["points"]
    xs = [p["position"][0] for p in pts]
    ys = [p["position"][1] for p in pts]
    top = min(p["position"][2] for p in pts)
    pad, thick = 0.02, 0.03
    x0, x1, y0, y1 = min(xs) - pad, max(xs) + pad, min(ys) - pad, max(ys) + pad
    panel = {
        "name": "panel",
        "type": "box",
        "size": [round(x1 - x0, 6), round(y1 - y0, 6), thick],
        "xyz": [round((x0 + x1) / 2, 6), round((y0 + y1) / 2, 6), round(top - thick / 2, 6)],
    }
    table = {"name": "table", "type": "halfspace", "normal": [0, 0, 1],
             "offset": round(top - thick, 6)}  # fmt: skip
    return {
        **doc,
        "name": f"ur5-cell-{n_points}-seed{seed}",
        "robot": drilled_ur5(),
        "cell": [panel, table],
        "points": [{**p, "on": "panel"} for p in pts],
        "options": {
            **doc["options"],
            "ik": {"spin_step_deg": 60.0},
            "transfer": {"polish_evaluations": 0},
        },
    }
