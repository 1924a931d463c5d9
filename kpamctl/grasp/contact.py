"""Where closing finger pads meet a surface, and how antipodal the contact is.

The pads are flat and move along the tool frame's x: closing from ``opening``, each stops on the
extreme surface points (along x) inside the window between the pads (:class:`PadRegion`). The
contact patch on a side is the surface samples whose outward normal faces the pad within ``tol``
of the extreme of either half of the pad's face (a rigid flat pad bridging a concave surface rests
near both its edges); the contact's angle is the angle between the patch's mean outward normal and the
closing line (0 for a perfectly antipodal pair; a grasp holds without slipping while it is inside
the friction cone, atan(μ)).

The planner evaluates it on the completed object's surface; ``kpamctl check --truth`` on the true
mesh's. Units: metres, radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kpamctl.grasp.hand import Hand, PadRegion
from kpamctl.grasp.surface import Surface, mesh_surface

FRICTION = 0.5
"""Coulomb friction coefficient assumed between the pads and the object."""
FRICTION_CONE = math.atan(FRICTION)
"""rad (≈ 26.6°): the friction cone's half-angle, the largest contact angle that holds."""
TRUE_SAMPLES = 20000
"""Samples of a true mesh for judging a grasp's contacts."""
BRIDGE = 0.004
"""m: a pad half whose extreme lies this close behind the pad's first contact is reached too (the
object turns a little in the closing grip until the rigid pad rests on both)."""
TRUE_PATCH = 0.0015
"""m: true-surface samples this close to a pad's stopping plane form its contact patch."""


class PadContacts(NamedTuple):
    """Both pads' contacts: ``angles`` (rad; the −x pad's, the +x pad's), the extreme surface
    positions ``lo``/``hi`` along the tool x (m), the patch sizes (samples) and ``spread`` (rad:
    the patches' mean angle of the individual normals to the closing line — 0 on flat, square-on
    patches, larger on an edge or a tight curve even where the mean normal is antipodal)."""

    angles: tuple[float, float]
    lo: float
    hi: float
    samples: tuple[int, int]
    spread: float

    @property
    def angle(self) -> float:
        """rad: the worse of the two contacts."""
        return max(self.angles)

    @property
    def width(self) -> float:
        """m: where the pads stop, apart."""
        return self.hi - self.lo


def pad_contacts(surface: Surface, T_world_ee: np.ndarray, region: PadRegion, opening: float, tol: float) -> PadContacts | None:
    """The contacts of pads closing from ``opening`` (m) at the tool pose ``T_world_ee`` on
    ``surface``; None when a pad finds no surface facing it inside the window."""
    R, c = T_world_ee[:3, :3], T_world_ee[:3, 3]
    S = (np.asarray(surface.points) - c) @ R
    normals = np.asarray(surface.normals)
    nx = normals @ R[:, 0]
    window = (np.abs(S[:, 1]) <= region.half_y) & (S[:, 2] >= region.z_lo) & (S[:, 2] <= region.z_hi) & (np.abs(S[:, 0]) < opening / 2)
    if not window.any():
        return None
    lo, hi = float(S[window, 0].min()), float(S[window, 0].max())
    angles, counts, spreads = [], [], []
    halves = (S[:, 1] < 0.0, S[:, 1] >= 0.0)
    for side in (-1.0, 1.0):
        # a rigid flat pad rests on the extreme point of each half of its face (across y): on a
        # convex surface both are its one contact; on a concave one (a mug's inner wall) the pad
        # bridges the hollow and touches near both edges, and the object settles between them
        front = float((side * S[window & (side * nx > 0), 0]).max(initial=-np.inf))
        patch = np.zeros(len(S), bool)
        for half in halves:
            facing = window & half & (side * nx > 0)
            if facing.any():
                extreme = float((side * S[facing, 0]).max())
                if extreme >= front - BRIDGE:  # the object turns onto this edge too
                    patch |= facing & (side * S[:, 0] >= extreme - tol)
        if not patch.any():
            return None
        n = normals[patch].mean(axis=0)
        cos = side * float(n @ R[:, 0]) / max(float(np.linalg.norm(n)), 1e-12)
        angles.append(math.acos(min(1.0, max(-1.0, cos))))
        counts.append(int(patch.sum()))
        each = side * nx[patch] / np.maximum(np.linalg.norm(normals[patch], axis=1), 1e-12)
        spreads.append(float(np.arccos(np.clip(each, -1.0, 1.0)).mean()))
    return PadContacts((angles[0], angles[1]), lo, hi, (counts[0], counts[1]), max(spreads))


def closing_angle(mesh: tuple[np.ndarray, np.ndarray], T_world_ee: np.ndarray, hand: Hand, opening: float) -> float:
    """The worse pad contact's angle (rad) when the gripper at ``T_world_ee`` closes from
    ``opening`` (m) on the triangle mesh ``(vertices, triangles)`` (world, m, outward triangles);
    ``inf`` when a pad meets no surface facing it."""
    surface = mesh_surface(mesh[0], mesh[1], TRUE_SAMPLES, seed=0)
    contacts = pad_contacts(surface, T_world_ee, hand.pad_region(), opening, TRUE_PATCH)
    return math.inf if contacts is None else contacts.angle
