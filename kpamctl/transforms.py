"""Rigid transforms as 4×4 numpy arrays (metres, radians)."""

from __future__ import annotations

import numpy as np

RIGID_TOL = 1e-4
"""Largest deviation of a 4×4 transform's last row from [0, 0, 0, 1] and of its rotation from
orthonormal (|RᵀR − I|) that still counts as rigid."""


def rigid_problem(T: np.ndarray) -> str | None:
    """Why the finite 4×4 ``T`` is not a rigid transform, or None: its last row [0, 0, 0, 1], its
    rotation orthonormal with det +1 (each within :data:`RIGID_TOL`)."""
    if np.abs(T[3] - [0, 0, 0, 1]).max() > RIGID_TOL:
        return f"is not rigid: the last row must be [0, 0, 0, 1], got {T[3].tolist()}"
    R = T[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > RIGID_TOL:
        return f"is not rigid: its rotation is not orthonormal (|RᵀR − I| = {err:.3g})"
    if np.linalg.det(R) < 0:
        return "is not rigid: its rotation has det −1 (a reflection)"
    return None



def rotation_rpy(rpy: np.ndarray | list[float]) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (radians) about fixed X, then Y, then Z (URDF convention)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rotation_quat(wxyz: np.ndarray | list[float]) -> np.ndarray:
    """Rotation matrix of a quaternion [w, x, y, z] (normalised here)."""
    w, x, y, z = np.asarray(wxyz, dtype=float) / np.linalg.norm(wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def make_transform(rotation: np.ndarray | None = None, translation: np.ndarray | list[float] | None = None) -> np.ndarray:
    """A 4×4 transform from a 3×3 rotation and a translation in metres (identity where omitted)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation
    if translation is not None:
        T[:3, 3] = np.asarray(translation, dtype=float)
    return T


def translation(xyz: np.ndarray | list[float]) -> np.ndarray:
    """A pure translation (metres)."""
    return make_transform(translation=xyz)


def pose_from_spec(pose: dict | None) -> np.ndarray:
    """The 4×4 transform of a spec pose ``{xyz, rpy | rpy_deg | quat}`` (validated beforehand)."""
    pose = pose or {}
    R = None
    if "rpy" in pose:
        R = rotation_rpy(pose["rpy"])
    elif "rpy_deg" in pose:
        R = rotation_rpy(np.radians(pose["rpy_deg"]))
    elif "quat" in pose:
        R = rotation_quat(pose["quat"])
    return make_transform(R, pose.get("xyz", [0.0, 0.0, 0.0]))
