"""Measure a mug mesh's keypoints as :mod:`kpamctl.synth.mug` defines them (for real meshes).

The mesh must be upright in its own frame (z up, metres, the body roughly a body of revolution
about a vertical axis) and is first repaired by the mesh intake. Then:

- the **body axis** is the centre of the body's cross-section a little above the base
  (``AXIS_HEIGHT_FRACTION`` of the height): the largest solid region of that horizontal slice,
  its inner holes filled, on a grid of ``PITCH_M``, re-centred on the part within one body radius
  (a handle's foot in the slice would pull the centroid); its area gives the body radius;
- ``bottom_center``: the axis at the lowest point of the mesh;
- ``top_center``: the axis at the rim, the highest point of the mesh within ``RIM_RADIUS_FACTOR``
  body radii of the axis (a handle rising above the rim does not count);
- ``handle_center``: the centroid of the handle's hole in the vertical plane through the axis and
  the handle (the horizontal direction of the mesh points farther than ``HANDLE_RADIUS_FACTOR``
  body radii from the axis): that plane is sampled on a grid of ``PITCH_M`` and the hole is the
  region outside the solid that the solid encloses (it touches no edge of the grid) — the region
  bounded by the handle's inner edge and the body wall, as the generator defines it. Where the
  wall behind the handle has a gap (so the hole opens into the mug), the cylinder of the body
  radius stands in for the wall (``MugMeasure.wall_assumed``).

Accuracy: about one grid pitch (0.5 mm) plus what the intake moved the surface by.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.o3d_tensor import o3d_tensor

PITCH_M = 0.0005
"""Metres: the sampling grid of both slices."""
AXIS_HEIGHT_FRACTION = 0.1
"""The body axis is found in the horizontal slice at this fraction of the mug's height above its base."""
AXIS_ITERATIONS = 3
"""Re-centrings of the axis on the slice's pixels within one body radius of it (drops a handle's foot)."""
RIM_RADIUS_FACTOR = 1.05
"""Mesh points within this many body radii of the axis belong to the body (for the rim height)."""
HANDLE_RADIUS_FACTOR = 1.15
"""Mesh points farther than this many body radii from the axis belong to the handle."""


@dataclass(frozen=True)
class MugMeasure:
    """Measured keypoints (name → (3,), mesh frame, in the file's units: metres unless the intake
    detected millimetres or centimetres) and what they were measured from: the body
    radius (m), the handle's horizontal direction (unit (3,)), the hole's area (m²)."""

    keypoints: dict[str, np.ndarray]
    body_radius_m: float
    handle_direction: np.ndarray
    hole_area_m2: float
    wall_assumed: bool = False
    """True when the repaired mesh has a gap in the wall behind the handle, so the hole was bounded
    by the cylinder of the body radius instead of the wall itself."""

    def to_json(self) -> dict[str, list[float]]:
        """``{name: [x, y, z]}`` rounded to 0.1 mm, the form of a ``NAME.keypoints.json``."""
        return {k: [round(float(c), 4) for c in v] for k, v in self.keypoints.items()}


def _occupancy(vertices: np.ndarray, triangles: np.ndarray):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d_tensor(vertices.astype(np.float32)), o3d_tensor(triangles.astype(np.uint32)))

    def inside(points: np.ndarray) -> np.ndarray:
        return scene.compute_occupancy(o3d_tensor(points.astype(np.float32)), nthreads=1).numpy() > 0.5

    return inside


def measure_mug(path: str | os.PathLike[str]) -> MugMeasure:
    """The keypoints of the mug mesh at ``path`` (module docstring); GeometryError naming the file
    when the mesh shows no body section or no handle hole."""
    from scipy import ndimage

    from kpamctl.geometry.mesh_intake import intake_mesh  # noqa: I001

    mesh = intake_mesh(path, category="mug")
    v, f = mesh.vertices, mesh.triangles
    inside = _occupancy(v, f)
    lo, hi = v.min(axis=0), v.max(axis=0)
    # the body axis: the largest solid region of a low horizontal slice, holes filled
    z_axis = lo[2] + AXIS_HEIGHT_FRACTION * (hi[2] - lo[2])
    xs, ys = np.arange(lo[0], hi[0], PITCH_M), np.arange(lo[1], hi[1], PITCH_M)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    solid = inside(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z_axis)], axis=1)).reshape(gx.shape)
    labels, n = ndimage.label(solid)
    if n == 0:
        raise GeometryError(f"{path}: no solid in the slice z = {z_axis:.4f} m: is the mug upright (z up)?")
    sizes = ndimage.sum(solid, labels, range(1, n + 1))
    body = ndimage.binary_fill_holes(labels == 1 + int(np.argmax(sizes)))
    axis_xy = np.array([gx[body].mean(), gy[body].mean()])
    radius = float(np.sqrt(body.sum() * PITCH_M**2 / np.pi))
    for _ in range(AXIS_ITERATIONS):  # a handle joining the slice pulls the centroid: keep the disc of the body
        disc = body & (np.hypot(gx - axis_xy[0], gy - axis_xy[1]) <= radius)
        axis_xy = np.array([gx[disc].mean(), gy[disc].mean()])
    r = np.linalg.norm(v[:, :2] - axis_xy, axis=1)
    top_z = float(v[r <= RIM_RADIUS_FACTOR * radius, 2].max())
    far = v[r > HANDLE_RADIUS_FACTOR * radius]
    if len(far) == 0:
        raise GeometryError(f"{path}: no handle: no mesh point farther than {HANDLE_RADIUS_FACTOR} body radii "
                            f"({radius * 1000:.1f} mm) from the body axis")
    d = (far[:, :2] - axis_xy).mean(axis=0)
    d = np.array([*(d / np.linalg.norm(d)), 0.0])
    # the handle's hole in the vertical plane through the axis and the handle
    reach = float(np.max((far[:, :2] - axis_xy) @ d[:2])) + 4 * PITCH_M
    us = np.arange(0.0, reach, PITCH_M)
    zs = np.arange(lo[2] - 4 * PITCH_M, hi[2] + 4 * PITCH_M, PITCH_M)
    gu, gz = np.meshgrid(us, zs, indexing="ij")
    pts = np.stack([axis_xy[0] + gu.ravel() * d[0], axis_xy[1] + gu.ravel() * d[1], gz.ravel()], axis=1)
    outside = ~inside(pts).reshape(gu.shape)
    enclosed, labels = _enclosed(outside)
    wall_assumed = False
    if not enclosed:  # a gap in the wall behind the handle: bound the hole by the body's radius instead
        enclosed, labels = _enclosed(outside & (gu >= radius))
        wall_assumed = True
    if not enclosed:
        raise GeometryError(f"{path}: no handle hole in the plane through the body axis and the handle "
                            f"(direction {d[0]:+.3f}, {d[1]:+.3f}): the handle does not close a loop with the body")
    hole = labels == max(enclosed, key=lambda k: int((labels == k).sum()))
    u_c, z_c = float(gu[hole].mean()), float(gz[hole].mean())
    keypoints = {
        "bottom_center": np.array([axis_xy[0], axis_xy[1], lo[2]]),
        "top_center": np.array([axis_xy[0], axis_xy[1], top_z]),
        "handle_center": np.array([axis_xy[0] + u_c * d[0], axis_xy[1] + u_c * d[1], z_c]),
    }
    scale = mesh.report.scale  # keypoints are written in the file's units (the intake may have scaled it)
    return MugMeasure({k: p / scale for k, p in keypoints.items()}, radius, d, float(hole.sum() * PITCH_M**2), wall_assumed)


def _enclosed(outside: np.ndarray) -> tuple[list[int], np.ndarray]:
    """The labels of the regions of ``outside`` (2-D bool) that touch no edge of the grid, and the
    label image."""
    from scipy import ndimage

    labels, n = ndimage.label(outside)
    edge = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))) - {0}
    return [k for k in range(1, n + 1) if k not in edge], labels
