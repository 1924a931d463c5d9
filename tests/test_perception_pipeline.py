"""Training (tiny models, a few steps), weights round trip, perceive without ground truth, the
object file it writes, and the evaluation report."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
import torch

from kpamctl.errors import InputError
from kpamctl.object_model import load_object
from kpamctl.perception.perceive import perceive, save_object_file
from kpamctl.perception.train import train_completion, train_keypoints
from kpamctl.perception.weights import load_model, read_metadata
from kpamctl.synth import synth_dataset, synth_frame

torch.set_num_threads(1)
TINY = (4, 8, 16)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Mug datasets (4 train, 2 val samples) and tiny models trained on them for a few steps."""
    root = tmp_path_factory.mktemp("perception")
    synth_dataset("mug", "train", 4, root / "train", workers=1, progress=False)
    synth_dataset("mug", "val", 2, root / "val", workers=1, progress=False)
    log = io.StringIO()
    common = dict(val_dir=root / "val", batch_size=2, lr=5e-3, seed=0, widths=TINY, stream=log)
    kp = train_keypoints("mug", root / "train", root / "weights", epochs=3, **common)
    occ = train_completion("mug", root / "train", root / "weights", epochs=3, **common)
    return root, kp, occ, log.getvalue()


def test_tiny_training_loss_falls_and_files_are_written(trained):
    root, kp, occ, log = trained
    for res in (kp, occ):
        losses = [e["train_loss"] for e in res.history]
        assert losses[-1] < losses[0], losses
        assert res.weights.is_file() and res.metadata.is_file() and res.curve.is_file()
        assert res.weights.stat().st_size < 10 * 2**20
        assert res.onnx is not None and res.onnx == res.weights.with_suffix(".onnx") and res.onnx.is_file()
        curve = json.loads(res.curve.read_text())
        assert [e["epoch"] for e in curve["epochs"]] == list(range(1, res.epochs + 1))
        assert all(e["val"] is not None for e in curve["epochs"])
    assert "epoch 1/3" in log and "batches/s" in log and "epoch 1: train loss" in log  # progress went to the stream


def test_metadata_records_data_settings_and_validation(trained):
    root, kp, occ, _ = trained
    meta = read_metadata(root / "weights", "mug", "keypoints")
    assert meta["keypoint_names"] == ["bottom_center", "top_center", "handle_center"]
    assert meta["data"]["train"] == {"dir": str(root / "train"), "split": "train", "world": "wide", "samples": 4,
                                   "seed_min": 0, "seed_max": 3}
    assert meta["data"]["val"]["seed_min"] == 1_000_000 and meta["data"]["val"]["samples"] == 2
    assert meta["training"]["epochs_run"] == 3 and meta["training"]["seed"] == 0
    assert meta["model"]["config"]["widths"] == list(TINY) and meta["model"]["parameters"] == kp.parameters
    assert meta["input"]["grid_n"] == 32 and meta["input"]["channels"] == ["observed", "free"]
    v = meta["validation"]["metrics"]
    assert v["kp_mean_mm"] > 0 and set(v["per_keypoint"]) == set(meta["keypoint_names"])
    occ_meta = read_metadata(root / "weights", "mug", "completion")
    assert 0 < occ_meta["validation"]["metrics"]["iou"] <= 1
    assert 0.3 <= occ_meta["thresholds"]["envelope"] <= 0.7


def test_weights_round_trip(trained):
    root, kp, _, _ = trained
    model, meta = load_model(root / "weights", "mug", "keypoints")
    state = torch.load(kp.weights, weights_only=True)
    assert all(torch.equal(state[k], v) for k, v in model.state_dict().items())
    assert not model.training and meta["kind"] == "keypoints"


def test_trained_onnx_export_matches_torch(trained):
    """``train`` writes an ONNX export that runs the same network (1e-4) on the training inputs."""
    from kpamctl.perception import inference, runtime
    from kpamctl.perception.data import load_samples

    root = trained[0]
    grids = load_samples(root / "val", "mug", ("val",), progress=False).inputs
    kp, _ = load_model(root / "weights", "mug", "keypoints")
    occ, _ = load_model(root / "weights", "mug", "completion")
    with torch.inference_mode():
        want_kp = inference.predict_keypoints(kp, grids)
        want_occ = inference.predict_occupancy(occ, grids)
    got_kp = runtime.predict_keypoints(runtime.load_session(root / "weights", "mug", "keypoints")[0], grids)
    got_occ = runtime.predict_occupancy(runtime.load_session(root / "weights", "mug", "completion")[0], grids)
    for got, want in zip((*got_kp, got_occ), (*want_kp, want_occ)):
        assert got.shape == want.shape and np.abs(got - want).max() < 1e-4


def test_missing_or_mismatched_weights_and_data(tmp_path, trained):
    root = trained[0]
    with pytest.raises(InputError, match=r"kpamctl train keypoints --category shoe"):
        read_metadata(root / "weights", "shoe", "keypoints")
    with pytest.raises(InputError, match=r"kpamctl train completion --category mug"):
        read_metadata(tmp_path, "mug", "completion")
    with pytest.raises(InputError, match="split 'val' here, expected train"):
        train_keypoints("mug", root / "val", tmp_path, epochs=1, progress=False)
    with pytest.raises(InputError, match="'mug' dataset, not 'shoe'"):
        train_keypoints("shoe", root / "train", tmp_path, epochs=1, progress=False)
    with pytest.raises(InputError, match="no CUDA GPU") if not torch.cuda.is_available() else pytest.raises(InputError, match="split"):
        train_completion("mug", root / "train" if not torch.cuda.is_available() else root / "val", tmp_path,
                         epochs=1, device="cuda", progress=False)


def test_perceive_never_reads_ground_truth(tmp_path, trained, monkeypatch):
    root = trained[0]
    res = synth_frame("specs/mug_in_box.yaml", 2_000_003, tmp_path / "frame.npz")
    res.truth_path.rename(tmp_path / "elsewhere.npz")  # the truth is not where a reader would look
    opened: list[str] = []
    real_load = np.load

    def spy(file, *args, **kwargs):
        opened.append(str(file))
        return real_load(file, *args, **kwargs)

    monkeypatch.setattr(np, "load", spy)
    p = perceive(res.frame_path, "mug", weights_dir=root / "weights")
    assert not any("truth" in f or "elsewhere" in f for f in opened) and str(res.frame_path) in opened
    assert p.keypoints.shape == (3, 3) and np.isfinite(p.keypoints).all()
    assert ((p.confidence > 0) & (p.confidence < 1)).all() and (p.expected_error > 0).all()
    # the keypoints are in the world, near the object
    centre = p.observation.to_world(np.zeros(3))
    assert np.linalg.norm(p.keypoints[:, :2] - centre[:2], axis=1).max() < 0.1
    assert p.occupancy.occupancy.any() and len(p.mesh_triangles) > 0 and p.points.shape == (2048, 3)
    assert np.allclose(np.linalg.norm(p.normals, axis=1), 1.0)
    assert p.occupancy.origin[2] == pytest.approx(p.support_z - 0.006, abs=1e-9)  # layers on the table
    assert {"segment", "keypoints", "completion", "total"} <= set(p.timings_ms)

    out = save_object_file(p, tmp_path / "object.npz")
    monkeypatch.setattr(np, "load", real_load)
    obj = load_object(out)
    assert obj.category == "mug" and list(obj.keypoints) == p.keypoint_names
    assert np.allclose(np.stack(list(obj.keypoints.values())), p.keypoints)
    assert obj.confidence["top_center"] == pytest.approx(float(p.confidence[1]))
    assert np.array_equal(obj.occupancy.occupancy, p.occupancy.occupancy) and len(obj.pieces) > 0
    assert obj.mesh is not None and obj.mesh[1].shape == p.mesh_triangles.shape
    with pytest.raises(InputError, match="truth"):
        save_object_file(p, tmp_path / "x.truth.npz")


def test_perceive_refuses_truth_files_and_reports_missing_weights(tmp_path, trained):
    from kpamctl.errors import FrameError

    res = synth_frame("specs/mug_in_box.yaml", 2_000_004, tmp_path / "frame.npz")
    with pytest.raises(FrameError, match="ground-truth"):
        perceive(res.truth_path, "mug", weights_dir=trained[0] / "weights")
    with pytest.raises(InputError, match=r"run `kpamctl train keypoints --category mug"):
        perceive(res.frame_path, "mug", weights_dir=tmp_path / "none")


def test_eval_perception_report(trained):
    from kpamctl.eval.perception import eval_perception

    report = eval_perception("mug", 1, weights_dir=trained[0] / "weights", progress=False)
    assert report["seeds"] == [2_000_000, 2_000_000] and report["split"] == "test"
    assert re.fullmatch(r"category=mug kp_mean_mm=[\d.]+ iou=[\d.]+ chamfer_mm=[\d.]+ ms=[\d.]+", report["summary"])
    ours, seen, tmpl = (report["methods"][m] for m in ("kpam_sc", "observed_only", "template"))
    assert set(ours["keypoints"]["per_keypoint"]) == {"bottom_center", "top_center", "handle_center"}
    assert {"mean", "median", "p95"} == set(ours["keypoints"]["all"])
    assert seen["keypoints"] is None and tmpl["keypoints"]["all"]["mean"] > 0
    for m in (ours, seen, tmpl):
        assert 0 <= m["iou"] <= 1 and 0 <= m["iou_walls"] <= 1 and m["chamfer_mm"] > 0
    # observing is not completing: the visible surface alone covers a fraction of the envelope
    assert seen["iou"] < 0.5
