"""Six-axis GTSP plans as they grow: candidates kept, exact pairs, wall by stage, peak memory.

On the built-in UR5's curved panel (:func:`planner.examples.oriented_panel_task`, holes drilled
along the surface normal, the spin free and sampled every ``--spin-step`` degrees, default the
task's own 30), one plan per hole count, each in a fresh process whose tree (the plan and its
executor's workers) is sampled for its summed resident memory. Prints one row per hole count:
candidates (nodes), exact pairs, the cycle and its saving against the fixed-spin baseline, wall
time in all and by stage, peak RSS of the process tree. Run on demand::

    python -m tests.benchmarks.bench_gtsp_scale --points 40 120 --workers 2

``--max-nodes`` raises :data:`planner.nodes.MAX_CANDIDATE_NODES` for the run (to measure a
size the cap refuses).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from typing import Any

from tests.benchmarks.bench_scale6 import tree_sample

STAGES = ("ik", "estimates", "matrix", "sequencing", "baselines", "polish", "legs")


def _one(points: int, seed: int, spin_step: float, workers: int, max_nodes: int | None) -> None:
    """Plan one task in this process and print its figures as one JSON line."""
    import planner
    import planner.nodes
    from planner.examples import oriented_panel_task
    from planner.task import Task

    if max_nodes is not None:
        planner.nodes.MAX_CANDIDATE_NODES = max_nodes
    doc = oriented_panel_task(points, seed)
    doc["options"].setdefault("ik", {})["spin_step_deg"] = spin_step
    task = Task.from_dict(doc)
    t0 = time.perf_counter()

    class Stages(planner.PlanCallbacks):  # the stages as they begin, on stderr
        def on_stage(self, name: str) -> None:
            print(f"  {points} holes: {name} at {time.perf_counter() - t0:.1f} s", file=sys.stderr)

    with planner.make_executor(workers) as ex:
        r = planner.plan(task, executor=ex, callbacks=Stages())
    wall = time.perf_counter() - t0
    fixed = r.baselines.fixed_spin
    fixed_s = None if fixed is None else fixed.cycle_time_s
    out: dict[str, Any] = {
        "points": points,
        "candidates": len(r.nodes),
        "exact_pairs": r.matrix.pairs_total,
        "rounds": r.matrix.rounds,
        "cycle_s": r.cycle_time_s,
        "fixed_s": fixed_s,
        "vs_fixed_pct": r.baselines.saving_vs_fixed_spin_pct,
        "wall_s": wall,
        "stages": {k: r.timings_s.get(k, 0.0) for k in STAGES},
        "verified": r.verified,
    }
    print("RESULT " + json.dumps(out), flush=True)


def run_case(
    points: int, seed: int, spin_step: float, workers: int, max_nodes: int | None
) -> dict[str, Any]:
    """One case in a child process; its figures and the peak RSS of its process tree."""
    import psutil

    cmd = [sys.executable, "-m", "tests.benchmarks.bench_gtsp_scale", "--one", str(points)]
    cmd += ["--seed", str(seed), "--spin-step", str(spin_step), "--workers", str(workers)]
    if max_nodes is not None:
        cmd += ["--max-nodes", str(max_nodes)]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    ps = psutil.Process(child.pid)
    peak = 0
    while child.poll() is None:
        peak = max(peak, tree_sample(ps, {}))
        time.sleep(0.2)
    assert child.stdout is not None
    lines = [ln for ln in child.stdout.read().splitlines() if ln.startswith("RESULT ")]
    if child.returncode != 0 or not lines:
        return {"points": points, "error": f"exit {child.returncode}", "peak_rss_mb": peak / 2**20}
    out: dict[str, Any] = json.loads(lines[-1][7:])
    out["peak_rss_mb"] = peak / 2**20
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[40, 120])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spin-step", type=float, default=30.0)
    ap.add_argument("--max-nodes", type=int, default=None)
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        _one(args.one, args.seed, args.spin_step, args.workers, args.max_nodes)
        return
    head = (f"{'holes':>5} {'cands':>6} {'exact':>6} {'rnd':>3} {'cycle s':>8} {'fixed s':>8} "
            f"{'vs fix':>7} {'wall s':>7} " + " ".join(f"{s[:6]:>6}" for s in STAGES)
            + f" {'RSS MB':>7}")  # fmt: skip
    print(head, flush=True)
    for n in args.points:
        r = run_case(n, args.seed, args.spin_step, args.workers, args.max_nodes)
        if "error" in r:
            print(f"{n:>5} {r['error']} (peak {r['peak_rss_mb']:.0f} MB)", flush=True)
            continue
        st = r["stages"]
        fixed = r["fixed_s"] if r["fixed_s"] is not None else float("nan")
        pct = r["vs_fixed_pct"] if r["vs_fixed_pct"] is not None else float("nan")
        print(
            f"{n:>5} {r['candidates']:>6} {r['exact_pairs']:>6} {r['rounds']:>3} "
            f"{r['cycle_s']:8.4f} {fixed:8.4f} {pct:6.2f}% {r['wall_s']:7.1f} "
            + " ".join(f"{st[s]:6.1f}" for s in STAGES)
            + f" {r['peak_rss_mb']:7.0f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
