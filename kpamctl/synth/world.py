"""One synthetic RGBD view: spec scene + placed object + random camera + sensor noise.

Everything random is a function of the frame ``seed`` through separate streams (placement and
colours, camera, noise), so the same seed gives identical arrays. Instance ids in the mask: the
object is :data:`OBJECT_ID` (1); the spec's scene objects follow in spec order from 2.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.spec.model import TaskSpec
from kpamctl.synth.camera import Camera, CameraOptions, sample_camera
from kpamctl.synth.instance import rgb_triple
from kpamctl.synth.mesh_utils import Mesh, transform_points
from kpamctl.synth.noise import DEFAULT_NOISE, NoiseModel, apply_depth_noise, apply_rgb_noise
from kpamctl.synth.objects import SynthObject
from kpamctl.synth.render import Renderer, RenderObject, RenderResult
from kpamctl.synth.scene_meshes import ScenePart, scene_parts
from kpamctl.synth.scene_sampler import Placement, Support, find_support, place_object

OBJECT_ID = 1
#: Fewest object pixels with a depth return (per 640×480, scaled with the image area) a random
#: view must show; up to CAMERA_TRIES cameras are drawn, and the best is kept.
MIN_VISIBLE_PIXELS = 300
CAMERA_TRIES = 8
_STREAM_SCENE, _STREAM_CAMERA, _STREAM_NOISE = 0x5C, 0xCA, 0x40

SUPPORT_RGB = (0.58, 0.45, 0.32)
KIND_RGB = {
    "box": (0.55, 0.55, 0.52),
    "cylinder": (0.50, 0.55, 0.60),
    "sphere": (0.60, 0.50, 0.45),
    "mesh": (0.60, 0.52, 0.45),
    "container": (0.30, 0.42, 0.62),
    "rack": (0.62, 0.62, 0.66),
    "shelf": (0.72, 0.62, 0.48),
}


def load_spec(spec: str | os.PathLike[str] | TaskSpec) -> TaskSpec:
    """A TaskSpec from a path (validated, SpecError if invalid) or the spec itself."""
    if isinstance(spec, TaskSpec):
        return spec
    from kpamctl.spec.validate import load_task

    return load_task(Path(spec))


@dataclass(frozen=True, eq=False)
class SceneContext:
    """A spec's static scene, ready to host objects: parts (world meshes), support, ids."""

    spec: TaskSpec
    parts: list[ScenePart]
    support: Support
    scene_ids: dict[str, int]

    @classmethod
    def build(cls, spec: TaskSpec) -> "SceneContext":
        parts = scene_parts(spec)
        support = find_support(parts, spec.workspace, str(spec.file))
        ids = {name: OBJECT_ID + 1 + i for i, name in enumerate(spec.scene)}
        return cls(spec, parts, support, ids)

    def workspace_centre(self) -> np.ndarray:
        lo, hi = self.spec.workspace  # type: ignore[misc]
        return 0.5 * (lo + hi)


@lru_cache(maxsize=8)
def _context_for(path: str, mtime_ns: int) -> SceneContext:
    return SceneContext.build(load_spec(path))


def scene_context(spec: str | os.PathLike[str] | TaskSpec) -> SceneContext:
    """The scene context of a spec (cached per file and modification time)."""
    if isinstance(spec, TaskSpec):
        return SceneContext.build(spec)
    p = Path(spec).resolve()
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        mtime = 0  # load_task reports the missing file
    return _context_for(str(p), mtime)


@dataclass(frozen=True, eq=False)
class SynthView:
    """A rendered view. ``rgb``, ``depth`` (noisy if asked), ``mask``, ``instance``; ``clean``: the
    noise-free render (its ``window`` says which image pixels the arrays cover); the camera; the
    object's placement and world keypoints; ``visible_pixels``: object pixels with a depth return."""

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    instance: int
    camera: Camera
    clean: RenderResult
    placement: Placement
    object: SynthObject
    keypoints_world: dict[str, np.ndarray]
    visible_pixels: int

    @property
    def K(self) -> np.ndarray:
        return self.camera.K

    @property
    def T_world_camera(self) -> np.ndarray:
        return self.camera.T_world_camera

    @property
    def T_world_object(self) -> np.ndarray:
        return self.placement.T_world_object

    def world_mesh(self, which: str = "mesh") -> Mesh:
        """The object's ``mesh`` or ``envelope`` in the world frame."""
        m: Mesh = getattr(self.object, which)
        return Mesh(transform_points(self.T_world_object, m.vertices), m.triangles)


def synth_view(
    ctx: SceneContext,
    obj: SynthObject,
    seed: int,
    *,
    noise: bool = True,
    camera: CameraOptions | dict[str, Any] | None = None,
    noise_model: NoiseModel = DEFAULT_NOISE,
    nthreads: int = 0,
    crop_margin: int | None = None,
) -> SynthView:
    """Place ``obj`` in ``ctx``'s scene, render it from a random (or given) camera, add noise.

    With ``crop_margin`` (pixels) only the window around the object's projected bounding box
    (plus the margin) is rendered: the view's arrays then cover ``view.clean.window`` only.
    """
    spec = ctx.spec
    rng_scene = np.random.default_rng([int(seed), _STREAM_SCENE])
    placement = place_object(
        obj.envelope, ctx.parts, spec.workspace, ctx.support, rng_scene,  # type: ignore[arg-type]
        base_offset=obj.base_offset, spec_file=str(spec.file),
    )
    objects = [RenderObject(Mesh(transform_points(placement.T_world_object, obj.mesh.vertices), obj.mesh.triangles),
                            OBJECT_ID, obj.color)]
    for part in ctx.parts:
        kind = spec.scene[part.object_name].kind.key
        base = SUPPORT_RGB if part.object_name == ctx.support.name else KIND_RGB.get(kind, KIND_RGB["box"])
        objects.append(RenderObject(part.mesh, ctx.scene_ids[part.object_name], base))
    # one colour jitter per scene object (not per part)
    jit = {name: rng_scene.uniform(0.85, 1.15, size=3) for name in spec.scene}
    objects = objects[:1] + [
        RenderObject(o.mesh, o.instance_id, rgb_triple(np.clip(np.asarray(o.color) * jit[p.object_name], 0, 1)))
        for o, p in zip(objects[1:], ctx.parts)
    ]
    renderer = Renderer(objects, nthreads=nthreads)
    opts = CameraOptions.parse(camera)
    fixed = all(v is not None for v in (opts.distance, opts.elevation_deg, opts.azimuth_deg, opts.target))
    rng_cam = np.random.default_rng([int(seed), _STREAM_CAMERA])
    box = _corners(transform_points(placement.T_world_object, obj.envelope.vertices))
    rng_noise = np.random.default_rng([int(seed), _STREAM_NOISE])
    best: tuple[int, Camera, RenderResult, np.ndarray, np.ndarray] | None = None
    for _ in range(1 if fixed else CAMERA_TRIES):
        cam = sample_camera(rng_cam, ctx.workspace_centre(), opts)
        clean = renderer.render(cam, object_window(cam, box, crop_margin) if crop_margin is not None else None)
        if noise:
            depth = apply_depth_noise(clean.depth, clean.incidence_cos, cam.fx, rng_noise, noise_model)
            rgb = apply_rgb_noise(clean.rgb, rng_noise, noise_model)
        else:
            depth, rgb = clean.depth, clean.rgb
        visible = int(np.count_nonzero((clean.mask == OBJECT_ID) & (depth > 0)))
        if best is None or visible > best[0]:
            best = (visible, cam, clean, depth, rgb)
        if visible >= MIN_VISIBLE_PIXELS * cam.width * cam.height / (640 * 480):
            break
    assert best is not None
    visible, cam, clean, depth, rgb = best
    kp_world = {k: transform_points(placement.T_world_object, v) for k, v in obj.keypoints.items()}
    return SynthView(rgb, depth, clean.mask, OBJECT_ID, cam, clean, placement, obj, kp_world, visible)


def _corners(points: np.ndarray) -> np.ndarray:
    """The 8 corners of the axis-aligned box around ``points`` (world, metres)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def object_window(camera: Camera, corners_world: np.ndarray, margin: int) -> tuple[int, int, int, int] | None:
    """The image window (u0, v0, u1, v1), end-exclusive, holding the projection of the box
    ``corners_world`` plus ``margin`` pixels; None (whole image) if a corner is behind the camera."""
    T = np.linalg.inv(camera.T_world_camera)
    pc = transform_points(T, corners_world)
    if (pc[:, 2] <= 1e-3).any():
        return None
    u = camera.fx * pc[:, 0] / pc[:, 2] + camera.cx
    v = camera.fy * pc[:, 1] / pc[:, 2] + camera.cy
    u0 = int(np.clip(np.floor(u.min()) - margin, 0, camera.width - 1))
    v0 = int(np.clip(np.floor(v.min()) - margin, 0, camera.height - 1))
    u1 = int(np.clip(np.ceil(u.max()) + margin + 1, u0 + 1, camera.width))
    v1 = int(np.clip(np.ceil(v.max()) + margin + 1, v0 + 1, camera.height))
    return u0, v0, u1, v1
