"""``synth_frame``: write one synthetic RGBD frame (``frame.npz``) and its ground truth
(``<stem>.truth.npz``) next to it.

``frame.npz`` holds exactly what a real sensor gives (see :data:`FRAME_KEYS`) and nothing from
the ground truth; the truth file holds the world-frame mesh, the keypoints, the object pose and
the instance parameters. Both are rendered first, then written atomically as a pair
(:func:`kpamctl.fileio.all_or_nothing`): either both files appear or neither does.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.fileio import all_or_nothing, check_outputs
from kpamctl.spec.model import TaskSpec
from kpamctl.synth.camera import Camera, CameraOptions
from kpamctl.synth.noise import DEFAULT_NOISE, NoiseModel
from kpamctl.npz_io import write_npz_atomic
from kpamctl.synth.instance import DEFAULT_WORLD, check_world
from kpamctl.synth.objects import procedural_object, user_object
from kpamctl.synth.world import SynthView, scene_context, synth_view

#: Keys of ``frame.npz`` and their dtypes.
FRAME_KEYS: dict[str, str] = {
    "rgb": "uint8",  # H×W×3
    "depth": "float32",  # H×W metres, 0 = no return
    "K": "float64",  # 3×3
    "T_world_camera": "float64",  # 4×4, OpenCV camera frame (x right, y down, z forward)
    "mask": "int32",  # H×W instance ids, 0 = background
    "instance": "int32",  # 0-d: the id of the object to manipulate
}
#: Keys of ``<stem>.truth.npz``.
TRUTH_KEYS: tuple[str, ...] = (
    "vertices", "triangles", "envelope_vertices", "envelope_triangles", "envelope_source",
    "keypoint_names", "keypoints", "T_world_object", "category", "seed", "params",
    "camera", "scene_ids", "support_z", "spec",
)


@dataclass(frozen=True, eq=False)
class SynthResult:
    """What :func:`synth_frame` wrote: paths, category, seed, the object pose (4×4), world keypoints
    (name → (3,) m), the camera used and how many object pixels it sees."""

    frame_path: Path
    truth_path: Path
    category: str
    seed: int
    T_world_object: np.ndarray
    keypoints: dict[str, np.ndarray]
    camera: Camera
    visible_pixels: int
    repairs: str = ""
    """With a user mesh: the intake's one-line repair report ("" when the mesh needed none)."""


def truth_path_for(frame_path: str | os.PathLike[str]) -> Path:
    """``dir/frame.npz`` → ``dir/frame.truth.npz``."""
    p = Path(frame_path)
    return p.with_name(p.name[: -len(".npz")] + ".truth.npz")


def frame_arrays(view: SynthView) -> dict[str, np.ndarray]:
    """The ``frame.npz`` arrays of a view (exactly :data:`FRAME_KEYS`)."""
    return {
        "rgb": np.ascontiguousarray(view.rgb, dtype=np.uint8),
        "depth": np.ascontiguousarray(view.depth, dtype=np.float32),
        "K": view.K.astype(np.float64),
        "T_world_camera": view.T_world_camera.astype(np.float64),
        "mask": np.ascontiguousarray(view.mask, dtype=np.int32),
        "instance": np.array(view.instance, dtype=np.int32),
    }


def truth_arrays(view: SynthView, spec_file: str, scene_ids: dict[str, int], support_z: float) -> dict[str, np.ndarray]:
    """The ``<stem>.truth.npz`` arrays of a view (world frame, metres)."""
    obj = view.object
    mesh, env = view.world_mesh("mesh"), view.world_mesh("envelope")
    order = [n for n in CATEGORIES[obj.category].keypoints if n in view.keypoints_world]
    kps = np.stack([view.keypoints_world[n] for n in order]) if order else np.zeros((0, 3))
    return {
        "vertices": mesh.vertices.astype(np.float64),
        "triangles": mesh.triangles.astype(np.int32),
        "envelope_vertices": env.vertices.astype(np.float64),
        "envelope_triangles": env.triangles.astype(np.int32),
        "envelope_source": np.array(obj.envelope_source),
        "keypoint_names": np.array(order, dtype=str),
        "keypoints": kps.astype(np.float64),
        "T_world_object": view.T_world_object.astype(np.float64),
        "category": np.array(obj.category),
        "seed": np.array(obj.seed, dtype=np.int64),
        "params": np.array(json.dumps(obj.params, sort_keys=True)),
        "camera": np.array(json.dumps(view.camera.to_dict(), sort_keys=True)),
        "scene_ids": np.array(json.dumps({"object": view.instance, **scene_ids}, sort_keys=True)),
        "support_z": np.array(support_z, dtype=np.float64),
        "spec": np.array(spec_file),
    }


def synth_frame(
    spec: str | os.PathLike[str] | TaskSpec,
    seed: int,
    out_path: str | os.PathLike[str],
    *,
    mesh: str | os.PathLike[str] | None = None,
    keypoints_json: str | os.PathLike[str] | None = None,
    noise: bool = True,
    camera: CameraOptions | dict[str, Any] | None = None,
    noise_model: NoiseModel = DEFAULT_NOISE,
    mesh_scale: float | None = None,
    world: str = DEFAULT_WORLD,
) -> SynthResult:
    """Render the spec's scene with an object of its category and write frame + truth.

    The object is the procedural instance of ``seed`` (shape, placement, camera and noise all
    follow from it), or the user mesh ``mesh`` with optional ``keypoints_json`` (names of the
    spec's category, mesh frame); ``mesh_scale`` multiplies the mesh's and the keypoints' coordinates
    instead of detecting millimetre / centimetre files by size. ``camera`` overrides fields of the random camera draw.
    ``world``: the synthetic world a procedural object comes from (:data:`kpamctl.synth.instance.WORLDS`).
    ``out_path`` must end in ``.npz``; it and its truth path are checked before any work
    (:func:`kpamctl.fileio.check_outputs`). Raises SpecError / InputError / GeometryError (exit code 3)
    for unusable inputs, among them a view in which the object has no visible pixel (nothing is
    written then).
    """
    out = Path(out_path)
    if out.suffix != ".npz":
        raise InputError(f"{out}: frame path must end in .npz")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if keypoints_json is not None and mesh is None:
        raise InputError("keypoints_json is only used with mesh=…; procedural objects have their own keypoints")
    if mesh_scale is not None and mesh is None:
        raise InputError("mesh_scale is only used with mesh=…")
    check_world(world)
    camera = CameraOptions.parse(camera)
    truth = truth_path_for(out)
    spec_file = None if isinstance(spec, TaskSpec) else spec
    check_outputs({"frame": out, "truth file": truth}, inputs=[spec_file, mesh, keypoints_json])
    ctx = scene_context(spec)
    category = ctx.spec.category
    obj = (user_object(mesh, category, int(seed), keypoints_json, scale=mesh_scale) if mesh is not None
           else procedural_object(category, int(seed), world))
    view = synth_view(ctx, obj, int(seed), noise=noise, camera=camera, noise_model=noise_model)
    if view.visible_pixels == 0:
        raise InputError(f"{out}: the object is not visible in the rendered view (no object pixel with a depth return "
                         f"from the camera at {view.camera.distance:.3g} m, elevation {view.camera.elevation_deg:.3g}°, "
                         f"azimuth {view.camera.azimuth_deg:.3g}°); check the camera options and the object's size")
    arrays = {truth: truth_arrays(view, str(ctx.spec.file), ctx.scene_ids, ctx.support.z), out: frame_arrays(view)}
    with all_or_nothing():  # the frame and its truth, or neither
        for path, data in arrays.items():
            write_npz_atomic(path, data)
    return SynthResult(out, truth, category, int(seed), view.T_world_object, view.keypoints_world, view.camera, view.visible_pixels,
                       str(obj.params.get("repairs", "")))
