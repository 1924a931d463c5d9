"""Voxel occupancy grids (the shape-completion output) and their cover by convex box pieces.

Voxel ``(i, j, k)`` of an :class:`OccupancyGrid` is the cube
``origin + voxel_size · ([i, i+1] × [j, j+1] × [k, k+1])`` in metres, in the grid's frame (object
or world frame).

:func:`decompose_grid` covers every occupied voxel with axis-aligned boxes, built by greedy maximal
3D box growth. With ``max_inflation_voxels = 0`` the boxes lie inside the occupancy (exact cover).
A thin-walled shape (a hollow mug at 32³ has one-voxel walls) needs many boxes to follow a curved
wall exactly, so when the exact cover exceeds ``max_pieces`` the boxes may also take in empty
voxels whose centres lie within ``r`` voxels of an occupied voxel centre, for r up to
``max_inflation_voxels``. The union of the pieces then stays inside the occupied region dilated by
``r · voxel_size`` metres: collision checks against it are conservative by at most that distance
and never miss an occupied voxel.

Why one module: the occupancy grid and its cover by convex boxes: the greedy cover, its inflation
schedule and the budgeted variants share the run-length tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from kpamctl.errors import GeometryError
from kpamctl.geometry.convex import ConvexPiece

#: Piece budget for one object: the planner checks every robot link against every piece.
DEFAULT_MAX_PIECES = 64
#: Default bound on how far (in voxels) the pieces may reach beyond the occupied voxels.
DEFAULT_MAX_INFLATION_VOXELS = 1.0
#: Above this many boxes the pairwise merge pass is skipped (it needs K² memory).
_MERGE_LIMIT = 1024


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A boolean voxel grid.

    ``occupancy``: bool array (Nx, Ny, Nz), True where occupied (integer 0/1 arrays are accepted).
    ``origin``: position (metres, grid frame) of the minimum corner of voxel (0, 0, 0).
    ``voxel_size``: edge length of the cubic voxels, metres.
    """

    occupancy: np.ndarray
    origin: np.ndarray
    voxel_size: float

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupancy)
        if occ.ndim != 3 or min(occ.shape) < 1:
            raise GeometryError(f"occupancy grid must be a non-empty 3D array, got {occ.shape}")
        if occ.dtype != np.bool_:
            if not np.issubdtype(occ.dtype, np.integer) or not np.isin(occ, (0, 1)).all():
                raise GeometryError(
                    f"occupancy grid must be boolean (or 0/1 integers), got dtype {occ.dtype}; "
                    "threshold probabilities first, e.g. probs > 0.5"
                )
            occ = occ.astype(bool)
        occ = np.ascontiguousarray(occ)
        occ.setflags(write=False)
        try:
            origin = np.array(self.origin, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise GeometryError(f"grid origin is not numeric: {self.origin!r}") from None
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise GeometryError(f"grid origin must be a finite 3-vector (m), got {self.origin!r}")
        origin.setflags(write=False)
        try:
            size = float(self.voxel_size)
        except (TypeError, ValueError):
            raise GeometryError(f"voxel size is not a number: {self.voxel_size!r}") from None
        if not (math.isfinite(size) and size > 0.0):
            raise GeometryError(f"voxel size must be a positive finite length (m), got {size}")
        object.__setattr__(self, "occupancy", occ)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "voxel_size", size)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Number of voxels along x, y, z."""
        return self.occupancy.shape

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Corners ``(lo, hi)`` of the whole grid, metres."""
        return self.origin.copy(), self.origin + self.voxel_size * np.array(self.shape)

    def centers(self, indices: np.ndarray) -> np.ndarray:
        """Centres (K×3, metres) of the voxels with integer ``indices`` (K×3)."""
        return self.origin + (np.asarray(indices, dtype=np.float64) + 0.5) * self.voxel_size

    def occupied_centers(self) -> np.ndarray:
        """Centres (K×3, metres) of all occupied voxels."""
        return self.centers(np.argwhere(self.occupancy))


def cap_cavities(grid: OccupancyGrid, up_axis: int = 2) -> OccupancyGrid:
    """The collision envelope of an upright open container: cavities filled up to the rim.

    Fills, in every slice perpendicular to ``up_axis``, the empty regions enclosed by occupied
    voxels of that slice. A mug standing along z gets its cavity filled while its handle loop
    (which lies in a vertical plane) stays open.
    """
    if up_axis not in (0, 1, 2):
        raise GeometryError(f"up_axis must be 0, 1 or 2, got {up_axis}")
    occ = np.moveaxis(grid.occupancy, up_axis, 0)
    filled = np.empty_like(occ)
    for k in range(occ.shape[0]):
        filled[k] = ndimage.binary_fill_holes(occ[k])
    return OccupancyGrid(np.moveaxis(filled, 0, up_axis), grid.origin, grid.voxel_size)


def exact_pieces(grid: OccupancyGrid) -> list[ConvexPiece]:
    """The exact box cover of ``grid``: every occupied voxel and nothing else, however many boxes
    that takes (the object's own geometry, as fingers and the dense check meet it)."""
    return decompose_grid(grid, max_pieces=1 << 30, max_inflation_voxels=0.0).pieces


def pieces_within_budget(
    grid: OccupancyGrid,
    budgets: tuple[int, ...] = (DEFAULT_MAX_PIECES, 96, 128, 256, 4096),
    max_inflation_voxels: float = DEFAULT_MAX_INFLATION_VOXELS,
    keep_out: np.ndarray | None = None,
) -> list[ConvexPiece]:
    """The pieces of the first budget in ``budgets`` that :func:`decompose_grid` can meet: as few
    pieces as the grid allows, never failing on a grid that is merely complicated."""
    for budget in budgets[:-1]:
        try:
            return decompose_grid(grid, budget, max_inflation_voxels, keep_out).pieces
        except GeometryError:
            continue
    return decompose_grid(grid, budgets[-1], max_inflation_voxels, keep_out).pieces


def below_support(grid: OccupancyGrid, up_axis: int = 2) -> np.ndarray:
    """Voxels in the layers under the lowest occupied one (bool, grid-shaped): where an object
    resting on a support must not grow when its pieces are inflated."""
    occ = grid.occupancy.astype(bool)
    out = np.zeros_like(occ)
    layers = np.flatnonzero(occ.any(axis=tuple(a for a in range(3) if a != up_axis)))
    if len(layers):
        index = [slice(None)] * 3
        index[up_axis] = slice(0, int(layers[0]))
        out[tuple(index)] = True
    return out


def near_points(grid: OccupancyGrid, points: np.ndarray, radius: float) -> np.ndarray:
    """Voxels whose centres lie within ``radius`` metres of any of ``points`` (K×3, grid frame)
    (bool, grid-shaped): e.g. where an inflated cover must stay exact around a keypoint."""
    out = np.zeros(grid.shape, dtype=bool)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(pts) or radius <= 0.0:
        return out
    axes = [grid.origin[a] + (np.arange(grid.shape[a]) + 0.5) * grid.voxel_size for a in range(3)]
    for p in pts:
        d2 = sum(np.square(ax - c).reshape([-1 if a == i else 1 for i in range(3)]) for a, (ax, c) in enumerate(zip(axes, p)))
        out |= d2 <= radius * radius
    return out


class GridPieces(NamedTuple):
    """Result of :func:`decompose_grid`.

    ``pieces``: the box pieces (metres, grid frame). ``boxes``: the same boxes as voxel index
    ranges, int (K, 2, 3) with ``[lo, hi)`` per axis. ``inflation_voxels``: the dilation radius r
    that was needed (0 = exact cover); ``inflation_m`` = r · voxel_size: the pieces lie within
    this many metres of the occupied voxels. ``extra_voxels``: empty voxels covered by the pieces.
    """

    pieces: list[ConvexPiece]
    boxes: np.ndarray
    inflation_voxels: float
    inflation_m: float
    extra_voxels: int


def decompose_grid(
    grid: OccupancyGrid,
    max_pieces: int = DEFAULT_MAX_PIECES,
    max_inflation_voxels: float = DEFAULT_MAX_INFLATION_VOXELS,
    keep_out: np.ndarray | None = None,
) -> GridPieces:
    """Cover every occupied voxel with at most ``max_pieces`` axis-aligned box pieces.

    Tries the exact cover first, then lets boxes take in empty voxels within r voxels of the
    occupancy for r = 1, √2, √3, 2, √5, … up to ``max_inflation_voxels``, and returns the first cover
    with at most ``max_pieces`` boxes. Raises :class:`GeometryError` if none fits. ``keep_out``
    (bool, grid-shaped) marks empty voxels no piece may take in (e.g. below the object's support).
    """
    if max_pieces < 1:
        raise GeometryError(f"max_pieces must be at least 1, got {max_pieces}")
    if not (math.isfinite(max_inflation_voxels) and max_inflation_voxels >= 0.0):
        raise GeometryError(f"max_inflation_voxels must be ≥ 0, got {max_inflation_voxels}")
    occ = grid.occupancy
    if not occ.any():
        return GridPieces([], np.zeros((0, 2, 3), dtype=np.int64), 0.0, 0.0, 0)

    # The merge and redundancy passes remove few boxes, so a greedy cover far over budget is
    # abandoned early instead of being finished (keeps noisy grids from taking seconds).
    give_up = max(4 * max_pieces, _MERGE_LIMIT)
    dist: np.ndarray | None = None
    fewest = ""
    for r in _inflation_schedule(max_inflation_voxels):
        if r == 0.0:
            allowed = occ
        else:
            if dist is None:
                dist = ndimage.distance_transform_edt(~occ)
            allowed = dist <= r + 1e-9
            if keep_out is not None:
                allowed = allowed & (occ | ~keep_out)
        boxes = _box_cover(occ, allowed, give_up)
        if boxes is None:
            fewest = fewest or f"over {give_up}"
            continue
        if len(boxes) <= max_pieces:
            return _result(grid, boxes, r)
        fewest = f"{len(boxes)}"
    raise GeometryError(
        f"occupancy grid needs {fewest} box pieces even with {max_inflation_voxels:.3g} voxels of "
        f"inflation, more than max_pieces={max_pieces}; raise max_pieces or max_inflation_voxels"
    )


def grid_to_pieces(
    grid: OccupancyGrid,
    max_pieces: int = DEFAULT_MAX_PIECES,
    max_inflation_voxels: float = DEFAULT_MAX_INFLATION_VOXELS,
    keep_out: np.ndarray | None = None,
) -> list[ConvexPiece]:
    """The pieces of :func:`decompose_grid` (metres, grid frame), covering every occupied voxel."""
    return decompose_grid(grid, max_pieces, max_inflation_voxels, keep_out).pieces


def _inflation_schedule(max_r: float) -> list[float]:
    """0, then the distances between voxel centres up to ``max_r`` voxels: √k for the k ≥ 1 that
    are sums of three squares (1, √2, √3, 2, √5, √6, √8, 3, …)."""
    k_max = int(math.floor(max_r * max_r + 1e-9))
    m = math.isqrt(k_max)
    squares = {i * i + j * j + k * k for i in range(m + 1) for j in range(m + 1) for k in range(m + 1)}
    return [0.0] + [math.sqrt(k) for k in sorted(squares) if 1 <= k <= k_max]


def _result(grid: OccupancyGrid, boxes: np.ndarray, r: float) -> GridPieces:
    covered = np.zeros(grid.shape, dtype=bool)
    for lo, hi in boxes:
        covered[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    extra = int(np.count_nonzero(covered & ~grid.occupancy))
    h = grid.voxel_size
    pieces = [
        ConvexPiece.from_box(grid.origin + lo * h, grid.origin + hi * h, name=f"box{i}")
        for i, (lo, hi) in enumerate(boxes)
    ]
    return GridPieces(pieces, boxes, r, r * h, extra)


def _box_cover(occ: np.ndarray, allowed: np.ndarray, give_up: int) -> np.ndarray | None:
    """Boxes ``[lo, hi)`` (K, 2, 3) inside ``allowed`` whose union covers ``occ``, or ``None``
    once the greedy pass exceeds ``give_up`` boxes.

    Greedy: take the first uncovered occupied voxel in raster order, grow a maximal box around it
    inside ``allowed`` for each of the six axis orders, keep the one covering most uncovered
    voxels; then merge pairs whose bounding box stays inside ``allowed`` and drop boxes that other
    boxes make redundant.
    """
    runs = _Runs(allowed)
    uncovered = occ.copy()
    flat = uncovered.reshape(-1)
    boxes: list[tuple[list[int], list[int]]] = []
    for s in np.flatnonzero(flat):
        if not flat[s]:
            continue
        seed = [int(c) for c in np.unravel_index(s, occ.shape)]
        best, best_gain = None, -1
        for first in range(3):
            lo1, hi1 = runs.grow(seed, [c + 1 for c in seed], first)
            for second in range(3):
                if second == first:
                    continue
                lo2, hi2 = runs.grow(lo1, hi1, second)
                lo, hi = runs.grow(lo2, hi2, 3 - first - second)
                gain = int(np.count_nonzero(uncovered[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]))
                if gain > best_gain:
                    best, best_gain = (lo, hi), gain
        assert best is not None
        lo, hi = best
        uncovered[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = False
        boxes.append(best)
        if len(boxes) > give_up:
            return None
    arr = np.array(boxes, dtype=np.int64).reshape(-1, 2, 3)
    arr = _merge_pairs(arr, allowed)
    return _drop_redundant(arr, occ)


class _Runs:
    """Run lengths of ``allowed`` along each axis, for growing boxes in O(face) numpy steps.

    ``fwd[a][..., t, ...]`` (index t on axis a) is the number of consecutive allowed voxels from t
    in the +a direction; ``bwd[a][..., t, ...]`` the number ending at t − 1 in the −a direction.
    Both carry one extra zero slice, so growth stops at the grid border without special cases.
    """

    def __init__(self, allowed: np.ndarray):
        self.fwd: list[np.ndarray] = []
        self.bwd: list[np.ndarray] = []
        for a in range(3):
            m = np.moveaxis(allowed, a, 0).astype(np.int16)
            n = m.shape[0]
            f = np.zeros((n + 1,) + m.shape[1:], dtype=np.int16)
            b = np.zeros_like(f)
            for t in range(n - 1, -1, -1):
                f[t] = (f[t + 1] + 1) * m[t]
            for t in range(n):
                b[t + 1] = (b[t] + 1) * m[t]
            self.fwd.append(np.moveaxis(f, 0, a))
            self.bwd.append(np.moveaxis(b, 0, a))

    def grow(self, lo: list[int], hi: list[int], a: int) -> tuple[list[int], list[int]]:
        """The all-allowed box ``[lo, hi)`` grown as far as it goes along axis ``a``, both ways."""
        sl: list[slice | int] = [slice(lo[d], hi[d]) for d in range(3)]
        sl[a] = hi[a]
        up = int(self.fwd[a][tuple(sl)].min())
        sl[a] = lo[a]
        down = int(self.bwd[a][tuple(sl)].min())
        lo2, hi2 = list(lo), list(hi)
        hi2[a] += up
        lo2[a] -= down
        return lo2, hi2


def _summed_volume(mask: np.ndarray) -> np.ndarray:
    """3D summed-volume table with a zero border: ``S[i, j, k]`` = count of ``mask[:i, :j, :k]``."""
    s = np.zeros(tuple(n + 1 for n in mask.shape), dtype=np.int64)
    s[1:, 1:, 1:] = mask.cumsum(0).cumsum(1).cumsum(2)
    return s


def _box_counts(s: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Counts of the mask summed in ``s`` inside boxes ``[lo, hi)`` (arrays of shape (..., 3))."""
    x0, y0, z0 = lo[..., 0], lo[..., 1], lo[..., 2]
    x1, y1, z1 = hi[..., 0], hi[..., 1], hi[..., 2]
    return (
        s[x1, y1, z1] - s[x0, y1, z1] - s[x1, y0, z1] - s[x1, y1, z0]
        + s[x0, y0, z1] + s[x0, y1, z0] + s[x1, y0, z0] - s[x0, y0, z0]
    )


def _merge_pairs(boxes: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Repeatedly replace two boxes by their bounding box while it lies inside ``allowed``.

    All pairs are tested at once with a summed-volume table; each round merges the pair whose
    merged box is largest and tests only the new box against the rest. Skipped above
    ``_MERGE_LIMIT`` boxes (quadratic memory; such covers are far over any piece budget anyway).
    """
    if len(boxes) < 2 or len(boxes) > _MERGE_LIMIT:
        return boxes
    s = _summed_volume(allowed)
    lo = np.minimum(boxes[:, None, 0], boxes[None, :, 0])
    hi = np.maximum(boxes[:, None, 1], boxes[None, :, 1])
    vol = np.prod(hi - lo, axis=-1)
    score = np.where(_box_counts(s, lo, hi) == vol, vol, -1)  # merged volume, -1: not allowed
    np.fill_diagonal(score, -1)
    alive = np.ones(len(boxes), dtype=bool)
    boxes = boxes.copy()
    while True:
        flat = int(np.argmax(score))
        i, j = divmod(flat, len(boxes))
        if score[i, j] < 0:
            break
        # The merged box takes slot i; slot j dies.
        boxes[i] = [np.minimum(boxes[i, 0], boxes[j, 0]), np.maximum(boxes[i, 1], boxes[j, 1])]
        alive[j] = False
        score[j, :] = score[:, j] = -1
        lo_i = np.minimum(boxes[i, 0], boxes[:, 0])
        hi_i = np.maximum(boxes[i, 1], boxes[:, 1])
        vol_i = np.prod(hi_i - lo_i, axis=-1)
        row = np.where((_box_counts(s, lo_i, hi_i) == vol_i) & alive, vol_i, -1)
        row[i] = -1
        score[i, :] = score[:, i] = row
    return boxes[alive]


def _drop_redundant(boxes: np.ndarray, occ: np.ndarray) -> np.ndarray:
    """Remove boxes whose occupied voxels all lie in other boxes, smallest boxes first."""
    count = np.zeros(occ.shape, dtype=np.int32)
    for lo, hi in boxes:
        count[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] += 1
    keep = np.ones(len(boxes), dtype=bool)
    for idx in np.argsort(np.prod(boxes[:, 1] - boxes[:, 0], axis=1), kind="stable"):
        lo, hi = boxes[idx]
        sl = (slice(lo[0], hi[0]), slice(lo[1], hi[1]), slice(lo[2], hi[2]))
        if (count[sl][occ[sl]] >= 2).all():
            count[sl] -= 1
            keep[idx] = False
    return boxes[keep]
