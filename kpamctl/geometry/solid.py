"""The inside of a closed triangle mesh on a voxel grid, by ray parity in numpy: the one voxeliser
both judges of a plan use (``kpamctl check --truth`` through :func:`kpamctl.eval.truth.load_truth`,
``kpamctl simulate`` through :func:`kpamctl.sim.true_object.load_true_object`), so they hold the
same true object voxel for voxel.

A voxel is occupied when its centre is inside the mesh by a majority of three ray-parity votes —
one ray along each of +x, +y and +z, each crossing the surface an odd number of times before the
centre — and the centre lies within the mesh's bounding box. The ray columns are shifted by a few
micro-voxels so that no ray meets an edge or a vertex exactly; should one still graze an edge
(and miscount), the other two axes outvote it, and no voxel outside the mesh's bounds (e.g. a
stray layer under a flat sole) can be marked. Deterministic (no random ray directions), no open3d
import (1.3 s saved per judge run).
"""

from __future__ import annotations

import numpy as np

from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.truth_file import TruthArrays, truth_grid_extent

TRUTH_VOXEL = 0.0025
"""m: the true mesh is voxelised this finely, for both judges (the kinematic re-check and the
simulated object)."""

_SHIFT = np.array([1.234567e-6, 2.345678e-6])
"""Column offset in voxels (irrational-looking, so rays avoid mesh edges and vertices)."""

_AXES = ((1, 2, 0), (2, 0, 1), (0, 1, 2))
"""Per ray axis (x, y, z): the coordinate order (column u, column v, ray) its parity is cast in."""


def parity_occupancy(vertices: np.ndarray, triangles: np.ndarray, origin: np.ndarray, voxel: float,
                     shape: tuple[int, int, int], axis: int = 2) -> np.ndarray:
    """One ray-parity vote (bool ``shape``) per voxel centre ``origin + (index + ½)·voxel`` (m): True
    where the ray along ``axis`` (0, 1, 2 = x, y, z) through the centre's column crosses the closed
    mesh (``vertices`` V×3 m, ``triangles`` T×3 indices) an odd number of times before the centre."""
    order = _AXES[axis]
    V = np.asarray(vertices, float)[:, order]
    o = np.asarray(origin, float)[list(order)]
    nu, nv, nw = (int(shape[k]) for k in order)
    P = V[np.asarray(triangles, np.int64)]  # T×3×3, columns (u, v, ray)
    c0 = o[:2] + (0.5 + _SHIFT) * voxel  # centre of column (0, 0)
    lo = np.maximum(np.ceil((P[:, :, :2].min(axis=1) - c0) / voxel).astype(np.int64), 0)
    hi = np.minimum(np.floor((P[:, :, :2].max(axis=1) - c0) / voxel).astype(np.int64), [nu - 1, nv - 1])
    count = np.maximum(hi - lo + 1, 0)
    per = count[:, 0] * count[:, 1]  # candidate columns per triangle (its bounding box)
    tri = np.repeat(np.arange(len(P)), per)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(per) - per, per)
    width = np.maximum(count[tri, 0], 1)
    ci = lo[tri, 0] + local % width
    cj = lo[tri, 1] + local // width
    x, y = c0[0] + ci * voxel, c0[1] + cj * voxel
    a, b, c = P[tri, 0], P[tri, 1], P[tri, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    wa = (b[:, 0] - x) * (c[:, 1] - y) - (c[:, 0] - x) * (b[:, 1] - y)
    wb = (c[:, 0] - x) * (a[:, 1] - y) - (a[:, 0] - x) * (c[:, 1] - y)
    wc = (a[:, 0] - x) * (b[:, 1] - y) - (b[:, 0] - x) * (a[:, 1] - y)
    s = np.sign(area)
    hit = (np.abs(area) > 0) & (wa * s >= 0) & (wb * s >= 0) & (wc * s >= 0)
    z = (wa[hit] * a[hit, 2] + wb[hit] * b[hit, 2] + wc[hit] * c[hit, 2]) / area[hit]
    k = np.clip(np.ceil((z - o[2]) / voxel - 0.5).astype(np.int64), 0, nw)  # first centre past it
    toggles = np.zeros((nu, nv, nw + 1), np.int32)
    np.add.at(toggles, (ci[hit], cj[hit], k), 1)
    vote = (np.cumsum(toggles, axis=2)[:, :, :nw] % 2).astype(bool)
    return vote.transpose(np.argsort(order))  # back to (x, y, z)


def solid_occupancy(vertices: np.ndarray, triangles: np.ndarray, origin: np.ndarray, voxel: float,
                    shape: tuple[int, int, int]) -> np.ndarray:
    """Occupancy (bool ``shape``) of the voxel centres ``origin + (index + ½)·voxel`` (m) inside the
    closed mesh (``vertices`` V×3 m, ``triangles`` T×3 indices): a majority of the x, y and z
    ray-parity votes, and the centre within the mesh's bounding box."""
    V = np.asarray(vertices, float)
    votes = sum(parity_occupancy(V, triangles, origin, voxel, shape, axis).astype(np.int8) for axis in range(3))
    inside = np.asarray(votes >= 2)
    lo, hi = V.min(axis=0), V.max(axis=0)
    for axis in range(3):  # the centre within the mesh's bounds, axis by axis
        centres = np.asarray(origin, float)[axis] + (np.arange(shape[axis]) + 0.5) * voxel
        within = (centres >= lo[axis]) & (centres <= hi[axis])
        inside &= within.reshape([-1 if k == axis else 1 for k in range(3)])
    return inside


def truth_occupancy(truth: TruthArrays, voxel: float) -> OccupancyGrid:
    """The true solid of a truth file on the judges' grid (:func:`kpamctl.truth_file.truth_grid_extent`:
    world axes, one voxel of margin, layers starting one voxel under the support height) at
    ``voxel`` (m): what ``check --truth`` and ``simulate`` both judge against."""
    lo, n = truth_grid_extent(truth, voxel)
    shape = (int(n[0]), int(n[1]), int(n[2]))
    return OccupancyGrid(solid_occupancy(truth.vertices, truth.triangles, lo, voxel, shape), lo, voxel)
