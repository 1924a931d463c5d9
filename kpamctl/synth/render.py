"""Headless RGBD rendering by ray casting (open3d ``RaycastingScene``, CPU).

One ray per pixel centre (cast hierarchically, see :class:`Renderer`); depth is the z coordinate
of the first hit in the camera frame (metres, 0 where nothing is hit), the mask holds the hit
object's instance id (0 = background), and the colour is Lambertian: each object's RGB times
(ambient + a head light + a light from above) with the triangle's outward normal (flat shading).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.synth.camera import Camera
from kpamctl.synth.mesh_utils import Mesh

AMBIENT = 0.25
HEAD_LIGHT = 0.45  # light at the camera
SUN = 0.45  # light from above
SUN_DIRECTION = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])  # towards the light
BACKGROUND_RGB = (0.08, 0.08, 0.10)
_SHADE_MAX = AMBIENT + HEAD_LIGHT + SUN  # brightest possible shade


@dataclass(frozen=True, eq=False)
class RenderObject:
    """A mesh to render (world frame, metres), its instance id (≥ 1) and RGB colour in [0, 1]."""

    mesh: Mesh
    instance_id: int
    color: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class RenderResult:
    """One rendered view: ``depth`` float32 H×W m (0 = no hit), ``mask`` int32 H×W ids,
    ``rgb`` uint8 H×W×3, ``incidence_cos`` float32 H×W (|cos| between ray and surface normal);
    ``window`` = (u0, v0, u1, v1): the image pixels these arrays cover (end-exclusive)."""

    depth: np.ndarray
    mask: np.ndarray
    rgb: np.ndarray
    incidence_cos: np.ndarray
    window: tuple[int, int, int, int]


@lru_cache(maxsize=8)
def _pixel_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame ray directions (H×W×3 float32) with unit z, one per pixel centre, and the
    inverse of their lengths (H×W float32)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
    inv = (1.0 / np.linalg.norm(d, axis=-1)).astype(np.float32)
    d = d.astype(np.float32)
    d.setflags(write=False)
    inv.setflags(write=False)
    return d, inv


class Renderer:
    """A fixed set of objects, ray-cast from any camera.

    ``refine=True`` (default) casts every other pixel in both directions first; a pixel between
    samples that all hit the same triangle (or all miss) takes that triangle — the triangle is
    convex, so its ray hits it too — and every other pixel is cast on its own. Depth and normal
    always come from the exact ray–triangle-plane intersection, so the result equals casting all
    pixels except where a surface narrower than two pixels lies entirely between samples.
    ``refine=False`` casts every pixel.
    """

    def __init__(self, objects: list[RenderObject], nthreads: int = 0, refine: bool = True):
        import open3d as o3d

        self.nthreads = int(nthreads)
        self.refine = bool(refine)
        self._scene = o3d.t.geometry.RaycastingScene()
        ids, colors, offsets, normals, planes, owner = [], [], [0], [], [], []
        for k, obj in enumerate(objects):
            v = np.asarray(obj.mesh.vertices, dtype=np.float64)
            f = np.asarray(obj.mesh.triangles, dtype=np.int64)
            self._scene.add_triangles(
                o3d_tensor(np.ascontiguousarray(v, dtype=np.float32)),
                o3d_tensor(np.ascontiguousarray(f, dtype=np.uint32)),
            )
            # the scene stores float32 vertices: take planes from the same rounded vertices
            v32 = v.astype(np.float32).astype(np.float64)
            nrm = np.cross(v32[f[:, 1]] - v32[f[:, 0]], v32[f[:, 2]] - v32[f[:, 0]])
            length = np.linalg.norm(nrm, axis=1, keepdims=True)
            nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
            if np.einsum("ij,ij->i", v32[f[:, 0]], np.cross(v32[f[:, 1]], v32[f[:, 2]])).sum() < 0:
                nrm = -nrm  # inward-facing mesh: shade with outward normals
            normals.append(nrm)
            planes.append((nrm * v32[f[:, 0]]).sum(axis=1))
            owner.append(np.full(len(f), k, dtype=np.int64))
            offsets.append(offsets[-1] + len(f))
            ids.append(obj.instance_id)
            colors.append(obj.color)
        # per-triangle tables (global index = offset of its geometry + primitive id), with one
        # extra entry at the end for "no hit"
        self._miss = int(offsets[-1])
        self._offsets = np.array(offsets[:-1] + [self._miss], dtype=np.int64)
        self._normal = np.concatenate(normals + [np.zeros((1, 3))])
        self._plane = np.concatenate(planes + [np.zeros(1)])
        geometry = np.concatenate(owner + [np.array([len(objects)])])
        # columns: normal x, y, z, (plane offset − normal · eye, filled per frame), instance id,
        # colour table base; ids and bases are small integers, exact in float32
        self._table = np.zeros((self._miss + 1, 6), dtype=np.float32)
        self._table[:, :3] = self._normal
        self._table[:, 4] = np.array(ids + [0], dtype=np.float64)[geometry]
        # shade level without the head light: colour table base + ambient + sun (a closed mesh is
        # seen from outside, so the lit side is the outward normal's)
        sun = np.maximum(self._normal @ SUN_DIRECTION, 0.0)
        self._table[:, 5] = geometry * 256 + (AMBIENT + SUN * sun) * (255.0 / _SHADE_MAX)
        # colour of geometry g at shade level l (0…255 ↔ 0…_SHADE_MAX): _lut[g · 256 + l]; the
        # background ("no hit") has its colour at every level
        levels = np.arange(256, dtype=np.float64) * (_SHADE_MAX / 255.0)
        shade = np.broadcast_to(levels, (len(objects) + 1, 256)).copy()
        shade[-1] = 1.0
        rgb = np.array(colors + [BACKGROUND_RGB], dtype=np.float64)
        self._lut = np.clip(rgb[:, None, :] * shade[:, :, None] * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(-1, 3)

    def _keys(self, rays: np.ndarray) -> np.ndarray:
        """Global triangle index (int32) hit by each ray (…×6 float32), the miss index where none."""
        import open3d as o3d

        out = self._scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)), nthreads=self.nthreads)
        gid: np.ndarray = out["geometry_ids"].numpy()
        pid = out["primitive_ids"].numpy()
        last = np.uint32(len(self._offsets) - 1)
        hit = gid < last
        keys = self._offsets.take(np.minimum(gid, last)).astype(np.int32)
        keys += np.where(hit, pid, 0).astype(np.int32)
        return keys

    def trace(self, camera: Camera, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The triangle hit at each pixel of ``window`` (u0, v0, u1, v1), end-exclusive (default:
        the whole image), as global triangle indices (h×w int32; the miss index where none)."""
        u0, v0, u1, v1 = window if window is not None else (0, 0, camera.width, camera.height)
        h, w = v1 - v0, u1 - u0
        # with refinement the sample grid needs an odd size: one extra row/column if needed
        h2, w2 = (h + 1 - h % 2, w + 1 - w % 2) if self.refine else (h, w)
        dirs_cam, _ = _pixel_rays(camera.width + 1, camera.height + 1, camera.fx, camera.fy, camera.cx, camera.cy)
        grid = dirs_cam[v0 : v0 + h2, u0 : u0 + w2]
        T = camera.T_world_camera.astype(np.float32)

        def rays(d_cam: np.ndarray) -> np.ndarray:
            r = np.empty(d_cam.shape[:-1] + (6,), dtype=np.float32)
            r[..., :3] = T[:3, 3]
            np.matmul(d_cam, T[:3, :3].T, out=r[..., 3:])
            return r

        if not self.refine or min(h2, w2) < 3:
            return self._keys(rays(grid))[:h, :w]
        coarse = self._keys(rays(grid[::2, ::2]))
        keys = np.empty((h2, w2), dtype=np.int32)
        keys[::2, ::2] = coarse
        a, b = coarse[:-1], coarse[1:]
        keys[1::2, ::2] = np.where(a == b, a, -1)
        a, b = coarse[:, :-1], coarse[:, 1:]
        keys[::2, 1::2] = np.where(a == b, a, -1)
        a = coarse[:-1, :-1]
        same = (a == coarse[1:, :-1]) & (a == coarse[:-1, 1:]) & (a == coarse[1:, 1:])
        keys[1::2, 1::2] = np.where(same, a, -1)
        todo = np.nonzero(keys < 0)
        keys[todo] = self._keys(rays(grid[todo]))
        return keys[:h, :w]

    def render(self, camera: Camera, window: tuple[int, int, int, int] | None = None) -> RenderResult:
        """Depth, instance mask, shaded RGB and incidence cosines seen by ``camera``, for the
        pixels of ``window`` = (u0, v0, u1, v1) (end-exclusive; default: the whole image)."""
        u0, v0, u1, v1 = window if window is not None else (0, 0, camera.width, camera.height)
        keys = self.trace(camera, window)
        # per-triangle values in the camera frame for this view: normal, and for the depth the
        # plane offset seen from the eye (a ray with unit camera z meets the plane at z = num / n·d)
        T = camera.T_world_camera
        R, eye = T[:3, :3], T[:3, 3]
        self._table[:, :3] = self._normal @ R
        self._table[:, 3] = self._plane - self._normal @ eye
        self._table[-1, :4] = (0.0, 0.0, 1.0, 0.0)  # no hit: n·d = 1 and depth 0
        tri = self._table.take(keys.reshape(-1), axis=0).reshape(keys.shape + (6,))
        dx = ((np.arange(u0, u1) - camera.cx) / camera.fx).astype(np.float32)
        dy = ((np.arange(v0, v1) - camera.cy) / camera.fy).astype(np.float32)
        dot = tri[..., 0] * dx[None, :]
        dot += tri[..., 1] * dy[:, None]
        dot += tri[..., 2]
        depth = tri[..., 3] / dot
        mask = tri[..., 4].astype(np.int32)
        # shading: |cos| between ray and normal for the head light, the rest is per triangle
        _, inv_len = _pixel_rays(camera.width + 1, camera.height + 1, camera.fx, camera.fy, camera.cx, camera.cy)
        cos_view = np.abs(dot, out=dot)
        cos_view *= inv_len[v0:v1, u0:u1]
        level = cos_view * np.float32(HEAD_LIGHT * 255.0 / _SHADE_MAX)
        level += tri[..., 5]
        cos_view[keys == self._miss] = 0.0
        rgb = self._lut.take(level.astype(np.int32).reshape(-1), axis=0).reshape(keys.shape + (3,))
        return RenderResult(depth, mask, rgb, cos_view, (u0, v0, u1, v1))
