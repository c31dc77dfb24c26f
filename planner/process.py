"""Process moves of axis points: the approach from the standoff, the dwell, the retract.

With ``options.process.standoff_m`` > 0 (default 0.02 m for a task with a ``cell``, 0 without
one) a visit to a point with an ``axis`` is: the approach along the axis from its standoff
``p - d a`` to the point (a straight tool line, :func:`planner.timing.straight.follow_line`),
the dwell, then the retract back to the standoff (the same line in the other direction, timed
on its own: under gravity it is not the approach's time). The transfers run between standoffs.
Position-only points (3-axis arms) and a separate start configuration get no straight moves.

:func:`process_candidates` (in the ``ik`` stage, on the plan's workers when it has them)
follows the line of every candidate configuration of every axis point and drops those that
cannot follow it (singular, joint limits, off the line) or that collide on it (with a cell: the
standoff configuration keeps the margin against everything, the line's waypoints too except the
tool against the point's own ``on`` object); a point with no candidate left is refused
(:class:`~planner.exceptions.IKError` naming it). :class:`ProcessMoves` holds every node's
point configuration, approach path and times; :meth:`ProcessMoves.pair_cost` is the node cost
the sequencer sees beside the transfers (``retract_i + approach_j`` on every pair i -> j): a
candidate whose straight moves are slow loses.

The node times are the compiled TOPP-RA pass's (:func:`~planner.timing.straight.
straight_duration`); the legs re-time the chosen ones with toppra and verify them
(:mod:`planner.legs`).
"""

from __future__ import annotations

import concurrent.futures as cf
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.chunks import executor_workers, map_chunks
from planner.exceptions import IKError
from planner.timing.straight import follow_line, straight_duration
from planner.timing.timer import TimingParams
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.candidates import PointCandidates
    from planner.cell.pairs import CollisionSpec
    from planner.collision import TaskCollision
    from planner.kinematics.robot import Robot
    from planner.options import ProcessOptions
    from planner.task import Task
    from planner.timing.path import HermitePath

__all__ = ["STANDOFF_SUFFIX", "CandidateLines", "ProcessMoves", "candidate_line", "line_error",
           "line_failure", "process_candidates", "standoff_of"]  # fmt: skip


STANDOFF_SUFFIX = "@standoff"
"""A standoff's id in the legs: the point's id and this suffix."""


def standoff_of(point_id: str) -> str:
    """The id of a point's standoff in the legs (``"h0@standoff"``)."""
    return point_id + STANDOFF_SUFFIX


@dataclass(frozen=True, eq=False)
class CandidateLines:
    """The straight moves of one point's candidates (:func:`process_candidates`).

    Attributes
    ----------
    paths
        (c,) each candidate's approach path, standoff (s = 0) to point (s = 1); ``None`` for a
        point without straight moves.
    approach_s, retract_s
        (c,) their rest-to-rest times, s.
    """

    paths: tuple[HermitePath | None, ...]
    approach_s: FloatArray
    retract_s: FloatArray


@dataclass(frozen=True, eq=False)
class ProcessMoves:
    """The straight moves of every node of a plan.

    Attributes
    ----------
    standoff_m
        The standoff, m.
    q_point
        (n, n_dof) every node's configuration at its point (the node's own ``q`` is its
        standoff's where it has straight moves), rad.
    paths
        (n,) every node's approach path (``None``: no straight moves, e.g. a start
        configuration or a position-only point).
    approach_s, retract_s
        (n,) their times, s (0 without straight moves).
    """

    standoff_m: float
    q_point: FloatArray
    paths: tuple[HermitePath | None, ...]
    approach_s: FloatArray
    retract_s: FloatArray

    def has_line(self, v: int) -> bool:
        """Whether node ``v`` has straight moves."""
        return self.paths[v] is not None

    def pair_cost(self) -> FloatArray:
        """(n, n) the process time of a transfer i -> j: the retract at i and the approach at
        j, s (added to T_ij for the sequencer)."""
        return np.asarray(self.retract_s[:, None] + self.approach_s[None, :], dtype=float)

    def legs_cost(self, legs: Sequence[tuple[int, int]]) -> float:
        """The process time of the transfers ``legs``, s."""
        return float(sum(self.retract_s[i] + self.approach_s[j] for i, j in legs))


def process_candidates(
    task: Task,
    robot: Robot,
    cands: Sequence[PointCandidates],
    collision: TaskCollision | None,
    standoff_m: float,
    executor: cf.Executor | None = None,
) -> tuple[list[PointCandidates], list[CandidateLines]]:
    """Follow every axis point candidate's tool line (see the module docstring); the
    candidates that can, and their lines.

    With an ``executor`` (the plan's workers) the points' lines are followed there, in
    :data:`LINE_CHUNKS_PER_WORKER` chunks of consecutive points per worker (the collision
    world rebuilt once per worker from its spec, as the transfers' is); the lines are the same
    as in this process (a chunk whose worker fails is followed here instead).

    Raises
    ------
    IKError
        Points none of whose candidates can follow the line or keep the margin along it: all
        of them in one error (``field`` the first one's ``points[k].position``, ``value``
        their ids).
    """
    from planner.collision import subset_candidates

    lines = _all_lines(task, robot, cands, collision, standoff_m, executor)
    out_c: list[PointCandidates] = []
    out_l: list[CandidateLines] = []
    bad: list[tuple[int, str]] = []
    for k, c in enumerate(cands):
        point = task.points[k]
        if point.axis is None:
            out_c.append(c)
            out_l.append(CandidateLines((None,) * c.n, np.zeros(c.n), np.zeros(c.n)))
            continue
        paths: list[HermitePath] = []
        ta: list[float] = []
        tr: list[float] = []
        keep: list[int] = []
        why = _NOT_FOLLOWED
        for i in range(c.n):
            got = lines[k][i]
            if isinstance(got, str):
                why = got if got != _NOT_FOLLOWED else why
                continue
            keep.append(i)
            paths.append(got[0])
            ta.append(got[1])
            tr.append(got[2])
        if not keep:
            bad.append((k, f"in all {c.n} configuration(s): {why}"))
            out_c.append(c)
            out_l.append(CandidateLines((None,) * c.n, np.zeros(c.n), np.zeros(c.n)))
            continue
        idx = np.asarray(keep, dtype=np.int64)
        out_c.append(c if len(keep) == c.n else subset_candidates(c, idx))
        out_l.append(CandidateLines(tuple(paths), np.asarray(ta), np.asarray(tr)))
    if bad:
        raise line_error(task, bad, standoff_m)
    return out_c, out_l


_NOT_FOLLOWED = "the straight line cannot be followed (singular, joint limits or off the line)"

LINE_CHUNKS_PER_WORKER = 4
""":func:`process_candidates` on workers: chunks of consecutive points per worker."""

Line = tuple["HermitePath", float, float] | str
"""A candidate's straight moves (approach path, approach and retract times, s) or why none."""
Collide = Callable[[FloatArray, bool], list[list[tuple[str, str, float]]]]
"""``collide(q, at_point)``: the pairs within the margin of each configuration of ``q``
(at the point: the tool may touch the point's object)."""


@dataclass(frozen=True)
class _LineSettings:
    """What following a candidate's line needs besides the robot (picklable)."""

    standoff_m: float
    approach_axis: tuple[float, ...]
    timing: TimingParams
    approach_speed_m_s: float | None
    retract_speed_m_s: float | None

    @classmethod
    def of(cls, task: Task, standoff_m: float) -> _LineSettings:
        opts: ProcessOptions = task.options.process
        return cls(float(standoff_m), tuple(float(x) for x in task.options.tool.approach_axis),
                   task.options.transfer.timing, opts.approach_speed_m_s,
                   opts.retract_speed_m_s)  # fmt: skip


def _line(robot: Robot, q: FloatArray, settings: _LineSettings, collide: Collide | None) -> Line:
    """:func:`candidate_line` from its settings and collision check."""
    line = follow_line(robot, q, settings.standoff_m, settings.approach_axis)
    if line is None:
        return _NOT_FOLLOWED
    if collide is not None:
        (at_standoff,) = collide(line.q_standoff, False)
        on_line = collide(line.waypoints, True)
        if at_standoff or any(on_line):
            hit = at_standoff or next(b for b in on_line if b)
            return "collides on its straight line: " + ", ".join(
                f"{a}/{b} at {d * 1e3:.1f} mm" for a, b, d in hit[:3]
            )
    timing = settings.timing
    a = straight_duration(robot, line.path, timing, settings.approach_speed_m_s)
    r = straight_duration(robot, line.path.reversed(), timing, settings.retract_speed_m_s)
    if not (math.isfinite(a) and math.isfinite(r)):
        return "its straight moves cannot be timed within the limits"
    return line.path, a, r


def candidate_line(
    task: Task,
    robot: Robot,
    k: int,
    q: FloatArray,
    collision: TaskCollision | None,
    standoff_m: float,
) -> Line:
    """The straight moves of axis point ``k`` from its configuration ``q`` (n_dof,) rad: the
    approach path (standoff to point) and the approach and retract times, s; or why there are
    none (the line cannot be followed, collides, or cannot be timed)."""
    collide: Collide | None = None
    if collision is not None:
        tc = collision

        def collide(qs: FloatArray, at_point: bool) -> list[list[tuple[str, str, float]]]:
            return tc.collisions(qs, k if at_point else None)

    return _line(robot, q, _LineSettings.of(task, standoff_m), collide)


def lines_on_worker(
    robot: Robot,
    spec: CollisionSpec | None,
    settings: _LineSettings,
    points: Sequence[tuple[str | None, FloatArray]],
) -> list[list[Line]]:
    """The lines of a chunk of points, each ``(its object's name, (c, n_dof) candidates)``, in
    a worker: the world is this process's of ``spec`` (built on first use). Top-level and
    picklable, so that any executor runs it."""
    from planner.cell.clearance import Allowance
    from planner.collision import margin_pairs

    out: list[list[Line]] = []
    world, tool = spec.world() if spec is not None else (None, ())
    for on, q in points:
        collide: Collide | None = None
        if spec is not None:
            near = (Allowance(tool, on),) if on is not None else ()

            def collide(
                qs: FloatArray, at_point: bool, w: Any = world, allow: Any = near
            ) -> list[list[tuple[str, str, float]]]:
                return margin_pairs(w, spec.margin, qs, allow if at_point else ())

        out.append([_line(robot, qi, settings, collide) for qi in np.atleast_2d(q)])
    return out


def _all_lines(
    task: Task,
    robot: Robot,
    cands: Sequence[PointCandidates],
    collision: TaskCollision | None,
    standoff_m: float,
    executor: cf.Executor | None,
) -> dict[int, list[Line]]:
    """Every axis point's candidates' lines, by point index (on ``executor`` when given)."""
    axis = [k for k in range(len(cands)) if task.points[k].axis is not None]

    def here(ks: Sequence[int]) -> list[list[Line]]:
        return [[candidate_line(task, robot, k, q, collision, standoff_m) for q in cands[k].q]
                for k in ks]  # fmt: skip

    if executor is None or len(axis) < 2:
        return dict(zip(axis, here(axis), strict=True))
    settings = _LineSettings.of(task, standoff_m)
    spec = None if collision is None else collision.spec
    n_chunks = min(len(axis), LINE_CHUNKS_PER_WORKER * executor_workers(executor))
    chunks = [c.tolist() for c in np.array_split(np.asarray(axis), n_chunks) if c.size]
    done = map_chunks(
        executor, lines_on_worker, chunks, robot, spec, settings, local=here,
        payload=lambda ch: [(None if collision is None else collision.on[k], cands[k].q)
                            for k in ch],
        what=lambda ch: f"straight lines of points {ch[0]}-{ch[-1]}",
    )  # fmt: skip
    return {k: lines for ch, got in zip(chunks, done, strict=True)
            for k, lines in zip(ch, got, strict=True)}  # fmt: skip


def line_error(task: Task, bad: Sequence[tuple[int, str]], standoff_m: float) -> IKError:
    """The error of the axis points ``bad`` (index, why) that no configuration approaches along
    their axis (``field`` the first one's ``points[k].position``, ``value`` their ids)."""
    listing = "; ".join(f"{task.points[k].id!r} (index {k}) {why}" for k, why in bad)
    k0 = bad[0][0]
    return IKError(
        f"{len(bad)} of {task.n_points} task points cannot be approached along their axis "
        f"from a {standoff_m * 1e3:g} mm standoff (options.process.standoff_m): "
        f"{listing}"[:2000],
        field=f"points[{k0}].position",
        index=k0,
        value=[task.points[k].id for k, _ in bad],
    )


def line_failure(
    task: Task,
    robot: Robot,
    k: int,
    q: FloatArray,
    collision: TaskCollision | None,
    standoff_m: float,
) -> str | None:
    """None when one of axis point ``k``'s configurations ``q`` (c, n_dof) rad makes its
    straight moves (:func:`candidate_line`; they are tried in order until one does); else why
    none does, in :func:`process_candidates`' words."""
    why = _NOT_FOLLOWED
    for qi in q:
        got = candidate_line(task, robot, k, qi, collision, standoff_m)
        if not isinstance(got, str):
            return None
        why = got if got != _NOT_FOLLOWED else why
    return why
