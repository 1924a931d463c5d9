"""A shoe's sole line from the depth points, and grasps kept off just under it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kpamctl.grasp.antipodal import SOLE_BELOW, sample_antipodal
from kpamctl.grasp.hand import Hand
from kpamctl.robot.model import RobotModel
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_grasp import VS, block_grid


@pytest.fixture(scope="module")
def shoe(tmp_path_factory):
    """Validation seed 1000003, perceived from its frame, and its true sole top (m above the table)."""
    from kpamctl.perception.perceive import perceive
    from kpamctl.synth import synth_frame

    task = load_task(REPO / "specs" / "shoe_on_shelf.yaml")
    res = synth_frame(REPO / "specs" / "shoe_on_shelf.yaml", 1_000_003, tmp_path_factory.mktemp("sole") / "f.npz")
    perception = perceive(res.frame_path, "shoe", workspace=task.workspace)
    with np.load(res.truth_path) as f:  # judging only
        params = json.loads(str(f["params"]))
    return perception, params["sole_thickness"] + params["heel_drop"]


def test_perception_finds_the_sole_top_of_a_shoe(shoe):
    from kpamctl.object_model import from_perception

    perception, true_top = shoe
    assert abs(perception.sole_top - true_top) < 0.004
    obj = from_perception(perception)
    assert obj.sole_top_z == pytest.approx(perception.support_z + perception.sole_top)


def test_the_sole_step_is_found_on_the_visible_side_only():
    from kpamctl.perception.sole_line import sole_top

    rng = np.random.default_rng(0)
    n = 20000
    along = rng.uniform(0.0, 0.2, n)
    z = rng.uniform(0.0, 0.06, n)
    out = np.where(z < 0.02, 0.045, 0.041)  # a sole 20 mm tall, 4 mm proud of the upper
    pts = np.column_stack([along, out, z])
    rear, front = np.array([0.0, 0.0, 0.0]), np.array([0.25, 0.0, 0.0])
    assert sole_top(pts, 0.0, rear, front, camera=np.array([0.1, 1.0, 0.5])) == pytest.approx(0.02, abs=0.0025)
    flat = np.column_stack([along, np.full(n, 0.045), z])  # no step: no sole line
    assert math.isnan(sole_top(flat, 0.0, rear, front, camera=np.array([0.1, 1.0, 0.5])))


def test_grasps_whose_fingertips_end_just_under_the_sole_top_rank_last():
    hand = Hand(RobotModel.builtin("iiwa14_wsg50"))
    grid = block_grid((0.04, 0.06, 0.10), vs=VS)
    plain = sample_antipodal(grid, hand, seed=0, n_samples=200)
    tip = lambda g: hand.pad_region().tip_z(g.candidate.T_world_ee)  # noqa: E731
    sole = tip(plain[0]) + SOLE_BELOW / 2  # the best plain grasp ends just under this "sole"
    kept = sample_antipodal(grid, hand, seed=0, n_samples=200, sole_top_z=sole)
    assert kept and not (-SOLE_BELOW <= tip(kept[0]) - sole <= 0.001)


def test_bundles_keep_the_sole_top():
    from kpamctl.object_model import object_from_npz, object_to_npz
    from kpamctl.object_model import ObjectModel

    grid = block_grid((0.04, 0.04, 0.04), vs=VS)
    from kpamctl.geometry.voxels import exact_pieces

    obj = ObjectModel("shoe", {"toe": np.zeros(3)}, exact_pieces(grid), occupancy=grid, sole_top_z=0.021)
    assert object_from_npz(object_to_npz(obj)).sole_top_z == pytest.approx(0.021)
