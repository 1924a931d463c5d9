"""The planner end to end on a mug (object model given), infeasible specs, and each constraint term
driven feasible by the SQP from a violated start."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchmarks.pieces_bench import mug_grid
from kpamctl.eval.dense_check import dense_check
from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.distance import CollisionWorld
from kpamctl.geometry.scene_bodies import scene_bodies
from kpamctl.geometry.voxels import OccupancyGrid, grid_to_pieces
from kpamctl.object_model import ObjectModel, save_object_json
from kpamctl.optim.sqp import solve_sqp
from kpamctl.plan.place import PlaceProblem
from kpamctl.plan.planner import object_hull, plan
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TermSpec
from kpamctl.spec.validate import load_task
from kpamctl.terms import TERM_TYPES
from kpamctl.transforms import make_transform
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


def mug_object(base=(0.6, -0.1, 0.0)) -> ObjectModel:
    """A 10 cm mug (32³ grid, handle on +x) standing on the table at ``base``."""
    g = mug_grid(32)
    base = np.asarray(base, dtype=float)
    grid = OccupancyGrid(g.occupancy, g.origin + base, g.voxel_size)
    keypoints = {"bottom_center": base.copy(), "top_center": base + [0, 0, 0.1], "handle_center": base + [0.07, 0, 0.05]}
    return ObjectModel("mug", keypoints, grid_to_pieces(grid), occupancy=grid)


@pytest.fixture(scope="module")
def planned():
    task = load_task(SPEC)
    obj = mug_object()
    return task, obj, plan(task, obj)


def test_mug_in_box_plan_is_feasible_and_passes_the_dense_check(planned):
    task, obj, result = planned
    assert result.report.status == "success", result.report.message
    traj = result.trajectory
    robot = RobotModel.builtin("iiwa14_wsg50")
    world = CollisionWorld(robot, scene_bodies(task))
    report = dense_check(world, traj, task.min_clearance, tuple(bodies_from_pieces(obj.pieces, "object")))
    assert report.ok, [(p.a, p.b, p.distance) for p in report.violations]
    times = [k.t for k in traj.knots]
    assert times[0] == 0.0 and all(b >= a for a, b in zip(times, times[1:])) and times[-1] > 1.0
    phases = [k.phase for k in traj.knots]
    assert phases[0] == "approach" and phases[-1] == "retreat" and "place" in phases and "release" in phases


def test_place_constraints_hold_for_the_carried_keypoints(planned):
    task, obj, result = planned
    traj = result.trajectory
    place = next(k for k in traj.knots if k.phase == "place")
    robot = RobotModel.builtin("iiwa14_wsg50")
    T_obj = robot.ee_pose(place.q) @ traj.T_ee_object
    carried = {n: T_obj[:3, :3] @ p + T_obj[:3, 3] for n, p in obj.keypoints.items()}
    bottom_target = task.resolve_point("container.floor_center", [0, 0, 0.015])
    assert np.linalg.norm(carried["bottom_center"] - bottom_target) <= 0.005
    axis = carried["top_center"] - carried["bottom_center"]
    assert np.degrees(np.arccos(axis[2] / np.linalg.norm(axis))) <= 5.0
    lo, hi = task.scene["container"].kind.inner_box()
    T_c = task.scene["container"].T_world_object
    hull = object_hull(obj)
    inside = (hull @ T_obj[:3, :3].T + T_obj[:3, 3] - T_c[:3, 3]) @ T_c[:3, :3]
    assert np.all(inside >= lo + 0.005 - 1e-4) and np.all(inside[:, :2] <= hi[:2] - 0.005 + 1e-4)  # open top


def test_plan_cli_writes_a_trajectory_that_checks_alone(tmp_path, run_cli):
    obj_file = tmp_path / "mug.json"
    save_object_json(mug_object(), obj_file)
    out = tmp_path / "traj.json"
    result = run_cli("plan", SPEC, "--object", obj_file, "-o", out)
    assert result.code == 0, result.err
    assert "status    success" in result.out
    check = run_cli("check", out)  # spec and object come embedded in the trajectory
    assert check.code == 0, check.out + check.err


def test_container_smaller_than_the_mug_exits_4_naming_the_terms(tmp_path, run_cli):
    spec = tmp_path / "tiny_box.yaml"
    spec.write_text(SPEC.read_text().replace("inner: [0.24, 0.24, 0.10]", "inner: [0.06, 0.06, 0.10]"))
    obj_file = tmp_path / "mug.json"
    save_object_json(mug_object(), obj_file)
    out = tmp_path / "traj.json"
    result = run_cli("plan", spec, "--object", obj_file, "-o", out)
    assert result.code == 4
    assert not out.exists()
    assert "no feasible plan" in result.err and "violated: containment $.place.constraints[2]" in result.err


def test_target_out_of_reach_exits_4(tmp_path, run_cli):
    spec = tmp_path / "far.yaml"
    spec.write_text(SPEC.read_text().replace("pose: {xyz: [0.55, 0.35, 0.0]}", "pose: {xyz: [1.9, 0.35, 0.0]}")
                    .replace("size: [0.9, 1.2, 0.04]}", "size: [3.0, 1.2, 0.04]}"))
    obj_file = tmp_path / "mug.json"
    save_object_json(mug_object(), obj_file)
    result = run_cli("plan", spec, "--object", obj_file, "-o", tmp_path / "t.json")
    assert result.code == 4 and "no feasible plan" in result.err


CONSTRAINTS = [
    {"type": "point_to_point", "keypoint": "bottom_center", "target": [0.5, 0.2, 0.25], "tolerance": 0.005},
    {"type": "point_to_plane", "keypoint": "top_center", "target": [0.5, 0.0, 0.4], "plane_normal": [0, 0, 1], "tolerance": 0.005},
    {"type": "keypoint_axis_alignment", "from": "bottom_center", "to": "top_center", "target_axis": [1, 0, 0], "tolerance_deg": 5},
    {"type": "axis_alignment", "axis": [0, 0, 1], "target_axis": [0, 1, 0], "tolerance_deg": 5},
    {"type": "containment", "container": "container", "margin": 0.005},
    {"type": "clearance", "between": ["object", "table"], "min_distance": 0.4},
    # on the floor inside the walls (a face anchor), so the band must clear the planner's 13 mm
    # from the floor: 1 cm of band was met only beside the container, at the floor's height
    {"type": "support", "plane": "container.floor_center", "tolerance": 0.02},
]


@pytest.mark.parametrize("params", CONSTRAINTS, ids=[c["type"] for c in CONSTRAINTS])
def test_each_constraint_is_driven_feasible_from_a_violated_start(params):
    task = load_task(SPEC)
    robot = RobotModel.builtin("iiwa14_wsg50")
    world = CollisionWorld(robot, scene_bodies(task))
    obj = mug_object()
    term = TermSpec(params["type"], "constraint", params, "$.test")
    one = dataclasses.replace(task, constraints=(term,), costs=())
    T_grasp = make_transform(np.diag([1.0, -1.0, -1.0]), obj.keypoints["top_center"] + [-0.04, 0.0, -0.01])
    T_ee_object = np.linalg.inv(T_grasp)
    hull = object_hull(obj)
    bodies = bodies_from_pieces(obj.pieces, "object")
    start = solve_ik(robot, make_transform(np.diag([1.0, -1.0, -1.0]), [0.45, -0.2, 0.45]), task.start_q).q
    problem = PlaceProblem(one, robot, world, T_ee_object, bodies, obj.keypoints, hull, start)
    compiled = TERM_TYPES[params["type"]](term, one)
    assert compiled.violation(compiled.evaluate(problem.knot(start))) > 1e-3, "the start must violate the term"
    result = solve_sqp(problem, start, one.profile)
    assert result.feasible, (result.status, result.violation)
    assert compiled.violation(compiled.evaluate(problem.knot(result.x))) <= one.profile["sqp"]["constraint_tolerance"]


def test_a_qp_backend_that_is_not_installed_is_a_clear_input_error(tmp_path, run_cli):
    profile = (REPO / "solvers" / "sqp_default.yaml").read_text().replace("solver: clarabel", "solver: osqp").replace("name: sqp_default", "name: mine")
    (tmp_path / "mine.yaml").write_text(profile)
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC.read_text().replace("profile: sqp_default", "profile: mine.yaml"))
    obj_file = tmp_path / "mug.json"
    save_object_json(mug_object(), obj_file)
    result = run_cli("plan", spec, "--object", obj_file, "-o", tmp_path / "t.json")
    import qpsolvers

    if "osqp" in qpsolvers.available_solvers:
        pytest.skip("osqp is installed here")
    assert result.code == 3 and "qp.solver 'osqp' is not installed" in result.err


def test_a_plan_stopped_by_its_time_limit_says_so():
    task = load_task(SPEC)
    profile = {**task.profile, "sqp": {**task.profile["sqp"], "time_limit_s": 1e-6}}
    result = plan(dataclasses.replace(task, profile=profile), mug_object())
    assert result.trajectory is None
    assert "time limit" in result.report.message, result.report.message
