"""Which grasps the planner tries, in which order: rim grasps for the categories grasped by their
rim, else antipodal grasps that hold the object (its centre of mass from the completed shape's
material), each turned to its finger-swapped twin when that needs less joint motion, ranked by
the open hand's room (docs/grasping.md)."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import PreflightError
from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.geometry.voxels import cap_cavities
from kpamctl.grasp.hand import FLIP_ABOUT_APPROACH
from kpamctl.grasp.topdown import FingerColumns, GraspCandidate, topdown_grasps
from kpamctl.object_model import ObjectModel
from kpamctl.plan.problem import HAND_OBJECT_MIN, planning_clearance
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec


def grasp_candidates(obj: ObjectModel, robot: RobotModel, task: TaskSpec | None = None,
                     world: CollisionWorld | None = None) -> list[GraspCandidate]:
    """Grasps from the object file if it has some; else, for a top-down approach to an object
    whose category is grasped by the rim (``Category.rim_grasp``), rim grasps on its occupancy; else (or when none is found)
    antipodal grasps across its envelope, honouring the spec's ``grasp.approach``, clear of the
    scene by the planning clearance and reachable from the start (docs/grasping.md)."""
    from kpamctl.grasp.antipodal import antipodal_grasps
    from kpamctl.grasp.hand import Hand
    from kpamctl.grasp.hold import GRIP_SAFETY, mass_properties
    from kpamctl.grasp.surface import grid_surface

    if obj.grasps:
        return [GraspCandidate(np.asarray(T), 0.02, robot.max_opening, 0.0) for T in obj.grasps]
    if obj.occupancy is None:
        return []
    approach = task.grasp_approach if task is not None else "top_down"
    category = CATEGORIES.get(obj.category)
    if approach == "top_down" and category is not None and category.rim_grasp:
        avoid = obj.keypoints.get(category.rim_avoid) if category.rim_avoid else None
        rim = topdown_grasps(obj.occupancy, max_opening=robot.max_opening, avoid=avoid, fingers=FingerColumns.of(Hand(robot)),
                             observed=obj.observed_points, axis=obj.keypoints.get(category.rim_axis) if category.rim_axis else None)
        if rim:
            return rim
    # across the body, not into cavities: the envelope (perception's, or the occupancy capped)
    solid = (obj.grasp_geometry if obj.grasp_geometry is not None
             else obj.envelope if obj.envelope is not None else cap_cavities(obj.occupancy))
    mass = CATEGORIES[obj.category].mass_kg if obj.category in CATEGORIES else None
    # the centre of mass of the completed shape's material (its walls, not the capped envelope)
    com = mass_properties(obj.occupancy, 1.0).com if obj.occupancy.occupancy.any() else None
    avoid_direction = _avoid_direction(obj, category, com)

    def sample(hold_mass: float | None) -> list[GraspCandidate]:
        return antipodal_grasps(
            solid, Hand(robot), surface=grid_surface(solid), approach=approach,
            pregrasp_offset=task.pregrasp_offset if task is not None else 0.10,
            scene=world.static if world is not None else (),
            clearance=(lambda body: planning_clearance(task, "robot/hand", f"{body.owner}/{body.name}", False)) if task is not None else 0.0,
            q_ref=np.asarray(task.start_q) if task is not None else None, sole_top_z=obj.sole_top_z, mass=hold_mass,
            com=com, avoid_direction=avoid_direction)

    held = sample(mass)
    if not held and mass is not None and sample(None):
        hand = Hand(robot)  # the gripper's own force and pads
        force, pad = hand.max_grip_force, hand.pad_physics()
        raise PreflightError(
            "hold",
            f"no grasp holds the {obj.category}: every grasp the gripper can make leaves gravity's torque about its "
            f"closing axis above what the pads hold at the gripper's {force:g} N (with a safety factor of {GRIP_SAFETY:g})",
            hint="allow other approaches (grasp.approach: any) so the fingers can close nearer the centre of mass",
            details={"mass_kg": mass, "grip_force_n": force,
                     "torque_capacity_nm": pad.torsion_capacity(force), "safety": GRIP_SAFETY})
    return held


def _avoid_direction(obj: ObjectModel, category, com: np.ndarray | None) -> np.ndarray | None:
    """The horizontal unit direction (world) from the object's axis (its ``rim_axis`` keypoint,
    else ``com``) to the keypoint its body grasps keep off (``Category.body_grasp_avoid``), or None
    when the category names none, the object lacks it, or it lies on the axis."""
    name = category.body_grasp_avoid if category is not None else None
    if name is None or name not in obj.keypoints:
        return None
    axis_point = obj.keypoints.get(category.rim_axis) if category.rim_axis else None
    origin = axis_point if axis_point is not None else com
    if origin is None:
        return None
    d = np.asarray(obj.keypoints[name], float) - np.asarray(origin, float)
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-6 else None


def reachable_grasp(robot: RobotModel, cand: GraspCandidate, q_start: np.ndarray | None) -> tuple[GraspCandidate, np.ndarray] | None:
    """The candidate, or its finger-swapped twin (:data:`FLIP_ABOUT_APPROACH`), whichever IK
    reaches with the least joint turn from ``q_start`` (rad, largest joint), with its IK
    configuration; None when neither is reachable. Seeds: ``q_start``, then the joint ranges'
    middle. The turn matters: the last joint turning half a revolution from the start to the
    pregrasp leaves the SQP no feasible step within the per-segment joint limit."""
    mid = np.asarray(robot.lower + robot.upper) / 2
    seeds = [mid] if q_start is None else [np.asarray(q_start, float), mid]
    best = None
    for T in (cand.T_world_ee, cand.T_world_ee @ FLIP_ABOUT_APPROACH):
        for q0 in seeds:
            ik = solve_ik(robot, T, q0, max_iterations=60)
            if ik.success:
                turn = float(np.abs(ik.q - seeds[0]).max())
                if best is None or turn < best[0]:
                    best = (turn, T, ik.q)
                break
    if best is None:
        return None
    return dataclasses.replace(cand, T_world_ee=best[1]), best[2]


def rank_by_finger_room(grasps: list[GraspCandidate], robot: RobotModel, world: CollisionWorld, bodies,
                        enough: int = 3, q_start: np.ndarray | None = None,
                        arm_clearance: Callable[[str, str], float] | None = None) -> list[tuple[GraspCandidate, float]]:
    """Candidates with the room (m) between the open hand and the object at the grasp pose, those
    with at least HAND_OBJECT_MIN first (in their own order), then the rest by room; unreachable
    grasps are dropped, and each is turned to its finger-swapped twin when that needs less joint
    motion from ``q_start`` (:func:`reachable_grasp`). Stops once ``enough`` roomy ones are found.
    ``arm_clearance`` (labels → m, e.g. ``TaskSpec.required_clearance`` near the place): grasps
    whose IK solution brings an arm link (not the hand, which the sampler keeps clear) closer than
    that to the scene come last, by room — a side grasp low on a short object puts the wrist into
    the table; the trajectory optimisation may still move the elbow clear, so they are kept."""
    kin = robot.kinematics()
    obj = ObjectState(tuple(bodies))
    roomy: list[tuple[GraspCandidate, float]] = []
    tight: list[tuple[GraspCandidate, float]] = []
    blocked: list[tuple[GraspCandidate, float]] = []
    for cand in grasps:
        found = reachable_grasp(robot, cand, q_start)
        if found is None:
            continue
        cand, q = found
        if any(np.allclose(cand.T_world_ee, kept.T_world_ee, atol=1e-9) for kept, _ in (*roomy, *tight, *blocked)):
            continue  # both turns of one grasp were candidates: keep the one chosen once
        kin.update(q, cand.open_width)
        rows = world.query(kin, obj, margin=0.05)
        room = min((r.distance for r in rows if r.a in world.hand_labels and r.b.startswith("object/")), default=0.05)
        arm_hits = arm_clearance is not None and any(
            r.distance < arm_clearance(r.a, r.b) for r in rows
            if r.a not in world.hand_labels and not r.b.startswith(("object/", "robot/")))
        (blocked if arm_hits else roomy if room >= HAND_OBJECT_MIN else tight).append((cand, room))
        if len(roomy) >= enough:
            break
    return roomy + sorted(tight, key=lambda cr: -cr[1]) + sorted(blocked, key=lambda cr: -cr[1])
