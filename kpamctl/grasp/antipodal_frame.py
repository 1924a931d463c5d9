"""One antipodal grasp frame evaluated (:class:`_Context`, used by :mod:`kpamctl.grasp.antipodal`):
the run of material the closing pads squeeze and the opening around it, the open hand's room to
the object, the contact patches and the friction cone, the hold check (gravity's torque about the
closing axis, :func:`gravity_torque`), the robust angle over jittered poses, and the ranking cost.
The constants here are the evaluation's and the ranking's; they are read from this module's
globals at call time (and re-exported by :mod:`kpamctl.grasp.antipodal`). ``_Context``,
``_Frame`` and ``_HAND_OBJECT`` are private to :mod:`kpamctl.grasp` by convention."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.contact import FRICTION_CONE, pad_contacts
from kpamctl.grasp.hand import Hand
from kpamctl.grasp.surface import Surface
from kpamctl.grasp.topdown import FINGER_CLEARANCE, SQUEEZE_VOXELS

MIN_FINGER_CLEARANCE = 0.005
"""m between the material and each open finger on the closing line, at least."""
HAND_PAD = 0.004
"""m of free space wanted around the open (swept) hand pieces, beyond the voxels' own extent."""
MARGIN_VOXELS = 0.4
"""The hand pad and the least finger clearance are at least this many voxels: a voxel model's
surface may be off the true one by up to half a voxel (more from perception). At a shoe's 12.5 mm
this is MIN_FINGER_CLEARANCE's 5 mm, so a body 8 voxels (100 mm) wide fits the WSG 50's 110 mm
stroke; at half a voxel (6.25 mm a side) none did, though such shoes are 92–98 mm wide in truth
(docs/results.md)."""
ROOM_GOOD = 0.010
"""m: room beyond this earns nothing more in the ranking."""
PATCH_VOXELS = 0.75
"""Surface samples within this many voxels of the extreme material form a contact patch."""
WEIGHTS = {"thin": 2.0, "angle": 1.0, "spread": 0.5, "room": 0.5, "offset": 0.5, "reach": 0.3}
"""Ranking cost weights: thinness of the squeezed material (under THICK_VOXELS voxels), contact
angle and normal spread (over the friction cone's half-angle), lack of room (over ROOM_GOOD),
centroid offset (over the object's radius), joint-limit closeness."""
JITTER = 0.006
"""m: the grasp is also evaluated this far either way along the pads (tool y) and the approach
(tool z), about perception's keypoint error (docs/perception.md) ..."""
JITTER_DEG = 6.0
"""... and turned this far either way about the approach."""
SAFE_ANGLE_DEG = 25.0
"""Degrees: grasps whose worst contact angle over those jittered poses (the *robust* angle) is
within this rank before all others (:data:`UNSAFE_PENALTY`). A completed surface's normals are off
the true ones by several degrees, and most where the surface bends: on 50 perceived shoes
(``benchmarks/grasp_angles.py``, docs/grasping.md), 1.1% of the grasps with a robust angle within
25° were outside the friction cone on the true mesh, against 3% of those with a nominal angle
within it."""
UNSAFE_PENALTY = 10.0
"""Ranking cost added to a grasp over SAFE_ANGLE_DEG: more than all other terms together."""
THICK_VOXELS = 4.0
"""Squeezed material thinner than this many voxels ranks lower: a wall a few voxels thick puts a
finger inside the object, where a voxel's error in the wall's position is a collision; across a
body both fingers stay outside."""
SOLE_BELOW = 0.007
"""m: grasps whose fingertips end this far or less under a perceived sole's top ..."""
SOLE_ABOVE = 0.001
"""m: ... or this far or less above it rank after the others (:data:`SOLE_PENALTY`): the pads' lower
edge would rest on the sole's corner, where it stands proud of the upper. On 60 validation shoes,
9.8% of the grasps with fingertips within 1 cm under the true sole top, and none of those from 0
to 3 cm above it, were outside the friction cone on the true mesh (``benchmarks/grasp_angles.py
--heights``)."""
SOLE_PENALTY = 5.0
"""Ranking cost added to such a grasp: more than the other terms together but below UNSAFE_PENALTY."""
_NO_HOLD = "gravity's torque about the closing axis exceeds what the pads hold"
_HAND_OBJECT = "hand meets the object"
HAND_SCENE = "hand meets the scene"


def _jitters() -> tuple[np.ndarray, ...]:
    """The jittered poses in the tool frame (4×4): moved ±JITTER along y and z, turned ±JITTER_DEG about z."""
    out = []
    for axis in (1, 2):
        for d in (JITTER, -JITTER):
            J = np.eye(4)
            J[axis, 3] = d
            out.append(J)
    for deg in (JITTER_DEG, -JITTER_DEG):
        a = math.radians(deg)
        J = np.eye(4)
        J[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
        out.append(J)
    return tuple(out)


_JITTERS = _jitters()


class _Frame:
    """A grasp under evaluation."""

    def __init__(self, T: np.ndarray, width: float, opening: float, angle: float, robust: float, room: float,
                 offset: float, cost: float):
        self.T, self.width, self.opening = T, width, opening
        self.angle, self.robust, self.room, self.offset, self.cost = angle, robust, room, offset, cost



def gravity_torque(com: np.ndarray, weight: float, point: np.ndarray, axis: np.ndarray) -> float:
    """N·m: the magnitude of gravity's torque about the closing line through ``point`` (m) along the
    unit ``axis``, on an object of ``weight`` (N) with its centre of mass at ``com`` (m, world, z up),
    held as it is (the hand turns with the object, so the torque about the axis stays while carried
    upright)."""
    lever = np.asarray(com, float) - np.asarray(point, float)
    return float(abs(np.cross(lever, [0.0, 0.0, -weight]) @ np.asarray(axis, float)))



class _Context:
    """What every evaluation needs: the grid, its occupied and surface voxel centres (m), the
    surface samples, the hand and its margins, the object's centroid and radius."""

    def __init__(self, grid: OccupancyGrid, occ: np.ndarray, centres: np.ndarray, surface: Surface, hand: Hand,
                 pregrasp_offset: float, reasons: dict[str, int], sole_top_z: float | None = None):
        self.grid, self.occ, self.centres, self.surface, self.hand = grid, occ, centres, surface, hand
        self.reasons = reasons
        padded = np.pad(occ, 1, constant_values=False)
        inner = np.ones_like(occ)
        for axis in range(3):
            for sign in (-1, 1):
                inner &= np.roll(padded, sign, axis=axis)[1:-1, 1:-1, 1:-1]
        shell = np.argwhere(occ & ~inner)
        self.shell = grid.origin + (shell + 0.5) * grid.voxel_size
        """Centres (m) of the occupied voxels with an empty face neighbour: a hand piece that meets
        the object meets one of these, or has its centre inside the object."""
        self.vs = grid.voxel_size
        self.offset = pregrasp_offset
        self.pad = hand.pad_region()
        self.centroid = centres.mean(axis=0)
        self.radius = max(float(np.linalg.norm(centres - self.centroid, axis=1).max()), self.vs)
        self.cone = FRICTION_CONE
        self.sole_top_z = sole_top_z
        """World z (m) of a perceived sole's top, or None."""
        self.weight: float | None = None
        """N: the object's weight when grasps must hold it (:func:`gravity_torque`), else None."""
        self.torque_limit = math.inf
        """N·m: the most gravity torque about the closing axis a kept grasp may bear."""
        self.hand_pad = max(HAND_PAD, MARGIN_VOXELS * self.vs)
        """m kept free around the open hand (the voxels' own extent aside)."""
        self.min_clear = max(MIN_FINGER_CLEARANCE, MARGIN_VOXELS * self.vs)
        """m between the material and each open finger, at least."""
        self.finger_gap = hand.finger_thickness() + self.min_clear + self.hand_pad
        """m: material runs closer than this along the closing line are one (a finger cannot go between)."""

    def evaluate(self, c: np.ndarray, R: np.ndarray, veto: Callable[[np.ndarray], bool] | None = None) -> _Frame | str:
        """The grasp with tool rotation ``R`` (columns x, y, z in the world) on the closing line
        through ``c``, or why there is none. ``veto``: given the centred tool pose (4×4, world)
        before the pads are evaluated, True rejects it ("hand meets the scene").

        The closed fingers squeeze the run of material between the pads (joined across gaps a
        finger cannot enter) nearest ``c``; the grasp is centred on it. The open fingers must pass
        outside everything their sweep along the approach meets across that run."""
        vs, pad, max_open = self.vs, self.pad, self.hand.max_opening
        h = 0.5 * vs * np.abs(R).sum(axis=0)  # a voxel's half extent along each tool axis
        U = (self.centres - c) @ R
        lo_x, hi_x = U[:, 0] - h[0], U[:, 0] + h[0]
        at_pads = (np.abs(U[:, 1]) <= pad.half_y + h[1]) & (U[:, 2] >= pad.z_lo - h[2]) & (U[:, 2] <= pad.z_hi + h[2])
        run = _cluster(lo_x[at_pads], hi_x[at_pads], 0.0, self.finger_gap)
        if run is None:
            return "nothing between the pads"
        lo, hi = run
        width, mid = hi - lo, (lo + hi) / 2
        y_sweep = pad.half_y + h[1] + self.hand_pad
        swept = (np.abs(U[:, 1]) <= y_sweep) & (U[:, 2] >= pad.z_lo - self.offset - h[2] - self.hand_pad) & (U[:, 2] <= pad.z_hi + h[2] + self.hand_pad)
        outer = _cluster(np.append(lo_x[swept], lo), np.append(hi_x[swept], hi), mid, self.finger_gap)
        assert outer is not None  # the run between the pads is among the intervals
        reach = max(outer[1] - mid, mid - outer[0])  # the sweep's material on either side of the centre
        opening = min(max_open, 2 * (reach + FINGER_CLEARANCE))
        if opening / 2 - reach < self.min_clear - 1e-9:  # a body exactly as wide as the stroke allows fits
            return "wider than the stroke"
        c = c + mid * R[:, 0]
        room = self._room(c, R, h, opening)
        if room is None:
            return _HAND_OBJECT
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = c
        if veto is not None and veto(T):
            return HAND_SCENE
        contacts = pad_contacts(self.surface, T, pad, opening, PATCH_VOXELS * vs)
        if contacts is None:
            return "a pad meets no surface facing it"
        if contacts.angle > self.cone:
            return "outside the friction cone"
        if self.weight is not None and gravity_torque(self.centroid, self.weight, c, R[:, 0]) > self.torque_limit:
            return _NO_HOLD
        angle = contacts.angle
        robust = self._robust_angle(T, opening, angle)
        rel = self.centroid - c
        offset = float(np.linalg.norm(rel - (rel @ R[:, 0]) * R[:, 0]))
        cost = (WEIGHTS["thin"] * max(0.0, 1.0 - width / (THICK_VOXELS * vs))
                + WEIGHTS["angle"] * angle / self.cone
                + WEIGHTS["spread"] * min(contacts.spread / self.cone, 1.0)
                + WEIGHTS["room"] * (1.0 - min(room, ROOM_GOOD) / ROOM_GOOD)
                + WEIGHTS["offset"] * min(offset / self.radius, 1.0)
                + (UNSAFE_PENALTY if robust > math.radians(SAFE_ANGLE_DEG) else 0.0))
        if self.sole_top_z is not None and -SOLE_BELOW <= pad.tip_z(T) - self.sole_top_z <= SOLE_ABOVE:
            cost += SOLE_PENALTY
        closed = max(width - 2 * SQUEEZE_VOXELS * vs, 0.0)
        return _Frame(T, closed, opening, angle, robust, room, offset, cost)

    def _robust_angle(self, T: np.ndarray, opening: float, angle: float) -> float:
        """rad: the worst contact angle over the pose ``T`` (contact angle ``angle``) and its
        jittered neighbours (:data:`JITTER`, :data:`JITTER_DEG`); a neighbour whose pad meets no
        surface counts as a right angle."""
        worst = angle
        for J in _JITTERS:
            contacts = pad_contacts(self.surface, T @ J, self.pad, opening, PATCH_VOXELS * self.vs)
            worst = max(worst, math.pi / 2 if contacts is None else contacts.angle)
        return worst

    def _room(self, c: np.ndarray, R: np.ndarray, h: np.ndarray, opening: float) -> float | None:
        """Distance (m, at most ROOM_GOOD) from the hand pieces at the tool pose (``c``, ``R``),
        open at ``opening`` and swept back along the approach, to the voxels (as cubes); None when
        it is below the hand pad."""
        boxes = self.hand.boxes(opening)
        lo = np.array([b.lo for b in boxes])
        hi = np.array([b.hi for b in boxes])
        lo[:, 2] -= self.offset  # the sweep from the pregrasp pose (−z) to the grasp
        mids = c + ((lo + hi) / 2) @ R.T
        ijk = np.floor((mids - self.grid.origin) / self.vs).astype(int)
        inside = np.all((ijk >= 0) & (ijk < np.array(self.occ.shape)), axis=1)
        if inside.any() and self.occ[tuple(ijk[inside].T)].any():
            return None
        U = (self.shell - c) @ R
        near = np.all((U + h >= lo.min(axis=0) - ROOM_GOOD) & (U - h <= hi.max(axis=0) + ROOM_GOOD), axis=1)
        V = U[near]
        if not len(V):
            return ROOM_GOOD
        gap = np.maximum(np.maximum(lo[None] - (V + h)[:, None], (V - h)[:, None] - hi[None]), 0.0)  # voxels × boxes × 3
        if np.any(np.all(gap <= self.hand_pad, axis=2)):
            return None
        return min(ROOM_GOOD, float(np.linalg.norm(gap, axis=2).min()))



def _cluster(lo: np.ndarray, hi: np.ndarray, at: float, gap: float) -> tuple[float, float] | None:
    """The run of intervals ``[lo_i, hi_i]`` (along the closing line, m) joined across gaps
    narrower than ``gap`` that contains ``at`` (or the run nearest to it); None without intervals."""
    if not len(lo):
        return None
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], np.maximum.accumulate(hi[order])
    starts = np.concatenate([[True], lo[1:] - hi[:-1] >= gap])
    first = np.flatnonzero(starts)
    last = np.concatenate([first[1:] - 1, [len(lo) - 1]])
    run_lo, run_hi = lo[first], hi[last]
    miss = np.where((run_lo <= at) & (at <= run_hi), 0.0, np.minimum(np.abs(at - run_lo), np.abs(at - run_hi)))
    k = int(np.argmin(miss))
    return float(run_lo[k]), float(run_hi[k])
