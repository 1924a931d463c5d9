"""Pre-flight check of the path constraints where the carry starts: at the end of the lift line.

The lift raises the grasped object straight up by ``grasp.pregrasp_offset`` without turning it, so
at the first knot of the carry the object stands as it was perceived, that far higher, whatever the
optimiser does. A path constraint (``transfer.constraints``) that does not hold there cannot hold
along the carry; saying so before any optimisation names the term, where the optimiser would trade
it against the place constraints and report those instead.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from kpamctl.errors import PreflightError
from kpamctl.object_model import ObjectModel
from kpamctl.plan.place import PoseKnot
from kpamctl.spec.model import TaskSpec
from kpamctl.terms import TERM_TYPES
from kpamctl.transforms import make_transform


def check_carry_start(task: TaskSpec, obj: ObjectModel, hull: np.ndarray, grasps: Sequence) -> None:
    """PreflightError('path') naming the first path constraint that fails at the start of the
    carry for every grasp candidate (a term about the gripper's axes depends on the grasp)."""
    if not task.transfer or not grasps:
        return
    lifted = make_transform(translation=[0.0, 0.0, task.pregrasp_offset])
    pivot = np.mean(list(obj.keypoints.values()), axis=0)
    tol = float(task.profile["sqp"]["constraint_tolerance"])
    for spec_term in task.transfer:
        term = TERM_TYPES[spec_term.type](spec_term, task)
        knots = [PoseKnot(task, lifted, obj.keypoints, hull, pivot, np.asarray(g.T_world_ee)[:3, :3]) for g in grasps]
        if any(term.violation(term.evaluate(k)) <= tol for k in knots):
            continue
        value, unit = term.path_value(knots[0])
        shown = f"{value:.1f}°" if unit == "deg" else f"{value:+.3f} {unit}"
        raise PreflightError(
            "path",
            f"{term.label} cannot hold where the carry starts: the lift raises the {obj.category} "
            f"{task.pregrasp_offset} m straight up as it stands, where it measures {shown}",
            hint="a path constraint holds from the end of the lift on: loosen it, or state only what the object "
                 "already meets as it stands (a grasp does not turn it before the carry)",
            term=term.label, details={"value": value, "unit": unit},
        )
