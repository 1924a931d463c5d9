"""The outcome classes of a trial (the kPAM-SC paper's Table II), shared by ``kpamctl eval`` (the
kinematic judge) and ``kpamctl simulate`` (the physics judge)."""

from __future__ import annotations

from enum import StrEnum


class Outcome(StrEnum):
    """A trial's outcome; the value is the word reports and trial files use."""

    SUCCESS = "success"
    GRASP_FAILURE = "grasp failure"
    """No grasp, the fingers miss the true object, or it slips out of them."""
    PLANNING_FAILURE = "planning failure"
    """No feasible plan (or perception found no object)."""
    EXECUTION_FAILURE = "execution failure"
    """A collision, or the object not at its target."""
    UNUSABLE_MESH = "unusable mesh"
    """A real-mesh trial whose mesh the intake (or the scene) refused."""
    INFRASTRUCTURE_FAILURE = "infrastructure failure"
    """The worker running the trial died (killed, out of memory) on every retry: no verdict on the
    plan. Not written to a trial file, so a rerun of the campaign runs it again."""
