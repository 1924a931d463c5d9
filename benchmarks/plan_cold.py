"""Cold end-to-end ``kpamctl plan --rgbd``: wall time and peak RSS of fresh processes.

Usage: python benchmarks/plan_cold.py [--spec specs/mug_in_box.yaml] [--frame examples/mug_in_box.npz] [--n 5]
                                      [--repo DIR ...]

Each run is a new ``kpamctl plan SPEC --rgbd FRAME`` process under ``/usr/bin/time -v`` (Python
start-up, imports, loading the networks, perception, planning, timing and writing the trajectory
all count). The kpamctl run is the checkout this script lives in (this interpreter with it first
on ``PYTHONPATH``, as the console script would run it), or each ``--repo DIR`` checkout: with
several, runs alternate between them (A B A B …) so that a loaded machine weighs on each alike.
Prints one line per run and, last, ``runs=… median_wall_s=… median_peak_rss_mb=…
max_peak_rss_mb=…`` (with several repos, one such line per repo, ``repo=DIR`` first).
Issue #7's bar: median wall ≤ 5 s, peak RSS ≤ 2 GB; issue #24's: ≤ 2.0 s, ≤ 600 MB.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: What the ``kpamctl`` console script runs.
ENTRY = "import sys; sys.argv[0] = 'kpamctl'; from kpamctl.cli import run; run()"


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


def _run_once(repo: Path, spec: str, frame: str, out: Path) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one cold ``kpamctl plan SPEC --rgbd FRAME`` of ``repo``'s code."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(repo), *filter(None, [os.environ.get("PYTHONPATH")])])}
    cmd = ["/usr/bin/time", "-v", sys.executable, "-c", ENTRY, "plan", spec, "--rgbd", frame, "-o", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=repo, env=env)
    if proc.returncode != 0 or not out.is_file():
        raise RuntimeError(f"{repo}: kpamctl plan failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    return _parse_wall(proc.stderr), _parse_rss_mb(proc.stderr)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "mug_in_box.yaml"))
    ap.add_argument("--frame", default=str(ROOT / "examples" / "mug_in_box.npz"))
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--repo", type=Path, action="append", help="A kpamctl checkout to run (repeat to compare; default: this one).")
    args = ap.parse_args()
    if not Path("/usr/bin/time").exists():
        print("needs /usr/bin/time (Debian package 'time')", file=sys.stderr)
        return 3
    repos = [r.resolve() for r in args.repo] if args.repo else [ROOT]
    spec, frame = str(Path(args.spec).resolve()), str(Path(args.frame).resolve())
    walls: dict[Path, list[float]] = {r: [] for r in repos}
    rss: dict[Path, list[float]] = {r: [] for r in repos}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.n):
            for repo in repos:
                try:
                    w, m = _run_once(repo, spec, frame, Path(tmp) / f"t{i}.json")
                except RuntimeError as exc:
                    print(f"run {i}: {exc}", file=sys.stderr)
                    return 1
                walls[repo].append(w)
                rss[repo].append(m)
                print(f"run {i}: {'' if len(repos) == 1 else f'{repo}: '}wall {w:.2f} s, peak RSS {m:.0f} MB")
    for repo in repos:
        print(("" if len(repos) == 1 else f"repo={repo} ")
              + f"runs={args.n} median_wall_s={statistics.median(walls[repo]):.2f} median_peak_rss_mb={statistics.median(rss[repo]):.0f} "
              f"max_peak_rss_mb={max(rss[repo]):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
