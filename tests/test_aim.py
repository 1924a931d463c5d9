"""Aim costs: each place constraint with a centre pulls towards it, equally hard whatever its units."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kpamctl.plan.aim import DEFAULT_AIM_COST, aim_terms
from kpamctl.plan.planner import plan
from kpamctl.robot.model import RobotModel
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"


def test_aim_terms_cost_the_profile_value_on_each_tolerance_edge():
    task = load_task(SPEC)
    aims = aim_terms(task)
    # point_to_point (5 mm ball) and keypoint_axis_alignment (5°); containment has no centre
    assert sorted(t.term.type for t in aims) == ["keypoint_axis_alignment", "point_to_point"]
    p2p = next(t for t in aims if t.term.type == "point_to_point")
    axis = next(t for t in aims if t.term.type == "keypoint_axis_alignment")
    assert p2p.is_cost and p2p.weight * 0.005 ** 2 == pytest.approx(DEFAULT_AIM_COST)
    assert axis.weight * (1 - np.cos(np.radians(5.0))) == pytest.approx(DEFAULT_AIM_COST)
    assert all(t.label.startswith("aim ") for t in aims)


def test_aim_cost_zero_turns_it_off():
    task = load_task(SPEC)
    profile = {**task.profile, "sqp": {**task.profile["sqp"], "aim_cost": 0.0}}
    assert aim_terms(dataclasses.replace(task, profile=profile)) == []


def _place_offset(task, result) -> np.ndarray:
    """The carried bottom_center at the place knot minus its target (m)."""
    robot = RobotModel.builtin("iiwa14_wsg50")
    kin = robot.kinematics()
    place = [k for k in result.trajectory.knots if k.phase == "place"][-1]
    kin.update(place.q, place.gripper)
    T = kin.frame_pose(robot.ee_frame_id) @ result.trajectory.T_ee_object
    p = T[:3, :3] @ result.trajectory.keypoints["bottom_center"] + T[:3, 3]
    return p - task.resolve_point("container.floor_center", [0, 0, 0.015])


@pytest.fixture(scope="module")
def perceived_mug(tmp_path_factory):
    """Test seed 2000005's mug as perception sees it: without aim costs its plan stopped on a
    corner of the tolerance cube (2.2 mm off on every axis) and the true bottom, 2.3 mm from the
    perceived one, missed the 5 mm ball (kpamctl eval, before aim costs existed)."""
    from kpamctl.object_model import from_perception
    from kpamctl.perception.perceive import perceive
    from kpamctl.synth import synth_frame

    task = load_task(SPEC)
    res = synth_frame(SPEC, 2_000_005, tmp_path_factory.mktemp("aim") / "f.npz")
    return task, from_perception(perceive(res.frame_path, "mug", workspace=task.workspace))


def test_the_place_pose_lands_in_the_middle_of_the_tolerance(perceived_mug):
    task, obj = perceived_mug
    aimed = plan(task, obj)
    assert aimed.report.status == "success", aimed.report.message
    assert np.linalg.norm(_place_offset(task, aimed)) < 0.0015  # of a 5 mm ball
    # and on a truth-built mug too
    aimed = plan(task, mug_object())
    assert np.linalg.norm(_place_offset(task, aimed)) < 0.0015
