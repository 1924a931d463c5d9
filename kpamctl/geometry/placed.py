"""Bodies placed at one configuration and the broad phase between two such sets.

A :class:`Placed` holds one kind of bodies (scene, robot links, object) with their world poses,
their world-aligned bounding boxes, and, made lazily and kept for the placement's life, their Coal
transforms and world support points (a knot's placement serves its knot query and both swept
queries next to it). :func:`near_pairs` is the broad phase: the pairs of two sets whose boxes are
closer than a query margin, found in two vectorised passes — each body against the other set's
union box first, then the survivors pair by pair. Units: metres.
"""

from __future__ import annotations

from typing import Sequence

import coal
import numpy as np

from kpamctl.geometry.bodies import Body

STATIC, ROBOT, HELD = 0, 1, 2
"""Kinds of placed bodies: fixed in the world, robot links, an object held by the tool frame."""


def transform(T: np.ndarray) -> coal.Transform3s:
    """A 4×4 pose (m) as a Coal transform."""
    tf = coal.Transform3s()
    tf.setRotation(np.ascontiguousarray(T[:3, :3]))
    tf.setTranslation(np.ascontiguousarray(T[:3, 3]))
    return tf


def apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (k×3, m) moved by the pose ``T``."""
    return pts @ T[:3, :3].T + T[:3, 3]


class LocalBoxes:
    """A body set's placements in its parent frame (n×4×4) and bounding boxes (body frame: centres
    and half extents), stacked once (m)."""

    __slots__ = ("bodies", "local", "centre", "half")

    def __init__(self, bodies: Sequence[Body]):
        self.bodies = bodies
        self.local = np.array([b.T_parent_body for b in bodies], dtype=float).reshape(-1, 4, 4)
        self.centre = np.array([b.aabb_center for b in bodies], dtype=float).reshape(-1, 3)
        self.half = np.array([b.aabb_half for b in bodies], dtype=float).reshape(-1, 3)


class Placed:
    """Bodies of one kind with their world poses at one configuration (``poses``: n×4×4, m)."""

    __slots__ = ("bodies", "poses", "kind", "frames", "lo", "hi", "labels", "_tfs", "_support", "_union")

    def __init__(self, boxes: LocalBoxes, poses: np.ndarray, kind: int, frames: np.ndarray, labels: list[str], tfs=None):
        self.bodies, self.poses, self.kind, self.frames, self.labels = boxes.bodies, poses, kind, frames, labels
        R = poses[:, :3, :3]
        centre = np.einsum("nij,nj->ni", R, boxes.centre) + poses[:, :3, 3]
        half = np.einsum("nij,nj->ni", np.abs(R), boxes.half)
        self.lo, self.hi = centre - half, centre + half
        n = len(boxes.bodies)
        self._tfs = tfs if tfs is not None else [None] * n
        self._support: list[np.ndarray | None] = [None] * n
        self._union: tuple[np.ndarray, np.ndarray] | None = None

    def tf(self, i: int) -> coal.Transform3s:
        """Body ``i``'s world pose as a Coal transform (made once)."""
        t = self._tfs[i]
        if t is None:
            t = self._tfs[i] = transform(self.poses[i])
        return t

    def support(self, i: int) -> np.ndarray:
        """Body ``i``'s support points in the world (k×3, m; made once)."""
        s = self._support[i]
        if s is None:
            s = self._support[i] = apply(self.poses[i], self.bodies[i].support)
        return s

    def union(self) -> tuple[np.ndarray, np.ndarray]:
        """The box around every body's box (lo, hi: 3 each, m)."""
        if self._union is None:
            self._union = (self.lo.min(axis=0), self.hi.max(axis=0)) if len(self.lo) else (np.full(3, np.inf), np.full(3, -np.inf))
        return self._union


def _close(sep: np.ndarray, margin: float) -> np.ndarray:
    """Which gaps (…×3 per-axis separations ≥ 0, m) are below ``margin``."""
    if margin > 0:
        return np.asarray(np.einsum("...j,...j->...", sep, sep) < margin * margin)
    return np.asarray(~sep.any(axis=-1))


SMALL_SET = 16
"""Bodies: a set this small is paired against the other side's survivors in full, without the
second union-box pass."""


def near_pairs(lo_a: np.ndarray, hi_a: np.ndarray, B: Placed, margin: float, rows: np.ndarray | None = None) -> np.ndarray:
    """Index pairs (i, j) (k×2, in row-major order: by i, then j) of boxes A_i (``lo_a``, ``hi_a``:
    n×3) and B's boxes closer than ``margin`` (m; the box gap is a lower bound on the bodies'
    distance). ``rows``: the A indices that count (ascending; default all). Every pair that passes
    is also within the margin of the other set's union box, so that test runs first on each side
    (the second only for a large B) and prunes most of the matrix."""
    lo_b, hi_b = B.lo, B.hi
    ia = np.arange(len(lo_a)) if rows is None else np.asarray(rows, dtype=int)
    if not len(ia) or not len(lo_b):
        return np.zeros((0, 2), dtype=int)
    ulo_b, uhi_b = B.union()
    ia = ia[_close(np.maximum(np.maximum(ulo_b - hi_a[ia], lo_a[ia] - uhi_b), 0.0), margin)]
    if not len(ia):
        return np.zeros((0, 2), dtype=int)
    la, ha = lo_a[ia], hi_a[ia]
    if len(lo_b) > SMALL_SET:
        jb = np.flatnonzero(_close(np.maximum(np.maximum(lo_b - ha.max(axis=0), la.min(axis=0) - hi_b), 0.0), margin))
        if not len(jb):
            return np.zeros((0, 2), dtype=int)
        lb, hb = lo_b[jb], hi_b[jb]
    else:
        jb, lb, hb = np.arange(len(lo_b)), lo_b, hi_b
    sep = np.maximum(np.maximum(lb[None, :, :] - ha[:, None, :], la[:, None, :] - hb[None, :, :]), 0.0)
    r, c = np.nonzero(_close(sep, margin))
    return np.stack([ia[r], jb[c]], axis=1)


def near_listed(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, pairs: np.ndarray, margin: float) -> np.ndarray:
    """The listed index pairs (k×2) whose boxes are closer than ``margin`` (m), in their order."""
    if not len(pairs):
        return pairs
    ia, ib = pairs[:, 0], pairs[:, 1]
    sep = np.maximum(np.maximum(lo_b[ib] - hi_a[ia], lo_a[ia] - hi_b[ib]), 0.0)
    return pairs[_close(sep, margin)]
