"""Campaign throughput on each executor: trials per second with 1 and 2 workers, in one run.

Usage: python benchmarks/scale_bench.py [--spec specs/mug_in_box.yaml] [--n 8] [--workers 1 2] [--backends process ray]

For each backend and worker count, a fresh ``kpamctl eval SPEC --instances N --no-pages`` campaign
(kinematic judge, the same test seeds) runs in a new output folder; its wall time includes
starting the workers (and, for Ray, the local Ray instance). Prints one line per run, the last
``backend=… workers=… trials_per_s=… speedup=…`` for the last configuration (speedup: over the
same backend's 1-worker rate). Issue #23's bar: speedup ≥ 1.7 with 2 workers.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KPAMCTL = Path(sys.executable).parent / "kpamctl"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default=str(ROOT / "specs" / "mug_in_box.yaml"))
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--backends", nargs="+", default=["process", "ray"])
    args = ap.parse_args()
    lines = []
    for backend in args.backends:
        base = None
        for w in args.workers:
            with tempfile.TemporaryDirectory() as tmp:
                t = time.perf_counter()
                subprocess.run([str(KPAMCTL), "eval", args.spec, "--instances", str(args.n), "--no-pages", "--workers", str(w),
                                "--executor", backend, "-o", f"{tmp}/e"], check=True, capture_output=True)
                rate = args.n / (time.perf_counter() - t)
            base = rate if base is None else base
            line = f"backend={backend} workers={w} trials_per_s={rate:.3f} speedup={rate / base:.2f}"
            lines.append(line)
            print(line, flush=True)


if __name__ == "__main__":
    main()
