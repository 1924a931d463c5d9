"""The height of a horizontal plane (a table) in a point cloud, by RANSAC in plain numpy.

Points are world coordinates in metres with z up; distances are in metres; the tilt limit is the
cosine of the largest angle between a plane's normal and the vertical. Deterministic for a seed.

:func:`horizontal_plane` fits planes to random 3-point samples of (at most ``sample`` of) the
points, scoring every hypothesis at once in batches, keeps the one with the most inliers within
``distance``, refines it by a least-squares fit to those inliers and returns the median z of the
refined plane's inliers when its normal is near vertical. A tilted winner (a wall, a box side) is
removed and the search repeated on what is left, up to ``tries`` times.
"""

from __future__ import annotations

import numpy as np

MIN_POINTS = 100  # fewer points than this left: no plane
_BATCH_ELEMENTS = 1 << 15  # hypothesis × point distances per batch (256 kB of float64: stays in cache)


def horizontal_plane(points: np.ndarray, *, distance: float, max_tilt_cos: float, sample: int, iterations: int,
                     tries: int = 3, seed: int = 0) -> float | None:
    """Height (m, median z of its inliers) of the largest near-horizontal plane among ``points``
    (N×3, m), or None.

    RANSAC on a random subset of at most ``sample`` points: ``iterations`` 3-point hypotheses, inliers
    within ``distance`` (m) of the plane. The plane with the most inliers is refined by least squares
    on them; if its normal has ``|n_z| >= max_tilt_cos`` its inliers' median z is returned, else its
    inliers are removed and the search repeats, at most ``tries`` times. None once fewer than
    :data:`MIN_POINTS` points remain (or no try finds a horizontal plane)."""
    rng = np.random.default_rng(seed)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) > sample:
        pts = pts[rng.choice(len(pts), size=sample, replace=False)]
    xyz = np.ascontiguousarray(pts.T)  # 3×N: one contiguous row per coordinate
    for _ in range(tries):
        if xyz.shape[1] < MIN_POINTS:
            return None
        normal, offset = _ransac(xyz, distance, iterations, rng)
        inliers = np.abs(_signed(xyz, normal[None], np.array([offset]))[0]) <= distance
        if inliers.sum() >= 3:
            normal, offset = _fit(xyz[:, inliers])
            refined = np.abs(_signed(xyz, normal[None], np.array([offset]))[0]) <= distance
            if refined.sum() >= inliers.sum():
                inliers = refined
        if abs(normal[2]) >= max_tilt_cos:
            return float(np.median(xyz[2, inliers]))
        xyz = np.ascontiguousarray(xyz[:, ~inliers])
    return None


def _ransac(xyz: np.ndarray, distance: float, iterations: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """(unit normal, offset d) with n·p + d = 0 of the 3-point hypothesis with the most inliers
    among the points ``xyz`` (3×N, m)."""
    n = xyz.shape[1]
    # three distinct indices per hypothesis: draw from shrinking ranges and skip the ones taken
    a = rng.integers(0, n, iterations)
    b = rng.integers(0, n - 1, iterations)
    b += b >= a
    c = rng.integers(0, n - 2, iterations)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c += c >= lo
    c += c >= hi
    p0 = xyz[:, a].T
    normals = np.cross(xyz[:, b].T - p0, xyz[:, c].T - p0)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12  # collinear samples give no plane
    normals[ok] /= norms[ok, None]
    offsets = -(normals * p0).sum(axis=1)
    counts = np.full(iterations, -1, dtype=np.int64)
    batch = min(max(1, _BATCH_ELEMENTS // n), iterations)
    buf, tmp, near = np.empty((batch, n)), np.empty((batch, n)), np.empty((batch, n), dtype=bool)
    for s in range(0, iterations, batch):
        e = min(s + batch, iterations)
        k = e - s
        dist = _signed(xyz, normals[s:e], offsets[s:e], out=buf[:k], tmp=tmp[:k])
        np.abs(dist, out=dist)
        np.less_equal(dist, distance, out=near[:k])
        counts[s:e] = np.where(ok[s:e], np.count_nonzero(near[:k], axis=1), -1)
    best = int(np.argmax(counts))
    return normals[best], float(offsets[best])


def _signed(xyz: np.ndarray, normals: np.ndarray, offsets: np.ndarray, *, out: np.ndarray | None = None,
            tmp: np.ndarray | None = None) -> np.ndarray:
    """Signed distances (H×N, m) of the points ``xyz`` (3×N) to the planes n·p + d = 0 (``normals``
    H×3 unit, ``offsets`` H), written into ``out`` (H×N, ``tmp`` scratch of the same shape) when given.

    Element-wise on contiguous rows rather than a matrix product: with 3 coordinates BLAS gains
    nothing and its threads stall when the CPUs are busy; reusing the buffers avoids page-faulting
    fresh arrays on every batch."""
    shape = (len(normals), xyz.shape[1])
    out = np.empty(shape) if out is None else out
    tmp = np.empty(shape) if tmp is None else tmp
    np.multiply(normals[:, 0:1], xyz[0], out=out)
    for i in (1, 2):
        np.multiply(normals[:, i:i + 1], xyz[i], out=tmp)
        out += tmp
    out += offsets[:, None]
    return out


def _fit(xyz: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane (unit normal, offset d) through the points ``xyz`` (3×N): their centroid
    and the eigenvector of the smallest eigenvalue of the 3×3 scatter matrix."""
    centre = xyz.mean(axis=1)
    x = xyz - centre[:, None]
    normal = np.linalg.eigh(np.einsum("in,jn->ij", x, x))[1][:, 0]
    return normal, float(-(normal[0] * centre[0] + normal[1] * centre[1] + normal[2] * centre[2]))
