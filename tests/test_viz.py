"""The plan viewer: meshes for drawing, the posed plan (robot by FK, object carried by the grasp,
keypoints, targets, minimum-clearance witnesses), the HTML page, the PNG, and the CLI."""

from __future__ import annotations

import copy
import functools
import io
import json

import numpy as np
import pytest

from kpamctl.plan.embed import MAX_OBSERVED_POINTS, add_observed_points, embed, embedded_object
from kpamctl.plan.trajectory import Trajectory, load_trajectory, save_trajectory
from kpamctl.robot.model import RobotModel
from kpamctl.viz.meshes import (
    box_mesh,
    capsule_mesh,
    cluster_vertices,
    cylinder_mesh,
    edges,
    hull_mesh,
    sphere_mesh,
    thinned,
    voxel_surface,
)
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


@functools.lru_cache(maxsize=1)
def _planned() -> Trajectory:
    from kpamctl.plan.planner import plan
    from kpamctl.spec.validate import load_task
    from tests.test_planner import mug_object

    obj = mug_object()
    result = plan(load_task(SPEC), obj)
    assert result.trajectory is not None, result.report.message
    traj = result.trajectory
    rng = np.random.default_rng(0)  # stand-in observed points: samples inside the object's pieces
    pts = np.vstack([rng.uniform(*p.bounds, size=(40, 3)) for p in obj.pieces])
    add_observed_points(traj.embedded, pts)
    return traj


def planned_trajectory() -> Trajectory:
    """A feasible mug_in_box plan (object model given, ~1 s, planned once per session), with
    observed points embedded; a fresh copy each call."""
    return copy.deepcopy(_planned())


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return planned_trajectory()


@pytest.fixture(scope="module")
def scene(traj):
    from kpamctl.viz.plan_scene import plan_scene

    return plan_scene(traj)


def _volume(mesh) -> float:
    v, t = mesh
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6)


def _closed(mesh) -> bool:
    t = mesh.triangles
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return set(np.unique(e, axis=0, return_counts=True)[1].tolist()) == {2}


# --------------------------------------------------------------------------- meshes

@pytest.mark.parametrize("mesh, volume, rel", [
    (box_mesh([0.1, 0.2, 0.3]), 0.2 * 0.4 * 0.6, 1e-12),
    (cylinder_mesh(0.05, 0.1, sides=64), np.pi * 0.05**2 * 0.2, 0.01),
    (capsule_mesh(0.05, 0.1, sides=64, cap_rings=16), np.pi * 0.05**2 * 0.2 + 4 / 3 * np.pi * 0.05**3, 0.01),
    (sphere_mesh(0.05, sides=64, cap_rings=16), 4 / 3 * np.pi * 0.05**3, 0.01),
])
def test_shapes_are_closed_outward_and_of_the_right_volume(mesh, volume, rel):
    assert _closed(mesh)
    assert _volume(mesh) == pytest.approx(volume, rel=rel)  # positive: triangles face outwards


def test_hull_mesh_drops_interior_points_and_a_flat_set_is_a_geometry_error():
    from kpamctl.errors import GeometryError

    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 2) for z in (0, 3)], float)
    m = hull_mesh(np.vstack([corners, [[0.5, 1.0, 1.5]]]))
    assert len(m.vertices) == 8 and _volume(m) == pytest.approx(6.0)  # positive: facing outwards
    with pytest.raises(GeometryError):
        hull_mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float))


def test_feature_edges_of_a_box_are_its_twelve_edges():
    segs = edges(box_mesh([1, 1, 1]))
    assert segs.shape == (12, 2, 3)
    assert np.allclose(np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1), 2.0)


def test_voxel_surface_of_a_block_hugs_it_and_thinning_keeps_its_extent():
    occ = np.zeros((12, 12, 12), bool)
    occ[2:10, 3:9, 4:8] = True
    m = voxel_surface(occ, np.zeros(3), 0.01, smooth=0.0)
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    assert np.allclose(lo, [0.02, 0.03, 0.04], atol=0.006) and np.allclose(hi, [0.10, 0.09, 0.08], atol=0.006)
    fine = cluster_vertices(m, 1e-6)
    assert len(fine.triangles) == len(m.triangles)
    coarse = thinned(m, max_triangles=len(m.triangles) // 4)
    assert 0 < len(coarse.triangles) <= len(m.triangles) // 4
    assert np.allclose(coarse.vertices.min(0), lo, atol=0.01) and np.allclose(coarse.vertices.max(0), hi, atol=0.01)


# --------------------------------------------------------------------------- embedding

def test_observed_points_are_capped_rounded_and_survive_the_file(tmp_path, traj):
    emb = {"object": {}}
    add_observed_points(emb, np.random.default_rng(1).normal(size=(10_000, 3)))
    pts = np.array(emb["object"]["observed_points"])
    assert pts.shape == (MAX_OBSERVED_POINTS, 3) and np.allclose(pts, np.round(pts, 4))
    path = tmp_path / "t.json"
    save_trajectory(traj, path)
    again = load_trajectory(path)  # the schema accepts it
    assert len(again.embedded["object"]["observed_points"]) == len(traj.embedded["object"]["observed_points"]) > 0


def test_the_envelope_travels_with_the_object(tmp_path):
    from kpamctl.geometry.voxels import OccupancyGrid, cap_cavities, grid_to_pieces
    from kpamctl.object_model import ObjectModel
    from kpamctl.spec.validate import load_task
    from tests.test_planner import mug_object

    mug = mug_object()
    envelope = cap_cavities(mug.occupancy)
    obj = ObjectModel("mug", mug.keypoints, grid_to_pieces(mug.occupancy), occupancy=mug.occupancy, envelope=envelope)
    back = embedded_object(json.loads(json.dumps(embed(load_task(SPEC), obj)))["object"])
    assert isinstance(back.envelope, OccupancyGrid)
    assert np.array_equal(back.envelope.occupancy, envelope.occupancy) and np.array_equal(back.occupancy.occupancy, mug.occupancy.occupancy)
    assert back.envelope.occupancy.sum() > back.occupancy.occupancy.sum()


# --------------------------------------------------------------------------- the posed plan

def test_robot_is_drawn_where_forward_kinematics_puts_it(traj, scene):
    robot = RobotModel.builtin("iiwa14_wsg50")
    assert scene.arm.frames.shape[0] == scene.hand.frames.shape[0] == len(traj.knots)
    for k in (0, len(traj.knots) // 2, len(traj.knots) - 1):
        knot = traj.knots[k]
        ee = robot.frame_pose(knot.q, robot.ee_frame, knot.gripper)[:3, 3]
        hand = scene.hand.frames[k]
        assert np.linalg.norm(hand - ee, axis=1).min() < 0.12  # the hand's pieces are at the tool frame
    assert np.abs(scene.arm.frames[-1] - scene.arm.frames[0]).max() > 0.05  # and the robot moves


def test_object_rests_then_moves_with_the_gripper_then_stays_placed(traj, scene):
    robot = RobotModel.builtin("iiwa14_wsg50")
    v = scene.object_surface.frames
    phases = [k.phase for k in traj.knots]
    first_grasp, place = phases.index("grasp"), phases.index("place")
    assert np.allclose(v[0], v[first_grasp])  # at rest until the grasp
    assert np.allclose(v[place], v[-1])  # where it was placed afterwards
    assert np.linalg.norm(v[place].mean(0) - v[0].mean(0)) > 0.2  # … which is elsewhere
    for k in range(first_grasp + 1, place + 1):  # held: fixed in the tool frame
        T = robot.frame_pose(traj.knots[k].q, robot.ee_frame, traj.knots[k].gripper)
        local = (v[k] - T[:3, 3]) @ T[:3, :3]
        T0 = robot.frame_pose(traj.knots[place].q, robot.ee_frame, traj.knots[place].gripper)
        assert np.allclose(local, (v[place] - T0[:3, 3]) @ T0[:3, :3], atol=1e-6)
    # the pieces (what collision checking uses) are carried by the grasp: T_world_ee(q)·T_ee_object
    T_place = robot.frame_pose(traj.knots[place].q, robot.ee_frame, traj.knots[place].gripper) @ traj.T_ee_object
    for moving in (scene.object_pieces, scene.object_envelope, scene.object_surface):
        at_rest, placed = moving.frames[0], moving.frames[place]
        assert np.allclose(placed, at_rest @ T_place[:3, :3].T + T_place[:3, 3], atol=1e-6)


def test_keypoints_at_the_place_knot_are_the_carried_ones_near_their_targets(traj, scene):
    robot = RobotModel.builtin("iiwa14_wsg50")
    place = [k.phase for k in traj.knots].index("place")
    T = robot.frame_pose(traj.knots[place].q, robot.ee_frame, traj.knots[place].gripper) @ traj.T_ee_object
    for name, p in traj.keypoints.items():
        assert np.allclose(scene.keypoints[name][place], T[:3, :3] @ p + T[:3, 3], atol=1e-9)
    bottom = next(t for t in scene.targets if t.keypoint == "bottom_center")
    assert np.linalg.norm(scene.keypoints["bottom_center"][place] - bottom.point) < 0.01
    assert {t.keypoint for t in scene.targets} == {"bottom_center", "handle_center"}


def test_minimum_clearance_witnesses_are_the_reports_pair(traj, scene):
    mc = traj.report["min_clearance"]
    c = scene.clearance
    assert c is not None and c.knot == mc["knot"] and {c.a, c.b} == set(mc["pair"])
    assert c.distance == pytest.approx(mc["distance"], abs=1e-5)
    assert np.linalg.norm(c.point_a - c.point_b) == pytest.approx(abs(c.distance), abs=1e-5)


def test_grasp_frame_is_the_tool_frame_where_the_gripper_closed(traj, scene):
    robot = RobotModel.builtin("iiwa14_wsg50")
    k = scene.grasp_knot
    assert traj.knots[k].phase == "grasp" and traj.knots[k].gripper < traj.knots[k - 1].gripper
    assert np.allclose(scene.T_world_grasp, robot.frame_pose(traj.knots[k].q, robot.ee_frame, traj.knots[k].gripper))


# --------------------------------------------------------------------------- page and picture

def test_figure_has_a_slider_a_play_button_a_pieces_toggle_and_motion_per_knot(scene):
    from kpamctl.viz.page import build_figure, motion

    fig, moving = build_figure(scene)
    names = [t.name for t in fig.data]
    assert len(fig.layout.sliders[0].steps) == scene.n_knots
    assert [list(st.args[0]) for st in fig.layout.sliders[0].steps] == [[str(k)] for k in range(scene.n_knots)]
    for wanted in ("table", "container", "robot", "gripper", "object: completed surface", "object: pieces vs robot",
                   "object: envelope vs scene", "scene: collision pieces", "keypoints", "targets"):
        assert wanted in names, wanted
    assert any(n.startswith("observed points") for n in names)
    assert any(n.startswith("min clearance") for n in names) and any(n.startswith("grasp frame") for n in names)
    buttons = {b.label: b for m in fig.layout.updatemenus for b in m.buttons}
    assert {"▶ play", "smooth geometry", "collision pieces", "both", "whole plan", "close-up"} <= set(buttons)
    smooth_vis, traces = buttons["smooth geometry"].args
    pieces_vis = buttons["collision pieces"].args[0]
    by_name = {names[i]: (smooth_vis["visible"][j], pieces_vis["visible"][j]) for j, i in enumerate(traces)}
    assert by_name["object: pieces vs robot"] == (False, True) and by_name["scene: collision pieces"] == (False, True)
    assert by_name["object: completed surface"] == (True, False) and by_name["container"] == (True, False)
    assert not fig.data[names.index("object: pieces vs robot")].visible  # pieces start hidden
    assert len(set(fig.data[names.index("object: pieces vs robot")].facecolor)) > 5  # one colour per piece

    # what the page's script poses at each knot: rigid parts and their poses
    m = motion(scene, moving)
    assert m["knots"] == scene.n_knots
    by_trace = {t["trace"]: t for t in m["traces"]}
    robot = by_trace[names.index("robot")]
    assert len(robot["poses"]) == scene.n_knots and sum(robot["counts"]) == len(scene.arm.local)
    assert all(len(p) == len(robot["counts"]) and all(len(x) == 12 for x in p) for p in robot["poses"])
    local = np.frombuffer(__import__("base64").b64decode(robot["local"]), dtype=np.float32).reshape(-1, 3)
    part = np.repeat(np.arange(len(robot["counts"])), robot["counts"])
    last = np.array(robot["poses"][-1])[part].reshape(-1, 3, 4)
    world = np.einsum("vij,vj->vi", last[:, :, :3], local) + last[:, :, 3]
    assert np.allclose(world, scene.arm.at(scene.n_knots - 1).vertices, atol=1e-5)  # what the script computes
    assert {names.index(n) for n in ("object: completed surface", "object: pieces vs robot", "keypoints")} <= set(by_trace)


def test_write_page_is_self_contained_and_small(tmp_path, traj):
    from kpamctl.viz import write_page

    info = write_page(traj, tmp_path / "plan.html")
    text = info.path.read_text(encoding="utf-8")
    assert info.bytes == info.path.stat().st_size < 10 * 2**20 and info.knots == len(traj.knots)
    assert "plotly.js v" in text[:2_000_000]  # inlined
    import re

    assert not re.search(r"<script[^>]+src=", text)
    assert "cdn" not in " ".join(re.findall(r"<script[^>]*>", text)).lower()
    assert not list(tmp_path.glob(".plan.html.*"))  # no temporary file left


def test_png_is_a_picture_of_the_final_configuration(tmp_path, scene):
    from PIL import Image

    from kpamctl.viz.png import png_bytes, write_png_for

    path = write_png_for(scene, tmp_path / "final.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=float)
    assert img.shape[0] >= 400 and img.shape[1] >= 600
    assert len(np.unique((img // 8).reshape(-1, 3), axis=0)) > 100 and img.std() > 20
    first = np.asarray(Image.open(io.BytesIO(png_bytes(scene, knot=0))).convert("RGB"), dtype=float)
    assert np.abs(first - img).mean() > 1.0  # another knot is another picture
    with pytest.raises(ValueError):
        png_bytes(scene, knot=scene.n_knots)


# --------------------------------------------------------------------------- CLI

def test_view_writes_page_and_png(tmp_path, traj, run_cli):
    src = tmp_path / "t.json"
    save_trajectory(traj, src)
    result = run_cli("view", src, "-o", tmp_path / "p.html", "--png", tmp_path / "p.png")
    assert result.code == 0, result.err
    assert (tmp_path / "p.html").stat().st_size > 1_000_000 and (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {tmp_path / 'p.html'}" in result.out


def test_view_of_a_broken_trajectory_is_an_input_error_and_writes_nothing(tmp_path, run_cli):
    bad = tmp_path / "bad.json"
    bad.write_text('{"robot": "iiwa14_wsg50", "knots": [}', encoding="utf-8")
    result = run_cli("view", bad, "-o", tmp_path / "p.html")
    assert result.code == 3 and str(bad) in result.err and "Traceback" not in result.err
    assert not (tmp_path / "p.html").exists()
    missing = run_cli("view", tmp_path / "nope.json", "-o", tmp_path / "p.html")
    assert missing.code == 3 and "not found" in missing.err


def test_view_into_a_missing_folder_names_the_option(tmp_path, traj, run_cli):
    src = tmp_path / "t.json"
    save_trajectory(traj, src)
    result = run_cli("view", src, "-o", tmp_path / "no" / "p.html")
    assert result.code == 3 and "-o/--output" in result.err and "does not exist" in result.err
    result = run_cli("view", src, "-o", tmp_path / "p.html", "--png", tmp_path)
    assert result.code == 3 and "--png" in result.err and "folder" in result.err
    assert not (tmp_path / "p.html").exists()


def test_plan_with_viz_and_png_writes_all_three_and_a_bad_viz_path_plans_nothing(tmp_path, run_cli):
    from kpamctl.object_model import save_object_json
    from tests.test_planner import mug_object

    obj = tmp_path / "mug.json"
    save_object_json(mug_object(), obj)
    out, page, png = tmp_path / "t.json", tmp_path / "p.html", tmp_path / "p.png"
    bad = run_cli("plan", SPEC, "--object", obj, "-o", out, "--viz", tmp_path / "missing" / "p.html")
    assert bad.code == 3 and "--viz" in bad.err and not out.exists()
    result = run_cli("plan", SPEC, "--object", obj, "-o", out, "--viz", page, "--png", png)
    assert result.code == 0, result.err
    assert out.exists() and page.stat().st_size > 1_000_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {page}" in result.out and f"wrote {png}" in result.out


def test_a_trajectory_without_object_or_embedded_spec_still_gets_a_page(tmp_path, run_cli):
    from kpamctl.plan.trajectory import Knot
    from kpamctl.viz.page import build_figure
    from kpamctl.viz.plan_scene import plan_scene

    robot = RobotModel.builtin("iiwa14_wsg50")
    home = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0])
    into_box = np.array([0.6, 1.1, 0.0, -1.2, 0.0, 1.0, 0.0])  # the fingers end up through the box floor
    knots = [Knot(0.5 * i, (1 - s) * home + s * into_box, 0.11, "approach") for i, s in enumerate(np.linspace(0, 1, 4))]
    bare = Trajectory(robot="iiwa14_wsg50", joint_names=list(robot.joint_names), knots=knots, spec="../specs/mug_in_box.yaml")
    path = tmp_path / "bare.json"
    save_trajectory(bare, path)
    scene = plan_scene(load_trajectory(path), source=REPO / "tests" / "bare.json")  # the spec path is relative to it
    assert scene.n_knots == 4 and scene.grasp_knot is None and not scene.keypoints_local
    c = scene.clearance  # no report: the closest pair over all knots
    assert c is not None and c.knot == 3 and c.distance < 0 and c.a.startswith("robot/") and c.b.startswith("container/")
    names = [t.name for t in build_figure(scene)[0].data]
    assert "robot" in names and not any(n.startswith("object") for n in names)
    wrong = Trajectory(robot="iiwa14_wsg50", joint_names=["a", "b"], knots=[Knot(t, np.zeros(2), 0.1, "approach") for t in (0.0, 1.0)], spec=str(SPEC))
    save_trajectory(wrong, tmp_path / "wrong.json")
    result = run_cli("view", tmp_path / "wrong.json", "-o", tmp_path / "w.html")
    assert result.code == 3 and "$.joint_names" in result.err and "do not match" in result.err and not (tmp_path / "w.html").exists()


def test_decimation_keeps_a_thin_walled_surface_closed():
    from kpamctl.viz.meshes import decimated

    occ = np.zeros((20, 20, 20), bool)
    occ[3:17, 3:17, 3:17] = True
    occ[4:16, 4:16, 4:17] = False  # an open box with one-voxel walls
    m = voxel_surface(occ, np.zeros(3), 0.004, smooth=0.0)
    d = decimated(m, len(m.triangles) // 4)
    assert len(d.triangles) <= len(m.triangles) // 4
    area = lambda mesh: 0.5 * np.linalg.norm(np.cross(mesh.vertices[mesh.triangles[:, 1]] - mesh.vertices[mesh.triangles[:, 0]],  # noqa: E731
                                                      mesh.vertices[mesh.triangles[:, 2]] - mesh.vertices[mesh.triangles[:, 0]]), axis=1).sum()
    assert area(d) == pytest.approx(area(m), rel=0.05) and _closed(d)


def test_a_mesh_scene_primitive_is_drawn_from_its_file_scaled_and_decimated(tmp_path):
    from kpamctl.viz.meshes import primitive_mesh

    sphere = sphere_mesh(0.5, sides=96, cap_rings=48)  # 9 000+ triangles, closed
    lines = [f"v {x} {y} {z}" for x, y, z in sphere.vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in sphere.triangles]
    (tmp_path / "ball.obj").write_text("\n".join(lines) + "\n", encoding="utf-8")
    m = primitive_mesh("mesh", (0.2,), "ball.obj", tmp_path)  # relative to the spec's folder, scale 0.2
    assert len(m.triangles) <= 4000 < len(sphere.triangles)
    assert np.allclose(np.linalg.norm(m.vertices, axis=1), 0.1, atol=0.005)
