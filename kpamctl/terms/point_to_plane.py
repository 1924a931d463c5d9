"""``point_to_plane``: a keypoint within ``tolerance`` metres of a plane through ``target``.

d = n·(p − t). Constraint: ±d − tol ≤ 0; with ``side: above`` only −d − tol ≤ 0 (the keypoint on
the normal's side of the plane, or at most ``tolerance`` behind it), with ``side: below`` only
d − tol ≤ 0. Cost: w d² (residual √w d). As a constraint tol is the tolerance less the keypoint's
expected perception error (at least a fifth of it left).
"""

from __future__ import annotations

import numpy as np

from kpamctl.terms.base import AtRest, HintContext, PlaceKnot, Rows, TermType, as_rows, unit


SIDES = ("both", "above", "below")
"""``side`` values: within the band around the plane, or bounded on one side only."""


class PointToPlane(TermType):
    type_name = "point_to_plane"
    path_constraint = True
    keypoint_fields = ("keypoint",)
    point_fields = ("target",)
    direction_fields = ("plane_normal",)
    centred_cost = True

    def __init__(self, term, task):
        super().__init__(term, task)
        self.target = self.target_point()
        self.normal = unit(self.params["plane_normal"])
        self.side = self.params.get("side", "both")

    def evaluate(self, knot: PlaceKnot) -> Rows:
        p, J = knot.keypoint(self.params["keypoint"])
        d = float(self.normal @ (p - self.target))
        g = self.normal @ J
        if self.is_cost:
            w = np.sqrt(self.weight)
            return as_rows("cost", w * d, w * g, knot.nq)
        # as point_to_point: the keypoint's expected perception error kept in reserve (at least a
        # fifth of the tolerance left), so that the true keypoint lands inside the band too
        full = float(self.params["tolerance"])
        reserve = float(getattr(knot, "keypoint_errors", {}).get(self.params["keypoint"], 0.0))
        tol = max(full - reserve, 0.2 * full)
        if self.side == "above":
            return as_rows("ineq", [-d - tol], -g, knot.nq)
        if self.side == "below":
            return as_rows("ineq", [d - tol], g, knot.nq)
        return as_rows("ineq", [d - tol, -d - tol], np.vstack([g, -g]), knot.nq)

    def path_value(self, knot: PlaceKnot) -> tuple[float, str]:
        """The keypoint's signed distance (m) from the plane, along its normal."""
        return float((knot.keypoint(self.params["keypoint"])[0] - self.target) @ self.normal), "m"

    def centring(self):
        """A one-sided bound has no centre to aim at."""
        return super().centring() if self.side == "both" else None

    def measure_at_rest(self, knot: PlaceKnot) -> AtRest:
        """The keypoint's signed distance (m) from the plane, along its normal."""
        return self._at_rest(knot, float((knot.keypoint(self.params["keypoint"])[0] - self.target) @ self.normal))

    def hint(self, ctx: HintContext) -> str:
        return (f"keypoint {self.params['keypoint']} cannot reach the plane through {self.params.get('target')}{ctx.conflict}: "
                "raise tolerance or move the plane")

    def cost_at_tolerance(self) -> float | None:
        """d² on the edge (m²)."""
        tol = float(self.params.get("tolerance", 0.0))
        return tol * tol if tol > 0 and self.side == "both" else None
