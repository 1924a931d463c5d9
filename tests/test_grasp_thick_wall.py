"""Rim grasps on thick walls (issue #19 item 4): the wall the camera saw is measured from the depth
points, and the fingers open around the thicker of it and the completed wall."""

from __future__ import annotations

import json
import math

import numpy as np
import open3d as o3d
import pytest
import trimesh

from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.antipodal_frame import MIN_FINGER_CLEARANCE
from kpamctl.grasp.contact import FRICTION_CONE, closing_angle
from kpamctl.grasp.hand import Hand
from kpamctl.grasp.topdown import FINGER_CLEARANCE, rim_wall, topdown_grasps
from kpamctl.grasp.wall import MIN_POINTS, NOISE_MARGIN, WallSpan, measure_wall, ring_thickness, rim_points
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"
AXIS = np.array([0.6, 0.0])
OPEN_EXTRA = 0.01  # m: the approach opening rim grasps add to their fingers' opening (kpamctl.grasp.topdown)


def _ring_observation(inner: float, outer: float, top: float, n: int, seed: int, sigma: float = 0.0005) -> np.ndarray:
    """Points (n×3, m) as a camera sees a rim wall from ``inner`` to ``outer`` radius (m) about
    AXIS: a third on the top annulus, a third on each of the inner and outer surfaces within 10 mm
    under ``top`` (m), each moved by Gaussian noise of ``sigma`` (m) along a random direction."""
    rng = np.random.default_rng(seed)
    k = n // 3
    ang = rng.uniform(0.0, 2 * math.pi, 3 * k)
    r = np.concatenate([rng.uniform(inner, outer, k), np.full(k, inner), np.full(k, outer)])
    z = np.concatenate([np.full(k, top), rng.uniform(top - 0.01, top, 2 * k)])
    p = np.column_stack([AXIS[0] + r * np.cos(ang), AXIS[1] + r * np.sin(ang), z])
    return p + rng.normal(0.0, sigma, p.shape)


def test_the_observed_wall_thickness_is_recovered_within_noise():
    """A 12 mm wall seen with 0.5 mm noise (the depth noise's σ at the camera's 0.6 m): each
    sector's span within 1.5 mm of the truth (its ends trimmed), the rim-wide thickness likewise; a
    sparse sector is not measured."""
    pts = _ring_observation(0.030, 0.042, 0.10, 3000, seed=3)
    rim = rim_points(pts, 0.10)
    assert 0.95 * len(pts) < len(rim) < len(pts)  # those noise put more than 10 mm under the top left off
    for yaw in np.radians(np.arange(0.0, 360.0, 45.0)):
        span = measure_wall(rim, AXIS, float(yaw))
        assert span is not None and span.points >= MIN_POINTS
        assert span.thickness == pytest.approx(0.012, abs=0.0015)
        assert span.inner == pytest.approx(0.030, abs=0.0015) and span.outer == pytest.approx(0.042, abs=0.0015)
    assert ring_thickness(rim, AXIS) == pytest.approx(0.012, abs=0.0015)
    few = rim[: MIN_POINTS * 2]  # a handful of points scattered round the ring: no sector has enough
    assert measure_wall(few, AXIS, 0.0) is None
    assert rim_points(pts, 0.20).shape == (0, 3)  # nothing near a top 10 cm higher


def test_the_wall_opened_around_is_the_thicker_plausible_one():
    """The completed grid's thin wall is widened to the observed span (plus the noise margin) and
    to the rim-wide thickness; where the two agree the doubt is nil, where the camera saw nothing
    it is the rim's thickness."""
    seen = WallSpan(0.030, 0.042, 40)
    wall = rim_wall(0.036, 0.042, seen, 0.012)
    assert wall.outer == pytest.approx(0.042 + NOISE_MARGIN)
    assert wall.inner == pytest.approx(0.042 + NOISE_MARGIN - 0.012 - 2 * NOISE_MARGIN)
    assert wall.doubt == pytest.approx(0.006)
    agree = rim_wall(0.030, 0.042, seen, 0.012)
    assert agree.doubt == pytest.approx(0.0)
    unseen = rim_wall(0.036, 0.042, None, 0.012)
    assert unseen.inner == pytest.approx(0.042 - 0.012 - 2 * NOISE_MARGIN) and unseen.doubt == pytest.approx(0.012)
    assert rim_wall(0.036, 0.042, None, None) == type(wall)(0.036, 0.042, 0.0, 0.036, 0.042)  # nothing observed: the grid's
    # the pads close on the thinnest plausible wall: where the grid and the observation overlap
    assert (wall.grip_inner, wall.grip_outer) == pytest.approx((0.036, 0.042))
    assert (unseen.grip_inner, unseen.grip_outer) == pytest.approx((0.036, 0.042))


def test_rim_grasps_close_on_the_thinnest_plausible_wall_and_open_around_the_thickest():
    """A 12 mm observed rim over a 6 mm completed wall: the fingers open around the 12 mm (plus
    margins and clearance) but are commanded closed inside the 6 mm that surely is material, so
    they reach a true wall of either thickness."""
    cup = _thin_cup()
    plain = topdown_grasps(cup, max_opening=0.11)
    thick = topdown_grasps(cup, max_opening=0.11, observed=_ring_observation(0.030, 0.042, 0.09, 3000, seed=4))
    assert plain and thick
    vs = cup.voxel_size
    for g in thick:
        # the closed pads lie inside the completed wall, 36-42 mm from the axis (grid voxels)
        radial = float(np.hypot(g.T_world_ee[0, 3] - AXIS[0], g.T_world_ee[1, 3] - AXIS[1]))
        lo, hi = radial - g.width / 2, radial + g.width / 2
        assert 0.036 - vs / 2 - 1e-9 <= lo and hi <= 0.042 + vs / 2 + 1e-9, (lo, hi)
        # the open fingers clear the 12 mm wall and its margins
        assert radial - g.open_width / 2 <= 0.030 - 0.002 and radial + g.open_width / 2 >= 0.042 + 0.002


def _thin_cup(vs: float = 0.003, n: int = 40) -> OccupancyGrid:
    """A cup 9 cm tall, 4.2 cm in outer radius, its voxel wall 6 mm thick, with a floor."""
    origin = np.array([AXIS[0] - n * vs / 2, AXIS[1] - n * vs / 2, 0.0])
    c = origin + (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * vs
    r = np.hypot(c[:, 0] - AXIS[0], c[:, 1] - AXIS[1])
    occ = (c[:, 2] <= 0.09) & (r <= 0.042) & ((r >= 0.036) | (c[:, 2] <= 0.006))
    return OccupancyGrid(occ.reshape(n, n, n), origin, vs)


def test_an_observed_thick_wall_opens_the_fingers_or_leaves_no_rim_grasp():
    """With the camera showing a 12 mm wall where the grid has 6 mm, every rim grasp opens
    6 mm + the noise margins wider; in a stroke too short for that, there is no rim grasp, not a
    crash (the planner then tries antipodal grasps and, when none fits either, stops in
    pre-flight with the check 'grasp')."""
    cup = _thin_cup()
    seen = _ring_observation(0.030, 0.042, 0.09, 3000, seed=4)
    plain = topdown_grasps(cup, max_opening=0.11)
    thick = topdown_grasps(cup, max_opening=0.11, observed=seen)
    assert plain and thick
    assert min(g.open_width for g in thick) >= max(g.open_width for g in plain) + 0.006
    assert all(g.width > 0.0 for g in thick)  # closing inside the thicker wall, not to nothing
    stroke = max(g.open_width for g in plain) - 0.01 + 0.001  # the fingers' 10 mm of extra approach room off, 1 mm to spare
    assert topdown_grasps(cup, max_opening=stroke) and topdown_grasps(cup, max_opening=stroke, observed=seen) == []


def _mug_frame(tmp_path, wall: float, seed: int):
    """A template-proportioned mug with a ``wall`` (m) thick wall, rendered by the mug_in_box
    scene's camera for ``seed``: (perception, truth mesh)."""
    from kpamctl.perception.perceive import perceive
    from kpamctl.spec.validate import load_task
    from kpamctl.synth import synth_frame
    from kpamctl.synth.mug import MugParams, build_mug

    height, fillet, thickness, lip_height = 0.10, 0.005, 0.0075, 0.006
    lo = fillet + thickness / 2 + 0.004
    hi = height - 0.5 * wall - lip_height - thickness / 2 - 0.004
    mug = build_mug(MugParams(radius=0.0425, taper=0.06, height=height, wall=wall, bottom=0.007, fillet=fillet,
                              foot=False, foot_recess=0.0, foot_width=0.0075, lip=0.0, lip_height=lip_height,
                              handle_shape="C", handle_top=lo + 0.8 * (hi - lo), handle_bottom=lo + 0.2 * (hi - lo),
                              handle_reach=0.0265, handle_thickness=thickness, handle_width=0.012, handle_exponent=1.0,
                              handle_skew=0.0, handle_lift=0.0, color=(0.6, 0.6, 0.6)))
    trimesh.Trimesh(mug.mesh.vertices, mug.mesh.triangles).export(tmp_path / "mug.obj")
    (tmp_path / "mug.keypoints.json").write_text(json.dumps({k: v.tolist() for k, v in mug.keypoints.items()}))
    res = synth_frame(SPEC, seed, tmp_path / "f.npz", mesh=tmp_path / "mug.obj",
                      keypoints_json=tmp_path / "mug.keypoints.json")
    truth = np.load(res.truth_path)
    return perceive(res.frame_path, "mug", workspace=load_task(SPEC).workspace), (truth["vertices"], truth["triangles"])


def _true_surfaces_along_x(mesh, T: np.ndarray, heights: tuple[float, ...] = (0.0, 0.008, 0.015)) -> list[np.ndarray]:
    """Where the line along the tool's closing axis x crosses the true mesh (m from the tool
    origin, sorted), at each of ``heights`` (m) down the approach from the tool origin to the tips."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh[0].astype(np.float32)), o3d.core.Tensor(mesh[1].astype(np.uint32)))
    out = []
    for h in heights:
        o = T[:3, 3] + h * T[:3, 2] - 0.1 * T[:3, 0]
        ans = scene.list_intersections(o3d.core.Tensor(np.array([[*o, *T[:3, 0]]], dtype=np.float32)))
        out.append(np.sort(ans["t_hit"].numpy().astype(float)) - 0.1)
    return out


@pytest.mark.parametrize("wall", [0.012, 0.0045])
def test_the_chosen_rim_grasp_keeps_the_fingers_outside_the_true_wall(tmp_path, wall):
    """On a 12 mm-walled mug (the completion, trained on 3–6 mm walls, thins it) and on a
    template-thin one, the planner's first rim grasp opens with both fingers at least
    MIN_FINGER_CLEARANCE outside the true wall it closes on (inner and outer surface, at the pads'
    heights), places them around a wall at least as thick as the true one (without the observed
    points the 12 mm mug's is 10 mm: the completion's), and closes inside the friction cone on
    the true mesh."""
    from kpamctl.object_model import from_perception
    from kpamctl.plan.planner import grasp_candidates, world_for
    from kpamctl.spec.validate import load_task

    perception, mesh = _mug_frame(tmp_path, wall, seed=7)
    task = load_task(SPEC)
    robot, world = world_for(task)
    obj = from_perception(perception)
    assert obj.observed_points is not None and len(obj.observed_points) > 1000
    g = grasp_candidates(obj, robot, task, world)[0]
    assert g.open_width <= robot.max_opening
    for hits in _true_surfaces_along_x(mesh, g.T_world_ee):
        between = hits[np.abs(hits) < g.open_width / 2]  # the gripped wall: its two surfaces
        assert len(between) == 2
        assert between[0] >= -g.open_width / 2 + MIN_FINGER_CLEARANCE
        assert between[1] <= g.open_width / 2 - MIN_FINGER_CLEARANCE
    assert closing_angle(mesh, g.T_world_ee, Hand(robot), g.open_width) <= FRICTION_CONE
    opened_around = g.open_width - OPEN_EXTRA - 2 * FINGER_CLEARANCE  # the wall the fingers were placed around
    assert opened_around >= wall  # at least the true wall, though the completion's is thinner
    if wall < 0.006:  # a thin wall is opened around at most the noise margins and a voxel more than it is
        assert opened_around <= wall + 4 * NOISE_MARGIN + perception.observation.voxel_size
