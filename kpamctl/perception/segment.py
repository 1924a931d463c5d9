"""Which pixels are the object to manipulate, and how high the table under it is.

With a ``mask`` and ``instance`` in the frame, the object is ``mask == instance``. Without them the
fallback works on the depth alone, inside the spec's workspace box (world, m):

1. the table: RANSAC (numpy, :func:`kpamctl.perception.plane.horizontal_plane`) on the points in
   the workspace box grown by :data:`WORKSPACE_PAD`, keeping the first plane whose normal is within
   10° of vertical;
2. the objects: points more than :data:`ABOVE_TABLE` above it (and below the box's top + pad),
   clustered by open3d DBSCAN (ε = :data:`CLUSTER_EPS`);
3. the object: the cluster of ≥ :data:`MIN_OBJECT_POINTS` points whose centroid lies inside the
   workspace's x–y rectangle. None → FrameError "no object"; several where the largest does not
   have :data:`DOMINANCE` × the points of the next → FrameError "ambiguous".

The table height (``support_z``) defines frame O's origin height. With a mask it is found the same
way (RANSAC) on the non-object pixels around the object; without a horizontal plane there it falls
back to the workspace's floor, else to the object's lowest observed point. The mask path does not
import open3d (≈ 1 s); only the fallback's clustering does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kpamctl.errors import FrameError
from kpamctl.perception.frame import Frame
from kpamctl.perception.plane import horizontal_plane

MIN_OBJECT_POINTS = 20  # object pixels with a depth return (frame O needs 20: synth MIN_POINTS)
PLANE_DISTANCE = 0.004  # m, RANSAC inlier distance
RANSAC_POINTS = 5000  # random subset the plane is fitted on
RANSAC_ITERATIONS = 100
ABOVE_TABLE = 0.005  # m above the plane a point must be to belong to an object
WORKSPACE_PAD = 0.10  # m around the workspace box where the table and objects are looked for
CLUSTER_EPS = 0.012  # m, DBSCAN neighbourhood
CLUSTER_MIN_POINTS = 10
MIN_CLUSTER_POINTS = 150  # pixels for a cluster to count as an object candidate
DOMINANCE = 3.0
MAX_TILT_COS = float(np.cos(np.deg2rad(10.0)))
SUPPORT_WINDOW_PAD = 40  # px around the object's box searched for the table (mask given)


@dataclass(frozen=True, eq=False)
class Segmentation:
    """The object's pixels and the table under it.

    ``mask``: bool H×W object pixels (with or without a depth return); ``pixels``: (P×2, u, v)
    object pixels with a return; ``points_world``: their points (P×3, m); ``support_z``: table
    height (m, world); ``method``: ``"mask"`` or ``"plane+clusters"``.
    """

    mask: np.ndarray
    pixels: np.ndarray
    points_world: np.ndarray
    support_z: float
    method: str


def segment(frame: Frame, workspace: tuple[np.ndarray, np.ndarray] | None = None) -> Segmentation:
    """The object of ``frame``: from its mask when it has one, else by plane + clusters inside
    ``workspace`` = (min, max) corners (world, m). FrameError when no object (or no unique one) is found."""
    if frame.mask is not None:
        return _from_mask(frame, workspace)
    if workspace is None:
        raise FrameError(f"{frame.path}: the frame has no 'mask'/'instance'; give the spec's workspace to find the object")
    lo, hi = (np.asarray(c, dtype=np.float64).reshape(3) for c in workspace)
    return _from_depth(frame, lo, hi)


def _from_mask(frame: Frame, workspace: tuple[np.ndarray, np.ndarray] | None) -> Segmentation:
    assert frame.mask is not None
    obj = frame.mask == frame.instance
    pixels = frame.valid_pixels(obj)
    if len(pixels) < MIN_OBJECT_POINTS:
        raise FrameError(f"{frame.path}: 'mask': the object (instance {frame.instance}) has only {len(pixels)} "
                         f"pixels with a depth return; need at least {MIN_OBJECT_POINTS}")
    pts = frame.world_points(pixels)
    support = _support_near(frame, obj, pts)
    if support is None:
        support = float(np.asarray(workspace[0])[2]) if workspace is not None else float(pts[:, 2].min())
    return Segmentation(obj, pixels, pts, support, "mask")


def _support_near(frame: Frame, obj: np.ndarray, obj_pts: np.ndarray) -> float | None:
    """Height of the horizontal plane under the object, from the non-object pixels around it."""
    rows, cols = np.nonzero(obj)
    h, w = obj.shape
    v0, v1 = max(rows.min() - SUPPORT_WINDOW_PAD, 0), min(rows.max() + SUPPORT_WINDOW_PAD + 1, h)
    u0, u1 = max(cols.min() - SUPPORT_WINDOW_PAD, 0), min(cols.max() + SUPPORT_WINDOW_PAD + 1, w)
    window = np.zeros_like(obj)
    window[v0:v1, u0:u1] = True
    pts = frame.world_points(frame.valid_pixels(window & ~obj))
    pts = pts[pts[:, 2] <= obj_pts[:, 2].min() + 0.01]  # the table is not above the object's lowest point
    return _horizontal_plane(pts)


def _horizontal_plane(points: np.ndarray, tries: int = 3) -> float | None:
    """Height (m) of the largest near-horizontal plane among ``points`` (numpy RANSAC), or None."""
    return horizontal_plane(points, distance=PLANE_DISTANCE, max_tilt_cos=MAX_TILT_COS, sample=RANSAC_POINTS,
                            iterations=RANSAC_ITERATIONS, tries=tries, seed=0)


def _from_depth(frame: Frame, lo: np.ndarray, hi: np.ndarray) -> Segmentation:
    import open3d as o3d

    pixels = frame.valid_pixels()
    pts = frame.world_points(pixels)
    pad = np.array([WORKSPACE_PAD, WORKSPACE_PAD, WORKSPACE_PAD])
    near = ((pts >= lo - pad) & (pts <= hi + pad)).all(axis=1)
    pixels, pts = pixels[near], pts[near]
    table = _horizontal_plane(pts)
    if table is None:
        raise FrameError(f"{frame.path}: no object found: no horizontal table plane in the workspace "
                         f"{lo.tolist()}–{hi.tolist()} (frame without 'mask')")
    above = (pts[:, 2] > table + ABOVE_TABLE) & (pts[:, 2] < hi[2] + WORKSPACE_PAD)
    pixels, pts = pixels[above], pts[above]
    if len(pts) < MIN_CLUSTER_POINTS:
        raise FrameError(f"{frame.path}: no object found above the table (z = {table:.3f} m) in the workspace "
                         f"{lo.tolist()}–{hi.tolist()} (frame without 'mask')")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    labels = np.asarray(cloud.cluster_dbscan(CLUSTER_EPS, CLUSTER_MIN_POINTS, print_progress=False))
    candidates = []
    for label in np.unique(labels[labels >= 0]):
        member = labels == label
        centre = pts[member].mean(axis=0)
        if member.sum() >= MIN_CLUSTER_POINTS and (lo[:2] <= centre[:2]).all() and (centre[:2] <= hi[:2]).all():
            candidates.append((int(member.sum()), member, centre))
    if not candidates:
        raise FrameError(f"{frame.path}: no object found above the table inside the workspace "
                         f"{lo.tolist()}–{hi.tolist()} (frame without 'mask')")
    candidates.sort(key=lambda c: -c[0])
    if len(candidates) > 1 and candidates[0][0] < DOMINANCE * candidates[1][0]:
        where = "; ".join(f"{n} points at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f})" for n, _, c in candidates[:4])
        raise FrameError(f"{frame.path}: ambiguous: {len(candidates)} objects in the workspace ({where}); "
                         "add a 'mask' and 'instance' to the frame to say which one")
    member = candidates[0][1]
    mask = np.zeros(frame.depth.shape, dtype=bool)
    px = pixels[member]
    mask[px[:, 1], px[:, 0]] = True
    return Segmentation(mask, px, pts[member], table, "plane+clusters")
