"""Training data: the samples of a :func:`kpamctl.synth.synth_dataset` folder as network tensors.

Each sample becomes its observation grid (:func:`~kpamctl.perception.observation.observation_from_sample`,
the function inference uses), its keypoints in grid units (g = (x_O − origin) / h), and its two
occupancy targets (collision envelope, walls). The whole set is held in memory as uint8 / float32
arrays: ≈ 130 KB per sample (4 000 samples ≈ 0.5 GB).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.fileio import read_json
from kpamctl.perception.observation import observation_from_sample
from kpamctl.perception.progress import ProgressBar
from kpamctl.perception.grid import GRID_N, SAMPLE_FORMAT, VOXEL_SIZE, grid_origin


@dataclass(frozen=True, eq=False)
class SampleSet:
    """Samples of one dataset folder. ``inputs`` uint8 (S, 2, N, N, N); ``keypoints`` float32
    (S, K, 3) grid units; ``targets`` uint8 (S, 2, N, N, N) (envelope, walls); ``seeds`` int64 (S,)."""

    directory: Path
    category: str
    split: str
    seeds: np.ndarray
    inputs: np.ndarray
    keypoints: np.ndarray
    targets: np.ndarray
    world: str = "classic"
    """The synthetic world the samples come from (``dataset.json``; folders written before worlds
    existed hold classic samples)."""

    def __len__(self) -> int:
        return len(self.seeds)

    def describe(self) -> dict:
        """Where the samples came from (for the weights' metadata)."""
        return {
            "dir": str(self.directory),
            "split": self.split,
            "world": self.world,
            "samples": len(self),
            "seed_min": int(self.seeds.min()) if len(self) else None,
            "seed_max": int(self.seeds.max()) if len(self) else None,
        }


def read_manifest(data_dir: Path, category: str, splits: tuple[str, ...]) -> dict:
    """``dataset.json`` of ``data_dir``, checked: sample format, category, a split in ``splits``, grid."""
    path = data_dir / "dataset.json"
    if not path.is_file():
        raise InputError(f"{data_dir}: not a dataset folder (no dataset.json); write one with "
                         f"`kpamctl synth-dataset --category {category} --split {splits[0]} -o {data_dir}`")
    manifest = read_json(path, "dataset manifest")
    if not isinstance(manifest, dict) or not isinstance(manifest.get("grid", {}), dict):
        raise InputError(f"{path}: not a dataset manifest (a JSON object with format, category, split and grid)")
    if manifest.get("format") != SAMPLE_FORMAT:
        raise InputError(f"{path}: sample format {manifest.get('format')!r}, expected {SAMPLE_FORMAT!r}")
    if manifest.get("category") != category:
        raise InputError(f"{path}: a '{manifest.get('category')}' dataset, not '{category}'")
    if manifest.get("split") not in splits:
        raise InputError(f"{path}: split '{manifest.get('split')}' here, expected {' or '.join(splits)} "
                         "(test seeds are for evaluation only)")
    grid = manifest.get("grid", {})
    if grid.get("n") != GRID_N or not np.isclose(grid.get("voxel_size", 0), VOXEL_SIZE[category]) \
            or not np.allclose(grid.get("origin", [0, 0, 0]), grid_origin(category)):
        raise InputError(f"{path}: grid {grid} differs from this version's ({GRID_N}³, {VOXEL_SIZE[category]} m)")
    return manifest


def load_samples(
    data_dir: str | os.PathLike[str],
    category: str,
    splits: tuple[str, ...] = ("train",),
    *,
    limit: int | None = None,
    progress: bool = True,
    stream: TextIO | None = None,
) -> SampleSet:
    """Load (up to ``limit``) samples of ``data_dir``, sorted by seed; InputError if the folder is
    not a ``category`` dataset of one of ``splits`` or holds no samples."""
    d = Path(data_dir)
    manifest = read_manifest(d, category, splits)
    split = manifest["split"]
    files = sorted(d.glob(f"{split}_*.npz"))
    if limit is not None:
        files = files[: int(limit)]
    if not files:
        raise InputError(f"{d}: the dataset holds no samples ({split}_*.npz)")
    names = list(CATEGORIES[category].keypoints)
    n = len(files)
    inputs = np.zeros((n, 2, GRID_N, GRID_N, GRID_N), dtype=np.uint8)
    targets = np.zeros_like(inputs)
    keypoints = np.zeros((n, len(names), 3), dtype=np.float32)
    seeds = np.zeros(n, dtype=np.int64)
    bar = ProgressBar(f"load {d.name}", n, enabled=progress, stream=stream, unit="samples")
    for i, f in enumerate(files):
        try:
            with np.load(f, allow_pickle=False) as z:
                s = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as exc:
            raise InputError(f"{f}: unreadable sample ({exc})") from None
        if [str(k) for k in s["keypoint_names"]] != names:
            raise InputError(f"{f}: keypoints {list(s['keypoint_names'])}, expected {names}")
        obs = observation_from_sample(s)
        inputs[i] = obs.grid
        keypoints[i] = (s["keypoints"].astype(np.float64) - obs.origin) / obs.voxel_size
        targets[i, 0] = s["occupancy"]
        targets[i, 1] = s["occupancy_walls"]
        seeds[i] = int(s["seed"])
        bar.step()
    bar.close()
    return SampleSet(d, category, split, seeds, inputs, keypoints, targets, str(manifest.get("world", "classic")))
