"""The gripper seen from its tool frame: the collision pieces that move with it, at a given opening.

Read from the robot model (no hand-coded dimensions): every collision piece rigidly attached to the
tool frame (``RobotModel.hand_piece_indices``: last link, housing, fingers) is placed at a nominal
configuration and expressed in the tool frame. The fingers are the pieces that move when the
opening changes; they move along ±x of the tool frame (z = approach, x = closing: the WSG 50's own
axes; the Panda's tool frame is turned to them, kpamctl.robot.builtin), which :class:`Hand`
checks. A finger is the pieces of one finger link (the WSG 50: one box; the Franka Hand: four —
screw mount, sledge, diagonal, rubber tip); its **pad** is its piece whose inner face comes nearest
the closing centre (the rubber tip), and the pads' overlap is what the fingers squeeze
(:meth:`Hand.pad_region`). Boxes here are the pieces' bounding boxes in the tool frame
(conservative for a non-box piece, exact for boxes aligned with the tool frame).

Units: metres.
"""

from __future__ import annotations

from typing import NamedTuple

import coal
import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.bodies import support_of
from kpamctl.grasp.pad_physics import PadPhysics, pad_of
from kpamctl.robot.model import RobotModel


class HandBox(NamedTuple):
    """A hand piece's axis-aligned bounding box in the tool frame (m)."""

    name: str
    lo: np.ndarray
    hi: np.ndarray
    finger: bool
    pad: bool = False
    """The finger's pad: its piece nearest the closing centre."""


class HandPiece(NamedTuple):
    """A hand piece's exact shape and its pose in the tool frame (for scene distance queries)."""

    name: str
    shape: coal.ShapeBase
    T_ee_piece: np.ndarray


FLIP_ABOUT_APPROACH = np.diag([-1.0, -1.0, 1.0, 1.0])
"""Half a turn about the tool z: a parallel-jaw grasp with its fingers swapped, the same grasp."""


class PadRegion(NamedTuple):
    """The space between the finger pads at an opening, in the tool frame (m): the closed fingers
    squeeze whatever lies in ``|x| < opening / 2``, ``|y| ≤ half_y`` and ``z_lo ≤ z ≤ z_hi``."""

    half_y: float
    z_lo: float
    z_hi: float

    def tip_z(self, T_world_ee: np.ndarray) -> float:
        """World z (m) where the pads end towards the fingertips, the tool at ``T_world_ee``."""
        return float(T_world_ee[2, 3] + self.z_hi * T_world_ee[2, 2])


class Hand:
    """The tool-attached collision pieces of ``robot`` as a function of the gripper opening."""

    def __init__(self, robot: RobotModel):
        if robot.gripper is None:
            raise GeometryError(f"{robot.name}: grasp planning needs a robot with a gripper")
        self.robot = robot
        self.max_opening = float(robot.max_opening)
        self._kin = robot.kinematics()
        self._q = (np.asarray(robot.lower) + np.asarray(robot.upper)) / 2
        self._idx = list(robot.hand_piece_indices())
        self._support = [support_of(robot.collision_pieces[i].shape, _vertices(robot.collision_pieces[i].shape)) for i in self._idx]
        at_zero = self._poses(0.0)
        at_max = self._poses(self.max_opening)
        moved = np.array([np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in zip(at_zero, at_max)])
        self._finger = moved > 1e-6
        links = sorted({robot.collision_pieces[i].link for i, f in zip(self._idx, self._finger) if f})
        if len(links) != 2:
            raise GeometryError(f"{robot.name}: expected two finger links with collision pieces moving with the opening, "
                                f"found {len(links)} ({links})")
        for a, b, f in zip(at_zero, at_max, self._finger):
            if f:
                d = (b[:3, 3] - a[:3, 3]) / np.linalg.norm(b[:3, 3] - a[:3, 3])
                if abs(d[0]) < 1 - 1e-6:
                    raise GeometryError(f"{robot.name}: the fingers must move along the tool frame's x axis (they move along {np.round(d, 3).tolist()})")
        # the finger joints are prismatic and linear in the opening: their poses interpolate exactly
        self._at_zero = at_zero
        self._rate = [(b[:3, 3] - a[:3, 3]) / self.max_opening for a, b in zip(at_zero, at_max)]
        self._cache: dict[float, tuple[list[HandBox], list[HandPiece]]] = {}
        self._pad = np.zeros(len(self._idx), dtype=bool)
        # each finger's pad: its piece whose inner face (towards x = 0) is nearest the centre
        boxes = self.boxes(self.max_opening)
        for link in links:
            mine = [k for k, i in enumerate(self._idx) if self._finger[k] and robot.collision_pieces[i].link == link]
            inner = [min(abs(boxes[k].lo[0]), abs(boxes[k].hi[0])) for k in mine]
            self._pad[mine[int(np.argmin(inner))]] = True
        self._finger_links = tuple(links)
        self._cache.clear()

    def _poses(self, opening: float) -> list[np.ndarray]:
        """Tool-frame poses of the hand pieces at ``opening`` (forward kinematics)."""
        self._kin.update(self._q, opening, jacobians=False)
        T_ee_world = np.linalg.inv(self._kin.frame_pose(self.robot.ee_frame_id))
        poses = self._kin.piece_poses()
        return [T_ee_world @ poses[i] for i in self._idx]

    def _at(self, opening: float) -> tuple[list[HandBox], list[HandPiece]]:
        key = round(float(opening), 6)
        hit = self._cache.get(key)
        if hit is None:
            boxes: list[HandBox] = []
            pieces: list[HandPiece] = []
            for i, T0, rate, (support, radius), finger in zip(self._idx, self._at_zero, self._rate, self._support, self._finger):
                piece = self.robot.collision_pieces[i]
                T = T0.copy()
                T[:3, 3] += key * rate
                pts = support @ T[:3, :3].T + T[:3, 3]
                pad = bool(self._pad[len(boxes)])
                boxes.append(HandBox(piece.name, pts.min(axis=0) - radius, pts.max(axis=0) + radius, bool(finger), pad))
                pieces.append(HandPiece(piece.name, piece.shape, T))
            if len(self._cache) > 4096:
                self._cache.clear()
            hit = self._cache[key] = (boxes, pieces)
        return hit

    def boxes(self, opening: float) -> list[HandBox]:
        """Bounding boxes (tool frame) of the hand pieces with the fingers at ``opening`` (m)."""
        return self._at(opening)[0]

    def pieces(self, opening: float) -> list[HandPiece]:
        """Exact shapes and tool-frame poses of the hand pieces at ``opening`` (m)."""
        return self._at(opening)[1]

    def pad_region(self) -> PadRegion:
        """Where the finger pads overlap across the closing gap (tool frame, m)."""
        pads = [b for b in self.boxes(self.max_opening) if b.pad]
        half_y = float(min(min(-b.lo[1], b.hi[1]) for b in pads))
        return PadRegion(half_y, float(max(b.lo[2] for b in pads)), float(min(b.hi[2] for b in pads)))

    def pad_names(self) -> tuple[str, ...]:
        """Names of the two pad pieces (``RobotModel.collision_pieces`` names)."""
        return tuple(b.name for b in self.boxes(self.max_opening) if b.pad)

    def finger_thickness(self) -> float:
        """The thicker finger's extent along the closing axis (m): all its pieces together."""
        boxes = self.boxes(self.max_opening)
        out = 0.0
        for link in self._finger_links:
            mine = [b for b, i in zip(boxes, self._idx) if b.finger and self.robot.collision_pieces[i].link == link]
            out = max(out, max(b.hi[0] for b in mine) - min(b.lo[0] for b in mine))
        return float(out)

    def pad_size(self) -> tuple[float, float]:
        """The narrower pad's face (m): its width across the closing axis (tool y) and its length
        along the approach (tool z), from the URDF's collision geometry."""
        pads = [b for b in self.boxes(self.max_opening) if b.pad]
        return (float(min(b.hi[1] - b.lo[1] for b in pads)), float(min(b.hi[2] - b.lo[2] for b in pads)))

    def pad_physics(self) -> PadPhysics:
        """The pads' contact physics (:func:`kpamctl.grasp.pad_physics.pad_of` on :meth:`pad_size`)."""
        return pad_of(*self.pad_size())

    @property
    def max_grip_force(self) -> float:
        """The most (N) a plan grips with: the gripper's ``GripperSpec.max_grip_force``."""
        return float(self.robot.gripper.max_grip_force) if self.robot.gripper else 0.0

    @property
    def default_grip_force(self) -> float:
        """The force (N) grasps are checked at and the least a plan grips with."""
        return float(self.robot.gripper.default_grip_force) if self.robot.gripper else 0.0

    def finger_reach(self) -> float:
        """How far (m) the fingertips reach past the tool frame along the approach (tool +z)."""
        return float(max(b.hi[2] for b in self.boxes(self.max_opening) if b.finger))


def _vertices(shape: coal.ShapeBase) -> np.ndarray | None:
    """Vertices (piece frame) of a Coal convex shape; None for primitives."""
    if isinstance(shape, (coal.Box, coal.Sphere, coal.Capsule, coal.Cylinder)):
        return None
    pts = shape.points() if callable(getattr(shape, "points", None)) else None
    if pts is None:
        raise GeometryError(f"hand piece of type {type(shape).__name__}: no vertices for its bounding box")
    return np.asarray([np.asarray(p) for p in pts], dtype=float)
