"""The built-in Franka Panda (example-robot-data's URDF, a tool frame added at load time): its tool
frame keeps kpamctl's convention (z approach, x closing), its hand is read from the URDF (pads,
stroke, forces), the WSG 50's figures are unchanged, bad robot descriptions are located errors,
and a Panda plan checks, simulates and exports."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from kpamctl.errors import GeometryError
from kpamctl.grasp.hand import Hand
from kpamctl.grasp.pad_physics import PAD, pad_of
from kpamctl.grasp.topdown import FingerColumns
from kpamctl.robot import builtin
from kpamctl.robot.builtin import BUILTIN_ROBOTS, ToolFrame
from kpamctl.robot.model import RobotModel
from tests.conftest import REPO


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel.builtin("panda")


def test_panda_loads_from_example_robot_data(panda):
    assert panda.nq == 7 and panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert "example-robot-data" in str(panda.urdf_path)
    assert panda.max_opening == pytest.approx(0.08)
    assert panda.gripper.max_grip_force == 70.0 and panda.gripper.default_grip_force == 40.0
    assert '<link name="ee"' in panda.urdf_text  # the added tool frame travels with the model


def test_tool_frame_closes_along_x_and_approaches_along_z(panda):
    q = (panda.lower + panda.upper) / 2
    T_ee = panda.frame_pose(q, "ee")
    T_hand = panda.frame_pose(q, "panda_hand")
    T_tcp = panda.frame_pose(q, "panda_hand_tcp")
    np.testing.assert_allclose(T_ee[:3, 3], T_tcp[:3, 3], atol=1e-12)  # franka_ros's TCP, between the pads
    np.testing.assert_allclose(T_ee[:3, 2], T_hand[:3, 2], atol=1e-12)  # approach: the hand's z
    np.testing.assert_allclose(T_ee[:3, 0], T_hand[:3, 1], atol=1e-12)  # closing: the hand's y
    # the left finger opens along +x of the tool frame
    a = np.linalg.inv(T_ee) @ panda.frame_pose(q, "panda_leftfinger", opening=0.0)
    b = np.linalg.inv(T_ee) @ panda.frame_pose(q, "panda_leftfinger", opening=0.08)
    np.testing.assert_allclose(b[:3, 3] - a[:3, 3], [0.04, 0.0, 0.0], atol=1e-12)


def test_hand_pads_are_the_rubber_tips(panda):
    hand = Hand(panda)
    assert hand.pad_names() == ("panda_leftfinger/3", "panda_rightfinger/3")  # the URDF's "rubber tip" boxes
    w, length = hand.pad_size()
    assert w == pytest.approx(0.0175) and length == pytest.approx(0.0185)
    pad = hand.pad_region()
    assert pad.half_y == pytest.approx(0.00875) and pad.z_lo == pytest.approx(-0.009) and pad.z_hi == pytest.approx(0.0095)
    assert hand.pad_physics().half_width == pytest.approx(0.00875)
    closed = [b for b in hand.boxes(0.0) if b.pad]
    assert min(abs(b.lo[0]) for b in closed) < 1e-4  # the pads touch when closed
    assert FingerColumns.of(hand) == FingerColumns(0.026, 0.022, 0.0095)


def test_wsg50_hand_figures_unchanged():
    hand = Hand(RobotModel.builtin("iiwa14_wsg50"))
    assert hand.pad_names() == ("wsg_finger_left/finger_left", "wsg_finger_right/finger_right")
    assert FingerColumns.of(hand) == FingerColumns()  # the constants the rim grasps used before
    assert hand.finger_thickness() == pytest.approx(0.02)
    assert hand.pad_physics() == dataclasses.replace(PAD, half_width=hand.pad_physics().half_width)
    assert hand.pad_physics().half_width == pytest.approx(PAD.half_width)
    assert hand.max_grip_force == 80.0 and hand.default_grip_force == 40.0


def test_pad_of_rejects_an_empty_face():
    with pytest.raises(ValueError):
        pad_of(0.0, 0.02)


def test_tool_frame_errors_name_the_file(tmp_path):
    entry = BUILTIN_ROBOTS["panda"]
    bad = ToolFrame("ee", "no_such_link", (0.0, 0.0, 0.1), (0.0, 0.0, 0.0))
    with pytest.raises(GeometryError, match="parent link 'no_such_link' not found"):
        RobotModel.from_urdf(entry.urdf, "ee", package_dirs=list(entry.package_dirs), tool_frame=bad)
    taken = ToolFrame("panda_hand", "panda_link8", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(GeometryError, match="already has a link or joint"):
        RobotModel.from_urdf(entry.urdf, "panda_hand", package_dirs=list(entry.package_dirs), tool_frame=taken)


def test_missing_package_is_a_clear_error(monkeypatch):
    gone = dataclasses.replace(BUILTIN_ROBOTS["panda"], urdf=builtin.Path("/nonexistent/panda.urdf"))
    monkeypatch.setitem(BUILTIN_ROBOTS, "panda", gone)
    with pytest.raises(GeometryError, match="pip install example-robot-data"):
        RobotModel.builtin("panda")


def test_panda_spec_with_wrong_joint_count_is_located(run_cli, tmp_path):
    text = (REPO / "specs" / "mug_in_box_panda.yaml").read_text(encoding="utf-8")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("start: {q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}", "start: {q: [0.0, 0.1]}"))
    result = run_cli("validate", bad)
    assert result.code == 3
    assert "start.q" in result.err and "robot 'panda' has 7 joints" in result.err


def test_panda_mjcf_has_the_hand(panda):
    mujoco = pytest.importorskip("mujoco")
    from kpamctl.sim.mjcf import build_scene
    from kpamctl.sim.true_object import TrueObject
    from kpamctl.spec.validate import load_task

    task = load_task(REPO / "specs" / "mug_in_box_panda.yaml")
    T = np.eye(4)
    T[:3, 3] = [0.6, 0.0, 0.05]
    obj = TrueObject(category="mug", T_world_object=T, boxes=((np.zeros(3), np.eye(3), np.full(3, 0.02)),),
                     vertices=np.eye(3) * 0.02, triangles=np.array([[0, 1, 2]]), keypoints={}, mass=0.3, source="test")
    scene = build_scene(task, panda, obj, visual=False)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert scene.arm_joints == panda.joint_names
    assert len(scene.finger_geoms) == 8  # four boxes per finger
    assert scene.gripper.grip_force == 40.0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    q = np.array([data.joint(j).qpos[0] for j in panda.joint_names])
    site = data.site("ee")
    np.testing.assert_allclose(site.xpos, panda.frame_pose(q, "ee")[:3, 3], atol=1e-9)
    np.testing.assert_allclose(site.xmat.reshape(3, 3), panda.frame_pose(q, "ee")[:3, :3], atol=1e-9)


def test_panda_plan_checks_and_exports(run_cli, tmp_path):
    frame = tmp_path / "f.npz"
    spec = REPO / "specs" / "mug_in_box_panda.yaml"
    assert run_cli("synth", spec, "--seed", "990021", "-o", frame).code == 0
    traj = tmp_path / "t.json"
    result = run_cli("plan", spec, "--rgbd", frame, "-o", traj)
    assert result.code == 0, result.err
    checked = run_cli("check", traj, "--truth", tmp_path / "f.truth.npz")
    assert checked.code == 0, checked.out + checked.err
    assert "grasp robot/panda_leftfinger/3" in checked.out  # judged on the pads, not the screw mounts
    data = json.loads(traj.read_text())
    assert data["robot"] == "panda" and data["grasp"]["grip_force"] <= 70.0
    ros = tmp_path / "t.ros.json"
    assert run_cli("export", traj, "--format", "ros", "-o", ros).code == 0
    out = json.loads(ros.read_text())
    assert out["gripper_trajectory"]["joint_names"] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert max(p["positions"][0] for p in out["gripper_trajectory"]["points"]) <= 0.04 + 1e-9


def test_viewer_draws_the_panda_from_its_visual_meshes(panda):
    from kpamctl.viz.robot_visual import visual_meshes

    meshes = visual_meshes(panda, max_triangles=400)
    assert set(meshes) == {f"panda_link{i}" for i in range(8)} | {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert all(0 < len(m.triangles) <= 600 for m in meshes.values())
    lo, hi = meshes["panda_hand"].vertices.min(axis=0), meshes["panda_hand"].vertices.max(axis=0)
    assert hi[1] - lo[1] == pytest.approx(0.205, abs=0.01)  # the hand is 0.2 m across its y (the closing axis)
    assert set(panda.hand_links()) >= {"panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger", "ee"}
    assert visual_meshes(RobotModel.builtin("iiwa14_wsg50")) == {}  # no <visual>: drawn from its collision pieces
