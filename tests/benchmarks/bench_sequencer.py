"""Benchmark of the sequencer against an exact oracle and two strong reference solvers.

Run as a script (no pytest needed)::

    python tests/benchmarks/bench_sequencer.py [--sizes 50,100,200] [--seeds 3] [--quick]

It prints three tables:

1. **Exact range** (n <= 12, and Held-Karp up to its limit n = 16): :func:`held_karp` against
   :func:`brute_force` for n <= 9, the GA forced on the same instances (``exact_max_n=0``)
   against Held-Karp for n <= 12, and Held-Karp's wall time.
2. **GA vs references** at n = 50, 100, 200 on two kinds of seeded instances, open and closed:
   ``robot`` — random points in a 1.6 x 1.2 x 1.0 m box with
   ``T_ij = 0.3 + 0.5 sqrt(d_ij) + 0.1 max(0, z_j - z_i)`` s (asymmetric through the
   gravity-like term), and ``uniform`` — independent U(0, 1) s entries, the classical hard
   asymmetric case. References: OR-Tools routing (PATH_CHEAPEST_ARC, then GUIDED_LOCAL_SEARCH
   for ``--ref-time`` s; the open path by zero-cost arcs back to the depot) and, for the kinds
   in ``--cpsat-kinds``, OR-Tools CP-SAT on the circuit model (``AddCircuit``), which proves the
   optimum of the uniform instances within its ``--cpsat-time``. Both use integer costs scaled
   by 1e6 and are re-priced on the float matrix. Ours is :func:`solve_sequence` with default
   parameters; its time is the median wall time of ``--repeats`` runs, the numba compile (or
   cache load) time is excluded and printed apart.
3. The paper's classical GA (no local search, random initial population) on the n = 50
   instances, for comparison.
4. With ``--lkh-sizes`` (e.g. ``245,1000``): **the sequencer at scale against LKH-3** (elkai,
   ``pip install elkai``, benchmark only) on the same matrices: the transfer-like ``robot``
   matrices from scratch, and the matrices a lazy plan hands the sequencer round by round
   (exact and estimated edges mixed; seeded panels of ``planner.examples.panel_task``, captured
   from one lazy plan per size and seed with the SQLite pair store of ``bench_lazy.py`` and
   cached under ``/tmp/bench``), plus (n <= 400) the full exact matrix of a panel whose pairs
   are all in the store. The rounds are replayed as the plan runs them: the first from
   scratch, every later one warm-started from the variant's own previous order, side by side:
   ``before`` (``warm_ils_iterations = None``: the whole GA, the warm order in its population,
   the former behaviour), ``after`` (the defaults: 150 kicks per offspring, no patched seed),
   ``w300`` (300 kicks) and ``ils`` (``warm_search = "ils"``); the table gives the gap to
   LKH-3 on each matrix and the seconds, the summary the median gap and the seconds summed
   over a plan's rounds. The target (exit code): ``after`` within 0.5 % of LKH-3 everywhere.

The targets (exit code 0): Held-Karp exact, the GA within 1 % of the GLS reference
(``--strict``: of the better reference), and at most 2 s per solve at n = 100. Reference
results are cached in a JSON file (``--ref-cache``) keyed by instance and time limit; the first
run spends about 30 minutes on them.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.matrix.lazy import MatrixParams
from planner.sequencing.exact import HELD_KARP_MAX_N, brute_force, held_karp
from planner.sequencing.sequencer import GAParams, SequenceResult, solve_sequence, tour_cost
from planner.types import FloatArray

DEFAULT_REF_CACHE = Path("/tmp/bench/sequencer_ref_cache.json")
CLASSICAL_GA = GAParams(
    population_size=100,
    generations=2000,
    elite_count=2,
    local_search=False,
    greedy_starts=0,
    assignment_relaxation=False,
    no_improvement_generations=500,
)
"""The GA without its memetic part and without informed starts, for comparison."""
KINDS = ("robot", "uniform")
SCALE = 1e6
"""Integer scaling of the costs for OR-Tools (1 µs resolution)."""


def robot_matrix(n: int, seed: int) -> FloatArray:
    """Robot-like transfer times, s: f(distance) plus a gravity-like asymmetric term."""
    rng = np.random.default_rng([1, n, seed])
    pts = rng.uniform([0.0, -0.6, 0.0], [1.6, 0.6, 1.0], size=(n, 3))
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    dz = pts[None, :, 2] - pts[:, None, 2]  # z_j - z_i
    out: FloatArray = 0.3 + 0.5 * np.sqrt(d) + 0.1 * np.maximum(0.0, dz)
    np.fill_diagonal(out, 0.0)
    return out


def uniform_matrix(n: int, seed: int) -> FloatArray:
    """Independent uniform U(0, 1) s entries."""
    rng = np.random.default_rng([2, n, seed])
    out = rng.uniform(0.0, 1.0, size=(n, n))
    np.fill_diagonal(out, 0.0)
    return out


def instance(kind: str, n: int, seed: int) -> FloatArray:
    """The benchmark matrix of a kind, size and seed."""
    return robot_matrix(n, seed) if kind == "robot" else uniform_matrix(n, seed)


def ortools_reference(
    cost_s: FloatArray, *, start: int, closed: bool, time_limit_s: float
) -> tuple[tuple[int, ...], float, float]:
    """OR-Tools routing with guided local search: (order, cost on cost_s, wall time s)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = cost_s.shape[0]
    ints = np.rint(cost_s * SCALE).astype(np.int64)
    np.fill_diagonal(ints, 0)
    if not closed:
        ints[:, start] = 0  # free return to the depot: the route is an open path from start
    manager = pywrapcp.RoutingIndexManager(n, 1, start)
    routing = pywrapcp.RoutingModel(manager)
    cb = routing.RegisterTransitMatrix(ints.tolist())  # node-indexed, evaluated in C++
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    search.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    search.time_limit.FromMilliseconds(int(1000 * time_limit_s))
    t0 = time.perf_counter()
    sol = routing.SolveWithParameters(search)
    wall = time.perf_counter() - t0
    if sol is None:
        raise RuntimeError("OR-Tools found no solution")
    order = []
    index = routing.Start(0)
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = sol.Value(routing.NextVar(index))
    return tuple(order), tour_cost(cost_s, order, closed=closed), wall


def cpsat_reference(
    cost_s: FloatArray, *, start: int, closed: bool, time_limit_s: float
) -> tuple[tuple[int, ...], float, float, bool, float]:
    """OR-Tools CP-SAT on the circuit model: (order, cost, lower bound s, proven, wall time s).

    One Boolean per arc, ``AddCircuit`` for the tour and the integer-scaled cost as objective;
    for matrices of independent entries its relaxation is tight and it proves the optimum fast.
    """
    from ortools.sat.python import cp_model

    n = cost_s.shape[0]
    ints = np.rint(cost_s * SCALE).astype(np.int64)
    if not closed:
        ints[:, start] = 0
    model = cp_model.CpModel()
    arcs = {(i, j): model.NewBoolVar(f"x{i}_{j}") for i in range(n) for j in range(n) if i != j}
    model.AddCircuit([(i, j, lit) for (i, j), lit in arcs.items()])
    model.Minimize(sum(int(ints[i, j]) * lit for (i, j), lit in arcs.items()))
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit_s
    solver.parameters.num_workers = 2
    t0 = time.perf_counter()
    status = solver.Solve(model)
    wall = time.perf_counter() - t0
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise RuntimeError(f"CP-SAT found no solution ({solver.StatusName(status)})")
    succ = {i: j for (i, j), lit in arcs.items() if solver.Value(lit)}
    order = [start]
    while len(order) < n:
        order.append(succ[order[-1]])
    bound = solver.BestObjectiveBound() / SCALE
    return (
        tuple(order),
        tour_cost(cost_s, order, closed=closed),
        bound,
        status == cp_model.OPTIMAL,
        wall,
    )


def cached_cpsat(
    cache: dict[str, Any], kind: str, n: int, seed: int, closed: bool, time_limit_s: float
) -> dict[str, Any]:
    """CP-SAT result (cost_s, bound_s, optimal, wall_s), from the cache or computed."""
    key = f"cpsat-{kind}-n{n}-s{seed}-{'closed' if closed else 'open'}-t{time_limit_s:g}"
    if key not in cache:
        _, cost, bound, proven, wall = cpsat_reference(
            instance(kind, n, seed), start=0, closed=closed, time_limit_s=time_limit_s
        )
        cache[key] = {"cost_s": cost, "bound_s": bound, "optimal": proven, "wall_s": wall}
    return dict(cache[key])


def cached_reference(
    cache: dict[str, Any], kind: str, n: int, seed: int, closed: bool, time_limit_s: float
) -> tuple[float, float]:
    """Reference (cost, wall time), from the cache or computed (and then stored)."""
    key = f"{kind}-n{n}-s{seed}-{'closed' if closed else 'open'}-t{time_limit_s:g}"
    if key not in cache:
        _, cost, wall = ortools_reference(
            instance(kind, n, seed), start=0, closed=closed, time_limit_s=time_limit_s
        )
        cache[key] = {"cost_s": cost, "wall_s": wall}
    return float(cache[key]["cost_s"]), float(cache[key]["wall_s"])


LKH_MAX_WEIGHT = 5_000_000
"""Largest integer weight handed to LKH-3. Its ATSP transformation and forbidden edges use
``M = INT_MAX / 2 / PRECISION`` (PRECISION = 100: about 1.07e7), and it works on
``PRECISION * d + pi``: weights must stay well below M. Times are scaled to integer
microseconds unless that exceeds this bound (then the scale shrinks to fit)."""


def lkh_reference(
    cost_s: FloatArray,
    *,
    start: int,
    closed: bool,
    runs: int = 1,
    initial_period: int | None = None,
    extra: str = "",
) -> tuple[tuple[int, ...], float, float]:
    """LKH-3 (elkai): (order from start, its cost on cost_s, wall time s).

    elkai writes a TSPLIB ``FULL_MATRIX`` problem of type ATSP (TSP when the matrix is
    symmetric); LKH-3 solves an ATSP as a symmetric problem of 2n nodes (each city split in
    two, joined by a fixed edge). The open path is the closed tour with zero-cost arcs into the
    start; infinite entries become ten times the largest finite one. The order is re-priced on
    the float matrix. ``initial_period`` sets LKH's ``INITIAL_PERIOD`` (the length of its
    subgradient ascent; default n / 2 on the 2n-node form, which takes hours at n = 5000): a
    shorter ascent makes LKH-3 weaker (``tests/benchmarks/bench_thousands.py`` uses it above
    1500 nodes and says so). ``extra``: more LKH parameter lines (e.g. ``SUBGRADIENT = NO``,
    ``MAX_TRIALS = 1000``, ``TIME_LIMIT = 900``), which also weaken it.
    """
    import elkai

    work = np.array(cost_s, dtype=np.float64)
    if not closed:
        work[:, start] = 0.0
    np.fill_diagonal(work, 0.0)
    finite = np.isfinite(work)
    work[~finite] = 10.0 * float(work[finite].max())
    scale = min(SCALE, LKH_MAX_WEIGHT / max(float(work.max()), 1e-12))
    ints = np.rint(work * scale).astype(np.int64)
    t0 = time.perf_counter()
    if initial_period is None and not extra:
        tour = elkai.DistanceMatrix(ints.tolist()).solve_tsp(runs=runs)
        cyc = tour[:-1]  # elkai repeats the first city at the end
    else:  # elkai's own problem text, one more parameter
        from elkai import _elkai

        n = ints.shape[0]
        params = f"RUNS = {runs}\nPROBLEM_FILE = :stdin:\n"
        if initial_period is not None:
            params += f"INITIAL_PERIOD = {initial_period}\n"
        params += "".join(f"{line.strip()}\n" for line in extra.split(";") if line.strip())
        problem = (
            f"TYPE : ATSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
            "EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n"
            + "\n".join(" ".join(map(str, row)) for row in ints.tolist())
            + "\n"
        )
        cyc = [k - 1 for k in _elkai.solve_problem(params, problem)]
    wall = time.perf_counter() - t0
    k = cyc.index(start)
    order = tuple(int(x) for x in cyc[k:] + cyc[:k])
    return order, tour_cost(cost_s, order, closed=closed), wall


def cached_lkh(
    cache: dict[str, Any], cost_s: FloatArray, *, start: int, closed: bool, runs: int = 1
) -> dict[str, Any]:
    """LKH-3's result (cost_s, wall_s) on a matrix, from the cache (keyed by its content)."""
    digest = hashlib.sha1(np.ascontiguousarray(cost_s, dtype=np.float64).tobytes()).hexdigest()
    key = f"lkh3-{digest}-s{start}-{'closed' if closed else 'open'}-r{runs}"
    if key not in cache:
        _, cost, wall = lkh_reference(cost_s, start=start, closed=closed, runs=runs)
        cache[key] = {"cost_s": cost, "wall_s": wall}
    return dict(cache[key])


def lazy_round_matrices(
    n: int, seed: int, mode: str, store_path: str, workers: int = 2
) -> dict[str, Any] | None:
    """The matrices a plan of ``panel_task(n, seed)`` hands the sequencer, round by round.

    Plans once with ``options.matrix.mode = mode`` through the SQLite pair store of
    ``bench_lazy.py`` (pairs found there are reused, new ones stored) and records every call of
    the sequencing stage: its matrix, start, tour kind and whether it was warm-started, and the
    plan's own result and seconds. Cached in ``/tmp/bench`` as npz. ``mode = "full"`` is only
    run when the store already holds the panel's pairs: the plan is cancelled (and ``None``
    returned) as soon as it would compute more than 100 of them.
    """
    import concurrent.futures as cf
    import importlib

    import planner
    from planner.examples import panel_task
    from tests.benchmarks.bench_lazy import SqlitePairs

    path = Path(f"/tmp/bench/plan-rounds-{mode}-n{n}-s{seed}.npz")
    if path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    plan_mod = importlib.import_module("planner.plan")
    calls: list[dict[str, Any]] = []
    inner = plan_mod._sequence

    def recorded(task: Any, nodes: Any, cost: FloatArray, failures: Any, warm: Any) -> Any:
        t0 = time.perf_counter()
        res = inner(task, nodes, cost, failures, warm)
        calls.append(
            {
                "cost": np.array(cost, dtype=np.float64),
                "start": nodes.start,
                "closed": task.return_to_start,
                "warm": warm is not None,
                "order": np.array(res.order),
                "wall": time.perf_counter() - t0,
            }
        )
        return res

    class Guard(planner.PlanCallbacks):
        computed = 0

        def on_pair(self, i: int, j: int, outcome: Any) -> None:
            self.computed += 1

        def should_cancel(self) -> bool:
            return mode == "full" and self.computed > 100

    doc = panel_task(n, seed)
    doc["options"]["matrix"] = {"mode": mode}
    plan_mod._sequence = recorded
    try:
        t0 = time.perf_counter()
        with planner.make_executor(workers) as ex:
            r = planner.plan(doc, executor=ex, store=SqlitePairs(store_path), callbacks=Guard())
        total = time.perf_counter() - t0
    except cf.CancelledError:
        return None
    finally:
        plan_mod._sequence = inner
    out = {
        "costs": np.stack([c["cost"] for c in calls]),
        "start": np.array(calls[0]["start"]),
        "closed": np.array(calls[0]["closed"]),
        "warm": np.array([c["warm"] for c in calls]),
        "orders": np.stack([c["order"] for c in calls]),
        "walls": np.array([c["wall"] for c in calls]),
        "plan_total_s": np.array(total),
        "plan_cycle_s": np.array(r.cycle_time_s),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **out)
    return out


def warm_params(params: GAParams) -> GAParams:
    """The settings of a warm-started round, as ``planner.plan`` derives them."""
    quiet = min(params.no_improvement_generations, MatrixParams().warm_generations)
    return dataclasses.replace(params, no_improvement_generations=quiet)


def bench_lkh(
    sizes: Sequence[int],
    seeds: Sequence[int],
    plan_seeds: Sequence[int],
    cache: dict[str, Any],
    cache_path: Path | None,
    store_path: str,
) -> list[dict[str, Any]]:
    """Table 4: the sequencer against LKH-3 at scale (see the module docstring)."""
    variants = {
        "before": GAParams(warm_ils_iterations=None),  # the whole GA, as cold
        "after": GAParams(),  # the defaults: the GA with fewer kicks per offspring
        "w300": GAParams(warm_ils_iterations=300),
        "ils": GAParams(warm_search="ils"),
    }

    def save() -> None:
        if cache_path is not None:
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            cache_path.write_text(json.dumps(cache, indent=1, sort_keys=True))

    print("\n4. the sequencer vs LKH-3 (elkai, RUNS = 1) on the same matrices")
    print(
        f"{'n':>5} {'matrix':>14} {'rnd':>3} {'LKH-3 s':>10} {'LKH t':>6} | "
        + " | ".join(f"{v:>6} gap % {'t s':>6}" for v in variants)
    )
    rows: list[dict[str, Any]] = []

    def row(
        n: int,
        label: str,
        rnd: int,
        cost: FloatArray,
        start: int,
        closed: bool,
        results: dict[str, tuple[SequenceResult, float]],
    ) -> None:
        ref = cached_lkh(cache, cost, start=start, closed=closed)
        save()
        cells = []
        for v, (res, wall) in results.items():
            gap = 100.0 * (res.cost_s - ref["cost_s"]) / ref["cost_s"]
            rows.append(
                {"n": n, "matrix": label, "round": rnd, "variant": v, "gap": gap, "wall": wall}
            )
            cells.append(f"{gap:>+12.3f} {wall:>6.2f}")
        print(
            f"{n:>5} {label:>14} {rnd:>3} {ref['cost_s']:>10.4f} {ref['wall_s']:>6.1f} | "
            + " | ".join(cells),
            flush=True,
        )

    def timed_solve(
        cost: FloatArray,
        start: int,
        closed: bool,
        params: GAParams,
        initial: Sequence[int] | None = None,
    ) -> tuple[SequenceResult, float]:
        t0 = time.perf_counter()
        res = solve_sequence(cost, start=start, closed=closed, params=params, initial=initial)
        return res, time.perf_counter() - t0

    for n in sizes:
        for seed in seeds:  # transfer-like synthetic matrices, from scratch (one solve)
            cost = robot_matrix(n, seed)
            res = timed_solve(cost, 0, True, GAParams())
            row(n, f"robot s{seed}", 1, cost, 0, True, {v: res for v in variants})
        for seed in plan_seeds:
            for mode in ("full", "lazy") if n <= 400 else ("lazy",):  # full: 25 min at 245
                cap = lazy_round_matrices(n, seed, mode, store_path)
                if cap is None:
                    print(f"{n:>5} {mode + ' s' + str(seed):>14}: pairs not in the store, skipped")
                    continue
                start, closed = int(cap["start"]), bool(cap["closed"])
                first = timed_solve(cap["costs"][0], start, closed, GAParams())
                label = f"{mode} s{seed}"
                row(n, label, 1, cap["costs"][0], start, closed, {v: first for v in variants})
                prev = {v: first[0] for v in variants}
                for rnd in range(1, len(cap["costs"])):
                    cost = cap["costs"][rnd]
                    results = {}
                    for v, params in variants.items():
                        results[v] = timed_solve(
                            cost, start, closed, warm_params(params), prev[v].order
                        )
                        prev[v] = results[v][0]
                    row(n, label, rnd + 1, cost, start, closed, results)
                print(
                    f"{'':>5} {'':>14} as planned: {len(cap['costs'])} sequencing calls, "
                    f"{float(cap['walls'].sum()):.1f} s in them, plan "
                    f"{float(cap['plan_total_s']):.1f} s"
                )
    print("\nsummary: gap to LKH-3 (median, worst) and seconds per plan (rounds summed)")
    for n in sizes:
        for v in variants:
            sel = [r for r in rows if r["n"] == n and r["variant"] == v]
            if not sel:
                continue
            per_plan: dict[str, float] = {}
            for r in sel:
                per_plan[r["matrix"]] = per_plan.get(r["matrix"], 0.0) + r["wall"]
            lazy = [t for m, t in per_plan.items() if m.startswith("lazy")]
            gaps = [r["gap"] for r in sel]
            plans = (
                f"{statistics.median(lazy):.1f} s (median), max {max(lazy):.1f} s" if lazy else "-"
            )
            print(
                f"  n = {n:>4} {v:>6}: gap median {statistics.median(gaps):+.3f} %, worst "
                f"{max(gaps):+.3f} %; lazy plan's rounds {plans}; largest single call "
                f"{max(r['wall'] for r in sel):.1f} s"
            )
    return rows


def warm_up() -> float:
    """Compile (or load) the GA kernels; returns the wall time, s."""
    t0 = time.perf_counter()
    solve_sequence(uniform_matrix(20, 0), exact_max_n=0, params=GAParams(generations=2))
    return time.perf_counter() - t0


def timed(fn: Any, repeats: int) -> tuple[SequenceResult, float]:
    """Run ``fn`` ``repeats`` times: its (last) result and the median wall time, s."""
    walls = []
    res = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn()
        walls.append(time.perf_counter() - t0)
    assert res is not None
    return res, statistics.median(walls)


def bench_exact(seeds: int) -> bool:
    """Table 1: Held-Karp vs brute force, the forced GA vs Held-Karp, Held-Karp's time."""
    print("\n1. exact range (uniform and robot instances, open and closed)")
    print(f"{'n':>3} {'cases':>5} {'HK = brute':>10} {'GA = HK':>8} {'HK time s':>10}")
    ok = True
    for n in (*range(3, 13), 14, HELD_KARP_MAX_N):
        same_bf = same_ga = cases = 0
        hk_walls = []
        for kind in KINDS:
            for seed in range(seeds):
                cost = instance(kind, n, seed)
                for closed in (False, True):
                    cases += 1
                    t0 = time.perf_counter()
                    _, hk = held_karp(cost, closed=closed)
                    hk_walls.append(time.perf_counter() - t0)
                    if n <= 9:
                        _, bf = brute_force(cost, closed=closed)
                        same_bf += math.isclose(bf, hk, rel_tol=1e-12)
                    if n <= 12:
                        ga = solve_sequence(cost, closed=closed, exact_max_n=0).cost_s
                        same_ga += math.isclose(ga, hk, rel_tol=1e-12)
                    res = solve_sequence(cost, closed=closed)
                    ok &= n > 12 or (res.optimal and math.isclose(res.cost_s, hk, rel_tol=1e-12))
        bf_txt = f"{same_bf}/{cases}" if n <= 9 else "-"
        ga_txt = f"{same_ga}/{cases}" if n <= 12 else "-"
        ok &= n > 9 or same_bf == cases
        print(f"{n:>3} {cases:>5} {bf_txt:>10} {ga_txt:>8} {statistics.median(hk_walls):>10.4f}")
    return ok


def bench_ga(
    sizes: Sequence[int],
    seeds: int,
    repeats: int,
    limits: dict[str, dict[int, float]],
    cpsat_kinds: Sequence[str],
    cache: dict[str, Any],
    cache_path: Path | None,
    params: GAParams,
    label: str,
) -> list[dict[str, Any]]:
    """Table 2/3: the GA against the references; returns one row per instance."""
    print(f"\n{label}")
    print(
        f"{'n':>4} {'kind':>8} {'tour':>6} {'seed':>4} {'ours s':>9} {'GLS s':>9} "
        f"{'CP-SAT s':>10} {'vs GLS %':>8} {'vs best %':>9} {'ours t s':>8} {'gens':>5} "
        f"{'GLS t s':>7} {'CP t s':>6}"
    )
    rows = []
    for n in sizes:
        for kind in KINDS:
            for closed in (False, True):
                for seed in range(seeds):
                    gls, gls_wall = cached_reference(cache, kind, n, seed, closed, limits["gls"][n])
                    cp = None
                    if kind in cpsat_kinds:
                        cp = cached_cpsat(cache, kind, n, seed, closed, limits["cpsat"][n])
                    if cache_path is not None:
                        cache_path.parent.mkdir(parents=True, exist_ok=True)
                        cache_path.write_text(json.dumps(cache, indent=1, sort_keys=True))
                    cost = instance(kind, n, seed)
                    res, wall = timed(
                        lambda cost=cost, closed=closed: solve_sequence(
                            cost, closed=closed, params=params
                        ),
                        repeats,
                    )
                    best = min(gls, cp["cost_s"]) if cp else gls
                    gap_gls = 100.0 * (res.cost_s - gls) / gls
                    gap = 100.0 * (res.cost_s - best) / best
                    rows.append(
                        {
                            "n": n,
                            "kind": kind,
                            "closed": closed,
                            "gap": gap,
                            "gap_gls": gap_gls,
                            "wall": wall,
                        }
                    )
                    cp_txt = f"{cp['cost_s']:.4f}{'*' if cp['optimal'] else ' '}" if cp else "-"
                    cp_wall = f"{cp['wall_s']:.1f}" if cp else "-"
                    print(
                        f"{n:>4} {kind:>8} {'closed' if closed else 'open':>6} {seed:>4} "
                        f"{res.cost_s:>9.4f} {gls:>9.4f} {cp_txt:>10} {gap_gls:>8.2f} "
                        f"{gap:>9.2f} {wall:>8.3f} {res.generations:>5} {gls_wall:>7.1f} "
                        f"{cp_wall:>6}"
                    )
    print(
        "\n(* = proven optimal; 'best' is the better of the two references; times are wall "
        "times, ours the median of the repeats)"
    )
    print("summary: gap vs best reference (mean, worst), vs GLS (mean), our time (median, max)")
    for n in sizes:
        for kind in KINDS:
            sel = [r for r in rows if r["n"] == n and r["kind"] == kind]
            gaps = [r["gap"] for r in sel]
            walls = [r["wall"] for r in sel]
            print(
                f"  n = {n:>3} {kind:>8}: vs best mean {statistics.mean(gaps):5.2f} %, "
                f"worst {max(gaps):5.2f} %; vs GLS mean "
                f"{statistics.mean(r['gap_gls'] for r in sel):6.2f} %; time median "
                f"{statistics.median(walls):.3f} s, max {max(walls):.3f} s"
            )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns 1 when a target (exactness, 1 % gap, 2 s at n = 100) fails."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--sizes", default="50,100,200", help="GA sizes, comma-separated")
    parser.add_argument("--seeds", type=int, default=3, help="instances per size/kind/tour")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of ours per instance")
    parser.add_argument(
        "--ref-time",
        default="50:30,100:45,200:60",
        help="OR-Tools routing (GLS) time limit per size, s (n:seconds, comma-separated)",
    )
    parser.add_argument(
        "--cpsat-time",
        default="50:60,100:120,200:300",
        help="CP-SAT time limit per size, s (n:seconds, comma-separated)",
    )
    parser.add_argument(
        "--cpsat-kinds",
        default="uniform",
        help="instance kinds also solved by CP-SAT (comma-separated; '' for none)",
    )
    parser.add_argument(
        "--ref-cache", type=Path, default=DEFAULT_REF_CACHE, help="JSON cache ('' to disable)"
    )
    parser.add_argument("--quick", action="store_true", help="1 seed, 1 repeat, no plain GA")
    parser.add_argument("--skip-exact", action="store_true", help="skip table 1")
    parser.add_argument("--skip-ga", action="store_true", help="skip tables 2 and 3")
    parser.add_argument(
        "--lkh-sizes", default="", help="table 4 (LKH-3 at scale): sizes, e.g. 245,1000"
    )
    parser.add_argument("--lkh-seeds", default="0", help="table 4: robot matrix seeds")
    parser.add_argument("--plan-seeds", default="1", help="table 4: panel seeds of the plans")
    parser.add_argument(
        "--store", default="/tmp/cycletime-bench-pairs.sqlite", help="table 4: pair store"
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="the 1 % target against the best reference (CP-SAT included), not GLS alone",
    )
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    seeds = 1 if args.quick else args.seeds
    repeats = 1 if args.quick else args.repeats

    def per_size(text: str) -> dict[int, float]:
        given = {int(a): float(b) for a, b in (item.split(":") for item in text.split(","))}
        return {n: given.get(n, 60.0) for n in sizes}

    limits = {"gls": per_size(args.ref_time), "cpsat": per_size(args.cpsat_time)}
    cpsat_kinds = [k for k in args.cpsat_kinds.split(",") if k]
    cache_path = args.ref_cache if str(args.ref_cache) else None
    cache: dict[str, Any] = {}
    if cache_path is not None and cache_path.exists():
        cache = json.loads(cache_path.read_text())

    t_start = time.perf_counter()
    compile_s = warm_up()
    print(f"GA kernels compiled or loaded in {compile_s:.2f} s (excluded from the times below)")
    print(f"default GAParams: {GAParams().as_dict()}")
    ok = True
    if not args.skip_exact:
        ok &= bench_exact(seeds)
    if args.lkh_sizes:
        lkh_rows = bench_lkh(
            [int(x) for x in args.lkh_sizes.split(",") if x],
            [int(x) for x in args.lkh_seeds.split(",") if x],
            [int(x) for x in args.plan_seeds.split(",") if x],
            cache,
            cache_path,
            args.store,
        )
        ok &= all(r["gap"] <= 0.5 for r in lkh_rows if r["variant"] == "after")
    if args.skip_ga:
        total = time.perf_counter() - t_start
        print(f"\ntargets {'met' if ok else 'NOT met'}; total wall time {total:.1f} s")
        return 0 if ok else 1
    rows = bench_ga(
        sizes,
        seeds,
        repeats,
        limits,
        cpsat_kinds,
        cache,
        cache_path,
        GAParams(),
        "2. memetic GA (default GAParams) vs OR-Tools routing (GLS) and CP-SAT",
    )
    within = sum(r["gap"] <= 1.0 for r in rows)
    print(f"within 1 % of the best reference: {within}/{len(rows)} instances")
    ok &= all(r["gap" if args.strict else "gap_gls"] <= 1.0 for r in rows)
    ok &= all(r["wall"] <= 2.0 for r in rows if r["n"] == 100)
    if not args.quick and 50 in sizes:
        bench_ga(
            [50],
            seeds,
            1,
            limits,
            cpsat_kinds,
            cache,
            cache_path,
            CLASSICAL_GA,
            "3. the paper's classical GA (no local search, random start population, 100 "
            "individuals, up to 2000 generations)",
        )
    print(
        f"\ntargets {'met' if ok else 'NOT met'}; total wall time "
        f"{time.perf_counter() - t_start:.1f} s"
    )
    return 0 if ok else 1


@pytest.mark.benchmark
def test_bench_sequencer_quick() -> None:
    """The quick benchmark (n = 50 and 100, one seed) meets its targets."""
    assert main(["--quick", "--sizes", "50,100", "--skip-exact"]) == 0


if __name__ == "__main__":
    raise SystemExit(main())
