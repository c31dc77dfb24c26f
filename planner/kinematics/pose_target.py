"""Pose targets, the pose IK's parameters and its results.

A pose target (:class:`PoseTarget`) is a position ``p`` (m, base frame) that the origin of the
robot's tool frame must reach and a unit axis ``n`` (base frame) that the tool's *approach axis*
must equal; the rotation of the tool about ``n`` — its *spin*, deg — is free (sampled every
:attr:`PoseIKParams.spin_step_deg`), fixed (``spin_deg``) or bounded (``spin_range_deg``), and an
``axis_tolerance_deg`` turns the axis into a cone. The spin's conventions (its reference direction,
the target rotation at a spin) are :mod:`planner.kinematics.spin`'s; the solver is
:mod:`planner.kinematics.pose_ik`.

Spin samples (:meth:`PoseTarget.spin_samples_deg`): free spin ``0, s, 2s, …`` below 360° for a
step ``s`` dividing 360 (otherwise the smallest count of equal steps no larger than ``s``); fixed
spin the one value; a range ``[lo, hi]`` the fewest equally spaced values from ``lo`` to ``hi``
(both included) no further apart than ``s``.

:class:`PoseIKResult` holds every solution of one target as (k, ·) arrays (joint values, branch
labels, spin samples, errors; rad, m, deg); :class:`PosesIK` one result per target of a task.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal, overload

import numpy as np

from planner.exceptions import IKError
from planner.params import params_as_dict, params_from_dict
from planner.types import FloatArray, IntArray

__all__ = [
    "PoseIKParams",
    "PoseIKResult",
    "PoseSolution",
    "PoseTarget",
    "PosesIK",
    "SpinMode",
    "unit_vector",
]

SpinMode = Literal["free", "fixed", "range"]
"""How a target's spin is given: sampled, fixed or bounded."""


def unit_vector(name: str, value: Any, *, field_name: str) -> FloatArray:
    """A caller's 3-vector, checked and normalized.

    Parameters
    ----------
    name
        What the vector is, for the message (``"axis"``).
    value
        The vector: 3 finite numbers, not all zero.
    field_name
        The ``field`` of the error.

    Returns
    -------
    FloatArray
        (3,) the unit vector.

    Raises
    ------
    IKError
        Not 3 finite numbers, or zero (``field`` ``field_name``).
    """
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise IKError(
            f"{name} must be 3 finite numbers, got {value!r}", field=field_name, value=value
        ) from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise IKError(
            f"{name} must be 3 finite numbers, got {np.ravel(v).tolist()!r}",
            field=field_name,
            value=np.ravel(v).tolist(),
        )
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:
        raise IKError(f"{name} must not be zero, got {v.tolist()!r}", field=field_name, value=v)
    return np.asarray(v / norm, dtype=float)


def _real(name: str, value: Any, *, field_name: str) -> float:
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if not ok or not math.isfinite(float(value)):
        raise IKError(
            f"{name} must be a finite number, got {value!r}", field=field_name, value=value
        )
    return float(value)


@dataclass(frozen=True, eq=False)
class PoseTarget:
    """A task point with an approach axis.

    Attributes
    ----------
    position
        (3,) target of the tool frame's origin, m (base frame).
    axis
        (3,) direction the tool's approach axis must take (base frame); normalized on creation.
    spin
        ``"free"`` (sampled every ``spin_step_deg``), ``"fixed"`` (``spin_deg``) or ``"range"``
        (``spin_range_deg``); default inferred: fixed if ``spin_deg`` is given, range if
        ``spin_range_deg`` is, else free.
    spin_deg
        The fixed spin, deg (see :mod:`planner.kinematics.spin` for its reference direction).
    spin_range_deg
        ``(lo, hi)`` bounds of the spin, deg, ``lo <= hi <= lo + 360``.
    axis_tolerance_deg
        Half-angle of the cone the tool axis may lie in around ``axis``, deg, in ``[0, 90)``.
    spin_reference
        (3,) base-frame direction of spin 0 (projected onto the plane normal to ``axis``), or
        None for the default rule (base x or y, whichever is more perpendicular to ``axis``).

    Raises
    ------
    IKError
        A malformed, zero or non-finite vector, an unknown spin mode, a missing or contradictory
        spin value, a bad range or tolerance (``field`` names it).
    """

    position: FloatArray
    axis: FloatArray
    spin: SpinMode | None = None
    spin_deg: float | None = None
    spin_range_deg: tuple[float, float] | None = None
    axis_tolerance_deg: float = 0.0
    spin_reference: FloatArray | None = None

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=float) if _is_numeric(self.position) else None
        if pos is None or pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise IKError(
                f"position must be 3 finite numbers (m), got {self.position!r}",
                field="position",
                value=self.position,
            )
        pos = pos.copy()
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)
        axis = unit_vector("axis", self.axis, field_name="axis")
        axis.setflags(write=False)
        object.__setattr__(self, "axis", axis)
        mode = self.spin
        if mode is None:
            mode = (
                "fixed"
                if self.spin_deg is not None
                else "range"
                if self.spin_range_deg is not None
                else "free"
            )
        if mode not in ("free", "fixed", "range"):
            raise IKError(
                f"spin must be 'free', 'fixed' or 'range', got {mode!r}", field="spin", value=mode
            )
        object.__setattr__(self, "spin", mode)
        if mode == "fixed":
            if self.spin_deg is None:
                raise IKError("spin 'fixed' needs spin_deg", field="spin_deg")
            object.__setattr__(
                self, "spin_deg", _real("spin_deg", self.spin_deg, field_name="spin_deg")
            )
        elif self.spin_deg is not None:
            raise IKError(
                f"spin_deg is only meaningful with spin 'fixed', not {mode!r}",
                field="spin_deg",
                value=self.spin_deg,
            )
        if mode == "range":
            rng = self.spin_range_deg
            if rng is None or not isinstance(rng, Sequence | np.ndarray) or len(rng) != 2:
                raise IKError(
                    f"spin 'range' needs spin_range_deg = [lo, hi], got {rng!r}",
                    field="spin_range_deg",
                    value=rng,
                )
            lo = _real("spin_range_deg[0]", rng[0], field_name="spin_range_deg")
            hi = _real("spin_range_deg[1]", rng[1], field_name="spin_range_deg")
            if not lo <= hi <= lo + 360.0:
                raise IKError(
                    f"spin_range_deg must satisfy lo <= hi <= lo + 360, got {[lo, hi]!r}",
                    field="spin_range_deg",
                    value=[lo, hi],
                )
            object.__setattr__(self, "spin_range_deg", (lo, hi))
        elif self.spin_range_deg is not None:
            raise IKError(
                f"spin_range_deg is only meaningful with spin 'range', not {mode!r}",
                field="spin_range_deg",
                value=self.spin_range_deg,
            )
        tol = _real("axis_tolerance_deg", self.axis_tolerance_deg, field_name="axis_tolerance_deg")
        if not 0.0 <= tol < 90.0:
            raise IKError(
                f"axis_tolerance_deg must lie in [0, 90), got {tol!r}",
                field="axis_tolerance_deg",
                value=tol,
            )
        object.__setattr__(self, "axis_tolerance_deg", tol)
        if self.spin_reference is not None:
            ref = unit_vector("spin_reference", self.spin_reference, field_name="spin_reference")
            perp = ref - float(ref @ axis) * axis
            if float(np.linalg.norm(perp)) < 1e-6:
                raise IKError("spin_reference must not be parallel to axis", field="spin_reference")
            ref.setflags(write=False)
            object.__setattr__(self, "spin_reference", ref)

    def spin_samples_deg(self, step_deg: float = 30.0) -> FloatArray:
        """(s,) the spin angles sampled for this target, deg (see the module docstring)."""
        step = float(step_deg)
        if not (math.isfinite(step) and step > 0.0):
            raise IKError(
                f"spin_step_deg must be a finite number > 0, got {step_deg!r}",
                field="spin_step_deg",
                value=step_deg,
            )
        if self.spin == "fixed":
            assert self.spin_deg is not None
            return np.array([self.spin_deg])
        if self.spin == "range":
            assert self.spin_range_deg is not None
            lo, hi = self.spin_range_deg
            n = math.ceil((hi - lo) / step - 1e-9) + 1
            return np.array([lo]) if hi <= lo else np.linspace(lo, hi, max(n, 2))
        n = max(1, math.ceil(360.0 / step - 1e-9))
        return np.asarray(np.arange(n) * (360.0 / n), dtype=float)

    @property
    def spin_is_circular(self) -> bool:
        """True when the samples wrap around (free spin): the last one neighbours the first."""
        return self.spin == "free"


def _is_numeric(x: Any) -> bool:
    try:
        np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True, slots=True)
class PoseIKParams:
    """Parameters of the full-pose IK solver.

    Attributes
    ----------
    tol_m
        Largest tool position error of a solution, m.
    axis_tol_deg
        Largest rotation error of a solution from the target rotation at its spin sample, deg
        (bounds the axis error and the spin error alike; outside the cone with a tolerance).
    converge_tol
        A run stops once its residual norm (m and rad together) is below this.
    spin_step_deg
        Sampling step of a free or bounded spin, deg.
    n_seeds
        Uniform random seeds at the first spin sample of every point (and for projected runs).
    n_follow_seeds
        Uniform random seeds at every other spin sample (continuation supplies the rest).
    max_iterations
        Most Levenberg-Marquardt iterations per run from a random seed (including rejected
        steps).
    max_follow_iterations
        Most iterations per run from a neighbouring spin sample's solution or a reflection (such
        a run converges in a few iterations or not at all).
    damping
        Constant term of the damping ``λ = μ‖e‖² + damping``.
    distinct_tol_rad
        Solutions closer than this in every joint are the same, rad (m for prismatic joints);
        revolute joints are compared modulo 2π.
    max_rounds
        Most continuation rounds.
    max_redundant_solutions
        Most solutions kept per spin sample on a redundant arm.
    include_copies
        Return every in-limit ±2π copy of each solution (default); otherwise only the copy
        nearest the middle of the joint ranges.
    seed
        Seed of the ``numpy.random.Generator`` that draws the seeds.
    """

    tol_m: float = 1e-6
    axis_tol_deg: float = 0.01
    converge_tol: float = 1e-10
    spin_step_deg: float = 30.0
    n_seeds: int = 48
    n_follow_seeds: int = 4
    max_iterations: int = 50
    max_follow_iterations: int = 20
    damping: float = 1e-12
    distinct_tol_rad: float = 1e-3
    max_rounds: int = 40
    max_redundant_solutions: int = 16
    include_copies: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("tol_m", "axis_tol_deg", "converge_tol", "spin_step_deg", "distinct_tol_rad"):
            v = getattr(self, name)
            ok = isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)
            if not ok or not math.isfinite(float(v)) or float(v) <= 0.0:
                raise IKError(
                    f"PoseIKParams.{name} must be a finite number > 0, got {v!r}",
                    field=name,
                    value=v,
                )
        d = self.damping
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0.0 <= d < math.inf:
            raise IKError(
                f"PoseIKParams.damping must be a finite number >= 0, got {d!r}",
                field="damping",
                value=d,
            )
        for name, low in (
            ("n_seeds", 1),
            ("n_follow_seeds", 0),
            ("max_iterations", 1),
            ("max_follow_iterations", 1),
            ("max_rounds", 1),
            ("max_redundant_solutions", 1),
            ("seed", 0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise IKError(
                    f"PoseIKParams.{name} must be an integer >= {low}, got {value!r}",
                    field=name,
                    value=value,
                )
        if not isinstance(self.include_copies, bool):
            raise IKError(
                f"PoseIKParams.include_copies must be true or false, got {self.include_copies!r}",
                field="include_copies",
                value=self.include_copies,
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PoseIKParams:
        """Build from a mapping of field names (see :func:`planner.params.params_from_dict`)."""
        return params_from_dict(cls, data, error=IKError)

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)


# --------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True, slots=True, eq=False)
class PoseSolution:
    """One joint configuration that meets a pose target at one spin sample.

    Attributes
    ----------
    q
        (n_dof,) joint coordinates, rad or m, within the limits.
    branch
        Branch label (:mod:`planner.kinematics.branches`).
    spin_deg
        The spin sample it meets, deg.
    position_error_m
        Distance of the tool origin from the target position, m (pinocchio FK).
    axis_error_deg
        Angle between the tool's approach axis and the target axis, deg (pinocchio FK).
    family
        Index of the configuration modulo whole turns within the result: ±2π copies of one
        configuration share it.
    """

    q: FloatArray
    branch: str
    spin_deg: float
    position_error_m: float
    axis_error_deg: float
    family: int


@dataclass(frozen=True, eq=False)
class PoseIKResult:
    """Every solution found for one pose target, over all its spin samples.

    Attributes
    ----------
    target
        The target.
    spin_samples_deg
        (s,) the spin samples, deg.
    q
        (k, n_dof) every solution (±2π copies included unless ``include_copies`` is off), sorted
        by spin sample, branch (in
        :data:`~planner.kinematics.branches.POSE_BRANCH_LABELS` order), then joint values.
    branch
        (k,) their branch labels.
    spin_deg
        (k,) their spin samples, deg.
    position_error_m, axis_error_deg
        (k,) their errors checked by pinocchio's forward kinematics, m and deg.
    family
        (k,) index of each solution's configuration modulo whole turns (copies share it).
    best_position_error_m, best_axis_error_deg
        With solutions, the smallest errors among them; without, how close the solver came: the
        smallest position error reached within the limits and, if that meets ``tol_m``, the
        smallest axis error with the position met (else the axis error at the best position).
    sampled
        True on a redundant arm: the solutions are a sample of a continuum, not all of them.
    """

    target: PoseTarget
    spin_samples_deg: FloatArray
    q: FloatArray
    branch: tuple[str, ...]
    spin_deg: FloatArray
    position_error_m: FloatArray
    axis_error_deg: FloatArray
    family: IntArray
    best_position_error_m: float
    best_axis_error_deg: float
    sampled: bool

    @cached_property
    def solutions(self) -> tuple[PoseSolution, ...]:
        """The solutions as records (built on first access)."""
        return tuple(
            PoseSolution(
                q=self.q[k],
                branch=self.branch[k],
                spin_deg=float(self.spin_deg[k]),
                position_error_m=float(self.position_error_m[k]),
                axis_error_deg=float(self.axis_error_deg[k]),
                family=int(self.family[k]),
            )
            for k in range(len(self.branch))
        )

    @property
    def reachable(self) -> bool:
        """True when at least one spin sample has a solution."""
        return bool(len(self.branch))

    @property
    def n_candidates(self) -> int:
        """Reachable (spin sample, branch) pairs: the branches × spin samples with a solution."""
        return len(set(zip(self.spin_deg.tolist(), self.branch, strict=True)))

    @property
    def n_configurations(self) -> int:
        """Distinct configurations modulo whole turns (over all spin samples)."""
        return len(set(self.family.tolist()))

    @property
    def branches(self) -> tuple[str, ...]:
        """The distinct branch labels among the solutions, in sorted order."""
        return tuple(dict.fromkeys(self.branch))

    def at_spin(self, spin_deg: float) -> IntArray:
        """Indices of the solutions at the spin sample nearest ``spin_deg``."""
        if not len(self.spin_samples_deg):
            return np.empty(0, dtype=np.int64)
        s = self.spin_samples_deg[int(np.argmin(np.abs(self.spin_samples_deg - spin_deg)))]
        return np.asarray(np.flatnonzero(self.spin_deg == s), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class PosesIK(Sequence[PoseIKResult]):
    """Full-pose IK of a whole task: one :class:`PoseIKResult` per point, in input order.

    Attributes
    ----------
    ids
        The point ids.
    results
        The results.
    """

    ids: tuple[Any, ...]
    results: tuple[PoseIKResult, ...]

    @property
    def n_candidates(self) -> IntArray:
        """(m,) reachable (spin sample, branch) pairs per point."""
        return np.array([r.n_candidates for r in self.results], dtype=np.int64)

    def __len__(self) -> int:
        return len(self.results)

    @overload
    def __getitem__(self, index: int) -> PoseIKResult: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[PoseIKResult]: ...

    def __getitem__(self, index: int | slice) -> PoseIKResult | Sequence[PoseIKResult]:
        return self.results[index]

    def __iter__(self) -> Iterator[PoseIKResult]:
        return iter(self.results)
