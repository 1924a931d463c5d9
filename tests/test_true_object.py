"""One true object for both judges (issue 18, item 0): ``kpamctl check --truth`` (load_truth) and
``kpamctl simulate`` (load_true_object) hold the same voxels, from one deterministic numpy voxeliser
that agrees with open3d's ray casting; every category's true object starts at rest on its support,
not in it, and stays put for 1 s with the gripper away."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("kpamctl.sim")  # imports mujoco after choosing headless EGL

import mujoco  # noqa: E402

from kpamctl.eval.truth import TRUTH_VOXEL, load_truth  # noqa: E402
from kpamctl.geometry.solid import parity_occupancy, solid_occupancy, truth_occupancy  # noqa: E402
from kpamctl.robot.model import load_robot  # noqa: E402
from kpamctl.sim.mjcf import build_scene  # noqa: E402
from kpamctl.sim.simulate import mujoco_warnings  # noqa: E402
from kpamctl.sim.true_object import load_true_object  # noqa: E402
from kpamctl.spec.validate import load_task  # noqa: E402
from kpamctl.synth import synth_frame  # noqa: E402
from kpamctl.truth_file import read_truth_file, truth_grid_extent  # noqa: E402
from tests.conftest import REPO  # noqa: E402

SPECS = {"mug": "mug_in_box", "shoe": "shoe_on_shelf"}
REST_SEEDS = {
    "mug": (2000000, 2000001, 2000002),
    # 2000061: the test-range shoe whose sole once had a stray voxel under the table (open3d's
    # parity without the bounds test, tests/test_check_truth.py)
    "shoe": (2000000, 2000001, 2000002, 2000061),
}


@pytest.fixture(scope="module")
def truths(tmp_path_factory):
    """Truth files of test-range instances, by (category, seed)."""
    folder = tmp_path_factory.mktemp("truths")
    out = {}
    for category, seeds in REST_SEEDS.items():
        for seed in seeds:
            res = synth_frame(REPO / "specs" / f"{SPECS[category]}.yaml", seed, folder / f"{category}_{seed}.npz")
            out[category, seed] = res.truth_path
    return out


def box_grid(obj, like) -> np.ndarray:
    """The simulator's collision boxes (object frame) rasterised on the grid ``like`` (world)."""
    occ = np.zeros(like.shape, bool)
    R, t = obj.T_world_object[:3, :3], obj.T_world_object[:3, 3]
    for c, Rb, h in obj.boxes:
        axes = R @ Rb
        assert np.allclose(np.abs(axes), np.eye(3), atol=1e-9)  # world-axis boxes
        half = np.abs(axes) @ h
        centre = R @ c + t
        lo = np.rint((centre - half - like.origin) / like.voxel_size).astype(int)
        hi = np.rint((centre + half - like.origin) / like.voxel_size).astype(int)
        occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = True
    return occ


@pytest.mark.parametrize("key", [("mug", 2000000), ("shoe", 2000061)])
def test_check_truth_and_simulate_hold_the_same_voxels(truths, key):
    path = truths[key]
    judge = load_truth(path).occupancy  # kpamctl check --truth
    shared = truth_occupancy(read_truth_file(path), TRUTH_VOXEL)
    assert judge.shape == shared.shape and np.array_equal(judge.origin, shared.origin)
    assert np.array_equal(judge.occupancy, shared.occupancy)
    assert judge.occupancy.sum() > 5000
    simulated = box_grid(load_true_object(path), judge)  # kpamctl simulate's collision boxes
    assert np.array_equal(simulated, judge.occupancy)


def test_the_voxeliser_agrees_with_open3d_and_is_fast(truths):
    o3d = pytest.importorskip("open3d")
    truth = read_truth_file(truths["mug", 2000000])  # a procedural mug
    lo, n = truth_grid_extent(truth, TRUTH_VOXEL)
    t = time.perf_counter()
    ours = solid_occupancy(truth.vertices, truth.triangles, lo, TRUTH_VOXEL, tuple(int(k) for k in n))
    elapsed = time.perf_counter() - t
    assert elapsed < 1.0  # measured 0.03–0.06 s
    V = truth.vertices
    idx = np.stack(np.meshgrid(*(np.arange(k) for k in n), indexing="ij"), axis=-1).reshape(-1, 3)
    centres = (lo + (idx + 0.5) * TRUTH_VOXEL).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(truth.triangles.astype(np.uint32)))
    votes = scene.compute_occupancy(o3d.core.Tensor(centres), nsamples=3).numpy() > 0.5
    theirs = (votes & np.all((centres >= V.min(axis=0)) & (centres <= V.max(axis=0)), axis=1)).reshape(ours.shape)
    assert theirs.sum() > 5000
    assert np.mean(ours == theirs) >= 0.995
    assert np.count_nonzero(ours != theirs) <= 0.005 * theirs.sum()  # measured: 0 voxels of 10 021


def test_a_miscounting_axis_is_outvoted_and_nothing_leaves_the_bounds():
    """A cube with a stray horizontal flap inside: every +z ray through the flap miscounts (the
    cells above it flip), the x and y rays run parallel to it; the majority is the cube."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * 0.02
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    flap = np.array([[0.005, 0.005, 0.011], [0.015, 0.005, 0.011], [0.015, 0.015, 0.011], [0.005, 0.015, 0.011]])
    V = np.vstack([v, flap])
    F = np.array(tris + [(8, 9, 10), (8, 10, 11)])
    origin, voxel, shape = np.full(3, -0.005), 0.0025, (12, 12, 12)
    centres = origin[0] + (np.arange(12) + 0.5) * voxel
    inside_1d = (centres > 0) & (centres < 0.02)
    cube = inside_1d[:, None, None] & inside_1d[None, :, None] & inside_1d[None, None, :]
    z_vote = parity_occupancy(V, F, origin, voxel, shape, axis=2)
    assert np.count_nonzero(z_vote != cube) > 10  # one axis alone is wrong
    assert np.array_equal(parity_occupancy(V, F, origin, voxel, shape, axis=0), cube)
    assert np.array_equal(solid_occupancy(V, F, origin, voxel, shape), cube)


def _hold_start(task, robot, obj):
    """The scene of ``task`` with the true object at its start pose and the arm at the spec's start,
    its actuators holding it there (as ``kpamctl simulate`` does before the first knot)."""
    scene = build_scene(task, robot, obj, visual=False)
    model = scene.model()
    data = mujoco.MjData(model)
    arm_q = [model.joint(j).qposadr[0] for j in scene.arm_joints]
    data.qpos[arm_q] = data.ctrl[[model.actuator(j).id for j in scene.arm_joints]] = task.start_q
    opening = task.start_opening if task.start_opening is not None else robot.default_opening
    for f in scene.gripper.joints:
        data.qpos[model.joint(f.joint).qposadr[0]] = f.offset + f.ratio * opening
    data.ctrl[model.actuator(scene.gripper.actuator).id] = scene.gripper.ctrl(opening)
    mujoco.mj_forward(model, data)
    return model, data


def _object_contacts(model, data, robot_geom):
    """(deepest penetration (m) of the object into the scene, whether the robot touches the object);
    ``robot_geom``: bool per geom, True for the robot's."""
    geoms = np.asarray(data.contact.geom[:data.ncon], int).reshape(-1, 2)
    ours = model.geom_bodyid[geoms] == model.body("object").id
    robot = robot_geom[geoms]
    pair = ours[:, 0] != ours[:, 1]
    other_is_robot = np.where(ours[:, 0], robot[:, 1], robot[:, 0])
    scene = pair & ~other_is_robot
    depth = -np.asarray(data.contact.dist[:data.ncon])[scene]
    return float(depth.max(initial=0.0)), bool((pair & other_is_robot).any())


@pytest.mark.parametrize("category", sorted(REST_SEEDS))
def test_every_true_object_starts_on_its_support_and_stays_put(truths, category):
    task = load_task(REPO / "specs" / f"{SPECS[category]}.yaml")
    robot = load_robot(task.robot)
    for seed in REST_SEEDS[category]:
        obj = load_true_object(truths[category, seed])
        with mujoco_warnings() as warned:
            model, data = _hold_start(task, robot, obj)
            _rest(category, seed, obj, model, data)
        assert not warned, f"{category} {seed}: MuJoCo warned {warned[0]!r}"  # e.g. contacts dropped


def _rest(category, seed, obj, model, data):
    """The object held still 1 s: no deeper than 0.5 mm in the scene at t = 0, never touched by the
    robot, moved < 0.5 mm and turned < 0.5° at the end."""
    body = model.body("object").id
    robot_geom = np.array([model.geom(i).name.startswith("robot/") for i in range(model.ngeom)])
    depth, touched = _object_contacts(model, data, robot_geom)
    assert depth < 0.0005, f"{category} {seed}: starts {depth * 1000:.2f} mm inside the scene"
    assert not touched, f"{category} {seed}: the robot touches the object at its start"
    p0, R0 = data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()
    assert np.allclose(p0, obj.T_world_object[:3, 3]) and np.allclose(R0, obj.T_world_object[:3, :3])
    while data.time < 1.0:
        mujoco.mj_step(model, data)
        full = data.warning[int(mujoco.mjtWarning.mjWARN_CNSTRFULL)].number
        assert not full, f"{category} {seed}: MuJoCo ran out of constraint memory at t = {data.time:.3f} s (contacts dropped)"
        assert not _object_contacts(model, data, robot_geom)[1], f"{category} {seed}: the robot reached the object"
    moved = np.linalg.norm(data.xpos[body] - p0)
    turned = np.degrees(np.arccos(np.clip((np.trace(R0.T @ data.xmat[body].reshape(3, 3)) - 1) / 2, -1, 1)))
    assert moved < 0.0005, f"{category} {seed}: moved {moved * 1000:.2f} mm at rest"
    assert turned < 0.5, f"{category} {seed}: turned {turned:.2f}° at rest"
