"""`kpamctl check --truth`: a plan judged against the synthetic ground truth (clearance, place
constraints for the true keypoints, the grasp on the true object)."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.eval.truth import load_truth
from kpamctl.object_model import save_object_json
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    from kpamctl.cli import main

    d = tmp_path_factory.mktemp("truth")
    frame = d / "f.npz"
    assert main(["synth", str(SPEC), "--seed", "2000003", "-o", str(frame), "--no-noise"]) == 0
    truth = d / "f.truth.npz"
    obj = d / "obj.json"
    save_object_json(load_truth(truth), obj)  # the planner alone: object model from the truth
    traj = d / "t.json"
    assert main(["plan", str(SPEC), "--object", str(obj), "-o", str(traj)]) == 0
    return d, traj, truth


def test_plan_from_the_truth_passes_the_truth_check(planned, run_cli):
    _, traj, truth = planned
    result = run_cli("check", traj, "--truth", truth)
    assert result.code == 0, result.out + result.err
    assert result.out.count("holds for the true keypoints") == 3
    assert "grasp robot/wsg_finger_left/finger_left" in result.out


def test_an_object_that_is_not_where_the_plan_thinks_fails_the_check(planned, run_cli):
    d, traj, truth = planned
    with np.load(truth) as f:
        data = {k: f[k] for k in f.files}
    data["vertices"] = data["vertices"] + [0.05, 0.0, 0.0]
    data["keypoints"] = data["keypoints"] + [0.05, 0.0, 0.0]
    moved = d / "moved.truth.npz"
    np.savez(moved, **data)
    result = run_cli("check", traj, "--truth", moved)
    assert result.code == 4
    assert "the grasp does not close on the true object" in result.err or "VIOLATED" in result.out


def test_the_true_shoe_lies_on_its_support_plane_not_a_voxel_under_it(tmp_path):
    """Test seed 2000061's sole: one ray's parity once marked a voxel under the table inside the
    shoe, so the resting shoe "collided" with the table by 2.5 mm (a false execution failure)."""
    from kpamctl.synth import synth_frame

    res = synth_frame(REPO / "specs" / "shoe_on_shelf.yaml", 2000061, tmp_path / "f.npz")
    truth = load_truth(res.truth_path)
    assert truth.occupancy.occupancy[:, :, 0].sum() == 0  # the layer just under the support plane
    assert truth.occupancy.occupancy[:, :, 1].sum() > 1000  # the sole, on it
    assert min(p.hull_vertices[:, 2].min() for p in truth.pieces) == pytest.approx(0.0, abs=1e-9)
