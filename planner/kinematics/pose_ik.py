"""Full-pose inverse kinematics: tool position and approach axis, the spin about the axis sampled.

A pose target (:class:`PoseTarget`) is a position ``p`` (m, base frame) that the origin of the
robot's tool frame must reach and a unit axis ``n`` (base frame) that the tool's *approach axis*
``a`` (a unit vector of the tool frame: its z-axis by default, or x, y or any vector) must equal.
The rotation of the tool about ``n`` — its *spin* — is free (sampled every
:attr:`PoseIKParams.spin_step_deg`), fixed (``spin_deg``) or bounded (``spin_range_deg``), and an
``axis_tolerance_deg`` turns the axis into a cone. :func:`solve_pose_ik` returns every solution of
one target — all branches, at every spin sample, every in-limit ±2π copy — and
:func:`solve_poses` solves a whole task at once (batched, far faster than one target at a time)
and raises :class:`~planner.exceptions.IKError` naming every unreachable point.

Spin
----
The spin angle ψ (deg) is measured about ``n`` (right-handed) from a *reference direction* ``r₀``
in the plane normal to ``n``:

* ``r₀`` is the base-frame x-axis projected onto the plane normal to ``n`` when
  ``|n_x| <= |n_y|``, else the base-frame y-axis projected (the one of the two most perpendicular
  to ``n``, x on a tie; its projection is never shorter than 1/√2), normalized; a target may give
  its own ``spin_reference`` (a base-frame vector, projected the same way) instead.
* The tool-frame *reference vector* ``b`` is the first of the tool's x, y, z axes most
  perpendicular to ``a``, projected onto the plane normal to ``a``: tool x for ``a = z`` (the
  default), tool y for ``a = x``, tool x for ``a = y``.
* At spin ψ the tool's ``b`` points along ``r(ψ) = cos ψ r₀ + sin ψ (n × r₀)``: the target
  rotation is ``R(ψ) = [n, r(ψ), n × r(ψ)] · [a, b, a × b]ᵀ`` (:func:`target_rotation`). With the
  default tool z approach and a vertical axis ``n = ±z``, spin 0 is the tool x-axis along base x.
* The spin of any tool rotation ``R`` whose axis ``R a`` is tilted from ``n`` (inside a cone) is
  that of ``Rmin · R``, where ``Rmin`` is the smallest rotation taking ``R a`` back onto ``n``
  (:func:`measure_spin_deg`).

Spin samples (:meth:`PoseTarget.spin_samples_deg`): free spin ``0, s, 2s, …`` below 360° for a
step ``s`` dividing 360 (otherwise the smallest count of equal steps no larger than ``s``); fixed
spin the one value; a range ``[lo, hi]`` the fewest equally spaced values from ``lo`` to ``hi``
(both included) no further apart than ``s``.

Solver
------
The kinematic chain from the base to the tool frame is evaluated batched in numpy (forward
kinematics and the 6×n Jacobian of many configurations at once; checked against pinocchio when
built), and every search is a batch of damped least squares (Levenberg-Marquardt) runs on the pose
residual ``[p* - p, log(R* Rᵀ)]`` (m, rad) with :mod:`planner.kinematics.ik`'s error-scaled damping
``λ = μ‖e‖² + damping`` (``μ`` x4 on a rejected step, x0.1 down to 1e-3 on an accepted one), step
rejection and stall test. Runs from random seeds get ``max_iterations``, runs from a nearby
solution ``max_follow_iterations``; a run then still below 1e-4 gets 30 more with a fresh damping
(near a singularity an end point within the tolerance can otherwise be off the solution by far
more than its pose error says). A run's end point is a solution when its position error is at
most ``tol_m`` and its rotation error at most ``axis_tol_deg`` (so both the axis and the spin
meet it); every returned solution is checked again by pinocchio's forward kinematics.

* Arms with at most 6 joints (isolated solutions): runs are made without limits (revolute joints
  modulo 2π) and each solution is expanded into all its in-limit copies ``q_j + 2πk`` (UR joints
  spanning ±2π give two values each). Seeds: for each point, the caller's seeds and ``n_seeds``
  uniform seeds at its first spin sample, ``n_follow_seeds`` at the others; then, round after
  round, every new solution seeds the neighbouring spin samples of its point (continuation: the
  previous sample's solutions seed the next, both ways round a free spin; where the last joint's
  axis is the approach axis through the tool origin, as a UR's tool0 or a flange, with that
  joint turned by the spin step, which solves the next sample exactly) and, on 6-joint arms,
  its own sample with its wrist flip (``q₄+π, -q₅, q₆+π``) and elbow flip (``q₂+q₃, -q₃, q₄+q₃``)
  reflections; a solution near a fold (``σ_min < 1e-2 σ_max`` of its 6×n Jacobian) also seeds
  its second-order reflection across the fold (as :mod:`planner.kinematics.ik` does for 3 joints)
  and steps of ±0.25, ±0.5, ±1 rad along the fold's direction; until a round finds nothing new. A
  sample with no in-limit solution then gets runs projected onto the limits (as in
  :mod:`planner.kinematics.ik`), from the seeds and from its point's solutions at the other samples
  moved into the limits. Two end points of one branch within 0.1 rad of each other (in every joint)
  are one solution. Limitation: a branch whose solution is itself singular can be missed. On 120
  random UR5 poses (3 seeds of bench_pose_ik) 12 of 10440 closed-form solutions were missed, all of
  one pose's branch at ``|q5| < 5e-4`` rad (the wrist singularity: the tool axis parallel to the
  shoulder and elbow axes, at every spin); generic poses are complete (see
  tests/planner/kinematics/test_pose_ik.py and tests/benchmarks/bench_pose_ik.py).
* Redundant arms (more than 6 joints): every run is projected onto the limits, and the solutions
  are a *sample* of a continuum (:attr:`PoseIKResult.sampled`), at most
  ``max_redundant_solutions`` per spin sample, never a complete set.
* Axis cone (``axis_tolerance_deg > 0``): solutions with the exact axis are preferred; a spin
  sample that has none gets projected runs toward the moving goal ``Rmin(n → a_c) R*(ψ)``, where
  ``a_c`` is the current tool axis clipped into the cone: their solutions keep the sample's spin
  and tilt the axis by at most the tolerance.
* Unreachable points (no solution at any spin sample): projected runs on ``[w (p* - p), n - R a]``
  with the spin free and the position weight ``w`` raised from 1e2 to 1e6 (m⁻¹ per rad) give the
  best reachable position error and, when the position itself is reachable, the smallest axis
  error found there (a local optimum from the seeds, not a proven bound)
  (:attr:`PoseIKResult.best_position_error_m`, :attr:`PoseIKResult.best_axis_error_deg`).

Branch labels
-------------
On a 6-joint all-revolute chain every solution carries one of the eight labels of
:data:`POSE_BRANCH_LABELS`, ``"<shoulder>/elbow-<up|down>/wrist-<noflip|flip>"``, a generic
geometric signature (``zᵢ``, ``oᵢ``: axis and origin of joint i in the base frame):

* *shoulder* ``front``/``back``: the sign of ``(w₅ - o₁) · d`` with ``d = z₂ × z₁`` (as in
  :mod:`planner.kinematics.ik`) and ``w₅`` the point of axis 5 nearest axis 6 (their intersection on
  a UR, where the two shoulder solutions have opposite signs);
* *elbow*: ``sign(det J₃) · sign((w₄ - o₁) · d)`` with ``J₃`` the position Jacobian of joints
  1–3 at ``w₄``, the point of axis 4 nearest axis 5 (on a UR the sign of ``sin θ₃``);
* *wrist*: ``noflip`` when ``det[z₄, z₅, z₆] >= 0`` (on a UR the sign of ``sin θ₅``).

Each factor flips only at a singularity, so a UR-type arm has one solution (modulo 2π) per label
at a generic pose. Other arms get :func:`planner.kinematics.ik.branch_label`'s shoulder label.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.ik import _check_seeds, _Kinematics, _length, _wrap
from planner.params import params_as_dict, params_from_dict
from planner.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "POSE_BRANCH_LABELS",
    "PoseIKParams",
    "PoseIKResult",
    "PoseSolution",
    "PoseTarget",
    "PosesIK",
    "approach_vectors",
    "forward_pose",
    "measure_spin_deg",
    "solve_pose_ik",
    "solve_poses",
    "spin_reference",
    "target_rotation",
]

POSE_BRANCH_LABELS: tuple[str, ...] = tuple(
    f"{s}/elbow-{e}/wrist-{w}"
    for s in ("front", "back")
    for e in ("up", "down")
    for w in ("noflip", "flip")
)
"""Branch labels of a 6-joint revolute arm, in the order solutions are sorted."""

SpinMode = Literal["free", "fixed", "range"]
ApproachAxis = str | Sequence[float] | FloatArray

_TWO_PI = 2.0 * math.pi
_STALL_PATIENCE = 8
_STALL_RATIO = 1.0 - 1e-6
_MU_MAX = 1e8
_MU_MIN = 1e-3
_MU_SHRINK = 0.1
_POLISH_ITERATIONS = 30  # extra iterations of runs already below _POLISH_BELOW
_POLISH_BELOW = 1e-4
_MERGE_RAD = 0.1  # same-branch end points closer than this (rad, every joint) are one
_FOLD_STEPS = (0.25, 0.5, 1.0)  # rad, along the near-null direction of a near-fold solution
_FOLD_RATIO = 1e-2  # σ_min / σ_max below which a solution is near a fold
_AXIS_WEIGHTS_M = (1e2, 1e4, 1e6)  # position weights against the axis, diagnosis of a miss
_EYE3 = np.eye(3)


# --------------------------------------------------------------------------------------------
# Targets and parameters


def _unit(name: str, value: Any, *, field_name: str) -> FloatArray:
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
        The fixed spin, deg (see the module docstring for its reference direction).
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
        axis = _unit("axis", self.axis, field_name="axis")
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
            ref = _unit("spin_reference", self.spin_reference, field_name="spin_reference")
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
        Branch label (see the module docstring).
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
        by spin sample, branch (in :data:`POSE_BRANCH_LABELS` order), then joint values.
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


# --------------------------------------------------------------------------------------------
# Frames and spin


def approach_vectors(approach_axis: ApproachAxis = "z") -> tuple[FloatArray, FloatArray]:
    """The tool-frame approach axis ``a`` and spin reference vector ``b`` (both (3,), unit).

    ``approach_axis`` is ``"x"``, ``"y"``, ``"z"`` (optionally signed, ``"-z"``) or a vector of
    the tool frame. ``b`` is the first of the tool's x, y, z axes most perpendicular to ``a``,
    projected onto the plane normal to ``a``.
    """
    if isinstance(approach_axis, str):
        name = approach_axis.strip().lower()
        sign = -1.0 if name.startswith("-") else 1.0
        name = name.lstrip("+-")
        if name not in ("x", "y", "z"):
            raise IKError(
                f"approach_axis must be 'x', 'y', 'z' or a vector of the tool frame, "
                f"got {approach_axis!r}",
                field="approach_axis",
                value=approach_axis,
            )
        a = sign * _EYE3["xyz".index(name)]
    else:
        a = _unit("approach_axis", approach_axis, field_name="approach_axis")
    k = int(np.argmin(np.abs(a) + 1e-12 * np.arange(3)))
    b = _EYE3[k] - float(_EYE3[k] @ a) * a
    return np.asarray(a, dtype=float), np.asarray(b / np.linalg.norm(b), dtype=float)


def spin_reference(axis: npt.ArrayLike, reference: npt.ArrayLike | None = None) -> FloatArray:
    """(3,) the base-frame direction of spin 0 for a target axis (see the module docstring)."""
    n = _unit("axis", axis, field_name="axis")
    if reference is None:
        e = _EYE3[0] if abs(n[0]) <= abs(n[1]) else _EYE3[1]
    else:
        e = _unit("spin_reference", reference, field_name="spin_reference")
    r = e - float(e @ n) * n
    norm = float(np.linalg.norm(r))
    if norm < 1e-6:
        raise IKError("spin_reference must not be parallel to axis", field="spin_reference")
    return np.asarray(r / norm, dtype=float)


def target_rotation(
    target: PoseTarget, spin_deg: float, approach_axis: ApproachAxis = "z"
) -> FloatArray:
    """(3, 3) the tool rotation (base frame) that puts the approach axis on the target axis at
    spin ``spin_deg``: ``[n, r(ψ), n × r(ψ)] · [a, b, a × b]ᵀ``."""
    a, b = approach_vectors(approach_axis)
    return np.asarray(_target_rotations(target, np.array([float(spin_deg)]), a, b)[0])


def _target_rotations(
    target: PoseTarget, spins_deg: FloatArray, a: FloatArray, b: FloatArray
) -> FloatArray:
    n = target.axis
    r0 = spin_reference(n, target.spin_reference)
    r1 = np.cross(n, r0)
    psi = np.radians(spins_deg)
    r = np.cos(psi)[:, None] * r0 + np.sin(psi)[:, None] * r1  # (s, 3)
    world = np.stack([np.broadcast_to(n, r.shape), r, np.cross(n, r)], axis=2)  # (s, 3, 3)
    tool = np.stack([a, b, np.cross(a, b)], axis=1)  # columns a, b, a×b
    return np.asarray(world @ tool.T, dtype=float)


def measure_spin_deg(
    target: PoseTarget, rotation: npt.ArrayLike, approach_axis: ApproachAxis = "z"
) -> float:
    """The spin (deg, in (-180, 180]) of a tool rotation about the target axis.

    The rotation's approach axis may be tilted from the target axis: the spin is that of the
    rotation brought back onto the axis by the smallest rotation (see the module docstring).
    """
    R = np.asarray(rotation, dtype=float).reshape(3, 3)
    a, b = approach_vectors(approach_axis)
    n = target.axis
    back = _min_rotation((R @ a)[None], n[None])[0]
    bw = back @ R @ b
    r0 = spin_reference(n, target.spin_reference)
    psi = math.degrees(math.atan2(float(bw @ np.cross(n, r0)), float(bw @ r0)))
    return 180.0 if psi <= -180.0 else psi


def _min_rotation(u: FloatArray, v: FloatArray) -> FloatArray:
    """(N, 3, 3) the smallest rotations taking unit vectors u (N, 3) onto v (N, 3).

    For antiparallel pairs, a half turn about an axis normal to u.
    """
    k = _cross(u, v)
    c = np.einsum("ij,ij->i", u, v)
    K = _skew(k)
    denom = np.where(c > -1.0 + 1e-12, 1.0 + c, 1.0)
    R = _EYE3 + K + (K @ K) / denom[:, None, None]
    anti = c <= -1.0 + 1e-12
    if np.any(anti):
        for i in np.flatnonzero(anti):
            e = _EYE3[int(np.argmin(np.abs(u[i])))]
            w = np.cross(u[i], e)
            w /= np.linalg.norm(w)
            R[i] = 2.0 * np.outer(w, w) - _EYE3
    return np.asarray(R, dtype=float)


def _angle(u: FloatArray, v: FloatArray) -> float:
    """Angle between two (3,) vectors, rad (atan2: accurate near 0 and π, unlike acos)."""
    return math.atan2(float(np.linalg.norm(np.cross(u, v))), float(u @ v))


def _skew(v: FloatArray) -> FloatArray:
    """(N, 3, 3) cross-product matrices of (N, 3) vectors."""
    K = np.zeros((*v.shape[:-1], 3, 3))
    K[..., 0, 1] = -v[..., 2]
    K[..., 0, 2] = v[..., 1]
    K[..., 1, 0] = v[..., 2]
    K[..., 1, 2] = -v[..., 0]
    K[..., 2, 0] = -v[..., 1]
    K[..., 2, 1] = v[..., 0]
    return K


def _cross(u: FloatArray, v: FloatArray) -> FloatArray:
    """Row-wise cross products of (N, 3) arrays (numpy.cross without its axis handling)."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    out[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    out[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


def _log3(R: FloatArray) -> FloatArray:
    """(N, 3) rotation vectors of (N, 3, 3) rotations (robust near a half turn)."""
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    theta = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    s = np.sin(theta)
    small = theta < 1e-6
    factor = np.where(small, 0.5 + theta * theta / 12.0, theta / (2.0 * np.where(small, 1.0, s)))
    w = factor[:, None] * v
    near_pi = theta > math.pi - 1e-4
    if np.any(near_pi):
        for i in np.flatnonzero(near_pi):
            # uuᵀ = (R + I)/2 at a half turn: its largest column gives the axis.
            B = 0.25 * (R[i] + R[i].T) + 0.5 * _EYE3
            j = int(np.argmax(np.diag(B)))
            u = B[:, j] / math.sqrt(max(B[j, j], 1e-300))
            if float(u @ v[i]) < 0.0:
                u = -u
            w[i] = theta[i] * u / np.linalg.norm(u)
    return np.asarray(w, dtype=float)


# --------------------------------------------------------------------------------------------
# Batched kinematics of the chain to the tool


class _Chain:
    """Forward kinematics and Jacobian of many configurations at once (numpy, no pinocchio).

    The chain is the joints from the base to the tool frame; other active joints (off the
    chain) have zero Jacobian columns. Checked against pinocchio when built.
    """

    def __init__(self, robot: Robot, kin: _Kinematics) -> None:
        import pinocchio as pin

        model = kin.model
        frame = model.frames[kin.fid]
        chain: list[int] = []
        j = int(frame.parentJoint)
        while j > 0:
            chain.append(j)
            j = int(model.parents[j])
        chain.reverse()
        data = model.createData()
        q0 = pin.neutral(model)
        self.dof_index: list[int] = []
        self.rot_place: list[FloatArray] = []
        self.trans_place: list[FloatArray] = []
        self.axis: list[FloatArray] = []
        self.revolute: list[bool] = []
        for jid in chain:
            jm = model.joints[jid]
            if jm.nv != 1:
                raise IKError(
                    f"full-pose IK supports 1-DOF joints only; joint {model.names[jid]!r} has "
                    f"{jm.nv} degrees of freedom",
                    field="robot",
                )
            S = np.array(pin.computeJointJacobian(model, data, q0, jid))[:, jm.idx_v]
            lin, ang = S[:3], S[3:]
            rev = bool(np.linalg.norm(ang) > 0.5)
            self.revolute.append(rev)
            self.axis.append((ang if rev else lin) / np.linalg.norm(ang if rev else lin))
            placement = model.jointPlacements[jid]
            self.rot_place.append(np.array(placement.rotation))
            self.trans_place.append(np.array(placement.translation))
            self.dof_index.append(int(jm.idx_v))
        self.tool_rot = np.array(frame.placement.rotation)
        self.tool_trans = np.array(frame.placement.translation)
        # The spin joint: a last revolute joint whose axis is the tool's approach axis and
        # passes through the tool origin (a UR's wrist 3 for tool0, a flange joint 6) turns
        # the tool about the approach axis alone, so q + (Δψ, that joint) solves the pose at
        # spin ψ + Δψ exactly: set by :meth:`set_spin_joint`.
        self.spin_joint: int | None = None
        self.spin_sign = 1.0
        self.dof = kin.dof
        self.n_chain = len(chain)
        # The chain is "6R": six revolute joints, which get the eight-branch labels.
        self.six_r = self.n_chain == 6 and all(self.revolute) and kin.dof == 6
        # Check against pinocchio (a joint model this class misreads would show here).
        rng = np.random.default_rng(12345)
        lo = np.where(np.isfinite(kin.lo), kin.lo, -math.pi)
        hi = np.where(np.isfinite(kin.hi), kin.hi, math.pi)
        qs = lo + rng.random((3, kin.dof)) * (hi - lo)
        R, p, _, _ = self.frames(qs)
        for i in range(len(qs)):
            pp = kin.position(qs[i])
            RR = np.array(kin.data.oMf[kin.fid].rotation)
            if np.max(np.abs(pp - p[i])) > 1e-9 or np.max(np.abs(RR - R[i])) > 1e-9:
                raise IKError(
                    f"full-pose IK could not reproduce pinocchio's kinematics of {robot.name!r} "
                    "(unsupported joint model)",
                    field="robot",
                )

    def set_spin_joint(self, a: FloatArray) -> None:
        """Find the spin joint for the tool-frame approach axis ``a`` (see ``__init__``)."""
        self.spin_joint = None
        if not self.n_chain or not self.revolute[-1]:
            return
        axis_tool = self.tool_rot.T @ self.axis[-1]  # the last joint's axis, tool frame
        origin_tool = -self.tool_rot.T @ self.tool_trans  # a point of that axis, tool frame
        off_axis = origin_tool - float(origin_tool @ axis_tool) * axis_tool
        cos = float(axis_tool @ a)
        if abs(cos) > 1.0 - 1e-9 and float(np.linalg.norm(off_axis)) < 1e-9:
            self.spin_joint = self.dof_index[-1]
            self.spin_sign = 1.0 if cos > 0.0 else -1.0

    def frames(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Tool rotation (N, 3, 3), position (N, 3), joint origins and axes (N, c, 3) each."""
        N = q.shape[0]
        R = np.broadcast_to(_EYE3, (N, 3, 3))
        p = np.zeros((N, 3))
        origins = np.empty((N, self.n_chain, 3))
        axes = np.empty((N, self.n_chain, 3))
        for c in range(self.n_chain):
            # Products with constant matrices as one (3N, 3) BLAS product each.
            p = p + (R.reshape(3 * N, 3) @ self.trans_place[c]).reshape(N, 3)
            R = (R.reshape(3 * N, 3) @ self.rot_place[c]).reshape(N, 3, 3)
            ax = self.axis[c]
            x = q[:, self.dof_index[c]]
            aw = (R.reshape(3 * N, 3) @ ax).reshape(N, 3)
            if self.revolute[c]:
                # R · Rot(ax, x) = cos x R + sin x (R [ax]×) + (1 - cos x) (R ax) axᵀ
                co, s = np.cos(x)[:, None, None], np.sin(x)[:, None, None]
                RK = (R.reshape(3 * N, 3) @ _skew(ax)).reshape(N, 3, 3)
                R = co * R + s * RK + (1.0 - co) * (aw[:, :, None] * ax[None, None, :])
            else:
                p = p + aw * x[:, None]
            origins[:, c] = p
            axes[:, c] = aw
        Rt = (R.reshape(3 * N, 3) @ self.tool_rot).reshape(N, 3, 3)
        pt = p + (R.reshape(3 * N, 3) @ self.tool_trans).reshape(N, 3)
        return Rt, pt, origins, axes

    def jacobian(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Tool rotation, position, (N, 6, n_dof) Jacobian (LOCAL_WORLD_ALIGNED), origins, axes."""
        R, p, origins, axes = self.frames(q)
        J = np.zeros((q.shape[0], 6, self.dof))
        for c in range(self.n_chain):
            k = self.dof_index[c]
            if self.revolute[c]:
                J[:, :3, k] = _cross(axes[:, c], p - origins[:, c])
                J[:, 3:, k] = axes[:, c]
            else:
                J[:, :3, k] = axes[:, c]
        return R, p, J, origins, axes

    def labels(self, q: FloatArray, kin: _Kinematics) -> list[str]:
        """Branch labels of (N, n_dof) configurations (see the module docstring)."""
        if not self.six_r:
            return [kin.label(row) for row in q]
        _, _, origins, axes = self.frames(q)
        o, z = origins, axes
        d = np.cross(z[:, 1], z[:, 0])
        w5 = _nearest_on_line(o[:, 4], z[:, 4], o[:, 5], z[:, 5])
        w4 = _nearest_on_line(o[:, 3], z[:, 3], o[:, 4], z[:, 4])
        front = np.einsum("ij,ij->i", w5 - o[:, 0], d) >= 0.0
        J3 = np.stack([np.cross(z[:, c], w4 - o[:, c]) for c in range(3)], axis=2)
        up = (np.linalg.det(J3) >= 0.0) == (np.einsum("ij,ij->i", w4 - o[:, 0], d) >= 0.0)
        noflip = np.linalg.det(np.stack([z[:, 3], z[:, 4], z[:, 5]], axis=2)) >= 0.0
        return [
            f"{'front' if f else 'back'}/elbow-{'up' if u else 'down'}/"
            f"wrist-{'noflip' if w else 'flip'}"
            for f, u, w in zip(front.tolist(), up.tolist(), noflip.tolist(), strict=True)
        ]


def _nearest_on_line(o1: FloatArray, z1: FloatArray, o2: FloatArray, z2: FloatArray) -> FloatArray:
    """(N, 3) the point of line (o1, z1) nearest line (o2, z2) (o1 itself when parallel)."""
    w = o1 - o2
    b = np.einsum("ij,ij->i", z1, z2)
    d = np.einsum("ij,ij->i", z1, w)
    e = np.einsum("ij,ij->i", z2, w)
    den = 1.0 - b * b
    t = np.where(den > 1e-9, (b * e - d) / np.where(den > 1e-9, den, 1.0), 0.0)
    return np.asarray(o1 + t[:, None] * z1, dtype=float)


# --------------------------------------------------------------------------------------------
# Batched Levenberg-Marquardt


@dataclass(slots=True)
class _Goals:
    """Per-pose goals: (P, 3, 3) rotations, (P, 3) positions and axes, (P,) cone half-angles."""

    R: FloatArray
    p: FloatArray
    n: FloatArray
    cone: FloatArray


class _Solver:
    def __init__(self, robot: Robot, params: PoseIKParams, a: FloatArray, b: FloatArray) -> None:
        self.kin = _Kinematics(robot)
        self.chain = _Chain(robot, self.kin)
        self.params = params
        self.a = a
        self.b = b
        self.chain.set_spin_joint(a)
        kin = self.kin
        self.dof = kin.dof
        self.free_mode = kin.dof <= 6
        self.sampled = kin.dof > 6

    # -- residuals

    def _residual(
        self,
        kind: str,
        q: FloatArray,
        g: _Goals,
        rows: IntArray,
        weight: float = 1.0,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Residual (N, 6), the (N, 6, n_dof) Jacobian it is stepped with, tool rotation (N, 3, 3).

        ``kind`` is ``"pose"`` (``[p* - p, log(R* Rᵀ)]``), ``"cone"`` (toward the goal with the
        axis clipped into the cone) or ``"axis"`` (``[weight (p* - p), n - R a]``).
        """
        R, p, J, _, _ = self.chain.jacobian(q)
        e = np.empty((q.shape[0], 6))
        e[:, :3] = g.p[rows] - p
        if kind == "axis":
            aw = R @ self.a
            e[:, :3] *= weight
            e[:, 3:] = g.n[rows] - aw
            Jr = np.empty_like(J)
            Jr[:, :3] = weight * J[:, :3]
            Jr[:, 3:] = np.cross(J[:, 3:], aw[:, None, :], axisa=1, axisb=2, axisc=1)
            return e, Jr, R
        Rg = g.R[rows]
        if kind == "cone":
            aw = R @ self.a
            n = g.n[rows]
            cone = g.cone[rows]
            cosang = np.clip(np.einsum("ij,ij->i", aw, n), -1.0, 1.0)
            out = np.arccos(cosang) > cone
            if np.any(out):
                perp = aw[out] - cosang[out, None] * n[out]
                norm = np.linalg.norm(perp, axis=1)
                for r in np.flatnonzero(norm < 1e-12):  # axis opposite: any tilt direction
                    perp[r] = spin_reference(n[out][r])
                perp /= np.linalg.norm(perp, axis=1)[:, None]
                ac = aw.copy()
                c = cone[out]
                ac[out] = np.cos(c)[:, None] * n[out] + np.sin(c)[:, None] * perp
            else:
                ac = aw
            Rg = _min_rotation(n, ac) @ Rg
        e[:, 3:] = _log3(Rg @ np.transpose(R, (0, 2, 1)))
        return e, J, R

    def run(
        self,
        kind: str,
        q0: FloatArray,
        rows: IntArray,
        g: _Goals,
        *,
        free: bool,
        max_iterations: int,
        weight: float = 1.0,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Levenberg-Marquardt from every row of ``q0`` (N, n_dof) toward goal ``rows`` (N,).

        Returns the end points (N, n_dof), their position errors (N,) m and their rotation
        (``"pose"``, ``"cone"``: from the goal) or axis (``"axis"``) errors (N,) rad.
        """
        kin, prm = self.kin, self.params
        lo = np.where(kin.revolute, -np.inf, kin.lo) if free else kin.lo
        hi = np.where(kin.revolute, np.inf, kin.hi) if free else kin.hi
        clamped = kin.prismatic if free else kin.bounded

        def project(x: FloatArray) -> FloatArray:
            x = np.clip(x, lo, hi)
            if not free and kin.cont.any():
                x[:, kin.cont] = _wrap(x[:, kin.cont])
            return x

        q = project(np.array(q0, dtype=float))
        e, J, _ = self._residual(kind, q, g, rows, weight)
        err = np.linalg.norm(e, axis=1)
        mu = np.ones(len(q))
        stall = np.zeros(len(q), dtype=np.int64)
        eye6 = np.eye(6)
        check_active = bool(clamped.any())
        for it in range(max_iterations + _POLISH_ITERATIONS):
            if it == max_iterations:
                # Past the budget only runs that are nearly there go on, to full accuracy, with
                # a fresh damping (a run that stalled near a singularity gets another chance:
                # its end point may otherwise be off by much more than its pose error says).
                near = (err > prm.converge_tol) & (err < _POLISH_BELOW)
                stall[near] = 0
                mu[near] = _MU_MIN
                stall[~near] = _STALL_PATIENCE
            live = (err > prm.converge_tol) & (stall < _STALL_PATIENCE)
            act = np.flatnonzero(live)
            if not act.size:
                break
            Ja, ea = J[act], e[act]
            lam = mu[act] * err[act] ** 2 + prm.damping
            dq = _dls(Ja, ea, lam, eye6)
            if check_active:
                qa = q[act]
                pressing = clamped & (((qa <= lo) & (dq < 0.0)) | ((qa >= hi) & (dq > 0.0)))
                rows_p = np.flatnonzero(pressing.any(axis=1))
                if rows_p.size:
                    Jf = Ja[rows_p] * ~pressing[rows_p][:, None, :]
                    dqf = _dls(Jf, ea[rows_p], lam[rows_p], eye6)
                    dqf[pressing[rows_p]] = 0.0
                    dq[rows_p] = dqf
            qn = project(q[act] + dq)
            en, Jn, _ = self._residual(kind, qn, g, rows[act], weight)
            errn = np.linalg.norm(en, axis=1)
            better = errn < err[act]
            acc = act[better]
            rej = act[~better]
            slow = errn[better] > _STALL_RATIO * err[acc]
            stall[acc] = np.where(slow, stall[acc] + 1, 0)
            q[acc], e[acc], J[acc], err[acc] = qn[better], en[better], Jn[better], errn[better]
            mu[acc] = np.maximum(_MU_MIN, mu[acc] * _MU_SHRINK)
            stall[rej] += 1
            mu[rej] = np.minimum(_MU_MAX, mu[rej] * 4.0)
        if free:
            q[:, kin.revolute] = _wrap(q[:, kin.revolute])
        scale = weight if kind == "axis" else 1.0
        return q, np.linalg.norm(e[:, :3], axis=1) / scale, np.linalg.norm(e[:, 3:], axis=1)

    def fold_siblings(
        self, found: Sequence[tuple[int, FloatArray]]
    ) -> list[tuple[int, FloatArray]]:
        """Seeds across the nearest fold singularity of solutions close to one.

        As in :mod:`planner.kinematics.ik`, but on the 6×n pose Jacobian: along the smallest right
        singular vector ``v`` (``J v = σ u``) the residual ``u · (f(q + t v) - f(q)) ≈ σ t + c t² /
        2`` (``c`` by central differences) vanishes again at ``t = -2σ / c``: the sibling solution
        that merges with this one at the fold, whose basin is too thin for random seeds. Only
        solutions with ``σ < 1e-2 σ_max``.
        """
        qs = np.array([q for _, q in found])
        _, _, J, _, _ = self.chain.jacobian(qs)
        U, S, Vt = np.linalg.svd(J)
        near = np.flatnonzero(S[:, -1] < _FOLD_RATIO * S[:, 0])
        if not near.size:
            return []
        qs, U, S, Vt = qs[near], U[near], S[near], Vt[near]
        v, u, sigma = Vt[:, -1, :], U[:, :, -1], S[:, -1]
        h = 1e-3
        R0, p0, _, _ = self.chain.frames(qs)
        Rp, pp, _, _ = self.chain.frames(qs + h * v)
        Rm, pm, _, _ = self.chain.frames(qs - h * v)
        R0t = np.transpose(R0, (0, 2, 1))
        curv = np.empty((len(qs), 6))
        curv[:, :3] = (pp + pm - 2.0 * p0) / (h * h)
        curv[:, 3:] = (_log3(Rp @ R0t) + _log3(Rm @ R0t)) / (h * h)
        c = np.einsum("ij,ij->i", u, curv)
        ok = np.abs(c) > 1e-9
        t = np.clip(-2.0 * sigma[ok] / np.where(ok, c, 1.0)[ok], -math.pi, math.pi)
        seeds = qs[ok] + t[:, None] * v[ok]
        out = [(found[int(i)][0], q) for i, q in zip(near[ok], seeds, strict=True)]
        # Where the fold is not quadratic (two singularities at once), steps along v.
        for step in _FOLD_STEPS:
            for sign in (1.0, -1.0):
                out.extend(
                    (found[int(i)][0], q) for i, q in zip(near, qs + sign * step * v, strict=True)
                )
        return out


def _dls(J: FloatArray, e: FloatArray, lam: FloatArray, eye6: FloatArray) -> FloatArray:
    """Damped least-squares steps ``Jᵀ(JJᵀ + λI)⁻¹e`` of a batch: (N, n_dof)."""
    A = J @ np.transpose(J, (0, 2, 1)) + lam[:, None, None] * eye6
    y = np.linalg.solve(A, e[:, :, None])
    return np.asarray((np.transpose(J, (0, 2, 1)) @ y)[:, :, 0], dtype=float)


# --------------------------------------------------------------------------------------------
# The search


@dataclass(slots=True)
class _Pose:
    point: int
    sample: int
    spin_deg: float
    neighbours: list[int] = field(default_factory=list)
    reps: list[FloatArray] = field(default_factory=list)  # solutions found (free: wrapped)
    in_limits: list[FloatArray] = field(default_factory=list)  # solutions of projected runs


def _search(
    solver: _Solver,
    targets: Sequence[PoseTarget],
    preferred: FloatArray,
) -> list[PoseIKResult]:
    prm, kin, chain = solver.params, solver.kin, solver.chain
    rng = np.random.default_rng(int(prm.seed))
    lo = np.where(kin.bounded, kin.lo, -math.pi)
    hi = np.where(kin.bounded, kin.hi, math.pi)

    def uniform(k: int) -> FloatArray:
        return np.asarray(lo + rng.random((k, kin.dof)) * (hi - lo), dtype=float)

    anchor_seeds = np.vstack([preferred, uniform(prm.n_seeds)])
    follow_seeds = np.vstack([preferred, uniform(prm.n_follow_seeds)])

    # Poses: every (point, spin sample).
    poses: list[_Pose] = []
    samples: list[FloatArray] = []
    Rs, ps, ns, cones = [], [], [], []
    first: list[int] = []
    for i, t in enumerate(targets):
        spins = t.spin_samples_deg(prm.spin_step_deg)
        samples.append(spins)
        base = len(poses)
        first.append(base)
        s_n = len(spins)
        for s, psi in enumerate(spins.tolist()):
            pose = _Pose(point=i, sample=s, spin_deg=psi)
            near = {s - 1, s + 1}
            if t.spin_is_circular:
                near = {x % s_n for x in near}
            pose.neighbours = sorted(base + x for x in near if 0 <= x < s_n and x != s)
            poses.append(pose)
        Rs.append(_target_rotations(t, spins, solver.a, solver.b))
        ps.append(np.tile(t.position, (s_n, 1)))
        ns.append(np.tile(t.axis, (s_n, 1)))
        cones.append(np.full(s_n, math.radians(t.axis_tolerance_deg)))
    goals = _Goals(
        R=np.concatenate(Rs), p=np.concatenate(ps), n=np.concatenate(ns), cone=np.concatenate(cones)
    )
    ang_tol = math.radians(prm.axis_tol_deg)
    dtol = prm.distinct_tol_rad
    cap = prm.max_redundant_solutions if solver.sampled else 10**9
    free = solver.free_mode
    cmp_mask: BoolArray = kin.revolute if free else kin.cont

    def run_round(
        seeds: list[tuple[int, FloatArray]],
        kind: str,
        *,
        free_run: bool,
        into_limits: bool,
        follow: bool,
    ) -> list[tuple[int, FloatArray]]:
        if not seeds:
            return []
        rows = np.array([k for k, _ in seeds], dtype=np.int64)
        q0 = np.array([q for _, q in seeds], dtype=float)
        its = prm.max_follow_iterations if follow else prm.max_iterations
        q, ep, er = solver.run(kind, q0, rows, goals, free=free_run, max_iterations=its)
        ok = np.flatnonzero((ep <= prm.tol_m) & (er <= ang_tol))
        ok = ok[np.argsort(rows[ok], kind="stable")]
        new: list[tuple[int, FloatArray]] = []
        for grp in np.split(ok, np.flatnonzero(np.diff(rows[ok])) + 1):
            if not grp.size:
                continue
            k = int(rows[grp[0]])
            pose = poses[k]
            store = pose.in_limits if into_limits else pose.reps
            for qi in _distinct(q[grp], store, cmp_mask, dtol, cap - len(store)):
                store.append(qi)
                new.append((k, qi))
        return new

    six = chain.six_r

    _, j2, j3, j4, j5, j6 = chain.dof_index if six else (0,) * 6

    def reflections(q: FloatArray) -> list[FloatArray]:
        if not six:
            return []
        w = q.copy()  # wrist flip
        w[j4] += math.pi
        w[j5] = -q[j5]
        w[j6] += math.pi
        el = q.copy()  # elbow flip, keeping the sum of the three parallel-axis angles of a UR
        el[j2] = q[j2] + q[j3]
        el[j3] = -q[j3]
        el[j4] = q[j4] + q[j3]
        return [w, el]

    # Phase 1: seeds at every pose, continuation rounds (solutions seed their neighbours).
    kind = "pose"
    seeds: list[tuple[int, FloatArray]] = []
    for k, pose in enumerate(poses):
        block = anchor_seeds if pose.sample == 0 else follow_seeds
        seeds.extend((k, q) for q in block)
    new = run_round(seeds, kind, free_run=free, into_limits=not free, follow=False)

    def turned(q: FloatArray, k: int, nb: int) -> FloatArray:
        """A neighbouring sample's seed from solution ``q`` of pose ``k``: with a spin joint,
        ``q`` with that joint turned by the spin difference (an exact solution there, found in
        one iteration); else ``q`` itself. A run from ``q`` spreads the spin over every joint
        that can turn the tool, and near a wrist close to aligned with the shoulder it can
        take 50 iterations."""
        if chain.spin_joint is None:
            return q
        d = math.radians(poses[nb].spin_deg - poses[k].spin_deg)
        t = q.copy()
        t[chain.spin_joint] += chain.spin_sign * math.remainder(d, 2.0 * math.pi)
        return t

    for _ in range(prm.max_rounds):
        seeds = []
        for k, q in new:
            for nb in poses[k].neighbours:
                seeds.append((nb, turned(q, k, nb)))
            seeds.extend((k, r) for r in reflections(q))
        if new and free:
            seeds.extend(solver.fold_siblings(new))
        if not seeds:
            break
        new = run_round(seeds, kind, free_run=free, into_limits=not free, follow=True)

    # Free solutions expand into their in-limit copies.
    def has_solution(pose: _Pose) -> bool:
        if pose.in_limits:
            return True
        return bool(pose.reps) and any(len(c) for c in _copies(kin, np.asarray(pose.reps), False))

    # Phase 2: projected runs for the poses without an in-limit solution (tight limits), the
    # cone for those whose targets have one.
    for kind in ("pose", "cone"):
        lacking = [
            k
            for k, pose in enumerate(poses)
            if not has_solution(pose) and (kind == "pose" or goals.cone[k] > 0.0)
        ]
        if not lacking or (kind == "pose" and not free):
            continue
        lacking_set = set(lacking)
        seeds = []
        for k in lacking:
            pose = poses[k]
            seeds.extend((k, q) for q in anchor_seeds)
            point_poses = poses[first[pose.point] : first[pose.point] + len(samples[pose.point])]
            for other in point_poses:
                seeds.extend((k, kin.nearest_in_box(r)) for r in other.reps[:8])
                seeds.extend((k, r) for r in other.in_limits[:8])
        new = run_round(seeds, kind, free_run=False, into_limits=True, follow=False)
        for _ in range(prm.max_rounds):
            seeds = [
                (nb, turned(q, k, nb))
                for k, q in new
                for nb in poses[k].neighbours
                if nb in lacking_set
            ]
            if not seeds:
                break
            new = run_round(seeds, kind, free_run=False, into_limits=True, follow=True)

    # Collect, check with pinocchio, label and expand into copies.
    results: list[PoseIKResult] = []
    for i, t in enumerate(targets):
        point_poses = poses[first[i] : first[i] + len(samples[i])]
        results.append(_collect(solver, t, samples[i], point_poses, goals, first[i]))
    # Diagnose the unreachable points.
    bad = [i for i, r in enumerate(results) if not r.reachable]
    if bad:
        best = _diagnose(solver, [targets[i] for i in bad], anchor_seeds)
        for i, (ep, ea) in zip(bad, best, strict=True):
            r = results[i]
            results[i] = PoseIKResult(
                target=r.target,
                spin_samples_deg=r.spin_samples_deg,
                q=r.q,
                branch=r.branch,
                spin_deg=r.spin_deg,
                position_error_m=r.position_error_m,
                axis_error_deg=r.axis_error_deg,
                family=r.family,
                best_position_error_m=ep,
                best_axis_error_deg=ea,
                sampled=r.sampled,
            )
    return results


def _turn_diff(d: FloatArray, mask: BoolArray) -> FloatArray:
    """|d| with the joints of ``mask`` taken modulo 2π (to [0, π])."""
    out = np.abs(d)
    if mask.any():
        out[..., mask] = np.abs(_wrap(d[..., mask]))
    return out


def _distinct(
    cand: FloatArray, store: Sequence[FloatArray], mask: BoolArray, tol: float, room: int
) -> list[FloatArray]:
    """The rows of ``cand`` (c, n_dof) farther than ``tol`` (in some joint, ``mask`` joints
    modulo 2π) from every stored configuration and from each other, at most ``room``."""
    if room <= 0:
        return []
    if store:
        d = _turn_diff(cand[:, None, :] - np.asarray(store)[None], mask).max(axis=2)
        cand = cand[d.min(axis=1) >= tol]
    out: list[FloatArray] = []
    for qi in cand:
        if out and _turn_diff(np.asarray(out) - qi, mask).max(axis=1).min() < tol:
            continue
        out.append(qi.copy())
        if len(out) >= room:
            break
    return out


def _copies(kin: _Kinematics, reps: FloatArray, include_all: bool) -> list[FloatArray]:
    """Per configuration of ``reps`` (r, n_dof), its in-limit copies ``q + 2πk`` (c, n_dof),
    bounded revolute joints shifted by whole turns, in lexicographic order; (0, n_dof) when no
    copy is within the limits. Continuous joints stay in (-π, π]."""
    eps = 1e-12
    r, n = reps.shape
    rev = kin.rev_bounded
    k_lo = np.zeros((r, n), dtype=np.int64)
    k_hi = np.zeros((r, n), dtype=np.int64)
    with np.errstate(invalid="ignore"):
        k_lo[:, rev] = np.ceil((kin.lo[rev] - reps[:, rev]) / _TWO_PI - eps)
        k_hi[:, rev] = np.floor((kin.hi[rev] - reps[:, rev]) / _TWO_PI + eps)
    base = reps.copy()
    base[:, kin.cont] = _wrap(base[:, kin.cont])
    counts = k_hi - k_lo + 1
    bad = np.any(counts < 1, axis=1)
    pri = kin.prismatic
    if pri.any():
        bad |= np.any((reps[:, pri] < kin.lo[pri] - eps) | (reps[:, pri] > kin.hi[pri] + eps), 1)
    out: list[FloatArray] = [np.empty((0, n))] * r
    good = np.flatnonzero(~bad)
    if not include_all:
        mid = np.where(kin.bounded, 0.5 * (kin.lo + kin.hi), 0.0)
        k = np.clip(np.round((mid - reps) / _TWO_PI), k_lo, k_hi)
        q = np.clip(base + _TWO_PI * np.where(rev, k, 0), kin.lo, kin.hi)
        for i in good:
            out[i] = q[i][None]
        return out
    patterns: dict[tuple[int, ...], list[int]] = {}
    for i in good:
        patterns.setdefault(tuple(counts[i].tolist()), []).append(int(i))
    for pattern, idx in patterns.items():
        grid = np.array(list(itertools.product(*[range(c) for c in pattern])), dtype=float)
        ids = np.array(idx)
        shift = (k_lo[ids][:, None, :] + grid[None]) * _TWO_PI  # (g, c, n)
        q = np.clip(base[ids][:, None, :] + shift, kin.lo, kin.hi)
        for j, row in enumerate(idx):
            out[row] = q[j]
    return out


def _collect(
    solver: _Solver,
    target: PoseTarget,
    spins: FloatArray,
    point_poses: Sequence[_Pose],
    goals: _Goals,
    offset: int,
) -> PoseIKResult:
    kin, prm = solver.kin, solver.params
    ang_tol = math.radians(prm.axis_tol_deg)
    n = kin.dof
    reps_l: list[FloatArray] = []
    pose_l: list[int] = []
    for k, pose in enumerate(point_poses):
        # Distinct modulo 2π within the pose (projected runs may find whole-turn copies).
        both = [*pose.reps, *pose.in_limits]
        if both:
            wrapped = kin.wrapped(np.asarray(both), kin.revolute)
            found = _distinct(wrapped, [], kin.revolute, prm.distinct_tol_rad, len(both))
            reps_l.extend(found)
            pose_l.extend([k] * len(found))
    reps = np.asarray(reps_l, dtype=float).reshape(-1, n)
    pose_of = np.asarray(pose_l, dtype=np.int64)
    # pinocchio's FK of every configuration (its copies share it: whole turns).
    R = np.empty((len(reps), 3, 3))
    p = np.empty((len(reps), 3))
    for i, q in enumerate(reps):
        p[i] = kin.position(q)
        R[i] = kin.data.oMf[kin.fid].rotation
    g = offset + pose_of
    ep = np.linalg.norm(p - goals.p[g], axis=1)
    aw = R @ solver.a
    ea = np.arctan2(np.linalg.norm(_cross(aw, goals.n[g]), axis=1), np.sum(aw * goals.n[g], 1))
    Rg = goals.R[g]
    tilted = (goals.cone[g] > 0.0) & (ea > 1e-12)
    if np.any(tilted):
        Rg = Rg.copy()
        Rg[tilted] = _min_rotation(goals.n[g][tilted], aw[tilted]) @ Rg[tilted]
    er = np.linalg.norm(_log3(Rg @ np.transpose(R, (0, 2, 1))), axis=1) if len(reps) else ep
    keep = (ep <= prm.tol_m) & (er <= ang_tol) & (ea <= goals.cone[g] + ang_tol)
    reps, pose_of, ep, ea = reps[keep], pose_of[keep], ep[keep], np.degrees(ea[keep])
    labels = solver.chain.labels(reps, kin) if len(reps) else []
    if solver.chain.six_r and len(reps):
        # Near a singularity a run may stall within the tolerance yet off the solution: two
        # end points of one branch close together are one solution (the more accurate kept).
        err = ep + np.radians(ea)
        drop = np.zeros(len(reps), dtype=bool)
        for i in range(len(reps)):
            for j in range(i):
                if drop[j] or pose_of[i] != pose_of[j] or labels[i] != labels[j]:
                    continue
                if _turn_diff(reps[i] - reps[j], kin.revolute).max() < _MERGE_RAD:
                    worse = i if err[i] >= err[j] else j
                    drop[worse] = True
                    if worse == i:
                        break
        if drop.any():
            keep_idx = np.flatnonzero(~drop)
            reps, pose_of, ep, ea = reps[keep_idx], pose_of[keep_idx], ep[keep_idx], ea[keep_idx]
            labels = [labels[i] for i in keep_idx]
    rank = {label: i for i, label in enumerate(POSE_BRANCH_LABELS)}
    order = sorted(
        range(len(reps)),
        key=lambda r: (
            int(pose_of[r]),
            rank.get(labels[r], len(rank)),
            labels[r],
            tuple(reps[r].tolist()),
        ),
    )
    copies = _copies(kin, reps, prm.include_copies)
    blocks: list[FloatArray] = []
    branch: list[str] = []
    counts: list[int] = []
    kept: list[int] = []
    for r in order:
        c = copies[r]
        if len(c):
            blocks.append(c)
            branch.extend([labels[r]] * len(c))
            counts.append(len(c))
            kept.append(r)
    idx = np.array(kept, dtype=np.int64)
    reps_of_row = np.repeat(idx, counts) if kept else np.empty(0, dtype=np.int64)
    q_arr = np.vstack(blocks) if blocks else np.empty((0, n))
    q_arr.setflags(write=False)
    ep_arr = ep[reps_of_row]
    ea_arr = ea[reps_of_row]
    return PoseIKResult(
        target=target,
        spin_samples_deg=spins,
        q=q_arr,
        branch=tuple(branch),
        spin_deg=spins[pose_of[reps_of_row]] if kept else np.empty(0),
        position_error_m=ep_arr,
        axis_error_deg=ea_arr,
        family=np.repeat(np.arange(len(kept), dtype=np.int64), counts),
        best_position_error_m=float(ep_arr.min()) if len(ep_arr) else math.inf,
        best_axis_error_deg=float(ea_arr.min()) if len(ea_arr) else math.inf,
        sampled=solver.sampled,
    )


def _diagnose(
    solver: _Solver, targets: Sequence[PoseTarget], seeds: FloatArray
) -> list[tuple[float, float]]:
    """Best (position error m, axis error deg) of each unreachable target (spin free)."""
    prm = solver.params
    m = len(targets)
    goals = _Goals(
        R=np.broadcast_to(_EYE3, (m, 3, 3)).copy(),
        p=np.array([t.position for t in targets]),
        n=np.array([t.axis for t in targets]),
        cone=np.zeros(m),
    )
    rows = np.repeat(np.arange(m), len(seeds))
    q0 = np.tile(seeds, (m, 1))
    q = q0
    for weight in _AXIS_WEIGHTS_M:  # the position first, then the axis as close as it gets
        q, _, _ = solver.run(
            "axis", q, rows, goals, free=False, max_iterations=prm.max_iterations, weight=weight
        )
    kin = solver.kin
    out: list[tuple[float, float]] = []
    for i in range(m):
        best: tuple[float, float] | None = None
        for r in np.flatnonzero(rows == i):
            p = kin.position(q[r])
            aw = np.array(kin.data.oMf[kin.fid].rotation) @ solver.a
            ep = float(np.linalg.norm(p - goals.p[i]))
            ea = math.degrees(_angle(aw, goals.n[i]))
            key = (max(ep, prm.tol_m), ea)
            if best is None or key < (max(best[0], prm.tol_m), best[1]):
                best = (ep, ea)
        assert best is not None
        out.append(best)
    return out


# --------------------------------------------------------------------------------------------
# Public functions


def forward_pose(robot: Robot, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Tool rotation (3, 3) and position (3,) of one configuration (n_dof,), by pinocchio."""
    arr = np.asarray(q, dtype=float)
    if arr.shape != (robot.dof,) or not np.all(np.isfinite(arr)):
        raise IKError(f"q: expected {robot.dof} finite joint values", field="q")
    kin = _Kinematics(robot)
    p = kin.position(arr)
    return np.array(kin.data.oMf[kin.fid].rotation), p


def _check_params(params: PoseIKParams | None) -> PoseIKParams:
    if params is None:
        return PoseIKParams()
    if not isinstance(params, PoseIKParams):
        raise IKError(f"params must be PoseIKParams, got {type(params).__name__}", field="params")
    return params


def _check_target(t: Any, where: str) -> PoseTarget:
    if not isinstance(t, PoseTarget):
        raise IKError(f"{where} must be a PoseTarget, got {type(t).__name__}", field=where)
    return t


def solve_pose_ik(
    robot: Robot,
    target: PoseTarget,
    params: PoseIKParams | None = None,
    *,
    approach_axis: ApproachAxis = "z",
    seeds: npt.ArrayLike | None = None,
) -> PoseIKResult:
    """Every solution of one pose target, over its spin samples (see the module docstring).

    Parameters
    ----------
    robot
        The robot; the tool frame is ``robot.tool_frame``.
    target
        The pose target.
    params
        Solver parameters, default :class:`PoseIKParams()`.
    approach_axis
        The tool's approach axis: ``"x"``, ``"y"``, ``"z"`` (default) or a tool-frame vector.
    seeds
        (k, n_dof) preferred start configurations, tried first at every spin sample.

    Returns
    -------
    PoseIKResult
        Possibly without solutions; then its best errors say how close the solver came.
    """
    return _solve_all(robot, [_check_target(target, "target")], params, approach_axis, seeds)[0]


def _solve_all(
    robot: Robot,
    targets: Sequence[PoseTarget],
    params: PoseIKParams | None,
    approach_axis: ApproachAxis,
    seeds: npt.ArrayLike | None,
) -> list[PoseIKResult]:
    prm = _check_params(params)
    a, b = approach_vectors(approach_axis)
    solver = _Solver(robot, prm, a, b)
    preferred = _check_seeds(robot, seeds)
    if not targets:
        return []
    return _search(solver, targets, preferred)


def solve_poses(
    robot: Robot,
    targets: Sequence[PoseTarget],
    ids: Sequence[Any] | None = None,
    params: PoseIKParams | None = None,
    *,
    approach_axis: ApproachAxis = "z",
    seeds: npt.ArrayLike | None = None,
    index_offsets: Sequence[int] | None = None,
    raise_unreachable: bool = True,
) -> PosesIK:
    """Every solution of every pose target of a task, solved together (batched).

    Parameters
    ----------
    robot
        The robot.
    targets
        m pose targets.
    ids
        m point ids used in messages, default the indices.
    params
        Solver parameters, default :class:`PoseIKParams()`.
    approach_axis
        The tool's approach axis: ``"x"``, ``"y"``, ``"z"`` (default) or a tool-frame vector.
    seeds
        (k, n_dof) preferred start configurations (e.g. the task's start).
    index_offsets
        m indices to report for the points in errors, default ``0 .. m-1``.
    raise_unreachable
        Raise for points without any solution (default); otherwise return them empty.

    Returns
    -------
    PosesIK
        One :class:`PoseIKResult` per target.

    Raises
    ------
    IKError
        Malformed inputs, or (with ``raise_unreachable``) points with no solution at any spin
        sample: one error listing every such id with its best position and axis errors, and
        ``unreachable = [{"id", "index", "gap_m", "axis_error_deg"}, ...]``.
    """
    tlist = [_check_target(t, f"targets[{i}]") for i, t in enumerate(targets)]
    m = len(tlist)
    id_list: list[Any] = list(range(m)) if ids is None else list(ids)
    if len(id_list) != m:
        raise IKError(
            f"ids: got {len(id_list)} ids for {m} targets", field="ids", value=len(id_list)
        )
    index = list(range(m)) if index_offsets is None else [int(k) for k in index_offsets]
    if len(index) != m:
        raise IKError(
            f"index_offsets: got {len(index)} indices for {m} targets",
            field="index_offsets",
            value=len(index),
        )
    results = _solve_all(robot, tlist, params, approach_axis, seeds)
    bad = [i for i, r in enumerate(results) if not r.reachable]
    if bad and raise_unreachable:
        unreachable = [
            {
                "id": id_list[i],
                "index": index[i],
                "gap_m": float(results[i].best_position_error_m),
                "axis_error_deg": float(results[i].best_axis_error_deg),
            }
            for i in bad
        ]
        listing = "; ".join(
            f"{id_list[i]!r} (index {index[i]}): best position error "
            f"{_length(results[i].best_position_error_m)}, best axis error "
            f"{results[i].best_axis_error_deg:.3f}°"
            for i in bad
        )
        raise IKError(
            f"{len(bad)} of {m} pose targets cannot be reached within the joint limits of "
            f"{robot.name!r}: {listing}",
            unreachable=unreachable,
            field="targets",
            index=index[bad[0]],
            value=[id_list[i] for i in bad],
        )
    return PosesIK(ids=tuple(id_list), results=tuple(results))
