"""Six-axis plans at panel size: UR5 and UR10, against fixed spin, RoboTSP and LKH-3 (issue 23).

Two robots, each drilling oriented holes (the axis along the surface normal, the spin free and
sampled every ``--spin-step`` degrees, default the task's own 30):

* ``ur5``: the built-in UR5's curved panel (:func:`planner.examples.oriented_panel_task`, 3 cm
  apart up to ~170 holes, 9 mm above), the TCP at ``tool0``, as in ``bench_gtsp_scale``;
* ``ur10``: the UR10 of example-robot-data (``ur10_robot.urdf``: its effort and velocity limits
  as the URDF gives them, 330/330/150/54/54/54 N·m and 2.16/2.16/3.15/3.2/3.2/3.2 rad/s) with a
  0.15 m drill (``robot.tool_offset`` along the flange's z), drilling the same panel scaled by
  :data:`UR10_SCALE` (the arms' reach, 1.30 m against 0.85 m; the holes keep their normals).

For each robot and hole count, one plan in a fresh process whose tree (the plan and its
executor's workers) is sampled for its summed resident memory; one JSON line per case (with
``--json PATH`` also appended to a file) and a table:

* candidates (nodes), exact pairs, rounds, wall and CPU time (the process and its workers), wall
  by stage (``result.timings_s``), peak RSS of the process tree, ``verified``;
* the cycle against the fixed-spin baseline (``result.baselines.fixed_spin``) and against a
  **RoboTSP-style plan** (Suárez-Ruiz et al., ICRA 2018), built here from its description under
  the same limits: a task-space TSP on the hole positions (the planner's ATSP solver on the
  Euclidean distances), one configuration per hole by the layered shortest path through every
  hole's IK candidates in that order (every branch and spin sample, cost ``max_j |dq_j| /
  v_max_j``: the joint distance in time), straight joint-line legs timed by TOPP-RA (the
  planner's line timing, ``planner.timing.timer.time_path``).

``--lkh N ...`` compares instead, on small instances (N holes x 12 spins on the chosen robot),
the plan's configuration-choosing sequencer (:func:`planner.sequencing.gtsp.solve_gtsp`)
against LKH-3 (``elkai``, benchmark-only) on the GTSP of the plan's final matrix (the one its
last sequencing round solved: exact where confirmed, estimates elsewhere), transformed by
Noon–Bean into an ATSP (:func:`noon_bean`). Run on demand::

    python -m tests.benchmarks.bench_scale6 --robots ur5 ur10 --points 40 245 --workers 2
    python -m tests.benchmarks.bench_scale6 --robots ur10 --lkh 8 10 12
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

import numpy as np

STAGES = ("ik", "estimates", "matrix", "sequencing", "baselines", "polish", "legs")

UR10_SCALE = 1.5
"""The UR10's panel: the UR5's scaled by this about the robot's base (its reach, 1.30 m, over
the UR5's 0.85 m, rounded down)."""

UR10_TOOL_M = 0.15
"""The UR10's drill: the TCP this far along the flange's (``tool0``'s) z-axis, m."""


def ur10_urdf() -> Path:
    """The UR10 URDF of example-robot-data (installed with the test extras)."""
    share = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
    return share / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur10_robot.urdf"


def scale_task(robot: str, n: int, seed: int, spin_step: float) -> dict[str, Any]:
    """The task document of one case (see the module docstring)."""
    from planner.examples import oriented_panel_task

    doc = oriented_panel_task(n, seed)
    doc["options"].setdefault("ik", {})["spin_step_deg"] = spin_step
    if robot == "ur5":
        return doc
    if robot != "ur10":
        raise ValueError(f"robot must be ur5 or ur10, got {robot!r}")
    s = UR10_SCALE
    doc["name"] = f"ur10-panel-{n}-seed{seed}"
    doc["robot"] = {
        "urdf_file": str(ur10_urdf()),
        "tool_offset": {"xyz": [0.0, 0.0, UR10_TOOL_M], "rpy": [0.0, 0.0, 0.0]},
    }
    doc["points"] = [
        {**p, "position": [round(s * c, 6) for c in p["position"]]} for p in doc["points"]
    ]
    return doc


class _VelocityBound:
    """The joint-distance metric ``max_j |dq_j| / v_max_j`` between candidates, read by blocks
    (never an (N, N) array): what :func:`select_configurations` reads for a fixed order."""

    def __init__(self, q: Any, v_lower: Any, v_upper: Any) -> None:
        self.q, self.v_lower, self.v_upper = q, v_lower, v_upper

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.q), len(self.q))

    def __getitem__(self, key: tuple[Any, ...]) -> Any:
        i, j = key
        d = self.q[j] - self.q[i]
        return np.max(np.where(d >= 0.0, d / self.v_upper, d / self.v_lower), axis=-1)


def robotsp_plan(task: Any) -> dict[str, Any]:
    """The RoboTSP-style plan of a task (see the module docstring): its cycle (s), legs that
    failed to time, and the wall time it took (s)."""
    from planner.candidates import point_candidates
    from planner.matrix.lazy import leg_pairs
    from planner.sequencing.gtsp import select_configurations
    from planner.sequencing.sequencer import solve_sequence
    from planner.task import robot_from_spec
    from planner.timing.path import HermitePath
    from planner.timing.timer import time_path

    t0 = time.perf_counter()
    robot = robot_from_spec(task.robot)
    cands = point_candidates(task, robot, None, {}, all_solutions=True, ik_policy="consistent")
    pos = np.array([p.position for p in task.points], dtype=float)
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    closed = task.return_to_start
    order = solve_sequence(dist, start=task.start_point, closed=closed).order
    q = np.vstack([c.q for c in cands])
    groups, base = [], 0
    for c in cands:
        groups.append(np.arange(base, base + c.n))
        base += c.n
    metric = _VelocityBound(q, robot.v_lower, robot.v_upper)
    nodes, _ = select_configurations(metric, groups, list(order), closed)  # type: ignore[arg-type]
    timing = task.options.transfer.timing
    total, failed = 0.0, 0
    for i, j in leg_pairs(list(range(len(nodes))), closed):
        res = time_path(robot, HermitePath(q[nodes[i]], q[nodes[j]], n_via=0), timing)
        if res.ok:
            total += res.duration_s
        else:
            failed += 1
    cycle = total + task.dwell_s * task.n_points if not failed else float("inf")
    return {"cycle_s": cycle, "failed_legs": failed, "wall_s": time.perf_counter() - t0}


def _one(robot: str, points: int, seed: int, spin_step: float, workers: int) -> None:
    """Plan one case in this process and print its figures as one JSON line."""
    import planner
    from planner.task import Task

    task = Task.from_dict(scale_task(robot, points, seed, spin_step))
    t0 = time.perf_counter()

    class Stages(planner.PlanCallbacks):  # the stages as they begin, on stderr
        def on_stage(self, name: str) -> None:
            print(
                f"  {robot} {points}: {name} at {time.perf_counter() - t0:.1f} s", file=sys.stderr
            )

    with planner.make_executor(workers) as ex:
        r = planner.plan(task, executor=ex, callbacks=Stages())
    wall = time.perf_counter() - t0
    fixed = r.baselines.fixed_spin
    fixed_s = None if fixed is None else fixed.cycle_time_s
    cpu0 = time.process_time()
    rtsp = robotsp_plan(task)
    rtsp_cpu = time.process_time() - cpu0  # one process: no workers
    out: dict[str, Any] = {
        "robot": robot,
        "points": points,
        "seed": seed,
        "spin_step_deg": spin_step,
        "candidates": len(r.nodes),
        "exact_pairs": r.matrix.pairs_total,
        "rounds": r.matrix.rounds,
        "cycle_s": r.cycle_time_s,
        "fixed_s": fixed_s,
        "vs_fixed_pct": r.baselines.saving_vs_fixed_spin_pct,
        "conventional_s": r.baselines.conventional.cycle_time_s,
        "robotsp_s": rtsp["cycle_s"],
        "robotsp_wall_s": rtsp["wall_s"],
        "robotsp_cpu_s": rtsp_cpu,
        "robotsp_failed_legs": rtsp["failed_legs"],
        "vs_robotsp_pct": 100.0 * (rtsp["cycle_s"] - r.cycle_time_s) / rtsp["cycle_s"],
        "wall_s": wall,
        "stages": {k: r.timings_s.get(k, 0.0) for k in STAGES},
        "verified": r.verified,
    }
    print("RESULT " + json.dumps(out), flush=True)


def tree_sample(proc: Any, cpu: dict[int, float]) -> int:
    """Summed resident memory of ``proc`` and its descendants (bytes); ``cpu`` gets each one's
    CPU time so far (s, by pid: the executor's workers are the forkserver's children, which the
    plan's process never reaps, so its own rusage misses them)."""
    import psutil

    total = 0
    try:
        procs = [proc, *proc.children(recursive=True)]
    except psutil.Error:
        return 0
    for p in procs:
        with contextlib.suppress(psutil.Error):
            total += p.memory_info().rss
            t = p.cpu_times()
            cpu[p.pid] = max(cpu.get(p.pid, 0.0), t.user + t.system)
    return total


def run_case(robot: str, points: int, seed: int, spin_step: float, workers: int) -> dict[str, Any]:
    """One case in a child process; its figures, the peak RSS of its process tree (MB) and the
    plan's CPU time (s: the tree's, sampled every 0.2 s, less the RoboTSP-style plan's)."""
    import psutil

    cmd = [sys.executable, "-m", "tests.benchmarks.bench_scale6", "--one", robot, str(points)]
    cmd += ["--seed", str(seed), "--spin-step", str(spin_step), "--workers", str(workers)]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    ps = psutil.Process(child.pid)
    peak = 0
    cpu: dict[int, float] = {}
    while child.poll() is None:
        peak = max(peak, tree_sample(ps, cpu))
        time.sleep(0.2)
    assert child.stdout is not None
    lines = [ln for ln in child.stdout.read().splitlines() if ln.startswith("RESULT ")]
    if child.returncode != 0 or not lines:
        err = f"exit {child.returncode}"
        return {"robot": robot, "points": points, "error": err, "peak_rss_mb": peak / 2**20}
    out: dict[str, Any] = json.loads(lines[-1][7:])
    out["peak_rss_mb"] = peak / 2**20
    out["cpu_s"] = sum(cpu.values()) - out["robotsp_cpu_s"]  # the plan's, not the RoboTSP plan's
    return out


# --- the LKH-3 gap on small instances ---------------------------------------------------------


def noon_bean(cost: Any, clusters: Any, big_m: float) -> Any:
    """The Noon–Bean transform of a GTSP (one node of every cluster, in least summed cost)
    into an ATSP over the same N nodes.

    Each cluster's nodes are put on a zero-cost cycle in index order; the arc ``u -> w`` between
    two clusters becomes ``pred(u) -> w`` with cost ``cost[u, w] + big_m``; every other arc is
    forbidden (``inf``). An optimal ATSP tour enters each cluster once, walks its cycle and
    leaves it: the node it enters by is the GTSP's choice, and the tour's cost is the GTSP
    tour's plus ``m * big_m`` (``big_m`` above any GTSP tour's cost).
    """
    cost = np.asarray(cost, dtype=float)
    cl = np.asarray(clusters, dtype=np.int64)
    n = len(cl)
    pred = np.empty(n, dtype=np.int64)
    succ = np.empty(n, dtype=np.int64)
    for c in np.unique(cl):
        g = np.flatnonzero(cl == c)
        pred[g] = np.roll(g, 1)
        succ[g] = np.roll(g, -1)
    out = np.full((n, n), np.inf)
    other = cl[:, None] != cl[None, :]
    rows = np.broadcast_to(pred[:, None], (n, n))
    cols = np.broadcast_to(np.arange(n)[None, :], (n, n))
    out[rows[other], cols[other]] = cost[other] + big_m  # pred is a permutation: no clashes
    intra = np.arange(n)
    out[intra, succ] = np.where(succ == intra, np.inf, 0.0)
    return out


def decode_noon_bean(tour: list[int], clusters: Any) -> list[int] | None:
    """The GTSP node order of a Noon–Bean ATSP tour (the node each cluster is entered by), or
    ``None`` when the tour does not visit each cluster's nodes in one run."""
    cl = np.asarray(clusters, dtype=np.int64)
    runs: list[int] = []
    seen: set[int] = set()
    k = next(t for t in range(len(tour)) if cl[tour[t]] != cl[tour[t - 1]])  # a cluster's entry
    rot = tour[k:] + tour[:k]
    for t, v in enumerate(rot):
        if t == 0 or cl[v] != cl[rot[t - 1]]:
            if int(cl[v]) in seen:
                return None
            seen.add(int(cl[v]))
            runs.append(int(v))
    return runs if len(seen) == len(np.unique(cl)) else None


def lkh_gtsp(cost: Any, clusters: Any, runs: int = 10) -> tuple[list[int] | None, float, float]:
    """LKH-3 (elkai) on the Noon–Bean ATSP of a closed GTSP: (node order, its cost on ``cost``,
    wall s). Times are scaled to integers with the largest finite leg at 20,000 (elkai works
    in ints and LKH-3 wants them well below 1e7: ``bench_sequencer.LKH_MAX_WEIGHT``)."""
    import elkai

    cost = np.asarray(cost, dtype=float)
    cl = np.asarray(clusters, dtype=np.int64)
    m = len(np.unique(cl))
    work = cost.copy()
    finite = np.isfinite(work) & (cl[:, None] != cl[None, :])
    top = float(work[finite].max())
    work[~np.isfinite(work)] = 3.0 * top
    scale = 20_000.0 / (3.0 * top)
    ints = np.rint(work * scale)
    big_m = float(m) * float(ints.max()) + 1.0
    atsp = noon_bean(ints, cl, big_m)
    atsp[~np.isfinite(atsp)] = 4.0 * big_m
    np.fill_diagonal(atsp, 0.0)
    t0 = time.perf_counter()
    tour = elkai.DistanceMatrix(atsp.astype(np.int64).tolist()).solve_tsp(runs=runs)
    wall = time.perf_counter() - t0
    order = decode_noon_bean([int(v) for v in tour[:-1]], cl)
    if order is None:
        return None, float("inf"), wall
    idx = np.asarray(order, dtype=np.int64)
    total = float(cost[idx, np.roll(idx, -1)].sum())
    return order, total, wall


def lkh_case(robot: str, points: int, seed: int, spin_step: float, workers: int) -> dict[str, Any]:
    """Plan a small task, capture the GTSP of its last sequencing round, solve it again with
    :func:`solve_gtsp` (the plan's own result on that matrix) and with LKH-3."""
    import importlib

    import planner
    from planner.sequencing.gtsp import solve_gtsp
    from planner.task import Task

    task = Task.from_dict(scale_task(robot, points, seed, spin_step))
    calls: list[dict[str, Any]] = []

    def capture(cost: Any, clusters: Any, **kw: Any) -> Any:
        seq = solve_gtsp(cost, clusters, **kw)
        calls.append({"cost": np.array(cost, dtype=float), "clusters": np.array(clusters),
                      "seq": seq, "kw": kw})  # fmt: skip
        return seq

    pipeline = importlib.import_module("planner.plan")  # the module (planner.plan: the function)
    pipeline.solve_gtsp = capture
    try:
        with planner.make_executor(workers) as ex:
            r = planner.plan(task, executor=ex)
    finally:
        pipeline.solve_gtsp = solve_gtsp
    last = calls[-1]
    cost, cl, seq = last["cost"], last["clusters"], last["seq"]
    assert last["kw"]["closed"], "the LKH comparison is written for closed tours"
    idx = np.asarray(seq.order, dtype=np.int64)
    gtsp_s = float(cost[idx, np.roll(idx, -1)].sum())
    t0 = time.perf_counter()
    cold = solve_gtsp(cost, cl, **{**last["kw"], "initial": None})
    cold_wall = time.perf_counter() - t0
    order, lkh_s, lkh_wall = lkh_gtsp(cost, cl)
    return {
        "robot": robot,
        "points": points,
        "candidates": len(cl),
        "rounds": len(calls),
        "method": seq.method,
        "gtsp_s": gtsp_s,
        "gtsp_cold_s": cold.cost_s,
        "gtsp_cold_wall_s": cold_wall,
        "lkh_s": lkh_s,
        "lkh_wall_s": lkh_wall,
        "lkh_valid": order is not None,
        "gap_pct": 100.0 * (gtsp_s - lkh_s) / lkh_s,
        "cold_gap_pct": 100.0 * (cold.cost_s - lkh_s) / lkh_s,
        "plan_cycle_s": r.cycle_time_s,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["ur5", "ur10"], choices=["ur5", "ur10"])
    ap.add_argument("--points", type=int, nargs="+", default=[40, 245])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spin-step", type=float, default=30.0)
    ap.add_argument("--lkh", type=int, nargs="+", default=None, metavar="N")
    ap.add_argument("--json", default=None, help="append each case's JSON line to this file")
    ap.add_argument("--one", nargs=2, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        _one(args.one[0], int(args.one[1]), args.seed, args.spin_step, args.workers)
        return
    rows: list[dict[str, Any]] = []
    if args.lkh:
        print(
            f"{'robot':>5} {'holes':>5} {'cands':>6} {'method':>17} {'gtsp s':>8} "
            f"{'cold s':>8} {'LKH-3 s':>8} {'gap':>7} {'cold gap':>8} {'LKH wall':>8}"
        )
        for robot in args.robots:
            for n in args.lkh:
                g = lkh_case(robot, n, args.seed, args.spin_step, args.workers)
                rows.append(g)
                print(
                    f"{robot:>5} {n:>5} {g['candidates']:>6} {g['method']:>17} "
                    f"{g['gtsp_s']:8.4f} {g['gtsp_cold_s']:8.4f} {g['lkh_s']:8.4f} "
                    f"{g['gap_pct']:+6.2f}% {g['cold_gap_pct']:+7.2f}% {g['lkh_wall_s']:8.1f}",
                    flush=True,
                )
    else:
        head = (
            f"{'robot':>5} {'holes':>5} {'cands':>6} {'exact':>6} {'rnd':>3} {'cycle s':>8} "
            f"{'fixed s':>8} {'vs fix':>7} {'robotsp':>8} {'vs rtsp':>7} {'wall s':>7} "
            f"{'cpu s':>7} " + " ".join(f"{s[:6]:>6}" for s in STAGES) + f" {'RSS MB':>7}"
        )
        print(head, flush=True)
        for robot in args.robots:
            for n in args.points:
                r = run_case(robot, n, args.seed, args.spin_step, args.workers)
                rows.append(r)
                if "error" in r:
                    print(f"{robot:>5} {n:>5} {r['error']} (peak {r['peak_rss_mb']:.0f} MB)")
                    continue
                st = r["stages"]
                nan = float("nan")
                print(
                    f"{robot:>5} {n:>5} {r['candidates']:>6} {r['exact_pairs']:>6} "
                    f"{r['rounds']:>3} {r['cycle_s']:8.4f} {r['fixed_s'] or nan:8.4f} "
                    f"{r['vs_fixed_pct'] or nan:6.2f}% {r['robotsp_s']:8.4f} "
                    f"{r['vs_robotsp_pct']:6.2f}% {r['wall_s']:7.1f} {r['cpu_s']:7.1f} "
                    + " ".join(f"{st[s]:6.1f}" for s in STAGES)
                    + f" {r['peak_rss_mb']:7.0f}",
                    flush=True,
                )
    if args.json:
        with open(args.json, "a", encoding="utf-8") as fh:
            for r in rows:
                fh.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
