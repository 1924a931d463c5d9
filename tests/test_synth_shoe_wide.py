"""The shoe generator's two worlds: classic reproduces the shoes of before, wide adds boots,
high-tops, low shoes, stylised lasts and the sole/collar/tab modifiers, all valid closed solids
whose keypoints keep their meaning."""

from __future__ import annotations

import collections
import hashlib
from functools import lru_cache

import numpy as np
import open3d as o3d
import pytest

from kpamctl.synth.mesh_utils import closed_manifold_problems, signed_volume
from kpamctl.synth.shoe import make_shoe, sample_shoe_params
from kpamctl.synth.shoe_shapes import FAMILIES, MODIFIERS
from tests.test_synth_shapes import assert_shoe_keypoints_on_the_surface

#: sha256 (first 32 hex digits) of the mesh bytes, the envelope bytes and the params JSON of the
#: classic shoes, recorded before the wide world was added.
CLASSIC = {
    0: ("2d57e5254bdba1b0eecd5a91b50ec56b", "f0e2abd9e769a88dada2c6e819fb0e6d", "1ab9837f15d5e831ace17be6b30cf3ec"),
    7: ("87c496699a549be91813717391707587", "dc2409bf4675e5c7d7a6b31804d88925", "16b29aeb74093182047d03a32a7f3989"),
    2000017: ("9f1d4b45c56e951fa3ab6e37933ea404", "9aeee1b27e0f628c6fec22abde10173b",
              "44ad5a8d0526ed3a677729ce4aa39285"),
    2000053: ("98da8b4e7858e9b6cc4f9f19dd1dddf0", "70c0bd935f4b0f5b1b415d6f75e4fbeb",
              "ef135b385b796b99164b2b2ae62c21f6"),
    1000003: ("1bddc6e3ecb034cf11d833bc5cab3873", "cf8667fe866c0f0f37295d9397c9aab2",
              "0b2224c35b298fd3e10e465bf27186fd"),
}
WIDE_SEEDS = range(40)
GRID_HALF_XY, GRID_TOP = 0.19, 0.30  # the perception grid about the sole's box centre, metres


def digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:32]


@lru_cache(maxsize=None)
def wide(seed: int):
    return make_shoe(seed, "wide")


def cast(scene, origin, direction) -> float:
    """Distance (m) along a unit direction to the first hit, inf if none."""
    ray = np.concatenate([origin, direction]).astype(np.float32)[None]
    return float(scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0])


def back_top(inst, depth: float = 0.03) -> float:
    """Highest z (m) of the mesh within ``depth`` metres of its rear-most point."""
    v = inst.mesh.vertices
    return float(v[v[:, 0] < v[:, 0].min() + depth, 2].max())


@pytest.mark.parametrize("seed", sorted(CLASSIC))
def test_classic_world_reproduces_the_shoes_of_before(seed):
    inst = make_shoe(seed, "classic")
    mesh, env, params = CLASSIC[seed]
    assert digest(inst.mesh.vertices.tobytes() + inst.mesh.triangles.tobytes()) == mesh
    assert digest(inst.envelope.vertices.tobytes() + inst.envelope.triangles.tobytes()) == env
    assert digest(inst.params_json().encode()) == params


def test_worlds_are_checked():
    with pytest.raises(ValueError, match="unknown shoe world"):
        sample_shoe_params(3, "wild")
    with pytest.raises(ValueError, match="unknown shoe world"):
        make_shoe(3, "")


def test_wide_draws_leave_the_classic_stream_alone():
    for seed in WIDE_SEEDS:
        classic, p = sample_shoe_params(seed, "classic"), wide(seed).params
        assert p["length"] == classic.length and p["collar_x"] == classic.collar_x and p["world"] == "wide"
        if p["family"] == "classic":  # the classic design in the wide world is the classic shoe
            assert np.array_equal(wide(seed).mesh.vertices, make_shoe(seed, "classic").mesh.vertices)


def test_wide_meshes_are_closed_oriented_solids_inside_the_grid():
    for seed in WIDE_SEEDS:
        inst = wide(seed)
        for mesh in (inst.mesh, inst.envelope):
            assert closed_manifold_problems(mesh.triangles) == 0, seed
            assert signed_volume(mesh) > 0, seed
        assert signed_volume(inst.envelope) > signed_volume(inst.mesh), seed
        v = inst.mesh.vertices
        centre = 0.5 * (v[:, :2].min(axis=0) + v[:, :2].max(axis=0))
        assert np.abs(v[:, :2] - centre).max() <= GRID_HALF_XY, seed
        assert v[:, 2].min() == pytest.approx(0.0, abs=1e-12) and v[:, 2].max() <= GRID_TOP, seed
        assert 0.22 <= np.ptp(v[:, 0]) <= 0.32, seed


def test_one_wide_shoe_of_each_family_and_modifier_is_watertight_for_open3d():
    first: dict[str, int] = {}
    for seed in WIDE_SEEDS:
        for name in (wide(seed).params["family"], *wide(seed).params["modifiers"]):
            first.setdefault(name, seed)
    for seed in sorted(set(first.values())):
        for mesh in (wide(seed).mesh, wide(seed).envelope):
            m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                          o3d.utility.Vector3iVector(mesh.triangles))
            assert m.is_watertight(), seed  # includes no self-intersection


@pytest.mark.slow
def test_every_wide_shoe_is_watertight_for_open3d():
    for seed in WIDE_SEEDS:
        for mesh in (wide(seed).mesh, wide(seed).envelope):
            m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                          o3d.utility.Vector3iVector(mesh.triangles))
            assert m.is_watertight(), seed


def test_wide_keypoints_where_their_names_say():
    for seed in WIDE_SEEDS:
        inst = wide(seed)
        v, kp, p = inst.mesh.vertices, inst.keypoints, inst.params
        scene = assert_shoe_keypoints_on_the_surface(inst, seed)
        toe, heel, heel_top, tongue = kp["toe"], kp["heel_bottom"], kp["heel_top"], kp["tongue"]
        assert toe[0] == pytest.approx(v[:, 0].max(), abs=1e-6) and toe[2] <= p["toe_spring"] + 1e-9, seed
        assert heel[0] == pytest.approx(v[:, 0].min(), abs=1e-6) and heel[1] == 0.0, seed
        assert heel[2] == pytest.approx(p["heel_rise"], abs=1e-12), seed  # ground, or a rocker's heel rise
        assert heel_top[0] < heel[0] + 0.03 and heel_top[2] == pytest.approx(p["heel_height"], abs=3e-3), seed
        if p["tab_height"] == 0:  # the counter's top is the highest point at the back
            assert np.isinf(cast(scene, heel_top + [0, 0, 1e-3], np.array([0.0, 0.0, 1.0]))), seed
            assert back_top(inst, heel_top[0] - heel[0] + 3e-3) == pytest.approx(heel_top[2], abs=2e-3), seed
        else:  # the tab rises behind the counter's top edge
            assert back_top(inst, heel_top[0] - heel[0]) > heel_top[2] + 0.8 * p["tab_height"], seed
        assert tongue[2] == pytest.approx(p["heel_height"] + p["tongue_rise"], abs=1e-9), seed
        assert heel_top[0] + 0.06 < tongue[0] < toe[0], seed
        mid = 0.5 * (heel_top + tongue)  # the collar between them is open down to the insole
        t = cast(scene, np.array([mid[0], 0.0, 0.29]), np.array([0.0, 0.0, -1.0]))
        assert 0.29 - t < p["sole_thickness"] + p["heel_drop"] + p["heel_rise"] + 1e-3, seed


def test_families_and_modifiers_shape_the_shoe():
    seen: collections.Counter[str] = collections.Counter()
    for seed in WIDE_SEEDS:
        inst = wide(seed)
        p, v = inst.params, inst.mesh.vertices
        seen.update([p["family"], *p["modifiers"]])
        if p["family"] == "boot":
            shaft = back_top(inst)
            assert 0.12 <= shaft <= 0.22, (seed, shaft)
            band = v[(v[:, 2] > 0.4 * shaft) & (v[:, 2] < 0.9 * shaft)]  # the shaft stands near-vertical
            assert band[:, 0].min() < v[:, 0].min() + 0.02, seed
        counter = inst.keypoints["heel_top"][2]  # the collar's height at the back (a platform raises it)
        if p["family"] == "high_top" and "platform" not in p["modifiers"]:
            assert 0.11 - 3e-3 <= counter <= 0.14 + 3e-3, seed
        if p["family"] == "low" and "platform" not in p["modifiers"]:
            assert 0.05 - 3e-3 <= counter <= 0.065 + 3e-3, seed
        if "rocker" in p["modifiers"]:  # the outsole curves up at both ends, flat on the ground between
            assert p["heel_rise"] >= 0.004 and inst.keypoints["toe"][2] >= 0.02, seed
        if "platform" in p["modifiers"]:
            assert 0.030 <= p["sole_thickness"] <= 0.045, seed
        if "narrow_collar" in p["modifiers"]:
            assert p["collar_front"] <= 0.26 and p["collar_side"] <= 0.68, seed
    assert set(FAMILIES) | set(MODIFIERS) <= set(seen), seen


def test_family_mix_follows_its_probabilities():
    counts = collections.Counter(sample_shoe_params(s).family for s in range(3000, 3400))
    for family, prob in FAMILIES.items():
        assert abs(counts[family] / 400 - prob) < 0.07, (family, counts)


def test_wide_shoes_are_deterministic():
    a, b = make_shoe(11, "wide"), make_shoe(11)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and np.array_equal(a.mesh.triangles, b.mesh.triangles)
    assert a.params == b.params and a.params_json() == b.params_json()
    assert not np.array_equal(make_shoe(12).mesh.vertices, a.mesh.vertices)
