"""From frame O's grid to the world: the planner's occupancy grids are axis-aligned in the world.

Frame O is gravity-aligned, so it differs from the world by a yaw ψ about z and a translation; its
z layers already coincide with world layers (origin z = support − h). :func:`world_grid` builds a
world-axis grid of the same voxel size h, its z layers those of O and its x–y extent the box around
the rotated occupied region (grown by two voxels, beyond which no voxel can average above the threshold), and fills it by sampling the O-frame probabilities
trilinearly at s³ points per world voxel (s = :data:`SUPERSAMPLE`), averaging them and thresholding.
Only world voxels within two voxels of an O voxel above the threshold are sampled: no other can
average above it (trilinear samples are convex combinations of O voxels at most ≈ 1.7 voxels away).
The averaged probability of a world voxel is the mean over its volume of the trilinear interpolant,
so the resampling neither thins nor grows the shape beyond ≈ ½ voxel.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from kpamctl.geometry.voxels import OccupancyGrid

SUPERSAMPLE = 2


def world_grid(prob: np.ndarray, origin_obs: np.ndarray, voxel_size: float, T_world_obs: np.ndarray,
               threshold: float) -> tuple[OccupancyGrid, np.ndarray]:
    """The world-axis :class:`OccupancyGrid` of ``prob`` (N×N×N, frame O, origin ``origin_obs``)
    and its averaged probabilities (same shape as the grid). An all-empty ``prob`` gives a 1-voxel
    empty grid at the O-grid's corner."""
    h = float(voxel_size)
    R, t = T_world_obs[:3, :3], T_world_obs[:3, 3]
    occ = np.argwhere(prob > threshold)
    if len(occ) == 0:
        return OccupancyGrid(np.zeros((1, 1, 1), bool), R @ origin_obs + t, h), np.zeros((1, 1, 1), np.float32)
    # a world voxel can only average above the threshold within 2 O voxels of one that is above it
    n = np.array(prob.shape)
    lo_i, hi_i = np.maximum(occ.min(0) - 2, 0), np.minimum(occ.max(0) + 3, n)
    corners = np.array([[x, y, z] for x in (lo_i[0], hi_i[0]) for y in (lo_i[1], hi_i[1]) for z in (lo_i[2], hi_i[2])], float)
    world = (origin_obs + corners * h) @ R.T + t
    z0 = t[2] + origin_obs[2]  # world z of O's layer boundaries: z0 + k·h
    lo = np.floor((world.min(0) - [0, 0, z0]) / h)
    hi = np.ceil((world.max(0) - [0, 0, z0]) / h)
    lo[2], hi[2] = lo_i[2], hi_i[2]
    shape = (hi - lo).astype(int)
    origin_w = np.array([lo[0] * h, lo[1] * h, z0 + lo[2] * h])
    # only world voxels near an O voxel above the threshold can end above it: sample those
    hot = (occ + 0.5) * h + origin_obs
    hot_w = np.floor(((hot @ R.T + t) - origin_w) / h).astype(np.int64)
    cand = np.zeros(shape, dtype=bool)
    ok = ((hot_w >= 0) & (hot_w < shape)).all(axis=1)
    cand[tuple(hot_w[ok].T)] = True
    cand = ndimage.binary_dilation(cand, np.ones((5, 5, 5), bool))
    cells = np.argwhere(cand)
    s = SUPERSAMPLE
    sub = (np.arange(s) + 0.5) / s
    offs = np.stack(np.meshgrid(sub, sub, sub, indexing="ij"), axis=-1).reshape(-1, 3)
    pts_w = origin_w + ((cells[:, None, :] + offs[None]) * h).reshape(-1, 3)
    idx = ((pts_w - t) @ R - origin_obs) / h - 0.5  # continuous O-grid index (voxel centres at integers)
    samples = ndimage.map_coordinates(prob.astype(np.float32), idx.T, order=1, mode="constant", cval=0.0)
    p = np.zeros(shape, dtype=np.float32)
    p[tuple(cells.T)] = samples.reshape(len(cells), -1).mean(axis=1)
    return OccupancyGrid(p > threshold, origin_w, h), p
