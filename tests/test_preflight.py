"""Pre-flight checks, each tried the way a new user makes the mistake: edit a copy of the shipped
spec (or hand over an unusable object), run ``kpamctl plan``, and get exit 4, a message that names
the problem, no trajectory file, and no traceback."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from kpamctl.errors import PreflightError
from kpamctl.geometry.voxels import OccupancyGrid, grid_to_pieces
from kpamctl.object_model import ObjectModel, save_object_json
from kpamctl.plan.planner import world_for
from kpamctl.plan.preflight import check_start_limits, container_fit, reach_sphere
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"
FRAME = REPO / "examples" / "mug_in_box.npz"
START = "start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}"


def _spec(tmp_path, old: str, new: str):
    text = SPEC.read_text()
    assert old in text, old
    path = tmp_path / "mine.yaml"
    path.write_text(text.replace(old, new))
    return path


@pytest.fixture
def mug_file(tmp_path):
    path = tmp_path / "mug.json"
    save_object_json(mug_object(), path)
    return path


def _plan_fails(run_cli, spec, obj_args, tmp_path, *expected):
    out = tmp_path / "t.json"
    report = tmp_path / "report.json"
    result = run_cli("plan", spec, *obj_args, "-o", out, "--report", report)
    assert result.code == 4, result.out + result.err
    assert not out.exists(), "a failed plan must not write a trajectory"
    assert "Traceback" not in result.err + result.out
    for text in expected:
        assert text in result.err, (text, result.err)
    data = json.loads(report.read_text())
    assert data["status"] == "preflight_failed" and data["hint"]
    return result, data


def test_start_outside_the_joint_limits_stops_before_perception(tmp_path, run_cli):
    # a new user writes 200° for joint 1 (the iiwa turns ±170°)
    spec = _spec(tmp_path, START, "start: {q: [3.5, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}")
    result, data = _plan_fails(run_cli, spec, ["--rgbd", FRAME], tmp_path, "outside the joint limits", "iiwa_joint_1",
                               "start.q[0] = 3.5000 rad", "by 0.5329 rad")
    assert "perceive" not in result.out  # checked before perception ran
    assert data["check"] == "start_limits" and data["details"]["index"] == 0
    assert "mine.yaml:9:" in result.err  # located in the spec


def test_a_start_within_float_noise_of_a_limit_is_clamped_and_said_so():
    task = load_task(SPEC)
    robot, _ = world_for(task)
    noisy = task.start_q.copy()
    noisy[0] = robot.upper[0] + 5e-10
    checked = check_start_limits(dataclasses.replace(task, start_q=noisy), robot)
    assert checked.task.start_q[0] == robot.upper[0]
    assert len(checked.notes) == 1 and "clamped" in checked.notes[0] and "iiwa_joint_1" in checked.notes[0]
    far = noisy.copy()
    far[0] = robot.upper[0] + 2e-9
    with pytest.raises(PreflightError, match="outside the joint limits"):
        check_start_limits(dataclasses.replace(task, start_q=far), robot)


def test_start_in_collision_names_the_pair_and_depth(tmp_path, run_cli, mug_file):
    # the arm stretched down into the table
    spec = _spec(tmp_path, START, "start: {q: [0.0, 1.9, 0.0, 0.0, 0.0, 0.0, 0.0]}")
    _, data = _plan_fails(run_cli, spec, ["--object", mug_file], tmp_path, "the start configuration is in collision",
                          "robot/wsg_body/housing vs table/box", "penetrate by 42.4 mm")
    assert data["check"] == "start_collision" and data["details"]["depth"] == pytest.approx(0.0424, abs=2e-4)


def test_a_table_under_the_robot_base_is_named(tmp_path, run_cli, mug_file):
    # the table lengthened under the robot (which stands at the world origin)
    spec = _spec(tmp_path, "size: [0.9, 1.2, 0.04]}", "size: [3.0, 1.2, 0.04]}")
    _, data = _plan_fails(run_cli, spec, ["--object", mug_file], tmp_path, "robot/iiwa_link_0/base", "no joint moves it",
                          "the robot's base stands in or on 'table'")
    assert data["details"]["fixed"] is True


def test_start_closer_than_the_clearance_cannot_be_left(tmp_path, run_cli, mug_file):
    # the fingers 7 mm over the table while the spec asks 10 mm (+3 mm the planner keeps)
    spec = _spec(tmp_path, START, "start: {q: [0.0, 0.9, 0.0, -1.6, 0.0, 0.6, 0.0]}")
    _, data = _plan_fails(run_cli, spec, ["--object", mug_file], tmp_path, "6.8 mm from contact", "finger_left vs table/box",
                          "closer than the 13.0 mm")
    assert data["details"]["distance"] == pytest.approx(0.0068, abs=2e-4)


def test_place_target_beyond_reach_says_which_keypoint_and_how_far(tmp_path, run_cli, mug_file):
    # the box moved 1.9 m out (and the table lengthened to carry it)
    spec = tmp_path / "far.yaml"
    spec.write_text(SPEC.read_text().replace("pose: {xyz: [0.55, 0.35, 0.0]}", "pose: {xyz: [1.9, 0.35, 0.0]}")
                    .replace("size: [0.9, 1.2, 0.04]}", "size: [2.0, 1.2, 0.04]}").replace("pose: {xyz: [0.65, 0.0, -0.02]}", "pose: {xyz: [1.2, 0.0, -0.02]}"))
    _, data = _plan_fails(run_cli, spec, ["--object", mug_file], tmp_path, "no feasible plan", "keypoint bottom_center",
                          "beyond the robot's reach", "violated: point_to_point $.place.constraints[0]")
    far = load_task(spec)
    reach = reach_sphere(world_for(far)[0])
    target = far.resolve_point("container.floor_center", [0, 0, 0.015])
    lever = data["details"]["lever"]
    assert data["details"]["excess"] == pytest.approx(np.linalg.norm(target - reach.centre) - reach.radius - lever - 0.005, abs=1e-6)
    assert data["details"]["excess"] > 0.5


def test_container_smaller_than_the_object(tmp_path, run_cli, mug_file):
    spec = _spec(tmp_path, "inner: [0.24, 0.24, 0.10]", "inner: [0.08, 0.08, 0.10]")
    _, data = _plan_fails(run_cli, spec, ["--object", mug_file], tmp_path, "wider than the container opening by",
                          "violated: containment $.place.constraints[2]")
    # the mug (about 98 mm across with its handle, 71 mm body) against 80 - 2 × 10 mm of opening
    assert data["check"] == "container" and data["details"]["upright"] is True
    assert data["details"]["excess"] == pytest.approx(max(data["details"]["needed"]) - 0.06, abs=1e-3)


def test_container_fit_turns_the_object_to_its_best_yaw():
    task = load_task(SPEC)
    t = next(c for c in task.constraints if c.type == "containment")
    kp = {"bottom_center": np.array([0.0, 0.0, 0.0]), "top_center": np.array([0.0, 0.0, 0.05])}

    def bar(length):  # length × 20 × 50 mm, upright keypoints
        return np.array([[x, y, z] for x in (0.0, length) for y in (0.0, 0.02) for z in (0.0, 0.05)])

    # the opening is 240 − 2 × 10 mm (the clearance exceeds the 5 mm margin) square; a bar fits best diagonally
    fit = container_fit(task, t, bar(0.1), ObjectModel("mug", kp, []))
    assert fit.upright and fit.excess == pytest.approx((0.1 + 0.02) / np.sqrt(2) - 0.22, abs=1e-4)
    assert np.degrees(fit.yaw) == pytest.approx(45.0, abs=0.5)
    # 300 mm does not fit even diagonally: 6.3 mm too wide, beyond the 4.4 mm a 5° tilt could win
    long = container_fit(task, t, bar(0.3), ObjectModel("mug", kp, []))
    assert long.excess == pytest.approx((0.3 + 0.02) / np.sqrt(2) - 0.22, abs=1e-4) and long.excess > long.slack


def test_no_grasp_candidate_the_gripper_can_open_around(tmp_path, run_cli):
    # a solid 14 cm cube: nothing near its top is thin enough to straddle, nothing fits the 110 mm stroke
    occ = np.ones((14, 14, 14), dtype=bool)
    grid = OccupancyGrid(occ, np.array([0.53, -0.17, 0.0]), 0.01)
    kp = {"bottom_center": np.array([0.6, -0.1, 0.0]), "top_center": np.array([0.6, -0.1, 0.14]), "handle_center": np.array([0.67, -0.1, 0.07])}
    path = tmp_path / "block.json"
    save_object_json(ObjectModel("mug", kp, grid_to_pieces(grid), occupancy=grid), path)
    _, data = _plan_fails(run_cli, SPEC, ["--object", path], tmp_path, "no grasp candidate the gripper can open around",
                          "opens 110 mm", "140 × 140 mm across")
    assert data["check"] == "grasp"


def test_the_shipped_specs_pass_every_check():
    from kpamctl.geometry.distance import ObjectState
    from kpamctl.plan.planner import grasp_candidates, object_hull, planning_bodies
    from kpamctl.plan.preflight import run_preflight
    from kpamctl.plan.problem import CLEARANCE_BUFFER

    task = load_task(SPEC)
    robot, world = world_for(task)
    obj = mug_object()
    bodies, envelope = planning_bodies(obj, task)
    checked = run_preflight(task, obj, robot, world, ObjectState(bodies, envelope=envelope), grasp_candidates(obj, robot, task, world),
                            object_hull(obj), CLEARANCE_BUFFER)
    assert checked.notes == [] and np.array_equal(checked.task.start_q, task.start_q)
