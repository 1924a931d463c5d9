"""What a ``kpamctl`` command imports, and at what cost: ``python -X importtime`` summed per package.

Usage: python benchmarks/import_profile.py [--n 3] [--top 15] [--repo DIR ...] -- KPAMCTL ARGS...

Runs ``kpamctl ARGS`` ``--n`` times in fresh interpreters under ``-X importtime`` for each checkout
(default: the one this script lives in; with several ``--repo``, the runs alternate A B A B …),
in the checkout's folder (relative paths in ARGS are its own; ``{tmp}`` stands for a scratch folder),
attributes every module's own ("self") import time to its top-level package, and prints per
checkout the median over the runs of each package's total (ms) for the ``--top`` costliest, then
``repo=… runs=… median_import_ms=… modules=…``: the sum of the outermost imports' cumulative times
(everything imported, wherever from), and how many modules were imported. ``-X importtime``
itself slows imports by some 20–40 %: compare figures from this script with each other only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ENTRY = "import sys; sys.argv[0] = 'kpamctl'; from kpamctl.cli import run; run()"


def parse(report: str) -> tuple[dict[str, float], float, int]:
    """(package → summed self ms, summed outermost cumulative ms, module count) of a ``-X importtime`` report."""
    per: dict[str, float] = defaultdict(float)
    outer, count = 0.0, 0
    for line in report.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        depth = (len(name) - len(name.lstrip())) // 2
        per[name.strip().split(".")[0]] += int(self_us) / 1000.0
        outer += int(cum_us) / 1000.0 if depth == 0 else 0.0
        count += 1
    return dict(per), outer, count


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--repo", type=Path, action="append", help="A kpamctl checkout (repeat to compare; default: this one).")
    ap.add_argument("args", nargs=argparse.REMAINDER, help="-- then the kpamctl arguments")
    opts = ap.parse_args()
    args = opts.args[1:] if opts.args[:1] == ["--"] else opts.args
    if not args:
        ap.error("give the kpamctl arguments after --")
    repos = [r.resolve() for r in opts.repo] if opts.repo else [ROOT]
    runs: dict[Path, list[tuple[dict[str, float], float, int]]] = {r: [] for r in repos}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(opts.n):
            for repo in repos:
                env = {**os.environ, "PYTHONPATH": str(repo)}
                # run in the checkout (``-c`` puts the working folder first on sys.path): relative
                # paths in ARGS are the checkout's; ``{tmp}`` in ARGS is a scratch folder for outputs
                cmd = [sys.executable, "-X", "importtime", "-c", ENTRY, *[a.replace("{tmp}", tmp) for a in args]]
                proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=repo)
                if proc.returncode != 0:
                    tail = [ln for ln in proc.stderr.splitlines() if not ln.startswith("import time:")][-1:]
                    print(f"{repo}: kpamctl {' '.join(args)} failed (exit {proc.returncode}): {tail}", file=sys.stderr)
                    return 1
                runs[repo].append(parse(proc.stderr))
    for repo in repos:
        names = {p for per, _, _ in runs[repo] for p in per}
        med = {p: statistics.median(per.get(p, 0.0) for per, _, _ in runs[repo]) for p in names}
        top = sorted(med.items(), key=lambda kv: -kv[1])[:opts.top]
        print(f"{repo}: " + ", ".join(f"{p} {ms:.0f}" for p, ms in top))
    for repo in repos:
        print(f"repo={repo} runs={opts.n} median_import_ms={statistics.median(o for _, o, _ in runs[repo]):.0f} "
              f"modules={int(statistics.median(c for _, _, c in runs[repo]))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
