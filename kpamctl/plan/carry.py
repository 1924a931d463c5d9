"""The carry's loads at the timed trajectory and the grip force for them: the path retimed more
slowly while the grip cannot hold them twice over (kpamctl.grasp.hold)."""

from __future__ import annotations


import numpy as np

from kpamctl.object_model import ObjectModel
from kpamctl.plan.problem import TrajectoryProblem
from kpamctl.plan.timing import SPEED_SCALE, time_path
from kpamctl.robot.model import RobotModel


def held_timing(robot: RobotModel, problem: TrajectoryProblem, path: np.ndarray, dwell: dict[int, float],
                obj: ObjectModel, timed):
    """(timing, carry load, slow-down) for the path: ``timed`` (the path timed at full speed) and
    its load when the grip holds it (or the object has no mass model), else the path retimed
    CARRY_SLOWDOWNS times slower in turn until it does; the slowest when none does (the load then
    says it does not hold). The slow-down is 1.0 when none was needed."""
    load = _carry_load(robot, problem, timed, obj, path)
    used = 1.0
    for slower in CARRY_SLOWDOWNS:  # the grip cannot hold the carry's accelerations: move more slowly
        if load is None or load.holds:
            break
        timed = time_path(path, robot.velocity_limits, dwell=dwell, speed_scale=SPEED_SCALE / slower)
        load, used = _carry_load(robot, problem, timed, obj, path), slower
    return timed, load, used


def _carry_load(robot: RobotModel, problem: TrajectoryProblem, timed, obj: ObjectModel, path: np.ndarray):
    """The loads of the timed carry (grasp to place) on the grasp, with the grip force that holds
    them (:func:`kpamctl.grasp.hold.carry_load`); None when the object has no material grid or its
    category no mass."""
    from kpamctl.category import CATEGORIES
    from kpamctl.grasp.hand import Hand
    from kpamctl.grasp.hold import carry_load, mass_properties

    if obj.occupancy is None or not obj.occupancy.occupancy.any() or obj.category not in CATEGORIES:
        return None
    L = problem.layout
    stops = sorted({0, L.grasp, L.place, len(path) - 1})
    index = stops.index(L.grasp)
    if index >= len(timed.stretches) or timed.stretches[index].spline is None:
        return None
    _t, q, qd, qdd = timed.stretches[index].sample(CARRY_SAMPLES_PER_INTERVAL)
    body = mass_properties(obj.occupancy, CATEGORIES[obj.category].mass_kg)
    hand = Hand(robot)  # the robot's own pads and grip forces
    return carry_load(robot.ee_pose, q, qd, qdd, body, robot.ee_pose(path[L.grasp]), hand.pad_physics(),
                      lowest=hand.default_grip_force, highest=hand.max_grip_force)


CARRY_SLOWDOWNS = (1.5, 2.0, 3.0)
"""Times slower the whole trajectory is retimed, in turn, while the grip cannot hold the carry's
loads twice over at the gripper's rated force (the joint speed and acceleration limits scaled by
the inverse): gravity's share stays, the motion's shrinks."""
CARRY_SAMPLES_PER_INTERVAL = 2
"""Instants per TOPP-RA grid interval at which the carry's loads are evaluated (its two ends included)."""
