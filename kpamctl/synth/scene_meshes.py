"""Triangle meshes (and exact signed distances) of a spec's static scene objects, world frame.

Each scene object becomes one or more :class:`ScenePart` — a box, cylinder, sphere or a user mesh —
with the geometry conventions of :mod:`kpamctl.scene` (sizes in metres):

- ``box``: full extents ``size`` centred on the pose; ``cylinder``: ``radius``, ``length`` along
  local z, centred; ``sphere``: ``radius``, centred;
- ``container``: the floor (``inner`` x/y plus two walls, ``wall`` thick) with its underside on the
  pose, and four walls ``inner[2]`` high standing on it;
- ``rack``: the base block on the pose, the post standing on the base, each peg a cylinder from
  the post's axis along its direction (:meth:`kpamctl.scene.rack.Rack.peg_frames`), ``length``
  beyond the post's surface;
- ``shelf``: each board ``depth`` (x) × ``width`` (y) × ``board_thickness`` with its top at its
  height; optional side panels (``board_thickness`` thick, ``side_height`` tall) just outside
  ±width/2;
- ``mesh``: the file (relative to the spec, validated by
  :func:`kpamctl.geometry.mesh_pieces.load_mesh`) times ``scale``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.synth.mesh_utils import Mesh, box_mesh, cylinder_mesh, sphere_mesh, transform_points
from kpamctl.transforms import make_transform, rotation_rpy, translation

DEFAULT_BOARD_THICKNESS = 0.02  # metres, as the shelf schema says


@dataclass(frozen=True, eq=False)
class ScenePart:
    """One primitive piece of a scene object, in the world frame.

    ``shape``: ``box`` (``dims`` = full extents), ``cylinder`` (radius, length along local z),
    ``sphere`` (radius) or ``mesh``. ``T_world_part``: the primitive's centre frame (4×4).
    ``mesh``: world-frame triangles for rendering.
    """

    object_name: str
    shape: str
    T_world_part: np.ndarray
    dims: tuple[float, ...]
    mesh: Mesh
    _scene: Any = None

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (metres, negative inside) of world points (K×3) to this part."""
        p = np.asarray(points, dtype=np.float64)
        T = self.T_world_part
        local = (p - T[:3, 3]) @ T[:3, :3]
        if self.shape == "box":
            q = np.abs(local) - 0.5 * np.asarray(self.dims)
            return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        if self.shape == "cylinder":
            radius, length = self.dims
            d = np.stack([np.hypot(local[:, 0], local[:, 1]) - radius, np.abs(local[:, 2]) - 0.5 * length], axis=1)
            return np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)
        if self.shape == "sphere":
            return np.linalg.norm(local, axis=1) - self.dims[0]
        query = o3d_tensor(p.astype(np.float32))
        return self._scene.compute_signed_distance(query).numpy().astype(np.float64)


def _part(name: str, shape: str, T: np.ndarray, dims: tuple[float, ...]) -> ScenePart:
    if shape == "box":
        local = box_mesh(dims)
    elif shape == "cylinder":
        local = cylinder_mesh(dims[0], dims[1])
    else:
        local = sphere_mesh(dims[0])
    return ScenePart(name, shape, T, tuple(float(d) for d in dims), Mesh(transform_points(T, local.vertices), local.triangles))


def scene_object_parts(name: str, kind_key: str, params: dict[str, Any], T: np.ndarray, spec_dir: Path) -> list[ScenePart]:
    """The parts of one scene object of kind ``kind_key`` with spec ``params`` at world pose ``T``."""
    if kind_key == "box":
        return [_part(name, "box", T, tuple(params["size"]))]
    if kind_key == "cylinder":
        return [_part(name, "cylinder", T, (params["radius"], params["length"]))]
    if kind_key == "sphere":
        return [_part(name, "sphere", T, (params["radius"],))]
    if kind_key == "container":
        (ix, iy, iz), w = params["inner"], params["wall"]
        parts = [_part(name, "box", T @ translation([0, 0, w / 2]), (ix + 2 * w, iy + 2 * w, w))]
        for sx in (-1, 1):
            parts.append(_part(name, "box", T @ translation([sx * (ix + w) / 2, 0, w + iz / 2]), (w, iy + 2 * w, iz)))
        for sy in (-1, 1):
            parts.append(_part(name, "box", T @ translation([0, sy * (iy + w) / 2, w + iz / 2]), (ix, w, iz)))
        return parts
    if kind_key == "rack":
        from kpamctl.scene.rack import Rack

        bx, by, bz = params["base"]["size"]
        post = params["post"]
        parts = [
            _part(name, "box", T @ translation([0, 0, bz / 2]), (bx, by, bz)),
            _part(name, "cylinder", T @ translation([0, 0, bz + post["height"] / 2]), (post["radius"], post["height"])),
        ]
        along_x = make_transform(rotation_rpy([0.0, np.pi / 2, 0.0]))  # local z → x
        for frame, peg in zip(Rack(params).peg_frames(), params["pegs"]):
            reach = post["radius"] + peg["length"]
            Tp = T @ frame @ translation([reach / 2, 0, 0]) @ along_x
            parts.append(_part(name, "cylinder", Tp, (peg["radius"], reach)))
        return parts
    if kind_key == "shelf":
        t = params.get("board_thickness", DEFAULT_BOARD_THICKNESS)
        depth, width = params["depth"], params["width"]
        parts = [_part(name, "box", T @ translation([0, 0, h - t / 2]), (depth, width, t)) for h in params["boards"]]
        side = params.get("side_height")
        if side:
            for sy in (-1, 1):
                parts.append(_part(name, "box", T @ translation([0, sy * (width + t) / 2, side / 2]), (depth, t, side)))
        return parts
    if kind_key == "mesh":
        from kpamctl.geometry.mesh_pieces import load_mesh
        from kpamctl.synth.instance import raycasting_scene_of

        loaded = load_mesh(spec_dir / params["file"])
        local = Mesh(loaded.vertices * float(params.get("scale", 1.0)), loaded.triangles)
        world = Mesh(transform_points(T, local.vertices), local.triangles)
        return [ScenePart(name, "mesh", T, (), world, raycasting_scene_of(world))]
    raise ValueError(f"scene object {name!r}: unknown kind {kind_key!r}")


def scene_parts(spec: Any) -> list[ScenePart]:
    """All parts of a :class:`~kpamctl.spec.model.TaskSpec`'s scene, in spec order."""
    parts: list[ScenePart] = []
    for name, obj in spec.scene.items():
        parts += scene_object_parts(name, obj.kind.key, obj.kind.params, obj.T_world_object, Path(spec.file).parent)
    return parts
