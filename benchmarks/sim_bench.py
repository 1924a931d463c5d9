"""Physics replay alone: time ``simulate_plan`` on plans for random never-seen instances.

Usage: python benchmarks/sim_bench.py [--task mug_in_box] [--n 10] [--seed-offset 0]

Each instance is a procedural object from the synthetic world's *test* seed range at a random
position and yaw in the spec's workspace. To isolate the simulator, the plan is made from an
object model built from the ground truth (as ``benchmarks/plan_bench.py`` does) and the truth file
is written directly; the product path perceives the object instead. Each plan is simulated once;
the time is the whole ``simulate_plan`` call (loading the truth, export, physics, judging).

Prints one line per instance and, last, ``task=… n=… physics_success=… median_s=… p90_s=…``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from kpamctl.geometry.voxels import OccupancyGrid, exact_pieces  # noqa: E402
from kpamctl.object_model import ObjectModel  # noqa: E402
from kpamctl.plan.planner import plan  # noqa: E402
from kpamctl.plan.trajectory import Trajectory  # noqa: E402
from kpamctl.spec.model import TaskSpec  # noqa: E402
from kpamctl.synth.instance import make_instance, solid_occupancy  # noqa: E402
from kpamctl.synth.splits import split_seeds  # noqa: E402
from kpamctl.transforms import make_transform, rotation_rpy  # noqa: E402

GRID = 32


@dataclass
class Case:
    """One instance: its truth file, the object model made from it, and the plan (or None)."""

    seed: int
    truth_path: Path
    obj: ObjectModel
    trajectory: Trajectory | None
    message: str


def write_truth(path: Path, category: str, seed: int, T: np.ndarray) -> tuple[ObjectModel, Path]:
    """The instance ``seed`` at world pose ``T`` (on the table, z = 0): its truth file (the keys
    ``kpamctl.eval.truth.load_truth`` reads) and an object model from its solid at 32³."""
    inst = make_instance(category, seed)
    verts = inst.mesh.vertices @ T[:3, :3].T + T[:3, 3]
    keypoints = {k: T[:3, :3] @ v + T[:3, 3] for k, v in inst.keypoints.items()}
    names = sorted(keypoints)
    np.savez(path, vertices=verts, triangles=inst.mesh.triangles.astype(np.int32), keypoint_names=np.array(names),
             keypoints=np.stack([keypoints[n] for n in names]), category=np.array(category), support_z=np.array(0.0),
             T_world_object=T, seed=np.array(seed))
    vlo, vhi = verts.min(axis=0), verts.max(axis=0)
    size = float((vhi - vlo).max()) / (GRID - 2)
    origin = (vlo + vhi) / 2 - size * GRID / 2
    origin[2] = -size  # voxel layers start on the table plane
    occ = solid_occupancy(inst, origin, size, GRID, T_object_grid=np.linalg.inv(T), supersample=1)
    grid = OccupancyGrid(occ, origin, size)
    return ObjectModel(category, keypoints, exact_pieces(grid), occupancy=grid, source=f"{category} seed {seed}"), path


def plan_case(task: TaskSpec, seed: int, folder: Path, rng: np.random.Generator | None = None,
              xy_yaw: tuple[float, float, float] | None = None) -> Case:
    """Write the truth of instance ``seed`` (at ``xy_yaw`` or a random pose in the workspace) into
    ``folder`` and plan for it from its ground-truth object model."""
    if xy_yaw is None:
        rng = rng or np.random.default_rng(seed)
        lo, hi = task.workspace
        x, y = rng.uniform(lo[:2] + 0.02, hi[:2] - 0.02)
        xy_yaw = (float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
    T = make_transform(rotation_rpy([0.0, 0.0, xy_yaw[2]]), [xy_yaw[0], xy_yaw[1], 0.0])
    obj, truth = write_truth(folder / f"{seed}.truth.npz", task.category, seed, T)
    result = plan(task, obj)
    return Case(seed, truth, obj, result.trajectory, result.report.message)


def main() -> None:
    from kpamctl.sim import simulate_plan
    from kpamctl.spec.validate import load_task

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="mug_in_box")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--seed-offset", type=int, default=0)
    args = parser.parse_args()

    task = load_task(ROOT / "specs" / f"{args.task}.yaml")
    rng = np.random.default_rng(args.seed_offset)
    times, ok, n = [], 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for i, seed in enumerate(split_seeds("test", args.n, args.seed_offset)):
            case = plan_case(task, seed, Path(tmp), rng)
            if case.trajectory is None:
                print(f"{i + 1:3d} seed={seed} no plan ({case.message})", flush=True)
                continue
            t = time.perf_counter()
            r = simulate_plan(case.trajectory, case.truth_path, spec=task)
            times.append(time.perf_counter() - t)
            n += 1
            ok += r.success
            print(f"{i + 1:3d} seed={seed} {'ok  ' if r.success else 'FAIL'} {times[-1]:5.2f} s  slip={r.slip_m * 1000:4.1f} mm"
                  f"/{np.degrees(r.slip_rad):4.1f}°  {r.reason}", flush=True)
    if not times:
        print(f"task={args.task} n=0 physics_success=0 median_s=nan p90_s=nan")
        return
    times.sort()
    p90 = times[min(n - 1, int(np.ceil(0.9 * n)) - 1)]
    print(f"task={args.task} n={n} physics_success={ok / n:.3f} median_s={statistics.median(times):.3f} p90_s={p90:.3f}")


if __name__ == "__main__":
    sys.exit(main())
