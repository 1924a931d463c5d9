"""The network input: the segmented observation in the object-centred, gravity-aligned frame O.

Frame O and its grid are the ones the training samples use (:func:`kpamctl.perception.grid.observation_frame`,
:func:`~kpamctl.perception.grid.grid_origin`, :data:`~kpamctl.perception.grid.GRID_N`, :data:`~kpamctl.perception.grid.VOXEL_SIZE`):
z = world up, x = the camera's horizontal viewing direction, origin at the centre of the observed
points' x–y box on the support; N³ = 32³ voxels of h metres (6 mm mugs, 12.5 mm shoes) from the
corner (−N/2·h, −N/2·h, −h). Voxel (i, j, k) ↔ O point ``origin + (i + ½, j + ½, k + ½)·h``.

The input grid has two channels (uint8 0/1, shape 2×N×N×N):

0. **observed** — the voxel holds at least one observed object point;
1. **known free** — the depth rays prove it empty (ShapeHD-style free space): its centre projects
   to pixel (u, v) of the crop window (rounded to the nearest pixel centre), that pixel has a depth
   return d (any surface: object, table, scene), and the centre's camera depth z satisfies
   z < d − m with m = ½·√3·h + :data:`FREE_NOISE_MARGIN` (the voxel's half diagonal plus the sensor
   noise), so the whole voxel lies in front of the surface the ray met. Observed voxels are not free.

Every other voxel is unknown (0 in both): behind a surface, outside the crop, or on a pixel without a
return. The crop window is the object mask's bounding box plus :data:`CROP_MARGIN` pixels — the window
the training samples store (``depth_crop``), so training and inference build the grid from the same
pixels with the same function, :func:`observation_grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import cast

import numpy as np

from kpamctl.perception.grid import CROP_MARGIN, GRID_N, VOXEL_SIZE, grid_origin, observation_frame

#: Depth-noise allowance (m) added to the voxel half diagonal before a voxel counts as free.
FREE_NOISE_MARGIN = 0.003
INPUT_CHANNELS = ("observed", "free")
#: Version of the input definition, stored with trained weights and checked when they are loaded.
INPUT_FORMAT = "kpamctl-obs-grid-1"


def input_spec(category: str) -> dict:
    """The input definition (JSON-serialisable) that trained weights are tied to."""
    return {
        "format": INPUT_FORMAT,
        "channels": list(INPUT_CHANNELS),
        "grid_n": GRID_N,
        "voxel_size": VOXEL_SIZE[category],
        "grid_origin": grid_origin(category).tolist(),
        "free_noise_margin": FREE_NOISE_MARGIN,
        "crop_margin_px": CROP_MARGIN,
        # the trained weights record this text: it names where frame O was defined when they were trained
        "frame": "observation frame O (kpamctl.synth.observation_frame): z up, x = horizontal viewing direction",
    }


@dataclass(frozen=True, eq=False)
class Observation:
    """One object's network input and the frame it lives in.

    ``grid``: uint8 (2, N, N, N), channels :data:`INPUT_CHANNELS`; ``points_obs``: observed object
    points (P×3, frame O, m); ``T_world_obs``: frame O in the world (4×4); ``origin`` (3,) and
    ``voxel_size`` (m): the grid in frame O; ``crop_box``: (u0, v0, u1, v1) end-exclusive pixels.
    """

    category: str
    grid: np.ndarray
    points_obs: np.ndarray
    T_world_obs: np.ndarray
    origin: np.ndarray
    voxel_size: float
    crop_box: tuple[int, int, int, int]

    def to_world(self, points_obs: np.ndarray) -> np.ndarray:
        """Frame-O points (…×3, m) in the world."""
        return points_obs @ self.T_world_obs[:3, :3].T + self.T_world_obs[:3, 3]


def crop_box_of(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(u0, v0, u1, v1), end-exclusive: the bounding box of ``mask`` (bool H×W) + :data:`CROP_MARGIN` px."""
    rows, cols = np.nonzero(mask)
    h, w = mask.shape
    return (
        max(int(cols.min()) - CROP_MARGIN, 0),
        max(int(rows.min()) - CROP_MARGIN, 0),
        min(int(cols.max()) + CROP_MARGIN + 1, w),
        min(int(rows.max()) + CROP_MARGIN + 1, h),
    )


@lru_cache(maxsize=8)
def _unit_centres(n: int) -> np.ndarray:
    idx = np.stack(np.meshgrid(*(np.arange(n),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    c = idx.astype(np.float64) + 0.5
    c.setflags(write=False)
    return c


def voxel_centres(origin: np.ndarray, voxel_size: float, n: int = GRID_N) -> np.ndarray:
    """Centres (n³×3, m, grid frame) of all voxels in C order of (i, j, k)."""
    return np.asarray(origin, dtype=np.float64) + _unit_centres(n) * float(voxel_size)


def observation_grid(
    points_obs: np.ndarray,
    depth_crop: np.ndarray,
    crop_box: tuple[int, int, int, int] | np.ndarray,
    K: np.ndarray,
    T_world_camera: np.ndarray,
    T_world_obs: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    n: int = GRID_N,
) -> np.ndarray:
    """The 2-channel input grid (uint8 (2, n, n, n)) of the module docstring.

    ``points_obs``: observed object points (P×3, frame O, m); ``depth_crop``: the frame's depth
    (metres, 0 = no return) inside ``crop_box`` = (u0, v0, u1, v1); ``K`` intrinsics;
    ``T_world_camera``, ``T_world_obs`` poses (4×4); ``origin``/``voxel_size``: the grid in frame O.
    """
    h = float(voxel_size)
    origin = np.asarray(origin, dtype=np.float64)
    grid = np.zeros((2, n, n, n), dtype=np.uint8)
    pts = np.asarray(points_obs, dtype=np.float64)
    if len(pts):
        idx = np.floor((pts - origin) / h).astype(np.int64)
        ok = ((idx >= 0) & (idx < n)).all(axis=1)
        i, j, k = idx[ok].T
        grid[0, i, j, k] = 1
    T_cam_obs = np.linalg.inv(np.asarray(T_world_camera, dtype=np.float64)) @ np.asarray(T_world_obs, dtype=np.float64)
    pc = voxel_centres(origin, h, n) @ T_cam_obs[:3, :3].T + T_cam_obs[:3, 3]
    z = pc[:, 2]
    front = z > 1e-3
    zs = np.where(front, z, 1.0)
    u = (K[0, 0] * pc[:, 0] + K[0, 1] * pc[:, 1]) / zs + K[0, 2]
    v = K[1, 1] * pc[:, 1] / zs + K[1, 2]
    u0, v0, u1, v1 = (int(c) for c in crop_box)
    ui, vi = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    inside = front & (ui >= u0) & (ui < u1) & (vi >= v0) & (vi < v1)
    d = np.zeros_like(z)
    d[inside] = depth_crop[vi[inside] - v0, ui[inside] - u0]
    margin = 0.5 * math.sqrt(3.0) * h + FREE_NOISE_MARGIN
    free = inside & (d > 0) & (z < d - margin)
    grid[1] = free.reshape(n, n, n) & (grid[0] == 0)
    return grid


def observe(
    category: str,
    points_world: np.ndarray,
    object_mask: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    T_world_camera: np.ndarray,
    support_z: float,
) -> Observation:
    """The :class:`Observation` of one segmented object in a full frame.

    ``points_world``: its observed points (P×3, world, m); ``object_mask``: its pixels (bool H×W);
    ``depth``: the whole depth image (m); ``support_z``: the table height (m, world).
    """
    T_wo = observation_frame(points_world, T_world_camera, support_z)
    T_ow = np.linalg.inv(T_wo)
    pts_obs = points_world @ T_ow[:3, :3].T + T_ow[:3, 3]
    box = crop_box_of(object_mask)
    u0, v0, u1, v1 = box
    origin, h = grid_origin(category), VOXEL_SIZE[category]
    grid = observation_grid(pts_obs, depth[v0:v1, u0:u1], box, K, T_world_camera, T_wo, origin, h)
    return Observation(category, grid, pts_obs, T_wo, origin, h, box)


def observation_from_sample(sample: dict[str, np.ndarray]) -> Observation:
    """The :class:`Observation` stored in a training sample of :func:`kpamctl.synth.synth_dataset`."""
    category = str(sample["category"])
    origin, h = np.asarray(sample["grid_origin"], dtype=np.float64), float(sample["voxel_size"])
    box = cast("tuple[int, int, int, int]", tuple(int(c) for c in sample["crop_box"]))
    grid = observation_grid(sample["points"], sample["depth_crop"], box, sample["K"], sample["T_world_camera"],
                            sample["T_world_obs"], origin, h)
    return Observation(category, grid, np.asarray(sample["points"], np.float64), np.asarray(sample["T_world_obs"]),
                       origin, h, box)
