"""Fastest rest-to-rest transfer between two joint configurations.

The path is a cubic Hermite curve through K via points (:class:`planner.timing.path.HermitePath`);
its via-point offsets and knot tangents are optimized with adaptive Nelder-Mead (scipy) to minimize
the TOPP-RA time, starting from — and never returning anything slower than — the straight joint
line. The search uses the fast time-only timer on a search grid; the answer is re-timed with
toppra on the (finer) final grid, verified, and compared with the straight line on that same grid.

Search method, by measurement (``tests/benchmarks/bench_transfer6.py``: the six-axis UR5,
24 search parameters at K = 1, 24 seeded pairs; capture = share of the free-path gain, median):
the initial simplex matters most. With steps of 0.1 rad (offsets) and 0.3 (tangents) adaptive
Nelder-Mead captured 0.67 at 600 evaluations; with 0.3 rad and 1.0, the defaults now, 0.75 at
600 (~0.11 s per pair) and ``coarse-nelder-mead`` (a cheap coarse-grid phase first) 0.82 at 600
(~0.16 s). On the three-axis ``arm3`` (12 parameters, 40 seeded pairs) the larger steps are
also a little faster (mean -0.07 %), while the coarse phase is not (+0.03 %: there 600
evaluations already converge). Hence ``auto``, the default: ``nelder-mead`` for a search of at
most :data:`AUTO_COARSE_ABOVE` parameters (three joints at K = 1), ``coarse-nelder-mead``
above. CMA-ES (the ``cmaes`` package) captured 0.65-0.66 at 600 and 0.76 at 1000 evaluations,
at more overhead; COBYQA (scipy, a model-based trust region) 0.74 at 600 evaluations but at
~2-4 s of its own overhead per pair; L-BFGS-B on finite differences and Powell 0.57-0.58:
none is worth it.

Warm start (``initial``): starting from a nearby pair's solution reaches the cold search's
quality in about a quarter of the evaluations (UR5, neighbours within ~0.05 rad per joint). It is
an explicit input, so a result stays a function of its inputs. The planner's matrix warm-starts
only from a pair's own reverse transfer (robots that are not time-reversible; see
:mod:`planner.matrix.fill`): a neighbour would be whichever pair happened to be computed first,
which content-keyed caching and resume cannot allow (see ``bench_transfer6.py``).

A task with a cell (``collision``, a :class:`~planner.cell.pairs.PairCollision`): the search
above runs first and its answer is kept when the exact check proves it clear; otherwise a
second search treats collision as a constraint (a proxy penalty, starts that lift the tool
away from the part) and only a path proved clear is returned, else the pair is FAILED with
reason ``collision`` (:func:`_clear_transfer`). Measured (``tests/benchmarks/bench_cell.py``,
``ur5-cell``, 12 seeded pairs, 8 of whose unconstrained optimum collides): 0.87 s of CPU per
pair against 0.29 s without the cell (3.0x; ~1.5-1.8x on a pair the cell leaves clear, 3-6x on
one it blocks), no pair failed.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import TransferError
from planner.params import params_as_dict, params_from_dict
from planner.timing.path import HermitePath
from planner.timing.timer import (
    PathTimer,
    TimingParams,
    TimingResult,
    TimingStatus,
    time_path,
    verify_trajectory,
)
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.cell.pairs import PairCollision
    from planner.kinematics.robot import Robot

__all__ = ["TransferParams", "TransferResult", "TransferStatus", "optimize_transfer"]

logger = logging.getLogger(__name__)

_OPTIMIZERS = ("auto", "nelder-mead", "coarse-nelder-mead", "none")
AUTO_COARSE_ABOVE = 12
"""``auto``: searches of more parameters than this use ``coarse-nelder-mead`` (see above)."""
AUTO_POLISH_FACTOR = 5.0
"""``polish_evaluations`` ``None``: the legs of the final order get this many times
``max_evaluations`` more, where the search has more than :data:`AUTO_COARSE_ABOVE` parameters."""

POLISH_LEGS = 48
"""``polish_legs``' default: a plan polishes up to this many legs' worth (``polish_evaluations``
each) in all."""

SEARCH_POINTS = 1500
"""``search_points``' default: plans of up to this many points search every pair with the full
``max_evaluations``."""
MIN_SEARCH_EVALUATIONS = 150
"""The least search budget of a pair in a plan larger than ``search_points`` (see
:meth:`TransferParams.for_plan`)."""
LEG_STEP_SCALE = 0.5
"""The initial simplex of a scaled-down search: steps of this share of the leg's largest joint
move (capped at ``offset_step_rad`` and ``tangent_step``)."""

COARSE_BUDGET_FACTOR = 2
"""``coarse-nelder-mead``: evaluations of the coarse phase per evaluation of ``max_evaluations``."""
COARSE_INTERVAL_DIVISOR = 4
"""``coarse-nelder-mead``: the coarse grid has ``search_intervals`` / this many stages (>= 8)."""
REFINE_STEP_SCALE = 0.3
"""``coarse-nelder-mead``: initial steps of the search proper, as a share of the coarse ones."""


class TransferStatus(enum.Enum):
    """Outcome of one transfer."""

    OK = "ok"
    FAILED = "failed"
    """Not even the straight line can be timed (e.g. gravity exceeds a torque limit)."""


@dataclass(frozen=True, slots=True)
class TransferParams:
    """Settings of :func:`optimize_transfer`.

    Attributes
    ----------
    n_via
        K, number of Hermite via points.
    free_tangents
        Optimize the knot tangents (end tangents included) besides the via-point offsets.
    optimizer
        ``"auto"`` (the default: ``"nelder-mead"`` for a search of at most
        :data:`AUTO_COARSE_ABOVE` parameters, else ``"coarse-nelder-mead"``; see the module
        docstring), ``"nelder-mead"`` (adaptive), ``"coarse-nelder-mead"``, or ``"none"`` for
        the straight line only. ``"coarse-nelder-mead"`` first runs Nelder-Mead for
        ``2 * max_evaluations`` evaluations on a grid of ``search_intervals / 4`` stages (each
        ~4x cheaper), then the search proper from its best point with steps x 0.3 (about 1.5x
        the time of ``"nelder-mead"`` at the same budget). Its coarse evaluations are counted
        in :attr:`TransferResult.evaluations` besides ``max_evaluations``.
    max_evaluations
        Budget of path evaluations of the search (the line's included).
    offset_step_rad
        Initial simplex step of each via-point offset, rad (or m).
    tangent_step
        Initial simplex step of each tangent component, rad per unit path parameter.
    search_intervals
        TOPP-RA stages of the search grid (fast evaluations).
    polish_evaluations
        Evaluations by which the plan continues the search of every leg of its final order,
        from that leg's solution (0: none; the coarse phase of ``coarse-nelder-mead`` comes on
        top, as in the search). ``None`` (the default): 5 x ``max_evaluations``
        where the search has more than 12 parameters (more than three joints at K = 1), where
        600 evaluations leave the search short of converged, else 0. Measured on the UR5's
        40-hole panel (seed 0): 1500 more evaluations per leg cut the legs' sum by 0.58 %,
        3000 by 0.66 % (~0.9 s of CPU per leg), 4000 by 0.69 %. Only the n legs of the order
        are polished, never the matrix (on that panel the polish is 21 s of a 65 s plan on 2
        cores); a long order shares ``polish_legs`` legs' worth (:meth:`polish_plan`).
    polish_legs
        The polish budget of a plan, in legs (:meth:`polish_plan`). An order of n legs up to
        this many has every leg polished with the full budget (as before it existed). A
        longer order gets ``polish_legs`` legs' worth scaled by ``polish_legs / n`` (its
        legs are shorter and gain less: continuous at n = ``polish_legs``, then falling),
        split evenly over its legs, each getting at least the search's own
        ``max_evaluations``; where even that is too much only the legs with the largest
        expected gain are polished (the longest moves: the leg's velocity lower bound; ties by
        node pair). Measured on the UR5's 40- and 120-hole panels the polish gains about the
        same on every leg (0.02 to 1.1 ms; no cheap predictor ranked the gains well on both)
        and half the evaluations keep ~90 % of the gain, so an even split beats polishing a
        few legs fully there. On the UR10's 245-hole panel (2026-12-22) 48 legs' worth (240
        legs x 600 evaluations) took 25.6 s of a 151 s plan for 8.2 ms (0.07 % of the cycle);
        the 60 longest legs alone gained 3.9 ms: the scaled budget (47 legs) keeps about
        that for a fifth of the time. Each leg's polish is a function of the leg and its
        budget alone: the plan stays a deterministic function of the request.
    search_points
        Plans of up to this many points search every pair with ``max_evaluations``; a plan of
        n larger points with ``max_evaluations * search_points / n`` each, at least
        :data:`MIN_SEARCH_EVALUATIONS` (:meth:`for_plan`), from a simplex on the leg's scale
        (``step_scale`` :data:`LEG_STEP_SCALE` unless set). Measured on 60 neighbour pairs of a
        5000-hole arm3 panel (legs of 0.013 rad, 1 cm): with the fixed 0.3 rad steps 300
        evaluations found nothing over the straight line (600: 0.40 % under it), while the
        leg-scaled simplex gave 0.40 % at 150 evaluations and 0.45 % at 240, at a third of the
        cost. Orders of thousands of points need several exact pairs per point.
    step_scale
        ``None`` (the default): the initial simplex has the fixed steps ``offset_step_rad``
        and ``tangent_step``. A number s: steps of s times the leg's largest joint move
        max |q_end - q_start|, capped at those two (a short leg's optimum is on its own scale:
        fixed steps spend hundreds of evaluations shrinking the simplex first).
    timing
        Final timing and verification settings (its ``n_intervals`` is the final grid).
    """

    n_via: int = 1
    free_tangents: bool = True
    optimizer: str = "auto"
    max_evaluations: int = 600
    offset_step_rad: float = 0.3
    tangent_step: float = 1.0
    search_intervals: int = 120
    polish_evaluations: int | None = None
    polish_legs: int = POLISH_LEGS
    search_points: int = SEARCH_POINTS
    step_scale: float | None = None
    timing: TimingParams = field(default_factory=lambda: TimingParams(n_intervals=480))

    def for_plan(self, n_points: int) -> TransferParams:
        """The settings of every exact pair of a plan of ``n_points`` points: these, or for a
        plan of more than ``search_points`` points a search budget scaled down by
        ``search_points / n_points`` (at least :data:`MIN_SEARCH_EVALUATIONS`, never more than
        ``max_evaluations``) from a leg-scaled simplex (``step_scale``)."""
        if n_points <= self.search_points or self.optimizer == "none":
            return self
        each = max(
            min(MIN_SEARCH_EVALUATIONS, self.max_evaluations),
            self.max_evaluations * self.search_points // n_points,
        )
        scale = LEG_STEP_SCALE if self.step_scale is None else self.step_scale
        return replace(self, max_evaluations=each, step_scale=scale)

    def initial_steps(self, chord: FloatArray) -> tuple[float, float]:
        """(offset step, tangent step) of the initial simplex of a leg of joint move ``chord``
        (n,) rad (see ``step_scale``)."""
        if self.step_scale is None:
            return self.offset_step_rad, self.tangent_step
        size = float(np.max(np.abs(chord))) * self.step_scale
        if not size > 0.0:
            return self.offset_step_rad, self.tangent_step
        return min(self.offset_step_rad, size), min(self.tangent_step, size)

    def method(self, dof: int) -> str:
        """The search method for a robot of ``dof`` joints (``auto`` resolved)."""
        if self.optimizer != "auto":
            return self.optimizer
        return "coarse-nelder-mead" if self._dimension(dof) > AUTO_COARSE_ABOVE else "nelder-mead"

    def polish_budget(self, dof: int) -> int:
        """The evaluations of the final legs' polish for a robot of ``dof`` joints."""
        if self.optimizer == "none":
            return 0
        if self.polish_evaluations is not None:
            return self.polish_evaluations
        if self._dimension(dof) <= AUTO_COARSE_ABOVE:
            return 0
        return min(100_000, int(AUTO_POLISH_FACTOR * self.max_evaluations))

    def polish_plan(self, dof: int, n_legs: int) -> tuple[int, int]:
        """How a plan of ``n_legs`` legs on a robot of ``dof`` joints polishes them: (how many
        legs, evaluations each); see ``polish_legs``."""
        budget = self.polish_budget(dof)
        if budget < 1 or n_legs < 1 or self.polish_legs < 1:
            return 0, 0
        total = self.polish_legs * budget
        if n_legs * budget <= total:
            return n_legs, budget
        total = total * self.polish_legs // n_legs  # a longer order: less the longer it is
        floor = min(budget, self.max_evaluations)
        each = total // n_legs
        if each >= floor:
            return n_legs, each
        return max(1, total // floor), floor

    def _dimension(self, dof: int) -> int:
        return self.n_via * dof + ((self.n_via + 2) * dof if self.free_tangents else 0)

    def __post_init__(self) -> None:
        def bad(name: str, what: str) -> TransferError:
            return TransferError(
                f"{name} {what}, got {getattr(self, name)!r}",
                field=name,
                value=getattr(self, name),
            )

        if not isinstance(self.n_via, int) or not 0 <= self.n_via <= 10:
            raise bad("n_via", "must be an integer in [0, 10]")
        if self.optimizer not in _OPTIMIZERS:
            raise bad("optimizer", f"must be one of {', '.join(_OPTIMIZERS)}")
        if not isinstance(self.max_evaluations, int) or not 1 <= self.max_evaluations <= 100_000:
            raise bad("max_evaluations", "must be an integer in [1, 100000]")
        for name in ("offset_step_rad", "tangent_step"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and math.isfinite(val) and 0 < val <= 10):
                raise bad(name, "must be in (0, 10]")
        if not isinstance(self.search_intervals, int) or not 8 <= self.search_intervals <= 5000:
            raise bad("search_intervals", "must be an integer in [8, 5000]")
        polish = self.polish_evaluations
        if polish is not None and (
            not isinstance(polish, int) or isinstance(polish, bool) or not 0 <= polish <= 100_000
        ):
            raise bad("polish_evaluations", "must be null or an integer in [0, 100000]")
        legs = self.polish_legs
        if not isinstance(legs, int) or isinstance(legs, bool) or not 0 <= legs <= 100_000:
            raise bad("polish_legs", "must be an integer in [0, 100000]")
        sp = self.search_points
        if not isinstance(sp, int) or isinstance(sp, bool) or not 1 <= sp <= 10_000_000:
            raise bad("search_points", "must be an integer in [1, 10000000]")
        sc = self.step_scale
        if sc is not None and not (
            isinstance(sc, int | float) and not isinstance(sc, bool) and math.isfinite(sc)
            and 0 < sc <= 10
        ):  # fmt: skip
            raise bad("step_scale", "must be null or in (0, 10]")
        if not isinstance(self.timing, TimingParams):
            raise bad("timing", "must be a TimingParams")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TransferParams:
        """Build from a plain mapping (JSON/TOML); ``timing`` may be a nested mapping.

        Read by :func:`planner.params.params_from_dict`, like every parameter class.

        Raises
        ------
        TransferError
            ``data`` or ``timing`` is not a mapping, a key is unknown (naming it, its place,
            e.g. ``timing.nope``, and the allowed names), or a value is invalid (naming the
            field, e.g. ``timing.n_intervals``, and the value).
        """
        return params_from_dict(cls, data, error=TransferError)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready; ``timing`` nested; round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)


@dataclass(frozen=True, eq=False)
class TransferResult:
    """The fastest transfer found between two configurations.

    Attributes
    ----------
    q_start, q_end
        (n,) end configurations, rad or m.
    status
        :class:`TransferStatus`.
    duration_s
        Time of the returned transfer, s (``inf`` when failed).
    line_duration_s
        Time of the straight joint line on the same final grid, s.
    path
        The returned geometric path (the straight line when nothing faster was found).
    n_via
        K of the path.
    evaluations
        Path evaluations spent by the search.
    wall_time_s
        Wall-clock time of the whole transfer computation, s.
    timing
        toppra timing of ``path``: trajectory and verification (with ``retime=False`` only its
        time, from the compiled pass: no trajectory).
    message
        Why it failed (empty when ok).
    reversed_from
        True when this result is another direction's transfer played backwards.
    """

    q_start: FloatArray
    q_end: FloatArray
    status: TransferStatus
    duration_s: float
    line_duration_s: float
    path: HermitePath
    n_via: int
    evaluations: int
    wall_time_s: float
    timing: TimingResult
    message: str = ""
    reversed_from: bool = False

    @property
    def ok(self) -> bool:
        """True when a trajectory exists."""
        return self.status is TransferStatus.OK

    @property
    def params(self) -> FloatArray:
        """Flat Hermite parameters: offsets then tangent offsets."""
        return self.path.to_vector(free_tangents=True)

    @property
    def saving(self) -> float:
        """Relative time saved over the straight line, (T_line - T) / T_line."""
        if not (math.isfinite(self.line_duration_s) and self.line_duration_s > 0):
            return 0.0
        return (self.line_duration_s - self.duration_s) / self.line_duration_s

    def reversed(self, robot: Robot) -> TransferResult:
        """The j -> i transfer as this one played backwards (time-reversible robots only).

        The verification of the reversed trajectory is recomputed, not copied.
        """
        if not robot.is_time_reversible:
            raise TransferError(
                "transfers of a robot with friction or asymmetric limits cannot be reversed; "
                "compute the other direction",
            )
        if not self.ok or self.timing.trajectory is None:
            return replace(
                self,
                q_start=self.q_end,
                q_end=self.q_start,
                reversed_from=True,
                path=self.path.reversed(),
            )
        traj = self.timing.trajectory.reversed()
        ver = verify_trajectory(
            robot, traj, self.timing.verification.dt_s if self.timing.verification else 1e-3
        )
        timing = replace(self.timing, trajectory=traj, verification=ver, duration_s=traj.duration_s)
        return replace(
            self,
            q_start=self.q_end,
            q_end=self.q_start,
            path=traj.path,
            timing=timing,
            duration_s=traj.duration_s,
            reversed_from=True,
        )


def optimize_transfer(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams | None = None,
    *,
    initial: FloatArray | None = None,
    collision: PairCollision | None = None,
    retime: bool = True,
) -> TransferResult:
    """Find the fastest rest-to-rest Hermite transfer from ``q_start`` to ``q_end``.

    Deterministic: the same inputs give the same result (the search has no random element).
    The straight line is timed on the final grid by the compiled pass (equal to toppra on the
    same rows to ~1e-15); toppra times it as well only when it is the answer (or when the
    search's candidate is not clearly faster), so the reported ``duration_s`` is always toppra's.

    Parameters
    ----------
    robot
        The robot.
    q_start, q_end
        (n_dof,) configurations within the position limits, rad or m.
    params
        Search and timing settings.
    initial
        Warm start: a flat parameter vector (``TransferResult.params`` of another transfer with
        the same ``n_via``, e.g. a nearby pair's; offsets in rad, tangent offsets in rad per unit
        s) from which the search starts instead of the straight line, with the same initial
        steps. The line stays the fallback. The result depends on it: a caller that caches
        results by the pair's content must make ``initial`` a function of that content (or
        part of the key), as :func:`planner.matrix.fill.compute_pair` does with the reverse
        transfer.
    collision
        A task with a cell: the transfer's collision constraint
        (:class:`~planner.cell.pairs.PairCollision`). The search then penalizes candidates
        that a cheap proxy finds within the margin, starts from lifted candidates too, and
        returns only a path that :meth:`~planner.cell.pairs.PairCollision.check` proves clear
        (see :func:`_clear_transfer`); ``None`` (the default) searches exactly as without a cell.
    retime
        True (the default): the answer is timed by toppra and verified (``timing`` has its
        trajectory and verification). False (the plan's matrix, which keeps only the time and
        the parameters; the plan's legs are timed by toppra and verified in its ``legs``
        stage): the answer's time is the compiled pass's on the final grid, equal to toppra's
        on the same rows (measured within 4e-14 relative on 120 arm3 pairs), and ``timing``
        has no trajectory; toppra still runs where the compiled pass cannot time the line
        (the conditioned problem of a short leg). Measured on 1 cm legs of a 5000-hole panel,
        the toppra timing was ~40 % of a pair's cost at 150 evaluations.

    Returns
    -------
    TransferResult
        ``status`` FAILED (not raised) when even the straight line cannot be timed, or (with
        ``collision``) when no clear path was found (``message`` starting ``"collision:"``).

    Raises
    ------
    RobotModelError
        A configuration has the wrong length, a non-finite value or is outside the limits.
    TransferError
        ``initial`` has the wrong length or a non-finite value.
    """

    t0 = time.perf_counter()
    params = params or TransferParams()
    method = params.method(robot.dof)
    qa = robot.check_configuration(q_start, field="q_start")
    qb = robot.check_configuration(q_end, field="q_end")
    n, k = robot.dof, params.n_via
    line = HermitePath(qa, qb, n_via=k)
    if np.array_equal(qa, qb):
        # Nothing to move: zero time, no trajectory.
        still = TimingResult(TimingStatus.OK, 0.0, "zero-length transfer")
        return TransferResult(
            qa, qb, TransferStatus.OK, 0.0, 0.0, line, k, 0, time.perf_counter() - t0, still
        )
    final_timer = PathTimer(robot, k, params.timing)
    # The line's time on the final grid; toppra's timing of it (trajectory and verification)
    # is only computed when it is needed (the answer, a failure, or a close call).
    line_fast = final_timer.time(line) if method != "none" else math.inf
    line_timing: TimingResult | None = None
    if not math.isfinite(line_fast):
        line_timing = time_path(robot, line, params.timing, timer=final_timer)
    if line_timing is not None and not line_timing.ok:
        return TransferResult(
            qa,
            qb,
            TransferStatus.FAILED,
            math.inf,
            math.inf,
            line,
            k,
            1,
            time.perf_counter() - t0,
            line_timing,
            message=f"the straight line cannot be timed: {line_timing.message}",
        )
    if collision is not None:
        return _clear_transfer(
            robot,
            line,
            line_fast,
            line_timing,
            final_timer,
            params,
            initial,
            collision,
            t0,
            retime,
        )
    if line_timing is not None and method == "none":
        return TransferResult(
            qa,
            qb,
            TransferStatus.OK,
            line_timing.duration_s,
            line_timing.duration_s,
            line,
            k,
            1,
            time.perf_counter() - t0,
            line_timing,
        )

    search_timer = PathTimer(robot, k, TimingParams(n_intervals=params.search_intervals))
    chord = qb - qa
    base_points = line.points  # the straight line's knots: zero offsets
    n_off = k * n
    free_t = params.free_tangents
    dim = n_off + ((k + 2) * n if free_t else 0)
    t_line_search = search_timer.time_knots(base_points, line.tangents)
    penalty = 3.0 * t_line_search if math.isfinite(t_line_search) else 1e3
    points = base_points.copy()
    tangents = line.tangents.copy()
    evals = 0
    best = (t_line_search, np.zeros(dim))

    def objective(x: FloatArray) -> float:
        nonlocal evals, best
        evals += 1
        points[1:-1] = base_points[1:-1] + x[:n_off].reshape(k, n)
        if free_t:
            tangents[:] = chord + x[n_off:].reshape(k + 2, n)
        val = search_timer.time_knots(points, tangents)
        if not math.isfinite(val):
            return penalty
        if val < best[0]:
            best = (val, x.copy())
        return val

    x0 = np.zeros(dim)
    if initial is not None:
        x0 = _initial_vector(initial, k, n, free_t)
    off_step, tan_step = params.initial_steps(chord)
    steps = np.concatenate([np.full(n_off, off_step), np.full(dim - n_off, tan_step)])
    budget = params.max_evaluations - 1
    coarse_evals = 0
    if dim > 0 and method == "coarse-nelder-mead":
        x0, coarse_evals = _coarse_phase(robot, line, chord, x0, steps, params)
        if x0.any() and budget > 1:
            objective(x0)  # the coarse point must be feasible on the search grid
            budget -= 1
            if not np.array_equal(best[1], x0):
                x0 = best[1].copy()
            else:
                steps = steps * REFINE_STEP_SCALE
    if dim > 0 and budget > 0:
        _nelder_mead(objective, x0, steps, budget)
    x_best = best[1]
    candidate = HermitePath.from_vector(qa, qb, x_best, k, free_tangents=free_t)
    chosen: HermitePath | None = None
    chosen_timing: TimingResult | None = None
    line_s = line_fast
    if candidate.to_vector().any() and not retime:
        # The compiled pass on the final grid (toppra's value on the same rows to ~1e-14),
        # the path within the position limits (the search grid does not check them).
        line_ref = line_s = line_fast if line_timing is None else line_timing.duration_s
        out = final_timer.check_positions(candidate) > 0.0
        cand_s = math.inf if out else final_timer.time(candidate)
        if cand_s < line_ref * (1.0 - 1e-9):
            chosen = candidate
            chosen_timing = TimingResult(
                TimingStatus.OK, cand_s, n_intervals=final_timer.n_intervals
            )
    elif candidate.to_vector().any():
        cand_timing = time_path(robot, candidate, params.timing, timer=final_timer)
        if cand_timing.ok:
            if line_timing is None and cand_timing.duration_s < line_fast * (1.0 - 1e-9):
                chosen, chosen_timing = candidate, cand_timing
            else:
                line_timing = line_timing or time_path(
                    robot, line, params.timing, timer=final_timer
                )
                line_s = line_timing.duration_s
                if line_timing.ok and cand_timing.duration_s < line_s:
                    chosen, chosen_timing = candidate, cand_timing
    if (chosen is None or chosen_timing is None) and not retime and line_timing is None:
        chosen = line
        chosen_timing = TimingResult(
            TimingStatus.OK, line_fast, n_intervals=final_timer.n_intervals
        )
    if chosen is None or chosen_timing is None:
        line_timing = line_timing or time_path(robot, line, params.timing, timer=final_timer)
        line_s = line_timing.duration_s
        chosen, chosen_timing = line, line_timing
        if not line_timing.ok:
            return TransferResult(
                qa,
                qb,
                TransferStatus.FAILED,
                math.inf,
                math.inf,
                line,
                k,
                evals + 1 + coarse_evals,
                time.perf_counter() - t0,
                line_timing,
                message=f"the straight line cannot be timed: {line_timing.message}",
            )
    wall = time.perf_counter() - t0
    logger.debug(
        "transfer %s -> %s: %.4f s (line %.4f s), %d evaluations, %.3f s",
        np.round(qa, 3),
        np.round(qb, 3),
        chosen_timing.duration_s,
        line_s,
        evals + 1,
        wall,
    )
    return TransferResult(
        qa,
        qb,
        TransferStatus.OK,
        chosen_timing.duration_s,
        line_s,
        chosen,
        k,
        evals + 1 + coarse_evals,
        wall,
        chosen_timing,
    )


def _initial_vector(initial: FloatArray, k: int, n: int, free_tangents: bool) -> FloatArray:
    """The search's start from a warm-start parameter vector (see :func:`optimize_transfer`)."""
    x = np.asarray(initial, dtype=float).ravel()
    n_off, n_all = k * n, (2 * k + 2) * n
    dim = n_all if free_tangents else n_off
    if x.shape[0] not in (dim, n_all) or not np.all(np.isfinite(x)):
        raise TransferError(
            f"initial must be {dim} finite values (offsets, then tangent offsets), "
            f"got {x.shape[0]}",
            field="initial",
        )
    return x[:dim].copy()


def _nelder_mead(
    objective: Callable[[FloatArray], float], x0: FloatArray, steps: FloatArray, budget: int
) -> None:
    """Adaptive Nelder-Mead from ``x0`` with an axis simplex of ``steps``, ``budget`` calls."""
    from scipy.optimize import minimize

    minimize(
        objective,
        x0,
        method="Nelder-Mead",
        options={
            "initial_simplex": np.vstack([x0, x0 + np.diag(steps)]),
            "maxfev": budget,
            "adaptive": True,
            "xatol": 1e-6,
            "fatol": 1e-7,
        },
    )


def _coarse_phase(
    robot: Robot,
    line: HermitePath,
    chord: FloatArray,
    x0: FloatArray,
    steps: FloatArray,
    params: TransferParams,
) -> tuple[FloatArray, int]:
    """The coarse search phase: (its best point, or ``x0`` if none beats it; evaluations)."""
    k, n = line.n_via, line.dof
    n_off = k * n
    free_t = params.free_tangents
    n_coarse = max(8, params.search_intervals // COARSE_INTERVAL_DIVISOR)
    timer = PathTimer(robot, k, TimingParams(n_intervals=n_coarse))
    base = line.points
    points = base.copy()
    tangents = line.tangents.copy()
    evals = 0

    def value(x: FloatArray) -> float:
        points[1:-1] = base[1:-1] + x[:n_off].reshape(k, n)
        if free_t:
            tangents[:] = chord + x[n_off:].reshape(k + 2, n)
        return timer.time_knots(points, tangents)

    start = value(x0)
    penalty = 3.0 * start if math.isfinite(start) else 1e3
    best = (start, x0.copy())

    def objective(x: FloatArray) -> float:
        nonlocal evals, best
        evals += 1
        val = value(x)
        if not math.isfinite(val):
            return penalty
        if val < best[0]:
            best = (val, x.copy())
        return val

    _nelder_mead(objective, x0, steps, COARSE_BUDGET_FACTOR * params.max_evaluations - 1)
    return best[1], evals + 1


# ---- collision as a constraint (a task with a cell) -----------------------------------------

PROXY_S = (0.0, 0.04, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.96, 1.0)
"""The path parameters at which the search's proxy measures the clearance, besides those near
the ends that :meth:`~planner.cell.pairs.PairCollision.proxy` adds."""
PROXY_DEPTH_SCALE_M = 0.02
"""The proxy's penalty grows by the line's time for every this many metres within the margin."""
LIFT_HEIGHTS_M = (0.05, 0.12, 0.25)
"""Lifted start candidates: the via points moved this far (m) along the ends' lift directions."""
LIFT_TANGENT_SCALES = (2.0, 5.0)
"""Lifted starts with end tangents along the lifts: their length, in lift heights per segment."""
EXACT_TRIES = 3
"""Most proxy-clear candidates of the search (best first) proved by the exact check; then the
proxy-clear starts (best first, :data:`EXACT_START_TRIES` of them) before the pair fails."""
EXACT_START_TRIES = 3
PROXY_SLACK_M = 0.003
"""A candidate counts as proxy-clear only with this much clearance beyond the margin, m (the
proxy's samples are sparse: a candidate at the margin there is often within it between)."""
CHECK_INTERVALS = 16
"""Samples per path segment of the exact check (it subdivides where it must)."""
CHECK_PIECES = 8
"""Pieces per path segment of the exact check, each with its own bound of |dq/ds|."""


def _lift_candidates(
    collision: PairCollision, chord: FloatArray, k: int, n: int, free_t: bool
) -> list[FloatArray]:
    """Search starts that lift the tool away from the part: the via points offset along the
    ends' lift directions (blended by their knot parameter), with and without end tangents
    that leave and arrive along them."""
    la = (
        np.zeros(n)
        if collision.start is None or collision.start.lift is None
        else np.asarray(collision.start.lift, dtype=float)
    )
    lb = (
        np.zeros(n)
        if collision.end is None or collision.end.lift is None
        else np.asarray(collision.end.lift, dtype=float)
    )
    if k == 0 or not (la.any() or lb.any()):
        return []
    s_k = np.arange(1, k + 1, dtype=float) / (k + 1)
    out: list[FloatArray] = []
    for h in LIFT_HEIGHTS_M:
        off = h * ((1.0 - s_k)[:, None] * la[None, :] + s_k[:, None] * lb[None, :])
        tan = np.zeros((k + 2, n))
        out.append(np.concatenate([off.ravel(), tan.ravel()]) if free_t else off.ravel())
        for c in LIFT_TANGENT_SCALES if free_t else ():
            # Leave and arrive along the lift: the end tangents point along it alone.
            if la.any():
                tan[0] = -chord + c * (k + 1) * h * la
            if lb.any():
                tan[-1] = -chord - c * (k + 1) * h * lb
            out.append(np.concatenate([off.ravel(), tan.ravel()]))
    return out


def _exact_check(collision: PairCollision, path: HermitePath) -> tuple[bool, str]:
    """Prove ``path`` clear: :meth:`PairCollision.check` on the curve, piece by piece
    (:data:`CHECK_PIECES` per segment, each with its own bound of ``|dq/ds|`` from the cubic:
    on an interval ``|q'| <= max(|q'| at its ends) + max|q''| * ds / 2``, ``q''`` linear in a
    segment, so its largest value on a piece is at the piece's ends). Returns (clear, why not).
    """
    q, dq, ddq = path.sample_segments(CHECK_INTERVALS)
    nseg = path.n_segments
    ds = 1.0 / (nseg * CHECK_INTERVALS)
    t = np.linspace(0.0, 1.0, CHECK_INTERVALS + 1)

    def at(x: float) -> FloatArray:
        return np.asarray(path(x), dtype=float)

    allow = collision.windows(path)
    step = CHECK_INTERVALS // CHECK_PIECES
    for g in range(nseg):
        for a in range(0, CHECK_INTERVALS, step):
            sl = slice(a, a + step + 1)
            rate = np.abs(dq[g, sl]).max(axis=0) + np.abs(ddq[g, sl]).max(axis=0) * 0.5 * ds
            res = collision.check((g + t[sl]) / nseg, q[g, sl], at, rate + 1e-12, allow=allow)
            if not res.clear:
                a_, b_ = res.bodies or res.closest_pair or ("?", "?")
                return False, f"{a_}/{b_} ({res.reason} at s = {res.s_collision:.3f})"
    return True, ""


def _clear_transfer(
    robot: Robot,
    line: HermitePath,
    line_fast: float,
    line_timing: TimingResult | None,
    final_timer: PathTimer,
    params: TransferParams,
    initial: FloatArray | None,
    collision: PairCollision,
    t0: float,
    retime: bool = True,
) -> TransferResult:
    """The search of :func:`optimize_transfer` with collision as a constraint.

    * **First** the search without the cell (exactly :func:`optimize_transfer`'s); when its
      answer is proved clear (:func:`_exact_check`) it is the answer: a pair the cell does not
      touch costs one exact check more. Otherwise the constrained search below (Nelder-Mead,
      ``max_evaluations``, no coarse phase) runs.
    * **Proxy** (inside the search): a candidate whose search-grid time would beat the best clear
      one so far has its clearance measured at :data:`PROXY_S` samples
      (:meth:`PairCollision.proxy`, the contact rule applied); within the margin, its value is
      its time plus a penalty (the line's time, growing with the depth). Candidates that would not
      improve are not checked (they decide nothing). Cheap, not a proof.
    * **Starts**: the straight line (or ``initial``), and lifted candidates
      (:func:`_lift_candidates`); the search proper starts from the best of them by the
      penalized value, among them the unconstrained answer.
    * **Exact check** (on the answer): the proxy-clear candidates, best first (at most
      :data:`EXACT_TRIES`, then the proxy-clear starts), are proved clear by
      :func:`_exact_check` and timed on the final grid; the first clear one that times is the
      answer. None: ``FAILED`` with a message ``"collision: ..."`` naming the body pair.
    """
    qa, qb = line.q_start, line.q_end
    # Phase 1: the search without the cell; its answer, proved clear, is the answer.
    free = optimize_transfer(robot, qa, qb, params, initial=initial, retime=retime)
    if free.ok and _exact_check(collision, free.path)[0]:
        return replace(free, wall_time_s=time.perf_counter() - t0)
    method = params.method(robot.dof)
    n, k = robot.dof, params.n_via
    free_t = params.free_tangents
    n_off = k * n
    dim = n_off + ((k + 2) * n if free_t else 0) if method != "none" else 0
    chord = qb - qa
    s_proxy = np.asarray(PROXY_S)
    search_timer = PathTimer(robot, k, TimingParams(n_intervals=params.search_intervals))
    t_line_search = search_timer.time_knots(line.points, line.tangents)
    pen = t_line_search if math.isfinite(t_line_search) else 1.0
    clear: list[tuple[float, FloatArray]] = []  # proxy-clear candidates on the search grid
    worst: list[tuple[float, tuple[str, str] | None]] = [(math.inf, None)]
    evals = free.evaluations

    def path_of(x: FloatArray) -> HermitePath:
        if not x.any():
            return line
        return HermitePath.from_vector(qa, qb, x, k, free_tangents=free_t)

    def depth(x: FloatArray) -> float:
        d, pair = collision.proxy(path_of(x), s_proxy)
        if d < worst[0][0]:
            worst[0] = (d, pair)
        return d

    def guarded(timer: PathTimer, best: list[float], record: bool) -> Callable[[FloatArray], float]:
        base = line.points
        points = base.copy()
        tangents = line.tangents.copy()

        def objective(x: FloatArray) -> float:
            nonlocal evals
            evals += 1
            points[1:-1] = base[1:-1] + x[:n_off].reshape(k, n)
            if free_t:
                tangents[:] = chord + x[n_off:].reshape(k + 2, n)
            val = timer.time_knots(points, tangents)
            if not math.isfinite(val):
                return 10.0 * pen
            if val >= best[0]:
                return val
            d = depth(x) - PROXY_SLACK_M
            if d >= 0.0:
                best[0] = val
                if record:
                    clear.append((val, x.copy()))
                return val
            return val + pen * (1.0 + -d / PROXY_DEPTH_SCALE_M)

        return objective

    best = [math.inf]
    objective = guarded(search_timer, best, True)
    x0 = np.zeros(dim)
    starts = [x0]
    if dim:
        if initial is not None:
            starts.append(_initial_vector(initial, k, n, free_t))
        else:
            starts += _lift_candidates(collision, chord, k, n, free_t)
        if free.ok and not free.path.is_straight():
            starts.append(_initial_vector(free.params, k, n, free_t))
    vals: list[float] = []
    clear_starts: list[tuple[float, FloatArray]] = []
    for x in starts:  # every start is measured (not only those that improve)
        saved, best[0] = best[0], math.inf
        vals.append(objective(x))
        if best[0] < math.inf or (math.isfinite(vals[-1]) and depth(x) >= 0.0):
            clear_starts.append((vals[-1], x.copy()))  # (no slack: they are proved anyway)
        best[0] = min(saved, best[0])
    x0 = starts[int(np.argmin(vals))].copy()
    steps = np.concatenate(
        [np.full(n_off, params.offset_step_rad), np.full(dim - n_off, params.tangent_step)]
    )
    budget = params.max_evaluations - len(starts)
    if dim and budget > 0:
        _nelder_mead(objective, x0, steps, budget)

    # The exact check on the best proxy-clear candidates (best first).
    tried: list[FloatArray] = []
    why = ""
    chosen: tuple[HermitePath, TimingResult] | None = None
    line_ok: bool | None = None
    found = sorted(clear, key=lambda c: c[0])[:EXACT_TRIES]
    for _, x in found + sorted(clear_starts, key=lambda c: c[0])[:EXACT_START_TRIES]:
        if any(np.array_equal(x, y) for y in tried):
            continue
        tried.append(x)
        cand = path_of(x)
        ok, why_not = _exact_check(collision, cand)
        if not cand.to_vector().any():
            line_ok = ok
        if not ok:
            why = why or why_not
            continue
        timing = (
            line_timing or time_path(robot, line, params.timing, timer=final_timer)
            if cand is line
            else time_path(robot, cand, params.timing, timer=final_timer)
        )
        if cand is line:
            line_timing = timing
        if timing.ok:
            chosen = (cand, timing)
            break
    if chosen is not None and chosen[0] is not line and line_fast < chosen[1].duration_s:
        # Never slower than the line when the line is clear.
        if line_ok is None:
            line_ok, _ = _exact_check(collision, line)
        if line_ok:
            line_timing = line_timing or time_path(robot, line, params.timing, timer=final_timer)
            if line_timing.ok and line_timing.duration_s < chosen[1].duration_s:
                chosen = (line, line_timing)
    line_s = line_timing.duration_s if line_timing is not None else line_fast
    wall = time.perf_counter() - t0
    if chosen is None:
        if not why:
            d, pair = worst[0]
            where = f"{pair[0]}/{pair[1]}" if pair is not None else "the cell"
            why = f"{where} ({-d * 1e3:.1f} mm within the margin at the proxy's samples)"
        return TransferResult(
            qa,
            qb,
            TransferStatus.FAILED,
            math.inf,
            line_s,
            line,
            k,
            evals,
            wall,
            line_timing or TimingResult(TimingStatus.FAILED, math.inf, "not timed: collision"),
            message=f"collision: no collision-free transfer found; {why}",
        )
    path, timing = chosen
    return TransferResult(
        qa, qb, TransferStatus.OK, timing.duration_s, line_s, path, k, evals, wall, timing
    )
