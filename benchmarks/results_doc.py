"""Collect ``kpamctl eval`` output folders into one Markdown table (for docs/results.md).

Usage: python benchmarks/results_doc.py EVAL_DIR [EVAL_DIR ...]

Each EVAL_DIR is a folder written by ``kpamctl eval … -o EVAL_DIR`` (its ``summary.json``). Prints
one row per task and geometry, in the paper's Table II columns, plus physics success where the
run had ``--physics``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

LABEL = {"completion": "kPAM-SC (keypoints + shape completion)", "none": "kPAM (keypoints only)",
         "template": "template registration"}


def rows(folder: Path) -> list[str]:
    data = json.loads((folder / "summary.json").read_text())
    out = []
    for g in data["geometries"]:
        r = data["rows"][g]
        phys = (f"{r.get('physics_successes', 0)}/{r['trials']} ({100 * r['physics_success_rate']:.0f}%)"
                if r.get("physics_success_rate") is not None else "–")
        kp = f"{r['kp_mean_mm']:.2f}" if r.get("kp_mean_mm") is not None else "–"
        t = f"{r['plan_median_s']:.2f}" if r.get("plan_median_s") is not None else "–"
        out.append(f"| {data['task']} | {LABEL.get(g, g)} | {r['trials']} | {r['successes']} ({100 * r['success_rate']:.0f}%) | "
                   f"{r['grasp_failures']} | {r['planning_failures']} | {r['collisions']} | {r['targets_missed']} | {phys} | {kp} | {t} |")
    return out


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    print("| task | geometry | trials | successes | grasp failures | planning failures | execution: collision | "
          "execution: target missed | physics successes | keypoint error (mm) | plan time (s, median) |")
    print("|" + "---|" * 11)
    for folder in argv:
        for line in rows(Path(folder)):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
