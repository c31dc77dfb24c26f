"""Branch labels: which continuous family of IK solutions a configuration belongs to.

A label is a generic geometric signature of a configuration that is constant along every
continuous family of solutions avoiding singularities: what makes "stay on one branch"
meaningful. The position IK (:mod:`planner.kinematics.ik`) labels with :func:`position_label`,
the pose IK (:mod:`planner.kinematics.pose_ik`) with :func:`pose_labels`.

Position labels
---------------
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
and ``""`` when joint 1 is not revolute.

Pose labels
-----------
On a 6-joint all-revolute chain every solution carries one of the eight labels of
:data:`POSE_BRANCH_LABELS`, ``"<shoulder>/elbow-<up|down>/wrist-<noflip|flip>"``, a generic
geometric signature (``zᵢ``, ``oᵢ``: axis and origin of joint i in the base frame):

* *shoulder* ``front``/``back``: the sign of ``(w₅ - o₁) · d`` with ``d = z₂ × z₁`` (as in
  the position labels) and ``w₅`` the point of axis 5 nearest axis 6 (their intersection on
  a UR, where the two shoulder solutions have opposite signs);
* *elbow*: ``sign(det J₃) · sign((w₄ - o₁) · d)`` with ``J₃`` the position Jacobian of joints
  1–3 at ``w₄``, the point of axis 4 nearest axis 5 (on a UR the sign of ``sin θ₃``);
* *wrist*: ``noflip`` when ``det[z₄, z₅, z₆] >= 0`` (on a UR the sign of ``sin θ₅``).

Each factor flips only at a singularity, so a UR-type arm has one solution (modulo 2π) per label
at a generic pose. Other arms get the position labels (:func:`position_label`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from planner.exceptions import IKError
from planner.kinematics.chain import Chain, Kinematics
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "BRANCH_LABELS",
    "POSE_BRANCH_LABELS",
    "SHOULDER_LABELS",
    "branch_label",
    "branch_labels",
    "pose_labels",
    "position_label",
]

BRANCH_LABELS: tuple[str, ...] = (
    "front/elbow-up",
    "front/elbow-down",
    "back/elbow-up",
    "back/elbow-down",
)
"""Branch labels of a 3-DOF arm, in the order solutions are sorted."""

SHOULDER_LABELS: tuple[str, ...] = ("front", "back")
"""Branch labels of an arm with ``dof != 3`` whose joint 1 is revolute, in sorted order."""

POSE_BRANCH_LABELS: tuple[str, ...] = tuple(
    f"{s}/elbow-{e}/wrist-{w}"
    for s in ("front", "back")
    for e in ("up", "down")
    for w in ("noflip", "flip")
)
"""Branch labels of a 6-joint revolute arm, in the order solutions are sorted."""


def position_label(kin: Kinematics, q: FloatArray) -> str:
    """Position-IK branch label of a configuration (see the module docstring).

    Parameters
    ----------
    kin
        The robot's kinematics.
    q
        (n_dof,) joint coordinates, rad or m.

    Returns
    -------
    str
        One of :data:`BRANCH_LABELS` (3 joints), of :data:`SHOULDER_LABELS` (other counts), or
        ``""`` when joint 1 is not revolute or does not move the tool.
    """
    if not kin.revolute[0]:
        return ""
    p, J6 = kin.jacobian(q)
    a1 = J6[3:, 0]
    if abs(float(a1 @ a1) - 1.0) > 1e-6:  # joint 1 does not move the tool
        return ""
    d = np.cross(J6[3:, 1], a1) if kin.dof >= 2 else np.zeros(3)
    if float(np.linalg.norm(d)) < 1e-6:
        rot = kin.data.oMi[kin.jid1].rotation
        for col in (0, 1):
            d = rot[:, col] - float(rot[:, col] @ a1) * a1
            if float(np.linalg.norm(d)) >= 1e-6:
                break
    # The component of p - o₁ along a₁ is orthogonal to d: no explicit projection needed.
    s = float((p - kin.data.oMi[kin.jid1].translation) @ d)
    front = s >= 0.0
    shoulder = "front" if front else "back"
    if kin.dof != 3:
        return shoulder
    up = (float(np.linalg.det(J6[:3, :3])) >= 0.0) == front
    return f"{shoulder}/elbow-{'up' if up else 'down'}"


def pose_labels(chain: Chain, kin: Kinematics, q: FloatArray) -> list[str]:
    """Pose-IK branch labels of configurations (see the module docstring).

    Parameters
    ----------
    chain, kin
        The robot's batched chain and kinematics.
    q
        (N, n_dof) joint coordinates, rad or m.

    Returns
    -------
    list[str]
        N labels: of :data:`POSE_BRANCH_LABELS` on a six-revolute chain
        (:attr:`Chain.six_r <planner.kinematics.chain.Chain>`), else :func:`position_label`'s.
    """
    if not chain.six_r:
        return [position_label(kin, row) for row in q]
    _, _, origins, axes = chain.frames(q)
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
    """The points of lines (o1, z1) nearest lines (o2, z2), row by row.

    Parameters
    ----------
    o1, z1, o2, z2
        (N, 3) a point and a unit direction of each line of the two stacks.

    Returns
    -------
    FloatArray
        (N, 3) the point of each first line nearest the second (``o1`` itself when parallel).
    """
    w = o1 - o2
    b = np.einsum("ij,ij->i", z1, z2)
    d = np.einsum("ij,ij->i", z1, w)
    e = np.einsum("ij,ij->i", z2, w)
    den = 1.0 - b * b
    t = np.where(den > 1e-9, (b * e - d) / np.where(den > 1e-9, den, 1.0), 0.0)
    return np.asarray(o1 + t[:, None] * z1, dtype=float)


def branch_labels(robot: Robot) -> tuple[str, ...]:
    """Labels :func:`planner.kinematics.ik.solve_position_ik` can give this robot's solutions.

    Parameters
    ----------
    robot
        The robot.

    Returns
    -------
    tuple[str, ...]
        :data:`BRANCH_LABELS` for 3 joints, :data:`SHOULDER_LABELS` for other counts, ``("",)``
        when joint 1 is not revolute.
    """
    if not robot.joint_types or robot.joint_types[0] not in ("revolute", "continuous"):
        return ("",)
    return BRANCH_LABELS if robot.dof == 3 else SHOULDER_LABELS


def branch_label(robot: Robot, q: npt.ArrayLike) -> str:
    """Position-IK branch label of a configuration (see the module docstring).

    Parameters
    ----------
    robot
        The robot.
    q
        (n_dof,) joint coordinates, rad or m (need not be within the limits).

    Returns
    -------
    str
        The label (:func:`position_label`).

    Raises
    ------
    IKError
        ``q`` has the wrong length or a non-finite value (``field`` ``"q"``).
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (robot.dof,) or not np.all(np.isfinite(arr)):
        raise IKError(
            f"q: expected {robot.dof} finite joint values, got {arr.tolist()!r}",
            field="q",
            value=arr.tolist(),
        )
    return position_label(Kinematics(robot), arr)
