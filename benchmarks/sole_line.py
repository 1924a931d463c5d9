"""Can the camera see where a shoe's sole ends? A probe for the shoe grasp failures.

Usage: python benchmarks/sole_line.py [--first 1000000] [--n 20]
       python benchmarks/sole_line.py --seeds 2000050 2000064 ...

Most shoe grasps that fail on the true surface have their fingertips 0–5 mm below the top of the
sole. There the sole stands 2–5 mm proud of the upper (the welt), so the pad's lower edge rests on
the sole's corner (``benchmarks/grasp_angles.py --heights``, docs/results.md). The 12.5 mm
completion cannot show that step. The depth points of the side the camera sees might.

For each seed, the shoe_on_shelf frame is synthesised and perceived (the shipped networks, the
frame alone). The visible side's depth points are cut into 1 cm slices across the shoe, 2–12 cm
from the perceived heel along the perceived heel → toe axis. In each slice the side's outward
extent (90th percentile) is taken per 2 mm of height. The sole's top is the highest height above
8 mm from which the extent falls by at least 1.5 mm within the next 4 mm. The estimate is the
median over the slices, and it is compared with the true sole top: the sole thickness plus the
heel drop, read from the truth file for judging only. Last line: ``seeds=… median_abs_err_mm=…
within_4mm=…``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

BIN = 0.002
"""m: height bins of the side's extent."""
STEP = 0.0015
"""m: the least inward step that counts as the sole's top."""
ABOVE = 0.004
"""m: the step must come within this height above the bin."""
LOWEST = 0.008
"""m: soles are thicker than this; lower steps are the table's edge of the scan."""


def sole_top_from_depth(points: np.ndarray, support_z: float, heel: np.ndarray, toe: np.ndarray,
                        camera: np.ndarray) -> tuple[float, int]:
    """Estimated height (m above the support) of the sole's top on the visible side, and the number
    of slices that found it (NaN, 0 when none did). ``points``: the object's depth points (world, m);
    ``heel``, ``toe``: perceived keypoints; ``camera``: the camera position."""
    ax = toe - heel
    ax[2] = 0.0
    ax /= np.linalg.norm(ax)
    lat = np.cross([0.0, 0.0, 1.0], ax)
    side = 1.0 if (camera - heel) @ lat > 0 else -1.0  # the side the camera sees
    along, out, z = (points - heel) @ ax, side * ((points - heel) @ lat), points[:, 2] - support_z
    bins = np.arange(0.0, 0.06, BIN)
    found = []
    for s0 in np.arange(0.02, 0.12, 0.01):
        m = np.abs(along - s0) < 0.005
        if m.sum() < 30:
            continue
        ext = np.full(len(bins), np.nan)
        for i, b in enumerate(bins):
            sel = m & (z >= b) & (z < b + BIN)
            if sel.sum() >= 3:
                ext[i] = np.percentile(out[sel], 90)
        k = int(round(ABOVE / BIN))
        for i in range(len(bins) - k - 1):
            nxt = ext[i + 1:i + 1 + k]
            if np.isnan(ext[i]) or np.all(np.isnan(nxt)) or bins[i] <= LOWEST:
                continue
            if ext[i] - np.nanmax(nxt) >= STEP:
                found.append(bins[i] + BIN)
                break
    return (float(np.median(found)), len(found)) if found else (float("nan"), 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--first", type=int, default=1_000_000)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="*", default=[])
    a = ap.parse_args()
    import grasp_angles

    from kpamctl.perception.frame import load_frame
    from kpamctl.perception.segment import segment

    seeds = a.seeds or list(range(a.first, a.first + a.n))
    errors = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            task, per, _ = grasp_angles._perceived(seed, Path(tmp))
            frame = load_frame(Path(tmp) / f"{seed}.npz")
            seg = segment(frame, task.workspace)
            pts = seg.points_world[seg.points_world[:, 2] > seg.support_z + 0.002]
            kp = dict(zip(per.keypoint_names, per.keypoints))
            est, slices = sole_top_from_depth(pts, seg.support_z, kp["heel_bottom"].copy(), kp["toe"].copy(),
                                              frame.T_world_camera[:3, 3])
            with np.load(Path(tmp) / f"{seed}.truth.npz") as f:  # judging only, after perception
                params = json.loads(str(f["params"]))
            true = params["sole_thickness"] + params["heel_drop"]
            errors.append(est - true)
            print(f"seed={seed} sole_top_mm={true * 1000:.1f} estimate_mm={est * 1000:.1f} slices={slices}")
    e = np.abs(np.array(errors))
    print(f"seeds={len(seeds)} median_abs_err_mm={np.nanmedian(e) * 1000:.2f} within_4mm={np.mean(e < 0.004):.2f} "
          f"none_found={int(np.isnan(e).sum())}")


if __name__ == "__main__":
    main()
