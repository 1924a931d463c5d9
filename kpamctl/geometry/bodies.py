"""Collision bodies: one convex Coal shape each, placed in a parent frame, with what the distance
engine needs besides the shape — a support point set for swept hulls and a bounding sphere for the
broad phase.

The support set ``support`` (k×3, body frame) inflated by ``radius`` contains the shape: a box is its
8 corners (radius 0), a sphere its centre (radius r), a capsule its two end points (radius r), a
cylinder a circumscribed 16-gon prism (radius 0), a convex piece its hull vertices. The convex hull
of the support set at two poses, inflated by ``radius``, contains the straight-line sweep of the
body between them (up to the rotation arc, see docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import coal
import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.scene.base import Primitive

CYLINDER_SIDES = 16
"""Sides of the polygon prism that stands in for a cylinder in swept hulls (circumscribed)."""


@dataclass(frozen=True, eq=False)
class Body:
    """One convex collision shape and its placement ``T_parent_body`` (4×4, metres)."""

    name: str
    owner: str
    """``robot``, ``object`` or the scene object's name."""
    shape: coal.ShapeBase
    T_parent_body: np.ndarray
    support: np.ndarray
    radius: float
    aabb_center: np.ndarray = field(init=False)
    """Centre of the shape's bounding box in the body frame (m)."""
    aabb_half: np.ndarray = field(init=False)
    """Half extents of that box (m), inflation included."""

    def __post_init__(self) -> None:
        lo, hi = self.support.min(axis=0) - self.radius, self.support.max(axis=0) + self.radius
        object.__setattr__(self, "aabb_center", (lo + hi) / 2)
        object.__setattr__(self, "aabb_half", (hi - lo) / 2)


def _box_corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return signs * np.asarray(half, dtype=float)


def support_of(shape: coal.ShapeBase, vertices: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Support points (body frame) and inflation radius that contain ``shape``."""
    if isinstance(shape, coal.Box):
        return _box_corners(shape.halfSide), 0.0
    if isinstance(shape, coal.Sphere):
        return np.zeros((1, 3)), float(shape.radius)
    if isinstance(shape, coal.Capsule):
        h = float(shape.halfLength)
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(shape.radius)
    if isinstance(shape, coal.Cylinder):
        k = CYLINDER_SIDES
        r = float(shape.radius) / np.cos(np.pi / k)  # circumscribed: contains the cylinder
        a = 2 * np.pi * np.arange(k) / k
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        h = float(shape.halfLength)
        return np.vstack([np.c_[ring, np.full(k, -h)], np.c_[ring, np.full(k, h)]]), 0.0
    if vertices is None and isinstance(shape, coal.Convex):  # a robot's mesh hull: its own vertices
        vertices = np.asarray(shape.points(), dtype=float).reshape(-1, 3)
    if vertices is not None:
        return np.asarray(vertices, dtype=float), float(shape.getSweptSphereRadius())
    raise GeometryError(f"no support set for a {type(shape).__name__} without its vertices")


def make_body(name: str, owner: str, shape: coal.ShapeBase, T_parent_body: np.ndarray, vertices: np.ndarray | None = None) -> Body:
    """A body from a Coal shape; ``vertices`` (body frame) are needed for convex hulls."""
    T = np.asarray(T_parent_body, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise GeometryError(f"{owner}/{name}: placement must be a finite 4×4 transform")
    support, radius = support_of(shape, vertices)
    return Body(name, owner, shape, T, support, radius)


def bodies_from_pieces(
    pieces: Sequence[ConvexPiece], owner: str, T_parent: np.ndarray | None = None, prefix: str = ""
) -> list[Body]:
    """Bodies for convex pieces whose vertices are in a parent frame (``T_parent``: a further
    placement applied to all, identity by default); names get ``prefix``."""
    T_parent = np.eye(4) if T_parent is None else np.asarray(T_parent, dtype=float)
    out = []
    for i, piece in enumerate(pieces):
        shape, placement = piece.to_coal()
        T_local = _tf_to_matrix(placement)
        verts = None
        if not isinstance(shape, coal.Box):
            verts = np.linalg.solve(T_local, np.c_[piece.hull_vertices, np.ones(len(piece.hull_vertices))].T).T[:, :3]
        out.append(make_body(f"{prefix}{piece.name or f'piece{i}'}", owner, shape, T_parent @ T_local, verts))
    return out


def _tf_to_matrix(tf: coal.Transform3s) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = tf.getRotation()
    T[:3, 3] = tf.getTranslation()
    return T


def bodies_from_primitive(prim: Primitive, owner: str, T_world_object: np.ndarray, base_dir: Path | None = None) -> list[Body]:
    """World-frame bodies of one scene primitive (a mesh becomes its cached convex pieces)."""
    T = np.asarray(T_world_object, dtype=float) @ prim.T_object_primitive
    if prim.kind == "box":
        shape: coal.ShapeBase = coal.Box(*prim.size)
    elif prim.kind == "cylinder":
        shape = coal.Cylinder(prim.size[0], prim.size[1])
    elif prim.kind == "capsule":
        shape = coal.Capsule(prim.size[0], prim.size[1])
    elif prim.kind == "sphere":
        shape = coal.Sphere(prim.size[0])
    else:
        from kpamctl.geometry.mesh_pieces import mesh_to_pieces

        path = Path(prim.file or "")
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        pieces = mesh_to_pieces(path, method="voxels").pieces
        scale = prim.size[0]
        if scale != 1.0:
            pieces = [ConvexPiece(p.hull_vertices * scale, name=p.name) for p in pieces]
        return bodies_from_pieces(pieces, owner, T, prefix=f"{prim.name}/")
    return [make_body(prim.name, owner, shape, T)]
