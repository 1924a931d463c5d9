"""Signed distances between the robot, the object and the scene, with Jacobian rows ∂d/∂q.

For a configuration ``q`` (and, after the grasp, an object attached to the tool frame at
``T_ee_object``) :meth:`CollisionWorld.query` returns every relevant pair closer than a query margin:
distance ``d`` (negative when penetrating — all shapes are convex, so Coal's depth is exact),
witness points, the normal ``n`` from body A to body B, and ``∂d/∂q = nᵀ(J_B(p_B) − J_A(p_A))`` from
Pinocchio point Jacobians, all rows of a query in one batched product. A broad phase on
world-aligned bounding boxes (:func:`kpamctl.geometry.placed.near_pairs`: each body against the
other set's union box, then the survivors pair by pair) skips far pairs before Coal is called.

:meth:`CollisionWorld.query_swept` does the same for the motion between two knots: each moving
body is replaced by the convex hull of its support points at both configurations (TrajOpt's
convex-hull cast, :mod:`kpamctl.geometry.swept`), so a thin wall between two knots is seen even
when neither knot touches it. The Jacobian splits between the two knots by where the witness
point lies on the hull.

Placements (a knot's bodies in the world) are kept per kinematics workspace and its ``stamp``,
and a resting object's once; a query's answer is kept while its workspace is not moved.

Which pairs count: robot vs scene; robot vs object (without the hand while it may touch the
object: at the grasp and while held); held object vs scene; robot self-collision pairs (the
robot's filter). Units: metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import coal
import numpy as np

from kpamctl.geometry.bodies import Body, make_body
from kpamctl.geometry.placed import HELD, ROBOT, STATIC, LocalBoxes, Placed, near_listed, near_pairs, transform
from kpamctl.geometry.swept import hull, needs_sweep, padded, split_witness, support_tolerance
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


def _labels(bodies: Sequence[Body]) -> list[str]:
    return [f"{b.owner}/{b.name}" for b in bodies]


def _state_key(obj: ObjectState) -> tuple:
    """What a query's answer depends on in an object state (the body sets by identity)."""
    return (id(obj.bodies), id(obj.envelope), obj.hand_contact,
            None if obj.T_ee_object is None else obj.T_ee_object.tobytes(),
            None if obj.T_world_object is None else obj.T_world_object.tobytes())


class CollisionWorld:
    """The robot, the static scene bodies (world frame) and the rules for which pairs count."""

    def __init__(self, robot: RobotModel, static: Sequence[Body]):
        self.robot = robot
        self.static = tuple(static)
        self.robot_bodies = tuple(make_body(p.name, "robot", p.shape, p.T_frame_piece) for p in robot.collision_pieces)
        self._robot_boxes = LocalBoxes(self.robot_bodies)
        self._robot_frames = np.array([p.frame_id for p in robot.collision_pieces], dtype=int)
        self._robot_labels = _labels(self.robot_bodies)
        self.hand = frozenset(robot.hand_piece_indices())
        """Robot bodies rigidly attached to the tool frame (last link, gripper housing, fingers)."""
        self.hand_labels = frozenset(self._robot_labels[i] for i in self.hand)
        self._not_hand = np.array([i for i in range(len(self.robot_bodies)) if i not in self.hand], dtype=int)
        self._self_pairs = np.array(robot.self_collision_pairs(), dtype=int).reshape(-1, 2)
        poses = np.array([b.T_parent_body for b in self.static]).reshape(-1, 4, 4)
        self._static = Placed(LocalBoxes(self.static), poses, STATIC, np.full(len(self.static), -1), _labels(self.static),
                              [transform(T) for T in poses])
        self._placements: dict[tuple, Placed] = {}
        self._boxes: dict[int, tuple[Sequence[Body], LocalBoxes, list[str]]] = {}
        self._answers: dict[tuple, tuple] = {}

    # ------------------------------------------------------------------ placement

    def _cached(self, key: tuple, make) -> Placed:
        """Placements are reused while the workspace they came from is not updated again (a knot's
        placement serves its own query and both swept queries next to it); a resting object's
        placement, which no workspace moves, while its bodies and pose are the same."""
        hit = self._placements.get(key)
        if hit is None:
            if len(self._placements) > 512:
                del self._placements[next(iter(self._placements))]  # the oldest
            hit = self._placements[key] = make()
        return hit

    def _robot(self, kin: Kinematics) -> Placed:
        return self._cached(("robot", id(kin), kin.stamp),
                            lambda: Placed(self._robot_boxes, kin.piece_poses(), ROBOT, self._robot_frames, self._robot_labels))

    def _object(self, kin: Kinematics, obj: ObjectState | None) -> Placed | None:
        if obj is None or not obj.bodies:
            return None
        return self._object_placed(kin, obj)

    def _local_boxes(self, bodies: Sequence[Body]) -> tuple[LocalBoxes, list[str]]:
        """The bodies' stacked boxes and labels, made once per body set (kept with the set itself,
        so that a new set never meets an old one's entry)."""
        hit = self._boxes.get(id(bodies))
        if hit is None or hit[0] is not bodies:
            if len(self._boxes) > 64:
                self._boxes.clear()
            hit = self._boxes[id(bodies)] = (bodies, LocalBoxes(bodies), _labels(bodies))
        return hit[1], hit[2]

    def _object_placed(self, kin: Kinematics, obj: ObjectState) -> Placed:
        if obj.T_ee_object is not None:
            key: tuple = ("held", id(kin), kin.stamp, id(obj.bodies), obj.T_ee_object.tobytes())
        else:
            key = ("resting", id(obj.bodies), None if obj.T_world_object is None else obj.T_world_object.tobytes())
        placed = self._cached(key, lambda: self._place_object(kin, obj))
        if placed.bodies is not obj.bodies:  # an id reused by a new body set: place it afresh
            placed = self._placements[key] = self._place_object(kin, obj)
        return placed

    def _place_object(self, kin: Kinematics, obj: ObjectState) -> Placed:
        boxes, labels = self._local_boxes(obj.bodies)
        if obj.attached:
            T = kin.frame_pose(self.robot.ee_frame_id) @ obj.T_ee_object
            return Placed(boxes, T @ boxes.local, HELD, np.full(len(obj.bodies), self.robot.ee_frame_id), labels)
        T = np.eye(4) if obj.T_world_object is None else obj.T_world_object
        return Placed(boxes, T @ boxes.local, STATIC, np.full(len(obj.bodies), -1), labels)

    def _robot_vs_object(self, obj: ObjectState) -> np.ndarray | None:
        """Robot body indices that count against the object (None: all)."""
        return self._not_hand if obj.hand_contact else None

    # ------------------------------------------------------------------ knots

    def query(self, kin: Kinematics, obj: ObjectState | None = None, *, margin: float = 0.05, self_collision: bool = True) -> list[DistanceRow]:
        """Every counted pair with signed distance below ``margin`` (m) at the configuration ``kin``
        was last updated to (with Jacobians).

        The broad phase picks the pairs whose boxes are within the margin; Coal measures each of
        them; the Jacobian rows of all the pairs closer than the margin come from one batched
        product over the frames involved (:meth:`Kinematics.jacobian_rows_along`). The answer is
        kept while ``kin`` is not moved (its ``stamp``): the same question again — the place
        knot's terms, the planner's report at the final iterate — is answered from it."""
        key = (id(kin), kin.stamp, margin, self_collision) + (() if obj is None else _state_key(obj))
        kept = self._answers.get(key)
        if kept is not None and kept[0] is (None if obj is None else obj.bodies) and kept[1] is (None if obj is None else obj.envelope):
            return list(kept[2])
        rows = self._query(kin, obj, margin, self_collision)
        if len(self._answers) > 256:
            del self._answers[next(iter(self._answers))]  # the oldest
        self._answers[key] = (None if obj is None else obj.bodies, None if obj is None else obj.envelope, rows)
        return list(rows)

    def _query(self, kin: Kinematics, obj: ObjectState | None, margin: float, self_collision: bool) -> list[DistanceRow]:
        robot = self._robot(kin)
        placed_obj = self._object(kin, obj)
        static = self._static
        groups = [(robot, static, near_pairs(robot.lo, robot.hi, static, margin))]
        if obj is not None and placed_obj is not None:
            groups.append((robot, placed_obj, near_pairs(robot.lo, robot.hi, placed_obj, margin, self._robot_vs_object(obj))))
            if placed_obj.kind == HELD:
                env = placed_obj if obj.envelope is None else self._object_placed(kin, obj.against_scene)
                groups.append((env, static, near_pairs(env.lo, env.hi, static, margin)))
        if self_collision and len(self._self_pairs):
            groups.append((robot, robot, near_listed(robot.lo, robot.hi, robot.lo, robot.hi, self._self_pairs, margin)))
        hits: list[tuple[Placed, int, Placed, int, float, coal.DistanceResult]] = []
        for A, B, pairs in groups:
            for i, j in pairs.tolist():
                res = coal.DistanceResult()
                d = coal.distance(A.bodies[i].shape, A.tf(i), B.bodies[j].shape, B.tf(j), _REQUEST, res)
                if d < margin:
                    hits.append((A, i, B, j, d, res))
        if not hits:
            return []
        pa = np.array([h[5].getNearestPoint1() for h in hits])
        pb = np.array([h[5].getNearestPoint2() for h in hits])
        n = np.array([h[5].normal for h in hits])
        fa = np.array([h[0].frames[h[1]] if h[0].kind != STATIC else -1 for h in hits], dtype=int)
        fb = np.array([h[2].frames[h[3]] if h[2].kind != STATIC else -1 for h in hits], dtype=int)
        jac = np.zeros((len(hits), self.robot.nq))
        moving = fb >= 0
        if moving.any():
            jac[moving] += kin.jacobian_rows_along(fb[moving], pb[moving], n[moving])
        moving = fa >= 0
        if moving.any():
            jac[moving] -= kin.jacobian_rows_along(fa[moving], pa[moving], n[moving])
        return [DistanceRow(A.labels[i], B.labels[j], float(d), pa[k], pb[k], n[k], jac[k]) for k, (A, i, B, j, d, _) in enumerate(hits)]

    # ------------------------------------------------------------------ segments

    def query_swept(self, kin0: Kinematics, kin1: Kinematics, obj: ObjectState | None = None, *, margin: float = 0.05) -> list[SweptRow]:
        """Moving bodies swept from ``kin0``'s to ``kin1``'s configuration against static bodies
        (scene, and the object while it rests), every pair with distance below ``margin``.

        Robot-vs-held-object and self-collision pairs move together; they are checked at knots.
        One hull per moving body serves all its pairs; the witness splits and the Jacobian rows
        are batched per body and per knot."""
        r0, r1 = self._robot(kin0), self._robot(kin1)
        o0, o1 = self._object(kin0, obj), self._object(kin1, obj)
        static = self._static
        groups: list[tuple[Placed, Placed, Placed, np.ndarray | None]] = [(r0, r1, static, None)]
        if obj is not None and o0 is not None and o1 is not None:  # an object with bodies
            if o0.kind == STATIC:
                groups.append((r0, r1, o0, self._robot_vs_object(obj)))
            if o0.kind == HELD:
                if obj.envelope is not None:
                    o0, o1 = self._object_placed(kin0, obj.against_scene), self._object_placed(kin1, obj.against_scene)
                groups.append((o0, o1, static, None))
        hulls: dict[tuple[int, int], tuple] = {}  # one swept hull per moving body, shared by its pairs
        found: list[tuple[Placed, int, Placed, int, float, coal.DistanceResult]] = []
        for M0, M1, S, rows in groups:
            lo, hi = np.minimum(M0.lo, M1.lo), np.maximum(M0.hi, M1.hi)  # box around both poses
            near = needs_sweep(M0, M1, S, near_pairs(lo, hi, S, margin, rows), margin)
            for i, j in near.tolist():
                key = (id(M0), i)
                if key not in hulls:
                    hulls[key] = hull(np.vstack([M0.support(i), M1.support(i)]), M0.bodies[i].radius)
                shape, th = hulls[key]
                res = coal.DistanceResult()
                d = coal.distance(shape, th, S.bodies[j].shape, S.tf(j), _REQUEST, res)
                if d < margin:
                    found.append((M0, i, S, j, d, res))
        if not found:
            return []
        return self._swept_rows(kin0, kin1, {id(M0): M1 for M0, M1, _, _ in groups}, found)

    def _swept_rows(self, kin0: Kinematics, kin1: Kinematics, second: dict[int, Placed], found: list) -> list[SweptRow]:
        """Rows of the swept pairs closer than the margin: witness split per moving body, Jacobian
        rows per knot in one batched product each."""
        m = len(found)
        pa = np.array([h[5].getNearestPoint1() for h in found])
        pb = np.array([h[5].getNearestPoint2() for h in found])
        n = np.array([h[5].normal for h in found])
        runs: list[tuple[int, int, np.ndarray, np.ndarray]] = []  # the pairs of one moving body are consecutive
        start = 0
        while start < m:
            M0, i = found[start][0], found[start][1]
            stop = start + 1
            while stop < m and found[stop][0] is M0 and found[stop][1] == i:
                stop += 1
            runs.append((start, stop, M0.support(i), second[id(M0)].support(i)))
            start = stop
        s = max(len(w0) for _, _, w0, _ in runs)
        W0, W1, tol, radius = np.empty((m, s, 3)), np.empty((m, s, 3)), np.empty(m), np.empty(m)
        for start, stop, w0, w1 in runs:
            W0[start:stop], W1[start:stop] = padded(w0, s), padded(w1, s)
            tol[start:stop] = support_tolerance(w0)
            radius[start:stop] = found[start][0].bodies[found[start][1]].radius
        alpha, x0, x1 = split_witness(pa - radius[:, None] * n, n, W0, W1, tol)
        frames = np.array([h[0].frames[h[1]] for h in found], dtype=int)
        jac0, jac1 = np.zeros((m, self.robot.nq)), np.zeros((m, self.robot.nq))
        at0, at1 = alpha > 0, alpha < 1
        if at0.any():
            jac0[at0] = -alpha[at0, None] * kin0.jacobian_rows_along(frames[at0], x0[at0], n[at0])
        if at1.any():
            jac1[at1] = -(1 - alpha[at1, None]) * kin1.jacobian_rows_along(frames[at1], x1[at1], n[at1])
        return [SweptRow(M0.labels[i], S.labels[j], float(d), pa[k], pb[k], n[k], jac0[k], jac1[k], float(alpha[k]))
                for k, (M0, i, S, j, d, _) in enumerate(found)]
