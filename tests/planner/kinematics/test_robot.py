"""Tests of planner.kinematics.robot: URDF loading, joints, limits, friction, kernels, errors."""

from __future__ import annotations

import math
import pickle
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from planner import Robot, RobotModelError, UrdfParseError, load_builtin_robot, load_robot
from planner.kinematics.robot import BUILTIN_ROBOTS, KernelModel
from planner.timing.kernels import path_coefficients
from tests.helpers import vendor_urdf

DATA = Path(__file__).resolve().parents[2] / "data"
MIXED_URDF = DATA / "kernel_mixed.urdf"

UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"
OTHER_VENDORS = (
    "xarm_description/urdf/xarm7.urdf",
    "kinova_description/robots/kinova.urdf",
    "z1_description/urdf/z1.urdf",
)
UR5_ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_WRIST = {"wrist_1_joint": -1.2, "wrist_2_joint": 0.7, "wrist_3_joint": 0.3}
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]
# panda_joint4's range [-3.07, -0.07] excludes 0, so it must be locked explicitly.
PANDA_WRIST = {"panda_joint4": -1.5, "panda_joint5": 0.3, "panda_joint6": 1.2, "panda_joint7": 0.4}

ATOL_DYN = 1e-9  # N·m (N): kernel / reduced-model dynamics against pinocchio's rnea


# --------------------------------------------------------------------------------------------
# Helpers


def _urdf_limits(path: Path) -> dict[str, dict[str, Any]]:
    """Joint type and <limit> attributes of every joint of a URDF file, parsed independently."""
    out: dict[str, dict[str, Any]] = {}
    for jel in ET.parse(path).getroot().findall("joint"):
        lim = jel.find("limit")
        entry: dict[str, Any] = {"type": jel.attrib["type"]}
        if lim is not None:
            entry.update({k: float(v) for k, v in lim.attrib.items()})
        out[jel.attrib["name"]] = entry
    return out


def _random_q(robot: Robot, rng: np.random.Generator, m: int) -> np.ndarray:
    """(m, dof) configurations inside the position limits (continuous joints in [-2π, 2π])."""
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -2.0 * math.pi)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, 2.0 * math.pi)
    return rng.uniform(lo, hi, size=(m, robot.dof))


def _kernel_args(k: KernelModel) -> tuple[np.ndarray, ...]:
    names = ("parent", "kind", "axis", "rotation", "translation")
    names += ("mass", "com", "inertia", "armature", "gravity")
    return tuple(getattr(k, name) for name in names)


def _full_state(
    full: pin.Model, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-model q, v, a: active joints from (q, v, a), locked ones at their value, at rest."""
    qf, vf, af = pin.neutral(full), np.zeros(full.nv), np.zeros(full.nv)
    values = dict(robot.locked_joints)
    for j, name in enumerate(robot.joint_names):
        values[name] = q[j]
        jm = full.joints[full.getJointId(name)]
        vf[jm.idx_v], af[jm.idx_v] = v[j], a[j]
    for name, value in values.items():
        jid = full.getJointId(name)
        assert jid < full.njoints, name
        jm = full.joints[jid]
        if jm.nq == 2:
            qf[jm.idx_q : jm.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            qf[jm.idx_q] = value
    return qf, vf, af


def _active_v_indices(full: pin.Model, robot: Robot) -> list[int]:
    return [full.joints[full.getJointId(n)].idx_v for n in robot.joint_names]


def _robot_xml(
    joints: str,
    links: str = "",
    *,
    j1_limit: str = '<limit lower="-1" upper="1" effort="10" velocity="2"/>',
    j1_extra: str = "",
    l1_inertial: str = (
        '<inertial><mass value="1"/>'
        '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
    ),
) -> str:
    """A small URDF: base → j1 (revolute about z) → l1, then the given extra joints/links."""
    return f"""<robot name="t">
  <link name="base"/>
  <link name="l1">{l1_inertial}</link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>{j1_limit}{j1_extra}
  </joint>
  {links}
  {joints}
</robot>"""


def _two_joint_xml(**kw: Any) -> str:
    """Like :func:`_robot_xml` with a second revolute joint j2 (l1 → l2, limits ±1.5)."""
    return _robot_xml(
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>'
        '<origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>'
        '<limit lower="-1.5" upper="1.5" effort="20" velocity="3"/></joint>',
        '<link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="2"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>',
        **kw,
    )


def _inertial(
    mass: str, ixx: str = "0.1", ixy: str = "0", iyy: str = "0.1", izz: str = "0.1"
) -> str:
    return (
        f'<inertial><mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="0" '
        f'iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>'
    )


# --------------------------------------------------------------------------------------------
# 1. The built-in arm


def test_builtin_list_contains_arm3() -> None:
    """BUILTIN_ROBOTS names arm3, and an unknown built-in name is a RobotModelError."""
    assert "arm3" in BUILTIN_ROBOTS
    with pytest.raises(RobotModelError, match="arm7") as err:
        load_builtin_robot("arm7")
    assert err.value.field == "builtin"


def test_arm3_joints_and_tool(arm3: Robot) -> None:
    """arm3 has the active joints waist, shoulder, elbow (revolute) and the tool frame tool0."""
    assert arm3.name == "arm3"
    assert arm3.joint_names == ("waist", "shoulder", "elbow")
    assert arm3.joint_types == ("revolute",) * 3
    assert arm3.dof == 3
    assert arm3.model.nq == 3 and arm3.model.nv == 3
    assert arm3.tool_frame == "tool0"
    assert arm3.model.existFrame("tool0")
    assert dict(arm3.locked_joints) == {}
    assert not arm3.continuous.any()


def test_arm3_limits_match_urdf(arm3: Robot) -> None:
    """arm3's position, velocity and effort limits equal the <limit> values of arm3.urdf."""
    path = Path(str(resources.files("planner").joinpath("robots/arm3.urdf")))
    lim = _urdf_limits(path)
    for key, lo, hi, sym in (
        ("lower", arm3.q_lower, None, False),
        ("upper", arm3.q_upper, None, False),
        ("velocity", arm3.v_lower, arm3.v_upper, True),
        ("effort", arm3.tau_lower, arm3.tau_upper, True),
    ):
        expected = np.array([lim[n][key] for n in arm3.joint_names])
        if sym:
            assert_allclose(lo, -expected, rtol=0, atol=0)
            assert_allclose(hi, expected, rtol=0, atol=0)
        else:
            assert_allclose(lo, expected, rtol=0, atol=0)
    # Spot-check against the file's text, in case both parses agree on something wrong.
    assert_allclose(arm3.q_lower, [-2.967, -1.40, -2.60], rtol=0, atol=0)
    assert_allclose(arm3.tau_upper, [500.0, 650.0, 260.0], rtol=0, atol=0)
    assert_allclose(arm3.v_upper, [3.0, 2.8, 3.2], rtol=0, atol=0)
    assert np.all(np.isinf(arm3.a_lower)) and np.all(np.isinf(arm3.a_upper))
    assert not arm3.has_acceleration_limits


def test_arm3_is_time_reversible(arm3: Robot) -> None:
    """arm3 has symmetric limits and no friction, so it is time-reversible."""
    assert not arm3.has_friction
    assert_allclose(arm3.coulomb, 0.0, rtol=0, atol=0)
    assert_allclose(arm3.viscous, 0.0, rtol=0, atol=0)
    assert arm3.is_time_reversible


def test_arm3_pickle_roundtrip(arm3: Robot) -> None:
    """A pickled arm3 unpickles to a robot with the same joints, limits, tool and dynamics."""
    other = pickle.loads(pickle.dumps(arm3))
    assert isinstance(other, Robot)
    assert other is not arm3
    assert other.joint_names == arm3.joint_names
    assert other.tool_frame == arm3.tool_frame
    limits = ("q_lower", "q_upper", "v_lower", "v_upper", "tau_lower", "tau_upper")
    for attr in (*limits, "a_lower", "a_upper", "coulomb", "viscous"):
        assert_array_equal(getattr(other, attr), getattr(arm3, attr), err_msg=attr)
    q = np.array([0.3, -0.4, 0.9])
    tau_a = pin.rnea(arm3.model, arm3.model.createData(), q, np.zeros(3), np.zeros(3))
    tau_b = pin.rnea(other.model, other.model.createData(), q, np.zeros(3), np.zeros(3))
    assert_allclose(tau_b, tau_a, rtol=0, atol=1e-12)


def test_pickle_keeps_options() -> None:
    """A robot loaded with options (reduction, overrides) unpickles with the same options."""
    robot = load_robot(
        vendor_urdf(UR5),
        active_joints=UR5_ARM,
        locked_joints=UR5_WRIST,
        limits={"elbow_joint": {"velocity": [-1.0, 2.0], "friction": 3.0}},
    )
    other = pickle.loads(pickle.dumps(robot))
    assert other.joint_names == tuple(UR5_ARM)
    assert dict(other.locked_joints) == UR5_WRIST
    assert_array_equal(other.v_lower, robot.v_lower)
    assert_array_equal(other.v_upper, robot.v_upper)
    assert_array_equal(other.coulomb, [0.0, 0.0, 3.0])
    assert not other.is_time_reversible


def test_arm3_kernel_model_shapes(arm3: Robot) -> None:
    """arm3's kernel arrays form a chain of revolute joints with the URDF's axes and masses."""
    k = arm3.kernel
    assert_array_equal(k.parent, [-1, 0, 1])
    assert_array_equal(k.kind, [0, 0, 0])
    assert_allclose(k.axis, [[0, 0, 1], [0, 1, 0], [0, 1, 0]], rtol=0, atol=1e-12)
    assert_allclose(k.translation, [[0, 0, 0], [0.15, 0, 0.45], [0, 0, 0.60]], rtol=0, atol=1e-12)
    # forearm (16 kg) carries the fixed tool0 (12 kg) merged into it.
    assert_allclose(k.mass, [45.0, 22.0, 28.0], rtol=0, atol=1e-12)
    assert_allclose(k.gravity, [0, 0, -9.81], rtol=0, atol=1e-12)


def test_urdf_text_and_path_give_same_robot(tmp_path: Path) -> None:
    """Loading URDF text, a str path and a Path gives the same robot; .urdf returns the text."""
    text = MIXED_URDF.read_text("utf-8")
    a = load_robot(text)
    b = load_robot(str(MIXED_URDF))
    c = load_robot(MIXED_URDF)
    assert a.urdf == text == b.urdf == c.urdf
    for r in (b, c):
        assert r.joint_names == a.joint_names
        assert_array_equal(r.tau_upper, a.tau_upper)


# --------------------------------------------------------------------------------------------
# 2. Vendor URDFs


@pytest.mark.parametrize("relpath", [UR5, PANDA, *OTHER_VENDORS])
def test_vendor_limits_from_urdf(relpath: str) -> None:
    """A vendor URDF loads with finite positive effort/velocity limits equal to its <limit>s."""
    path = vendor_urdf(relpath)
    robot = load_robot(path)
    lim = _urdf_limits(path)
    assert robot.dof >= 6
    for arr in (robot.tau_upper, robot.v_upper, -robot.tau_lower, -robot.v_lower):
        assert np.all(np.isfinite(arr)) and np.all(arr > 0.0)
    for j, name in enumerate(robot.joint_names):
        assert robot.joint_types[j] == lim[name]["type"]
        assert robot.tau_upper[j] == lim[name]["effort"], name
        assert robot.tau_lower[j] == -lim[name]["effort"], name
        assert robot.v_upper[j] == lim[name]["velocity"], name
        assert robot.v_lower[j] == -lim[name]["velocity"], name
        if lim[name]["type"] == "continuous":
            assert robot.q_lower[j] == -math.inf and robot.q_upper[j] == math.inf
        else:
            assert robot.q_lower[j] == lim[name]["lower"], name
            assert robot.q_upper[j] == lim[name]["upper"], name
    assert robot.model.existFrame(robot.tool_frame)
    assert robot.is_time_reversible or robot.has_friction


def test_ur5_default_joints() -> None:
    """UR5 loads with its six arm joints active, in chain order, and tool frame tool0."""
    robot = load_robot(vendor_urdf(UR5))
    assert robot.joint_names == (*UR5_ARM, "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
    assert robot.tool_frame == "tool0"
    assert_array_equal(robot.kernel.parent, [-1, 0, 1, 2, 3, 4])


def test_panda_seven_arm_joints_fingers_locked() -> None:
    """Panda with its 7 arm joints active locks the fingers (mimic included) at 0."""
    robot = load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM)
    assert robot.joint_names == tuple(PANDA_ARM)
    assert robot.dof == 7 and robot.model.nv == 7
    assert dict(robot.locked_joints) == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert_allclose(robot.tau_upper, [87, 87, 87, 87, 12, 12, 12], rtol=0, atol=0)


def test_panda_default_is_the_arm_to_the_hand_fingers_locked() -> None:
    """By default the active joints are those on the chain to the tool frame, which is the
    hand (the trunk ends where the fingers branch off): the fingers are locked at 0."""
    robot = load_robot(vendor_urdf(PANDA))
    assert robot.joint_names == tuple(PANDA_ARM)
    assert robot.tool_frame.startswith("panda_hand")
    assert dict(robot.locked_joints) == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}


def test_kinova_continuous_joints() -> None:
    """Kinova's continuous joints are unbounded and use (cos, sin) in pinocchio's q."""
    robot = load_robot(vendor_urdf("kinova_description/robots/kinova.urdf"))
    mask = robot.continuous
    assert mask.any()
    assert np.all(np.isinf(robot.q_lower[mask])) and np.all(np.isinf(robot.q_upper[mask]))
    assert robot.model.nq == robot.dof + int(mask.sum())
    q = np.linspace(-2.0, 2.0, robot.dof)
    qp = robot.to_pinocchio_q(q)
    assert qp.shape == (robot.model.nq,)
    batch = robot.to_pinocchio_q(np.stack([q, -q]))
    assert batch.shape == (2, robot.model.nq)
    assert_allclose(batch[0], qp, rtol=0, atol=0)
    assert_allclose(np.linalg.norm(qp[:2]), 1.0, rtol=0, atol=1e-12)
    assert_allclose(qp[:2], [math.cos(q[0]), math.sin(q[0])], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("relpath", "active", "locked"),
    [(UR5, UR5_ARM, UR5_WRIST), (PANDA, PANDA_ARM[:3], PANDA_WRIST)],
    ids=["ur5", "panda"],
)
def test_reduced_vendor_matches_full_rnea(
    relpath: str, active: list[str], locked: dict[str, float], rng: np.random.Generator
) -> None:
    """The 3-axis reduction's rnea equals the full model's first 3 entries, locked at rest."""
    path = vendor_urdf(relpath)
    robot = load_robot(path, active_joints=active, locked_joints=locked)
    assert robot.joint_names == tuple(active)
    assert robot.dof == 3 and robot.model.nq == 3 and robot.model.nv == 3
    assert {k: robot.locked_joints[k] for k in locked} == locked
    full = pin.buildModelFromUrdf(str(path))
    fdata, rdata = full.createData(), robot.model.createData()
    idx = _active_v_indices(full, robot)
    assert idx == [0, 1, 2]
    zeros = np.zeros(3)
    for q in _random_q(robot, rng, 8):
        qf, vf, af = _full_state(full, robot, q, zeros, zeros)
        g_red = pin.rnea(robot.model, rdata, q, zeros, zeros)
        g_full = pin.rnea(full, fdata, qf, vf, af)
        assert_allclose(g_red, g_full[idx], rtol=0, atol=ATOL_DYN)
        v, a = rng.normal(size=3), rng.normal(size=3)
        qf, vf, af = _full_state(full, robot, q, v, a)
        tau_red = pin.rnea(robot.model, rdata, q, v, a)
        tau_full = pin.rnea(full, fdata, qf, vf, af)
        assert_allclose(tau_red, tau_full[idx], rtol=0, atol=ATOL_DYN)
    # The locked values matter: the wrist held elsewhere changes the gravity torques.
    q0 = np.array([0.2, -0.7, 0.9])
    other = {k: (v + 0.5 if k != "panda_joint4" else v - 0.5) for k, v in locked.items()}
    moved = load_robot(path, active_joints=active, locked_joints=other)
    g0 = pin.rnea(robot.model, rdata, q0, zeros, zeros)
    g1 = pin.rnea(moved.model, moved.model.createData(), q0, zeros, zeros)
    assert np.max(np.abs(g1 - g0)) > 1e-3


def test_active_joints_sorted_in_model_order() -> None:
    """active_joints given out of order come back in the model's depth-first order."""
    robot = load_robot(
        vendor_urdf(UR5),
        active_joints=["elbow_joint", "shoulder_pan_joint", "shoulder_lift_joint"],
        locked_joints=UR5_WRIST,
    )
    assert robot.joint_names == tuple(UR5_ARM)
    assert_allclose(robot.v_upper, [3.15, 3.15, 3.15], rtol=0, atol=0)


def test_unlisted_locked_joint_outside_limits_at_the_nearest_limit() -> None:
    """A movable joint that is neither active nor locked is locked at the URDF neutral 0, or at
    the limit nearest 0 when 0 is outside its range (panda_joint4: [-3.0718, -0.0698]); the value
    is reported in ``locked_joints``. A requested value outside the limits is still refused."""
    locked = {k: v for k, v in PANDA_WRIST.items() if k != "panda_joint4"}
    robot = load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM[:3], locked_joints=locked)
    assert robot.locked_joints["panda_joint4"] == pytest.approx(-0.0698)
    with pytest.raises(RobotModelError, match="panda_joint4") as err:
        load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM[:3],
                   locked_joints={**locked, "panda_joint4": 0.0})  # fmt: skip
    assert err.value.field == "locked_joints.panda_joint4"
    assert err.value.value == 0.0


# --------------------------------------------------------------------------------------------
# 3. The compiled dynamics kernel


def _reduced_ur5() -> Robot:
    return load_robot(vendor_urdf(UR5), active_joints=UR5_ARM, locked_joints=UR5_WRIST)


def _panda7() -> Robot:
    return load_robot(vendor_urdf(PANDA), active_joints=PANDA_ARM)


KERNEL_ROBOTS: dict[str, Callable[[], Robot]] = {
    "arm3": lambda: load_builtin_robot("arm3"),
    "ur5_reduced": _reduced_ur5,
    "panda7": _panda7,
    "mixed": lambda: load_robot(MIXED_URDF),
    "kinova": lambda: load_robot(vendor_urdf("kinova_description/robots/kinova.urdf")),
}


def _check_kernel(robot: Robot, rng: np.random.Generator, m: int = 12) -> None:
    q = _random_q(robot, rng, m)
    dq = rng.normal(size=(m, robot.dof))
    ddq = rng.normal(size=(m, robot.dof))
    a, b, c = path_coefficients(q, dq, ddq, *_kernel_args(robot.kernel))
    assert a.shape == b.shape == c.shape == (m, robot.dof)
    data = robot.model.createData()
    zero = np.zeros(robot.dof)
    for i in range(m):
        qp = robot.to_pinocchio_q(q[i])
        c_ref = pin.rnea(robot.model, data, qp, zero, zero).copy()
        a_ref = pin.rnea(robot.model, data, qp, zero, dq[i]) - c_ref
        b_ref = pin.rnea(robot.model, data, qp, dq[i], ddq[i]) - c_ref
        assert_allclose(c[i], c_ref, rtol=0, atol=ATOL_DYN, err_msg=f"c at sample {i}")
        assert_allclose(a[i], a_ref, rtol=0, atol=ATOL_DYN, err_msg=f"a at sample {i}")
        assert_allclose(b[i], b_ref, rtol=0, atol=ATOL_DYN, err_msg=f"b at sample {i}")


@pytest.mark.parametrize("name", list(KERNEL_ROBOTS))
def test_kernel_matches_pinocchio(name: str, rng: np.random.Generator) -> None:
    """path_coefficients' a, b, c equal rnea(q,0,dq)-c, rnea(q,dq,ddq)-c, rnea(q,0,0)."""
    _check_kernel(KERNEL_ROBOTS[name](), rng)


def test_mixed_urdf_joint_kinds() -> None:
    """The mixed test URDF has continuous, tilted-revolute and prismatic joints, as intended."""
    robot = load_robot(MIXED_URDF)
    assert robot.joint_names == ("spin", "tilt", "slide", "twist")
    assert robot.joint_types == ("continuous", "revolute", "prismatic", "revolute")
    assert_array_equal(robot.kernel.kind, [0, 0, 1, 0])
    assert_allclose(robot.kernel.axis[1], [0.0, 0.6, 0.8], rtol=0, atol=1e-12)
    assert_allclose(robot.kernel.axis[2], [0.48, 0.6, 0.64], rtol=0, atol=1e-12)
    assert robot.model.nq == 5 and robot.model.nv == 4
    assert robot.q_lower[0] == -math.inf and robot.q_upper[0] == math.inf
    assert_allclose([robot.q_lower[2], robot.q_upper[2]], [-0.30, 0.50], rtol=0, atol=0)
    # Non-trivial joint-origin rotations reach the kernel.
    for j in range(robot.dof):
        assert np.max(np.abs(robot.kernel.rotation[j] - np.eye(3))) > 0.05


def test_kernel_continuous_joint_is_periodic(rng: np.random.Generator) -> None:
    """Shifting the continuous joint by 2π leaves the kernel's coefficients unchanged."""
    robot = load_robot(MIXED_URDF)
    q = _random_q(robot, rng, 5)
    dq, ddq = rng.normal(size=q.shape), rng.normal(size=q.shape)
    shifted = q.copy()
    shifted[:, 0] += 2.0 * math.pi
    args = _kernel_args(robot.kernel)
    ref = path_coefficients(q, dq, ddq, *args)
    out = path_coefficients(shifted, dq, ddq, *args)
    for x, y in zip(ref, out, strict=True):
        assert_allclose(y, x, rtol=0, atol=1e-9)


def test_kernel_with_armature(rng: np.random.Generator) -> None:
    """With rotor armature set on model and kernel alike, the kernel still matches rnea."""
    robot = load_robot(MIXED_URDF)
    armature = np.array([0.3, 0.05, 1.5, 0.01])
    robot.model.armature[:] = armature
    k = robot.kernel
    args = (*_kernel_args(k)[:-2], armature, k.gravity)
    m = 6
    q = _random_q(robot, rng, m)
    dq, ddq = rng.normal(size=(m, 4)), rng.normal(size=(m, 4))
    a, b, _ = path_coefficients(q, dq, ddq, *args)
    a0, _, _ = path_coefficients(q, dq, ddq, *_kernel_args(k))
    data = robot.model.createData()
    zero = np.zeros(4)
    for i in range(m):
        qp = robot.to_pinocchio_q(q[i])
        c_ref = pin.rnea(robot.model, data, qp, zero, zero).copy()
        a_ref = pin.rnea(robot.model, data, qp, zero, dq[i]) - c_ref
        b_ref = pin.rnea(robot.model, data, qp, dq[i], ddq[i]) - c_ref
        assert_allclose(a[i], a_ref, rtol=0, atol=ATOL_DYN)
        assert_allclose(b[i], b_ref, rtol=0, atol=ATOL_DYN)
    assert_allclose(a - a0, armature * dq, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# 4. Limit overrides and friction


def test_limit_overrides_applied(arm3: Robot) -> None:
    """Overrides of effort, velocity, acceleration and position limits replace the URDF's."""
    robot = load_builtin_robot(
        "arm3",
        limits={
            "elbow": {
                "effort": 100.0,
                "velocity": [-1.0, 2.0],
                "acceleration": 5.0,
                "lower": -1,
                "upper": 1,
            }
        },
    )
    assert_allclose(robot.tau_lower, [-500.0, -650.0, -100.0], rtol=0, atol=0)
    assert_allclose(robot.tau_upper, [500.0, 650.0, 100.0], rtol=0, atol=0)
    assert_allclose(robot.v_lower, [-3.0, -2.8, -1.0], rtol=0, atol=0)
    assert_allclose(robot.v_upper, [3.0, 2.8, 2.0], rtol=0, atol=0)
    assert_allclose(robot.a_lower, [-math.inf, -math.inf, -5.0], rtol=0, atol=0)
    assert_allclose(robot.a_upper, [math.inf, math.inf, 5.0], rtol=0, atol=0)
    assert_allclose(robot.q_lower, [-2.967, -1.40, -1.0], rtol=0, atol=0)
    assert_allclose(robot.q_upper, [2.967, 1.90, 1.0], rtol=0, atol=0)
    assert robot.has_acceleration_limits
    assert not robot.is_time_reversible
    # The session robot is untouched.
    assert_allclose(arm3.tau_upper, [500.0, 650.0, 260.0], rtol=0, atol=0)


def test_symmetric_overrides_stay_reversible() -> None:
    """Scalar (symmetric) overrides keep the robot time-reversible."""
    robot = load_builtin_robot(
        "arm3", limits={"shoulder": {"effort": 400.0, "velocity": 1.5, "acceleration": 8.0}}
    )
    assert_allclose(robot.tau_upper[1], 400.0, rtol=0, atol=0)
    assert_allclose(robot.a_lower[1], -8.0, rtol=0, atol=0)
    assert robot.is_time_reversible


@pytest.mark.parametrize(
    "override",
    [
        {"velocity": [-1.0, 2.0]},
        {"effort": [-300.0, 200.0]},
        {"acceleration": [-4.0, 5.0]},
    ],
    ids=["velocity", "effort", "acceleration"],
)
def test_asymmetric_limits_not_reversible(override: dict[str, Any]) -> None:
    """Any asymmetric velocity, effort or acceleration limit makes the robot non-reversible."""
    robot = load_builtin_robot("arm3", limits={"waist": override})
    assert not robot.has_friction
    assert not robot.is_time_reversible


def test_urdf_dynamics_friction() -> None:
    """<dynamics friction="2" damping="0.5"> gives Coulomb 2 and viscous 0.5, not reversible."""
    robot = load_robot(_two_joint_xml(j1_extra='<dynamics friction="2" damping="0.5"/>'))
    assert_allclose(robot.coulomb, [2.0, 0.0], rtol=0, atol=0)
    assert_allclose(robot.viscous, [0.5, 0.0], rtol=0, atol=0)
    assert robot.has_friction
    assert not robot.is_time_reversible


@pytest.mark.parametrize(
    ("override", "coulomb", "viscous"),
    [({"friction": 1.5}, 1.5, 0.0), ({"damping": 0.25}, 0.0, 0.25)],
    ids=["coulomb", "viscous"],
)
def test_friction_override(override: dict[str, float], coulomb: float, viscous: float) -> None:
    """Friction and damping overrides set coulomb/viscous and make the robot non-reversible."""
    robot = load_builtin_robot("arm3", limits={"shoulder": override})
    assert_allclose(robot.coulomb, [0.0, coulomb, 0.0], rtol=0, atol=0)
    assert_allclose(robot.viscous, [0.0, viscous, 0.0], rtol=0, atol=0)
    assert not robot.is_time_reversible


def test_friction_above_effort_rejected() -> None:
    """Coulomb friction at or above the effort limit is rejected, naming the joint."""
    with pytest.raises(RobotModelError, match="elbow") as err:
        load_builtin_robot("arm3", limits={"elbow": {"friction": 260.0}})
    assert err.value.joint == "elbow"
    assert err.value.field == "limits.elbow.friction"


def test_override_supplies_missing_urdf_limit() -> None:
    """An effort override makes a joint usable whose URDF <limit> has no effort."""
    xml = _two_joint_xml(j1_limit='<limit lower="-1" upper="1" velocity="2"/>')
    robot = load_robot(xml, limits={"j1": {"effort": 15.0}})
    assert_allclose(robot.tau_upper, [15.0, 20.0], rtol=0, atol=0)


@pytest.mark.parametrize(
    ("limits", "field", "text"),
    [
        ({"nope": {"effort": 1.0}}, "limits.nope", "nope"),
        ({"elbow": {"torque": 1.0}}, "limits.elbow.torque", "torque"),
        ({"elbow": {"effort": 0.0}}, "limits.elbow.effort", "0.0"),
        ({"elbow": {"velocity": math.nan}}, "limits.elbow.velocity", "nan"),
        ({"elbow": {"velocity": [1.0, 2.0]}}, "limits.elbow.velocity", "lower < 0 < upper"),
        ({"elbow": {"acceleration": "fast"}}, "limits.elbow.acceleration", "fast"),
        ({"elbow": {"lower": 1.0, "upper": -1.0}}, "limits.elbow", "not an interval"),
        ({"elbow": {"damping": -0.1}}, "limits.elbow.damping", "-0.1"),
    ],
    ids=["unknown-joint", "unknown-key", "zero", "nan", "no-zero", "text", "interval", "neg"],
)
def test_bad_overrides(limits: dict[str, Any], field: str, text: str) -> None:
    """Malformed limit overrides raise RobotModelError naming the field and the value."""
    with pytest.raises(RobotModelError, match=text) as err:
        load_builtin_robot("arm3", limits=limits)
    assert err.value.field == field
    assert field.split(".")[1] in str(err.value)


# --------------------------------------------------------------------------------------------
# 5. Bad input


def test_not_xml() -> None:
    """Malformed XML raises UrdfParseError."""
    with pytest.raises(UrdfParseError, match="not well-formed XML") as err:
        load_robot('<robot name="t"><link name="a">')
    assert err.value.field == "urdf"


def test_multiline_text_not_xml_is_parse_error() -> None:
    """Multi-line text that is not XML (here YAML) is a parse error, not a missing file."""
    with pytest.raises(UrdfParseError, match="not well-formed XML"):
        load_robot("robot:\n  name: arm\n  joints: 3\n")


def test_long_single_line_text_is_model_error() -> None:
    """A long single-line non-XML string raises RobotModelError, not OSError."""
    with pytest.raises(RobotModelError, match="not found"):
        load_robot("x" * 1000)


def test_xml_not_robot() -> None:
    """XML whose root is not <robot> raises UrdfParseError naming the root tag."""
    with pytest.raises(UrdfParseError, match="<sdf>") as err:
        load_robot('<sdf version="1.6"><model name="m"/></sdf>')
    assert err.value.value == "sdf"


def test_billion_laughs_rejected_fast() -> None:
    """A DTD with nested entities (billion laughs) is rejected in < 1 s without expansion."""
    levels = ['<!ENTITY lol0 "lol">']
    for i in range(1, 10):
        levels.append(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">')
    xml = (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [\n' + "\n".join(levels) + "\n]>\n"
        '<robot name="&lol9;"><link name="a"/></robot>'
    )
    t0 = time.perf_counter()
    with pytest.raises(UrdfParseError, match="DTD") as err:
        load_robot(xml)
    assert time.perf_counter() - t0 < 1.0
    assert "lollollol" not in str(err.value)
    assert len(str(err.value)) < 500


@pytest.mark.parametrize(
    "doctype",
    ["<!DOCTYPE robot>", "<!doctype robot>", '<!DOCTYPE robot [<!ENTITY x "y">]>'],
    ids=["doctype", "lowercase", "internal-entity"],
)
def test_any_dtd_rejected(doctype: str) -> None:
    """Any DOCTYPE (even without entities, in any case) raises UrdfParseError."""
    with pytest.raises(UrdfParseError, match="DTD"):
        load_robot(doctype + _robot_xml(""))


def test_external_entity_rejected() -> None:
    """An external entity (SYSTEM file:///etc/passwd) is rejected and nothing is read."""
    xml = (
        '<?xml version="1.0"?>\n'
        '<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n'
        '<robot name="&xxe;"><link name="a"/></robot>'
    )
    with pytest.raises(UrdfParseError, match="ENTITY") as err:
        load_robot(xml)
    assert "root:" not in str(err.value)


def test_no_movable_joint() -> None:
    """A URDF with only fixed joints raises RobotModelError."""
    xml = (
        '<robot name="t"><link name="a"/><link name="b"/>'
        '<joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint></robot>'
    )
    with pytest.raises(RobotModelError, match="no movable joint") as err:
        load_robot(xml)
    assert err.value.field == "joints"


@pytest.mark.parametrize(
    ("limit", "field", "text", "value"),
    [
        ('<limit lower="-1" upper="1" velocity="2"/>', "effort", "missing", None),
        ('<limit lower="-1" upper="1" effort="10" velocity="0"/>', "velocity", "0.0", 0.0),
        ('<limit lower="-1" upper="1" effort="nan" velocity="2"/>', "effort", "nan", math.nan),
        ('<limit lower="-1" upper="1" effort="-10" velocity="2"/>', "effort", "-10", -10.0),
        ('<limit lower="-1" upper="1" effort="10" velocity="-2"/>', "velocity", "-2", -2.0),
        ('<limit lower="-1" upper="1" effort="inf" velocity="2"/>', "effort", "inf", math.inf),
    ],
    ids=["missing-effort", "zero-velocity", "nan-effort", "neg-effort", "neg-velocity", "inf"],
)
def test_bad_urdf_limits(limit: str, field: str, text: str, value: float | None) -> None:
    """A missing, zero, NaN, infinite or negative effort/velocity limit names joint and field."""
    with pytest.raises(RobotModelError) as err:
        load_robot(_two_joint_xml(j1_limit=limit))
    msg = str(err.value)
    assert "'j1'" in msg and field in msg and text in msg
    assert err.value.joint == "j1"
    assert err.value.field == f"limits.j1.{field}"
    if value is None:
        assert err.value.value is None
    elif math.isnan(value):
        assert math.isnan(err.value.value)
    else:
        assert err.value.value == value


def test_revolute_without_limit_element() -> None:
    """A revolute joint with no <limit> at all is rejected naming the joint."""
    with pytest.raises(RobotModelError, match="'j1'") as err:
        load_robot(_two_joint_xml(j1_limit=""))
    assert err.value.joint == "j1"


def test_unknown_active_joint_lists_available() -> None:
    """An unknown active joint raises RobotModelError listing the movable joints."""
    with pytest.raises(RobotModelError, match="'wrist'") as err:
        load_builtin_robot("arm3", active_joints=["waist", "wrist"])
    msg = str(err.value)
    for name in ("waist", "shoulder", "elbow"):
        assert name in msg
    assert err.value.joint == "wrist"
    assert err.value.field == "active_joints[1]"
    assert err.value.index == 1


def test_fixed_joint_cannot_be_active() -> None:
    """Naming a fixed joint as active raises RobotModelError naming it."""
    with pytest.raises(RobotModelError, match="wrist_fixed") as err:
        load_builtin_robot("arm3", active_joints=["waist", "wrist_fixed"])
    assert err.value.joint == "wrist_fixed"


def test_unknown_locked_joint() -> None:
    """An unknown locked joint raises RobotModelError naming it."""
    with pytest.raises(RobotModelError, match="'gripper'") as err:
        load_builtin_robot(
            "arm3", active_joints=["waist", "shoulder"], locked_joints={"gripper": 0}
        )
    assert err.value.joint == "gripper"
    assert err.value.field == "locked_joints.gripper"


def test_locked_joint_also_active() -> None:
    """Locking a joint that is also active raises RobotModelError naming it."""
    with pytest.raises(RobotModelError, match="'elbow'") as err:
        load_builtin_robot("arm3", locked_joints={"elbow": 0.1})
    assert err.value.joint == "elbow"


@pytest.mark.parametrize("value", [1.9, -2.7, math.nan], ids=["above", "below", "nan"])
def test_locked_value_outside_limits(value: float) -> None:
    """A locked value outside the joint's limits raises RobotModelError naming joint and value."""
    with pytest.raises(RobotModelError, match="elbow") as err:
        load_builtin_robot(
            "arm3", active_joints=["waist", "shoulder"], locked_joints={"elbow": value}
        )
    assert err.value.joint == "elbow"
    assert err.value.field == "locked_joints.elbow"
    assert repr(value) in str(err.value)


def test_locked_value_applied() -> None:
    """arm3 with the elbow locked at 0.5 has the gravity torques of the full arm at elbow 0.5."""
    robot = load_builtin_robot(
        "arm3", active_joints=["waist", "shoulder"], locked_joints={"elbow": 0.5}
    )
    full = load_builtin_robot("arm3")
    assert robot.joint_names == ("waist", "shoulder")
    assert dict(robot.locked_joints) == {"elbow": 0.5}
    for q in ([0.0, 0.3], [1.0, -0.8]):
        g_red = pin.rnea(
            robot.model, robot.model.createData(), np.array(q), np.zeros(2), np.zeros(2)
        )
        q_full = np.array([*q, 0.5])
        g_full = pin.rnea(full.model, full.model.createData(), q_full, np.zeros(3), np.zeros(3))
        assert_allclose(g_red, g_full[:2], rtol=0, atol=ATOL_DYN)


@pytest.mark.parametrize(
    ("inertial", "field", "text"),
    [
        (_inertial("-1"), "links.l1.mass", "-1.0"),
        (_inertial("nan"), "links.l1.mass", "nan"),
        (_inertial("1", ixy="0.5"), "links.l1.inertia", "positive semi-definite"),
        (_inertial("1", ixx="-0.1", iyy="-0.1", izz="-0.1"), "links.l1.inertia", "positive"),
        (_inertial("1", izz="0.5"), "links.l1.inertia", "triangle inequality"),
        (_inertial("1", ixx="nan"), "links.l1.inertia", "nan"),
        (_inertial("1", iyy="inf"), "links.l1.inertia", "inf"),
        (_inertial("0"), "links.l1.mass", "zero mass"),
    ],
    ids=["neg-mass", "nan-mass", "not-pd", "negative", "triangle", "nan-inertia", "inf", "zero-m"],
)
def test_non_physical_inertia(inertial: str, field: str, text: str) -> None:
    """Non-physical mass or inertia raises RobotModelError naming the link and the value."""
    with pytest.raises(RobotModelError, match=text) as err:
        load_robot(_two_joint_xml(l1_inertial=inertial))
    assert "'l1'" in str(err.value)
    assert err.value.field == field


def test_massless_link_without_inertia_is_fine() -> None:
    """A link with zero mass and zero inertia (a pure frame) is accepted."""
    robot = load_robot(_two_joint_xml(l1_inertial=_inertial("0", ixx="0", iyy="0", izz="0")))
    assert robot.dof == 2


@pytest.mark.parametrize("role", ["parent", "child"])
def test_joint_refers_to_missing_link(role: str) -> None:
    """A joint whose parent or child link does not exist raises RobotModelError naming both."""
    links = {"parent": ("ghost", "l2"), "child": ("l1", "ghost")}[role]
    xml = _robot_xml(
        f'<joint name="j2" type="revolute"><parent link="{links[0]}"/><child link="{links[1]}"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
        '<link name="l2"/>',
    )
    with pytest.raises(RobotModelError, match="'ghost'") as err:
        load_robot(xml)
    assert "'j2'" in str(err.value) and role in str(err.value)
    assert err.value.joint == "j2"
    assert err.value.field == f"joints.j2.{role}"
    assert err.value.value == "ghost"


def test_kinematic_loop_two_parents() -> None:
    """A link that is the child of two joints is a kinematic loop naming the link and joints."""
    xml = _two_joint_xml().replace(
        "</robot>",
        '<joint name="j3" type="revolute"><parent link="base"/><child link="l2"/>'
        '<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        "</robot>",
    )
    with pytest.raises(RobotModelError, match="kinematic loop") as err:
        load_robot(xml)
    msg = str(err.value)
    assert "'l2'" in msg and "'j2'" in msg and "'j3'" in msg
    assert err.value.joint == "j3"
    assert err.value.value == "l2"


def test_kinematic_cycle_without_root() -> None:
    """Links that are each other's child (no root link) are a kinematic loop."""
    xml = (
        '<robot name="t"><link name="a"/><link name="b"/>'
        '<joint name="ab" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        '<joint name="ba" type="revolute"><parent link="b"/><child link="a"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(RobotModelError, match="kinematic loop"):
        load_robot(xml)


def test_missing_meshes_ignored(tmp_path: Path) -> None:
    """Visual/collision meshes that point to missing files are ignored: the robot loads."""
    geom = (
        '<visual><geometry><mesh filename="package://nowhere/meshes/l1.stl"/></geometry></visual>'
        '<collision><geometry><mesh filename="file:///nonexistent/l1.dae" scale="1 1 1"/>'
        "</geometry></collision>"
    )
    xml = _two_joint_xml(l1_inertial=_inertial("1") + geom)
    plain = load_robot(_two_joint_xml())
    for src in (xml, tmp_path / "meshy.urdf"):
        if isinstance(src, Path):
            src.write_text(xml, "utf-8")
        robot = load_robot(src)
        assert robot.joint_names == ("j1", "j2")
        assert_allclose(robot.kernel.mass, plain.kernel.mass, rtol=0, atol=0)


@pytest.mark.parametrize("as_path", [False, True], ids=["str", "Path"])
def test_file_not_found(tmp_path: Path, as_path: bool) -> None:
    """A URDF path that does not exist raises RobotModelError naming the path."""
    missing = tmp_path / "missing" / "robot.urdf"
    with pytest.raises(RobotModelError, match=r"robot\.urdf") as err:
        load_robot(missing if as_path else str(missing))
    assert not isinstance(err.value, UrdfParseError)
    assert err.value.field == "urdf"
    assert str(missing) in str(err.value)


def test_bad_tool_frame() -> None:
    """An unknown tool frame raises RobotModelError naming it; a known link is accepted."""
    with pytest.raises(RobotModelError, match="'flange'") as err:
        load_builtin_robot("arm3", tool_frame="flange")
    assert err.value.field == "tool_frame"
    assert load_builtin_robot("arm3", tool_frame="forearm").tool_frame == "forearm"


def test_tool_frame_typo_lists_the_frames_closest_first() -> None:
    """A misspelt tool frame names the closest existing frame first, then lists every frame
    (links and joints), but not pinocchio's internal 'universe'."""
    with pytest.raises(RobotModelError) as err:
        load_builtin_robot("arm3", tool_frame="tool1")
    msg = str(err.value)
    assert "no frame named 'tool1'; did you mean 'tool0'? frames: " in msg
    listed = msg.split("frames: ", 1)[1].split(", ")
    assert set(listed) == {
        "base_link", "waist", "turret", "shoulder", "upper_arm", "elbow", "forearm",
        "wrist_fixed", "tool0",
    }  # fmt: skip
    assert "universe" not in msg
    assert err.value.field == "tool_frame" and err.value.value == "tool1"
    with pytest.raises(RobotModelError, match="frames: base_link") as far:
        load_builtin_robot("arm3", tool_frame="zzzz")
    assert "did you mean" not in str(far.value)  # no close match: the list alone


@pytest.mark.parametrize(
    ("options", "field", "suggestion", "listing"),
    [
        (
            {"active_joints": ["waist", "sholder"]},
            "active_joints[1]",
            "shoulder",
            "movable joints: waist, shoulder, elbow",
        ),
        (
            {"active_joints": ["waist", "shoulder"], "locked_joints": {"elbw": 0.0}},
            "locked_joints.elbw",
            "elbow",
            "movable joints: waist, shoulder, elbow",
        ),
        (
            {"limits": {"elbo": {"effort": 100.0}}},
            "limits.elbo",
            "elbow",
            "joints: waist, shoulder, elbow, wrist_fixed",
        ),
    ],
    ids=["active", "locked", "limits"],
)
def test_unknown_joint_names_list_the_joints_closest_first(
    options: dict[str, Any], field: str, suggestion: str, listing: str
) -> None:
    """An unknown joint in active_joints, locked_joints or limits names the closest joint
    (difflib) and then lists the joints that exist."""
    with pytest.raises(RobotModelError) as err:
        load_builtin_robot("arm3", **options)
    msg = str(err.value)
    assert f"did you mean {suggestion!r}? {listing}" in msg
    assert err.value.field == field


def test_non_movable_locked_joint_lists_the_movable_ones() -> None:
    """Locking a fixed joint says it is not movable and lists the joints that are."""
    with pytest.raises(RobotModelError) as err:
        load_builtin_robot(
            "arm3", active_joints=["waist", "shoulder"], locked_joints={"wrist_fixed": 0.0}
        )
    assert "non-movable joint 'wrist_fixed'; movable joints: waist, shoulder, elbow" in str(
        err.value
    )


def test_long_frame_lists_are_bounded() -> None:
    """A URDF with hundreds of frames lists the closest one and the first 60 names, then counts
    the rest: an error message stays readable (and small in a 422)."""
    chain = "".join(
        f'<link name="f{k}"/><joint name="fj{k}" type="fixed"><parent link="'
        + ("l1" if k == 0 else f"f{k - 1}")
        + f'"/><child link="f{k}"/></joint>'
        for k in range(150)
    )
    with pytest.raises(RobotModelError) as err:
        load_robot(_robot_xml(chain), tool_frame="f149x")
    msg = str(err.value)
    assert "did you mean 'f149'?" in msg
    n_frames = 3 + 2 * 150  # base, j1, l1 and a link and a joint per chain element
    assert msg.endswith(f", ... ({n_frames - 60} more)")
    assert len(msg.split("frames: ", 1)[1].split(", ")) == 61


def test_bad_joint_axis_and_origin() -> None:
    """A zero joint axis or a malformed origin raises RobotModelError naming the joint."""
    xml = _two_joint_xml().replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>')
    with pytest.raises(RobotModelError, match="'j2': zero axis") as err:
        load_robot(xml)
    assert err.value.joint == "j2"
    xml = _two_joint_xml().replace('<origin xyz="0 0 0.3"/>', '<origin xyz="0 0.3"/>')
    with pytest.raises(RobotModelError, match="'j2' origin"):
        load_robot(xml)


def test_check_configuration(arm3: Robot) -> None:
    """check_configuration accepts in-range values and names the joint of a bad one."""
    q = arm3.check_configuration([0.1, 0.2, 0.3])
    assert_allclose(q, [0.1, 0.2, 0.3], rtol=0, atol=0)
    with pytest.raises(RobotModelError, match="shoulder") as err:
        arm3.check_configuration([0.0, 2.5, 0.0], field="start")
    assert err.value.field == "start[1]" and err.value.index == 1 and err.value.joint == "shoulder"
    with pytest.raises(RobotModelError, match="not finite"):
        arm3.check_configuration([0.0, 0.0, math.nan])
    with pytest.raises(RobotModelError, match="expected 3"):
        arm3.check_configuration([0.0, 0.0])


@pytest.mark.parametrize("name", list(KERNEL_ROBOTS))
def test_reach_bounds_the_tool_distance(name: str, rng: np.random.Generator) -> None:
    """reach_m is an upper bound of the tool point's distance from the base origin over the
    joint ranges (revolute, continuous and prismatic joints, locked ones folded in), and not a
    loose one: sampled configurations come within 25 % of it."""
    robot = KERNEL_ROBOTS[name]()
    data = robot.model.createData()
    fid = robot.model.getFrameId(robot.tool_frame)
    far = 0.0
    for q in _random_q(robot, rng, 3000):
        pin.framesForwardKinematics(robot.model, data, robot.to_pinocchio_q(q))
        far = max(far, float(np.linalg.norm(data.oMf[fid].translation)))
    assert far <= robot.reach_m + 1e-12
    assert far >= 0.75 * robot.reach_m, (far, robot.reach_m)


def test_reach_of_arm3_frames() -> None:
    """arm3's reach sums its link offsets to the tool frame: 0 at the base link, shorter for a
    frame on the forearm, and cached on the robot."""
    arm3 = load_builtin_robot("arm3")
    expected = math.hypot(0.15, 0.45) + 0.60 + 0.65
    assert arm3.reach_m == pytest.approx(expected, abs=1e-12)
    assert arm3.reach_m is arm3.reach_m
    assert load_builtin_robot("arm3", tool_frame="base_link").reach_m == 0.0
    assert load_builtin_robot("arm3", tool_frame="forearm").reach_m == pytest.approx(
        expected - 0.65, abs=1e-12
    )


@pytest.mark.parametrize(
    ("relpath", "tool", "dof", "locked"),
    [
        # Fingers fixed to the last link: the end-effector frame, not a finger tip.
        ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", 6, {}),
        # A gripper joint at the end of a single chain: locked, the tool on the wrist's gripper
        # body (a fixed joint and a link share its name).
        ("z1_description/urdf/z1.urdf", "gripperStator", 6, {"jointGripper": 0.0}),
        ("panda_description/urdf/panda.urdf", "panda_hand_tcp", 7,
         {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
        (UR5, "tool0", 6, {}),
    ],
)  # fmt: skip
def test_default_tool_frame_and_gripper_joints_of_vendor_arms(
    relpath: str, tool: str, dof: int, locked: dict[str, float]
) -> None:
    """The default tool frame is the TCP / tool / end-effector frame where the trunk of the joint
    tree ends or reaches a gripper joint; gripper joints are locked and reported."""
    from planner.kinematics.robot import frame_id
    from planner.kinematics.tool import tool_pose

    robot = load_robot(vendor_urdf(relpath))
    assert robot.tool_frame == tool and robot.dof == dof
    assert dict(robot.locked_joints) == locked
    fid = frame_id(robot.model, robot.tool_frame)
    assert robot.model.frames[fid].type == pin.FrameType.BODY
    bounded = np.isfinite(robot.q_lower) & np.isfinite(robot.q_upper)
    mid = 0.5 * (np.where(bounded, robot.q_lower, 0.0) + np.where(bounded, robot.q_upper, 0.0))
    q = np.where(bounded, mid, 0.3)  # continuous joints: 0.3
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.to_pinocchio_q(q))
    pose = tool_pose(robot, q[None, :])
    assert_allclose(pose.position_m[0], data.oMf[fid].translation, atol=1e-12)
