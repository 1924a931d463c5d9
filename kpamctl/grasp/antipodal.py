"""Antipodal grasps on the completed object: sampled on its surface, checked against the hand's
geometry, the object and the scene, ranked by quality, room and reachability.

Sampling: surface points with outward normals (:mod:`kpamctl.grasp.surface`) are drawn with a
seeded generator; each gives a closing direction ``x = −n`` (into the object). A ray from the point
along ``x`` through the occupancy finds where it leaves material (the first and the last exit within
the gripper's stroke): each exit is a contact pair, its midpoint the first guess of the grasp centre.
The approach ``z`` (the tool frame's z) is chosen perpendicular to ``x`` as the spec's
``grasp.approach`` asks (:data:`APPROACH_CONES_DEG`): ``top_down`` within a cone around straight
down, ``side`` within a band around the horizontal, ``any`` every 45° about ``x``.

Evaluation of a tool frame (origin on the closing line, between the pads; z = approach,
x = closing): everything in the space between the open finger pads (:class:`~kpamctl.grasp.hand.PadRegion`)
is what the closing fingers squeeze; the frame is re-centred on that material's extent along x and
the opening set to its width plus :data:`FINGER_CLEARANCE` per side (at least
:data:`MIN_FINGER_CLEARANCE`, or :data:`MARGIN_VOXELS` voxels, when the stroke is short). The grasp is rejected when

- any hand piece (fingers at that opening, housing, flange, last link), swept back along the
  approach by the pregrasp distance, comes within :data:`HAND_PAD` (at least
  :data:`MARGIN_VOXELS` voxels) of an occupied voxel;
- the contact patches' mean outward normals make more than the friction cone's half-angle
  (:data:`~kpamctl.grasp.contact.FRICTION_CONE`) with the closing line;
- a hand piece comes closer than ``clearance`` to the scene at the grasp or along the approach line.

Voxels are treated as cubes (their projection on the tool axes), so the checks are conservative.
The closed width handed to the planner is the squeezed extent less :data:`SQUEEZE_VOXELS` voxels per
side: a finger commanded inside the surface stops on it (contact), one commanded short of it never
touches.

Ranking (lower cost first, :data:`WEIGHTS`): thin squeezed material (a wall, under
:data:`THICK_VOXELS` voxels, puts a finger inside the object), the worse contact angle over the
cone's half-angle and the contact patches' normal spread (an edge or a tight curve), the lack of
room (open hand to the object, up to :data:`ROOM_GOOD`), the closing line's distance from the
object's centroid over the object's radius (a grasp far from the centre swings), and, with a
reference configuration, the IK solution's closeness to the joint limits; grasps without an IK
solution are dropped. Before IK, near-duplicates are suppressed and the scene is checked (a grasp
whose hand meets it is retried a little further back along its approach). Both 180° turns of a grasp about its approach (the same finger geometry) are
kept: they differ in the wrist, which matters for the place.

The evaluation of one tool frame, its constants and the ranking cost are in
:mod:`kpamctl.grasp.antipodal_frame`; sampling, approaches, suppression, the scene and IK are here.

Units: metres, radians; world frame.

Why one module: sampling, suppression, the scene check and IK of antipodal grasps work on one
sampling context; the evaluation of one tool frame and its constants are in antipodal_frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence, Union

import coal
import numpy as np

from kpamctl.geometry.bodies import Body
from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.antipodal_frame import WEIGHTS, _HAND_OBJECT, _Context, _Frame
from kpamctl.grasp.hand import FLIP_ABOUT_APPROACH, Hand
from kpamctl.grasp.hold import GRIP_SAFETY
from kpamctl.grasp.pad_physics import GRAVITY
from kpamctl.grasp.surface import Surface, grid_surface
from kpamctl.grasp.topdown import GraspCandidate

# Re-exported: the evaluation's constants and the hold check live in kpamctl.grasp.antipodal_frame
# (patch them there: its code reads them); the names here keep every existing import working.
from kpamctl.grasp.antipodal_frame import (  # noqa: F401
    FINGER_CLEARANCE, FRICTION_CONE, HAND_PAD, JITTER, JITTER_DEG, MARGIN_VOXELS, MIN_FINGER_CLEARANCE, PATCH_VOXELS,
    ROOM_GOOD, SAFE_ANGLE_DEG, SOLE_ABOVE, SOLE_BELOW, SOLE_PENALTY, SQUEEZE_VOXELS, THICK_VOXELS, UNSAFE_PENALTY,
    gravity_torque,
)

APPROACH_CONES_DEG = {"top_down": 25.0, "side": 20.0, "any": 180.0}
"""Degrees: ``top_down`` approaches within this of straight down, ``side`` within this of horizontal."""
AVOID_DEG = 45.0
"""Degrees: closing lines keep at least this far (horizontally) from the direction of the part
grasps across the body avoid (``Category.body_grasp_avoid``). A mug's handle spans about ±20°
around the body at its root and a pad about ±15°, so at 45° the pads land clear of it with ~10°
for the perceived handle's direction error."""
POINT_SHARE = {"top_down": 1.0, "side": 0.5, "any": 0.25}
"""Share of ``n_samples`` surface points sampled per approach: a side closing line is tried with four
approaches (both ways, level and tilted down) and an ``any`` one with eight, a top-down one with
one, so that each evaluates a similar number of frames (a frame costs milliseconds)."""
TILT_DEG = 12.5
"""Extra approach tilts tried about the closing line (±), inside the cone."""
NMS_DISTANCE = 0.01
"""m: a grasp this close to a better one (and within NMS_ANGLE_DEG of its orientation) is a duplicate."""
NMS_ANGLE_DEG = 20.0
LIFT_STEP = 0.005
"""m: a grasp whose hand meets the scene is retried this much further back along its approach ..."""
LIFT_MAX = 0.02
"""m: ... up to this far."""
# The hold check's safety factor is the grip-force sizing's (kpamctl.grasp.hold.GRIP_SAFETY): a
# grasp is kept when the pads at the gripper's rated force hold gravity's torque about its closing
# axis that many times over, so that the plan can grip hard enough for the carry.

Clearance = Union[float, Callable[[Body], float]]
"""m the hand keeps from the scene: one figure, or one per scene body."""


@dataclass(frozen=True)
class AntipodalGrasp:
    """One grasp and what ranked it."""

    candidate: GraspCandidate
    angle: float
    """rad: the larger angle between the closing line and a contact patch's outward normal."""
    robust_angle: float
    """rad: the largest such angle over the grasp's jittered poses (:data:`JITTER`)."""
    room: float
    """m: the open, swept hand's distance to the object's voxels."""
    offset: float
    """m: distance of the object's centroid from the closing line."""
    reach: float | None
    """Smallest joint-limit margin of the grasp's IK solution, as a fraction of the range (0 … 0.5)."""



def antipodal_grasps(grid: OccupancyGrid, hand: Hand, **kwargs) -> list[GraspCandidate]:
    """Ranked antipodal grasps (best first) on ``grid``; see :func:`sample_antipodal`."""
    return [g.candidate for g in sample_antipodal(grid, hand, **kwargs)]


def sample_antipodal(grid: OccupancyGrid, hand: Hand, *, surface: Surface | None = None, approach: str = "top_down",
                     pregrasp_offset: float = 0.10, scene: Sequence[Body] = (), clearance: Clearance = 0.0,
                     q_ref: np.ndarray | None = None, n_samples: int = 300, seed: int = 0,
                     max_candidates: int = 8, max_ik: int = 16, reasons: dict[str, int] | None = None,
                     sole_top_z: float | None = None, mass: float | None = None,
                     grip_force: float | None = None, com: np.ndarray | None = None,
                     avoid_direction: np.ndarray | None = None) -> list[AntipodalGrasp]:
    """Antipodal grasps on the occupancy ``grid`` (world, z up) for ``hand``, best first.

    ``surface``: the object's surface samples (default: the grid's exposed faces). ``approach``:
    ``top_down``, ``side`` or ``any``. ``pregrasp_offset`` (m): the straight approach the hand sweeps.
    ``scene``: static world bodies the hand must keep ``clearance`` (m, or a function of the body
    giving it) from at the grasp and along the approach. ``q_ref`` (rad): with it, each of the best ``max_ik`` grasps is solved by IK from
    there and the unreachable ones are dropped. ``reasons``: a dict to count rejections in (by
    reason). ``sole_top_z`` (m, world): where a perceived sole ends; grasps whose fingertips end
    just under it rank after the others (:data:`SOLE_BELOW`). ``mass`` (kg): with it, a grasp is kept
    only when the pads pressing with ``grip_force`` (N; default the gripper's maximum) hold gravity's torque about its closing axis,
    the object's centre of mass at ``com`` (m, world; default: the grid's centroid), with
    :data:`~kpamctl.grasp.hold.GRIP_SAFETY` times over; grasps nearer it rank first.
    ``avoid_direction`` (horizontal unit vector, world): closing lines whose horizontal part lies
    within :data:`AVOID_DEG` of it (either way) are not sampled. Deterministic for a given ``seed``."""
    if approach not in APPROACH_CONES_DEG:
        raise ValueError(f"grasp approach must be one of {', '.join(APPROACH_CONES_DEG)}, got {approach!r}")
    occ = np.asarray(grid.occupancy, dtype=bool)
    idx = np.argwhere(occ)
    if not len(idx):
        return []
    surface = surface if surface is not None else grid_surface(grid)
    if not len(surface.points):
        return []
    reasons = {} if reasons is None else reasons
    ctx = _Context(grid, occ, grid.origin + (idx + 0.5) * grid.voxel_size, surface, hand, pregrasp_offset, reasons, sole_top_z)
    if com is not None:
        ctx.centroid = np.asarray(com, dtype=float)
    if mass is not None:
        force = hand.max_grip_force if grip_force is None else grip_force
        ctx.weight, ctx.torque_limit = mass * GRAVITY, hand.pad_physics().torsion_capacity(force) / GRIP_SAFETY
    cone = math.radians(APPROACH_CONES_DEG[approach])
    usable = np.flatnonzero(_closing_ok(-surface.normals, approach, cone))
    reasons["normal outside the approach cone"] = len(surface.points) - len(usable)
    if avoid_direction is not None:
        keep = _off_direction(-surface.normals[usable], np.asarray(avoid_direction, float))
        reasons["closing towards the part to avoid"] = int((~keep).sum())
        usable = usable[keep]
    rng = np.random.default_rng(seed)
    n_points = max(1, int(round(n_samples * POINT_SHARE[approach])))
    picks = rng.choice(usable, size=min(n_points, len(usable)), replace=False) if len(usable) else usable
    found: list[_Frame] = []

    def palm_blocked(T: np.ndarray) -> bool:  # such a grasp fails in _lift_clear whatever its evaluation
        return bool(scene) and not _palm_room(ctx, T, scene, clearance)

    for i in np.sort(picks):
        p, n = surface.points[i], surface.normals[i]
        x = -n / np.linalg.norm(n)
        exits = _exits(ctx, p, x)
        if not exits:
            _count(reasons, "no exit within the stroke")
            continue
        bases, tilted = _approach_frames(x, approach, cone)
        for t in exits:
            for R in bases:
                made = ctx.evaluate(p + 0.5 * t * x, R, veto=palm_blocked)
                if isinstance(made, str) and made == _HAND_OBJECT:  # tilting the approach about the closing line may clear it
                    for R2 in tilted(R):
                        made = ctx.evaluate(p + 0.5 * t * x, R2, veto=palm_blocked)
                        if isinstance(made, _Frame):
                            break
                if isinstance(made, _Frame):
                    found.append(made)
                else:
                    _count(reasons, made)
    found.sort(key=lambda f: f.cost)
    kept = _Suppressor()
    out: list[AntipodalGrasp] = []
    ik_tried = 0
    for frame in found:
        if kept.duplicate(frame):
            continue
        if scene:
            lifted = _lift_clear(ctx, frame, scene, clearance)
            if lifted is None:
                _count(reasons, "hand meets the scene")
                continue
            frame = lifted
            if kept.duplicate(frame):
                continue
        kept.add(frame)
        for T in (frame.T, frame.T @ FLIP_ABOUT_APPROACH):  # the wrist turned 180° about the approach
            if scene and not _scene_clear(T, hand, frame.opening, scene, clearance, pregrasp_offset):
                _count(reasons, "hand meets the scene")
                continue
            reach = None
            cost = frame.cost
            if q_ref is not None:
                if ik_tried >= max_ik:
                    continue
                ik_tried += 1
                reach = _reach(hand, T, q_ref)
                if reach is None:
                    _count(reasons, "no IK solution")
                    continue
                cost += WEIGHTS["reach"] * (1.0 - 2.0 * reach)
            cand = GraspCandidate(T, frame.width, frame.opening, -cost)
            out.append(AntipodalGrasp(cand, frame.angle, frame.robust, frame.room, frame.offset, reach))
        if len(out) >= 2 * max_candidates or (q_ref is not None and ik_tried >= max_ik):
            break
    out.sort(key=lambda g: -g.candidate.score)
    return out[:max_candidates]


def _lift_clear(ctx: "_Context", frame: "_Frame", scene: Sequence[Body], clearance: Clearance) -> "_Frame | None":
    """``frame``, or the same closing line moved back along the approach by up to LIFT_MAX (the
    pads are longer than most contacts need), re-evaluated, whose hand keeps ``clearance`` from the
    scene; None when no such move works."""
    T = frame.T
    def palm_meets(Tf: np.ndarray) -> bool:  # then the whole hand does: no need to evaluate the grasp
        return not _scene_clear(Tf, ctx.hand, frame.opening, scene, clearance, ctx.offset, palm_only=True)

    for lift in np.arange(0.0, LIFT_MAX + 1e-9, LIFT_STEP):
        f = frame if lift == 0.0 else ctx.evaluate(T[:3, 3] - lift * T[:3, 2], T[:3, :3], veto=palm_meets)
        if isinstance(f, _Frame) and _scene_clear(f.T, ctx.hand, f.opening, scene, clearance, ctx.offset):
            return f
    return None


def _palm_room(ctx: "_Context", T_grasp: np.ndarray, scene: Sequence[Body], clearance: Clearance) -> bool:
    """Whether the palm (the hand less its fingers, which the opening does not move) keeps
    ``clearance`` from the scene at some lift :func:`_lift_clear` may try for the grasp
    ``T_grasp`` (4×4, world): when at none, the grasp fails there whatever its evaluation."""
    T = T_grasp.copy()
    for lift in np.arange(0.0, LIFT_MAX + 1e-9, LIFT_STEP):
        T[:3, 3] = T_grasp[:3, 3] - lift * T_grasp[:3, 2]
        if _scene_clear(T, ctx.hand, ctx.hand.max_opening, scene, clearance, ctx.offset, palm_only=True):
            return True
    return False


def _count(reasons: dict[str, int], why: str) -> None:
    reasons[why] = reasons.get(why, 0) + 1


def _exits(ctx: _Context, p: np.ndarray, x: np.ndarray) -> list[float]:
    """Distances (m) along ``x`` from the surface point ``p`` at which the ray leaves the material:
    the first and the last exit within the stroke (less the finger clearances)."""
    vs = ctx.vs
    reach = ctx.hand.max_opening - 2 * ctx.min_clear
    t = np.arange(0.25 * vs, reach + 0.5 * vs, 0.25 * vs)  # past the stroke by a step: evaluate() judges the width
    ijk = np.floor((p + t[:, None] * x - ctx.grid.origin) / vs).astype(int)
    ok = np.all((ijk >= 0) & (ijk < np.array(ctx.occ.shape)), axis=1)
    filled = np.zeros(len(t), dtype=bool)
    filled[ok] = ctx.occ[ijk[ok, 0], ijk[ok, 1], ijk[ok, 2]]
    leave = np.flatnonzero(filled[:-1] & ~filled[1:])
    if not len(leave):
        return []
    exits = (t[leave] + t[leave + 1]) / 2
    return sorted({float(exits[0]), float(exits[-1])})


def _closing_ok(x: np.ndarray, approach: str, cone: float) -> np.ndarray:
    """Which closing directions (N×3 unit) admit an approach honouring ``approach``: a top-down
    approach needs the closing line within ``cone`` of horizontal; side and any approaches take all."""
    if approach == "top_down":
        return np.abs(x[:, 2]) <= math.sin(cone) + 1e-9
    return np.ones(len(x), dtype=bool)


def _approach_frames(x: np.ndarray, approach: str, cone: float):
    """Tool rotations (columns x, y, z) with closing axis ``x`` whose approach z honours
    ``approach``: the untilted ones, and a function giving a rotation's tilted variants (the
    approach turned about ``x`` by ±TILT_DEG, where that stays inside the cone)."""
    down = np.array([0.0, 0.0, -1.0])
    if approach == "top_down":
        zp = down - (down @ x) * x
        bases = [zp / np.linalg.norm(zp)]
        ok = lambda z: float(z @ down) >= math.cos(cone) - 1e-12  # noqa: E731
    elif approach == "side":
        side = np.cross(x, down)
        if np.linalg.norm(side) < 1e-6:  # vertical closing line: any horizontal approach
            bases = [np.array([math.cos(a), math.sin(a), 0.0]) for a in np.radians(np.arange(0.0, 360.0, 45.0))]
        else:
            s = side / np.linalg.norm(side)
            bases = [s, _tilted_down(s, x), -s, _tilted_down(-s, x)]
        ok = lambda z: abs(float(z[2])) <= math.sin(cone) + 1e-12  # noqa: E731
    else:
        ref = down if abs(x @ down) < 0.9 else np.array([1.0, 0.0, 0.0])
        z0 = ref - (ref @ x) * x
        z0 /= np.linalg.norm(z0)
        w = np.cross(x, z0)
        bases = [z0 * math.cos(a) + w * math.sin(a) for a in np.radians(np.arange(0.0, 360.0, 45.0))]
        ok = lambda z: True  # noqa: E731

    def frame(z: np.ndarray) -> np.ndarray:
        return np.column_stack([x, np.cross(z, x), z])

    def tilted(R: np.ndarray) -> list[np.ndarray]:
        z, w = R[:, 2], R[:, 1]  # turning z about x moves it towards ±y
        out = []
        for t in (math.radians(TILT_DEG), -math.radians(TILT_DEG)):
            zt = z * math.cos(t) - w * math.sin(t)
            if ok(zt):
                out.append(frame(zt))
        return out

    return [frame(z) for z in bases if ok(z)], tilted


def _off_direction(x: np.ndarray, avoid: np.ndarray) -> np.ndarray:
    """Which closing directions (N×3) have a horizontal part at least AVOID_DEG from ±``avoid``
    (horizontal unit vector); nearly vertical ones (a horizontal part under 0.3) all pass."""
    h = x.copy()
    h[:, 2] = 0.0
    n = np.linalg.norm(h, axis=1)
    cos = np.abs(h @ avoid) / np.maximum(n, 1e-12)
    return (n < 0.3) | (cos <= math.cos(math.radians(AVOID_DEG)))


def _tilted_down(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The approach ``z`` turned about the closing axis ``x`` by TILT_DEG towards straight down: a
    side grasp from a little above keeps the wrist that much higher over the support (for a
    grasp low on a short object, the difference between the wrist clearing the table and not)."""
    w = np.cross(z, x)
    t = math.radians(TILT_DEG) * (1.0 if w[2] > 0 else -1.0)
    zt = z * math.cos(t) - w * math.sin(t)
    return zt / np.linalg.norm(zt)


class _Suppressor:
    """Non-maximum suppression over grasps taken best first: a grasp within NMS_DISTANCE and
    NMS_ANGLE_DEG of a kept one (a 180° turn about the approach counts as the same) is a duplicate."""

    def __init__(self) -> None:
        self.cos_limit = math.cos(math.radians(NMS_ANGLE_DEG))
        self.centres, self.xs, self.zs = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))

    def duplicate(self, f: _Frame) -> bool:
        near = np.linalg.norm(self.centres - f.T[:3, 3], axis=1) <= NMS_DISTANCE
        same = near & (np.abs(self.xs @ f.T[:3, 0]) >= self.cos_limit) & (self.zs @ f.T[:3, 2] >= self.cos_limit)
        return bool(same.any())

    def add(self, f: _Frame) -> None:
        self.centres = np.vstack([self.centres, f.T[:3, 3]])
        self.xs = np.vstack([self.xs, f.T[:3, 0]])
        self.zs = np.vstack([self.zs, f.T[:3, 2]])


def _scene_clear(T: np.ndarray, hand: Hand, opening: float, scene: Sequence[Body], clearance: Clearance, offset: float,
                 palm_only: bool = False) -> bool:
    """Every hand piece at least ``clearance`` (m; or ``clearance(body)``) from every scene body at the grasp, halfway
    along the approach and at the pregrasp pose. ``palm_only``: only the pieces that do not move with
    the opening (a check that holds whatever ``opening`` is)."""
    request = coal.DistanceRequest()
    result = coal.DistanceResult()
    needs = [clearance(body) if callable(clearance) else clearance for body in scene]
    boxes = hand.boxes(opening)
    for s in (0.0, 0.5, 1.0):
        Tp = T.copy()
        Tp[:3, 3] -= s * offset * T[:3, 2]
        for box, piece in zip(boxes, hand.pieces(opening)):
            if palm_only and box.finger:
                continue
            corners = np.array([[a, b, c] for a in (box.lo[0], box.hi[0]) for b in (box.lo[1], box.hi[1]) for c in (box.lo[2], box.hi[2])])
            world = corners @ Tp[:3, :3].T + Tp[:3, 3]
            plo, phi = world.min(axis=0), world.max(axis=0)
            Tw = Tp @ piece.T_ee_piece
            for body, need in zip(scene, needs):
                blo, bhi = _body_aabb(body)
                gap = np.maximum(np.maximum(blo - phi, plo - bhi), 0.0)
                if np.linalg.norm(gap) >= need:
                    continue
                result.clear()
                d = coal.distance(piece.shape, _tf(Tw), body.shape, _tf(body.T_parent_body), request, result)
                if d < need:
                    return False
    return True


def _body_aabb(body: Body) -> tuple[np.ndarray, np.ndarray]:
    """World-aligned bounding box of a static body (m)."""
    T = body.T_parent_body
    c = T[:3, :3] @ body.aabb_center + T[:3, 3]
    half = np.abs(T[:3, :3]) @ body.aabb_half
    return c - half, c + half


def _tf(T: np.ndarray) -> coal.Transform3s:
    tf = coal.Transform3s()
    tf.setRotation(T[:3, :3])
    tf.setTranslation(T[:3, 3])
    return tf


def _reach(hand: Hand, T: np.ndarray, q_ref: np.ndarray) -> float | None:
    """Smallest joint-limit margin (fraction of each joint's range) of an IK solution for ``T``
    from ``q_ref``; None when IK finds none."""
    from kpamctl.robot.ik import solve_ik

    robot = hand.robot
    ik = solve_ik(robot, T, q_ref, max_iterations=60)
    if not ik.success:
        return None
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    return float(np.min(np.minimum(ik.q - lo, hi - ik.q) / (hi - lo)))