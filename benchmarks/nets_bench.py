"""The two perception networks alone, torch against onnxruntime, in one process, alternating.

Usage: python benchmarks/nets_bench.py [--frame examples/mug_in_box.npz] [--category mug] [--n 12]

Builds the observation grid of FRAME once, then ``--n`` times runs, one after the other: torch at 2
threads (its default here, how ``perceive`` ran before #24), torch at 1 thread, onnxruntime at 1
thread (``perceive`` now) — each the keypoint then the completion network with the mirror
augmentation (``inference.predict_*`` / ``runtime.predict_*``). Prints the medians (ms, the first
two rounds dropped as warm-up) per backend and network, and the largest differences between the
torch and onnxruntime answers (keypoints and σ in grid units, probabilities).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", default=str(ROOT / "examples" / "mug_in_box.npz"))
    ap.add_argument("--category", default="mug")
    ap.add_argument("--n", type=int, default=12)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import torch

    from kpamctl.perception import inference, runtime
    from kpamctl.perception.frame import load_frame
    from kpamctl.perception.observation import observe
    from kpamctl.perception.segment import segment
    from kpamctl.perception.weights import load_model

    frame = load_frame(args.frame)
    seg = segment(frame, None)
    grid = observe(args.category, seg.points_world, seg.mask, frame.depth, frame.K, frame.T_world_camera, seg.support_z).grid[None]
    nets = {k: load_model(None, args.category, k)[0] for k in ("keypoints", "completion")}
    sessions = {k: runtime.load_session(None, args.category, k)[0] for k in ("keypoints", "completion")}

    def torch_kp() -> tuple:
        with torch.inference_mode():
            return inference.predict_keypoints(nets["keypoints"], grid)

    def torch_occ() -> np.ndarray:
        with torch.inference_mode():
            return inference.predict_occupancy(nets["completion"], grid)

    def ort_kp() -> tuple:
        return runtime.predict_keypoints(sessions["keypoints"], grid)

    def ort_occ() -> np.ndarray:
        return runtime.predict_occupancy(sessions["completion"], grid)

    backends = (("torch_2_threads", (torch_kp, torch_occ), 2), ("torch_1_thread", (torch_kp, torch_occ), 1),
                ("onnxruntime_1_thread", (ort_kp, ort_occ), 1))
    times: dict[str, dict[str, list[float]]] = {name: {"keypoints": [], "completion": []} for name, _, _ in backends}
    answers: dict[str, list] = {}
    for _ in range(args.n):
        for name, fns, threads in backends:
            torch.set_num_threads(threads)
            answers[name] = []
            for net, fn in zip(("keypoints", "completion"), fns):
                t = time.perf_counter()
                answers[name].append(fn())
                times[name][net].append(1000.0 * (time.perf_counter() - t))
    for name, per in times.items():
        kp, occ = (statistics.median(per[k][2:]) for k in ("keypoints", "completion"))
        both = statistics.median(a + b for a, b in zip(per["keypoints"][2:], per["completion"][2:]))
        print(f"{name}: keypoints {kp:.1f} ms, completion {occ:.1f} ms, both {both:.1f} ms (medians)")
    (pos_t, sig_t), prob_t = answers["torch_1_thread"]
    (pos_o, sig_o), prob_o = answers["onnxruntime_1_thread"]
    print(f"max |torch - onnxruntime|: keypoints {np.abs(pos_t - pos_o).max():.2e}, sigma {np.abs(sig_t - sig_o).max():.2e} "
          f"(grid units), probabilities {np.abs(prob_t - prob_o).max():.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
