"""How honest a plan's progress is: the reported time left against the time that was left.

Run as a script::

    python -m tests.benchmarks.bench_progress [--tasks plate panel-120 ur5-panel] [--workers N]

Each task is planned once with its default options; every :class:`planner.PlanProgress` the
plan reports is kept with the wall time it came at. Printed per task: the plan's wall time,
whether the fraction ever went back, the fraction and the ETA at 10 %, 20 %, 50 % and 80 % of
the wall time against the time actually left, and the range of ETA / actual time left over
every report after 20 % of the job (the target: within a factor of 2). Reports in the last
second are left out of the ratio (a few tenths of a second either way are not a factor).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import planner
from planner.examples import oriented_panel_task, panel_task


def _task(name: str) -> dict[str, Any]:
    if name.startswith("panel-"):
        return panel_task(int(name.split("-")[1]))
    if name.startswith("ur5-panel-"):
        return oriented_panel_task(int(name.split("-")[2]))
    return planner.example_task(name)


class _Log(planner.PlanCallbacks):
    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.rows: list[tuple[float, planner.PlanProgress]] = []

    def on_plan_progress(self, progress: planner.PlanProgress) -> None:
        self.rows.append((time.monotonic() - self.t0, progress))


def bench(name: str, workers: int | None) -> None:
    log = _Log()
    with planner.make_executor(workers) as executor:
        planner.plan(planner.Task.from_dict(_task(name)), callbacks=log, executor=executor)
    total = log.rows[-1][0]
    fractions = [p.fraction for _, p in log.rows]
    print(f"{name}: {total:.1f} s, {len(log.rows)} reports, "
          f"monotonic {fractions == sorted(fractions)}")  # fmt: skip
    for mark in (0.1, 0.2, 0.5, 0.8):
        t, p = next((t, p) for t, p in log.rows if t >= mark * total)
        eta = "-" if p.eta_s is None else f"{p.eta_s:.1f} s"
        print(f"  at {mark:4.0%}: fraction {p.fraction:.2f}, stage {p.stage:<10} "
              f"eta {eta:>8}, left {total - t:.1f} s")  # fmt: skip
    ratios = [
        p.eta_s / (total - t)
        for t, p in log.rows
        if t >= 0.2 * total and p.eta_s is not None and total - t > 1.0
    ]
    if ratios:
        print(f"  ETA / time left after 20 %: {min(ratios):.2f} to {max(ratios):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["plate", "panel-120", "ur5-panel"])
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    for name in args.tasks:
        bench(name, args.workers)


if __name__ == "__main__":
    main()
