"""Camera captures (kpamctl.perception.capture): a folder of colour, 16-bit depth and mask images
with a BOP or open3d camera JSON reads as the frame it came from, plans through --rgbd, and every
malformed case is exit 3 naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from kpamctl.perception.frame import load_frame
from tests.conftest import REPO

SPEC = REPO / "specs" / "mug_in_box.yaml"


@pytest.fixture(scope="module")
def frame(mug_frame):
    return mug_frame


def _write(folder, frame, convention="bop", *, depth_scale=1.0, pose=True, mask=True, **extra):
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame.rgb).save(folder / "rgb.png")
    raw = np.round(frame.depth * 1000.0 / depth_scale).astype(np.uint16)  # BOP: mm = raw × depth_scale
    Image.fromarray(raw).save(folder / "depth.png")
    T_cw = np.linalg.inv(frame.T_world_camera)
    if convention == "bop":
        entry = {"cam_K": frame.K.reshape(-1).tolist(), "depth_scale": depth_scale}
        if pose:
            entry.update(cam_R_w2c=T_cw[:3, :3].reshape(-1).tolist(), cam_t_w2c=(T_cw[:3, 3] * 1000).tolist())
        name, data = "scene_camera.json", {"0": entry}
    else:
        w, h = frame.size
        data = {"width": w, "height": h, "intrinsic_matrix": frame.K.T.reshape(-1).tolist(), "depth_scale": 1000.0 / depth_scale}
        if pose:
            data = {"intrinsic": data, "extrinsic": T_cw.T.reshape(-1).tolist(), "depth_scale": 1000.0 / depth_scale}
        entry, name = data, "camera.json"
    if mask and frame.mask is not None:
        Image.fromarray(frame.mask.astype(np.uint8)).save(folder / "mask.png")
        entry["instance"] = int(frame.instance)
    entry.update(extra)
    (folder / name).write_text(json.dumps(data))
    return folder


@pytest.mark.parametrize("convention", ["bop", "open3d"])
def test_a_capture_folder_reads_as_the_frame_it_came_from(frame, tmp_path, convention):
    got = load_frame(_write(tmp_path / "c", frame, convention))
    np.testing.assert_array_equal(got.rgb, frame.rgb)
    np.testing.assert_allclose(got.depth, frame.depth, atol=0.0006)  # 1 mm steps
    np.testing.assert_allclose(got.K, frame.K, atol=1e-9)
    np.testing.assert_allclose(got.T_world_camera, frame.T_world_camera, atol=1e-9)
    if frame.mask is not None:
        assert got.instance == frame.instance and (got.mask == frame.mask).all()


def test_frame_import_writes_a_frame_and_plan_takes_the_folder(frame, tmp_path, run_cli):
    cap = _write(tmp_path / "c", frame, "bop", depth_scale=0.5)  # raw in half-millimetres
    result = run_cli("frame", "import", cap, "-o", tmp_path / "f.npz")
    assert result.code == 0, result.err
    np.testing.assert_allclose(load_frame(tmp_path / "f.npz").depth, frame.depth, atol=0.0003)
    result = run_cli("perceive", cap, "--category", "mug", "--spec", SPEC, "-o", tmp_path / "obj.npz")
    assert result.code == 0, result.err


@pytest.mark.parametrize("case, field", [
    ("no_intrinsics", "cam_K"),
    ("depth_8bit", "depth"),
    ("wrong_unit", "depth_scale"),
    ("size", "depth"),
    ("no_pose", "T_world_camera"),
    ("two_images", "image id"),
    ("no_camera", "camera"),
])
def test_malformed_captures_are_exit_3_naming_the_field(frame, tmp_path, run_cli, case, field):
    cap = _write(tmp_path / "c", frame, "bop", pose=case != "no_pose")
    cam = cap / "scene_camera.json"
    data = json.loads(cam.read_text())
    if case == "no_intrinsics":
        del data["0"]["cam_K"]
    elif case == "depth_8bit":
        Image.fromarray((frame.depth * 100).astype(np.uint8)).save(cap / "depth.png")
    elif case == "wrong_unit":
        data["0"]["depth_scale"] = 1000.0  # says metres per raw unit where the raw are millimetres
    elif case == "size":
        Image.fromarray(frame.rgb[:-2]).save(cap / "rgb.png")
    elif case == "two_images":
        data["1"] = data["0"]
    elif case == "no_camera":
        cam.unlink()
    if cam.exists():
        cam.write_text(json.dumps(data))
    result = run_cli("frame", "import", cap, "-o", tmp_path / "f.npz")
    assert result.code == 3, result.err
    assert f"'{field}'" in result.err or field in result.err, result.err
    assert "Traceback" not in result.err and not (tmp_path / "f.npz").exists()
