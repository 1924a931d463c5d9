"""``axis_alignment``: a direction fixed to the grasped object (or the gripper) along ``target_axis``.

Rows as for ``keypoint_axis_alignment``, with the axis a = R(q)·v of the object (``frame: object``,
v in the world frame at perception time) or of the tool frame (``frame: gripper``).
"""

from __future__ import annotations

from kpamctl.terms.base import AtRest, HintContext, PlaceKnot, Rows, TermType, unit
from kpamctl.terms.keypoint_axis_alignment import angle_deg, axis_cost_at_tolerance, axis_hint, axis_rows


class AxisAlignment(TermType):
    type_name = "axis_alignment"
    path_constraint = True
    direction_fields = ("axis", "target_axis")
    violation_unit = ""
    judged_at_rest = True
    centred_cost = True

    def __init__(self, term, task):
        super().__init__(term, task)
        self.axis = unit(self.params["axis"])
        self.frame = self.params.get("frame", "object")
        self.target = unit(self.params["target_axis"])

    def cost_at_tolerance(self) -> float | None:
        return axis_cost_at_tolerance(self)

    def measure_at_rest(self, knot: PlaceKnot) -> AtRest | None:
        """The angle (deg) between the object's axis and its target; None for a gripper axis (about
        the place knot, not the object at rest)."""
        if self.frame != "object":
            return None
        return self._at_rest(knot, angle_deg(knot.axis(self.axis, "object")[0], self.target), "deg", self.params["tolerance_deg"])

    def hint(self, ctx: HintContext) -> str:
        return axis_hint(self, ctx)

    def satisfied(self, knot: PlaceKnot, tol: float = 1e-6) -> bool:
        import numpy as np

        return self.path_value(knot)[0] <= float(self.params["tolerance_deg"]) + np.degrees(tol)

    def path_value(self, knot: PlaceKnot) -> tuple[float, str]:
        """The angle (deg) between the axis and its target."""
        return angle_deg(knot.axis(self.axis, self.frame)[0], self.target), "deg"

    def evaluate(self, knot: PlaceKnot) -> Rows:
        a, Ja = knot.axis(self.axis, self.frame)
        return axis_rows(self, a, Ja, self.target, knot.nq)
