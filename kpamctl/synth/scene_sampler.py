"""Stable random placement of an object on the spec's table, inside the spec's workspace.

The *support* is the scene object met first by a vertical ray going down from the top of the
workspace at its centre (x, y); its surface there gives the table height ``support_z``. The object
stands upright on it (object frame z = 0 on the support: mugs on their base, shoes on their sole)
at a uniformly random position (x, y) in the workspace's x–y rectangle with a uniformly random yaw
about the vertical, redrawn until it keeps ``margin`` metres from every other scene part and its
base lies on the support.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kpamctl.errors import InputError
from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.synth.mesh_utils import Mesh, transform_points
from kpamctl.synth.scene_meshes import ScenePart
from kpamctl.transforms import make_transform, rotation_rpy

PLACEMENT_MARGIN = 0.005  # metres kept from other scene objects
PLACEMENT_TRIES = 200


@dataclass(frozen=True)
class Support:
    """The support under the workspace: the scene object's name and its top height (m, world)."""

    name: str
    z: float


@dataclass(frozen=True)
class Placement:
    """Where an object was put: ``T_world_object`` (4×4), position (x, y) m, yaw rad, support."""

    T_world_object: np.ndarray
    xy: tuple[float, float]
    yaw: float
    support: Support


def find_support(parts: list[ScenePart], workspace: tuple[np.ndarray, np.ndarray] | None, spec_file: str = "spec") -> Support:
    """The scene object whose top is the support surface under the centre of ``workspace``."""
    import open3d as o3d

    if workspace is None:
        raise InputError(f"{spec_file}: a synthetic scene needs the spec's 'workspace' (where objects go)")
    lo, hi = workspace
    scene = o3d.t.geometry.RaycastingScene()
    for part in parts:
        scene.add_triangles(
            o3d_tensor(part.mesh.vertices.astype(np.float32)),
            o3d_tensor(part.mesh.triangles.astype(np.uint32)),
        )
    cx, cy = 0.5 * (lo[:2] + hi[:2])
    ray = o3d_tensor(np.array([[cx, cy, hi[2], 0.0, 0.0, -1.0]], dtype=np.float32))
    hit = scene.cast_rays(ray)
    t = float(hit["t_hit"].numpy()[0])
    if not np.isfinite(t):
        raise InputError(
            f"{spec_file}: no scene object under the workspace centre ({cx:.3f}, {cy:.3f}); "
            "the object needs a table to stand on"
        )
    part = parts[int(hit["geometry_ids"].numpy()[0])]
    z = float(hi[2]) - t  # float32 ray precision; refine with the part's signed distance
    z -= float(part.signed_distance(np.array([[cx, cy, z]]))[0])
    return Support(part.object_name, z)


def place_object(
    shape: Mesh,
    parts: list[ScenePart],
    workspace: tuple[np.ndarray, np.ndarray],
    support: Support,
    rng: np.random.Generator,
    *,
    base_offset: np.ndarray | None = None,
    margin: float = PLACEMENT_MARGIN,
    tries: int = PLACEMENT_TRIES,
    spec_file: str = "spec",
) -> Placement:
    """A collision-free upright pose for the object whose (object-frame) surface is ``shape``.

    ``base_offset``: a 4×4 applied first (e.g. to move a user mesh's lowest point to z = 0).
    Raises :class:`InputError` when no pose is found in ``tries`` draws.
    """
    lo, hi = workspace
    pre = np.eye(4) if base_offset is None else base_offset
    verts = transform_points(pre, shape.vertices)
    step = max(1, len(verts) // 3000)
    probe = verts[::step]
    base = verts[verts[:, 2] < verts[:, 2].min() + 0.002]
    base = base[:: max(1, len(base) // 200)]
    others = [p for p in parts if p.object_name != support.name]
    support_parts = [p for p in parts if p.object_name == support.name]
    for _ in range(tries):
        x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        yaw = rng.uniform(-np.pi, np.pi)
        T = make_transform(rotation_rpy([0.0, 0.0, yaw]), [x, y, support.z]) @ pre
        world = transform_points(T, probe)
        if any(p.signed_distance(world).min() < margin for p in others):
            continue
        box_lo, box_hi = world.min(axis=0) - margin, world.max(axis=0) + margin
        if any(((p.mesh.vertices >= box_lo) & (p.mesh.vertices <= box_hi)).all(axis=1).any() for p in others):
            continue
        feet = transform_points(T, base)
        feet[:, 2] = support.z - 0.001  # just below the support's top, under the base
        on_support = np.min([p.signed_distance(feet) for p in support_parts], axis=0) < 0.0
        if not on_support.all():
            continue
        return Placement(T, (float(x), float(y)), float(yaw), support)
    raise InputError(
        f"{spec_file}: could not place the object in the workspace without touching the scene "
        f"in {tries} tries; enlarge the workspace or move scene objects"
    )
