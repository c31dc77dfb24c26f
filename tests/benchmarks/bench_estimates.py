"""Which cheap estimate predicts the optimized transfer time T_ij, and its ranking, best?

Run: ``python -m tests.benchmarks.bench_estimates [--n 245] [--pairs 400] [--seed 1]``.

On a seeded irregular panel (planner.examples.panel_task) it takes a sample of node pairs —
half of them near (each node's nearest by the velocity bound), half at random — and computes for
each: the velocity bound ``max_j |dq_j| / v_max_j`` (a lower bound), the straight-line TOPP-RA
time on coarse grids through the compiled kernel, and the optimized transfer (the exact T_ij of
the full matrix). It prints each proxy's ratio to the exact time (median, 5-95 %), Spearman's
rank correlation over all pairs and within each node's near neighbours, and the CPU per proxy
evaluation.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import planner
from planner.examples import panel_task
from planner.matrix.fill import compute_pair
from planner.nodes import resolve_nodes
from planner.timing.path import HermitePath
from planner.timing.timer import PathTimer, TimingParams


def _ranks(x: np.ndarray) -> np.ndarray:
    r = np.empty(len(x))
    r[np.argsort(x, kind="stable")] = np.arange(len(x))
    return r


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two samples."""
    return float(np.corrcoef(_ranks(a), _ranks(b))[0, 1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=245)
    ap.add_argument("--pairs", type=int, default=400)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    task = planner.Task.from_dict(panel_task(args.n, args.seed))
    check = planner.check_task(task, budget_s=60)
    from planner.check import prelude as _prelude

    task, robot, start_q, given = _prelude(task, check.robot)
    nodes = resolve_nodes(task, robot, start_q, given)
    q = nodes.q
    n = len(q)
    v = np.minimum(-robot.v_lower, robot.v_upper)
    bound = np.max(np.abs(q[:, None, :] - q[None, :, :]) / v, axis=-1)
    np.fill_diagonal(bound, np.inf)
    rng = np.random.default_rng(args.seed)
    near_k = 8
    nearest = np.argsort(bound, axis=1)[:, :near_k]
    pairs: list[tuple[int, int]] = []
    owners = rng.choice(n, size=args.pairs // (2 * near_k) + 1, replace=False)
    for i in owners:  # all near neighbours of a few nodes: rank within a neighbourhood
        pairs += [(int(i), int(j)) for j in nearest[i]]
    while len(pairs) < args.pairs:
        i, j = (int(x) for x in rng.choice(n, size=2, replace=False))
        pairs.append((i, j))

    params = planner.TransferParams()
    timers = {m: PathTimer(robot, 0, TimingParams(n_intervals=m)) for m in (30, 60, 120)}
    proxies: dict[str, list[float]] = {"bound": [], **{f"line{m}": [] for m in timers}}
    cpu: dict[str, float] = dict.fromkeys(proxies, 0.0)
    exact: list[float] = []
    line_exact: list[float] = []
    t_exact = 0.0
    for i, j in pairs:
        proxies["bound"].append(float(bound[i, j]))
        for m, timer in timers.items():
            path = HermitePath(q[i], q[j], n_via=0)
            t0 = time.process_time()
            proxies[f"line{m}"].append(timer.time_knots(path.points, path.tangents))
            cpu[f"line{m}"] += time.process_time() - t0
        t0 = time.process_time()
        out = compute_pair(robot, q[i], q[j], params)
        t_exact += time.process_time() - t0
        exact.append(out.duration_s)
        line_exact.append(out.line_duration_s)
    t0 = time.process_time()
    for _ in range(20):
        np.max(np.abs(q[:, None, :] - q[None, :, :]) / v, axis=-1)
    cpu["bound"] = (time.process_time() - t0) / 20 / (n * n) * len(pairs)

    ex = np.array(exact)
    m_near = len(owners) * near_k
    print(f"panel n={n} seed={args.seed}: {len(pairs)} pairs ({m_near} near, rest random)")
    print(f"exact optimized transfer: {1e3 * t_exact / len(pairs):.1f} ms CPU per pair")
    print(f"line (final grid 480) / exact: median {np.median(np.array(line_exact) / ex):.4f}")
    print(
        f"{'proxy':>8} {'ratio med':>9} {'p5':>7} {'p95':>7} {'rank all':>9} "
        f"{'rank near':>9} {'us/pair':>8}"
    )
    for name, vals in proxies.items():
        p = np.array(vals)
        r = p / ex
        near_rho = [
            spearman(p[k * near_k : (k + 1) * near_k], ex[k * near_k : (k + 1) * near_k])
            for k in range(len(owners))
        ]
        print(
            f"{name:>8} {np.median(r):9.4f} {np.percentile(r, 5):7.4f} "
            f"{np.percentile(r, 95):7.4f} {spearman(p, ex):9.4f} {np.nanmedian(near_rho):9.4f} "
            f"{1e6 * cpu[name] / len(pairs):8.1f}"
        )


if __name__ == "__main__":
    main()
