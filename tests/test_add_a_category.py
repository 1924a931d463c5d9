"""docs/tutorial-add-a-category.md, followed with the toy category ``can`` (tests/toy/can.py): a
record, a generator, a spec and trained weights are all a new category needs; no kpamctl module
names it."""

from __future__ import annotations

import dataclasses
from importlib.metadata import EntryPoint

import numpy as np
import pytest

import kpamctl.category as category_module
from kpamctl.category import CATEGORIES, Category, register_category
from tests.conftest import REPO
from tests.toy.can import CATEGORY

SPEC = REPO / "tests" / "toy" / "can_in_box.yaml"


@pytest.fixture(scope="module")
def can_category():
    register_category(CATEGORY)
    yield CATEGORY
    CATEGORIES.pop("can", None)


@pytest.fixture(scope="module")
def trained(can_category, tmp_path_factory):
    """The tutorial's steps 3-5: datasets, both networks (one epoch: the figures are not the point)."""
    from kpamctl.perception.train import train_completion, train_keypoints
    from kpamctl.synth.dataset import synth_dataset

    root = tmp_path_factory.mktemp("can")
    for split, n in (("train", 16), ("val", 4)):
        synth_dataset("can", split, n, root / split, workers=1, progress=False)  # the record's default_spec
    weights = root / "weights"
    for train in (train_keypoints, train_completion):
        train("can", root / "train", weights, val_dir=root / "val", epochs=1, progress=False)
    register_category(dataclasses.replace(CATEGORY, weights_dir=str(weights)), replace=True)
    yield root
    register_category(CATEGORY, replace=True)


def test_a_spec_of_the_new_category_validates(can_category, run_cli):
    result = run_cli("validate", SPEC)
    assert result.code == 0, result.err
    # its keypoints are the record's: a spec naming another is refused with the known ones
    bad = SPEC.read_text().replace("keypoints: [bottom_center, top_center]", "keypoints: [bottom_center, spout]")
    path = SPEC.parent / "_bad_can.yaml"
    try:
        path.write_text(bad)
        result = run_cli("validate", path)
    finally:
        path.unlink()
    assert result.code == 3 and "spout" in result.err and "top_center" in result.err


def test_the_generator_renders_frames_and_samples_of_the_new_category(trained, run_cli, tmp_path):
    import json

    manifest = json.loads((trained / "train" / "dataset.json").read_text())
    assert manifest["category"] == "can" and manifest["keypoints"] == ["bottom_center", "top_center"]
    assert manifest["spec"] == str(SPEC.resolve())
    with np.load(sorted((trained / "train").glob("train_*.npz"))[0]) as s:
        assert [str(k) for k in s["keypoint_names"]] == ["bottom_center", "top_center"]
        assert s["occupancy"].any()
    result = run_cli("synth", SPEC, "--seed", "3", "-o", tmp_path / "frame.npz")
    assert result.code == 0, result.err
    assert "can seed 3" in result.out


def test_trained_weights_are_found_from_the_record_and_perception_runs(trained, tmp_path, run_cli):
    from kpamctl.perception.perceive import perceive
    from kpamctl.perception.weights import read_metadata
    from kpamctl.spec.validate import load_task

    meta = read_metadata(None, "can", "keypoints")  # the record's weights_dir, not the package's
    assert meta["keypoint_names"] == ["bottom_center", "top_center"]
    assert run_cli("synth", SPEC, "--seed", "4", "-o", tmp_path / "frame.npz").code == 0
    p = perceive(tmp_path / "frame.npz", "can", workspace=load_task(SPEC).workspace)
    assert p.keypoint_names == ["bottom_center", "top_center"] and p.keypoints.shape == (2, 3)
    assert np.isfinite(p.keypoints).all()


def test_the_planner_plans_the_new_category_from_its_record(trained, tmp_path, run_cli):
    """The true can (from the frame's truth file) placed in the box: the grasp strategy (across
    the body: the record asks for no rim grasps) and the mass come from the record."""
    from kpamctl.eval.truth import load_truth
    from kpamctl.plan.planner import plan
    from kpamctl.spec.validate import load_task

    assert run_cli("synth", SPEC, "--seed", "5", "-o", tmp_path / "frame.npz").code == 0
    result = plan(load_task(SPEC), load_truth(tmp_path / "frame.truth.npz"))
    assert result.report.status == "success", result.report.message


def test_an_entry_point_registers_a_category_and_a_broken_one_is_reported(monkeypatch, run_cli):
    good = EntryPoint("can", "tests.toy.can:CATEGORY", category_module.ENTRY_POINT_GROUP)
    broken = EntryPoint("bottle", "tests.toy.can:make_can", category_module.ENTRY_POINT_GROUP)
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: [good, broken])
    monkeypatch.setattr(category_module, "PLUGIN_ERRORS", [])
    monkeypatch.delitem(CATEGORIES, "can", raising=False)
    try:
        category_module._load_entry_points()
        assert CATEGORIES["can"] is CATEGORY
        assert len(category_module.PLUGIN_ERRORS) == 1 and "'bottle'" in category_module.PLUGIN_ERRORS[0]
        assert "not a kpamctl.category.Category" in category_module.PLUGIN_ERRORS[0]
        result = run_cli("--version")
        assert result.code == 0 and "warning: category entry point 'bottle'" in result.err
    finally:
        CATEGORIES.pop("can", None)


@pytest.mark.parametrize("change, problem", [
    ({"name": "my can"}, "not an identifier"),
    ({"keypoints": {}}, "names no keypoints"),
    ({"extent_m": (0.2, 0.1)}, "extent_m"),
    ({"rim_avoid": "handle_center"}, "rim_avoid 'handle_center' is not one of its keypoints"),
    ({"generator": "tests.toy.can.make_can"}, "module:function"),
])
def test_a_malformed_record_is_refused_naming_the_field(change, problem):
    with pytest.raises(ValueError, match=problem):
        register_category(dataclasses.replace(CATEGORY, **change))


def test_a_second_category_of_an_existing_name_is_refused():
    with pytest.raises(ValueError, match="'mug' exists"):
        register_category(Category(name="mug", keypoints={"a": "b"}, description=""))
