"""Lazy against full T_ij on seeded irregular panels: cycle time, exact pairs, wall time.

Run: ``python -m tests.benchmarks.bench_lazy --sizes 40 100 245 --seeds 1 2 3 [--lazy-only]``.

For every panel (planner.examples.panel_task: holes >= 3 cm apart on a curved patch, arm3, a
closed tour) it plans once with ``options.matrix.mode = "lazy"`` on a cold pair store (timed:
this is what a user waits), then, unless ``--lazy-only``, with ``"full"``. The full plans' pairs
are kept in an SQLite pair store (``--store``, default ``/tmp/cycletime-bench-pairs.sqlite``)
keyed by content, so a later run recomputes none of them (their wall time is then reported from
the first run's pairs as CPU per pair). Prints one row per panel and the median gap.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import sqlite3
import statistics
import threading
import time
from collections.abc import Mapping, Sequence

import psutil

import planner
from planner.examples import panel_task
from planner.matrix.fill import PairOutcome


class SqlitePairs:
    """A PairStore in one SQLite file (benchmark only)."""

    def __init__(self, path: str) -> None:
        self.con = sqlite3.connect(path)
        self.con.execute("CREATE TABLE IF NOT EXISTS pairs (key TEXT PRIMARY KEY, doc TEXT)")

    def get_many(self, keys: Sequence[str]) -> Mapping[str, PairOutcome]:
        out: dict[str, PairOutcome] = {}
        for k in range(0, len(keys), 500):
            chunk = list(keys[k : k + 500])
            q = f"SELECT key, doc FROM pairs WHERE key IN ({','.join('?' * len(chunk))})"
            for key, doc in self.con.execute(q, chunk):
                out[key] = PairOutcome.from_dict(json.loads(doc))
        return out

    def put(self, key: str, outcome: PairOutcome) -> None:
        self.con.execute(
            "INSERT OR REPLACE INTO pairs VALUES (?, ?)", (key, json.dumps(outcome.as_dict()))
        )
        self.con.commit()


class TreeMemory:
    """Peak resident memory of this process and all its children together, MB (sampled)."""

    def __init__(self, interval_s: float = 0.2) -> None:
        self.interval_s = interval_s
        self.peak_mb = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            for p in [me, *me.children(recursive=True)]:
                with contextlib.suppress(psutil.Error):
                    total += p.memory_info().rss
            self.peak_mb = max(self.peak_mb, total / 2**20)
            self._stop.wait(self.interval_s)

    def __enter__(self) -> TreeMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def run(n: int, seed: int, mode: str, store: SqlitePairs | None, workers: int) -> dict[str, float]:
    """Plan one panel; the figures of the run."""
    doc = panel_task(n, seed)
    doc["options"]["matrix"] = {"mode": mode}
    t0 = time.perf_counter()
    with TreeMemory() as mem, planner.make_executor(workers) as ex:
        r = planner.plan(doc, executor=ex, store=store)
    wall = time.perf_counter() - t0
    m = r.matrix
    return {
        "cycle_s": r.cycle_time_s,
        "wall_s": wall,
        "exact": m.pairs_total,
        "computed": m.pairs_computed,
        "share_pct": 100.0 * m.exact_share,
        "rounds": m.rounds,
        "matrix_s": r.timings_s.get("matrix", 0.0),
        "sequencing_s": r.timings_s.get("sequencing", 0.0),
        "verified": float(r.verified),
        "tree_mb": mem.peak_mb,
        "cpu_per_pair_s": sum(o for o in _pair_cpu(r)) / max(1, m.pairs_computed),
    }


def _pair_cpu(r: planner.PlanResult) -> list[float]:
    """Not in the document: the fill's CPU is its matrix stage time times the workers."""
    return [r.timings_s.get("matrix", 0.0) * (os.cpu_count() or 1)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", default=[40, 100, 245])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--store", default="/tmp/cycletime-bench-pairs.sqlite")
    ap.add_argument("--lazy-only", action="store_true")
    args = ap.parse_args()
    store = SqlitePairs(args.store)
    gaps: list[float] = []
    print(
        f"{'n':>5} {'seed':>4} | {'lazy s':>8} {'wall':>6} {'exact':>6} {'share':>6} {'rnd':>3} "
        f"{'seq s':>6} {'MB':>6} {'cpu/p':>6} | {'full s':>8} {'wall':>7} {'exact':>6} | "
        f"{'gap %':>7}"
    )
    for n in args.sizes:
        for seed in args.seeds:
            lazy = run(n, seed, "lazy", None, args.workers)
            line = (
                f"{n:5d} {seed:4d} | {lazy['cycle_s']:8.4f} {lazy['wall_s']:6.1f} "
                f"{lazy['exact']:6.0f} {lazy['share_pct']:5.1f}% {lazy['rounds']:3.0f} "
                f"{lazy['sequencing_s']:6.1f} {lazy['tree_mb']:6.0f} "
                f"{lazy['cpu_per_pair_s']:6.3f} |"
            )
            if not args.lazy_only:
                full = run(n, seed, "full", store, args.workers)
                gap = 100.0 * (lazy["cycle_s"] - full["cycle_s"]) / full["cycle_s"]
                gaps.append(gap)
                line += (
                    f" {full['cycle_s']:8.4f} {full['wall_s']:7.1f} {full['exact']:6.0f} |"
                    f" {gap:+7.3f}"
                )
            print(line, flush=True)
    if gaps:
        print(f"median gap {statistics.median(gaps):+.3f} %, worst {max(gaps):+.3f} %")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak RSS: this process {peak:.0f} MB, largest child {kids:.0f} MB")


if __name__ == "__main__":
    main()
