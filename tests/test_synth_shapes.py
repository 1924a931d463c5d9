"""Procedural mugs and shoes: closed meshes, keypoints where their names say, envelopes, splits."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.synth import (
    SPLITS,
    build_mug,
    envelope_occupancy,
    make_instance,
    sample_mug_params,
    seed_range,
    solid_occupancy,
    split_of_seed,
    split_seeds,
)
from kpamctl.synth.instance import raycasting_scene_of
from kpamctl.synth.mesh_utils import closed_manifold_problems, signed_volume
from kpamctl.synth.mug_shapes import WallProfile

SEEDS = range(100, 150)  # 50 instances of each category


def cast(scene, origin, direction) -> float:
    """Distance (m) along a unit direction to the first hit, inf if none."""
    ray = np.concatenate([origin, direction]).astype(np.float32)[None]
    return float(scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0])


def o3d_mesh(mesh) -> o3d.geometry.TriangleMesh:
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.triangles))


@pytest.mark.parametrize("category", ["mug", "shoe"])
def test_meshes_are_closed_oriented_manifolds(category):
    for seed in SEEDS:
        inst = make_instance(category, seed)
        for mesh in (inst.mesh, inst.envelope):
            assert closed_manifold_problems(mesh.triangles) == 0, (category, seed)
            assert signed_volume(mesh) > 0, (category, seed)
        assert signed_volume(inst.envelope) > signed_volume(inst.mesh)
        assert set(inst.keypoints) == set(CATEGORIES[category].keypoints)
    m = o3d_mesh(make_instance(category, SEEDS[0]).mesh)
    assert m.is_edge_manifold(allow_boundary_edges=False) and m.is_vertex_manifold() and m.is_orientable()


@pytest.mark.slow
@pytest.mark.parametrize("category", ["mug", "shoe"])
def test_meshes_are_watertight_for_open3d(category):
    for seed in range(10):
        inst = make_instance(category, seed)
        for mesh in (inst.mesh, inst.envelope):
            assert o3d_mesh(mesh).is_watertight(), (category, seed)  # includes no self-intersection


def test_mug_keypoints_where_their_names_say():
    for seed in SEEDS:
        inst = make_instance("mug", seed)
        v, kp, p = inst.mesh.vertices, inst.keypoints, inst.params
        scene = raycasting_scene_of(inst.mesh)
        # bottom_center: on the axis, on the plane the mug stands on
        assert np.allclose(kp["bottom_center"], [0, 0, 0]) and v[:, 2].min() == pytest.approx(0.0, abs=1e-12)
        # top_center: on the axis at the rim's top; straight down from it is the cavity, then the floor
        top = kp["top_center"]
        assert top[:2] == pytest.approx([0, 0]) and top[2] == pytest.approx(v[:, 2].max(), abs=1e-9)
        drop = cast(scene, top + [0, 0, 0.01], np.array([0.0, 0.0, -1.0]))
        assert drop - 0.01 == pytest.approx(top[2] - p["bottom"], abs=1e-4)
        # handle_center: on the handle's mid-plane, inside its loop, outside the (local) wall
        wall = WallProfile(sample_mug_params(seed))
        h = kp["handle_center"]
        assert h[1] == 0.0 and h[0] > wall.r_out(h[2])
        assert np.isinf(cast(scene, h, np.array([0.0, 1.0, 0.0])))  # nothing across the hole
        assert np.isinf(cast(scene, h, np.array([0.0, -1.0, 0.0])))
        for d in ([1, 0, 0], [0, 0, 1], [0, 0, -1], [-1, 0, 0]):  # handle or body all around
            t = cast(scene, h, np.array(d, dtype=float))
            assert t < p["handle_reach"] + p["handle_thickness"] + 0.03, (seed, d)
        clear = 0.0025 if p.get("world") == "wide" else 0.003  # the wide world's handles may come closer
        for dz in (1.0, -1.0):  # above and below: the loop's arms, clear of the body wall
            hit = h + cast(scene, h, np.array([0.0, 0.0, dz])) * np.array([0, 0, dz])
            assert hit[0] > wall.r_out(hit[2]) + clear


def assert_shoe_keypoints_on_the_surface(inst, seed: int):
    """The toe, heel and heel-top keypoints lie on the shoe's surface (0.1 mm), the tongue within
    2 mm of it (the collar lip's rounding); returns the mesh's raycasting scene."""
    kp = inst.keypoints
    scene = raycasting_scene_of(inst.mesh)
    q = o3d.core.Tensor(np.stack(list(kp.values())).astype(np.float32))
    dist = dict(zip(kp, scene.compute_distance(q).numpy()))
    for name in ("toe", "heel_bottom", "heel_top"):
        assert dist[name] < 1e-4, (seed, name, dist[name])
    assert dist["tongue"] < 2e-3, (seed, dist["tongue"])
    return scene


def test_shoe_keypoints_where_their_names_say():
    for seed in SEEDS:
        inst = make_instance("shoe", seed)
        v, kp, p = inst.mesh.vertices, inst.keypoints, inst.params
        scene = assert_shoe_keypoints_on_the_surface(inst, seed)
        toe, heel, heel_top, tongue = kp["toe"], kp["heel_bottom"], kp["heel_top"], kp["tongue"]
        assert toe[0] == pytest.approx(v[:, 0].max(), abs=1e-6)  # front-most
        assert toe[2] <= p["toe_spring"] + 1e-9  # the sole's bottom edge
        assert heel[0] == pytest.approx(v[:, 0].min(), abs=1e-6)  # rear-most
        assert heel[2] == pytest.approx(p.get("heel_rise", 0.0), abs=1e-12)  # ground (a rocker: its heel rise)
        assert toe[0] - heel[0] == pytest.approx(p["length"], abs=1e-9)
        # heel_top: top of the counter at the back, nothing above it
        assert heel_top[0] < heel[0] + 0.03 and heel_top[2] == pytest.approx(p["heel_height"], abs=3e-3)
        assert np.isinf(cast(scene, heel_top + [0, 0, 1e-3], np.array([0.0, 0.0, 1.0])))
        # tongue: front of the collar, higher than the sole, ahead of the heel counter
        assert heel_top[0] + 0.08 < tongue[0] < toe[0] and tongue[2] > 0.05
        # the collar between them is open: from above its middle the first hit is the insole
        mid = 0.5 * (heel_top + tongue)
        t = cast(scene, np.array([mid[0], 0.0, 0.2]), np.array([0.0, 0.0, -1.0]))
        assert 0.2 - t < p["sole_thickness"] + p["heel_drop"] + 1e-3


def test_envelope_caps_openings_and_keeps_the_handle_loop_open():
    mug = make_instance("mug", 7)
    h, n = 0.004, 48
    origin = np.array([-0.096, -0.096, -0.004])
    env = envelope_occupancy(mug, origin, h, n)
    walls = solid_occupancy(mug, origin, h, n)
    assert not (walls & ~env).any()  # walls ⊆ envelope
    def voxel(p):
        return tuple(((np.asarray(p) - origin) // h).astype(int))
    inside_cup = voxel([0.0, 0.0, 0.5 * mug.params["height"]])
    assert env[inside_cup] and not walls[inside_cup]
    hole = voxel(mug.keypoints["handle_center"])
    assert not env[hole] and not walls[hole]
    shoe = make_instance("shoe", 7)
    centre = 0.5 * (shoe.keypoints["heel_top"] + shoe.keypoints["tongue"])
    pts = np.array([centre[0], 0.0, centre[2] - 0.02])[None]  # under the collar, in the foot cavity
    env_s = envelope_occupancy(shoe, pts[0] - 0.001, 0.002, 1)
    wall_s = solid_occupancy(shoe, pts[0] - 0.001, 0.002, 1)
    assert env_s.all() and not wall_s.any()


def test_instances_are_deterministic_and_distinct():
    a, b = build_mug(sample_mug_params(5), 5), build_mug(sample_mug_params(5), 5)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and a.params == b.params
    assert not np.array_equal(make_instance("mug", 6).params["radius"], a.params["radius"])
    shapes = {sample_mug_params(s, "classic").handle_shape for s in SEEDS}
    assert shapes == {"C", "D", "ear"}  # the classic world's handles


def test_splits_are_disjoint_and_guarded():
    ranges = sorted(SPLITS.values())
    assert all(r1.stop <= r2.start for r1, r2 in zip(ranges, ranges[1:]))
    assert split_of_seed(0) == "train" and split_of_seed(1_000_000) == "val"
    assert split_of_seed(seed_range("test").start) == "test" and split_of_seed(1_500_000) is None
    assert list(split_seeds("val", 3, 2)) == [1_000_002, 1_000_003, 1_000_004]
    with pytest.raises(InputError, match="past its end"):
        split_seeds("train", 10, len(seed_range("train")) - 5)
    with pytest.raises(InputError, match="unknown split"):
        seed_range("training")
    with pytest.raises(InputError, match="no procedural generator"):
        make_instance("teapot", 0)
