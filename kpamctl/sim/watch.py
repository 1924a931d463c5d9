"""What the simulation's run loop watches (used by :mod:`kpamctl.sim.simulate`): who owns each geom
(:class:`_Geoms`), every contact with the scene by pair with its first and last time, depth, phase
and whether it is a collision (:func:`_contacts`), the fingers and scene primitives touching the
object, and the object's slip in the hand (:func:`_sample`), gathered in a :class:`_Watch`. Its
names are private to :mod:`kpamctl.sim` by convention."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from kpamctl.sim.mjcf import SimScene
from kpamctl.sim.schedule import Schedule

if TYPE_CHECKING:
    from kpamctl.sim.simulate import SimOptions

FINGER_WINDOW_S = 0.1
"""A finger grips if it touches the object within this long (s) of the end of the closing segment."""


@dataclass
class _Watch:
    """What the run loop gathers."""

    ref_rel: np.ndarray | None = None
    slip_m: float = 0.0
    slip_rad: float = 0.0
    slip_exceeded_t: float | None = None
    fingers: set[int] = field(default_factory=set)
    """Finger geoms seen touching the object around the end of the closing segment."""
    clear_since: float | None = None
    lift_off_t: float | None = None
    contacts: dict[int, list] = field(default_factory=dict)
    """Contact pair code (see :class:`_Geoms`) → [first t, last t, depth, phase, collision]."""
    first_collision: tuple[float, str, str, str] | None = None
    release_pose: np.ndarray | None = None
    """The object's world pose (4×4) when the fingers began to open."""


class _Geoms:
    """Who owns each geom: robot (0), scene (1), object (2), visual only (3).

    A contact with the scene is coded ``mover · n + scene geom``, ``mover`` being 0 for any object
    box and 1 + the geom id for a robot geom (``n``: number of geoms).
    """

    def __init__(self, model, scene: SimScene):
        names = [model.geom(i).name for i in range(model.ngeom)]
        self.names, self.n = names, len(names)
        self.owner = np.array([0 if n.startswith("robot/") else 3 if n == "object/visual" else 2 if n.startswith("object/")
                               else 1 for n in names])
        self.scene = self.owner == 1
        self.mover = np.where(self.owner == 2, 0, np.where(self.owner == 0, np.arange(self.n) + 1, -1))
        self.finger = np.zeros(model.ngeom, dtype=bool)
        for g in scene.finger_geoms:
            self.finger[model.geom(g).id] = True

    def pair(self, code: int) -> tuple[str, str]:
        """(robot geom or "object", scene geom) of a contact code."""
        mover, fixed = divmod(code, self.n)
        return ("object" if mover == 0 else self.names[mover - 1]), self.names[fixed]


def _contacts(data, geoms: _Geoms, sched: Schedule, watch: _Watch, now: float) -> bool:
    """Record this step's contacts with the scene (by pair code, see :class:`_Geoms`); whether the
    object touches the scene."""
    n = data.ncon
    if n == 0:
        return False
    c = data.contact
    g = np.asarray(c.geom[:n])
    first_fixed = geoms.scene[g[:, 0]]
    fixed = np.where(first_fixed, g[:, 0], g[:, 1])
    mover = geoms.mover[np.where(first_fixed, g[:, 1], g[:, 0])]
    keep = (first_fixed ^ geoms.scene[g[:, 1]]) & (mover >= 0)
    if not keep.any():
        return False
    codes_all = mover[keep] * geoms.n + fixed[keep]
    depth = -np.asarray(c.dist[:n])[keep]
    lo, hi = codes_all.min(), codes_all.max()
    deepest_of: list[float] | np.ndarray
    if lo == hi:  # the usual case: one pair (the object on its support)
        codes, deepest_of = [int(lo)], [float(depth.max())]
    else:
        uniq, inverse = np.unique(codes_all, return_inverse=True)
        codes = [int(u) for u in uniq]
        deepest_of = np.full(len(uniq), -np.inf)
        np.maximum.at(deepest_of, inverse, depth)
    held_airborne = watch.lift_off_t is not None and now < sched.release
    for code, deepest in zip(codes, deepest_of):
        collision = code >= geoms.n or held_airborne  # the robot against the scene, or the object in the air
        rec = watch.contacts.get(code)
        if rec is None:
            watch.contacts[code] = [now, now, max(0.0, float(deepest)), sched.phase_at(now), collision]
        else:
            rec[1], rec[2], rec[4] = now, max(rec[2], float(deepest)), rec[4] or collision
        if collision and watch.first_collision is None:
            watch.first_collision = (now, *geoms.pair(code), sched.phase_at(now))
    return int(lo) < geoms.n


def _pose(pos, mat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(mat).reshape(3, 3)
    T[:3, 3] = pos
    return T


def _recently_touching(watch: _Watch, geoms: _Geoms, since: float) -> set[str]:
    """Scene primitives the object touched at or after ``since`` (s)."""
    out = set()
    for code, rec in watch.contacts.items():
        mover, fixed = divmod(code, geoms.n)
        if mover == 0 and rec[1] >= since:
            out.add(geoms.names[fixed])
    return out


def _scene_touching(data, geoms: _Geoms) -> set[str]:
    """Scene primitives touching the object now."""
    g = np.asarray(data.contact.geom[:data.ncon])
    o = geoms.owner[g]
    scene = np.concatenate([g[(o[:, 0] == 2) & (o[:, 1] == 1), 1], g[(o[:, 1] == 2) & (o[:, 0] == 1), 0]])
    return {geoms.names[int(b)] for b in scene}


def _fingers_touching(data, geoms: _Geoms) -> set[int]:
    """Finger geoms touching the object now."""
    g = np.asarray(data.contact.geom[:data.ncon])
    o = geoms.owner[g]
    fingers = np.concatenate([g[(o[:, 0] == 2) & geoms.finger[g[:, 1]], 1], g[(o[:, 1] == 2) & geoms.finger[g[:, 0]], 0]])
    return {int(f) for f in fingers}


def _sample(data, site: int, body: int, sched: Schedule, watch: _Watch, options: SimOptions, now: float, geoms: _Geoms) -> None:
    if abs(now - sched.grip_settled) <= FINGER_WINDOW_S:
        watch.fingers |= _fingers_touching(data, geoms)
    if not (sched.grip_settled <= now < sched.release):
        return
    T_ee = _pose(data.site_xpos[site], data.site_xmat[site])
    T_obj = _pose(data.xpos[body], data.xmat[body])
    rel = np.linalg.inv(T_ee) @ T_obj
    if watch.ref_rel is None:
        watch.ref_rel = rel
    d = float(np.linalg.norm(rel[:3, 3] - watch.ref_rel[:3, 3]))
    R = watch.ref_rel[:3, :3].T @ rel[:3, :3]
    ang = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    watch.slip_m, watch.slip_rad = max(watch.slip_m, d), max(watch.slip_rad, ang)
    if watch.slip_exceeded_t is None and (d > options.slip_limit_m or ang > options.slip_limit_rad):
        watch.slip_exceeded_t = now
