"""``axis_alignment``: a direction fixed to the grasped object (or the gripper) along ``target_axis``.

Rows as for ``keypoint_axis_alignment``, with the axis a = R(q)·v of the object (``frame: object``,
v in the world frame at perception time) or of the tool frame (``frame: gripper``).
"""

from __future__ import annotations

from kpamctl.terms.base import PlaceKnot, Rows, TermType, unit
from kpamctl.terms.keypoint_axis_alignment import angle_deg, axis_cost_at_tolerance, axis_rows


class AxisAlignment(TermType):
    type_name = "axis_alignment"
    direction_fields = ("axis", "target_axis")

    def __init__(self, term, task):
        super().__init__(term, task)
        self.axis = unit(self.params["axis"])
        self.frame = self.params.get("frame", "object")
        self.target = unit(self.params["target_axis"])

    def cost_at_tolerance(self) -> float | None:
        return axis_cost_at_tolerance(self)

    def satisfied(self, knot: PlaceKnot, tol: float = 1e-6) -> bool:
        import numpy as np

        a, _ = knot.axis(self.axis, self.frame)
        return angle_deg(a, self.target) <= float(self.params["tolerance_deg"]) + np.degrees(tol)

    def evaluate(self, knot: PlaceKnot) -> Rows:
        a, Ja = knot.axis(self.axis, self.frame)
        return axis_rows(self, a, Ja, self.target, knot.nq)
