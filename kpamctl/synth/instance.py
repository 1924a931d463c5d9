"""A procedural object instance (true mesh, collision envelope, keypoints) and its occupancy grids.

Object frame (every category): metres, z up, the object resting on z = 0. Mugs have their axis on
z and the handle towards +x; shoes point heel → toe along +x with the sole centred on y = 0.

Two closed meshes describe an instance:

- ``mesh``: the true watertight surface (walls only: a mug's cavity and a shoe's inside are empty).
  For a mug it is *one* closed genus-1 surface: the handle tube is stitched into holes of the body
  wall, so there are no intersecting components.
- ``envelope``: the collision envelope, the same shape with its openings capped — a mug's cavity
  filled up to the rim, a shoe's collar closed. A mug's handle loop stays open.

:func:`solid_occupancy` and :func:`envelope_occupancy` voxelise them on any grid.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Iterable

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import InputError
from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.synth.mesh_utils import Mesh, transform_points


def rgb_triple(values: Iterable[float]) -> tuple[float, float, float]:
    """An RGB colour's three components (in [0, 1]; from colorsys or numpy) as Python floats."""
    r, g, b = (float(v) for v in values)
    return r, g, b


@dataclass(frozen=True, eq=False)
class Instance:
    """One object of a category, built from ``seed``.

    ``params``: the instance parameters (JSON-serialisable; lengths in metres, angles in radians).
    ``mesh``/``envelope``: object-frame meshes (see module docstring). ``keypoints``: name → (3,)
    object-frame position, names as in :mod:`kpamctl.category`. ``color``: RGB in [0, 1].
    """

    category: str
    seed: int
    params: dict[str, Any]
    mesh: Mesh
    envelope: Mesh
    keypoints: dict[str, np.ndarray]
    color: tuple[float, float, float]
    _scenes: dict[str, Any] = field(default_factory=dict, repr=False)

    def params_json(self) -> str:
        """``params`` as a JSON string (sorted keys)."""
        return json.dumps(self.params, sort_keys=True)

    def keypoint_array(self, names: tuple[str, ...] | None = None) -> np.ndarray:
        """Keypoints (K×3, object frame, metres) in the category's order (or ``names``)."""
        names = names or tuple(CATEGORIES[self.category].keypoints)
        return np.stack([self.keypoints[n] for n in names])

    def raycasting_scene(self, which: str = "mesh") -> Any:
        """An open3d ``RaycastingScene`` of ``mesh`` or ``envelope`` (object frame), built once."""
        if which not in self._scenes:
            self._scenes[which] = raycasting_scene_of(getattr(self, which))
        return self._scenes[which]


def raycasting_scene_of(mesh: Mesh) -> Any:
    """An open3d ``RaycastingScene`` holding ``mesh``."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d_tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
        o3d_tensor(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)),
    )
    return scene


Builder = Callable[[int, str], Instance]
#: The synthetic worlds a generator draws from: ``wide`` (the default: today's design families plus
#: the wider ones real objects have, see docs/synthetic-world.md) and ``classic`` (the original,
#: narrower generator, kept so figures stay comparable with those measured before the widening).
WORLDS = ("wide", "classic")
DEFAULT_WORLD = "wide"


def check_world(world: str) -> str:
    """``world`` if it names a synthetic world, else InputError naming the known ones."""
    if world not in WORLDS:
        raise InputError(f"unknown synthetic world {world!r}; known: {', '.join(WORLDS)}")
    return world

def _entry(category: str, which: str) -> Callable[..., Instance]:
    """The function a category's record names for ``which`` (``generator`` or ``template``),
    imported on first use; InputError when the category is unknown or names none."""
    record = CATEGORIES.get(category)
    ref = getattr(record, which, "") if record is not None else ""
    if not ref:
        known = sorted(name for name, c in CATEGORIES.items() if getattr(c, which))
        what = "procedural generator" if which == "generator" else "template"
        raise InputError(f"no {what} for category {category!r}; known: {known}")
    module, name = ref.split(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"category {category!r}: its {which} {ref!r} cannot be imported ({exc})") from None


@lru_cache(maxsize=32)
def make_instance(category: str, seed: int, world: str = DEFAULT_WORLD) -> Instance:
    """The instance of ``category`` made from ``seed`` in ``world`` (:data:`WORLDS`) by the
    generator its record names (``Category.generator``).

    Instances are cached per process and shared: copy an array before modifying it.
    """
    builder: Builder = _entry(category, "generator")
    if int(seed) < 0:
        raise InputError(f"seeds are non-negative integers, got {seed}")
    check_world(world)
    return builder(int(seed), world)


def make_template(category: str) -> Instance:
    """The canonical template of ``category``: its generator's instance from the middle of every
    parameter range (the template-registration baseline's object)."""
    return _entry(category, "template")()


def grid_points(
    origin: np.ndarray, voxel_size: float, n: int | tuple[int, int, int], supersample: int = 1
) -> np.ndarray:
    """Sample points (n_x·n_y·n_z·s³ × 3, grid frame, metres) of a voxel grid, voxel-major order.

    Voxel (i, j, k) is the cube ``origin + voxel_size · [i, i+1] × [j, j+1] × [k, k+1]``; with
    ``supersample`` s it is sampled at the centres of its s³ sub-cubes (s = 1: its centre).
    """
    shape = (n, n, n) if isinstance(n, (int, np.integer)) else tuple(int(v) for v in n)
    s = int(supersample)
    sub = (np.arange(s) + 0.5) / s
    offs = np.stack(np.meshgrid(sub, sub, sub, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.stack(np.meshgrid(*(np.arange(k) for k in shape), indexing="ij"), axis=-1).reshape(-1, 1, 3)
    return (np.asarray(origin, dtype=np.float64) + (idx + offs[None]) * float(voxel_size)).reshape(-1, 3)


def _occupancy(
    instance: Instance,
    which: str,
    origin: np.ndarray,
    voxel_size: float,
    n: int | tuple[int, int, int],
    T_object_grid: np.ndarray | None,
    supersample: int,
    nthreads: int,
) -> np.ndarray:
    shape = (n, n, n) if isinstance(n, (int, np.integer)) else tuple(int(v) for v in n)
    origin = np.asarray(origin, dtype=np.float64)
    T = np.eye(4) if T_object_grid is None else np.asarray(T_object_grid, dtype=np.float64)
    mesh: Mesh = getattr(instance, which)
    # only voxels that meet the mesh's bounding box (in the grid frame) can be occupied
    local = transform_points(np.linalg.inv(T), mesh.vertices)
    lo = np.clip(np.floor((local.min(axis=0) - origin) / voxel_size).astype(int), 0, shape)
    hi = np.clip(np.ceil((local.max(axis=0) - origin) / voxel_size).astype(int), 0, shape)
    occ = np.zeros(shape, dtype=bool)
    sub = (int(hi[0] - lo[0]), int(hi[1] - lo[1]), int(hi[2] - lo[2]))
    if min(sub) <= 0:
        return occ
    pts = transform_points(T, grid_points(origin + lo * voxel_size, voxel_size, sub, supersample))
    scene = instance.raycasting_scene(which)
    inside = scene.compute_occupancy(o3d_tensor(pts.astype(np.float32)), nthreads=nthreads).numpy() > 0.5
    frac = inside.reshape(-1, supersample**3).mean(axis=1)
    occ[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = (frac >= 0.5).reshape(sub)
    return occ


def solid_occupancy(
    instance: Instance,
    origin: np.ndarray,
    voxel_size: float,
    n: int | tuple[int, int, int],
    *,
    T_object_grid: np.ndarray | None = None,
    supersample: int = 1,
    nthreads: int = 0,
) -> np.ndarray:
    """Occupancy (bool n_x×n_y×n_z) of the true watertight mesh — walls only, cavity empty.

    The grid is ``origin`` (min corner, metres) + ``voxel_size`` (metres) × ``n`` voxels per axis,
    in a frame whose pose in the object frame is ``T_object_grid`` (4×4; default: the object
    frame). A voxel is occupied when at least half of its ``supersample``³ sample points lie inside
    (``supersample=1``: its centre). ``nthreads``: open3d threads (0: all cores).
    """
    return _occupancy(instance, "mesh", origin, voxel_size, n, T_object_grid, supersample, nthreads)


def envelope_occupancy(
    instance: Instance,
    origin: np.ndarray,
    voxel_size: float,
    n: int | tuple[int, int, int],
    *,
    T_object_grid: np.ndarray | None = None,
    supersample: int = 1,
    nthreads: int = 0,
) -> np.ndarray:
    """Occupancy of the collision envelope (openings capped, handle loop open); grid and
    arguments as in :func:`solid_occupancy`."""
    return _occupancy(instance, "envelope", origin, voxel_size, n, T_object_grid, supersample, nthreads)
