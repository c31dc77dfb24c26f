"""Whole-task benchmark on the built-in examples (``plate``, ``door``).

Run as a script::

    python tests/benchmarks/bench_plan.py [--examples plate,door] [--workers N] [--ref-time 60]

For each example it plans the task with the default options and prints:

* the T_ij fill: pairs computed, wall time in total and per pair, and the median single-pair
  compute time inside the workers;
* sequencing: method, time of the plan's call (first call in the process, includes loading the
  compiled kernels) and of a second, warm call on the same matrix, and the gap to a reference on
  the same matrix: OR-Tools CP-SAT on the circuit model (which proves the optimum at these sizes
  when it reports ``optimal``), else its best bound;
* the savings of the minimum-time plan over the conventional plan (shortest tool path, straight
  joint lines) and over that order with optimized transfers;
* whether every leg verified.

Needs the ``bench`` extra (ortools).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner import example_task, make_executor, plan
from planner.sequencing.sequencer import solve_sequence

try:
    from tests.benchmarks.bench_sequencer import cpsat_reference
except ImportError:  # run as a script: this directory is on sys.path
    from bench_sequencer import cpsat_reference  # type: ignore[no-redef]


def bench_example(name: str, workers: int | None, ref_time_s: float) -> dict[str, Any]:
    """Plan one example and measure it; returns the figures."""
    ex = make_executor(workers)
    t0 = time.perf_counter()
    try:
        res = plan(example_task(name), executor=ex)
    finally:
        ex.shutdown()
    wall = time.perf_counter() - t0
    doc = res.as_dict()
    m = res.matrix
    # The T_ij the plan sequenced on, from its document (exact pairs; inf elsewhere).
    n = len(res.nodes)
    cost = np.full((n, n), np.inf)
    np.fill_diagonal(cost, 0.0)
    if res.matrix_s is not None:
        cost = np.array([[np.inf if v is None else v for v in row] for row in res.matrix_s])
    for i, j, t, _ in res.matrix_pairs_s or ():
        cost[i, j] = np.inf if t is None else t
    start = res.nodes.index(res.start.id)
    closed = res.return_to_start
    params = res.options.sequencer
    t1 = time.perf_counter()
    warm = solve_sequence(cost, start=start, closed=closed, params=params)
    warm_s = time.perf_counter() - t1
    _, ref_cost, bound, proven, ref_wall = cpsat_reference(
        cost, start=start, closed=closed, time_limit_s=ref_time_s
    )
    ours = sum(leg.duration_s for leg in res.legs)
    per_pair = [leg.evaluations for leg in res.legs]
    b = doc["baselines"]
    return {
        "example": name,
        "points": len(doc["points"]),
        "nodes": len(doc["nodes"]),
        "closed": closed,
        "pairs": m.pairs_total,
        "mode": m.mode,
        "fill_s": doc["timings_s"]["matrix"],
        "fill_per_pair_s": doc["timings_s"]["matrix"] / max(1, m.pairs_computed),
        "leg_evaluations_median": statistics.median(per_pair) if per_pair else 0,
        "sequencing_s": doc["timings_s"]["sequencing"],
        "sequencing_warm_s": warm_s,
        "method": doc["sequencer"]["method"],
        "moves_s": ours,
        "ref_s": ref_cost,
        "ref_bound_s": bound,
        "ref_optimal": proven,
        "ref_wall_s": ref_wall,
        "gap_pct": 100.0 * (ours - ref_cost) / ref_cost,
        "gap_to_bound_pct": 100.0 * (ours - bound) / bound,
        "warm_equal": tuple(res.nodes[i] for i in warm.order) == res.order,
        "cycle_s": doc["cycle_time_s"],
        "conventional_s": b["conventional"]["cycle_time_s"],
        "conventional_optimized_s": b["conventional_optimized"]["cycle_time_s"],
        "saving_vs_conventional_pct": b["saving_vs_conventional_pct"],
        "saving_vs_conventional_optimized_pct": b["saving_vs_conventional_optimized_pct"],
        "verified": doc["verified"],
        "total_s": wall,
        "timings_s": doc["timings_s"],
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", default="plate,door")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--ref-time", type=float, default=60.0, help="CP-SAT time limit [s]")
    ap.add_argument("--out", default="/tmp/bench/plan_results.json")
    args = ap.parse_args(argv)
    rows = [bench_example(n, args.workers, args.ref_time) for n in args.examples.split(",")]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=2))
    print(
        f"{'example':8} {'pts':>4} {'pairs':>5} {'fill s':>7} {'s/pair':>7} {'leg eval':>8} "
        f"{'seq s':>6} {'warm s':>6} {'moves s':>8} {'ref s':>8} {'gap %':>6} {'opt':>4} "
        f"{'cycle s':>8} {'conv s':>7} {'conv+o s':>8} {'sav %':>6} {'sav+o %':>7} {'ok':>3}"
    )
    for r in rows:
        print(
            f"{r['example']:8} {r['points']:4d} {r['pairs']:5d} {r['fill_s']:7.1f} "
            f"{r['fill_per_pair_s']:7.3f} {r['leg_evaluations_median']:8.0f} "
            f"{r['sequencing_s']:6.2f} {r['sequencing_warm_s']:6.2f} {r['moves_s']:8.4f} "
            f"{r['ref_s']:8.4f} {r['gap_pct']:6.2f} {'yes' if r['ref_optimal'] else 'no':>4} "
            f"{r['cycle_s']:8.3f} {r['conventional_s']:7.3f} {r['conventional_optimized_s']:8.3f} "
            f"{r['saving_vs_conventional_pct']:6.2f} "
            f"{r['saving_vs_conventional_optimized_pct']:7.2f} "
            f"{'yes' if r['verified'] else 'NO':>3}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
