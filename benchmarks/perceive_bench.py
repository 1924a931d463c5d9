"""Perception time per frame and per stage, warm (networks loaded), for one or several checkouts.

Usage: python benchmarks/perceive_bench.py [--spec specs/mug_in_box.yaml] [--frames 10] [--rounds 3]
                                           [--repo DIR ...]

Renders ``--frames`` synthetic frames of SPEC's scene (test seeds 2 000 000 + i), then, ``--rounds``
times, runs each checkout (default: the one this script lives in) in a fresh process that loads
the networks on a first, untimed frame and perceives every frame once; with several checkouts the
processes alternate (A B A B …) so a loaded machine weighs on each alike. ``perceive``'s own
``timings_ms`` are collected (``total`` excludes loading the networks, as eval-perception's ``ms``).
Prints, per checkout, the median of each stage over all frames and rounds, and last
``repo=… frames=… median_total_ms=… p90_total_ms=…`` lines.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEED0 = 2_000_000

WORKER = r"""
import json, sys
from kpamctl.perception.perceive import perceive
from kpamctl.spec.validate import load_task
task = load_task(sys.argv[1])
frames = sys.argv[2:]
perceive(frames[0], task.category, workspace=task.workspace)  # loads the networks
for f in frames:
    p = perceive(f, task.category, workspace=task.workspace)
    print(json.dumps(p.timings_ms))
"""


def _round(repo: Path, spec: str, frames: list[str]) -> list[dict[str, float]]:
    env = {**os.environ, "PYTHONPATH": str(repo)}
    proc = subprocess.run([sys.executable, "-c", WORKER, spec, *frames], capture_output=True, text=True, cwd=repo, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"{repo}: perceive failed: {proc.stderr.strip().splitlines()[-1:]}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "mug_in_box.yaml"))
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repo", type=Path, action="append", help="A kpamctl checkout to run (repeat to compare; default: this one).")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from kpamctl.synth import synth_frame

    repos = [r.resolve() for r in args.repo] if args.repo else [ROOT]
    spec = str(Path(args.spec).resolve())
    rows: dict[Path, list[dict[str, float]]] = {r: [] for r in repos}
    with tempfile.TemporaryDirectory() as tmp:
        frames = [str(synth_frame(spec, SEED0 + i, Path(tmp) / f"{i}.npz").frame_path) for i in range(args.frames)]
        for _ in range(args.rounds):
            for repo in repos:
                rows[repo] += _round(repo, spec, frames)
    for repo in repos:
        stages = list(rows[repo][0])
        med = {s: statistics.median(r[s] for r in rows[repo] if s in r) for s in stages}
        print(f"{repo}: " + " ".join(f"{s}={v:.1f}" for s, v in med.items()))
    for repo in repos:
        total = [r["total"] for r in rows[repo]]
        print(f"repo={repo} frames={len(total)} median_total_ms={statistics.median(total):.1f} "
              f"p90_total_ms={float(np.percentile(total, 90)):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
