"""Six-axis drilling with tool axes: the GTSP plan against its fixed-spin baseline and RoboTSP.

On the built-in UR5's curved panel (:func:`planner.examples.oriented_panel_task`, holes drilled
along the surface normal, spin free, sampled every ``--spin-step`` degrees), for each seed:

* ``gtsp``: the planner's plan (configurations chosen with the order, lazy exact transfers);
* ``fixed``: its ``fixed_spin`` baseline (one configuration per point: the consistent branch at
  spin 0, sequenced the same way, optimized transfers);
* ``robotsp``: the anchor's own method (Suárez-Ruiz et al., ICRA 2018) under the same limits:
  the order of a task-space TSP on the hole positions, one configuration per hole by dynamic
  programming over the IK layers (every branch and spin sample) with the max-joint-difference
  metric ``max_j |dq_j| / v_max_j``, straight joint-line legs timed by TOPP-RA (toppra).

Prints one row per seed and the medians; run on demand::

    python -m tests.benchmarks.bench_orientation --points 40 --seeds 0 1 2 --workers 2
"""

from __future__ import annotations

import argparse
import statistics
import time

import planner
from planner.examples import oriented_panel_task
from planner.task import Task
from tests.benchmarks.bench_scale6 import robotsp_plan as scale6_robotsp


def robotsp_plan(task: Task) -> tuple[float, float]:
    """The RoboTSP-style cycle time (s) of a task, and the wall time it took (s): the plan of
    :func:`tests.benchmarks.bench_scale6.robotsp_plan` (inf when a leg cannot be timed)."""
    out = scale6_robotsp(task)
    return float(out["cycle_s"]), float(out["wall_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spin-step", type=float, default=30.0)
    args = ap.parse_args()
    rows = []
    print(
        f"{'seed':>4} {'gtsp s':>8} {'fixed s':>8} {'robotsp s':>9} {'vs fixed':>9} "
        f"{'vs robotsp':>10} {'exact':>6} {'cands':>6} {'wall s':>7} {'seq s':>6}"
    )
    for seed in args.seeds:
        doc = oriented_panel_task(args.points, seed)
        doc["options"].setdefault("ik", {})["spin_step_deg"] = args.spin_step
        task = Task.from_dict(doc)
        t0 = time.perf_counter()
        with planner.make_executor(args.workers) as ex:
            r = planner.plan(task, executor=ex)
        wall = time.perf_counter() - t0
        fixed = r.baselines.fixed_spin
        assert fixed is not None and fixed.cycle_time_s is not None
        robotsp, _ = robotsp_plan(task)
        cands = sum(p.n_candidates or 1 for p in r.ik)
        vs_fixed = 100 * (fixed.cycle_time_s - r.cycle_time_s) / fixed.cycle_time_s
        vs_robotsp = 100 * (robotsp - r.cycle_time_s) / robotsp
        rows.append((r.cycle_time_s, fixed.cycle_time_s, robotsp, vs_fixed, vs_robotsp, wall))
        print(
            f"{seed:>4} {r.cycle_time_s:8.4f} {fixed.cycle_time_s:8.4f} {robotsp:9.4f} "
            f"{vs_fixed:8.2f}% {vs_robotsp:9.2f}% {r.matrix.pairs_total:>6} {cands:>6} "
            f"{wall:7.1f} {r.timings_s.get('sequencing', 0.0):6.1f}",
            flush=True,
        )
    med = [statistics.median(c) for c in zip(*rows, strict=True)]
    print(
        f"median: gtsp {med[0]:.4f} s, fixed {med[1]:.4f} s, robotsp {med[2]:.4f} s; "
        f"saving vs fixed {med[3]:.2f} %, vs robotsp {med[4]:.2f} %; wall {med[5]:.1f} s"
    )


if __name__ == "__main__":
    main()
