"""The validators of object files: every field checked where it enters, naming the file and the
field (shapes, finite numbers, coordinates within MAX_COORDINATE_M, category and keypoints, grasps,
confidences, the grid's cells, voxel size, category size and box pieces), and the bounded read of
an ``.npz``'s arrays. Shared by the file forms (:mod:`kpamctl.object_model.files`) and the archive
form (:mod:`kpamctl.object_model.archive`); its underscored helpers are private to
:mod:`kpamctl.object_model` by convention. The limits are read from this module's globals at call
time."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
from scipy import ndimage

from kpamctl.category import CATEGORIES, object_size, size_problem
from kpamctl.errors import GeometryError, InputError, SpecError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.voxels import OccupancyGrid, decompose_grid
from kpamctl.limits import (MAX_COORDINATE_M, MAX_GRID_VOXELS, MAX_OBJECT_GRASPS,
                            MAX_OBJECT_PIECES, VOXEL_SIZE_RANGE_M)
from kpamctl.transforms import rigid_problem
from kpamctl.spec.yamldoc import PathKey, YamlDocument, format_path

Fail = Callable[[PathKey, str], InputError]
"""Makes the error for a problem at a field of an object file (keys and indices from its root)."""

_NPZ_KEYS = ("category", "keypoint_names", "keypoints", "confidence", "occupancy", "origin", "voxel_size",
             "mesh_vertices", "mesh_triangles", "grasps")
"""The arrays of an ``object.npz`` the loader reads; any other array is left unread."""
_MAX_ARRAY_BYTES = 8 * MAX_GRID_VOXELS
"""Bytes: the most data one array of an object file may hold (a full grid of 8-byte numbers)."""


def _npz_fail(path: Path | str) -> Fail:
    """Errors naming the file and the array (``FILE: array 'keypoints[2]': …``)."""

    def fail(field: PathKey, message: str) -> InputError:
        return InputError(f"{path}: array '{format_path(field)[2:]}': {message}")

    return fail


def _json_fail(doc: YamlDocument) -> Fail:
    """Located errors at the field's line and column (``FILE:LINE:COL: error: $.field: …``)."""

    def fail(field: PathKey, message: str) -> InputError:
        return SpecError([doc.diagnostic(field, message)])

    return fail


def _numbers(fail: Fail, field: PathKey, a, shape: tuple[int | None, ...]) -> np.ndarray:
    """``a`` as finite floats of ``shape`` (None: any length), or the error naming ``field``."""
    a = np.asarray(a)
    want = "×".join("N" if n is None else str(n) for n in shape) or "a single"
    if a.dtype.kind not in "fiu" or a.ndim != len(shape) or any(n is not None and g != n for g, n in zip(a.shape, shape)):
        raise fail(field, f"must be {want} number{'s' if shape else ''}, got shape {a.shape} of {a.dtype}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise fail(field, "holds NaN or infinite values")
    return a


def _coordinates(fail: Fail, field: PathKey, a: np.ndarray) -> np.ndarray:
    """``a`` (metres), unless a coordinate lies beyond ±MAX_COORDINATE_M."""
    far = float(np.abs(a).max(initial=0.0))
    if far > MAX_COORDINATE_M:
        raise fail(field, f"holds a coordinate of {far:.4g} m, beyond the ±{MAX_COORDINATE_M:g} m any position may be")
    return a


def _text(fail: Fail, field: PathKey, a: np.ndarray) -> str:
    """The one text value of a 0-d (or 1-element) array."""
    if a.dtype.kind != "U" or a.size != 1:
        raise fail(field, f"must be one text value, got shape {a.shape} of {a.dtype}")
    return str(a.reshape(()))


def _category(fail: Fail, field: PathKey, name: str) -> str:
    """``name``, one of the known categories."""
    if name not in CATEGORIES:
        raise fail(field, f"unknown category '{name}'; known: {', '.join(CATEGORIES)}")
    return name


def _keypoints(fail: Fail, category: str, names: list[str], xyz: np.ndarray,
               name_field: Callable[[int], PathKey], xyz_field: Callable[[int], PathKey]) -> dict[str, np.ndarray]:
    """Keypoints by name (world, m): names of ``category``, each once, within MAX_COORDINATE_M."""
    known = CATEGORIES[category].keypoints
    for i, name in enumerate(names):
        if name not in known:
            raise fail(name_field(i), f"category '{category}' has no keypoint '{name}'; its keypoints: {', '.join(known)}")
        if name in names[:i]:
            raise fail(name_field(i), f"keypoint '{name}' is listed twice")
    for i in range(len(names)):
        _coordinates(fail, xyz_field(i), xyz[i])
    return {n: xyz[i].copy() for i, n in enumerate(names)}


def _check_keypoints(path: str | Path, category: str, names: list[str], xyz: np.ndarray) -> dict[str, np.ndarray]:
    """The keypoints of an ``object.npz``'s arrays (``category``, ``keypoint_names``,
    ``keypoints`` K×3 m), or InputError naming the file and the array."""
    fail = _npz_fail(Path(path))
    _category(fail, ("category",), category)
    xyz = _numbers(fail, ("keypoints",), xyz, (None, 3))
    if len(xyz) != len(names):
        raise fail(("keypoints",), f"has {len(xyz)} rows but keypoint_names has {len(names)} names")
    return _keypoints(fail, category, names, xyz, lambda i: ("keypoint_names", i), lambda i: ("keypoints", i))


def _names(fail: Fail, field: PathKey, a: np.ndarray) -> list[str]:
    """The names of a 1-D text array."""
    if a.dtype.kind != "U" or a.ndim != 1:
        raise fail(field, f"must be a list of names (1-D text), got shape {a.shape} of {a.dtype}")
    return [str(n) for n in a]


def _grasps(fail: Fail, field: PathKey, a) -> list[np.ndarray]:
    """Grasp transforms T_world_grasp (G×4×4, m): at most MAX_OBJECT_GRASPS, each rigid."""
    mats = _numbers(fail, field, a, (None, 4, 4)) if np.asarray(a).size else np.zeros((0, 4, 4))
    if len(mats) > MAX_OBJECT_GRASPS:
        raise fail(field, f"lists {len(mats)} grasps, more than the limit of {MAX_OBJECT_GRASPS}")
    for i, T in enumerate(mats):
        problem = rigid_problem(T)
        if problem:
            raise fail((*field, i), f"grasp {problem}")
        _coordinates(fail, (*field, i), T[:3, 3])
    return [T.copy() for T in mats]


def _confidence(fail: Fail, field: Callable[[int], PathKey], values: np.ndarray) -> None:
    """Each confidence a probability in [0, 1]."""
    for i, c in enumerate(values):
        if not 0.0 <= c <= 1.0:
            raise fail(field(i), f"confidence {c:g} is not a probability in [0, 1]")


def _grid_cells(fail: Fail, field: PathKey, shape: tuple[int, ...]) -> None:
    """A 3-D grid of at most MAX_GRID_VOXELS cells."""
    if len(shape) != 3 or min(shape) < 1:
        raise fail(field, f"occupancy grid must be a non-empty 3-D array (Nx×Ny×Nz), got shape {tuple(shape)}")
    cells = int(np.prod(shape, dtype=object))
    if cells > MAX_GRID_VOXELS:
        side = round(MAX_GRID_VOXELS ** (1 / 3))
        raise fail(field, f"occupancy grid {'×'.join(map(str, shape))} has {cells} cells, more than the limit of "
                          f"{MAX_GRID_VOXELS} ({side}³)")


def _grid(fail: Fail, fields: tuple[PathKey, PathKey, PathKey], category: str, occ, origin, voxel_size) -> OccupancyGrid:
    """The occupancy grid (world, m) of an object file, checked: shape and cells, 0/1 values, at
    least one occupied voxel, origin and voxel size, and the object's size for its category."""
    occ_field, origin_field, size_field = fields
    occ = np.asarray(occ)
    _grid_cells(fail, occ_field, occ.shape)
    if occ.dtype != np.bool_ and (occ.dtype.kind not in "iu" or not np.isin(occ, (0, 1)).all()):
        raise fail(occ_field, f"occupancy grid must be boolean (or 0/1 integers), got dtype {occ.dtype}; "
                              "threshold probabilities first, e.g. probs > 0.5")
    if not occ.any():
        raise fail(occ_field, "occupancy grid has no occupied voxel")
    origin = _coordinates(fail, origin_field, _numbers(fail, origin_field, origin, (3,)))
    h = float(_numbers(fail, size_field, voxel_size, ()))
    lo, hi = VOXEL_SIZE_RANGE_M
    if not lo <= h <= hi:
        raise fail(size_field, f"voxel size {h:g} m is outside {lo:g}–{hi:g} m")
    grid = OccupancyGrid(occ.astype(bool), origin, h)
    _coordinates(fail, origin_field, grid.bounds[1])
    problem = size_problem(category, object_size(_occupied_corners(grid)))
    if problem:
        raise fail(occ_field, f"the occupied voxels span an object that {problem}")
    return grid


def _occupied_corners(grid: OccupancyGrid) -> np.ndarray:
    """Lowest and highest corners (m) of the occupied voxels of each column (i, j): the points that
    decide the object's horizontal extent and height."""
    occ = grid.occupancy
    cols = np.argwhere(occ.any(axis=2))
    z = np.arange(occ.shape[2])
    filled = occ[cols[:, 0], cols[:, 1]]
    k_lo = np.where(filled, z, occ.shape[2]).min(axis=1)
    k_hi = np.where(filled, z, -1).max(axis=1) + 1
    h = grid.voxel_size
    pts = [np.column_stack([cols + offset, k]) for offset in ((0, 0), (0, 1), (1, 0), (1, 1)) for k in (k_lo, k_hi)]
    return grid.origin + np.concatenate(pts).astype(float) * h


def _grid_pieces(fail: Fail, field: PathKey, grid: OccupancyGrid) -> list[ConvexPiece]:
    """The exact box cover of ``grid`` (every occupied voxel and nothing else), at most
    MAX_OBJECT_PIECES boxes: one per separate clump of voxels at least, so scattered voxels are
    refused before any cover is built."""
    noisy = "(is the grid noisy, with scattered voxels?)"
    clumps = int(ndimage.label(grid.occupancy)[1])
    if clumps > MAX_OBJECT_PIECES:
        raise fail(field, f"occupancy grid has {clumps} separate clumps of voxels, each at least one box piece: more "
                          f"than the limit of {MAX_OBJECT_PIECES} pieces {noisy}")
    try:
        return decompose_grid(grid, MAX_OBJECT_PIECES, 0.0).pieces
    except GeometryError:
        raise fail(field, f"occupancy grid needs more box pieces to cover it exactly than the limit of "
                          f"{MAX_OBJECT_PIECES} {noisy}") from None


def _npz_arrays(path: Path, data: bytes | None = None, keys: tuple[str, ...] | None = None, grids: tuple[str, ...] = ("occupancy",),
                display: str | None = None) -> dict[str, np.ndarray]:
    """The arrays ``keys`` (default :data:`_NPZ_KEYS`) an ``.npz`` has — the file at ``path``, or
    ``data`` (its bytes, named ``display``) — each read only once its header shows it within
    bounds (``grids`` within MAX_GRID_VOXELS cells, every array within _MAX_ARRAY_BYTES)."""
    from kpamctl.npz_io import NpzError, npz_headers, npz_read

    keys = _NPZ_KEYS if keys is None else keys
    name = display or str(path)
    fail = _npz_fail(name)

    def source():
        return path if data is None else io.BytesIO(data)

    try:
        headers = npz_headers(source())
    except NpzError as exc:
        raise InputError(f"{name}: {exc}") from None
    for key in keys:
        head = headers.get(key)
        if head is None:
            continue
        if key in grids:
            _grid_cells(fail, (key,), head.shape)
        if head.nbytes > _MAX_ARRAY_BYTES:
            raise fail((key,), f"declares shape {head.shape} of {head.dtype} ({head.nbytes} bytes), more than the "
                               f"{_MAX_ARRAY_BYTES} bytes an object file's array may hold")
    try:
        return npz_read(source(), [k for k in keys if k in headers])
    except NpzError as exc:
        raise InputError(f"{name}: {exc}") from None


def _npz_mesh(fail: Fail, data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The surface mesh (vertices V×3 m, triangles F×3 indices into them), when the file has one."""
    if "mesh_vertices" not in data and "mesh_triangles" not in data:
        return None
    for key in ("mesh_vertices", "mesh_triangles"):
        if key not in data:
            raise fail((key,), "missing: mesh_vertices and mesh_triangles go together")
    vertices = _coordinates(fail, ("mesh_vertices",), _numbers(fail, ("mesh_vertices",), data["mesh_vertices"], (None, 3)))
    tri = np.asarray(data["mesh_triangles"])
    if tri.dtype.kind not in "iu" or tri.ndim != 2 or tri.shape[1] != 3:
        raise fail(("mesh_triangles",), f"must be N×3 integer vertex indices, got shape {tri.shape} of {tri.dtype}")
    if tri.size and (tri.min() < 0 or tri.max() >= len(vertices)):
        raise fail(("mesh_triangles",), f"indexes vertices outside 0…{len(vertices) - 1}")
    return vertices, tri.astype(np.int64)
