"""Time-optimal timing of a joint path with TOPP-RA, verified against the limits.

Two entry points share one discretization:

* :class:`PathTimer` — the optimizer's hot loop: the minimum time of a Hermite path from its
  parameters, with the compiled kernels of :mod:`planner.timing.kernels` (batched inverse dynamics
  and the time-only TOPP-RA pass). No trajectory is built.
* :func:`time_path` — the full answer for one path: toppra's ``TOPPRA`` algorithm on the very same
  stage constraints, its constant-acceleration parametrizer for the trajectory, and a re-check of
  that trajectory with ``pinocchio.rnea`` at a fine time step (:class:`Verification`).

The discretization is TOPP-RA's *interpolation* scheme (each stage constrains torques at both of
its ends with the same path acceleration) on a uniform grid whose nodes include the Hermite knots,
with the path's second derivative taken from the correct side at each knot. Together with the
constant-acceleration parametrizer this keeps torques between gridpoints within a fraction of a
percent of the limits (the default grid is chosen by benchmark; the verification reports the
figure for every result).

Torque along the path is ``tau = a(s) sdd + b(s) sd^2 + c(s) + tau_f``: Coulomb friction
``F_c sign(q')`` enters c; viscous friction ``F_v q' sd`` is not linear in (sdd, sd^2) and is
bounded conservatively (tangent and chord bounds of sd around a first solution) in a second pass.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from planner.exceptions import TimingError
from planner.params import params_as_dict, params_from_dict
from planner.timing.path import HermitePath, hermite_basis
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "PathTimer",
    "TimingParams",
    "TimingResult",
    "TimingStatus",
    "Trajectory",
    "TrajectorySamples",
    "Verification",
    "time_path",
    "verify_trajectory",
]

logger = logging.getLogger(__name__)


def _kernels() -> Any:
    """The compiled kernels, imported on first use (numba is not loaded by ``import planner``)."""
    from planner.timing import kernels

    return kernels


VERIFY_TOLERANCE = 0.005
"""Relative limit excess (0.5 %) up to which a sampled trajectory counts as verified."""


class TimingStatus(enum.Enum):
    """Outcome of timing one path."""

    OK = "ok"
    POSITION_LIMITS = "position_limits"
    """The path leaves the joint position limits."""
    UNCONTROLLABLE = "uncontrollable"
    """No rest-to-rest motion along the path respects the limits (e.g. gravity exceeds them)."""
    FAILED = "failed"
    """TOPP-RA failed numerically."""


@dataclass(frozen=True, slots=True)
class TimingParams:
    """Discretization and verification settings of :func:`time_path` and :class:`PathTimer`.

    Attributes
    ----------
    n_intervals
        Target number of TOPP-RA stages along the path; rounded up to a multiple of the number of
        Hermite segments so that the knots are gridpoints.
    verify_dt_s
        Time step, s, of the re-check of the returned trajectory.
    viscous_passes
        Extra passes refining the conservative bound of viscous friction (robots with damping).
    """

    n_intervals: int = 480
    verify_dt_s: float = 1e-3
    viscous_passes: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.n_intervals, int) or not 4 <= self.n_intervals <= 100_000:
            raise TimingError(
                f"n_intervals must be an integer in [4, 100000], got {self.n_intervals!r}",
                field="n_intervals",
                value=self.n_intervals,
            )
        dt = self.verify_dt_s
        if (
            isinstance(dt, bool)
            or not isinstance(dt, int | float)
            or not (math.isfinite(dt) and 1e-5 <= dt <= 0.1)
        ):
            raise TimingError(
                f"verify_dt_s must be in [1e-5, 0.1] s, got {self.verify_dt_s!r}",
                field="verify_dt_s",
                value=self.verify_dt_s,
            )
        if not isinstance(self.viscous_passes, int) or not 0 <= self.viscous_passes <= 10:
            raise TimingError(
                f"viscous_passes must be an integer in [0, 10], got {self.viscous_passes!r}",
                field="viscous_passes",
                value=self.viscous_passes,
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TimingParams:
        """Build from a plain mapping (JSON/TOML); unknown keys are an error.

        Read by :func:`planner.params.params_from_dict`, like every parameter class.

        Raises
        ------
        TimingError
            ``data`` is not a mapping, a key is unknown (naming it and the allowed names), or a
            value is invalid (naming the field and the value).
        """
        return params_from_dict(cls, data, error=TimingError)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready; round-trips through :meth:`from_dict`)."""
        return params_as_dict(self)

    def per_segment(self, n_segments: int) -> int:
        """Stages per Hermite segment for a path of ``n_segments`` segments."""
        return max(2, -(-self.n_intervals // n_segments))


@dataclass(frozen=True, slots=True)
class TrajectorySamples:
    """A trajectory sampled in time; arrays have shape (m,) or (m, n_dof).

    Attributes
    ----------
    t
        Time, s.
    q, qd, qdd
        Joint position (rad or m), velocity (rad/s or m/s), acceleration (rad/s², m/s²).
    tau
        Joint torque, N·m or N (inverse dynamics plus friction), when computed.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    tau: FloatArray | None = None

    def as_dict(self) -> dict[str, list[Any]]:
        """Lists for JSON."""
        out = {k: getattr(self, k).tolist() for k in ("t", "q", "qd", "qdd")}
        if self.tau is not None:
            out["tau"] = self.tau.tolist()
        return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rest-to-rest time parameterization of a path, constant path acceleration per stage.

    Built by toppra's ``ParametrizeConstAccel`` from the gridpoints and path velocities.

    Attributes
    ----------
    path
        The geometric path.
    gridpoints
        (N + 1,) path parameters s_i.
    sd
        (N + 1,) path velocities ds/dt at the gridpoints, 1/s.
    """

    path: HermitePath
    gridpoints: FloatArray
    sd: FloatArray
    _param: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from toppra.parametrizer import ParametrizeConstAccel

        if is_stationary(self.path):  # a zero-length leg: 0 s, at rest throughout
            object.__setattr__(self, "_param", None)
            return
        object.__setattr__(
            self, "_param", ParametrizeConstAccel(_ToppraPath(self.path), self.gridpoints, self.sd)
        )

    @property
    def duration_s(self) -> float:
        """Duration, s (0 for a stationary path)."""
        return 0.0 if self._param is None else float(self._param.duration)

    @property
    def stage_times_s(self) -> FloatArray:
        """(N + 1,) times at which the trajectory passes the gridpoints, s."""
        if self._param is None:
            return np.zeros_like(self.gridpoints, dtype=float)
        return np.asarray(self._param._ts, dtype=float)

    def sample(self, dt_s: float) -> TrajectorySamples:
        """Sample every ``dt_s`` seconds from 0, the final time always included."""
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise TimingError(f"dt must be > 0 s, got {dt_s!r}", field="dt", value=dt_s)
        T = self.duration_s
        n = math.floor(T / dt_s + 1e-9)
        t: FloatArray = np.arange(n + 1, dtype=np.float64) * dt_s
        if T - t[-1] > 1e-12:
            t = np.append(t, T)
        else:
            t[-1] = T
        return self.at(t)

    def at(self, t: FloatArray) -> TrajectorySamples:
        """Evaluate at times ``t`` (s, within [0, duration])."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration_s).astype(np.float64)
        if self._param is None:
            q0 = np.broadcast_to(self.path(0.0, 0), (len(t), self.path.dof)).copy()
            zero = np.zeros_like(q0)
            return TrajectorySamples(t=t, q=q0, qd=zero, qdd=zero.copy())
        q = np.asarray(self._param(t, 0), dtype=float)
        qd = np.asarray(self._param(t, 1), dtype=float)
        qdd = np.asarray(self._param(t, 2), dtype=float)
        qd[0] = 0.0
        qd[-1] = 0.0
        return TrajectorySamples(t=t, q=q, qd=qd, qdd=qdd)

    def reversed(self) -> Trajectory:
        """The trajectory played backwards: same duration, from q_end to q_start."""
        return Trajectory(self.path.reversed(), 1.0 - self.gridpoints[::-1], self.sd[::-1].copy())


@dataclass(frozen=True, slots=True)
class Verification:
    """Re-check of a trajectory with ``pinocchio.rnea`` at a fine time step.

    Ratios are the largest |value| / limit over samples and joints (1.0 = at the limit; the
    lower limit is used for negative values).

    Attributes
    ----------
    dt_s
        Sampling step, s.
    n_samples
        Number of samples checked.
    max_torque_ratio, max_velocity_ratio
        Largest torque and velocity ratios.
    max_acceleration_ratio
        Largest acceleration ratio, or 0.0 when the robot has no acceleration limits.
    max_position_excess
        Largest excursion beyond a position limit, rad or m (0.0 inside the limits).
    ok
        True when no ratio exceeds 1 + 0.5 % and the positions stay within their limits.
    """

    dt_s: float
    n_samples: int
    max_torque_ratio: float
    max_velocity_ratio: float
    max_acceleration_ratio: float
    max_position_excess: float
    ok: bool

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return {
            "dt_s": self.dt_s,
            "n_samples": self.n_samples,
            "max_torque_ratio": self.max_torque_ratio,
            "max_velocity_ratio": self.max_velocity_ratio,
            "max_acceleration_ratio": self.max_acceleration_ratio,
            "max_position_excess": self.max_position_excess,
            "ok": self.ok,
        }


@dataclass(frozen=True, eq=False)
class TimingResult:
    """Result of :func:`time_path`.

    Attributes
    ----------
    status
        :class:`TimingStatus`; only ``OK`` results have a trajectory.
    duration_s
        Minimum traversal time, s (``inf`` unless ``status`` is ``OK``).
    message
        Why timing failed (empty when ok).
    trajectory
        The time-optimal trajectory, or None when timing failed.
    verification
        Its re-check, or None when timing failed.
    n_intervals
        Number of TOPP-RA stages used.
    """

    status: TimingStatus
    duration_s: float
    message: str = ""
    trajectory: Trajectory | None = None
    verification: Verification | None = None
    n_intervals: int = 0

    @property
    def ok(self) -> bool:
        """True when the path was timed."""
        return self.status is TimingStatus.OK

    def raise_for_status(self) -> TimingResult:
        """Raise :class:`TimingError` unless ok; return self."""
        if not self.ok:
            raise TimingError(f"path cannot be timed ({self.status.value}): {self.message}")
        return self


class _ToppraPath:
    """The single adapter from :class:`HermitePath` to toppra's geometric-path interface.

    ``scale`` c stretches the parameter: toppra sees q(s') = path(s' / c) on [0, c]. A power
    of two (exact in floating point), chosen by :func:`_toppra_scale` so that toppra's
    squared path velocities are of order one whatever the path's length.
    """

    def __init__(self, path: HermitePath, scale: float = 1.0) -> None:
        self._path = path
        self._scale = scale

    def __call__(self, s: FloatArray | float, order: int = 0) -> FloatArray:
        c = self._scale
        if c == 1.0:
            return self._path(s, order)
        return self._path(np.asarray(s) / c, order) / c**order

    def eval(self, s: FloatArray) -> FloatArray:
        return self(s, 0)

    def evald(self, s: FloatArray) -> FloatArray:
        return self(s, 1)

    def evaldd(self, s: FloatArray) -> FloatArray:
        return self(s, 2)

    @property
    def dof(self) -> int:
        return self._path.dof

    @property
    def path_interval(self) -> FloatArray:
        return np.array([0.0, self._scale])

    @property
    def duration(self) -> float:
        return self._scale


@dataclass(frozen=True, slots=True)
class _Discretized:
    """Stage constraints of one path: rows, velocity bounds, grid."""

    alpha: FloatArray
    beta: FloatArray
    gamma: FloatArray
    x_max: FloatArray
    delta: FloatArray
    gridpoints: FloatArray


class PathTimer:
    """Minimum-time evaluation of Hermite paths for one robot and one segment count.

    Create once per (robot, K, params) and call :meth:`time` many times. Thread-compatible (no
    shared mutable state), but each process compiles/loads the kernels once.

    Parameters
    ----------
    robot
        The robot (limits, friction, dynamics).
    n_via
        K, the number of via points of the paths to be timed.
    params
        Discretization settings.
    """

    def __init__(self, robot: Robot, n_via: int, params: TimingParams | None = None) -> None:
        self.robot = robot
        self.params = params or TimingParams()
        self.n_via = n_via
        self.n_segments = n_via + 1
        self.per_segment = self.params.per_segment(self.n_segments)
        self.n_intervals = self.per_segment * self.n_segments
        self.gridpoints = np.linspace(0.0, 1.0, self.n_intervals + 1)
        self.delta = np.diff(self.gridpoints)
        km = robot.kernel
        self._model_args = (
            km.parent,
            km.kind,
            km.axis,
            km.rotation,
            km.translation,
            km.mass,
            km.com,
            km.inertia,
            km.armature,
            km.gravity,
        )
        accel = robot.has_acceleration_limits
        self._lower = np.concatenate(
            [robot.tau_lower, robot.a_lower] if accel else [robot.tau_lower]
        )
        self._upper = np.concatenate(
            [robot.tau_upper, robot.a_upper] if accel else [robot.tau_upper]
        )
        self._accel = accel
        self._coulomb = robot.coulomb.copy()
        self._viscous = robot.viscous.copy()
        self._has_viscous = bool(np.any(self._viscous > 0))
        t_local = np.linspace(0.0, 1.0, self.per_segment + 1)
        self._basis = np.ascontiguousarray(
            np.stack([hermite_basis(t_local, order) for order in (0, 1, 2)])
        )
        self._hermite_time = _kernels().hermite_time
        self._limit_args = (
            self._coulomb,
            robot.tau_lower,
            robot.tau_upper,
            robot.a_lower,
            robot.a_upper,
            robot.v_lower,
            robot.v_upper,
            robot.q_lower,
            robot.q_upper,
        )

    # -- discretization ----------------------------------------------------------------------

    def discretize(self, path: HermitePath, *, one_sided: bool = False) -> _Discretized:
        """Stage rows of ``path`` on this timer's grid.

        With ``one_sided`` the end-of-stage coefficients are the gridpoint values of the next
        stage (what toppra's own ``JointTorqueConstraint`` does, taking q'' from the segment that
        starts at a knot); the default uses the left limit at knots, which is what the
        trajectory actually experiences.
        """
        S, m, n = self.n_segments, self.per_segment, path.dof
        q, dq, ddq = path.sample_segments(m)  # (S, m + 1, n)
        flat = (S * (m + 1), n)
        a, b, c = _kernels().path_coefficients(
            q.reshape(flat), dq.reshape(flat), ddq.reshape(flat), *self._model_args
        )
        a = a.reshape(S, m + 1, n)
        b = b.reshape(S, m + 1, n)
        c = c.reshape(S, m + 1, n)
        dqr = dq
        if np.any(self._coulomb):
            c = c + self._coulomb * np.sign(dq)
        if self._accel:
            a = np.concatenate([a, dq], axis=2)
            b = np.concatenate([b, ddq], axis=2)
            c = np.concatenate([c, np.zeros_like(c[..., :n])], axis=2)
        w = a.shape[2]
        a_s, b_s, c_s = (x[:, :-1].reshape(-1, w) for x in (a, b, c))
        if one_sided:
            # End of stage i = start of stage i + 1 (last stage: the path's end).
            a_e = np.vstack([a_s[1:], a[-1, -1:]])
            b_e = np.vstack([b_s[1:], b[-1, -1:]])
            c_e = np.vstack([c_s[1:], c[-1, -1:]])
        else:
            a_e, b_e, c_e = (x[:, 1:].reshape(-1, w) for x in (a, b, c))
        dq_grid = np.vstack([dqr[:, :-1].reshape(-1, n), dqr[-1, -1:]])
        x_max = _kernels().velocity_xmax(dq_grid, self.robot.v_lower, self.robot.v_upper)
        alpha, beta, gamma = _kernels().stage_rows(
            a_s, b_s, c_s, a_e, b_e, c_e, self._lower, self._upper, self.delta
        )
        return _Discretized(alpha, beta, gamma, x_max, self.delta, self.gridpoints)

    def _viscous_rows(
        self, path: HermitePath, disc: _Discretized, x_ref: FloatArray
    ) -> _Discretized:
        """Add conservative linear bounds of the viscous torque F_v q' sd to the rows.

        For a row ``... + d sd <= g`` with d > 0, sd <= (x + x0) / (2 sqrt(x0)) (tangent at the
        reference x0, valid for all x); with d < 0, sd >= x / sqrt(X) for x <= X (the chord to
        the velocity bound X). Both make the linear row imply the true one.
        """
        m, n = self.per_segment, path.dof
        _, dq, _ = path.sample_segments(m)
        visc = self._viscous * dq  # (S, m + 1, n): torque per unit sd
        d_s = visc[:, :-1].reshape(-1, n)
        d_e = visc[:, 1:].reshape(-1, n)
        w = self._upper.shape[0]
        pad = np.zeros((d_s.shape[0], w - n))
        d_s = np.hstack([d_s, pad])
        d_e = np.hstack([d_e, pad])
        x0 = np.maximum(x_ref, 1e-12)
        X = np.maximum(disc.x_max, 1e-12)
        alpha, beta, gamma = disc.alpha.copy(), disc.beta.copy(), disc.gamma.copy()
        N = alpha.shape[0]
        for block, dcoef, xi in (
            (0, d_s, slice(0, N)),
            (1, -d_s, slice(0, N)),
            (2, d_e, slice(1, N + 1)),
            (3, -d_e, slice(1, N + 1)),
        ):
            cols = slice(block * w, (block + 1) * w)
            finite = np.isfinite(self._upper if block % 2 == 0 else self._lower)
            dd = np.where(finite, dcoef, 0.0)
            xr = x0[xi][:, None]
            Xr = X[xi][:, None]
            pos = dd > 0
            # Tangent: d sd <= d (x + x0) / (2 sqrt x0)
            tb = np.where(pos, dd / (2 * np.sqrt(xr)), dd / np.sqrt(Xr))
            tg = np.where(pos, dd * np.sqrt(xr) / 2, 0.0)
            if block >= 2:
                # x_{i+1} = x_i + 2 delta u: the end rows see the bound through both variables.
                alpha[:, cols] += tb * (2 * self.delta[:, None])
            beta[:, cols] += tb
            gamma[:, cols] -= tg
        return _Discretized(alpha, beta, gamma, disc.x_max, disc.delta, disc.gridpoints)

    # -- evaluation --------------------------------------------------------------------------

    def check_positions(self, path: HermitePath) -> float:
        """Largest excursion of ``path`` beyond the position limits (0.0 when inside)."""
        lo, hi = path.position_bounds()
        excess = np.maximum(self.robot.q_lower - lo, hi - self.robot.q_upper)
        return float(max(0.0, np.max(excess)))

    def solve(self, path: HermitePath) -> tuple[float, TimingStatus, FloatArray, _Discretized]:
        """Time ``path``: (duration s, status, x = sd² profile, the stage rows used)."""
        disc = self.discretize(path)
        duration, code, xs = _kernels().toppra_time(
            disc.alpha, disc.beta, disc.gamma, disc.x_max, disc.delta
        )
        if code == _kernels().STATUS_OK and self._has_viscous:
            for _ in range(max(1, self.params.viscous_passes)):
                disc_v = self._viscous_rows(path, disc, xs)
                duration, code, xs = _kernels().toppra_time(
                    disc_v.alpha, disc_v.beta, disc_v.gamma, disc_v.x_max, disc_v.delta
                )
                if code != _kernels().STATUS_OK:
                    break
            disc = disc_v
        status = (
            TimingStatus.OK
            if code == _kernels().STATUS_OK
            else (
                TimingStatus.FAILED
                if code == _kernels().STATUS_FORWARD_FAILED
                else TimingStatus.UNCONTROLLABLE
            )
        )
        return duration, status, xs, disc

    def time(self, path: HermitePath) -> float:
        """Minimum rest-to-rest time of ``path``, s; ``inf`` if infeasible (limits, torque)."""
        if path.n_via != self.n_via:
            raise TimingError(
                f"path has {path.n_via} via points, this timer was built for {self.n_via}",
                field="n_via",
                value=path.n_via,
            )
        if self._has_viscous:
            if self.check_positions(path) > 0.0:
                return math.inf
            return self.solve(path)[0]
        return self.time_knots(path.points, path.tangents)

    def time_knots(self, points: FloatArray, tangents: FloatArray) -> float:
        """Minimum time of the Hermite path with knot data (K + 2, n) points and tangents, s.

        The optimizer's objective: one compiled call (no viscous-friction refinement; robots
        with viscous friction go through :meth:`time`).
        """
        duration, _ = self._hermite_time(
            points, tangents, self._basis, *self._model_args, *self._limit_args
        )
        return float(duration)

    def line_times(self, q_from: FloatArray, q_to: FloatArray, *, threads: int = 1) -> FloatArray:
        """(P,) minimum times of the straight joint lines ``q_from[p] -> q_to[p]``, s.

        ``q_from``, ``q_to``: (P, n) configurations. As :meth:`time_knots` of each line (K = 0
        timers only), in one compiled loop per batch; ``threads`` > 1 times that many batches at
        once (the loop releases the GIL).
        """
        if self.n_via != 0:
            raise TimingError("line_times needs a timer of K = 0", field="n_via", value=self.n_via)
        a = np.ascontiguousarray(q_from, dtype=float)
        b = np.ascontiguousarray(q_to, dtype=float)
        n = self.robot.dof
        if a.ndim != 2 or a.shape != b.shape or a.shape[1] != n:
            raise TimingError(
                f"q_from and q_to must both be (P, {n}), got {a.shape} and {b.shape}",
                field="q_from",
                value=list(a.shape),
            )
        kernel = _kernels().line_times
        args = (self._basis, *self._model_args, *self._limit_args)
        if threads <= 1 or len(a) < 2 * threads:
            return np.asarray(kernel(a, b, *args), dtype=float)
        from concurrent.futures import ThreadPoolExecutor

        cuts = np.linspace(0, len(a), threads + 1).astype(int)

        def batch(k: int) -> FloatArray:
            return np.asarray(kernel(a[cuts[k] : cuts[k + 1]], b[cuts[k] : cuts[k + 1]], *args))

        with ThreadPoolExecutor(threads) as pool:
            return np.concatenate(list(pool.map(batch, range(threads))))


class _RowsConstraint:
    """Precomputed stage rows handed to toppra as one canonical linear constraint.

    ``alpha u + beta x - gamma = v`` with ``v <= 0`` (F = I, g = 0) at every stage, and the
    joint-velocity bounds as x bounds: the exact constraints of :class:`PathTimer`.
    """

    def __init__(self, disc: _Discretized, scale: float = 1.0, *, normalize: bool = False) -> None:
        from toppra.constraint import ConstraintType, DiscretizationType

        self._scale = scale
        self._normalize = normalize

        self.constraint_type = ConstraintType.CanonicalLinear
        self.discretization_type = DiscretizationType.Collocation
        self.n_extra_vars = 0
        self.identical = True
        self.dof = -1
        self._disc = disc

    def get_constraint_type(self) -> Any:
        return self.constraint_type

    def get_discretization_type(self) -> Any:
        return self.discretization_type

    def get_no_extra_vars(self) -> int:
        return 0

    def get_dof(self) -> int:
        return self.dof

    def compute_constraint_params(
        self, path: Any, gridpoints: FloatArray, *args: Any, **kwargs: Any
    ) -> tuple[Any, ...]:
        d = self._disc
        R = d.alpha.shape[1]
        # toppra expects N + 1 stages; the last one is never used by TOPP-RA's passes.
        k = self._scale  # s' = k s: u' = k u, x' = k^2 x (exact: k is a power of two)
        alpha, beta, gamma = d.alpha / k, d.beta / (k * k), d.gamma
        if self._normalize:
            alpha, beta, gamma = _normalized_rows(alpha, beta, gamma)
        a = np.vstack([alpha, np.zeros((1, R))])
        b = np.vstack([beta, np.zeros((1, R))])
        c = -np.vstack([gamma, -np.ones((1, R))])
        F = np.eye(R)
        g = np.zeros(R)
        xbound = np.column_stack([np.zeros_like(d.x_max), d.x_max * (k * k)])
        return a, b, c, F, g, None, xbound


def _normalized_rows(
    alpha: FloatArray, beta: FloatArray, gamma: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The stage rows ``alpha u + beta x <= gamma`` (N, R) with each row divided by the norm
    of its (alpha, beta): the same feasible sets, with coefficients of order one.

    toppra's Seidel LP compares coefficients and their projections against absolute
    tolerances (1e-10, 1e-8): the row of a joint that barely moves on a short path has
    coefficients of 1e-10 to 1e-19 and would be read as "parallel" or "zero". A row whose
    (alpha, beta) vanishes against its bound (1e-14 of |gamma|, or exactly) says
    ``0 <= gamma``: kept as ``0 <= 1`` when that holds, as ``0 <= -1`` when it does not.
    """
    norm = np.hypot(alpha, beta)
    negligible = norm <= 1e-14 * np.abs(gamma)
    safe = np.where(negligible, 1.0, norm)
    a = np.where(negligible, 0.0, alpha / safe)
    b = np.where(negligible, 0.0, beta / safe)
    g = np.where(negligible, np.where(gamma >= 0.0, 1.0, -1.0), gamma / safe)
    return a, b, g


def is_stationary(path: HermitePath) -> bool:
    """Whether ``path`` does not move: every knot point the same and every tangent zero (a
    zero-length leg, timed as 0 s)."""
    return bool(np.all(path.points == path.points[0]) and not np.any(path.tangents))


def _toppra_scale(xs: FloatArray, delta: FloatArray, x_target: float = 256.0) -> float:
    """The power of two c by which toppra's path parameter is stretched (s' = c s, so
    x' = c² x and u' = c u) to bring the peak of the squared path velocity x near ``x_target``.

    On the unit parameter a short path (a 1 mm leg, a joint step of 1e-4 rad) has x up to 1e7
    to 1e12 and u beyond, past the bounds toppra's Seidel LP puts on its variables (1e8) and far
    from the scale of its absolute tolerances (1e-10 to 1e-8): it either fails ("Instance is not
    controllable") or clips the profile (a 1e-7 rad leg came out 0.7 to 3 times too slow). The
    default target, 2^8, is the scale of a long leg's x, where toppra and the fused pass agree
    to 1e-13; measured on 700 random lines of 1e-8 to 0.1 rad on arm3 and the UR5, toppra then
    times all of them, within 3e-8 of the fused pass (at x ~ 1 it lags it by ~6e-7, and at 2^12
    and above some fail again). ``xs``: (N + 1,) the fused pass's x profile of the same rows;
    ``delta``: (N,) its stage lengths. A power of two keeps the stretch exact.
    """
    if not np.all(np.isfinite(xs)) or not len(delta):
        return 1.0
    x_peak = float(xs.max())
    if not x_peak > 0.0:
        return 1.0
    return float(2.0 ** round(0.5 * math.log2(x_target / x_peak)))


_CONDITIONED_X_TARGETS = (256.0, 4.0, 16384.0)
"""Peaks of x tried in turn for the conditioned problem (:func:`_toppra_scale`)."""


def _toppra_profile(
    disc: _Discretized,
    path: HermitePath,
    gridpoints: FloatArray,
    *,
    conditioned: bool,
    xs: FloatArray | None = None,
    x_target: float = 256.0,
) -> tuple[FloatArray | None, Any]:
    """toppra's path velocities sd (N + 1,) on the unit parameter (``None`` on failure) and its
    return code, for the stage rows ``disc``.

    ``conditioned``: the rows normalized (:func:`_normalized_rows`) and the parameter stretched
    by :func:`_toppra_scale` (from the fused pass's profile ``xs``), so that toppra's absolute
    tolerances and variable bounds act at the problem's scale. The same feasible set and the same
    optimum; used where the problem as posed fails or is clipped (short legs).
    """
    import toppra

    scale = _toppra_scale(xs, disc.delta, x_target) if conditioned and xs is not None else 1.0
    algo = toppra.algorithm.TOPPRA(
        [_RowsConstraint(disc, scale, normalize=conditioned)],
        _ToppraPath(path, scale),
        gridpoints=gridpoints * scale,
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    _, sd_vec, _ = algo.compute_parameterization(0.0, 0.0)
    code = algo.problem_data.return_code
    if code != toppra.algorithm.ParameterizationReturnCode.Ok or sd_vec is None:
        return None, code
    return np.asarray(sd_vec, dtype=float) / scale, code


def time_path(
    robot: Robot,
    path: HermitePath,
    params: TimingParams | None = None,
    *,
    timer: PathTimer | None = None,
    verify: bool = True,
) -> TimingResult:
    """Time ``path`` with toppra's TOPP-RA from rest to rest and verify the trajectory.

    Parameters
    ----------
    robot
        The robot whose limits apply.
    path
        The geometric path.
    params
        Discretization and verification settings.
    timer
        A :class:`PathTimer` for this robot and ``path.n_via`` to reuse, if any.
    verify
        Re-check the trajectory with ``pinocchio.rnea`` (default True).

    Returns
    -------
    TimingResult
        With status ``POSITION_LIMITS`` or ``UNCONTROLLABLE`` (and ``inf`` duration) when the path
        cannot be traversed; never None.
    """

    params = params or TimingParams()
    timer = timer or PathTimer(robot, path.n_via, params)
    excess = timer.check_positions(path)
    if excess > 0.0:
        return TimingResult(
            TimingStatus.POSITION_LIMITS,
            math.inf,
            f"the path leaves the joint position limits by up to {excess:.4g} rad",
            n_intervals=timer.n_intervals,
        )
    if is_stationary(path):  # a zero-length leg: no motion, 0 s
        still = Trajectory(path, timer.gridpoints.copy(), np.zeros_like(timer.gridpoints))
        return TimingResult(
            TimingStatus.OK,
            0.0,
            trajectory=still,
            verification=verify_trajectory(robot, still, params.verify_dt_s) if verify else None,
            n_intervals=timer.n_intervals,
        )
    fast_duration, status, xs, disc = timer.solve(path)
    if status is not TimingStatus.OK:
        return TimingResult(
            status,
            math.inf,
            "TOPP-RA found no rest-to-rest motion along the path within the torque and velocity "
            "limits (a controllable set is empty)",
            n_intervals=timer.n_intervals,
        )
    # toppra on the problem as posed; where that fails or clips (a short leg: see
    # _toppra_scale), on the same problem conditioned.
    sd_vec, code = _toppra_profile(disc, path, timer.gridpoints, conditioned=False)
    traj = None if sd_vec is None else Trajectory(path, timer.gridpoints.copy(), sd_vec)
    if traj is None or abs(traj.duration_s - fast_duration) > 1e-6 * fast_duration:
        for x_target in _CONDITIONED_X_TARGETS:
            sd_c, code_c = _toppra_profile(
                disc, path, timer.gridpoints, conditioned=True, xs=xs, x_target=x_target
            )
            if sd_c is None:
                continue
            traj_c = Trajectory(path, timer.gridpoints.copy(), sd_c)
            if traj is None or traj_c.duration_s < traj.duration_s:
                logger.debug("toppra on the conditioned problem (%s as posed)", code)
                traj, code = traj_c, code_c
            break
    if traj is None:
        return TimingResult(
            TimingStatus.FAILED,
            math.inf,
            f"toppra failed: {code}",
            n_intervals=timer.n_intervals,
        )
    duration = traj.duration_s
    if abs(duration - fast_duration) > 1e-6 * duration:
        logger.warning(
            "time-only TOPP-RA pass (%.9f s) and toppra (%.9f s) disagree", fast_duration, duration
        )
    verification = verify_trajectory(robot, traj, params.verify_dt_s) if verify else None
    return TimingResult(
        TimingStatus.OK,
        duration,
        trajectory=traj,
        verification=verification,
        n_intervals=timer.n_intervals,
    )


def joint_torques(
    robot: Robot,
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    direction: FloatArray | None = None,
) -> FloatArray:
    """Joint torques (N·m) with ``pinocchio.rnea`` plus friction, for (m, n) samples.

    ``direction`` (m, n) gives the sign of the motion for Coulomb friction, default sign(qd);
    at rest (the ends of a rest-to-rest move) it is the direction the joint leaves/arrives in.
    """
    import pinocchio as pin

    qp = np.ascontiguousarray(robot.to_pinocchio_q(q).T)
    pool = pin.ModelPool(robot.model, 1)
    tau = (
        np.asarray(
            pin.rneaInParallel(1, pool, qp, np.ascontiguousarray(qd.T), np.ascontiguousarray(qdd.T))
        )
        .reshape(robot.dof, -1)
        .T
    )
    if robot.has_friction:
        sgn = np.sign(qd) if direction is None else direction
        tau = tau + robot.coulomb * sgn + robot.viscous * qd
    return np.asarray(tau, dtype=float)


def _ratio(val: FloatArray, lower: FloatArray, upper: FloatArray) -> float:
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(val >= 0, val / upper, val / lower)
    r = np.where(np.isfinite(r), r, 0.0)
    return float(np.max(r)) if r.size else 0.0


def _direction(traj: Trajectory, smp: TrajectorySamples) -> FloatArray:
    """Sign of motion per sample; at the rest points, the path's direction there."""
    sgn = np.sign(smp.qd)
    sgn[0] = np.sign(traj.path(0.0, 1))
    sgn[-1] = np.sign(traj.path(1.0, 1))
    return sgn


def verify_trajectory(robot: Robot, traj: Trajectory, dt_s: float = 1e-3) -> Verification:
    """Re-check ``traj`` against ``robot``'s limits with ``pinocchio.rnea`` every ``dt_s`` s."""
    t0 = time.perf_counter()
    smp = sample_with_torques(robot, traj, dt_s)
    tr = _ratio(cast(FloatArray, smp.tau), robot.tau_lower, robot.tau_upper)
    vr = _ratio(smp.qd, robot.v_lower, robot.v_upper)
    ar = _ratio(smp.qdd, robot.a_lower, robot.a_upper) if robot.has_acceleration_limits else 0.0
    excess = float(max(0.0, np.max(robot.q_lower - smp.q), np.max(smp.q - robot.q_upper)))
    ok = max(tr, vr, ar) <= 1.0 + VERIFY_TOLERANCE and excess <= 1e-9
    logger.debug("verified %d samples in %.1f ms", len(smp.t), 1e3 * (time.perf_counter() - t0))
    return Verification(
        dt_s=dt_s,
        n_samples=len(smp.t),
        max_torque_ratio=tr,
        max_velocity_ratio=vr,
        max_acceleration_ratio=ar,
        max_position_excess=excess,
        ok=bool(ok),
    )


def sample_with_torques(robot: Robot, traj: Trajectory, dt_s: float) -> TrajectorySamples:
    """Sample ``traj`` every ``dt_s`` s, with joint torques from ``pinocchio.rnea``."""
    smp = traj.sample(dt_s)
    tau = joint_torques(robot, smp.q, smp.qd, smp.qdd, _direction(traj, smp))
    return TrajectorySamples(smp.t, smp.q, smp.qd, smp.qdd, tau)
