"""The robot and collision world a task plans in, built from its spec.

Built for each plan (loading the robot and the scene's Coal shapes takes a few milliseconds), not
kept in a module-wide cache: a caller that plans many objects in one scene may hold the result and
pass it on (``plan(…, planning_world=…)``).
"""

from __future__ import annotations

from typing import NamedTuple

from kpamctl.geometry.distance import CollisionWorld
from kpamctl.geometry.scene_bodies import scene_bodies
from kpamctl.robot.model import RobotModel, load_robot
from kpamctl.spec.model import TaskSpec


class PlanningWorld(NamedTuple):
    """A task's robot and its collision world (the robot against the spec's scene)."""

    robot: RobotModel
    world: CollisionWorld


def world_for(task: TaskSpec) -> PlanningWorld:
    """The robot the spec names and its collision world in the spec's scene."""
    robot = load_robot(task.robot)
    return PlanningWorld(robot, CollisionWorld(robot, scene_bodies(task)))
