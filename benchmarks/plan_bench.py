"""Planner alone on random synthetic instances: success rate and planning time.

Usage: python benchmarks/plan_bench.py [--task mug_in_box] [--n 100] [--seed-offset 0] [--world classic]

Each instance is a procedural object from the synthetic world's *test* seed range (the *classic*
world unless ``--world wide``: the planner's speed figures, docs/performance.md and issue #24's
bars, are measured on that fixed reference set; the wide world's mugs are harder), placed on the
table at a random position and yaw inside the spec's workspace. To isolate the planner, the object
file is built from the synthetic ground truth (its solid occupancy at 32³ and its true keypoints) —
the product path never does this; perception provides the object there.

Success: the plan exists, the dense re-check (``kpamctl check``'s) passes, and every place
constraint holds within its tolerance for the carried keypoints and geometry. Prints one line per
instance, the time split, and as its last line
``task=… n=… success=… median_s=… p90_s=… worst_timing_ratio=…`` (the timing check's worst
velocity or acceleration ratio to its limit over every joint of every plan; ≤ 1 holds them all).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from kpamctl.eval.dense_check import dense_check  # noqa: E402
from kpamctl.eval.place_check import place_results  # noqa: E402
from kpamctl.geometry.bodies import bodies_from_pieces  # noqa: E402
from kpamctl.geometry.distance import CollisionWorld  # noqa: E402
from kpamctl.geometry.scene_bodies import scene_bodies  # noqa: E402
from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces  # noqa: E402
from kpamctl.object_model import ObjectModel  # noqa: E402
from kpamctl.errors import PreflightError  # noqa: E402
from kpamctl.plan.planner import PlanReport, PlanResult, plan  # noqa: E402
from kpamctl.robot.model import load_robot  # noqa: E402
from kpamctl.spec.validate import load_task  # noqa: E402
from kpamctl.synth.instance import WORLDS, make_instance, solid_occupancy  # noqa: E402
from kpamctl.synth.splits import split_seeds  # noqa: E402
from kpamctl.transforms import make_transform, rotation_rpy  # noqa: E402

GRID = 32


def truth_object(task, category: str, seed: int, rng: np.random.Generator, world: str = "classic") -> ObjectModel:
    """An instance of ``world`` on the table in the workspace, as an object model built from ground truth."""
    inst = make_instance(category, seed, world)
    lo, hi = task.workspace
    margin = 0.02
    xy = rng.uniform(lo[:2] + margin, hi[:2] - margin)
    yaw = rng.uniform(-np.pi, np.pi)
    T = make_transform(rotation_rpy([0.0, 0.0, yaw]), [xy[0], xy[1], 0.0])  # table top at z = 0
    verts = inst.mesh.vertices @ T[:3, :3].T + T[:3, 3]
    vlo, vhi = verts.min(axis=0), verts.max(axis=0)
    size = float((vhi - vlo).max()) / (GRID - 2)
    origin = (vlo + vhi) / 2 - size * GRID / 2
    origin[2] = -size  # voxel boundaries on the table plane: the bottom layer starts at z = 0
    occ = solid_occupancy(inst, origin, size, GRID, T_object_grid=np.linalg.inv(T), supersample=1)
    grid = OccupancyGrid(occ, origin, size)
    keypoints = {k: T[:3, :3] @ v + T[:3, 3] for k, v in inst.keypoints.items()}
    pieces = exact_pieces(grid)
    return ObjectModel(category, keypoints, pieces, occupancy=grid, source=f"{category} seed {seed}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="mug_in_box")
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--seed-offset", type=int, default=0)
    parser.add_argument("--world", choices=WORLDS, default="classic")
    args = parser.parse_args()

    task = load_task(ROOT / "specs" / f"{args.task}.yaml")
    robot = load_robot(task.robot)
    world = CollisionWorld(robot, scene_bodies(task))
    rng = np.random.default_rng(args.seed_offset)
    times, splits, ok = [], {}, 0
    worst_timing = 0.0  # worst velocity/acceleration ratio to its limit over every joint of every plan
    for i, seed in enumerate(split_seeds("test", args.n, args.seed_offset)):
        obj = truth_object(task, task.category, seed, rng, args.world)
        t = time.perf_counter()
        try:
            result = plan(task, obj)
        except PreflightError as exc:
            result = PlanResult(None, PlanReport(status="preflight_failed", message=str(exc)))
        elapsed = time.perf_counter() - t
        if result.trajectory is not None:
            worst_timing = max(worst_timing, result.report.timing["worst_ratio"])
        times.append(elapsed)
        for k, v in result.report.times.items():
            splits.setdefault(k, []).append(v)
        why = result.report.message
        success = False
        if result.trajectory is not None:
            check = dense_check(world, result.trajectory, task.min_clearance, tuple(bodies_from_pieces(obj.pieces, "object")), task=task)
            held = place_results(task, result.trajectory, obj, world)
            success = check.ok and all(held.values())
            if not check.ok:
                v = check.violations[0]
                why = f"dense check: {v.a} vs {v.b} {v.distance:+.4f} m"
            elif not all(held.values()):
                why = "place: " + ", ".join(k for k, h in held.items() if not h)
        ok += success
        print(f"{i + 1:3d} seed={seed} {'ok  ' if success else 'FAIL'} {elapsed:6.2f} s  iters={result.report.sqp_iterations:3d}"
              f" grasps={result.report.grasps_tried}" + ("" if success else f"  {why}"), flush=True)
    n = len(times)
    split_txt = " ".join(f"{k}={statistics.median(v):.3f}" for k, v in splits.items())
    print(f"median split (s): {split_txt}")
    times.sort()
    p90 = times[min(n - 1, int(np.ceil(0.9 * n)) - 1)]
    print(f"task={args.task} n={n} success={ok / n:.3f} median_s={statistics.median(times):.3f} p90_s={p90:.3f} "
          f"worst_timing_ratio={worst_timing:.4f}")


if __name__ == "__main__":
    sys.exit(main())
