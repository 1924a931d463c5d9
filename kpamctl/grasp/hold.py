"""What a grasp must hold while the planned motion carries the object, and the grip force for it.

The object is the completed shape's material (its occupied voxels, uniform density, the category's
mass); the grasp a closing line through the tool frame's origin along its x axis. Carried by the
timed trajectory, the object needs the wrench m·(a − g) at its centre of mass and I·ω̇ + ω × I·ω
about it; the pads must supply that. Two limits of the pads (:mod:`kpamctl.grasp.pad_physics`) matter:

- the torque about the closing axis, which only the pads' torsional friction resists;
- the force along the pads' faces, which their sliding friction resists (2·μ·F).

The grip force is sized the way grippers are sized (load × safety factor ≤ friction capacity,
i.e. F = m·(g + a)·S / μ for a centred grip): the least force, from the default up to the gripper's
rated maximum, whose capacities exceed the largest load along the carry :data:`GRIP_SAFETY` times.

Units: metres, kilograms, seconds, newtons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from kpamctl.geometry.voxels import OccupancyGrid
from kpamctl.grasp.pad_physics import DEFAULT_GRIP_FORCE, GRAVITY, MAX_GRIP_FORCE, PAD, PadPhysics

GRIP_SAFETY = 2.0
"""Safety factor of the grip-force sizing: load × 2 ≤ capacity. The trade's grip-force rule
multiplies the load (gravity plus the robot's acceleration) by a safety factor S, F = m (g + a) S / μ
(Assembly Magazine, "How to select a gripper based on grip force"); textbook sizing examples take
S = 2. Here it covers what the estimate leaves out: the perceived shape's centre of mass is 1–3 cm
off the true one on shoes (docs/grasping.md; tens of per cent of the torque), and the pads' true
friction."""
FD_STEP = 1e-4
"""rad: the finite-difference step along the joint velocity and acceleration directions."""


@dataclass(frozen=True)
class MassProperties:
    """A rigid body's mass (kg), centre of mass (m, world) and inertia about it (kg·m², world)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def mass_properties(grid: OccupancyGrid, mass: float) -> MassProperties:
    """Uniform density over the occupied voxels of ``grid`` (each a cube), ``mass`` (kg) in all."""
    idx = np.argwhere(np.asarray(grid.occupancy, dtype=bool))
    if not len(idx):
        raise ValueError("an empty grid has no centre of mass")
    c = grid.origin + (idx + 0.5) * grid.voxel_size
    com = c.mean(axis=0)
    r = c - com
    m = mass / len(c)
    cube = m * grid.voxel_size ** 2 / 6.0  # a cube's own inertia about its centre, each axis
    inertia = m * ((r ** 2).sum() * np.eye(3) - r.T @ r) + cube * len(c) * np.eye(3)
    return MassProperties(float(mass), com, inertia)


@dataclass(frozen=True)
class CarryLoad:
    """The largest loads on a grasp along a carry, and the grip force that holds them."""

    torque: float
    """N·m: the largest torque about the closing axis (gravity and motion)."""
    gravity_torque: float
    """N·m: that torque at rest (gravity alone), at the grasp."""
    shear: float
    """N: the largest force along the pads' faces."""
    peak_acceleration: float
    """m/s²: the centre of mass's largest acceleration along the carry."""
    grip_force: float
    """N: the least force from the default up to the gripper's maximum with both capacities at least
    GRIP_SAFETY times the loads; the maximum when none is enough (then ``holds`` is False)."""
    holds: bool
    """Whether the grip force holds the loads with the safety factor."""

    def margin(self, pad: PadPhysics = PAD) -> float:
        """Capacity over load at the grip force: the smaller of the torsional and the sliding ratio."""
        t = pad.torsion_capacity(self.grip_force) / self.torque if self.torque > 0 else math.inf
        s = pad.slide_capacity(self.grip_force) / self.shear if self.shear > 0 else math.inf
        return min(t, s)


def grip_force_for(torque: float, shear: float, *, safety: float = GRIP_SAFETY, pad: PadPhysics = PAD,
                   lowest: float = DEFAULT_GRIP_FORCE, highest: float = MAX_GRIP_FORCE) -> tuple[float, bool]:
    """(force N, enough): the least force in [``lowest``, ``highest``] whose torsional and sliding
    capacities are ``safety`` times ``torque`` (N·m) and ``shear`` (N); ``highest`` and False when
    no force in the range is enough. Both capacities grow with the force, so bisection finds it."""
    def enough(F: float) -> bool:
        return pad.torsion_capacity(F) >= safety * torque and pad.slide_capacity(F) >= safety * shear

    if enough(lowest):
        return lowest, True
    if not enough(highest):
        return highest, False
    lo, hi = lowest, highest
    while hi - lo > 0.05:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if enough(mid) else (mid, hi)
    return math.ceil(hi * 10.0) / 10.0, True  # to 0.1 N, never below the force found enough


def carry_load(pose: Callable[[np.ndarray], np.ndarray], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
               body: MassProperties, T_world_ee_grasp: np.ndarray, pad: PadPhysics = PAD, *,
               lowest: float = DEFAULT_GRIP_FORCE, highest: float = MAX_GRIP_FORCE) -> CarryLoad:
    """The loads on the grasp when the tool follows the samples ``q``, ``qd``, ``qdd`` (k × nq: rad,
    rad/s, rad/s²) of the timed carry, ``pose(q)`` giving the tool's world pose (4×4); ``body`` is
    the object where it lies when grasped at ``T_world_ee_grasp`` (it moves with the tool after).
    The grip force is sought in [``lowest``, ``highest``] (N: the gripper's default and maximum)."""
    inv = np.linalg.inv(T_world_ee_grasp)
    com_ee = inv[:3, :3] @ body.com + inv[:3, 3]
    I_ee = inv[:3, :3] @ body.inertia @ inv[:3, :3].T
    g = np.array([0.0, 0.0, -GRAVITY])
    worst_t = worst_s = worst_a = 0.0
    for qi, vi, ai in zip(np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)):
        T, Td, Tdd = _pose_derivatives(pose, qi, vi, ai)
        R, Rd, Rdd = T[:3, :3], Td[:3, :3], Tdd[:3, :3]
        p = R @ com_ee + T[:3, 3]
        a = Rdd @ com_ee + Tdd[:3, 3]
        W = Rd @ R.T  # [ω]
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        A = Rdd @ R.T - W @ W  # [ω̇]
        alpha = np.array([A[2, 1], A[0, 2], A[1, 0]])
        inertia = R @ I_ee @ R.T  # kg·m², world
        force = body.mass * (a - g)  # what the pads apply to the object
        x, c = R[:, 0], T[:3, 3]
        torque = np.cross(p - c, force) + inertia @ alpha + np.cross(omega, inertia @ omega)
        worst_t = max(worst_t, abs(float(torque @ x)))
        worst_s = max(worst_s, float(np.linalg.norm(force - (force @ x) * x)))
        worst_a = max(worst_a, float(np.linalg.norm(a)))
    x0, c0 = T_world_ee_grasp[:3, 0], T_world_ee_grasp[:3, 3]
    at_rest = abs(float(np.cross(body.com - c0, -body.mass * g) @ x0))
    worst_t, worst_s = max(worst_t, at_rest), max(worst_s, body.mass * GRAVITY * math.sqrt(max(0.0, 1.0 - x0[2] ** 2)))
    force, ok = grip_force_for(worst_t, worst_s, pad=pad, lowest=lowest, highest=highest)
    return CarryLoad(worst_t, at_rest, worst_s, worst_a, force, ok)


def _pose_derivatives(pose: Callable[[np.ndarray], np.ndarray], q: np.ndarray, qd: np.ndarray,
                      qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """T(q), dT/dt and d²T/dt² along the motion (q̇, q̈), by central differences in joint space:
    Ṫ = DT·q̇, T̈ = DT·q̈ + D²T[q̇, q̇]."""
    T = pose(q)
    Td = np.zeros((4, 4))
    Tdd = np.zeros((4, 4))
    nv = float(np.linalg.norm(qd))
    if nv > 0:
        h = FD_STEP / nv
        Tp, Tm = pose(q + h * qd), pose(q - h * qd)
        Td = (Tp - Tm) / (2 * h)
        Tdd = (Tp - 2 * T + Tm) / h ** 2
    na = float(np.linalg.norm(qdd))
    if na > 0:
        h = FD_STEP / na
        Tdd = Tdd + (pose(q + h * qdd) - pose(q - h * qdd)) / (2 * h)
    return T, Td, Tdd
