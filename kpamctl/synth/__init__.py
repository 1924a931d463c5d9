"""Synthetic world: procedural mugs and shoes with ground-truth keypoints, scenes from task specs,
a headless RGBD renderer with a structured-light noise model, frames and training datasets.

Entry points: :func:`synth_frame` (one ``frame.npz`` + ``frame.truth.npz``) and
:func:`synth_dataset` (perception training samples). See ``docs/synthetic-world.md``.
"""

from kpamctl.synth.camera import Camera, CameraOptions, sample_camera
from kpamctl.synth.dataset import (
    GRID_N,
    VOXEL_SIZE,
    DatasetResult,
    default_spec,
    grid_origin,
    make_sample,
    observation_frame,
    synth_dataset,
)
from kpamctl.synth.frames import FRAME_KEYS, TRUTH_KEYS, SynthResult, synth_frame, truth_path_for
from kpamctl.synth.instance import Instance, envelope_occupancy, grid_points, make_instance, solid_occupancy
from kpamctl.synth.mug import MugParams, build_mug, make_mug, sample_mug_params
from kpamctl.synth.noise import DEFAULT_NOISE, NoiseModel, apply_depth_noise, apply_rgb_noise
from kpamctl.synth.objects import SynthObject, load_keypoints_json, procedural_object, user_object
from kpamctl.synth.render import Renderer, RenderObject, RenderResult
from kpamctl.synth.scene_meshes import ScenePart, scene_parts
from kpamctl.synth.scene_sampler import Placement, Support, find_support, place_object
from kpamctl.synth.shoe import ShoeParams, build_shoe, make_shoe, sample_shoe_params
from kpamctl.synth.splits import SPLITS, SeedRange, seed_range, split_of_seed, split_seeds
from kpamctl.synth.world import OBJECT_ID, SceneContext, SynthView, scene_context, synth_view

__all__ = [
    "DEFAULT_NOISE",
    "FRAME_KEYS",
    "GRID_N",
    "OBJECT_ID",
    "SPLITS",
    "TRUTH_KEYS",
    "VOXEL_SIZE",
    "Camera",
    "CameraOptions",
    "DatasetResult",
    "Instance",
    "MugParams",
    "NoiseModel",
    "Placement",
    "RenderObject",
    "RenderResult",
    "Renderer",
    "SceneContext",
    "ScenePart",
    "SeedRange",
    "ShoeParams",
    "Support",
    "SynthObject",
    "SynthResult",
    "SynthView",
    "apply_depth_noise",
    "apply_rgb_noise",
    "build_mug",
    "build_shoe",
    "default_spec",
    "envelope_occupancy",
    "find_support",
    "grid_origin",
    "grid_points",
    "load_keypoints_json",
    "make_instance",
    "make_mug",
    "make_sample",
    "make_shoe",
    "observation_frame",
    "place_object",
    "procedural_object",
    "sample_camera",
    "sample_mug_params",
    "sample_shoe_params",
    "scene_context",
    "scene_parts",
    "seed_range",
    "solid_occupancy",
    "split_of_seed",
    "split_seeds",
    "synth_dataset",
    "synth_frame",
    "synth_view",
    "truth_path_for",
    "user_object",
]
