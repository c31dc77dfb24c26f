"""The baselines of a plan: what its cycle is worth against the conventional ways.

:func:`build_baselines` (the ``baselines`` and ``legs`` stages of :func:`planner.plan`) gives the
result's :class:`~planner.result.Baselines`:

- ``conventional``: the shortest tool path's order (:func:`euclidean_order`, a Euclidean TSP
  with the same solver) with straight joint-line moves timed by TOPP-RA under the same limits;
- ``conventional_optimized``: that order with the optimized transfers of the matrix;
- ``fixed_spin`` (``gtsp`` plans): the one-configuration-per-point plan, sequenced the same way.

With process moves every baseline makes the same straight moves at its nodes (rest to rest).

**A task with a cell: the offline-programming baseline.** Without a cell the conventional
baseline is the joint lines between the nodes, as it always was. With a cell
(:class:`RaisedStandoffs`) it is made collision-free the way offline-programming (OLP) tools do
it: the tool-path order, one clear configuration per point (the nodes the conventional
baseline always used: the one-per-point policy's choice, nearest the start, from which the
``ik`` stage dropped the colliding candidates), the straight approach and retract along the
axis at the standoff, rest to rest (OLP tools do not blend), and between standoffs a straight
joint line. When that line breaks the margin, both of its ends' standoffs are raised along
their axes in steps of :data:`RAISE_STEP_M` (up to :data:`MAX_RAISE_M`; an end whose line
cannot be followed that far stays at its highest followable standoff) until the joint line
between the raised standoffs clears; the longer straight moves are part of the baseline's
time. A leg that never clears (typically between two holes whose configurations lie on
different branches) follows instead the matrix's collision-free transfer between the task's
standoffs, rest to rest (its via points, as an OLP programmer teaches via points around an
obstacle: ``via_points`` on the leg; :func:`olp_failed`). Only a leg with neither is a failure
of the baseline (``conventional.failed_legs``, its cycle ``None``), and the tool-path order is
solved again around it like around a failed transfer.

The guarantee is :meth:`~planner.cell.clearance.CollisionWorld.check_path`'s, on the geometric
paths themselves (the timing does not change the path): every joint line between standoffs
keeps the margin against everything (a point end without a standoff, ``standoff_m`` 0, by the
contact rule), and every straight move of the baseline at a raised standoff keeps it too, except
the tool against its point's ``on`` object while the tool tip is within the task's standoff of
the point (the contact radius of the plan's own straight moves; ``contact_radius_m`` at a
standoff of 0).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner.legs import saving_pct
from planner.matrix.lazy import leg_pairs
from planner.result import (
    BaselineLeg,
    Baselines,
    ConventionalBaseline,
    OrderBaseline,
    PairFailure,
)
from planner.sequencing.sequencer import SequenceResult, solve_sequence
from planner.timing.path import HermitePath
from planner.timing.straight import LINE_TOLERANCE_M, follow_line, straight_duration
from planner.timing.timer import PathTimer, time_path
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.collision import TaskCollision
    from planner.kinematics.robot import Robot
    from planner.matrix.fill import TransferMatrix
    from planner.nodes import Nodes
    from planner.task import Task

__all__ = [
    "MAX_RAISE_M",
    "RAISE_STEP_M",
    "RaisedLeg",
    "RaisedStandoffs",
    "Standoff",
    "build_baselines",
    "euclidean_order",
    "olp_failed",
    "process_s",
]

RAISE_STEP_M = 0.02
"""The step by which the OLP baseline raises a leg's standoffs along their axes, m."""
MAX_RAISE_M = 0.2
"""The most the OLP baseline raises a standoff above ``options.process.standoff_m``, m (a line
of :func:`~planner.timing.straight.follow_line` is at most 0.256 m long)."""
_CHECK_PER_SEGMENT = 8
"""Samples per spline segment of a straight move in its clearance check."""


def process_s(nodes: Nodes, legs: Sequence[tuple[int, int]]) -> float:
    """The straight moves' time of the transfers ``legs`` (the retract before each, the
    approach after), s; 0 without process moves."""
    return 0.0 if nodes.process is None else nodes.process.legs_cost(legs)


DIST_ROWS = 256
"""Rows of the tool-path distance matrix computed at once by :func:`euclidean_order`."""


def euclidean_order(
    task: Task,
    nodes: Nodes,
    base: IntArray | None,
    forbidden: frozenset[tuple[int, int]] = frozenset(),
) -> SequenceResult:
    """The conventional order: the shortest tool path (a Euclidean TSP, the same solver), over
    the nodes ``base`` (one per point; default all), as node indices; the node pairs
    ``forbidden`` (transfers that failed) are used only where no order avoids them; the
    task's order constraints hold (``idx`` lists one node per cluster, in cluster order)."""
    opts = task.options
    idx = np.arange(nodes.n) if base is None else base
    pos = nodes.positions[idx]
    dist = np.empty((len(idx), len(idx)))
    for a in range(0, len(idx), DIST_ROWS):  # by rows: no (n, n, 3) temporary (0.6 GB at 5000)
        dist[a : a + DIST_ROWS] = np.linalg.norm(pos[a : a + DIST_ROWS, None] - pos[None], axis=-1)
    if forbidden:
        local = {int(v): k for k, v in enumerate(idx)}
        for i, j in forbidden:
            if i in local and j in local:
                dist[local[i], local[j]] = math.inf
    start = int(np.flatnonzero(idx == nodes.start)[0])
    seq = solve_sequence(
        dist,
        start=start,
        closed=task.return_to_start,
        params=opts.sequencer,
        exact_max_n=opts.exact_max_n,
        constraints=nodes.constraints,
    )
    return dataclasses.replace(seq, order=tuple(int(idx[i]) for i in seq.order))


# --------------------------------------------------------------------------------------------
# The OLP-style baseline of a cell task


@dataclass(frozen=True, eq=False)
class Standoff:
    """One node's standoff in the OLP baseline.

    Attributes
    ----------
    level
        Raise steps above the task's standoff (0: the node itself).
    height_m
        The standoff, m (0: the node is its point's configuration, no straight moves).
    q
        (n_dof,) the configuration there, rad.
    path
        The approach path, standoff (s = 0) to point (s = 1); ``None`` without straight moves.
    approach_s, retract_s
        Their rest-to-rest times, s (0 without).
    """

    level: int
    height_m: float
    q: FloatArray
    path: HermitePath | None
    approach_s: float
    retract_s: float


@dataclass(frozen=True, eq=False)
class RaisedLeg:
    """A leg of the OLP baseline: the retract at ``i``, the joint line, the approach at ``j``.

    Attributes
    ----------
    i, j
        Its nodes.
    start, end
        The standoffs it runs between (``None`` when it failed before finding one).
    line_s
        The joint line's time, s (``inf`` when it failed).
    failure
        Why no raised joint line clears (``None``: it does).
    """

    i: int
    j: int
    start: Standoff | None
    end: Standoff | None
    line_s: float
    failure: str | None = None

    @property
    def process_s(self) -> float:
        """The retract at ``i`` and the approach at ``j``, s."""
        a = 0.0 if self.start is None else self.start.retract_s
        b = 0.0 if self.end is None else self.end.approach_s
        return a + b

    @property
    def duration_s(self) -> float:
        """Retract, joint line and approach, s (``inf`` when failed)."""
        return math.inf if self.failure is not None else self.line_s + self.process_s

    @property
    def raised(self) -> bool:
        """Whether an end's standoff was raised."""
        return any(s is not None and s.level > 0 for s in (self.start, self.end))

    @property
    def line_path(self) -> HermitePath | None:
        """The joint line between the standoffs (``None`` when failed)."""
        if self.failure is not None or self.start is None or self.end is None:
            return None
        return HermitePath(self.start.q, self.end.q)


class RaisedStandoffs:
    """The OLP baseline's legs of a cell task (see the module docstring), cached per node and
    raise level and per leg.

    Parameters
    ----------
    task, robot, nodes, collision
        The plan's.
    point_of
        The task point of a node (``None`` for a start configuration).
    """

    def __init__(
        self,
        task: Task,
        robot: Robot,
        nodes: Nodes,
        collision: TaskCollision,
        point_of: Callable[[int], int | None],
    ) -> None:
        self.task = task
        self.robot = robot
        self.nodes = nodes
        self.collision = collision
        self.point_of = point_of
        proc = nodes.process
        self.standoff_m = 0.0 if proc is None else proc.standoff_m
        self.levels = round(MAX_RAISE_M / RAISE_STEP_M)
        self.timing = task.options.transfer.timing
        self.n_via = task.options.transfer.n_via
        self._timer: PathTimer | None = None
        self._standoffs: dict[tuple[int, int], Standoff | None] = {}
        self._legs: dict[tuple[int, int], RaisedLeg] = {}
        self.checks = 0  # configurations evaluated by the clearance checks
        self.wall_s = 0.0  # wall time spent making legs, s

    # ---- standoffs ------------------------------------------------------------------------

    def _axis_point(self, v: int) -> int | None:
        k = self.point_of(v)
        return k if k is not None and self.task.points[k].axis is not None else None

    def standoff(self, v: int, level: int) -> Standoff | None:
        """Node ``v``'s standoff raised ``level`` steps, or ``None`` where there is none (no
        axis point above level 0; the line cannot be followed, timed, or does not keep the
        margin)."""
        key = (v, level)
        if key not in self._standoffs:
            self._standoffs[key] = self._make_standoff(v, level)
        return self._standoffs[key]

    def _make_standoff(self, v: int, level: int) -> Standoff | None:
        nodes, proc = self.nodes, self.nodes.process
        k = self._axis_point(v)
        if level == 0 and (k is None or proc is None or not proc.has_line(v)):
            return Standoff(0, 0.0, np.asarray(nodes.q[v], dtype=float), None, 0.0, 0.0)
        if k is None:
            return None
        height = self.standoff_m + level * RAISE_STEP_M
        opts = self.task.options
        if level == 0:
            assert proc is not None
            path = proc.paths[v]
            assert path is not None
            ta, tr = float(proc.approach_s[v]), float(proc.retract_s[v])
        else:
            line = follow_line(self.robot, nodes.q_point[v], height, opts.tool.approach_axis)
            if line is None:
                return None
            path = line.path
            ta = straight_duration(self.robot, path, self.timing, opts.process.approach_speed_m_s)
            tr = straight_duration(self.robot, path.reversed(), self.timing,
                                   opts.process.retract_speed_m_s)  # fmt: skip
            if not (math.isfinite(ta) and math.isfinite(tr)):
                return None
        if not self._straight_clear(path, k):
            return None
        return Standoff(level, height, np.asarray(path.q_start, dtype=float), path, ta, tr)

    def contact_radius(self) -> float:
        """The tool may touch its point's object within this distance of the point on a
        straight move, m: the task's standoff (plus the line tolerance), or the contact radius
        at a standoff of 0."""
        if self.standoff_m > 0.0:
            return self.standoff_m + LINE_TOLERANCE_M
        return self.collision.contact_radius

    def _straight_clear(self, path: HermitePath, k: int) -> bool:
        """Prove the straight move ``path`` (standoff to point ``k``) clear: the tool may touch
        the point's object over the final stretch within :meth:`contact_radius` of it."""
        from planner.cell.clearance import Allowance
        from planner.kinematics.tool import forward_position

        col = self.collision
        q, dq, ddq = path.sample_segments(_CHECK_PER_SEGMENT)
        nseg = path.n_segments
        t = np.linspace(0.0, 1.0, _CHECK_PER_SEGMENT + 1)
        s = np.concatenate([(g + t[:-1]) / nseg for g in range(nseg)] + [np.array([1.0])])
        qs = np.vstack([q[g, :-1] for g in range(nseg)] + [q[-1, -1:]])
        ds = 1.0 / (nseg * _CHECK_PER_SEGMENT)
        rate = np.abs(dq).max(axis=(0, 1)) + np.abs(ddq).max(axis=(0, 1)) * 0.5 * ds + 1e-12
        tcp = forward_position(self.robot, qs)
        near = np.linalg.norm(tcp - col.point_position(k), axis=1) <= self.contact_radius()
        run = int(np.argmin(near[::-1])) if not near.all() else len(near)  # the trailing run
        allow = []
        if run > 0:
            lo = float(s[len(s) - run]) if run < len(s) else -math.inf
            allow.append(Allowance(col.tool_bodies, col.on[k], lo, math.inf))

        def at(x: float) -> FloatArray:
            return np.asarray(path(x), dtype=float)

        res = col.world.check_path(qs, s=s, path=at, dq_ds=rate, allow=allow)
        self.checks += res.n_checks
        return res.clear

    # ---- legs -----------------------------------------------------------------------------

    def _at(self, v: int, level: int) -> Standoff | None:
        """Node ``v``'s standoff at ``level``, or its highest one below (an end that cannot be
        raised further stays); ``None`` when not even level 0 has one."""
        for lv in range(level, -1, -1):
            s = self.standoff(v, lv)
            if s is not None:
                return s
        return None

    def _line_clear(self, i: int, a: Standoff, j: int, b: Standoff) -> tuple[bool, str]:
        """Prove the joint line between the standoffs ``a`` (node ``i``) and ``b`` (``j``)
        clear; an end at its point (height 0) by the contact rule."""
        from planner.cell.pairs import EndContact, PairCollision

        col = self.collision

        def end(v: int, st: Standoff) -> EndContact | None:
            k = self.point_of(v)
            if k is None or st.height_m > 0.0:
                return None
            p = col.point_position(k)
            return EndContact(col.on[k], (float(p[0]), float(p[1]), float(p[2])))

        pc = PairCollision(col.spec, end(i, a), end(j, b))
        qa, qb = a.q, b.q
        chord = qb - qa

        def at(x: float) -> FloatArray:
            return np.asarray(qa + x * chord, dtype=float)

        res = pc.check(np.array([0.0, 1.0]), np.vstack([qa, qb]), at, np.abs(chord) + 1e-12)
        self.checks += res.n_checks
        pair = res.bodies or res.closest_pair
        return res.clear, "" if pair is None else f"{pair[0]}/{pair[1]} ({res.reason})"

    def _time_line(self, a: Standoff, b: Standoff) -> float:
        if self._timer is None:
            self._timer = PathTimer(self.robot, self.n_via, self.timing)
        line = HermitePath(a.q, b.q, n_via=self.n_via)
        t = self._timer.time(line)
        if not math.isfinite(t):
            res = time_path(self.robot, line, self.timing, timer=self._timer, verify=False)
            t = res.duration_s if res.ok else math.inf
        return float(t)

    def leg(self, i: int, j: int, line_s: float) -> RaisedLeg:
        """The OLP baseline's leg i -> j: the lowest raise level whose joint line clears;
        ``line_s`` is the joint line's time between the nodes themselves (the matrix's), s."""
        key = (i, j)
        if key not in self._legs:
            t0 = time.perf_counter()
            self._legs[key] = self._make_leg(i, j, line_s)
            self.wall_s += time.perf_counter() - t0
        return self._legs[key]

    def _make_leg(self, i: int, j: int, line_s: float) -> RaisedLeg:
        ids = self.nodes
        tried: set[tuple[int, int]] = set()
        why, top = "", (0.0, 0.0)
        for level in range(self.levels + 1):
            a, b = self._at(i, level), self._at(j, level)
            if a is None or b is None:
                bad = ids.point_id(i if a is None else j)
                why = f"the straight move at {bad!r} does not keep the margin"
                return RaisedLeg(i, j, a, b, math.inf, why)
            if (a.level, b.level) in tried:
                break  # neither end can be raised further
            tried.add((a.level, b.level))
            top = (a.height_m, b.height_m)
            clear, why = self._line_clear(i, a, j, b)
            if not clear:
                continue
            line = line_s if a.level == 0 and b.level == 0 else self._time_line(a, b)
            if not math.isfinite(line):
                return RaisedLeg(i, j, a, b, math.inf, "the joint line cannot be timed")
            return RaisedLeg(i, j, a, b, line)
        return RaisedLeg(
            i, j, None, None, math.inf,
            f"collision: the joint line still collides with the standoffs raised to "
            f"{top[0] * 1e3:.0f} mm and {top[1] * 1e3:.0f} mm: {why}",
        )  # fmt: skip


# --------------------------------------------------------------------------------------------
# The result's baselines


def build_baselines(
    task: Task,
    nodes: Nodes,
    matrix: TransferMatrix,
    minimum_s: float,
    order: Sequence[int],
    euclid: SequenceResult,
    fixed_seq: SequenceResult | None = None,
    raised: Mapping[tuple[int, int], RaisedLeg] | None = None,
) -> Baselines:
    """The baselines (computed in the ``legs`` stage, from the matrix the sequencer saw, never
    polished): the shortest tool path's order, line moves and optimized; and for a ``gtsp``
    plan the one-configuration-per-point plan. ``minimum_s`` is the plan's own cycle. With
    process moves every baseline makes the same straight moves at its nodes (rest to rest).
    ``raised`` (a task with a cell) holds the OLP baseline's legs of the tool-path order
    (:class:`RaisedStandoffs`): the conventional baseline is then theirs."""
    closed = task.return_to_start
    legs = leg_pairs(euclid.order, closed)
    dwell = task.dwell_total_s + process_s(nodes, legs)
    line = float(sum(matrix.line_duration_s[i, j] for i, j in legs)) + dwell
    optimized = float(sum(matrix.duration_s[i, j] for i, j in legs)) + dwell
    ids = [nodes.point_id(v) for v in range(nodes.n)]
    conv_order = tuple(ids[i] for i in euclid.order)
    fixed = fixed_pct = None
    if fixed_seq is not None:
        fixed_legs = leg_pairs(fixed_seq.order, closed)
        fixed_s = float(sum(matrix.duration_s[i, j] for i, j in fixed_legs))
        fixed_s += task.dwell_total_s + process_s(nodes, fixed_legs)
        fixed = OrderBaseline(tuple(ids[i] for i in fixed_seq.order), _finite_or_none(fixed_s))
        fixed_pct = saving_pct(fixed_s, minimum_s)
    length = float(sum(np.linalg.norm(nodes.positions[j] - nodes.positions[i]) for i, j in legs))
    if raised is None:
        conventional = ConventionalBaseline(
            order=conv_order,
            cycle_time_s=_finite_or_none(line),
            tool_path_length_m=length,
            legs=tuple(
                BaselineLeg(ids[i], ids[j], _finite_or_none(float(matrix.line_duration_s[i, j])))
                for i, j in legs
            ),
        )
    else:
        via = {p: (float(matrix.duration_s[p]), process_s(nodes, [p])) for p in legs}
        standoff = 0.0 if nodes.process is None else nodes.process.standoff_m
        conventional, line = _olp_conventional(
            task, ids, conv_order, length, legs, raised, via, standoff
        )
    return Baselines(
        conventional=conventional,
        conventional_optimized=OrderBaseline(conv_order, _finite_or_none(optimized)),
        minimum_time=OrderBaseline(tuple(ids[i] for i in order), minimum_s),
        saving_vs_conventional_pct=saving_pct(line, minimum_s),
        saving_vs_conventional_optimized_pct=saving_pct(optimized, minimum_s),
        fixed_spin=fixed,
        saving_vs_fixed_spin_pct=fixed_pct,
    )


def _olp_conventional(
    task: Task,
    ids: Sequence[str],
    conv_order: tuple[str, ...],
    length: float,
    legs: Sequence[tuple[int, int]],
    raised: Mapping[tuple[int, int], RaisedLeg],
    via: Mapping[tuple[int, int], tuple[float, float]],
    standoff_m: float,
) -> tuple[ConventionalBaseline, float]:
    """The conventional baseline of a cell task from its OLP legs, and its cycle (s, ``inf``
    when a leg failed). ``via`` holds each leg's collision-free transfer between the nodes'
    standoffs (the matrix's, ``inf`` if it failed) and its straight moves there, rest to rest
    (s): a leg no raise clears follows that transfer (:func:`olp_failed`)."""
    out: list[BaselineLeg] = []
    failed: list[PairFailure] = []
    straight = 0.0
    total = 0.0
    for i, j in legs:
        r = raised.get((i, j))
        if r is None:  # its joint line cannot be timed: the leg was never searched
            r = RaisedLeg(i, j, None, None, math.inf, "the joint line cannot be timed")
        if r.failure is None:
            straight += r.process_s
            total += r.duration_s
        elif math.isfinite(via[i, j][0]):  # the transfer's via points, not the joint line
            line_s, process = via[i, j]
            out.append(BaselineLeg(ids[i], ids[j], line_s, standoff_m=standoff_m,
                                   process_s=process, raised=False, via_points=True))  # fmt: skip
            straight += process
            total += line_s + process
            continue
        else:
            failed.append(PairFailure(ids[i], ids[j], r.failure))
            total = math.inf
        heights = [s.height_m for s in (r.start, r.end) if s is not None and s.path is not None]
        out.append(
            BaselineLeg(
                ids[i],
                ids[j],
                _finite_or_none(r.line_s),
                standoff_m=max(heights) if heights and r.failure is None else None,
                process_s=r.process_s if r.failure is None else None,
                raised=r.raised if r.failure is None else None,
                failure=r.failure,
            )
        )
    cycle = total + task.dwell_total_s
    return (
        ConventionalBaseline(
            order=conv_order,
            cycle_time_s=_finite_or_none(cycle),
            tool_path_length_m=length,
            legs=tuple(out),
            collision_free=not failed,
            failed_legs=tuple(failed),
            raised_legs=sum(1 for leg in out if leg.raised),
            via_legs=sum(1 for leg in out if leg.via_points),
            straight_s=straight if not failed else None,
        ),
        cycle,
    )


def olp_failed(leg: RaisedLeg, transfer_s: float) -> bool:
    """True when an OLP leg has no collision-free move: no raise of its standoffs clears the
    joint line and the matrix's transfer between the standoffs (``transfer_s``, s) failed too.
    A leg whose joint line never clears but whose transfer exists follows the transfer's path
    (its via points, as an OLP programmer would teach them), rest to rest."""
    return leg.failure is not None and not math.isfinite(transfer_s)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
