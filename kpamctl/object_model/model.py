"""The object model itself (:class:`ObjectModel`: keypoints and convex pieces in the world frame),
the check of an object against the task it is planned for, and the model of a perception
(:func:`from_perception`, :data:`CONFIDENT_CUTS`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from kpamctl.errors import InputError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces

if TYPE_CHECKING:
    from kpamctl.spec.model import TaskSpec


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
    observed_points: np.ndarray | None = None
    """The object's depth points the camera saw (P×3, world, m) when it came from perception: rim
    grasps open around the wall as thick as they show it (:mod:`kpamctl.grasp.wall`); None: not
    observed (an object file)."""


def check_object_for_task(obj: ObjectModel, task: "TaskSpec") -> None:
    """InputError (exit 3) unless ``obj`` can be planned with for ``task``: of the task's
    category, with every keypoint the task lists and its terms name (naming each missing keypoint
    and the spec field that uses it)."""
    from kpamctl.terms import TERM_TYPES

    source = obj.source or "the object model"
    if obj.category != task.category:
        raise InputError(f"{source}: the object is a {obj.category}, but {task.file} ($.category) is a task for a {task.category}")
    missing: list[tuple[Any, str]] = [(name, f"$.keypoints[{i}]") for i, name in enumerate(task.keypoints) if name not in obj.keypoints]
    missing += [(term.params.get(f), f"{term.where}.{f}") for term in (*task.constraints, *task.costs)
                for f in TERM_TYPES[term.type].keypoint_fields if term.params.get(f) not in obj.keypoints]
    if missing:
        names = sorted({str(n) for n, _ in missing})
        uses = ", ".join(f"'{n}' at {where}" for n, where in missing)
        have = ", ".join(obj.keypoints) or "none"
        raise InputError(f"{source}: the object has no keypoint {', '.join(repr(n) for n in names)}, which {task.file} uses "
                         f"({uses}); the object's keypoints: {have}")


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
    The keypoints and the mesh are the network's either way; ``observed_points`` are the segmented
    depth points (world)."""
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
                       sole_top_z=(perception.support_z + perception.sole_top) if np.isfinite(perception.sole_top) else None,
                       observed_points=obs.to_world(obs.points_obs))
