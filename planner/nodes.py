"""The ``ik`` stage of a plan: the candidate configurations of the points, then the nodes.

:func:`resolve_nodes` turns a task into :class:`Nodes`: the configurations the matrix and the
sequencer work on (one per point by the task's policy, or every candidate of every point in
clusters for a ``gtsp`` plan, with the start first when it is a configuration of its own).
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner.candidates import PointCandidates, point_candidates
from planner.check import position_policy, task_ik_error, unreachable_error, uses_gtsp
from planner.exceptions import IKError, SequencingError, TaskError
from planner.kinematics.tool import forward_position, tool_pose
from planner.process import CandidateLines, ProcessMoves, process_candidates
from planner.result import PointIK
from planner.task import START_ID, Task
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.collision import TaskCollision
    from planner.kinematics.robot import Robot
    from planner.sequencing.constraints import OrderConstraints
    from planner.timing.path import HermitePath

__all__ = ["MAX_CANDIDATE_NODES", "Nodes", "n_solved", "point_ik", "resolve_nodes"]

logger = logging.getLogger(__name__)

MAX_CANDIDATE_NODES = 100_000
"""Most candidate configurations (nodes) of a ``gtsp`` plan. Up to
:data:`~planner.matrix.sparse.DENSE_MAX_NODES` its lazy matrix keeps dense (n, n) arrays; above,
the sparse candidate graph (:mod:`planner.matrix.sparse`: memory grows with n times the
prefilter, the estimates' one pass over the pairs with n squared)."""


@dataclass(frozen=True, slots=True, eq=False)
class Nodes:
    """The nodes of a plan: every point's configuration, and the start.

    Attributes
    ----------
    ids
        (n,) node ids: the points in input order, preceded by :data:`~planner.task.START_ID`
        when the start is a separate configuration.
    q
        (n, n_dof) configurations, rad.
    positions
        (n, 3) tool positions, m.
    start
        Index of the start node.
    ik
        The IK choice of every task point, in input order (for clusters: the fixed choice;
        the plan's own choice is known after sequencing).
    clusters
        (n,) for the ``gtsp`` policy the cluster of every node: 0..m-1, the start's (when a
        separate configuration) and the points' in input order; ``None`` otherwise.
    cluster_ids
        (m,) the id of each cluster (the start's, then the points').
    fixed
        (m,) the node of each cluster the one-configuration-per-point policy takes.
    candidates
        The candidates of every task point (``gtsp`` only).
    axes
        (n, 3) the tool's approach axis at every node, base frame (``None`` without axis
        points).
    constraints
        The task's order constraints over the clusters (the start's, then the points'; without
        clusters the nodes themselves): the form every sequencing call of the plan takes
        (``None``: the task constrains nothing).
    process
        The straight moves (``options.process.standoff_m`` > 0 and axis points,
        :mod:`planner.process`): then ``q`` holds the standoff configurations of the nodes
        that have them (the transfers run between those) and ``positions`` the tool positions
        at the points; ``None`` without.
    """

    ids: tuple[str, ...]
    q: FloatArray
    positions: FloatArray
    start: int
    ik: tuple[PointIK, ...]
    clusters: IntArray | None = None
    cluster_ids: tuple[str, ...] = ()
    fixed: IntArray | None = None
    candidates: tuple[PointCandidates, ...] = ()
    axes: FloatArray | None = None
    constraints: OrderConstraints | None = None
    process: ProcessMoves | None = None

    @property
    def q_point(self) -> FloatArray:
        """(n, n_dof) every node's configuration at its point (``q`` without process moves)."""
        return self.q if self.process is None else self.process.q_point

    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.ids)

    @property
    def gtsp(self) -> bool:
        """True when the nodes are clusters of candidates (a configuration is chosen per point
        with the order)."""
        return self.clusters is not None

    def point_id(self, node: int) -> str:
        """The id of the point (or the start) a node belongs to."""
        return (
            self.cluster_ids[int(self.clusters[node])]
            if self.clusters is not None
            else self.ids[node]
        )

    def cluster_of(self, node: int) -> int:
        """The cluster index of a node (the node itself without clusters)."""
        return int(self.clusters[node]) if self.clusters is not None else node

    def check_order(self, order: Sequence[int], what: str) -> None:
        """Raise :class:`~planner.exceptions.SequencingError` if the node order ``order`` (a
        plan's or a baseline's) breaks a constraint: it must never happen."""
        cons = self.constraints
        if cons is None:
            return
        broken = cons.violations([self.cluster_of(v) for v in order])
        if broken:
            ids = self.cluster_ids
            raise SequencingError(
                f"internal error: the {what} order breaks {len(broken)} order constraint(s): "
                + "; ".join(f"{b.field}[{b.index}] ({', '.join(ids[x] for x in b.nodes)})"
                            if b.field != "group_order" else f"group_order[{b.index}]"
                            for b in broken[:5]),
                field="order",
                value=[self.point_id(v) for v in order],
            )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Stages


def resolve_nodes(
    task: Task,
    robot: Robot,
    start_q: FloatArray | None,
    given: Mapping[int, FloatArray],
    collision: TaskCollision | None = None,
    executor: cf.Executor | None = None,
) -> Nodes:
    """The ``ik`` stage: the candidate configurations of the points, then the nodes (the
    straight lines of axis points followed on ``executor`` when given).

    With the ``gtsp`` policy every candidate is a node and the nodes form one cluster per point
    (and one for a separate start); otherwise one configuration per point by the policy. With
    ``collision`` (a task with a cell) colliding candidates are dropped first.

    Raises
    ------
    IKError
        Unreachable points, all of them in one error (``field`` ``points[k].position``).
    TaskError
        With a cell: points whose every configuration collides, or that lie inside their
        object.
    """
    gtsp = uses_gtsp(task)
    try:
        cands = point_candidates(task, robot, start_q, given, all_solutions=gtsp,
                                 ik_policy=position_policy(task), executor=executor)  # fmt: skip
    except IKError as exc:
        if exc.unreachable:
            bad = [(int(u["index"]), float(u["gap_m"])) for u in exc.unreachable]
            axis_err = {
                int(u["index"]): float(u["axis_error_deg"])
                for u in exc.unreachable
                if u.get("axis_error_deg") is not None
            }
            raise unreachable_error(
                task, robot, bad, n_solved(task), axis_error_deg=axis_err
            ) from None
        raise task_ik_error(exc) from None
    if collision is not None:
        cands = collision.filter_candidates(cands)
    standoff = task.options.process.standoff(task.has_cell)
    lines: list[CandidateLines] | None = None
    if standoff > 0.0 and any(p.axis is not None for p in task.points):
        cands, lines = process_candidates(task, robot, cands, collision, standoff, executor)
    total = sum(c.n for c in cands)
    if gtsp and total > MAX_CANDIDATE_NODES:
        raise TaskError(
            f"{task.n_points} points have {total} candidate configurations in all, more than "
            f"the {MAX_CANDIDATE_NODES} the configuration-choosing plan holds: sample the spin "
            "more coarsely "
            f"(options.ik.spin_step_deg, now {task.options.spin_step_deg:g}), bound it "
            "(spin_range_deg), or choose one configuration per point (options.ik.policy "
            "'fixed')",
            field="options.ik.spin_step_deg",
            value=total,
        )
    has_axes = any(p.axis is not None for p in task.points)
    shift = 1 if task.start_kind == "q" else 0
    pids = [p.id for p in task.points]
    cluster_ids = ((START_ID,) if shift else ()) + tuple(pids)
    sep = "#"  # candidate i of point p is node "p#i" (more '#' if a point id has that form)
    while any(sep in pid for pid in pids):
        sep += "#"
    q_rows: list[FloatArray] = []
    clusters: list[int] = []
    ids: list[str] = []
    fixed: list[int] = []
    paths: list[HermitePath | None] = []
    t_app: list[float] = []
    t_ret: list[float] = []
    if shift:
        assert start_q is not None
        q_rows.append(start_q[None, :])
        clusters.append(0)
        ids.append(START_ID)
        fixed.append(0)
        paths.append(None)
        t_app.append(0.0)
        t_ret.append(0.0)
    for k, c in enumerate(cands):
        base = len(ids)
        take = list(range(c.n)) if gtsp else [c.fixed]
        if gtsp:
            q_rows.append(c.q)
            clusters += [k + shift] * c.n
            ids += [pids[k]] if c.n == 1 else [f"{pids[k]}{sep}{i}" for i in range(c.n)]
            fixed.append(base + c.fixed)
        else:
            q_rows.append(c.q[c.fixed][None, :])
            clusters.append(k + shift)
            ids.append(pids[k])
            fixed.append(base)
        if lines is not None:
            paths += [lines[k].paths[i] for i in take]
            t_app += [float(lines[k].approach_s[i]) for i in take]
            t_ret += [float(lines[k].retract_s[i]) for i in take]
    q_points = np.vstack(q_rows)
    process = None
    q_nodes = q_points
    if lines is not None:
        q_nodes = np.array(
            [q if p is None else p.q_start for q, p in zip(q_points, paths, strict=True)]
        ).reshape(q_points.shape)
        process = ProcessMoves(
            standoff, q_points, tuple(paths), np.asarray(t_app), np.asarray(t_ret)
        )
    axes = (
        tool_pose(robot, q_nodes, approach_axis=task.options.tool.approach_axis).approach
        if has_axes
        else None
    )
    ik = tuple(point_ik(task, k, c, c.fixed) for k, c in enumerate(cands))
    if gtsp:
        start = fixed[0] if shift else fixed[task.start_point]
    else:
        start = 0 if shift else task.start_point
    return Nodes(
        tuple(ids),
        q_nodes,
        forward_position(robot, q_points),
        start,
        ik,
        clusters=np.array(clusters, dtype=np.int64) if gtsp else None,
        cluster_ids=cluster_ids,
        fixed=np.array(fixed, dtype=np.int64),
        candidates=tuple(cands),
        axes=axes,
        constraints=task.order_constraints(shift),
        process=process,
    )


def n_solved(task: Task) -> int:
    return sum(1 for p in task.points if p.position is not None)


def point_ik(task: Task, k: int, c: PointCandidates, i: int) -> PointIK:
    """The IK record of point ``k`` with candidate ``i`` chosen."""
    pid = task.points[k].id
    if c.given:
        return PointIK(id=pid, q=tuple(c.q[0].tolist()), given=True, n_solutions=1)
    axis = c.spin_deg is not None
    assert not axis or (c.position_error_m is not None and c.axis_error_deg is not None)
    return PointIK(
        id=pid,
        q=tuple(c.q[i].tolist()),
        given=False,
        n_solutions=c.n_solutions,
        branch=c.branch[i],
        fallback=c.fallback if i == c.fixed else False,
        solutions=None
        if axis
        else tuple(tuple(row.tolist()) for row in (c.q if c.solutions is None else c.solutions)),
        spin_deg=float(c.spin_deg[i]) if axis else None,  # type: ignore[index]
        position_error_m=float(c.position_error_m[i]) if axis else None,  # type: ignore[index]
        axis_error_deg=float(c.axis_error_deg[i]) if axis else None,  # type: ignore[index]
        n_candidates=c.n if axis else None,
        sampled=True if c.sampled else None,
    )
