"""Benchmark of full-pose IK (planner.kinematics.pose_ik) on example-robot-data's UR5 (and a Panda).

Run as a script (no pytest needed)::

    python -m tests.benchmarks.bench_pose_ik [--points 40] [--step 30] [--seed 0] [--repeat 3]

The task is a curved panel in front of the UR5 (a cylindrical patch of radius 0.5 m, holes at
least 3 cm apart, drawn by ``--seed``), the tool's z-axis into the surface (along the inward
normal), spin free and sampled every ``--step`` degrees. It prints, for the batched
:func:`solve_poses` (best of ``--repeat`` runs) and for one :func:`solve_pose_ik` call per point:

* the wall time, per task and per pose (a pose = one point at one spin sample), and the CPU time
  of the batched runs (the machine may be shared);
* the solutions per pose (configurations modulo 2π, and with every in-limit ±2π copy), the
  candidates per point (reachable branch × spin sample pairs);
* the largest position and axis errors of all solutions (pinocchio FK, as reported);
* completeness: solutions missing or extra against the closed-form UR IK of
  tests/planner/kinematics/test_pose_ik.py, at every pose;

then the same timing for a 7-DOF Panda (a sample of solutions, at most
``max_redundant_solutions`` per spin sample).
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from planner import load_robot
from planner.kinematics.pose_ik import solve_pose_ik, solve_poses
from planner.kinematics.pose_target import PoseIKParams, PoseTarget
from planner.kinematics.tool import forward_pose
from tests.helpers import vendor_urdf
from tests.planner.kinematics.test_pose_ik import PANDA, PANDA_ARM, UR5, _closed_form, _wrap


def panel(n: int, seed: int) -> list[PoseTarget]:
    """n holes on a cylindrical patch (axis along base y, radius 0.5 m, apex at x = 0.45 m,
    z = 0.05 m, bulging up), at least 3 cm apart; tool axis along the inward normal."""
    rng = np.random.default_rng(seed)
    radius, cx, cz = 0.5, 0.45, 0.05 - 0.5
    pts: list[np.ndarray] = []
    out: list[PoseTarget] = []
    while len(out) < n:
        phi = rng.uniform(-0.35, 0.35)  # rad about the cylinder axis
        y = rng.uniform(-0.3, 0.3)
        normal = np.array([math.sin(phi), 0.0, math.cos(phi)])
        p = np.array([cx, y, cz]) + radius * normal
        if any(np.linalg.norm(p - q) < 0.03 for q in pts):
            continue
        pts.append(p)
        out.append(PoseTarget(p, -normal))
    return out


def _stats(results: Any) -> dict[str, float]:
    fam_per_pose, sol_per_pose, cand = [], [], []
    ep = ea = 0.0
    for r in results:
        s = len(r.spin_samples_deg)
        fam_per_pose.append(r.n_configurations / s)
        sol_per_pose.append(len(r.q) / s)
        cand.append(r.n_candidates)
        if len(r.q):
            ep = max(ep, float(r.position_error_m.max()))
            ea = max(ea, float(r.axis_error_deg.max()))
    return {
        "configs_per_pose": float(np.mean(fam_per_pose)),
        "solutions_per_pose": float(np.mean(sol_per_pose)),
        "candidates_min": float(min(cand)),
        "candidates_mean": float(np.mean(cand)),
        "candidates_max": float(max(cand)),
        "max_position_error_m": ep,
        "max_axis_error_deg": ea,
    }


def _completeness(targets: list[PoseTarget], results: Any) -> tuple[int, int, int]:
    """(closed-form solutions, missing, extra) over every pose."""
    total = missing = extra = 0
    for t, r in zip(targets, results, strict=True):
        for spin in r.spin_samples_deg:
            cf = [q for q, _ in _closed_form(t, float(spin))]
            fams: dict[int, np.ndarray] = {}
            for k in r.at_spin(float(spin)):
                fams.setdefault(int(r.family[k]), r.q[k])
            mine = list(fams.values())
            total += len(cf)
            missing += sum(not any(np.max(np.abs(_wrap(q - m))) < 1e-5 for m in mine) for q in cf)
            extra += max(0, len(mine) - len(cf))
    return total, missing, extra


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--step", type=float, default=30.0, help="spin step, deg")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    params = PoseIKParams(spin_step_deg=args.step)
    ur5 = load_robot(vendor_urdf(UR5), tool_frame="tool0")
    targets = panel(args.points, args.seed)
    n_poses = sum(len(t.spin_samples_deg(args.step)) for t in targets)
    print(f"UR5 (6 joints, tool0), {args.points}-hole curved panel, spin every {args.step:g}°: ")
    print(f"{n_poses} poses")
    times, cpus = [], []
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_poses(ur5, targets, params=params)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    t_batch = min(times)
    t0 = time.perf_counter()
    single = [solve_pose_ik(ur5, t, params) for t in targets]
    t_single = time.perf_counter() - t0
    st = _stats(res)
    total, missing, extra = _completeness(targets, res)
    print(f"{'':28s}{'batched':>12s}{'per point':>12s}")
    print(f"{'wall time, s':28s}{t_batch:12.3f}{t_single:12.3f}")
    print(f"{'per pose, ms':28s}{1e3 * t_batch / n_poses:12.3f}{1e3 * t_single / n_poses:12.3f}")
    print(f"(batched runs: {', '.join(f'{x:.3f}' for x in times)} s wall, ", end="")
    print(f"{', '.join(f'{x:.3f}' for x in cpus)} s CPU)")
    print(f"configurations per pose (mod 2π): {st['configs_per_pose']:.2f}")
    print(f"solutions per pose (with ±2π copies): {st['solutions_per_pose']:.1f}")
    print(
        f"candidates per point (branch × spin): min {st['candidates_min']:.0f}, "
        f"mean {st['candidates_mean']:.1f}, max {st['candidates_max']:.0f}"
    )
    print(
        f"largest errors: position {st['max_position_error_m']:.2e} m, "
        f"axis {st['max_axis_error_deg']:.2e}°"
    )
    print(f"closed-form solutions {total}: missing {missing}, extra {extra}")
    same = sum(a.n_candidates == b.n_candidates for a, b in zip(res, single, strict=True))
    print(f"per-point solve finds the same candidate count at {same}/{len(targets)} points")

    # Random reachable poses, not filtered for genericity (some lie near singularities).
    rng = np.random.default_rng(args.seed)
    rtargets = []
    for _ in range(args.points):
        R, p = forward_pose(ur5, rng.uniform(-math.pi, math.pi, 6))
        rtargets.append(PoseTarget(p, R[:, 2]))
    t0 = time.perf_counter()
    rres = solve_poses(ur5, rtargets, params=params)
    t_r = time.perf_counter() - t0
    total, missing, extra = _completeness(rtargets, rres)
    bad_pts = sum(_completeness([t], [r])[1] > 0 for t, r in zip(rtargets, rres, strict=True))
    sr = _stats(rres)
    print(
        f"\n{args.points} random reachable UR5 poses (unfiltered) × spins: {t_r:.3f} s, "
        f"{sr['configs_per_pose']:.2f} configurations per pose; closed-form solutions {total}: "
        f"missing {missing}, extra {extra} (at {bad_pts} points); largest errors "
        f"{sr['max_position_error_m']:.1e} m, {sr['max_axis_error_deg']:.1e}°"
    )

    panda = load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM, tool_frame="panda_hand")
    rng = np.random.default_rng(args.seed)
    ptargets = []
    for _ in range(10):
        q = panda.q_lower + rng.random(7) * (panda.q_upper - panda.q_lower)
        R, p = forward_pose(panda, q)
        ptargets.append(PoseTarget(p, R[:, 2]))
    t0 = time.perf_counter()
    pres = solve_poses(panda, ptargets, params=params)
    t_p = time.perf_counter() - t0
    n_pp = sum(len(r.spin_samples_deg) for r in pres)
    sp = _stats(pres)
    print(
        f"\nPanda (7 joints, a sample): 10 random poses × {n_pp // 10} spins in {t_p:.3f} s "
        f"({1e3 * t_p / n_pp:.2f} ms per pose), {sp['configs_per_pose']:.1f} configurations "
        f"per pose, candidates per point {sp['candidates_mean']:.1f}, largest errors "
        f"{sp['max_position_error_m']:.1e} m, {sp['max_axis_error_deg']:.1e}°"
    )


if __name__ == "__main__":
    main()
