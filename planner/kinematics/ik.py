"""Position inverse kinematics of the tool frame: all solutions of a task point, with branch labels.

A task point is the position (m, base frame) that the origin of the robot's tool frame must reach;
its orientation is free. :func:`solve_position_ik` finds all distinct joint configurations that put
the tool there within the joint limits, :func:`choose_configurations` picks one per point (by
default on one consistent arm branch), and :func:`solve_points` does both for a whole task and
reports every unreachable point at once.

One concept in one module (about 1.1k lines): the solver, the branch labels and the choice policy
share the kinematics object and the solution records, and are read together.

Solver
------
Levenberg-Marquardt (damped least squares) on the tool position residual ``e = p* - p(q)``, in
joint coordinates (one number per active joint, as everywhere in the planner), with the position
rows of pinocchio's tool-frame Jacobian in ``LOCAL_WORLD_ALIGNED`` axes (its columns are d/dθ for
revolute and continuous joints alike). Each step is ``Δq = Jᵀ(JJᵀ + λI)⁻¹e`` with
``λ = μ‖e‖² + damping`` (Sugihara's error-scaled damping: strong far from the point, vanishing near
it, so the last steps are Gauss-Newton and converge quadratically). A step that does not reduce
``‖e‖`` is rejected and ``μ`` grows; accepted steps shrink it back. A run ends when ``‖e‖`` is below
``converge_tol_m`` (1e-10 m), when it stops improving, or after ``max_iterations``; its end point
is a solution when its error, checked again by forward kinematics, is at most ``tol_m`` and it lies
within the limits. Solutions closer than ``distinct_tol_rad`` in every joint (continuous joints
compared modulo 2π) are the same.

Runs start from deterministic seeds: the caller's preferred configurations first, then
``n_seeds`` configurations drawn uniformly within the limits by ``numpy.random.default_rng(seed)``,
the same for every point (so a point's solutions do not depend on the other points).

* ``dof <= 3``: the solutions are isolated points, so they are searched *without* limits (revolute
  joints taken modulo 2π: wide basins, no iterate stuck on a limit) and then intersected with the
  limits: every in-limit copy ``q_j + 2πk`` of each solution is kept (for UR arms, whose joints
  span ±2π, these are distinct configurations for a planner), the others dropped. A 3-joint arm
  has at most four position solutions modulo 2π (the classic quartic), so the search stops once
  four are found. A solution close to a fold singularity (arm nearly stretched or folded) has a
  sibling just across the fold whose basin is thin; when fewer than four were found each solution
  is also reflected across its fold to second order and solved from there. An out-of-limit
  solution at a singularity may lie on a continuum of solutions (tool on joint 1's axis) that
  enters the limits: it is followed into them by a limited run (below).
* Limited runs (redundant arms, and any point without a solution so far): every iterate is
  projected onto the limits — bounded joints clamped, continuous ones wrapped to (-π, π] — and the
  joints pressing on a limit are dropped from the step (an active set), so the run slides along
  the limit to the closest reachable position. Their smallest error is the point's
  ``residual_m``: how far out of reach it is.

Branch labels
-------------
For a 3-DOF arm each solution carries one of four labels, ``"front/elbow-up"``,
``"front/elbow-down"``, ``"back/elbow-up"``, ``"back/elbow-down"``, from a generic signature:

* *shoulder*: let ``a₁`` be joint 1's axis through its origin ``o₁`` and ``d`` the arm-plane
  direction that turns with joint 1, ``d = a₂ × a₁`` normalized (``a₂``: joint 2's axis; when it
  is parallel to ``a₁`` or joint 2 is prismatic, the x-axis of joint 1's frame projected
  perpendicular to ``a₁``). The tool is in *front* when ``((p - o₁) projected perpendicular to
  a₁) · d >= 0``, else at the *back* (over the back, or reaching behind the base).
* *elbow*: ``sign(det J) · shoulder sign``, with ``J`` the 3×3 position Jacobian. ``det J``
  changes sign across the shoulder singularity (tool on joint 1's axis) and across the elbow
  singularity (arm stretched or folded), so this product only flips at the latter. With
  ``d = a₂ × a₁`` it is the sign of the 2-link determinant of joints 2 and 3 in the arm plane.
  *Up* means positive.

On ``arm3`` these are the textbook branches: front/back is the waist facing the point or turned
half a turn from it, elbow-up is ``cos(elbow) > 0`` (the forearm bent the way it is in the
upright pose ``q = 0``), elbow-down ``cos(elbow) < 0``. For other arms the labels are the same
signature; their physical meaning depends on the URDF's axis directions. Labels are constant along
every continuous family of solutions that avoids singularities, which is what makes "stay on one
branch" meaningful. Arms with ``dof != 3`` get the shoulder part only (``"front"`` / ``"back"``),
and ``""`` when joint 1 is not revolute; their solutions are the distinct local solutions found
from the seeds (a redundant arm has infinitely many).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.robot import frame_id
from planner.params import params_as_dict, params_from_dict
from planner.types import BoolArray, FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "BRANCH_LABELS",
    "IKChoice",
    "IKParams",
    "IKResult",
    "IKSolution",
    "PointsIK",
    "branch_label",
    "branch_labels",
    "choose_configurations",
    "forward_position",
    "solve_points",
    "solve_position_ik",
]

logger = logging.getLogger(__name__)

BRANCH_LABELS: tuple[str, ...] = (
    "front/elbow-up",
    "front/elbow-down",
    "back/elbow-up",
    "back/elbow-down",
)
"""Branch labels of a 3-DOF arm, in the order solutions are sorted."""

_SHOULDER_LABELS: tuple[str, ...] = ("front", "back")
_POLICIES = ("consistent", "nearest", "branch:<label>")
_TWO_PI = 2.0 * math.pi
_MAX_SOLUTIONS_3DOF = 4
_STALL_PATIENCE = 4
_STALL_RATIO = 1.0 - 1e-6
_MU_MAX = 1e8


# --------------------------------------------------------------------------------------------
# Parameters and results


@dataclass(frozen=True, slots=True)
class IKParams:
    """Parameters of the position IK solver.

    Attributes
    ----------
    tol_m
        A configuration is a solution when its tool position is within this distance of the point,
        m.
    converge_tol_m
        A seed stops once its error is below this, m (well below ``tol_m``: the solutions are
        accurate to it unless the arm is near a singularity).
    n_seeds
        Number of random seeds per point (besides the caller's preferred ones). With the default,
        every closed-form in-limit solution of ``arm3`` was found at 12,000 random reachable points
        (four seed values); 16 seeds already miss a few.
    max_iterations
        Most Levenberg-Marquardt iterations per seed (including rejected steps).
    damping
        Constant term of the damping ``λ = μ‖e‖² + damping``, m² (keeps steps bounded at
        singularities).
    distinct_tol_rad
        Solutions closer than this in every joint are the same, rad (m for prismatic joints);
        continuous joints are compared modulo 2π.
    seed
        Seed of the ``numpy.random.Generator`` that draws the seeds.
    """

    tol_m: float = 1e-6
    converge_tol_m: float = 1e-10
    n_seeds: int = 24
    max_iterations: int = 100
    damping: float = 1e-12
    distinct_tol_rad: float = 1e-3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("tol_m", "converge_tol_m", "distinct_tol_rad"):
            _check_real(name, getattr(self, name), positive=True)
        _check_real("damping", self.damping, positive=False)
        if self.converge_tol_m > self.tol_m:
            raise IKError(
                f"IKParams.converge_tol_m = {self.converge_tol_m!r} must not exceed "
                f"tol_m = {self.tol_m!r}",
                field="converge_tol_m",
                value=self.converge_tol_m,
            )
        for name, low in (("n_seeds", 1), ("max_iterations", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise IKError(
                    f"IKParams.{name} must be an integer >= {low}, got {value!r}",
                    field=name,
                    value=value,
                )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> IKParams:
        """Build from a mapping of field names (e.g. a parsed TOML/JSON table).

        Read by :func:`planner.params.params_from_dict`, like every parameter class.

        Raises
        ------
        IKError
            ``data`` is not a mapping, a key is unknown (naming it and the allowed names), or a
            value is invalid (naming the field and the value).
        """
        return params_from_dict(cls, data, error=IKError)

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)


def _check_real(name: str, value: Any, *, positive: bool) -> None:
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > 0.0 if positive else v >= 0.0)
    if not ok:
        what = "a finite number > 0" if positive else "a finite number >= 0"
        raise IKError(f"IKParams.{name} must be {what}, got {value!r}", field=name, value=value)


@dataclass(frozen=True, slots=True, eq=False)
class IKSolution:
    """One joint configuration that puts the tool on the point.

    Attributes
    ----------
    q
        (n_dof,) joint coordinates, rad or m, within the limits (continuous joints in (-π, π]).
    branch
        Branch label (see the module docstring), ``""`` if not computable.
    error_m
        Distance of the tool from the point, m.
    """

    q: FloatArray
    branch: str
    error_m: float


@dataclass(frozen=True, slots=True, eq=False)
class IKResult:
    """All distinct solutions found for one point.

    Attributes
    ----------
    position
        (3,) the point, m (base frame).
    solutions
        Sorted by branch (in :data:`BRANCH_LABELS` order) then by joint values; empty when the
        point is out of reach.
    residual_m
        Smallest tool position error reached within the limits, m: that of the best solution when
        there are solutions, otherwise how far out of reach the point is.
    """

    position: FloatArray
    solutions: tuple[IKSolution, ...]
    residual_m: float

    @property
    def reachable(self) -> bool:
        """True when there is at least one solution."""
        return bool(self.solutions)

    @property
    def branches(self) -> tuple[str, ...]:
        """The distinct branch labels among the solutions, in sorted order."""
        return tuple(dict.fromkeys(s.branch for s in self.solutions))


@dataclass(frozen=True, slots=True, eq=False)
class IKChoice:
    """The configuration chosen for one point.

    Attributes
    ----------
    q
        (n_dof,) joint coordinates, rad or m.
    branch
        Its branch label.
    n_solutions
        How many solutions the point has.
    index
        Index of the chosen solution in :attr:`IKResult.solutions`.
    fallback
        True when the point lacks the wanted branch and its nearest solution was taken instead.
    error_m
        Distance of the tool from the point, m.
    all_q
        The q of every solution of the point, in :attr:`IKResult.solutions` order.
    """

    q: FloatArray
    branch: str
    n_solutions: int
    index: int
    fallback: bool
    error_m: float
    all_q: tuple[FloatArray, ...] = field(default=(), repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class PointsIK(Sequence[IKChoice]):
    """IK of a whole task: a sequence of :class:`IKChoice` (one per point) with the full results.

    Attributes
    ----------
    ids
        The point ids, in input order.
    choices
        The chosen configuration of each point.
    results
        Every solution of each point.
    """

    ids: tuple[Any, ...]
    choices: tuple[IKChoice, ...]
    results: tuple[IKResult, ...]

    @property
    def q(self) -> FloatArray:
        """(m, n_dof) the chosen configurations."""
        return np.array([c.q for c in self.choices], dtype=float)

    @property
    def n_fallback(self) -> int:
        """Number of points that did not get the wanted branch."""
        return sum(c.fallback for c in self.choices)

    def __len__(self) -> int:
        return len(self.choices)

    @overload
    def __getitem__(self, index: int) -> IKChoice: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[IKChoice]: ...

    def __getitem__(self, index: int | slice) -> IKChoice | Sequence[IKChoice]:
        return self.choices[index]

    def __iter__(self) -> Iterator[IKChoice]:
        return iter(self.choices)


# --------------------------------------------------------------------------------------------
# Kinematics


def _wrap(x: FloatArray) -> FloatArray:
    """Angles wrapped to (-π, π]."""
    return np.asarray(math.pi - np.mod(math.pi - x, _TWO_PI), dtype=float)


class _Kinematics:
    """One robot's tool-position kinematics on one private ``pinocchio.Data`` (not thread-safe)."""

    __slots__ = (
        "_cont_idx",
        "_cos_idx",
        "_lin_idx",
        "_lin_q_idx",
        "_sin_idx",
        "bounded",
        "cont",
        "data",
        "dof",
        "fid",
        "fk",
        "free_hi",
        "free_lo",
        "hi",
        "jac",
        "jid1",
        "lo",
        "lwa",
        "model",
        "nq",
        "prismatic",
        "rev_bounded",
        "revolute",
        "ufp",
    )

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self.model = robot.model
        self.data = self.model.createData()
        self.fid = frame_id(self.model, robot.tool_frame)
        self.lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.jac = pin.computeFrameJacobian
        self.fk = pin.forwardKinematics
        self.ufp = pin.updateFramePlacement
        self.dof = n = robot.dof
        self.nq = int(self.model.nq)
        self.lo = np.asarray(robot.q_lower, dtype=float)
        self.hi = np.asarray(robot.q_upper, dtype=float)
        self.cont: BoolArray = np.asarray(robot.continuous, dtype=bool)
        self.revolute = np.array(
            [t in ("revolute", "continuous") for t in robot.joint_types], dtype=bool
        )
        self.rev_bounded = self.revolute & ~self.cont
        self.prismatic = ~self.revolute
        self.bounded = ~self.cont
        self.free_lo = np.where(self.revolute, -np.inf, self.lo)
        self.free_hi = np.where(self.revolute, np.inf, self.hi)
        # Layout of pinocchio's q: (cos, sin) for continuous joints, in joint order.
        cos_idx, sin_idx, lin_idx, lin_q_idx, cont_idx = [], [], [], [], []
        k = 0
        for j in range(n):
            if self.cont[j]:
                cont_idx.append(j)
                cos_idx.append(k)
                sin_idx.append(k + 1)
                k += 2
            else:
                lin_idx.append(j)
                lin_q_idx.append(k)
                k += 1
        self._cos_idx = np.array(cos_idx, dtype=np.int64)
        self._sin_idx = np.array(sin_idx, dtype=np.int64)
        self._lin_idx = np.array(lin_idx, dtype=np.int64)
        self._lin_q_idx = np.array(lin_q_idx, dtype=np.int64)
        self._cont_idx = np.array(cont_idx, dtype=np.int64)
        # The joint whose velocity is column 0 of the Jacobian ("joint 1").
        self.jid1 = next(j for j in range(1, self.model.njoints) if self.model.joints[j].idx_v == 0)

    # -- coordinates

    def pin_q(self, q: FloatArray) -> FloatArray:
        """(nq,) pinocchio configuration of (n_dof,) joint coordinates."""
        if not self._cont_idx.size:
            return q
        out = np.empty(self.nq)
        out[self._lin_q_idx] = q[self._lin_idx]
        c = q[self._cont_idx]
        out[self._cos_idx] = np.cos(c)
        out[self._sin_idx] = np.sin(c)
        return out

    def wrapped(self, q: FloatArray, mask: BoolArray) -> FloatArray:
        """A copy of q with the joints of ``mask`` wrapped to (-π, π]."""
        out = np.array(q, dtype=float)
        if mask.any():
            out[..., mask] = _wrap(out[..., mask])
        return out

    def project(self, q: FloatArray) -> FloatArray:
        """Clamp bounded joints to their limits and wrap continuous ones to (-π, π]."""
        return self.wrapped(np.clip(q, self.lo, self.hi), self.cont)

    def distance_inf(self, a: FloatArray, b: FloatArray, mask: BoolArray) -> float:
        """Largest joint difference, the joints of ``mask`` compared modulo 2π."""
        return float(np.max(np.abs(self.wrapped(a - b, mask))))

    def copies(self, rep: FloatArray) -> list[FloatArray]:
        """Every in-limit copy ``rep + 2πk`` of a solution found without limits.

        ``rep`` has its revolute joints in (-π, π]; continuous joints stay there, bounded revolute
        joints take every shift by whole turns that lies within their limits, prismatic joints
        must lie within theirs. Empty when no copy is within the limits.
        """
        eps = 1e-12
        options: list[list[float]] = []
        for j in range(self.dof):
            v = float(rep[j])
            lo, hi = float(self.lo[j]), float(self.hi[j])
            if self.cont[j]:
                options.append([v])
            elif self.revolute[j]:
                k_lo = math.ceil((lo - v) / _TWO_PI - eps)
                k_hi = math.floor((hi - v) / _TWO_PI + eps)
                vals = [min(max(v + _TWO_PI * k, lo), hi) for k in range(k_lo, k_hi + 1)]
                if not vals:
                    return []
                options.append(vals)
            else:
                if v < lo - eps or v > hi + eps:
                    return []
                options.append([min(max(v, lo), hi)])
        return [np.array(c, dtype=float) for c in itertools.product(*options)]

    def nearest_in_box(self, rep: FloatArray) -> FloatArray:
        """The point of the limit box nearest ``rep``, bounded revolute joints shifted by turns."""
        q = np.array(rep, dtype=float)
        for j in np.flatnonzero(self.rev_bounded):
            mid = 0.5 * (self.lo[j] + self.hi[j])
            q[j] += _TWO_PI * round((mid - q[j]) / _TWO_PI)
        return self.project(q)

    def sibling_seed(self, rep: FloatArray, J: FloatArray) -> FloatArray | None:
        """The reflection of a solution across its nearest fold singularity, to second order.

        Along the smallest right singular vector ``v`` of the position Jacobian (``J v = σ u``),
        ``u · (p(rep + t v) - p(rep)) ≈ σ t + c t² / 2`` with ``c = u · ∂²p/∂v²`` (central finite
        difference), which vanishes again at ``t = -2σ / c``: the sibling solution on the other
        side of the fold. None when the curvature is negligible.
        """
        U, S, Vt = np.linalg.svd(J)
        k = len(S) - 1
        v, u, sigma = Vt[k], U[:, k], float(S[k])
        h = 1e-3
        p0 = self.position(rep)
        curv = (self.position(rep + h * v) + self.position(rep - h * v) - 2.0 * p0) / (h * h)
        c = float(u @ curv)
        if abs(c) < 1e-9:
            return None
        t = max(-math.pi, min(math.pi, -2.0 * sigma / c))
        return np.asarray(rep + t * v, dtype=float)

    # -- kinematics

    def position(self, q: FloatArray) -> FloatArray:
        """(3,) tool position, m."""
        self.fk(self.model, self.data, self.pin_q(q))
        return np.array(self.ufp(self.model, self.data, self.fid).translation)

    def jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tool position (3,) and the (6, n_dof) frame Jacobian in LOCAL_WORLD_ALIGNED axes."""
        J6 = self.jac(self.model, self.data, self.pin_q(q), self.fid, self.lwa)
        return np.array(self.data.oMf[self.fid].translation), J6

    def label(self, q: FloatArray) -> str:
        """Branch label of a configuration (see the module docstring)."""
        if not self.revolute[0]:
            return ""
        p, J6 = self.jacobian(q)
        a1 = J6[3:, 0]
        if abs(float(a1 @ a1) - 1.0) > 1e-6:  # joint 1 does not move the tool
            return ""
        d = np.cross(J6[3:, 1], a1) if self.dof >= 2 else np.zeros(3)
        if float(np.linalg.norm(d)) < 1e-6:
            rot = self.data.oMi[self.jid1].rotation
            for col in (0, 1):
                d = rot[:, col] - float(rot[:, col] @ a1) * a1
                if float(np.linalg.norm(d)) >= 1e-6:
                    break
        # The component of p - o₁ along a₁ is orthogonal to d: no explicit projection needed.
        s = float((p - self.data.oMi[self.jid1].translation) @ d)
        front = s >= 0.0
        shoulder = "front" if front else "back"
        if self.dof != 3:
            return shoulder
        up = (float(np.linalg.det(J6[:3, :3])) >= 0.0) == front
        return f"{shoulder}/elbow-{'up' if up else 'down'}"

    # -- solver

    def descend(
        self, target: FloatArray, q0: FloatArray, params: IKParams, *, free: bool
    ) -> tuple[FloatArray, float, FloatArray]:
        """Levenberg-Marquardt from ``q0``.

        With ``free`` the joint limits are ignored (revolute joints are wrapped to (-π, π] at
        the end); otherwise every iterate is projected onto the limits, with an active set.

        Returns
        -------
        The best configuration, its tool position error (m) and its (3, n_dof) position Jacobian.
        """
        # Free: only prismatic joints are clamped (revolute ones are periodic). Box: all limits.
        lo = self.free_lo if free else self.lo
        hi = self.free_hi if free else self.hi
        clamped = self.prismatic if free else self.bounded
        q = np.clip(q0, lo, hi) if free else self.project(q0)
        p, J6 = self.jacobian(q)
        J = J6[:3]
        e = target - p
        err = math.sqrt(float(e @ e))
        mu = 1.0
        stall = 0
        damping = params.damping
        conv = params.converge_tol_m
        check_active = bool(clamped.any())
        for _ in range(params.max_iterations):
            if err <= conv:
                break
            lam = mu * err * err + damping
            dq = _step(J, e, lam)
            if check_active:
                # Active set: drop the joints that press on a limit, then re-solve.
                pressing = clamped & (((q <= lo) & (dq < 0.0)) | ((q >= hi) & (dq > 0.0)))
                if pressing.any():
                    Jf = J.copy()
                    Jf[:, pressing] = 0.0
                    dq = _step(Jf, e, lam)
                    dq[pressing] = 0.0
                qn = np.clip(q + dq, lo, hi) if free else self.project(q + dq)
            else:
                qn = q + dq
            pn, J6n = self.jacobian(qn)
            en = target - pn
            errn = math.sqrt(float(en @ en))
            if errn < err:
                stall = stall + 1 if errn > _STALL_RATIO * err else 0
                q, J, e, err = qn, J6n[:3], en, errn
                mu = max(1.0, mu * 0.25)
            else:
                stall += 1
                mu = min(_MU_MAX, mu * 4.0)
            if stall >= _STALL_PATIENCE:
                break
        if free:
            q = self.wrapped(q, self.revolute)
        return q, err, J


def _step(J: FloatArray, e: FloatArray, lam: float) -> FloatArray:
    """Damped least-squares step ``Jᵀ(JJᵀ + λI)⁻¹e`` (= ``(JᵀJ + λI)⁻¹Jᵀe``)."""
    if J.shape[1] < 3:
        n = J.shape[1]
        return np.asarray(np.linalg.solve(J.T @ J + lam * np.eye(n), J.T @ e), dtype=float)
    # The 3×3 symmetric positive definite system, solved by its adjugate in plain floats
    # (several times faster than numpy.linalg.solve at this size).
    (a, b, c), (_, d, f), (_, _, g) = (J @ J.T).tolist()
    a += lam
    d += lam
    g += lam
    x, y, z = e.tolist()
    A = d * g - f * f
    B = c * f - b * g
    C = b * f - c * d
    det = a * A + b * B + c * C
    D = a * g - c * c
    E = b * c - a * f
    F = a * d - b * b
    w = np.array((A * x + B * y + C * z, B * x + D * y + E * z, C * x + E * y + F * z)) / det
    return np.asarray(w @ J, dtype=float)


# --------------------------------------------------------------------------------------------
# Public functions


def forward_position(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    """Tool position for one or many configurations.

    Parameters
    ----------
    robot
        The robot; the tool point is the origin of ``robot.tool_frame``.
    q
        (n_dof,) or (m, n_dof) joint coordinates, rad or m.

    Returns
    -------
    (3,) or (m, 3) tool positions in the base frame, m.

    Raises
    ------
    IKError
        ``q`` has the wrong shape or a non-finite value (field ``"q"``).
    """
    arr = np.asarray(q, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != robot.dof:
        raise IKError(
            f"q: expected shape ({robot.dof},) or (m, {robot.dof}), got {arr.shape}", field="q"
        )
    if not np.all(np.isfinite(arr)):
        raise IKError("q contains a non-finite value", field="q", value=arr.tolist())
    kin = _Kinematics(robot)
    if arr.ndim == 1:
        return kin.position(arr)
    out = np.empty((arr.shape[0], 3))
    for i, row in enumerate(arr):
        out[i] = kin.position(row)
    return out


def branch_labels(robot: Robot) -> tuple[str, ...]:
    """Labels :func:`solve_position_ik` can give this robot's solutions (``("",)`` if none)."""
    if not robot.joint_types or robot.joint_types[0] not in ("revolute", "continuous"):
        return ("",)
    return BRANCH_LABELS if robot.dof == 3 else _SHOULDER_LABELS


def branch_label(robot: Robot, q: npt.ArrayLike) -> str:
    """Branch label of a configuration (see the module docstring).

    Parameters
    ----------
    robot
        The robot.
    q
        (n_dof,) joint coordinates, rad or m (need not be within the limits).
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (robot.dof,) or not np.all(np.isfinite(arr)):
        raise IKError(
            f"q: expected {robot.dof} finite joint values, got {arr.tolist()!r}",
            field="q",
            value=arr.tolist(),
        )
    return _Kinematics(robot).label(arr)


def solve_position_ik(
    robot: Robot,
    position: npt.ArrayLike,
    params: IKParams | None = None,
    *,
    seeds: npt.ArrayLike | None = None,
) -> IKResult:
    """All distinct joint configurations that put the tool origin at ``position``.

    Parameters
    ----------
    robot
        The robot.
    position
        (3,) target of the tool frame's origin in the base frame, m.
    params
        Solver parameters, default :class:`IKParams()`.
    seeds
        (k, n_dof) preferred start configurations (e.g. the task's start), tried before the random
        seeds; values outside the limits are clamped.

    Returns
    -------
    IKResult
        Possibly without solutions; then ``residual_m`` says how far out of reach the point is.

    Raises
    ------
    IKError
        A non-finite or malformed ``position`` (field ``"position"``) or ``seeds``.
    """
    params = _check_params(params)
    target = np.asarray(position, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise IKError(
            f"position must be 3 finite numbers (m), got {np.ravel(target).tolist()!r}",
            field="position",
            value=np.ravel(target).tolist(),
        )
    kin = _Kinematics(robot)
    starts = _seed_matrix(kin, params, _check_seeds(robot, seeds))
    return _solve(kin, target, starts, params)


def _check_params(params: IKParams | None) -> IKParams:
    if params is None:
        return IKParams()
    if not isinstance(params, IKParams):
        raise IKError(f"params must be IKParams, got {type(params).__name__}", field="params")
    return params


def _check_seeds(robot: Robot, seeds: npt.ArrayLike | None) -> FloatArray:
    if seeds is None:
        return np.empty((0, robot.dof))
    arr = np.asarray(seeds, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != robot.dof or not np.all(np.isfinite(arr)):
        raise IKError(
            f"seeds must be (k, {robot.dof}) finite joint values, got shape {arr.shape}",
            field="seeds",
        )
    return arr


def _seed_matrix(kin: _Kinematics, params: IKParams, preferred: FloatArray) -> FloatArray:
    """(k + n_seeds, n_dof): the preferred seeds, then uniform ones within the limits."""
    rng = np.random.default_rng(int(params.seed))
    lo = np.where(kin.bounded, kin.lo, -math.pi)
    hi = np.where(kin.bounded, kin.hi, math.pi)
    rand = lo + rng.random((int(params.n_seeds), kin.dof)) * (hi - lo)
    return np.vstack([np.asarray(preferred, dtype=float).reshape(-1, kin.dof), rand])


def _solve(kin: _Kinematics, target: FloatArray, starts: FloatArray, params: IKParams) -> IKResult:
    """All distinct solutions of one point (see the module docstring for the method)."""
    tol, dtol = params.tol_m, params.distinct_tol_rad
    found: list[FloatArray] = []  # in-limit solutions
    residual = math.inf  # smallest error of any in-limit end point

    def add(q: FloatArray) -> bool:
        if any(kin.distance_inf(q, o, kin.cont) < dtol for o in found):
            return False
        found.append(q)
        return True

    if kin.dof <= 3:
        # Isolated solutions: find them without limits (wide basins, at most four modulo 2π for
        # three joints), then keep the in-limit copies.
        cap = _MAX_SOLUTIONS_3DOF if kin.dof == 3 else math.inf
        reps: list[tuple[FloatArray, FloatArray]] = []
        for q0 in starts:
            q, err, J = kin.descend(target, q0, params, free=True)
            if err > tol or any(kin.distance_inf(q, o, kin.revolute) < dtol for o, _ in reps):
                continue
            reps.append((q, J))
            if len(reps) >= cap:
                break
        if len(reps) < cap:
            # A solution near a fold singularity has a sibling just across it, with a thin basin
            # that random seeds miss: start once from each solution's second-order reflection.
            for rep, J in list(reps):
                q0 = kin.sibling_seed(rep, J)
                if q0 is None:
                    continue
                q, err, Jq = kin.descend(target, q0, params, free=True)
                if err <= tol and all(
                    kin.distance_inf(q, o, kin.revolute) >= dtol for o, _ in reps
                ):
                    reps.append((q, Jq))
                if len(reps) >= cap:
                    break
        for rep, J in reps:
            copies = kin.copies(rep)
            for q in copies:
                add(q)
            sv = np.linalg.svd(J, compute_uv=False)
            if not copies and sv[-1] <= 1e-6 * max(float(sv[0]), 1e-300):
                # A singular solution outside the limits may lie on a continuum of solutions
                # (e.g. the tool on joint 1's axis) that enters them: slide along it.
                q, err, _ = kin.descend(target, kin.nearest_in_box(rep), params, free=False)
                residual = min(residual, err)
                if err <= tol:
                    add(q)
    if not found:
        # Redundant arms, and points out of reach: search within the limits.
        for q0 in starts:
            q, err, _ = kin.descend(target, q0, params, free=False)
            residual = min(residual, err)
            if err <= tol:
                add(q)
    solutions: list[IKSolution] = []
    labels: dict[tuple[float, ...], str] = {}
    for q in found:
        if not (np.all(q >= kin.lo) and np.all(q <= kin.hi)):
            continue
        error = float(np.linalg.norm(kin.position(q) - target))
        if error > tol:
            continue
        key = tuple(np.round(kin.wrapped(q, kin.revolute), 9))
        if key not in labels:
            labels[key] = kin.label(q)
        q.setflags(write=False)
        solutions.append(IKSolution(q=q, branch=labels[key], error_m=error))
    rank = {label: i for i, label in enumerate((*BRANCH_LABELS, *_SHOULDER_LABELS))}
    solutions.sort(key=lambda s: (rank.get(s.branch, len(rank)), s.branch, tuple(s.q)))
    if solutions:
        residual = min(s.error_m for s in solutions)
    pos = target.copy()
    pos.setflags(write=False)
    return IKResult(position=pos, solutions=tuple(solutions), residual_m=float(residual))


# --------------------------------------------------------------------------------------------
# Choosing one configuration per point


def choose_configurations(
    robot: Robot,
    results: Sequence[IKResult],
    *,
    start_q: npt.ArrayLike | None = None,
    policy: str = "consistent",
) -> list[IKChoice]:
    """Pick one solution per point.

    Distances are Euclidean in joint space, with continuous joints compared modulo 2π (whole-turn
    copies of bounded revolute joints are distinct configurations and compared as they are).

    Parameters
    ----------
    robot
        The robot the results belong to.
    results
        One :class:`IKResult` per point, each with at least one solution.
    start_q
        (n_dof,) the configuration the task starts from, if known. Without it the reference
        configuration is the middle of the joint ranges (0 for continuous joints).
    policy
        ``"consistent"`` (default): every point on one branch — the branch of ``start_q`` (from
        its own Jacobian) if given and labelled, else the branch available at the most points,
        ties broken by the smallest total joint distance of the branch's solutions to
        ``start_q`` (or to the branch's solution at the first point that has it), then by label
        order; within the branch, the solution nearest ``start_q`` (or that first solution).
        ``"nearest"``: the solution nearest the reference, per point. ``"branch:<label>"``: the
        given branch, nearest the reference. A point lacking the wanted branch gets its nearest
        solution, marked ``fallback=True``.

    Returns
    -------
    list[IKChoice]
        One per result, in order.

    Raises
    ------
    IKError
        An unknown policy or branch label (field ``"policy"``), or a result without solutions.
    RobotModelError
        ``start_q`` is malformed or outside the limits.
    """
    forced = _check_policy(robot, policy)
    kin = _Kinematics(robot)
    start = (
        None
        if start_q is None
        else robot.check_configuration(np.asarray(start_q, dtype=float), field="start_q")
    )
    for i, res in enumerate(results):
        if not res.solutions:
            raise IKError(
                f"point {i} has no IK solution (residual {res.residual_m:.6g} m)",
                field=f"results[{i}]",
                index=i,
                unreachable=[{"id": i, "index": i, "gap_m": float(res.residual_m)}],
            )
    if not results:
        return []
    # Reference configuration: the start, or the middle of the ranges (0 for unbounded joints).
    ref = start if start is not None else np.where(kin.bounded, 0.5 * (kin.lo + kin.hi), 0.0)

    def dist(a: FloatArray, b: FloatArray) -> float:
        return float(np.linalg.norm(kin.wrapped(a - b, kin.cont)))

    def nearest(res: IKResult, target: FloatArray, branch: str | None) -> int | None:
        best, best_d = None, math.inf
        for k, s in enumerate(res.solutions):
            if branch is not None and s.branch != branch:
                continue
            dk = dist(s.q, target)
            if dk < best_d - 1e-12:
                best, best_d = k, dk
        return best

    if policy == "nearest":
        return [_choice(res, _must(nearest(res, ref, None)), False) for res in results]

    if forced is not None:
        wanted: str = forced
    elif start is not None and kin.label(start) != "":
        wanted = kin.label(start)
        if wanted not in _present(results):
            logger.info("no task point has the start configuration's branch %r", wanted)
    else:
        wanted = _majority_branch(results, ref, start is not None, nearest, dist)

    branch_ref = ref if start is not None else _first_in_branch(results, ref, wanted, nearest)
    out = []
    for res in results:
        k = nearest(res, branch_ref, wanted)
        if k is None:
            out.append(_choice(res, _must(nearest(res, branch_ref, None)), True))
        else:
            out.append(_choice(res, k, False))
    return out


def _must(k: int | None) -> int:
    assert k is not None  # every result has a solution
    return k


def _present(results: Sequence[IKResult]) -> set[str]:
    return {s.branch for res in results for s in res.solutions}


def _first_in_branch(
    results: Sequence[IKResult],
    ref: FloatArray,
    branch: str,
    nearest: Callable[[IKResult, FloatArray, str | None], int | None],
) -> FloatArray:
    """The solution of ``branch`` nearest ``ref`` at the first point that has the branch."""
    for res in results:
        k = nearest(res, ref, branch)
        if k is not None:
            return res.solutions[k].q
    return ref


def _majority_branch(
    results: Sequence[IKResult],
    ref: FloatArray,
    from_start: bool,
    nearest: Callable[[IKResult, FloatArray, str | None], int | None],
    dist: Callable[[FloatArray, FloatArray], float],
) -> str:
    """The branch at the most points; ties by total joint distance, then label order.

    The distance of a branch is the sum over its points of the distance of its solution nearest
    to ``ref`` (the start) or, without a start, to the branch's solution at its first point.
    """
    rank = {label: i for i, label in enumerate((*BRANCH_LABELS, *_SHOULDER_LABELS))}
    counts: dict[str, int] = {}
    for res in results:
        for label in res.branches:
            counts[label] = counts.get(label, 0) + 1
    top = max(counts.values())
    tied = [b for b, c in counts.items() if c == top]
    if len(tied) == 1:
        return tied[0]
    scored = []
    for b in tied:
        b_ref = ref if from_start else _first_in_branch(results, ref, b, nearest)
        total = 0.0
        for res in results:
            k = nearest(res, b_ref, b)
            if k is not None:
                total += dist(res.solutions[k].q, b_ref)
        scored.append((total, rank.get(b, len(rank)), b))
    return min(scored)[2]


def _choice(res: IKResult, k: int, fallback: bool) -> IKChoice:
    s = res.solutions[k]
    return IKChoice(
        q=s.q,
        branch=s.branch,
        n_solutions=len(res.solutions),
        index=k,
        fallback=fallback,
        error_m=s.error_m,
        all_q=tuple(x.q for x in res.solutions),
    )


def _check_policy(robot: Robot, policy: Any) -> str | None:
    """The forced label of a ``branch:<label>`` policy, None for the others."""
    if isinstance(policy, str):
        if policy in ("consistent", "nearest"):
            return None
        if policy.startswith("branch:"):
            label = policy[len("branch:") :]
            allowed = branch_labels(robot)
            if label in allowed:
                return label
            raise IKError(
                f"policy {policy!r}: unknown branch label {label!r} for robot {robot.name!r}; "
                f"expected one of {', '.join(repr(a) for a in allowed)}",
                field="policy",
                value=policy,
            )
    raise IKError(
        f"unknown IK policy {policy!r}; expected one of {', '.join(_POLICIES)}",
        field="policy",
        value=policy,
    )


def solve_points(
    robot: Robot,
    positions: npt.ArrayLike,
    ids: Sequence[Any] | None = None,
    params: IKParams | None = None,
    *,
    start_q: npt.ArrayLike | None = None,
    policy: str = "consistent",
    index_offsets: Sequence[int] | None = None,
) -> PointsIK:
    """Solve the IK of every task point and choose one configuration per point.

    Parameters
    ----------
    robot
        The robot.
    positions
        (m, 3) task points in the base frame, m.
    ids
        m point ids used in messages, default the indices.
    params
        Solver parameters, default :class:`IKParams()`.
    start_q
        (n_dof,) start configuration: tried first as a seed at every point and used by the policy.
    policy
        See :func:`choose_configurations`.
    index_offsets
        m indices to report for the points in errors (e.g. their indices in a larger task),
        default ``0 .. m-1``.

    Returns
    -------
    PointsIK
        A sequence of :class:`IKChoice` (one per point) that also holds every :class:`IKResult`.

    Raises
    ------
    IKError
        A non-finite position (naming the id, index and value), malformed inputs, a bad policy,
        or unreachable points: one error whose message lists every unreachable id with how far out
        of reach it is, and ``unreachable = [{"id", "index", "gap_m"}, ...]``.
    RobotModelError
        ``start_q`` is malformed or outside the limits.
    """
    params = _check_params(params)
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise IKError(f"positions: expected shape (m, 3), got {pts.shape}", field="positions")
    m = pts.shape[0]
    id_list: list[Any] = list(range(m)) if ids is None else list(ids)
    if len(id_list) != m:
        raise IKError(
            f"ids: got {len(id_list)} ids for {m} positions", field="ids", value=len(id_list)
        )
    index = list(range(m)) if index_offsets is None else [int(k) for k in index_offsets]
    if len(index) != m:
        raise IKError(
            f"index_offsets: got {len(index)} indices for {m} positions",
            field="index_offsets",
            value=len(index),
        )
    for i in range(m):
        if not np.all(np.isfinite(pts[i])):
            raise IKError(
                f"positions[{index[i]}] (point {id_list[i]!r}) is not finite: {pts[i].tolist()!r}",
                field=f"positions[{index[i]}]",
                index=index[i],
                value=pts[i].tolist(),
            )
    _check_policy(robot, policy)
    start = (
        None
        if start_q is None
        else robot.check_configuration(np.asarray(start_q, dtype=float), field="start_q")
    )
    kin = _Kinematics(robot)
    preferred = np.empty((0, robot.dof)) if start is None else start[None, :]
    starts = _seed_matrix(kin, params, preferred)
    results = tuple(_solve(kin, pts[i], starts, params) for i in range(m))
    bad = [i for i, res in enumerate(results) if not res.solutions]
    if bad:
        unreachable = [
            {"id": id_list[i], "index": index[i], "gap_m": float(results[i].residual_m)}
            for i in bad
        ]
        listing = "; ".join(
            f"{id_list[i]!r} (index {index[i]}) is {_length(results[i].residual_m)} out of reach"
            for i in bad
        )
        raise IKError(
            f"{len(bad)} of {m} task points cannot be reached within the joint limits of "
            f"{robot.name!r}: {listing}",
            unreachable=unreachable,
            field="positions",
            index=index[bad[0]],
            value=[id_list[i] for i in bad],
        )
    choices = choose_configurations(robot, results, start_q=start, policy=policy)
    return PointsIK(ids=tuple(id_list), choices=tuple(choices), results=results)


def _length(x_m: float) -> str:
    """A distance in mm below 1 m, else in m."""
    return f"{x_m * 1e3:.3f} mm" if x_m < 1.0 else f"{x_m:.4f} m"
