"""Signed distances between the robot, the object and the scene, with Jacobian rows ∂d/∂q.

For a configuration ``q`` (and, after the grasp, an object attached to the tool frame at
``T_ee_object``) :meth:`CollisionWorld.query` returns every relevant pair closer than a query margin:
distance ``d`` (negative when penetrating — all shapes are convex, so Coal's depth is exact),
witness points, the normal ``n`` from body A to body B, and ``∂d/∂q = nᵀ(J_B(p_B) − J_A(p_A))`` from
Pinocchio point Jacobians. A broad phase on world-aligned bounding boxes (one vectorised numpy
pass) skips far pairs before Coal is called.

:meth:`CollisionWorld.query_swept` does the same for the motion between two knots: each moving
body is replaced by the convex hull of its support points at both configurations (TrajOpt's
convex-hull cast), so a thin wall between two knots is seen even when neither knot touches it.
The Jacobian splits between the two knots by where the witness point lies on the hull.

Which pairs count: robot vs scene; robot vs object (without the hand while it may touch the
object: at the grasp and while held); held object vs scene; robot self-collision pairs (the
robot's filter). Units: metres, radians.

Why one module: CollisionWorld and the row types it returns: the knot query, the swept query and
their Jacobians share the labelled bodies, the broad phase and the placed object's cache.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple, Sequence

import coal
import numpy as np

from kpamctl.geometry.bodies import Body, make_body
from kpamctl.robot.model import Kinematics, RobotModel

_REQUEST = coal.DistanceRequest()
_REQUEST.gjk_tolerance = 1e-9  # the default 1e-6 m leaves curved-shape distances noisy at the µm level
_REQUEST.epa_tolerance = 1e-9


@dataclass(frozen=True)
class ObjectState:
    """Where the object's bodies are: attached to the tool frame (``T_ee_object``) or resting in the
    world (``T_world_object``, identity if omitted). ``hand_contact`` leaves out hand-vs-object
    pairs (at the grasp and while held the fingers touch the object by design)."""

    bodies: tuple[Body, ...]
    T_ee_object: np.ndarray | None = None
    T_world_object: np.ndarray | None = None
    hand_contact: bool = False
    envelope: tuple[Body, ...] | None = None
    """Bodies used against the scene (e.g. the collision envelope: openings capped, coarser);
    ``bodies`` are used against the robot. Default: ``bodies`` for both."""

    @property
    def attached(self) -> bool:
        return self.T_ee_object is not None

    @property
    def against_scene(self) -> "ObjectState":
        """The same state with the envelope as its bodies."""
        if self.envelope is None:
            return self
        return ObjectState(self.envelope, self.T_ee_object, self.T_world_object, self.hand_contact)

    @cached_property
    def _local(self) -> np.ndarray:
        return np.array([b.T_parent_body for b in self.bodies]).reshape(-1, 4, 4)


class DistanceRow(NamedTuple):
    """One pair at one configuration. ``jac`` is ∂d/∂q (nq,), metres per radian."""

    a: str
    b: str
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    jac: np.ndarray


class SweptRow(NamedTuple):
    """A moving body swept from knot t to t+1 against a static body; ``jac0``/``jac1`` are ∂d/∂q_t
    and ∂d/∂q_{t+1} (nq,), metres per radian."""

    a: str
    b: str
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    jac0: np.ndarray
    jac1: np.ndarray
    alpha: float
    """Share of the witness carried by knot t (1: all at t, 0: all at t+1)."""


_STATIC, _ROBOT, _HELD = 0, 1, 2


def _tf(T: np.ndarray) -> coal.Transform3s:
    tf = coal.Transform3s()
    tf.setRotation(np.ascontiguousarray(T[:3, :3]))
    tf.setTranslation(np.ascontiguousarray(T[:3, 3]))
    return tf


class _Jacobians:
    """Frame Jacobians of one configuration, computed once per frame and reused for every pair."""

    __slots__ = ("kin", "nq", "_cache")

    def __init__(self, kin: Kinematics, nq: int):
        self.kin, self.nq = kin, nq
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def along(self, frame: int, point: np.ndarray, n: np.ndarray) -> np.ndarray:
        """nᵀ J(point) for a point rigidly attached to ``frame``: nᵀJ_v + (r × n)ᵀJ_ω."""
        entry = self._cache.get(frame)
        if entry is None:
            entry = self._cache[frame] = (self.kin.frame_jacobian(frame), self.kin.frame_position(frame))
        J, origin = entry
        nx, ny, nz = n.tolist()
        x, y, z = (point - origin).tolist()
        return np.array((nx, ny, nz, y * nz - z * ny, z * nx - x * nz, x * ny - y * nx)) @ J


class _Placed:
    """Bodies of one kind with their world poses at one configuration, Coal transforms made lazily."""

    __slots__ = ("bodies", "poses", "kind", "frames", "lo", "hi", "labels", "_tfs")

    def __init__(self, bodies: Sequence[Body], poses: np.ndarray, kind: int, frames: np.ndarray, labels: list[str], tfs=None):
        self.bodies, self.poses, self.kind, self.frames, self.labels = bodies, poses, kind, frames, labels
        centre = np.einsum("nij,nj->ni", poses[:, :3, :3], np.array([b.aabb_center for b in bodies]).reshape(-1, 3)) + poses[:, :3, 3]
        half = np.einsum("nij,nj->ni", np.abs(poses[:, :3, :3]), np.array([b.aabb_half for b in bodies]).reshape(-1, 3))
        self.lo, self.hi = centre - half, centre + half
        self._tfs = tfs if tfs is not None else [None] * len(bodies)

    def tf(self, i: int) -> coal.Transform3s:
        t = self._tfs[i]
        if t is None:
            t = self._tfs[i] = _tf(self.poses[i])
        return t


def _labels(bodies: Sequence[Body]) -> list[str]:
    return [f"{b.owner}/{b.name}" for b in bodies]


class CollisionWorld:
    """The robot, the static scene bodies (world frame) and the rules for which pairs count."""

    def __init__(self, robot: RobotModel, static: Sequence[Body]):
        self.robot = robot
        self.static = tuple(static)
        self.robot_bodies = tuple(make_body(p.name, "robot", p.shape, p.T_frame_piece) for p in robot.collision_pieces)
        self._robot_frames = np.array([p.frame_id for p in robot.collision_pieces], dtype=int)
        self._robot_labels = _labels(self.robot_bodies)
        self.hand = frozenset(robot.hand_piece_indices())
        """Robot bodies rigidly attached to the tool frame (last link, gripper housing, fingers)."""
        self.hand_labels = frozenset(self._robot_labels[i] for i in self.hand)
        self._not_hand = np.array([i for i in range(len(self.robot_bodies)) if i not in self.hand], dtype=int)
        self._self_pairs = np.array(robot.self_collision_pairs(), dtype=int).reshape(-1, 2)
        poses = np.array([b.T_parent_body for b in self.static]).reshape(-1, 4, 4)
        self._static = _Placed(self.static, poses, _STATIC, np.full(len(self.static), -1), _labels(self.static), [_tf(T) for T in poses])
        self._pairs_cache: dict[tuple[int, int], np.ndarray] = {}
        self._placements: dict[tuple, _Placed] = {}

    # ------------------------------------------------------------------ placement

    def _all_pairs(self, n_a: int, n_b: int) -> np.ndarray:
        key = (n_a, n_b)
        if key not in self._pairs_cache:
            ia, ib = np.meshgrid(np.arange(n_a), np.arange(n_b), indexing="ij")
            self._pairs_cache[key] = np.stack([ia.ravel(), ib.ravel()], axis=1)
        return self._pairs_cache[key]

    def _cached(self, key: tuple, make):
        """Placements are reused while the workspace they came from is not updated again (a knot's
        placement serves its own query and both swept queries next to it)."""
        hit = self._placements.get(key)
        if hit is None:
            if len(self._placements) > 512:
                self._placements.clear()
            hit = self._placements[key] = make()
        return hit

    def _robot(self, kin: Kinematics) -> _Placed:
        return self._cached(("robot", id(kin), kin.stamp),
                            lambda: _Placed(self.robot_bodies, kin.piece_poses(), _ROBOT, self._robot_frames, self._robot_labels))

    def _object(self, kin: Kinematics, obj: ObjectState | None) -> _Placed | None:
        if obj is None or not obj.bodies:
            return None
        return self._object_placed(kin, obj)

    def _object_placed(self, kin: Kinematics, obj: ObjectState) -> _Placed:
        T_key = obj.T_ee_object.tobytes() if obj.T_ee_object is not None else (None if obj.T_world_object is None else obj.T_world_object.tobytes())
        return self._cached(("object", id(kin), kin.stamp, id(obj.bodies), obj.attached, T_key), lambda: self._place_object(kin, obj))

    def _place_object(self, kin: Kinematics, obj: ObjectState) -> _Placed:
        labels = _labels(obj.bodies)
        if obj.attached:
            T = kin.frame_pose(self.robot.ee_frame_id) @ obj.T_ee_object
            return _Placed(obj.bodies, T @ obj._local, _HELD, np.full(len(obj.bodies), self.robot.ee_frame_id), labels)
        T = np.eye(4) if obj.T_world_object is None else obj.T_world_object
        return _Placed(obj.bodies, T @ obj._local, _STATIC, np.full(len(obj.bodies), -1), labels)

    def _robot_vs_object(self, obj: ObjectState) -> np.ndarray:
        """Robot body indices that count against the object."""
        return self._not_hand if obj.hand_contact else np.arange(len(self.robot_bodies))

    def _object_pairs(self, obj: ObjectState, n_obj: int) -> np.ndarray:
        ids = self._robot_vs_object(obj)
        pairs = self._all_pairs(len(ids), n_obj).copy()
        pairs[:, 0] = ids[pairs[:, 0]]
        return pairs

    # ------------------------------------------------------------------ knots

    def query(self, kin: Kinematics, obj: ObjectState | None = None, *, margin: float = 0.05, self_collision: bool = True) -> list[DistanceRow]:
        """Every counted pair with signed distance below ``margin`` (m) at the configuration ``kin``
        was last updated to (with Jacobians)."""
        robot = self._robot(kin)
        placed_obj = self._object(kin, obj)
        static = self._static
        groups = [(robot, static, self._all_pairs(len(robot.bodies), len(static.bodies)))]
        if obj is not None and placed_obj is not None:
            groups.append((robot, placed_obj, self._object_pairs(obj, len(placed_obj.bodies))))
            if placed_obj.kind == _HELD:
                env = placed_obj if obj.envelope is None else self._object_placed(kin, obj.against_scene)
                groups.append((env, static, self._all_pairs(len(env.bodies), len(static.bodies))))
        if self_collision and len(self._self_pairs):
            groups.append((robot, robot, self._self_pairs))
        rows: list[DistanceRow] = []
        jac = _Jacobians(kin, self.robot.nq)
        for A, B, pairs in groups:
            for i, j in _near(A.lo, A.hi, B.lo, B.hi, pairs, margin):
                row = self._distance(jac, A, int(i), B, int(j), margin)
                if row is not None:
                    rows.append(row)
        return rows

    def _distance(self, J: _Jacobians, A: _Placed, i: int, B: _Placed, j: int, margin: float) -> DistanceRow | None:
        res = coal.DistanceResult()
        d = coal.distance(A.bodies[i].shape, A.tf(i), B.bodies[j].shape, B.tf(j), _REQUEST, res)
        if d >= margin:
            return None
        pa, pb, n = res.getNearestPoint1(), res.getNearestPoint2(), np.array(res.normal)
        jac = np.zeros(self.robot.nq)
        if B.kind != _STATIC:
            jac += J.along(int(B.frames[j]), pb, n)
        if A.kind != _STATIC:
            jac -= J.along(int(A.frames[i]), pa, n)
        return DistanceRow(A.labels[i], B.labels[j], float(d), pa, pb, n, jac)

    # ------------------------------------------------------------------ segments

    def query_swept(self, kin0: Kinematics, kin1: Kinematics, obj: ObjectState | None = None, *, margin: float = 0.05) -> list[SweptRow]:
        """Moving bodies swept from ``kin0``'s to ``kin1``'s configuration against static bodies
        (scene, and the object while it rests), every pair with distance below ``margin``.

        Robot-vs-held-object and self-collision pairs move together; they are checked at knots."""
        r0, r1 = self._robot(kin0), self._robot(kin1)
        o0, o1 = self._object(kin0, obj), self._object(kin1, obj)
        static = self._static
        groups = [(r0, r1, static, self._all_pairs(len(r0.bodies), len(static.bodies)))]
        if obj is not None and o0 is not None and o1 is not None:  # an object with bodies
            if o0.kind == _STATIC:
                groups.append((r0, r1, o0, self._object_pairs(obj, len(o0.bodies))))
            if o0.kind == _HELD:
                if obj.envelope is not None:
                    o0, o1 = self._object_placed(kin0, obj.against_scene), self._object_placed(kin1, obj.against_scene)
                groups.append((o0, o1, static, self._all_pairs(len(o0.bodies), len(static.bodies))))
        rows: list[SweptRow] = []
        J0, J1 = _Jacobians(kin0, self.robot.nq), _Jacobians(kin1, self.robot.nq)
        for M0, M1, S, pairs in groups:
            lo, hi = np.minimum(M0.lo, M1.lo), np.maximum(M0.hi, M1.hi)  # box around both poses
            near = _near(lo, hi, S.lo, S.hi, pairs, margin)
            near = _needs_sweep(M0, M1, S, near, margin)
            hulls: dict[int, tuple] = {}  # one swept hull per moving body, shared by its pairs
            for i, j in near:
                i = int(i)
                if i not in hulls:
                    body = M0.bodies[i]
                    w0, w1 = _apply(M0.poses[i], body.support), _apply(M1.poses[i], body.support)
                    hulls[i] = (w0, w1, *_hull(np.vstack([w0, w1]), body.radius))
                row = self._swept(J0, J1, M0, i, hulls[i], S, int(j), margin)
                if row is not None:
                    rows.append(row)
        return rows

    def _swept(self, J0: _Jacobians, J1: _Jacobians, M0: _Placed, i: int, swept: tuple, S: _Placed, j: int, margin: float) -> SweptRow | None:
        body = M0.bodies[i]
        w0, w1, hull, th = swept
        res = coal.DistanceResult()
        d = coal.distance(hull, th, S.bodies[j].shape, S.tf(j), _REQUEST, res)
        if d >= margin:
            return None
        pa, pb, n = res.getNearestPoint1(), res.getNearestPoint2(), np.array(res.normal)
        alpha, x0, x1 = _split_witness(pa - body.radius * n, n, w0, w1)
        frame = int(M0.frames[i])
        zero = np.zeros(self.robot.nq)
        jac0 = -alpha * J0.along(frame, x0, n) if alpha > 0 else zero
        jac1 = -(1 - alpha) * J1.along(frame, x1, n) if alpha < 1 else zero
        return SweptRow(M0.labels[i], S.labels[j], float(d), pa, pb, n, jac0, jac1, alpha)


def _near(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, pairs: np.ndarray, margin: float) -> np.ndarray:
    """Pairs whose world-aligned boxes are closer than ``margin`` (a lower bound on the distance)."""
    if not len(pairs):
        return pairs
    ia, ib = pairs[:, 0], pairs[:, 1]
    sep = np.maximum(np.maximum(lo_b[ib] - hi_a[ia], lo_a[ia] - hi_b[ib]), 0.0)
    return pairs[np.einsum("ij,ij->i", sep, sep) < margin * margin] if margin > 0 else pairs[~sep.any(axis=1)]


def _box_gap(lo_a, hi_a, lo_b, hi_b) -> np.ndarray:
    sep = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.sqrt(np.einsum("ij,ij->i", sep, sep))


def _needs_sweep(M0: _Placed, M1: _Placed, S: _Placed, pairs: np.ndarray, margin: float) -> np.ndarray:
    """Drop pairs whose swept distance provably stays above ``margin``.

    Every point of the hull of a convex body at two poses lies within D/2 of the body at one of
    them, D the largest displacement of its support points; so the swept distance is at least
    min(d₀, d₁) − D/2, and d₀, d₁ are bounded below by the bounding-box gaps at each pose."""
    if not len(pairs):
        return pairs
    ia, ib = pairs[:, 0], pairs[:, 1]
    gap = np.minimum(_box_gap(M0.lo[ia], M0.hi[ia], S.lo[ib], S.hi[ib]), _box_gap(M1.lo[ia], M1.hi[ia], S.lo[ib], S.hi[ib]))
    moved = np.zeros(len(M0.bodies))
    for i in np.unique(ia):
        b = M0.bodies[i]
        moved[i] = float(np.linalg.norm(_apply(M1.poses[i], b.support) - _apply(M0.poses[i], b.support), axis=1).max())
    return pairs[gap - moved[ia] / 2 < margin]


def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def _hull(points: np.ndarray, radius: float) -> tuple[coal.ShapeBase, coal.Transform3s]:
    """Convex hull of ``points`` (world) inflated by ``radius``, as a Coal shape and its placement.

    Coal's qhull call crashes the process on (near-)flat point sets, so the rank is checked here
    first: a point becomes a sphere, a segment a capsule, and a flat set is thickened by 2 µm
    (conservative: the hull only grows)."""
    centre = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centre, full_matrices=False)
    scale = max(float(s[0]), 1.0)
    if s[0] < 1e-9:
        return coal.Sphere(max(radius, 1e-9)), _tf(_pose(np.eye(3), centre))
    if len(s) < 2 or s[1] < 1e-6 * scale:
        axis = vt[0]
        proj = (points - centre) @ axis
        mid = centre + axis * (proj.min() + proj.max()) / 2
        capsule = coal.Capsule(max(radius, 1e-9), float(proj.max() - proj.min()))
        return capsule, _tf(_pose(_frame_with_z(axis), mid))
    if len(s) < 3 or s[2] < 1e-6 * scale:
        normal = np.cross(vt[0], vt[1])
        points = np.vstack([points + 2e-6 * normal, points - 2e-6 * normal])
    v = coal.StdVec_Vec3s()
    for p in points:
        v.append(p)
    shape = coal.Convex.convexHull(v, False, None)
    if radius > 0:
        shape.setSweptSphereRadius(radius)
    return shape, coal.Transform3s()


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``z``."""
    z = z / np.linalg.norm(z)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _split_witness(p: np.ndarray, n: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Write the hull's witness point ``p`` as ``α·x0 + (1−α)·x1``, x0 a point of the body at knot t
    and x1 the same material point at knot t+1 (TrajOpt's split).

    The supporting values s0, s1 of the two poses along ``n`` say which pose carries the witness:
    only one (α = 1 or 0, and the witness itself is the material point), or both (the witness lies
    on the hull's side between the two support points; α by projection onto that segment)."""
    s0, s1 = w0 @ n, w1 @ n
    i0, i1 = int(np.argmax(s0)), int(np.argmax(s1))
    gap = float(s0[i0] - s1[i1])
    tol = 1e-7 + 1e-6 * float(np.abs(w0 - w0.mean(axis=0)).max())
    if gap > tol:
        return 1.0, p, p + (w1[i0] - w0[i0])
    if gap < -tol:
        return 0.0, p - (w1[i1] - w0[i1]), p
    a, b = w0[i0], w1[i1]
    ab = b - a
    denom = float(ab @ ab)
    alpha = 1.0 - float(np.clip((p - a) @ ab / denom, 0.0, 1.0)) if denom > 1e-18 else 0.5
    shift = w1[i0] - w0[i0]  # motion of the pose-0 support point between the knots
    x0 = p - (1.0 - alpha) * shift
    return alpha, x0, x0 + shift
