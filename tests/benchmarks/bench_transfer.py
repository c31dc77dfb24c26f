"""Benchmark of path timing and transfer optimization on the built-in reference arm ``arm3``.

Run as a script (no pytest needed)::

    python tests/benchmarks/bench_transfer.py [--pairs 20] [--seed 0] [--quick]

For ``--pairs`` seeded random pairs (q_a, q_b), drawn uniformly within 80 % of the joint position
limits, it prints three tables:

1. **Evaluation speed** of one path evaluation: :meth:`PathTimer.time_knots` against stock
   toppra (``JointTorqueConstraint`` with pinocchio's RNEA, interpolation scheme, seidel solver)
   on the same paths and gridpoints, and the agreement of the durations: ours in one-sided mode
   (the discretization toppra's ``JointTorqueConstraint`` uses) against stock toppra, and ours
   (two-sided, the default) against :func:`time_path` (toppra on our rows).
2. **Capture** of the available gain, ``(T_line - T_opt) / (T_line - T_free)``, over a grid of
   via-point counts K and evaluation budgets, with ``T_free`` the free-path optimum of
   :func:`tests.benchmarks.free_path.free_path_time` (direct collocation, CasADi + IPOPT).
3. **Convergence**: the reported duration of the K = 2, budget 600 result against the same path
   timed on a 4000-stage grid.

``T_free`` results are cached in a JSON file (``--free-cache``) keyed by robot, grid and pair.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from planner import (
    HermitePath,
    PathTimer,
    Robot,
    TimingParams,
    TransferParams,
    TransferResult,
    load_builtin_robot,
    optimize_transfer,
    time_path,
)
from planner.timing.timer import _ToppraPath
from planner.types import FloatArray

try:
    from tests.benchmarks.free_path import free_path_time
except ImportError:  # run as a script: tests/benchmarks is on sys.path, the repo root is not
    from free_path import free_path_time  # type: ignore[import-not-found,no-redef]

ROBOT_NAME = "arm3"
LIMIT_FRACTION = 0.8
"""Pairs are drawn uniformly within this central fraction of each joint's position range."""

SPEED_N_VIA = 2
SPEED_INTERVALS = (100, 120)
SPEED_PERTURBED = 3
"""Perturbed Hermite paths per pair besides the straight line (evaluation speed)."""
OFFSET_SCALE_RAD = 0.05
TANGENT_SCALE = 0.2
SPEED_REPEATS = 7
SPEED_REPEATS_QUICK = 3
OURS_INNER_CALLS = 50
"""Calls of ``time_knots`` per timed repeat (one call takes ~0.1 ms)."""

FREE_INTERVALS = 400
N_VIA_GRID = (1, 2, 3)
BUDGET_GRID = (150, 300, 600, 1000, 2000)
N_VIA_GRID_QUICK = (1, 2)
BUDGET_GRID_QUICK = (300, 600)
MIN_GAIN = 0.005
"""Pairs with (T_line - T_free) / T_line below this have no gain to capture and are skipped."""

CONVERGENCE_CONFIG = (2, 600)
CONVERGENCE_INTERVALS = 4000

DEFAULT_FREE_CACHE = Path("/tmp/bench/free_cache.json")

Pair = tuple[FloatArray, FloatArray]


# --------------------------------------------------------------------------------------------
# Helpers


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Print a right-aligned text table under ``title``."""
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    print(f"\n{title}")
    print("  ".join(h.rjust(w) for h, w in zip(headers, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))


def rel_diff(value: float, reference: float) -> float:
    """Relative difference (value - reference) / reference."""
    return (value - reference) / reference


def sample_pairs(robot: Robot, n_pairs: int, rng: np.random.Generator) -> list[Pair]:
    """``n_pairs`` pairs drawn uniformly within :data:`LIMIT_FRACTION` of the position limits."""
    mid = 0.5 * (robot.q_lower + robot.q_upper)
    half = 0.5 * LIMIT_FRACTION * (robot.q_upper - robot.q_lower)
    return [
        (
            mid + half * rng.uniform(-1.0, 1.0, robot.dof),
            mid + half * rng.uniform(-1.0, 1.0, robot.dof),
        )
        for _ in range(n_pairs)
    ]


def perturbed_paths(
    timer: PathTimer, qa: FloatArray, qb: FloatArray, count: int, rng: np.random.Generator
) -> list[HermitePath]:
    """``count`` random Hermite paths near the line, within the position limits."""
    k, n = timer.n_via, qa.shape[0]
    out: list[HermitePath] = []
    while len(out) < count:
        path = HermitePath(
            qa,
            qb,
            offsets=rng.normal(0.0, OFFSET_SCALE_RAD, (k, n)),
            tangent_offsets=rng.normal(0.0, TANGENT_SCALE, (k + 2, n)),
        )
        if timer.check_positions(path) == 0.0:
            out.append(path)
    return out


def median_call_time(fn: Callable[[], object], repeats: int, inner: int = 1) -> float:
    """Median over ``repeats`` of the mean time of ``inner`` consecutive calls of ``fn``, s."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t0) / inner)
    return float(np.median(samples))


# --------------------------------------------------------------------------------------------
# 1. Evaluation speed


class StockToppra:
    """Stock toppra timing of a path: joint torque (pinocchio RNEA) and velocity constraints."""

    def __init__(self, robot: Robot) -> None:
        import pinocchio
        import toppra

        self._toppra = toppra
        model = robot.model
        data = model.createData()

        def inv_dyn(q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
            return np.asarray(pinocchio.rnea(model, data, q, v, a))

        self.constraints = [
            toppra.constraint.JointTorqueConstraint(
                inv_dyn,
                np.column_stack([robot.tau_lower, robot.tau_upper]),
                np.zeros(robot.dof),
                discretization_scheme=toppra.constraint.DiscretizationType.Interpolation,
            ),
            toppra.constraint.JointVelocityConstraint(
                np.column_stack([robot.v_lower, robot.v_upper])
            ),
        ]

    def duration(self, path: HermitePath, gridpoints: FloatArray) -> float:
        """Minimum rest-to-rest time of ``path`` on ``gridpoints``, s (nan on failure)."""
        algo = self._toppra.algorithm.TOPPRA(
            self.constraints,
            _ToppraPath(path),
            gridpoints=gridpoints,
            solver_wrapper="seidel",
            parametrizer="ParametrizeConstAccel",
        )
        traj = algo.compute_trajectory(0, 0)
        return float(traj.duration) if traj is not None else math.nan


def one_sided_duration(timer: PathTimer, path: HermitePath) -> float:
    """Our time-only TOPP-RA pass on the one-sided discretization (toppra's own), s."""
    from planner.timing import kernels as _kernels

    disc = timer.discretize(path, one_sided=True)
    return float(_kernels.toppra_time(disc.alpha, disc.beta, disc.gamma, disc.x_max, disc.delta)[0])


def bench_speed(robot: Robot, pairs: Sequence[Pair], seed: int, repeats: int) -> None:
    """Table 1: evaluation speed and agreement, ours against stock toppra."""
    rng = np.random.default_rng((seed, 1))
    stock = StockToppra(robot)
    base_timer = PathTimer(robot, SPEED_N_VIA)
    paths: list[HermitePath] = []
    for qa, qb in pairs:
        paths.append(HermitePath(qa, qb, n_via=SPEED_N_VIA))
        paths.extend(perturbed_paths(base_timer, qa, qb, SPEED_PERTURBED, rng))

    rows = []
    for n_int in SPEED_INTERVALS:
        params = TimingParams(n_intervals=n_int)
        timer = PathTimer(robot, SPEED_N_VIA, params)
        timer.time_knots(paths[0].points, paths[0].tangents)  # compile / load the kernels
        stock.duration(paths[0], timer.gridpoints)
        t_ours, t_stock, ratio = [], [], []
        d_one, d_two_stock, d_two_rows = [], [], []
        n_fail = 0
        for path in paths:
            points, tangents = path.points, path.tangents
            ours = timer.time_knots(points, tangents)
            ref = stock.duration(path, timer.gridpoints)
            rows_ref = time_path(robot, path, params, timer=timer, verify=False).duration_s
            if not (math.isfinite(ours) and math.isfinite(ref) and math.isfinite(rows_ref)):
                n_fail += 1
                continue
            to = median_call_time(
                partial(timer.time_knots, points, tangents), repeats, OURS_INNER_CALLS
            )
            ts = median_call_time(partial(stock.duration, path, timer.gridpoints), repeats)
            t_ours.append(to)
            t_stock.append(ts)
            ratio.append(ts / to)
            d_one.append(abs(rel_diff(one_sided_duration(timer, path), ref)))
            d_two_stock.append(abs(rel_diff(ours, ref)))
            d_two_rows.append(abs(rel_diff(ours, rows_ref)))
        rows.append(
            [
                str(n_int),
                str(timer.n_intervals),
                f"{len(t_ours)}/{len(paths)}",
                f"{1e6 * np.median(t_ours):.1f}",
                f"{1e3 * np.median(t_stock):.2f}",
                f"{np.median(ratio):.0f}",
                f"{np.min(ratio):.0f}",
                f"{np.max(d_one):.1e}",
                f"{np.max(d_two_rows):.1e}",
                f"{np.max(d_two_stock):.1e}",
            ]
        )
        if n_fail:
            print(f"  N={n_int}: {n_fail} path(s) could not be timed by one of the methods")
    print_table(
        f"1. Evaluation speed per path (K={SPEED_N_VIA}; per pair the straight line and "
        f"{SPEED_PERTURBED} perturbed paths, offsets ~{OFFSET_SCALE_RAD} rad, tangent offsets "
        f"~{TANGENT_SCALE}; median of {repeats} repeats per path, medians over paths)",
        [
            "N",
            "stages",
            "paths",
            "ours [us]",
            "stock [ms]",
            "stock/ours [-]",
            "min ratio [-]",
            "max|d| 1-sided vs stock [-]",
            "max|d| ours vs time_path [-]",
            "max|d| 2-sided vs stock [-]",
        ],
        rows,
    )
    print(
        "  ours = PathTimer.time_knots (two-sided rows); stock = toppra TOPPRA with "
        "JointTorqueConstraint (Interpolation, pinocchio.rnea) + JointVelocityConstraint, "
        "seidel, ParametrizeConstAccel, same gridpoints; 1-sided = our pass on "
        "discretize(one_sided=True); the last column is the effect of the two-sided knot rows."
    )


# --------------------------------------------------------------------------------------------
# 2. Capture


@dataclass(frozen=True, slots=True)
class FreeEntry:
    """Free-path optimum of one pair."""

    duration_s: float
    success: bool
    status: str
    wall_s: float


def _cache_key(robot: Robot, qa: FloatArray, qb: FloatArray) -> str:
    vals = ",".join(f"{v:.12g}" for v in np.concatenate([qa, qb]))
    return f"{robot.name}|N={FREE_INTERVALS}|{vals}"


def free_times(robot: Robot, pairs: Sequence[Pair], cache_path: Path | None) -> list[FreeEntry]:
    """T_free of every pair (IPOPT, bounds = the robot's limits), cached in ``cache_path``."""
    cache: dict[str, Any] = {}
    if cache_path is not None and cache_path.exists():
        try:
            cache = json.loads(cache_path.read_text("utf-8"))
        except (OSError, ValueError):
            cache = {}
    out: list[FreeEntry] = []
    dirty = False
    for qa, qb in pairs:
        key = _cache_key(robot, qa, qb)
        if key not in cache:
            t0 = time.perf_counter()
            res = free_path_time(
                robot.model,
                qa,
                qb,
                tau_max=robot.tau_upper,
                v_max=robot.v_upper,
                q_lower=robot.q_lower,
                q_upper=robot.q_upper,
                n_intervals=FREE_INTERVALS,
            )
            cache[key] = {
                "duration_s": float(res.duration_s),
                "success": bool(res.success),
                "status": res.status,
                "wall_s": time.perf_counter() - t0,
            }
            dirty = True
        out.append(FreeEntry(**cache[key]))
    if dirty and cache_path is not None:
        cache_path.parent.mkdir(parents=True, exist_ok=True)
        cache_path.write_text(json.dumps(cache, indent=1), "utf-8")
    return out


def bench_capture(
    robot: Robot,
    pairs: Sequence[Pair],
    free: Sequence[FreeEntry],
    n_vias: Sequence[int],
    budgets: Sequence[int],
) -> dict[tuple[int, int], list[TransferResult]]:
    """Table 2: capture of the free-path gain per (K, budget); returns the results."""
    t_line = [
        optimize_transfer(robot, qa, qb, TransferParams(optimizer="none")).duration_s
        for qa, qb in pairs
    ]
    gains = [
        (tl - f.duration_s) / tl if f.success else math.nan
        for tl, f in zip(t_line, free, strict=True)
    ]
    usable = [i for i, g in enumerate(gains) if math.isfinite(g) and g >= MIN_GAIN]
    n_failed = sum(not f.success for f in free)
    n_no_gain = len(pairs) - len(usable) - n_failed

    results: dict[tuple[int, int], list[TransferResult]] = {}
    rows = []
    bad: list[str] = []
    max_tau, max_vel = 0.0, 0.0
    for k in n_vias:
        for budget in budgets:
            params = TransferParams(n_via=k, max_evaluations=budget)
            res = [optimize_transfer(robot, qa, qb, params) for qa, qb in pairs]
            results[(k, budget)] = res
            for i, r in enumerate(res):
                ver = r.timing.verification
                if ver is None or not ver.ok or not r.duration_s <= t_line[i] * (1 + 1e-12):
                    bad.append(f"pair {i} K={k} budget={budget}")
                if ver is not None:
                    max_tau = max(max_tau, ver.max_torque_ratio)
                    max_vel = max(max_vel, ver.max_velocity_ratio)
            cap = np.array(
                [(t_line[i] - res[i].duration_s) / (t_line[i] - free[i].duration_s) for i in usable]
            )
            wall = np.array([r.wall_time_s for r in res])
            rows.append(
                [
                    str(k),
                    str(budget),
                    *(
                        (
                            f"{np.median(cap):.3f}",
                            f"{np.percentile(cap, 25):.3f}",
                            f"{np.min(cap):.3f}",
                        )
                        if cap.size
                        else ("-", "-", "-")
                    ),
                    f"{np.median(wall):.3f}",
                    f"{np.max(wall):.3f}",
                ]
            )

    g = np.array([gains[i] for i in range(len(pairs)) if math.isfinite(gains[i])])
    free_wall = np.array([f.wall_s for f in free])
    print(
        f"\n2. Capture = (T_line - T_opt) / (T_line - T_free) over {len(usable)} of "
        f"{len(pairs)} pairs: {n_no_gain} skipped with gain < {100 * MIN_GAIN:.1f} % "
        f"(no gain to capture), {n_failed} skipped with a failed free-path solve"
    )
    print(
        f"  T_line: straight line on the final grid (optimizer='none'); T_free: "
        f"free_path_time, {FREE_INTERVALS} intervals; its call wall time when first computed: "
        f"median {np.median(free_wall):.2f} s, max {np.max(free_wall):.2f} s"
    )
    if g.size:
        print(
            f"  gain (T_line - T_free) / T_line: median {100 * np.median(g):.2f} %, "
            f"max {100 * np.max(g):.2f} %, min {100 * np.min(g):.2f} %"
        )
    print_table(
        "  capture per configuration (capture over usable pairs; wall over all pairs)",
        [
            "K",
            "budget [evals]",
            "median capture [-]",
            "p25 capture [-]",
            "min capture [-]",
            "median wall [s]",
            "max wall [s]",
        ],
        rows,
    )
    n_res = sum(len(v) for v in results.values())
    status = "all ok" if not bad else f"{len(bad)} FAILED: {', '.join(bad[:10])}"
    print(f"  checks over {n_res} results (verification.ok and T_opt <= T_line): {status}")
    print(
        f"  max torque ratio {max_tau:.6f} [-], max velocity ratio {max_vel:.6f} [-] "
        f"(verification at 1 ms)"
    )

    key = CONVERGENCE_CONFIG if CONVERGENCE_CONFIG in results else next(iter(results))
    per_pair = []
    for i, (tl, f) in enumerate(zip(t_line, free, strict=True)):
        t_opt = results[key][i].duration_s
        per_pair.append(
            [
                str(i),
                f"{tl:.4f}",
                f"{f.duration_s:.4f}" if f.success else f"({f.status})",
                f"{100 * gains[i]:.2f}" if math.isfinite(gains[i]) else "-",
                f"{t_opt:.4f}",
                f"{(tl - t_opt) / (tl - f.duration_s):.3f}" if i in usable else "skipped",
            ]
        )
    print_table(
        f"  per pair (T_opt at K={key[0]}, budget {key[1]})",
        ["pair", "T_line [s]", "T_free [s]", "gain [%]", "T_opt [s]", "capture [-]"],
        per_pair,
    )
    return results


# --------------------------------------------------------------------------------------------
# 3. Convergence


def bench_convergence(robot: Robot, results: Sequence[TransferResult], k: int, budget: int) -> None:
    """Table 3: reported duration against the same path on a 4000-stage grid."""
    params = TimingParams(n_intervals=CONVERGENCE_INTERVALS)
    timer = PathTimer(robot, k, params)
    diffs = []
    for r in results:
        fine = time_path(robot, r.path, params, timer=timer, verify=False)
        diffs.append(rel_diff(r.duration_s, fine.duration_s))
    d = np.array(diffs)
    print_table(
        f"3. Convergence: (T_reported - T_fine) / T_fine, K={k}, budget {budget}, "
        f"T_fine = time_path at n_intervals={CONVERGENCE_INTERVALS} ({timer.n_intervals} "
        f"stages), {len(d)} pairs",
        ["median [-]", "max [-]", "min [-]", "max |.| [-]"],
        [
            [
                f"{np.median(d):.2e}",
                f"{np.max(d):.2e}",
                f"{np.min(d):.2e}",
                f"{np.max(np.abs(d)):.2e}",
            ]
        ],
    )


# --------------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit code (1 when a result fails its checks)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=20, help="number of random pairs")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the pairs")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"K in {N_VIA_GRID_QUICK}, budgets {BUDGET_GRID_QUICK}, fewer timing repeats",
    )
    parser.add_argument(
        "--free-cache",
        type=Path,
        default=DEFAULT_FREE_CACHE,
        help="JSON cache of T_free results ('' to disable)",
    )
    args = parser.parse_args(argv)
    if args.pairs < 1:
        parser.error("--pairs must be >= 1")

    logging.getLogger("toppra").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    t_start = time.perf_counter()
    robot = load_builtin_robot(ROBOT_NAME)
    pairs = sample_pairs(robot, args.pairs, np.random.default_rng(args.seed))
    n_vias = N_VIA_GRID_QUICK if args.quick else N_VIA_GRID
    budgets = BUDGET_GRID_QUICK if args.quick else BUDGET_GRID
    print(
        f"robot {robot.name} ({robot.dof} dof), {args.pairs} pairs within "
        f"{100 * LIMIT_FRACTION:.0f} % of the position limits, seed {args.seed}"
        f"{', quick' if args.quick else ''}"
    )

    bench_speed(robot, pairs, args.seed, SPEED_REPEATS_QUICK if args.quick else SPEED_REPEATS)

    cache = args.free_cache if str(args.free_cache) else None
    free = free_times(robot, pairs, cache)
    qa, qb = pairs[0]
    optimize_transfer(robot, qa, qb, TransferParams(n_via=n_vias[0], max_evaluations=20))  # warm
    results = bench_capture(robot, pairs, free, n_vias, budgets)

    k, budget = CONVERGENCE_CONFIG
    conv = results.get(CONVERGENCE_CONFIG)
    if conv is None:
        params = TransferParams(n_via=k, max_evaluations=budget)
        conv = [optimize_transfer(robot, a, b, params) for a, b in pairs]
    bench_convergence(robot, conv, k, budget)
    print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s")
    ok = all(
        r.timing.verification is not None
        and r.timing.verification.ok
        and r.duration_s <= r.line_duration_s
        for v in results.values()
        for r in v
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
