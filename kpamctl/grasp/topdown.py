"""Top-down rim grasps from an occupancy grid: fingers straddle a thin wall near the top.

Horizontal slab: from ``depth`` below the object's top to its top. Around the rim's vertical
axis (given, e.g. a mug's ``top_center`` keypoint, else the centroid of the occupied columns),
candidate closing directions are sampled at every ``yaw_step``; along each, the outermost material
run in the slab is the wall to grip, widened to the wall the camera saw when the observed depth
points are given (:func:`rim_wall`, :mod:`kpamctl.grasp.wall`). A candidate is kept when that wall
is thinner than the gripper's stroke allows and both fingers' columns (from the slab bottom to
above the top) are free of material. The closed width handed to the planner is the wall's extent
less :data:`SQUEEZE_VOXELS` voxels per side. The tool frame: z down (approach), x along the
closing direction (every gripper's fingers move along ee x, kpamctl.grasp.hand), both tilted about the rim's tangent by
the wall's lean (:func:`wall_lean`) so the flat pads lie along the wall.

Why the tilt: parallel flat pads closing on a wall that leans (a mug wider at the top than at its
base) touch it at the top on one side and lower down on the other; lifted, the mug turns in the
grasp until its wall lies flat between the pads, by the lean. Simulated on 50 test mugs hung on the
rack, mugs leaning 4–6.5° turned by about that at the lift, and their handles met the peg.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import math

import numpy as np

from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.wall import NOISE_MARGIN, WallSpan, measure_wall, ring_thickness, rim_points

if TYPE_CHECKING:
    from kpamctl.grasp.hand import Hand

FINGER_THICKNESS = 0.02  # m, along the closing direction (the WSG 50's finger: the default FingerColumns)
FINGER_WIDTH = 0.03  # m, across it
FINGER_CLEARANCE = 0.010  # m between the wall and each open finger, on the closing line
FINGER_TIP_BELOW_EE = 0.015  # m: the WSG 50 fingertips reach this far past the tool frame
PIECE_INFLATION_VOXELS = 0.5  # planning margin in voxels around the finger columns (the object pieces are exact)
FINGER_PAD = 0.004  # m of free space wanted around each finger's column, besides the voxel's own half-diagonal
LEAN_MAX_DEG = 12.0
"""Degrees: the largest wall lean a rim grasp follows (the procedural mugs lean from −2° to +6°)."""
LEAN_BAND_DEG = 60.0
"""Degrees either side of the direction to ``avoid`` (a mug's handle) left out of the lean fit."""
LEAN_FROM = 0.2
"""The lean is fitted from this fraction of the object's height above its bottom (clear of the
base's fillet) up to 1.5 voxels under its top (clear of the rim's rounding)."""
SQUEEZE_VOXELS = 1.0
"""Voxels per side that the closed fingers are commanded inside the gripped material's voxel
extent (rim and antipodal grasps alike): a pad commanded inside the surface stops on it, one
commanded outside never touches it, and a voxel model's surface is up to about a voxel off the
true one (half from voxelising, more from perception)."""
DOUBT_WEIGHT = 2.0
"""Score per metre of a wall's doubt (:class:`RimWall`): 5 mm of disagreement between the completed
wall and the observed one costs as much as 20 mm more distance from the handle earns."""


@dataclass(frozen=True)
class FingerColumns:
    """The open fingers as a rim grasp clears them (m): ``thickness`` along the closing direction,
    ``width`` across it, ``tip_below_ee`` how far the fingertips reach past the tool frame along
    the approach. Defaults: the WSG 50's finger (20 × 30 mm, tips 15 mm past ``ee``)."""

    thickness: float = FINGER_THICKNESS
    width: float = FINGER_WIDTH
    tip_below_ee: float = FINGER_TIP_BELOW_EE

    @classmethod
    def of(cls, hand: Hand) -> FingerColumns:
        """A robot's fingers read from its collision geometry (all of a finger's pieces; to 0.1 mm):
        the WSG 50 gives the defaults, the Franka Hand 26.0 × 22.0 mm, tips 9.5 mm past ``ee``."""
        fingers = [b for b in hand.boxes(hand.max_opening) if b.finger]
        width = max(float(b.hi[1] - b.lo[1]) for b in fingers)
        return cls(round(hand.finger_thickness(), 4), round(width, 4), round(hand.finger_reach(), 4))


WSG50_FINGERS = FingerColumns()
"""The default: the WSG 50's fingers."""


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp: tool-frame pose (world, m), closed and open finger openings (m), and a score."""

    T_world_ee: np.ndarray
    width: float
    open_width: float
    score: float


def topdown_grasps(grid: OccupancyGrid, *, max_opening: float = 0.11, depth: float = 0.015,
                   yaw_step_deg: float = 10.0, avoid: np.ndarray | None = None,
                   observed: np.ndarray | None = None, axis: np.ndarray | None = None,
                   fingers: FingerColumns = WSG50_FINGERS) -> list[GraspCandidate]:
    """Ranked top-down grasps on ``grid`` (world frame, z up) for a gripper of stroke
    ``max_opening`` (m) and ``fingers`` (:meth:`FingerColumns.of` a robot's hand). ``avoid``: a world point (e.g. a
    mug's handle keypoint) to keep the gripper away from; candidates far from it rank first.
    ``axis``: a world point on the rim's vertical axis (e.g. a mug's ``top_center`` keypoint);
    default: the centroid of the occupied voxels, which a handle pulls aside (docs/grasping.md).
    ``observed``: the depth points the camera saw of the object (P×3, world, m), when known: the
    wall the fingers open around is then also as thick as the sensor saw it (:func:`rim_wall`).

    Finger columns must be free of voxels with a pad around them: half a voxel diagonal, the
    pieces' possible inflation and FINGER_PAD; when no candidate passes, the pad shrinks step by
    step (the planner's clearance rows still keep the fingers off the object)."""
    vs = grid.voxel_size
    idx = np.argwhere(grid.occupancy.astype(bool))
    if len(idx) == 0:
        return []
    centres = grid.origin + (idx + 0.5) * vs
    placed = _placed_grasps(grid, centres, max_opening, depth, yaw_step_deg, avoid, observed, axis, fingers.width)
    for voxels, extra in ((PIECE_INFLATION_VOXELS, FINGER_PAD), (PIECE_INFLATION_VOXELS, FINGER_PAD / 2), (0.5, 0.0), (0.0, 0.0)):
        pad = vs * (0.71 + voxels) + extra
        found = [g for g, d, opening in placed
                 if _fingers_free(centres, g.T_world_ee[:3, 3], d, opening, low=g.T_world_ee[2, 3] - fingers.tip_below_ee - 0.005,
                                  pad=pad, fingers=fingers)]
        if found:
            return sorted(found, key=lambda g: -g.score)
    return []


@dataclass(frozen=True)
class RimWall:
    """The wall a rim grasp opens around along one closing direction: ``inner`` and ``outer``
    (m along it from the vertical axis), the thickest plausible wall; ``grip_inner`` and
    ``grip_outer``, the thinnest (where material surely is: the closed pads are commanded inside
    it, so they reach the true wall whichever of the plausible walls it is); and ``doubt`` (m):
    how far the completion and the observation disagree there (0 when they agree; the ring's
    thickness where the camera saw too little); grasps with less doubt rank first."""

    inner: float
    outer: float
    doubt: float
    grip_inner: float
    grip_outer: float


def rim_wall(grid_inner: float, grid_outer: float, seen: WallSpan | None, ring: float | None) -> RimWall:
    """The wall (m from the axis) the fingers must clear: the completed grid's run from
    ``grid_inner`` to ``grid_outer``, widened to the observed span ``seen`` (each end by
    NOISE_MARGIN) and to at least the rim-wide observed thickness ``ring`` (m, plus NOISE_MARGIN
    at both ends) inwards from the outer surface: the thicker of the plausible walls."""
    inner, outer = grid_inner, grid_outer
    grip_inner, grip_outer = grid_inner, grid_outer
    if seen is not None:
        outer = max(outer, seen.outer + NOISE_MARGIN)
        inner = min(inner, seen.inner - NOISE_MARGIN)
        grip_inner, grip_outer = max(grid_inner, seen.inner), min(grid_outer, seen.outer)
    if ring is not None:
        inner = min(inner, outer - ring - 2 * NOISE_MARGIN)
    if seen is None:
        doubt = ring if ring is not None else 0.0
    else:
        doubt = max(abs(seen.outer - grid_outer), abs(seen.inner - grid_inner))
    return RimWall(float(inner), float(outer), float(doubt), float(grip_inner), float(grip_outer))


def _placed_grasps(grid: OccupancyGrid, centres: np.ndarray, max_opening: float, depth: float, yaw_step_deg: float,
                   avoid: np.ndarray | None, observed: np.ndarray | None,
                   axis: np.ndarray | None, finger_width: float = FINGER_WIDTH) -> list[tuple[GraspCandidate, np.ndarray, float]]:
    """Every yaw's rim grasp within the stroke, before the finger-room check: the candidate, its
    closing direction (2,) and its open width (m) without the extra approach room. ``centres``:
    the occupied voxels' centres (world, m)."""
    vs = grid.voxel_size
    top = centres[:, 2].max() + vs / 2
    slab = centres[centres[:, 2] >= top - depth]
    axis_xy = centres[:, :2].mean(axis=0) if axis is None else np.asarray(axis, dtype=float)[:2]
    rim = rim_points(observed, top) if observed is not None else np.zeros((0, 3))
    ring = ring_thickness(rim, axis_xy) if len(rim) else None
    lean = wall_lean(grid, axis_xy, avoid)
    c_lean, s_lean = math.cos(lean), math.sin(lean)
    out: list[tuple[GraspCandidate, np.ndarray, float]] = []
    for yaw in np.radians(np.arange(0.0, 360.0, yaw_step_deg)):
        d = np.array([np.cos(yaw), np.sin(yaw)])
        # material along the ray from the axis outward, within the slab and a finger-width band
        rel = slab[:, :2] - axis_xy
        along = rel @ d
        across = np.abs(rel @ np.array([-d[1], d[0]]))
        band = slab[(across <= finger_width / 2) & (along > 0)]
        if len(band) == 0:
            continue
        s = (band[:, :2] - axis_xy) @ d
        outer = s.max() + vs / 2
        run = s[s >= outer - 0.02]  # the outermost wall, at most 2 cm thick
        wall = rim_wall(run.min() - vs / 2, outer, measure_wall(rim, axis_xy, float(yaw)) if len(rim) else None, ring)
        width = wall.outer - wall.inner
        # the pads close on the thinnest plausible wall (commanded SQUEEZE_VOXELS inside it) and
        # open around the thickest, both about one centre
        squeeze = SQUEEZE_VOXELS * vs
        grip_lo, grip_hi = wall.grip_inner + squeeze, wall.grip_outer - squeeze
        centre_s = (grip_lo + grip_hi) / 2 if grip_hi > grip_lo else (wall.grip_inner + wall.grip_outer) / 2
        closed = max(grip_hi - grip_lo, 0.0)
        open_width = 2 * (max(centre_s - wall.inner, wall.outer - centre_s) + FINGER_CLEARANCE)
        if open_width > max_opening:
            continue
        centre = np.array([*(axis_xy + centre_s * d), top - depth / 2 - 0.005])
        radial = np.array([d[0], d[1], 0.0])
        x = c_lean * radial - s_lean * np.array([0.0, 0.0, 1.0])  # along the wall's normal
        z = -(s_lean * radial + c_lean * np.array([0.0, 0.0, 1.0]))  # down along the wall
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        T[:3, 3] = centre
        score = -abs(width - 0.01) - DOUBT_WEIGHT * wall.doubt
        if avoid is not None:
            score += 0.5 * float(np.linalg.norm(centre[:2] - avoid[:2]))
        out.append((GraspCandidate(T, float(closed), float(min(max_opening, open_width + 0.01)), score), d, open_width))
    return out


def wall_lean(grid: OccupancyGrid, axis_xy: np.ndarray, avoid: np.ndarray | None = None) -> float:
    """The outer wall's lean from the vertical (rad; positive: wider at the top), the slope of a
    least-squares line through the outer radius (from the vertical axis through ``axis_xy``, m) of
    each layer's occupied voxels in 15° sectors, leaving out the sectors within LEAN_BAND_DEG of
    ``avoid`` (the handle) and the base and rim (LEAN_FROM); at most LEAN_MAX_DEG either way, 0
    when fewer than three layers remain."""
    occ = np.asarray(grid.occupancy, dtype=bool)
    idx = np.argwhere(occ)
    if not len(idx):
        return 0.0
    vs = grid.voxel_size
    c = grid.origin + (idx + 0.5) * vs
    bottom, top = c[:, 2].min() - vs / 2, c[:, 2].max() + vs / 2
    rel = c[:, :2] - np.asarray(axis_xy, float)[:2]
    r = np.linalg.norm(rel, axis=1) + vs / 2
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    keep = (c[:, 2] >= bottom + LEAN_FROM * (top - bottom)) & (c[:, 2] <= top - 1.5 * vs)
    if avoid is not None:
        h = np.asarray(avoid, float)[:2] - np.asarray(axis_xy, float)[:2]
        off = np.abs(np.angle(np.exp(1j * (ang - math.atan2(h[1], h[0])))))
        keep &= off > math.radians(LEAN_BAND_DEG)
    if len(np.unique(idx[keep, 2])) < 3:
        return 0.0
    sector = np.floor((ang[keep] + math.pi) / math.radians(15.0)).astype(int)
    key = idx[keep, 2] * 100 + sector
    order = np.argsort(key, kind="stable")
    key, rk, zk = key[order], r[keep][order], c[keep, 2][order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    outer = np.maximum.reduceat(rk, starts)  # each layer's outer radius, sector by sector
    z = zk[starts]
    slope = np.polyfit(z, outer, 1)[0]
    return float(np.clip(math.atan(slope), -math.radians(LEAN_MAX_DEG), math.radians(LEAN_MAX_DEG)))


def _fingers_free(centres: np.ndarray, centre: np.ndarray, d: np.ndarray, open_width: float, low: float, pad: float,
                  fingers: FingerColumns = WSG50_FINGERS) -> bool:
    """No voxel centre within ``pad`` of either open finger's column (from ``low``, below the
    fingertips, up): the voxel's own extent and a planning margin around the finger."""
    near = centres[centres[:, 2] >= low - pad]
    rel = near[:, :2] - centre[:2]
    along = rel @ d
    across = np.abs(rel @ np.array([-d[1], d[0]]))
    for side in (1.0, -1.0):
        lo, hi = sorted((side * open_width / 2, side * (open_width / 2 + fingers.thickness)))
        if np.any((along >= lo - pad) & (along <= hi + pad) & (across <= fingers.width / 2 + pad)):
            return False
    return True
