"""The candidate configurations of every task point, and the one-per-point choice.

A point given as a configuration has one candidate. A position point has its IK solutions
(:func:`planner.solve_points`). A point with an axis has every solution of its pose at
every spin sample (:func:`planner.kinematics.pose_ik.solve_poses`): the branches × spin samples it
reaches, each in one whole-turn copy per joint (the copy nearest the middle of the joint's range:
the ±2π copies of a UR joint are the same pose, and a cycle that winds a joint a turn further gains
nothing but cable twist). :func:`point_candidates` collects them; ``fixed`` marks the choice of
the one-configuration-per-point policy: for an axis point the consistent branch (the branch
present at most points, ties by the smaller summed distance to the reference) at the reference
spin (the fixed spin; 0 when free; for a range the sample nearest 0), nearest the start.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner.exceptions import IKError
from planner.kinematics.choice import solve_points
from planner.kinematics.pose_ik import solve_poses
from planner.kinematics.pose_target import PoseIKParams, PosesIK, PoseTarget
from planner.types import FloatArray

if TYPE_CHECKING:
    import concurrent.futures as cf

    from planner.kinematics.robot import Robot
    from planner.task import Task

__all__ = ["PointCandidates", "point_candidates", "reference_spin_deg"]


@dataclass(frozen=True, eq=False)
class PointCandidates:
    """The candidate configurations of one task point.

    Attributes
    ----------
    q
        (c, n_dof) candidates, rad.
    branch
        (c,) their branch labels (``""`` for a given configuration).
    fixed
        Index of the one-configuration-per-point choice.
    fallback
        True when that choice lacks the wanted branch (or spin).
    given
        The task gave the configuration.
    n_solutions
        Distinct solutions found (IK), or 1 (given).
    spin_deg, position_error_m, axis_error_deg
        (c,) spin (deg) and errors (m, deg) of each candidate (axis points only).
    sampled
        The candidates are a sample of a continuum (a redundant arm).
    solutions
        (k, n_dof) every IK solution of a position point when only the chosen one is a
        candidate (``None``: the candidates are all of them).
    """

    q: FloatArray
    branch: tuple[str, ...]
    fixed: int
    fallback: bool
    given: bool
    n_solutions: int
    spin_deg: FloatArray | None = None
    position_error_m: FloatArray | None = None
    axis_error_deg: FloatArray | None = None
    sampled: bool = False
    solutions: FloatArray | None = None

    @property
    def n(self) -> int:
        """Number of candidates."""
        return len(self.q)


def reference_spin_deg(target: PoseTarget) -> float:
    """The spin of the one-configuration-per-point policy: the fixed one, else 0 (clipped
    into a range), deg."""
    if target.spin == "fixed":
        assert target.spin_deg is not None
        return float(target.spin_deg)
    if target.spin == "range":
        assert target.spin_range_deg is not None
        lo, hi = target.spin_range_deg
        return float(min(max(0.0, lo), hi))
    return 0.0


def pose_targets(task: Task, indices: Sequence[int]) -> list[PoseTarget]:
    """The pose targets of the task's axis points ``indices`` (task defaults filled in)."""
    tool = task.options.tool
    out = []
    for k in indices:
        p = task.points[k]
        assert p.position is not None and p.axis is not None
        spin, spin_deg, spin_range = p.spin, p.spin_deg, p.spin_range_deg
        if spin is None:  # the task default
            spin, spin_deg, spin_range = tool.spin, tool.spin_deg, tool.spin_range_deg
        tol = p.axis_tolerance_deg if p.axis_tolerance_deg is not None else tool.axis_tolerance_deg
        out.append(
            PoseTarget(
                position=np.asarray(p.position, dtype=float),
                axis=np.asarray(p.axis, dtype=float),
                spin=spin,  # type: ignore[arg-type]
                spin_deg=spin_deg if spin == "fixed" else None,
                spin_range_deg=spin_range if spin == "range" else None,
                axis_tolerance_deg=tol,
            )
        )
    return out


def point_candidates(
    task: Task,
    robot: Robot,
    start_q: FloatArray | None,
    given: Mapping[int, FloatArray],
    *,
    all_solutions: bool,
    ik_policy: str,
    executor: cf.Executor | None = None,
) -> list[PointCandidates]:
    """The candidates of every task point (input order).

    Parameters
    ----------
    all_solutions
        Keep every solution of a position point as a candidate (the ``gtsp`` policy); else
        only the one the position policy chooses.
    ik_policy
        The one-per-point rule of position points (``consistent``, ``nearest``,
        ``branch:<label>``).
    executor
        The plan's: a large task's position points are solved there (the same results).

    Raises
    ------
    IKError
        Unreachable points, every one of them in one error (``unreachable`` lists ids, indices,
        ``gap_m`` and, for axis points, the best ``axis_error_deg``).
    """
    out: list[PointCandidates | None] = [None] * task.n_points
    for k, q in given.items():
        out[k] = PointCandidates(q[None, :].copy(), ("",), 0, False, True, 1)
    by_pos = [k for k, p in enumerate(task.points) if p.position is not None and p.axis is None]
    by_pose = [k for k, p in enumerate(task.points) if p.axis is not None]
    unreachable: list[dict[str, object]] = []
    if by_pos:
        positions = np.array([task.points[k].position for k in by_pos], dtype=float)
        try:
            choices = solve_points(
                robot,
                positions,
                [task.points[k].id for k in by_pos],
                task.options.ik,
                start_q=start_q,
                policy=ik_policy,
                index_offsets=by_pos,
                executor=executor,
            )
        except IKError as exc:
            if not exc.unreachable:
                raise
            unreachable += exc.unreachable
        else:
            for k, ch in zip(by_pos, choices, strict=True):
                if all_solutions and ch.all_q:
                    qs = np.array(ch.all_q, dtype=float)
                    labels = tuple(_position_labels(robot, qs))
                    out[k] = PointCandidates(qs, labels, ch.index, ch.fallback, False,
                                             ch.n_solutions)  # fmt: skip
                else:
                    out[k] = PointCandidates(
                        ch.q[None, :].copy(), (ch.branch,), 0, ch.fallback, False,
                        ch.n_solutions, solutions=np.array(ch.all_q, dtype=float),
                    )  # fmt: skip
    if by_pose:
        targets = pose_targets(task, by_pose)
        res = solve_axis_points(task, robot, by_pose, start_q, targets)
        ref = start_q if start_q is not None else _middle(robot)
        fixed = _consistent(res, targets, ref, robot)
        for (k, r), (f, fb) in zip(zip(by_pose, res, strict=True), fixed, strict=True):
            if not r.reachable:
                unreachable.append({
                    "id": task.points[k].id, "index": k,
                    "gap_m": float(r.best_position_error_m),
                    "axis_error_deg": float(r.best_axis_error_deg),
                })  # fmt: skip
                continue
            out[k] = PointCandidates(
                np.asarray(r.q, dtype=float),
                tuple(r.branch),
                f,
                fb,
                False,
                int(r.n_configurations),
                np.asarray(r.spin_deg, dtype=float),
                np.asarray(r.position_error_m, dtype=float),
                np.asarray(r.axis_error_deg, dtype=float),
                bool(r.sampled),
            )
    if unreachable:
        unreachable.sort(key=lambda u: int(u["index"]))  # type: ignore[call-overload]
        raise IKError("unreachable task points", unreachable=unreachable)
    assert all(c is not None for c in out)
    return out  # type: ignore[return-value]


def solve_axis_points(
    task: Task,
    robot: Robot,
    indices: Sequence[int],
    start_q: FloatArray | None,
    targets: Sequence[PoseTarget] | None = None,
) -> PosesIK:
    """The full-pose IK of the task's axis points ``indices`` (every branch at the sampled
    spins, the task's IK options; unreachable ones kept, not raised), as the plan solves them;
    ``targets``: their :func:`pose_targets` if already made."""
    params = PoseIKParams(
        spin_step_deg=task.options.spin_step_deg, include_copies=False,
        seed=task.options.ik.seed, tol_m=task.options.ik.tol_m,
    )  # fmt: skip
    return solve_poses(
        robot,
        pose_targets(task, indices) if targets is None else targets,
        [task.points[k].id for k in indices],
        params,
        approach_axis=np.asarray(task.options.tool.approach_axis),
        seeds=None if start_q is None else start_q[None, :],
        index_offsets=indices,
        raise_unreachable=False,
    )


def _middle(robot: Robot) -> FloatArray:
    lo, hi = robot.q_lower, robot.q_upper
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)


def _position_labels(robot: Robot, qs: FloatArray) -> list[str]:
    from planner.kinematics.branches import branch_label

    return [branch_label(robot, q) for q in qs]


def _time_distance(robot: Robot, a: FloatArray, b: FloatArray) -> FloatArray:
    """Velocity-bound distances of the rows of ``a`` from ``b``, s."""
    vmax = np.minimum(-robot.v_lower, robot.v_upper)
    return np.asarray(np.max(np.abs(a - b) / vmax, axis=-1), dtype=float)


def _consistent(
    results: Sequence[object], targets: Sequence[PoseTarget], ref: FloatArray, robot: Robot
) -> list[tuple[int, bool]]:
    """The one-per-point choice of every axis point: the branch present at the reference spin
    of most points (ties: the smaller summed time distance to ``ref``), at the reference spin,
    nearest ``ref``; a point without it takes its nearest solution at the reference spin, or
    its nearest solution at all (``fallback``)."""
    at_ref = []
    for r, t in zip(results, targets, strict=True):
        idx = r.at_spin(reference_spin_deg(t)) if r.reachable else np.empty(0, dtype=np.int64)  # type: ignore[attr-defined]
        at_ref.append(idx)
    counts: Counter[str] = Counter()
    dist_sum: dict[str, float] = {}
    for r, idx in zip(results, at_ref, strict=True):
        seen: dict[str, float] = {}
        for i in idx.tolist():
            b = r.branch[i]  # type: ignore[attr-defined]
            d = float(_time_distance(robot, r.q[i][None, :], ref)[0])  # type: ignore[attr-defined]
            seen[b] = min(seen.get(b, math.inf), d)
        for b, d in seen.items():
            counts[b] += 1
            dist_sum[b] = dist_sum.get(b, 0.0) + d
    wanted = min(counts, key=lambda b: (-counts[b], dist_sum[b], b)) if counts else None
    out: list[tuple[int, bool]] = []
    for r, idx in zip(results, at_ref, strict=True):
        if not r.reachable:  # type: ignore[attr-defined]
            out.append((0, True))
            continue
        q = r.q  # type: ignore[attr-defined]
        pick = [i for i in idx.tolist() if r.branch[i] == wanted]  # type: ignore[attr-defined]
        fallback = not pick
        pool = np.array(pick or idx.tolist() or list(range(len(q))), dtype=np.int64)
        dist = _time_distance(robot, q[pool], ref)
        out.append((int(pool[int(np.argmin(dist))]), fallback))
    return out
