"""Robot model: built-in iiwa14_wsg50, Jacobians, gripper opening, collision geometry, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from kpamctl.errors import GeometryError, InputError
from kpamctl.robot.builtin import BUILTIN_ROBOTS
from kpamctl.robot.collision import convex_hull
from kpamctl.robot.model import GripperJoint, GripperSpec, RobotModel

# Published values (KUKA LBR iiwa 14 R820 specification, "Axis data"; WSG 50-110 stroke).
LIMITS_DEG = [170, 120, 170, 120, 170, 120, 175]
SPEEDS_DEG_S = [85, 85, 100, 75, 130, 135, 135]
HOME = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0])


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.builtin("iiwa14_wsg50")


def random_qs(robot: RobotModel, n: int, seed: int = 0) -> np.ndarray:
    """Configurations inside 90 % of the joint range (away from the limits)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(0.9 * robot.lower, 0.9 * robot.upper, size=(n, robot.nq))


# ------------------------------------------------------------------------- model and limits


def test_builtin_loads_with_catalogue_dof(robot: RobotModel) -> None:
    entry = BUILTIN_ROBOTS["iiwa14_wsg50"]
    assert robot.nq == 7 == entry.dof
    assert robot.joint_names == tuple(f"iiwa_joint_{i}" for i in range(1, 8))
    assert robot.ee_frame == entry.ee_frame == "ee"
    assert robot.max_opening == pytest.approx(0.110)


def test_limits_match_published_numbers(robot: RobotModel) -> None:
    np.testing.assert_allclose(robot.upper, np.radians(LIMITS_DEG), atol=1e-9)
    np.testing.assert_allclose(robot.lower, -np.radians(LIMITS_DEG), atol=1e-9)
    np.testing.assert_allclose(robot.velocity_limits, np.radians(SPEEDS_DEG_S), atol=1e-9)
    assert not robot.upper.flags.writeable


def test_axis_spacing_matches_published_offsets(robot: RobotModel) -> None:
    q0 = np.zeros(7)
    z = {f: robot.frame_pose(q0, f)[2, 3] for f in ("iiwa_joint_2", "iiwa_joint_4", "iiwa_joint_6", "iiwa_flange")}
    assert z["iiwa_joint_2"] == pytest.approx(0.360)
    assert z["iiwa_joint_4"] - z["iiwa_joint_2"] == pytest.approx(0.420)
    assert z["iiwa_joint_6"] - z["iiwa_joint_4"] == pytest.approx(0.400)
    assert z["iiwa_flange"] - z["iiwa_joint_6"] == pytest.approx(0.126)


# ------------------------------------------------------------------------- gripper and ee frame


@pytest.mark.parametrize("opening", [0.0, 0.04, 0.110])
def test_ee_frame_sits_between_fingertips(robot: RobotModel, opening: float) -> None:
    for q in random_qs(robot, 3, seed=1):
        T_ee = robot.frame_pose(q, "ee", opening)
        left = robot.frame_pose(q, "wsg_fingertip_left", opening)[:3, 3]
        right = robot.frame_pose(q, "wsg_fingertip_right", opening)[:3, 3]
        np.testing.assert_allclose(T_ee[:3, 3], 0.5 * (left + right), atol=1e-12)
        assert np.linalg.norm(left - right) == pytest.approx(opening, abs=1e-12)
        # z points out of the gripper (flange -> ee); x is the closing axis.
        flange = robot.frame_pose(q, "iiwa_flange")[:3, 3]
        approach = T_ee[:3, 3] - flange
        np.testing.assert_allclose(T_ee[:3, 2], approach / np.linalg.norm(approach), atol=1e-12)
        if opening > 0:
            np.testing.assert_allclose(T_ee[:3, 0], (left - right) / opening, atol=1e-12)
    np.testing.assert_allclose(robot.ee_pose(np.zeros(7)), robot.frame_pose(np.zeros(7), "ee"))


def test_opening_moves_only_the_fingers_within_stroke(robot: RobotModel) -> None:
    q = random_qs(robot, 1, seed=2)[0]
    closed = robot.collision_poses(q, 0.0)
    opened = robot.collision_poses(q, 0.110)
    T_ee = robot.ee_pose(q)
    for k, piece in enumerate(robot.collision_pieces):
        shift = opened[k][:3, 3] - closed[k][:3, 3]
        if piece.link == "wsg_finger_left":
            np.testing.assert_allclose(shift, 0.055 * T_ee[:3, 0], atol=1e-12)
        elif piece.link == "wsg_finger_right":
            np.testing.assert_allclose(shift, -0.055 * T_ee[:3, 0], atol=1e-12)
        else:
            np.testing.assert_allclose(opened[k], closed[k], atol=1e-15)
    ws = robot.kinematics()
    for opening in (0.0, 0.03, 0.110):
        ws.update(q, opening)
        assert ws.opening == opening
        gap = np.linalg.norm(ws.frame_position("wsg_fingertip_left") - ws.frame_position("wsg_fingertip_right"))
        assert 0.0 <= gap <= 0.110 + 1e-12
    for bad in (-0.001, 0.111):
        with pytest.raises(InputError, match="opening"):
            robot.collision_poses(q, bad)
    assert robot.kinematics().opening == robot.default_opening == pytest.approx(0.110)


# ------------------------------------------------------------------------- Jacobians (finite differences)


def _fd_point_jacobian(robot: RobotModel, q, frame, p_local, opening, h=1e-6) -> np.ndarray:
    J = np.empty((3, robot.nq))
    for k in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[k] = h
        plus = robot.frame_pose(q + dq, frame, opening) @ p_local
        minus = robot.frame_pose(q - dq, frame, opening) @ p_local
        J[:, k] = (plus[:3] - minus[:3]) / (2 * h)
    return J


@pytest.mark.parametrize("frame", ["ee", "iiwa_link_4", "wsg_finger_left"])
def test_point_jacobian_matches_finite_differences(robot: RobotModel, frame: str) -> None:
    rng = np.random.default_rng(3)
    ws = robot.kinematics()
    for q in random_qs(robot, 4, seed=4):
        opening = float(rng.uniform(0.0, 0.110))
        p_local = np.append(rng.normal(scale=0.1, size=3), 1.0)  # a point rigidly attached to frame
        p_world = (robot.frame_pose(q, frame, opening) @ p_local)[:3]
        J = robot.point_jacobian(q, frame, p_world, opening)
        assert J.shape == (3, 7)
        np.testing.assert_allclose(J, _fd_point_jacobian(robot, q, frame, p_local, opening), atol=1e-7)
        ws.update(q, opening)
        np.testing.assert_allclose(ws.point_jacobian(frame, p_world), J, atol=1e-14)
        n = rng.normal(size=3)
        np.testing.assert_allclose(ws.point_jacobian_along(frame, p_world, n), n @ J, atol=1e-14)


def test_batched_jacobian_rows_match_finite_differences(robot: RobotModel) -> None:
    """jacobian_rows_along: many points on several frames at once, each row against central
    differences of nᵀ·p(q) and against the one-point point_jacobian_along."""
    rng = np.random.default_rng(6)
    ws = robot.kinematics()
    names = ["ee", "iiwa_link_2", "iiwa_link_4", "wsg_finger_left", "iiwa_link_4"]
    for q in random_qs(robot, 3, seed=7):
        opening = float(rng.uniform(0.0, 0.110))
        frames = np.array([robot.frame_id(f) for f in names])
        p_local = np.c_[rng.normal(scale=0.1, size=(len(names), 3)), np.ones(len(names))]
        p_world = np.array([(robot.frame_pose(q, f, opening) @ p)[:3] for f, p in zip(names, p_local)])
        n = rng.normal(size=(len(names), 3))
        ws.update(q, opening)
        rows = ws.jacobian_rows_along(frames, p_world, n)
        assert rows.shape == (len(names), robot.nq)
        for k, f in enumerate(names):
            fd = n[k] @ _fd_point_jacobian(robot, q, f, p_local[k], opening)
            np.testing.assert_allclose(rows[k], fd, atol=1e-7)
            np.testing.assert_allclose(rows[k], ws.point_jacobian_along(f, p_world[k], n[k]), atol=1e-14)
    assert ws.jacobian_rows_along(np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, robot.nq)


@pytest.mark.parametrize("frame", ["ee", "iiwa_link_6"])
def test_frame_jacobian_matches_finite_differences(robot: RobotModel, frame: str) -> None:
    h = 1e-6
    for q in random_qs(robot, 4, seed=5):
        J = robot.frame_jacobian(q, frame)
        assert J.shape == (6, 7)
        J_fd = np.empty((6, 7))
        for k in range(7):
            dq = np.zeros(7)
            dq[k] = h
            Tp, Tm = robot.frame_pose(q + dq, frame), robot.frame_pose(q - dq, frame)
            J_fd[:3, k] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            J_fd[3:, k] = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)  # world-frame ω
        np.testing.assert_allclose(J, J_fd, atol=1e-7)


def test_kinematics_workspace_checks_its_input(robot: RobotModel) -> None:
    ws = robot.kinematics()
    with pytest.raises(RuntimeError):
        ws.frame_pose("ee")
    with pytest.raises(InputError, match="shape"):
        ws.update(np.zeros(9))
    ws.update(HOME, jacobians=False)
    with pytest.raises(RuntimeError, match="jacobians"):
        ws.frame_jacobian("ee")
    with pytest.raises(InputError, match="unknown frame"):
        ws.frame_pose("no_such_frame")
    np.testing.assert_allclose(ws.frame_poses()[robot.ee_frame_id], robot.ee_pose(HOME))


# ------------------------------------------------------------------------- collision geometry


def test_collision_geometry_is_convex_primitives_of_plausible_size(robot: RobotModel) -> None:
    kinds = {p.name: p.kind for p in robot.collision_pieces}
    assert set(kinds.values()) <= {"box", "cylinder", "capsule"}
    for i in range(1, 7):  # cylinder + two end spheres fused back into one capsule per link
        assert [p.kind for p in robot.collision_pieces if p.link == f"iiwa_link_{i}"] == ["capsule"]
    for p in robot.collision_pieces:
        if p.kind in ("capsule", "cylinder") and p.link.startswith("iiwa_link_") and p.link != "iiwa_link_0":
            assert 0.04 <= p.shape.radius <= 0.07
    housing = next(p for p in robot.collision_pieces if p.name == "wsg_body/housing")
    np.testing.assert_allclose(2 * housing.shape.halfSide, [0.146, 0.05, 0.07])
    assert {p.link for p in robot.collision_pieces} >= {"wsg_finger_left", "wsg_finger_right"}
    # The workspace's Coal transforms agree with the 4x4 poses.
    ws = robot.kinematics()
    ws.update(HOME, 0.05)
    poses = robot.collision_poses(HOME, 0.05)
    for tf, T in zip(ws.piece_transforms(), poses):
        np.testing.assert_allclose(tf.getRotation(), T[:3, :3], atol=1e-15)
        np.testing.assert_allclose(tf.getTranslation(), T[:3, 3], atol=1e-15)


def test_self_collision_filter_excludes_adjacent_links_and_gripper_internals(robot: RobotModel) -> None:
    links = {frozenset((robot.collision_pieces[a].link, robot.collision_pieces[b].link))
             for a, b in robot.self_collision_pairs()}
    chain = [f"iiwa_link_{i}" for i in range(8)]
    for a, b in zip(chain, chain[1:]):
        assert frozenset((a, b)) not in links
    gripper = ["iiwa_link_7", "wsg_body", "wsg_finger_left", "wsg_finger_right"]
    for a in gripper:
        for b in gripper:
            assert frozenset((a, b)) not in links
        assert frozenset(("iiwa_link_6", a)) not in links  # adjacent to the last arm link
    for pair in [("iiwa_link_0", "iiwa_link_2"), ("iiwa_link_3", "iiwa_link_5"),
                 ("iiwa_link_2", "wsg_finger_left"), ("iiwa_link_5", "wsg_body")]:
        assert frozenset(pair) in links
    assert all(a < b for a, b in robot.self_collision_pairs())


@pytest.mark.parametrize("opening", [0.0, 0.110])
def test_home_and_zero_configurations_have_no_self_collision(robot: RobotModel, opening: float) -> None:
    for q in (HOME, np.zeros(7)):
        d = robot.self_distances(q, opening)
        assert len(d) == len(robot.self_collision_pairs()) > 0
        assert d.min() > 0.02
    # Folding the wrist back onto the upper arm does collide: the check is not vacuous.
    assert robot.self_distances(np.array([0, 0, 0, -2.09, 0, 2.09, 0]), 0.110).min() < 0


# ------------------------------------------------------------------------- user URDFs


CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)) + (
    "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\nf 3 4 8 7\nf 1 3 7 5\nf 2 6 8 4\n"
)


def _arm_urdf(mesh_ref: str) -> str:
    return f"""<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="1.5"/></joint>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.3 0 0" rpy="0 0 0"/><geometry><mesh filename="{mesh_ref}" scale="2 1 1"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute"><parent link="arm"/><child link="hand"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <link name="hand"><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool_joint" type="fixed"><parent link="hand"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>
  <link name="tool"/>
</robot>
"""


def test_user_urdf_mesh_becomes_convex_hull(tmp_path: Path) -> None:
    pkg = tmp_path / "share" / "my_robot"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    urdf = pkg / "robot.urdf"
    urdf.write_text(_arm_urdf("package://my_robot/meshes/cube.obj"))
    robot = RobotModel.from_urdf(urdf, ee_frame="tool", package_dirs=[tmp_path / "share"])
    assert robot.nq == 2 and robot.joint_names == ("j1", "j2")
    np.testing.assert_allclose(robot.velocity_limits, [1.5, 2.0])
    mesh_piece = next(p for p in robot.collision_pieces if p.link == "arm")
    assert mesh_piece.kind == "convex" and isinstance(mesh_piece.shape, coal.ConvexBase)
    # The hull is the scaled cube (0.2 x 0.1 x 0.1 at x = 0.3 in the arm frame): check a distance.
    T = robot.collision_poses(np.zeros(2))[robot.collision_pieces.index(mesh_piece)]
    tf = coal.Transform3s(T[:3, :3], T[:3, 3])
    probe = coal.Transform3s(np.eye(3), np.array([0.3 + 0.1 + 0.05, 0.0, 0.1]))  # 5 cm beyond the +x face
    d = coal.distance(mesh_piece.shape, tf, coal.Sphere(0.01), probe, coal.DistanceRequest(), coal.DistanceResult())
    assert d == pytest.approx(0.04, abs=1e-6)
    assert robot.ee_pose(np.zeros(2))[:3, 3] == pytest.approx([0.5, 0.0, 0.2])
    # Relative mesh path next to the URDF works too.
    (pkg / "rel.urdf").write_text(_arm_urdf("meshes/cube.obj"))
    assert RobotModel.from_urdf(pkg / "rel.urdf", ee_frame="tool").nq == 2


def test_user_urdf_gripper_spec_drives_joints(tmp_path: Path) -> None:
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    urdf = tmp_path / "r.urdf"
    urdf.write_text(_arm_urdf("cube.obj"))
    grip = GripperSpec(joints=(GripperJoint("j2", ratio=10.0),), max_opening=0.1)
    robot = RobotModel.from_urdf(urdf, ee_frame="tool", gripper=grip)
    assert robot.joint_names == ("j1",)
    tool_closed = robot.frame_pose(np.zeros(1), "tool", opening=0.0)[:3, 3]
    tool_open = robot.frame_pose(np.zeros(1), "tool", opening=0.1)[:3, 3]  # j2 = 1 rad
    np.testing.assert_allclose(tool_closed, [0.5, 0, 0.2], atol=1e-12)
    np.testing.assert_allclose(tool_open, [0.5 + 0.1 * math.sin(1.0), 0, 0.1 + 0.1 * math.cos(1.0)], atol=1e-12)
    with pytest.raises(GeometryError, match="outside its limits"):
        RobotModel.from_urdf(urdf, ee_frame="tool", gripper=GripperSpec((GripperJoint("j2", 20.0),), 0.1))


def test_bad_urdfs_raise_geometry_error_naming_the_file(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.urdf"
    garbage.write_text("this is not <robot> xml at all <<<")
    with pytest.raises(GeometryError, match="garbage.urdf"):
        RobotModel.from_urdf(garbage, ee_frame="ee")

    missing = tmp_path / "missing.urdf"
    with pytest.raises(GeometryError, match="missing.urdf"):
        RobotModel.from_urdf(missing, ee_frame="ee")

    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    good = tmp_path / "arm_ok.urdf"
    good.write_text(_arm_urdf("cube.obj"))
    with pytest.raises(GeometryError, match=r"arm_ok\.urdf.*no_such_frame"):
        RobotModel.from_urdf(good, ee_frame="no_such_frame")

    no_mesh = tmp_path / "arm_no_mesh.urdf"
    no_mesh.write_text(_arm_urdf("meshes/gone.stl"))
    with pytest.raises(GeometryError, match=r"arm_no_mesh\.urdf.*gone\.stl"):
        RobotModel.from_urdf(no_mesh, ee_frame="tool")

    bad_mesh = tmp_path / "bad.stl"
    bad_mesh.write_text("solid nonsense\n")
    bad_mesh_urdf = tmp_path / "arm_bad_mesh.urdf"
    bad_mesh_urdf.write_text(_arm_urdf("bad.stl"))
    with pytest.raises(GeometryError, match=r"arm_bad_mesh\.urdf"):
        RobotModel.from_urdf(bad_mesh_urdf, ee_frame="tool")

    broken_joint = tmp_path / "dangling.urdf"
    broken_joint.write_text(_arm_urdf("cube.obj").replace('<child link="hand"/>', '<child link="nowhere"/>'))
    with pytest.raises(GeometryError, match=r"dangling\.urdf.*nowhere"):
        RobotModel.from_urdf(broken_joint, ee_frame="tool")

    with pytest.raises(InputError, match="unknown built-in"):
        RobotModel.builtin("no_such_robot")


def test_flat_mesh_is_rejected_not_segfaulting(tmp_path: Path) -> None:
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    urdf = tmp_path / "flat_arm.urdf"
    urdf.write_text(_arm_urdf("flat.obj"))
    with pytest.raises(GeometryError, match=r"flat_arm\.urdf.*flat"):
        RobotModel.from_urdf(urdf, ee_frame="tool")
    with pytest.raises(GeometryError, match="at least 4"):
        convex_hull(np.zeros((3, 3)), "test")


def test_update_to_the_same_configuration_keeps_the_stamp(robot: RobotModel) -> None:
    """Results derived from a workspace are cached by its stamp: an update to the configuration,
    opening and Jacobian state it already has keeps it; any change gives a new one."""
    ws = robot.kinematics()
    q = random_qs(robot, 1, seed=8)[0]
    ws.update(q, 0.05, jacobians=False)
    first = ws.stamp
    ws.update(q.copy(), 0.05, jacobians=False)
    assert ws.stamp == first
    ws.update(q, 0.05)  # Jacobians now asked for: recomputed
    with_jac = ws.stamp
    assert with_jac != first
    ws.update(q, 0.05, jacobians=False)  # Jacobians still there
    assert ws.stamp == with_jac
    J = ws.frame_jacobian("ee")
    ws.update(q, 0.06)
    assert ws.stamp != with_jac
    q2 = q.copy()
    q2[3] += 1e-9
    stamp = ws.stamp
    ws.update(q2, 0.06)
    assert ws.stamp != stamp
    np.testing.assert_allclose(ws.frame_jacobian("ee"), J, atol=1e-6)


def test_update_back_to_an_earlier_state_gets_its_stamp_again(robot: RobotModel) -> None:
    """An SQP iterate, two rejected trial points, back to the iterate: the iterate's stamp (and its
    kinematics); a state more than EARLIER_STATES updates back gets a new one."""
    from kpamctl.robot.kinematics import EARLIER_STATES

    ws = robot.kinematics()
    qs = random_qs(robot, EARLIER_STATES + 2, seed=9)
    ws.update(qs[0], 0.05)
    stamp0, pose0 = ws.stamp, ws.frame_pose("ee").copy()
    ws.update(qs[1], 0.05)
    ws.update(qs[2], 0.05)
    ws.update(qs[0], 0.05)
    assert ws.stamp == stamp0
    np.testing.assert_array_equal(ws.frame_pose("ee"), pose0)
    ws.update(qs[0], 0.04)  # another opening: another state
    assert ws.stamp != stamp0
    for q in qs[1:]:
        ws.update(q, 0.05)
    ws.update(qs[0], 0.05)  # now too far back
    assert ws.stamp != stamp0
