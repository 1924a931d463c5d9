"""Can the camera see where a shoe's sole ends? A probe for the shoe grasp failures.

Usage: python benchmarks/sole_line.py [--first 1000000] [--n 20]
       python benchmarks/sole_line.py --seeds 2000050 2000064 ...

Most shoe grasps that fail on the true surface have their fingertips 0–5 mm below the top of the
sole. There the sole stands 2–5 mm proud of the upper (the welt), so the pad's lower edge rests on
the sole's corner (``benchmarks/grasp_angles.py --heights``, docs/results.md). The 12.5 mm
completion cannot show that step. The depth points of the side the camera sees might.

For each seed, the shoe_on_shelf frame is synthesised and perceived (the shipped networks, the
frame alone), and :func:`kpamctl.perception.sole_line.sole_top` (the method is in its module)
estimates the sole's top from the visible side's depth points. The estimate is compared with the
true sole top: the sole thickness plus the heel drop, read from the truth file for judging only. Last line: ``seeds=… median_abs_err_mm=…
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--first", type=int, default=1_000_000)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="*", default=[])
    a = ap.parse_args()
    import grasp_angles

    from kpamctl.perception.frame import load_frame
    from kpamctl.perception.segment import segment
    from kpamctl.perception.sole_line import sole_top

    seeds = a.seeds or list(range(a.first, a.first + a.n))
    errors = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            task, per, _ = grasp_angles._perceived(seed, Path(tmp))
            frame = load_frame(Path(tmp) / f"{seed}.npz")
            seg = segment(frame, task.workspace)
            pts = seg.points_world[seg.points_world[:, 2] > seg.support_z + 0.002]
            kp = dict(zip(per.keypoint_names, per.keypoints))
            est = sole_top(pts, seg.support_z, kp["heel_bottom"], kp["toe"], frame.T_world_camera[:3, 3])
            with np.load(Path(tmp) / f"{seed}.truth.npz") as f:  # judging only, after perception
                params = json.loads(str(f["params"]))
            true = params["sole_thickness"] + params["heel_drop"]
            errors.append(est - true)
            print(f"seed={seed} sole_top_mm={true * 1000:.1f} estimate_mm={est * 1000:.1f} perceived_mm={per.sole_top * 1000:.1f}")
    e = np.abs(np.array(errors))
    print(f"seeds={len(seeds)} median_abs_err_mm={np.nanmedian(e) * 1000:.2f} within_4mm={np.mean(e < 0.004):.2f} "
          f"none_found={int(np.isnan(e).sum())}")


if __name__ == "__main__":
    main()
