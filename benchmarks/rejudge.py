"""Re-judge an earlier ``kpamctl eval`` folder's plans with the current ``kpamctl check --truth``.

Usage: python benchmarks/rejudge.py EVAL_DIR [--spec SPEC] [--geometry completion]

For every trial of EVAL_DIR that produced a trajectory, the instance's truth is synthesised again
from its seed (deterministic, as ``kpamctl eval`` made it) and the trajectory judged by the same
code ``kpamctl eval`` uses now. Prints each trial whose outcome changes, then one line
``rejudged=N changed=M success_before=B success_now=A``. A judge change is measured this way on the
plans of an earlier commit, with nothing replanned. Ground truth is read for judging only.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--spec", type=Path, default=None, help="task spec (default: the one each trial names)")
    ap.add_argument("--geometry", default="completion")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from kpamctl.eval.trials import judge_trajectory
    from kpamctl.synth import synth_frame

    trials = sorted((args.folder / "trials" / args.geometry).glob("*.json"))
    if not trials:
        print(f"{args.folder}: no trials for geometry '{args.geometry}'", file=sys.stderr)
        return 3
    n = changed = before = now = 0
    with tempfile.TemporaryDirectory() as tmp:
        for path in trials:
            trial = json.loads(path.read_text())
            spec = str(args.spec or trial["config"]["spec"])
            before += trial["outcome"] == "success"
            if not trial.get("trajectory"):
                now += trial["outcome"] == "success"
                continue
            res = synth_frame(spec, int(trial["seed"]), Path(tmp) / "frame.npz")
            outcome, reason, _ = judge_trajectory(args.folder / trial["trajectory"], spec, res.truth_path)
            n += 1
            now += outcome == "success"
            if outcome != trial["outcome"]:
                changed += 1
                print(f"{trial['seed']}: {trial['outcome']} -> {outcome}: {reason}")
    print(f"rejudged={n} changed={changed} success_before={before} success_now={now}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
