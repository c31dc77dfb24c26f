"""Collision-free transfers on the ``ur5-cell`` example (issue 22, section 3), on demand.

    PYTHONPATH=$PWD python tests/benchmarks/bench_cell.py [--points 16] [--pairs 12] [--skip-plan]

Prints two tables:

1. **Pairs**: CPU per exact pair with and without the cell (``optimize_transfer`` with and
   without its :class:`~planner.cell.pairs.PairCollision`) on seeded pairs of the example's
   nodes, and how many the cell makes fail (reason ``collision``).
2. **Plan**: the example planned (``planner.plan``, serial) with transfers ignoring the cell
   (before) and with the cell-aware ones (after): legs in collision (verified independently at
   1 ms), cycle, wall and CPU time, exact pairs, the matrix's failures.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from planner import plan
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
    mc = col.matrix_collision(
        nodes.q, [_point_of(task, nodes, v) for v in range(nodes.n)], nodes.axes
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--skip-plan", action="store_true")
    args = ap.parse_args()
    _pairs(args.points, args.pairs)
    if not args.skip_plan:
        _plan(args.points, False)
        _plan(args.points, True)


if __name__ == "__main__":
    main()
