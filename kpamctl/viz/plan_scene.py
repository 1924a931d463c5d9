"""What a picture of a plan shows, computed from the trajectory file alone.

:func:`plan_scene` reads the spec and the object embedded in a trajectory (``kpamctl.plan.embed``)
and poses everything at every knot: the scene (its primitives as drawn and its convex collision
pieces), the robot (its URDF's visual meshes where it has them, else its convex collision pieces,
by forward kinematics: :mod:`kpamctl.viz.robot_visual`), the object (completed
surface, the pieces the robot is checked against, the envelope the scene is checked against) at
rest, carried by ``T_world_ee(q)·T_ee_object`` and placed, its keypoints, the place terms'
targets, the grasp frame, and the witness points of the minimum clearance (Coal, at the knot the
report names). The HTML page and the PNG both draw a :class:`PlanScene`. World frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kpamctl.errors import InputError
from kpamctl.plan.embed import spec_for
from kpamctl.plan.trajectory import Trajectory
from kpamctl.spec.model import TaskSpec
from kpamctl.viz.meshes import TriMesh, decimated, merged, primitive_mesh, shape_mesh, transformed, voxel_surface

MAX_SURFACE_TRIANGLES = 12_000
"""The object's surface is decimated to this many triangles (a fine 32³ mug has ~32 000; the
browser redraws them at every knot)."""


class NamedMesh(NamedTuple):
    """A scene object's mesh (world, m), its spec name and its kind (``box``, ``container``, …)."""

    name: str
    kind: str
    mesh: TriMesh


class MovingMesh(NamedTuple):
    """Rigid parts moving over the knots: ``local`` (V×3, m) each vertex in its part's frame,
    ``part`` (V,) its part, ``poses`` (T×P×4×4) each part's world pose at each knot, and the
    triangles (F×3) over all vertices."""

    local: np.ndarray
    part: np.ndarray
    poses: np.ndarray
    triangles: np.ndarray

    def at(self, k: int) -> TriMesh:
        """The mesh at knot ``k`` (world, m)."""
        T = self.poses[k][self.part]
        return TriMesh(np.einsum("vij,vj->vi", T[:, :3, :3], self.local) + T[:, :3, 3], self.triangles)

    @property
    def frames(self) -> np.ndarray:
        """World vertices at every knot (T×V×3, m)."""
        return np.array([self.at(k).vertices for k in range(len(self.poses))]).reshape(len(self.poses), -1, 3)


class Target(NamedTuple):
    """A place term's target point (m, world) for one keypoint."""

    label: str
    keypoint: str
    point: np.ndarray


class Clearance(NamedTuple):
    """The closest pair the report names: signed distance (m), bodies, knot and witness points."""

    distance: float
    a: str
    b: str
    knot: int
    point_a: np.ndarray
    point_b: np.ndarray


@dataclass
class PlanScene:
    """Everything a plan picture draws, posed per knot (world frame, metres, seconds)."""

    task: str
    status: str
    times: np.ndarray
    phases: list[str]
    scene_solids: list[NamedMesh]
    scene_pieces: TriMesh
    arm: MovingMesh
    hand: MovingMesh
    object_surface: MovingMesh
    object_pieces: MovingMesh
    object_envelope: MovingMesh
    keypoints_local: dict[str, np.ndarray]
    """name → (3,) position in the object's frame (the world where perception saw it)."""
    object_poses: np.ndarray
    """World pose of the object at each knot (T×4×4)."""
    targets: list[Target] = field(default_factory=list)
    grasp_knot: int | None = None
    T_world_grasp: np.ndarray | None = None
    """Tool frame (4×4) at the knot where the gripper has closed on the object."""
    place_knot: int | None = None
    clearance: Clearance | None = None
    observed_points: np.ndarray | None = None
    """The observed (segmented) object points of the RGBD frame, when the plan came from one."""

    @property
    def n_knots(self) -> int:
        return len(self.times)

    @property
    def keypoints(self) -> dict[str, np.ndarray]:
        """name → (T×3) world position at each knot (m)."""
        P = self.object_poses
        return {n: P[:, :3, :3] @ np.asarray(p, float) + P[:, :3, 3] for n, p in self.keypoints_local.items()}

    def bounds(self, scene: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """World box (lo, hi) around the robot and the object at every knot, the targets and —
        with ``scene`` — the scene objects."""
        pts = [self.arm.frames.reshape(-1, 3), self.hand.frames.reshape(-1, 3), self.object_surface.frames.reshape(-1, 3),
               np.array([t.point for t in self.targets]).reshape(-1, 3)]
        if scene:
            pts += [m.mesh.vertices for m in self.scene_solids]
        allp = np.vstack([p for p in pts if len(p)])
        return allp.min(axis=0), allp.max(axis=0)

    def focus(self) -> np.ndarray:
        """Where the close-up looks (m): halfway between the object where it was picked and where
        it was placed (the hand's when there is no object)."""
        moving = self.object_surface if len(self.object_surface.local) else self.hand
        ends = [0, self.place_knot if self.place_knot is not None else self.n_knots - 1]
        centres = [(lambda v: (v.min(axis=0) + v.max(axis=0)) / 2)(moving.at(k).vertices) for k in ends]
        return (centres[0] + centres[1]) / 2

    def work_bounds(self, margin: float = 0.08) -> tuple[np.ndarray, np.ndarray]:
        """The box worth looking at (m): the robot and object over the plan, ``margin`` around, down
        to the top of the scene below them (a large table is cut at its edges, not its thickness)."""
        lo, hi = self.bounds(scene=False)
        lo, hi = lo - margin, hi + margin
        below = [m.mesh.vertices[:, 2].min() for m in self.scene_solids if len(m.mesh.vertices)]
        if below:
            lo[2] = max(min(lo[2], min(below)), lo[2] - 0.1)
        return lo, hi


def _object_poses(traj: Trajectory, robot, modes: list[str]) -> np.ndarray:
    """World pose of the object at each knot (T×4×4): identity (where perception saw it) before
    the grasp, carried while held, where it was placed after."""
    n = len(traj.knots)
    poses = np.tile(np.eye(4), (n, 1, 1))
    if traj.T_ee_object is None:
        return poses
    placed = np.eye(4)
    seen_held = False
    for k, (knot, mode) in enumerate(zip(traj.knots, modes)):
        if mode == "held":
            placed = robot.frame_pose(knot.q, robot.ee_frame, knot.gripper) @ traj.T_ee_object
            poses[k] = placed
            seen_held = True
        elif seen_held:
            poses[k] = placed
    return poses


def _moving(local: TriMesh, poses: np.ndarray) -> MovingMesh:
    """One rigid part (``local`` in its own frame) at ``poses`` (T×4×4)."""
    return MovingMesh(local.vertices, np.zeros(len(local.vertices), dtype=np.int64), poses[:, None], local.triangles)


def _bodies_mesh(bodies) -> TriMesh:
    """The bodies' shapes placed by their own ``T_parent_body``, as one mesh."""
    return merged(transformed(shape_mesh(b.shape, b.support), b.T_parent_body) for b in bodies)


def _robot_meshes(traj: Trajectory, world) -> tuple[MovingMesh, MovingMesh]:
    """(arm, hand) at each knot: the URDF's visual meshes, one rigid part per link, when it has
    any; else the collision pieces, one rigid part per piece. The hand is what is rigid with the
    tool frame."""
    from kpamctl.viz.robot_visual import visual_meshes

    visuals = visual_meshes(world.robot)
    if visuals:
        return _visual_robot(traj, world.robot, visuals)
    kin = world.robot.kinematics()
    bodies = world.robot_bodies
    local = [shape_mesh(b.shape, b.support) for b in bodies]
    per_knot = []
    for knot in traj.knots:
        kin.update(knot.q, knot.gripper, jacobians=False)
        per_knot.append(kin.piece_poses())
    poses = np.array(per_knot)  # T×N×4×4
    out = []
    for ids in ([i for i in range(len(bodies)) if i not in world.hand], sorted(world.hand)):
        mesh = merged(local[i] for i in ids)
        part = np.concatenate([np.full(len(local[i].vertices), j) for j, i in enumerate(ids)]) if ids else np.zeros(0, np.int64)
        out.append(MovingMesh(mesh.vertices, part.astype(np.int64), poses[:, ids].reshape(len(poses), len(ids), 4, 4), mesh.triangles))
    return out[0], out[1]


def _visual_robot(traj: Trajectory, robot, visuals: dict[str, TriMesh]) -> tuple[MovingMesh, MovingMesh]:
    """(arm, hand) from the links' visual meshes (link frames), posed at each knot."""
    kin = robot.kinematics()
    names = list(visuals)
    per_knot = []
    for knot in traj.knots:
        kin.update(knot.q, knot.gripper, jacobians=False)
        per_knot.append([kin.frame_pose(n) for n in names])
    poses = np.array(per_knot)  # T×L×4×4
    hand = set(robot.hand_links())
    out = []
    for ids in ([i for i, n in enumerate(names) if n not in hand], [i for i, n in enumerate(names) if n in hand]):
        mesh = merged(visuals[names[i]] for i in ids)
        part = np.concatenate([np.full(len(visuals[names[i]].vertices), j) for j, i in enumerate(ids)]) if ids else np.zeros(0, np.int64)
        out.append(MovingMesh(mesh.vertices, part.astype(np.int64), poses[:, ids].reshape(len(poses), len(ids), 4, 4), mesh.triangles))
    return out[0], out[1]


def _targets(task: TaskSpec) -> list[Target]:
    """Point targets of the place terms that tie one keypoint to a point (point_to_point,
    point_to_plane: the plane's point)."""
    from kpamctl.terms import TERM_TYPES

    out = []
    for term in (*task.constraints, *task.costs):
        cls = TERM_TYPES.get(term.type)
        if cls is None or len(cls.keypoint_fields) != 1 or "target" not in cls.point_fields:
            continue
        t = cls(term, task)
        out.append(Target(t.label, term.params[cls.keypoint_fields[0]], np.asarray(t.target_point(), dtype=float)))
    return out


def _object_state(k: int, modes: list[str], traj: Trajectory, poses: np.ndarray, bodies, envelope):
    """The object as the planner states it at knot ``k`` (kpamctl.plan.problem.object_state)."""
    from kpamctl.geometry.distance import ObjectState

    mode = modes[k]
    if mode == "held":
        return ObjectState(bodies, T_ee_object=traj.T_ee_object, hand_contact=True, envelope=envelope)
    after = "held" in modes[:k]
    if after:
        return ObjectState(bodies, T_world_object=poses[k], hand_contact=mode == "contact", envelope=envelope)
    return ObjectState(bodies, hand_contact=mode == "contact", envelope=envelope)


def _clearance(traj: Trajectory, world, modes: list[str], poses: np.ndarray, bodies, envelope) -> Clearance | None:
    """Witness points of the report's minimum-clearance pair at its knot; without one in the report
    (or when that pair is not found again), the closest pair over all knots."""
    kin = world.robot.kinematics()
    mc = (traj.report or {}).get("min_clearance") or {}

    def rows_at(k: int, margin: float):
        kin.update(traj.knots[k].q, traj.knots[k].gripper, jacobians=True)
        obj = _object_state(k, modes, traj, poses, bodies, envelope) if bodies else None
        return world.query(kin, obj, margin=margin)

    if mc and 0 <= int(mc.get("knot", -1)) < len(traj.knots):
        k = int(mc["knot"])
        pair = set(mc.get("pair", []))
        rows = rows_at(k, float(mc.get("distance", 0.0)) + 0.02)
        same = [r for r in rows if {r.a, r.b} == pair]
        if same:
            r = min(same, key=lambda r: r.distance)
            return Clearance(r.distance, r.a, r.b, k, np.asarray(r.point_a, float), np.asarray(r.point_b, float))
    best = None
    for k in range(len(traj.knots)):
        if modes[k] == "contact":
            continue  # the fingers touch the object there by design
        for r in rows_at(k, 0.05):
            if best is None or r.distance < best.distance:
                best = Clearance(r.distance, r.a, r.b, k, np.asarray(r.point_a, float), np.asarray(r.point_b, float))
    return best


def plan_scene(traj: Trajectory, source: str | Path = "") -> PlanScene:
    """Pose everything a picture of ``traj`` shows; ``source`` (the trajectory's file) names it in
    errors and finds a spec given by a relative path. InputError (exit 3) when the trajectory does
    not fit its robot."""
    from kpamctl.plan.trajectory import knot_modes
    from kpamctl.geometry.distance import CollisionWorld
    from kpamctl.geometry.scene_bodies import scene_bodies
    from kpamctl.plan.embed import embedded_object
    from kpamctl.plan.planner import planning_bodies
    from kpamctl.plan.trajectory import check_robot_fit
    from kpamctl.robot.model import load_robot

    if not traj.knots:
        raise InputError(f"{source or 'trajectory'}: the trajectory has no knots")
    task = spec_for(traj, source or "trajectory")
    robot = load_robot(task.robot)
    check_robot_fit(traj, robot)
    statics = scene_bodies(task)
    world = CollisionWorld(robot, statics)
    modes = knot_modes(traj)
    poses = _object_poses(traj, robot, modes)

    solids = []
    for name, obj in task.scene.items():
        parts = [transformed(primitive_mesh(p.kind, p.size, p.file, task.file.parent), obj.T_world_object @ p.T_object_primitive)
                 for p in obj.kind.primitives()]
        solids.append(NamedMesh(name, obj.kind.key, merged(parts)))
    arm, hand = _robot_meshes(traj, world)

    obj_model = embedded_object(traj.embedded["object"], traj.file or source or "trajectory") if (traj.embedded or {}).get("object") else None
    bodies, envelope = planning_bodies(obj_model, task) if obj_model is not None else ((), None)
    if obj_model is not None and obj_model.occupancy is not None:
        # the completed shape: the envelope perception predicted (its mesh is of that), else the occupancy
        g = obj_model.envelope if obj_model.envelope is not None else obj_model.occupancy
        surface = decimated(voxel_surface(g.occupancy, g.origin, g.voxel_size, smooth=0.0), MAX_SURFACE_TRIANGLES)
    else:
        surface = _bodies_mesh(bodies)
    pieces = _bodies_mesh(bodies)
    env_mesh = _bodies_mesh(envelope) if envelope else pieces

    kp_local = obj_model.keypoints if obj_model is not None else traj.keypoints
    held = [k for k, m in enumerate(modes) if m == "held"]
    grasp_knot = held[0] if held else None
    T_grasp = robot.frame_pose(traj.knots[grasp_knot].q, robot.ee_frame, traj.knots[grasp_knot].gripper) if grasp_knot is not None else None
    place_knot = next((k for k, kn in enumerate(traj.knots) if kn.phase == "place"), None)
    observed = None
    emb_obj = (traj.embedded or {}).get("object") or {}
    if emb_obj.get("observed_points"):
        observed = np.asarray(emb_obj["observed_points"], dtype=float).reshape(-1, 3)

    return PlanScene(
        task=traj.task or task.task,
        status=str((traj.report or {}).get("status", "")),
        times=np.array([k.t for k in traj.knots]),
        phases=[k.phase for k in traj.knots],
        scene_solids=solids,
        scene_pieces=_bodies_mesh(statics),
        arm=arm,
        hand=hand,
        object_surface=_moving(surface, poses),
        object_pieces=_moving(pieces, poses),
        object_envelope=_moving(env_mesh, poses),
        keypoints_local={n: np.asarray(p, float) for n, p in kp_local.items()},
        object_poses=poses,
        targets=_targets(task),
        grasp_knot=grasp_knot,
        T_world_grasp=T_grasp,
        place_knot=place_knot,
        clearance=_clearance(traj, world, modes, poses, bodies, envelope),
        observed_points=observed,
    )
