"""Choosing one configuration per task point of the position IK, and solving a whole task.

:func:`choose_configurations` picks one of the solutions of each point
(:class:`~planner.kinematics.ik.IKResult`), by default on one consistent arm branch
(:mod:`planner.kinematics.branches`); :func:`solve_points` solves every point of a task
(:func:`~planner.kinematics.ik.solve_positions`), reports every unreachable point at once, and
chooses. Joint coordinates are rad (m for prismatic joints); distances between configurations are
Euclidean in joint space, continuous joints compared modulo 2π.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.branches import (
    BRANCH_LABELS,
    SHOULDER_LABELS,
    branch_labels,
    position_label,
)
from planner.kinematics.chain import Kinematics
from planner.kinematics.ik import IKParams, IKResult, check_params, solve_positions
from planner.kinematics.solver import format_length
from planner.types import FloatArray

if TYPE_CHECKING:
    import concurrent.futures as cf

    from planner.kinematics.robot import Robot

__all__ = ["IKChoice", "PointsIK", "choose_configurations", "solve_points"]

logger = logging.getLogger(__name__)

_POLICIES = ("consistent", "nearest", "branch:<label>")


@dataclass(frozen=True, slots=True, eq=False)
class IKChoice:
    """The configuration chosen for one point.

    Attributes
    ----------
    q
        (n_dof,) joint coordinates, rad or m.
    branch
        Its branch label.
    n_solutions
        How many solutions the point has.
    index
        Index of the chosen solution in :attr:`IKResult.solutions`.
    fallback
        True when the point lacks the wanted branch and its nearest solution was taken instead.
    error_m
        Distance of the tool from the point, m.
    all_q
        The q of every solution of the point, in :attr:`IKResult.solutions` order.
    """

    q: FloatArray
    branch: str
    n_solutions: int
    index: int
    fallback: bool
    error_m: float
    all_q: tuple[FloatArray, ...] = field(default=(), repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class PointsIK(Sequence[IKChoice]):
    """IK of a whole task: a sequence of :class:`IKChoice` (one per point) with the full results.

    Attributes
    ----------
    ids
        The point ids, in input order.
    choices
        The chosen configuration of each point.
    results
        Every solution of each point.
    """

    ids: tuple[Any, ...]
    choices: tuple[IKChoice, ...]
    results: tuple[IKResult, ...]

    @property
    def q(self) -> FloatArray:
        """(m, n_dof) the chosen configurations."""
        return np.array([c.q for c in self.choices], dtype=float)

    @property
    def n_fallback(self) -> int:
        """Number of points that did not get the wanted branch."""
        return sum(c.fallback for c in self.choices)

    def __len__(self) -> int:
        return len(self.choices)

    @overload
    def __getitem__(self, index: int) -> IKChoice: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[IKChoice]: ...

    def __getitem__(self, index: int | slice) -> IKChoice | Sequence[IKChoice]:
        return self.choices[index]

    def __iter__(self) -> Iterator[IKChoice]:
        return iter(self.choices)


# --------------------------------------------------------------------------------------------
# Choosing one configuration per point


def choose_configurations(
    robot: Robot,
    results: Sequence[IKResult],
    *,
    start_q: npt.ArrayLike | None = None,
    policy: str = "consistent",
) -> list[IKChoice]:
    """Pick one solution per point.

    Distances are Euclidean in joint space, with continuous joints compared modulo 2π (whole-turn
    copies of bounded revolute joints are distinct configurations and compared as they are).

    Parameters
    ----------
    robot
        The robot the results belong to.
    results
        One :class:`IKResult` per point, each with at least one solution.
    start_q
        (n_dof,) the configuration the task starts from, if known. Without it the reference
        configuration is the middle of the joint ranges (0 for continuous joints).
    policy
        ``"consistent"`` (default): every point on one branch — the branch of ``start_q`` (from
        its own Jacobian) if given and labelled, else the branch available at the most points,
        ties broken by the smallest total joint distance of the branch's solutions to
        ``start_q`` (or to the branch's solution at the first point that has it), then by label
        order; within the branch, the solution nearest ``start_q`` (or that first solution).
        ``"nearest"``: the solution nearest the reference, per point. ``"branch:<label>"``: the
        given branch, nearest the reference. A point lacking the wanted branch gets its nearest
        solution, marked ``fallback=True``.

    Returns
    -------
    list[IKChoice]
        One per result, in order.

    Raises
    ------
    IKError
        An unknown policy or branch label (field ``"policy"``), or a result without solutions.
    RobotModelError
        ``start_q`` is malformed or outside the limits.
    """
    forced = _check_policy(robot, policy)
    kin = Kinematics(robot)
    start = (
        None
        if start_q is None
        else robot.check_configuration(np.asarray(start_q, dtype=float), field="start_q")
    )
    for i, res in enumerate(results):
        if not res.solutions:
            raise IKError(
                f"point {i} has no IK solution (residual {res.residual_m:.6g} m)",
                field=f"results[{i}]",
                index=i,
                unreachable=[{"id": i, "index": i, "gap_m": float(res.residual_m)}],
            )
    if not results:
        return []
    # Reference configuration: the start, or the middle of the ranges (0 for unbounded joints).
    ref = start if start is not None else np.where(kin.bounded, 0.5 * (kin.lo + kin.hi), 0.0)

    def dist(a: FloatArray, b: FloatArray) -> float:
        return float(np.linalg.norm(kin.wrapped(a - b, kin.cont)))

    def nearest(res: IKResult, target: FloatArray, branch: str | None) -> int | None:
        best, best_d = None, math.inf
        for k, s in enumerate(res.solutions):
            if branch is not None and s.branch != branch:
                continue
            dk = dist(s.q, target)
            if dk < best_d - 1e-12:
                best, best_d = k, dk
        return best

    if policy == "nearest":
        return [_choice(res, _must(nearest(res, ref, None)), False) for res in results]

    if forced is not None:
        wanted: str = forced
    elif start is not None and position_label(kin, start) != "":
        wanted = position_label(kin, start)
        if wanted not in _present(results):
            logger.info("no task point has the start configuration's branch %r", wanted)
    else:
        wanted = _majority_branch(results, ref, start is not None, nearest, dist)

    branch_ref = ref if start is not None else _first_in_branch(results, ref, wanted, nearest)
    out = []
    for res in results:
        k = nearest(res, branch_ref, wanted)
        if k is None:
            out.append(_choice(res, _must(nearest(res, branch_ref, None)), True))
        else:
            out.append(_choice(res, k, False))
    return out


def _must(k: int | None) -> int:
    assert k is not None  # every result has a solution
    return k


def _present(results: Sequence[IKResult]) -> set[str]:
    return {s.branch for res in results for s in res.solutions}


def _first_in_branch(
    results: Sequence[IKResult],
    ref: FloatArray,
    branch: str,
    nearest: Callable[[IKResult, FloatArray, str | None], int | None],
) -> FloatArray:
    """The solution of ``branch`` nearest ``ref`` at the first point that has the branch."""
    for res in results:
        k = nearest(res, ref, branch)
        if k is not None:
            return res.solutions[k].q
    return ref


def _majority_branch(
    results: Sequence[IKResult],
    ref: FloatArray,
    from_start: bool,
    nearest: Callable[[IKResult, FloatArray, str | None], int | None],
    dist: Callable[[FloatArray, FloatArray], float],
) -> str:
    """The branch at the most points; ties by total joint distance, then label order.

    The distance of a branch is the sum over its points of the distance of its solution nearest
    to ``ref`` (the start) or, without a start, to the branch's solution at its first point.
    """
    rank = {label: i for i, label in enumerate((*BRANCH_LABELS, *SHOULDER_LABELS))}
    counts: dict[str, int] = {}
    for res in results:
        for label in res.branches:
            counts[label] = counts.get(label, 0) + 1
    top = max(counts.values())
    tied = [b for b, c in counts.items() if c == top]
    if len(tied) == 1:
        return tied[0]
    scored = []
    for b in tied:
        b_ref = ref if from_start else _first_in_branch(results, ref, b, nearest)
        total = 0.0
        for res in results:
            k = nearest(res, b_ref, b)
            if k is not None:
                total += dist(res.solutions[k].q, b_ref)
        scored.append((total, rank.get(b, len(rank)), b))
    return min(scored)[2]


def _choice(res: IKResult, k: int, fallback: bool) -> IKChoice:
    s = res.solutions[k]
    return IKChoice(
        q=s.q,
        branch=s.branch,
        n_solutions=len(res.solutions),
        index=k,
        fallback=fallback,
        error_m=s.error_m,
        all_q=tuple(x.q for x in res.solutions),
    )


def _check_policy(robot: Robot, policy: Any) -> str | None:
    """The forced label of a ``branch:<label>`` policy, None for the others."""
    if isinstance(policy, str):
        if policy in ("consistent", "nearest"):
            return None
        if policy.startswith("branch:"):
            label = policy[len("branch:") :]
            allowed = branch_labels(robot)
            if label in allowed:
                return label
            raise IKError(
                f"policy {policy!r}: unknown branch label {label!r} for robot {robot.name!r}; "
                f"expected one of {', '.join(repr(a) for a in allowed)}",
                field="policy",
                value=policy,
            )
    raise IKError(
        f"unknown IK policy {policy!r}; expected one of {', '.join(_POLICIES)}",
        field="policy",
        value=policy,
    )


def solve_points(
    robot: Robot,
    positions: npt.ArrayLike,
    ids: Sequence[Any] | None = None,
    params: IKParams | None = None,
    *,
    start_q: npt.ArrayLike | None = None,
    policy: str = "consistent",
    index_offsets: Sequence[int] | None = None,
    executor: cf.Executor | None = None,
) -> PointsIK:
    """Solve the IK of every task point and choose one configuration per point.

    Parameters
    ----------
    robot
        The robot.
    positions
        (m, 3) task points in the base frame, m.
    ids
        m point ids used in messages, default the indices.
    params
        Solver parameters, default :class:`IKParams()`.
    start_q
        (n_dof,) start configuration: tried first as a seed at every point and used by the policy.
    policy
        See :func:`choose_configurations`.
    index_offsets
        m indices to report for the points in errors (e.g. their indices in a larger task),
        default ``0 .. m-1``.
    executor
        Where to solve a large task's points (:func:`~planner.kinematics.ik.solve_positions`:
        the same results).

    Returns
    -------
    PointsIK
        A sequence of :class:`IKChoice` (one per point) that also holds every :class:`IKResult`.

    Raises
    ------
    IKError
        A non-finite position (naming the id, index and value), malformed inputs, a bad policy,
        or unreachable points: one error whose message lists every unreachable id with how far out
        of reach it is, and ``unreachable = [{"id", "index", "gap_m"}, ...]``.
    RobotModelError
        ``start_q`` is malformed or outside the limits.
    """
    params = check_params(params)
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise IKError(f"positions: expected shape (m, 3), got {pts.shape}", field="positions")
    m = pts.shape[0]
    id_list: list[Any] = list(range(m)) if ids is None else list(ids)
    if len(id_list) != m:
        raise IKError(
            f"ids: got {len(id_list)} ids for {m} positions", field="ids", value=len(id_list)
        )
    index = list(range(m)) if index_offsets is None else [int(k) for k in index_offsets]
    if len(index) != m:
        raise IKError(
            f"index_offsets: got {len(index)} indices for {m} positions",
            field="index_offsets",
            value=len(index),
        )
    for i in range(m):
        if not np.all(np.isfinite(pts[i])):
            raise IKError(
                f"positions[{index[i]}] (point {id_list[i]!r}) is not finite: {pts[i].tolist()!r}",
                field=f"positions[{index[i]}]",
                index=index[i],
                value=pts[i].tolist(),
            )
    _check_policy(robot, policy)
    start = (
        None
        if start_q is None
        else robot.check_configuration(np.asarray(start_q, dtype=float), field="start_q")
    )
    seeds = None if start is None else start[None, :]
    results = solve_positions(robot, pts, params, seeds=seeds, executor=executor)
    bad = [i for i, res in enumerate(results) if not res.solutions]
    if bad:
        unreachable = [
            {"id": id_list[i], "index": index[i], "gap_m": float(results[i].residual_m)}
            for i in bad
        ]
        listing = "; ".join(
            f"{id_list[i]!r} (index {index[i]}) is "
            f"{format_length(results[i].residual_m)} out of reach"
            for i in bad
        )
        raise IKError(
            f"{len(bad)} of {m} task points cannot be reached within the joint limits of "
            f"{robot.name!r}: {listing}",
            unreachable=unreachable,
            field="positions",
            index=index[bad[0]],
            value=[id_list[i] for i in bad],
        )
    choices = choose_configurations(robot, results, start_q=start, policy=policy)
    return PointsIK(ids=tuple(id_list), choices=tuple(choices), results=results)
