"""What the controllers are told over time: joint references and gripper commands from the knots.

The arm follows the knots linearly in joint space between their times (the motion the planner's
swept checks and ``kpamctl check`` judged), with the segment's joint velocity as feed-forward.
The gripper grips (closes at its force limit) from the start of the first closing segment — the
grasp knot, where the hand has arrived open — and opens at the start of the next opening segment
(the release); elsewhere it holds the knots' openings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kpamctl.errors import InputError
from kpamctl.plan.trajectory import Trajectory


@dataclass(frozen=True)
class Schedule:
    """Times (s), joint positions (rad) and openings (m) of the knots, with the grip interval."""

    t: np.ndarray
    q: np.ndarray
    opening: np.ndarray
    phases: tuple[str, ...]
    grip_start: float
    """When the fingers start closing on the object (s)."""
    grip_settled: float
    """When the closing segment ends and the lift begins (s): the grasp is judged from here."""
    release: float
    """When the fingers start opening (s)."""
    lift_end: float
    """End of the lift phase (s): the object should be clear of its support by then."""

    @property
    def duration(self) -> float:
        """Time of the last knot (s)."""
        return float(self.t[-1])

    def reference(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint position (rad) and velocity (rad/s) references at ``time`` (s); held after the end."""
        t = self.t
        if time <= t[0]:
            return self.q[0].copy(), np.zeros(self.q.shape[1])
        if time >= t[-1]:
            return self.q[-1].copy(), np.zeros(self.q.shape[1])
        k = int(np.searchsorted(t, time, side="right")) - 1
        dt = t[k + 1] - t[k]
        if dt <= 1e-9:
            return self.q[k + 1].copy(), np.zeros(self.q.shape[1])
        a = (time - t[k]) / dt
        v = (self.q[k + 1] - self.q[k]) / dt
        return self.q[k] + a * (self.q[k + 1] - self.q[k]), v

    def gripping(self, time: float) -> bool:
        """Whether the gripper is commanded to grip at ``time`` (s)."""
        return self.grip_start <= time < self.release

    def opening_at(self, time: float) -> float:
        """The commanded opening (m) when not gripping: the opening of the knot being moved to."""
        k = int(np.searchsorted(self.t, time, side="right"))
        return float(self.opening[min(k, len(self.opening) - 1)])

    def phase_at(self, time: float) -> str:
        """The phase of the segment being executed at ``time`` (that of the knot moved to)."""
        k = int(np.searchsorted(self.t, time, side="right"))
        return self.phases[min(k, len(self.phases) - 1)]


def schedule_of(traj: Trajectory) -> Schedule:
    """The schedule of a trajectory; ``InputError`` when it never closes and reopens the gripper."""
    knots = traj.knots
    if len(knots) < 2:
        raise InputError("the trajectory has fewer than two knots; nothing to execute")
    t = np.array([k.t for k in knots], dtype=float)
    q = np.array([k.q for k in knots], dtype=float)
    opening = np.array([k.gripper for k in knots], dtype=float)
    phases = tuple(k.phase for k in knots)
    closing = [i for i in range(len(knots) - 1) if opening[i + 1] < opening[i] - 1e-6]
    if not closing:
        raise InputError("the trajectory never closes the gripper (no knot with a smaller opening than the one before)")
    c = closing[0]
    opening_segs = [i for i in range(c + 1, len(knots) - 1) if opening[i + 1] > opening[i] + 1e-6]
    if not opening_segs:
        raise InputError("the trajectory closes the gripper but never opens it again (no release)")
    r = opening_segs[0]
    lift = [i for i, p in enumerate(phases) if p == "lift"]
    lift_end = float(t[lift[-1]]) if lift else float(t[min(c + 2, len(t) - 1)])
    return Schedule(t, q, opening, phases, float(t[c]), float(t[c + 1]), float(t[r]), lift_end)
