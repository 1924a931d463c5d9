"""Object models for the planner from one perception, by *which geometry* it carries.

``kpamctl eval --geometry`` plans the same perceived frames three ways, so that the paper's claim —
shape completion is what makes category-level plans physically feasible — stands in numbers:

- ``completion`` (kPAM-SC): the learned keypoints and the completed geometry
  (:func:`kpamctl.object_model.from_perception`);
- ``none`` (kPAM): the learned keypoints only. The planner ignores the object's geometry: the
  object it plans with is a 1 mm cube at its lowest keypoint (the point it stands on), so
  clearance, containment and support see one point; the keypoints still state the target.
  (Cubes at every keypoint would make, e.g., a mug's ``top_center`` an obstacle for the fingers
  that straddle its rim — an artefact, not kPAM.) Grasps are still sampled on the *observed* voxels, as kPAM
  planned its grasps on the raw point cloud;
- ``template``: the learned keypoints and the geometry of the category's template instance posed by
  ICP on the observation (:mod:`kpamctl.eval.template`), the pose-based representation the
  paper argues against.

Everything here comes from the frame and the networks; nothing reads ground truth.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from kpamctl.errors import InputError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces
from kpamctl.object_model import ObjectModel, from_perception

GEOMETRIES = ("completion", "none", "template", "oracle")
"""The ``--geometry`` choices, kPAM-SC's own first. ``oracle`` plans with the true object (its
keypoints and mesh from the truth file): an upper bound that tells perception's failures from the
task's and the planner's; only evaluation builds it (:func:`kpamctl.eval.trials.run_seed`), after
the frame has been perceived, and nothing on the product's planning path reads a truth file."""
ORACLE = "oracle"
KEYPOINT_CUBE = 0.001
"""Edge (m) of the cube standing for each keypoint in the keypoints-only model: a point, for Coal."""


def _keypoints(p) -> dict[str, np.ndarray]:
    return {n: np.asarray(p.keypoints[i], dtype=float) for i, n in enumerate(p.keypoint_names)}


def _errors(p) -> dict[str, float]:
    return {n: float(p.expected_error[i]) for i, n in enumerate(p.keypoint_names)}


def _world_grid(p, occupied_obs: np.ndarray) -> OccupancyGrid:
    """A boolean N³ grid in the observation frame O → a world-axis occupancy grid (m)."""
    from kpamctl.perception.resample import world_grid

    obs = p.observation
    grid, _ = world_grid(occupied_obs.astype(np.float32), obs.origin, obs.voxel_size, obs.T_world_obs, 0.5)
    return grid


def _cube(centre: np.ndarray, half: float) -> ConvexPiece:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return ConvexPiece(centre + half * signs)


def keypoints_only_object(p) -> ObjectModel:
    """kPAM's representation: keypoints, no object geometry in planning (module docstring)."""
    observed = _world_grid(p, p.observation.grid[0].astype(bool))
    if not observed.occupancy.any():
        raise InputError(f"{p.frame_path}: no observed voxel of the object to grasp")
    keypoints = _keypoints(p)
    half = KEYPOINT_CUBE / 2
    lowest = min(keypoints.values(), key=lambda xyz: float(xyz[2]))
    pieces = [_cube(lowest, half)]
    # the envelope against the scene: the same point, one voxel of KEYPOINT_CUBE (the planner
    # inflates envelopes by a voxel and a half: 1.5 mm here)
    envelope = OccupancyGrid(np.ones((1, 1, 1), bool), lowest - half, KEYPOINT_CUBE)
    return ObjectModel(p.category, keypoints, pieces, {}, [], observed, None, str(p.frame_path),
                       expected_error=_errors(p), envelope=envelope, grasp_geometry=observed)


def template_object(p, seed: int = 0) -> ObjectModel:
    """The learned keypoints with the template instance's geometry, posed by ICP (module docstring)."""
    import open3d as o3d

    from kpamctl.eval.template import fit_template, template_instance
    from kpamctl.perception.observation import voxel_centres

    obs = p.observation
    fit = fit_template(p.category, obs.points_obs, seed)
    inst = template_instance(p.category)
    n = obs.grid.shape[-1]
    centres = voxel_centres(obs.origin, obs.voxel_size, n).astype(np.float32)  # frame O

    def inside(mesh) -> np.ndarray:
        T = fit.T_obs_template
        V = (np.asarray(mesh.vertices) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d_tensor(V), o3d_tensor(np.asarray(mesh.triangles, np.uint32)))
        return (scene.compute_occupancy(o3d_tensor(centres)).numpy() > 0.5).reshape((n,) * 3)

    walls, envelope = _world_grid(p, inside(inst.mesh)), _world_grid(p, inside(inst.envelope))
    if not envelope.occupancy.any():
        raise InputError(f"{p.frame_path}: the registered template covers no voxel")
    if not walls.occupancy.any():
        walls = envelope
    return ObjectModel(p.category, _keypoints(p), exact_pieces(walls), {}, [], walls, None, str(p.frame_path),
                       expected_error=_errors(p), envelope=envelope)


BUILDERS: dict[str, Callable[..., ObjectModel]] = {
    "completion": from_perception,
    "none": keypoints_only_object,
    "template": template_object,
}


def object_for(perception, geometry: str) -> ObjectModel:
    """The object model of ``perception`` carrying ``geometry`` (one of :data:`GEOMETRIES`)."""
    if geometry == ORACLE:
        raise InputError("the oracle geometry is the true object: it comes from the truth file, not from perception")
    if geometry not in BUILDERS:
        raise InputError(f"unknown geometry '{geometry}'; choose from {', '.join(GEOMETRIES)}")
    return BUILDERS[geometry](perception)
