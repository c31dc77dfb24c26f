"""Honest progress of a plan: one fraction that never goes back, the stage, the time left.

A plan's stages (:data:`planner.plan.STAGES`) cost very different times, and a lazy matrix adds
rounds whose pairs are not known in advance, so a bar of pairs done over pairs planned restarts
at every round and says nothing during the sequencing, the baselines or the polish.
:class:`ProgressModel` instead weighs the work of every stage in seconds, all of it tied to
two measured rates, the wall seconds per pair and per sequencing round:

* the seconds per pair are measured from the pairs' completion reports over the latest
  :data:`_RATE_PAIRS` pairs, counting only the time from a fill's first report to its last (the
  wait for a fill's first results, a process pool starting, is not a pair's cost), once they
  span two bursts of results (one result per worker at a time); before that, a prior:
  :data:`_PAIR_OVER_IK` times the measured IK's seconds per point (the IK tells how fast the
  machine and the robot's dynamics are);
* ``matrix``: the fill's pairs left at that rate. Before a fill reports them: every pair of a
  full matrix, the order's legs for a lazy one's first round, then :data:`_ROUND_SHARE` of the
  larger of the last two fills per later round (lazy rounds are uneven), each with a
  warm-started ``sequencing``; ``sequencing``: the first round measured, a later round
  :data:`_LATER_SEQ_SHARE` of it until one is measured; ``baselines``: the pairs the
  conventional (and fixed-spin) orders make exact and the shortest tool path's sequencing;
  ``polish``: its own measured rate, else the legs at the polish's share of a pair; ``legs``: a
  share of a full-budget pair's CPU time per leg (:data:`_LEG_SHARE`), on the workers where
  the stage runs there; ``ik`` and ``estimates``: from the
  sizes;
* the fraction is ``done / (done + remaining)`` in those seconds, clamped so that it never
  decreases; the time left is the remaining estimate.

Measured with ``tests/benchmarks/bench_progress.py`` (docs/benchmarks.md): after 20 % of a lazy
job the time left stays within about a factor of 2 of the time that was left while the machine's
load holds; the model cannot foresee a load that changes several times over mid-plan.

The model is fed by :func:`planner.plan.plan` (stage changes, pair counts, rounds) and reports a
:class:`PlanProgress` to :meth:`planner.plan.PlanCallbacks.on_plan_progress`. It uses only the
clock it is given (``time.monotonic`` by default), so it can be tested deterministically.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["STAGES", "PlanProgress", "ProgressModel", "StageCosts"]

STAGES = ("ik", "estimates", "matrix", "sequencing", "baselines", "polish", "legs")
"""The stages of :func:`planner.plan.plan`, in order (reported to
:meth:`planner.plan.PlanCallbacks.on_stage`). A full matrix skips ``estimates``; a lazy one
repeats ``matrix`` and ``sequencing`` once per round (:meth:`planner.plan.PlanCallbacks.on_round`),
the conventional baseline may add a last ``matrix``, and a robot without a polish budget skips
``polish``. A finished plan's stage is ``"done"``."""


@dataclass(frozen=True, slots=True)
class PlanProgress:
    """Where a plan is.

    Attributes
    ----------
    fraction
        Share of the plan's estimated work done, 0 to 1, never decreasing during a plan.
    stage
        The stage running (one of :data:`planner.plan.STAGES`), or ``"done"``.
    eta_s
        Estimated time left, s (``None`` until something has been measured).
    elapsed_s
        Time since the plan began, s.
    pairs_done, pairs_total
        Pairs of the T_ij matrix computed and planned so far (all rounds).
    round
        The lazy matrix's round (0 for a full matrix).
    """

    fraction: float
    stage: str
    eta_s: float | None
    elapsed_s: float
    pairs_done: int = 0
    pairs_total: int = 0
    round: int = 0

    def as_dict(self) -> dict[str, float | str | int | None]:
        """The progress as a plain dict (JSON-ready)."""
        return {
            "fraction": self.fraction,
            "stage": self.stage,
            "eta_s": self.eta_s,
            "elapsed_s": self.elapsed_s,
            "pairs_done": self.pairs_done,
            "pairs_total": self.pairs_total,
            "round": self.round,
        }


@dataclass(frozen=True, slots=True)
class StageCosts:
    """The sizes a plan's cost estimates start from (see the module docstring).

    Attributes
    ----------
    n_points, n_nodes
        Task points and candidate nodes.
    pair_s
        Prior CPU time of one pair (its transfer search), s, before the IK is measured.
    workers
        Processes computing pairs at once.
    lazy
        Whether the matrix is computed in rounds.
    polish_share
        The polish's evaluations per leg over a pair's (0: no polish stage).
    search_share
        A pair's search budget over the full ``max_evaluations`` (below 1 in a plan over
        ``options.transfer.search_points``: its pairs are cheaper, its legs are not).
    legs_on_workers
        Whether the ``legs`` stage runs on the ``workers`` (else in the plan's process).
    """

    n_points: int
    n_nodes: int
    pair_s: float = 0.2
    workers: int = 1
    lazy: bool = False
    polish_share: float = 0.0
    search_share: float = 1.0
    legs_on_workers: bool = False


#: Prior seconds per point (IK), and of the estimates: once and per node².
_IK_S, _ESTIMATE_ONCE_S, _ESTIMATE_S = 0.02, 1.5, 1e-6
#: A pair's CPU time over the IK's time per point, before a pair is measured: the IK says how
#: fast this machine is and how costly the robot's dynamics are (measured 14 to 49 on the
#: 3-joint arm's panels and the UR5's oriented panel, loaded and quiet machines).
_PAIR_OVER_IK = 25.0
#: Prior seconds of a first sequencing round per point and per node (before one is measured).
_SEQ_POINT_S, _SEQ_NODE_S = 0.075, 0.0075
#: A later (warm-started) sequencing round's time over the first round's, until one is measured.
_LATER_SEQ_SHARE = 0.15
#: Share of the previous round's pairs a later lazy round is expected to need.
_ROUND_SHARE = 0.3
#: A leg's CPU time (re-timed by toppra, verified) over a pair's at the full search budget
#: (measured 0.29 on arm3's 245-hole panel: 23 ms against 80 ms; ~0.1 on the UR5's).
_LEG_SHARE = 0.2
#: A polished leg's time over ``polish_share`` pairs' (the polish starts from a good path).
_POLISH_EFFORT = 0.5
#: Pairs the baselines make exact per leg: a lazy matrix's conventional order (the share of
#: its legs not yet exact) and, with several candidates per point, the fixed-spin plan's rounds.
_BASELINE_PAIRS, _FIXED_SPIN_PAIRS = 0.15, 2.0
#: The shortest tool path's order (sequenced over the points) over the first sequencing round,
#: per point over node.
_TOOL_PATH_SEQ_SHARE = 0.7


#: The latest pairs a rate is taken over: the machine's load can change several times over
#: in one plan (a shared machine), and a rate over the whole plan lags behind it.
_RATE_PAIRS = 150


@dataclass
class _Rate:
    """Seconds per pair from completion reports, over the latest :data:`_RATE_PAIRS` pairs.

    Only the time inside windows counts: a window opens at a fill's first report and closes
    with its stage, so the wait for a fill's first results (a pool starting, the first pairs in
    flight) is not taken for the pairs' cost.
    """

    _active_s: float = 0.0  # seconds inside windows so far
    _count: int = 0  # pairs counted inside windows so far
    _last: tuple[float, int] | None = None  # (time, pairs done) of the open window's last report
    _samples: deque[tuple[float, int]] = field(default_factory=deque)  # (_active_s, _count)

    def report(self, now: float, done: int) -> None:
        if self._last is not None:
            self._active_s += max(now - self._last[0], 0.0)
            self._count += max(done - self._last[1], 0)
        self._last = (now, done)
        self._samples.append((self._active_s, self._count))
        while len(self._samples) > 1 and self._samples[1][1] <= self._count - _RATE_PAIRS:
            self._samples.popleft()

    def close(self) -> None:
        self._last = None

    def per_pair(self, least: int) -> float | None:
        """Seconds per pair over the latest pairs, once they are ``least`` (pairs come back
        in bursts, one per worker: fewer say how close a burst was, not what a pair costs);
        ``None`` before that."""
        if not self._samples:
            return None
        active_s, count = self._samples[0]
        pairs, seconds = self._count - count, self._active_s - active_s
        return seconds / pairs if pairs >= least and seconds > 0.0 else None


@dataclass
class ProgressModel:
    """The progress of one plan (see the module docstring).

    Parameters
    ----------
    sizes
        The task's sizes.
    report
        Called with every new :class:`PlanProgress`.
    clock
        Monotonic clock, s.
    started_at
        When the plan began on ``clock`` (default: now); the model starts in stage ``ik``.
    """

    sizes: StageCosts
    report: Callable[[PlanProgress], None]
    clock: Callable[[], float] = time.monotonic
    started_at: float | None = None
    _t0: float = field(init=False)
    _stage: str = field(init=False, default="ik")
    _stage_t0: float = field(init=False)
    _pair_rate: _Rate = field(init=False, default_factory=_Rate)  # matrix and baselines pairs
    _polish_rate: _Rate = field(init=False, default_factory=_Rate)
    _pairs_done: int = field(init=False, default=0)
    _pairs_total: int = field(init=False, default=0)
    _stage_pairs: int = field(init=False, default=0)  # pairs planned in the current stage
    _stage_done: int = field(init=False, default=0)
    _fills: int = field(init=False, default=0)  # matrix stages begun
    _last_fill: int = field(init=False, default=0)  # pairs of the last matrix stage
    _fill_pairs: list[int] = field(init=False, default_factory=list)  # of every matrix stage
    _rounds: int = field(init=False, default=0)
    _seq_s: list[float] = field(init=False, default_factory=list)  # measured sequencing rounds
    _ik_s: float | None = field(init=False, default=None)  # the measured IK stage
    _fraction: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self._t0 = self._stage_t0 = self.clock() if self.started_at is None else self.started_at

    # ---- what the plan tells ---------------------------------------------------------------

    def stage(self, name: str) -> None:
        """A stage begins (the previous one ends)."""
        now = self.clock()
        self._end_stage(now)
        self._stage, self._stage_t0 = name, now
        self._stage_pairs = self._stage_done = 0
        if name == "matrix":
            self._fills += 1
        self._emit(now)

    def round(self, number: int) -> None:
        """A lazy round begins."""
        self._rounds = number

    def pairs(self, done: int, total: int) -> None:
        """Pairs of the current fill: ``done`` of ``total`` (cumulative over the plan)."""
        now = self.clock()
        self._stage_pairs += max(total - self._pairs_total, 0)
        new = max(done - self._pairs_done, 0)
        self._stage_done += new
        self._pairs_done, self._pairs_total = done, total
        if new:
            rate = self._polish_rate if self._stage == "polish" else self._pair_rate
            rate.report(now, self._pairs_done)
        self._emit(now)

    def finish(self) -> PlanProgress:
        """The plan has ended: fraction 1, stage ``done``."""
        now = self.clock()
        self._end_stage(now)
        self._fraction = 1.0
        out = PlanProgress(1.0, "done", 0.0, now - self._t0, self._pairs_done,
                           self._pairs_total, self._rounds)  # fmt: skip
        self.report(out)
        return out

    # ---- the estimates ---------------------------------------------------------------------

    def _burst(self) -> int:
        """Pairs a rate window must span: two bursts of results."""
        return 2 * max(self.sizes.workers, 1)

    def _per_pair(self) -> float:
        """Wall seconds per pair: measured over every fill so far, else the prior (scaled by
        the measured IK, see :data:`_PAIR_OVER_IK`)."""
        measured = self._pair_rate.per_pair(self._burst())
        if measured is not None:
            return measured
        prior = self.sizes.pair_s
        if self._ik_s is not None:
            scaled = _PAIR_OVER_IK * self._ik_s / max(self.sizes.n_points, 1)
            prior = min(max(scaled, 0.25 * prior), 50.0 * prior)
        return prior / max(self.sizes.workers, 1)

    def _legs(self) -> int:
        return max(self.sizes.n_points - 1, 1)

    def _sequencing(self, later: bool = False) -> float:
        """One sequencing round to come: the last measured, the first round's share for a
        warm-started round after it (``later``), else the prior."""
        s = self.sizes
        if len(self._seq_s) >= 2:
            return self._seq_s[-1]
        first = (
            self._seq_s[0] if self._seq_s else _SEQ_POINT_S * s.n_points + _SEQ_NODE_S * s.n_nodes
        )
        return first * (_LATER_SEQ_SHARE if later and s.lazy else 1.0)

    def _expected_fill(self) -> int:
        """Pairs of the next fill before it reports them: the first fill's, else a share of
        the last fill's."""
        if not self._last_fill:
            return self._first_fill_pairs()
        return max(int(self._recent_fill() * _ROUND_SHARE), 1)

    def _recent_fill(self) -> int:
        """The larger of the last two fills: lazy rounds are uneven (150, 4, 105, 3 pairs on a
        150-hole panel), so a small round does not mean the rounds are over."""
        return max(self._fill_pairs[-2:], default=0)

    def _rounds_after(self, pairs: int) -> float:
        """Seconds of the lazy rounds after a fill of ``pairs``: each a shrinking share of the
        one before, and a (warm-started) sequencing each."""
        out = 0.0
        while pairs * _ROUND_SHARE >= 1.0:
            pairs = int(pairs * _ROUND_SHARE)
            out += pairs * self._per_pair() + self._sequencing(later=True)
        return out

    def _lazy_left(self) -> float:
        """Seconds of a lazy matrix's rounds after the running stage (fills and sequencing)."""
        stage, per_pair = self._stage, self._per_pair()
        first = self._first_fill_pairs()
        if stage in ("ik", "estimates"):  # every round to come
            return (
                self._sequencing() + first * per_pair + self._sequencing(later=True)
                + self._rounds_after(first)
            )  # fmt: skip
        if stage == "sequencing" and not self._fills:  # the first sequencing, on estimates
            return first * per_pair + self._sequencing(later=True) + self._rounds_after(first)
        if stage == "matrix":  # this fill is the running stage's; the rounds after it
            if self._last_fill:  # a later round: no smaller than a share of the recent ones
                base = max(self._stage_pairs, self._expected_fill())
            else:
                base = self._stage_pairs or first
            return self._sequencing(later=True) + self._rounds_after(base)
        if stage == "sequencing":
            return self._rounds_after(self._recent_fill())
        return 0.0

    def _first_fill_pairs(self) -> int:
        """Pairs of a plan's first fill, before it reports them: every pair (full), the order's
        legs (lazy)."""
        s = self.sizes
        return self._legs() + 1 if s.lazy else max(s.n_nodes * (s.n_nodes - 1) // 2, 1)

    def _estimate(self, name: str) -> float:
        """Seconds of a whole stage not yet begun."""
        s = self.sizes
        legs = self._legs()
        per_pair = self._per_pair()
        if name == "ik":
            return _IK_S * s.n_points
        if name == "estimates":
            return _ESTIMATE_ONCE_S + _ESTIMATE_S * s.n_nodes**2
        if name == "matrix":
            return self._expected_fill() * per_pair
        if name == "sequencing":
            return self._sequencing()
        if name == "baselines":
            gtsp = s.n_nodes > s.n_points + 1
            exact = legs * (_BASELINE_PAIRS + (_FIXED_SPIN_PAIRS if gtsp else 0.0))
            # The shortest tool path's order: a sequencing over the points.
            first = self._seq_s[0] if self._seq_s else self._sequencing()
            tool_path = _TOOL_PATH_SEQ_SHARE * first * s.n_points / max(s.n_nodes, 1)
            return (exact if s.lazy else 0.05 * legs) * per_pair + tool_path
        if name == "polish":
            polish = self._polish_rate.per_pair(self._burst())
            if polish is not None:
                return legs * polish
            return legs * per_pair * s.polish_share * _POLISH_EFFORT
        if name == "legs":
            # per_pair is wall time over the workers; a leg costs the same at any search budget
            cpu_leg = _LEG_SHARE * per_pair * max(s.workers, 1) / max(s.search_share, 1e-3)
            return legs * cpu_leg / (max(s.workers, 1) if s.legs_on_workers else 1)
        return 0.0

    def _current(self, now: float) -> float:
        """Seconds of the running stage left."""
        if self._stage in ("matrix", "polish") and self._stage_pairs:
            left = max(self._stage_pairs - self._stage_done, 0)
            polish = self._polish_rate.per_pair(self._burst())
            if self._stage == "polish":
                per = polish if polish is not None else self._estimate("polish") / self._legs()
            else:
                per = self._per_pair()
            return left * per
        estimate = self._estimate(self._stage)
        return max(estimate - (now - self._stage_t0), 0.1 * estimate)

    def _remaining(self, now: float) -> float:
        """Estimated seconds of the current stage left and of the stages after it."""
        lazy = self.sizes.lazy
        later = self._lazy_left() if lazy else 0.0
        order = list(STAGES)
        after = order[order.index(self._stage) + 1 :] if self._stage in order else []
        for name in after:
            if name == "estimates" and not lazy:
                continue
            if name in ("matrix", "sequencing") and (lazy or self._fills):
                continue  # a lazy matrix's rounds are counted above; a full one has one fill
            if name == "polish" and self.sizes.polish_share <= 0.0:
                continue
            later += self._estimate(name)
        return self._current(now) + later

    def _end_stage(self, now: float) -> None:
        took = now - self._stage_t0
        if self._stage == "sequencing":
            self._seq_s.append(took)
        if self._stage == "matrix":
            self._last_fill = self._stage_pairs
            self._fill_pairs.append(self._stage_pairs)
        if self._stage == "ik" and self.sizes.n_points:
            self._ik_s = took
        rate = self._polish_rate if self._stage == "polish" else self._pair_rate
        rate.close()

    def _emit(self, now: float) -> None:
        elapsed = now - self._t0
        remaining = self._remaining(now)
        total = elapsed + remaining
        fraction = elapsed / total if total > 0 else 0.0
        self._fraction = min(max(self._fraction, fraction), 0.999)
        # A time left once something has been measured: a stage ended or pairs came back.
        measured_any = elapsed > 0.0 and (self._stage != "ik" or self._stage_done > 0)
        eta = remaining if measured_any else None
        if eta is not None and not math.isfinite(eta):
            eta = None
        self.report(
            PlanProgress(
                self._fraction,
                self._stage,
                eta,
                elapsed,
                self._pairs_done,
                self._pairs_total,
                self._rounds,
            )
        )
