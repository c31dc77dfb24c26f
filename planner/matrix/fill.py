"""The transfer-time matrix T_ij: one optimized transfer per ordered pair of configurations.

:func:`fill_transfer_matrix` runs :func:`planner.timing.transfer.optimize_transfer` for every needed
pair through any :class:`concurrent.futures.Executor`. Each pair is a top-level, picklable call
(:func:`compute_pair`) returning a compact :class:`PairOutcome` — durations and the Hermite
parameters, not the trajectory: a leg used by the final plan is re-timed from its parameters,
which gives the same duration bit for bit. For a time-reversible robot only one direction of each
unordered pair is computed and T_ji = T_ij (the j→i transfer is the i→j one played backwards).

For any other robot (friction, or limits not symmetric about zero) both directions are
searched, but the second one is warm-started: of the two directions of a pair, the one whose
(q_from, q_to) is lexicographically smaller (:func:`searched_cold`) is searched from the straight
line as usual, and the other starts from the first one's solution played backwards, with half
of the evaluation budget (:data:`WARM_REVERSE_BUDGET_DIVISOR`). Measured
(``tests/benchmarks/bench_transfer6.py``, table 5, Coulomb friction at 8 % of the efforts): the
warm search with half the budget ends where the cold one does (arm3, 20 pairs: median -0.08 %,
mean -0.15 %; UR5, 12 pairs: median +0.00 %, mean -0.02 %; with a third, the UR5 lost 0.11 %),
so a pair costs 1.5 instead of 2 searches. The rule depends only on the pair's own content, never
on what else was computed first, so equal content keys keep giving equal outcomes (stores,
resume and reuse across jobs are unchanged). A fill that needs only the warm direction computes
its partner too, and keeps it: it is an exact pair as well.

A pair that fails (or whose worker raises) is recorded as ``inf`` with its reason; the fill goes
on. The fill reports progress, can be cancelled between pairs, reuses outcomes it is given
(``known``) and hands every new outcome to ``on_pair`` as soon as it is in, so that a caller can
store it durably.
"""

from __future__ import annotations

import concurrent.futures as cf
import enum
import hashlib
import json
import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from planner.exceptions import PlannerError
from planner.matrix.executors import SerialExecutor, default_workers
from planner.matrix.sparse import DENSE_MAX_NODES, PairTable
from planner.timing.path import HermitePath
from planner.timing.transfer import TransferParams, TransferResult, optimize_transfer
from planner.types import FloatArray, IntArray

if TYPE_CHECKING:
    from planner.cell.pairs import MatrixCollision, PairCollision
    from planner.kinematics.robot import Robot

__all__ = [
    "PairOutcome",
    "PairStatus",
    "PairStore",
    "TransferMatrix",
    "compute_pair",
    "compute_pair_and_reverse",
    "fill_transfer_matrix",
    "pair_key",
    "polish_pair",
]

logger = logging.getLogger(__name__)

Pair = tuple[int, int]
WARM_REVERSE_BUDGET_DIVISOR = 2
"""The warm direction of a pair searches ``max_evaluations`` / this many evaluations (see the
module docstring)."""
PAIR_RULE = "warm-reverse/2"
"""Part of every :func:`pair_key`: outcomes computed under another rule are not reused."""
CELL_RULE = "proxy13/exact4"
"""Part of a cell task's :func:`pair_key`: the collision search's rule
(:func:`planner.timing.transfer.optimize_transfer` with ``collision``)."""
ProgressCallback = Callable[[int, int], None]
"""``progress(pairs_done, pairs_total)``; called from the thread running the fill."""


class PairStatus(enum.StrEnum):
    """Outcome of one pair computation (a string enum: its members equal their values)."""

    OK = "ok"
    FAILED = "failed"
    """The transfer is impossible: deterministic, worth storing."""
    ERROR = "error"
    """The computation itself broke (e.g. its worker died): worth retrying, not storing."""


@dataclass(frozen=True, slots=True)
class PairOutcome:
    """What one transfer computation yields, in the direction it was computed.

    Attributes
    ----------
    status
        :attr:`PairStatus.OK`; :attr:`~PairStatus.FAILED` (the transfer is impossible:
        deterministic, worth storing); or :attr:`~PairStatus.ERROR` (the computation itself broke,
        e.g. its worker died: worth retrying). A string value (``"ok"``, ...) given to the
        constructor becomes the member.
    duration_s
        Time of the optimized transfer, s (``inf`` when failed).
    line_duration_s
        Time of the straight joint line on the same grid, s (``inf`` when it cannot be timed).
    params
        Flat Hermite parameters of the path (:meth:`HermitePath.to_vector`), rad.
    n_via
        K of the path.
    evaluations
        Path evaluations spent.
    wall_time_s
        Wall-clock time of the computation, s.
    message
        Why it failed (empty when ok).
    """

    status: PairStatus
    duration_s: float
    line_duration_s: float
    params: tuple[float, ...]
    n_via: int
    evaluations: int
    wall_time_s: float
    message: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", PairStatus(self.status))

    @classmethod
    def from_transfer(cls, res: TransferResult) -> PairOutcome:
        """The outcome of an :func:`~planner.timing.transfer.optimize_transfer` result."""
        return cls(
            status=PairStatus.OK if res.ok else PairStatus.FAILED,
            duration_s=float(res.duration_s),
            line_duration_s=float(res.line_duration_s),
            params=tuple(float(x) for x in res.params),
            n_via=res.n_via,
            evaluations=res.evaluations,
            wall_time_s=res.wall_time_s,
            message=res.message,
        )

    @property
    def ok(self) -> bool:
        """True when the transfer has a finite time."""
        return self.status is PairStatus.OK and math.isfinite(self.duration_s)

    def path(self, q_start: FloatArray, q_end: FloatArray) -> HermitePath:
        """The geometric path this outcome describes between the two configurations."""
        return HermitePath.from_vector(
            np.asarray(q_start, dtype=float),
            np.asarray(q_end, dtype=float),
            np.asarray(self.params, dtype=float),
            self.n_via,
            free_tangents=True,
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (infinite durations become ``None``)."""
        return {
            "status": self.status.value,
            "duration_s": _finite_or_none(self.duration_s),
            "line_duration_s": _finite_or_none(self.line_duration_s),
            "params": list(self.params),
            "n_via": self.n_via,
            "evaluations": self.evaluations,
            "wall_time_s": self.wall_time_s,
            "message": self.message,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PairOutcome:
        """Inverse of :meth:`as_dict`."""

        def dur(v: Any) -> float:
            return math.inf if v is None else float(v)

        return cls(
            status=PairStatus(data["status"]),
            duration_s=dur(data["duration_s"]),
            line_duration_s=dur(data["line_duration_s"]),
            params=tuple(float(x) for x in data["params"]),
            n_via=int(data["n_via"]),
            evaluations=int(data["evaluations"]),
            wall_time_s=float(data["wall_time_s"]),
            message=str(data.get("message", "")),
        )


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def searched_cold(q_start: FloatArray, q_end: FloatArray) -> bool:
    """Whether the transfer ``q_start`` -> ``q_end`` is searched from the straight line (its
    endpoints lexicographically ordered), not warm from its reverse (see the module docstring)."""
    return tuple(np.asarray(q_start, dtype=float).tolist()) <= tuple(
        np.asarray(q_end, dtype=float).tolist()
    )


def lexicographic_ranks(q: FloatArray) -> IntArray:
    """(n,) ranks of the rows of ``q`` (n, n_dof) in lexicographic order, equal rows equal:
    ``ranks[i] <= ranks[j]`` exactly when ``searched_cold(q[i], q[j])``, for all pairs at once."""
    _, inverse = np.unique(np.asarray(q, dtype=float), axis=0, return_inverse=True)
    return np.asarray(inverse, dtype=np.int64).reshape(-1)


def compute_pair(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams,
    *,
    reverse: PairOutcome | None = None,
    collision: PairCollision | None = None,
) -> PairOutcome:
    """Optimize one transfer; never raises for a planning failure (the outcome says why).

    Top-level and picklable, so that any executor can run it. The robot pickles by its source
    and is rebuilt once per worker process.

    On a robot that is not time-reversible the direction that is not :func:`searched_cold`
    starts from the reverse transfer's solution played backwards with half the budget:
    ``reverse`` is that transfer's outcome (``q_end`` -> ``q_start``), computed here when not
    given. The outcome is the same either way.

    ``collision`` (a task with a cell): the transfer's collision constraint (picklable: the
    worker builds the world once, :class:`~planner.cell.pairs.CollisionSpec`); a pair with no
    clear path found is FAILED with a message starting ``"collision:"``.
    """
    back = None if collision is None else collision.reversed()
    if robot.is_time_reversible or searched_cold(q_start, q_end):
        return _search(robot, q_start, q_end, params, None, collision)
    if reverse is None:
        reverse = _search(robot, q_end, q_start, params, None, back)
    return _search(robot, q_start, q_end, params, reverse, collision)


def compute_pair_and_reverse(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams,
    *,
    collision: PairCollision | None = None,
) -> tuple[PairOutcome, PairOutcome]:
    """Both directions of a pair: ``(q_start -> q_end, q_end -> q_start)``, each as
    :func:`compute_pair` computes it (the cold one first, the other warm from it; ``collision``
    is the constraint of ``q_start -> q_end``)."""
    rev = None if collision is None else collision.reversed()
    if searched_cold(q_start, q_end):
        first = _search(robot, q_start, q_end, params, None, collision)
        return first, compute_pair(robot, q_end, q_start, params, reverse=first, collision=rev)
    back = _search(robot, q_end, q_start, params, None, rev)
    return compute_pair(robot, q_start, q_end, params, reverse=back, collision=collision), back


def polish_pair(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams,
    base: PairOutcome,
    *,
    collision: PairCollision | None = None,
) -> PairOutcome:
    """Continue the search of a computed pair from its solution ``base`` for a budget of
    :meth:`TransferParams.polish_budget` evaluations (the plan's final legs; on top of it the
    coarse phase of ``coarse-nelder-mead`` where that is the method); returns the
    faster of the two (``base`` itself when nothing faster is found or there is no budget).
    Deterministic in (``base``, the inputs), so its outcome is stored by content too. With
    ``collision`` the polished path is proved clear like the search's (or ``base`` stays)."""
    budget = params.polish_budget(robot.dof)
    if budget < 1 or not base.ok or not base.params:
        return base
    t0 = time.perf_counter()
    try:
        res = optimize_transfer(
            robot,
            q_start,
            q_end,
            replace(params, max_evaluations=budget),
            initial=np.asarray(base.params, dtype=float),
            collision=collision,
            retime=False,
        )
    except PlannerError:
        return base
    if not res.ok or not res.duration_s < base.duration_s:
        return replace(
            base,
            evaluations=base.evaluations + res.evaluations,
            wall_time_s=base.wall_time_s + time.perf_counter() - t0,
        )
    return replace(
        PairOutcome.from_transfer(res),
        evaluations=base.evaluations + res.evaluations,
        wall_time_s=base.wall_time_s + time.perf_counter() - t0,
    )


def _search(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams,
    reverse: PairOutcome | None,
    collision: PairCollision | None = None,
) -> PairOutcome:
    """One search: cold, or warm from ``reverse`` (q_end -> q_start) when it has a path."""
    t0 = time.perf_counter()
    initial: FloatArray | None = None
    if reverse is not None and reverse.ok and reverse.params:
        back = reverse.path(np.asarray(q_end, dtype=float), np.asarray(q_start, dtype=float))
        initial = back.reversed().to_vector(free_tangents=True)
        params = replace(
            params, max_evaluations=max(1, params.max_evaluations // WARM_REVERSE_BUDGET_DIVISOR)
        )
    try:
        res = optimize_transfer(
            robot, q_start, q_end, params, initial=initial, collision=collision, retime=False
        )
    except PlannerError as exc:
        return PairOutcome(
            PairStatus.FAILED,
            math.inf,
            math.inf,
            (),
            params.n_via,
            0,
            time.perf_counter() - t0,
            str(exc),
        )
    return PairOutcome.from_transfer(res)


def pair_key(
    robot: Robot,
    q_start: FloatArray,
    q_end: FloatArray,
    params: TransferParams,
    *,
    rule: str = PAIR_RULE,
    collision: PairCollision | None = None,
) -> str:
    """Content key of one transfer computation: robot model and limits, endpoints, options,
    and with ``collision`` (a task with a cell) the collision world's content and the pair's
    ends (:meth:`~planner.cell.pairs.PairCollision.key`: cell and tool geometry, robot
    collision geometry, margin, contact rule, the end points' objects, positions and lift
    directions). Without it the key is what it was before cells existed.

    Equal keys give equal outcomes (the computation is deterministic), so an outcome stored under
    its key can be reused across jobs. ``search_points`` is not part of it (a large plan's
    pairs carry their scaled budget and ``step_scale``: :meth:`TransferParams.for_plan`), and
    ``step_scale`` only when set. ``polish_legs`` is never part of it (it chooses which legs
    are polished, not how), nor is ``polish_evaluations`` (it changes no
    pair, only the final legs, which :func:`polish_pair` computes under ``rule`` ``"polish"``,
    keyed by the effective budget: a ``null`` default that changes between versions must not
    reuse legs polished under the old one).
    """
    options = params.as_dict()
    options.pop("polish_legs", None)  # which legs are polished, never how: no pair's content
    options.pop("search_points", None)  # resolved into the budget and steps (for_plan)
    if options.get("step_scale") is None:  # the fixed steps: keys as before step_scale
        options.pop("step_scale", None)
    if rule != "polish":
        options.pop("polish_evaluations", None)
    else:
        options["polish_evaluations"] = params.polish_budget(robot.dof)
    content: dict[str, Any] = {
        "robot": robot.fingerprint,
        "from": [float(x).hex() for x in np.asarray(q_start, dtype=float)],
        "to": [float(x).hex() for x in np.asarray(q_end, dtype=float)],
        "params": options,
        "rule": rule if rule != "polish" else f"polish/{PAIR_RULE}",
    }
    if collision is not None:
        content["collision"] = {"rule": CELL_RULE, **collision.key()}
    blob = json.dumps(content, sort_keys=True)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


class PairStore(Protocol):
    """Durable storage of pair outcomes by :func:`pair_key` (e.g. the service's job store).

    :func:`fill_transfer_matrix` reads the outcomes it needs before computing anything and puts
    every new deterministic outcome (``ok`` or ``failed``, not ``error``) as soon as it is in.
    """

    def get_many(self, keys: Sequence[str]) -> Mapping[str, PairOutcome]:
        """The stored outcomes among ``keys`` (missing keys are simply absent)."""
        ...

    def put(self, key: str, outcome: PairOutcome) -> None:
        """Store one outcome (idempotent: the same key always gets the same outcome)."""
        ...


@dataclass(frozen=True, eq=False)
class TransferMatrix:
    """T_ij over n configurations, row = from.

    Attributes
    ----------
    configurations
        (n, n_dof) joint configurations, rad.
    duration_s
        (n, n) transfer times, s: 0 on the diagonal, ``inf`` for a failed pair, ``nan`` for a
        pair that was not needed (or not reached before a cancel). Over more than
        :data:`~planner.matrix.sparse.DENSE_MAX_NODES` configurations (and for a sparse lazy
        matrix) a :class:`~planner.matrix.sparse.PairTable` of the cells computed, read and
        written one cell at a time.
    line_duration_s
        (n, n) straight-line times, same conventions.
    outcomes
        Computed outcomes by the pair in the direction they were computed.
    source
        For every filled off-diagonal cell (i, j): the computed pair it comes from and whether it
        is that pair reversed — ``((i, j), False)`` or ``((j, i), True)``.
    failures
        ``(i, j, reason)`` of every failed cell.
    pairs_total
        Distinct pair outcomes of the fill: reused, or computed (the cold partners of
        warm-started pairs included, see the module docstring).
    pairs_computed, pairs_reused
        Of those, how many were computed now and how many came from ``known``.
    wall_time_s
        Wall-clock time of the fill, s.
    cancelled
        True when the fill stopped early on request.
    """

    configurations: FloatArray
    duration_s: FloatArray | PairTable
    line_duration_s: FloatArray | PairTable
    outcomes: dict[Pair, PairOutcome]
    source: dict[Pair, tuple[Pair, bool]]
    failures: list[tuple[int, int, str]] = field(default_factory=list)
    pairs_total: int = 0
    pairs_computed: int = 0
    pairs_reused: int = 0
    wall_time_s: float = 0.0
    cancelled: bool = False

    @property
    def n(self) -> int:
        """Number of configurations."""
        return int(self.duration_s.shape[0])

    def cost_matrix(self) -> FloatArray:
        """(n, n) copy of :attr:`duration_s` with unfilled cells as ``inf`` (for the sequencer)."""
        d = self.duration_s
        out = d.dense() if isinstance(d, PairTable) else d.copy()
        out[np.isnan(out)] = math.inf
        return out

    def outcome(self, i: int, j: int) -> tuple[PairOutcome, bool]:
        """The outcome behind cell (i, j) and whether it is the computed pair played backwards."""
        src, rev = self.source[(i, j)]
        return self.outcomes[src], rev


def fill_transfer_matrix(
    robot: Robot,
    configurations: FloatArray,
    params: TransferParams | None = None,
    *,
    pairs: Iterable[Pair] | None = None,
    executor: cf.Executor | None = None,
    progress: ProgressCallback | None = None,
    cancel: Callable[[], bool] | None = None,
    known: Mapping[Pair, PairOutcome] | None = None,
    on_pair: Callable[[int, int, PairOutcome], None] | None = None,
    store: PairStore | None = None,
    reversible: bool | None = None,
    max_in_flight: int | None = None,
    polish_from: Mapping[Pair, PairOutcome] | None = None,
    collision: MatrixCollision | None = None,
) -> TransferMatrix:
    """Compute T_ij for the needed ordered pairs of ``configurations``.

    Parameters
    ----------
    robot
        The robot.
    configurations
        (n, n_dof) joint configurations, rad.
    params
        Transfer settings, the same for every pair.
    pairs
        Ordered pairs (i, j) that are needed, default every i != j.
    executor
        Where the pairs run; default in this thread (:class:`SerialExecutor`). The caller owns it
        (it is not shut down here).
    progress
        ``progress(done, total)`` after each finished computation (and once at the start).
    cancel
        Polled between pairs; when it returns True no new pair is started, pending ones are
        cancelled, the ones in flight are waited for and kept, and the result has
        ``cancelled=True``.
    known
        Outcomes already computed, by pair in the computed direction (for a reversible robot:
        (min, max)); they are reused, not recomputed (except errored ones). They must be the
        outcomes this fill would compute (a warm-started pair starts from its partner's, and
        is stored by content).
    on_pair
        ``on_pair(i, j, outcome)`` for every newly computed pair, as it arrives (the cold
        partners of warm-started pairs included, needed or not).
    store
        A :class:`PairStore`: outcomes found there by :func:`pair_key` are reused like ``known``,
        and every new ``ok`` / ``failed`` outcome is put there as it arrives.
    reversible
        Compute one direction per unordered pair; default ``robot.is_time_reversible``.
    max_in_flight
        Pairs submitted ahead of completion; default twice the executor's workers.
    polish_from
        Polish instead of compute: every pair (in the computed direction) continues from the
        outcome given here (:func:`polish_pair`), stored by content under the polish rule.
    collision
        A task with a cell: every configuration's end contact and the world's description
        (:class:`~planner.cell.pairs.MatrixCollision`); each pair is searched with its
        constraint and keyed by it. ``None``: exactly as without a cell.

    Returns
    -------
    TransferMatrix

    Raises
    ------
    PlannerError
        ``configurations`` has the wrong shape, or a pair index is out of range.
    """
    t0 = time.perf_counter()
    params = params or TransferParams()
    q = np.asarray(configurations, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.dof or q.shape[0] < 1:
        raise PlannerError(
            f"configurations must have shape (n, {robot.dof}), got {q.shape}",
            field="configurations",
            value=list(q.shape),
        )
    n = q.shape[0]
    for k in range(n):
        robot.check_configuration(q[k], field=f"configurations[{k}]")
    rev = robot.is_time_reversible if reversible is None else bool(reversible)
    needed = _needed_pairs(n, pairs)
    # The computations: for a reversible robot, each unordered pair once, as (min, max).
    jobs: list[Pair] = []
    seen: set[Pair] = set()
    for i, j in needed:
        key = (min(i, j), max(i, j)) if rev else (i, j)
        if key not in seen:
            seen.add(key)
            jobs.append(key)
    # An errored outcome is worth retrying (PairStatus.ERROR): it is computed again, never used.
    known = {p: o for p, o in (known or {}).items() if o.status is not PairStatus.ERROR}

    # The cold pair each warm-started one starts from (see searched_cold).
    partners: dict[Pair, Pair] = {}
    if not (rev or polish_from is not None or robot.is_time_reversible):
        rank = lexicographic_ranks(q)
        partners = {(i, j): (j, i) for i, j in jobs if rank[i] > rank[j]}
    rule = "polish" if polish_from is not None else PAIR_RULE

    def col(p: Pair) -> PairCollision | None:
        return None if collision is None else collision.pair(p[0], p[1])

    def key_of(p: Pair) -> str:
        return pair_key(robot, q[p[0]], q[p[1]], params, rule=rule, collision=col(p))

    keys: dict[Pair, str] = {}
    if store is not None:
        wanted = list(dict.fromkeys([*jobs, *partners.values()]))
        keys = {p: key_of(p) for p in wanted}
        stored = store.get_many([keys[p] for p in wanted if p not in known])
        for p in wanted:
            if p not in known and keys[p] in stored:
                known[p] = stored[keys[p]]
    outcomes: dict[Pair, PairOutcome] = {p: known[p] for p in jobs if p in known}
    # The computations, each producing one pair or a cold pair and its warm reverse (tasks
    # in the order of their first needed pair).
    tasks: list[tuple[Pair, ...]] = []
    paired: set[Pair] = set()
    for p in jobs:
        if p in outcomes:
            continue
        c = partners.get(p)
        if c is not None and c not in known:
            tasks.append((c, p))
            paired.add(c)
    for p in jobs:
        if p not in outcomes and p not in paired and not (p in partners and partners[p] in paired):
            tasks.append((p,))
    first = {p: k for k, p in reversed(list(enumerate(jobs)))}
    tasks.sort(key=lambda t: min(first.get(p, len(jobs)) for p in t))
    total = len(outcomes) + sum(len(t) for t in tasks)
    reused = len(outcomes)
    done = reused
    if progress:
        progress(done, total)
    ex = executor or SerialExecutor()
    window = max_in_flight or max(2, 2 * int(getattr(ex, "_max_workers", default_workers())))
    in_flight: dict[cf.Future[Any], tuple[Pair, ...]] = {}
    next_task = 0
    cancelled = False

    def submit(task: tuple[Pair, ...]) -> cf.Future[Any]:
        if polish_from is not None:
            ((i, j),) = task
            return ex.submit(
                polish_pair, robot, q[i], q[j], params, polish_from[(i, j)],
                **_col_kw(col((i, j))),
            )  # fmt: skip
        if len(task) == 2:
            (i, j), _ = task
            return ex.submit(
                compute_pair_and_reverse, robot, q[i], q[j], params, **_col_kw(col((i, j)))
            )
        ((i, j),) = task
        c = partners.get((i, j))
        reverse = None if c is None else known[c]
        return ex.submit(
            compute_pair, robot, q[i], q[j], params, reverse=reverse, **_col_kw(col((i, j)))
        )

    def record(fut: cf.Future[Any], task: tuple[Pair, ...]) -> None:
        nonlocal done
        try:
            res = fut.result()
            outs = tuple(res) if len(task) == 2 else (res,)
        except Exception as exc:  # a worker that died or raised: the pair fails, the fill goes on
            logger.warning("pair %s failed in its worker: %r", task, exc)
            err = PairOutcome(
                PairStatus.ERROR,
                math.inf,
                math.inf,
                (),
                params.n_via,
                0,
                0.0,
                f"worker error: {exc!r}",
            )
            outs = (err,) * len(task)
        for pair, out in zip(task, outs, strict=True):
            outcomes[pair] = out
            done += 1
            if store is not None and out.status is not PairStatus.ERROR:
                key = keys.get(pair) or key_of(pair)
                store.put(key, out)
            if on_pair:
                on_pair(pair[0], pair[1], out)
            if progress:
                progress(done, total)

    while next_task < len(tasks) or in_flight:
        if cancel is not None and not cancelled and cancel():
            cancelled = True
            for fut in list(in_flight):
                if fut.cancel():
                    del in_flight[fut]
        while not cancelled and next_task < len(tasks) and len(in_flight) < window:
            task = tasks[next_task]
            next_task += 1
            try:
                fut = submit(task)
            except RuntimeError as exc:  # executor shut down under us
                fut = cf.Future()
                fut.set_exception(exc)
            in_flight[fut] = task
            if fut.done():  # serial executors finish on submit: poll cancel between pairs
                record(fut, in_flight.pop(fut))
                if cancel is not None and cancel():
                    cancelled = True
        if cancelled and not in_flight:
            break
        if not in_flight:
            continue
        finished, _ = cf.wait(list(in_flight), return_when=cf.FIRST_COMPLETED, timeout=0.25)
        for fut in finished:
            task = in_flight.pop(fut)
            if fut.cancelled():
                continue
            record(fut, task)

    dur: FloatArray | PairTable
    line: FloatArray | PairTable
    if n > DENSE_MAX_NODES:  # a large candidate graph: the cells computed only
        dur, line = PairTable(n), PairTable(n)
    else:
        dur = np.full((n, n), math.nan)
        line = np.full((n, n), math.nan)
        np.fill_diagonal(dur, 0.0)
        np.fill_diagonal(line, 0.0)
    source: dict[Pair, tuple[Pair, bool]] = {}
    failures: list[tuple[int, int, str]] = []
    for i, j in needed:
        key = (min(i, j), max(i, j)) if rev else (i, j)
        if key not in outcomes:
            continue
        out = outcomes[key]
        source[(i, j)] = (key, key != (i, j))
        dur[i, j] = out.duration_s if out.ok else math.inf
        line[i, j] = out.line_duration_s
        if not out.ok:
            failures.append((i, j, out.message or "failed"))
    wall = time.perf_counter() - t0
    logger.info(
        "T_ij fill: %d computations (%d reused), %d failed, %.2f s%s",
        total,
        reused,
        len(failures),
        wall,
        " (cancelled)" if cancelled else "",
    )
    return TransferMatrix(
        configurations=q,
        duration_s=dur,
        line_duration_s=line,
        outcomes=outcomes,
        source=source,
        failures=failures,
        pairs_total=total,
        pairs_computed=len(outcomes) - reused,
        pairs_reused=reused,
        wall_time_s=wall,
        cancelled=cancelled,
    )


def _col_kw(collision: PairCollision | None) -> dict[str, Any]:
    """The ``collision`` keyword of a submitted pair (none at all without a cell, so that a
    cell-less fill submits exactly the calls it always did)."""
    return {} if collision is None else {"collision": collision}


def _needed_pairs(n: int, pairs: Iterable[Pair] | None) -> list[Pair]:
    if pairs is None:
        return [(i, j) for i in range(n) for j in range(n) if i != j]
    out: list[Pair] = []
    seen: set[Pair] = set()
    for k, (i, j) in enumerate(pairs):
        for v in (i, j):
            if not (isinstance(v, int | np.integer) and 0 <= v < n):
                raise PlannerError(
                    f"pairs[{k}] = ({i}, {j}): index out of range for {n} configurations",
                    field=f"pairs[{k}]",
                    index=k,
                    value=[int(i), int(j)],
                )
        p = (int(i), int(j))
        if p[0] != p[1] and p not in seen:
            seen.add(p)
            out.append(p)
    return out
