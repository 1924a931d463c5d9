"""Segmentation (mask and fallback) and the free-space observation grid, on toy and synthetic frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kpamctl.errors import FrameError
from kpamctl.perception.frame import load_frame
from kpamctl.perception.observation import observation_from_sample, observe, voxel_centres
from kpamctl.perception.segment import segment
from kpamctl.synth import VOXEL_SIZE, synth_dataset, synth_frame
from kpamctl.synth.dataset import sample_path

W, H, F = 320, 240, 262.5
TABLE = (np.array([0.0, -0.6, -0.04]), np.array([1.2, 0.6, 0.0]))
WORKSPACE = (np.array([0.4, -0.15, 0.0]), np.array([0.6, 0.15, 0.2]))


def look_at(eye, target) -> np.ndarray:
    """Camera pose (OpenCV axes) at ``eye`` looking at ``target``, image up ≈ world +z."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = eye
    return T


def toy_frame(path, boxes, *, mask_boxes=None):
    """Render axis-aligned world boxes (lo, hi) + the table to ``path``; the camera looks at the
    workspace centre from 0.8 m at ≈ 50° elevation. Depth is the exact camera z."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for lo, hi in [TABLE, *boxes]:
        m = o3d.geometry.TriangleMesh.create_box(*(np.asarray(hi) - lo))
        m.translate(lo)
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]])
    T = look_at(np.array([0.5, -0.5, 0.6]), [0.5, 0.0, 0.0])
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d_cam = np.stack([(u - K[0, 2]) / F, (v - K[1, 2]) / F, np.ones_like(u, float)], axis=-1).reshape(-1, 3)
    rays = np.concatenate([np.broadcast_to(T[:3, 3], d_cam.shape), d_cam @ T[:3, :3].T], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().reshape(H, W)
    depth = np.where(np.isfinite(t), t, 0.0).astype(np.float32)  # direction has camera z = 1: t is the depth
    ids = hit["geometry_ids"].numpy().reshape(H, W).astype(np.int64)
    data = {"rgb": np.zeros((H, W, 3), np.uint8), "depth": depth, "K": K, "T_world_camera": T}
    if mask_boxes is not None:
        data["mask"] = np.where(np.isfinite(t), ids, -1).astype(np.int32) + 1  # table 1, boxes 2, 3, …
        data["instance"] = np.array(2, np.int32)
    np.savez(path, **data)
    return path, ids


BOX = (np.array([0.47, -0.03, 0.0]), np.array([0.53, 0.03, 0.06]))


def test_fallback_segmentation_finds_the_box_on_the_table(tmp_path):
    path, ids = toy_frame(tmp_path / "one.npz", [BOX])
    seg = segment(load_frame(path), WORKSPACE)
    assert seg.method == "plane+clusters" and seg.support_z == pytest.approx(0.0, abs=1e-3)
    truth = ids == 1
    assert (seg.mask & truth).sum() / truth.sum() > 0.9 and not (seg.mask & ~truth).any()
    assert np.allclose(seg.points_world.mean(axis=0)[:2], [0.5, 0.0], atol=0.02)


def test_fallback_segmentation_errors(tmp_path):
    far = (np.array([0.47, 0.06, 0.0]), np.array([0.53, 0.12, 0.06]))
    path, _ = toy_frame(tmp_path / "two.npz", [BOX, far])
    with pytest.raises(FrameError, match="ambiguous: 2 objects"):
        segment(load_frame(path), WORKSPACE)
    path, _ = toy_frame(tmp_path / "none.npz", [])
    with pytest.raises(FrameError, match="no object found"):
        segment(load_frame(path), WORKSPACE)
    with pytest.raises(FrameError, match="workspace"):
        segment(load_frame(path))  # no mask and no workspace


def test_free_space_grid_on_a_toy_scene(tmp_path):
    path, _ = toy_frame(tmp_path / "m.npz", [BOX], mask_boxes=True)
    frame = load_frame(path)
    seg = segment(frame)
    assert seg.method == "mask" and seg.support_z == pytest.approx(0.0, abs=1e-3)
    obs = observe("mug", seg.points_world, seg.mask, frame.depth, frame.K, frame.T_world_camera, seg.support_z)
    h = VOXEL_SIZE["mug"]
    centres = obs.to_world(voxel_centres(obs.origin, h)).reshape(32, 32, 32, 3)
    observed, free = obs.grid[0].astype(bool), obs.grid[1].astype(bool)
    lo, hi = BOX

    def inside_box(p, pad=0.0):
        return ((p >= lo - pad) & (p <= hi + pad)).all(axis=-1)

    # observed voxels hold the box's visible faces; none of them is free
    assert observed.sum() > 20 and inside_box(centres[observed], pad=h).all() and not (observed & free).any()
    # nothing inside the box or under the table is free
    assert not free[inside_box(centres)].any()
    assert not free[centres[..., 2] < 0].any()
    # the air just above the box, seen by the camera, is free; the air behind it (hidden) is not
    eye = frame.T_world_camera[:3, 3]
    top = np.array([0.5, 0.0, 0.06])
    toward_camera = top + 0.03 * (eye - top) / np.linalg.norm(eye - top)
    behind = np.array([0.5, 0.045, 0.015])  # behind the box as seen from the camera at y = −0.5
    idx = lambda p: tuple(np.floor((np.linalg.inv(obs.T_world_obs)[:3] @ [*p, 1] - obs.origin) / h).astype(int))  # noqa: E731
    assert free[idx(toward_camera)] and not free[idx(behind)]
    # and so is the air just in front of its front face
    assert free[idx([0.5, -0.05, 0.03])]


def test_synthetic_frame_segmentation_with_and_without_mask(tmp_path):
    res = synth_frame("specs/mug_in_box.yaml", 1_500_001, tmp_path / "frame.npz")
    frame = load_frame(res.frame_path)
    by_mask = segment(frame)
    assert len(by_mask.pixels) == int(((frame.mask == frame.instance) & (frame.depth > 0)).sum())
    assert by_mask.support_z == pytest.approx(0.0, abs=2e-3)  # the table top is z = 0
    from kpamctl.spec.validate import load_task

    blind = dataclasses.replace(frame, mask=None, instance=None)
    by_depth = segment(blind, load_task("specs/mug_in_box.yaml").workspace)
    truth = by_mask.mask & (frame.depth > 0)
    assert (by_depth.mask & truth).sum() > 0.9 * truth.sum() and (by_depth.mask & ~truth).sum() < 0.02 * truth.sum()
    assert by_depth.support_z == pytest.approx(by_mask.support_z, abs=2e-3)


def test_inference_builds_the_training_input(tmp_path):
    """A dataset sample and a frame of the same seed give the same crop, frame O and (up to the
    sensor noise's realisation) the same grid: training and inference see the same input."""
    seed = 1_000_000  # the classic world's mug: the tolerance below was set on it
    synth_dataset("mug", "val", 1, tmp_path / "ds", workers=1, progress=False, world="classic")
    train_obs = observation_from_sample(dict(np.load(sample_path(tmp_path / "ds", "val", seed))))
    res = synth_frame("specs/mug_in_box.yaml", seed, tmp_path / "frame.npz", world="classic")
    frame = load_frame(res.frame_path)
    seg = segment(frame)
    obs = observe("mug", seg.points_world, seg.mask, frame.depth, frame.K, frame.T_world_camera, seg.support_z)
    assert obs.crop_box == train_obs.crop_box
    assert np.allclose(obs.T_world_obs, train_obs.T_world_obs, atol=2e-3)
    for c in (0, 1):
        a, b = obs.grid[c].astype(bool), train_obs.grid[c].astype(bool)
        assert (a ^ b).sum() < 0.25 * max(a.sum(), b.sum())
