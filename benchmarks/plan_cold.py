"""Cold end-to-end ``kpamctl plan --rgbd``: wall time and peak RSS of fresh processes.

Usage: python benchmarks/plan_cold.py [--spec specs/mug_in_box.yaml] [--frame examples/mug_in_box.npz] [--n 5]

Each run is a new ``kpamctl plan SPEC --rgbd FRAME`` process under ``/usr/bin/time -v`` (Python
start-up, imports, loading the networks, perception, planning, timing and writing the trajectory
all count). Prints one line per run and, last, ``runs=… median_wall_s=… median_peak_rss_mb=…
max_peak_rss_mb=…``. Issue #7's bar: median wall ≤ 5 s, peak RSS ≤ 2 GB.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KPAMCTL = Path(sys.executable).parent / "kpamctl"


def _parse_wall(text: str) -> float:
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)", text)
    if not m:
        raise RuntimeError("no wall time in /usr/bin/time output")
    h, mnt, s = m.groups()
    return int(h or 0) * 3600 + int(mnt) * 60 + float(s)


def _parse_rss_mb(text: str) -> float:
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
    if not m:
        raise RuntimeError("no peak RSS in /usr/bin/time output")
    return int(m.group(1)) / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "mug_in_box.yaml"))
    ap.add_argument("--frame", default=str(ROOT / "examples" / "mug_in_box.npz"))
    ap.add_argument("--n", type=int, default=5)
    args = ap.parse_args()
    if not Path("/usr/bin/time").exists():
        print("needs /usr/bin/time (Debian package 'time')", file=sys.stderr)
        return 3
    walls, rss = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.n):
            out = Path(tmp) / f"t{i}.json"
            proc = subprocess.run(["/usr/bin/time", "-v", str(KPAMCTL), "plan", args.spec, "--rgbd", args.frame, "-o", str(out)],
                                  capture_output=True, text=True, cwd=ROOT)
            if proc.returncode != 0 or not out.is_file():
                print(f"run {i}: kpamctl plan failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
                return 1
            walls.append(_parse_wall(proc.stderr))
            rss.append(_parse_rss_mb(proc.stderr))
            print(f"run {i}: wall {walls[-1]:.2f} s, peak RSS {rss[-1]:.0f} MB")
    print(f"runs={args.n} median_wall_s={statistics.median(walls):.2f} median_peak_rss_mb={statistics.median(rss):.0f} "
          f"max_peak_rss_mb={max(rss):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
