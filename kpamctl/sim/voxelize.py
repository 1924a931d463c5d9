"""The true solid on the judges' grid, for the simulator: a thin front to
:mod:`kpamctl.geometry.solid`, the one voxeliser that ``kpamctl check --truth`` and ``kpamctl
simulate`` share (majority of x, y, z ray-parity votes, centres within the mesh's bounds; numpy, no
open3d import).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kpamctl.geometry.solid import solid_occupancy, truth_occupancy
from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.truth_file import TruthArrays

__all__ = ["solid_occupancy", "truth_grid", "truth_occupancy"]


def truth_grid(vertices: np.ndarray, triangles: np.ndarray, support_z: float, voxel: float) -> OccupancyGrid:
    """The grid both judges build for a true mesh (``vertices`` V×3 m, ``triangles`` T×3) resting on
    ``support_z`` (m), at ``voxel`` (m): :func:`kpamctl.geometry.solid.truth_occupancy` on these arrays."""
    V = np.asarray(vertices, float)
    truth = TruthArrays(path=Path("<arrays>"), category="", vertices=V, triangles=np.asarray(triangles, np.int64),
                        keypoint_names=[], keypoints=np.zeros((0, 3)), support_z=float(support_z), T_world_object=None)
    return truth_occupancy(truth, voxel)
