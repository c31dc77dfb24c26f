"""How honest a plan's progress is: the reported time left against the time that was left.

Run as a script (on demand; not part of the test suite)::

    python -m tests.benchmarks.bench_progress [--tasks panel-400 ur5-panel-40] [--workers N]
        [--save DIR]                  # also keep every plan's progress events (JSON)
    python -m tests.benchmarks.bench_progress --replay DIR/panel-400.json ...

Each task (``panel-N``: :func:`planner.examples.panel_task`, the 3-joint arm, lazy above the
full matrix's size; ``ur5-panel-N``: :func:`planner.examples.oriented_panel_task`, the UR5 with
drilling axes and free spins; or a built-in example's name) is planned once with its default
options. Every call the plan makes on its :class:`planner.progress.ProgressModel` (stage, round,
pairs) is kept with its time, and every :class:`planner.PlanProgress` reported. Printed per task:
the plan's wall time, its lazy rounds, whether the fraction ever went back, and at the first
report with fraction >= 10, 20, 50 and 80 %: the wall time then, the stage, the predicted time
left (``eta_s``), the true time left and their ratio; then the range of that ratio over every
report after 20 % of the fraction and after 20 % of the wall time (the target: within a factor
of 2). Reports in the last second or the last 5 % of the wall time, whichever is longer, are
left out of the ranges (a few seconds either way at the end are not a factor).

``--replay`` runs the kept events through the current :class:`~planner.progress.ProgressModel`
on their recorded clock (no planning), so that a change of the model's weights can be measured
against the same plans.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import planner
from planner.examples import oriented_panel_task, panel_task
from planner.progress import PlanProgress, ProgressModel, StageCosts

MARKS = (0.1, 0.2, 0.5, 0.8)
#: The end of a plan left out of the ratio ranges: its last second or 5 % of its wall time,
#: whichever is longer (a few seconds either way at the end are not a factor).
END_SHARE = 0.05
#: The module (``planner.plan`` the attribute is the function).
plan_module = importlib.import_module("planner.plan")

Event = tuple[float, str, list[Any]]  # (monotonic time, method, arguments)


def _task(name: str) -> dict[str, Any]:
    if name.startswith("panel-"):
        return panel_task(int(name.split("-")[1]))
    if name.startswith("ur5-panel-"):
        return oriented_panel_task(int(name.split("-")[2]))
    return planner.example_task(name)


class _Recorded(ProgressModel):
    """The plan's progress model, keeping every call it gets (benchmark only)."""

    sessions: list[_Recorded] = []  # noqa: RUF012 - the plan builds it; the bench reads it

    def __post_init__(self) -> None:
        super().__post_init__()
        self.events: list[Event] = []
        self.t_start = self._t0
        _Recorded.sessions.append(self)

    def stage(self, name: str) -> None:
        self.events.append((self.clock(), "stage", [name]))
        super().stage(name)

    def round(self, number: int) -> None:
        self.events.append((self.clock(), "round", [number]))
        super().round(number)

    def pairs(self, done: int, total: int) -> None:
        self.events.append((self.clock(), "pairs", [done, total]))
        super().pairs(done, total)

    def finish(self) -> PlanProgress:
        self.events.append((self.clock(), "finish", []))
        return super().finish()


def record(name: str, workers: int | None) -> dict[str, Any]:
    """Plan ``name`` once; its model's sizes and calls, relative to the plan's start."""
    _Recorded.sessions.clear()
    setattr(plan_module, "ProgressModel", _Recorded)  # noqa: B010 - patched for the bench
    try:
        with planner.make_executor(workers) as executor:
            t0 = time.monotonic()
            result = planner.plan(planner.Task.from_dict(_task(name)), executor=executor)
            wall = time.monotonic() - t0
    finally:
        setattr(plan_module, "ProgressModel", ProgressModel)  # noqa: B010
    (model,) = _Recorded.sessions
    return {
        "task": name,
        "wall_s": wall,
        "sizes": asdict(model.sizes),
        "events": [(t - model.t_start, m, a) for t, m, a in model.events],
        "rounds": result.matrix.rounds,
        "exact_pairs": result.matrix.pairs_computed,
        "timings_s": dict(result.timings_s),
    }


def replay(log: dict[str, Any]) -> list[tuple[float, PlanProgress]]:
    """The reports of the current model fed the recorded calls on the recorded clock."""
    now = [0.0]
    rows: list[tuple[float, PlanProgress]] = []
    # The plan never sets the prior pair_s: the current model's default is the one to replay.
    sizes = {k: v for k, v in log["sizes"].items() if k != "pair_s"}
    model = ProgressModel(
        StageCosts(**sizes),
        lambda p: rows.append((now[0], p)),
        clock=lambda: now[0],
        started_at=0.0,
    )
    for t, method, args in log["events"]:
        now[0] = t
        getattr(model, method)(*args)
    return rows


def _ratios(rows: list[tuple[float, PlanProgress]], total: float, after: str) -> str:
    out = [
        p.eta_s / (total - t)
        for t, p in rows
        if p.eta_s is not None
        and total - t > max(1.0, END_SHARE * total)
        and (p.fraction >= 0.2 if after == "fraction" else t >= 0.2 * total)
    ]
    return f"{min(out):.2f} to {max(out):.2f}" if out else "-"


def report(log: dict[str, Any]) -> None:
    rows = replay(log)
    total = rows[-1][0]
    fractions = [p.fraction for _, p in rows]
    mono = all(b >= a for a, b in itertools.pairwise(fractions))
    s = log["sizes"]
    print(
        f"{log['task']}: {total:.1f} s, {s['n_points']} points, {s['n_nodes']} nodes, "
        f"{'lazy' if s['lazy'] else 'full'}, {log['rounds']} rounds, {log['exact_pairs']} "
        f"exact pairs, {s['workers']} workers, {len(rows)} reports, fraction never decreasing: "
        f"{mono}"
    )
    timings = ", ".join(f"{k} {v:.1f}" for k, v in log["timings_s"].items())
    print(f"  stage times (s): {timings}")
    print("  fraction    at (s)  stage        predicted left   true left   ratio")
    for mark in MARKS:
        t, p = next((t, p) for t, p in rows if p.fraction >= mark)
        left = total - t
        eta = "-" if p.eta_s is None else f"{p.eta_s:.1f} s"
        ratio = "-" if p.eta_s is None or left <= 0 else f"{p.eta_s / left:.2f}"
        print(
            f"  {mark:>8.0%} {t:>8.1f}  {p.stage:<12} {eta:>15} {left:>9.1f} s {ratio:>7}"
            f"   (fraction {p.fraction:.3f}, wall share {t / total:.2f})"
        )
    print(
        f"  predicted / true left: after 20 % of the fraction {_ratios(rows, total, 'fraction')}"
        f"; after 20 % of the wall time {_ratios(rows, total, 'wall')}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["panel-400", "ur5-panel-40"])
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--save", type=Path, help="folder for the events of every plan (JSON)")
    parser.add_argument("--replay", nargs="+", type=Path, help="saved events: no planning")
    args = parser.parse_args()
    if args.replay:
        for path in args.replay:
            report(json.loads(path.read_text()))
        return
    for name in args.tasks:
        log = record(name, args.workers)
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            (args.save / f"{name}.json").write_text(json.dumps(log))
        report(log)


if __name__ == "__main__":
    main()
