"""Honest progress of a plan: one fraction that never goes back, the stage, the time left.

A plan's stages (:data:`planner.plan.STAGES`) cost very different times, and a lazy matrix adds
rounds whose pairs are not known in advance, so a bar of pairs done over pairs planned restarts
at every round and says nothing during the sequencing, the baselines or the polish.
:class:`ProgressModel` instead weighs the work of every stage in seconds:

* each stage has a cost estimate from the task's size before it runs (``ik``: points;
  ``estimates``: nodes; ``matrix``: its pairs at the measured seconds per pair; ``sequencing``:
  its first round's measured time, repeated per round; ``baselines``: the tool-path order's legs
  as pairs; ``polish``: the legs at the polish's share of a pair; ``legs``: the legs);
* estimates are replaced by measured times as stages end (the seconds per pair as soon as the
  first pairs of a fill come back), and a lazy plan expects a shrinking share of its first
  round's pairs per later round until it knows better;
* the fraction is ``done / (done + remaining)`` in those seconds, clamped so that it never
  decreases; the time left is the remaining estimate scaled by how the estimates compared with
  the measured times so far.

The model is fed by :func:`planner.plan.plan` (stage changes, pair counts, rounds) and reports a
:class:`PlanProgress` to :meth:`planner.plan.PlanCallbacks.on_plan_progress`. It uses only the
clock it is given (``time.monotonic`` by default), so it can be tested deterministically.
"""

from __future__ import annotations

import math
import time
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
        Prior CPU time of one pair (its transfer search), s, before any is measured.
    workers
        Processes computing pairs at once.
    lazy
        Whether the matrix is computed in rounds.
    polish_share
        The polish's evaluations per leg over a pair's (0: no polish stage).
    """

    n_points: int
    n_nodes: int
    pair_s: float = 0.07
    workers: int = 1
    lazy: bool = False
    polish_share: float = 0.0


#: Prior seconds per point (IK), per node² (estimates), per leg (re-timed, verified), and
#: of a sequencing round per node (before one is measured).
_IK_S, _ESTIMATE_S, _LEG_S, _SEQ_S = 0.02, 2e-7, 0.05, 0.05
#: Share of the previous round's pairs a later lazy round is expected to need.
_ROUND_SHARE = 0.3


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
    _done_s: float = field(init=False, default=0.0)  # measured seconds of the ended stages
    _predicted_done_s: float = field(init=False, default=0.0)  # their estimates
    _measured: dict[str, float] = field(init=False, default_factory=dict)
    _pair_s: float | None = field(init=False, default=None)  # measured wall s per pair
    _pairs_done: int = field(init=False, default=0)
    _pairs_total: int = field(init=False, default=0)
    _round_pairs: int = field(init=False, default=0)  # pairs planned in the current fill
    _round_done: int = field(init=False, default=0)
    _fill_t0: float = field(init=False, default=0.0)
    _rounds: int = field(init=False, default=0)
    _seq_rounds: int = field(init=False, default=0)
    _fraction: float = field(init=False, default=0.0)
    _stage_estimate: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self._t0 = self._stage_t0 = self.clock() if self.started_at is None else self.started_at
        self._stage_estimate = self._estimate("ik")

    # ---- what the plan tells ---------------------------------------------------------------

    def stage(self, name: str) -> None:
        """A stage begins (the previous one ends)."""
        now = self.clock()
        self._end_stage(now)
        self._stage, self._stage_t0 = name, now
        self._stage_estimate = self._estimate(name)
        if name == "matrix":
            self._fill_t0 = now
            self._round_pairs = self._round_done = 0
        self._emit(now)

    def round(self, number: int) -> None:
        """A lazy round begins."""
        self._rounds = number

    def pairs(self, done: int, total: int) -> None:
        """Pairs of the current fill: ``done`` of ``total`` (cumulative over the plan)."""
        now = self.clock()
        new_total = total - self._pairs_total
        if new_total > 0:
            self._round_pairs += new_total
        self._round_done += max(done - self._pairs_done, 0)
        self._pairs_done, self._pairs_total = done, total
        if self._round_done >= 2 and now > self._fill_t0:
            self._pair_s = (now - self._fill_t0) / self._round_done
        if self._stage == "matrix":
            self._stage_estimate = self._matrix_estimate()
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

    def _per_pair(self) -> float:
        if self._pair_s is not None:
            return self._pair_s
        return self.sizes.pair_s / max(self.sizes.workers, 1)

    def _matrix_estimate(self) -> float:
        return max(
            self._round_pairs, self._pairs_total - self._pairs_done + self._round_done, 1
        ) * (self._per_pair())

    def _estimate(self, name: str) -> float:
        s = self.sizes
        legs = max(s.n_points - 1, 1)
        if name == "ik":
            return _IK_S * s.n_points
        if name == "estimates":
            return _ESTIMATE_S * s.n_nodes**2 + 0.05
        if name == "matrix":
            return self._matrix_estimate()
        if name == "sequencing":
            return self._measured.get("sequencing", _SEQ_S * s.n_nodes)
        if name == "baselines":
            return legs * self._per_pair() * (0.5 if s.lazy else 0.05)
        if name == "polish":
            return legs * self._per_pair() * s.polish_share
        if name == "legs":
            return _LEG_S * legs
        return 0.0

    def _remaining(self, now: float) -> float:
        """Estimated seconds of the current stage left and of the stages after it."""
        in_stage = now - self._stage_t0
        if self._stage == "matrix" and self._round_pairs:
            left_pairs = max(self._round_pairs - self._round_done, 0)
            current = left_pairs * self._per_pair()
        else:
            current = max(self._stage_estimate - in_stage, 0.1 * self._stage_estimate)
        later = 0.0
        order = list(STAGES)
        after = order[order.index(self._stage) + 1 :] if self._stage in order else []
        if self.sizes.lazy and self._stage in ("estimates", "matrix", "sequencing"):
            # The rounds to come: a shrinking share of this round's pairs, and a sequencing each.
            pairs = self._round_pairs or self.sizes.n_points
            extra = 0.0
            while pairs * _ROUND_SHARE >= 1.0:
                pairs = int(pairs * _ROUND_SHARE)
                extra += pairs * self._per_pair() + self._estimate("sequencing")
            later += extra
        for name in after:
            if name == "estimates" and not self.sizes.lazy:
                continue
            if name == "polish" and self.sizes.polish_share <= 0.0:
                continue
            later += self._estimate(name)
        if self._stage == "matrix" and "sequencing" not in after:
            later += self._estimate("sequencing")
        return current + later

    def _end_stage(self, now: float) -> None:
        took = now - self._stage_t0
        self._done_s += took
        self._predicted_done_s += self._stage_estimate
        if self._stage == "sequencing":
            self._seq_rounds += 1
            self._measured["sequencing"] = took

    def _emit(self, now: float) -> None:
        elapsed = now - self._t0
        remaining = self._remaining(now)
        total = elapsed + remaining
        fraction = elapsed / total if total > 0 else 0.0
        self._fraction = min(max(self._fraction, fraction), 0.999)
        # How the estimates of the ended stages compared with what they took.
        ratio = 1.0
        if self._predicted_done_s > 0 and self._done_s > 0:
            ratio = min(max(self._done_s / self._predicted_done_s, 0.25), 4.0)
        measured_any = self._done_s > 0 or self._pair_s is not None
        eta = remaining * ratio if measured_any else None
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
