"""Aim costs: pull each place constraint towards the centre of its tolerance.

A constraint alone lets the optimiser stop anywhere inside its tolerance, and the path costs push
the place pose to the edge nearest the start. The plan then holds for the *perceived* keypoints,
but a perception error of a millimetre or two takes the *true* keypoint over the edge (seen in
``kpamctl eval``: "target missed" with the perceived bottom exactly on a corner of its tolerance
box). So every constraint with a centre — a keypoint on its target, a point on its plane, an axis
on its direction — also enters the place knot's costs in its cost form, weighted so that its cost
on the edge of the tolerance is the profile's ``sqp.aim_cost`` (the same pull whatever the units).
"""

from __future__ import annotations

from kpamctl.spec.model import TaskSpec, TermSpec
from kpamctl.terms import TERM_TYPES, TermType

DEFAULT_AIM_COST = 0.01
"""``sqp.aim_cost`` when a profile does not set it (cost units: the smoothness cost is Σ‖Δq‖², rad²)."""


def aim_terms(task: TaskSpec) -> list[TermType]:
    """The cost forms of the task's place constraints that have a centre, weighted as above;
    empty when the profile's ``sqp.aim_cost`` is 0."""
    c = float(task.profile["sqp"].get("aim_cost", DEFAULT_AIM_COST))
    if c <= 0:
        return []
    out: list[TermType] = []
    for spec_term in task.constraints:
        kind = TERM_TYPES[spec_term.type]
        if not kind.can_be_cost:
            continue
        edge = kind(spec_term, task).cost_at_tolerance()
        if not edge:
            continue
        params = {k: v for k, v in spec_term.params.items() if k not in ("tolerance", "tolerance_deg")}
        term = kind(TermSpec(spec_term.type, "cost", {**params, "weight": c / edge}, spec_term.where), task)
        term.label = f"aim {term.label}"
        out.append(term)
    return out
