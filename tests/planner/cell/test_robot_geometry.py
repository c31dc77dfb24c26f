"""Tests of planner.cell.robot_geometry: the URDF <collision> elements on the reduced model,
the tool, the self pairs and the levers.

The two-link capsule arm (tests/data/cell/capsule_arm) has analytic geometry: distances are
compared within 1e-6 m. The vendor arms come from example-robot-data with their meshes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planner import load_builtin_robot, load_robot
from planner.cell.clearance import REFINE_BAND_M, CollisionWorld
from planner.cell.robot_geometry import TOOL_BODY, parse_srdf_disabled, robot_geometry
from planner.cell.shapes import cell_from_dict, tool_geometry_from_dict
from planner.exceptions import RobotModelError
from tests.helpers import vendor_urdf

DATA = Path(__file__).resolve().parents[2] / "data" / "cell"
ARM = DATA / "capsule_arm" / "capsule_arm.urdf"
UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"


def _erd_share() -> Path:
    """The folder holding example-robot-data's package folder (its package:// root)."""
    return vendor_urdf(UR5).parents[3]


def _floor(offset: float = 0.3) -> CollisionWorld:
    robot = load_robot(ARM, tool_frame="tip")
    geom = robot_geometry(robot, package_dirs=[DATA])
    floor = cell_from_dict(
        [{"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": offset}]
    )
    return CollisionWorld(geom, floor)


def test_capsule_arm_bodies_pairs_and_unchecked_links() -> None:
    """Each link's collision element becomes a geometry of its body; the camera link (an
    inertial, no collision) is unchecked, the pure frame 'tip' is not listed; adjacent and
    rigidly attached pairs are excluded with their reason."""
    robot = load_robot(ARM, tool_frame="tip")
    geom = robot_geometry(robot, package_dirs=[DATA])
    assert geom.bodies == ("base_link", "link1", "link2", "hand")
    assert geom.names == ("base_link/0", "link1/0", "link2/0", "hand/0")
    assert geom.unchecked_links == ("camera",)
    assert geom.excluded_pairs == {
        ("base_link", "link1"): "adjacent",
        ("hand", "link1"): "adjacent",
        ("hand", "link2"): "rigid",
        ("link1", "link2"): "adjacent",
    }
    assert [(geom.bodies[i], geom.bodies[j]) for i, j in geom.self_pairs] == [
        ("base_link", "link2"),
        ("base_link", "hand"),
    ]


def test_srdf_disables_pairs() -> None:
    """An SRDF's disable_collisions removes that body pair (reason 'srdf')."""
    srdf = (DATA / "capsule_arm" / "capsule_arm.srdf").read_text()
    assert parse_srdf_disabled(srdf) == {("base_link", "hand")}
    geom = robot_geometry(load_robot(ARM, tool_frame="tip"), package_dirs=[DATA], srdf=srdf)
    assert geom.excluded_pairs[("base_link", "hand")] == "srdf"
    assert [(geom.bodies[i], geom.bodies[j]) for i, j in geom.self_pairs] == [
        ("base_link", "link2")
    ]
    for bad, match in (
        ("<robot", "not well-formed"),
        ("<x/>", "not <robot>"),
        ("<!DOCTYPE x><robot/>", "DTD"),
    ):
        with pytest.raises(RobotModelError, match=match):
            parse_srdf_disabled(bad)


def test_package_paths_resolve_both_ways_and_never_escape(tmp_path: Path) -> None:
    """package://capsule_arm/... resolves from the folder holding the package and from the
    package folder itself; a missing mesh and a path escaping the package are errors naming
    the link and the file; a relative path resolves against urdf_dir."""
    robot = load_robot(ARM, tool_frame="tip")
    for dirs in ([DATA], [DATA / "capsule_arm"]):
        assert robot_geometry(robot, package_dirs=dirs).bodies[-1] == "hand"
    with pytest.raises(RobotModelError, match=r"link 'hand' .*hand.obj' not found"):
        robot_geometry(robot, package_dirs=[tmp_path])
    text = ARM.read_text()
    escaping = load_robot(
        text.replace("capsule_arm/meshes/hand.obj", "capsule_arm/../../../etc/passwd.obj"),
        tool_frame="tip",
    )
    with pytest.raises(RobotModelError, match="escapes its package folder"):
        robot_geometry(escaping, package_dirs=[DATA])
    relative = load_robot(
        text.replace("package://capsule_arm/meshes/hand.obj", "meshes/hand.obj"), tool_frame="tip"
    )
    assert robot_geometry(relative, urdf_dir=DATA / "capsule_arm").bodies[-1] == "hand"
    dae = load_robot(text.replace("hand.obj", "hand.dae"), tool_frame="tip")
    (tmp_path / "capsule_arm" / "meshes").mkdir(parents=True)
    (tmp_path / "capsule_arm" / "meshes" / "hand.dae").write_text("<COLLADA/>")
    with pytest.raises(RobotModelError, match="collision meshes must be STL or OBJ"):
        robot_geometry(dae, package_dirs=[tmp_path])


def test_bad_collision_elements() -> None:
    """A non-positive radius and an unsupported shape are errors naming the link."""
    text = ARM.read_text()
    bad = load_robot(text.replace('radius="0.05"', 'radius="-1"'), tool_frame="tip")
    with pytest.raises(RobotModelError, match=r"link 'link1' <collision> 0: <capsule radius>"):
        robot_geometry(bad, package_dirs=[DATA])
    odd = load_robot(
        text.replace('<box size="0.2 0.2 0.9"/>', '<cone radius="1" length="1"/>'), tool_frame="tip"
    )
    with pytest.raises(RobotModelError, match="unsupported collision shape <cone>"):
        robot_geometry(odd, package_dirs=[DATA])


@pytest.mark.parametrize("theta", [0.0, 0.2, 0.7, 1.2])
def test_link_capsule_vs_halfspace_analytic(theta: float) -> None:
    """link1's capsule (r 0.05 from x = 0 to 0.5, joint at z = 1 turning about y) above the
    floor z ≤ 0.3: distance 1 - 0.5 sin θ - 0.05 - 0.3 within 1e-6 m."""
    world = _floor()
    clear = world.clearance(np.array([[theta, 0.0]]))
    k = world.pairs.index(("link1", "floor"))
    expected = 1.0 - 0.5 * max(math.sin(theta), 0.0) - 0.05 - 0.3
    assert clear.distances[0, k] == pytest.approx(expected, abs=1e-6)


def test_locked_joint_links_ride_on_their_joint() -> None:
    """With joint2 locked at 0.6 rad, link2 and the hand ride on joint1 of the reduced model
    (the link1-link2 pair becomes 'rigid'), posed where the lock puts them: link2's capsule
    end is at x = 0.5 + 0.4 cos 0.6, z = 1 - 0.4 sin 0.6 (1e-6 m)."""
    robot = load_robot(
        ARM, tool_frame="tip", active_joints=["joint1"], locked_joints={"joint2": 0.6}
    )
    geom = robot_geometry(robot, package_dirs=[DATA])
    assert geom.excluded_pairs[("link1", "link2")] == "rigid"
    floor = cell_from_dict(
        [{"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0.0}]
    )
    world = CollisionWorld(geom, floor)
    k = world.pairs.index(("link2", "floor"))
    d = world.clearance(np.array([[0.0]])).distances[0, k]
    assert d == pytest.approx(1.0 - 0.4 * math.sin(0.6) - 0.04, abs=1e-6)


def test_tool_geometry_with_offset() -> None:
    """A tool sphere (r 0.02) at the TCP, the TCP 0.1 m beyond 'tip' along x: at q = 0 it is
    at x = 1.1, z = 1, so 0.68 m above the floor z ≤ 0.3 (1e-6 m); it is body 'tool', rigid
    with link2 and the hand, adjacent to link1."""
    robot = load_robot(ARM, tool_frame="tip")
    tool = tool_geometry_from_dict([{"name": "drill", "type": "sphere", "radius": 0.02}])
    geom = robot_geometry(
        robot, package_dirs=[DATA], tool_geometry=tool, tool_offset=([0.1, 0, 0], [0, 0, 0])
    )
    assert geom.bodies[-1] == TOOL_BODY and geom.names[-1] == "tool/drill"
    assert geom.excluded_pairs[("link2", "tool")] == "rigid"
    assert geom.excluded_pairs[("link1", "tool")] == "adjacent"
    floor = cell_from_dict(
        [{"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0.3}]
    )
    world = CollisionWorld(geom, floor)
    k = world.pairs.index(("tool", "floor"))
    assert world.clearance(np.zeros((1, 2))).distances[0, k] == pytest.approx(0.68, abs=1e-6)
    # at θ1 = π/2 the arm points down: the TCP at z = 1 - 1.1 = -0.1
    assert world.clearance(np.array([[math.pi / 2, 0]])).distances[0, k] == pytest.approx(
        -0.1 - 0.3 - 0.02, abs=1e-6
    )


def test_levers_bound_the_motion() -> None:
    """The lever of link2's capsule about joint1 is 0.5 + 0.44 (joint offset plus its reach),
    about joint2 0.44; the base has none. No vertex of the arm moves farther than the bound
    under random joint steps (checked on 200 steps, exact FK)."""
    import pinocchio as pin

    robot = load_robot(ARM, tool_frame="tip")
    geom = robot_geometry(robot, package_dirs=[DATA])
    np.testing.assert_allclose(geom.lever[0], [0, 0])
    np.testing.assert_allclose(geom.lever[2], [0.94, 0.44], atol=1e-9)
    rng = np.random.default_rng(3)
    model, data = robot.model, robot.model.createData()
    # capsule ends (the farthest points along its axis, plus the radius) for link2
    local = np.array([[0.4 + 0.04, 0, 0], [-0.04, 0, 0]])
    for _ in range(200):
        qa, dq = rng.uniform(-3, 3, 2), rng.uniform(-0.5, 0.5, 2)
        pts = []
        for q in (qa, qa + dq):
            pin.forwardKinematics(model, data, q)
            m = data.oMi[2]
            pts.append(local @ m.rotation.T + m.translation)
        assert np.linalg.norm(pts[1] - pts[0], axis=1).max() <= geom.lever[2] @ np.abs(dq) + 1e-12


def test_ur5_self_pairs() -> None:
    """The vendor UR5 with its collision meshes: every link checked but the frames 'base'
    and 'tool0'; no kept self pair is in contact at the reference configuration; adjacent
    links excluded; a configuration folded into itself (elbow at 2.9 rad, arm up) collides,
    between non-adjacent links."""
    robot = load_robot(vendor_urdf(UR5))
    geom = robot_geometry(robot, package_dirs=[_erd_share()])
    assert set(geom.unchecked_links) == {"base", "tool0"}
    assert geom.excluded_pairs[("forearm_link", "upper_arm_link")] == "adjacent"
    world = CollisionWorld(geom)
    at_ref = world.clearance(geom.reference_q[None, :])
    assert at_ref.distance[0] > 0.0
    folded = world.clearance(
        np.array([[0, -math.pi / 2, 2.9, 0, 0, 0], [0, -math.pi / 2, -2.9, 0, 0, 0]])
    )
    assert (folded.distance <= 0.0).all()  # in contact (hull pairs refined on the meshes: 0)
    for k in range(2):
        pair = folded.closest(k)
        assert pair is not None and pair not in geom.excluded_pairs
    for mode in ("mesh", "hull"):
        exact = CollisionWorld(robot_geometry(robot, package_dirs=[_erd_share()], link_meshes=mode))
        assert (exact.clearance(np.array([[0, -math.pi / 2, 2.9, 0, 0, 0]])).distance <= 0.0).all()


def test_hull_is_conservative_against_the_meshes() -> None:
    """Link convex hulls never report a larger distance than the exact meshes (1e-6 m), on
    random UR5 configurations against a box."""
    robot = load_robot(vendor_urdf(UR5))
    box = cell_from_dict(
        [{"name": "box", "type": "box", "size": [0.3, 0.3, 0.3], "xyz": [0.4, 0.2, 0.3]}]
    )
    hull = CollisionWorld(robot_geometry(robot, package_dirs=[_erd_share()]), box)
    mesh = CollisionWorld(
        robot_geometry(robot, package_dirs=[_erd_share()], link_meshes="mesh"), box
    )
    q = np.random.default_rng(0).uniform(-3, 3, (80, 6))
    dh, dm = hull.distances(q), mesh.distances(q)
    # exact where the mesh pair is within the refinement band (beyond it a lower bound), and
    # where it is not in contact (there its distance is 0, the hull's negative)
    clear = (dm > 0) & (dm < REFINE_BAND_M)
    assert clear.sum() > 20
    assert (dh[clear] <= dm[clear] + 1e-6).all()  # coal's GJK tolerance


def test_panda_and_its_srdf() -> None:
    """The Panda: fingers locked, every arm link checked, its SRDF's pairs disabled, no
    kept pair in contact at the reference configuration."""
    robot = load_robot(vendor_urdf(PANDA))
    srdf = (vendor_urdf(PANDA).parents[1] / "srdf" / "panda.srdf").read_text()
    geom = robot_geometry(robot, package_dirs=[_erd_share()], srdf=srdf)
    assert {f"panda_link{i}" for i in range(8)} <= set(geom.bodies)
    assert "srdf" in geom.excluded_pairs.values()
    world = CollisionWorld(geom)
    assert world.clearance(geom.reference_q[None, :]).distance[0] > 0.0


@pytest.mark.parametrize("name", ["ur5", "arm3"])
def test_builtin_robots_have_collision_geometry(name: str) -> None:
    """The built-in URDFs carry <collision> primitives on every moving link (only the frames
    with dummy inertias, and arm3's tool point, are unchecked)."""
    geom = robot_geometry(load_builtin_robot(name))
    assert geom.has_robot_geometry and "base_link" in geom.bodies
    assert "base_link" not in geom.unchecked_links


def test_hull_self_pairs_are_refined_on_the_meshes() -> None:
    """The UR10 without an SRDF: its forearm and wrist 2 hulls overlap where the links do not
    (the forearm wraps around the elbow). A self pair of hulled links whose hulls break the
    margin is measured on the link meshes: there it is the mesh model's distance (1e-6 m),
    elsewhere the hulls' (a lower bound), and the configurations within the 5 mm margin are as
    few as the meshes' (2 % of random ones, not the hulls' 29 %)."""
    robot = load_robot(vendor_urdf("ur_description/urdf/ur10_robot.urdf"))
    margin = 0.005
    refined = CollisionWorld(robot_geometry(robot, package_dirs=[_erd_share()]), margin=margin)
    mesh = CollisionWorld(
        robot_geometry(robot, package_dirs=[_erd_share()], link_meshes="mesh"), margin=margin
    )
    col = refined.pairs.index(("forearm_link", "wrist_2_link"))
    assert mesh.pairs[col] == ("forearm_link", "wrist_2_link")
    q = np.random.default_rng(1).uniform(-math.pi, math.pi, (300, 6))
    d_ref, d_mesh = refined.distances(q)[:, col], mesh.distances(q)[:, col]
    refined._hull_self.clear()  # the same world without the refinement: the hulls alone
    d_hull = refined.distances(q)[:, col]
    broken = d_hull < margin
    assert broken.mean() > 0.15  # the hulls alone: a quarter of the arm's range
    assert np.allclose(d_ref[broken], d_mesh[broken], atol=1e-6)
    assert (d_ref[~broken] == d_hull[~broken]).all()
    assert (d_ref < margin).mean() <= (d_mesh < margin).mean() + 1e-12
    assert (d_ref < margin).mean() < 0.06
