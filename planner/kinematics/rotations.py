"""Rotation geometry of batches, in plain numpy: cross products, skew matrices, log and minimal
rotations.

The building blocks of the pose IK (:mod:`planner.kinematics.pose_ik`), its spin conventions
(:mod:`planner.kinematics.spin`) and the batched chain (:mod:`planner.kinematics.chain`). Every
function takes stacks: vectors are (N, 3) arrays, rotations (N, 3, 3) matrices (base frame),
angles rad. Nothing here validates its input: the callers do.
"""

from __future__ import annotations

import math

import numpy as np

from planner.types import FloatArray

__all__ = ["angle_between", "cross_rows", "log3", "min_rotation", "skew"]

_EYE3 = np.eye(3)


def cross_rows(u: FloatArray, v: FloatArray) -> FloatArray:
    """Row-wise cross products (numpy.cross without its axis handling, faster on small stacks).

    Parameters
    ----------
    u, v
        (..., 3) arrays, broadcast against each other.

    Returns
    -------
    FloatArray
        (..., 3) ``u × v``.
    """
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    out[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    out[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


def skew(v: FloatArray) -> FloatArray:
    """Cross-product matrices ``[v]×`` (``[v]× w = v × w``).

    Parameters
    ----------
    v
        (..., 3) vectors.

    Returns
    -------
    FloatArray
        (..., 3, 3) skew-symmetric matrices.
    """
    K = np.zeros((*v.shape[:-1], 3, 3))
    K[..., 0, 1] = -v[..., 2]
    K[..., 0, 2] = v[..., 1]
    K[..., 1, 0] = v[..., 2]
    K[..., 1, 2] = -v[..., 0]
    K[..., 2, 0] = -v[..., 1]
    K[..., 2, 1] = v[..., 0]
    return K


def min_rotation(u: FloatArray, v: FloatArray) -> FloatArray:
    """The smallest rotations taking unit vectors ``u`` onto unit vectors ``v``.

    For antiparallel pairs, a half turn about an axis normal to ``u``.

    Parameters
    ----------
    u, v
        (N, 3) unit vectors.

    Returns
    -------
    FloatArray
        (N, 3, 3) rotations ``R`` with ``R u = v``.
    """
    k = cross_rows(u, v)
    c = np.einsum("ij,ij->i", u, v)
    K = skew(k)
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


def angle_between(u: FloatArray, v: FloatArray) -> float:
    """Angle between two (3,) vectors, rad in [0, π] (atan2: accurate near 0 and π, unlike acos).

    Parameters
    ----------
    u, v
        (3,) vectors (need not be unit).

    Returns
    -------
    float
        The angle, rad.
    """
    return math.atan2(float(np.linalg.norm(np.cross(u, v))), float(u @ v))


def log3(R: FloatArray) -> FloatArray:
    """Rotation vectors (axis × angle) of rotations, robust near the identity and a half turn.

    Parameters
    ----------
    R
        (N, 3, 3) rotation matrices.

    Returns
    -------
    FloatArray
        (N, 3) rotation vectors ``w`` with ``exp([w]×) = R``, ``|w|`` in [0, π], rad.
    """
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
