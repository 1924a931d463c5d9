"""The true object of a synthetic frame, prepared for physics: its mesh and collision pieces in its
own frame, where it starts, its keypoints, and a plausible mass.

The truth file's mesh is in the world at rest; its object frame is ``T_world_object`` (the mug's
bottom centre, z up). The collision geometry is the project's exact voxel box cover of the true
solid at 2.5 mm — the very voxels ``kpamctl.eval.truth.load_truth`` gives ``kpamctl check --truth``
(both call :func:`kpamctl.geometry.solid.truth_occupancy`), so its lowest layer starts on the
support plane — not a CoACD decomposition: CoACD takes 47–67 s on a procedural mug on this machine
(measured, docs/physics.md), the box cover 0.1 s, and boxes are MuJoCo's cheapest exact collision
primitive. Only evaluation opens truth files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.geometry.solid import TRUTH_VOXEL
from kpamctl.geometry.solid import truth_occupancy
from kpamctl.geometry.voxels import exact_pieces
from kpamctl.truth_file import read_truth_file



@dataclass(frozen=True, eq=False)
class TrueObject:
    """The true object, in its own frame (metres).

    ``boxes``: collision boxes as (centre (3,), rotation (3×3), half extents (3,)) in the object
    frame; ``vertices``/``triangles``: the true mesh in the object frame (for pictures and for
    judging where it ended); ``keypoints``: object frame; ``T_world_object``: the start pose (4×4).
    The planner's object frame is the world at perception time, so a plan that holds the object as
    planned puts this frame at ``T_world_ee(q) · T_ee_object · T_world_object``.
    """

    category: str
    T_world_object: np.ndarray
    boxes: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    vertices: np.ndarray
    triangles: np.ndarray
    keypoints: dict[str, np.ndarray]
    mass: float
    source: str

    def world_keypoints(self, T_world_object: np.ndarray) -> dict[str, np.ndarray]:
        """Keypoints (world, metres) with the object at ``T_world_object``."""
        return {k: T_world_object[:3, :3] @ p + T_world_object[:3, 3] for k, p in self.keypoints.items()}

    def world_vertices(self, T_world_object: np.ndarray) -> np.ndarray:
        """Mesh vertices (world, metres) with the object at ``T_world_object``."""
        return self.vertices @ T_world_object[:3, :3].T + T_world_object[:3, 3]


def load_true_object(path: str | Path, mass: float | None = None, voxel: float = TRUTH_VOXEL) -> TrueObject:
    """The true object of a ``*.truth.npz`` ready for physics; ``mass`` (kg) defaults by category.

    Reads the keys ``kpamctl.eval.truth.load_truth`` reads plus ``T_world_object``, and covers the
    true solid at ``voxel`` (m) with the same voxels (:func:`kpamctl.geometry.solid.truth_occupancy`).
    Raises :class:`InputError` (exit 3), naming the file, for an unreadable or incomplete truth file.
    """
    truth = read_truth_file(path, require_pose=True)
    T, V, F, category = truth.T_world_object, truth.vertices, truth.triangles, truth.category
    assert T is not None  # require_pose
    if mass is None:
        mass = CATEGORIES[category].mass_kg
    if not (np.isfinite(mass) and mass > 0):
        raise InputError(f"object mass must be > 0 kg, got {mass}")
    pieces = exact_pieces(truth_occupancy(truth, voxel))  # bounded (truth_grid_extent) before voxelising
    if not pieces:
        raise InputError(f"{truth.path}: the true mesh encloses no volume at {voxel * 1000:g} mm")
    T_inv = np.linalg.inv(T)
    R_inv, t_inv = T_inv[:3, :3], T_inv[:3, 3]
    boxes = []
    for piece in pieces:  # the exact voxel cover is boxes only
        assert piece.box is not None
        lo, hi = piece.box
        boxes.append((R_inv @ ((lo + hi) / 2) + t_inv, R_inv.copy(), (hi - lo) / 2))
    return TrueObject(
        category=category,
        T_world_object=T,
        boxes=tuple(boxes),
        vertices=V @ R_inv.T + t_inv,
        triangles=F,
        keypoints={n: R_inv @ truth.keypoints[i] + t_inv for i, n in enumerate(truth.keypoint_names)},
        mass=float(mass),
        source=str(truth.path),
    )
