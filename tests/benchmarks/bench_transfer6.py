"""Six-axis benchmark of path timing and transfer search: the UR5 of example-robot-data.

Run as a script (no pytest needed)::

    python tests/benchmarks/bench_transfer6.py [--pairs 24] [--seed 0] [--quick]

The UR5 (``ur_description/urdf/ur5_robot.urdf`` of example-robot-data) is loaded with
:func:`planner.kinematics.robot.load_robot` and all six joints active. Its URDF limits: effort 150
N·m (shoulder pan, shoulder lift, elbow) and 28 N·m (the three wrists), velocity 3.15 rad/s and
3.2 rad/s (~π rad/s, the UR5 data sheet's 180 °/s), positions ±2π (elbow ±π), no armature,
no friction.

Pairs are seeded random configurations in a work box in front of the robot with the tool
pointing roughly down (shoulder pan within ±1.2 rad, the arm raised and bent, wrist 1 near
``-π/2 - q2 - q3``, wrist 2 near ``-π/2``, wrist 3 within ±1.5 rad): the kind of configurations
a drilling plate in front of the robot produces. The tables:

1. **Evaluation speed** per path at 6 DOF: :meth:`PathTimer.time_knots` against stock toppra,
   as in ``bench_transfer.py`` (same paths and grids; one-sided agreement to ~1e-8).
2. **Which limits bind**: per joint, the largest torque and velocity ratios of the straight line
   and of the optimized transfer (verification at 1 ms).
3. **Capture** of the free-path gain ``(T_line - T_opt) / (T_line - T_free)`` and wall time per
   pair for each search method (:attr:`TransferParams.optimizer`) and budget.
4. **Warm start**: a pair's search seeded from the solution of a nearby pair (evaluations to
   reach the cold search's result, and the final quality at equal budget).

``T_free`` results are cached in a JSON file (``--free-cache``) keyed by robot, grid and pair.

5. **Warm start from the reverse transfer** on robots with friction (not time-reversible, so
   both directions of a pair are searched): the second direction searched from the first one's
   solution played backwards, with a share of the budget, against its own cold search. This is
   the rule of :func:`planner.matrix.fill.fill_transfer_matrix` (``WARM_REVERSE_BUDGET_DIVISOR``).

Warm start and determinism. Table 4 shows the saving from a neighbour is real (within ~0.05 rad
per joint, 150 evaluations reach the cold 600-evaluation result), but a warm start taken from
whichever nearby pair happens to be done already would make a pair's outcome depend on the
order of computation (another job's pairs in the store, a resume after a kill, the executor's
scheduling), so equal content keys would no longer give equal outcomes. The reverse transfer
of table 5 is a function of the pair's own content, so the matrix uses that one.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planner import Robot, TransferParams, TransferResult, optimize_transfer
from planner.kinematics.robot import load_robot
from planner.timing.timer import sample_with_torques
from planner.types import FloatArray

try:
    from tests.benchmarks.bench_transfer import (
        FreeEntry,
        bench_speed,
        free_times,
        print_table,
    )
    from tests.benchmarks.bench_transfer import sample_pairs as sample_pairs3
except ImportError:  # run as a script
    from bench_transfer import (  # type: ignore[import-not-found,no-redef]
        FreeEntry,
        bench_speed,
        free_times,
        print_table,
    )
    from bench_transfer import sample_pairs as sample_pairs3  # type: ignore[import-not-found,no-redef]

UR5_URDF_REL = "ur_description/urdf/ur5_robot.urdf"
DEFAULT_FREE_CACHE = Path("/tmp/bench/free_cache6.json")
MIN_GAIN = 0.005

Pair = tuple[FloatArray, FloatArray]


def ur5_urdf_path() -> Path:
    """Path of the UR5 URDF of example-robot-data (the python module, else its data files)."""
    try:
        import example_robot_data  # type: ignore[import-not-found]

        return Path(example_robot_data.getModelPath(UR5_URDF_REL)) / UR5_URDF_REL
    except ImportError:
        import importlib.metadata

        dist = importlib.metadata.distribution("example-robot-data")
        for f in dist.files or []:
            if str(f).endswith(f"robots/{UR5_URDF_REL}"):
                return Path(str(dist.locate_file(f)))
        raise FileNotFoundError(UR5_URDF_REL) from None


def load_ur5() -> Robot:
    """The UR5 with its six joints active."""
    return load_robot(ur5_urdf_path())


def sample_configuration(rng: np.random.Generator) -> FloatArray:
    """One configuration in the work box of the module docstring, rad."""
    q1 = rng.uniform(-1.2, 1.2)
    q2 = rng.uniform(-2.0, -0.9)
    q3 = rng.uniform(0.8, 2.2)
    q4 = -0.5 * math.pi - q2 - q3 + rng.uniform(-0.4, 0.4)
    q5 = -0.5 * math.pi + rng.uniform(-0.4, 0.4)
    q6 = rng.uniform(-1.5, 1.5)
    return np.array([q1, q2, q3, q4, q5, q6])


def sample_pairs(n_pairs: int, seed: int) -> list[Pair]:
    """``n_pairs`` seeded pairs of work-box configurations."""
    rng = np.random.default_rng(seed)
    return [(sample_configuration(rng), sample_configuration(rng)) for _ in range(n_pairs)]


# --------------------------------------------------------------------------------------------
# Search methods compared in table 3. "nelder-mead" is the library's optimize_transfer itself;
# the others share its objective (PathTimer.time_knots on the search grid, the line as
# fallback, the final answer timed and verified by toppra) and are benchmark-only.


class _Objective:
    """The search objective of :func:`planner.timing.transfer.optimize_transfer`, with a trace."""

    def __init__(self, robot: Robot, qa: FloatArray, qb: FloatArray, params: TransferParams):
        from planner import HermitePath, PathTimer, TimingParams

        self.k, self.n = params.n_via, robot.dof
        self.line = HermitePath(qa, qb, n_via=self.k)
        self.timer = PathTimer(robot, self.k, TimingParams(n_intervals=params.search_intervals))
        self.chord = qb - qa
        self.base = self.line.points
        self.points = self.base.copy()
        self.tangents = self.line.tangents.copy()
        self.n_off = self.k * self.n
        self.dim = self.n_off + (self.k + 2) * self.n
        self.steps = np.concatenate(
            [
                np.full(self.n_off, params.offset_step_rad),
                np.full(self.dim - self.n_off, params.tangent_step),
            ]
        )
        t_line = self.timer.time_knots(self.base, self.line.tangents)
        self.penalty = 3.0 * t_line
        self.best = (t_line, np.zeros(self.dim))
        self.evals = 1

    def __call__(self, x: FloatArray) -> float:
        self.evals += 1
        self.points[1:-1] = self.base[1:-1] + x[: self.n_off].reshape(self.k, self.n)
        self.tangents[:] = self.chord + x[self.n_off :].reshape(self.k + 2, self.n)
        val = self.timer.time_knots(self.points, self.tangents)
        if not math.isfinite(val):
            return self.penalty
        if val < self.best[0]:
            self.best = (val, x.copy())
        return val


def _finish(
    robot: Robot, qa: FloatArray, qb: FloatArray, params: TransferParams, obj: _Objective, t0: float
) -> tuple[float, float, int]:
    """(duration s, wall s, evaluations): the best point timed by toppra, the line fallback."""
    from planner import HermitePath, PathTimer, time_path

    timer = PathTimer(robot, params.n_via, params.timing)
    line = time_path(robot, obj.line, params.timing, timer=timer).duration_s
    x = obj.best[1]
    dur = line
    if x.any():
        cand = time_path(
            robot,
            HermitePath.from_vector(qa, qb, x, params.n_via, free_tangents=True),
            params.timing,
            timer=timer,
        )
        if cand.ok and cand.duration_s < line:
            dur = cand.duration_s
    return dur, time.perf_counter() - t0, obj.evals


def search_restarts(
    robot: Robot, qa: FloatArray, qb: FloatArray, params: TransferParams, chunk: int
) -> tuple[float, float, int]:
    """Nelder-Mead restarted every ``chunk`` evaluations from the best point, steps halved."""
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    obj = _Objective(robot, qa, qb, params)
    scale = 1.0
    while obj.evals < params.max_evaluations:
        x0 = obj.best[1].copy()
        budget = min(chunk, params.max_evaluations - obj.evals)
        simplex = np.vstack([x0, x0 + np.diag(obj.steps * scale)])
        minimize(
            obj,
            x0,
            method="Nelder-Mead",
            options={"initial_simplex": simplex, "maxfev": budget, "adaptive": True},
        )
        scale *= 0.5
    return _finish(robot, qa, qb, params, obj, t0)


def search_cmaes(
    robot: Robot, qa: FloatArray, qb: FloatArray, params: TransferParams, sigma: float
) -> tuple[float, float, int]:
    """CMA-ES (the ``cmaes`` package, fixed seed) in coordinates scaled by the NM steps."""
    from cmaes import CMA

    t0 = time.perf_counter()
    obj = _Objective(robot, qa, qb, params)
    opt = CMA(mean=np.zeros(obj.dim), sigma=sigma, seed=1)
    while obj.evals + opt.population_size <= params.max_evaluations:
        told = []
        for _ in range(opt.population_size):
            y = opt.ask()
            told.append((y, obj(obj.steps * y)))
        opt.tell(told)
    return _finish(robot, qa, qb, params, obj, t0)


def search_nelder_mead(
    robot: Robot,
    qa: FloatArray,
    qb: FloatArray,
    params: TransferParams,
    initial: FloatArray | None = None,
) -> tuple[float, float, int, TransferResult]:
    """The library's search (``params.optimizer``): (duration s, wall s, evaluations, result)."""
    res = optimize_transfer(robot, qa, qb, params, initial=initial)
    return res.duration_s, res.wall_time_s, res.evaluations, res


# --------------------------------------------------------------------------------------------
# 2. Which limits bind


def limit_ratios(robot: Robot, res: TransferResult) -> tuple[FloatArray, FloatArray]:
    """Per joint, the largest |tau| / tau_max and |qd| / v_max along the trajectory (1 ms)."""
    traj = res.timing.trajectory
    assert traj is not None
    smp = sample_with_torques(robot, traj, 1e-3)
    assert smp.tau is not None
    tau = np.max(np.abs(smp.tau), axis=0) / robot.tau_upper
    vel = np.max(np.abs(smp.qd), axis=0) / robot.v_upper
    return tau, vel


def bench_limits(robot: Robot, pairs: Sequence[Pair], params: TransferParams) -> None:
    """Table 2: per joint, how often torque and velocity limits bind (ratio >= 0.99)."""
    names = ["pan", "lift", "elbow", "wrist1", "wrist2", "wrist3"][: robot.dof]
    line_p = TransferParams(optimizer="none")
    rows = []
    acc = {k: [] for k in ("lt", "lv", "ot", "ov")}
    for qa, qb in pairs:
        lt, lv = limit_ratios(robot, optimize_transfer(robot, qa, qb, line_p))
        ot, ov = limit_ratios(robot, optimize_transfer(robot, qa, qb, params))
        for key, val in zip(("lt", "lv", "ot", "ov"), (lt, lv, ot, ov), strict=True):
            acc[key].append(val)
    arr = {k: np.array(v) for k, v in acc.items()}
    for j, name in enumerate(names):
        rows.append(
            [
                name,
                f"{robot.tau_upper[j]:.0f}",
                f"{robot.v_upper[j]:.2f}",
                *(f"{100 * np.mean(arr[k][:, j] >= 0.99):.0f}" for k in ("lt", "lv", "ot", "ov")),
                f"{np.median(arr['ot'][:, j]):.2f}",
                f"{np.median(arr['ov'][:, j]):.2f}",
            ]
        )
    print_table(
        f"2. Binding limits over {len(pairs)} pairs: share of pairs in which the joint's torque "
        f"or velocity reaches >= 99 % of its limit somewhere (line / optimized, K="
        f"{params.n_via}, budget {params.max_evaluations})",
        [
            "joint",
            "effort [N m]",
            "velocity [rad/s]",
            "line tau [%]",
            "line vel [%]",
            "opt tau [%]",
            "opt vel [%]",
            "opt median tau ratio [-]",
            "opt median vel ratio [-]",
        ],
        rows,
    )


# --------------------------------------------------------------------------------------------
# 3. Capture per search method


def bench_capture6(
    robot: Robot,
    pairs: Sequence[Pair],
    free: Sequence[FreeEntry | None],
    configs: Sequence[tuple[str, str, int, int]],
) -> None:
    """Table 3: capture and wall time per pair for each (label, method, K, budget)."""
    t_line = [
        optimize_transfer(robot, qa, qb, TransferParams(optimizer="none")).duration_s
        for qa, qb in pairs
    ]
    usable = [
        i
        for i, f in enumerate(free)
        if f is not None and f.success and (t_line[i] - f.duration_s) / t_line[i] >= MIN_GAIN
    ]
    gains = [(t_line[i] - free[i].duration_s) / t_line[i] for i in usable]  # type: ignore[union-attr]
    print(
        f"\n3. Capture = (T_line - T_opt) / (T_line - T_free), over {len(usable)} of "
        f"{len(pairs)} pairs (the others: no T_free yet, a failed free solve, or gain < "
        f"{100 * MIN_GAIN:.1f} %); free-path gain median {100 * np.median(gains):.2f} %, "
        f"min {100 * np.min(gains):.2f} %, max {100 * np.max(gains):.2f} %"
    )
    stock = StockToppraTimer(robot)
    rows = []
    for label, method, k, budget in configs:
        library = method in ("nelder-mead", "coarse-nelder-mead")
        params = TransferParams(
            n_via=k, max_evaluations=budget, optimizer=method if library else "nelder-mead"
        )
        caps, walls, cpus, evals = [], [], [], []
        for i in usable:
            qa, qb = pairs[i]
            c0 = time.process_time()
            if library:
                dur, wall, ev, _ = search_nelder_mead(robot, qa, qb, params)
            elif method.startswith("restarts"):
                dur, wall, ev = search_restarts(robot, qa, qb, params, int(method[8:]))
            else:
                dur, wall, ev = search_cmaes(robot, qa, qb, params, float(method[5:]))
            cpus.append(time.process_time() - c0)
            f = free[i]
            assert f is not None
            caps.append((t_line[i] - dur) / (t_line[i] - f.duration_s))
            walls.append(wall)
            evals.append(ev)
        # One stock toppra evaluation of the line in the same run, as the machine's yardstick.
        qa, qb = pairs[usable[0]]
        stock_s = stock.line_time_s(qa, qb)
        c = np.array(caps)
        rows.append(
            [
                label,
                str(k),
                f"{budget}" + (f" + {2 * budget} coarse" if method.startswith("coarse") else ""),
                f"{np.median(c):.3f}",
                f"{np.percentile(c, 25):.3f}",
                f"{np.min(c):.3f}",
                f"{np.median(walls):.3f}",
                f"{np.max(walls):.3f}",
                f"{np.median(cpus):.3f}",
                f"{np.max(cpus):.3f}",
                f"{np.median(walls) / stock_s:.0f}",
                f"{int(np.median(evals))}",
            ]
        )
    print_table(
        "  per method (wall = whole optimize_transfer call incl. final toppra timing and "
        "verification; CPU = its process time, less sensitive than wall to a shared machine's "
        "load; 'stock evals' = median wall / one stock-toppra path evaluation measured in the "
        "same run, a load-independent size of the wall time)",
        [
            "method",
            "K",
            "budget [evals]",
            "median capture [-]",
            "p25 [-]",
            "min [-]",
            "median wall [s]",
            "max wall [s]",
            "median CPU [s]",
            "max CPU [s]",
            "wall [stock evals]",
            "evals",
        ],
        rows,
    )


class StockToppraTimer:
    """Median wall time of one stock toppra evaluation (the yardstick of table 3)."""

    def __init__(self, robot: Robot) -> None:
        try:
            from tests.benchmarks.bench_transfer import StockToppra
        except ImportError:
            from bench_transfer import StockToppra  # type: ignore[import-not-found,no-redef]
        self._stock = StockToppra(robot)

    def line_time_s(self, qa: FloatArray, qb: FloatArray) -> float:
        from planner import HermitePath

        path = HermitePath(qa, qb, n_via=1)
        grid = np.linspace(0.0, 1.0, 121)
        out = []
        for _ in range(5):
            t0 = time.perf_counter()
            self._stock.duration(path, grid)
            out.append(time.perf_counter() - t0)
        return float(np.median(out))


# --------------------------------------------------------------------------------------------
# 4. Warm start


def bench_warm(
    robot: Robot, pairs: Sequence[Pair], seed: int, sigmas: Sequence[float], budgets: Sequence[int]
) -> None:
    """Table 4: search seeded from a nearby pair's solution against the cold search.

    For each pair (q_a, q_b) a neighbour (q_a + d_a, q_b + d_b), d ~ N(0, sigma) per joint, is
    solved cold at the reference budget; the pair is then solved cold and warm (``initial`` =
    the neighbour's parameters) at each budget. Quality = the gain over the line as a share of
    the cold search's gain at the largest budget.
    """
    rng = np.random.default_rng((seed, 4))
    ref_budget = max(budgets)
    rows = []
    for sigma in sigmas:
        share: dict[tuple[str, int], list[float]] = {}
        for qa, qb in pairs:
            da, db = rng.normal(0.0, sigma, robot.dof), rng.normal(0.0, sigma, robot.dof)
            na = np.clip(qa + da, robot.q_lower, robot.q_upper)
            nb = np.clip(qb + db, robot.q_lower, robot.q_upper)
            near = optimize_transfer(robot, na, nb, TransferParams(max_evaluations=ref_budget))
            ref = None
            runs = {}
            for budget in budgets:
                p = TransferParams(max_evaluations=budget)
                runs[("cold", budget)] = optimize_transfer(robot, qa, qb, p)
                runs[("warm", budget)] = optimize_transfer(robot, qa, qb, p, initial=near.params)
            ref = runs[("cold", ref_budget)]
            gain = ref.line_duration_s - ref.duration_s
            if gain <= 1e-9 * ref.line_duration_s:
                continue
            for key, r in runs.items():
                share.setdefault(key, []).append((r.line_duration_s - r.duration_s) / gain)
        for budget in budgets:
            c, w = np.array(share[("cold", budget)]), np.array(share[("warm", budget)])
            rows.append(
                [
                    f"{sigma:.2f}",
                    str(budget),
                    str(len(c)),
                    f"{np.median(c):.3f}",
                    f"{np.median(w):.3f}",
                    f"{np.percentile(w, 25):.3f}",
                    f"{100 * np.mean(w >= 1.0 - 1e-9):.0f}",
                ]
            )
    print_table(
        f"4. Warm start from a nearby pair (neighbour solved cold at {ref_budget} evals); "
        f"share of the cold {ref_budget}-eval gain over the line reached",
        [
            "sigma [rad]",
            "budget [evals]",
            "pairs",
            "cold median [-]",
            "warm median [-]",
            "warm p25 [-]",
            "warm >= cold@ref [% pairs]",
        ],
        rows,
    )


# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# 5. Warm start from the reverse transfer (robots with friction)


def with_friction(robot_name: str) -> Robot:
    """A built-in robot with Coulomb friction at 8 % of each joint's effort and viscous
    friction reaching 5 % of it at full speed: not time-reversible, so both directions of a
    pair are searched."""
    from planner.kinematics.robot import load_builtin_robot

    base = load_builtin_robot(robot_name)
    limits = {
        name: {
            "friction": float(0.08 * base.tau_upper[j]),
            "damping": float(0.05 * base.tau_upper[j] / base.v_upper[j]),
        }
        for j, name in enumerate(base.joint_names)
    }
    return load_builtin_robot(robot_name, limits=limits)


def bench_warm_reverse(
    robot: Robot, pairs: Sequence[Pair], divisors: Sequence[int] = (6, 3, 2, 1)
) -> None:
    """Table 5: the second direction of a pair searched from the first one's solution played
    backwards with max_evaluations / d, against its own cold search (the fill's rule)."""
    from dataclasses import replace

    from planner.matrix.fill import _search, searched_cold

    params = TransferParams()
    rows_raw = []
    asym = []
    for qa, qb in pairs:
        a, b = (qa, qb) if searched_cold(qa, qb) else (qb, qa)
        first = _search(robot, a, b, params, None)
        cold = _search(robot, b, a, params, None)
        asym.append(100 * (cold.duration_s - first.duration_s) / first.duration_s)
        init = first.path(a, b).reversed().to_vector(free_tangents=True)
        row = [cold.duration_s, cold.evaluations]
        for d in divisors:
            w = optimize_transfer(
                robot, b, a, replace(params, max_evaluations=params.max_evaluations // d),
                initial=init,
            )  # fmt: skip
            row += [w.duration_s, w.evaluations]
        rows_raw.append(row)
    r = np.array(rows_raw)
    rows = []
    for k, d in enumerate(divisors):
        rel = 100 * (r[:, 2 + 2 * k] - r[:, 0]) / r[:, 0]
        rows.append(
            [
                f"1/{d}",
                f"{int(np.median(r[:, 3 + 2 * k]))} of {int(np.median(r[:, 1]))}",
                f"{np.median(rel):+.3f}",
                f"{np.mean(rel):+.3f}",
                f"{np.max(rel):+.3f}",
                f"{np.min(rel):+.3f}",
            ]
        )
    print_table(
        f"5. Warm start from the reverse transfer, {robot.name} with friction ({robot.dof} dof, "
        f"{len(pairs)} pairs; T_ji vs T_ij cold: median {np.median(asym):+.2f} %, max |.| "
        f"{np.max(np.abs(asym)):.2f} %): the warm search against the cold one",
        ["budget", "evaluations", "median [%]", "mean [%]", "max [%]", "min [%]"],
        rows,
    )


def load_free(robot: Robot, pairs: Sequence[Pair], caches: Sequence[Path], compute: bool):
    """T_free per pair from the JSON caches; computed (and cached in the first) if asked."""
    import json

    try:
        from tests.benchmarks.bench_transfer import _cache_key
    except ImportError:
        from bench_transfer import _cache_key  # type: ignore[import-not-found,no-redef]

    if compute:
        free_times(robot, pairs, caches[0])
    merged: dict[str, dict[str, object]] = {}
    for path in caches:
        if path.exists():
            merged.update(json.loads(path.read_text("utf-8")))
    out: list[FreeEntry | None] = []
    for qa, qb in pairs:
        entry = merged.get(_cache_key(robot, qa, qb))
        out.append(FreeEntry(**entry) if entry is not None else None)  # type: ignore[arg-type]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=24, help="number of random pairs")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the pairs")
    parser.add_argument("--quick", action="store_true", help="fewer methods and pairs")
    parser.add_argument(
        "--free-cache",
        type=Path,
        action="append",
        default=None,
        help=f"JSON cache(s) of T_free (default {DEFAULT_FREE_CACHE}); repeatable",
    )
    parser.add_argument(
        "--no-free-solve",
        action="store_true",
        help="use only cached T_free (pairs without one are left out of table 3)",
    )
    parser.add_argument("--skip", default="", help="comma-separated tables to skip (1,2,3,4,5)")
    args = parser.parse_args(argv)
    skip = {s for s in args.skip.split(",") if s}
    logging.getLogger("toppra").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    t_start = time.perf_counter()
    robot = load_ur5()
    pairs = sample_pairs(args.pairs, args.seed)
    print(
        f"robot {robot.name} ({robot.dof} dof) from {ur5_urdf_path().name}: effort "
        f"{robot.tau_upper.tolist()} N m, velocity {robot.v_upper.tolist()} rad/s; "
        f"{args.pairs} pairs, seed {args.seed}{', quick' if args.quick else ''}"
    )
    optimize_transfer(robot, *pairs[0], TransferParams(max_evaluations=20))  # compile / load
    if "1" not in skip:
        bench_speed(robot, pairs[: 4 if args.quick else 8], args.seed, 3 if args.quick else 5)
    if "2" not in skip:
        bench_limits(robot, pairs[: 8 if args.quick else 16], TransferParams())
    if "3" not in skip:
        caches = args.free_cache or [DEFAULT_FREE_CACHE]
        free = load_free(robot, pairs, caches, compute=not args.no_free_solve)
        configs: list[tuple[str, str, int, int, int]] = [
            ("nelder-mead", "nelder-mead", 1, 300),
            ("nelder-mead", "nelder-mead", 1, 600),
            ("nelder-mead", "nelder-mead", 1, 1000),
            ("nelder-mead", "nelder-mead", 2, 600),
            ("coarse-nelder-mead", "coarse-nelder-mead", 1, 300),
            ("coarse-nelder-mead", "coarse-nelder-mead", 1, 450),
            ("coarse-nelder-mead", "coarse-nelder-mead", 1, 600),
            ("NM restarts/200", "restarts200", 1, 600),
            ("CMA-ES s=1", "cmaes1.0", 1, 600),
            ("CMA-ES s=0.5", "cmaes0.5", 1, 600),
            ("CMA-ES s=1", "cmaes1.0", 1, 1000),
        ]
        if args.quick:
            configs = [c for c in configs if c[3] == 600 and c[2] == 1]
        bench_capture6(robot, pairs, free, configs)
    if "4" not in skip:
        bench_warm(
            robot,
            pairs[: 6 if args.quick else 10],
            args.seed,
            (0.02, 0.05, 0.15),
            (150, 300, 600),
        )
    if "5" not in skip:
        arm3 = with_friction("arm3")
        bench_warm_reverse(arm3, sample_pairs3(arm3, 20, np.random.default_rng(args.seed + 1)))
        bench_warm_reverse(with_friction("ur5"), sample_pairs(12, args.seed + 1))
    print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
