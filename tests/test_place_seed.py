"""The place seed and the grasp twins: where the planner starts its place solve, and what it does
when a grasp leaves no initial path."""

from __future__ import annotations

import numpy as np
import pytest

import kpamctl.plan.planner as planner_module
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.object_model import ObjectModel
from kpamctl.plan.place import refined_seeds
from kpamctl.grasp.hand import FLIP_ABOUT_APPROACH
from kpamctl.plan.planner import plan
from kpamctl.spec.validate import load_task
from kpamctl.transforms import make_transform
from tests.conftest import REPO
from tests.test_planner import mug_object


def _shoe_box():
    """A 26 × 9 × 9 cm box with a shoe's keypoints, long along x, on the table at (0.6, -0.2)."""
    lo, hi = np.array([0.47, -0.245, 0.0]), np.array([0.73, -0.155, 0.09])
    keypoints = {"toe": np.array([0.47, -0.2, 0.01]), "heel_bottom": np.array([0.73, -0.2, 0.0]),
                 "heel_top": np.array([0.72, -0.2, 0.08]), "tongue": np.array([0.55, -0.2, 0.08])}
    piece = ConvexPiece.from_box(lo, hi, name="shoe")
    return keypoints, piece.hull_vertices


def test_the_place_seed_sits_in_the_middle_of_the_support_band_on_the_board():
    task = load_task(REPO / "specs" / "shoe_on_shelf.yaml")
    keypoints, hull = _shoe_box()
    T_grasp = make_transform(np.diag([1.0, -1.0, -1.0]), [0.70, -0.2, 0.06])  # top-down at the heel
    seeds = refined_seeds(task, keypoints, hull, T_grasp)
    assert seeds and seeds[0].keypoints_hold
    X = seeds[0].T_world_ee @ np.linalg.inv(T_grasp)  # the object's motion to the place
    placed = hull @ X[:3, :3].T + X[:3, 3]
    board = task.scene["shelf"].anchor("board_center")[:3, 3]
    tolerance = task.constraints[0].params["tolerance"]
    assert placed[:, 2].min() - board[2] == pytest.approx(tolerance / 2, abs=1e-6)
    # on the board (x 0.46–0.78, y 0.13–0.63), heel to toe along +y
    assert placed[:, 0].min() > 0.46 and placed[:, 0].max() < 0.78
    assert placed[:, 1].min() > 0.13 and placed[:, 1].max() < 0.63
    toe, heel = (X[:3, :3] @ keypoints[k] + X[:3, 3] for k in ("toe", "heel_bottom"))
    assert toe[1] - heel[1] > 0.25


def test_the_planner_turns_to_the_twin_grasp_when_the_first_leaves_no_initial_path(monkeypatch):
    task = load_task(REPO / "specs" / "mug_in_box.yaml")
    obj = mug_object()
    first = plan(task, obj)
    assert first.report.status == "success"
    T_first = np.linalg.inv(first.trajectory.T_ee_object)  # the grasp it used, as T_object_ee
    real = planner_module.initial_path

    def refuse_the_first(problem, q_place):
        if np.allclose(problem.grasp.T_world_ee, T_first, atol=1e-9):
            return None
        return real(problem, q_place)

    monkeypatch.setattr(planner_module, "initial_path", refuse_the_first)
    second = plan(task, obj)
    assert second.report.status == "success", second.report.message
    T_second = np.linalg.inv(second.trajectory.T_ee_object)
    np.testing.assert_allclose(T_second, T_first @ FLIP_ABOUT_APPROACH, atol=1e-9)
    assert second.report.grasps_tried == 1
