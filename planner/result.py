"""The result of a whole-task plan: a frozen, typed :class:`PlanResult`, built once by the pipeline.

Every part is a small frozen dataclass (:class:`Leg`, :class:`Baselines`, :class:`PointIK`, ...).
:meth:`PlanResult.as_dict` is the result document (JSON) and :meth:`PlanResult.from_dict` reads
it back; they are its only (de)serialization (see :mod:`planner.document`). Units: s, m, rad
(m for prismatic joints), N·m; ratios are ``|value| / limit``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.document import OMIT_NONE, Document, json_key
from planner.exceptions import PlannerError
from planner.options import PlanOptions
from planner.timing.path import HermitePath
from planner.timing.timer import TrajectorySamples, Verification

__all__ = [
    "BaselineLeg",
    "Baselines",
    "CollisionInfo",
    "ConventionalBaseline",
    "CycleStep",
    "Leg",
    "LegCollision",
    "LegUsage",
    "MatrixStats",
    "OrderBaseline",
    "PairFailure",
    "PlanResult",
    "PointIK",
    "PointResult",
    "PolishInfo",
    "ProcessInfo",
    "RobotInfo",
    "RoundStats",
    "SampledTrajectory",
    "SequencerInfo",
    "StartInfo",
]

Vector = tuple[float, ...]
Rows = tuple[tuple[float, ...], ...]


@dataclass(frozen=True, slots=True)
class RobotInfo(Document):
    """The robot planned with.

    Attributes
    ----------
    name
        Robot name.
    fingerprint
        Content hash of the robot model and its limits.
    joint_names
        (n_dof,) active joints.
    tau_lower, tau_upper
        (n_dof,) torque limits, N·m (N for prismatic joints).
    v_lower, v_upper
        (n_dof,) velocity limits, rad/s (m/s).
    time_reversible
        True when T_ij = T_ji (no friction terms that break the symmetry).
    tool_frame
        The frame whose origin (and approach axis) meets the points.
    locked_joints
        Every movable joint that is not active, with the value it is locked at (rad or m):
        the requested value, else the URDF neutral (0, or the limit nearest it).
    """

    name: str
    fingerprint: str
    joint_names: tuple[str, ...]
    tau_lower: Vector
    tau_upper: Vector
    v_lower: Vector
    v_upper: Vector
    time_reversible: bool
    tool_frame: str | None = field(default=None, metadata=OMIT_NONE)
    locked_joints: dict[str, float] | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class PointResult(Document):
    """A task point as planned: its tool position (m) and joint configuration (rad); for a
    point with an axis, the reached approach axis (unit, base frame).

    Attributes
    ----------
    id
        The point's id.
    position
        (3,) tool position, base frame, m.
    q
        (n_dof,) the configuration planned, rad.
    axis
        (3,) the reached approach axis (a point with an axis).
    dwell_s
        The process time at this point, s (its own, else the task's ``dwell_s``; absent in
        documents written before per-point dwells: read as the task's).
    """

    id: str
    position: Vector
    q: Vector
    axis: Vector | None = field(default=None, metadata=OMIT_NONE)
    dwell_s: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class StartInfo(Document):
    """Where the cycle starts: a node id, its configuration (rad) and tool position (m)."""

    id: str
    q: Vector
    position: Vector


@dataclass(frozen=True, slots=True)
class LegUsage(Document):
    """The share of the limits a leg uses over time.

    Attributes
    ----------
    t_s
        (m,) sample times from the leg's start, s.
    torque_ratio, velocity_ratio
        (m, n_dof) ``|tau| / limit`` and ``|qd| / limit`` per sample and joint.
    """

    t_s: Vector
    torque_ratio: Rows
    velocity_ratio: Rows


@dataclass(frozen=True, slots=True)
class SampledTrajectory(Document):
    """A leg's trajectory sampled in time (``options.output.trajectories``).

    Attributes
    ----------
    t
        (m,) time, s.
    q, qd, qdd
        (m, n_dof) position (rad), velocity (rad/s), acceleration (rad/s²).
    tau
        (m, n_dof) torque, N·m, when computed.
    """

    t: Vector
    q: Rows
    qd: Rows
    qdd: Rows
    tau: Rows | None = field(default=None, metadata=OMIT_NONE)

    @classmethod
    def from_samples(cls, smp: TrajectorySamples) -> SampledTrajectory:
        """From sampled arrays."""
        return cls.from_dict(smp.as_dict())


LEG_KINDS = ("retract", "transfer", "approach")
"""``Leg.kind``: a straight move from a point back to its standoff, a transfer (between
standoffs, or between points without process moves), a straight move from a standoff to its
point."""


@dataclass(frozen=True, slots=True)
class Leg(Document):
    """One leg of the plan: a verified, re-timed motion between two nodes.

    Attributes
    ----------
    from_id, to_id
        Node ids (keys ``from`` and ``to``); a standoff is ``"<point id>@standoff"``.
    q_from, q_to
        (n_dof,) end configurations, rad.
    duration_s
        Transfer time, s.
    line_duration_s
        Time of the straight joint-space line between the same configurations, s.
    saving_pct
        Saving of the optimized transfer over the line, %.
    n_via
        Via points of its Hermite path.
    params
        The path's parameter vector (see :meth:`planner.HermitePath.to_vector`).
    evaluations
        Timing evaluations its optimization took.
    reversed_from
        ``"j->i"`` when the leg is the time reversal of the stored j -> i transfer.
    verification
        The check against the limits at a fine step (``None`` for a zero-length leg).
    usage
        Limit usage over the leg.
    trajectory
        The sampled trajectory, when the output options ask for it.
    min_clearance_m
        A task with a ``cell``: the smallest distance between the checked bodies over the leg,
        m (negative: a penetration depth; ``None`` without a cell or when no pair is checked).
    closest_pair
        Its two bodies (link names, ``"tool"``, cell object names).
    collisions
        The body pairs that break the margin on this leg (empty when it keeps it).
    kind
        ``"transfer"``, or a straight move along a point's axis: ``"retract"`` (point to
        standoff), ``"approach"`` (standoff to point); its path (``params``, ``n_via``) is the
        cubic spline through its IK waypoints (the knots), see
        :mod:`planner.timing.straight`.
    tool_speed_m_s
        A straight move timed under a tool speed limit (``options.process``), m/s.
    joined
        Part of a joined motion (retract, transfer and approach timed as one,
        ``options.process.stop_at_standoff`` false): the index in ``legs`` of the motion's first
        leg; the parts are consecutive, each with its piece of the trajectory (see
        :mod:`planner.timing.joined`); ``None``: a rest-to-rest leg.
    """

    from_id: str = field(metadata=json_key("from"))
    to_id: str = field(metadata=json_key("to"))
    q_from: Vector
    q_to: Vector
    duration_s: float
    line_duration_s: float
    saving_pct: float | None
    n_via: int
    params: Vector
    evaluations: int
    reversed_from: str | None
    verification: Verification | None
    usage: LegUsage
    trajectory: SampledTrajectory | None = field(default=None, metadata=OMIT_NONE)
    min_clearance_m: float | None = field(default=None, metadata=OMIT_NONE)
    closest_pair: tuple[str, ...] | None = field(default=None, metadata=OMIT_NONE)
    collisions: tuple[tuple[str, ...], ...] | None = field(default=None, metadata=OMIT_NONE)
    kind: str = "transfer"
    tool_speed_m_s: float | None = field(default=None, metadata=OMIT_NONE)
    joined: int | None = field(default=None, metadata=OMIT_NONE)

    def __post_init__(self) -> None:
        if self.kind not in LEG_KINDS:
            raise _bad("legs[].kind", f"must be one of {', '.join(LEG_KINDS)}", self.kind)

    @property
    def straight(self) -> bool:
        """Whether the leg is a straight move (approach or retract)."""
        return self.kind != "transfer"

    def path(self) -> HermitePath | None:
        """The leg's joint path from its Hermite parameters, in the computed direction
        (``None`` for a zero-length leg)."""
        if self.duration_s == 0.0:
            return None
        return HermitePath.from_vector(
            np.asarray(self.q_from, dtype=float),
            np.asarray(self.q_to, dtype=float),
            np.asarray(self.params, dtype=float),
            self.n_via,
            free_tangents=True,
        )


@dataclass(frozen=True, slots=True)
class LegCollision(Document):
    """A leg that breaks the margin: its index in ``legs``, its ends and the body pairs."""

    leg: int
    from_id: str = field(metadata=json_key("from"))
    to_id: str = field(metadata=json_key("to"))
    pairs: tuple[tuple[str, ...], ...]
    min_clearance_m: float | None


@dataclass(frozen=True, slots=True)
class CollisionInfo(Document):
    """The clearance checks of a task with a ``cell`` (see :mod:`planner.collision`).

    Attributes
    ----------
    margin_m
        The clearance every checked pair must keep, m.
    contact_radius_m
        The tool may touch a point's own object while the tool tip is within this distance of
        the point, m.
    unchecked_links
        Links with a visual or inertial but no collision geometry (not checked).
    tool_bodies
        The bodies the contact rule counts as the tool (the tool's shapes, the flange's links).
    points_on
        The object every point lies on, by point id (given, or the nearest).
    pairs_checked
        Body-geometry pairs checked (robot and tool against the cell, and self pairs).
    clear
        True when every leg keeps the margin.
    legs_in_collision
        The legs that do not, with the body pairs.
    min_clearance_m
        The smallest clearance over all legs, m.
    closest_pair
        Its body pair.
    verification_s
        Wall time of the clearance verification of the legs, s.
    """

    margin_m: float
    contact_radius_m: float
    unchecked_links: tuple[str, ...]
    tool_bodies: tuple[str, ...]
    points_on: dict[str, str]
    pairs_checked: int
    clear: bool
    legs_in_collision: tuple[LegCollision, ...]
    min_clearance_m: float | None
    closest_pair: tuple[str, ...] | None
    verification_s: float


@dataclass(frozen=True, slots=True)
class ProcessInfo(Document):
    """The process moves of a plan (``options.process``, :mod:`planner.process`).

    Attributes
    ----------
    standoff_m
        The standoff the straight moves start and end at, m.
    stop_at_standoff
        The option: rest at the standoffs (true) or join retract, transfer and approach.
    cycle_with_stops_s
        The cycle with a stop at every standoff (rest-to-rest straight moves and transfers), s.
    cycle_joined_s
        The cycle with the moves joined at the standoffs, s (``None`` when not computed:
        ``stop_at_standoff``, or no join was faster and verified).
    approach_total_s, retract_total_s
        The straight moves' share of the plan's cycle, s.
    n_straight
        Straight moves in ``legs``.
    """

    standoff_m: float
    stop_at_standoff: bool
    cycle_with_stops_s: float
    cycle_joined_s: float | None
    approach_total_s: float
    retract_total_s: float
    n_straight: int


@dataclass(frozen=True, slots=True)
class PairFailure(Document):
    """A transfer that could not be computed."""

    from_id: str = field(metadata=json_key("from"))
    to_id: str = field(metadata=json_key("to"))
    reason: str


@dataclass(frozen=True, slots=True)
class RoundStats(Document):
    """One sequence-and-confirm round of a lazy matrix.

    Attributes
    ----------
    round
        Its number (1, 2, ...).
    pairs_confirmed
        Pairs made exact before its sequencing (the first round: the order-free ones).
    cycle_s
        The sequencer's cost of its order on its matrix (exact where known, estimates
        elsewhere; process moves included), s: not the plan's cycle.
    cycle_change_s
        ``cycle_s`` minus the last round's, s (``None`` for the first round).
    matrix_s, sequencing_s
        Wall time of its exact pairs and of its sequencing, s.
    stopped_by
        What ended its GA (``SequenceResult.stopped_by``; omitted for the exact methods).
    """

    round: int
    pairs_confirmed: int
    cycle_s: float
    cycle_change_s: float | None
    matrix_s: float
    sequencing_s: float
    stopped_by: str | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class PolishInfo(Document):
    """The ``polish`` stage: which legs of the final order were searched further and what it
    gained.

    Attributes
    ----------
    legs
        The order's legs with an optimized transfer to continue from.
    polished
        How many of them were polished (all, unless a longer order's budget,
        ``options.transfer.polish_legs`` legs' worth scaled by ``polish_legs`` / legs, cannot
        give each of them ``max_evaluations``: then those with the largest expected gain, the
        longest moves by their velocity lower bounds).
    improved
        How many of those came out faster.
    evaluations_per_leg
        The budget of each (``options.transfer.polish_evaluations`` as resolved, or its even
        share of the scaled budget on a longer order).
    evaluations
        The evaluations the polish spent, its coarse phases included.
    gain_s
        The legs' time it saved, s.
    """

    legs: int
    polished: int
    improved: int
    evaluations_per_leg: int
    evaluations: int
    gain_s: float


@dataclass(frozen=True, slots=True)
class MatrixStats(Document):
    """How the T_ij fill went.

    Attributes
    ----------
    pairs_total
        Ordered pairs the plan needed.
    pairs_computed
        Pairs optimized by this run.
    pairs_reused
        Pairs served from known outcomes or the pair store.
    reversible
        True when j -> i was taken as the reversal of i -> j.
    failures
        The pairs that failed.
    mode
        ``"full"`` (every needed pair exact) or ``"lazy"`` (exact where the schedule needs it).
    pairs_estimated
        Pairs given a straight-line estimate (lazy; 0 for full).
    rounds
        Sequence-and-confirm rounds (1 for full).
    exact_share
        Exact computations over those of the full matrix.
    rounds_detail
        The lazy matrix's rounds (omitted for full); the last may be followed by the final
        confirmation of the order's own legs (when the rounds ran out or stopped early on
        ``options.matrix.round_tolerance_s``), counted in ``pairs_computed`` but not here.
    """

    pairs_total: int
    pairs_computed: int
    pairs_reused: int
    reversible: bool
    failures: tuple[PairFailure, ...]
    mode: str = "full"
    pairs_estimated: int = 0
    rounds: int = 1
    exact_share: float = 1.0
    rounds_detail: tuple[RoundStats, ...] | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class PointIK(Document):
    """The IK choice of one task point.

    Attributes
    ----------
    id
        Point id.
    q
        (n_dof,) the chosen configuration, rad.
    given
        True when the task gave the configuration (``q``) rather than a position.
    n_solutions
        Distinct IK solutions found.
    branch
        Branch label of the choice (solved points only).
    fallback
        True when the point lacked the wanted branch (solved points only).
    solutions
        (n_solutions, n_dof) every solution found (solved points only).
    spin_deg
        Spin of the chosen configuration about the point's axis, deg (axis points only).
    position_error_m, axis_error_deg
        Tool position error (m) and approach-axis error (deg) of the chosen configuration,
        checked by forward kinematics (axis points only).
    n_candidates
        Candidate configurations of the point: reachable branches × spin samples (axis points).
    sampled
        True on a redundant arm: the solutions are a sample of a continuum, not all of them.
    """

    id: str
    q: Vector
    given: bool
    n_solutions: int
    branch: str | None = field(default=None, metadata=OMIT_NONE)
    fallback: bool | None = field(default=None, metadata=OMIT_NONE)
    solutions: Rows | None = field(default=None, metadata=OMIT_NONE)
    spin_deg: float | None = field(default=None, metadata=OMIT_NONE)
    position_error_m: float | None = field(default=None, metadata=OMIT_NONE)
    axis_error_deg: float | None = field(default=None, metadata=OMIT_NONE)
    n_candidates: int | None = field(default=None, metadata=OMIT_NONE)
    sampled: bool | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class SequencerInfo(Document):
    """How the order was found: method, optimality, GA generations, run time (s), seed, and
    ``stopped_by``, what ended the GA of the final order (``"generations"``,
    ``"no_improvement_generations"``, or ``"max_runtime_s"`` when the explicit wall-time cap
    bound: that order may depend on the machine's load; omitted for the exact methods; a lazy
    plan's earlier rounds report theirs in ``matrix.rounds_detail``)."""

    method: str
    optimal: bool
    generations: int
    runtime_s: float
    seed: int
    stopped_by: str | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class BaselineLeg(Document):
    """A leg of the conventional baseline.

    Attributes
    ----------
    from_id, to_id
        Its nodes.
    duration_s
        The straight joint line's time, s (``None`` if failed).
    standoff_m
        A task with a cell: the standoff the joint line runs between, m (the larger of its two
        ends'; above ``options.process.standoff_m`` when the plain line collides and the
        standoffs were raised; absent without straight moves or when failed).
    process_s
        A task with a cell: the retract before the joint line and the approach after it, at
        those standoffs, rest to rest, s.
    raised
        A task with a cell: whether an end's standoff was raised to clear the joint line.
    failure
        A task with a cell: why no raised joint line keeps the margin (absent when one does or
        when the leg has ``via_points``).
    via_points
        A task with a cell: no raised joint line keeps the margin, and the leg follows the
        plan's collision-free transfer between the standoffs instead (its via points, as an OLP
        programmer teaches them), rest to rest; ``duration_s`` is that transfer's time.
    """

    from_id: str = field(metadata=json_key("from"))
    to_id: str = field(metadata=json_key("to"))
    duration_s: float | None
    standoff_m: float | None = field(default=None, metadata=OMIT_NONE)
    process_s: float | None = field(default=None, metadata=OMIT_NONE)
    raised: bool | None = field(default=None, metadata=OMIT_NONE)
    failure: str | None = field(default=None, metadata=OMIT_NONE)
    via_points: bool | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class ConventionalBaseline(Document):
    """The shortest tool path's order with straight joint-line moves.

    For a task with a ``cell`` it is **collision-free with raised standoffs**, the way
    offline-programming tools make it (:mod:`planner.baselines`): the same straight approach
    and retract at the standoffs, rest to rest, and between them a joint line; where that
    line breaks the margin both ends' standoffs are raised along their axes in steps until
    it clears (the longer straight moves count in its time). ``saving_vs_conventional_pct`` is
    against this figure.

    Attributes
    ----------
    order
        Node ids in visiting order.
    cycle_time_s
        Its cycle time, s (``None`` when a line move failed, or with a cell when a leg never
        clears: see ``failed_legs``).
    tool_path_length_m
        Length of the tool path, m.
    legs
        Its legs.
    collision_free
        A task with a cell: every leg keeps the margin (absent without a cell: not checked).
    failed_legs
        A task with a cell: the legs no raised joint line clears, with the reason.
    raised_legs
        A task with a cell: how many legs have raised standoffs.
    via_legs
        A task with a cell: how many legs no raise clears follow the plan's collision-free
        transfer instead (``via_points``).
    straight_s
        A task with a cell: the time of its straight moves (approach and retract), s.
    """

    order: tuple[str, ...]
    cycle_time_s: float | None
    tool_path_length_m: float
    legs: tuple[BaselineLeg, ...]
    collision_free: bool | None = field(default=None, metadata=OMIT_NONE)
    failed_legs: tuple[PairFailure, ...] | None = field(default=None, metadata=OMIT_NONE)
    raised_legs: int | None = field(default=None, metadata=OMIT_NONE)
    via_legs: int | None = field(default=None, metadata=OMIT_NONE)
    straight_s: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class OrderBaseline(Document):
    """An order and its cycle time, s (``None`` when it needs a failed pair)."""

    order: tuple[str, ...]
    cycle_time_s: float | None


@dataclass(frozen=True, slots=True)
class Baselines(Document):
    """What the plan is worth against the conventional ways.

    Attributes
    ----------
    conventional
        Shortest tool path, straight joint-line moves (with a cell: collision-free with
        raised standoffs, :class:`ConventionalBaseline`).
    conventional_optimized
        Shortest tool path, optimized transfers.
    minimum_time
        This plan.
    saving_vs_conventional_pct, saving_vs_conventional_optimized_pct
        Savings of the plan over the two, %.
    fixed_spin
        A plan with configurations chosen with the order (``gtsp``) only: the one-configuration-
        per-point plan (consistent branch at the reference spin), sequenced the same way.
    saving_vs_fixed_spin_pct
        Saving of the plan over ``fixed_spin``, %.
    """

    conventional: ConventionalBaseline
    conventional_optimized: OrderBaseline
    minimum_time: OrderBaseline
    saving_vs_conventional_pct: float | None
    saving_vs_conventional_optimized_pct: float | None
    fixed_spin: OrderBaseline | None = field(default=None, metadata=OMIT_NONE)
    saving_vs_fixed_spin_pct: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, slots=True)
class CycleStep:
    """One step of a cycle on its time axis (:meth:`PlanResult.timeline`): a leg, or the dwell
    (process time) at a task point.

    Attributes
    ----------
    kind
        ``"leg"`` or ``"dwell"``.
    start_s
        When the step begins, s from the start of the cycle.
    duration_s
        Its length, s (the leg's ``duration_s``, the point's dwell).
    leg
        The leg's index in ``PlanResult.legs``; for a dwell the leg it precedes (``len(legs)``
        for the dwell after the last leg).
    at
        A dwell's task point id; a leg's ``from`` id.
    """

    kind: str
    start_s: float
    duration_s: float
    leg: int
    at: str

    @property
    def end_s(self) -> float:
        """When the step ends, s (``start_s + duration_s``: the next step's ``start_s``)."""
        return self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class PlanResult(Document):
    """A planned task. :meth:`as_dict` is the result document, :meth:`from_dict` reads it.

    Attributes
    ----------
    name
        The task's name.
    robot
        The robot planned with.
    points
        The task points in input order, each with its position (m) and configuration (rad).
    start
        The start node.
    return_to_start
        Closed tour (True) or open path.
    dwell_s
        The task's process time at a point, s (a point's own ``points[k].dwell_s`` overrides
        it).
    order
        Node ids in visiting order, starting at the start (a closed tour does not repeat it);
        it honours the task's order constraints (``after``, ``groups``, ``group_order``).
    cycle_time_s
        Sum of the legs plus every point's dwell (``dwell_total_s``), s.
    verified
        True when every leg's trajectory passed the verification against the limits and, for a
        task with a ``cell``, keeps the clearance margin (``collision``).
    legs
        Every motion in time order: the transfers of the order and, with process moves, each
        point's ``approach`` before and ``retract`` after its dwell (``Leg.kind``).
    nodes
        Node ids: the points in input order, preceded by ``"start"`` when the start is a
        separate configuration. ``matrix_s`` rows and columns follow them.
    matrix_s
        (n, n) optimized transfer times T_ij, s (``None`` where not computed or failed), as the
        sequencer saw them; a lazy plan writes it only when ``options.output.dense_matrix``
        asks. A polished leg (``options.transfer.polish_evaluations``, six-axis robots) is
        faster than its cell.
    line_matrix_s
        (n, n) straight joint-line times, s (same rule).
    matrix_pairs_s
        A lazy plan's exact pairs ``[i, j, T_ij, line T_ij]`` (node indices, s; ``None`` for a
        failed pair), row = from; absent for a full matrix.
    matrix
        How the T_ij fill went.
    ik
        The IK choice of every point.
    sequencer
        How the order was found.
    baselines
        The conventional baselines and the savings.
    timings_s
        Wall time of each stage and the ``total``, s.
    options
        The options used, every default filled in.
    collision
        A task with a ``cell``: the clearance checks and the legs in collision.
    dwell_total_s
        The process time of the cycle: the sum of the points' dwells, s.
    process
        The process moves (approach and retract along the axes; absent without them).
    polish
        The polish of the final legs (absent where there is none: robots of up to three
        joints, ``polish_evaluations`` 0).
    """

    name: str
    robot: RobotInfo
    points: tuple[PointResult, ...]
    start: StartInfo
    return_to_start: bool
    dwell_s: float
    order: tuple[str, ...]
    cycle_time_s: float
    verified: bool
    legs: tuple[Leg, ...]
    nodes: tuple[str, ...]
    matrix_s: tuple[tuple[float | None, ...], ...] | None = field(metadata=OMIT_NONE)
    line_matrix_s: tuple[tuple[float | None, ...], ...] | None = field(metadata=OMIT_NONE)
    matrix_pairs_s: tuple[tuple[int, int, float | None, float | None], ...] | None = field(
        metadata=OMIT_NONE
    )
    matrix: MatrixStats
    ik: tuple[PointIK, ...]
    sequencer: SequencerInfo
    baselines: Baselines
    timings_s: dict[str, float]
    options: PlanOptions
    collision: CollisionInfo | None = field(default=None, metadata=OMIT_NONE)
    dwell_total_s: float | None = field(default=None, metadata=OMIT_NONE)
    process: ProcessInfo | None = field(default=None, metadata=OMIT_NONE)
    polish: PolishInfo | None = field(default=None, metadata=OMIT_NONE)

    def dwell_of(self, point_id: str) -> float:
        """The process time at a task point, s (``points[k].dwell_s``, else ``dwell_s``);
        0 for an id that is no task point (a separate start)."""
        for p in self.points:
            if p.id == point_id:
                return self.dwell_s if p.dwell_s is None else p.dwell_s
        return 0.0

    def timeline(self) -> tuple[CycleStep, ...]:
        """The cycle on its time axis, as the export, the view and the plot replay it: the
        legs in order, each task point's dwell (:meth:`dwell_of`, when positive) held where
        the point is first reached (before the leg leaving it; after the last leg for the
        point it ends at). The last step ends at the cycle's length (``cycle_time_s``)."""
        dwell = {p.id: self.dwell_s if p.dwell_s is None else p.dwell_s for p in self.points}
        steps: list[CycleStep] = []
        t = 0.0

        def dwell_at(pid: str, before: int) -> None:
            nonlocal t
            dwell_s = max(dwell.pop(pid, 0.0), 0.0)  # popped: only where first reached
            if dwell_s > 0.0:
                steps.append(CycleStep("dwell", t, dwell_s, before, pid))
                t += dwell_s

        for k, leg in enumerate(self.legs):
            dwell_at(leg.from_id, k)
            steps.append(CycleStep("leg", t, leg.duration_s, k, leg.from_id))
            t += leg.duration_s
        dwell_at(self.legs[-1].to_id if self.legs else self.order[0], len(self.legs))
        return tuple(steps)

    @property
    def total_dwell_s(self) -> float:
        """The cycle's process time, s: ``dwell_total_s``, or for an older document
        ``dwell_s`` at every point."""
        if self.dwell_total_s is not None:
            return self.dwell_total_s
        return sum(self.dwell_of(p.id) for p in self.points)

    def __post_init__(self) -> None:
        ids: dict[str, int] = {}
        for k, p in enumerate(self.points):
            if p.id in ids:
                raise _bad(f"points[{k}].id", f"repeats points[{ids[p.id]}].id", p.id)
            ids[p.id] = k
            if len(p.position) != 3:
                raise _bad(f"points[{k}].position", "must be [x, y, z] in m", list(p.position))
        if not self.points:
            raise _bad("points", "must list at least one point", [])
        if len(self.start.position) != 3:
            raise _bad("start.position", "must be [x, y, z] in m", list(self.start.position))
        if not self.order:
            raise _bad("order", "must list at least the start", [])
        known = set(self.nodes) | set(ids) | {self.start.id}
        for i, pid in enumerate(self.order):
            if pid not in known:
                raise _bad(f"order[{i}]", "is neither a node nor the start", pid)
        n_legs = len(self.order) - 1 + (1 if self.return_to_start and len(self.order) > 1 else 0)
        n_transfers = sum(1 for leg in self.legs if leg.kind == "transfer")
        if n_transfers != n_legs:
            raise _bad("legs", f"must have {n_legs} transfers for this order", n_transfers)

    def summary(self) -> str:
        """A few lines for a terminal: cycle times, savings, stage timings."""
        b = self.baselines
        lines = [
            f"{len(self.points)} points, {self.robot.name} ({self.sequencer.method}), "
            f"{'closed tour' if self.return_to_start else 'open path'}",
            f"  minimum-time plan           {_fmt_s(b.minimum_time.cycle_time_s)}",
            f"  conventional (tool path)    {_fmt_s(b.conventional.cycle_time_s)}"
            f"   saving {_fmt_pct(b.saving_vs_conventional_pct)}" + _olp_note(b.conventional),
            f"  tool-path order, optimized  {_fmt_s(b.conventional_optimized.cycle_time_s)}"
            f"   saving {_fmt_pct(b.saving_vs_conventional_optimized_pct)}",
            *(
                [
                    f"  fixed spin, one config/pt   {_fmt_s(b.fixed_spin.cycle_time_s)}"
                    f"   saving {_fmt_pct(b.saving_vs_fixed_spin_pct)}"
                ]
                if b.fixed_spin is not None
                else []
            ),
            (
                f"  dwell {self.dwell_s:.3f} s per point"
                if all(p.dwell_s in (None, self.dwell_s) for p in self.points)
                else f"  dwell {self.total_dwell_s:.3f} s in all"
            )
            + "; legs verified: "
            f"{'yes' if self.verified else 'NO'}",
            "  stages: "
            + ", ".join(f"{k} {v:.2f} s" for k, v in self.timings_s.items() if k != "total")
            + f" (total {self.timings_s.get('total', 0.0):.2f} s)",
        ]
        pr = self.process
        if pr is not None:
            joined = "n/a" if pr.cycle_joined_s is None else f"{pr.cycle_joined_s:.3f} s"
            lines.append(
                f"  process moves: {pr.standoff_m * 1e3:g} mm standoff, {pr.n_straight} straight "
                f"moves (approach {pr.approach_total_s:.3f} s, retract "
                f"{pr.retract_total_s:.3f} s); cycle with stops {pr.cycle_with_stops_s:.3f} s, "
                f"joined {joined}"
            )
        if self.matrix.failures:
            lines.append(f"  {len(self.matrix.failures)} pair(s) failed (see matrix.failures)")
        c = self.collision
        if c is not None:
            worst = "n/a" if c.min_clearance_m is None else f"{c.min_clearance_m * 1e3:.1f} mm"
            lines.append(
                f"  clearance (margin {c.margin_m * 1e3:g} mm): "
                f"{len(c.legs_in_collision)} of {len(self.legs)} legs in collision, "
                f"min {worst}"
                + (f" ({'/'.join(c.closest_pair)})" if c.closest_pair else "")
                + (f"; unchecked links: {', '.join(c.unchecked_links)}" if c.unchecked_links
                   else "")
            )  # fmt: skip
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _olp_note(c: ConventionalBaseline) -> str:
    """The conventional line's note for a task with a cell (collision-free, raised legs)."""
    if c.collision_free is None:
        return ""
    if not c.collision_free:
        return f"   ({len(c.failed_legs or ())} leg(s) never clear: see failed_legs)"
    via = f", {c.via_legs} via the transfer's path" if c.via_legs else ""
    return f"   (collision-free, {c.raised_legs or 0} leg(s) raised{via})"


def _bad(field_: str, what: str, value: object) -> PlannerError:
    return PlannerError(f"{field_} {what}, got {value!r}"[:300], field=field_, value=value)


def _fmt_s(x: float | None) -> str:
    return "n/a" if x is None else f"{x:8.3f} s"


def _fmt_pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x:5.1f} %"
