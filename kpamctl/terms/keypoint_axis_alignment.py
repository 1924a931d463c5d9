"""``keypoint_axis_alignment``: the axis ``from`` → ``to`` between two keypoints along ``target_axis``.

a = (p_to − p_from)/‖·‖. Constraint: the components of a across t within ±sin(tol)/√2 (the square
inscribed in the cone, conservative, linear in a, well linearised near the target) and
cos(tol) − a·t ≤ 0 (a gradient far from it); for tolerances of 90° and more, the cosine row only. Cost: w(1 − a·t) = (w/2)‖a − t‖² (residual √(w/2)(a − t)).
As a constraint the tolerance is shrunk by atan((e_from + e_to)/‖p_to − p_from‖), the two
keypoints' expected perception errors e (m), so that the true axis lands inside it too.
"""

from __future__ import annotations

from typing import Any, Iterator

import numpy as np

from kpamctl.terms.base import AtRest, HintContext, KeypointAxis, PlaceKnot, Problem, Rows, SpecContext, TermType, as_rows, unit


def axis_rows(term: TermType, a: np.ndarray, Ja: np.ndarray, target: np.ndarray, nq: int, reserve: float = 0.0) -> Rows:
    """Rows of an alignment between a unit axis ``a`` (Jacobian ``Ja``) and ``target``, the
    tolerance less ``reserve`` (rad; at least a fifth of it is always left)."""
    if term.is_cost:
        w = np.sqrt(term.weight / 2)
        return as_rows("cost", w * (a - target), w * Ja, nq)
    full = np.radians(float(term.params["tolerance_deg"]))
    tol = max(full - reserve, 0.2 * full)
    if tol >= np.pi / 2:
        return as_rows("ineq", np.cos(tol) - float(a @ target), -(target @ Ja), nq)
    U = across(target)  # 2 × 3
    s = np.sin(tol) / np.sqrt(2.0)
    u, Ju = U @ a, U @ Ja
    # the cosine row is implied by the square ones but keeps a gradient when the axis is far off
    values = np.concatenate([u - s, -u - s, [np.cos(tol) - float(a @ target)]])
    return as_rows("ineq", values, np.vstack([Ju, -Ju, -(target @ Ja)]), nq)


def axis_cost_at_tolerance(term: TermType) -> float | None:
    """The cost form 1 − cos θ at θ = the tolerance (for tolerances under 90°)."""
    tol = np.radians(float(term.params.get("tolerance_deg", 0.0)))
    return float(1.0 - np.cos(tol)) if 0 < tol < np.pi / 2 else None


def axis_hint(term: TermType, ctx: HintContext) -> str:
    """The failure hint of an alignment term."""
    return (f"the axis cannot be brought within {term.params.get('tolerance_deg')}° of {term.params.get('target_axis')}{ctx.conflict}: "
            "raise tolerance_deg, or check target_axis (a grasp from the top turns the object only about the vertical so far)")


def across(t: np.ndarray) -> np.ndarray:
    """Two unit vectors (rows) orthogonal to the unit vector ``t`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u1 = np.cross(t, helper)
    u1 /= np.linalg.norm(u1)
    return np.vstack([u1, np.cross(t, u1)])


def angle_deg(a: np.ndarray, t: np.ndarray) -> float:
    """Angle between two directions, degrees."""
    c = float(np.dot(a, t) / (np.linalg.norm(a) * np.linalg.norm(t)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


class KeypointAxisAlignment(TermType):
    type_name = "keypoint_axis_alignment"
    path_constraint = True
    keypoint_fields = ("from", "to")
    direction_fields = ("target_axis",)
    violation_unit = ""
    judged_at_rest = True
    centred_cost = True

    @classmethod
    def keypoint_axis(cls, params: dict[str, Any]) -> KeypointAxis:
        target = np.asarray(params["target_axis"], dtype=float)
        return KeypointAxis(params["from"], params["to"], target / np.linalg.norm(target), float(np.radians(float(params["tolerance_deg"]))))

    @classmethod
    def extra_checks(cls, term: dict[str, Any], ctx: SpecContext) -> Iterator[Problem]:
        if isinstance(term.get("from"), str) and term.get("from") == term.get("to"):
            yield Problem(("to",), f"'from' and 'to' are the same keypoint '{term['to']}'; an axis needs two")

    def __init__(self, term, task):
        super().__init__(term, task)
        self.target = unit(self.params["target_axis"])

    def cost_at_tolerance(self) -> float | None:
        return axis_cost_at_tolerance(self)

    def measure_at_rest(self, knot: PlaceKnot) -> AtRest:
        """The angle (deg) between the keypoint axis and its target."""
        a = knot.keypoint(self.params["to"])[0] - knot.keypoint(self.params["from"])[0]
        return self._at_rest(knot, angle_deg(a, self.target), "deg", self.params["tolerance_deg"])

    def hint(self, ctx: HintContext) -> str:
        return axis_hint(self, ctx)

    def satisfied(self, knot: PlaceKnot, tol: float = 1e-6) -> bool:
        return self.path_value(knot)[0] <= float(self.params["tolerance_deg"]) + np.degrees(tol)

    def path_value(self, knot: PlaceKnot) -> tuple[float, str]:
        """The angle (deg) between the keypoint axis and its target."""
        a = knot.keypoint(self.params["to"])[0] - knot.keypoint(self.params["from"])[0]
        return angle_deg(a, self.target), "deg"

    def evaluate(self, knot: PlaceKnot) -> Rows:
        p0, J0 = knot.keypoint(self.params["from"])
        p1, J1 = knot.keypoint(self.params["to"])
        v = p1 - p0
        length = float(np.linalg.norm(v))
        a = v / length
        Ja = (np.eye(3) - np.outer(a, a)) @ (J1 - J0) / length
        # the keypoints' expected perception errors tilt the true axis by up to about
        # atan((e_from + e_to) / length): kept in reserve so that it lands inside too
        errors = getattr(knot, "keypoint_errors", {})
        reserve = float(np.arctan2(errors.get(self.params["from"], 0.0) + errors.get(self.params["to"], 0.0), length))
        return axis_rows(self, a, Ja, self.target, knot.nq, reserve)
