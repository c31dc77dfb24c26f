"""Full-pose inverse kinematics: tool position and approach axis, the spin about the axis sampled.

:func:`solve_pose_ik` returns every solution of one pose target
(:class:`~planner.kinematics.pose_target.PoseTarget`: a position, an approach axis, the spin free,
fixed or bounded, the axis exact or in a cone) — all branches, at every spin sample, every
in-limit ±2π copy — and :func:`solve_poses` solves a whole task at once (batched, far faster than
one target at a time) and raises :class:`~planner.exceptions.IKError` naming every unreachable
point. The targets, parameters and results are :mod:`planner.kinematics.pose_target`'s, the spin
conventions :mod:`planner.kinematics.spin`'s, the branch labels
:mod:`planner.kinematics.branches`'s; this module is the search.

Solver
------
The kinematic chain from the base to the tool frame is evaluated batched in numpy
(:class:`~planner.kinematics.chain.Chain`: forward kinematics and the 6×n Jacobian of many
configurations at once; checked against pinocchio when built), and every search is a batch of
damped least squares (Levenberg-Marquardt) runs on the pose residual ``[p* - p, log(R* Rᵀ)]``
(m, rad) with the error-scaled damping ``λ = μ‖e‖² + damping`` of both IKs (``μ`` x4 on a
rejected step, x0.1 down to 1e-3 on an accepted one; :mod:`planner.kinematics.solver`), step
rejection and stall test (8 steps). Runs from random seeds get ``max_iterations``, runs from a
nearby solution ``max_follow_iterations``; a run then still below 1e-4 gets 30 more with a fresh
damping (near a singularity an end point within the tolerance can otherwise be off the solution
by far more than its pose error says). A run's end point is a solution when its position error is at
most ``tol_m`` and its rotation error at most ``axis_tol_deg`` (so both the axis and the spin
meet it); every returned solution is checked again by pinocchio's forward kinematics.

* Arms with at most 6 joints (isolated solutions): runs are made without limits (revolute joints
  modulo 2π) and each solution is expanded into all its in-limit copies ``q_j + 2πk`` (UR joints
  spanning ±2π give two values each). Seeds: for each point, the caller's seeds and ``n_seeds``
  uniform seeds at its first spin sample, ``n_follow_seeds`` at the others; then, round after
  round, every new solution seeds the neighbouring spin samples of its point (continuation: the
  previous sample's solutions seed the next, both ways round a free spin; where the last joint's
  axis is the approach axis through the tool origin, as a UR's tool0 or a flange, with that
  joint turned by the spin step, which solves the next sample exactly) and, on 6-joint arms,
  its own sample with its wrist flip (``q₄+π, -q₅, q₆+π``) and elbow flip (``q₂+q₃, -q₃, q₄+q₃``)
  reflections; a solution near a fold (``σ_min < 1e-2 σ_max`` of its 6×n Jacobian) also seeds
  its second-order reflection across the fold (as :mod:`planner.kinematics.ik` does for 3 joints)
  and steps of ±0.25, ±0.5, ±1 rad along the fold's direction; until a round finds nothing new. A
  sample with no in-limit solution then gets runs projected onto the limits (as in
  :mod:`planner.kinematics.ik`), from the seeds and from its point's solutions at the other samples
  moved into the limits. Two end points of one branch within 0.1 rad of each other (in every joint)
  are one solution. Limitation: a branch whose solution is itself singular can be missed. On 120
  random UR5 poses (3 seeds of bench_pose_ik) 12 of 10440 closed-form solutions were missed, all of
  one pose's branch at ``|q5| < 5e-4`` rad (the wrist singularity: the tool axis parallel to the
  shoulder and elbow axes, at every spin); generic poses are complete (see
  tests/planner/kinematics/test_pose_ik.py and tests/benchmarks/bench_pose_ik.py).
* Redundant arms (more than 6 joints): every run is projected onto the limits, and the solutions
  are a *sample* of a continuum (:attr:`~planner.kinematics.pose_target.PoseIKResult.sampled`),
  at most ``max_redundant_solutions`` per spin sample, never a complete set.
* Axis cone (``axis_tolerance_deg > 0``): solutions with the exact axis are preferred; a spin
  sample that has none gets projected runs toward the moving goal ``Rmin(n → a_c) R*(ψ)``, where
  ``a_c`` is the current tool axis clipped into the cone: their solutions keep the sample's spin
  and tilt the axis by at most the tolerance.
* Unreachable points (no solution at any spin sample): projected runs on ``[w (p* - p), n - R a]``
  with the spin free and the position weight ``w`` raised from 1e2 to 1e6 (m⁻¹ per rad) give the
  best reachable position error and, when the position itself is reachable, the smallest axis
  error found there (a local optimum from the seeds, not a proven bound)
  (:attr:`~planner.kinematics.pose_target.PoseIKResult.best_position_error_m`,
  :attr:`~planner.kinematics.pose_target.PoseIKResult.best_axis_error_deg`).

One concept in one module (about 860 lines): the batched Levenberg-Marquardt runs and the search
that seeds, continues, collects and diagnoses them are read together.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.branches import POSE_BRANCH_LABELS, pose_labels
from planner.kinematics.chain import TWO_PI, Chain, Kinematics, wrap_to_pi
from planner.kinematics.pose_target import PoseIKParams, PoseIKResult, PosesIK, PoseTarget
from planner.kinematics.rotations import angle_between, cross_rows, log3, min_rotation
from planner.kinematics.solver import (
    MU_GROW,
    MU_MAX,
    POSE_MU_MIN,
    POSE_MU_SHRINK,
    POSE_STALL_PATIENCE,
    STALL_RATIO,
    check_seeds,
    format_length,
)
from planner.kinematics.spin import ApproachAxis, approach_vectors, spin_reference, target_rotations
from planner.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = ["solve_pose_ik", "solve_poses"]

_POLISH_ITERATIONS = 30  # extra iterations of runs already below _POLISH_BELOW
_POLISH_BELOW = 1e-4
_MERGE_RAD = 0.1  # same-branch end points closer than this (rad, every joint) are one
_FOLD_STEPS = (0.25, 0.5, 1.0)  # rad, along the near-null direction of a near-fold solution
_FOLD_RATIO = 1e-2  # σ_min / σ_max below which a solution is near a fold
_AXIS_WEIGHTS_M = (1e2, 1e4, 1e6)  # position weights against the axis, diagnosis of a miss
_EYE3 = np.eye(3)


# --------------------------------------------------------------------------------------------
# Batched Levenberg-Marquardt


@dataclass(slots=True)
class _Goals:
    """Per-pose goals: (P, 3, 3) rotations, (P, 3) positions and axes, (P,) cone half-angles."""

    R: FloatArray
    p: FloatArray
    n: FloatArray
    cone: FloatArray


class _Solver:
    def __init__(self, robot: Robot, params: PoseIKParams, a: FloatArray, b: FloatArray) -> None:
        self.kin = Kinematics(robot)
        self.chain = Chain(robot, self.kin)
        self.params = params
        self.a = a
        self.b = b
        self.chain.set_spin_joint(a)
        kin = self.kin
        self.dof = kin.dof
        self.free_mode = kin.dof <= 6
        self.sampled = kin.dof > 6

    # -- residuals

    def _residual(
        self,
        kind: str,
        q: FloatArray,
        g: _Goals,
        rows: IntArray,
        weight: float = 1.0,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Residual (N, 6), the (N, 6, n_dof) Jacobian it is stepped with, tool rotation (N, 3, 3).

        ``kind`` is ``"pose"`` (``[p* - p, log(R* Rᵀ)]``), ``"cone"`` (toward the goal with the
        axis clipped into the cone) or ``"axis"`` (``[weight (p* - p), n - R a]``).
        """
        R, p, J, _, _ = self.chain.jacobian(q)
        e = np.empty((q.shape[0], 6))
        e[:, :3] = g.p[rows] - p
        if kind == "axis":
            aw = R @ self.a
            e[:, :3] *= weight
            e[:, 3:] = g.n[rows] - aw
            Jr = np.empty_like(J)
            Jr[:, :3] = weight * J[:, :3]
            Jr[:, 3:] = np.cross(J[:, 3:], aw[:, None, :], axisa=1, axisb=2, axisc=1)
            return e, Jr, R
        Rg = g.R[rows]
        if kind == "cone":
            aw = R @ self.a
            n = g.n[rows]
            cone = g.cone[rows]
            cosang = np.clip(np.einsum("ij,ij->i", aw, n), -1.0, 1.0)
            out = np.arccos(cosang) > cone
            if np.any(out):
                perp = aw[out] - cosang[out, None] * n[out]
                norm = np.linalg.norm(perp, axis=1)
                for r in np.flatnonzero(norm < 1e-12):  # axis opposite: any tilt direction
                    perp[r] = spin_reference(n[out][r])
                perp /= np.linalg.norm(perp, axis=1)[:, None]
                ac = aw.copy()
                c = cone[out]
                ac[out] = np.cos(c)[:, None] * n[out] + np.sin(c)[:, None] * perp
            else:
                ac = aw
            Rg = min_rotation(n, ac) @ Rg
        e[:, 3:] = log3(Rg @ np.transpose(R, (0, 2, 1)))
        return e, J, R

    def run(
        self,
        kind: str,
        q0: FloatArray,
        rows: IntArray,
        g: _Goals,
        *,
        free: bool,
        max_iterations: int,
        weight: float = 1.0,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Levenberg-Marquardt from every row of ``q0`` (N, n_dof) toward goal ``rows`` (N,).

        Returns the end points (N, n_dof), their position errors (N,) m and their rotation
        (``"pose"``, ``"cone"``: from the goal) or axis (``"axis"``) errors (N,) rad.
        """
        kin, prm = self.kin, self.params
        lo = np.where(kin.revolute, -np.inf, kin.lo) if free else kin.lo
        hi = np.where(kin.revolute, np.inf, kin.hi) if free else kin.hi
        clamped = kin.prismatic if free else kin.bounded

        def project(x: FloatArray) -> FloatArray:
            x = np.clip(x, lo, hi)
            if not free and kin.cont.any():
                x[:, kin.cont] = wrap_to_pi(x[:, kin.cont])
            return x

        q = project(np.array(q0, dtype=float))
        e, J, _ = self._residual(kind, q, g, rows, weight)
        err = np.linalg.norm(e, axis=1)
        mu = np.ones(len(q))
        stall = np.zeros(len(q), dtype=np.int64)
        eye6 = np.eye(6)
        check_active = bool(clamped.any())
        for it in range(max_iterations + _POLISH_ITERATIONS):
            if it == max_iterations:
                # Past the budget only runs that are nearly there go on, to full accuracy, with
                # a fresh damping (a run that stalled near a singularity gets another chance:
                # its end point may otherwise be off by much more than its pose error says).
                near = (err > prm.converge_tol) & (err < _POLISH_BELOW)
                stall[near] = 0
                mu[near] = POSE_MU_MIN
                stall[~near] = POSE_STALL_PATIENCE
            live = (err > prm.converge_tol) & (stall < POSE_STALL_PATIENCE)
            act = np.flatnonzero(live)
            if not act.size:
                break
            Ja, ea = J[act], e[act]
            lam = mu[act] * err[act] ** 2 + prm.damping
            dq = _dls(Ja, ea, lam, eye6)
            if check_active:
                qa = q[act]
                pressing = clamped & (((qa <= lo) & (dq < 0.0)) | ((qa >= hi) & (dq > 0.0)))
                rows_p = np.flatnonzero(pressing.any(axis=1))
                if rows_p.size:
                    Jf = Ja[rows_p] * ~pressing[rows_p][:, None, :]
                    dqf = _dls(Jf, ea[rows_p], lam[rows_p], eye6)
                    dqf[pressing[rows_p]] = 0.0
                    dq[rows_p] = dqf
            qn = project(q[act] + dq)
            en, Jn, _ = self._residual(kind, qn, g, rows[act], weight)
            errn = np.linalg.norm(en, axis=1)
            better = errn < err[act]
            acc = act[better]
            rej = act[~better]
            slow = errn[better] > STALL_RATIO * err[acc]
            stall[acc] = np.where(slow, stall[acc] + 1, 0)
            q[acc], e[acc], J[acc], err[acc] = qn[better], en[better], Jn[better], errn[better]
            mu[acc] = np.maximum(POSE_MU_MIN, mu[acc] * POSE_MU_SHRINK)
            stall[rej] += 1
            mu[rej] = np.minimum(MU_MAX, mu[rej] * MU_GROW)
        if free:
            q[:, kin.revolute] = wrap_to_pi(q[:, kin.revolute])
        scale = weight if kind == "axis" else 1.0
        return q, np.linalg.norm(e[:, :3], axis=1) / scale, np.linalg.norm(e[:, 3:], axis=1)

    def fold_siblings(
        self, found: Sequence[tuple[int, FloatArray]]
    ) -> list[tuple[int, FloatArray]]:
        """Seeds across the nearest fold singularity of solutions close to one.

        As in :mod:`planner.kinematics.ik`, but on the 6×n pose Jacobian: along the smallest right
        singular vector ``v`` (``J v = σ u``) the residual ``u · (f(q + t v) - f(q)) ≈ σ t + c t² /
        2`` (``c`` by central differences) vanishes again at ``t = -2σ / c``: the sibling solution
        that merges with this one at the fold, whose basin is too thin for random seeds. Only
        solutions with ``σ < 1e-2 σ_max``.
        """
        qs = np.array([q for _, q in found])
        _, _, J, _, _ = self.chain.jacobian(qs)
        U, S, Vt = np.linalg.svd(J)
        near = np.flatnonzero(S[:, -1] < _FOLD_RATIO * S[:, 0])
        if not near.size:
            return []
        qs, U, S, Vt = qs[near], U[near], S[near], Vt[near]
        v, u, sigma = Vt[:, -1, :], U[:, :, -1], S[:, -1]
        h = 1e-3
        R0, p0, _, _ = self.chain.frames(qs)
        Rp, pp, _, _ = self.chain.frames(qs + h * v)
        Rm, pm, _, _ = self.chain.frames(qs - h * v)
        R0t = np.transpose(R0, (0, 2, 1))
        curv = np.empty((len(qs), 6))
        curv[:, :3] = (pp + pm - 2.0 * p0) / (h * h)
        curv[:, 3:] = (log3(Rp @ R0t) + log3(Rm @ R0t)) / (h * h)
        c = np.einsum("ij,ij->i", u, curv)
        ok = np.abs(c) > 1e-9
        t = np.clip(-2.0 * sigma[ok] / np.where(ok, c, 1.0)[ok], -math.pi, math.pi)
        seeds = qs[ok] + t[:, None] * v[ok]
        out = [(found[int(i)][0], q) for i, q in zip(near[ok], seeds, strict=True)]
        # Where the fold is not quadratic (two singularities at once), steps along v.
        for step in _FOLD_STEPS:
            for sign in (1.0, -1.0):
                out.extend(
                    (found[int(i)][0], q) for i, q in zip(near, qs + sign * step * v, strict=True)
                )
        return out


def _dls(J: FloatArray, e: FloatArray, lam: FloatArray, eye6: FloatArray) -> FloatArray:
    """Damped least-squares steps ``Jᵀ(JJᵀ + λI)⁻¹e`` of a batch: (N, n_dof)."""
    A = J @ np.transpose(J, (0, 2, 1)) + lam[:, None, None] * eye6
    y = np.linalg.solve(A, e[:, :, None])
    return np.asarray((np.transpose(J, (0, 2, 1)) @ y)[:, :, 0], dtype=float)


# --------------------------------------------------------------------------------------------
# The search


@dataclass(slots=True)
class _Pose:
    point: int
    sample: int
    spin_deg: float
    neighbours: list[int] = field(default_factory=list)
    reps: list[FloatArray] = field(default_factory=list)  # solutions found (free: wrapped)
    in_limits: list[FloatArray] = field(default_factory=list)  # solutions of projected runs


def _search(
    solver: _Solver,
    targets: Sequence[PoseTarget],
    preferred: FloatArray,
) -> list[PoseIKResult]:
    prm, kin, chain = solver.params, solver.kin, solver.chain
    rng = np.random.default_rng(int(prm.seed))
    lo = np.where(kin.bounded, kin.lo, -math.pi)
    hi = np.where(kin.bounded, kin.hi, math.pi)

    def uniform(k: int) -> FloatArray:
        return np.asarray(lo + rng.random((k, kin.dof)) * (hi - lo), dtype=float)

    anchor_seeds = np.vstack([preferred, uniform(prm.n_seeds)])
    follow_seeds = np.vstack([preferred, uniform(prm.n_follow_seeds)])

    # Poses: every (point, spin sample).
    poses: list[_Pose] = []
    samples: list[FloatArray] = []
    Rs, ps, ns, cones = [], [], [], []
    first: list[int] = []
    for i, t in enumerate(targets):
        spins = t.spin_samples_deg(prm.spin_step_deg)
        samples.append(spins)
        base = len(poses)
        first.append(base)
        s_n = len(spins)
        for s, psi in enumerate(spins.tolist()):
            pose = _Pose(point=i, sample=s, spin_deg=psi)
            near = {s - 1, s + 1}
            if t.spin_is_circular:
                near = {x % s_n for x in near}
            pose.neighbours = sorted(base + x for x in near if 0 <= x < s_n and x != s)
            poses.append(pose)
        Rs.append(target_rotations(t, spins, solver.a, solver.b))
        ps.append(np.tile(t.position, (s_n, 1)))
        ns.append(np.tile(t.axis, (s_n, 1)))
        cones.append(np.full(s_n, math.radians(t.axis_tolerance_deg)))
    goals = _Goals(
        R=np.concatenate(Rs), p=np.concatenate(ps), n=np.concatenate(ns), cone=np.concatenate(cones)
    )
    ang_tol = math.radians(prm.axis_tol_deg)
    dtol = prm.distinct_tol_rad
    cap = prm.max_redundant_solutions if solver.sampled else 10**9
    free = solver.free_mode
    cmp_mask: BoolArray = kin.revolute if free else kin.cont

    def run_round(
        seeds: list[tuple[int, FloatArray]],
        kind: str,
        *,
        free_run: bool,
        into_limits: bool,
        follow: bool,
    ) -> list[tuple[int, FloatArray]]:
        if not seeds:
            return []
        rows = np.array([k for k, _ in seeds], dtype=np.int64)
        q0 = np.array([q for _, q in seeds], dtype=float)
        its = prm.max_follow_iterations if follow else prm.max_iterations
        q, ep, er = solver.run(kind, q0, rows, goals, free=free_run, max_iterations=its)
        ok = np.flatnonzero((ep <= prm.tol_m) & (er <= ang_tol))
        ok = ok[np.argsort(rows[ok], kind="stable")]
        new: list[tuple[int, FloatArray]] = []
        for grp in np.split(ok, np.flatnonzero(np.diff(rows[ok])) + 1):
            if not grp.size:
                continue
            k = int(rows[grp[0]])
            pose = poses[k]
            store = pose.in_limits if into_limits else pose.reps
            for qi in _distinct(q[grp], store, cmp_mask, dtol, cap - len(store)):
                store.append(qi)
                new.append((k, qi))
        return new

    six = chain.six_r

    _, j2, j3, j4, j5, j6 = chain.dof_index if six else (0,) * 6

    def reflections(q: FloatArray) -> list[FloatArray]:
        if not six:
            return []
        w = q.copy()  # wrist flip
        w[j4] += math.pi
        w[j5] = -q[j5]
        w[j6] += math.pi
        el = q.copy()  # elbow flip, keeping the sum of the three parallel-axis angles of a UR
        el[j2] = q[j2] + q[j3]
        el[j3] = -q[j3]
        el[j4] = q[j4] + q[j3]
        return [w, el]

    # Phase 1: seeds at every pose, continuation rounds (solutions seed their neighbours).
    kind = "pose"
    seeds: list[tuple[int, FloatArray]] = []
    for k, pose in enumerate(poses):
        block = anchor_seeds if pose.sample == 0 else follow_seeds
        seeds.extend((k, q) for q in block)
    new = run_round(seeds, kind, free_run=free, into_limits=not free, follow=False)

    def turned(q: FloatArray, k: int, nb: int) -> FloatArray:
        """A neighbouring sample's seed from solution ``q`` of pose ``k``: with a spin joint,
        ``q`` with that joint turned by the spin difference (an exact solution there, found in
        one iteration); else ``q`` itself. A run from ``q`` spreads the spin over every joint
        that can turn the tool, and near a wrist close to aligned with the shoulder it can
        take 50 iterations."""
        if chain.spin_joint is None:
            return q
        d = math.radians(poses[nb].spin_deg - poses[k].spin_deg)
        t = q.copy()
        t[chain.spin_joint] += chain.spin_sign * math.remainder(d, 2.0 * math.pi)
        return t

    for _ in range(prm.max_rounds):
        seeds = []
        for k, q in new:
            for nb in poses[k].neighbours:
                seeds.append((nb, turned(q, k, nb)))
            seeds.extend((k, r) for r in reflections(q))
        if new and free:
            seeds.extend(solver.fold_siblings(new))
        if not seeds:
            break
        new = run_round(seeds, kind, free_run=free, into_limits=not free, follow=True)

    # Free solutions expand into their in-limit copies.
    def has_solution(pose: _Pose) -> bool:
        if pose.in_limits:
            return True
        return bool(pose.reps) and any(len(c) for c in _copies(kin, np.asarray(pose.reps), False))

    # Phase 2: projected runs for the poses without an in-limit solution (tight limits), the
    # cone for those whose targets have one.
    for kind in ("pose", "cone"):
        lacking = [
            k
            for k, pose in enumerate(poses)
            if not has_solution(pose) and (kind == "pose" or goals.cone[k] > 0.0)
        ]
        if not lacking or (kind == "pose" and not free):
            continue
        lacking_set = set(lacking)
        seeds = []
        for k in lacking:
            pose = poses[k]
            seeds.extend((k, q) for q in anchor_seeds)
            point_poses = poses[first[pose.point] : first[pose.point] + len(samples[pose.point])]
            for other in point_poses:
                seeds.extend((k, kin.nearest_in_box(r)) for r in other.reps[:8])
                seeds.extend((k, r) for r in other.in_limits[:8])
        new = run_round(seeds, kind, free_run=False, into_limits=True, follow=False)
        for _ in range(prm.max_rounds):
            seeds = [
                (nb, turned(q, k, nb))
                for k, q in new
                for nb in poses[k].neighbours
                if nb in lacking_set
            ]
            if not seeds:
                break
            new = run_round(seeds, kind, free_run=False, into_limits=True, follow=True)

    # Collect, check with pinocchio, label and expand into copies.
    results: list[PoseIKResult] = []
    for i, t in enumerate(targets):
        point_poses = poses[first[i] : first[i] + len(samples[i])]
        results.append(_collect(solver, t, samples[i], point_poses, goals, first[i]))
    # Diagnose the unreachable points.
    bad = [i for i, r in enumerate(results) if not r.reachable]
    if bad:
        best = _diagnose(solver, [targets[i] for i in bad], anchor_seeds)
        for i, (ep, ea) in zip(bad, best, strict=True):
            r = results[i]
            results[i] = PoseIKResult(
                target=r.target,
                spin_samples_deg=r.spin_samples_deg,
                q=r.q,
                branch=r.branch,
                spin_deg=r.spin_deg,
                position_error_m=r.position_error_m,
                axis_error_deg=r.axis_error_deg,
                family=r.family,
                best_position_error_m=ep,
                best_axis_error_deg=ea,
                sampled=r.sampled,
            )
    return results


def _turn_diff(d: FloatArray, mask: BoolArray) -> FloatArray:
    """|d| with the joints of ``mask`` taken modulo 2π (to [0, π])."""
    out = np.abs(d)
    if mask.any():
        out[..., mask] = np.abs(wrap_to_pi(d[..., mask]))
    return out


def _distinct(
    cand: FloatArray, store: Sequence[FloatArray], mask: BoolArray, tol: float, room: int
) -> list[FloatArray]:
    """The rows of ``cand`` (c, n_dof) farther than ``tol`` (in some joint, ``mask`` joints
    modulo 2π) from every stored configuration and from each other, at most ``room``."""
    if room <= 0:
        return []
    if store:
        d = _turn_diff(cand[:, None, :] - np.asarray(store)[None], mask).max(axis=2)
        cand = cand[d.min(axis=1) >= tol]
    out: list[FloatArray] = []
    for qi in cand:
        if out and _turn_diff(np.asarray(out) - qi, mask).max(axis=1).min() < tol:
            continue
        out.append(qi.copy())
        if len(out) >= room:
            break
    return out


def _copies(kin: Kinematics, reps: FloatArray, include_all: bool) -> list[FloatArray]:
    """Per configuration of ``reps`` (r, n_dof), its in-limit copies ``q + 2πk`` (c, n_dof),
    bounded revolute joints shifted by whole turns, in lexicographic order; (0, n_dof) when no
    copy is within the limits. Continuous joints stay in (-π, π]."""
    eps = 1e-12
    r, n = reps.shape
    rev = kin.rev_bounded
    k_lo = np.zeros((r, n), dtype=np.int64)
    k_hi = np.zeros((r, n), dtype=np.int64)
    with np.errstate(invalid="ignore"):
        k_lo[:, rev] = np.ceil((kin.lo[rev] - reps[:, rev]) / TWO_PI - eps)
        k_hi[:, rev] = np.floor((kin.hi[rev] - reps[:, rev]) / TWO_PI + eps)
    base = reps.copy()
    base[:, kin.cont] = wrap_to_pi(base[:, kin.cont])
    counts = k_hi - k_lo + 1
    bad = np.any(counts < 1, axis=1)
    pri = kin.prismatic
    if pri.any():
        bad |= np.any((reps[:, pri] < kin.lo[pri] - eps) | (reps[:, pri] > kin.hi[pri] + eps), 1)
    out: list[FloatArray] = [np.empty((0, n))] * r
    good = np.flatnonzero(~bad)
    if not include_all:
        mid = np.where(kin.bounded, 0.5 * (kin.lo + kin.hi), 0.0)
        k = np.clip(np.round((mid - reps) / TWO_PI), k_lo, k_hi)
        q = np.clip(base + TWO_PI * np.where(rev, k, 0), kin.lo, kin.hi)
        for i in good:
            out[i] = q[i][None]
        return out
    patterns: dict[tuple[int, ...], list[int]] = {}
    for i in good:
        patterns.setdefault(tuple(counts[i].tolist()), []).append(int(i))
    for pattern, idx in patterns.items():
        grid = np.array(list(itertools.product(*[range(c) for c in pattern])), dtype=float)
        ids = np.array(idx)
        shift = (k_lo[ids][:, None, :] + grid[None]) * TWO_PI  # (g, c, n)
        q = np.clip(base[ids][:, None, :] + shift, kin.lo, kin.hi)
        for j, row in enumerate(idx):
            out[row] = q[j]
    return out


def _collect(
    solver: _Solver,
    target: PoseTarget,
    spins: FloatArray,
    point_poses: Sequence[_Pose],
    goals: _Goals,
    offset: int,
) -> PoseIKResult:
    kin, prm = solver.kin, solver.params
    ang_tol = math.radians(prm.axis_tol_deg)
    n = kin.dof
    reps_l: list[FloatArray] = []
    pose_l: list[int] = []
    for k, pose in enumerate(point_poses):
        # Distinct modulo 2π within the pose (projected runs may find whole-turn copies).
        both = [*pose.reps, *pose.in_limits]
        if both:
            wrapped = kin.wrapped(np.asarray(both), kin.revolute)
            found = _distinct(wrapped, [], kin.revolute, prm.distinct_tol_rad, len(both))
            reps_l.extend(found)
            pose_l.extend([k] * len(found))
    reps = np.asarray(reps_l, dtype=float).reshape(-1, n)
    pose_of = np.asarray(pose_l, dtype=np.int64)
    # pinocchio's FK of every configuration (its copies share it: whole turns).
    R = np.empty((len(reps), 3, 3))
    p = np.empty((len(reps), 3))
    for i, q in enumerate(reps):
        R[i], p[i] = kin.frame(q)
    g = offset + pose_of
    ep = np.linalg.norm(p - goals.p[g], axis=1)
    aw = R @ solver.a
    ea = np.arctan2(np.linalg.norm(cross_rows(aw, goals.n[g]), axis=1), np.sum(aw * goals.n[g], 1))
    Rg = goals.R[g]
    tilted = (goals.cone[g] > 0.0) & (ea > 1e-12)
    if np.any(tilted):
        Rg = Rg.copy()
        Rg[tilted] = min_rotation(goals.n[g][tilted], aw[tilted]) @ Rg[tilted]
    er = np.linalg.norm(log3(Rg @ np.transpose(R, (0, 2, 1))), axis=1) if len(reps) else ep
    keep = (ep <= prm.tol_m) & (er <= ang_tol) & (ea <= goals.cone[g] + ang_tol)
    reps, pose_of, ep, ea = reps[keep], pose_of[keep], ep[keep], np.degrees(ea[keep])
    labels = pose_labels(solver.chain, kin, reps) if len(reps) else []
    if solver.chain.six_r and len(reps):
        # Near a singularity a run may stall within the tolerance yet off the solution: two
        # end points of one branch close together are one solution (the more accurate kept).
        err = ep + np.radians(ea)
        drop = np.zeros(len(reps), dtype=bool)
        for i in range(len(reps)):
            for j in range(i):
                if drop[j] or pose_of[i] != pose_of[j] or labels[i] != labels[j]:
                    continue
                if _turn_diff(reps[i] - reps[j], kin.revolute).max() < _MERGE_RAD:
                    worse = i if err[i] >= err[j] else j
                    drop[worse] = True
                    if worse == i:
                        break
        if drop.any():
            keep_idx = np.flatnonzero(~drop)
            reps, pose_of, ep, ea = reps[keep_idx], pose_of[keep_idx], ep[keep_idx], ea[keep_idx]
            labels = [labels[i] for i in keep_idx]
    rank = {label: i for i, label in enumerate(POSE_BRANCH_LABELS)}
    order = sorted(
        range(len(reps)),
        key=lambda r: (
            int(pose_of[r]),
            rank.get(labels[r], len(rank)),
            labels[r],
            tuple(reps[r].tolist()),
        ),
    )
    copies = _copies(kin, reps, prm.include_copies)
    blocks: list[FloatArray] = []
    branch: list[str] = []
    counts: list[int] = []
    kept: list[int] = []
    for r in order:
        c = copies[r]
        if len(c):
            blocks.append(c)
            branch.extend([labels[r]] * len(c))
            counts.append(len(c))
            kept.append(r)
    idx = np.array(kept, dtype=np.int64)
    reps_of_row = np.repeat(idx, counts) if kept else np.empty(0, dtype=np.int64)
    q_arr = np.vstack(blocks) if blocks else np.empty((0, n))
    q_arr.setflags(write=False)
    ep_arr = ep[reps_of_row]
    ea_arr = ea[reps_of_row]
    return PoseIKResult(
        target=target,
        spin_samples_deg=spins,
        q=q_arr,
        branch=tuple(branch),
        spin_deg=spins[pose_of[reps_of_row]] if kept else np.empty(0),
        position_error_m=ep_arr,
        axis_error_deg=ea_arr,
        family=np.repeat(np.arange(len(kept), dtype=np.int64), counts),
        best_position_error_m=float(ep_arr.min()) if len(ep_arr) else math.inf,
        best_axis_error_deg=float(ea_arr.min()) if len(ea_arr) else math.inf,
        sampled=solver.sampled,
    )


def _diagnose(
    solver: _Solver, targets: Sequence[PoseTarget], seeds: FloatArray
) -> list[tuple[float, float]]:
    """Best (position error m, axis error deg) of each unreachable target (spin free)."""
    prm = solver.params
    m = len(targets)
    goals = _Goals(
        R=np.broadcast_to(_EYE3, (m, 3, 3)).copy(),
        p=np.array([t.position for t in targets]),
        n=np.array([t.axis for t in targets]),
        cone=np.zeros(m),
    )
    rows = np.repeat(np.arange(m), len(seeds))
    q0 = np.tile(seeds, (m, 1))
    q = q0
    for weight in _AXIS_WEIGHTS_M:  # the position first, then the axis as close as it gets
        q, _, _ = solver.run(
            "axis", q, rows, goals, free=False, max_iterations=prm.max_iterations, weight=weight
        )
    kin = solver.kin
    out: list[tuple[float, float]] = []
    for i in range(m):
        best: tuple[float, float] | None = None
        for r in np.flatnonzero(rows == i):
            rot, p = kin.frame(q[r])
            aw = rot @ solver.a
            ep = float(np.linalg.norm(p - goals.p[i]))
            ea = math.degrees(angle_between(aw, goals.n[i]))
            key = (max(ep, prm.tol_m), ea)
            if best is None or key < (max(best[0], prm.tol_m), best[1]):
                best = (ep, ea)
        assert best is not None
        out.append(best)
    return out


# --------------------------------------------------------------------------------------------
# Public functions


def _check_params(params: PoseIKParams | None) -> PoseIKParams:
    if params is None:
        return PoseIKParams()
    if not isinstance(params, PoseIKParams):
        raise IKError(f"params must be PoseIKParams, got {type(params).__name__}", field="params")
    return params


def _check_target(t: Any, where: str) -> PoseTarget:
    if not isinstance(t, PoseTarget):
        raise IKError(f"{where} must be a PoseTarget, got {type(t).__name__}", field=where)
    return t


def solve_pose_ik(
    robot: Robot,
    target: PoseTarget,
    params: PoseIKParams | None = None,
    *,
    approach_axis: ApproachAxis = "z",
    seeds: npt.ArrayLike | None = None,
) -> PoseIKResult:
    """Every solution of one pose target, over its spin samples (see the module docstring).

    Parameters
    ----------
    robot
        The robot; the tool frame is ``robot.tool_frame``.
    target
        The pose target.
    params
        Solver parameters, default :class:`PoseIKParams()`.
    approach_axis
        The tool's approach axis: ``"x"``, ``"y"``, ``"z"`` (default) or a tool-frame vector.
    seeds
        (k, n_dof) preferred start configurations, tried first at every spin sample.

    Returns
    -------
    PoseIKResult
        Possibly without solutions; then its best errors say how close the solver came.
    """
    return _solve_all(robot, [_check_target(target, "target")], params, approach_axis, seeds)[0]


def _solve_all(
    robot: Robot,
    targets: Sequence[PoseTarget],
    params: PoseIKParams | None,
    approach_axis: ApproachAxis,
    seeds: npt.ArrayLike | None,
) -> list[PoseIKResult]:
    prm = _check_params(params)
    a, b = approach_vectors(approach_axis)
    solver = _Solver(robot, prm, a, b)
    preferred = check_seeds(robot, seeds)
    if not targets:
        return []
    return _search(solver, targets, preferred)


def solve_poses(
    robot: Robot,
    targets: Sequence[PoseTarget],
    ids: Sequence[Any] | None = None,
    params: PoseIKParams | None = None,
    *,
    approach_axis: ApproachAxis = "z",
    seeds: npt.ArrayLike | None = None,
    index_offsets: Sequence[int] | None = None,
    raise_unreachable: bool = True,
) -> PosesIK:
    """Every solution of every pose target of a task, solved together (batched).

    Parameters
    ----------
    robot
        The robot.
    targets
        m pose targets.
    ids
        m point ids used in messages, default the indices.
    params
        Solver parameters, default :class:`PoseIKParams()`.
    approach_axis
        The tool's approach axis: ``"x"``, ``"y"``, ``"z"`` (default) or a tool-frame vector.
    seeds
        (k, n_dof) preferred start configurations (e.g. the task's start).
    index_offsets
        m indices to report for the points in errors, default ``0 .. m-1``.
    raise_unreachable
        Raise for points without any solution (default); otherwise return them empty.

    Returns
    -------
    PosesIK
        One :class:`PoseIKResult` per target.

    Raises
    ------
    IKError
        Malformed inputs, or (with ``raise_unreachable``) points with no solution at any spin
        sample: one error listing every such id with its best position and axis errors, and
        ``unreachable = [{"id", "index", "gap_m", "axis_error_deg"}, ...]``.
    """
    tlist = [_check_target(t, f"targets[{i}]") for i, t in enumerate(targets)]
    m = len(tlist)
    id_list: list[Any] = list(range(m)) if ids is None else list(ids)
    if len(id_list) != m:
        raise IKError(
            f"ids: got {len(id_list)} ids for {m} targets", field="ids", value=len(id_list)
        )
    index = list(range(m)) if index_offsets is None else [int(k) for k in index_offsets]
    if len(index) != m:
        raise IKError(
            f"index_offsets: got {len(index)} indices for {m} targets",
            field="index_offsets",
            value=len(index),
        )
    results = _solve_all(robot, tlist, params, approach_axis, seeds)
    bad = [i for i, r in enumerate(results) if not r.reachable]
    if bad and raise_unreachable:
        unreachable = [
            {
                "id": id_list[i],
                "index": index[i],
                "gap_m": float(results[i].best_position_error_m),
                "axis_error_deg": float(results[i].best_axis_error_deg),
            }
            for i in bad
        ]
        listing = "; ".join(
            f"{id_list[i]!r} (index {index[i]}): best position error "
            f"{format_length(results[i].best_position_error_m)}, best axis error "
            f"{results[i].best_axis_error_deg:.3f}°"
            for i in bad
        )
        raise IKError(
            f"{len(bad)} of {m} pose targets cannot be reached within the joint limits of "
            f"{robot.name!r}: {listing}",
            unreachable=unreachable,
            field="targets",
            index=index[bad[0]],
            value=[id_list[i] for i in bad],
        )
    return PosesIK(ids=tuple(id_list), results=tuple(results))
