"""Compiled kernels of the path-timing hot loop (numba, ``nopython``, cached on disk).

Two kernels make one path evaluation cheap enough for an optimizer to call thousands of times:

* :func:`path_coefficients` — batched recursive Newton-Euler over every sample of a path. For a
  path q(s) it returns the coefficients of the torque along the path,
  ``tau(s) = a(s) * sdd + b(s) * sd**2 + c(s)``, with ``a = M(q) q'``,
  ``b = M(q) q'' + C(q, q') q'`` and ``c = g(q)``, the same three quantities toppra's
  ``JointTorqueConstraint`` gets from three ``rnea`` calls per gridpoint. The model arrays come
  from the pinocchio model (:class:`planner.kinematics.robot.KernelModel`); the tests check the
  kernel against ``pinocchio.rnea``.
* :func:`toppra_time` — TOPP-RA's two passes (backward controllable sets, greedy forward pass)
  over stage constraints ``alpha * u + beta * x <= gamma`` in the variables u = sdd, x = sd**2,
  reproducing ``toppra.algorithm.TOPPRA`` with the Seidel solver step for step (including its
  forward-pass safety factors), without building a trajectory. Each stage LP has two variables,
  so it is solved exactly instead of by a general LP solver: the backward pass projects the
  stage polygon onto x by Newton steps on the concave envelope of the bounds of u (O(R) per
  step, a few steps; 1.6x faster per 6-DOF path evaluation than eliminating u over all pairs of
  rows, Fourier-Motzkin, which stays as the fallback and the tests' reference).

Two batch loops serve the lazy matrix's estimates: :func:`line_times` (the straight lines of many
pairs, releasing the GIL so that threads share the work) and :func:`bounds_and_nearest` (the
velocity bounds of all pairs and each node's nearest, in one pass).

Nothing here allocates per gridpoint or calls back into Python. One concept (the compiled hot
loop of path evaluations) in one module of about 1100 lines: the kernels share their inlined
helpers, and numba compiles and caches them together.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.types import BoolArray, FloatArray, IntArray

__all__ = [
    "bounds_and_nearest",
    "hermite_position_excess",
    "hermite_time",
    "keep_smallest",
    "line_times",
    "path_coefficients",
    "stage_rows",
    "toppra_time",
    "velocity_xmax",
]

# Mirrors toppra.constants (TINY, SMALL, MAX_TRIES) and its joint-velocity cap JVEL_MAXSD**2.
_TINY = 1e-8
_SMALL = 1e-5
_MAX_TRIES = 10
_X_CAP = 1e16

STATUS_OK = 0
STATUS_UNCONTROLLABLE = 1
STATUS_START_UNCONTROLLABLE = 2
STATUS_FORWARD_FAILED = 3
STATUS_POSITION_LIMITS = 4


@njit(cache=True, inline="always")
def _cr(
    ax: float, ay: float, az: float, bx: float, by: float, bz: float
) -> tuple[float, float, float]:
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def _rt(R: FloatArray, j: int, x: float, y: float, z: float) -> tuple[float, float, float]:
    """R[j]^T @ (x, y, z)."""
    return (
        R[j, 0, 0] * x + R[j, 1, 0] * y + R[j, 2, 0] * z,
        R[j, 0, 1] * x + R[j, 1, 1] * y + R[j, 2, 1] * z,
        R[j, 0, 2] * x + R[j, 1, 2] * y + R[j, 2, 2] * z,
    )


@njit(cache=True, inline="always")
def _rm(R: FloatArray, j: int, x: float, y: float, z: float) -> tuple[float, float, float]:
    """R[j] @ (x, y, z)."""
    return (
        R[j, 0, 0] * x + R[j, 0, 1] * y + R[j, 0, 2] * z,
        R[j, 1, 0] * x + R[j, 1, 1] * y + R[j, 1, 2] * z,
        R[j, 2, 0] * x + R[j, 2, 1] * y + R[j, 2, 2] * z,
    )


@njit(cache=True, inline="always")
def _inertia_times(
    inertia: FloatArray,
    mass: FloatArray,
    com: FloatArray,
    j: int,
    ax: float,
    ay: float,
    az: float,
    lx: float,
    ly: float,
    lz: float,
) -> tuple[float, float, float, float, float, float]:
    """Spatial inertia of body j times the motion (angular a, linear l): (angular, linear)."""
    m = mass[j]
    cx, cy, cz = com[j, 0], com[j, 1], com[j, 2]
    tx, ty, tz = _cr(ax, ay, az, cx, cy, cz)
    fx, fy, fz = m * (lx + tx), m * (ly + ty), m * (lz + tz)
    nx = inertia[j, 0, 0] * ax + inertia[j, 0, 1] * ay + inertia[j, 0, 2] * az
    ny = inertia[j, 1, 0] * ax + inertia[j, 1, 1] * ay + inertia[j, 1, 2] * az
    nz = inertia[j, 2, 0] * ax + inertia[j, 2, 1] * ay + inertia[j, 2, 2] * az
    ux, uy, uz = _cr(cx, cy, cz, fx, fy, fz)
    return nx + ux, ny + uy, nz + uz, fx, fy, fz


@njit(cache=True)
def _rnea3(
    n: int,
    parent: IntArray,
    kind: IntArray,
    axis: FloatArray,
    R: FloatArray,
    p: FloatArray,
    mass: FloatArray,
    com: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    g_up: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    st: FloatArray,
    out_a: FloatArray,
    out_b: FloatArray,
    out_c: FloatArray,
) -> None:
    """Three RNEAs sharing one configuration: a = M dq, b = M ddq + C(q, dq) dq, c = g(q).

    ``st`` is (n, 24) scratch: per joint, [0:3] w, [3:6] v (velocity dq), [6:12] acc A
    (ang, lin), [12:18] acc B, [18:24] acc C; reused for the forces in the backward pass.
    """
    for j in range(n):
        pj = parent[j]
        if pj < 0:
            pw0 = pw1 = pw2 = pv0 = pv1 = pv2 = 0.0
            aA0 = aA1 = aA2 = lA0 = lA1 = lA2 = 0.0
            aB0 = aB1 = aB2 = lB0 = lB1 = lB2 = 0.0
            aC0 = aC1 = aC2 = 0.0
            lC0, lC1, lC2 = g_up[0], g_up[1], g_up[2]
        else:
            pw0, pw1, pw2 = st[pj, 0], st[pj, 1], st[pj, 2]
            pv0, pv1, pv2 = st[pj, 3], st[pj, 4], st[pj, 5]
            aA0, aA1, aA2, lA0, lA1, lA2 = (
                st[pj, 6],
                st[pj, 7],
                st[pj, 8],
                st[pj, 9],
                st[pj, 10],
                st[pj, 11],
            )
            aB0, aB1, aB2, lB0, lB1, lB2 = (
                st[pj, 12],
                st[pj, 13],
                st[pj, 14],
                st[pj, 15],
                st[pj, 16],
                st[pj, 17],
            )
            aC0, aC1, aC2, lC0, lC1, lC2 = (
                st[pj, 18],
                st[pj, 19],
                st[pj, 20],
                st[pj, 21],
                st[pj, 22],
                st[pj, 23],
            )
        px, py, pz = p[j, 0], p[j, 1], p[j, 2]
        # Motion transform parent -> j: (R^T ang, R^T (lin + ang x p)).
        c0, c1, c2 = _cr(pw0, pw1, pw2, px, py, pz)
        w0, w1, w2 = _rt(R, j, pw0, pw1, pw2)
        v0, v1, v2 = _rt(R, j, pv0 + c0, pv1 + c1, pv2 + c2)
        c0, c1, c2 = _cr(aA0, aA1, aA2, px, py, pz)
        xA0, xA1, xA2 = _rt(R, j, aA0, aA1, aA2)
        yA0, yA1, yA2 = _rt(R, j, lA0 + c0, lA1 + c1, lA2 + c2)
        c0, c1, c2 = _cr(aB0, aB1, aB2, px, py, pz)
        xB0, xB1, xB2 = _rt(R, j, aB0, aB1, aB2)
        yB0, yB1, yB2 = _rt(R, j, lB0 + c0, lB1 + c1, lB2 + c2)
        c0, c1, c2 = _cr(aC0, aC1, aC2, px, py, pz)
        xC0, xC1, xC2 = _rt(R, j, aC0, aC1, aC2)
        yC0, yC1, yC2 = _rt(R, j, lC0 + c0, lC1 + c1, lC2 + c2)
        u0, u1, u2 = axis[j, 0], axis[j, 1], axis[j, 2]
        qd = dq[j]
        qa = dq[j]  # column A: qdd = dq
        qb = ddq[j]
        s0, s1, s2 = u0 * qd, u1 * qd, u2 * qd
        if kind[j] == 0:
            e0, e1, e2 = _cr(w0, w1, w2, s0, s1, s2)
            f0, f1, f2 = _cr(v0, v1, v2, s0, s1, s2)
            xA0 += u0 * qa
            xA1 += u1 * qa
            xA2 += u2 * qa
            xB0 += u0 * qb + e0
            xB1 += u1 * qb + e1
            xB2 += u2 * qb + e2
            yB0 += f0
            yB1 += f1
            yB2 += f2
            w0 += s0
            w1 += s1
            w2 += s2
        else:
            e0, e1, e2 = _cr(w0, w1, w2, s0, s1, s2)
            yA0 += u0 * qa
            yA1 += u1 * qa
            yA2 += u2 * qa
            yB0 += u0 * qb + e0
            yB1 += u1 * qb + e1
            yB2 += u2 * qb + e2
            v0 += s0
            v1 += s1
            v2 += s2
        st[j, 0], st[j, 1], st[j, 2], st[j, 3], st[j, 4], st[j, 5] = w0, w1, w2, v0, v1, v2
        st[j, 6], st[j, 7], st[j, 8], st[j, 9], st[j, 10], st[j, 11] = xA0, xA1, xA2, yA0, yA1, yA2
        st[j, 12], st[j, 13], st[j, 14], st[j, 15], st[j, 16], st[j, 17] = (
            xB0,
            xB1,
            xB2,
            yB0,
            yB1,
            yB2,
        )
        st[j, 18], st[j, 19], st[j, 20], st[j, 21], st[j, 22], st[j, 23] = (
            xC0,
            xC1,
            xC2,
            yC0,
            yC1,
            yC2,
        )
    # Body forces, stored over the accelerations: A, B (with v x* I v), C.
    for j in range(n):
        for col in (6, 12, 18):
            n0, n1, n2, f0, f1, f2 = _inertia_times(
                inertia,
                mass,
                com,
                j,
                st[j, col],
                st[j, col + 1],
                st[j, col + 2],
                st[j, col + 3],
                st[j, col + 4],
                st[j, col + 5],
            )
            if col == 12:
                w0, w1, w2, v0, v1, v2 = st[j, 0], st[j, 1], st[j, 2], st[j, 3], st[j, 4], st[j, 5]
                k0, k1, k2, l0, l1, l2 = _inertia_times(
                    inertia, mass, com, j, w0, w1, w2, v0, v1, v2
                )
                # v x* h = (w x k + v x l, w x l)
                t0, t1, t2 = _cr(w0, w1, w2, k0, k1, k2)
                r0, r1, r2 = _cr(v0, v1, v2, l0, l1, l2)
                n0 += t0 + r0
                n1 += t1 + r1
                n2 += t2 + r2
                t0, t1, t2 = _cr(w0, w1, w2, l0, l1, l2)
                f0 += t0
                f1 += t1
                f2 += t2
            st[j, col], st[j, col + 1], st[j, col + 2] = n0, n1, n2
            st[j, col + 3], st[j, col + 4], st[j, col + 5] = f0, f1, f2
    # Backward: tau = S^T f; parent f += (R n + p x R f, R f).
    for j in range(n - 1, -1, -1):
        u0, u1, u2 = axis[j, 0], axis[j, 1], axis[j, 2]
        off = 0 if kind[j] == 0 else 3
        out_a[j] = (
            u0 * st[j, 6 + off] + u1 * st[j, 7 + off] + u2 * st[j, 8 + off] + armature[j] * dq[j]
        )
        out_b[j] = (
            u0 * st[j, 12 + off]
            + u1 * st[j, 13 + off]
            + u2 * st[j, 14 + off]
            + armature[j] * ddq[j]
        )
        out_c[j] = u0 * st[j, 18 + off] + u1 * st[j, 19 + off] + u2 * st[j, 20 + off]
        pj = parent[j]
        if pj >= 0:
            px, py, pz = p[j, 0], p[j, 1], p[j, 2]
            for col in (6, 12, 18):
                f0, f1, f2 = _rm(R, j, st[j, col + 3], st[j, col + 4], st[j, col + 5])
                n0, n1, n2 = _rm(R, j, st[j, col], st[j, col + 1], st[j, col + 2])
                t0, t1, t2 = _cr(px, py, pz, f0, f1, f2)
                st[pj, col] += n0 + t0
                st[pj, col + 1] += n1 + t1
                st[pj, col + 2] += n2 + t2
                st[pj, col + 3] += f0
                st[pj, col + 4] += f1
                st[pj, col + 5] += f2


@njit(cache=True, inline="always")
def _joint_transforms(
    q: FloatArray,
    kind: IntArray,
    axis: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    R: FloatArray,
    p: FloatArray,
) -> None:
    """Fill R[j], p[j]: joint j's frame in its parent's frame at configuration q."""
    n = q.shape[0]
    for j in range(n):
        x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
        if kind[j] == 0:
            ct = math.cos(q[j])
            st = math.sin(q[j])
            vt = 1.0 - ct
            r00, r01, r02 = ct + x * x * vt, x * y * vt - z * st, x * z * vt + y * st
            r10, r11, r12 = y * x * vt + z * st, ct + y * y * vt, y * z * vt - x * st
            r20, r21, r22 = z * x * vt - y * st, z * y * vt + x * st, ct + z * z * vt
            for r in range(3):
                b0, b1, b2 = rotation[j, r, 0], rotation[j, r, 1], rotation[j, r, 2]
                R[j, r, 0] = b0 * r00 + b1 * r10 + b2 * r20
                R[j, r, 1] = b0 * r01 + b1 * r11 + b2 * r21
                R[j, r, 2] = b0 * r02 + b1 * r12 + b2 * r22
                p[j, r] = translation[j, r]
        else:
            d = q[j]
            for r in range(3):
                sacc = 0.0
                for cc in range(3):
                    R[j, r, cc] = rotation[j, r, cc]
                    sacc += rotation[j, r, cc] * axis[j, cc]
                p[j, r] = translation[j, r] + sacc * d


@njit(cache=True)
def path_coefficients(
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    parent: IntArray,
    kind: IntArray,
    axis: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    mass: FloatArray,
    com: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    gravity: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Torque coefficients along a path at M samples.

    Parameters
    ----------
    q, dq, ddq
        (M, n) path position q(s), first and second path derivatives q'(s), q''(s).
    parent ... gravity
        The arrays of :class:`planner.kinematics.robot.KernelModel`.

    Returns
    -------
    a, b, c
        (M, n) each, N·m: ``tau = a * sdd + b * sd**2 + c`` (without friction).
    """
    M, n = q.shape
    a = np.empty((M, n))
    b = np.empty((M, n))
    c = np.empty((M, n))
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    st = np.empty((n, 24))
    g_up = -gravity
    for i in range(M):
        _joint_transforms(q[i], kind, axis, rotation, translation, R, p)
        _rnea3(
            n,
            parent,
            kind,
            axis,
            R,
            p,
            mass,
            com,
            inertia,
            armature,
            g_up,
            dq[i],
            ddq[i],
            st,
            a[i],
            b[i],
            c[i],
        )
    return a, b, c


@njit(cache=True)
def velocity_xmax(dq: FloatArray, v_lower: FloatArray, v_upper: FloatArray) -> FloatArray:
    """Upper bound of x = sd**2 at each sample from joint velocity limits.

    Parameters
    ----------
    dq
        (M, n) path derivative q'(s).
    v_lower, v_upper
        (n,) velocity limits, lower < 0 < upper.

    Returns
    -------
    (M,) bound on sd**2 (capped at 1e16 like toppra's joint-velocity constraint).
    """
    M, n = dq.shape
    out = np.empty(M)
    for i in range(M):
        best = _X_CAP
        for j in range(n):
            d = dq[i, j]
            if d > 0.0:
                lim = v_upper[j] / d
            elif d < 0.0:
                lim = v_lower[j] / d
            else:
                continue
            xm = lim * lim
            if xm < best:
                best = xm
        out[i] = best
    return out


@njit(cache=True)
def stage_rows(
    a_s: FloatArray,
    b_s: FloatArray,
    c_s: FloatArray,
    a_e: FloatArray,
    b_e: FloatArray,
    c_e: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    delta: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Stage rows of TOPP-RA's *interpolation* discretization.

    Stage i constrains ``w = a u + b x + c`` to ``[lower, upper]`` at its start (coefficients
    ``*_s[i]``, with x_i, u_i) and at its end (``*_e[i]``, with x_{i+1} = x_i + 2 delta_i u_i).
    Infinite bounds give trivial rows (0 u + 0 x <= 1).

    Parameters
    ----------
    a_s, b_s, c_s, a_e, b_e, c_e
        (N, m) coefficients at the start and the end of each of the N stages.
    lower, upper
        (m,) bounds of w.
    delta
        (N,) stage lengths in s.

    Returns
    -------
    alpha, beta, gamma
        (N, 4 m): rows ``alpha u + beta x <= gamma`` ordered [upper@start, lower@start,
        upper@end, lower@end].
    """
    N, m = a_s.shape
    alpha = np.zeros((N, 4 * m))
    beta = np.zeros((N, 4 * m))
    gamma = np.ones((N, 4 * m))
    for i in range(N):
        d2 = 2.0 * delta[i]
        for k in range(m):
            ae = a_e[i, k] + d2 * b_e[i, k]
            if math.isfinite(upper[k]):
                alpha[i, k] = a_s[i, k]
                beta[i, k] = b_s[i, k]
                gamma[i, k] = upper[k] - c_s[i, k]
                alpha[i, 2 * m + k] = ae
                beta[i, 2 * m + k] = b_e[i, k]
                gamma[i, 2 * m + k] = upper[k] - c_e[i, k]
            if math.isfinite(lower[k]):
                alpha[i, m + k] = -a_s[i, k]
                beta[i, m + k] = -b_s[i, k]
                gamma[i, m + k] = c_s[i, k] - lower[k]
                alpha[i, 3 * m + k] = -ae
                beta[i, 3 * m + k] = -b_e[i, k]
                gamma[i, 3 * m + k] = c_e[i, k] - lower[k]
    return alpha, beta, gamma


@njit(cache=True)
def _x_range(
    alpha: FloatArray,
    beta: FloatArray,
    gamma: FloatArray,
    d2: float,
    k_lo: float,
    k_hi: float,
    x_hi: float,
) -> tuple[float, float]:
    """Range of x such that some u satisfies the rows and k_lo <= x + d2 u <= k_hi, 0 <= x <= x_hi.

    Returns (nan, nan) when empty.
    """
    R = alpha.shape[0]
    lo = 0.0
    hi = x_hi
    # Rows on x alone.
    for r in range(R):
        if alpha[r] == 0.0:
            if beta[r] > 0.0:
                hi = min(hi, gamma[r] / beta[r])
            elif beta[r] < 0.0:
                lo = max(lo, gamma[r] / beta[r])
            elif gamma[r] < 0.0:
                return math.nan, math.nan
    # Pairs (lower bound on u, upper bound on u); the K rows are d2 u <= k_hi - x (upper) and
    # -d2 u <= x - k_lo (lower), handled as extra rows R (upper) and R + 1 (lower).
    for kk in range(R + 2):
        if kk < R:
            A = alpha[kk]
            bk = beta[kk]
            gk = gamma[kk]
        elif kk == R:
            continue
        else:
            A = -d2
            bk = -1.0
            gk = -k_lo
        if A >= 0.0:
            continue
        for ll in range(R + 1):
            if ll < R:
                B = alpha[ll]
                bl = beta[ll]
                gl = gamma[ll]
            else:
                B = d2
                bl = 1.0
                gl = k_hi
            if B <= 0.0:
                continue
            # (gk - bk x)/A <= (gl - bl x)/B  <=>  (bl A - bk B) x >= gl A - gk B
            cx = bl * A - bk * B
            dd = gl * A - gk * B
            if cx > 0.0:
                lo = max(lo, dd / cx)
            elif cx < 0.0:
                hi = min(hi, dd / cx)
            elif dd > 0.0:
                return math.nan, math.nan
    tol = 1e-12 * (1.0 + abs(hi))
    if lo > hi + tol:
        return math.nan, math.nan
    if lo > hi:
        lo = hi
    return lo, hi


@njit(cache=True)
def _x_range_newton(
    alpha: FloatArray,
    beta: FloatArray,
    gamma: FloatArray,
    d2: float,
    k_lo: float,
    k_hi: float,
    x_hi: float,
) -> tuple[float, float]:
    """:func:`_x_range` by Newton steps on the bounds of u instead of all pairs of rows.

    At fixed x the rows bound u from above by lines ``U_l(x)`` (rows with alpha > 0 and the
    ``x + d2 u <= k_hi`` row) and from below by lines ``L_k(x)`` (alpha < 0 and
    ``x + d2 u >= k_lo``); x is feasible when ``f(x) = min U - max L >= 0``. ``f`` is concave
    and piecewise linear, and every difference ``U_l - L_k`` lies above it, so the root of the
    pair active at the current end is never beyond the true end of the feasible interval:
    stepping from the x-only bounds inwards converges monotonically in a few steps (O(R) each,
    against O(R^2) for all pairs). Falls back to :func:`_x_range` if it has not converged in
    ``R + 2`` steps.
    """
    R = alpha.shape[0]
    lo = 0.0
    hi = x_hi
    for r in range(R):
        if alpha[r] == 0.0:
            if beta[r] > 0.0:
                hi = min(hi, gamma[r] / beta[r])
            elif beta[r] < 0.0:
                lo = max(lo, gamma[r] / beta[r])
            elif gamma[r] < 0.0:
                return math.nan, math.nan
    tol = 1e-12 * (1.0 + abs(hi))
    if lo > hi + tol:
        return math.nan, math.nan
    inv_d2 = 1.0 / d2
    for side in range(2):
        # side 0: largest feasible x, stepping down from hi; side 1: smallest, up from lo.
        x = hi if side == 0 else lo
        done = False
        for _ in range(R + 2):
            # min over upper lines and max over lower lines at x, with their slopes.
            u_min = (k_hi - x) * inv_d2
            su = -inv_d2
            u_max = (k_lo - x) * inv_d2
            sl = -inv_d2
            for r in range(R):
                A = alpha[r]
                if A == 0.0:
                    continue
                val = (gamma[r] - beta[r] * x) / A
                slope = -beta[r] / A
                if A > 0.0:
                    if val < u_min or (val == u_min and (slope > su if side == 0 else slope < su)):
                        u_min = val
                        su = slope
                else:
                    if val > u_max or (val == u_max and (slope < sl if side == 0 else slope > sl)):
                        u_max = val
                        sl = slope
            f = u_min - u_max
            if f >= -1e-12 * (1.0 + abs(u_min) + abs(u_max)):
                done = True
                break
            df = su - sl
            if (side == 0 and df >= 0.0) or (side == 1 and df <= 0.0):
                return math.nan, math.nan
            x_new = x - f / df
            if side == 0:
                if x_new < lo - tol:
                    return math.nan, math.nan
                if not x_new < x:
                    break
            else:
                if x_new > hi + tol:
                    return math.nan, math.nan
                if not x_new > x:
                    break
            x = x_new
        if not done:
            return _x_range(alpha, beta, gamma, d2, k_lo, k_hi, x_hi)
        if side == 0:
            hi = x
        else:
            lo = min(x, hi)
    return lo, hi


@njit(cache=True)
def _u_max(
    alpha: FloatArray,
    beta: FloatArray,
    gamma: FloatArray,
    d2: float,
    x: float,
    k_lo: float,
    k_hi: float,
) -> float:
    """Largest u feasible at fixed x with k_lo <= x + d2 u <= k_hi; nan when none."""
    R = alpha.shape[0]
    u_hi = (k_hi - x) / d2
    u_lo = (k_lo - x) / d2
    for r in range(R):
        rhs = gamma[r] - beta[r] * x
        A = alpha[r]
        if A > 0.0:
            u_hi = min(u_hi, rhs / A)
        elif A < 0.0:
            u_lo = max(u_lo, rhs / A)
        elif rhs < -1e-9 * (1.0 + abs(gamma[r])):
            return math.nan
    if u_lo > u_hi + 1e-9 * (1.0 + abs(u_hi)):
        return math.nan
    return u_hi


@njit(cache=True)
def toppra_time(
    alpha: FloatArray,
    beta: FloatArray,
    gamma: FloatArray,
    x_max: FloatArray,
    delta: FloatArray,
) -> tuple[float, int, FloatArray]:
    """Minimum rest-to-rest traversal time of a discretized path (TOPP-RA, time only).

    Parameters
    ----------
    alpha, beta, gamma
        (N, R) stage rows ``alpha u + beta x <= gamma`` (see :func:`stage_rows`).
    x_max
        (N + 1,) upper bound of x = sd**2 at each gridpoint (joint velocity limits).
    delta
        (N,) stage lengths in s.

    Returns
    -------
    duration
        Seconds, under toppra's constant-acceleration parametrization (inf on failure).
    status
        0 ok, 1 a controllable set is empty, 2 rest is not controllable at the start,
        3 the forward pass failed.
    x
        (N + 1,) squared path velocity profile (nan on failure).
    """
    N = alpha.shape[0]
    K = np.empty((N + 1, 2))
    xs = np.full(N + 1, math.nan)
    K[N, 0] = 0.0
    K[N, 1] = 0.0
    for i in range(N - 1, -1, -1):
        lo, hi = _x_range_newton(
            alpha[i], beta[i], gamma[i], 2.0 * delta[i], K[i + 1, 0], K[i + 1, 1], x_max[i]
        )
        if math.isnan(lo):
            return math.inf, STATUS_UNCONTROLLABLE, xs
        K[i, 0] = max(lo, 0.0)
        K[i, 1] = hi
    if K[0, 0] > _SMALL or K[0, 1] + _SMALL < 0.0:
        return math.inf, STATUS_START_UNCONTROLLABLE, xs
    xs[0] = 0.0
    tries = 0
    i = 0
    while i < N:
        d2 = 2.0 * delta[i]
        u = _u_max(alpha[i], beta[i], gamma[i], d2, xs[i], K[i + 1, 0], K[i + 1, 1])
        if math.isnan(u):
            if tries < _MAX_TRIES:
                xs[i] = max(xs[i] - _TINY, 0.999 * xs[i])
                tries += 1
                continue
            xs[:] = math.nan
            return math.inf, STATUS_FORWARD_FAILED, xs
        tries = 0
        x_next = xs[i] + d2 * u
        x_next = max(x_next - _TINY, 0.9999 * x_next)
        xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
        i += 1
    duration = 0.0
    for i in range(N):
        sd = math.sqrt(max(xs[i], 0.0)) + math.sqrt(max(xs[i + 1], 0.0))
        if sd <= 0.0:
            return math.inf, STATUS_FORWARD_FAILED, xs
        duration += 2.0 * delta[i] / sd
    return duration, STATUS_OK, xs


@njit(cache=True)
def hermite_position_excess(
    points: FloatArray, tangents: FloatArray, q_lower: FloatArray, q_upper: FloatArray
) -> float:
    """Largest excursion of a cubic Hermite path beyond [q_lower, q_upper] (0.0 if inside).

    Each segment's cubic is bounded exactly via the roots of its derivative.

    Parameters
    ----------
    points, tangents
        (K + 2, n) knot points and dq/ds at the knots on uniform knots over [0, 1].
    q_lower, q_upper
        (n,) position limits (may be infinite).
    """
    S = points.shape[0] - 1
    n = points.shape[1]
    h = 1.0 / S
    worst = 0.0
    for k in range(S):
        for j in range(n):
            p0 = points[k, j]
            p1 = points[k + 1, j]
            m0 = h * tangents[k, j]
            m1 = h * tangents[k + 1, j]
            c1 = m0
            c2 = -3.0 * p0 - 2.0 * m0 + 3.0 * p1 - m1
            c3 = 2.0 * p0 + m0 - 2.0 * p1 + m1
            lo = min(p0, p1)
            hi = max(p0, p1)
            A = 3.0 * c3
            B = 2.0 * c2
            C = c1
            r1 = -1.0
            r2 = -1.0
            if abs(A) > 1e-14:
                disc = B * B - 4.0 * A * C
                if disc >= 0.0:
                    sq = math.sqrt(disc)
                    r1 = (-B + sq) / (2.0 * A)
                    r2 = (-B - sq) / (2.0 * A)
            elif B != 0.0:
                r1 = -C / B
            for r in (r1, r2):
                if 0.0 < r < 1.0:
                    val = p0 + c1 * r + c2 * r * r + c3 * r * r * r
                    lo = min(lo, val)
                    hi = max(hi, val)
            worst = max(worst, q_lower[j] - lo, hi - q_upper[j])
    return worst


@njit(cache=True)
def hermite_time(
    points: FloatArray,
    tangents: FloatArray,
    basis: FloatArray,
    parent: IntArray,
    kind: IntArray,
    axis: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    mass: FloatArray,
    com: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    gravity: FloatArray,
    coulomb: FloatArray,
    tau_lower: FloatArray,
    tau_upper: FloatArray,
    a_lower: FloatArray,
    a_upper: FloatArray,
    v_lower: FloatArray,
    v_upper: FloatArray,
    q_lower: FloatArray,
    q_upper: FloatArray,
) -> tuple[float, int]:
    """Minimum rest-to-rest time of a cubic Hermite path, fused: the optimizer's objective.

    Equivalent to sampling the path, :func:`path_coefficients`, :func:`stage_rows` (torque rows
    plus, when ``a_lower``/``a_upper`` are finite, acceleration rows) and :func:`toppra_time`, with
    one compiled call and no temporaries per gridpoint. The velocity bound and the row writing of
    :func:`velocity_xmax` / :func:`stage_rows` are repeated inline on purpose: factoring them into
    shared helpers measured ~15 % slower per evaluation (96 vs 83 us at 120 stages). The tests pin
    the two routes to each other (``test_time_only_pass_equals_toppra``).

    Parameters
    ----------
    points, tangents
        (K + 2, n) Hermite knot data on uniform knots over [0, 1].
    basis
        (3, m + 1, 4) Hermite basis and its first two derivatives at the m + 1 uniform local
        samples of a segment (:func:`planner.timing.path.hermite_basis`).
    parent ... gravity
        :class:`planner.kinematics.robot.KernelModel` arrays.
    coulomb
        (n,) Coulomb friction, N·m.
    tau_lower ... q_upper
        (n,) limits (acceleration and position limits may be infinite).

    Returns
    -------
    duration
        Seconds (inf when infeasible).
    status
        0 ok, 1/2/3 as :func:`toppra_time`, 4 outside the position limits.
    """
    excess = hermite_position_excess(points, tangents, q_lower, q_upper)
    if excess > 0.0:
        return math.inf, STATUS_POSITION_LIMITS
    S = points.shape[0] - 1
    n = points.shape[1]
    mp1 = basis.shape[1]
    m = mp1 - 1
    N = S * m
    h = 1.0 / S
    inv_h = float(S)
    accel = False
    for j in range(n):
        if math.isfinite(a_lower[j]) or math.isfinite(a_upper[j]):
            accel = True
    w = 2 * n if accel else n
    lower = np.empty(w)
    upper = np.empty(w)
    for j in range(n):
        lower[j] = tau_lower[j]
        upper[j] = tau_upper[j]
        if accel:
            lower[n + j] = a_lower[j]
            upper[n + j] = a_upper[j]
    # Coefficients at every local sample of every segment: (S, m + 1, w).
    ca = np.empty((S, mp1, w))
    cb = np.empty((S, mp1, w))
    cc = np.empty((S, mp1, w))
    x_max = np.empty(N + 1)
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    st = np.empty((n, 24))
    qv = np.empty(n)
    d1 = np.empty(n)
    d2 = np.empty(n)
    g_up = -gravity
    for k in range(S):
        for t in range(mp1):
            for j in range(n):
                P0 = points[k, j]
                M0 = h * tangents[k, j]
                P1 = points[k + 1, j]
                M1 = h * tangents[k + 1, j]
                qv[j] = (
                    basis[0, t, 0] * P0
                    + basis[0, t, 1] * M0
                    + basis[0, t, 2] * P1
                    + basis[0, t, 3] * M1
                )
                d1[j] = (
                    basis[1, t, 0] * P0
                    + basis[1, t, 1] * M0
                    + basis[1, t, 2] * P1
                    + basis[1, t, 3] * M1
                ) * inv_h
                d2[j] = (
                    (
                        basis[2, t, 0] * P0
                        + basis[2, t, 1] * M0
                        + basis[2, t, 2] * P1
                        + basis[2, t, 3] * M1
                    )
                    * inv_h
                    * inv_h
                )
            _joint_transforms(qv, kind, axis, rotation, translation, R, p)
            _rnea3(
                n,
                parent,
                kind,
                axis,
                R,
                p,
                mass,
                com,
                inertia,
                armature,
                g_up,
                d1,
                d2,
                st,
                ca[k, t, :n],
                cb[k, t, :n],
                cc[k, t, :n],
            )
            for j in range(n):
                if coulomb[j] != 0.0:
                    if d1[j] > 0.0:
                        cc[k, t, j] += coulomb[j]
                    elif d1[j] < 0.0:
                        cc[k, t, j] -= coulomb[j]
                if accel:
                    ca[k, t, n + j] = d1[j]
                    cb[k, t, n + j] = d2[j]
                    cc[k, t, n + j] = 0.0
            # Velocity bound at gridpoints: segment starts, plus the path's end.
            if t < m or k == S - 1:
                best = _X_CAP
                for j in range(n):
                    d = d1[j]
                    if d > 0.0:
                        lim = v_upper[j] / d
                    elif d < 0.0:
                        lim = v_lower[j] / d
                    else:
                        continue
                    if lim * lim < best:
                        best = lim * lim
                x_max[k * m + t] = best
    # Stage rows (interpolation scheme; end coefficients are the left limits at knots).
    R4 = 4 * w
    alpha = np.zeros((N, R4))
    beta = np.zeros((N, R4))
    gamma = np.ones((N, R4))
    delta = np.full(N, 1.0 / N)
    d2s = 2.0 / N
    for k in range(S):
        for t in range(m):
            i = k * m + t
            for r in range(w):
                aS = ca[k, t, r]
                bS = cb[k, t, r]
                cS = cc[k, t, r]
                aE = ca[k, t + 1, r] + d2s * cb[k, t + 1, r]
                bE = cb[k, t + 1, r]
                cE = cc[k, t + 1, r]
                if math.isfinite(upper[r]):
                    alpha[i, r] = aS
                    beta[i, r] = bS
                    gamma[i, r] = upper[r] - cS
                    alpha[i, 2 * w + r] = aE
                    beta[i, 2 * w + r] = bE
                    gamma[i, 2 * w + r] = upper[r] - cE
                if math.isfinite(lower[r]):
                    alpha[i, w + r] = -aS
                    beta[i, w + r] = -bS
                    gamma[i, w + r] = cS - lower[r]
                    alpha[i, 3 * w + r] = -aE
                    beta[i, 3 * w + r] = -bE
                    gamma[i, 3 * w + r] = cE - lower[r]
    duration, status, _ = toppra_time(alpha, beta, gamma, x_max, delta)
    return duration, status


@njit(cache=True, nogil=True)
def line_times(
    q_from: FloatArray,
    q_to: FloatArray,
    basis: FloatArray,
    parent: IntArray,
    kind: IntArray,
    axis: FloatArray,
    rotation: FloatArray,
    translation: FloatArray,
    mass: FloatArray,
    com: FloatArray,
    inertia: FloatArray,
    armature: FloatArray,
    gravity: FloatArray,
    coulomb: FloatArray,
    tau_lower: FloatArray,
    tau_upper: FloatArray,
    a_lower: FloatArray,
    a_upper: FloatArray,
    v_lower: FloatArray,
    v_upper: FloatArray,
    q_lower: FloatArray,
    q_upper: FloatArray,
) -> FloatArray:
    """(P,) minimum times of the straight joint lines ``q_from[p] -> q_to[p]`` ((P, n) each), s.

    :func:`hermite_time` of each line (K = 0, both tangents the chord) in one compiled loop
    that releases the GIL, so that threads time disjoint batches at once: the lazy matrix's
    estimates, ~3x cheaper per pair than one Python call per line.
    """
    P, n = q_from.shape
    out = np.empty(P)
    points = np.empty((2, n))
    tangents = np.empty((2, n))
    for p in range(P):
        for j in range(n):
            points[0, j] = q_from[p, j]
            points[1, j] = q_to[p, j]
            d = q_to[p, j] - q_from[p, j]
            tangents[0, j] = d
            tangents[1, j] = d
        out[p], _ = hermite_time(
            points, tangents, basis, parent, kind, axis, rotation, translation, mass, com,
            inertia, armature, gravity, coulomb, tau_lower, tau_upper, a_lower, a_upper,
            v_lower, v_upper, q_lower, q_upper,
        )  # fmt: skip
    return out


@njit(cache=True, inline="always")
def keep_smallest(vals: FloatArray, idx: IntArray, row: int, v: float, j: int) -> None:
    """Insert (v, j) into row ``row`` of the ascending buffers ``vals``/``idx`` (k wide) if it
    is smaller than their largest entry (ties keep the lower index: stable)."""
    k = vals.shape[1]
    if not v < vals[row, k - 1]:
        return
    p = k - 1
    while p > 0 and vals[row, p - 1] > v:
        vals[row, p] = vals[row, p - 1]
        idx[row, p] = idx[row, p - 1]
        p -= 1
    vals[row, p] = v
    idx[row, p] = j


@njit(cache=True, nogil=True)
def bounds_and_nearest(
    q: FloatArray,
    v_lower: FloatArray,
    v_upper: FloatArray,
    needed: BoolArray,
    k: int,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Velocity bounds of every pair and each node's ``k`` nearest by them, in one pass.

    Parameters
    ----------
    q
        (n, n_dof) configurations, rad or m.
    v_lower, v_upper
        (n_dof,) velocity limits (v_lower < 0 < v_upper).
    needed
        (n, n) the pairs that count as neighbours.
    k
        Neighbours per node and direction, 1 <= k.

    Returns
    -------
    bound
        (n, n) ``max_j dq_j / v_upper_j`` (``dq_j / v_lower_j`` moving down), s; the diagonal 0.
    out_idx, in_idx
        (n, k) per node the ``k`` nodes with the smallest needed bound from it / to it (-1 where
        fewer exist), nearest first.
    """
    n, m = q.shape
    bound = np.empty((n, n))
    out_v = np.full((n, k), np.inf)
    out_i = np.full((n, k), -1, dtype=np.int64)
    in_v = np.full((n, k), np.inf)
    in_i = np.full((n, k), -1, dtype=np.int64)
    for a in range(n):
        for b in range(n):
            t = 0.0
            for j in range(m):
                d = q[b, j] - q[a, j]
                x = d / v_upper[j] if d >= 0.0 else d / v_lower[j]
                if x > t:
                    t = x
            bound[a, b] = t
            if a != b and needed[a, b]:
                keep_smallest(out_v, out_i, a, t, b)
                keep_smallest(in_v, in_i, b, t, a)
    return bound, out_i, in_i
