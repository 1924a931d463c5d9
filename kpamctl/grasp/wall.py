"""How thick a rim's wall is where the camera saw it: the radial extent of the observed depth points
near the rim, along one closing direction, and the rim-wide thickness a robust grasp allows for.

The completion network learned walls of 3–6 mm; a scanned mug's are 8–15 mm and the completion
thins them. The depth points are the sensor's own: near the rim's top the camera sees the top
annulus all round, the outside of the near wall and the inside of the far wall, so the points
within :data:`RIM_BAND` of the top, in a narrow sector about a closing direction, span the wall
from its inner to its outer surface (radially, from the object's vertical axis). The camera
under-reads that span: on the near side it misses the inner surface's steep part, on the far side
the outer's. A mug's wall is about as thick all round, so :func:`ring_thickness` takes the
thickest well-observed sector as the thickness every direction must allow for. Lengths in metres,
angles in radians; points and axes in the world frame, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RIM_BAND = 0.010
"""m below the object's top: observed points this high are taken to be the rim's wall (the rim's
rounding and the wall just under it; a handle joins the body lower down)."""
SECTOR_HALF_ANGLE = math.radians(6.0)
"""rad either side of a closing direction: the points measured for it (at a 40 mm radius, 4 mm of
arc either side, so the wall's curvature adds under 0.2 mm to its radial extent)."""
MIN_POINTS = 12
"""Observed points a sector needs for its measurement to count; fewer: unobserved there."""
TRIM = 0.05
"""Fraction of a sector's points left off at each end of the radial range: isolated noise, and most
of the depth noise's spread (1.6 σ each end of a Gaussian)."""
NOISE_MARGIN = 0.002
"""m added to a measured wall on each side it was measured: about twice the depth noise's σ at the
camera's 0.6–0.8 m (σ_z = 1.5e-3 · z² m: 0.5–1 mm), of which the trimmed ends leave part."""
MAX_WALL = 0.025
"""m: the thickest wall a sector's measurement may report (a mug's is at most about 15 mm); more is
the interior's floor or the handle seen through the sector, not a wall."""


@dataclass(frozen=True)
class WallSpan:
    """The observed wall along one closing direction: ``inner`` and ``outer`` radial distances (m)
    from the vertical axis, from ``points`` observed depth points."""

    inner: float
    outer: float
    points: int

    @property
    def thickness(self) -> float:
        """m: the wall's radial extent as observed."""
        return self.outer - self.inner


def rim_points(points: np.ndarray, top_z: float, band: float = RIM_BAND) -> np.ndarray:
    """The observed points (P×3, world, m) within ``band`` (m) below ``top_z`` (m) and not above it
    by more than the band (depth noise), as P'×3."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return p[(p[:, 2] >= top_z - band) & (p[:, 2] <= top_z + band)]


def measure_wall(rim: np.ndarray, axis_xy: np.ndarray, yaw: float,
                 half_angle: float = SECTOR_HALF_ANGLE) -> WallSpan | None:
    """The wall's radial span (m from the axis through ``axis_xy``) seen in the sector of
    ``half_angle`` (rad) about the direction ``yaw`` (rad, about world z), from the rim's observed
    points ``rim`` (P×3, :func:`rim_points`); None with fewer than :data:`MIN_POINTS` points, or a
    span thicker than :data:`MAX_WALL`."""
    rel = np.asarray(rim, dtype=float)[:, :2] - np.asarray(axis_xy, dtype=float)[:2]
    off = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - yaw)))
    r = np.linalg.norm(rel[np.abs(off) <= half_angle], axis=1)
    if len(r) < MIN_POINTS:
        return None
    inner, outer = np.quantile(r, [TRIM, 1.0 - TRIM])
    if outer - inner > MAX_WALL:
        return None
    return WallSpan(float(inner), float(outer), int(len(r)))


def ring_thickness(rim: np.ndarray, axis_xy: np.ndarray, step: float = math.radians(10.0)) -> float | None:
    """m: the thickest wall measured in any well-observed sector around the rim (sectors every
    ``step`` rad; each under-reads the wall, seeing one of its faces), the thickness a robust grasp
    allows for in every direction; None when no sector has enough points."""
    spans = [measure_wall(rim, axis_xy, yaw) for yaw in np.arange(0.0, 2 * math.pi, step)]
    seen = [s.thickness for s in spans if s is not None]
    return max(seen) if seen else None
