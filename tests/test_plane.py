"""The numpy RANSAC for the table height (kpamctl.perception.plane), and that the mask path of
segmentation never imports open3d."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kpamctl.perception.plane import horizontal_plane
from kpamctl.perception.segment import MAX_TILT_COS, PLANE_DISTANCE, RANSAC_ITERATIONS, RANSAC_POINTS

KW = dict(distance=PLANE_DISTANCE, max_tilt_cos=MAX_TILT_COS, sample=RANSAC_POINTS, iterations=RANSAC_ITERATIONS)
TABLE_Z = 0.7312
ROOT = Path(__file__).resolve().parents[1]


def table_wall_blob(rng: np.random.Generator, n_table: int = 3000, n_wall: int = 5000, n_blob: int = 800) -> np.ndarray:
    """A table at z = TABLE_Z (±1 mm uniform noise), a vertical wall with more points than the
    table, an object blob on the table and a few uniform outliers."""
    table = np.column_stack([rng.uniform(0.3, 0.7, n_table), rng.uniform(-0.2, 0.2, n_table),
                             TABLE_Z + rng.uniform(-0.001, 0.001, n_table)])
    wall = np.column_stack([0.7 + rng.uniform(-0.001, 0.001, n_wall), rng.uniform(-0.2, 0.2, n_wall),
                            TABLE_Z + rng.uniform(0.0, 0.4, n_wall)])
    blob = np.array([0.5, 0.0, TABLE_Z + 0.05]) + rng.normal(0.0, 0.02, (n_blob, 3))
    outliers = rng.uniform([0.2, -0.3, TABLE_Z - 0.1], [0.8, 0.3, TABLE_Z + 0.5], (300, 3))
    pts = np.concatenate([table, wall, blob, outliers])
    return pts[rng.permutation(len(pts))]


def test_finds_the_table_under_a_larger_wall():
    pts = table_wall_blob(np.random.default_rng(1))
    z = horizontal_plane(pts, **KW)
    assert z is not None and abs(z - TABLE_Z) < 0.001


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_any_seed_finds_the_table(seed):
    z = horizontal_plane(table_wall_blob(np.random.default_rng(10 + seed)), **KW, seed=seed)
    assert z is not None and abs(z - TABLE_Z) < 0.001


def test_tilted_planes_only_give_none():
    rng = np.random.default_rng(2)
    xy = rng.uniform(-0.3, 0.3, (4000, 2))
    tilt = np.tan(np.deg2rad(30.0))
    ramp = np.column_stack([xy, 0.5 + tilt * xy[:, 0] + rng.uniform(-0.001, 0.001, len(xy))])
    wall = np.column_stack([rng.uniform(-0.001, 0.001, 3000), rng.uniform(-0.3, 0.3, (3000, 2))])
    assert horizontal_plane(ramp, **KW) is None
    assert horizontal_plane(np.concatenate([ramp, wall]), **KW) is None


def test_too_few_points_give_none():
    rng = np.random.default_rng(3)
    flat = np.column_stack([rng.uniform(-0.1, 0.1, (99, 2)), np.full(99, 0.2)])
    assert horizontal_plane(flat, **KW) is None
    assert horizontal_plane(np.zeros((0, 3)), **KW) is None
    assert horizontal_plane(np.concatenate([flat, flat[:1] + [0.01, 0.0, 0.0]]), **KW) == pytest.approx(0.2)


def test_deterministic_for_a_seed():
    pts = table_wall_blob(np.random.default_rng(4))
    assert horizontal_plane(pts, **KW, seed=7) == horizontal_plane(pts.copy(), **KW, seed=7)
    assert horizontal_plane(pts, **KW) == horizontal_plane(pts, **KW)


def test_mask_path_does_not_import_open3d():
    code = (
        "import sys\n"
        "from kpamctl.perception.frame import load_frame\n"
        "from kpamctl.perception.segment import segment\n"
        "frame = load_frame('examples/mug_in_box.npz')\n"
        "assert frame.mask is not None\n"
        "seg = segment(frame)\n"
        "assert seg.method == 'mask' and abs(seg.support_z) < 2e-3, seg.support_z\n"
        "assert 'open3d' not in sys.modules, 'open3d imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
