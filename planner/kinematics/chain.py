"""The kinematic chain from the base to the tool frame: forward kinematics, Jacobians, joint
coordinates.

Two evaluations of the same chain, both used by both IKs:

* :class:`Kinematics` evaluates one configuration at a time with pinocchio, on its own
  ``pinocchio.Data`` (not thread-safe): the tool position and rotation, the (6, n_dof) frame
  Jacobian in ``LOCAL_WORLD_ALIGNED`` axes, and the joint-coordinate helpers of the solvers
  (limits, wrapping, whole-turn copies). It is the one tool-frame forward kinematics of the
  planner (:mod:`planner.kinematics.tool` wraps it) and the reference every IK solution is
  checked with.
* :class:`Chain` evaluates many configurations at once in numpy (no pinocchio): tool rotations
  (N, 3, 3), positions (N, 3), joint origins and axes (N, c, 3) and the (N, 6, n_dof) Jacobian.
  The pose IK's batched solver runs on it. It is checked against :class:`Kinematics` when built.

Joint coordinates are one number per active joint (rad, m for prismatic joints), continuous
joints included (pinocchio's (cos, sin) pair is built here). Positions are m, base frame.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np

from planner.exceptions import IKError
from planner.kinematics.robot import frame_id
from planner.kinematics.rotations import cross_rows, skew
from planner.types import BoolArray, FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = ["TWO_PI", "Chain", "Kinematics", "wrap_to_pi"]

TWO_PI = 2.0 * math.pi
"""2π, one whole turn, rad."""

_EYE3 = np.eye(3)


def wrap_to_pi(x: FloatArray) -> FloatArray:
    """Angles wrapped to (-π, π].

    Parameters
    ----------
    x
        Angles of any shape, rad.

    Returns
    -------
    FloatArray
        The same angles modulo 2π, in (-π, π], rad.
    """
    return np.asarray(math.pi - np.mod(math.pi - x, TWO_PI), dtype=float)


class Kinematics:
    """One robot's tool-frame kinematics by pinocchio, one configuration at a time.

    Works on one private ``pinocchio.Data`` (not thread-safe: one object per thread). Besides the
    kinematics it holds the joint masks and limits the solvers read.

    Parameters
    ----------
    robot
        The robot; the tool is ``robot.tool_frame``.

    Attributes
    ----------
    model, data, fid
        pinocchio's model, this object's data, the tool frame's index.
    dof
        Number of active joints.
    lo, hi
        (n_dof,) joint limits, rad or m (±inf for continuous joints).
    cont, revolute, prismatic, bounded, rev_bounded
        (n_dof,) masks: continuous joints; revolute or continuous ones; prismatic ones; those
        with limits (not continuous); bounded revolute ones.
    free_lo, free_hi
        (n_dof,) the limits of a run without limits: ±inf for revolute joints, the limits of
        prismatic ones.
    jid1
        pinocchio's index of the joint whose velocity is column 0 of the Jacobian ("joint 1").
    """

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
            out[..., mask] = wrap_to_pi(out[..., mask])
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
                k_lo = math.ceil((lo - v) / TWO_PI - eps)
                k_hi = math.floor((hi - v) / TWO_PI + eps)
                vals = [min(max(v + TWO_PI * k, lo), hi) for k in range(k_lo, k_hi + 1)]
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
            q[j] += TWO_PI * round((mid - q[j]) / TWO_PI)
        return self.project(q)

    # -- kinematics

    def position(self, q: FloatArray) -> FloatArray:
        """(3,) tool position of (n_dof,) joint coordinates, m (base frame).

        Leaves the tool placement in ``data.oMf[fid]`` (:meth:`frame` reads its rotation).
        """
        self.fk(self.model, self.data, self.pin_q(q))
        return np.array(self.ufp(self.model, self.data, self.fid).translation)

    def frame(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tool rotation (3, 3) and position (3,) of (n_dof,) joint coordinates (base frame, m)."""
        p = self.position(q)
        return np.array(self.data.oMf[self.fid].rotation), p

    def jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tool position (3,) and the (6, n_dof) frame Jacobian in LOCAL_WORLD_ALIGNED axes."""
        J6 = self.jac(self.model, self.data, self.pin_q(q), self.fid, self.lwa)
        return np.array(self.data.oMf[self.fid].translation), J6


class Chain:
    """Forward kinematics and Jacobian of many configurations at once (numpy, no pinocchio).

    The chain is the joints from the base to the tool frame; other active joints (off the
    chain) have zero Jacobian columns. Checked against pinocchio (``kin``) when built.

    Parameters
    ----------
    robot
        The robot (named in errors).
    kin
        Its :class:`Kinematics`.

    Attributes
    ----------
    dof_index
        (c,) per chain joint, its column in the joint coordinates.
    revolute
        (c,) per chain joint, revolute (else prismatic).
    n_chain, dof
        Joints on the chain; active joints.
    six_r
        Six revolute joints, all active: the chain gets the eight pose branch labels
        (:mod:`planner.kinematics.branches`).
    spin_joint, spin_sign
        The joint that turns the tool about its approach axis alone, and the sign of its axis
        along it (:meth:`set_spin_joint`); None until found.

    Raises
    ------
    IKError
        A joint on the chain with more than one degree of freedom, or a chain this class does
        not reproduce pinocchio's kinematics of (``field`` ``"robot"``).
    """

    def __init__(self, robot: Robot, kin: Kinematics) -> None:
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
            RR, pp = kin.frame(qs[i])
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
                RK = (R.reshape(3 * N, 3) @ skew(ax)).reshape(N, 3, 3)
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
                J[:, :3, k] = cross_rows(axes[:, c], p - origins[:, c])
                J[:, 3:, k] = axes[:, c]
            else:
                J[:, :3, k] = axes[:, c]
        return R, p, J, origins, axes
