"""Synthetic world: procedural mugs and shoes with ground-truth keypoints, scenes from task specs,
a headless RGBD renderer with a structured-light noise model, frames and training datasets.

Entry points: :func:`synth_frame` (one ``frame.npz`` + ``frame.truth.npz``) and
:func:`synth_dataset` (perception training samples). See ``docs/synthetic-world.md``.

Names are imported on first use, so importing one submodule (``kpamctl.synth.splits``, say) does not load the renderer.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Camera": "camera",
    "CameraOptions": "camera",
    "sample_camera": "camera",
    "DatasetResult": "dataset",
    "GRID_N": "dataset",
    "VOXEL_SIZE": "dataset",
    "default_spec": "dataset",
    "grid_origin": "dataset",
    "make_sample": "dataset",
    "observation_frame": "dataset",
    "synth_dataset": "dataset",
    "FRAME_KEYS": "frames",
    "SynthResult": "frames",
    "TRUTH_KEYS": "frames",
    "synth_frame": "frames",
    "truth_path_for": "frames",
    "Instance": "instance",
    "envelope_occupancy": "instance",
    "grid_points": "instance",
    "make_instance": "instance",
    "solid_occupancy": "instance",
    "MugParams": "mug",
    "build_mug": "mug",
    "make_mug": "mug",
    "sample_mug_params": "mug",
    "DEFAULT_NOISE": "noise",
    "NoiseModel": "noise",
    "apply_depth_noise": "noise",
    "apply_rgb_noise": "noise",
    "SynthObject": "objects",
    "load_keypoints_json": "objects",
    "procedural_object": "objects",
    "user_object": "objects",
    "RenderObject": "render",
    "RenderResult": "render",
    "Renderer": "render",
    "ScenePart": "scene_meshes",
    "scene_parts": "scene_meshes",
    "Placement": "scene_sampler",
    "Support": "scene_sampler",
    "find_support": "scene_sampler",
    "place_object": "scene_sampler",
    "ShoeParams": "shoe",
    "build_shoe": "shoe",
    "make_shoe": "shoe",
    "sample_shoe_params": "shoe",
    "SPLITS": "splits",
    "SeedRange": "splits",
    "seed_range": "splits",
    "split_of_seed": "splits",
    "split_seeds": "splits",
    "OBJECT_ID": "world",
    "SceneContext": "world",
    "SynthView": "world",
    "scene_context": "world",
    "synth_view": "world",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"kpamctl.synth.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'kpamctl.synth' has no attribute {name!r}")
