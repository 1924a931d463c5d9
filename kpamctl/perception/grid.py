"""The observation grid: perception's runtime input definition, which training samples share.

Frame O: z up from the support plane, x the camera's forward direction projected on it, its origin
under the middle of the observed object's points (or where the optical axis meets the support when
too few points are seen). The category's 32³ occupancy grid sits in O, centred on the origin in x
and y, from one voxel under the support up. The generator (:mod:`kpamctl.synth.dataset`) writes
its samples in these terms; nothing here depends on it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from kpamctl.category import CATEGORIES

SAMPLE_FORMAT = "kpamctl-synth-sample-1"
"""Format tag of a training sample (``kpamctl synth-dataset``)."""
GRID_N = 32
"""Voxels along each side of the grid."""


class _VoxelSizes(Mapping[str, float]):
    """Category → ``Category.voxel_size_m``, read from :data:`kpamctl.category.CATEGORIES` on each
    lookup (so a category registered later is in it)."""

    def __getitem__(self, category: str) -> float:
        return CATEGORIES[category].voxel_size_m

    def __iter__(self) -> Iterator[str]:
        return iter(CATEGORIES)

    def __len__(self) -> int:
        return len(CATEGORIES)


VOXEL_SIZE: Mapping[str, float] = _VoxelSizes()
"""Metres, by category (``Category.voxel_size_m``)."""
MIN_POINTS = 20
"""Observed points needed to centre frame O on the object."""
CROP_MARGIN = 8
"""Pixels around the object's mask in the depth crop the networks see."""


def observation_frame(points_world: np.ndarray, T_world_camera: np.ndarray, support_z: float) -> np.ndarray:
    """The 4×4 pose of observation frame O (module docstring) from observed object points (world, m)."""
    forward = T_world_camera[:3, 2].copy()
    forward[2] = 0.0
    x = forward / np.linalg.norm(forward)
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    if len(points_world) >= MIN_POINTS:
        local = points_world @ R
        centre_xy = 0.5 * (local[:, :2].min(axis=0) + local[:, :2].max(axis=0))
        origin = R @ np.array([centre_xy[0], centre_xy[1], 0.0])
    else:
        eye, axis = T_world_camera[:3, 3], T_world_camera[:3, 2]
        s = (support_z - eye[2]) / axis[2] if abs(axis[2]) > 1e-6 else 0.0
        origin = eye + s * axis
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [origin[0], origin[1], support_z]
    return T


def grid_origin(category: str) -> np.ndarray:
    """Minimum corner (frame O, metres) of the category's occupancy grid."""
    h = VOXEL_SIZE[category]
    return np.array([-GRID_N / 2 * h, -GRID_N / 2 * h, -h])
