"""Place-aware grasp screening: before any trajectory is optimised, does a grasp leave the hand
room at the place it implies?

A grasp fixes where the hand is on the object, so the place pose fixes where the hand ends up:
a mug taken from the side near its rim and turned over onto a board brings the fingers down onto
the board. For each grasp the refined place seeds whose keypoint constraints hold are solved by IK
and the hand's clearance to the scene is queried there (one exact distance query per seed, no
optimisation); the grasp's margin is the best seed's smallest hand–scene distance less the
clearance the place needs. The planner reorders its grasps by it only when its first choice
leaves no room (``plan.planner``), so tasks whose first grasp places keep their plans.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.plan.place import refined_seeds
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec

SCREEN_SEEDS = 8
"""Place seeds tried per grasp (the keypoint-holding ones, best first)."""
SCREEN_MARGIN_M = 0.05
"""Distances are queried within this much of the required clearance (m); farther is room enough."""


class PlaceRoom(NamedTuple):
    """A grasp's hand room at its best place seed: the margin (m; negative: the hand would be that
    far inside the clearance, −inf: no seed reachable) and how many seeds IK reached."""

    margin: float
    reachable: int


def place_room(task: TaskSpec, robot: RobotModel, world: CollisionWorld, T_world_grasp: np.ndarray, width: float,
               bodies, keypoints: dict[str, np.ndarray], hull: np.ndarray, q_ref: np.ndarray) -> PlaceRoom:
    """The hand's room at the place ``T_world_grasp`` implies (closed to ``width`` m)."""
    seeds = [s for s in refined_seeds(task, keypoints, hull, T_world_grasp) if s.keypoints_hold][:SCREEN_SEEDS]
    obj = ObjectState(tuple(bodies), T_ee_object=np.linalg.inv(T_world_grasp), hand_contact=True)
    kin = robot.kinematics()
    best, reached = -np.inf, 0
    for seed in seeds:
        ik = solve_ik(robot, seed.T_world_ee, q_ref, max_iterations=100)
        if not ik.success:
            continue
        reached += 1
        kin.update(ik.q, width, jacobians=True)
        rows = world.query(kin, obj, margin=task.min_clearance + SCREEN_MARGIN_M)
        hand = [r.distance - task.required_clearance(r.a, r.b, True) for r in rows
                if r.a in world.hand_labels and not r.b.startswith("object/")]
        best = max(best, min(hand, default=SCREEN_MARGIN_M))
    return PlaceRoom(float(best), reached)
