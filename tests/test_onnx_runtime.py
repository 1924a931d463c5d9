"""Run-time perception on onnxruntime: the ONNX exports give the torch networks' answers (to 1e-4),
stale or missing exports are refused, and ``perceive`` runs without importing torch."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from kpamctl.errors import InputError
from kpamctl.perception import inference, runtime
from kpamctl.perception.frame import load_frame
from kpamctl.perception.observation import observe
from kpamctl.perception.onnx_export import export_weights
from kpamctl.perception.segment import segment
from kpamctl.perception.weights import KINDS, PACKAGE_WEIGHTS, load_model, onnx_path
from kpamctl.spec.validate import load_task
from tests.conftest import REPO

torch.set_num_threads(1)
TOL = 1e-4


def _grid(frame_path, category: str, workspace=None) -> np.ndarray:
    frame = load_frame(frame_path)
    seg = segment(frame, workspace)
    obs = observe(category, seg.points_world, seg.mask, frame.depth, frame.K, frame.T_world_camera, seg.support_z)
    return obs.grid[None]


@pytest.fixture(scope="module")
def real_grids(tmp_path_factory):
    """Observation grids of real network inputs: the demo mug frame and a synthetic shoe frame."""
    from kpamctl.synth import synth_frame

    shoe_spec = REPO / "specs" / "shoe_on_shelf.yaml"
    res = synth_frame(shoe_spec, 3, tmp_path_factory.mktemp("shoe") / "f.npz")
    return {"mug": _grid(REPO / "examples" / "mug_in_box.npz", "mug"),
            "shoe": _grid(res.frame_path, "shoe", load_task(shoe_spec).workspace)}


@pytest.mark.parametrize("category", ["mug", "shoe"])
def test_shipped_onnx_matches_torch_on_real_inputs(real_grids, category):
    grid = real_grids[category]
    assert grid.sum() > 100  # the object is in the grid
    # the frame and its mirror image, as one batch of two different inputs
    grids = np.concatenate([grid, grid[:, :, :, ::-1]])
    kp_torch, _ = load_model(None, category, "keypoints")
    kp_onnx, _ = runtime.load_session(None, category, "keypoints")
    with torch.inference_mode():
        pos_t, sig_t = inference.predict_keypoints(kp_torch, grids)
    pos_o, sig_o = runtime.predict_keypoints(kp_onnx, grids)
    assert pos_o.shape == pos_t.shape and pos_o.dtype == pos_t.dtype == np.float64
    assert np.abs(pos_o - pos_t).max() < TOL and np.abs(sig_o - sig_t).max() < TOL
    occ_torch, _ = load_model(None, category, "completion")
    occ_onnx, _ = runtime.load_session(None, category, "completion")
    with torch.inference_mode():
        prob_t = inference.predict_occupancy(occ_torch, grids)
    prob_o = runtime.predict_occupancy(occ_onnx, grids)
    assert prob_o.shape == prob_t.shape and prob_o.dtype == prob_t.dtype == np.float32
    assert np.abs(prob_o - prob_t).max() < TOL
    assert (prob_o[:, 1] <= prob_o[:, 0]).all() and 0.01 < prob_o[:, 0].mean() < 0.5


def _copy_weights(tmp_path, category="mug"):
    for kind in KINDS:
        for suffix in (".pt", ".json", ".onnx"):
            shutil.copy(PACKAGE_WEIGHTS / f"{category}_{kind}{suffix}", tmp_path)
    return tmp_path


def test_missing_or_stale_export_is_refused_and_export_repairs_it(tmp_path):
    d = _copy_weights(tmp_path)
    onnx_path(d, "mug", "completion").unlink()
    with pytest.raises(InputError, match=r"kpamctl export-onnx --weights"):
        runtime.load_session(d, "mug", "completion")
    # new .pt weights (a retrain by hand) make the old export stale
    state = torch.load(d / "mug_keypoints.pt", weights_only=True)
    state["score.bias"] = state["score.bias"] + 1.0
    torch.save(state, d / "mug_keypoints.pt")
    with pytest.raises(InputError, match=r"exported from other weights"):
        runtime.load_session(d, "mug", "keypoints")
    for kind in KINDS:
        export_weights(d, "mug", kind)
    session, meta = runtime.load_session(d, "mug", "keypoints")
    assert meta["kind"] == "keypoints" and session.kind == "keypoints"
    assert runtime.load_session(d, "mug", "completion")[0].kind == "completion"


def test_threads_come_from_the_environment(monkeypatch):
    monkeypatch.delenv(runtime.THREADS_ENV, raising=False)
    assert runtime.threads() == 1
    monkeypatch.setenv(runtime.THREADS_ENV, "2")
    assert runtime.threads() == 2
    for bad in ("0", "two"):
        monkeypatch.setenv(runtime.THREADS_ENV, bad)
        with pytest.raises(InputError, match=runtime.THREADS_ENV):
            runtime.threads()


def test_export_onnx_command_writes_every_export(run_cli, tmp_path):
    d = _copy_weights(tmp_path)
    for kind in KINDS:
        onnx_path(d, "mug", kind).unlink()
    res = run_cli("export-onnx", "--weights", d, "--category", "mug")
    assert res.code == 0, res.err
    assert all(onnx_path(d, "mug", k).is_file() for k in KINDS) and res.out.count("wrote") == 2
    assert run_cli("export-onnx", "--weights", d, "--category", "shoe").code == 3  # no shoe .pt there
    assert run_cli("export-onnx", "--weights", d, "--category", "teapot").code == 3


def test_perceive_does_not_import_torch():
    code = (
        "import json, sys\n"
        "from kpamctl.perception.perceive import perceive\n"
        "p = perceive(sys.argv[1], 'mug')\n"
        "print(json.dumps({'torch': 'torch' in sys.modules, 'ort': 'onnxruntime' in sys.modules,\n"
        "                  'keypoints': p.keypoints.tolist()}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(REPO / "examples" / "mug_in_box.npz")],
                         capture_output=True, text=True, timeout=300, cwd=REPO)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["ort"] and not got["torch"]
    assert np.isfinite(got["keypoints"]).all() and len(got["keypoints"]) == 3
