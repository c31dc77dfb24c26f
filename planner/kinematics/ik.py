"""Position inverse kinematics of the tool frame: all solutions of a task point, with branch labels.

A task point is the position (m, base frame) that the origin of the robot's tool frame must reach;
its orientation is free. :func:`solve_position_ik` finds all distinct joint configurations that put
the tool there within the joint limits, each with its branch label
(:mod:`planner.kinematics.branches`); :func:`solve_positions` does it for many points at once.
Choosing one configuration per point, and solving a whole task, is
:mod:`planner.kinematics.choice`'s.

Solver
------
Levenberg-Marquardt (damped least squares) on the tool position residual ``e = p* - p(q)``, in
joint coordinates (one number per active joint, as everywhere in the planner), with the position
rows of pinocchio's tool-frame Jacobian in ``LOCAL_WORLD_ALIGNED`` axes (its columns are d/dθ for
revolute and continuous joints alike). Each step is ``Δq = Jᵀ(JJᵀ + λI)⁻¹e`` with
``λ = μ‖e‖² + damping`` (Sugihara's error-scaled damping: strong far from the point, vanishing near
it, so the last steps are Gauss-Newton and converge quadratically). A step that does not reduce
``‖e‖`` is rejected and ``μ`` grows; accepted steps shrink it back (x4 and x0.25, down to 1;
:mod:`planner.kinematics.solver`). A run ends when ``‖e‖`` is below ``converge_tol_m``
(1e-10 m), when it stops improving (4 steps), or after ``max_iterations``; its end point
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

Solutions without limits are expanded into their in-limit copies and checked by pinocchio's
forward kinematics with :class:`~planner.kinematics.chain.Kinematics`, which also evaluates every
step here, one configuration at a time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planner.chunks import executor_workers, map_chunks
from planner.exceptions import IKError
from planner.kinematics.branches import BRANCH_LABELS, SHOULDER_LABELS, position_label
from planner.kinematics.chain import Kinematics
from planner.kinematics.solver import (
    MU_GROW,
    MU_MAX,
    POSITION_MU_MIN,
    POSITION_MU_SHRINK,
    POSITION_STALL_PATIENCE,
    STALL_RATIO,
    check_seeds,
)
from planner.params import params_as_dict, params_from_dict
from planner.types import FloatArray

if TYPE_CHECKING:
    import concurrent.futures as cf

    from planner.kinematics.robot import Robot

__all__ = [
    "IKParams",
    "IKResult",
    "IKSolution",
    "check_params",
    "solve_position_ik",
    "solve_positions",
]

_MAX_SOLUTIONS_3DOF = 4
PARALLEL_IK_MIN = 500
"""Fewest points that :func:`solve_positions` solves on a given executor (fewer: here)."""
IK_CHUNKS_PER_WORKER = 4
"""Chunks of points per worker of :func:`solve_positions` on an executor."""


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


# --------------------------------------------------------------------------------------------
# The solver


def _descend(
    kin: Kinematics, target: FloatArray, q0: FloatArray, params: IKParams, *, free: bool
) -> tuple[FloatArray, float, FloatArray]:
    """Levenberg-Marquardt from ``q0``.

    With ``free`` the joint limits are ignored (revolute joints are wrapped to (-π, π] at
    the end); otherwise every iterate is projected onto the limits, with an active set.

    Returns
    -------
    The best configuration, its tool position error (m) and its (3, n_dof) position Jacobian.
    """
    # Free: only prismatic joints are clamped (revolute ones are periodic). Box: all limits.
    lo = kin.free_lo if free else kin.lo
    hi = kin.free_hi if free else kin.hi
    clamped = kin.prismatic if free else kin.bounded
    q = np.clip(q0, lo, hi) if free else kin.project(q0)
    p, J6 = kin.jacobian(q)
    J = J6[:3]
    e = target - p
    err = math.sqrt(float(e @ e))
    mu = POSITION_MU_MIN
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
            qn = np.clip(q + dq, lo, hi) if free else kin.project(q + dq)
        else:
            qn = q + dq
        pn, J6n = kin.jacobian(qn)
        en = target - pn
        errn = math.sqrt(float(en @ en))
        if errn < err:
            stall = stall + 1 if errn > STALL_RATIO * err else 0
            q, J, e, err = qn, J6n[:3], en, errn
            mu = max(POSITION_MU_MIN, mu * POSITION_MU_SHRINK)
        else:
            stall += 1
            mu = min(MU_MAX, mu * MU_GROW)
        if stall >= POSITION_STALL_PATIENCE:
            break
    if free:
        q = kin.wrapped(q, kin.revolute)
    return q, err, J


def _sibling_seed(kin: Kinematics, rep: FloatArray, J: FloatArray) -> FloatArray | None:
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
    p0 = kin.position(rep)
    curv = (kin.position(rep + h * v) + kin.position(rep - h * v) - 2.0 * p0) / (h * h)
    c = float(u @ curv)
    if abs(c) < 1e-9:
        return None
    t = max(-math.pi, min(math.pi, -2.0 * sigma / c))
    return np.asarray(rep + t * v, dtype=float)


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
    params = check_params(params)
    target = np.asarray(position, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise IKError(
            f"position must be 3 finite numbers (m), got {np.ravel(target).tolist()!r}",
            field="position",
            value=np.ravel(target).tolist(),
        )
    kin = Kinematics(robot)
    starts = _seed_matrix(kin, params, check_seeds(robot, seeds))
    return _solve(kin, target, starts, params)


def solve_positions(
    robot: Robot,
    positions: npt.ArrayLike,
    params: IKParams | None = None,
    *,
    seeds: npt.ArrayLike | None = None,
    executor: cf.Executor | None = None,
) -> tuple[IKResult, ...]:
    """:func:`solve_position_ik` of many points, with one kinematics object and one seed draw.

    Parameters
    ----------
    robot
        The robot.
    positions
        (m, 3) targets of the tool frame's origin in the base frame, m.
    params
        Solver parameters, default :class:`IKParams()`.
    seeds
        (k, n_dof) preferred start configurations, tried first at every point.
    executor
        From :data:`PARALLEL_IK_MIN` points, solve chunks of them there
        (:data:`IK_CHUNKS_PER_WORKER` per worker; a chunk whose worker fails is solved here).
        The results are the same: every point's solve is a function of the point, the
        parameters and the seeds alone.

    Returns
    -------
    tuple[IKResult, ...]
        One result per point, in order: the same as :func:`solve_position_ik` of each point
        (the seeds are the same for every point).

    Raises
    ------
    IKError
        Malformed or non-finite ``positions`` (field ``"positions"``) or ``seeds``.
    """
    params = check_params(params)
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise IKError(
            f"positions: expected (m, 3) finite numbers (m), got shape {pts.shape}",
            field="positions",
        )
    if executor is not None and pts.shape[0] >= PARALLEL_IK_MIN:
        return _solve_on(executor, robot, pts, params, seeds)
    kin = Kinematics(robot)
    starts = _seed_matrix(kin, params, check_seeds(robot, seeds))
    return tuple(_solve(kin, pts[i], starts, params) for i in range(pts.shape[0]))


def _solve_on(
    executor: cf.Executor,
    robot: Robot,
    pts: FloatArray,
    params: IKParams,
    seeds: npt.ArrayLike | None,
) -> tuple[IKResult, ...]:
    """:func:`solve_positions` of ``pts`` (m, 3) in chunks on ``executor``."""
    n_chunks = IK_CHUNKS_PER_WORKER * executor_workers(executor)
    chunks = [c for c in np.array_split(pts, n_chunks) if len(c)]
    seed_rows = None if seeds is None else np.asarray(seeds, dtype=float)
    done = map_chunks(executor, _solve_chunk, chunks, robot, params, seed_rows, keep=(IKError,),
                      what=lambda c: f"the IK of {len(c)} points")  # fmt: skip
    return tuple(r for part in done for r in part)


def _solve_chunk(
    robot: Robot, params: IKParams, seeds: FloatArray | None, pts: FloatArray
) -> tuple[IKResult, ...]:
    """One chunk of :func:`_solve_on` (top-level: picklable)."""
    return solve_positions(robot, pts, params, seeds=seeds)


def check_params(params: IKParams | None) -> IKParams:
    """The parameters, :class:`IKParams()` for None.

    Raises
    ------
    IKError
        ``params`` is not an :class:`IKParams` (field ``"params"``).
    """
    if params is None:
        return IKParams()
    if not isinstance(params, IKParams):
        raise IKError(f"params must be IKParams, got {type(params).__name__}", field="params")
    return params


def _seed_matrix(kin: Kinematics, params: IKParams, preferred: FloatArray) -> FloatArray:
    """(k + n_seeds, n_dof): the preferred seeds, then uniform ones within the limits."""
    rng = np.random.default_rng(int(params.seed))
    lo = np.where(kin.bounded, kin.lo, -math.pi)
    hi = np.where(kin.bounded, kin.hi, math.pi)
    rand = lo + rng.random((int(params.n_seeds), kin.dof)) * (hi - lo)
    return np.vstack([np.asarray(preferred, dtype=float).reshape(-1, kin.dof), rand])


def _solve(kin: Kinematics, target: FloatArray, starts: FloatArray, params: IKParams) -> IKResult:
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
            q, err, J = _descend(kin, target, q0, params, free=True)
            if err > tol or any(kin.distance_inf(q, o, kin.revolute) < dtol for o, _ in reps):
                continue
            reps.append((q, J))
            if len(reps) >= cap:
                break
        if len(reps) < cap:
            # A solution near a fold singularity has a sibling just across it, with a thin basin
            # that random seeds miss: start once from each solution's second-order reflection.
            for rep, J in list(reps):
                q0 = _sibling_seed(kin, rep, J)
                if q0 is None:
                    continue
                q, err, Jq = _descend(kin, target, q0, params, free=True)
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
                q, err, _ = _descend(kin, target, kin.nearest_in_box(rep), params, free=False)
                residual = min(residual, err)
                if err <= tol:
                    add(q)
    if not found:
        # Redundant arms, and points out of reach: search within the limits.
        for q0 in starts:
            q, err, _ = _descend(kin, target, q0, params, free=False)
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
            labels[key] = position_label(kin, q)
        q.setflags(write=False)
        solutions.append(IKSolution(q=q, branch=labels[key], error_m=error))
    rank = {label: i for i, label in enumerate((*BRANCH_LABELS, *SHOULDER_LABELS))}
    solutions.sort(key=lambda s: (rank.get(s.branch, len(rank)), s.branch, tuple(s.q)))
    if solutions:
        residual = min(s.error_m for s in solutions)
    pos = target.copy()
    pos.setflags(write=False)
    return IKResult(position=pos, solutions=tuple(solutions), residual_m=float(residual))
