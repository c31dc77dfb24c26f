"""The clearance checks of a task with a ``cell``: its collision world, the checks before planning
and the verification of every leg.

A task without a ``cell`` checks nothing here (:func:`task_collision` returns ``None``) and plans
exactly as before. With one:

* :func:`task_collision` builds the :class:`~planner.cell.clearance.CollisionWorld` (the robot's
  ``<collision>`` elements, the tool's ``robot.tool_geometry`` at the TCP, the cell, the margin
  ``options.collision.margin_m``) and resolves every point's ``on`` object (given, or the object
  nearest the point; a built-in robot's own SRDF, ``planner/robots/<name>.srdf``, when the
  task gives none). A robot with no collision geometry at all is refused unless
  ``options.collision.allow_unchecked``; links without any are listed as ``unchecked_links``.
* **Before planning** (:meth:`TaskCollision.check_start`, :meth:`TaskCollision.filter_candidates`):
  the start configuration and every point's configurations must keep the margin. A point's own
  configurations may touch its ``on`` object with *the tool* (the ``tool_geometry`` shapes and the
  links fixed to the tool frame's joint, the flange: without ``tool_geometry`` the flange is the
  tool), but the tool tip may lie at most ``margin_m`` inside it. Colliding candidates of an axis
  point are dropped; a point is refused only when all of its candidates collide, the error naming
  the point and the bodies.
* **Verification of a leg** (:meth:`TaskCollision.verify_leg`): the leg's trajectory is sampled at
  ``options.transfer.timing.verify_dt_s`` and proven by
  :meth:`~planner.cell.clearance.CollisionWorld.check_path` on the trajectory itself (between the
  samples too: the joint-rate bound is the largest sampled ``|qd|`` plus the largest ``|qdd|``
  times the step). **The contact rule**: the tool may touch the ``on`` object of the leg's first
  point while the tool tip stays within ``options.collision.contact_radius`` (default twice the
  margin) of that point from the leg's start, and likewise the ``on`` object of its last point
  over the final stretch within that radius of it; every other pair, and the tool against every
  other object, keeps the margin over the whole leg. With process moves
  (``options.process.standoff_m`` > 0, :mod:`planner.process`) the radius of a straight move
  (approach, retract) is its standoff, and a transfer between standoffs keeps the margin
  against everything over its whole length.

The guarantee is :meth:`~planner.cell.clearance.CollisionWorld.check_path`'s: a leg reported
clear keeps the margin everywhere between its samples too.

* **The transfers** (:meth:`TaskCollision.matrix_collision`): every pair of the matrix is
  searched with collision as a constraint (:func:`planner.timing.transfer.optimize_transfer`
  with a :class:`~planner.cell.pairs.PairCollision`), under the same contact rule; the world
  goes to the worker processes as a picklable :class:`~planner.cell.pairs.CollisionSpec`. Each
  node's end carries the joint direction that lifts the tool away from its point along the
  approach axis (the search's lifted starts).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from planner.cell.clearance import Allowance, CollisionWorld
from planner.cell.pairs import (
    CollisionSpec,
    EndContact,
    MatrixCollision,
    lift_direction,
    tool_bodies,
)
from planner.cell.robot_geometry import RobotGeometry, robot_geometry
from planner.exceptions import TaskError
from planner.kinematics.tool import forward_position, tool_pose
from planner.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from planner.candidates import PointCandidates
    from planner.kinematics.robot import Robot
    from planner.task import Task
    from planner.timing.timer import Trajectory

__all__ = [
    "LegClearance",
    "TaskCollision",
    "builtin_srdf",
    "margin_pairs",
    "subset_candidates",
    "task_collision",
]


@dataclass(frozen=True, slots=True)
class LegClearance:
    """The clearance of one leg.

    Attributes
    ----------
    clear
        True when the whole leg keeps the margin (the contact rule applied).
    min_clearance_m
        The smallest distance over the checked pairs at the configurations evaluated, m
        (negative: a penetration depth); ``inf`` when no pair is checked.
    closest_pair
        Its body pair.
    collisions
        The body pairs within the margin at some sample (empty when clear; when not proven
        clear between samples only, the pair that could not be proven).
    reason
        ``"clear"``, ``"collision"`` or ``"undecided"`` (see
        :class:`~planner.cell.clearance.PathClearance`).
    n_checks
        Configurations evaluated.
    """

    clear: bool
    min_clearance_m: float
    closest_pair: tuple[str, str] | None
    collisions: tuple[tuple[str, str], ...]
    reason: str
    n_checks: int


class TaskCollision:
    """A task's collision world and contact rule (see the module docstring); build with
    :func:`task_collision`."""

    def __init__(self, task: Task, robot: Robot, geometry: RobotGeometry) -> None:
        opts = task.options.collision
        self.task = task
        self.robot = robot
        self.geometry = geometry
        self.margin = opts.margin_m
        self.contact_radius = opts.contact_radius
        self.world = CollisionWorld(
            geometry, task.cell, margin=opts.margin_m, self_collision=opts.self_collision
        )
        self.tool_bodies: tuple[str, ...] = tool_bodies(robot, geometry)
        self.on: tuple[str, ...] = tuple(self._on(k) for k in range(task.n_points))
        self.verify_s = 0.0  # wall time spent in verify_leg, s
        self._spec: CollisionSpec | None = None

    # ---- the transfers' constraint --------------------------------------------------------

    @property
    def spec(self) -> CollisionSpec:
        """The picklable description of this world (built once; seeds this process's cache)."""
        if self._spec is None:
            task = self.task
            self._spec = CollisionSpec.from_world(
                self.world,
                tool_geometry=task.tool_geometry,
                package_dirs=task.package_dirs,
                srdf=task.srdf if task.srdf is not None else builtin_srdf(task),
                self_collision=task.options.collision.self_collision,
                contact_radius=self.contact_radius,
            )
        return self._spec

    def matrix_collision(
        self,
        q: FloatArray,
        points: Sequence[int | None],
        axes: FloatArray | None = None,
        standoffs: Sequence[bool] | None = None,
    ) -> MatrixCollision:
        """The constraints of a matrix over the (n, n_dof) configurations ``q``: ``points[v]``
        is the task point of configuration ``v`` (``None`` for a start configuration),
        ``axes`` (n, 3) the tool's approach axis at each (default: the tool's approach axis by
        forward kinematics). The lift of a node moves the tool tip against its approach axis.
        ``standoffs[v]`` marks a configuration at its point's standoff (process moves): a
        transfer there keeps the margin against everything (its end has no contact point,
        only its lift)."""
        qs = np.asarray(q, dtype=float)
        if axes is None:
            axes = tool_pose(
                self.robot, qs, approach_axis=self.task.options.tool.approach_axis
            ).approach
        ends: list[EndContact | None] = []
        for v, k in enumerate(points):
            if k is None:
                ends.append(None)
                continue
            pos = self.point_position(k)
            lift = lift_direction(self.robot, qs[v], -np.asarray(axes[v], dtype=float))
            if standoffs is not None and standoffs[v]:  # no contact: a point out of reach
                ends.append(EndContact(self.on[k], (math.inf, math.inf, math.inf), lift))
                continue
            ends.append(EndContact(self.on[k], (float(pos[0]), float(pos[1]), float(pos[2])), lift))
        return MatrixCollision(self.spec, tuple(ends))

    # ---- the points' objects --------------------------------------------------------------

    def point_position(self, k: int) -> FloatArray:
        """The tool position of task point ``k`` (its position, or the TCP at its ``q``), m."""
        p = self.task.points[k]
        if p.position is not None:
            return np.asarray(p.position, dtype=float)
        return np.asarray(forward_position(self.robot, np.asarray(p.q, dtype=float)), dtype=float)

    def object_distances(self, x: FloatArray) -> FloatArray:
        """(n_objects,) signed distance of the point ``x`` from every cell object, m (negative
        inside a primitive or convex object; a mesh surface gives the unsigned distance)."""
        import coal

        probe = coal.Sphere(1e-9)
        tf = coal.Transform3s(np.eye(3), np.asarray(x, dtype=float))
        out = []
        for obj in self.task.cell:
            d = coal.distance(probe, tf, obj.geometry(), obj.transform(),
                              coal.DistanceRequest(), coal.DistanceResult())  # fmt: skip
            out.append(float(d))
        return np.asarray(out, dtype=float)

    def _on(self, k: int) -> str:
        p = self.task.points[k]
        if p.on is not None:
            return p.on
        d = self.object_distances(self.point_position(k))
        return self.task.cell[int(np.argmin(np.abs(d)))].name

    # ---- checks before planning -----------------------------------------------------------

    def _at_point(self, k: int | None) -> tuple[Allowance, ...]:
        if k is None:
            return ()
        return (Allowance(self.tool_bodies, self.on[k]),)

    def collisions(self, q: FloatArray, k: int | None) -> list[list[tuple[str, str, float]]]:
        """For each of the (m, n_dof) configurations ``q`` of point ``k`` (``None``: not at a
        point), the pairs within the margin ``(body_a, body_b, distance_m)``, closest first."""
        return margin_pairs(self.world, self.margin, q, self._at_point(k))

    def check_start(self, q: FloatArray, field: str = "start.q") -> None:
        """Refuse a start configuration (not a point) that does not keep the margin."""
        (bad,) = self.collisions(q, None)
        if bad:
            raise TaskError(
                f"{field} is in collision (margin {self.margin * 1e3:g} mm): {_pairs(bad)}",
                field=field,
                value=[f"{a}/{b}" for a, b, _ in bad[:10]],
            )

    def depth_errors(self) -> list[tuple[int, str]]:
        """The points whose tool position lies more than the margin inside their ``on`` object
        ``(index, why)``."""
        names = [o.name for o in self.task.cell]
        out = []
        for k in range(self.task.n_points):
            d = float(self.object_distances(self.point_position(k))[names.index(self.on[k])])
            if d < -self.margin:
                out.append((k, f"lies {-d * 1e3:.1f} mm inside {self.on[k]!r}"))
        return out

    def colliding(self, k: int, q: FloatArray) -> tuple[BoolArray, list[tuple[str, str, float]]]:
        """(m,) which configurations of point ``k`` collide, and the pairs of the first of them."""
        per = self.collisions(q, k)
        mask = np.array([bool(b) for b in per], dtype=bool)
        first = next((b for b in per if b), [])
        return mask, first

    def filter_candidates(
        self, cands: Sequence[PointCandidates], time_distance: bool = True
    ) -> list[PointCandidates]:
        """The candidates of every point without the colliding ones (see the module docstring).

        Raises
        ------
        TaskError
            Points lying inside their object, or whose every candidate collides: all of them
            in one error (``field`` the first one's ``points[k].position``, ``value`` their ids).
        """
        bad: list[tuple[int, str]] = list(self.depth_errors())
        refused = {k for k, _ in bad}
        out: list[PointCandidates] = []
        for k, c in enumerate(cands):
            if k in refused:
                out.append(c)
                continue
            mask, first = self.colliding(k, c.q)
            if not mask.any():
                out.append(c)
                continue
            keep = np.flatnonzero(~mask)
            if len(keep) == 0 and c.solutions is not None and len(c.solutions) > 1:
                # One solution per point: another IK solution of the position may be clear.
                alt_mask, _ = self.colliding(k, c.solutions)
                alt = c.solutions[~alt_mask]
                if len(alt):
                    d = np.max(np.abs(alt - c.q[0]), axis=1)
                    q_new = alt[int(np.argmin(d))][None, :].copy()
                    out.append(replace(c, q=q_new, fallback=True))
                    continue
            if len(keep) == 0:
                bad.append((k, f"collides in all {c.n} configuration(s): {_pairs(first)}"))
                out.append(c)
                continue
            out.append(subset_candidates(c, keep))
        positions = np.array([self.point_position(k) for k in range(len(cands))])
        v_max = np.minimum(np.abs(self.robot.v_lower), np.abs(self.robot.v_upper))
        out = _reelect_branch(cands, out, refused | {k for k, _ in bad}, positions, v_max)
        if bad:
            bad.sort()
            task = self.task
            listing = "; ".join(f"{task.points[k].id!r} (index {k}) {why}" for k, why in bad)
            k0 = bad[0][0]
            what = "position" if task.points[k0].position is not None else "q"
            raise TaskError(
                f"{len(bad)} of {task.n_points} task points cannot be reached clear of the cell "
                f"(margin {self.margin * 1e3:g} mm): {listing}"[:2000],
                field=f"points[{k0}].{what}",
                index=k0,
                value=[task.points[k].id for k, _ in bad],
            )
        return out

    # ---- verification of a leg ------------------------------------------------------------

    def verify_leg(
        self,
        traj: Trajectory,
        k_from: int | None,
        k_to: int | None,
        dt_s: float,
        contact_radius: float | None = None,
    ) -> LegClearance:
        """Prove the clearance of one leg's trajectory (see the module docstring); ``k_from``,
        ``k_to`` are its end points' task indices (``None`` for a start configuration or a
        standoff); ``contact_radius`` replaces ``options.collision.contact_radius`` (a straight
        move: its standoff)."""
        t0 = time.perf_counter()
        try:
            return self._verify_leg(traj, k_from, k_to, dt_s, contact_radius)
        finally:
            self.verify_s += time.perf_counter() - t0

    def _verify_leg(
        self,
        traj: Trajectory,
        k_from: int | None,
        k_to: int | None,
        dt_s: float,
        contact_radius: float | None = None,
    ) -> LegClearance:
        radius = self.contact_radius if contact_radius is None else contact_radius
        smp = traj.sample(dt_s)
        t, q = smp.t, smp.q
        allow: list[Allowance] = []
        if len(t) > 1:
            tcp = forward_position(self.robot, q)
            for k, at_end in ((k_from, False), (k_to, True)):
                if k is None:
                    continue
                near = np.linalg.norm(tcp - self.point_position(k), axis=1) <= radius
                if at_end:
                    near = near[::-1]
                run = int(np.argmin(near)) if not near.all() else len(near)  # leading run
                if run == 0:
                    continue
                if at_end:
                    s_lo = float(t[len(t) - run]) if run < len(t) else -math.inf
                    allow.append(Allowance(self.tool_bodies, self.on[k], s_lo, math.inf))
                else:
                    s_hi = float(t[run - 1]) if run < len(t) else math.inf
                    allow.append(Allowance(self.tool_bodies, self.on[k], -math.inf, s_hi))
        rate = np.abs(smp.qd).max(axis=0) + np.abs(smp.qdd).max(axis=0) * dt_s + 1e-9

        def at(s: float) -> FloatArray:
            return np.asarray(traj.at(np.array([s])).q[0], dtype=float)

        res = self.world.check_path(q, s=t, path=at, dq_ds=rate, allow=allow)
        collisions: tuple[tuple[str, str], ...] = ()
        if not res.clear:
            c = self.world.clearance(q, s=t, allow=allow)
            hit = np.flatnonzero((c.distances <= self.margin).any(axis=0))
            pairs = [self.world.pairs[p] for p in hit.tolist()]
            if res.bodies is not None and res.bodies not in pairs:
                pairs.append(res.bodies)
            collisions = tuple(pairs)
        return LegClearance(
            res.clear, res.min_distance, res.closest_pair, collisions, res.reason, res.n_checks
        )


def margin_pairs(
    world: CollisionWorld, margin: float, q: FloatArray, allow: Sequence[Allowance] = ()
) -> list[list[tuple[str, str, float]]]:
    """For each of the (m, n_dof) configurations ``q`` the pairs of ``world`` within ``margin``
    (m) ``(body_a, body_b, distance_m)``, closest first, except what ``allow`` lets touch."""
    qs = np.atleast_2d(np.asarray(q, dtype=float))
    c = world.clearance(qs, allow=tuple(allow))
    out = []
    for row in c.distances:
        bad = np.flatnonzero(row <= margin)
        bad = bad[np.argsort(row[bad])]
        out.append([(*world.pairs[p], float(row[p])) for p in bad.tolist()])
    return out


def task_collision(task: Task, robot: Robot) -> TaskCollision | None:
    """The collision world of a task with a ``cell`` (``None`` without one).

    Raises
    ------
    TaskError
        The robot has no collision geometry at all and ``options.collision.allow_unchecked`` is
        false (``field`` ``robot``), or the cell is unusable.
    RobotModelError
        A bad ``<collision>`` element or mesh of the robot (naming the link and the file).
    """
    if not task.has_cell:
        return None
    geometry = robot_geometry(
        robot,
        package_dirs=task.package_dirs,
        tool_geometry=task.tool_geometry,
        srdf=task.srdf if task.srdf is not None else builtin_srdf(task),
    )
    if not geometry.has_robot_geometry and not task.options.collision.allow_unchecked:
        raise TaskError(
            f"the task has a cell but robot {robot.name!r} has no collision geometry (no "
            "<collision> element in its URDF, or its meshes were not found: give "
            "robot.package_dirs): its links cannot be checked against the cell. Add "
            "<collision> elements, or set options.collision.allow_unchecked to true to check "
            "only the tool" + (" (the task gives no tool_geometry either)" if not
                               task.tool_geometry else ""),
            field="robot",
            value=list(geometry.unchecked_links)[:20],
        )  # fmt: skip
    return TaskCollision(task, robot, geometry)


def builtin_srdf(task: Task) -> str | None:
    """The SRDF shipped with a built-in robot (``planner/robots/<name>.srdf``), if any."""
    from importlib import resources

    name = task.robot.get("builtin")
    if not isinstance(name, str) or not name.isidentifier():
        return None
    res = resources.files("planner").joinpath(f"robots/{name}.srdf")
    return res.read_text("utf-8") if res.is_file() else None


def _pairs(bad: Sequence[tuple[str, str, float]]) -> str:
    shown = ", ".join(f"{a}/{b} at {d * 1e3:.1f} mm" for a, b, d in bad[:5])
    return shown + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")


def _reelect_branch(
    before: Sequence[PointCandidates],
    after: list[PointCandidates],
    skip: set[int],
    positions: FloatArray,
    v_max: FloatArray,
) -> list[PointCandidates]:
    """The fixed choices on one consistent branch again after the collision filter.

    The one-per-point policy chose one branch for every point; where the cell makes it collide
    at many points their fixed choices scatter over the other branches (the 245-hole flat panel
    in front of the UR5: 230 of 245 on four branches), and the baselines' joint lines between
    branches sweep the arm through the part. The branch with a clear candidate at the most
    points is elected (ties: the one most points had before the filter, then the smoothest:
    the least summed joint time ``max_j |dq_j| / v_max_j`` between each point's and its three
    nearest points' choices on it, as an OLP programmer picks the posture that moves least from
    hole to hole), and every point that has it takes its clear candidate at the spin nearest
    its original choice's (the same tool pose, the posture changed), then nearest it in
    ``max |dq|`` (marked a fallback when the branch changed). The joint distance alone, from a
    choice on another branch, picked spins at random: on the 245-hole flat panel at the 30°
    spin step the wrist turned ~2 rad between neighbouring holes and the OLP baseline took
    44.9 s against 28.8 s at 120°. A point the filter already moved onto the elected branch
    from another is chosen again the same way. The other points
    keep their choice. Points in ``skip`` (refused), given configurations and points with a
    single candidate (before the filter) are left as they are. ``positions`` (n, 3) are the
    points' positions (m), ``v_max`` (n_dof,) the joints' speed limits (rad/s).
    """
    from scipy.spatial import cKDTree

    use = [k for k, (b, a) in enumerate(zip(before, after, strict=True))
           if k not in skip and not a.given and b.n >= 2]  # fmt: skip
    if not use:
        return after

    def pick(k: int, label: str) -> int | None:
        """Point k's clear candidate on ``label`` at the spin nearest its original choice's,
        then nearest it in joint space."""
        a, b = after[k], before[k]
        on = np.array([x == label for x in a.branch], dtype=bool)
        if not on.any():
            return None
        d = np.where(on, np.max(np.abs(a.q - b.q[b.fixed]), axis=1), np.inf)
        if a.spin_deg is None or b.spin_deg is None:
            return int(np.argmin(d))
        turn = (np.asarray(a.spin_deg, dtype=float) - float(b.spin_deg[b.fixed]) + 180.0) % 360.0
        turn = np.where(on, np.round(np.abs(turn - 180.0), 6), np.inf)
        return int(np.lexsort((d, turn))[0])

    votes: dict[str, int] = {}
    prior: dict[str, int] = {}
    for k in use:
        b = before[k]
        prior[b.branch[b.fixed]] = prior.get(b.branch[b.fixed], 0) + 1
        for label in set(after[k].branch):
            votes[label] = votes.get(label, 0) + 1
    top = max(votes.values())
    tied = sorted(label for label, n in votes.items() if n == top)
    top_prior = max(prior.get(label, 0) for label in tied)
    tied = [label for label in tied if prior.get(label, 0) == top_prior]
    choice: dict[str, dict[int, int]] = {}
    for label in tied:
        choice[label] = {k: c for k in use if (c := pick(k, label)) is not None}
    best = tied[0]
    common = sorted(set.intersection(*(set(choice[label]) for label in tied)))
    if len(tied) > 1 and len(common) > 1:  # compared on the points every tied label covers
        pos = positions[common]
        _, near = cKDTree(pos).query(pos, k=min(4, len(common)))
        near = np.asarray(near).reshape(len(common), -1)[:, 1:]
        inv_v = 1.0 / np.asarray(v_max, dtype=float)

        def rough(label: str) -> float:
            got = choice[label]
            q = np.array([after[k].q[got[k]] for k in common])
            return float(np.sum(np.max(np.abs(q[near] - q[:, None, :]) * inv_v, axis=2)))

        best = min(tied, key=lambda label: (rough(label), label))
    out = list(after)
    for k, c in choice[best].items():
        a, b = after[k], before[k]
        if a.branch[a.fixed] != best or b.branch[b.fixed] != best:  # moved to or onto it
            out[k] = replace(a, fixed=c, fallback=a.fallback or best != b.branch[b.fixed])
    return out


def subset_candidates(c: PointCandidates, keep: IntArray) -> PointCandidates:
    """The candidates ``keep`` of ``c``; the fixed choice moves, when it was dropped, to the
    nearest kept one (``max |dq|``) on its own branch (another spin: the tool turned about its
    axis, the arm as it was), else to the nearest kept one on any branch (then a fallback).

    The branch comes first because the baselines join the fixed choices by joint lines: one on
    another branch than its neighbours' (the elbow or the wrist flipped) swings the arm through
    whatever lies below it, which no raised standoff clears (the 245-hole flat panel: 44 failed
    transfers, the tool-path order n/a), while a spin sample of the same branch is usually a
    wrist turn away even where its ``max |dq|`` is larger."""
    where = {int(i): n for n, i in enumerate(keep.tolist())}
    if c.fixed in where:
        fixed, fallback = where[c.fixed], c.fallback
    else:
        d = np.max(np.abs(c.q[keep] - c.q[c.fixed]), axis=1)
        same = np.array([c.branch[int(i)] == c.branch[c.fixed] for i in keep], dtype=bool)
        if same.any():
            d = np.where(same, d, np.inf)
        fixed, fallback = int(np.argmin(d)), True

    def pick(a: FloatArray | None) -> FloatArray | None:
        return None if a is None else np.asarray(a)[keep]

    return replace(
        c,
        q=c.q[keep],
        branch=tuple(c.branch[i] for i in keep.tolist()),
        fixed=fixed,
        fallback=fallback,
        spin_deg=pick(c.spin_deg),
        position_error_m=pick(c.position_error_m),
        axis_error_deg=pick(c.axis_error_deg),
    )
