"""Planner CPU time per instance, for comparisons on a shared machine (docs/performance.md, "The planner").

Usage: PYTHONPATH=CHECKOUT python benchmarks/plan_cpu.py [--task mug_in_box] [--n 15]

The planner's clock is pointed at this process's CPU clock before kpamctl is imported, so its
report's split (compile, ik, sqp, timing, hold) and its time limit read CPU seconds, which other
jobs on the machine do not inflate. The instances are plan_bench's (seed offset 0). Prints one
JSON list, one entry per instance: ``t`` (CPU s of the whole plan), ``ok`` (a trajectory came
back; the dense re-check is plan_bench's), and the split. Run two checkouts alternately in one
shell loop and compare medians.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

time.perf_counter = time.process_time  # before kpamctl is imported: its clocks read CPU time

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from plan_bench import truth_object  # noqa: E402

from kpamctl.errors import PreflightError  # noqa: E402
from kpamctl.plan.planner import plan  # noqa: E402
from kpamctl.spec.validate import load_task  # noqa: E402
from kpamctl.synth.splits import split_seeds  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="mug_in_box")
    parser.add_argument("--n", type=int, default=15)
    args = parser.parse_args()
    task = load_task(ROOT / "specs" / f"{args.task}.yaml")
    rng = np.random.default_rng(0)
    objs = [truth_object(task, task.category, s, rng) for s in split_seeds("test", args.n, 0)]
    out = []
    for obj in objs:
        t = time.process_time()
        try:
            result = plan(task, obj)
            split, ok = dict(result.report.times), result.trajectory is not None
        except PreflightError:
            split, ok = {}, False
        out.append({"t": round(time.process_time() - t, 4), "ok": ok, **{k: round(v, 4) for k, v in split.items()}})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
