"""Knots over the fixed mode sequence, and which are optimisation variables.

approach (free) → approach line → grasp (arrive open) → grasp (same configuration, gripper
closed) → lift line → transfer (free) → place line → place → release (same configuration as place,
gripper opened) → retreat line. ``line`` knots follow a
straight tool-frame path with constant orientation: into the grasp along the grasp approach, up
out of it, into the place pose along the spec's ``place.approach``, and out of the release back
along the gripper's own axis (the way the open fingers came in around the object).
"""

from __future__ import annotations

from dataclasses import dataclass

LINE_STEPS = 3
"""Segments on each straight-line motion (e.g. 10 cm in 3.3 cm steps)."""


@dataclass(frozen=True)
class Layout:
    """Knot indices of the plan. ``phases[k]`` names knot k; knot 0 is the start (fixed), the
    closing knot repeats the grasp configuration and the release knot the place configuration;
    every other knot is a variable."""

    phases: tuple[str, ...]
    pregrasp: int
    grasp: int
    grasp_closed: int
    lift: int
    preplace: int
    place: int
    release: int
    retreat: int

    @property
    def n_knots(self) -> int:
        return len(self.phases)

    @property
    def variable_knots(self) -> list[int]:
        return [k for k in range(self.n_knots) if k not in (0, self.grasp_closed, self.release)]

    def same_as(self, k: int) -> int:
        """The variable knot whose configuration knot k uses."""
        return {self.grasp_closed: self.grasp, self.release: self.place}.get(k, k)

    @property
    def repeated_segments(self) -> tuple[tuple[int, int], ...]:
        """Segments of zero motion (the gripper closes or opens)."""
        return ((self.grasp, self.grasp_closed), (self.place, self.release))

    def approach_line(self) -> range:
        return range(self.pregrasp, self.grasp + 1)

    def lift_line(self) -> range:
        return range(self.grasp_closed, self.lift + 1)

    def transfer_knots(self) -> range:
        """The knots of the carry where path constraints hold: from the end of the lift line to
        the start of the place line."""
        return range(self.lift, self.preplace + 1)

    def place_line(self) -> range:
        return range(self.preplace, self.place + 1)

    def retreat_line(self) -> range:
        return range(self.release, self.retreat + 1)


def make_layout(n_knots: int, line_steps: int = LINE_STEPS) -> Layout:
    """Distribute ``n_knots`` over the phases (at least 2 free knots before the grasp)."""
    fixed = 4 * line_steps + 3  # start + lines + grasp-closed/place/release bookkeeping
    free = n_knots - fixed
    if free < 4:
        raise ValueError(f"{n_knots} knots are too few; at least {fixed + 4} are needed")
    n_approach = max(2, (free * 2) // 5)
    n_transfer = free - n_approach
    phases: list[str] = ["approach"]
    phases += ["approach"] * n_approach  # last one is the pregrasp
    pregrasp = len(phases) - 1
    phases += ["approach"] * (line_steps - 1) + ["grasp", "grasp"]
    grasp, grasp_closed = len(phases) - 2, len(phases) - 1
    phases += ["lift"] * line_steps
    lift = len(phases) - 1
    phases += ["transfer"] * n_transfer
    phases[-1] = "preplace"
    preplace = len(phases) - 1
    phases += ["preplace"] * (line_steps - 1) + ["place"]
    place = len(phases) - 1
    phases += ["release"]
    release = len(phases) - 1
    phases += ["retreat"] * line_steps
    retreat = len(phases) - 1
    assert len(phases) == n_knots, (len(phases), n_knots)
    return Layout(tuple(phases), pregrasp, grasp, grasp_closed, lift, preplace, place, release, retreat)
