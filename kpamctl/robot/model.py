"""``RobotModel``: a typed wrapper around a Pinocchio model of a fixed-base arm with a gripper.

Conventions (everywhere in this module):

* lengths in metres, angles in radians, joint velocities in rad/s (m/s for prismatic joints);
* poses are 4×4 homogeneous ``numpy`` arrays ``T_world_frame`` (maps frame coordinates to world);
* ``q`` holds exactly the joints the planner moves (``RobotModel.joint_names``, ``nq`` of them);
* the gripper ``opening`` (distance between the finger pads, metres) is a *parameter* of a state,
  not part of ``q``: it places the finger joints (and so the finger collision pieces and frames),
  but no Jacobian has a column for it;
* Jacobians are in the LOCAL_WORLD_ALIGNED convention: rows ``[v; ω]`` are the world-frame linear
  velocity of the frame origin (or of the given point) and the world-frame angular velocity.

Hot paths (the optimiser's inner loop) should use a ``Kinematics`` workspace from
``RobotModel.kinematics()``: one ``update(q, opening)`` runs forward kinematics, the joint
Jacobians and all frame placements once; every query after it reuses them. The convenience
methods on ``RobotModel`` (``frame_pose(q, …)`` …) each run a full update on a shared workspace. The
workspace is :class:`kpamctl.robot.kinematics.Kinematics` (also importable from here).

The built-in ``iiwa14_wsg50`` model (``models/iiwa14_wsg50.urdf``) was written for kpamctl from
published parameters of the KUKA LBR iiwa 14 R820 (axis spacing 0.360/0.420/0.400/0.126 m, limits
±170/±120/±170/±120/±170/±120/±175°, maximum speeds 85/85/100/75/130/135/135 °/s — KUKA, "LBR iiwa
7 R800, LBR iiwa 14 R820 Specification", section "Axis data") and of the Weiss Robotics / Schunk
WSG 50-110 gripper (110 mm stroke, each finger 0–55 mm). Collision geometry, masses and inertias
are plausible approximations, not manufacturer CAD.

Why one module: one class, RobotModel, whose methods share the Pinocchio model, the gripper
description and the collision pieces; the kinematics workspace is its own class in it because it
caches the same frames.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from kpamctl.errors import GeometryError, InputError
from kpamctl.robot.builtin import BUILTIN_ROBOTS, ToolFrame
from kpamctl.robot.collision import (
    CollisionPair,
    CollisionPiece,
    build_pieces,
    fuse_capsules,
    parse_collision_elements,
    read_urdf,
    self_collision_pairs,
)
from kpamctl.robot.gripper import BUILTIN_GRIPPERS, GripperJoint, GripperSpec, add_tool_frame
from kpamctl.robot.kinematics import FrameRef, Kinematics

__all__ = ["BUILTIN_GRIPPERS", "GripperJoint", "GripperSpec", "Kinematics", "RobotModel", "load_robot"]

_OPENING_TOL = 1e-9  # m


class RobotModel:
    """Kinematics and convex collision geometry of a fixed-base robot (see module docstring).

    Build with ``RobotModel.builtin(name)`` or ``RobotModel.from_urdf(path, ee_frame=...)``.
    """

    # ------------------------------------------------------------------ construction

    def __init__(
        self,
        *,
        name: str,
        urdf_path: Path,
        pin_model: pin.Model,
        ee_frame: str,
        pieces: Sequence[CollisionPiece],
        gripper: GripperSpec | None,
        locked_joints: Mapping[str, float],
        self_collision_exclude: Iterable[tuple[str, str]] = (),
        urdf_text: str | None = None,
        package_dirs: Sequence[Path] = (),
    ):
        """Use ``builtin`` or ``from_urdf``; this constructor expects validated inputs."""
        m = pin_model
        self.name = name
        self.urdf_path = urdf_path
        self.urdf_text: str = urdf_text if urdf_text is not None else urdf_path.read_text(encoding="utf-8")
        """The URDF as loaded (with a built-in's added tool frame): what the simulator and viewer read."""
        self.package_dirs: tuple[Path, ...] = tuple(package_dirs)
        """Folders searched for the URDF's ``package://`` meshes."""
        self._model = m
        where = str(urdf_path)

        # Joint roles. Pinocchio joint 0 is the universe; every other joint is 1-DoF (validated).
        driven = {gj.name for gj in gripper.joints} if gripper else set()
        arm_ids = [j for j in range(1, m.njoints) if m.names[j] not in driven and m.names[j] not in locked_joints]
        self._arm_joint_ids = tuple(arm_ids)
        self.joint_names: tuple[str, ...] = tuple(m.names[j] for j in arm_ids)
        self.nq: int = len(arm_ids)
        idx = np.array([m.joints[j].idx_q for j in arm_ids], dtype=int)
        self._arm_idx = idx
        self._arm_prefix = bool(np.array_equal(idx, np.arange(self.nq)))

        self.lower = _readonly(m.lowerPositionLimit[idx])
        """Lower position limits of ``q`` (rad, or m for prismatic joints)."""
        self.upper = _readonly(m.upperPositionLimit[idx])
        """Upper position limits of ``q`` (rad, or m for prismatic joints)."""
        self.velocity_limits = _readonly(m.velocityLimit[[m.joints[j].idx_v for j in arm_ids]])
        """Maximum joint speeds (rad/s, or m/s for prismatic joints), positive."""

        # Full Pinocchio configuration template: locked joints at their values.
        q_full = pin.neutral(m)
        for jname, val in locked_joints.items():
            q_full[m.joints[m.getJointId(jname)].idx_q] = val
        self._gripper = gripper
        self._grip_idx = np.array(
            [m.joints[m.getJointId(gj.name)].idx_q for gj in gripper.joints] if gripper else [], dtype=int
        )
        self._grip_ratio = np.array([gj.ratio for gj in gripper.joints] if gripper else [], dtype=float)
        self._grip_offset = np.array([gj.offset for gj in gripper.joints] if gripper else [], dtype=float)
        self._q_full_template = q_full

        # Frames: name -> id, preferring link (BODY) frames over joint frames of the same name.
        rank = {pin.FrameType.BODY: 0, pin.FrameType.OP_FRAME: 1, pin.FrameType.FIXED_JOINT: 2, pin.FrameType.JOINT: 3}
        ids: dict[str, int] = {}
        for fid, fr in enumerate(m.frames):
            old = ids.get(fr.name)
            if old is None or rank.get(fr.type, 9) < rank.get(m.frames[old].type, 9):
                ids[fr.name] = fid
        self._frame_ids = ids
        if ee_frame not in ids:
            raise GeometryError(f"{where}: end-effector frame {ee_frame!r} not found; frames: {sorted(ids)}")
        self.ee_frame: str = ee_frame
        self.ee_frame_id: int = ids[ee_frame]

        # Collision pieces and the self-collision filter.
        self.collision_pieces: tuple[CollisionPiece, ...] = tuple(pieces)
        self._piece_frames = np.array([p.frame_id for p in pieces], dtype=int)
        self._piece_se3 = [pin.SE3(p.T_frame_piece[:3, :3].copy(), p.T_frame_piece[:3, 3].copy()) for p in pieces]
        arm_set = set(arm_ids)

        def moving_body(j: int) -> int:
            while j != 0 and j not in arm_set:
                j = m.parents[j]
            return j

        body_links = {fr.name: moving_body(fr.parentJoint) for fr in m.frames if fr.type == pin.FrameType.BODY}
        body_parent = {j: moving_body(m.parents[j]) for j in arm_ids}
        self._link_body = body_links
        self._ee_body = moving_body(m.frames[self.ee_frame_id].parentJoint)
        self._pairs = tuple(self_collision_pairs(pieces, body_links, body_parent, self_collision_exclude))

        self._ws = Kinematics(self)

    @classmethod
    def builtin(cls, name: str) -> RobotModel:
        """A robot shipped with kpamctl (``kpamctl.robot.builtin.BUILTIN_ROBOTS``), by name."""
        if name not in BUILTIN_ROBOTS:
            raise InputError(f"unknown built-in robot {name!r}; available: {sorted(BUILTIN_ROBOTS)}")
        entry = BUILTIN_ROBOTS[name]
        if entry.requires and not entry.urdf.is_file():
            raise GeometryError(f"built-in robot {name!r} needs the {entry.requires!r} package (pip install {entry.requires}); "
                                f"{entry.urdf} not found")
        robot = cls.from_urdf(entry.urdf, ee_frame=entry.ee_frame, package_dirs=list(entry.package_dirs) or None,
                              gripper=BUILTIN_GRIPPERS.get(name), name=name, tool_frame=entry.tool_frame)
        if robot.nq != entry.dof:
            raise GeometryError(f"{entry.urdf}: built-in {name!r} has {robot.nq} joints, catalogue says {entry.dof}")
        return robot

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        ee_frame: str,
        package_dirs: str | Path | Sequence[str | Path] | None = None,
        *,
        gripper: GripperSpec | None = None,
        locked_joints: Mapping[str, float] | None = None,
        self_collision_exclude: Iterable[tuple[str, str]] = (),
        name: str | None = None,
        tool_frame: ToolFrame | None = None,
    ) -> RobotModel:
        """Load a fixed-base robot from a URDF file.

        ``ee_frame``: tool frame name (a link or joint of the URDF). ``package_dirs``: folders
        searched for ``package://`` mesh references (each the package itself or its parent).
        ``gripper``: joints driven by the opening parameter; ``locked_joints``: joints held at a
        fixed value (rad or m); every other joint is moved by the planner and must be a 1-DoF
        revolute or prismatic joint with finite limits. ``self_collision_exclude``: extra link
        pairs never checked against each other. ``tool_frame``: a fixed frame added to the URDF
        as it is loaded (a built-in's tool frame). Collision meshes become their convex hulls.

        Raises ``GeometryError`` (message names the file) for a missing or unparsable URDF, an
        unknown ``ee_frame`` or joint name, unsupported joints, bad geometry or missing meshes.
        """
        urdf_path = Path(path)
        text, root = read_urdf(urdf_path)
        where = str(urdf_path)
        if tool_frame is not None:
            add_tool_frame(root, tool_frame, urdf_path)
            text = ET.tostring(root, encoding="unicode")
        if package_dirs is None:
            pdirs: list[Path] = []
        elif isinstance(package_dirs, str | Path):
            pdirs = [Path(package_dirs)]
        else:
            pdirs = [Path(p) for p in package_dirs]
        specs = fuse_capsules(parse_collision_elements(root, urdf_path, pdirs))
        try:
            model = pin.buildModelFromXML(text)
        except Exception as exc:  # Pinocchio raises ValueError / RuntimeError on invalid URDF
            raise GeometryError(f"{where}: Pinocchio cannot build a model: {exc}") from exc

        for j in range(1, model.njoints):
            jm = model.joints[j]
            if jm.nq != 1 or jm.nv != 1:
                raise GeometryError(
                    f"{where}: joint {model.names[j]!r} ({jm.shortname()}) is not a 1-DoF revolute or "
                    "prismatic joint; continuous joints must be written as revolute with limits"
                )
        locked = dict(locked_joints or {})
        names = set(model.names[1:])
        for jname in list(locked) + ([gj.name for gj in gripper.joints] if gripper else []):
            if jname not in names:
                raise GeometryError(f"{where}: joint {jname!r} not found; joints: {sorted(names)}")
        for jname, val in locked.items():
            _check_in_limits(model, jname, float(val), where, "locked value")
        if gripper is not None:
            if not (math.isfinite(gripper.max_opening) and gripper.max_opening > 0):
                raise GeometryError(f"{where}: gripper max_opening must be > 0, got {gripper.max_opening}")
            d = gripper.default_opening
            if d is not None and not (math.isfinite(d) and 0.0 <= d <= gripper.max_opening):
                raise GeometryError(f"{where}: gripper default_opening {d} outside 0 … {gripper.max_opening} m")
            for gj in gripper.joints:
                for opening in (0.0, gripper.max_opening):
                    _check_in_limits(model, gj.name, gj.offset + gj.ratio * opening, where, f"opening {opening} m")
        for j in range(1, model.njoints):
            if model.names[j] in locked or (gripper and model.names[j] in {g.name for g in gripper.joints}):
                continue
            jm = model.joints[j]
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            vel = model.velocityLimit[jm.idx_v]
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise GeometryError(f"{where}: joint {model.names[j]!r} needs finite limits lower < upper")
            if not (np.isfinite(vel) and vel > 0):
                raise GeometryError(f"{where}: joint {model.names[j]!r} needs a velocity limit > 0")

        if all(model.names[j] in locked or (gripper and model.names[j] in {g.name for g in gripper.joints})
               for j in range(1, model.njoints)):
            raise GeometryError(f"{where}: the robot has no joint left for the planner to move")
        body_ids = {fr.name: fid for fid, fr in enumerate(model.frames) if fr.type == pin.FrameType.BODY}
        pieces = build_pieces(specs, body_ids, where)
        return cls(
            name=name or root.get("name") or urdf_path.stem,
            urdf_path=urdf_path,
            pin_model=model,
            ee_frame=ee_frame,
            pieces=pieces,
            gripper=gripper,
            locked_joints=locked,
            self_collision_exclude=self_collision_exclude,
            urdf_text=text,
            package_dirs=pdirs,
        )

    # ------------------------------------------------------------------ description

    @property
    def pinocchio_model(self) -> pin.Model:
        """The full Pinocchio model (gripper and locked joints included; do not modify)."""
        return self._model

    def urdf_root(self) -> ET.Element:
        """The URDF as loaded (``urdf_text``), freshly parsed (the caller may modify it)."""
        return ET.fromstring(self.urdf_text)

    @property
    def gripper(self) -> GripperSpec | None:
        """How the opening drives the finger joints; ``None`` for a robot without a gripper."""
        return self._gripper

    @property
    def max_opening(self) -> float:
        """Largest gripper opening (m); 0 for a robot without a gripper."""
        return self._gripper.max_opening if self._gripper else 0.0

    @property
    def default_opening(self) -> float:
        """Opening (m) used when a call passes ``opening=None`` (fully open unless specified)."""
        g = self._gripper
        if g is None:
            return 0.0
        return g.max_opening if g.default_opening is None else g.default_opening

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names accepted wherever a frame is asked for."""
        return tuple(self._frame_ids)

    @property
    def link_names(self) -> tuple[str, ...]:
        """URDF link names (each has a frame of the same name)."""
        return tuple(self._link_body)

    def frame_id(self, frame: FrameRef) -> int:
        """Pinocchio frame index of ``frame`` (a name, or an index that is checked)."""
        if isinstance(frame, int | np.integer):
            if 0 <= frame < len(self._model.frames):
                return int(frame)
            raise InputError(f"{self.name}: frame index {frame} out of range")
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise InputError(f"{self.name}: unknown frame {frame!r}; frames: {sorted(self._frame_ids)}") from None

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> bool:
        """Whether ``q`` (rad) lies within the position limits, widened by ``tol`` (rad)."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ------------------------------------------------------------------ kinematics

    def kinematics(self) -> Kinematics:
        """A new workspace with its own ``pin.Data`` (use one per thread / hot loop)."""
        return Kinematics(self)

    def frame_pose(self, q: np.ndarray, frame: FrameRef, opening: float | None = None) -> np.ndarray:
        """World pose ``T_world_frame`` (4×4, metres) at ``q`` (rad). ``opening`` (m) matters only for
        frames carried by the fingers."""
        ws = self._ws
        ws.update(q, opening, jacobians=False)
        return ws.frame_pose(frame)

    def ee_pose(self, q: np.ndarray) -> np.ndarray:
        """World pose of the end-effector frame ``ee_frame`` (4×4, metres) at ``q`` (rad)."""
        return self.frame_pose(q, self.ee_frame_id)

    def frame_jacobian(self, q: np.ndarray, frame: FrameRef, opening: float | None = None) -> np.ndarray:
        """6×nq LOCAL_WORLD_ALIGNED Jacobian of ``frame`` at ``q``: rows ``[v (m/rad); ω (1)]``."""
        ws = self._ws
        ws.update(q, opening)
        return ws.frame_jacobian(frame)

    def point_jacobian(
        self, q: np.ndarray, frame: FrameRef, point_world: np.ndarray, opening: float | None = None
    ) -> np.ndarray:
        """3×nq Jacobian (m/rad) of the world point ``point_world`` (m, at ``q``) rigidly attached
        to ``frame``: ``J_v + ω × r`` with ``r = point − frame origin``."""
        ws = self._ws
        ws.update(q, opening)
        return ws.point_jacobian(frame, point_world)

    def collision_poses(self, q: np.ndarray, opening: float | None = None) -> np.ndarray:
        """World poses (N×4×4, metres) of ``collision_pieces`` at ``q`` (rad) and ``opening`` (m)."""
        ws = self._ws
        ws.update(q, opening, jacobians=False)
        return ws.piece_poses()

    def collision_transforms(self, q: np.ndarray, opening: float | None = None) -> list[coal.Transform3s]:
        """World poses of ``collision_pieces`` as new ``coal.Transform3s`` objects (for ``coal.distance``)."""
        ws = self._ws
        ws.update(q, opening, jacobians=False)
        return [coal.Transform3s(t) for t in ws.piece_transforms()]

    # ------------------------------------------------------------------ self-collision

    def hand_piece_indices(self) -> tuple[int, ...]:
        """Indices of the collision pieces that move rigidly with the tool frame (last link, gripper
        housing and fingers): the ones that may touch a grasped object."""
        return tuple(i for i, p in enumerate(self.collision_pieces) if self._link_body.get(p.link) == self._ee_body)

    def hand_links(self) -> tuple[str, ...]:
        """Links that move rigidly with the tool frame under ``q`` (last link, gripper, fingers)."""
        return tuple(n for n, b in self._link_body.items() if b == self._ee_body)

    def self_collision_pairs(self) -> tuple[CollisionPair, ...]:
        """Piece-index pairs to check for self-collision: all pairs except pieces on the same moving
        body or on adjacent bodies (this excludes the gripper internals: housing, fingers and the
        last arm link move together under ``q``), and the ``self_collision_exclude`` link pairs."""
        return self._pairs

    def self_distances(self, q: np.ndarray, opening: float | None = None) -> np.ndarray:
        """Signed distance (m, negative = penetration) of every ``self_collision_pairs()`` pair."""
        ws = self._ws
        ws.update(q, opening, jacobians=False)
        tfs = ws.piece_transforms()
        shapes = [p.shape for p in self.collision_pieces]
        req = coal.DistanceRequest()
        out = np.empty(len(self._pairs))
        for k, (a, b) in enumerate(self._pairs):
            res = coal.DistanceResult()
            out[k] = coal.distance(shapes[a], tfs[a], shapes[b], tfs[b], req, res)
        return out

    # ------------------------------------------------------------------ internals

    def _opening(self, opening: float | None) -> float:
        if opening is None or self._gripper is None:
            return self.default_opening
        o = float(opening)
        if not (-_OPENING_TOL <= o <= self._gripper.max_opening + _OPENING_TOL):
            raise InputError(f"{self.name}: gripper opening {o} m outside 0 … {self._gripper.max_opening} m")
        return min(max(o, 0.0), self._gripper.max_opening)

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, ee_frame={self.ee_frame!r}, pieces={len(self.collision_pieces)})"


def load_robot(ref) -> RobotModel:
    """The robot a spec names (a ``kpamctl.spec.model.RobotRef``): built-in or a user URDF."""
    if ref.builtin:
        return RobotModel.builtin(ref.name)
    return RobotModel.from_urdf(ref.urdf, ee_frame=ref.ee_frame, package_dirs=list(ref.package_dirs) or None)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _check_in_limits(model: pin.Model, jname: str, val: float, where: str, what: str) -> None:
    jm = model.joints[model.getJointId(jname)]
    lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
    if not (math.isfinite(val) and lo - 1e-9 <= val <= hi + 1e-9):
        raise GeometryError(f"{where}: joint {jname!r}: {what} gives {val}, outside its limits [{lo}, {hi}]")
