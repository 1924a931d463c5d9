"""Swept volumes of moving bodies between two knots (TrajOpt's convex-hull cast) and the split of
a witness point between the knots. Units: metres.

A moving convex body swept from pose 0 to pose 1 is stood in for by the convex hull of its support
points at both poses, inflated by its radius (:func:`hull`). :func:`needs_sweep` drops the pairs
whose swept distance provably stays above the query margin; :func:`split_witness` writes each
witness point on the hull as a blend of one material point at either pose, which is how the
swept distance's Jacobian splits between the two knots.
"""

from __future__ import annotations

import coal
import numpy as np

from kpamctl.geometry.placed import Placed, transform


def box_gap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Euclidean gaps (k, m) between the boxes of k pairs (k×3 corners each)."""
    sep = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.sqrt(np.einsum("ij,ij->i", sep, sep))


def needs_sweep(M0: Placed, M1: Placed, S: Placed, pairs: np.ndarray, margin: float) -> np.ndarray:
    """Drop pairs (moving index, static index) whose swept distance provably stays above ``margin``.

    Every point of the hull of a convex body at two poses lies within D/2 of the body at one of
    them, D the largest displacement of its support points; so the swept distance is at least
    min(d₀, d₁) − D/2, and d₀, d₁ are bounded below by the bounding-box gaps at each pose."""
    if not len(pairs):
        return pairs
    ia, ib = pairs[:, 0], pairs[:, 1]
    gap = np.minimum(box_gap(M0.lo[ia], M0.hi[ia], S.lo[ib], S.hi[ib]), box_gap(M1.lo[ia], M1.hi[ia], S.lo[ib], S.hi[ib]))
    moved = np.zeros(len(M0.bodies))
    for i in np.unique(ia).tolist():
        moved[i] = float(np.linalg.norm(M1.support(i) - M0.support(i), axis=1).max())
    return pairs[gap - moved[ia] / 2 < margin]


SCANNED_POINTS = 32
"""Coal finds the support point of a convex shape of up to this many vertices by scanning them all
(``ConvexBase::num_vertices_large_convex_threshold``); above, it climbs the hull's vertex graph,
which needs the hull's faces. tests/test_distance.py checks both ways agree up to this size."""


def hull(points: np.ndarray, radius: float) -> tuple[coal.ShapeBase, coal.Transform3s]:
    """Convex hull of ``points`` (world) inflated by ``radius``, as a Coal shape and its placement.

    Up to SCANNED_POINTS points (a box's sweep: 16, a capsule's: 4) the points themselves are the
    shape: GJK and EPA see a convex shape only through its support function, and the support of
    the points, scanned, is the support of their hull — no faces needed, no qhull call.

    Above that, the hull comes from qhull, which crashes the process on (near-)flat point sets,
    so the rank is checked first: a point becomes a sphere, a segment a capsule, and a flat set
    is thickened by 2 µm (conservative: the hull only grows)."""
    if len(points) <= SCANNED_POINTS:
        return point_cloud(points, radius), coal.Transform3s()
    centre = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centre, full_matrices=False)
    scale = max(float(s[0]), 1.0)
    if s[0] < 1e-9:
        return coal.Sphere(max(radius, 1e-9)), transform(_pose(np.eye(3), centre))
    if len(s) < 2 or s[1] < 1e-6 * scale:
        axis = vt[0]
        proj = (points - centre) @ axis
        mid = centre + axis * (proj.min() + proj.max()) / 2
        capsule = coal.Capsule(max(radius, 1e-9), float(proj.max() - proj.min()))
        return capsule, transform(_pose(_frame_with_z(axis), mid))
    if len(s) < 3 or s[2] < 1e-6 * scale:
        normal = np.cross(vt[0], vt[1])
        points = np.vstack([points + 2e-6 * normal, points - 2e-6 * normal])
    v = coal.StdVec_Vec3s()
    for p in points:
        v.append(p)
    shape = coal.Convex.convexHull(v, False, None)
    if radius > 0:
        shape.setSweptSphereRadius(radius)
    return shape, coal.Transform3s()


def point_cloud(points: np.ndarray, radius: float) -> coal.Convex:
    """The convex shape of at most SCANNED_POINTS ``points`` (m) inflated by ``radius`` (m), as a
    Coal convex without faces (its support function scans the points)."""
    if len(points) > SCANNED_POINTS:
        raise ValueError(f"a faceless convex shape has at most {SCANNED_POINTS} points, not {len(points)}")
    v = coal.StdVec_Vec3s()
    v.extend(list(np.asarray(points, dtype=float)))
    shape = coal.Convex(v, coal.StdVec_Triangle())
    if radius > 0:
        shape.setSweptSphereRadius(radius)
    return shape


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``z``."""
    z = z / np.linalg.norm(z)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def split_witness(p: np.ndarray, n: np.ndarray, w0: np.ndarray, w1: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Write each of k witness points ``p`` (k×3) on a swept hull, normals ``n`` (k×3), as
    ``α·x0 + (1−α)·x1``: x0 a point of the body at knot t and x1 the same material point at knot
    t+1 (TrajOpt's split), the body's support points being ``w0[r]`` at t and ``w1[r]`` at t+1
    (k×s×3, the same points; a body with fewer than s repeats its first point, which never changes
    the first maximum below). ``tol`` (k, m): the margin by which one pose must out-support the
    other (:func:`support_tolerance`). Returns α (k), x0 and x1 (k×3).

    The supporting values s0, s1 of the two poses along ``n`` say which pose carries the witness:
    only one (α = 1 or 0, and the witness itself is the material point), or both (the witness lies
    on the hull's side between the two support points; α by projection onto that segment)."""
    s0 = np.matmul(w0, n[:, :, None])[:, :, 0]
    s1 = np.matmul(w1, n[:, :, None])[:, :, 0]
    rows = np.arange(len(p))
    i0, i1 = np.argmax(s0, axis=1), np.argmax(s1, axis=1)
    gap = s0[rows, i0] - s1[rows, i1]
    a, b = w0[rows, i0], w1[rows, i1]
    shift0 = w1[rows, i0] - a  # motion of the pose-0 support point between the knots
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 1e-18, denom, 1.0), 0.0, 1.0)
    alpha = np.where(denom > 1e-18, 1.0 - t, 0.5)
    only0, only1 = gap > tol, gap < -tol  # all on pose 0 / all on pose 1
    alpha[only0] = 1.0
    alpha[only1] = 0.0
    x0 = p - (1.0 - alpha)[:, None] * shift0
    x1 = x0 + shift0
    x1[only1] = p[only1]  # the witness is the material point at t+1
    x0[only1] = p[only1] - (w1[rows[only1], i1[only1]] - w0[rows[only1], i1[only1]])
    x0[only0] = p[only0]
    x1[only0] = p[only0] + shift0[only0]
    return alpha, x0, x1


def support_tolerance(w0: np.ndarray) -> float:
    """How much more one pose must support a direction than the other to carry the witness alone
    (m): 0.1 µm plus a millionth of the body's extent from its support points' mean (s×3)."""
    return 1e-7 + 1e-6 * float(np.abs(w0 - w0.mean(axis=0)).max())


def padded(points: np.ndarray, s: int) -> np.ndarray:
    """``points`` (k×3) followed by copies of its first point up to ``s`` rows."""
    if len(points) == s:
        return points
    return np.concatenate([points, np.repeat(points[:1], s - len(points), axis=0)])
