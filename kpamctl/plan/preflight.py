"""Pre-flight checks: mistakes that make a task infeasible, caught before any optimisation.

Each check either passes or raises :class:`kpamctl.errors.PreflightError` (exit 4) with a message
naming what is wrong and by how much, and a hint. They are *proofs* of infeasibility, never
guesses: a check fires only when no plan can exist, so a feasible task never stops here.

- ``start_limits``: the start configuration outside the joint limits (within 1e-9 rad of a limit it
  is clamped onto it, and the note says so);
- ``start_collision``: the start configuration penetrating the scene, the object or itself (the pair
  and the depth), or closer to the scene or the object than the planner's clearance (the swept
  check of the first segment contains the start pose, so no motion can leave it);
- ``grasp``: no grasp candidate the gripper can open around;
- ``container``: the object cannot fit the container a ``containment`` constraint names;
- ``reach``: a place target beyond the robot's reach for every grasp.

Units: metres and radians.

Why one module: the pre-flight checks run in one order on one compiled task and share its
measurements (reach sphere, container fit); the carry's start check is already its own module.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Sequence

import numpy as np

from kpamctl.errors import PreflightError
from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.object_model import ObjectModel
from kpamctl.plan.carry_start import check_carry_start
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec, TermSpec
from kpamctl.terms import TERM_TYPES

LIMIT_CLAMP = 1e-9
"""Radians (or metres): a start this close outside a joint limit is float noise, clamped onto it."""

PENETRATION_TOL = 1e-6
"""Metres: signed distances below minus this count as the start being in collision."""


class Preflight(NamedTuple):
    """The task to plan (start possibly clamped onto its limits) and notes for the report."""

    task: TaskSpec
    notes: list[str]


def _where(task: TaskSpec, path: tuple) -> str:
    """``FILE:LINE:COL: $.path`` for a spec location (the file and path alone if it cannot be read)."""
    from kpamctl.spec.yamldoc import format_path, load_yaml

    try:
        pos = load_yaml(task.file).position(path)
        return f"{task.file}:{pos.line}:{pos.column}: {format_path(path)}"
    except Exception:  # noqa: BLE001 - a location is a courtesy; the check itself stands
        return f"{task.file}: {format_path(path)}"


# ---------------------------------------------------------------------------------- start limits

def check_start_limits(task: TaskSpec, robot: RobotModel) -> Preflight:
    """The start configuration within the joint limits: clamped when within LIMIT_CLAMP outside,
    else PreflightError('start_limits') naming the joint, its limits and the excess."""
    q = np.asarray(task.start_q, dtype=float)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    if q.shape != lo.shape:
        raise PreflightError("start_limits", f"{_where(task, ('start', 'q'))}: start.q has {q.size} values; robot "
                             f"'{robot.name}' has {lo.size} joints ({', '.join(robot.joint_names)})",
                             hint="give one value per joint, in the order listed")
    below, above = lo - q, q - hi
    worst = int(np.argmax(np.maximum(below, above)))
    excess = float(max(below[worst], above[worst]))
    if excess > LIMIT_CLAMP:
        side, limit = ("lower", lo[worst]) if below[worst] > above[worst] else ("upper", hi[worst])
        name = robot.joint_names[worst]
        others = [robot.joint_names[i] for i in range(q.size) if i != worst and max(below[i], above[i]) > LIMIT_CLAMP]
        more = f" (also outside: {', '.join(others)})" if others else ""
        raise PreflightError(
            "start_limits",
            f"{_where(task, ('start', 'q', worst))}: start configuration outside the joint limits: "
            f"start.q[{worst}] = {q[worst]:.4f} rad ({np.degrees(q[worst]):.1f}°) is beyond joint {name}'s {side} limit "
            f"{limit:.4f} rad ({np.degrees(limit):.1f}°) by {excess:.4f} rad ({np.degrees(excess):.1f}°){more}",
            hint=f"set start.q[{worst}] within [{lo[worst]:.4f}, {hi[worst]:.4f}] rad (the start is the robot's current joint reading)",
            details={"joint": name, "index": worst, "value": float(q[worst]), "limit": float(limit), "excess": excess},
        )
    clamped = np.clip(q, lo, hi)
    notes = [f"start.q[{i}] = {q[i]!r} rad was {abs(q[i] - clamped[i]):.2g} rad outside joint {robot.joint_names[i]}'s limit; "
             f"clamped onto {clamped[i]!r}" for i in np.flatnonzero(clamped != q)]
    if notes:
        task = dataclasses.replace(task, start_q=clamped)
    return Preflight(task, notes)


def check_start(task: TaskSpec) -> Preflight:
    """:func:`check_start_limits` with the task's own robot: what ``plan`` runs before perception."""
    from kpamctl.plan.world import world_for

    return check_start_limits(task, world_for(task)[0])


# ---------------------------------------------------------------------------------- start collision

def check_start_collision(task: TaskSpec, robot: RobotModel, world: CollisionWorld, state: ObjectState | None,
                          need: float | None = None) -> None:
    """PreflightError('start_collision') when the start penetrates anything (pair and depth), or
    is closer to the scene or the resting object than the pair's clearance plus ``need`` metres
    (the planner's buffer): the swept check of the first segment contains the start pose, so it
    cannot hold when the start already breaks it. ``need`` None: penetration only."""
    kin = robot.kinematics()
    kin.update(task.start_q, task.start_opening)
    rows = world.query(kin, state, margin=max(task.query_margin, 0.05))
    hit = [r for r in rows if r.distance < -PENETRATION_TOL]
    if hit:
        r = min(hit, key=lambda r: r.distance)
        raise PreflightError(
            "start_collision",
            f"{_where(task, ('start', 'q'))}: the start configuration is in collision: {r.a} vs {r.b} "
            f"penetrate by {-r.distance * 1000:.1f} mm" + (f" ({len(hit)} pairs in contact)" if len(hit) > 1 else ""),
            hint="move start.q (the robot's current joint reading) or the scene object so that they do not overlap",
            details={"pair": [r.a, r.b], "depth": -r.distance, "pairs": len(hit)},
        )
    if need is None or not task.profile["collision"].get("swept", True):
        return
    close = []
    for r in rows:
        if r.a.startswith("robot/") and r.b.startswith("robot/"):
            continue  # self pairs are checked at knots only; the start knot is fixed
        required = task.required_clearance(r.a, r.b, False) + need
        if r.distance < required - task.profile["sqp"]["constraint_tolerance"]:
            close.append((r.distance - required, r, required))
    if close:
        _, r, required = min(close, key=lambda c: c[0])
        owner = r.b.split("/")[0]
        fixed = r.a in fixed_bodies(robot, world)
        if fixed:
            raise PreflightError(
                "start_collision",
                f"{r.a} is {r.distance * 1000:.1f} mm from {r.b} and no joint moves it: every configuration breaks the "
                f"{required * 1000:.1f} mm the planner keeps (clearance {task.required_clearance(r.a, r.b, False) * 1000:.1f} mm "
                f"+ {need * 1000:.1f} mm planning buffer) — the robot's base stands in or on '{owner}'",
                hint=f"move '{owner}' clear of the robot's base (the robot stands at the world origin)",
                details={"pair": [r.a, r.b], "distance": r.distance, "required": required, "fixed": True},
            )
        lower = r.distance - need
        raise PreflightError(
            "start_collision",
            f"{_where(task, ('start', 'q'))}: the start configuration is {r.distance * 1000:.1f} mm from contact "
            f"({r.a} vs {r.b}), closer than the {required * 1000:.1f} mm the planner keeps "
            f"(clearance {task.required_clearance(r.a, r.b, False) * 1000:.1f} mm + {need * 1000:.1f} mm planning buffer); "
            "the motion out of it cannot be clear",
            hint=f"move start.q away from '{owner}'" + (f", or lower clearance.min_distance to at most {lower:.4f} m" if lower > 0 else ""),
            details={"pair": [r.a, r.b], "distance": r.distance, "required": required, "fixed": False},
        )


def fixed_bodies(robot: RobotModel, world: CollisionWorld) -> set[str]:
    """Labels of the robot's collision bodies that no joint moves (the base)."""
    rng = np.random.default_rng(0)
    kin = robot.kinematics()
    poses = []
    for q in [np.zeros(robot.nq)] + [rng.uniform(robot.lower, robot.upper) for _ in range(3)]:
        kin.update(q, jacobians=False)
        poses.append(kin.piece_poses())
    moved = np.ptp(np.array(poses), axis=0).reshape(len(poses[0]), -1).max(axis=1)
    return {f"robot/{b.name}" for b, m in zip(world.robot_bodies, moved) if m < 1e-12}


# ---------------------------------------------------------------------------------- grasps

def check_grasps(grasps: Sequence, obj: ObjectModel, robot: RobotModel) -> list:
    """The candidates whose open width the gripper reaches; PreflightError('grasp') if none."""
    usable = [g for g in grasps if g.open_width <= robot.max_opening + 1e-9]
    if usable:
        return usable
    pts = np.vstack([p.hull_vertices for p in obj.pieces])
    top = pts[pts[:, 2] >= pts[:, 2].max() - 0.02]
    across = np.ptp(top[:, :2], axis=0)
    wide = "" if not len(grasps) else f"; {len(grasps)} candidate(s) need more than the {robot.max_opening * 1000:.0f} mm opening"
    raise PreflightError(
        "grasp",
        f"no grasp candidate the gripper can open around: the {robot.name} gripper opens {robot.max_opening * 1000:.0f} mm, "
        f"and neither a wall or rim near the top of the {obj.category} ({across[0] * 1000:.0f} × {across[1] * 1000:.0f} mm across) "
        f"thin enough to straddle nor a side narrow enough to grip across leaves room for both fingers{wide}",
        hint="use an object with a graspable rim, wall or narrow side, give grasps in the object file, "
             "or a robot whose gripper opens wider",
        details={"max_opening": robot.max_opening, "top_extent": across.tolist(), "candidates": len(grasps)},
    )


# ---------------------------------------------------------------------------------- container fit

class Fit(NamedTuple):
    """How the object fits a container's opening: ``excess`` (m) the object is wider than the
    opening leaves (positive: does not fit; negative: room to spare), the yaw (rad) of the best
    fit, whether the object is held upright, and ``slack`` (m) the check allows for what it
    does not model (tilt within the axis tolerance, or sampled directions)."""

    excess: float
    yaw: float
    upright: bool
    slack: float
    needed: tuple[float, float]
    opening: tuple[float, float]


def _upright_axis(task: TaskSpec, z_container: np.ndarray, obj: ObjectModel) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(object axis, its base point, tolerance rad) of a keypoint axis alignment holding the
    object's axis along the container's vertical, if the spec has one."""
    for t in task.constraints:
        held = TERM_TYPES[t.type].keypoint_axis(t.params)
        if held is None:
            continue
        target = held.target
        a, b = obj.keypoints.get(held.start), obj.keypoints.get(held.end)
        if a is None or b is None or np.linalg.norm(b - a) < 1e-6:
            continue
        if abs(float(target @ z_container)) > np.cos(np.radians(1.0)):
            axis = (b - a) / np.linalg.norm(b - a) * np.sign(float(target @ z_container))
            return axis, a, held.tolerance
    return None


def _rotation_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` onto unit vector ``b``."""
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-12:
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2 * np.outer(p, p) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def container_fit(task: TaskSpec, term: TermSpec, points: np.ndarray, obj: ObjectModel) -> Fit:
    """How the object's hull ``points`` (world, m) fit the opening of the container ``term``
    (a containment constraint) names, keeping the larger of the term's margin and the clearance
    the object needs from the container at the place from each wall."""
    cont = task.scene[term.params["container"]]
    lo, hi = cont.kind.inner_box()
    R_c = cont.T_world_object[:3, :3]
    gap = max(float(term.params.get("margin", 0.0)), task.required_clearance("object/", f"{cont.name}/", True))
    opening = (float(hi[0] - lo[0]) - 2 * gap, float(hi[1] - lo[1]) - 2 * gap)
    upright = _upright_axis(task, R_c[:, 2], obj)
    if upright is not None:
        axis, base, tol = upright
        local = (points - base) @ (R_c.T @ _rotation_onto(axis, R_c[:, 2])).T  # upright, container axes
        xy = local[:, :2]
        height = float(np.ptp(local[:, 2]))
        slack = height * np.sin(tol) + 1e-6
        best = (np.inf, 0.0, (0.0, 0.0))
        for yaw in np.radians(np.arange(0.0, 180.0, 0.5)):
            c, s = np.cos(yaw), np.sin(yaw)
            w = np.ptp(xy @ np.array([[c, -s], [s, c]]), axis=0)
            e = max(w[0] - opening[0], w[1] - opening[1])
            if e < best[0]:
                best = (float(e), float(yaw), (float(w[0]), float(w[1])))
        return Fit(best[0], best[1], True, slack, best[2], opening)
    # free orientation: the object's narrowest width must pass the narrower side of the opening
    n = 2000
    k = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - k / n), np.pi * (1 + 5 ** 0.5) * k  # upper hemisphere suffices for widths
    dirs = np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])
    widths = np.ptp(points @ dirs.T, axis=0)
    diameter = float(np.linalg.norm(np.ptp(points, axis=0)))
    slack = diameter * np.sin(np.sqrt(4 * np.pi / n)) + 1e-6  # the sampled minimum overestimates by at most this
    w = float(widths.min())
    e = w - min(opening)
    return Fit(e, 0.0, False, slack, (w, w), opening)


def check_container(task: TaskSpec, obj: ObjectModel, points: np.ndarray) -> None:
    """PreflightError('container') when a containment constraint's container cannot take the
    object in any orientation the spec allows."""
    for t in task.constraints:
        name = TERM_TYPES[t.type].container(t.params)
        if name is None:
            continue
        fit = container_fit(task, t, points, obj)
        if fit.excess <= fit.slack:
            continue
        label = t.params.get("name") or f"{t.type} {t.where}"
        how = (f"upright it needs {fit.needed[0] * 1000:.0f} × {fit.needed[1] * 1000:.0f} mm at its best yaw"
               if fit.upright else f"its narrowest width is {fit.needed[0] * 1000:.0f} mm")
        raise PreflightError(
            "container",
            f"the {obj.category} is wider than the container opening by {fit.excess * 1000:.0f} mm "
            f"(violated: {label}): {how}; '{name}' leaves {fit.opening[0] * 1000:.0f} × {fit.opening[1] * 1000:.0f} mm "
            f"inside its walls after keeping {((task.scene[name].kind.inner_box()[1][0] - task.scene[name].kind.inner_box()[0][0]) - fit.opening[0]) * 500:.0f} mm from each",
            hint=f"use a container at least {fit.excess * 1000:.0f} mm wider inside, or lower the containment margin "
                 f"/ the clearance to '{name}'",
            term=label,
            details={"excess": fit.excess, "needed": list(fit.needed), "opening": list(fit.opening), "upright": fit.upright},
        )


# ---------------------------------------------------------------------------------- reach

class Reach(NamedTuple):
    """A sphere no tool-frame position leaves: centre (world, m) and radius (m)."""

    centre: np.ndarray
    radius: float


def reach_sphere(robot: RobotModel) -> Reach:
    """Centre: the deepest joint origin that no joint moves (on every earlier joint's axis);
    radius: the sum of the distances between consecutive joint origins from there to the tool
    frame (a revolute joint keeps the distance from its origin to the next; a prismatic one adds its
    travel)."""
    import pinocchio as pin

    m = robot.pinocchio_model
    joints = [m.getJointId(n) for n in robot.joint_names]
    frames = [m.getFrameId(n, pin.FrameType.JOINT) for n in robot.joint_names]  # placed at their joints
    rng = np.random.default_rng(0)
    samples = [np.zeros(robot.nq)] + [rng.uniform(robot.lower, robot.upper) for _ in range(6)]
    kin = robot.kinematics()
    per_sample, tool = [], None
    for q in samples:
        kin.update(q, jacobians=False)
        per_sample.append(np.array([kin.frame_position(f) for f in frames]))
        tool = kin.frame_position(robot.ee_frame_id) if tool is None else tool
    origins = np.array(per_sample)
    fixed = [i for i in range(len(frames)) if np.ptp(origins[:, i], axis=0).max() < 1e-9]
    first = max(fixed) if fixed else 0
    chain = np.concatenate([origins[0, first:], np.asarray(tool)[None]])
    radius = float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())
    for i in range(first, len(joints)):
        if m.joints[joints[i]].shortname().removeprefix("JointModel").startswith("P"):  # prismatic: adds its travel
            radius += float(max(abs(robot.lower[i]), abs(robot.upper[i])))
    return Reach(origins[0, first].copy(), radius)


def _place_targets(task: TaskSpec) -> list[tuple[str, str, np.ndarray, float]]:
    """(term label, keypoint, world target (m), tolerance (m)) of each constraint that puts a
    keypoint at a world point (:meth:`kpamctl.terms.base.TermType.keypoint_target`)."""
    out = []
    for t in task.constraints:
        term = TERM_TYPES[t.type](t, task)
        at = term.keypoint_target()
        if at is not None:
            out.append((term.label, at.keypoint, at.target, at.radius))
    return out


def check_reach(task: TaskSpec, robot: RobotModel, obj: ObjectModel, grasps: Sequence) -> None:
    """PreflightError('reach') when a point-to-point target is farther from the reach sphere than
    its keypoint can be from the tool frame under any grasp candidate (plus the tolerance)."""
    if not grasps:
        return
    reach = reach_sphere(robot)
    tools = np.array([np.asarray(g.T_world_ee)[:3, 3] for g in grasps])
    for label, kp, target, tol in _place_targets(task):
        if kp not in obj.keypoints:
            continue
        lever = float(np.linalg.norm(tools - obj.keypoints[kp], axis=1).max())
        dist = float(np.linalg.norm(target - reach.centre))
        excess = dist - reach.radius - lever - tol
        if excess > 0:
            raise PreflightError(
                "reach",
                f"the place target of keypoint {kp} ({label}) is {excess:.3f} m beyond the robot's reach: it lies "
                f"{dist:.3f} m from the {robot.name}'s shoulder at {np.round(reach.centre, 3).tolist()}, the tool frame reaches "
                f"at most {reach.radius:.3f} m from it and the keypoint is at most {lever:.3f} m from the tool frame under any grasp",
                hint=f"move the target (or the scene object it is anchored to) at least {excess:.3f} m towards the robot",
                term=label,
                details={"keypoint": kp, "excess": excess, "target": target.tolist(), "distance": dist,
                         "reach": reach.radius, "lever": lever},
            )


# ---------------------------------------------------------------------------------- all of them

def run_preflight(task: TaskSpec, obj: ObjectModel, robot: RobotModel, world: CollisionWorld, state: ObjectState,
                  grasps: Sequence, points: np.ndarray, buffer: float) -> Preflight:
    """Every check in order (limits, start collision, grasps, container, the carry's start, reach); the task to plan
    and the notes, or PreflightError. ``state``: the resting object as the planner sees it;
    ``points``: its hull vertices (world, m); ``buffer``: the planner's clearance buffer (m)."""
    checked = check_start_limits(task, robot)
    task = checked.task
    check_start_collision(task, robot, world, state, need=buffer)
    check_grasps(grasps, obj, robot)
    check_container(task, obj, points)
    check_carry_start(task, obj, points, grasps)
    check_reach(task, robot, obj, grasps)
    return checked
