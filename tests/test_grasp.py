"""Antipodal grasp planning: surface normals, pad contacts, the hand's geometry, sampling, rejection
and ranking, on simple grids whose answers are known."""

from __future__ import annotations

import math

import coal
import numpy as np
import pytest

from kpamctl.geometry.bodies import make_body
from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.antipodal import APPROACH_CONES_DEG, JITTER_DEG, SQUEEZE_VOXELS, antipodal_grasps, sample_antipodal
from kpamctl.grasp.contact import FRICTION_CONE, closing_angle, pad_contacts
from kpamctl.grasp.hand import Hand
from kpamctl.grasp.surface import grid_surface
from kpamctl.robot.model import RobotModel

VS = 0.005  # m: test voxels
START_Q = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0])


@pytest.fixture(scope="module")
def hand() -> Hand:
    return Hand(RobotModel.builtin("iiwa14_wsg50"))


def block_grid(size_xyz, centre_xy=(0.6, 0.0), vs=VS, n=48) -> OccupancyGrid:
    """A solid axis-aligned block standing on z = 0 (world, m), in an n³ grid whose bottom layer starts at 0."""
    sx, sy, sz = (int(round(s / vs)) for s in size_xyz)
    occ = np.zeros((n, n, n), bool)
    i0, j0 = (n - sx) // 2, (n - sy) // 2
    occ[i0:i0 + sx, j0:j0 + sy, 0:sz] = True
    origin = np.array([centre_xy[0] - (i0 + sx / 2) * vs, centre_xy[1] - (j0 + sy / 2) * vs, 0.0])
    return OccupancyGrid(occ, origin, vs)


def cylinder_grid(radius, height, centre_xy=(0.6, 0.0), vs=VS, n=48) -> OccupancyGrid:
    """A solid vertical cylinder standing on z = 0, axis through ``centre_xy``."""
    origin = np.array([centre_xy[0] - n * vs / 2, centre_xy[1] - n * vs / 2, 0.0])
    idx = np.stack(np.meshgrid(*(np.arange(n),) * 3, indexing="ij"), axis=-1)
    c = origin + (idx + 0.5) * vs
    occ = (np.hypot(c[..., 0] - centre_xy[0], c[..., 1] - centre_xy[1]) <= radius) & (c[..., 2] <= height)
    return OccupancyGrid(occ, origin, vs)


# ------------------------------------------------------------------ surface and contacts


def test_grid_surface_lies_on_the_voxel_boundary_with_outward_normals():
    grid = block_grid((0.04, 0.03, 0.05), vs=0.01, n=10)
    s = grid_surface(grid)
    assert len(s.points) == 2 * (4 * 3 + 4 * 5 + 3 * 5)  # one sample per exposed face
    lo, hi = grid.origin + np.array([3, 3, 0]) * 0.01, grid.origin + np.array([7, 6, 5]) * 0.01
    on_face = np.isclose(s.points, lo, atol=1e-9) | np.isclose(s.points, hi, atol=1e-9)
    assert on_face.any(axis=1).all()
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    outward = ((s.points - (lo + hi) / 2) * s.normals).sum(axis=1)
    assert (outward > 0).all()
    # the middle of the +x face (away from the edges) keeps the face's own direction
    mid = np.isclose(s.points[:, 0], hi[0]) & np.isclose(s.points[:, 1], (lo[1] + hi[1]) / 2) & np.isclose(s.points[:, 2], 0.025)
    assert mid.sum() == 1 and s.normals[mid][0] @ [1.0, 0.0, 0.0] > math.cos(math.radians(5))


def test_pad_contacts_on_a_box_are_antipodal_at_its_faces(hand):
    grid = block_grid((0.04, 0.05, 0.06))
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z down, x along world x
    T[:3, 3] = [0.6, 0.0, 0.04]
    surface = grid_surface(grid)
    c = pad_contacts(surface, T, hand.pad_region(), 0.08, 0.75 * VS)
    assert c is not None
    assert c.lo == pytest.approx(-0.02, abs=1e-9) and c.hi == pytest.approx(0.02, abs=1e-9)
    assert c.angle < math.radians(10) and c.spread < math.radians(15)
    # the closing line turned by 20° about the vertical meets the faces 20° off their normals
    turn = math.radians(20)
    Rz = np.array([[math.cos(turn), -math.sin(turn), 0.0], [math.sin(turn), math.cos(turn), 0.0], [0.0, 0.0, 1.0]])
    T2 = T.copy()
    T2[:3, :3] = Rz @ T[:3, :3]
    c2 = pad_contacts(surface, T2, hand.pad_region(), 0.09, 0.75 * VS)
    assert c2 is not None and c2.angle == pytest.approx(turn, abs=math.radians(6))
    # nothing inside the window: no contact
    T3 = T.copy()
    T3[:3, 3] = [0.9, 0.0, 0.04]
    assert pad_contacts(surface, T3, hand.pad_region(), 0.08, 0.75 * VS) is None


def test_hand_fingers_move_along_x_and_bound_the_gap(hand):
    for opening in (0.0, 0.05, hand.max_opening):
        fingers = [b for b in hand.boxes(opening) if b.finger]
        assert len(fingers) == 2
        inner = sorted([f.lo[0] if f.lo[0] + f.hi[0] > 0 else f.hi[0] for f in fingers])
        assert inner == pytest.approx([-opening / 2, opening / 2], abs=1e-9)
    region = hand.pad_region()
    assert region.z_lo < 0 < region.z_hi  # the tool frame sits between the pads
    assert hand.max_opening == pytest.approx(0.11)


# ------------------------------------------------------------------ sampling


def _angle_to_down(T):
    return math.degrees(math.acos(float(T[:3, 2] @ [0.0, 0.0, -1.0])))


def test_block_grasps_close_across_its_faces_with_known_widths(hand):
    grid = block_grid((0.04, 0.06, 0.08))
    found = sample_antipodal(grid, hand, seed=0, max_candidates=12, n_samples=150)
    assert len(found) >= 4
    for g in found:
        T = g.candidate.T_world_ee
        assert _angle_to_down(T) <= APPROACH_CONES_DEG["top_down"] + 1e-6
        assert g.angle <= FRICTION_CONE
        assert g.candidate.width < g.candidate.open_width <= hand.max_opening + 1e-12
        assert T[2, 3] > 0.0  # the closing line above the table
        # centred on the block: the closing line passes through its vertical axis
        x = T[:3, 0]
        rel = T[:2, 3] - np.array([0.6, 0.0])
        assert abs(rel @ x[:2]) < 1e-6
    square_on = [g for g in found if max(abs(g.candidate.T_world_ee[0, 0]), abs(g.candidate.T_world_ee[1, 0])) > 0.99]
    assert found[0] in square_on  # across a face ranks first (a diagonal pair meets edges)
    for g in square_on:
        T = g.candidate.T_world_ee
        size = 0.04 if abs(T[0, 0]) > 0.99 else 0.06
        assert g.candidate.width == pytest.approx(size - 2 * SQUEEZE_VOXELS * VS, abs=1e-6)
        assert g.candidate.open_width > size


def test_cylinder_grasps_pass_through_its_axis(hand):
    grid = cylinder_grid(0.03, 0.09)
    found = sample_antipodal(grid, hand, seed=1, n_samples=120)
    assert found
    for g in found:
        T = g.candidate.T_world_ee
        x = T[:3, 0]
        rel = np.array([0.6, 0.0]) - T[:2, 3]
        miss = abs(rel[0] * x[1] - rel[1] * x[0]) / max(np.hypot(x[0], x[1]), 1e-9)  # closing line to the axis
        assert miss < 2 * VS
        assert g.candidate.width == pytest.approx(0.06 - 2 * SQUEEZE_VOXELS * VS, abs=2 * VS)


def test_an_object_wider_than_the_stroke_has_no_grasp(hand):
    reasons: dict[str, int] = {}
    assert sample_antipodal(block_grid((0.14, 0.14, 0.05), n=40), hand, reasons=reasons) == []
    assert reasons.get("wider than the stroke", 0) + reasons.get("no exit within the stroke", 0) > 0


def test_a_body_as_wide_as_the_stroke_less_the_least_clearances_is_grasped(hand):
    """The widest body the stroke takes: its width plus the least finger clearance on each side.
    At 100 mm (20 voxels of 5 mm) that sum is the 110 mm stroke exactly, and rounding in the
    voxel centres' coordinates must not reject it; a voxel more is over."""
    from kpamctl.grasp.antipodal import MIN_FINGER_CLEARANCE

    width = hand.max_opening - 2 * MIN_FINGER_CLEARANCE
    assert width == pytest.approx(0.100)
    reasons: dict[str, int] = {}
    found = sample_antipodal(block_grid((width, width, 0.06), vs=VS, n=40), hand, seed=0, n_samples=200, reasons=reasons)
    assert found and all(g.candidate.open_width == pytest.approx(hand.max_opening) for g in found)
    # every closing line across a face fits: none is refused for the stroke
    assert reasons.get("wider than the stroke", 0) == 0 and reasons.get("no exit within the stroke", 0) == 0
    assert sample_antipodal(block_grid((width + VS, width + VS, 0.06), vs=VS, n=40), hand, seed=0, n_samples=200) == []


def test_approach_modes_are_honoured(hand):
    grid = block_grid((0.04, 0.04, 0.12))
    top = sample_antipodal(grid, hand, approach="top_down", n_samples=100)
    side = sample_antipodal(grid, hand, approach="side", n_samples=100)
    assert top and side
    assert all(_angle_to_down(g.candidate.T_world_ee) <= APPROACH_CONES_DEG["top_down"] + 1e-6 for g in top)
    for g in side:
        z = g.candidate.T_world_ee[:3, 2]
        assert abs(math.degrees(math.asin(z[2]))) <= APPROACH_CONES_DEG["side"] + 1e-6
    with pytest.raises(ValueError, match="approach"):
        sample_antipodal(grid, hand, approach="sideways")


def test_grasps_whose_hand_meets_the_object_are_rejected(hand):
    # a block with a tall post beside it, 1 cm away along +x: a finger cannot go between them,
    # so no grasp closes across the block alone along x
    occ = np.zeros((48, 48, 48), bool)
    occ[14:22, 20:28, 0:10] = True  # 4 × 4 × 5 cm block
    occ[24:26, 20:28, 0:30] = True  # 1 × 4 × 15 cm post, 1 cm beyond the block's +x face
    grid = OccupancyGrid(occ, np.array([0.5, -0.12, 0.0]), VS)
    reasons: dict[str, int] = {}
    found = sample_antipodal(grid, hand, reasons=reasons, n_samples=300)
    assert reasons.get("hand meets the object", 0) > 0
    block_x = (0.5 + 14 * VS, 0.5 + 22 * VS)
    for g in found:
        T = g.candidate.T_world_ee
        if abs(T[0, 0]) > 0.9 and block_x[0] < T[0, 3] < block_x[1]:  # closing along x on the block: the post comes too
            assert g.candidate.width + 2 * SQUEEZE_VOXELS * VS >= 0.63 - block_x[0] - 1e-9


def test_grasps_whose_hand_meets_the_scene_are_rejected(hand):
    grid = block_grid((0.04, 0.04, 0.08))
    free = sample_antipodal(grid, hand, n_samples=120, max_candidates=30)
    assert any(abs(g.candidate.T_world_ee[0, 0]) > 0.9 for g in free)  # some close along x
    # a wall 1 cm beyond the block's +x face, as tall as the block: the fingers cannot come down there
    wall = make_body("wall", "wall", coal.Box(0.01, 0.3, 0.08), np.block([[np.eye(3), np.array([[0.6 + 0.02 + 0.015], [0.0], [0.04]])], [np.zeros((1, 3)), np.ones((1, 1))]]))
    reasons: dict[str, int] = {}
    blocked = sample_antipodal(grid, hand, n_samples=120, scene=[wall], clearance=0.005, reasons=reasons, max_candidates=30)
    assert reasons.get("hand meets the scene", 0) > 0
    assert blocked
    assert all(abs(g.candidate.T_world_ee[0, 0]) < 0.9 for g in blocked)  # only across y, beside the wall


def test_sampling_is_deterministic_by_seed(hand):
    grid = cylinder_grid(0.035, 0.08)
    a = sample_antipodal(grid, hand, seed=3, n_samples=100)
    b = sample_antipodal(grid, hand, seed=3, n_samples=100)
    assert len(a) == len(b) > 0
    for ga, gb in zip(a, b):
        assert np.array_equal(ga.candidate.T_world_ee, gb.candidate.T_world_ee)
        assert ga.candidate.score == gb.candidate.score


def test_ranking_prefers_the_middle_of_a_bar_and_is_sorted(hand):
    grid = block_grid((0.20, 0.04, 0.04), n=48)
    found = sample_antipodal(grid, hand, n_samples=200, max_candidates=20)
    scores = [g.candidate.score for g in found]
    assert scores == sorted(scores, reverse=True)
    assert len(found) > 4
    best = found[0].candidate.T_world_ee
    assert abs(best[0, 3] - 0.6) < 0.04  # near the centroid along the bar
    assert found[0].offset <= max(g.offset for g in found)
    assert found[0].offset < found[-1].offset


def test_robust_angle_is_the_worst_over_jittered_poses(hand):
    # flat faces: moving the pads along them changes nothing, turning the closing line about the
    # approach by JITTER_DEG makes that angle with the face's normal
    found = sample_antipodal(block_grid((0.04, 0.06, 0.08)), hand, n_samples=150, max_candidates=12)
    square_on = [g for g in found if max(abs(g.candidate.T_world_ee[0, 0]), abs(g.candidate.T_world_ee[1, 0])) > 0.999]
    assert square_on
    for g in found:
        assert g.robust_angle >= g.angle
    turned = [math.degrees(g.robust_angle) for g in square_on]
    assert min(turned) >= JITTER_DEG - 0.5
    # most see only the turn (a pose moved up or down may put a pad's edge on the block's rim)
    assert sum(abs(t - JITTER_DEG) < 0.5 for t in turned) >= len(turned) / 2
    # a coarse staircase cylinder: the jittered poses meet its steps, the nominal one need not
    coarse = sample_antipodal(cylinder_grid(0.04, 0.09, vs=0.0125, n=16), hand, n_samples=200, max_candidates=20)
    assert coarse
    assert max(g.robust_angle - g.angle for g in coarse) > math.radians(JITTER_DEG + 3)


def test_grasps_over_the_safe_angle_rank_after_all_others(hand, monkeypatch):
    import kpamctl.grasp.antipodal_frame as antipodal  # the grasp evaluation reads SAFE_ANGLE_DEG there

    grid = cylinder_grid(0.04, 0.09, vs=0.0125, n=16)
    found = sample_antipodal(grid, hand, n_samples=200, max_candidates=500)
    robust = sorted(math.degrees(g.robust_angle) for g in found)
    values = sorted(set(np.round(robust, 6)))
    assert len(values) > 1
    cut = (values[0] + values[1]) / 2  # the best few within it
    assert 0 < sum(r <= cut for r in robust) < 20
    monkeypatch.setattr(antipodal, "SAFE_ANGLE_DEG", cut)
    tiered = sample_antipodal(grid, hand, n_samples=200, max_candidates=20)
    safe = [math.degrees(g.robust_angle) <= cut for g in tiered]
    assert any(safe) and not all(safe)
    assert safe == sorted(safe, reverse=True)  # every safe grasp before every unsafe one
    assert all(g.candidate.score >= -antipodal.UNSAFE_PENALTY for g, ok in zip(tiered, safe) if ok)
    assert all(g.candidate.score < -antipodal.UNSAFE_PENALTY for g, ok in zip(tiered, safe) if not ok)


def test_unreachable_grasps_are_dropped_and_reachable_ones_carry_their_margin(hand):
    reasons: dict[str, int] = {}
    far = block_grid((0.04, 0.04, 0.08), centre_xy=(3.0, 0.0))
    assert sample_antipodal(far, hand, q_ref=START_Q, reasons=reasons, n_samples=60) == []
    assert reasons.get("no IK solution", 0) > 0
    near = sample_antipodal(block_grid((0.04, 0.04, 0.08)), hand, q_ref=START_Q, n_samples=60)
    assert near and all(g.reach is not None and 0.0 <= g.reach <= 0.5 for g in near)


def test_candidates_are_tool_frames(hand):
    for cand in antipodal_grasps(block_grid((0.04, 0.06, 0.08)), hand, n_samples=60):
        R = cand.T_world_ee[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert cand.width < cand.open_width


# ------------------------------------------------------------------ judging against a true mesh


def frustum_mesh(centre, bottom_half, top_half, height) -> tuple[np.ndarray, np.ndarray]:
    """A closed square frustum standing on z = 0 (a box when the halves are equal; m) with outward
    triangles."""
    cx, cy = centre
    V = np.array([[cx + sx * h, cy + sy * h, z] for z, h in ((0.0, bottom_half), (height, top_half))
                  for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    F = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7)]
    for i in range(4):
        j = (i + 1) % 4
        F += [(i, j, j + 4), (i, j + 4, i + 4)]
    F = np.array(F)
    inner = V.mean(axis=0)
    for k, (i, j, m) in enumerate(F):  # outward
        if np.cross(V[j] - V[i], V[m] - V[i]) @ (V[i] - inner) < 0:
            F[k] = (i, m, j)
    return V, F


def test_closing_angle_on_a_true_mesh(hand):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z down, closing along world x
    T[:3, 3] = [0.6, 0.0, 0.04]  # the pads span z 0.025 … 0.105
    box = frustum_mesh((0.6, 0.0), 0.02, 0.02, 0.06)
    assert closing_angle(box, T, hand, 0.08) < math.radians(2)
    # sides sloping 40° from vertical: the pads meet them at the bottom of their span, 40° off
    slope = math.radians(40)
    frustum = frustum_mesh((0.6, 0.0), 0.05, 0.05 - 0.05 * math.tan(slope), 0.05)
    assert closing_angle(frustum, T, hand, 0.08) == pytest.approx(slope, abs=math.radians(3))
    assert closing_angle(frustum, T, hand, 0.08) > FRICTION_CONE
    T3 = T.copy()
    T3[:3, 3] = [1.0, 0.0, 0.04]  # nowhere near it
    assert closing_angle(box, T3, hand, 0.08) == math.inf


def test_check_report_needs_the_contacts_inside_the_friction_cone():
    from kpamctl.eval.dense_check import CheckReport

    touching = {"robot/wsg_finger_left/finger_left": -0.001, "robot/wsg_finger_right/finger_right": 0.001}
    assert CheckReport(states=1, grasp=touching).grasp_ok
    assert CheckReport(states=1, grasp=touching, grasp_angle=FRICTION_CONE - 0.01).grasp_ok
    assert not CheckReport(states=1, grasp=touching, grasp_angle=FRICTION_CONE + 0.01).grasp_ok
    assert not CheckReport(states=1, grasp=touching, grasp_angle=math.inf).grasp_ok


# ------------------------------------------------------------------ on synthetic objects


def _synthetic(category: str, seed: int, yaw: float = 0.3, xy=(0.6, -0.15)):
    """A synthetic instance on the table (world, m) as the planner's object model, voxelised from
    its true mesh at 32³ the way benchmarks/plan_bench.py does, and its true mesh."""
    from kpamctl.geometry.voxels import exact_pieces
    from kpamctl.object_model import ObjectModel
    from kpamctl.synth.instance import make_instance, solid_occupancy
    from kpamctl.transforms import make_transform, rotation_rpy

    inst = make_instance(category, seed)
    T = make_transform(rotation_rpy([0.0, 0.0, yaw]), [xy[0], xy[1], 0.0])
    V = inst.mesh.vertices @ T[:3, :3].T + T[:3, 3]
    size = float((V.max(0) - V.min(0)).max()) / 30
    origin = (V.min(0) + V.max(0)) / 2 - size * 16
    origin[2] = -size
    grid = OccupancyGrid(solid_occupancy(inst, origin, size, 32, T_object_grid=np.linalg.inv(T), supersample=1), origin, size)
    keypoints = {k: T[:3, :3] @ v + T[:3, 3] for k, v in inst.keypoints.items()}
    return ObjectModel(category, keypoints, exact_pieces(grid), occupancy=grid), (V, inst.mesh.triangles)


def test_fitted_normals_follow_a_voxelised_shoe():
    from scipy.spatial import cKDTree

    from kpamctl.grasp.surface import mesh_surface

    obj, mesh = _synthetic("shoe", 2_000_001)
    s = grid_surface(obj.occupancy)
    true = mesh_surface(*mesh, 50000, seed=1)
    _, j = cKDTree(true.points).query(s.points)
    cos = np.abs((s.normals * true.normals[j]).sum(axis=1))
    sides = np.abs(true.normals[j][:, 2]) < 0.4  # where top-down grasps touch
    assert math.degrees(math.acos(np.median(cos[sides]))) < 18.0
    assert math.degrees(math.acos(np.median(cos))) < 12.0


def test_the_planner_grasps_a_shoe_across_its_body_and_a_mug_by_its_rim():
    from kpamctl.grasp.topdown import topdown_grasps
    from kpamctl.plan.planner import grasp_candidates, world_for
    from kpamctl.spec.validate import load_task
    from tests.conftest import REPO

    task = load_task(REPO / "specs" / "shoe_on_shelf.yaml")
    robot, world = world_for(task)
    shoe, mesh = _synthetic("shoe", 2_000_003)
    grasps = grasp_candidates(shoe, robot, task, world)
    assert grasps
    region = Hand(robot).pad_region()
    for g in grasps[:3]:
        assert _angle_to_down(g.T_world_ee) <= APPROACH_CONES_DEG["top_down"] + 1e-6
        assert g.width > 0.03  # across the body, not a wall of it
        assert g.open_width <= robot.max_opening + 1e-12
        assert closing_angle(mesh, g.T_world_ee, Hand(robot), g.open_width) <= FRICTION_CONE
        # the true shoe reaches into the closed pads' span on both sides: both fingers touch
        c = pad_contacts(mesh_surface_cached(mesh), g.T_world_ee, region, g.open_width, 0.0015)
        assert c is not None and c.lo <= -g.width / 2 + 0.002 and c.hi >= g.width / 2 - 0.002
    mug_task = load_task(REPO / "specs" / "mug_in_box.yaml")
    mug, _ = _synthetic("mug", 2_000_003)
    rim = topdown_grasps(mug.occupancy, max_opening=robot.max_opening, avoid=mug.keypoints.get("handle_center"),
                         axis=mug.keypoints["top_center"])  # the planner turns rim grasps about the rim's axis keypoint
    got = grasp_candidates(mug, robot, mug_task, world_for(mug_task)[1])
    assert rim and [g.T_world_ee.tolist() for g in got] == [g.T_world_ee.tolist() for g in rim]


_MESH_SURFACES: dict[int, object] = {}


def mesh_surface_cached(mesh):
    from kpamctl.grasp.surface import mesh_surface

    key = id(mesh[0])
    if key not in _MESH_SURFACES:
        _MESH_SURFACES[key] = mesh_surface(*mesh, 20000, seed=0)
    return _MESH_SURFACES[key]


def test_rim_grasps_close_inside_the_wall_by_the_squeeze():
    from kpamctl.grasp.topdown import FINGER_CLEARANCE, SQUEEZE_VOXELS, topdown_grasps

    # a cup: a cylinder 8 cm across with a wall 4 voxels (2 cm) thick, open at the top
    outer = cylinder_grid(0.04, 0.09)
    inner = cylinder_grid(0.02, 0.09)
    occ = outer.occupancy & ~inner.occupancy
    occ[:, :, :2] = outer.occupancy[:, :, :2]  # a floor
    cup = OccupancyGrid(occ, outer.origin, VS)
    found = topdown_grasps(cup, max_opening=0.11)
    assert found
    for g in found:
        wall = g.open_width - 0.01 - 2 * FINGER_CLEARANCE  # the wall's voxel extent the fingers open around
        assert g.width == pytest.approx(wall - 2 * SQUEEZE_VOXELS * VS, abs=1e-9)
        assert 0.02 - 2 * VS <= wall <= 0.02 + 2 * VS


def _leaning_cup(lean_deg: float, vs: float = 0.003, n: int = 60) -> OccupancyGrid:
    """A cup 9 cm tall, 4 cm in outer radius at the top, its wall 6 mm thick and leaning out by
    ``lean_deg`` (wider at the top), with a floor and a handle lump on its +x side."""
    origin = np.array([0.6 - n * vs / 2, -n * vs / 2, 0.0])
    c = origin + (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * vs
    rel = c[:, :2] - [0.6, 0.0]
    r = np.linalg.norm(rel, axis=1)
    z = c[:, 2]
    outer = 0.04 - (0.09 - z) * math.tan(math.radians(lean_deg))
    body = (z <= 0.09) & (r <= outer) & ((r >= outer - 0.006) | (z <= 0.006))
    handle = (np.abs(rel[:, 1]) <= 0.006) & (rel[:, 0] > 0) & (r <= outer + 0.03) & (z >= 0.03) & (z <= 0.07) & (r >= outer)
    return OccupancyGrid((body | handle).reshape(n, n, n), origin, vs)


@pytest.mark.parametrize("lean_deg", [-2.0, 0.0, 5.0, 8.0])
def test_the_walls_lean_is_measured_leaving_the_handle_out(lean_deg):
    from kpamctl.grasp.topdown import wall_lean

    cup = _leaning_cup(lean_deg)
    handle = np.array([0.6 + 0.055, 0.0, 0.05])
    assert math.degrees(wall_lean(cup, np.array([0.6, 0.0]), handle)) == pytest.approx(lean_deg, abs=1.0)


def test_rim_grasps_tilt_their_pads_along_a_leaning_wall():
    """The pads lie along the wall: tool z (the fingers) leans inwards by the wall's lean going
    down, and the closing axis leaves the horizontal by as much; an upright wall keeps them square."""
    from kpamctl.grasp.topdown import topdown_grasps

    handle = np.array([0.6 + 0.055, 0.0, 0.05])
    for lean_deg in (0.0, 6.0):
        found = topdown_grasps(_leaning_cup(lean_deg), max_opening=0.11, avoid=handle)
        assert found
        for g in found:
            T = g.T_world_ee
            assert _angle_to_down(T) == pytest.approx(lean_deg, abs=1.0)
            radial = np.array([T[0, 0], T[1, 0], 0.0]) / np.hypot(T[0, 0], T[1, 0])  # the closing line, seen from above
            assert radial @ (T[:3, 3] - [0.6, 0.0, 0.0]) > 0  # pointing out of the cup
            assert T[:3, 2] @ radial == pytest.approx(-math.sin(math.radians(lean_deg)), abs=0.02)  # in, going down
            assert abs(T[2, 1]) < 1e-9  # turned about the rim's (horizontal) tangent only
