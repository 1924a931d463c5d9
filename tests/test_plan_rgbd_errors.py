"""`kpamctl plan --rgbd` on frames a user can get wrong: no object, the wrong category.

Each is a clear message naming the frame, exit 3, no traceback, and no trajectory file.
"""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.category import CATEGORIES, horizontal_extent
from kpamctl.synth import synth_frame

EXAMPLE = "examples/mug_in_box.npz"


def _frame_without_object(src: str, dst, keep_mask: bool) -> None:
    """The example frame with the object's pixels pushed back to the table behind it."""
    with np.load(src) as f:
        data = {k: f[k] for k in f.files}
    obj = data["mask"] == data["instance"]
    # replace the object's depth by the depth of the nearest non-object pixel on its row
    depth = data["depth"].copy()
    for v in np.unique(np.nonzero(obj)[0]):
        row = obj[v]
        free = np.nonzero(~row)[0]
        for u in np.nonzero(row)[0]:
            depth[v, u] = depth[v, free[np.argmin(np.abs(free - u))]]
    data["depth"] = depth
    if keep_mask:
        data["mask"] = np.where(obj, 0, data["mask"]).astype(np.int32)
    else:
        data.pop("mask"), data.pop("instance")
    np.savez(dst, **data)


@pytest.mark.parametrize("keep_mask", [True, False], ids=["with-mask", "segmented-from-depth"])
def test_frame_with_no_object(tmp_path, run_cli, keep_mask):
    frame = tmp_path / "empty.npz"
    _frame_without_object(EXAMPLE, frame, keep_mask)
    out = tmp_path / "t.json"
    r = run_cli("plan", "specs/mug_in_box.yaml", "--rgbd", frame, "-o", out)
    assert r.code == 3, r.err
    assert "empty.npz" in r.err and ("no object" in r.err or "pixels" in r.err)
    assert "Traceback" not in r.err and not out.exists()


def test_wrong_category_object(tmp_path, run_cli):
    shoe = synth_frame("specs/shoe_on_shelf.yaml", 2_000_001, tmp_path / "shoe.npz").frame_path
    out = tmp_path / "t.json"
    r = run_cli("plan", "specs/mug_in_box.yaml", "--rgbd", shoe, "-o", out)
    assert r.code == 3, r.err
    assert "shoe.npz" in r.err and "right category" in r.err and "'mug'" in r.err
    assert "Traceback" not in r.err and not out.exists()
    # and a mug is not a shoe
    mug = synth_frame("specs/mug_in_box.yaml", 2_000_001, tmp_path / "mug.npz").frame_path
    r = run_cli("perceive", mug, "--category", "shoe", "-o", tmp_path / "o.npz")
    assert r.code == 3 and "right category" in r.err and not (tmp_path / "o.npz").exists()


def test_horizontal_extent_of_known_shapes():
    rng = np.random.default_rng(0)
    rect = np.column_stack([rng.uniform(-0.15, 0.15, 2000), rng.uniform(-0.04, 0.04, 2000), rng.uniform(0, 0.1, 2000)])
    c, s = np.cos(0.6), np.sin(0.6)
    rotated = rect @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    assert horizontal_extent(rotated) == pytest.approx(0.30, abs=0.01)  # the long side, whatever the yaw
    assert horizontal_extent(rect[:1]) == 0.0
    lo, hi = CATEGORIES["mug"].extent_m
    assert lo < 0.10 < hi < CATEGORIES["shoe"].extent_m[1]
