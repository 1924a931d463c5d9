"""One RGBD frame → the object the planner needs: keypoints (world) + completed geometry (world).

``perceive(frame.npz, category)``: load and validate the frame (never its ``*.truth.npz``),
segment the object (mask, or plane + clusters inside the workspace), build the observation grid in
frame O, run the keypoint detector and the completion network (mirror test-time augmentation) on
onnxruntime from their ONNX exports (:mod:`kpamctl.perception.runtime`), then hand everything over in world coordinates:

- keypoints: frame O → world by ``T_world_obs``; confidence = P(error < 10 mm) from the predicted
  expected error σ (:mod:`kpamctl.perception.keypoint_net`);
- occupancy: the collision envelope resampled onto a world-axis grid (:mod:`kpamctl.perception.resample`),
  an :class:`~kpamctl.geometry.voxels.OccupancyGrid` the geometry layer turns into convex pieces;
- mesh: marching tetrahedra on the envelope probabilities in frame O (:mod:`kpamctl.geometry.meshing`),
  moved to the world; point cloud: area-uniform samples of it with their normals.

``save_object_file`` writes the ``object.npz`` that :func:`kpamctl.object_model.load_object` reads.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import FrameError, InputError
from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.perception.frame import is_truth_path, load_frame
from kpamctl.geometry.meshing import marching_tetrahedra, sample_surface
from kpamctl.perception.observation import Observation, observe
from kpamctl.perception.resample import world_grid
from kpamctl.perception.segment import segment

#: Keypoint confidence is the probability that the error is below this (m).
CONFIDENCE_TOLERANCE = 0.010
POINT_CLOUD_SIZE = 2048


@dataclass(frozen=True, eq=False)
class Perception:
    """What :func:`perceive` found (world frame, metres).

    ``keypoints`` K×3 in the order of ``keypoint_names``; ``confidence`` (K,) in (0, 1);
    ``expected_error`` (K,) m; ``occupancy``: the collision envelope on a world-axis grid;
    ``mesh_vertices``/``mesh_triangles``: its surface; ``points``/``normals``: samples of it;
    ``observation``: the network input and frame O; ``prob_obs``: (2, N, N, N) float32 envelope and
    walls probabilities in frame O; ``thresholds``: the probability levels used; ``timings_ms``:
    stage → milliseconds (``total`` excludes loading the networks, cached per process).
    """

    category: str
    frame_path: Path
    keypoint_names: list[str]
    keypoints: np.ndarray
    confidence: np.ndarray
    expected_error: np.ndarray
    occupancy: OccupancyGrid
    mesh_vertices: np.ndarray
    mesh_triangles: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    observation: Observation
    prob_obs: np.ndarray
    thresholds: dict[str, float]
    segmentation: str
    support_z: float
    timings_ms: dict[str, float] = field(default_factory=dict)
    sole_top: float = float("nan")
    """m above the support: where the sole ends on the visible side, for categories with a
    ``sole_axis`` (:mod:`kpamctl.perception.sole_line`); NaN when not found or not a sole."""

    def keypoint_dict(self) -> dict[str, np.ndarray]:
        """name → (3,) world position, metres."""
        return {n: self.keypoints[i].copy() for i, n in enumerate(self.keypoint_names)}

    def occupancy_obs(self, which: str = "envelope") -> np.ndarray:
        """Boolean N³ grid in frame O of the ``envelope`` or the ``walls``, at its threshold."""
        c = {"envelope": 0, "walls": 1}[which]
        return self.prob_obs[c] > self.thresholds[which]

    def mesh_obs(self, which: str = "envelope") -> tuple[np.ndarray, np.ndarray]:
        """Marching-tetrahedra surface of ``envelope`` or ``walls`` in frame O (vertices m, triangles)."""
        c = {"envelope": 0, "walls": 1}[which]
        h = self.observation.voxel_size
        return marching_tetrahedra(self.prob_obs[c], self.thresholds[which], self.observation.origin + 0.5 * h, h)


def _check_category_size(path, category: str, points_world: np.ndarray) -> None:
    """FrameError when the segmented object's size rules out ``category`` (a wrong-category object
    would otherwise get confident-looking keypoints of the wrong kind)."""
    from kpamctl.category import horizontal_extent

    lo, hi = CATEGORIES[category].extent_m
    size = horizontal_extent(points_world)
    if not lo <= size <= hi:
        raise FrameError(f"{path}: the object found is {size * 100:.1f} cm across, but a {category} is "
                         f"{lo * 100:.0f}–{hi * 100:.0f} cm: is it the right category (the spec says '{category}')?")


def perceive(
    frame_path: str | os.PathLike[str],
    category: str,
    *,
    workspace: tuple[np.ndarray, np.ndarray] | None = None,
    weights_dir: str | os.PathLike[str] | None = None,
) -> Perception:
    """Keypoints and completed geometry of the ``category`` object in ``frame_path``.

    ``workspace``: (min, max) world corners (m) of the spec's workspace, needed only for frames
    without a mask. ``weights_dir``: trained weights (default: the shipped ones), run by
    onnxruntime from their ONNX exports (:mod:`kpamctl.perception.runtime`; torch is not imported).
    Raises FrameError for a bad frame or no object, InputError for missing weights or an unknown category.
    """
    from kpamctl.perception.runtime import load_session, predict_keypoints, predict_occupancy

    if category not in CATEGORIES:
        raise InputError(f"unknown category '{category}'; known: {', '.join(CATEGORIES)}")
    t_models = time.perf_counter()
    kp_model, kp_meta = load_session(weights_dir, category, "keypoints")
    occ_model, occ_meta = load_session(weights_dir, category, "completion")
    times: dict[str, float] = {"load_models": 1000 * (time.perf_counter() - t_models)}
    t0 = last = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal last
        now = time.perf_counter()
        times[name] = 1000 * (now - last)
        last = now

    frame = load_frame(frame_path)
    lap("load_frame")
    seg = segment(frame, workspace)
    _check_category_size(frame.path, category, seg.points_world)
    lap("segment")
    obs = observe(category, seg.points_world, seg.mask, frame.depth, frame.K, frame.T_world_camera, seg.support_z)
    lap("observation")
    pos_g, sigma_g = predict_keypoints(kp_model, obs.grid[None])
    lap("keypoints")
    prob = predict_occupancy(occ_model, obs.grid[None])[0]
    lap("completion")
    h = obs.voxel_size
    names = list(kp_meta["keypoint_names"])
    keypoints = obs.to_world(obs.origin + pos_g[0] * h)
    expected = sigma_g[0] * h
    confidence = 1.0 - np.exp(-CONFIDENCE_TOLERANCE / np.maximum(expected, 1e-9))
    th = {"envelope": float(occ_meta["thresholds"]["envelope"]), "walls": float(occ_meta["thresholds"]["walls"])}
    grid, _ = world_grid(prob[0], obs.origin, h, obs.T_world_obs, th["envelope"])
    lap("world_grid")
    verts_o, tris = marching_tetrahedra(prob[0], th["envelope"], obs.origin + 0.5 * h, h)
    verts = obs.to_world(verts_o)
    lap("mesh")
    pts, nrm = sample_surface(verts, tris, POINT_CLOUD_SIZE, seed=0)
    lap("point_cloud")
    sole = float("nan")
    axis = CATEGORIES[category].sole_axis
    if axis is not None:
        from kpamctl.perception.sole_line import sole_top

        above = seg.points_world[seg.points_world[:, 2] > seg.support_z + 0.002]
        sole = sole_top(above, seg.support_z, keypoints[names.index(axis[0])], keypoints[names.index(axis[1])],
                        frame.T_world_camera[:3, 3])
        lap("sole_line")
    times["total"] = 1000 * (time.perf_counter() - t0)
    return Perception(category, frame.path, names, keypoints, confidence, expected, grid,
                      verts, tris, pts, nrm, obs, prob, th, seg.method, seg.support_z, times, sole)


def save_object_file(perception: Perception, path: str | os.PathLike[str]) -> Path:
    """Write ``perception`` as an ``object.npz`` for :func:`kpamctl.object_model.load_object`.

    Keys: ``category``, ``keypoint_names``, ``keypoints`` (K×3 m, world), ``confidence`` (K),
    ``occupancy`` (bool grid) with ``origin`` (3, m) and ``voxel_size`` (m), ``mesh_vertices`` /
    ``mesh_triangles`` (the envelope's surface), and extras the loader ignores: ``expected_error``
    (K, m), ``points`` / ``normals`` (the point cloud), ``T_world_obs`` (frame O).
    """
    from kpamctl.npz_io import write_npz_atomic

    p = Path(path)
    if p.suffix != ".npz" or is_truth_path(p):
        raise InputError(f"{p}: an object file from perception ends in .npz (and is not a .truth.npz)")
    g = perception.occupancy
    arrays = {
        "category": np.array(perception.category),
        "keypoint_names": np.array(perception.keypoint_names, dtype=str),
        "keypoints": perception.keypoints.astype(np.float64),
        "confidence": perception.confidence.astype(np.float64),
        "occupancy": g.occupancy.astype(bool),
        "origin": g.origin.astype(np.float64),
        "voxel_size": np.array(g.voxel_size, dtype=np.float64),
        "mesh_vertices": perception.mesh_vertices.astype(np.float64),
        "mesh_triangles": perception.mesh_triangles.astype(np.int32),
        "expected_error": perception.expected_error.astype(np.float64),
        "points": perception.points.astype(np.float32),
        "normals": perception.normals.astype(np.float32),
        "T_world_obs": perception.observation.T_world_obs.astype(np.float64),
    }
    return write_npz_atomic(p, arrays)
