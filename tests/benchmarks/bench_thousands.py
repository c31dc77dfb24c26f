"""Thousands of holes: the whole plan of ``panel_task(n, seed)`` at 1000 and 5000 holes.

Run: ``python -m tests.benchmarks.bench_thousands --sizes 1000 5000 --seeds 1 [--no-lkh]``.

Each panel (planner.examples.panel_task: arm3, a closed tour; holes >= 3 cm apart up to 1100
holes, >= 9 mm above) is planned once with the default options on a cold pair store (what a
user waits for), 2 workers. One row per plan: holes, rounds, exact pairs, wall and CPU time
(this process and its workers), the stage times (``result.timings_s``), the peak resident
memory of the process tree (:class:`tests.benchmarks.bench_lazy.TreeMemory`), the result
document's size, failed pairs, whether both conventional baselines are present, and the gap
of the plan's order to LKH-3 on the final round's matrix.

The final matrix is taken benchmark-side, with no cost to the plan: the benchmark keeps the
plan's lazy matrix source (wrapping ``planner.plan._matrix_source``) and the order of its last
sequencing call (wrapping ``planner.plan._sequence``), and after the plan reads
``source.cost_matrix()`` (exact times where known, estimates elsewhere: the matrix of the
last round). LKH-3 is elkai's (``pip install elkai``; benchmark only), with RUNS = 1, through
``tests/benchmarks/bench_sequencer.py``'s ``lkh_reference``; above ``--lkh-full-max`` nodes its
subgradient ascent is shortened (``INITIAL_PERIOD``, ``--lkh-period``; the default n / 2 on
the 2n-node symmetric form of a 5000-node ATSP takes hours), which makes LKH-3 weaker: the
gap is then measured against a weaker reference, and the table names the period used.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import os
import threading
import time
from typing import Any

import numpy as np
import psutil

import planner
from planner.examples import panel_task
from planner.sequencing.sequencer import tour_cost
from tests.benchmarks.bench_lazy import TreeMemory
from tests.benchmarks.bench_sequencer import lkh_reference

STAGES = ("ik", "estimates", "matrix", "sequencing", "baselines", "legs")


class TreeCPU:
    """CPU time (user + system) of this process and all its children together, s: each
    child's last sample counts (the pool's workers are grandchildren, which ``RUSAGE_CHILDREN``
    may miss)."""

    def __init__(self, interval_s: float = 0.5) -> None:
        self.interval_s = interval_s
        self._seen: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._me = psutil.Process()
        self._own0 = time.process_time()
        self.cpu_s = 0.0

    def _sample(self) -> None:
        for p in self._me.children(recursive=True):
            with contextlib.suppress(psutil.Error):
                c = p.cpu_times()
                self._seen[p.pid] = c.user + c.system

    def _run(self) -> None:
        while not self._stop.is_set():
            self._sample()
            self._stop.wait(self.interval_s)

    def __enter__(self) -> TreeCPU:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.cpu_s = time.process_time() - self._own0 + sum(self._seen.values())


def run(n: int, seed: int, workers: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Plan one panel; its row and what the LKH-3 comparison needs (matrix, order, start)."""
    plan_mod: Any = importlib.import_module("planner.plan")
    kept: dict[str, Any] = {}
    inner_source, inner_sequence = plan_mod._matrix_source, plan_mod._sequence

    def source(*args: Any, **kw: Any) -> Any:
        kept["source"] = inner_source(*args, **kw)
        return kept["source"]

    def sequence(task: Any, nodes: Any, cost: Any, failures: Any, warm: Any) -> Any:
        res = inner_sequence(task, nodes, cost, failures, warm)
        kept["order"], kept["start"], kept["closed"] = res.order, nodes.start, task.return_to_start
        return res

    doc = panel_task(n, seed)
    plan_mod._matrix_source, plan_mod._sequence = source, sequence
    try:
        t0 = time.perf_counter()
        with TreeCPU() as cpu_meter, TreeMemory() as mem, planner.make_executor(workers) as ex:
            r = planner.plan(doc, executor=ex)
            cpu_meter._sample()  # the workers' last figures, before they exit
        wall = time.perf_counter() - t0
        cpu = cpu_meter.cpu_s
    finally:
        plan_mod._matrix_source, plan_mod._sequence = inner_source, inner_sequence
    d = r.as_dict()
    b = r.baselines
    m = r.matrix
    row: dict[str, Any] = {
        "holes": n,
        "seed": seed,
        "cycle_s": r.cycle_time_s,
        "rounds": m.rounds,
        "exact_pairs": m.pairs_total,
        "wall_s": wall,
        "cpu_s": cpu,
        **{f"{s}_s": r.timings_s.get(s, 0.0) for s in STAGES},
        "peak_gb": mem.peak_mb / 1024,
        "result_mb": len(json.dumps(d)) / 2**20,
        "failed": len(m.failures),
        "baselines": b.conventional.cycle_time_s is not None
        and b.conventional_optimized.cycle_time_s is not None,
        "method": r.sequencer.method,
        "verified": r.verified,
        "rounds_detail": [dict(x.as_dict()) for x in (m.rounds_detail or ())],
    }
    return row, kept


def gap_to_lkh(
    kept: dict[str, Any],
    row: dict[str, Any],
    full_max: int,
    period: int,
    extra: str = "",
) -> None:
    """Add the LKH-3 columns to ``row`` (the final round's matrix, read after the plan); above
    ``full_max`` nodes LKH-3 runs with ``INITIAL_PERIOD`` ``period`` (0: LKH's default) and the
    parameter lines ``extra`` (``;``-separated)."""
    cost = np.asarray(kept["source"].cost_matrix(), dtype=np.float64)
    start, closed = int(kept["start"]), bool(kept["closed"])
    n = cost.shape[0]
    ours = tour_cost(cost, kept["order"], closed=closed)
    per = None if n <= full_max or period <= 0 else period
    more = "" if n <= full_max else extra
    _, ref, wall = lkh_reference(cost, start=start, closed=closed, initial_period=per, extra=more)
    row["ours_final_s"] = ours
    row["lkh_s"] = ref
    row["lkh_wall_s"] = wall
    row["lkh_period"] = ("default" if per is None else str(per)) + (f"; {more}" if more else "")
    row["gap_pct"] = 100.0 * (ours - ref) / ref if math.isfinite(ref) and ref > 0 else math.nan


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as one markdown table."""
    head = (
        "| holes | seed | cycle | rounds | exact pairs | wall | CPU | ik | estimates | matrix | "
        "sequencing | baselines | legs | peak (tree) | result | failed | baselines | gap to "
        "LKH-3 |"
    )
    lines = [head, "|" + "---|" * 18]
    for r in rows:
        gap = r.get("gap_pct")
        gap_s = "–" if gap is None else f"{gap:+.3f} % (LKH-3 INITIAL_PERIOD {r['lkh_period']})"
        lines.append(
            f"| {r['holes']} | {r['seed']} | {r['cycle_s']:.4f} s | {r['rounds']} | "
            f"{r['exact_pairs']} | {r['wall_s']:.0f} s | {r['cpu_s']:.0f} s | "
            + " | ".join(f"{r[s + '_s']:.1f} s" for s in STAGES)
            + f" | {r['peak_gb']:.2f} GB | {r['result_mb']:.1f} MB | {r['failed']} | "
            f"{'both' if r['baselines'] else 'MISSING'} | {gap_s} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--no-lkh", action="store_true", help="skip the LKH-3 gap")
    ap.add_argument("--lkh-full-max", type=int, default=1500,
                    help="largest n for LKH-3's default ascent")  # fmt: skip
    ap.add_argument("--lkh-period", type=int, default=100,
                    help="LKH-3's INITIAL_PERIOD above --lkh-full-max")  # fmt: skip
    ap.add_argument("--lkh-extra", default="",
                    help="more LKH-3 parameters above --lkh-full-max, ';'-separated "
                         "(e.g. 'SUBGRADIENT = NO; MAX_TRIALS = 1000')")  # fmt: skip
    ap.add_argument("--dump", default=None,
                    help="save each final matrix and order to DUMP-<holes>-<seed>.npz")  # fmt: skip
    ap.add_argument("--lkh-from", default=None,
                    help="only the LKH-3 gap on a matrix saved by --dump (.npz)")  # fmt: skip
    ap.add_argument("--json", default=None, help="also write the rows here")
    args = ap.parse_args()
    if args.lkh_from:
        saved = np.load(args.lkh_from)
        source = type("Saved", (), {"cost_matrix": lambda _: saved["cost"]})()
        kept = {"start": int(saved["start"]), "closed": bool(saved["closed"]),
                "order": tuple(int(v) for v in saved["order"]), "source": source}  # fmt: skip
        row: dict[str, Any] = {}
        gap_to_lkh(kept, row, args.lkh_full_max, args.lkh_period, args.lkh_extra)
        print(json.dumps(row), flush=True)
        return
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            row, kept = run(n, seed, args.workers)
            print(json.dumps({k: v for k, v in row.items() if k != "rounds_detail"}), flush=True)
            if args.dump:  # the final matrix and order, to run LKH-3 on them again
                np.savez(f"{args.dump}-{n}-{seed}.npz", start=kept["start"],
                         cost=np.asarray(kept["source"].cost_matrix(), dtype=np.float64),
                         closed=kept["closed"], order=np.asarray(kept["order"]))  # fmt: skip
            if not args.no_lkh:
                gap_to_lkh(kept, row, args.lkh_full_max, args.lkh_period, args.lkh_extra)
                print(
                    f"  LKH-3: {row['lkh_s']:.6f} s in {row['lkh_wall_s']:.0f} s, ours "
                    f"{row['ours_final_s']:.6f} s, gap {row['gap_pct']:+.3f} %",
                    flush=True,
                )
            del kept
            rows.append(row)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump(rows, fh, indent=1, default=str)
    print(table(rows))


if __name__ == "__main__":
    main()
