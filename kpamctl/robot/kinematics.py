"""``Kinematics``: the reusable kinematics workspace of one ``RobotModel`` (own ``pin.Data``) for
the hot paths: one ``update(q, opening)``, then frame poses, frame and point Jacobians
(LOCAL_WORLD_ALIGNED) and collision-piece poses from it. Conventions as in
:mod:`kpamctl.robot.model`. It reads the robot model's underscored fields (private to
:mod:`kpamctl.robot` by convention)."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from kpamctl.errors import InputError

if TYPE_CHECKING:
    from kpamctl.robot.model import RobotModel

FrameRef = str | int
"""A frame given by name or by Pinocchio frame index (``RobotModel.frame_id``)."""

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

_STAMPS = itertools.count(1)
"""Update stamps, unique across all workspaces of the process."""

EARLIER_STATES = 3
"""States before the last one that a workspace remembers, so that an update back to one of them
gets its stamp again (an SQP iterate, then up to two rejected trial points)."""


class Kinematics:
    """A reusable kinematics workspace for one ``RobotModel`` (own ``pin.Data``).

    Call ``update(q, opening)`` once per configuration, then query any number of frames, points
    and collision pieces; results refer to the last update. Not thread-safe; make one per thread.
    """

    def __init__(self, robot: RobotModel):
        self.robot = robot
        self._model = robot._model
        self._data = robot._model.createData()
        self._oMf = self._data.oMf  # cached proxy: attribute access on pin.Data costs ~0.5 µs
        self._q_full = robot._q_full_template.copy()
        self._nframes = len(robot._model.frames)
        self._S = np.zeros((3, 6))
        self._S[:, :3] = np.eye(3)
        self._w6 = np.zeros(6)
        self._tfs = [coal.Transform3s() for _ in robot.collision_pieces]
        frames = sorted({int(f) for f in robot._piece_frames})
        self._pieces = (frames, np.array([frames.index(int(f)) for f in robot._piece_frames], dtype=int),
                        np.array([p.T_frame_piece for p in robot.collision_pieces], dtype=float).reshape(-1, 4, 4))
        """Collision pieces: the frames they hang on, each piece's frame among them, their poses in it."""
        self._has_jac = False
        self._updated = False
        self.stamp = 0
        """Names the state of the last update: results derived from a workspace can be cached per
        (workspace, stamp). An update back to one of the EARLIER_STATES states before the last (an
        SQP back from rejected trial points) gets that state's stamp again."""
        self._earlier: list[tuple[bytes, float, bool, int]] = []
        self._q_key = b""
        self.q = np.zeros(robot.nq)
        """The configuration of the last update (rad)."""
        self.opening = robot.default_opening
        """The gripper opening of the last update (m)."""
        if robot._gripper is not None:
            self._q_full[robot._grip_idx] = robot._grip_offset + robot._grip_ratio * self.opening

    def update(self, q: np.ndarray, opening: float | None = None, *, jacobians: bool = True) -> None:
        """Compute forward kinematics and every frame placement at ``q`` (rad, shape ``(nq,)``) and
        gripper ``opening`` (m, ``None`` = the robot's default); with ``jacobians`` also the joint
        Jacobians needed by ``frame_jacobian`` / ``point_jacobian``.

        An update to the configuration and opening of the last one (Jacobians included if asked)
        changes nothing, not even ``stamp``: what was derived from the workspace stays valid; one
        back to one of the few states before gets that state's stamp."""
        r = self.robot
        q = np.asarray(q, dtype=float)
        if q.shape != (r.nq,):
            raise InputError(f"{r.name}: q must have shape ({r.nq},), got {q.shape}")
        if not np.isfinite(q).all():
            raise InputError(f"{r.name}: q contains NaN or infinity: {q.tolist()}")
        o = r._opening(opening) if r._gripper is not None else self.opening
        key = q.tobytes()  # the state compared by its bytes: cheaper than comparing arrays
        if self._updated and (self._has_jac or not jacobians) and o == self.opening and key == self._q_key:
            return
        earlier = self._earlier
        if self._updated:
            earlier.insert(0, (self._q_key, self.opening, self._has_jac, self.stamp))
            del earlier[EARLIER_STATES:]
        qf = self._q_full
        if r._arm_prefix:
            qf[: r.nq] = q
        else:
            qf[r._arm_idx] = q
        if r._gripper is not None:
            if o != self.opening:
                qf[r._grip_idx] = r._grip_offset + r._grip_ratio * o
                self.opening = o
        if jacobians:
            pin.computeJointJacobians(self._model, self._data, qf)
        else:
            pin.forwardKinematics(self._model, self._data, qf)
        pin.updateFramePlacements(self._model, self._data)
        self.q = q.copy()
        self._q_key = key
        self._has_jac = jacobians
        self._updated = True
        back = next((k for k, e in enumerate(earlier) if e[0] == key and e[1] == o and e[2] == jacobians), None)
        if back is not None:  # back to an earlier state: what was derived from it holds again
            self.stamp = earlier.pop(back)[3]
        else:
            self.stamp = next(_STAMPS)

    def _fid(self, frame: FrameRef) -> int:
        if not self._updated:
            raise RuntimeError("Kinematics.update(q) must be called before queries")
        if type(frame) is int and 0 <= frame < self._nframes:
            return frame
        return self.robot.frame_id(frame)

    def frame_placement(self, frame: FrameRef) -> pin.SE3:
        """World placement of ``frame`` as a ``pin.SE3`` (metres; a copy)."""
        return pin.SE3(self._oMf[self._fid(frame)])

    def frame_pose(self, frame: FrameRef) -> np.ndarray:
        """World pose ``T_world_frame`` (4×4, metres)."""
        return self._oMf[self._fid(frame)].homogeneous

    def frame_position(self, frame: FrameRef) -> np.ndarray:
        """World position of the origin of ``frame`` (3, metres)."""
        return self._oMf[self._fid(frame)].translation.copy()  # .translation aliases pin.Data

    def frame_poses(self) -> np.ndarray:
        """World poses of every frame (n_frames×4×4, metres), indexed by ``RobotModel.frame_id``."""
        self._fid(0)
        return np.array([M.homogeneous for M in self._oMf])

    def frame_jacobian(self, frame: FrameRef) -> np.ndarray:
        """6×nq LOCAL_WORLD_ALIGNED Jacobian of ``frame``: rows ``[v (m/rad); ω (1)]``."""
        fid = self._fid(frame)
        if not self._has_jac:
            raise RuntimeError("Kinematics.update(..., jacobians=True) is needed for Jacobians")
        J = pin.getFrameJacobian(self._model, self._data, fid, _LWA)
        r = self.robot
        return J[:, : r.nq] if r._arm_prefix else J[:, r._arm_idx]

    def point_jacobian(self, frame: FrameRef, point_world: np.ndarray) -> np.ndarray:
        """3×nq Jacobian (m/rad) of the world point ``point_world`` (m) rigidly attached to
        ``frame``: ``J_v + ω × r``, ``r = point_world − origin(frame)``."""
        fid = self._fid(frame)
        J = self.frame_jacobian(fid)
        x, y, z = (np.asarray(point_world, dtype=float) - self._oMf[fid].translation).tolist()
        S = self._S  # [I | -[r]x]: maps [v; ω] at the frame origin to the point's velocity
        S[0, 4] = z
        S[0, 5] = -y
        S[1, 3] = -z
        S[1, 5] = x
        S[2, 3] = y
        S[2, 4] = -x
        return S @ J

    def point_jacobian_along(self, frame: FrameRef, point_world: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """``directionᵀ · point_jacobian(frame, point_world)`` as an nq-vector (m/rad per unit of
        ``direction``) — the row a signed-distance linearisation needs, without the 3×nq matrix:
        ``nᵀ(J_v + ω × r) = nᵀ J_v + (r × n)ᵀ J_ω``."""
        fid = self._fid(frame)
        J = self.frame_jacobian(fid)
        nx, ny, nz = np.asarray(direction, dtype=float).tolist()
        x, y, z = (np.asarray(point_world, dtype=float) - self._oMf[fid].translation).tolist()
        w = self._w6
        w[:] = (nx, ny, nz, y * nz - z * ny, z * nx - x * nz, x * ny - y * nx)  # [n; r × n]
        return w @ J

    def jacobian_rows_along(self, frames: np.ndarray, points_world: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Many ``point_jacobian_along`` rows at once: row ``i`` is ``directions[i]ᵀ ·
        point_jacobian(frames[i], points_world[i])`` (m × nq, metres per radian per unit of
        direction), for ``m`` points (m, rigidly attached to the frame indices ``frames``).
        Each frame's Jacobian is fetched once; the rows come from one batched product
        ``[n; r × n]ᵀ J``, ``r`` the point less the frame's origin."""
        frames = np.asarray(frames, dtype=int)
        m = len(frames)
        if m == 0:
            return np.zeros((0, self.robot.nq))
        unique, inverse = np.unique(frames, return_inverse=True)
        J = np.empty((len(unique), 6, self.robot.nq))
        origin = np.empty((len(unique), 3))
        for k, fid in enumerate(unique.tolist()):
            J[k] = self.frame_jacobian(fid)
            origin[k] = self._oMf[fid].translation
        n = np.asarray(directions, dtype=float).reshape(m, 3)
        r = np.asarray(points_world, dtype=float).reshape(m, 3) - origin[inverse]
        w = np.empty((m, 6))
        w[:, :3] = n
        w[:, 3] = r[:, 1] * n[:, 2] - r[:, 2] * n[:, 1]
        w[:, 4] = r[:, 2] * n[:, 0] - r[:, 0] * n[:, 2]
        w[:, 5] = r[:, 0] * n[:, 1] - r[:, 1] * n[:, 0]
        return np.einsum("mk,mkj->mj", w, J[inverse])

    def piece_poses(self) -> np.ndarray:
        """World poses (N×4×4, metres) of ``robot.collision_pieces``."""
        self._fid(0)
        oMf = self._oMf
        frames, index, local = self._pieces
        return np.array([oMf[f].homogeneous for f in frames]).reshape(-1, 4, 4)[index] @ local

    def piece_transforms(self) -> list[coal.Transform3s]:
        """World poses of ``robot.collision_pieces`` as ``coal.Transform3s``, aligned with the pieces.

        The list and its transforms belong to this workspace and are overwritten in place by the
        next call; copy them (``coal.Transform3s(t)``) to keep them.
        """
        self._fid(0)
        oMf = self._oMf
        r = self.robot
        for tf, fid, M in zip(self._tfs, r._piece_frames, r._piece_se3):
            X = oMf[int(fid)] * M
            tf.setRotation(X.rotation)
            tf.setTranslation(X.translation)
        return self._tfs
