"""Exact transfer times only where the schedule needs them: estimates, candidates, confirmation.

A good schedule of n points uses n legs, and only the pairs in or near it matter; optimizing all
n(n-1) of them (0.1 s of CPU each) is the wall large cells hit. :class:`LazyMatrix` plans with
exact optimized times where the schedule needs them and estimates elsewhere, in the style of
candidate-set TSP solvers with lazy edges:

1. **Estimates** (:meth:`LazyMatrix.estimate`). The velocity bound ``max_j |dq_j| / v_max_j``
   (a lower bound on any transfer's time, one compiled pass over all pairs) picks each node's
   ``prefilter`` nearest neighbours in both directions; for those pairs the straight joint line
   is timed by the compiled TOPP-RA kernel on a coarse grid (~60 us a pair). Measured on seeded
   panels (``tests/benchmarks/bench_estimates.py``, 245 points on arm3): the line time ranks the
   optimized times with Spearman 0.996 over all pairs and 0.976 within a node's neighbourhood
   (the bound: 0.96 and 0.85), at 1.027 times the optimized time (median; 5-95 %: 1.002-1.08).
   A pair's estimate is ``a * line + b * bound``, fitted by least squares to the pairs computed
   so far (how far a line is above its velocity bound says how much the via points can gain on
   it; ``gtsp`` clusters only, else ``b = 0``), scaled by a quantile of the measured optimized /
   estimate (optimistic by default, so that the schedule tries an unconfirmed pair before
   settling), and never under the bound; pairs outside the prefilter get the bound times the
   median ratio line / bound (they are far: never in a good schedule). The bounds and each node's
   nearest come from one compiled pass, the line times from a compiled loop on threads (a
   3840-node GTSP, 73k lines: 2.6 s, was 13 s), and a round's refresh copies the far
   estimates and rewrites the prefilter's cells (0.1 s there, was 2.6 s).
2. **Rounds** (:meth:`LazyMatrix.next_pairs`, :meth:`LazyMatrix.compute`): the sequencer runs
   on exact times where known and estimates elsewhere, warm-started from the last order; every
   leg of its order that is not exact is computed exactly (through the same fill, executor,
   pair store and content keys as the full matrix), and so are the ``candidates`` best
   unconfirmed pairs around each node of the order whose estimate beats the node's exact leg
   (the moves the local search would try next). Rounds end when a round's order uses only
   exact legs and no candidate is left to confirm, or after ``max_rounds``.

The reported cycle time is always a sum of exact, verified legs.

A task with a cell (``collision``, :class:`~planner.cell.pairs.MatrixCollision`): the estimates
ignore the cell (optimistic: a detour around the part is never faster than the unconstrained
transfer the estimate predicts), the exact pairs include it (the fill searches each with its
collision constraint); a pair with no clear path found is exact and ``inf``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from planner.exceptions import TaskError
from planner.matrix.executors import default_workers
from planner.matrix.fill import PairOutcome, TransferMatrix, fill_transfer_matrix
from planner.matrix.sparse import ClusterMask, PairTable, SparseCost, nearest_by_bound
from planner.params import params_from_dict
from planner.timing.timer import PathTimer, TimingParams
from planner.timing.transfer import TransferParams
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.cell.pairs import MatrixCollision
    from planner.kinematics.robot import Robot

__all__ = [
    "MATRIX_MODES",
    "FullMatrix",
    "LazyMatrix",
    "MatrixParams",
    "MatrixSource",
    "leg_pairs",
    "velocity_bound",
]

logger = logging.getLogger(__name__)

ESTIMATE_THREADS = 4
"""Most threads that time the estimates' straight lines (the compiled loop releases the GIL)."""
MODEL_MIN_PAIRS = 24
"""Computed pairs from which the estimate uses the velocity bound as a second feature."""
MODEL_MIN_SPREAD = 0.05
"""Least range of bound / line over the computed pairs for that second feature (a narrower one
cannot separate it from the line time)."""

Pair = tuple[int, int]

MatrixMode = Literal["auto", "full", "lazy"]
MATRIX_MODES: tuple[MatrixMode, ...] = ("auto", "full", "lazy")
"""``options.matrix.mode``: ``full`` computes every pair, ``lazy`` only those the schedule
needs, ``auto`` full up to ``auto_max_n`` nodes and lazy above."""


@dataclass(frozen=True, slots=True)
class MatrixParams:
    """How T_ij is computed (``options.matrix``).

    Attributes
    ----------
    mode
        ``"auto"`` (default: full up to ``auto_max_n`` nodes, else lazy), ``"full"`` (every pair
        exact) or ``"lazy"`` (exact only where the schedule needs it).
    auto_max_n
        Largest node count that ``auto`` plans with the full matrix.
    candidates
        Candidate pairs per node and direction confirmed around the schedule, >= 1.
    prefilter
        Nearest nodes (by the velocity bound, per node and direction) whose straight-line time is
        computed as the estimate, >= ``candidates``.
    max_rounds
        Most sequence-and-confirm rounds.
    estimate_quantile
        Quantile of the measured ratio optimized / estimate used to scale the estimates (0.5:
        unbiased; lower: optimistic, more pairs confirmed, closer to the full matrix's plan).
        ``None`` (default): 0.25 with one configuration per point, 0.5 when the nodes are
        clusters of candidates (``gtsp``: with dozens of near-equal candidates per point an
        optimistic estimate keeps confirming near-duplicates; measured on a 15-hole UR5 panel,
        0.5 gave a cycle 0.1 % longer with 77 exact pairs in 4 rounds instead of 203 in 12).
    line_intervals
        TOPP-RA stages of the straight-line estimate.
    warm_generations
        Generations without improvement that stop the GA of a warm-started round (the first
        round runs ``options.sequencer`` as given; later ones start from the last order, with
        ``options.sequencer.warm_ils_iterations`` kicks per offspring).
    round_tolerance_s
        Stop the rounds early once a round changes the sequencer's cost of the order (on its
        matrix, exact and estimated legs) by less than this, s; the order's own legs are then
        made exact and the order mended on exact pairs, as when the rounds run out. 0 (the
        default): off, rounds end when the order needs no new pair (a tolerance > 0 changes
        the plans: 0.001 s changes the pinned ``ur5-panel`` plan, 0.01 s the order of the
        pinned 40-hole panel). The baselines' rounds ignore it.
    """

    mode: MatrixMode = "auto"
    auto_max_n: int = 24
    candidates: int = 5
    prefilter: int = 16
    max_rounds: int = 12
    estimate_quantile: float | None = None
    line_intervals: int = 60
    warm_generations: int = 10
    round_tolerance_s: float = 0.0

    def __post_init__(self) -> None:
        def bad(name: str, what: str) -> TaskError:
            val = getattr(self, name)
            return TaskError(f"{name} {what}, got {val!r}", field=name, value=val)

        def is_int(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool)

        if self.mode not in MATRIX_MODES:
            raise bad("mode", f"must be one of {', '.join(MATRIX_MODES)}")
        if not is_int(self.auto_max_n) or not 0 <= self.auto_max_n <= 100_000:
            raise bad("auto_max_n", "must be an integer in [0, 100000]")
        if not is_int(self.candidates) or not 1 <= self.candidates <= 1000:
            raise bad("candidates", "must be an integer in [1, 1000]")
        if not is_int(self.prefilter) or not self.candidates <= self.prefilter <= 10_000:
            raise bad("prefilter", f"must be an integer in [{self.candidates}, 10000]")
        if not is_int(self.max_rounds) or not 1 <= self.max_rounds <= 1000:
            raise bad("max_rounds", "must be an integer in [1, 1000]")
        q = self.estimate_quantile
        if q is not None and (
            not isinstance(q, int | float) or isinstance(q, bool) or not 0.0 <= q <= 1.0
        ):
            raise bad("estimate_quantile", "must be a number in [0, 1] or null")
        if not is_int(self.line_intervals) or not 8 <= self.line_intervals <= 5000:
            raise bad("line_intervals", "must be an integer in [8, 5000]")
        if not is_int(self.warm_generations) or not 1 <= self.warm_generations <= 100_000:
            raise bad("warm_generations", "must be an integer in [1, 100000]")
        tol = self.round_tolerance_s
        if (
            not isinstance(tol, int | float)
            or isinstance(tol, bool)
            or not math.isfinite(tol)
            or tol < 0
        ):
            raise bad("round_tolerance_s", "must be a finite number >= 0 s")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, prefix: str = "") -> MatrixParams:
        """Build from a plain mapping; unknown keys and bad values raise :class:`TaskError`."""
        return params_from_dict(cls, data, error=TaskError, prefix=prefix)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return dataclasses.asdict(self)

    def lazy_for(self, n_nodes: int) -> bool:
        """Whether a plan of ``n_nodes`` nodes uses the lazy matrix."""
        return self.mode == "lazy" or (self.mode == "auto" and n_nodes > self.auto_max_n)


def velocity_bound(
    q_from: FloatArray, q_to: FloatArray, v_lower: FloatArray, v_upper: FloatArray
) -> FloatArray:
    """(n, m) lower bounds of the transfer times between two sets of configurations, s.

    ``max_j dq_j / v_upper_j`` for a joint moving up, ``dq_j / v_lower_j`` moving down: no
    rest-to-rest transfer is faster than its slowest joint at full speed.
    """
    out = np.empty((len(q_from), len(q_to)))
    rows = max(1, 2_000_000 // max(1, len(q_to) * q_to.shape[1]))  # ~16 MB per block
    for a in range(0, len(q_from), rows):
        out[a : a + rows] = _slowest_joint_s(
            q_to[None, :, :] - q_from[a : a + rows, None, :], v_lower, v_upper
        )
    return out


def _slowest_joint_s(d: FloatArray, v_lower: FloatArray, v_upper: FloatArray) -> FloatArray:
    """(...) the velocity bounds of the joint moves ``d`` (..., n_dof), s."""
    return np.asarray(np.max(np.where(d >= 0.0, d / v_upper, d / v_lower), axis=-1), dtype=float)


class MatrixSource(Protocol):
    """Where the plan's transfer times come from, one round at a time.

    The pipeline asks :meth:`next_pairs` which pairs to make exact (``order`` is ``None``
    before the first round), :meth:`compute`s them, sequences on :meth:`cost_matrix`, and stops
    when a round's order needs no new pair.
    """

    rounds: int

    def estimate(self) -> None:
        """Prepare the estimates (before the first round)."""
        ...

    def next_pairs(
        self,
        order: Sequence[int] | None,
        closed: bool,
        *,
        allowed: np.ndarray[Any, np.dtype[np.bool_]] | None = None,
    ) -> list[Pair]:
        """The pairs to make exact next (``allowed``: only among those nodes)."""
        ...

    def compute(self, pairs: Sequence[Pair], **fill: Any) -> bool:
        """Make ``pairs`` exact (``fill`` as :func:`fill_transfer_matrix`); False if cancelled."""
        ...

    def cost_matrix(self, *, exact_only: bool = False) -> FloatArray | SparseCost:
        """(n, n) times for the sequencer, s: exact where known, estimates elsewhere (``inf``
        with ``exact_only``), ``inf`` where not needed (a large candidate graph: a
        :class:`~planner.matrix.sparse.SparseCost`)."""
        ...

    def matrix(self) -> TransferMatrix:
        """The exact pairs."""
        ...


@dataclass(eq=False)
class FullMatrix:
    """Every needed pair exact in one round: today's T_ij fill, as a :class:`MatrixSource`."""

    robot: Robot
    q: FloatArray
    transfer: TransferParams
    needed: np.ndarray[Any, np.dtype[np.bool_]]
    rounds: int = 0
    collision: MatrixCollision | None = None
    _matrix: TransferMatrix | None = field(default=None, init=False, repr=False)

    def estimate(self) -> None:
        """Nothing to estimate."""

    def next_pairs(
        self,
        order: Sequence[int] | None,
        closed: bool,
        *,
        allowed: np.ndarray[Any, np.dtype[np.bool_]] | None = None,
    ) -> list[Pair]:
        """Every needed pair before the first round, none after (nor once computed)."""
        if order is not None or self._matrix is not None:
            return []
        ii, jj = np.nonzero(self.needed)
        return [(i, j) for i, j in zip(ii.tolist(), jj.tolist(), strict=True) if i != j]

    def compute(self, pairs: Sequence[Pair], **fill: Any) -> bool:
        """The T_ij fill over ``pairs``."""
        self._matrix = fill_transfer_matrix(
            self.robot, self.q, self.transfer, pairs=pairs, collision=self.collision, **fill
        )
        return not self._matrix.cancelled

    def cost_matrix(self, *, exact_only: bool = False) -> FloatArray:
        """The filled times (``inf`` where failed or not needed)."""
        return self.matrix().cost_matrix()

    def matrix(self) -> TransferMatrix:
        """The fill's matrix."""
        if self._matrix is None:  # no pair needed (a single node)
            self._matrix = fill_transfer_matrix(self.robot, self.q, self.transfer, pairs=[])
        return self._matrix


@dataclass(eq=False)
class LazyMatrix:
    """Exact T_ij where the schedule needs it, estimates elsewhere (see the module docstring).

    Parameters
    ----------
    robot
        The robot.
    q
        (n, n_dof) node configurations, rad.
    transfer
        Settings of every exact transfer (the same as the full matrix's: same content keys).
    params
        The lazy settings.
    needed
        (n, n) bool: the ordered pairs the plan may use (an open path never enters its start).
    clustered
        The nodes are clusters of candidate configurations (a ``gtsp`` plan).
    collision
        A task with a cell: the exact pairs' collision constraints (the estimates ignore it).
    sparse
        Keep no (n, n) array (:mod:`planner.matrix.sparse`; ``needed`` is then a
        :class:`~planner.matrix.sparse.ClusterMask`): the estimates of the prefilter's pairs and
        the exact times in CSR form, the far estimates computed when read, the cost a
        :class:`~planner.matrix.sparse.SparseCost`, the exact matrix a
        :class:`~planner.matrix.sparse.PairTable`.
    """

    robot: Robot
    q: FloatArray
    transfer: TransferParams
    params: MatrixParams
    needed: np.ndarray[Any, np.dtype[np.bool_]] | ClusterMask
    clustered: bool = False
    collision: MatrixCollision | None = None
    sparse: bool = False
    outcomes: dict[Pair, PairOutcome] = field(default_factory=dict)
    rounds: int = 0
    pairs_estimated: int = 0
    pairs_computed: int = 0
    pairs_reused: int = 0
    _est: FloatArray = field(init=False, repr=False)
    _lines: dict[Pair, float] = field(init=False, repr=False)  # timed lines' finite times, s
    _base: FloatArray = field(init=False, repr=False)
    _pre_i: IntArray = field(init=False, repr=False)
    _pre_j: IntArray = field(init=False, repr=False)
    _pre_line: FloatArray = field(init=False, repr=False)
    _pre_bound: FloatArray = field(init=False, repr=False)
    _reversible: bool = field(init=False, repr=False)
    _far_ratio: float = field(default=1.0, init=False, repr=False)
    _line_keys: IntArray = field(init=False, repr=False)  # sparse: the timed lines, sorted keys
    _line_vals: FloatArray = field(init=False, repr=False)
    _cost: SparseCost | None = field(default=None, init=False, repr=False)
    _near_from: FloatArray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.q)
        if self.sparse != isinstance(self.needed, ClusterMask):
            raise TypeError("needed: a ClusterMask for a sparse LazyMatrix, else an array")
        self._lines = {}
        self._line_keys = np.zeros(0, dtype=np.int64)
        self._line_vals = np.zeros(0)
        if self.sparse:
            self._est = self._base = np.zeros((0, 0))
        else:
            self._est = np.full((n, n), math.inf)
            self._base = np.full((n, n), math.inf)
            np.fill_diagonal(self._base, 0.0)
        self._pre_i = self._pre_j = np.zeros(0, dtype=np.int64)
        self._pre_line = self._pre_bound = np.zeros(0)
        self._reversible = self.robot.is_time_reversible

    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.q)

    def _key(self, i: int, j: int) -> Pair:
        return (min(i, j), max(i, j)) if self._reversible else (i, j)

    # ---- estimates -------------------------------------------------------------------------

    def estimate(self) -> None:
        """Bound every pair, time the straight line of each node's nearest ones (both ways)."""
        if self.sparse:
            self._estimate_sparse()
            return
        assert not isinstance(self.needed, ClusterMask)
        n, p = self.n, self.params
        k = min(p.prefilter, n - 1)
        pre = np.zeros((n, n), dtype=bool)
        needed = np.ascontiguousarray(self.needed, dtype=np.bool_)
        from planner.timing import kernels  # numba: loaded on first use

        bound, out_i, in_i = kernels.bounds_and_nearest(
            np.ascontiguousarray(self.q, dtype=float),
            self.robot.v_lower,
            self.robot.v_upper,
            needed,
            max(k, 1),
        )
        if k > 0:  # the nearest *usable* pairs, both ways
            rows = np.repeat(np.arange(n), k)
            have = out_i[:, :k].ravel() >= 0
            pre[rows[have], out_i[:, :k].ravel()[have]] = True
            have = in_i[:, :k].ravel() >= 0
            pre[in_i[:, :k].ravel()[have], rows[have]] = True
        if self._reversible:
            pre |= pre.T
        timer = PathTimer(self.robot, 0, TimingParams(n_intervals=p.line_intervals))
        ii, jj = np.nonzero(np.triu(pre) if self._reversible else pre)
        t = timer.line_times(
            self.q[ii], self.q[jj], threads=min(ESTIMATE_THREADS, default_workers())
        )
        if self._reversible:
            ii, jj, t = np.concatenate([ii, jj]), np.concatenate([jj, ii]), np.concatenate([t, t])
        finite = np.isfinite(t)
        self._lines = dict(
            zip(
                zip(ii[finite].tolist(), jj[finite].tolist(), strict=True),
                t[finite].tolist(),
                strict=True,
            )
        )
        self.pairs_estimated = int(pre.sum())
        del pre
        # A line that cannot be timed keeps the far estimate; a mirrored pair the plan may not
        # use (an open path's start) stays out.
        timed = np.isfinite(t) & self.needed[ii, jj]
        self._pre_i, self._pre_j, self._pre_line = ii[timed], jj[timed], t[timed]
        self._pre_bound = bound[self._pre_i, self._pre_j]
        ok = np.isfinite(self._pre_bound) & (self._pre_bound > 0)
        far_ratio = float(np.median(self._pre_line[ok] / self._pre_bound[ok])) if ok.any() else 1.0
        # Outside the prefilter: far pairs, never in a good schedule (in place: one n x n array).
        base = np.multiply(bound, far_ratio, out=bound)
        base[~self.needed] = math.inf
        np.fill_diagonal(base, 0.0)
        self._base = base
        self._refresh()

    def _model(self) -> tuple[float, float]:
        """``(a, b)`` of the estimate ``a * line + b * bound`` of an optimized time, s.

        Fitted on the pairs computed so far: least squares of optimized / line on bound / line
        (how far the line is from its velocity bound: a torque-bound line has more to gain from
        the via points than one whose slowest joint runs at full speed; on a UR5 panel this
        halved the loss of picking each node's best next pair by estimate), then scaled by the
        ``estimate_quantile`` of the measured optimized / estimate. Only for clusters (a
        ``gtsp`` plan): on ur5-panel-40 (seed 1) it cut the exact pairs from 533 to 176 and the
        wall time from 140 to 65 s at the same cycle (+0.01 %), while on arm3's 1000-hole panel
        it took 9 rounds instead of 7 (165 s instead of 143 s) for the same cycle. Otherwise,
        with under :data:`MODEL_MIN_PAIRS` pairs, or with a fit that is not increasing in the
        line time, ``b`` is 0 (the ratio alone); under 8 pairs, the benchmark's ratio.
        """
        lines = self._lines_of(self.outcomes) if self.sparse else self._lines
        rows = [
            (o.duration_s, lines[p], *p)
            for p, o in self.outcomes.items()
            if o.ok and o.duration_s > 0 and p in lines
        ]
        if len(rows) < 8:  # too few to measure: the benchmark's ratio
            return 1.0 / 1.027, 0.0
        t, line, ii, jj = (np.array(col) for col in zip(*rows, strict=True))
        bound = _slowest_joint_s(self.q[jj] - self.q[ii], self.robot.v_lower, self.robot.v_upper)
        bound = np.where(np.isfinite(bound), bound, 0.0)
        a, b = 1.0, 0.0
        spread = bound / line
        if self.clustered and len(rows) >= MODEL_MIN_PAIRS and np.ptp(spread) > MODEL_MIN_SPREAD:
            design = np.column_stack([np.ones_like(line), spread])
            (fa, fb), *_ = np.linalg.lstsq(design, t / line, rcond=None)
            if fa > 0.0 and fa + fb > 0.0:  # increasing in the line time, positive
                a, b = float(fa), float(fb)
        q = self.params.estimate_quantile
        if q is None:
            q = 0.5 if self.clustered else 0.25
        scale = float(np.quantile(t / (a * line + b * bound), q))
        return a * scale, b * scale

    def _refresh(self) -> None:
        """Estimates from the line times and the current model; exact times where known."""
        if self.sparse:
            self._refresh_sparse()
            return
        a, b = self._model()
        est = self._base.copy()
        est[self._pre_i, self._pre_j] = np.maximum(
            a * self._pre_line + b * self._pre_bound, self._pre_bound
        )
        for (i, j), out in self.outcomes.items():
            t = out.duration_s if out.ok else math.inf
            if self.needed[i, j]:
                est[i, j] = t
            if self._reversible and self.needed[j, i]:
                est[j, i] = t
        self._est = est

    def exact(self, i: int, j: int) -> bool:
        """True when pair (i, j) has its exact time."""
        return self._key(i, j) in self.outcomes

    def failed(self, i: int, j: int) -> bool:
        """True when pair (i, j) is exact and its transfer failed (no time)."""
        out = self.outcomes.get(self._key(i, j))
        return out is not None and not math.isfinite(out.duration_s)

    def cost_matrix(self, *, exact_only: bool = False) -> FloatArray | SparseCost:
        """(n, n) exact times where known, estimates elsewhere (``inf`` with ``exact_only``),
        ``inf`` where not needed, s (sparse: a :class:`~planner.matrix.sparse.SparseCost`)."""
        if self.sparse:
            return self._sparse_cost(exact_only=exact_only)
        if not exact_only:
            return self._est.copy()
        m = self.matrix().cost_matrix()
        return m

    # ---- rounds ----------------------------------------------------------------------------

    def next_pairs(
        self,
        order: Sequence[int] | None,
        closed: bool,
        *,
        allowed: np.ndarray[Any, np.dtype[np.bool_]] | None = None,
    ) -> list[Pair]:
        """The pairs to make exact after a round whose schedule is ``order`` (none before the
        first, which runs on the estimates): its legs that are not exact, else the best
        unconfirmed candidates around each of its nodes whose estimate beats the node's exact
        leg out (or in). ``allowed`` (n,) limits the candidates to those nodes."""
        if order is None:
            return []
        legs = leg_pairs(order, closed)
        todo: dict[Pair, None] = {}
        for i, j in legs:
            if not self.exact(i, j):
                todo[self._key(i, j)] = None
        if todo:
            return list(todo)
        k = self.params.candidates
        if self.sparse:
            cost = self._sparse_cost()
            est_row, est_col = cost.row, cost.col
            if allowed is not None:
                est_row = _masked(cost.row, allowed)
                est_col = _masked(cost.col, allowed)
            ok = np.ones(self.n, dtype=bool) if allowed is None else allowed
            leg_t = {(i, j): cost[i, j] if ok[i] and ok[j] else math.inf for i, j in legs}
            out_leg = {i: leg_t[i, j] for i, j in legs}
            in_leg = {j: leg_t[i, j] for i, j in legs}
        else:
            est = self._est
            if allowed is not None:
                est = np.where(allowed[None, :] & allowed[:, None], est, math.inf)
            out_leg = {i: est[i, j] for i, j in legs}
            in_leg = {j: est[i, j] for i, j in legs}

            def est_row(i: int) -> FloatArray:
                out: FloatArray = est[i].copy()
                return out

            def est_col(j: int) -> FloatArray:
                out: FloatArray = est[:, j].copy()
                return out

        for i in order:
            if i in out_leg:
                row = est_row(i)
                row[i] = math.inf
                for j in np.argsort(row, kind="stable")[:k].tolist():
                    if row[j] < out_leg[i] and not self.exact(i, j):
                        todo[self._key(i, j)] = None
            if i in in_leg:
                col = est_col(i)
                col[i] = math.inf
                for j in np.argsort(col, kind="stable")[:k].tolist():
                    if col[j] < in_leg[i] and not self.exact(j, i):
                        todo[self._key(j, i)] = None
        return list(todo)

    def compute(self, pairs: Sequence[Pair], **fill: Any) -> bool:
        """Make ``pairs`` exact through the fill (``fill``: executor, progress, cancel, known,
        on_pair, store, as :func:`fill_transfer_matrix`; the same pair store and content keys as
        the full matrix). Returns False when cancelled."""
        if not pairs:
            return True
        # Earlier rounds' pairs serve as the cold partners of warm-started ones.
        known = {**(fill.pop("known", None) or {}), **self.outcomes}
        m = fill_transfer_matrix(
            self.robot,
            self.q,
            self.transfer,
            pairs=pairs,
            known=known,
            collision=self.collision,
            **fill,
        )
        self.outcomes.update(m.outcomes)
        self.pairs_computed += m.pairs_computed
        self.pairs_reused += m.pairs_reused
        self._refresh()
        return not m.cancelled

    def matrix(self) -> TransferMatrix:
        """The exact pairs as a :class:`TransferMatrix` (``nan`` where not computed; on the
        sparse graph :class:`~planner.matrix.sparse.PairTable` times)."""
        n = self.n
        dur: Any
        line: Any
        if self.sparse:
            dur, line = {}, {}
        else:
            dur = np.full((n, n), math.nan)
            line = np.full((n, n), math.nan)
            np.fill_diagonal(dur, 0.0)
            np.fill_diagonal(line, 0.0)
        source: dict[Pair, tuple[Pair, bool]] = {}
        failures: list[tuple[int, int, str]] = []
        for (a, b), out in self.outcomes.items():
            cells = [(a, b)] + ([(b, a)] if self._reversible else [])
            for i, j in cells:
                if not self.needed[i, j]:
                    continue
                source[(i, j)] = ((a, b), (i, j) != (a, b))
                dur[i, j] = out.duration_s if out.ok else math.inf
                line[i, j] = out.line_duration_s
                if not out.ok:
                    failures.append((i, j, out.message or "failed"))
        if self.sparse:
            dur, line = PairTable(n, dur), PairTable(n, line)
        return TransferMatrix(
            configurations=self.q,
            duration_s=dur,
            line_duration_s=line,
            outcomes=dict(self.outcomes),
            source=source,
            failures=failures,
            pairs_total=len(self.outcomes),
            pairs_computed=self.pairs_computed,
            pairs_reused=self.pairs_reused,
        )

    # ---- the sparse graph (planner.matrix.sparse) ------------------------------------------

    def _estimate_sparse(self) -> None:
        """:meth:`estimate` without (n, n) arrays: each node's nearest nodes by a k-d tree
        (:func:`~planner.matrix.sparse.nearest_by_bound`, exact; an exhaustive pass over the
        pairs took 215 s for 96,000 candidates, the tree 5 s), their lines timed as before."""
        n, p = self.n, self.params
        mask = self.needed
        assert isinstance(mask, ClusterMask)
        k = min(p.prefilter, n - 1)
        q = np.ascontiguousarray(self.q, dtype=float)
        m = int(mask.clusters.max()) + 1
        out_i, in_i = nearest_by_bound(
            q, self.robot.v_lower, self.robot.v_upper, mask.clusters, mask.barred, max(k, 1),
            workers=min(ESTIMATE_THREADS, default_workers()),
        )  # fmt: skip
        keys = np.zeros(0, dtype=np.int64)
        if k > 0:
            rows = np.repeat(np.arange(n, dtype=np.int64), k)
            o, i_ = out_i[:, :k].ravel(), in_i[:, :k].ravel()
            keys = np.concatenate([rows[o >= 0] * n + o[o >= 0], i_[i_ >= 0] * n + rows[i_ >= 0]])
        ii, jj = keys // n, keys % n
        if self._reversible:
            lo, hi = np.minimum(ii, jj), np.maximum(ii, jj)
            keys = np.unique(lo * n + hi)
        else:
            keys = np.unique(keys)
        ii, jj = keys // n, keys % n
        timer = PathTimer(self.robot, 0, TimingParams(n_intervals=p.line_intervals))
        t = timer.line_times(q[ii], q[jj], threads=min(ESTIMATE_THREADS, default_workers()))
        if self._reversible:
            ii, jj, t = np.concatenate([ii, jj]), np.concatenate([jj, ii]), np.concatenate([t, t])
            order = np.argsort(ii * n + jj, kind="stable")
            ii, jj, t = ii[order], jj[order], t[order]
        finite = np.isfinite(t)
        self._line_keys = ii[finite] * n + jj[finite]
        self._line_vals = t[finite]
        self.pairs_estimated = int(ii.size)
        timed = finite & np.asarray(mask[ii, jj], dtype=bool)
        self._pre_i, self._pre_j, self._pre_line = ii[timed], jj[timed], t[timed]
        self._pre_bound = _slowest_joint_s(
            q[self._pre_j] - q[self._pre_i], self.robot.v_lower, self.robot.v_upper
        )
        ok = np.isfinite(self._pre_bound) & (self._pre_bound > 0)
        self._far_ratio = (
            float(np.median(self._pre_line[ok] / self._pre_bound[ok])) if ok.any() else 1.0
        )
        self._refresh()
        assert self._cost is not None
        logger.info(
            "sparse candidate graph: %d candidates in %d clusters, %d lines timed, %d cells "
            "stored (a dense matrix: %d)",
            n, m, self.pairs_estimated, self._cost.n_stored, n * n,
        )  # fmt: skip

    def _lines_of(self, pairs: Mapping[Pair, Any]) -> dict[Pair, float]:
        """The timed lines' times of those of ``pairs`` that have one (sparse), s."""
        if not pairs or not self._line_keys.size:
            return {}
        n = self.n
        ps = list(pairs)
        keys = np.array([i * n + j for i, j in ps], dtype=np.int64)
        at = np.minimum(np.searchsorted(self._line_keys, keys), self._line_keys.size - 1)
        hit = self._line_keys[at] == keys
        return {ps[x]: float(self._line_vals[at[x]]) for x in np.flatnonzero(hit).tolist()}

    def _exact_cells(self) -> tuple[IntArray, FloatArray]:
        """The exact times by cell (keys ``i * n + j`` of the usable cells, both directions of
        a reversible robot's pair), unsorted."""
        n = self.n
        ii: list[int] = []
        jj: list[int] = []
        tt: list[float] = []
        for (i, j), out in self.outcomes.items():
            t = out.duration_s if out.ok else math.inf
            ii.append(i)
            jj.append(j)
            tt.append(t)
            if self._reversible:
                ii.append(j)
                jj.append(i)
                tt.append(t)
        if not ii:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        a, b = np.array(ii, dtype=np.int64), np.array(jj, dtype=np.int64)
        use = np.asarray(self.needed[a, b], dtype=bool)
        return (a * n + b)[use], np.array(tt)[use]

    def _refresh_sparse(self) -> None:
        """The CSR cells: the prefilter's estimates from the current model, exact times over
        them where known."""
        a, b = self._model()
        n = self.n
        est = np.maximum(a * self._pre_line + b * self._pre_bound, self._pre_bound)
        ex_keys, ex_vals = self._exact_cells()
        keys = np.concatenate([self._pre_i * n + self._pre_j, ex_keys])
        vals = np.concatenate([est, ex_vals])
        order = np.argsort(keys, kind="stable")  # the exact cells last among equal keys
        keys, vals = keys[order], vals[order]
        last = np.ones(keys.size, dtype=bool)
        last[:-1] = keys[1:] != keys[:-1]
        assert isinstance(self.needed, ClusterMask)
        if self._near_from is None and self._cost is not None:  # the first cluster matrix
            self._near_from = self._cost.computed_cluster_matrix
        self._cost = SparseCost(self.q, self.robot.v_lower, self.robot.v_upper, self.needed,
                                keys[last], vals[last], self._far_ratio,
                                self._near_from)  # fmt: skip

    def _sparse_cost(self, *, exact_only: bool = False) -> SparseCost:
        assert isinstance(self.needed, ClusterMask)
        if not exact_only:
            if self._cost is None:
                self._refresh_sparse()
            assert self._cost is not None
            return self._cost
        keys, vals = self._exact_cells()
        order = np.argsort(keys, kind="stable")
        keys, vals = keys[order], vals[order]
        last = np.ones(keys.size, dtype=bool)
        last[:-1] = keys[1:] != keys[:-1]
        return SparseCost(self.q, self.robot.v_lower, self.robot.v_upper, self.needed,
                          keys[last], vals[last], math.inf, self._near_from)  # fmt: skip


def _masked(read: Any, allowed: np.ndarray[Any, np.dtype[np.bool_]]) -> Any:
    """A row (column) reader that is ``inf`` off ``allowed`` and everywhere from (into) a node
    off it."""

    def get(v: int) -> FloatArray:
        out: FloatArray = read(v)
        if not allowed[v]:
            out[:] = math.inf
        else:
            out[~allowed] = math.inf
        return out

    return get


def leg_pairs(order: Sequence[int], closed: bool) -> list[Pair]:
    """The (from, to) node pairs of an order's legs, the return leg included when closed."""
    pairs = [(order[k], order[k + 1]) for k in range(len(order) - 1)]
    if closed and len(order) > 1:
        pairs.append((order[-1], order[0]))
    return pairs
