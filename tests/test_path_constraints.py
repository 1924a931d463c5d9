"""Path constraints (``transfer.constraints``): validation, rows at every knot of the carry with
their Jacobians, plans that keep them, failures that name them, and ``kpamctl check`` judging them
along the densely checked carry."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.eval.dense_check import dense_check
from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.distance import CollisionWorld
from kpamctl.geometry.scene_bodies import scene_bodies
from kpamctl.plan.planner import plan
from kpamctl.plan.problem import PATH_BUFFER
from kpamctl.robot.model import RobotModel
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_clearance_rules import initial_problem
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"
HIGH = "    - {type: point_to_plane, keypoint: bottom_center, target: [0, 0, %s], plane_normal: [0, 0, 1], tolerance: 0.001, side: above}\n"
LOW = "    - {type: point_to_plane, keypoint: top_center, target: [0, 0, %s], plane_normal: [0, 0, 1], tolerance: 0.001, side: below}\n"
UPRIGHT = "    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: %s}\n"


def _spec(tmp_path, *terms: str, name: str = "path.yaml"):
    path = tmp_path / name
    text = SPEC.read_text().replace("clearance: {min_distance: 0.01}", "transfer:\n  constraints:\n" + "".join(terms) + "\nclearance: {min_distance: 0.01}")
    path.write_text(text)
    return path


def _carry_heights(task, result, keypoint="bottom_center"):
    """World z (m) of ``keypoint`` at every dense state of the carry of a planned trajectory."""
    from kpamctl.plan.held import HeldKnot
    from kpamctl.eval.dense_check import densify

    traj = result.trajectory
    robot = RobotModel.builtin("iiwa14_wsg50")
    world = CollisionWorld(robot, scene_bodies(task))
    lift = [k.t for k in traj.knots if k.phase == "lift"][-1]
    pre = next(k.t for k in traj.knots if k.phase == "preplace")
    kin = robot.kinematics()
    out = []
    for s in densify(world, traj):
        if s.held and lift <= s.t <= pre:
            kin.update(s.q, s.opening)
            out.append(HeldKnot(kin, task, traj.T_ee_object, traj.keypoints, np.zeros((0, 3))).keypoint(keypoint)[0][2])
    return np.array(out)


def test_only_terms_about_the_held_pose_are_path_constraints(tmp_path, run_cli):
    bad = _spec(tmp_path, "    - {type: containment, container: container, margin: 0.005}\n")
    result = run_cli("validate", bad)
    assert result.code == 3
    assert "transfer" in result.err and "containment" in result.err and "keypoint_axis_alignment" in result.err
    typo = _spec(tmp_path, UPRIGHT.replace("top_center", "top_centre") % 15, name="typo.yaml")
    result = run_cli("validate", typo)
    assert result.code == 3 and "did you mean 'top_center'" in result.err
    line = next(i for i, text in enumerate(typo.read_text().splitlines(), 1) if "top_centre" in text)
    assert f"typo.yaml:{line}:" in result.err


def test_rows_at_every_knot_of_the_carry_and_between_them_with_finite_difference_jacobians(tmp_path):
    task = load_task(_spec(tmp_path, UPRIGHT % 15, HIGH % 0.1))
    problem, x = initial_problem(task)
    lin = problem.linearize(x)
    L = problem.layout
    rows = [i for i, label in enumerate(lin.ineq_labels) if "$.transfer.constraints[" in label]
    at_knots = {int(lin.ineq_labels[i].rsplit("knot ", 1)[1]) for i in rows if "between" not in lin.ineq_labels[i]}
    assert at_knots == set(L.transfer_knots()) and L.lift < L.preplace
    between = {tuple(int(n) for n in lin.ineq_labels[i].rsplit("between knots ", 1)[1].split(" and "))
               for i in rows if "between" in lin.ineq_labels[i]}
    carry = list(L.transfer_knots())
    assert between == set(zip(carry[:-1], carry[1:]))  # the middle of every segment of the carry
    G = lin.ineq_jac.toarray() if hasattr(lin.ineq_jac, "toarray") else np.asarray(lin.ineq_jac)
    fd = np.zeros((len(rows), len(x)))
    h = 1e-6
    for j in range(len(x)):
        e = np.zeros_like(x)
        e[j] = h
        fd[:, j] = (problem.linearize(x + e).ineq[rows] - problem.linearize(x - e).ineq[rows]) / (2 * h)
    np.testing.assert_allclose(G[rows], fd, atol=5e-5)


def test_a_plan_keeps_the_mug_below_a_height_its_free_carry_rises_above(tmp_path):
    """Unconstrained, the carry of the test mug arcs its rim up to about 0.34 m; under a shelf 6 cm
    lower the plan must keep it down (a one-sided bound, ``side: below``)."""
    free = plan(load_task(SPEC), mug_object())
    assert free.trajectory is not None
    high = _carry_heights(load_task(SPEC), free, "top_center").max()
    bound = round(float(high) - 0.06, 3)
    task = load_task(_spec(tmp_path, LOW % bound))
    held = plan(task, mug_object())
    assert held.report.status == "success", held.report.message
    heights = _carry_heights(task, held, "top_center")
    assert heights.max() <= bound + 0.001 < high
    robot = RobotModel.builtin("iiwa14_wsg50")
    report = dense_check(CollisionWorld(robot, scene_bodies(task)), held.trajectory, task.min_clearance,
                         tuple(bodies_from_pieces(mug_object().pieces, "object")), task=task, keypoints=held.trajectory.keypoints)
    (check,) = report.path.values()
    assert check.holds and check.unit == "m" and check.value <= bound + 0.001 and check.states > 10


def test_a_path_constraint_the_carry_cannot_start_with_is_a_preflight_failure(tmp_path, run_cli):
    """Carried lying on its side (axis within 10° of horizontal): the lift raises the upright mug
    without turning it, so the carry starts 90° off; named before any optimisation, exit 4."""
    from kpamctl.errors import PreflightError

    tilted = "    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [1, 0, 0], tolerance_deg: 10}\n"
    spec = _spec(tmp_path, tilted)
    with pytest.raises(PreflightError) as err:
        plan(load_task(spec), mug_object())
    assert err.value.check == "path" and err.value.term == "keypoint_axis_alignment $.transfer.constraints[0]"
    assert err.value.details["value"] == pytest.approx(90.0, abs=0.5)
    obj = tmp_path / "mug.json"
    from kpamctl.object_model import save_object_json

    save_object_json(mug_object(), obj)
    result = run_cli("plan", spec, "--object", obj, "-o", tmp_path / "t.json")
    assert result.code == 4 and "cannot hold where the carry starts" in result.err
    assert not (tmp_path / "t.json").exists()


def test_check_reports_a_path_constraint_a_trajectory_breaks(tmp_path, run_cli):
    from kpamctl.plan.trajectory import save_trajectory

    free = plan(load_task(SPEC), mug_object())
    traj = tmp_path / "traj.json"
    save_trajectory(free.trajectory, traj)
    high = _carry_heights(load_task(SPEC), free, "top_center").max()
    strict = _spec(tmp_path, LOW % round(float(high) - 0.05, 3))
    result = run_cli("check", traj, "--spec", strict)
    assert result.code == 4
    assert "path point_to_plane $.transfer.constraints[0]: VIOLATED" in result.out + result.err
    assert "path constraints violated along the carry" in result.err
    ok = _spec(tmp_path, UPRIGHT % 30, name="ok.yaml")
    result = run_cli("check", traj, "--spec", ok)
    assert "path keypoint_axis_alignment $.transfer.constraints[0]: holds" in result.out


def test_the_buffer_is_small_beside_the_tolerances():
    assert 0 < PATH_BUFFER <= 0.005
