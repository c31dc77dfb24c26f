"""Free-path minimum-time reference (``T_free``) by direct collocation.

This benchmark-only module computes the true minimum time of a rest-to-rest
motion of a serial arm, optimising over *all* joint trajectories (full optimal
control, not time-scaling along a fixed geometric path).  It is used to
measure how much of the available time gain a path optimiser captures::

    captured = (T_line - T_opt) / (T_line - T_free)

Formulation
-----------
* single free final time ``T`` [s] on a uniform grid of ``n_intervals``;
* states ``q`` [rad or m] and ``qd`` [rad/s or m/s] at the knots, one constant
  acceleration ``qdd`` [rad/s^2 or m/s^2] per interval, integrated exactly
  (``q`` piecewise quadratic, ``qd`` piecewise linear).  Unlike trapezoidal
  collocation with knot accelerations, this has no odd-even "chattering"
  null mode on velocity-limited arcs, and the velocity limits hold exactly;
* joint torque ``tau = RNEA(q, qd, qdd)`` [N m or N] limited to
  ``[-tau_max, tau_max]`` at both ends of every interval (between knots the
  torque can exceed the limit by ~1e-4 relative at N = 400);
* ``|qd| <= v_max`` at the knots, optional joint position bounds at the knots;
* objective: minimise ``T``; solved with IPOPT through CasADi.

The inverse dynamics is a Featherstone recursive Newton-Euler algorithm
written in CasADi ``SX`` symbolics from the pinocchio model data (joint
placements, inertias, joint axes, parents, gravity, armature); it does not
need pinocchio's own CasADi bindings.  :func:`casadi_rnea_matches_pinocchio`
checks it against :func:`pinocchio.rnea`.
"""

from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    import pinocchio

__all__ = [
    "FreePathResult",
    "casadi_rnea_matches_pinocchio",
    "free_path_time",
    "make_casadi_rnea",
    "reduced_ur5_model",
]

_SUCCESS_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
_SOLVER_CACHE_SIZE = 8
_SOLVER_CACHE: OrderedDict[tuple[object, ...], _Nlp] = OrderedDict()


@dataclass(frozen=True)
class FreePathResult:
    """Solution of the free-path minimum-time problem.

    Attributes
    ----------
    duration_s : float
        Optimal motion duration ``T_free`` [s] (``nan`` if the solver crashed).
    success : bool
        ``True`` if IPOPT converged (``Solve_Succeeded`` or
        ``Solved_To_Acceptable_Level``).
    status : str
        IPOPT return status, or ``"exception: ..."`` if the solve raised.
    t : np.ndarray
        Knot times, shape ``(n_intervals + 1,)`` [s].
    q : np.ndarray
        Joint positions at the knots, shape ``(n_intervals + 1, dof)``
        [rad or m].
    qd : np.ndarray
        Joint velocities at the knots, same shape [rad/s or m/s].
    tau : np.ndarray
        Joint torques (forces) at the knots, same shape [N m or N]:
        ``RNEA(q[k], qd[k], qdd[k])``.  Like ``qdd`` they are right-continuous
        (the start of interval ``k``); the last row is the end of the last
        interval.
    solve_time_s : float
        Wall-clock time spent in IPOPT [s] (excludes NLP construction, which
        is cached per model and grid size).
    qdd : np.ndarray
        Joint accelerations, same shape [rad/s^2 or m/s^2]: ``qdd[k]`` is the
        constant acceleration of interval ``k`` (``t[k]`` to ``t[k+1]``);
        the last row repeats the last interval.
    """

    duration_s: float
    success: bool
    status: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    solve_time_s: float
    qdd: np.ndarray


# --------------------------------------------------------------------------------------------
# Symbolic RNEA
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _JointInfo:
    """Constant data of one 1-DoF joint, in pinocchio conventions."""

    parent: int
    idx_v: int
    revolute: bool
    axis: np.ndarray  # unit axis in the joint frame, shape (3,)
    rot_placement: np.ndarray  # parent_R_joint at q = 0, shape (3, 3)
    pos_placement: np.ndarray  # parent_p_joint at q = 0 [m], shape (3,)
    mass_kg: float
    com_m: np.ndarray  # centre of mass in the joint frame [m], shape (3,)
    inertia_kgm2: np.ndarray  # rotational inertia about the com [kg m^2], shape (3, 3)


def _skew_np(v: np.ndarray) -> np.ndarray:
    """Return the 3x3 cross-product matrix of ``v``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _extract_joints(model: pinocchio.Model) -> list[_JointInfo]:
    """Read joint axes, placements and inertias from a pinocchio model.

    Raises
    ------
    ValueError
        If a joint is not a 1-DoF revolute or prismatic joint with ``nq == nv``.
    """
    if model.nq != model.nv:
        raise ValueError(f"model must have nq == nv (got nq={model.nq}, nv={model.nv})")
    infos: list[_JointInfo] = []
    q_test = 0.37
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            raise ValueError(f"joint {model.names[j]!r} ({jm.shortname()}) is not 1-DoF")
        jd = jm.createData()
        jm.calc(jd, np.array([q_test]))
        s = np.asarray(jd.S, dtype=float).reshape(6)
        lin, ang = s[:3], s[3:]
        if np.linalg.norm(lin) < 1e-12 and abs(np.linalg.norm(ang) - 1.0) < 1e-9:
            revolute, axis = True, ang.copy()
        elif np.linalg.norm(ang) < 1e-12 and abs(np.linalg.norm(lin) - 1.0) < 1e-9:
            revolute, axis = False, lin.copy()
        else:
            raise ValueError(
                f"joint {model.names[j]!r} ({jm.shortname()}) is neither revolute nor prismatic"
            )
        placement = model.jointPlacements[j]
        inertia = model.inertias[j]
        info = _JointInfo(
            parent=int(model.parents[j]),
            idx_v=int(jm.idx_v),
            revolute=revolute,
            axis=axis,
            rot_placement=np.array(placement.rotation, dtype=float),
            pos_placement=np.array(placement.translation, dtype=float),
            mass_kg=float(inertia.mass),
            com_m=np.array(inertia.lever, dtype=float),
            inertia_kgm2=np.array(inertia.inertia, dtype=float),
        )
        jd_other = jm.createData()
        jm.calc(jd_other, np.array([-1.9]))
        if not np.allclose(np.asarray(jd_other.S, dtype=float).reshape(6), s, atol=1e-12):
            raise ValueError(
                f"joint {model.names[j]!r} ({jm.shortname()}) has a configuration-dependent axis"
            )
        infos.append(info)
    return infos


def _inertia_times(info: _JointInfo, m_lin: ca.SX, m_ang: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Spatial inertia of body ``info`` times the motion ``(m_lin, m_ang)`` (pinocchio)."""
    h_lin = info.mass_kg * (m_lin - ca.cross(ca.DM(info.com_m), m_ang))
    h_ang = ca.mtimes(ca.DM(info.inertia_kgm2), m_ang) + ca.cross(ca.DM(info.com_m), h_lin)
    return h_lin, h_ang


def make_casadi_rnea(model: pinocchio.Model) -> ca.Function:
    """Build a CasADi ``SX`` function ``tau = rnea(q, qd, qdd)``.

    Featherstone's recursive Newton-Euler algorithm in pinocchio conventions
    (spatial vectors ordered linear then angular, expressed in joint frames,
    gravity taken as ``model.gravity`` and joint armature added as
    ``armature * qdd``).

    Parameters
    ----------
    model : pinocchio.Model
        Model whose joints are all 1-DoF revolute (any axis) or prismatic.

    Returns
    -------
    casadi.Function
        ``rnea(q [rad|m], qd [rad/s|m/s], qdd [rad/s^2|m/s^2]) -> tau [N m|N]``,
        each argument a ``(nv, 1)`` column.
    """
    infos = _extract_joints(model)
    nv = model.nv
    q = ca.SX.sym("q", nv)
    qd = ca.SX.sym("qd", nv)
    qdd = ca.SX.sym("qdd", nv)

    g_lin = np.array(model.gravity.linear, dtype=float)
    g_ang = np.array(model.gravity.angular, dtype=float)
    n_bodies = len(infos)
    rots: list[ca.SX] = []
    poss: list[ca.SX] = []
    vel: list[tuple[ca.SX, ca.SX]] = []
    acc: list[tuple[ca.SX, ca.SX]] = []
    frc: list[list[ca.SX]] = []

    def parent_motion(idx: int) -> tuple[tuple[ca.SX, ca.SX], tuple[ca.SX, ca.SX]]:
        if idx == 0:
            zero = ca.SX.zeros(3, 1)
            return (zero, zero), (ca.SX(-g_lin), ca.SX(-g_ang))
        return vel[idx - 1], acc[idx - 1]

    for info in infos:
        i = info.idx_v
        qi, vi_dot, ai_dot = q[i], qd[i], qdd[i]
        axis = ca.DM(info.axis)
        if info.revolute:
            k = ca.DM(_skew_np(info.axis))
            rot_j = ca.DM.eye(3) + ca.sin(qi) * k + (1.0 - ca.cos(qi)) * ca.DM(k @ k)
            rot = ca.mtimes(ca.DM(info.rot_placement), rot_j)
            pos = ca.SX(ca.DM(info.pos_placement))
            s_lin, s_ang = ca.DM.zeros(3, 1), axis
        else:
            rot = ca.SX(ca.DM(info.rot_placement))
            pos = ca.DM(info.pos_placement) + ca.mtimes(ca.DM(info.rot_placement), axis) * qi
            s_lin, s_ang = axis, ca.DM.zeros(3, 1)
        rots.append(rot)
        poss.append(pos)

        (vp_lin, vp_ang), (ap_lin, ap_ang) = parent_motion(info.parent)
        rt = rot.T
        # Motion from parent frame to joint frame: X^{-1} m = (R^T (m_l - p x m_a), R^T m_a).
        v_lin = ca.mtimes(rt, vp_lin - ca.cross(pos, vp_ang)) + s_lin * vi_dot
        v_ang = ca.mtimes(rt, vp_ang) + s_ang * vi_dot
        a_lin = ca.mtimes(rt, ap_lin - ca.cross(pos, ap_ang)) + s_lin * ai_dot
        a_ang = ca.mtimes(rt, ap_ang) + s_ang * ai_dot
        # Velocity-product term v x (S qd).
        sq_lin, sq_ang = s_lin * vi_dot, s_ang * vi_dot
        a_lin = a_lin + ca.cross(v_ang, sq_lin) + ca.cross(v_lin, sq_ang)
        a_ang = a_ang + ca.cross(v_ang, sq_ang)
        vel.append((v_lin, v_ang))
        acc.append((a_lin, a_ang))

        ia_lin, ia_ang = _inertia_times(info, a_lin, a_ang)
        iv_lin, iv_ang = _inertia_times(info, v_lin, v_ang)
        # Force cross product v x* h = (w x h_l, w x h_a + v x h_l).
        f_lin = ia_lin + ca.cross(v_ang, iv_lin)
        f_ang = ia_ang + ca.cross(v_ang, iv_ang) + ca.cross(v_lin, iv_lin)
        frc.append([f_lin, f_ang])

    tau: list[ca.SX] = [ca.SX(0.0)] * nv
    armature = np.asarray(model.armature, dtype=float).reshape(-1)
    for b in range(n_bodies - 1, -1, -1):
        info = infos[b]
        f_lin, f_ang = frc[b]
        # tau = S^T f with S = (0, axis) for revolute and (axis, 0) for prismatic joints.
        tau_b = ca.dot(ca.DM(info.axis), f_ang if info.revolute else f_lin)
        if armature.size == nv and armature[info.idx_v] != 0.0:
            tau_b = tau_b + float(armature[info.idx_v]) * qdd[info.idx_v]
        tau[info.idx_v] = tau_b
        if info.parent > 0:
            # Force from joint frame to parent frame: X f = (R f_l, R f_a + p x R f_l).
            rf_lin = ca.mtimes(rots[b], f_lin)
            rf_ang = ca.mtimes(rots[b], f_ang) + ca.cross(poss[b], rf_lin)
            frc[info.parent - 1][0] = frc[info.parent - 1][0] + rf_lin
            frc[info.parent - 1][1] = frc[info.parent - 1][1] + rf_ang

    return ca.Function("rnea", [q, qd, qdd], [ca.vertcat(*tau)], ["q", "qd", "qdd"], ["tau"])


def casadi_rnea_matches_pinocchio(
    model: pinocchio.Model, n_samples: int = 20, seed: int = 0
) -> float:
    """Compare the CasADi RNEA with :func:`pinocchio.rnea` at random states.

    Parameters
    ----------
    model : pinocchio.Model
        Model with 1-DoF revolute/prismatic joints.
    n_samples : int
        Number of random ``(q, qd, qdd)`` samples.
    seed : int
        Seed of the random generator.

    Returns
    -------
    float
        Maximum absolute torque difference over all samples and joints [N m or N]
        (around ``1e-12`` when the implementation is correct).
    """
    import pinocchio as pin

    rnea = make_casadi_rnea(model)
    data = model.createData()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n_samples):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        qd = rng.uniform(-3.0, 3.0, model.nv)
        qdd = rng.uniform(-10.0, 10.0, model.nv)
        tau_ref = np.asarray(pin.rnea(model, data, q, qd, qdd), dtype=float)
        tau_cas = np.asarray(rnea(q, qd, qdd), dtype=float).reshape(-1)
        worst = max(worst, float(np.max(np.abs(tau_ref - tau_cas))))
    return worst


# --------------------------------------------------------------------------------------------
# Collocation NLP
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Nlp:
    """A built IPOPT solver and its variable layout.

    Decision vector ``[T, vec(z), vec(a)]`` with ``z`` of shape ``(2 dof, N + 1)``
    (column ``k`` = ``(q_k, qd_k)``) and ``a`` of shape ``(dof, N)`` (column ``k`` =
    constant acceleration on interval ``k``).  Constraints per interval ``k``:
    ``(q defect, qd defect, tau(start)/tau_max, tau(end)/tau_max)``.
    """

    solver: ca.Function
    dof: int
    n_intervals: int

    def pack(self, duration_s: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Stack knot ``q``, ``qd`` ``(N+1, dof)`` and interval ``qdd`` ``(N, dof)``."""
        knots = np.hstack([q, qd])
        return np.concatenate([[duration_s], knots.reshape(-1), qdd.reshape(-1)])

    def unpack(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Inverse of :meth:`pack`."""
        n, n_int = self.dof, self.n_intervals
        w = np.asarray(w, dtype=float).reshape(-1)
        n_z = 2 * n * (n_int + 1)
        knots = w[1 : 1 + n_z].reshape(n_int + 1, 2 * n)
        qdd = w[1 + n_z :].reshape(n_int, n)
        return float(w[0]), knots[:, :n], knots[:, n:], qdd


def _model_fingerprint(model: pinocchio.Model) -> str:
    """Hash of everything the symbolic dynamics depends on."""
    h = hashlib.sha256()
    h.update(np.asarray(model.parents, dtype=np.int64).tobytes())
    h.update(np.asarray(model.gravity.vector, dtype=float).tobytes())
    h.update(np.asarray(model.armature, dtype=float).tobytes())
    for j in range(1, model.njoints):
        h.update(model.joints[j].shortname().encode())
        h.update(np.asarray(model.jointPlacements[j].homogeneous, dtype=float).tobytes())
        h.update(np.asarray(model.inertias[j].toDynamicParameters(), dtype=float).tobytes())
        jd = model.joints[j].createData()
        model.joints[j].calc(jd, np.array([0.37]))
        h.update(np.asarray(jd.S, dtype=float).tobytes())
    return h.hexdigest()


def _build_nlp(model: pinocchio.Model, n_intervals: int, max_iter: int) -> _Nlp:
    """Build (or fetch from cache) the collocation NLP for ``model``."""
    key = (_model_fingerprint(model), int(n_intervals), int(max_iter))
    cached = _SOLVER_CACHE.get(key)
    if cached is not None:
        _SOLVER_CACHE.move_to_end(key)
        return cached

    n = model.nv
    n_knots = n_intervals + 1
    rnea = make_casadi_rnea(model).map(n_intervals)

    duration = ca.SX.sym("T")
    knots = ca.SX.sym("z", 2 * n, n_knots)  # column k = (q_k, qd_k)
    acc = ca.SX.sym("a", n, n_intervals)  # column k = qdd on interval k
    q, qd = knots[:n, :], knots[n:, :]
    tau_max = ca.SX.sym("tau_max", n)
    scale = ca.repmat(1.0 / tau_max, 1, n_intervals)

    # Exact double-integrator steps multiplied by N so that they are O(1).
    d_q = n_intervals * (q[:, 1:] - q[:, :-1]) - 0.5 * duration * (qd[:, 1:] + qd[:, :-1])
    d_v = n_intervals * (qd[:, 1:] - qd[:, :-1]) - duration * acc
    tau_start = rnea(q[:, :-1], qd[:, :-1], acc) * scale
    tau_end = rnea(q[:, 1:], qd[:, 1:], acc) * scale

    g = ca.vec(ca.vertcat(d_q, d_v, tau_start, tau_end))
    w = ca.vertcat(duration, ca.vec(knots), ca.vec(acc))
    nlp = {"x": w, "f": duration, "g": g, "p": tau_max}
    opts: dict[str, Any] = {
        "expand": True,
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-8,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.max_iter": int(max_iter),
        "ipopt.mu_strategy": "adaptive",
    }
    solver = ca.nlpsol("free_path", "ipopt", nlp, opts)
    built = _Nlp(solver=solver, dof=n, n_intervals=n_intervals)
    _SOLVER_CACHE[key] = built
    while len(_SOLVER_CACHE) > _SOLVER_CACHE_SIZE:
        _SOLVER_CACHE.popitem(last=False)
    return built


def _default_duration_guess(
    model: pinocchio.Model,
    q_a: np.ndarray,
    q_b: np.ndarray,
    tau_max: np.ndarray,
    v_max: np.ndarray,
) -> float:
    """Per-joint trapezoid-profile time from a crude acceleration bound [s].

    The acceleration capacity of joint ``j`` is estimated at the mid
    configuration as ``(tau_max_j - |g_j|) / M_jj`` (at least 20 % of the
    torque is kept for acceleration), and the slowest joint's trapezoid time
    is inflated by 1.5 to account for coupling.
    """
    import pinocchio as pin

    data = model.createData()
    q_mid = 0.5 * (q_a + q_b)
    m_diag = np.diag(pin.crba(model, data, q_mid)).copy()
    grav = np.abs(np.asarray(pin.computeGeneralizedGravity(model, data, q_mid), dtype=float))
    a_cap = np.maximum(tau_max - grav, 0.2 * tau_max) / np.maximum(m_diag, 1e-9)
    dq = np.abs(q_b - q_a)
    t_joint = np.where(
        dq <= v_max**2 / a_cap, 2.0 * np.sqrt(dq / a_cap), dq / v_max + v_max / a_cap
    )
    t_guess = 1.5 * float(np.max(t_joint))
    # The cubic initial profile peaks at 1.5 dq / T: keep it within the velocity limits.
    t_guess = max(t_guess, 1.05 * float(np.max(1.5 * dq / v_max)), 1e-2)
    return t_guess


def _resample_rows(path: np.ndarray, n_rows: int) -> np.ndarray:
    """Linearly resample a ``(m, dof)`` path to ``n_rows`` rows (uniform parameter)."""
    if path.shape[0] == n_rows:
        return path.copy()
    s_src = np.linspace(0.0, 1.0, path.shape[0])
    s_dst = np.linspace(0.0, 1.0, n_rows)
    return np.column_stack([np.interp(s_dst, s_src, path[:, j]) for j in range(path.shape[1])])


def _initial_guess(
    q_a: np.ndarray,
    q_b: np.ndarray,
    duration_s: float,
    n_intervals: int,
    init_q: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Build the initial guess for a duration ``duration_s`` [s].

    Returns knot ``q`` [rad|m] and ``qd`` [rad/s|m/s], shape ``(N + 1, dof)``,
    and interval accelerations ``qdd`` [rad/s^2|m/s^2], shape ``(N, dof)``.
    """
    n_knots = n_intervals + 1
    dt = duration_s / n_intervals
    if init_q is None:
        # Cubic rest-to-rest profile along the straight joint line.
        s = np.linspace(0.0, 1.0, n_knots)[:, None]
        dq = (q_b - q_a)[None, :]
        q = q_a[None, :] + dq * (3.0 * s**2 - 2.0 * s**3)
        qd = dq * 6.0 * s * (1.0 - s) / duration_s
    else:
        q = _resample_rows(np.asarray(init_q, dtype=float), n_knots)
        q[0], q[-1] = q_a, q_b
        qd = np.gradient(q, dt, axis=0, edge_order=2)
        qd[0] = qd[-1] = 0.0
    qdd = np.diff(qd, axis=0) / dt
    return q, qd, qdd


def free_path_time(
    model: pinocchio.Model,
    q_a: np.ndarray,
    q_b: np.ndarray,
    *,
    tau_max: np.ndarray,
    v_max: np.ndarray,
    q_lower: np.ndarray | None = None,
    q_upper: np.ndarray | None = None,
    n_intervals: int = 400,
    init_q: np.ndarray | None = None,
    init_duration_s: float | None = None,
    max_iter: int = 3000,
) -> FreePathResult:
    """Free-path minimum time of a rest-to-rest motion from ``q_a`` to ``q_b``.

    Direct transcription on a uniform grid with a free final time and
    piecewise-constant accelerations,
    solved by IPOPT (see the module docstring for the formulation).  The NLP
    is built once per (model, ``n_intervals``, ``max_iter``) and cached.

    Parameters
    ----------
    model : pinocchio.Model
        Arm model; all joints 1-DoF revolute (any axis) or prismatic.  Gravity
        is ``model.gravity``.
    q_a, q_b : np.ndarray
        Start and goal configurations, shape ``(dof,)`` [rad or m].
    tau_max : np.ndarray
        Symmetric joint torque (force) limits, shape ``(dof,)`` [N m or N].
    v_max : np.ndarray
        Symmetric joint velocity limits, shape ``(dof,)`` [rad/s or m/s].
    q_lower, q_upper : np.ndarray or None
        Optional joint position bounds, shape ``(dof,)`` [rad or m].
    n_intervals : int
        Number of collocation intervals ``N`` (``N + 1`` knots).
    init_q : np.ndarray or None
        Initial guess of the joint path, shape ``(n_intervals + 1, dof)``
        (other row counts are linearly resampled), assumed uniformly timed
        over ``init_duration_s``.  Default: cubic profile along the straight
        joint line.
    init_duration_s : float or None
        Initial guess of the duration [s].  Default: per-joint trapezoid
        estimate from the torque and velocity limits.
    max_iter : int
        IPOPT iteration limit.

    Returns
    -------
    FreePathResult
        Optimal duration and knot trajectories.  Failures are reported with
        ``success=False`` (and the last IPOPT iterate, or NaNs if the solve
        raised) rather than by an exception.

    Raises
    ------
    ValueError
        If the inputs have inconsistent shapes or the model has unsupported
        joints.
    """
    n = model.nv
    q_a = np.asarray(q_a, dtype=float).reshape(-1)
    q_b = np.asarray(q_b, dtype=float).reshape(-1)
    tau_max = np.asarray(tau_max, dtype=float).reshape(-1)
    v_max = np.asarray(v_max, dtype=float).reshape(-1)
    for name, arr in (("q_a", q_a), ("q_b", q_b), ("tau_max", tau_max), ("v_max", v_max)):
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if np.any(tau_max <= 0.0) or np.any(v_max <= 0.0):
        raise ValueError("tau_max and v_max must be positive")
    if n_intervals < 2:
        raise ValueError("n_intervals must be >= 2")
    lo = np.full(n, -np.inf) if q_lower is None else np.asarray(q_lower, dtype=float).reshape(n)
    hi = np.full(n, np.inf) if q_upper is None else np.asarray(q_upper, dtype=float).reshape(n)

    nlp = _build_nlp(model, n_intervals, max_iter)
    n_knots = n_intervals + 1

    t_guess = (
        float(init_duration_s)
        if init_duration_s is not None and init_duration_s > 0.0
        else _default_duration_guess(model, q_a, q_b, tau_max, v_max)
    )
    q0, qd0, qdd0 = _initial_guess(q_a, q_b, t_guess, n_intervals, init_q)
    q0 = np.clip(q0, lo, hi)
    qd0 = np.clip(qd0, -v_max, v_max)
    x0 = nlp.pack(t_guess, q0, qd0, qdd0)

    lb_knot = np.tile(np.concatenate([lo, -v_max]), (n_knots, 1))
    ub_knot = np.tile(np.concatenate([hi, v_max]), (n_knots, 1))
    lb_knot[0, :n] = ub_knot[0, :n] = q_a
    lb_knot[-1, :n] = ub_knot[-1, :n] = q_b
    lb_knot[[0, -1], n:] = ub_knot[[0, -1], n:] = 0.0
    t_upper = max(100.0 * t_guess, 100.0)
    n_acc = n * n_intervals
    lbx = np.concatenate([[1e-4], lb_knot.reshape(-1), np.full(n_acc, -np.inf)])
    ubx = np.concatenate([[t_upper], ub_knot.reshape(-1), np.full(n_acc, np.inf)])
    ones = np.ones(2 * n)
    lbg = np.tile(np.concatenate([0.0 * ones, -ones]), n_intervals)
    ubg = np.tile(np.concatenate([0.0 * ones, ones]), n_intervals)

    t_start = time.perf_counter()
    try:
        sol = nlp.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=tau_max)
    except RuntimeError as exc:  # IPOPT/CasADi evaluation errors
        nan = np.full((n_knots, n), np.nan)
        return FreePathResult(
            duration_s=float("nan"),
            success=False,
            status=f"exception: {exc}",
            t=np.full(n_knots, np.nan),
            q=nan,
            qd=nan.copy(),
            tau=nan.copy(),
            solve_time_s=time.perf_counter() - t_start,
            qdd=nan.copy(),
        )
    solve_time_s = time.perf_counter() - t_start
    status = str(nlp.solver.stats().get("return_status", "unknown"))

    duration_s, q, qd, acc = nlp.unpack(np.asarray(sol["x"], dtype=float))
    g_blocks = np.asarray(sol["g"], dtype=float).reshape(n_intervals, 4 * n)
    tau_start = g_blocks[:, 2 * n : 3 * n] * tau_max
    tau_end = g_blocks[:, 3 * n :] * tau_max
    # Knot values are right-continuous (interval k starts at knot k); the last knot takes
    # the end of the last interval.
    return FreePathResult(
        duration_s=duration_s,
        success=status in _SUCCESS_STATUSES,
        status=status,
        t=np.linspace(0.0, duration_s, n_knots),
        q=q,
        qd=qd,
        tau=np.vstack([tau_start, tau_end[-1:]]),
        solve_time_s=solve_time_s,
        qdd=np.vstack([acc, acc[-1:]]),
    )


# --------------------------------------------------------------------------------------------
# Test model and demo
# --------------------------------------------------------------------------------------------


def reduced_ur5_model(n_joints: int = 3) -> pinocchio.Model:
    """UR5 (example-robot-data) reduced to its first ``n_joints`` joints.

    The remaining joints are locked at zero; their links are merged into the
    last kept body by :func:`pinocchio.buildReducedModel`.

    Parameters
    ----------
    n_joints : int
        Number of leading joints kept (1 to 6).

    Returns
    -------
    pinocchio.Model
        Reduced model; ``effortLimit`` [N m] and ``velocityLimit`` [rad/s]
        come from the URDF.
    """
    import importlib.metadata
    from pathlib import Path

    import pinocchio as pin

    rel = "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    try:
        import example_robot_data  # type: ignore[import-not-found]

        full = example_robot_data.load("ur5").model
    except ImportError:
        urdf = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(rel)))
        full = pin.buildModelFromUrdf(str(urdf))
    locked = list(range(n_joints + 1, full.njoints))
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def _toppra_line_time(
    model: pinocchio.Model,
    q_a: np.ndarray,
    q_b: np.ndarray,
    tau_max: np.ndarray,
    v_max: np.ndarray,
    n_grid: int = 400,
) -> float:
    """Time-optimal duration along the straight joint line with TOPP-RA [s]."""
    import pinocchio as pin
    import toppra
    import toppra.algorithm as algo
    from toppra import constraint

    data = model.createData()

    def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.asarray(pin.rnea(model, data, q, qd, qdd), dtype=float)

    path = toppra.SplineInterpolator([0.0, 1.0], np.vstack([q_a, q_b]))
    cons = [
        constraint.JointVelocityConstraint(np.column_stack([-v_max, v_max])),
        constraint.JointTorqueConstraint(
            inv_dyn, np.column_stack([-tau_max, tau_max]), np.zeros(model.nv)
        ),
    ]
    instance = algo.TOPPRA(
        cons,
        path,
        gridpoints=np.linspace(0.0, 1.0, n_grid + 1),
        parametrizer="ParametrizeConstAccel",
    )
    traj = instance.compute_trajectory(0.0, 0.0)
    return float(traj.duration) if traj is not None else float("nan")


def _demo() -> None:
    """Self-checks and timings on the reduced UR5 and an analytic single joint."""
    import pinocchio as pin

    model = reduced_ur5_model(3)
    tau_max = np.asarray(model.effortLimit, dtype=float)
    v_max = np.asarray(model.velocityLimit, dtype=float)
    print(
        f"casadi RNEA vs pinocchio.rnea, max |dtau| = "
        f"{casadi_rnea_matches_pinocchio(model):.2e} N m"
    )

    pairs = [
        (np.array([0.0, -1.5, 1.0]), np.array([1.2, -0.7, 0.3])),
        (np.array([-1.0, -0.5, -1.5]), np.array([1.5, -2.0, 1.5])),
        (np.array([0.5, 0.3, 2.0]), np.array([-2.0, -1.2, -0.5])),
    ]
    data = model.createData()
    for q_a, q_b in pairs:
        t0 = time.perf_counter()
        res = free_path_time(model, q_a, q_b, tau_max=tau_max, v_max=v_max, n_intervals=400)
        wall = time.perf_counter() - t0
        # Re-check both ends of every interval with pinocchio.
        acc = res.qdd[:-1]
        tau_chk = np.array(
            [
                pin.rnea(model, data, res.q[k + i], res.qd[k + i], acc[k])
                for k in range(acc.shape[0])
                for i in (0, 1)
            ]
        )
        viol = float(np.max(np.abs(tau_chk) / tau_max) - 1.0)
        t_line = _toppra_line_time(model, q_a, q_b, tau_max, v_max)
        print(
            f"{q_a} -> {q_b}: T_free={res.duration_s:.4f} s  T_line(toppra)={t_line:.4f} s  "
            f"{res.status}  ipopt {res.solve_time_s:.2f} s  call {wall:.2f} s  "
            f"max|tau|/tau_max-1={viol:+.1e}"
        )

    # Analytic check: one revolute joint about z, gravity along -z, bang-bang optimum.
    inertia_zz, tau_lim, dq = 0.8, 5.0, 1.3
    single = pin.Model()
    jid = single.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    single.appendBodyToJoint(
        jid, pin.Inertia(1.0, np.zeros(3), np.diag([0.1, 0.1, inertia_zz])), pin.SE3.Identity()
    )
    res = free_path_time(
        single,
        np.array([0.0]),
        np.array([dq]),
        tau_max=np.array([tau_lim]),
        v_max=np.array([1e3]),
        n_intervals=400,
    )
    t_exact = 2.0 * np.sqrt(dq * inertia_zz / tau_lim)
    print(
        f"single joint: T={res.duration_s:.6f} s exact={t_exact:.6f} s "
        f"rel.err={(res.duration_s - t_exact) / t_exact:+.2e} ({res.status})"
    )


if __name__ == "__main__":
    _demo()
