"""Collision-free transfers on the ``ur5-cell`` example (issue 22, section 3), on demand.

    PYTHONPATH=$PWD python tests/benchmarks/bench_cell.py [--points 16] [--pairs 12] [--skip-plan]

Prints two tables:

1. **Pairs**: CPU per exact pair with and without the cell (``optimize_transfer`` with and
   without its :class:`~planner.cell.pairs.PairCollision`) on seeded pairs of the example's
   nodes, and how many the cell makes fail (reason ``collision``).
2. **Plan**: the example planned (``planner.plan``, serial) with transfers ignoring the cell
   (before) and with the cell-aware ones (after): legs in collision (verified independently at
   1 ms), cycle, wall and CPU time, exact pairs, the matrix's failures.

``--olp`` prints instead the figures of issue 22's "Done when" (section 3):

3. **Saving**: ``ur5-cell`` on ``--seeds`` seeds (the holes' jitter and the GA's seed), each
   planned once serially with the default process moves: our cycle joined (the default) and
   with stops (the same order rest to rest, ``process.cycle_with_stops_s``), the
   collision-free conventional baseline (OLP-style: tool-path order, straight moves at the
   standoffs, joint lines between standoffs raised until clear, :mod:`planner.baselines`), its
   straight moves and raised legs, the saving (target >= 10 %, never slower), and wall and CPU
   by stage (CPU of this process: the plan runs serially).
4. **Scale**: ``ur5-cell-40`` (target <= 3 min on 2 cores) and with ``--big`` a 245-hole flat
   panel with a fixture box beside it, the spin every 120 deg (target <= 5 min).

The machine is shared: quote wall and CPU together.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from planner import PlanCallbacks, PlanResult, plan
from planner.check import collision_prelude, prelude
from planner.examples import cell_panel_task
from planner.nodes import resolve_nodes
from planner.task import Task
from planner.timing.transfer import optimize_transfer


def _pairs(n_points: int, n_pairs: int) -> None:
    from planner.plan import _point_of  # the plan's own node -> point map

    task, robot, start_q, given = prelude(Task.from_dict(cell_panel_task(n_points)), None)
    col = collision_prelude(task, robot, start_q)
    assert col is not None
    nodes = resolve_nodes(task, robot, start_q, given, col)
    proc = nodes.process
    mc = col.matrix_collision(
        nodes.q,
        [_point_of(task, nodes, v) for v in range(nodes.n)],
        nodes.axes,
        None if proc is None else [proc.has_line(v) for v in range(nodes.n)],
    )
    params = task.options.transfer
    optimize_transfer(robot, nodes.q[0], nodes.q[1], params)  # compile
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(n_pairs):
        a, b = (int(x) for x in rng.choice(nodes.n, 2, replace=False))
        t0 = time.process_time()
        r0 = optimize_transfer(robot, nodes.q[a], nodes.q[b], params)
        c0 = time.process_time() - t0
        t0 = time.process_time()
        r1 = optimize_transfer(robot, nodes.q[a], nodes.q[b], params, collision=mc.pair(a, b))
        c1 = time.process_time() - t0
        rows.append((a, b, r0.duration_s, c0, r1.duration_s, c1, r1.message[:70]))
    print(f"{'pair':>10} {'T free s':>9} {'CPU s':>6} {'T cell s':>9} {'CPU s':>6}  note")
    for a, b, t0_, c0, t1, c1, msg in rows:
        print(f"{a:>4}->{b:<5} {t0_:9.4f} {c0:6.2f} {t1:9.4f} {c1:6.2f}  {msg}")
    c_free = sum(r[3] for r in rows) / len(rows)
    c_cell = sum(r[5] for r in rows) / len(rows)
    fails = sum(1 for r in rows if not np.isfinite(r[4]))
    print(f"mean CPU per pair: free {c_free:.3f} s, cell {c_cell:.3f} s ({c_cell / c_free:.2f}x); "
          f"{fails} of {len(rows)} pairs FAILED (collision)")  # fmt: skip


def _plan(n_points: int, cell_transfers: bool) -> None:
    """Plan the example; without ``cell_transfers`` the transfers ignore the cell (as before
    issue 22's phase 3a: the constraint is switched off, the legs are still verified)."""
    from unittest import mock

    from planner.collision import TaskCollision

    off = mock.patch.object(TaskCollision, "matrix_collision", lambda *a, **k: None)
    with off if not cell_transfers else contextlib.nullcontext():
        t0, c0 = time.perf_counter(), time.process_time()
        res = plan(cell_panel_task(n_points))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    c = res.collision
    assert c is not None
    hits = len(c.legs_in_collision)
    m = res.matrix
    what = "cell-aware transfers" if cell_transfers else "transfers ignoring the cell"
    print(f"ur5-cell-{n_points}, {what}: cycle {res.cycle_time_s:.4f} s, verified "
          f"{res.verified}, legs in collision {hits} of {len(res.legs)}, wall {wall:.1f} s, "
          f"CPU {cpu:.1f} s, exact pairs {m.pairs_computed} in {m.rounds} rounds, "
          f"{len(m.failures)} failed")  # fmt: skip
    for leg in c.legs_in_collision:
        print("  in collision:", leg)
    for f in m.failures[:6]:
        print(f"  failed: {f.from_id} -> {f.to_id}: {f.reason[:90]}")


class _StageClock(PlanCallbacks):
    """Wall and CPU (this process) of every stage of a serial plan."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._cur: tuple[str, float, float] | None = None

    def on_stage(self, name: str) -> None:
        self._close()
        self._cur = (name, time.perf_counter(), time.process_time())

    def _close(self) -> None:
        if self._cur is not None:
            name, w, c = self._cur
            self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c
            self._cur = None

    def done(self) -> None:
        self._close()


def _timed_plan(doc: dict[str, object]) -> tuple[PlanResult, float, float, _StageClock]:
    from planner import baselines

    clock = _StageClock()
    olp_wall = [0.0]
    make = baselines.RaisedStandoffs._make_leg

    def timed(self: baselines.RaisedStandoffs, i: int, j: int, line_s: float):  # type: ignore[no-untyped-def]
        t0 = time.process_time()
        try:
            return make(self, i, j, line_s)
        finally:
            olp_wall[0] += time.process_time() - t0

    from unittest import mock

    with mock.patch.object(baselines.RaisedStandoffs, "_make_leg", timed):
        t0, c0 = time.perf_counter(), time.process_time()
        res = plan(doc, callbacks=clock)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    clock.done()
    clock.cpu["olp"] = olp_wall[0]
    return res, wall, cpu, clock


def _row(name: str, res: PlanResult, wall: float, cpu: float, clock: _StageClock) -> None:
    b, pr = res.baselines, res.process
    conv = b.conventional
    joined = res.cycle_time_s
    stops = pr.cycle_with_stops_s if pr is not None else res.cycle_time_s
    conv_s = conv.cycle_time_s
    pct = b.saving_vs_conventional_pct
    pct_stops = None if conv_s is None else 100.0 * (conv_s - stops) / conv_s
    print(f"{name}: joined {joined:.3f} s, stops {stops:.3f} s | conventional (OLP, clear "
          f"{conv.collision_free}) {conv_s if conv_s is None else round(conv_s, 3)} s, "
          f"straight {conv.straight_s and round(conv.straight_s, 3)} s, raised legs "
          f"{conv.raised_legs}, failed {len(conv.failed_legs or ())} | saving joined "
          f"{pct and round(pct, 1)} %, stops {pct_stops and round(pct_stops, 1)} % | "
          f"verified {res.verified}, legs in collision "
          f"{len(res.collision.legs_in_collision) if res.collision else 'n/a'} | "
          f"wall {wall:.1f} s, CPU {cpu:.1f} s")  # fmt: skip
    print("   stages wall/CPU s: " + ", ".join(
        f"{k} {clock.wall[k]:.1f}/{clock.cpu.get(k, 0.0):.1f}" for k in clock.wall
    ) + f"; OLP legs CPU {clock.cpu['olp']:.2f} s; exact pairs {res.matrix.pairs_computed} "
        f"in {res.matrix.rounds} rounds")  # fmt: skip
    if pr is not None:
        print(f"   ours: approach {pr.approach_total_s:.3f} s + retract {pr.retract_total_s:.3f} s"
              f" of {joined:.3f} s; conventional: straight {conv.straight_s} s, joint lines "
              f"{sum(leg.duration_s or 0.0 for leg in conv.legs):.3f} s")  # fmt: skip
    for f in (conv.failed_legs or ())[:5]:
        print(f"   baseline leg failed: {f.from_id} -> {f.to_id}: {f.reason[:100]}")


def flat_panel_task(n_rows: int = 7, n_cols: int = 35) -> dict[str, object]:
    """A flat panel of ``n_rows * n_cols`` holes (245 by default) in front of the UR5, drilled
    down, with a fixture box beside it (no table: the robot stands on the floor), the
    ``ur5-cell`` drill, the spin every 120 deg."""
    from planner.examples import drilled_ur5

    x0, x1, y0, y1, z = 0.35, 0.6, -0.45, 0.45, 0.15
    pts = [
        {
            "id": f"h{r}_{c}",
            "position": [round(x0 + (x1 - x0) * r / max(n_rows - 1, 1), 6),
                         round(y0 + (y1 - y0) * c / max(n_cols - 1, 1), 6), z],
            "axis": [0, 0, -1],
            "on": "panel",
        }
        for r in range(n_rows)
        for c in range(n_cols)
    ]  # fmt: skip
    return {
        "name": f"flat-panel-{len(pts)}",
        "robot": drilled_ur5(),
        "cell": [
            {
                "name": "panel",
                "type": "box",
                "size": [x1 - x0 + 0.04, y1 - y0 + 0.04, 0.02],
                "xyz": [(x0 + x1) / 2, 0.0, z - 0.01],
            },
            {
                "name": "fixture",
                "type": "box",
                "size": [0.08, 0.3, 0.12],
                "xyz": [x1 + 0.1, 0.0, z + 0.05],
            },
        ],
        "points": pts,
        "start": None,
        "return_to_start": True,
        "options": {"ik": {"spin_step_deg": 120.0}, "transfer": {"polish_evaluations": 0}},
    }


def _olp(seeds: int, big: bool, skip_40: bool) -> None:
    for seed in range(seeds):
        res, wall, cpu, clock = _timed_plan(cell_panel_task(16, seed))
        _row(f"ur5-cell-16 seed {seed}", res, wall, cpu, clock)
    if not skip_40:
        res, wall, cpu, clock = _timed_plan(cell_panel_task(40))
        _row("ur5-cell-40 seed 0", res, wall, cpu, clock)
    if big:
        res, wall, cpu, clock = _timed_plan(flat_panel_task())
        _row("flat-panel-245 + fixture", res, wall, cpu, clock)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--skip-plan", action="store_true")
    ap.add_argument("--olp", action="store_true", help="the saving and scale figures (3, 4)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--skip-40", action="store_true")
    ap.add_argument("--big", action="store_true", help="also the 245-hole flat panel")
    args = ap.parse_args()
    if args.olp:
        _olp(args.seeds, args.big, args.skip_40)
        return
    _pairs(args.points, args.pairs)
    if not args.skip_plan:
        _plan(args.points, False)
        _plan(args.points, True)


if __name__ == "__main__":
    main()
