"""The true object of a synthetic frame, prepared for physics: its mesh and collision pieces in its
own frame, where it starts, its keypoints, and a plausible mass.

The truth file's mesh is in the world at rest; its object frame is ``T_world_object`` (the mug's
bottom centre, z up). The collision geometry is the project's exact voxel box cover of the true
solid at 2.5 mm — the grid and cover ``kpamctl.eval.truth.load_truth`` builds for ``kpamctl check
--truth``, voxelised in numpy (:mod:`kpamctl.sim.voxelize`) — not a CoACD decomposition: CoACD takes 47–67 s on a procedural mug on this machine
(measured, docs/physics.md), the box cover 0.1 s, and boxes are MuJoCo's cheapest exact collision
primitive. Only evaluation opens truth files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kpamctl.errors import InputError
from kpamctl.eval.truth import TRUTH_VOXEL
from kpamctl.geometry.voxels import exact_pieces
from kpamctl.sim.voxelize import truth_grid

MASS_KG: dict[str, float] = {"mug": 0.30, "shoe": 0.40}
"""Default mass (kg) of a category's instances: a ceramic mug, a light shoe."""
DEFAULT_MASS_KG = 0.30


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


def _rigid(T: np.ndarray, path: Path) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"{path}: truth 'T_world_object' must be a finite 4×4 transform")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError(f"{path}: truth 'T_world_object' is not a rigid transform")
    return T


def load_true_object(path: str | Path, mass: float | None = None, voxel: float = TRUTH_VOXEL) -> TrueObject:
    """The true object of a ``*.truth.npz`` ready for physics; ``mass`` (kg) defaults by category.

    Reads the keys ``kpamctl.eval.truth.load_truth`` reads plus ``T_world_object``, and covers the
    true solid at ``voxel`` (m) exactly as it does (numpy ray parity, :mod:`kpamctl.sim.voxelize`).
    Raises :class:`InputError` (exit 3), naming the file, for an unreadable or incomplete truth file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such truth file")
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception:  # noqa: BLE001 - any unreadable archive is bad input
        raise InputError(f"{path}: not a truth file (a .truth.npz written by kpamctl synth)") from None
    for key in ("vertices", "triangles", "keypoint_names", "keypoints", "category", "T_world_object"):
        if key not in data:
            raise InputError(f"{path}: truth file lacks '{key}'")
    T = _rigid(data["T_world_object"], path)
    try:
        V = np.asarray(data["vertices"], float).reshape(-1, 3)
        F = np.asarray(data["triangles"], np.int64).reshape(-1, 3)
        names = [str(n) for n in np.asarray(data["keypoint_names"]).reshape(-1)]
        kp = np.asarray(data["keypoints"], float).reshape(len(names), 3)
        category = str(data["category"])
        support = float(data["support_z"]) if "support_z" in data else float(V[:, 2].min())
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: malformed truth arrays: {exc}") from None
    if len(V) == 0 or len(F) == 0 or not np.isfinite(V).all() or F.min() < 0 or F.max() >= len(V):
        raise InputError(f"{path}: truth mesh is empty, not finite or indexes missing vertices")
    if mass is None:
        mass = MASS_KG.get(category, DEFAULT_MASS_KG)
    if not (np.isfinite(mass) and mass > 0):
        raise InputError(f"object mass must be > 0 kg, got {mass}")
    pieces = exact_pieces(truth_grid(V, F, support, voxel))
    if not pieces:
        raise InputError(f"{path}: the true mesh encloses no volume at {voxel * 1000:g} mm")
    T_inv = np.linalg.inv(T)
    R_inv, t_inv = T_inv[:3, :3], T_inv[:3, 3]
    boxes = []
    for piece in pieces:  # the exact voxel cover is boxes only
        lo, hi = piece.box
        boxes.append((R_inv @ ((lo + hi) / 2) + t_inv, R_inv.copy(), (hi - lo) / 2))
    return TrueObject(
        category=category,
        T_world_object=T,
        boxes=tuple(boxes),
        vertices=V @ R_inv.T + t_inv,
        triangles=F,
        keypoints={n: R_inv @ kp[i] + t_inv for i, n in enumerate(names)},
        mass=float(mass),
        source=str(path),
    )
