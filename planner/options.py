"""A task's ``options``: one parameter dataclass per section, read by :mod:`planner.params`.

``options`` is :class:`PlanOptions`, whose every field is itself a parameter dataclass::

    "options": {
      "transfer":  {...},   # TransferParams   (planner.timing.transfer), "timing" nested
      "sequencer": {...},   # SequencerOptions: GAParams (planner.sequencing) + exact_max_n
      "ik":        {...},   # IKOptions: IKParams (planner.kinematics.ik) + policy, spin_step_deg
      "output":    {...},   # OutputOptions
      "matrix":    {...},   # MatrixParams     (planner.matrix.lazy)
      "tool":      {...},   # ToolOptions
      "collision": {...},   # CollisionOptions (used by a task with a ``cell``)
      "process":   {...}    # ProcessOptions: approach / retract along the tool axis
    }

:meth:`PlanOptions.from_dict` is :func:`planner.params.params_from_dict` and nothing else: an
unknown key anywhere is the same error, with the closest allowed name and the list of allowed
names, whether it comes from the library, the CLI or the REST API (whose option models are
generated from these classes). Every class validates itself in ``__post_init__``.

The helpers at the bottom (:func:`read_number`, :func:`read_vector`, :func:`read_unit`,
:func:`read_orientation`) read the values of a task document the same way for the options and
for the points (:mod:`planner.task`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from planner.exceptions import IKError, PlannerError, SequencingError, TaskError
from planner.kinematics.ik import IKParams
from planner.matrix.lazy import MatrixParams
from planner.params import params_as_dict, params_from_dict
from planner.sequencing.exact import HELD_KARP_MAX_N
from planner.sequencing.sequencer import GAParams
from planner.timing.transfer import TransferParams

__all__ = [
    "IK_POLICIES",
    "JOIN_MIN_EVALUATIONS",
    "JOIN_PLAN_EVALUATIONS",
    "SPIN_MODES",
    "CollisionOptions",
    "IKOptions",
    "OutputOptions",
    "PlanOptions",
    "ProcessOptions",
    "SequencerOptions",
    "ToolOptions",
    "read_number",
    "read_orientation",
    "read_unit",
    "read_vector",
]

IK_POLICIES = ("auto", "gtsp", "fixed", "consistent", "nearest")
"""``options.ik.policy``: ``gtsp`` chooses every point's configuration (arm branch, spin)
together with the order; ``fixed`` one per point first (the consistent branch at the reference
spin); ``consistent`` / ``nearest`` / ``branch:<label>`` one per point by that rule; ``auto``
(default) is ``gtsp`` for a task with axis points and ``consistent`` otherwise."""

SPIN_MODES = ("free", "fixed", "range")
"""How a point's spin about its axis is chosen: sampled over the turn, given, or bounded."""

_AXIS_NAMES = {"x": 0, "y": 1, "z": 2}


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


@dataclass(frozen=True, slots=True)
class SequencerOptions(GAParams):
    """The sequencer's settings (``options.sequencer``): the genetic algorithm's
    (:class:`~planner.sequencing.sequencer.GAParams`) and when to solve exactly instead.

    Attributes
    ----------
    exact_max_n
        Largest node count solved exactly by Held-Karp instead of the GA (0 to 16).
    """

    exact_max_n: int = 12

    def __post_init__(self) -> None:
        GAParams.__post_init__(self)
        n = self.exact_max_n
        if not _is_int(n) or not 0 <= n <= HELD_KARP_MAX_N:
            raise SequencingError(
                f"exact_max_n must be an integer in [0, {HELD_KARP_MAX_N}], got {n!r}",
                field="exact_max_n",
                value=n,
            )


@dataclass(frozen=True, slots=True)
class IKOptions(IKParams):
    """IK of the task's points (``options.ik``): the solver's settings
    (:class:`~planner.kinematics.ik.IKParams`), how each point's configuration is chosen and how
    finely a free spin is sampled.

    Attributes
    ----------
    policy
        How each point's configuration is chosen (:data:`IK_POLICIES`): ``"auto"`` (default:
        ``"gtsp"`` with axis points, else ``"consistent"``), ``"gtsp"`` (with the order),
        ``"fixed"``, ``"consistent"`` (one branch, nearest the start), ``"nearest"``, or
        ``"branch:<label>"``.
    spin_step_deg
        Sampling step of a free (or bounded) spin about a point's axis, deg (1 to 360).
    """

    policy: str = "auto"
    spin_step_deg: float = 30.0

    def __post_init__(self) -> None:
        IKParams.__post_init__(self)
        p = self.policy
        if not isinstance(p, str) or not (p in IK_POLICIES or p.startswith("branch:")):
            raise IKError(
                f"policy must be one of {', '.join(repr(q) for q in IK_POLICIES)} or "
                f"'branch:<label>', got {p!r}",
                field="policy",
                value=p,
            )
        step = read_number(self.spin_step_deg, "spin_step_deg", error=IKError)
        if not 1.0 <= step <= 360.0:
            raise IKError(
                f"spin_step_deg must be in [1, 360] deg, got {step!r}",
                field="spin_step_deg",
                value=step,
            )
        object.__setattr__(self, "spin_step_deg", step)


@dataclass(frozen=True, slots=True)
class OutputOptions:
    """What the result document includes besides the plan (``options.output``).

    Attributes
    ----------
    trajectories
        Include every leg's sampled trajectory in the result.
    trajectory_dt_s
        Sampling step of those trajectories, s (1e-4 to 1).
    usage_samples
        Samples per leg of the torque/velocity usage profile in the result (2 to 2000).
    dense_matrix
        Write ``matrix_s`` and ``line_matrix_s`` as dense (n, n) arrays even for a lazy matrix
        (default: a lazy plan lists its exact pairs only).
    """

    trajectories: bool = False
    trajectory_dt_s: float = 0.004
    usage_samples: int = 60
    dense_matrix: bool = False

    def __post_init__(self) -> None:
        for name in ("trajectories", "dense_matrix"):
            if not isinstance(getattr(self, name), bool):
                value = getattr(self, name)
                raise TaskError(
                    f"{name} must be true or false, got {value!r}", field=name, value=value
                )
        dt = read_number(self.trajectory_dt_s, "trajectory_dt_s")
        if not 1e-4 <= dt <= 1.0:
            raise TaskError(
                f"trajectory_dt_s must be in [0.0001, 1] s, got {dt!r}",
                field="trajectory_dt_s",
                value=dt,
            )
        object.__setattr__(self, "trajectory_dt_s", dt)
        n = self.usage_samples
        if not _is_int(n) or not 2 <= n <= 2000:
            raise TaskError(
                f"usage_samples must be an integer in [2, 2000], got {n!r}",
                field="usage_samples",
                value=n,
            )


@dataclass(frozen=True, slots=True)
class ToolOptions:
    """The tool's approach axis and the task-wide orientation defaults (``options.tool``).

    Attributes
    ----------
    approach_axis
        (3,) unit vector in the tool frame that must point along each point's ``axis``
        (given as ``"x"``, ``"y"``, ``"z"``, ``"-z"``... or a vector; default the z-axis).
    orientation
        ``"axis"`` (default): on a robot with more than 3 active joints every position point
        needs an ``axis``; ``"free"``: position-only points are planned on purpose with the
        orientation left free.
    spin, spin_deg, spin_range_deg, axis_tolerance_deg
        Defaults of the points' fields of these names (``spin`` is inferred from ``spin_deg`` or
        ``spin_range_deg`` when not given, else ``"free"``).
    """

    approach_axis: tuple[float, float, float] = field(
        default=(0.0, 0.0, 1.0),
        metadata={"accepts": str | tuple[float, float, float]},
    )
    orientation: Literal["axis", "free"] = "axis"
    spin: Literal["free", "fixed", "range"] | None = None
    spin_deg: float | None = None
    spin_range_deg: tuple[float, float] | None = None
    axis_tolerance_deg: float = 0.0

    def __post_init__(self) -> None:
        raw: Any = self.approach_axis
        if isinstance(raw, str):
            name = raw.strip().lower()
            sign = -1.0 if name.startswith("-") else 1.0
            key = name.lstrip("+-")
            if key not in _AXIS_NAMES:
                raise TaskError(
                    "approach_axis must be 'x', 'y', 'z' (optionally signed, '-z') or a vector "
                    f"in the tool frame, got {raw!r}",
                    field="approach_axis",
                    value=raw,
                )
            vec = [0.0, 0.0, 0.0]
            vec[_AXIS_NAMES[key]] = sign
            axis = (vec[0], vec[1], vec[2])
        else:
            axis = read_unit(raw, "approach_axis", None)
        if self.orientation not in ("axis", "free"):
            raise TaskError(
                f"orientation must be 'axis' or 'free', got {self.orientation!r}",
                field="orientation",
                value=repr(self.orientation),
            )
        given = {f.name: getattr(self, f.name) for f in fields(self)}
        spin, spin_deg, spin_range, tol = read_orientation(given, "", None)
        object.__setattr__(self, "approach_axis", axis)
        object.__setattr__(self, "spin", spin or "free")
        object.__setattr__(self, "spin_deg", spin_deg)
        object.__setattr__(self, "spin_range_deg", spin_range)
        object.__setattr__(self, "axis_tolerance_deg", tol or 0.0)

    def as_dict(self) -> dict[str, Any]:
        """The ``options.tool`` object."""
        out: dict[str, Any] = _json_ready(params_as_dict(self))
        return out


@dataclass(frozen=True, slots=True)
class CollisionOptions:
    """Clearance checks of a task with a ``cell`` (``options.collision``; a task without one
    checks nothing).

    Attributes
    ----------
    margin_m
        The clearance every checked body pair must keep, m (0 to 0.5).
    allow_unchecked
        Plan a cell task whose robot has no collision geometry at all (only the tool, if it has
        one, is checked); default false: such a task is refused.
    self_collision
        Check the robot's links against each other (adjacent links, rigidly attached ones and
        pairs touching in the reference configuration excluded).
    contact_radius_m
        The tool may touch the point's own ``on`` object while the tool tip is within this
        distance of the point, m (0 to 0.5; default ``None``: twice ``margin_m``). Every other
        pair, and the tool against every other object, keeps the margin.
    """

    margin_m: float = 0.005
    allow_unchecked: bool = False
    self_collision: bool = True
    contact_radius_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("allow_unchecked", "self_collision"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise TaskError(
                    f"{name} must be true or false, got {value!r}", field=name, value=repr(value)
                )
        m = read_number(self.margin_m, "margin_m")
        if not 0.0 <= m <= 0.5:
            raise TaskError(f"margin_m must be in [0, 0.5] m, got {m!r}", field="margin_m", value=m)
        object.__setattr__(self, "margin_m", m)
        if self.contact_radius_m is not None:
            r = read_number(self.contact_radius_m, "contact_radius_m")
            if not 0.0 <= r <= 0.5:
                raise TaskError(
                    f"contact_radius_m must be in [0, 0.5] m, got {r!r}",
                    field="contact_radius_m",
                    value=r,
                )
            object.__setattr__(self, "contact_radius_m", r)

    @property
    def contact_radius(self) -> float:
        """``contact_radius_m``, or twice the margin when not set, m."""
        return 2.0 * self.margin_m if self.contact_radius_m is None else self.contact_radius_m


DEFAULT_CELL_STANDOFF_M = 0.02
"""``options.process.standoff_m`` of a task with a ``cell`` when not given, m."""


JOIN_PLAN_EVALUATIONS = 9000
"""Most path evaluations of the joined motions' searches in one plan (``options.process.
join_evaluations`` per motion up to this total)."""

JOIN_MIN_EVALUATIONS = 40
"""Fewest evaluations a joined motion's search gets when the plan's budget is shared out."""


@dataclass(frozen=True, slots=True)
class ProcessOptions:
    """The process moves of axis points (``options.process``): a visit is the approach along the
    point's axis from its standoff to the point (a straight tool line), the dwell, and the
    retract back to the standoff; the transfers run between standoffs
    (:mod:`planner.process`).

    Attributes
    ----------
    standoff_m
        Distance from the point back along its axis where the straight moves begin and end, m
        (0 to 0.5; default ``None``: 0.02 m for a task with a ``cell``, 0 without one). 0 keeps
        the plan without process moves (transfers from point to point).
    stop_at_standoff
        Stop at the standoffs (rest-to-rest retract, transfer and approach, as offline
        programming tools do); default false: the three are joined into one motion where that
        is faster and verified.
    approach_speed_m_s, retract_speed_m_s
        Largest tool speed along the straight moves, m/s (> 0; default ``None``: as fast as the
        torque and velocity limits allow).
    join_evaluations
        Path evaluations of the search that reshapes each joined motion's transfer for the
        joined time (its via-point offsets, Nelder-Mead from the rest-to-rest solution), per
        motion; within a budget of :data:`JOIN_PLAN_EVALUATIONS` per plan (at least
        :data:`JOIN_MIN_EVALUATIONS` per motion). 0: the transfer's ends are only turned onto
        the axes. Measured on ``ur5-cell``: 300 evaluations make joining save 6.3 % of the
        cycle with stops instead of 3.1 %.
    """

    standoff_m: float | None = None
    stop_at_standoff: bool = False
    approach_speed_m_s: float | None = None
    retract_speed_m_s: float | None = None
    join_evaluations: int = 300

    def __post_init__(self) -> None:
        n = self.join_evaluations
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 100_000:
            raise TaskError(
                f"join_evaluations must be an integer in [0, 100000], got {n!r}",
                field="join_evaluations",
                value=repr(n),
            )
        if not isinstance(self.stop_at_standoff, bool):
            raise TaskError(
                f"stop_at_standoff must be true or false, got {self.stop_at_standoff!r}",
                field="stop_at_standoff",
                value=repr(self.stop_at_standoff),
            )
        if self.standoff_m is not None:
            d = read_number(self.standoff_m, "standoff_m")
            if not 0.0 <= d <= 0.5:
                raise TaskError(
                    f"standoff_m must be in [0, 0.5] m, got {d!r}", field="standoff_m", value=d
                )
            object.__setattr__(self, "standoff_m", d)
        for name in ("approach_speed_m_s", "retract_speed_m_s"):
            value = getattr(self, name)
            if value is None:
                continue
            v = read_number(value, name)
            if not 0.0 < v <= 100.0:
                raise TaskError(
                    f"{name} must be in (0, 100] m/s (or null: as fast as the limits allow), "
                    f"got {v!r}",
                    field=name,
                    value=v,
                )
            object.__setattr__(self, name, v)

    def join_budget(self, motions: int) -> int:
        """Evaluations of each joined motion's search in a plan of ``motions`` motions."""
        if self.join_evaluations == 0 or motions <= 0:
            return 0
        share = max(JOIN_MIN_EVALUATIONS, JOIN_PLAN_EVALUATIONS // motions)
        return min(self.join_evaluations, share)

    def standoff(self, has_cell: bool) -> float:
        """``standoff_m``, or its default for a task with (``has_cell``) or without a cell, m."""
        if self.standoff_m is not None:
            return self.standoff_m
        return DEFAULT_CELL_STANDOFF_M if has_cell else 0.0


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Planner options, in sections; every field is optional (the defaults are shown).

    Attributes
    ----------
    transfer
        Settings of every transfer (:class:`~planner.timing.transfer.TransferParams`).
    sequencer
        The sequencer (:class:`SequencerOptions`).
    ik
        IK of the points (:class:`IKOptions`).
    output
        What the result includes besides the plan (:class:`OutputOptions`).
    matrix
        How T_ij is computed: every pair, or only where the schedule needs it
        (:class:`~planner.matrix.lazy.MatrixParams`).
    tool
        The approach axis and the orientation defaults (:class:`ToolOptions`).
    collision
        The clearance checks of a task with a ``cell`` (:class:`CollisionOptions`).
    process
        Approach and retract along the tool axis (:class:`ProcessOptions`).
    """

    transfer: TransferParams = field(default_factory=TransferParams)
    sequencer: SequencerOptions = field(default_factory=SequencerOptions)
    ik: IKOptions = field(default_factory=IKOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    matrix: MatrixParams = field(default_factory=MatrixParams)
    tool: ToolOptions = field(default_factory=ToolOptions)
    collision: CollisionOptions = field(default_factory=CollisionOptions)
    process: ProcessOptions = field(default_factory=ProcessOptions)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> PlanOptions:
        """Parse ``options`` (``None`` for all defaults) with
        :func:`planner.params.params_from_dict`.

        Raises
        ------
        TaskError
            A key is unknown (naming it with its path, the closest allowed name and the allowed
            names) or a value is invalid (naming its path, e.g.
            ``options.transfer.timing.n_intervals``, and the value).
        """
        doc = {} if data is None else data
        return params_from_dict(cls, doc, error=TaskError, prefix="options")

    def as_dict(self) -> dict[str, Any]:
        """The ``options`` object, every default filled in (JSON-ready)."""
        out: dict[str, Any] = _json_ready(params_as_dict(self))
        return out

    # The settings the pipeline reads most, by their short names.

    @property
    def exact_max_n(self) -> int:
        """``sequencer.exact_max_n``."""
        return self.sequencer.exact_max_n

    @property
    def ik_policy(self) -> str:
        """``ik.policy``."""
        return self.ik.policy

    @property
    def spin_step_deg(self) -> float:
        """``ik.spin_step_deg``, deg."""
        return self.ik.spin_step_deg

    @property
    def trajectories(self) -> bool:
        """``output.trajectories``."""
        return self.output.trajectories

    @property
    def trajectory_dt_s(self) -> float:
        """``output.trajectory_dt_s``, s."""
        return self.output.trajectory_dt_s

    @property
    def usage_samples(self) -> int:
        """``output.usage_samples``."""
        return self.output.usage_samples

    @property
    def dense_matrix(self) -> bool:
        """``output.dense_matrix``."""
        return self.output.dense_matrix


def _json_ready(x: Any) -> Any:
    """Tuples as lists, recursively (the document form)."""
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_ready(v) for v in x]
    return x


# --------------------------------------------------------------------------------------------
# Reading the values of a task document


def _at(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def read_number(x: Any, where: str, *, error: type[PlannerError] = TaskError) -> float:
    """``x`` as a float; a bool, a non-number or a non-finite value raises ``error`` naming
    ``where``."""
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise error(f"{where} must be a finite number, got {x!r}", field=where, value=repr(x))
    return float(x)


def read_vector(
    x: Any, where: str, index: int | None, length: int | None = None
) -> tuple[float, ...]:
    """``x`` as a tuple of finite floats (of ``length`` values if given); else :class:`TaskError`
    naming ``where`` (and the offending entry ``where[k]``) and the point ``index``."""
    if not isinstance(x, list | tuple) or not x or len(x) > 64:
        raise TaskError(
            f"{where} must be a list of numbers, got {x!r}"[:200],
            field=where,
            index=index,
            value=repr(x)[:80],
        )
    if length is not None and len(x) != length:
        raise TaskError(
            f"{where} must have {length} values, got {len(x)}",
            field=where,
            index=index,
            value=len(x),
        )
    out = []
    for k, v in enumerate(x):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise TaskError(
                f"{where}[{k}] must be a finite number, got {v!r}",
                field=f"{where}[{k}]",
                index=index,
                value=repr(v),
            )
        out.append(float(v))
    return tuple(out)


def read_unit(x: Any, where: str, index: int | None) -> tuple[float, float, float]:
    """A 3-vector normalized; zero or non-finite raises :class:`TaskError` naming ``where``."""
    v = read_vector(x, where, index, length=3)
    norm = math.sqrt(sum(c * c for c in v))
    if abs(norm - 1.0) <= 1e-15:  # already unit: kept as given (documents round-trip exactly)
        return (v[0], v[1], v[2])
    if not math.isfinite(norm) or norm < 1e-9:
        raise TaskError(
            f"{where} must be a non-zero direction, got {list(v)}",
            field=where,
            index=index,
            value=list(v),
        )
    return (v[0] / norm, v[1] / norm, v[2] / norm)


def read_orientation(
    p: Mapping[str, Any], where: str, index: int | None
) -> tuple[str | None, float | None, tuple[float, float] | None, float | None]:
    """The spin mode, spin, spin range and axis tolerance of a point or of ``options.tool``
    (``None`` where not given); the mode is inferred from ``spin_deg`` / ``spin_range_deg``.
    ``where`` is the path of ``p`` (``""`` for names relative to it)."""
    spin = p.get("spin")
    if spin is not None and spin not in SPIN_MODES:
        raise TaskError(
            f"{_at(where, 'spin')} must be one of {', '.join(map(repr, SPIN_MODES))}, got {spin!r}",
            field=_at(where, "spin"),
            index=index,
            value=repr(spin),
        )
    spin_deg = None
    if p.get("spin_deg") is not None:
        spin_deg = read_number(p["spin_deg"], _at(where, "spin_deg"))
    spin_range = None
    if p.get("spin_range_deg") is not None:
        lo, hi = read_vector(p["spin_range_deg"], _at(where, "spin_range_deg"), index, length=2)
        if not lo <= hi or hi - lo > 360.0:
            raise TaskError(
                f"{_at(where, 'spin_range_deg')} must be [lo, hi] with lo <= hi <= lo + 360, "
                f"got {[lo, hi]}",
                field=_at(where, "spin_range_deg"),
                index=index,
                value=[lo, hi],
            )
        spin_range = (lo, hi)
    if spin_deg is not None and spin_range is not None:
        raise TaskError(
            f"{_at(where, 'spin_deg')} and spin_range_deg are both given; give one",
            field=_at(where, "spin_deg"),
            index=index,
            value=spin_deg,
        )
    if spin is None:
        spin = "fixed" if spin_deg is not None else "range" if spin_range is not None else None
    need = {"fixed": (spin_deg, "spin_deg"), "range": (spin_range, "spin_range_deg")}
    if spin in need and need[spin][0] is None:
        raise TaskError(
            f"{_at(where, 'spin')} {spin!r} needs {_at(where, need[spin][1])}",
            field=_at(where, need[spin][1]),
            index=index,
            value=None,
        )
    if spin == "free" and (spin_deg is not None or spin_range is not None):
        raise TaskError(
            f"{_at(where, 'spin')} 'free' takes no spin_deg or spin_range_deg",
            field=_at(where, "spin"),
            index=index,
            value=spin,
        )
    tol = None
    if p.get("axis_tolerance_deg") is not None:
        tol = read_number(p["axis_tolerance_deg"], _at(where, "axis_tolerance_deg"))
        if not 0.0 <= tol <= 90.0:
            raise TaskError(
                f"{_at(where, 'axis_tolerance_deg')} must be in [0, 90] deg, got {tol!r}",
                field=_at(where, "axis_tolerance_deg"),
                index=index,
                value=tol,
            )
    return spin, spin_deg, spin_range, tol
