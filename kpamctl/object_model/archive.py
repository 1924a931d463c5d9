"""The exact archive form of an object model (a bundle's ``perception/object.npz``):
:func:`object_to_npz` writes every field the planner reads, :func:`object_from_npz` reads it back
checked by the same validators as an object file (:mod:`kpamctl.object_model.checks`). The piece
limit is read from this module's globals at call time."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, cast

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.limits import MAX_OBJECT_PIECES
from kpamctl.object_model.checks import (Fail, _category, _check_keypoints, _confidence, _coordinates, _grasps, _grid,
                                         _names, _npz_arrays, _npz_fail, _npz_mesh, _numbers, _text)
from kpamctl.object_model.model import ObjectModel

_ARCHIVE_KEYS = ("category", "source", "keypoint_names", "keypoints", "confidence", "expected_error", "grasps",
                 "piece_counts", "piece_vertices", "piece_names", "shape_confidence", "sole_top_z",
                 "occupancy", "occupancy_origin", "occupancy_voxel_size", "envelope", "envelope_origin",
                 "envelope_voxel_size", "mesh_vertices", "mesh_triangles", "observed_points")
"""The arrays of :func:`object_to_npz`: every field of an ObjectModel the planner reads."""


def object_to_npz(obj: ObjectModel) -> bytes:
    """The object model as .npz bytes, exactly (every field the planner reads; a bundle's
    ``perception/object.npz``)."""
    names = list(obj.keypoints)
    arrays: dict[str, np.ndarray] = {
        "category": np.array(obj.category), "source": np.array(obj.source), "keypoint_names": np.array(names),
        "keypoints": np.array([obj.keypoints[n] for n in names], dtype=float).reshape(-1, 3),
        "confidence": np.array([obj.confidence.get(n, np.nan) for n in names], dtype=float),
        "expected_error": np.array([obj.expected_error.get(n, np.nan) for n in names], dtype=float),
        "grasps": np.array(obj.grasps, dtype=float).reshape(-1, 4, 4),
        "piece_counts": np.array([len(p.vertices) for p in obj.pieces], dtype=np.int64),
        "piece_vertices": np.vstack([p.vertices for p in obj.pieces]) if obj.pieces else np.zeros((0, 3)),
        "piece_names": np.array([p.name for p in obj.pieces]),
    }
    if obj.shape_confidence is not None:
        arrays["shape_confidence"] = np.array(obj.shape_confidence)
    if obj.sole_top_z is not None:
        arrays["sole_top_z"] = np.array(obj.sole_top_z)
    for key, grid in (("occupancy", obj.occupancy), ("envelope", obj.envelope)):
        if grid is not None:
            arrays[key] = grid.occupancy
            arrays[f"{key}_origin"] = grid.origin
            arrays[f"{key}_voxel_size"] = np.array(grid.voxel_size)
    if obj.mesh is not None:
        arrays["mesh_vertices"], arrays["mesh_triangles"] = obj.mesh
    if obj.observed_points is not None:
        arrays["observed_points"] = np.asarray(obj.observed_points, dtype=float).reshape(-1, 3)
    buf = io.BytesIO()
    np.savez_compressed(buf, **cast("dict[str, Any]", arrays))  # array names only (mypy matches ** to allow_pickle too)
    return buf.getvalue()


def _per_keypoint(fail: Fail, key: str, a: np.ndarray, n: int) -> np.ndarray:
    """One value per keypoint, each a finite non-negative number or NaN (none recorded)."""
    values = np.asarray(a)
    if values.dtype.kind not in "fiu" or values.shape != (n,):
        raise fail((key,), f"must be {n} numbers, one per keypoint, got shape {values.shape} of {values.dtype}")
    values = values.astype(float)
    if np.isinf(values).any() or (values < 0).any():
        raise fail((key,), "holds a value that is infinite or negative (NaN stands for none)")
    return values


def _archive_pieces(fail: Fail, a: dict[str, np.ndarray]) -> list[ConvexPiece]:
    """The convex pieces: ``piece_counts`` consecutive rows of ``piece_vertices`` each, at most
    MAX_OBJECT_PIECES."""
    counts = np.asarray(a["piece_counts"])
    if counts.dtype.kind not in "iu" or counts.ndim != 1:
        raise fail(("piece_counts",), f"must be 1-D integer counts, got shape {counts.shape} of {counts.dtype}")
    if len(counts) > MAX_OBJECT_PIECES:
        raise fail(("piece_counts",), f"lists {len(counts)} pieces, more than the limit of {MAX_OBJECT_PIECES}")
    names = _names(fail, ("piece_names",), a["piece_names"]) if len(counts) else []
    vertices = _coordinates(fail, ("piece_vertices",), _numbers(fail, ("piece_vertices",), a["piece_vertices"], (None, 3)))
    if len(names) != len(counts) or (counts.size and (counts.min() < 1 or int(counts.sum()) != len(vertices))):
        raise fail(("piece_counts",), f"does not split the {len(vertices)} rows of 'piece_vertices' into the "
                                      f"{len(names)} pieces of 'piece_names'")
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    try:
        return [ConvexPiece(vertices[starts[i]:starts[i + 1]], name=name) for i, name in enumerate(names)]
    except GeometryError as exc:
        raise fail(("piece_vertices",), str(exc)) from None


def object_from_npz(data: bytes, display: str = "object.npz") -> ObjectModel:
    """The object model back from :func:`object_to_npz`'s bytes, checked as an object file is
    (:func:`load_object`); InputError (exit 3) naming ``display`` and the array otherwise."""
    fail = _npz_fail(display)
    a = _npz_arrays(Path(display), data, _ARCHIVE_KEYS, ("occupancy", "envelope"), display)
    for key in ("category", "source", "keypoint_names", "keypoints", "confidence", "expected_error", "grasps",
                "piece_counts", "piece_vertices", "piece_names"):
        if key not in a:
            raise fail((key,), "missing")
    category = _category(fail, ("category",), _text(fail, ("category",), a["category"]))
    names = _names(fail, ("keypoint_names",), a["keypoint_names"])
    keypoints = _check_keypoints(display, category, names, a["keypoints"])
    conf, err = (_per_keypoint(fail, key, a[key], len(names)) for key in ("confidence", "expected_error"))
    _confidence(fail, lambda i: ("confidence", i), conf[np.isfinite(conf)])
    grids = {key: _grid(fail, ((key,), (f"{key}_origin",), (f"{key}_voxel_size",)), category, a[key],
                        a.get(f"{key}_origin"), a.get(f"{key}_voxel_size")) if key in a else None
             for key in ("occupancy", "envelope")}
    scalars = {key: float(_numbers(fail, (key,), a[key], ())) if key in a else None for key in ("shape_confidence", "sole_top_z")}
    if scalars["shape_confidence"] is not None and not 0.0 < scalars["shape_confidence"] < 1.0:
        raise fail(("shape_confidence",), f"{scalars['shape_confidence']:g} is not a probability between 0 and 1")
    if scalars["sole_top_z"] is not None:
        _coordinates(fail, ("sole_top_z",), np.array([scalars["sole_top_z"]]))
    observed = _coordinates(fail, ("observed_points",), _numbers(fail, ("observed_points",), a["observed_points"], (None, 3))) \
        if "observed_points" in a else None
    return ObjectModel(category, keypoints, _archive_pieces(fail, a), {k: float(c) for k, c in zip(names, conf) if np.isfinite(c)},
                       _grasps(fail, ("grasps",), a["grasps"]), grids["occupancy"], _npz_mesh(fail, a),
                       _text(fail, ("source",), a["source"]), expected_error={k: float(e) for k, e in zip(names, err) if np.isfinite(e)},
                       envelope=grids["envelope"], shape_confidence=scalars["shape_confidence"], sole_top_z=scalars["sole_top_z"],
                       observed_points=observed)
