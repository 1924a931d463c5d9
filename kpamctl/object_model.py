"""The object model the planner consumes and perception produces: keypoints + dense geometry.

Two file forms carry the same content (``schemas/object.schema.json`` describes the JSON one):

- ``object.json``: ``{category, keypoints: {name: [x, y, z]}, confidence?, geometry: {mesh?: FILE,
  occupancy?: {file: GRID.npy, origin, voxel_size}}, grasps?}``, files relative to it;
- ``object.npz``: ``category`` (str), ``keypoint_names`` (K), ``keypoints`` (K×3), optional
  ``confidence`` (K), ``occupancy`` (bool N×N×N) with ``origin`` (3) and ``voxel_size`` (), and/or
  ``mesh_vertices`` (V×3) with ``mesh_triangles`` (F×3), optional ``grasps`` (G×4×4).

Everything is in the world frame at perception time (metres), so the object's frame *is* the world
frame before the grasp; once grasped it moves with ``T_world_ee(q) · T_ee_object``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import Diagnostic, InputError, SpecError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces


@dataclass
class ObjectModel:
    """Keypoints (world, m) and convex pieces (world, m) of one object instance."""

    category: str
    keypoints: dict[str, np.ndarray]
    pieces: list[ConvexPiece]
    confidence: dict[str, float] = field(default_factory=dict)
    grasps: list[np.ndarray] = field(default_factory=list)
    occupancy: OccupancyGrid | None = None
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    source: str = ""
    expected_error: dict[str, float] = field(default_factory=dict)
    """Per keypoint, how far (m) perception expects it to be off; the planner keeps that much of a
    tolerance in reserve."""
    envelope: OccupancyGrid | None = None
    """The collision envelope (openings capped) when known separately from ``occupancy`` (the
    walls); otherwise the planner caps ``occupancy`` itself."""
    grasp_geometry: OccupancyGrid | None = None
    """Where grasps are sampled when that differs from the planning geometry (the keypoints-only
    baseline grasps what the camera saw but plans with no geometry); None: the usual grids."""
    sole_top_z: float | None = None
    """World z (m) where the object's sole ends, when perception saw it (a shoe's welt,
    :mod:`kpamctl.perception.sole_line`): grasps keep their pads' lower edge off just under it."""
    shape_confidence: float | None = None
    """The probability the completion was cut at when above the network's own thresholds (the
    confident shape, :data:`CONFIDENT_CUTS`); None: the network's thresholds."""


def _fail(path: Path, message: str, where: str = "$") -> InputError:
    return SpecError([Diagnostic(str(path), 1, 1, where, message)])


def _check_keypoints(path: Path, category: str, names: list[str], xyz: np.ndarray) -> dict[str, np.ndarray]:
    if category not in CATEGORIES:
        raise _fail(path, f"unknown category '{category}'; known: {', '.join(CATEGORIES)}", "$.category")
    known = CATEGORIES[category].keypoints
    for name in names:
        if name not in known:
            raise _fail(path, f"category '{category}' has no keypoint '{name}'", f"$.keypoints.{name}")
    if xyz.shape != (len(names), 3) or not np.isfinite(xyz).all():
        raise _fail(path, "keypoints must be finite [x, y, z] triples", "$.keypoints")
    return {n: xyz[i].copy() for i, n in enumerate(names)}


def _grid(path: Path, occ: np.ndarray, origin, voxel_size) -> OccupancyGrid:
    from kpamctl.errors import GeometryError

    try:
        return OccupancyGrid(np.asarray(occ), np.asarray(origin, dtype=float), float(voxel_size))
    except GeometryError as exc:
        raise _fail(path, f"occupancy grid: {exc}", "$.geometry.occupancy") from None


def _pieces_from(path: Path, grid: OccupancyGrid | None, mesh_file: Path | None) -> list[ConvexPiece]:
    from kpamctl.errors import GeometryError
    from kpamctl.geometry.mesh_pieces import mesh_to_pieces

    try:
        if grid is not None:
            return exact_pieces(grid)
        if mesh_file is not None:
            return mesh_to_pieces(mesh_file, method="voxels").pieces
    except GeometryError as exc:
        raise _fail(path, f"geometry: {exc}", "$.geometry") from None
    raise _fail(path, "the object has no geometry (a mesh or an occupancy grid)", "$.geometry")


def load_object(path: str | Path) -> ObjectModel:
    """Load an object file (``.json`` or ``.npz``); InputError (exit 3) naming the file on bad input."""
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "object file not found")
    if path.suffix == ".npz":
        return _load_npz(path)
    if path.suffix == ".json":
        return _load_json(path)
    raise _fail(path, "an object file is .json or .npz")


def _load_npz(path: Path) -> ObjectModel:
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable archive is bad input
        raise _fail(path, f"not a readable .npz archive: {exc}") from None
    for key in ("category", "keypoint_names", "keypoints"):
        if key not in data:
            raise _fail(path, f"missing array '{key}'", f"$.{key}")
    category = str(data["category"])
    names = [str(n) for n in data["keypoint_names"]]
    keypoints = _check_keypoints(path, category, names, np.asarray(data["keypoints"], dtype=float))
    grid = None
    if "occupancy" in data:
        grid = _grid(path, data["occupancy"], data.get("origin", np.zeros(3)), data.get("voxel_size", 0.0))
    mesh = None
    if "mesh_vertices" in data and "mesh_triangles" in data:
        mesh = (np.asarray(data["mesh_vertices"], float), np.asarray(data["mesh_triangles"], int))
    if grid is None:
        raise _fail(path, "an .npz object needs an occupancy grid (occupancy, origin, voxel_size)", "$.occupancy")
    conf = {n: float(c) for n, c in zip(names, data["confidence"])} if "confidence" in data else {}
    grasps = [np.asarray(g, float) for g in data.get("grasps", np.zeros((0, 4, 4)))]
    return ObjectModel(category, keypoints, _pieces_from(path, grid, None), conf, grasps, grid, mesh, str(path))


def _load_json(path: Path) -> ObjectModel:
    from kpamctl.spec.schema import schema_diagnostics
    from kpamctl.spec.yamldoc import load_yaml

    doc = load_yaml(path)  # JSON is YAML: located syntax errors for free
    problems = schema_diagnostics(doc, "object")
    if problems:
        raise SpecError(problems)
    data = doc.data
    names = list(data["keypoints"])
    keypoints = _check_keypoints(path, data["category"], names, np.array([data["keypoints"][n] for n in names], float))
    geometry = data["geometry"]
    grid = None
    if "occupancy" in geometry:
        occ_spec = geometry["occupancy"]
        grid_file = path.parent / occ_spec["file"]
        try:
            occ = np.load(grid_file, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001
            raise _fail(path, f"occupancy file '{occ_spec['file']}' unreadable: {exc}", "$.geometry.occupancy.file") from None
        grid = _grid(path, occ, occ_spec["origin"], occ_spec["voxel_size"])
    mesh_file = path.parent / geometry["mesh"] if "mesh" in geometry else None
    pieces = _pieces_from(path, grid, mesh_file)
    grasps = [np.asarray(g, float) for g in data.get("grasps", [])]
    return ObjectModel(data["category"], keypoints, pieces, dict(data.get("confidence", {})), grasps, grid, None, str(path))


def save_object_json(model: ObjectModel, path: str | Path, mesh_file: str | None = None) -> None:
    """Write ``model`` as object.json (+ its occupancy grid as ``<stem>.occupancy.npy``)."""
    path = Path(path)
    geometry: dict = {}
    if model.occupancy is not None:
        grid_file = path.with_suffix(".occupancy.npy")
        np.save(grid_file, model.occupancy.occupancy)
        geometry["occupancy"] = {"file": grid_file.name, "origin": model.occupancy.origin.tolist(), "voxel_size": model.occupancy.voxel_size}
    if mesh_file:
        geometry["mesh"] = mesh_file
    doc = {"category": model.category, "keypoints": {k: v.tolist() for k, v in model.keypoints.items()}, "geometry": geometry}
    if model.confidence:
        doc["confidence"] = model.confidence
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


CONFIDENT_CUTS = (0.7, 0.8)
"""Probabilities the completion is cut at, in turn, when the network's own cut leaves no grasp or no
feasible plan (:func:`kpamctl.plan.perceived.plan_perceived`). A shoe's unseen side is where the
completion is least sure and most often too wide; above these levels only material the network is
confident of remains. Measured with ``kpamctl eval specs/shoe_on_shelf.yaml --instances 50``
(docs/results.md): test seeds 2000050–99 64% → 72–74%, 2000000–49 84% → 88%."""


def from_perception(perception, confidence: float | None = None) -> ObjectModel:
    """The object model of a :class:`kpamctl.perception.Perception` (world frame, metres): the
    predicted walls as its occupancy (what the fingers meet), the predicted envelope as its
    envelope (what the scene meets). ``confidence`` (a probability, 0–1): cut both at least there
    instead of at the network's thresholds (the confident shape); recorded as ``shape_confidence``.
    The keypoints and the mesh are the network's either way."""
    from kpamctl.errors import InputError
    from kpamctl.perception.resample import world_grid

    obs = perception.observation
    envelope, walls_level = perception.occupancy, perception.thresholds["walls"]
    if confidence is not None:
        if not 0.0 < confidence < 1.0:
            raise InputError(f"shape confidence must be a probability between 0 and 1, got {confidence}")
        envelope, _ = world_grid(perception.prob_obs[0], obs.origin, obs.voxel_size, obs.T_world_obs,
                                 max(confidence, perception.thresholds["envelope"]))
        walls_level = max(confidence, walls_level)
    if not envelope.occupancy.any():
        raise InputError(f"{perception.frame_path}: shape completion found no object geometry"
                         + (f" above probability {confidence}" if confidence is not None else ""))
    walls, _ = world_grid(perception.prob_obs[1], obs.origin, obs.voxel_size, obs.T_world_obs, walls_level)
    if not walls.occupancy.any():
        walls = envelope
    keypoints = {n: np.asarray(perception.keypoints[i], dtype=float) for i, n in enumerate(perception.keypoint_names)}
    kp_confidence = {n: float(perception.confidence[i]) for i, n in enumerate(perception.keypoint_names)}
    errors = {n: float(perception.expected_error[i]) for i, n in enumerate(perception.keypoint_names)}
    return ObjectModel(perception.category, keypoints, exact_pieces(walls), kp_confidence, [], walls,
                       (perception.mesh_vertices, perception.mesh_triangles), str(perception.frame_path),
                       expected_error=errors, envelope=envelope, shape_confidence=confidence,
                       sole_top_z=(perception.support_z + perception.sole_top) if np.isfinite(perception.sole_top) else None)
