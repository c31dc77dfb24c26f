"""Built-in example tasks for the reference arm (``arm3``): ``plate`` and ``door``.

* ``plate`` — drilling: a vertical flat plate 0.95 m in front of the arm, 5 x 4 = 20 holes on a
  0.2 m x 0.2 m grid (y from -0.4 to 0.4 m, z from 0.25 to 0.85 m), starting from a home pose.
  Moving up and down the plate works against and with gravity, so T_ij is markedly asymmetric in
  effort, although arm3 itself is time-reversible.
* ``door`` — spot welding: 40 welds on a curved door-like panel (it bulges 0.18 m towards the arm
  at its middle), 28 along the outer flange and 12 around the window opening, 0.3 s dwell each.

The tasks are generated, not stored, so that they are exactly reproducible: :func:`example_task`
returns a fresh task document.
"""

from __future__ import annotations

import math
from typing import Any

from planner.exceptions import TaskError

__all__ = ["EXAMPLES", "example_task"]

EXAMPLES: tuple[str, ...] = ("plate", "door")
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
    raise TaskError(
        f"unknown example {name!r}; available: {', '.join(EXAMPLES)}", field="name", value=name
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
