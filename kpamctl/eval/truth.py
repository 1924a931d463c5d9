"""Ground truth of a synthetic frame, for judging plans: the true object's geometry and keypoints.

Read only by evaluation (``kpamctl check --truth``, benchmarks, ``eval``); nothing on the planning
path opens a truth file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kpamctl.errors import InputError
from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces
from kpamctl.object_model import ObjectModel
from kpamctl.truth_file import read_truth_file, truth_grid_extent

TRUTH_VOXEL = 0.0025  # m: the true mesh is voxelised this finely for the collision re-check
OCCUPANCY_RAYS = 3  # ray-parity votes per voxel centre (odd: a majority decides)


def load_truth(path: str | Path, voxel_size: float = TRUTH_VOXEL) -> ObjectModel:
    """The true object of a ``*.truth.npz``: keypoints (world) and the solid mesh voxelised on a
    world-axis grid whose layers start at the support plane, as convex pieces."""
    import open3d as o3d

    truth = read_truth_file(path)
    V, F = truth.vertices, truth.triangles.astype(np.uint32)
    lo, n = truth_grid_extent(truth, voxel_size)
    idx = np.stack(np.meshgrid(*(np.arange(k) for k in n), indexing="ij"), axis=-1).reshape(-1, 3)
    centres = (lo + (idx + 0.5) * voxel_size).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F))
    # inside by a majority of OCCUPANCY_RAYS ray-parity votes, and within the mesh's bounds: one
    # ray grazing a flat sole's edge miscounts, and marked a stray voxel under the support plane
    # (a resting shoe then "collided" with the table by one voxel)
    votes = scene.compute_occupancy(o3d.core.Tensor(centres), nsamples=OCCUPANCY_RAYS).numpy() > 0.5
    inside = votes & np.all((centres >= V.min(axis=0)) & (centres <= V.max(axis=0)), axis=1)
    grid = OccupancyGrid(inside.reshape(tuple(n)), lo, voxel_size)
    if not inside.any():
        raise InputError(f"{truth.path}: the true mesh encloses no volume at {voxel_size * 1000:g} mm")
    keypoints = {name: truth.keypoints[i].copy() for i, name in enumerate(truth.keypoint_names)}
    pieces = exact_pieces(grid)  # judge the truth as it is
    return ObjectModel(truth.category, keypoints, pieces, occupancy=grid, mesh=(V, F), source=str(truth.path))
