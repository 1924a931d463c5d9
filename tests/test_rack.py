"""Hanging a mug by its handle on a rack's peg (specs/mug_on_rack.yaml): the keypoint-step seeds
turn the handle across the peg, the envelope keeps the handle loop open where the spec threads it,
the tight pair's planning buffer, and a planned trajectory that passes the dense check and the
place constraints."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from benchmarks.plan_bench import truth_object
from kpamctl.eval.dense_check import dense_check
from kpamctl.eval.place_check import place_results
from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.voxels import cap_cavities, exact_pieces
from kpamctl.plan.place import PoseKnot, keypoint_step, place_seeds, refined_seeds
from kpamctl.plan.planner import grasp_candidates, object_hull, plan, planning_bodies, threaded_keypoints, world_for
from kpamctl.plan.problem import CLEARANCE_BUFFER, PAIR_CLEARANCE_BUFFER, planning_clearance
from kpamctl.spec.validate import load_task
from kpamctl.terms import TERM_TYPES
from kpamctl.transforms import make_transform, rotation_rpy
from tests.conftest import REPO

RACK = REPO / "specs" / "mug_on_rack.yaml"
BOX = REPO / "specs" / "mug_in_box.yaml"
MUG_SEED = 2000016  # a test-split mug; any would do, this one plans in two SQP iterations


@pytest.fixture(scope="module")
def task():
    return load_task(RACK)


@pytest.fixture(scope="module")
def mug(task):
    """A procedural mug on the table at a random yaw, its object model from its ground truth."""
    return truth_object(task, "mug", MUG_SEED, np.random.default_rng(3))


def _handle_direction(keypoints: dict[str, np.ndarray]) -> np.ndarray:
    """Horizontal unit vector from the mug's axis to its handle centre."""
    h = keypoints["handle_center"] - keypoints["bottom_center"]
    h[2] = 0.0
    return h / np.linalg.norm(h)


def _moved(X: np.ndarray, keypoints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: X[:3, :3] @ v + X[:3, 3] for k, v in keypoints.items()}


def test_threaded_keypoints_come_from_the_spec(task):
    assert threaded_keypoints(task) == ["handle_center"]
    assert threaded_keypoints(load_task(BOX)) == []


def test_spec_approach_runs_along_the_peg(task):
    peg = task.scene["rack"].anchor("peg_tip")[:3, 0]  # outward along the peg
    assert float(task.place_approach.direction @ -peg) > np.cos(np.radians(0.1))


def test_pose_knot_jacobians_match_finite_differences(task, mug):
    X = make_transform(rotation_rpy([0.0, 0.0, 0.7]), [0.1, 0.3, 0.2])
    pivot = np.array([0.5, 0.1, 0.05])
    R_grasp = rotation_rpy([np.pi, 0.0, 0.3])

    def knot(xi):
        dX = make_transform(translation=xi[:3]) @ make_transform(rotation_rpy([0, 0, xi[3]]), pivot) @ make_transform(translation=-pivot)
        return PoseKnot(task, dX @ X, mug.keypoints, object_hull(mug), pivot, R_grasp)

    k0 = knot(np.zeros(4))
    p0, Jp = k0.keypoint("handle_center")
    a0, Ja = k0.axis(np.array([0.0, 1.0, 0.0]), "gripper")
    eps = 1e-6
    for i in range(4):
        xi = np.zeros(4)
        xi[i] = eps
        k1 = knot(xi)
        np.testing.assert_allclose((k1.keypoint("handle_center")[0] - p0) / eps, Jp[:, i], atol=1e-5)
        np.testing.assert_allclose((k1.axis(np.array([0.0, 1.0, 0.0]), "gripper")[0] - a0) / eps, Ja[:, i], atol=1e-5)


def test_seeds_turn_the_handle_across_the_peg(task, mug):
    robot, world = world_for(task)
    grasp = grasp_candidates(mug, robot)[0].T_world_ee
    refined = refined_seeds(task, mug.keypoints, object_hull(mug), grasp)
    assert all(s.keypoints_hold for s in refined[:2])
    seeds = [s.T_world_ee for s in refined]
    peg = task.scene["rack"].anchor("peg_tip")[:3, 0]
    target = task.resolve_point("rack.peg_tip", [-0.03, 0.0, 0.0])
    good = [T for T in seeds if abs(float(_handle_direction(_moved(T @ np.linalg.inv(grasp), mug.keypoints)) @ peg)) < 1e-3]
    assert len(good) >= 2  # the handle on either side of the mug's body
    for T in seeds[:2]:
        kp = _moved(T @ np.linalg.inv(grasp), mug.keypoints)
        assert abs(float(_handle_direction(kp) @ peg)) < 1e-3  # the loop's normal along the peg
        np.testing.assert_allclose(kp["handle_center"], target, atol=1e-4)
        axis = kp["top_center"] - kp["bottom_center"]
        assert axis[2] / np.linalg.norm(axis) > np.cos(np.radians(1.0))  # still upright
    # most unrefined yaws break the plane constraint; the keypoint step is what turns them
    plane = TERM_TYPES["point_to_plane"](task.constraints[1], task)
    off = lambda X: abs(float(plane.normal @ (_moved(X, mug.keypoints)["top_center"] - plane.target)))  # noqa: E731
    raw = [T @ np.linalg.inv(grasp) for T in place_seeds(task, mug.keypoints, grasp)]
    assert sum(off(X) > 0.02 for X in raw) >= 4
    for X0 in raw:
        X, ok = keypoint_step(task, X0, mug.keypoints, object_hull(mug), grasp[:3, :3])
        assert ok and off(X) < 1e-4


def _line_room(bodies, centre: np.ndarray, direction: np.ndarray) -> float:
    """Distance (m) from a 16 cm line through ``centre`` along ``direction`` to the bodies."""
    z = direction / np.linalg.norm(direction)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    line = coal.Capsule(1e-4, 0.16)
    tf = _tf(np.column_stack([x, np.cross(z, x), z]), centre)
    return min(coal.distance(line, tf, b.shape, _tf(b.T_parent_body[:3, :3], b.T_parent_body[:3, 3]), coal.DistanceRequest(),
                             coal.DistanceResult()) for b in bodies)


def _tf(R: np.ndarray, t: np.ndarray) -> coal.Transform3s:
    tf = coal.Transform3s()
    tf.setRotation(np.ascontiguousarray(R))
    tf.setTranslation(np.ascontiguousarray(t))
    return tf


def test_envelope_keeps_the_handle_loop_open_where_the_spec_threads_it(task, mug):
    loop_normal = np.cross([0.0, 0.0, 1.0], _handle_direction(mug.keypoints))
    centre = mug.keypoints["handle_center"]
    exact = _line_room(bodies_from_pieces(exact_pieces(cap_cavities(mug.occupancy)), "object"), centre, loop_normal)
    _, threaded = planning_bodies(mug, task)
    _, plain = planning_bodies(mug)
    assert exact > 0.006  # the capped cover leaves the loop open (cap_cavities fills horizontal slices only)
    assert _line_room(threaded, centre, loop_normal) == pytest.approx(exact, abs=1e-6)
    # inflated by up to 1.5 voxels, the loop narrows or closes
    assert _line_room(plain, centre, loop_normal) < exact - 0.001


def test_tight_pair_gets_the_small_buffer_only_near_the_place(task):
    assert planning_clearance(task, "object/box0", "rack/peg0", True) == pytest.approx(0.002 + PAIR_CLEARANCE_BUFFER)
    assert planning_clearance(task, "object/box0", "rack/peg0", False) == pytest.approx(task.min_clearance + CLEARANCE_BUFFER)
    assert planning_clearance(task, "robot/link7", "rack/peg0", True) == pytest.approx(task.min_clearance + CLEARANCE_BUFFER)


@pytest.fixture(scope="module")
def planned(task, mug):
    return plan(task, mug)


def test_rack_plan_passes_the_dense_check_and_the_place_constraints(task, mug, planned):
    assert planned.report.status == "success", planned.report.message
    robot, world = world_for(task)
    traj = planned.trajectory
    check = dense_check(world, traj, task.min_clearance, tuple(bodies_from_pieces(mug.pieces, "object")), task=task)
    assert check.ok, [(v.a, v.b, v.distance) for v in check.violations]
    held = place_results(task, traj, mug, world)
    assert held and all(held.values()), held


def test_rack_plan_slides_the_handle_along_the_peg(task, mug, planned):
    """From the preplace to the place the handle centre moves the approach distance along the peg
    axis, ending 3 cm in from the tip; the peg passes through the loop (loop normal along the peg)."""
    robot, _ = world_for(task)
    traj = planned.trajectory
    kin = robot.kinematics()
    phases = [k.phase for k in traj.knots]
    place = phases.index("place")
    pre = place - 3  # the place line: LINE_STEPS segments
    pts, handle_dirs = [], []
    for k in (pre, place):
        kin.update(np.asarray(traj.knots[k].q))
        X = kin.frame_pose(robot.ee_frame_id) @ traj.T_ee_object
        kp = _moved(X, mug.keypoints)
        pts.append(kp["handle_center"])
        handle_dirs.append(_handle_direction(kp))
    peg = task.scene["rack"].anchor("peg_tip")[:3, 0]
    move = pts[1] - pts[0]
    np.testing.assert_allclose(move, task.place_approach.distance * task.place_approach.direction, atol=1e-3)
    assert np.linalg.norm(pts[1] - task.resolve_point("rack.peg_tip", [-0.03, 0.0, 0.0])) <= 0.01
    assert abs(float(handle_dirs[1] @ peg)) < np.sin(np.radians(15.0))
