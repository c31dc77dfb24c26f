"""Benchmark (not a timed test): the cost of clearance on the vendor UR5 with its meshes.

Run with ``python -m pytest -q -s -m benchmark tests/planner/cell/test_bench_clearance.py``. It
prints the µs per configuration of :meth:`CollisionWorld.clearance` (links as convex hulls, and
as exact meshes), with a drill, a box, the floor and a curved mesh part (a 2,000-triangle
cylindrical panel), and how many evaluations :meth:`CollisionWorld.check_path` needs to prove
joint lines clear, from their two ends only.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from planner import load_robot
from planner.cell.clearance import CollisionWorld
from planner.cell.robot_geometry import robot_geometry
from planner.cell.shapes import cell_from_dict, tool_geometry_from_dict
from tests.helpers import vendor_urdf

UR5 = "ur_description/urdf/ur5_robot.urdf"


def _panel_obj(path: Path, n_u: int = 40, n_v: int = 25) -> None:
    """A curved panel: a 90° cylindrical shell of radius 0.6 m, 0.5 m tall, 2 mm thick,
    as 2 * n_u * n_v * 2 triangles (outer and inner faces; open edges)."""
    lines = []
    for radius in (0.6, 0.602):
        for i in range(n_u + 1):
            a = -np.pi / 4 + (np.pi / 2) * i / n_u
            for j in range(n_v + 1):
                z = 0.5 * j / n_v
                lines.append(f"v {radius * np.cos(a):.6f} {radius * np.sin(a):.6f} {z:.6f}")
    per = (n_u + 1) * (n_v + 1)
    for layer in range(2):
        for i in range(n_u):
            for j in range(n_v):
                v0 = layer * per + i * (n_v + 1) + j + 1
                v1, v2, v3 = v0 + 1, v0 + n_v + 1, v0 + n_v + 2
                lines += [f"f {v0} {v2} {v3}", f"f {v0} {v3} {v1}"]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.benchmark
def test_bench_ur5_clearance(tmp_path: Path) -> None:
    """Prints µs per clearance call and the checks per 1 s joint line (figures, no bounds)."""
    _panel_obj(tmp_path / "panel.obj")
    robot = load_robot(vendor_urdf(UR5))
    share = vendor_urdf(UR5).parents[3]
    tool = tool_geometry_from_dict(
        [{"type": "cylinder", "radius": 0.025, "length": 0.15, "xyz": [0, 0, 0.075]}]
    )
    cell = cell_from_dict(
        [
            {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": -0.01},
            {"name": "jig", "type": "box", "size": [0.2, 0.2, 0.3], "xyz": [0.0, -0.55, 0.15]},
            {"name": "panel", "type": "mesh", "file": "panel.obj", "xyz": [0.1, 0.0, 0.1]},
        ],
        base_dir=tmp_path,
    )
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (300, 6))
    for mode in ("hull", "mesh"):
        geom = robot_geometry(robot, package_dirs=[share], tool_geometry=tool, link_meshes=mode)
        world = CollisionWorld(geom, cell, margin=0.005)
        world.clearance(q[:5])
        n = 300 if mode == "hull" else 30
        t = time.perf_counter()
        world.clearance(q[:n])
        us = (time.perf_counter() - t) / n * 1e6
        print(f"\n{mode}: {len(world.pairs)} pairs, {us:.0f} µs per configuration")
        if mode != "hull":
            continue
        # Joint lines between clear configurations (distance > 1 cm) at most 2 rad apart per
        # joint, about 1 s of UR5 motion: evaluations to decide them from their two ends.
        lo = np.array([-np.pi, -np.pi, -2.5, -np.pi, -np.pi, -np.pi])
        hi = np.array([np.pi, 0.0, 2.5, np.pi, np.pi, np.pi])  # shoulder up, elbow unfolded
        pool = rng.uniform(lo, hi, (3000, 6))
        clear_q = pool[world.clearance(pool).distance > 0.01]
        print(f"clear configurations: {len(clear_q)} of {len(pool)}")
        checks, verdicts, times = [], [], []
        for k in range(min(len(clear_q) - 1, 40)):
            a = clear_q[k]
            step = clear_q[k + 1 :] - a
            near = np.flatnonzero(np.abs(step).max(axis=1) < 2.0)  # a ~1 s move of the UR5
            if not len(near):
                continue
            b = clear_q[k + 1 + near[0]]
            t = time.perf_counter()
            res = world.check_path(np.vstack([a, b]), s=np.array([0.0, 1.0]))
            times.append(time.perf_counter() - t)
            checks.append(res.n_checks)
            verdicts.append(res.reason)
        clear = [c for c, v in zip(checks, verdicts, strict=True) if v == "clear"] or [0]
        print(
            f"joint lines: {len(checks)}, verdicts "
            f"{ {v: verdicts.count(v) for v in set(verdicts)} }; evaluations to prove clear: "
            f"median {np.median(clear):.0f}, max {max(clear)}; "
            f"median time {np.median(times) * 1e3:.1f} ms"
        )
