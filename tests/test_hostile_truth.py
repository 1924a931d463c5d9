"""Truth files as a judge meets them broken: every array checked where it enters, exit 3 naming it."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from kpamctl.errors import InputError
from kpamctl.eval.truth import load_truth
from kpamctl.truth_file import read_truth_file
from tests.conftest import REPO

TRUTH = REPO / "examples" / "mug_in_box.truth.npz"


def _arrays() -> dict:
    with np.load(TRUTH, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _write(tmp_path, arrays: dict):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path = tmp_path / "x.truth.npz"
    path.write_bytes(buf.getvalue())
    return path


def _rigid_broken(a):
    T = a["T_world_object"].copy()
    T[:3, :3] *= 2.0
    return T


CASES = {
    "vertices NaN": (lambda a: {**a, "vertices": np.where(np.arange(len(a["vertices"]))[:, None] == 3, np.nan, a["vertices"])}, "'vertices'", "NaN"),
    "vertices empty": (lambda a: {**a, "vertices": np.zeros((0, 3))}, "'vertices'", "at least 4"),
    "vertices N×2": (lambda a: {**a, "vertices": a["vertices"][:, :2]}, "'vertices'", "N×3"),
    "vertices far away": (lambda a: {**a, "vertices": a["vertices"] * 1e6}, "'vertices'", "beyond"),
    "triangles out of range": (lambda a: {**a, "triangles": a["triangles"] + len(a["vertices"])}, "'triangles'", "outside"),
    "triangles float": (lambda a: {**a, "triangles": a["triangles"].astype(float)}, "'triangles'", "integer"),
    "keypoint_names empty": (lambda a: {**a, "keypoint_names": np.array([], dtype=str)}, "'keypoint_names'", "non-empty"),
    "keypoint missing": (lambda a: {**a, "keypoint_names": a["keypoint_names"][:-1], "keypoints": a["keypoints"][:-1]}, "'keypoint_names'", "lacks"),
    "keypoints rows": (lambda a: {**a, "keypoints": a["keypoints"][:-1]}, "'keypoints'", "rows"),
    "category unknown": (lambda a: {**a, "category": np.array("teapot")}, "'category'", "mug"),
    "support NaN": (lambda a: {**a, "support_z": np.array(np.nan)}, "'support_z'", "finite"),
    "support above": (lambda a: {**a, "support_z": np.array(5.0)}, "'support_z'", "above"),
    "pose not rigid": (lambda a: {**a, "T_world_object": _rigid_broken(a)}, "'T_world_object'", "rigid"),
    "spread over 10 m": (lambda a: {**a, "vertices": np.vstack([a["vertices"], [[10.0, 10.0, 10.0]]])}, "voxels", "more than"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_broken_truth_file_is_refused_naming_the_array(case, tmp_path):
    change, field, words = CASES[case]
    path = _write(tmp_path, change(_arrays()))
    with pytest.raises(InputError) as exc:
        load_truth(path)
    assert str(path) in str(exc.value)
    assert field in str(exc.value) and words in str(exc.value)


def test_the_shipped_truth_file_reads():
    truth = read_truth_file(TRUTH, require_pose=True)
    assert truth.category == "mug"
    assert truth.triangles.max() < len(truth.vertices)
    assert np.isfinite(truth.support_z)


def test_check_truth_with_a_broken_truth_file_is_exit_3(run_cli, tmp_path):
    from tests.test_viz import planned_trajectory

    traj = tmp_path / "t.json"
    traj.write_text(json.dumps(planned_trajectory().to_dict()))
    path = _write(tmp_path, CASES["triangles out of range"][0](_arrays()))
    result = run_cli("check", traj, "--truth", path)
    assert result.code == 3
    assert "'triangles'" in result.err and "internal error" not in result.err


def test_a_truth_array_whose_header_lies_is_refused_unread(tmp_path):
    import zipfile

    path = tmp_path / "lie.truth.npz"
    with zipfile.ZipFile(path, "w") as zf:
        for key, value in _arrays().items():
            if key != "vertices":
                buf = io.BytesIO()
                np.save(buf, value)
                zf.writestr(f"{key}.npy", buf.getvalue())
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10 ** 10, 3)})
        zf.writestr("vertices.npy", buf.getvalue())
    with pytest.raises(InputError, match=r"'vertices' declares shape \(10000000000, 3\)"):
        read_truth_file(path)
