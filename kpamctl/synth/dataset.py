"""Training samples for perception: partial observation in, keypoints and 32³ occupancy out.

``synth_dataset(category, split, n, out_dir)`` writes one compressed ``.npz`` per seed of the
split (see :mod:`kpamctl.synth.splits`), named ``<split>_<seed:07d>.npz``, plus ``dataset.json``
describing the set. Samples are deterministic by seed; a run skips samples already on disk (each
is written atomically, so a killed run leaves none half-written) and uses worker processes.

**Observation frame O** (object-centred, gravity-aligned, computable from the observation alone):
z = world up; x = the camera's viewing direction projected on the horizontal plane (away from the
camera); y = z × x. Origin: in x–y, the centre of the bounding box (in O's axes) of the observed
object points; in z, the support (table) height. (Over 150 training seeds the centre of the true
envelope's box lies 3 ± 4 mm beyond it along x for mugs and 3 ± 5 mm for shoes, so no depth prior
is added.) With fewer than :data:`MIN_POINTS` points the origin is where the camera's optical axis
meets the support plane.

**Grid**: :data:`GRID_N`³ cubic voxels of :data:`VOXEL_SIZE` metres (per category) in frame O, the
minimum corner at (−N/2·h, −N/2·h, −h): centred in x–y, one voxel below the table.

Sample keys (lengths metres, frame O unless stated):

- observation: ``points`` float32 P×3 (object pixels with a depth return, back-projected),
  ``pixels`` int16 P×2 (u, v), ``point_rgb`` uint8 P×3; ``crop_box`` int32 (u0, v0, u1, v1)
  end-exclusive image window around the object's mask; ``depth_crop`` float32, ``rgb_crop``
  uint8, ``mask_crop`` bool (object pixels) — the frame cropped to it; ``K`` 3×3,
  ``T_world_camera`` 4×4, ``image_size`` int32 (W, H), ``T_world_obs`` 4×4 (frame O in the world);
- ground truth: ``keypoint_names`` str K, ``keypoints`` float32 K×3, ``keypoints_camera`` float32
  K×3 (camera frame), ``occupancy`` bool N³ (collision envelope: openings capped),
  ``occupancy_walls`` bool N³ (true mesh), ``grid_origin`` float32 (3,), ``voxel_size`` float32,
  ``envelope_volume`` float32 (m³, exact, to check the grid's coverage), ``T_world_object`` 4×4;
- bookkeeping: ``category``, ``split``, ``seed``, ``params`` (JSON), ``visible_pixels``, ``format``.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.perception.grid import (CROP_MARGIN, GRID_N, MIN_POINTS, SAMPLE_FORMAT, VOXEL_SIZE,  # noqa: F401  (re-exported)
                                     grid_origin, observation_frame)
from kpamctl.errors import InputError
from kpamctl.fileio import read_json, write_atomic
from kpamctl.synth.instance import DEFAULT_WORLD, check_world, envelope_occupancy, make_instance, solid_occupancy
from kpamctl.synth.mesh_utils import signed_volume, transform_points
from kpamctl.npz_io import TEMP_GLOB, write_npz_atomic
from kpamctl.synth.objects import procedural_object
from kpamctl.synth.splits import split_seeds
from kpamctl.synth.world import SceneContext, SynthView, load_spec, scene_context, synth_view

RENDER_MARGIN = 24  # pixels around the object's projected box that are rendered


def default_spec(category: str) -> Path:
    """The scene spec used for ``category`` when none is given (from the installed specs/)."""
    from kpamctl.resources import data_dir

    record = CATEGORIES.get(category)
    if record is None or not record.default_spec:
        raise InputError(f"no default scene spec for category {category!r}; pass spec=…")
    spec = Path(record.default_spec)
    return spec if spec.is_absolute() else data_dir("specs") / spec


def _back_project(view: SynthView) -> tuple[np.ndarray, np.ndarray]:
    """World points (P×3) and pixels (P×2, u, v) of object pixels with a depth return."""
    u0, v0, _, _ = view.clean.window
    sel = (view.mask == view.instance) & (view.depth > 0)
    vv, uu = np.nonzero(sel)
    z = view.depth[vv, uu].astype(np.float64)
    u, v = uu + u0, vv + v0
    cam = view.camera
    pc = np.stack([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z], axis=1)
    return transform_points(view.T_world_camera, pc), np.stack([u, v], axis=1)


def make_sample(
    ctx: SceneContext, category: str, seed: int, split: str, nthreads: int = 0, world: str = DEFAULT_WORLD
) -> dict[str, np.ndarray]:
    """The arrays of the training sample of ``seed`` in the synthetic ``world`` (see the module
    docstring)."""
    obj = procedural_object(category, seed, world)
    view = synth_view(ctx, obj, seed, noise=True, nthreads=nthreads, crop_margin=RENDER_MARGIN)
    pts_world, pix = _back_project(view)
    T_wo = observation_frame(pts_world, view.T_world_camera, ctx.support.z)
    T_ow = np.linalg.inv(T_wo)
    wu0, wv0, wu1, wv1 = view.clean.window
    obj_mask = view.mask == view.instance
    if obj_mask.any():
        rows, cols = np.nonzero(obj_mask)
        c0, r0 = max(cols.min() - CROP_MARGIN, 0), max(rows.min() - CROP_MARGIN, 0)
        c1, r1 = min(cols.max() + CROP_MARGIN + 1, wu1 - wu0), min(rows.max() + CROP_MARGIN + 1, wv1 - wv0)
    else:
        c0, r0, c1, r1 = 0, 0, wu1 - wu0, wv1 - wv0
    names = list(CATEGORIES[category].keypoints)
    kp_world = np.stack([view.keypoints_world[n] for n in names])
    T_cw = np.linalg.inv(view.T_world_camera)
    inst = make_instance(category, seed, world)
    T_object_grid = np.linalg.inv(view.T_world_object) @ T_wo
    h, origin = VOXEL_SIZE[category], grid_origin(category)
    u, v = pix[:, 0] - wu0, pix[:, 1] - wv0
    return {
        "points": transform_points(T_ow, pts_world).astype(np.float32),
        "pixels": pix.astype(np.int16),
        "point_rgb": view.rgb[v, u].astype(np.uint8),
        "crop_box": np.array([wu0 + c0, wv0 + r0, wu0 + c1, wv0 + r1], dtype=np.int32),
        "depth_crop": np.ascontiguousarray(view.depth[r0:r1, c0:c1], dtype=np.float32),
        "rgb_crop": np.ascontiguousarray(view.rgb[r0:r1, c0:c1], dtype=np.uint8),
        "mask_crop": np.ascontiguousarray(obj_mask[r0:r1, c0:c1]),
        "K": view.K,
        "T_world_camera": view.T_world_camera,
        "image_size": np.array([view.camera.width, view.camera.height], dtype=np.int32),
        "T_world_obs": T_wo,
        "keypoint_names": np.array(names, dtype=str),
        "keypoints": transform_points(T_ow, kp_world).astype(np.float32),
        "keypoints_camera": transform_points(T_cw, kp_world).astype(np.float32),
        "occupancy": envelope_occupancy(inst, origin, h, GRID_N, T_object_grid=T_object_grid, nthreads=nthreads),
        "occupancy_walls": solid_occupancy(inst, origin, h, GRID_N, T_object_grid=T_object_grid, nthreads=nthreads),
        "grid_origin": origin.astype(np.float32),
        "voxel_size": np.array(h, dtype=np.float32),
        "envelope_volume": np.array(signed_volume(inst.envelope), dtype=np.float32),
        "T_world_object": view.T_world_object,
        "category": np.array(category),
        "split": np.array(split),
        "seed": np.array(seed, dtype=np.int64),
        "params": np.array(json.dumps(obj.params, sort_keys=True)),
        "visible_pixels": np.array(view.visible_pixels, dtype=np.int32),
        "format": np.array(SAMPLE_FORMAT),
    }


def sample_path(out_dir: Path, split: str, seed: int) -> Path:
    """Where the sample of ``seed`` goes."""
    return out_dir / f"{split}_{seed:07d}.npz"


@dataclass
class DatasetResult:
    """What :func:`synth_dataset` did: seeds written, how many were already there, wall time (s)."""

    out_dir: Path
    written: list[int] = field(default_factory=list)
    skipped: int = 0
    seconds: float = 0.0

    @property
    def samples_per_s(self) -> float:
        return len(self.written) / self.seconds if self.seconds > 0 else 0.0


# --- workers (module level: importable under the spawn start method) ----------------------------

_worker_state: dict[str, Any] = {}


def _init_worker(category: str, split: str, spec: str, out_dir: str, nthreads: int, world: str) -> None:
    _worker_state.update(category=category, split=split, ctx=scene_context(spec), out_dir=Path(out_dir), nthreads=nthreads,
                         world=world)


def _work(seed: int) -> int:
    st = _worker_state
    arrays = make_sample(st["ctx"], st["category"], seed, st["split"], st["nthreads"], st["world"])
    write_npz_atomic(sample_path(st["out_dir"], st["split"], seed), arrays, compress_level=1)
    return seed


class _Progress:
    """A one-line text progress bar on ``stream``, redrawn at most every 0.2 s."""

    def __init__(self, label: str, total: int, stream: TextIO, enabled: bool):
        self.label, self.total, self.stream, self.enabled = label, total, stream, enabled
        self.done, self.start, self.last = 0, time.monotonic(), 0.0

    def step(self) -> None:
        self.done += 1
        now = time.monotonic()
        if self.enabled and (now - self.last >= 0.2 or self.done == self.total):
            self.last = now
            rate = self.done / max(now - self.start, 1e-9)
            eta = (self.total - self.done) / rate if rate > 0 else 0.0
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {rate:.1f}/s eta {eta:.0f}s ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.total:
            self.stream.write("\n")
            self.stream.flush()


def _manifest(category: str, split: str, spec: Path, world: str) -> dict[str, Any]:
    return {
        "format": SAMPLE_FORMAT,
        "category": category,
        "split": split,
        "world": world,
        "spec": str(spec),
        "keypoints": list(CATEGORIES[category].keypoints),
        "grid": {"n": GRID_N, "voxel_size": VOXEL_SIZE[category], "origin": grid_origin(category).tolist(),
                 "frame": "observation frame O: z up, x = horizontal viewing direction, origin on the support"},
        "files": f"{split}_<seed:07d>.npz",
    }


def _check_manifest(path: Path, manifest: dict[str, Any]) -> None:
    if path.is_file():
        try:
            old = read_json(path, "dataset manifest")
        except InputError:
            old = None
        keys = ("format", "category", "split", "grid")
        # a folder written before the worlds existed holds classic samples
        if not isinstance(old, dict) or any(old.get(k) != manifest[k] for k in keys) \
                or old.get("world", "classic") != manifest["world"]:
            raise InputError(
                f"{path}: this folder holds a different dataset (format, category, split, world or grid differ); "
                "use another out_dir"
            )
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(manifest, indent=2) + "\n")


def synth_dataset(
    category: str,
    split: str,
    n: int,
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 2,
    seed_offset: int = 0,
    progress: bool = True,
    spec: str | os.PathLike[str] | None = None,
    stream: TextIO | None = None,
    world: str = DEFAULT_WORLD,
) -> DatasetResult:
    """Write the ``n`` samples of ``split`` from seed index ``seed_offset`` on into ``out_dir``.

    Existing samples are kept (resume). ``workers`` > 1 uses that many spawned processes; 1
    works in this process. ``spec``: the scene (default :func:`default_spec`). ``progress``: a
    text progress bar on ``stream`` (default stderr). ``world``: the synthetic world the objects
    come from (recorded in ``dataset.json``). Two runs must not share an ``out_dir`` at the same time.
    """
    if category not in CATEGORIES or not CATEGORIES[category].generator:
        raise InputError(f"no procedural generator for category {category!r}; "
                         f"known: {sorted(name for name, c in CATEGORIES.items() if c.generator)}")
    check_world(world)
    seeds = split_seeds(split, n, seed_offset)
    spec_path = Path(spec).resolve() if spec is not None else default_spec(category)
    task = load_spec(spec_path)  # validated here, before any worker starts
    if task.category != category:
        raise InputError(f"{spec_path}: the spec's category is {task.category!r}, not {category!r}")
    out = Path(out_dir)
    _check_manifest(out / "dataset.json", _manifest(category, split, spec_path, world))
    for stale in out.glob(TEMP_GLOB):  # left by a killed run
        stale.unlink(missing_ok=True)
    todo = [s for s in seeds if not sample_path(out, split, s).is_file()]
    result = DatasetResult(out, skipped=len(seeds) - len(todo))
    bar = _Progress(f"synth {category}/{split}", len(todo), stream or sys.stderr, progress)
    start = time.perf_counter()
    if workers <= 1 or len(todo) <= 1:
        _init_worker(category, split, str(spec_path), str(out), 0, world)
        for s in todo:
            result.written.append(_work(s))
            bar.step()
    else:
        ctx_mp = mp.get_context("spawn")
        with ctx_mp.Pool(workers, _init_worker, (category, split, str(spec_path), str(out), 1, world)) as pool:
            for s in pool.imap_unordered(_work, todo, chunksize=1):
                result.written.append(s)
                bar.step()
    result.seconds = time.perf_counter() - start
    bar.close()
    result.written.sort()
    return result
