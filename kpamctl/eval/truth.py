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

TRUTH_VOXEL = 0.0025  # m: the true mesh is voxelised this finely for the collision re-check
OCCUPANCY_RAYS = 3  # ray-parity votes per voxel centre (odd: a majority decides)


def load_truth(path: str | Path, voxel_size: float = TRUTH_VOXEL) -> ObjectModel:
    """The true object of a ``*.truth.npz``: keypoints (world) and the solid mesh voxelised on a
    world-axis grid whose layers start at the support plane, as convex pieces."""
    import open3d as o3d

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable archive is bad input
        raise InputError(f"{path}: not a readable truth file: {exc}") from None
    for key in ("vertices", "triangles", "keypoint_names", "keypoints", "category"):
        if key not in data:
            raise InputError(f"{path}: truth file lacks '{key}'")
    V, F = np.asarray(data["vertices"], float), np.asarray(data["triangles"], np.uint32)
    support = float(data.get("support_z", V[:, 2].min()))
    lo, hi = V.min(axis=0) - voxel_size, V.max(axis=0) + voxel_size
    lo[2] = support - voxel_size
    n = np.ceil((hi - lo) / voxel_size).astype(int)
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
    names = [str(s) for s in data["keypoint_names"]]
    keypoints = {name: np.asarray(data["keypoints"][i], float) for i, name in enumerate(names)}
    pieces = exact_pieces(grid)  # judge the truth as it is
    return ObjectModel(str(data["category"]), keypoints, pieces, occupancy=grid, mesh=(V, F), source=str(path))
