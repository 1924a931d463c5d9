"""Planning on a perceived object, with the confident shape as a fallback.

:func:`plan_perceived` plans on the object model of a perception (the network's cut of the
completion). When that plan has no trajectory, because no grasp the gripper can open around
exists (pre-flight check ``grasp``) or because no plan is feasible, the completion is cut again at
each probability of :data:`kpamctl.object_model.CONFIDENT_CUTS` in turn and planned on. The first
plan with a trajectory is kept; its report says which cut it used. When none has one, the first
attempt's outcome stands: its pre-flight error is raised again, or its infeasible result returned.

Other pre-flight failures (the start, the reach, a container too small for the object) are not
retried. A smaller shape would only hide them.

Why: the network's threshold is the one that maximises validation IoU. Where a shoe's side is unseen,
that cut is often too wide for the 110 mm stroke, or so close to the scene that no plan keeps the
clearance. The confident shape keeps only material the network is sure of. The keypoints, which
state the target, are the same in every attempt. Figures: docs/results.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, NamedTuple, Sequence

from kpamctl.errors import InputError, PreflightError
from kpamctl.object_model import CONFIDENT_CUTS, ObjectModel, from_perception

if TYPE_CHECKING:
    from kpamctl.plan.planner import PlanResult

RETRIED_CHECKS = ("grasp", "hold")
"""Pre-flight checks whose failure the confident shape may cure."""


class PerceivedPlan(NamedTuple):
    """The plan kept and the object model it was planned on."""

    result: PlanResult
    obj: ObjectModel


def plan_perceived(perception, planner: Callable[[ObjectModel], PlanResult], *, obj: ObjectModel | None = None,
                   cuts: Sequence[float] = CONFIDENT_CUTS) -> PerceivedPlan:
    """Plan with ``planner`` (object model → PlanResult) on ``perception``'s object (``obj`` when
    already built by :func:`~kpamctl.object_model.from_perception`), then on its confident shapes
    at ``cuts`` while no plan has a trajectory (see the module docstring)."""
    obj = from_perception(perception) if obj is None else obj
    first_error: PreflightError | None = None
    try:
        first = planner(obj)
    except PreflightError as exc:
        if exc.check not in RETRIED_CHECKS:
            raise
        first, first_error = None, exc
    if first is not None and first.trajectory is not None:
        return PerceivedPlan(first, obj)
    why = str(first_error) if first is None else first.report.message  # first is None just when it raised
    for level in cuts:
        try:
            cut = from_perception(perception, confidence=level)
        except InputError:  # nothing of the object is that certain
            break
        try:
            again = planner(cut)
        except PreflightError as exc:
            if exc.check not in RETRIED_CHECKS:
                break
            continue
        if again.trajectory is not None:
            again.report.notes.append(f"planned on the completion cut at probability {level:g} (the confident "
                                      f"shape): on the network's own cut, {why}")
            return PerceivedPlan(again, cut)
    if first_error is not None:
        raise first_error
    assert first is not None  # the first attempt returned when it did not raise
    return PerceivedPlan(first, obj)
