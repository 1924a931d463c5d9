"""Closed triangle meshes from grids of points: surfaces of revolution / polar lofts, swept tubes,
and the primitive solids (box, cylinder, sphere) used for scene objects.

A *grid surface* is a genus-0 closed surface given by ``N`` columns of ``M`` points each (column
``i`` is a profile curve, e.g. a profile revolved to angle θᵢ) plus a bottom and a top pole. The
columns wrap around (column ``N`` is column 0). Each profile must run from next to the bottom pole,
around the solid, to next to the top pole, with the solid on the profile's left when the columns
advance counter-clockwise seen from above (+z) — e.g. a mug's profile goes out along its base, up
the outer wall, over the rim, down the inner wall and in along the inner floor. Triangles then
face outward (right-hand rule).

Cells of the grid can be left out to cut rectangular holes, and :func:`tube_faces` joins two such
holes with a swept tube — that is how a mug's handle becomes part of one closed surface.

All lengths are metres; vertex arrays are float64 (V, 3), triangle arrays int64 (T, 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np


class Mesh(NamedTuple):
    """A triangle mesh: ``vertices`` (V×3, metres) and ``triangles`` (T×3 int64, outward)."""

    vertices: np.ndarray
    triangles: np.ndarray


@dataclass(frozen=True)
class GridSurface:
    """A grid surface: its mesh and ``index[i, j]``, the vertex index of column i, point j."""

    mesh: Mesh
    index: np.ndarray


def grid_surface(
    columns: np.ndarray,
    bottom_pole: np.ndarray,
    top_pole: np.ndarray,
    skip: np.ndarray | None = None,
) -> GridSurface:
    """The closed surface through ``columns`` (N×M×3, metres) and the two poles (3,).

    ``skip`` (N×(M−1) bool) leaves out the quad between columns i, i+1 and points j, j+1 where
    True (holes to be closed by other faces, e.g. :func:`tube_faces`).
    """
    cols = np.asarray(columns, dtype=np.float64)
    n, m, _ = cols.shape
    index = np.arange(n * m, dtype=np.int64).reshape(n, m)
    p0, p1 = n * m, n * m + 1
    vertices = np.concatenate([cols.reshape(-1, 3), [bottom_pole], [top_pole]])
    a = index
    b = np.roll(index, -1, axis=0)  # next column
    keep = np.ones((n, m - 1), dtype=bool) if skip is None else ~np.asarray(skip, dtype=bool)
    q00, q10, q11, q01 = a[:, :-1][keep], b[:, :-1][keep], b[:, 1:][keep], a[:, 1:][keep]
    quads_1 = np.stack([q00, q10, q11], axis=1)
    quads_2 = np.stack([q00, q11, q01], axis=1)
    fan_bottom = np.stack([np.full(n, p0), b[:, 0], a[:, 0]], axis=1)
    fan_top = np.stack([a[:, -1], b[:, -1], np.full(n, p1)], axis=1)
    triangles = np.concatenate([fan_bottom, quads_1, quads_2, fan_top]).astype(np.int64)
    return GridSurface(Mesh(vertices, triangles), index)


def revolve(profile_rz: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """Columns (N×M×3) of a profile ``[(r, z), …]`` (metres) revolved to angles ``thetas`` (radians)."""
    prof = np.asarray(profile_rz, dtype=np.float64)
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    return np.stack([prof[None, :, 0] * c, prof[None, :, 0] * s, np.broadcast_to(prof[:, 1], (len(thetas), len(prof)))], axis=-1)


def ring_faces(rings: np.ndarray) -> np.ndarray:
    """Quads (as triangle pairs) between consecutive closed rings of vertex indices (R×L)."""
    r = np.asarray(rings, dtype=np.int64)
    a, b = r[:-1], r[1:]
    an, bn = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    t1 = np.stack([a, an, bn], axis=-1).reshape(-1, 3)
    t2 = np.stack([a, bn, b], axis=-1).reshape(-1, 3)
    return np.concatenate([t1, t2])


def tube_faces(
    loop_start: np.ndarray, loop_end: np.ndarray, inner_rings: np.ndarray, first_index: int
) -> tuple[np.ndarray, np.ndarray]:
    """Faces of a tube from an existing vertex loop through new rings to another existing loop.

    ``loop_start``/``loop_end``: vertex indices (L,) of the two hole boundaries, ordered so that
    entry l of each is the same point of the tube's cross-section. ``inner_rings``: the new
    rings' points (R×L×3, metres), whose vertices get indices from ``first_index`` on.
    Returns ``(new_vertices (R·L×3), triangles)``; orient them with :func:`orient_like`.
    """
    r, l_count, _ = inner_rings.shape
    new_idx = first_index + np.arange(r * l_count, dtype=np.int64).reshape(r, l_count)
    rings = np.concatenate([np.asarray(loop_start)[None], new_idx, np.asarray(loop_end)[None]])
    return inner_rings.reshape(-1, 3), ring_faces(rings)


def orient_like(reference: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``faces``, flipped if needed so that edges shared with ``reference`` run opposite ways."""
    ref = _directed_edges(reference)
    for a, b in _directed_edges(faces[:64]):
        if ((ref[:, 0] == a) & (ref[:, 1] == b)).any():
            return faces[:, ::-1].copy()
        if ((ref[:, 0] == b) & (ref[:, 1] == a)).any():
            return faces
    raise ValueError("the faces share no edge with the reference faces")


def _directed_edges(triangles: np.ndarray) -> np.ndarray:
    t = np.asarray(triangles)
    return np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])


def closed_manifold_problems(triangles: np.ndarray) -> int:
    """Number of directed edges that do not appear exactly once with their reverse also present.

    0 means every edge is shared by exactly two triangles with opposite orientations: the
    surface is closed (watertight), edge-manifold and consistently oriented.
    """
    e = _directed_edges(triangles).astype(np.int64)
    n = int(e.max()) + 1
    keys = np.sort(e[:, 0] * n + e[:, 1])
    rev = np.sort(e[:, 1] * n + e[:, 0])
    # distinct directed edges whose set equals the set of their reverses ⇔ closed, oriented manifold
    return int(np.count_nonzero(keys[1:] == keys[:-1]) + np.count_nonzero(keys != rev))


def signed_volume(mesh: Mesh) -> float:
    """Enclosed volume (m³) of a closed mesh; positive when its triangles face outward."""
    v = mesh.vertices[mesh.triangles]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (…×3) mapped by the 4×4 rigid transform ``T``."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def merge(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (separate components, indices shifted)."""
    verts, tris, offset = [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        tris.append(m.triangles + offset)
        offset += len(m.vertices)
    return Mesh(np.concatenate(verts), np.concatenate(tris))


def box_mesh(size: np.ndarray | Sequence[float]) -> Mesh:
    """A box of full extents ``size`` [x, y, z] metres centred on the origin."""
    hx, hy, hz = (0.5 * float(s) for s in size)
    v = np.array(
        [[sx * hx, sy * hy, sz * hz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)], dtype=np.float64
    )
    # vertex k = x-bit | y-bit << 1 | z-bit << 2
    faces = np.array(
        [
            [0, 2, 3], [0, 3, 1],  # -z
            [4, 5, 7], [4, 7, 6],  # +z
            [0, 1, 5], [0, 5, 4],  # -y
            [2, 6, 7], [2, 7, 3],  # +y
            [0, 4, 6], [0, 6, 2],  # -x
            [1, 3, 7], [1, 7, 5],  # +x
        ],
        dtype=np.int64,
    )
    return Mesh(v, faces)


def cylinder_mesh(radius: float, length: float, segments: int = 32) -> Mesh:
    """A cylinder of ``radius`` and ``length`` (metres) along z, centred on the origin."""
    h = 0.5 * length
    thetas = 2 * np.pi * np.arange(segments) / segments
    profile = np.array([[radius, -h], [radius, h]])
    return grid_surface(revolve(profile, thetas), np.array([0, 0, -h]), np.array([0, 0, h])).mesh


def sphere_mesh(radius: float, segments: int = 32, rings: int = 16) -> Mesh:
    """A UV sphere of ``radius`` metres centred on the origin."""
    phi = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)[1:-1]
    profile = np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1)
    thetas = 2 * np.pi * np.arange(segments) / segments
    return grid_surface(revolve(profile, thetas), np.array([0, 0, -radius]), np.array([0, 0, radius])).mesh


def smoothstep(t: np.ndarray | float) -> np.ndarray:
    """3t² − 2t³ on t clipped to [0, 1]."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def resample_polyline(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points spaced evenly by arc length along an open polyline (K×D)."""
    p = np.asarray(points, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    targets = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(targets, s, p[:, d]) for d in range(p.shape[1])], axis=1)
