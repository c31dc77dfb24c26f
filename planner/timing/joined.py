"""Joined motions: retract, transfer and approach as one path, timed as one TOPP-RA problem.

A process point's retract, the transfer to the next standoff and the next approach need not
stop at the standoffs (:mod:`planner.process`). :func:`join_paths` concatenates their
:class:`~planner.timing.path.HermitePath` pieces into one Hermite path on uniform knots: every
piece keeps its own segments exactly (a segment's Hermite data ``[P_k, h M_k, P_k+1, h M_k+1]``
is unchanged when its tangents are rescaled by the ratio of the knot spacings), and at each
join the tangent is the straight piece's, so the straight parts stay the very splines that
follow the tool line and the transfer's end tangent turns to meet them (C1 at the standoffs).
The joined path is timed rest to rest (at the two points) by
:func:`~planner.timing.timer.time_path`, with the tool speed limits of the straight parts
(:class:`~planner.timing.straight.ToolSpeedTimer` on their parameter ranges), so the robot
passes the standoffs at speed.

:class:`TrajectoryPiece` is one piece of the joined trajectory in its own time (from 0 to its
duration), a :class:`~planner.timing.timer.Trajectory` for the legs, the verification and the
exports (``duration_s``, ``sample``, ``at``, ``path``): the velocity at its ends is the joined
motion's, not zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from planner.exceptions import PathError
from planner.timing.path import HermitePath, hermite_basis
from planner.timing.straight import ToolSpeedTimer
from planner.timing.timer import (
    TimingParams,
    TimingResult,
    TimingStatus,
    Trajectory,
    TrajectorySamples,
    time_path,
)
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "JoinedPath",
    "KnotPath",
    "KnotTimer",
    "TrajectoryPiece",
    "join_paths",
    "joined_duration",
    "split_trajectory",
    "time_joined",
]


@dataclass(frozen=True, eq=False)
class KnotPath(HermitePath):
    """A cubic Hermite joint path on non-uniform knots ``knot_s`` (0 = s_0 < ... < s_S = 1):
    segment k on [s_k, s_k+1] has the data ``[P_k, h_k M_k, P_k+1, h_k M_k+1]`` (h_k its
    length, M the tangents dq/ds at the knots), so it is C1 in s wherever the pieces joined
    into it meet with equal dq/ds. Built by :func:`join_paths`; timed by :func:`time_joined`
    (a grid of ``per_segment`` intervals in every segment)."""

    knot_s: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        HermitePath.__post_init__(self)
        k = np.asarray(self.knot_s, dtype=float)
        if k.shape != (self.n_segments + 1,) or not np.all(np.diff(k) > 0.0):
            raise PathError(
                f"knot_s: expected {self.n_segments + 1} increasing values, got {k.shape}",
                field="knot_s",
            )
        object.__setattr__(self, "knot_s", k)

    @property
    def knots(self) -> FloatArray:
        """(S + 1,) the knot parameters."""
        return self.knot_s

    def _segment_coefficients(self) -> FloatArray:
        h = np.diff(self.knot_s)[:, None]
        P, M = self._points, self._tangents
        return np.stack([P[:-1], h * M[:-1], P[1:], h * M[1:]], axis=1)

    def __call__(self, s: FloatArray | float, order: int = 0) -> FloatArray:
        scalar = np.ndim(s) == 0
        ss = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, 1.0)
        k = self.knot_s
        idx = np.clip(np.searchsorted(k, ss, side="right") - 1, 0, self.n_segments - 1)
        h = k[idx + 1] - k[idx]
        t = (ss - k[idx]) / h
        basis = hermite_basis(t, order)
        coef = self._segment_coefficients()[idx]
        out = np.einsum("mk,mkn->mn", basis, coef) / (h[:, None] ** order)
        return np.asarray(out[0] if scalar else out, dtype=float)

    def sample_segments(self, per_segment: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.linspace(0.0, 1.0, per_segment + 1)
        coef = self._segment_coefficients()
        h = np.diff(self.knot_s)[:, None, None]
        out = []
        for order in (0, 1, 2):
            basis = hermite_basis(t, order)
            out.append(np.einsum("tk,skn->stn", basis, coef) / h**order)
        return out[0], out[1], out[2]

    def gridpoints(self, per_segment: int) -> FloatArray:
        """The timing grid: ``per_segment`` equal intervals in every segment."""
        k = self.knot_s
        t = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
        g = (k[:-1, None] + np.diff(k)[:, None] * t[None, :]).ravel()
        return np.append(g, 1.0)

    def reversed(self) -> HermitePath:
        raise PathError("a joined path is not reversed", field="path")


@dataclass(frozen=True, eq=False)
class JoinedPath:
    """Pieces joined into one path (:func:`join_paths`).

    Attributes
    ----------
    path
        The joined path on s in [0, 1].
    breaks
        (m + 1,) the parameters where the m pieces begin and end (0 first, 1 last); they are
        knots of ``path``.
    pieces
        The pieces as joined (a transfer's end tangents turned to meet the straight pieces),
        each on its own parameter.
    """

    path: KnotPath
    breaks: FloatArray
    pieces: tuple[HermitePath, ...]


SUBDIVIDE_TRANSFER = 8
"""Each transfer segment is split into this many in a joined path (exact subdivisions), so
that its share of the timing grid stays near a rest-to-rest transfer's."""


def _subdivided(p: HermitePath, n: int) -> tuple[FloatArray, FloatArray]:
    """Knot points and tangents (dq/du, u the piece's own parameter) of ``p`` with every
    segment split into ``n`` (the same curve)."""
    u = np.linspace(0.0, 1.0, p.n_segments * n + 1)
    return p(u), p(u, 1)


def join_paths(
    pieces: Sequence[HermitePath], straight: Sequence[bool], stretch: float = 1.0
) -> JoinedPath:
    """The pieces (each ending where the next begins) as one C1 path (see the module
    docstring): a straight piece is kept as it is; a transfer's end tangent at a join takes
    the straight neighbour's direction and its own length times ``stretch``, and each
    piece's share of the parameter is chosen so that dq/ds is continuous there."""
    n = len(pieces)
    pts: list[FloatArray] = []
    tans: list[FloatArray] = []
    new_pieces: list[HermitePath] = []
    for k, p in enumerate(pieces):
        if straight[k]:
            pts.append(p.points)
            tans.append(p.tangents)
            new_pieces.append(p)
            continue
        tan = p.tangents.copy()
        for end, nb in ((0, k - 1), (-1, k + 1)):
            if 0 <= nb < n and straight[nb]:
                d = pieces[nb].tangents[-1 if end == 0 else 0]
                length = float(np.linalg.norm(tan[end]))
                if length <= 1e-12:
                    length = float(np.linalg.norm(p.q_end - p.q_start))
                tan[end] = d / max(float(np.linalg.norm(d)), 1e-300) * length * stretch
        turned = HermitePath(p.q_start, p.q_end, offsets=p.offsets,
                             tangent_offsets=tan - (p.q_end - p.q_start))  # fmt: skip
        new_pieces.append(turned)
        q, dq = _subdivided(turned, SUBDIVIDE_TRANSFER)
        pts.append(q)
        tans.append(dq)
    # Shares of s: piece k spans lam_k, its tangents dq/ds = (dq/du) / lam_k; continuity at
    # each join fixes lam_k+1 / lam_k = |dq/du of k+1 at 0| / |dq/du of k at 1|.
    lam = [1.0]
    for k in range(1, n):
        a = float(np.linalg.norm(tans[k - 1][-1]))
        b = float(np.linalg.norm(tans[k][0]))
        lam.append(lam[-1] * (b / a if a > 1e-300 and b > 1e-300 else 1.0))
    total = sum(lam)
    lam = [x / total for x in lam]
    knots: list[FloatArray] = []
    points: list[FloatArray] = []
    tangents: list[FloatArray] = []
    breaks = [0.0]
    s0 = 0.0
    for k in range(n):
        m = pts[k].shape[0] - 1
        u = np.linspace(0.0, 1.0, m + 1)
        ks = s0 + lam[k] * u
        first = 0 if k == 0 else 1
        knots.append(ks[first:])
        points.append(pts[k][first:])
        tangents.append(tans[k][first:] / lam[k])
        s0 += lam[k]
        breaks.append(s0)
    K = np.concatenate(knots)
    K[-1] = 1.0
    breaks[-1] = 1.0
    P = np.vstack(points)
    M = np.vstack(tangents)
    chord = P[-1] - P[0]
    frac = np.linspace(0.0, 1.0, P.shape[0])[1:-1, None]
    path = KnotPath(P[0], P[-1], offsets=P[1:-1] - (P[0] + frac * chord),
                    tangent_offsets=M - chord, knot_s=K)  # fmt: skip
    return JoinedPath(path, np.asarray(breaks, dtype=float), tuple(new_pieces))


class KnotTimer(ToolSpeedTimer):
    """The timer of a :class:`KnotPath`: its grid has ``per_segment`` intervals in every
    segment (non-uniform in s), the tool speed limits on the given ranges."""

    def __init__(
        self,
        robot: Robot,
        path: KnotPath,
        params: TimingParams | None,
        limits: Sequence[tuple[float, float, float]],
    ) -> None:
        super().__init__(robot, path.n_via, params, limits)
        self.gridpoints = path.gridpoints(self.per_segment)
        self.delta = np.diff(self.gridpoints)


def _timer(
    robot: Robot, joined: JoinedPath, params: TimingParams, speeds: Sequence[float | None]
) -> KnotTimer:
    b = joined.breaks
    limits = [(b[k], b[k + 1], v) for k, v in enumerate(speeds) if v is not None]
    return KnotTimer(robot, joined.path, params, limits)


def joined_duration(
    robot: Robot,
    joined: JoinedPath,
    params: TimingParams | None,
    speeds: Sequence[float | None],
) -> float:
    """The compiled TOPP-RA pass's rest-to-rest time of the joined path (piece ``k`` under
    the tool speed limit ``speeds[k]``), s; ``inf`` when it cannot be timed."""
    timer = _timer(robot, joined, params or TimingParams(), speeds)
    if timer.check_positions(joined.path) > 0.0:
        return math.inf
    duration, status, _, _ = timer.solve(joined.path)
    return float(duration) if status is TimingStatus.OK else math.inf


def time_joined(
    robot: Robot,
    joined: JoinedPath,
    params: TimingParams | None,
    speeds: Sequence[float | None],
    *,
    verify: bool = True,
) -> TimingResult:
    """Time the joined path rest to rest with toppra, piece ``k`` under the tool speed limit
    ``speeds[k]`` (m/s; ``None``: none), verified (``verify``)."""
    params = params or TimingParams()
    timer = _timer(robot, joined, params, speeds)
    return time_path(robot, joined.path, params, timer=timer, verify=verify)


@dataclass(frozen=True, eq=False)
class TrajectoryPiece(Trajectory):
    """The part of the joined trajectory ``whole`` between its times ``t0`` and ``t1``, in its
    own time from 0 (see the module docstring); ``path`` is the piece's own path (the same
    curve). Not reversible."""

    whole: Trajectory | None = None
    t0: float = 0.0
    t1: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "_param", None)

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.t1 - self.t0

    @property
    def stage_times_s(self) -> FloatArray:
        raise NotImplementedError("a trajectory piece has no stages of its own")

    def at(self, t: FloatArray) -> TrajectorySamples:
        """Evaluate at times ``t`` from the piece's start (s, within [0, duration])."""
        whole = self.whole
        assert whole is not None
        t = np.asarray(t, dtype=np.float64)
        tt = np.clip(t, 0.0, self.duration_s) + self.t0
        T = whole.duration_s
        # Trajectory.at puts its first and last query at rest (the whole's ends): pad them.
        smp = whole.at(np.concatenate([[0.0], tt, [T]]))
        qd = smp.qd[1:-1].copy()
        qd[(tt <= 0.0) | (tt >= T)] = 0.0
        return TrajectorySamples(t=t.copy(), q=smp.q[1:-1], qd=qd, qdd=smp.qdd[1:-1])

    def reversed(self) -> Trajectory:
        raise NotImplementedError("a trajectory piece is not reversed")


def split_trajectory(joined: JoinedPath, traj: Trajectory) -> list[TrajectoryPiece]:
    """The pieces of the joined trajectory ``traj`` of ``joined`` (its breaks are knots of
    its path, hence gridpoints)."""
    g = traj.gridpoints
    ts = traj.stage_times_s
    idx = [int(np.argmin(np.abs(g - b))) for b in joined.breaks]
    times = [float(ts[i]) for i in idx]
    times[0], times[-1] = 0.0, traj.duration_s
    return [
        TrajectoryPiece(
            joined.pieces[k],
            g[idx[k] : idx[k + 1] + 1].copy(),
            traj.sd[idx[k] : idx[k + 1] + 1].copy(),
            whole=traj,
            t0=times[k],
            t1=times[k + 1],
        )
        for k in range(len(joined.pieces))
    ]
