"""The wide mug world: classic instances unchanged, every wide mug a valid closed genus-1 surface
inside the perception grid, every family and modifier drawn, walls as thick as drawn."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import open3d as o3d
import pytest

from kpamctl.synth.instance import raycasting_scene_of
from kpamctl.synth.mesh_utils import closed_manifold_problems, signed_volume
from kpamctl.synth.mug import build_mug, make_mug, sample_mug_params
from kpamctl.synth.mug_families import FAMILIES, WIDE_HANDLES
from kpamctl.synth.mug_shapes import WallProfile, facet_scale

WIDE_SEEDS = range(0, 60)
GRID_RADIUS_M = 0.085
MAX_HEIGHT_M = 0.15
#: seed → (sha256 of mesh and envelope vertices and triangles, params as JSON), recorded with the
#: generator before the wide world existed (on this machine's numpy).
CLASSIC_REFERENCE = {
    0: (
        "e945b63e7a6d84e6a45125a7dcd64fa9bdb96d68c96e321a734954895a17751c",
        '{"bottom": 0.008746914859950439, "color": [0.5275637037186567, 0.3959156489460089, 0.708768488886713], "fillet": 0.0067476376949660265, "foot": false, "foot_recess": 0.0, "foot_width": 0.008552316057450013, "handle_bottom": 0.032056240321801835, "handle_exponent": 1.0, "handle_lift": 0.26209779683306256, "handle_reach": 0.029478154478928546, "handle_shape": "ear", "handle_skew": 0.38361988153372384, "handle_thickness": 0.005104874207974258, "handle_top": 0.05906628432491249, "handle_width": 0.011028997459358114, "height": 0.08437897409864607, "lip": 0.0015505068949832818, "lip_height": 0.007710108817339165, "radius": 0.04194855550587056, "taper": -0.06830626245308057, "wall": 0.004355779703375733}',
    ),
    7: (
        "e0b34fef58d42c584b93a4689b8f826c72bbcd1878214dde706eb31ebb4b0d8c",
        '{"bottom": 0.005292016371583141, "color": [0.3621176094830234, 0.48516380941680753, 0.327519171439045], "fillet": 0.005332333209162381, "foot": false, "foot_recess": 0.0, "foot_width": 0.008684804231324887, "handle_bottom": 0.016743584345630162, "handle_exponent": 1.0, "handle_lift": 0.0, "handle_reach": 0.026401033103250576, "handle_shape": "C", "handle_skew": 0.0, "handle_thickness": 0.005601583397099748, "handle_top": 0.10175516714840205, "handle_width": 0.01504681190720265, "height": 0.12822638611522044, "lip": 0.0, "lip_height": 0.005811885531754147, "radius": 0.050261210171494625, "taper": -0.04018087617576566, "wall": 0.0047661319711773875}',
    ),
    2000017: (
        "4b79e93440f1f56fc5087617176081da492caf671ba7b2dff0f92637e954e4c5",
        '{"bottom": 0.006904521524603482, "color": [0.30649315142611383, 0.3725579395065257, 0.2965994238211916], "fillet": 0.007390827290922587, "foot": false, "foot_recess": 0.0, "foot_width": 0.008186521743258823, "handle_bottom": 0.02463699498479495, "handle_exponent": 1.0, "handle_lift": 0.1545558651642888, "handle_reach": 0.02026861154227916, "handle_shape": "ear", "handle_skew": 0.4641707682247044, "handle_thickness": 0.009198145752709249, "handle_top": 0.0742407714933438, "handle_width": 0.011939551883241351, "height": 0.12232972472421304, "lip": 0.0, "lip_height": 0.005549125371275412, "radius": 0.04880617810173789, "taper": -0.006095558542530258, "wall": 0.004082219082269321}',
    ),
    2000253: (
        "1209c14aae913ef17b9cd9eb14d499330f36fcb29f31f3d7a588aae652ee26f4",
        '{"bottom": 0.005390791206663487, "color": [0.37779301876928306, 0.24714180262708063, 0.29108138095836783], "fillet": 0.005800420064254862, "foot": false, "foot_recess": 0.0, "foot_width": 0.007780140558219503, "handle_bottom": 0.03119178068802861, "handle_exponent": 1.0, "handle_lift": 0.0, "handle_reach": 0.020604212259080653, "handle_shape": "C", "handle_skew": 0.0, "handle_thickness": 0.006974853404496164, "handle_top": 0.0692383994139891, "handle_width": 0.014892674256379542, "height": 0.10550309099751845, "lip": 0.001394044452098184, "lip_height": 0.0062884690186346594, "radius": 0.05190224698581038, "taper": -0.033535063351812146, "wall": 0.0045440984449653925}',
    ),
    1000003: (
        "c4e55f5f03b80d51f2046ff7549d1e4b30c82494d97ee3461a3bdb784200af2b",
        '{"bottom": 0.007542332517985065, "color": [0.3816718350213711, 0.5755925381337516, 0.5723678034592764], "fillet": 0.004210983446976974, "foot": false, "foot_recess": 0.0, "foot_width": 0.005765671344603747, "handle_bottom": 0.02889978923624895, "handle_exponent": 1.0, "handle_lift": 0.0, "handle_reach": 0.025630360756524473, "handle_shape": "C", "handle_skew": 0.0, "handle_thickness": 0.006996188904005584, "handle_top": 0.0659122954787161, "handle_width": 0.010419962658444939, "height": 0.1142840423557483, "lip": 0.0, "lip_height": 0.0048037554324056354, "radius": 0.03860260294374786, "taper": -0.04692053347455044, "wall": 0.003274462683219927}',
    ),
}


def mesh_hash(inst) -> str:
    h = hashlib.sha256()
    for m in (inst.mesh, inst.envelope):
        h.update(m.vertices.tobytes())
        h.update(m.triangles.tobytes())
    return h.hexdigest()


def cast(scene, origin, direction) -> float:
    """Distance (m) along a unit direction to the first hit, inf if none."""
    ray = np.concatenate([origin, direction]).astype(np.float32)[None]
    return float(scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0])


@pytest.fixture(scope="module")
def wide():
    return {seed: make_mug(seed) for seed in WIDE_SEEDS}


@pytest.mark.parametrize("seed", list(CLASSIC_REFERENCE))
def test_classic_world_reproduces_the_original_instances(seed):
    digest, params = CLASSIC_REFERENCE[seed]
    inst = make_mug(seed, "classic")
    assert inst.params == json.loads(params)
    assert mesh_hash(inst) == digest


def test_unknown_world_is_refused():
    with pytest.raises(ValueError, match="unknown mug world"):
        sample_mug_params(3, "real")
    with pytest.raises(ValueError, match="unknown mug world"):
        make_mug(3, "Wide")


def test_wide_meshes_are_closed_oriented_and_inside_the_grid(wide):
    for seed, inst in wide.items():
        for mesh in (inst.mesh, inst.envelope):
            assert closed_manifold_problems(mesh.triangles) == 0, seed
            assert signed_volume(mesh) > 0, seed
            v = mesh.vertices
            assert np.hypot(v[:, 0], v[:, 1]).max() <= GRID_RADIUS_M, seed
            assert v[:, 2].min() == 0.0 and v[:, 2].max() <= MAX_HEIGHT_M + 1e-9, seed
        assert signed_volume(inst.envelope) > signed_volume(inst.mesh), seed
        json.dumps(inst.params)  # serialisable


def test_wide_keypoints_where_their_names_say(wide):
    for seed, inst in wide.items():
        kp, v, p = inst.keypoints, inst.mesh.vertices, inst.params
        assert np.array_equal(kp["bottom_center"], [0.0, 0.0, 0.0])
        assert np.array_equal(kp["top_center"], [0.0, 0.0, p["height"]]) and v[:, 2].max() == p["height"]
        h = kp["handle_center"]
        assert h[1] == 0.0 and h[0] > WallProfile(sample_mug_params(seed)).r_out(h[2]), seed
        scene = raycasting_scene_of(inst.mesh)
        for d in ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]):  # across the hole: nothing
            assert np.isinf(cast(scene, h, np.array(d))), (seed, d)
        for d in ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]):  # the loop all around
            assert np.isfinite(cast(scene, h, np.array(d))), (seed, d)


def test_every_family_handle_and_modifier_appears(wide):
    params = [inst.params for inst in wide.values()]
    assert {p["family"] for p in params} == set(FAMILIES)
    assert {p["handle_shape"] for p in params} == set(WIDE_HANDLES)
    for flag in ("thick_wall", "small_body", "small_handle", "handle_near_rim"):
        assert any(p[flag] for p in params), flag
    assert any(p["facets"] >= 6 for p in params) and all(p["facets"] <= 14 for p in params)
    assert any(p["noise_amplitude"] > 0 for p in params) and any(p["patches"] for p in params)
    assert all(0.002 <= p["wall"] <= 0.015 for p in params)
    assert {p["world"] for p in params} == {"wide"}
    for p in params:
        if p["family"] == "classic":  # the classic design keeps the classic parameters
            classic = make_mug(next(s for s in wide if wide[s].params is p), "classic").params
            assert {k: p[k] for k in classic} == classic


def test_thick_wall_measured_on_the_mesh_matches_the_parameter(wide):
    seed = next(s for s, i in wide.items() if i.params["thick_wall"] and not i.params["facets"] and not i.params["patches"])
    inst, p = wide[seed], wide[seed].params
    assert p["wall"] >= 0.006
    scene = raycasting_scene_of(inst.mesh)
    lo, hi = WallProfile(sample_mug_params(seed)).skin_range()
    for z in np.linspace(lo, hi, 5):
        start = np.array([0.0, 0.0, z])
        inner = cast(scene, start, np.array([-1.0, 0.0, 0.0]))  # away from the handle
        through = cast(scene, start - [inner + 1e-5, 0.0, 0.0], np.array([-1.0, 0.0, 0.0]))
        assert through + 1e-5 == pytest.approx(p["wall"], abs=2e-4), (seed, z)


def test_scan_skin_is_bounded_and_the_same_on_mesh_and_envelope(wide):
    seed = next(s for s, i in wide.items() if i.params["noise_amplitude"] > 0 and not i.params["patches"])
    p = sample_mug_params(seed)
    smooth = build_mug(replace(p, shape=replace(p.shape, noise_amplitude=0.0)), seed)
    rough = wide[seed]
    moved = np.linalg.norm(rough.mesh.vertices - smooth.mesh.vertices, axis=1)
    assert 0 < moved.max() <= min(0.0008, p.wall / 4) + 1e-12
    for name in rough.keypoints:  # keypoints stay exactly as defined
        assert np.array_equal(rough.keypoints[name], smooth.keypoints[name])
    mesh_points = {tuple(x) for x in rough.mesh.vertices}
    env = rough.envelope.vertices
    outside = env[env[:, 2] < p.height - 0.5 * (p.wall + p.lip)]  # the envelope below its rim: the outer wall
    assert all(tuple(x) in mesh_points for x in outside)


def test_flattened_patch_is_flat(wide):
    seed = next(s for s, i in wide.items() if i.params["patches"])
    p = sample_mug_params(seed)
    theta, zc, rho = p.shape.patches[0]
    v = wide[seed].mesh.vertices
    r, phi = np.hypot(v[:, 0], v[:, 1]), np.arctan2(v[:, 1], v[:, 0])
    outer = r > facet_scale(phi, p.shape.facets) * (WallProfile(p).r_out(v[:, 2]) - 0.5 * p.wall)
    disc = outer & (np.hypot(r * np.angle(np.exp(1j * (phi - theta))), v[:, 2] - zc) < 0.9 * rho)
    assert disc.sum() >= 4
    unpatched = build_mug(replace(p, shape=replace(p.shape, patches=())), seed).mesh.vertices  # same vertex order

    def off_plane(pts):  # rms distance (m) from the best-fitting plane
        return np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)[-1] / np.sqrt(len(pts))

    assert off_plane(v[disc]) < 0.5 * off_plane(unpatched[disc])  # FLATTEN (75 %) of curvature and noise removed


def test_wide_instances_are_deterministic():
    for seed in (5, 41):
        a, b = make_mug(seed), make_mug(seed)
        assert a.params == b.params
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and np.array_equal(a.mesh.triangles, b.mesh.triangles)
        assert np.array_equal(a.envelope.vertices, b.envelope.vertices)
