"""``support``: static stability — the object's lowest geometry on an anchor's support plane.

h(v) = n·(v − p0) over the object's hull vertices (n: the anchor's z axis). Constraint: the lowest
vertex at most ``tolerance`` above the plane (h_min − tol ≤ 0) and none below it (−h ≤ 0 for the
vertices near the bottom). Where the anchor lies on a bounded face (a shelf board, a box top, a
container floor: ``SceneKind.faces``), the vertices near the bottom also stay within the face:
u_max − u_hi ≤ 0, u_lo − u_min ≤ 0, and the same in v, with (u, v) the vertex in the anchor's x, y
(metres) — on the board, not beside it at the board's height. Cost: w·h_min² (residual √w h_min).
"""

from __future__ import annotations

import numpy as np

from typing import Callable

from kpamctl.terms.base import AtRest, HintContext, PlaceKnot, Rows, TermType, as_rows

BOTTOM_BAND = 0.02  # metres: vertices this close to the lowest one get a "not below" row and stay on the face


class Support(TermType):
    type_name = "support"
    anchor_fields = ("plane",)

    def __init__(self, term, task):
        super().__init__(term, task)
        obj, anchor = self.params["plane"].split(".", 1)
        T = task.scene[obj].anchor(anchor)
        self.normal = T[:3, 2].copy()
        self.point = T[:3, 3] + T[:3, :3] @ np.asarray(self.params.get("offset", [0.0, 0.0, 0.0]), dtype=float)
        self.origin = T[:3, 3].copy()
        self.in_plane = T[:3, :2].T.copy()  # rows: the anchor's x and y axes (world)
        self.face = task.scene[obj].face(anchor)

    def _heights(self, knot: PlaceKnot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Hull vertices (world, m) and their Jacobians, their heights above the plane (m) and
        those heights' Jacobians, and the lowest vertex's index."""
        V, JV = knot.points(knot.hull)
        h = (V - self.point) @ self.normal
        return V, JV, h, np.einsum("i,mij->mj", self.normal, JV), int(np.argmin(h))

    def band_middle(self, knot: PlaceKnot) -> Rows:
        """A constraint's centring residual (m): the lowest vertex's height above the plane less
        half the tolerance — zero with the object in the middle of its band, clear of the plane
        (the cost form aims at the plane itself). The place seed's keypoint step uses it."""
        _, _, h, Jh, low = self._heights(knot)
        return as_rows("cost", h[low] - float(self.params["tolerance"]) / 2, Jh[low], knot.nq)

    def centring(self) -> Callable[[PlaceKnot], Rows]:
        """The middle of the band (:meth:`band_middle`), not the cost form: that aims at the plane
        itself, the band's edge, where the clearance forbids the object to be."""
        return self.band_middle

    def measure_at_rest(self, knot: PlaceKnot) -> AtRest:
        """The lowest hull vertex's height (m) above the plane."""
        V = knot.points(knot.hull)[0]
        return self._at_rest(knot, float(((V - self.point) @ self.normal).min()))

    def hint(self, ctx: HintContext) -> str:
        return f"the {ctx.category}'s lowest point cannot rest on {self.params.get('plane')}{ctx.conflict}: check the plane anchor and offset"

    def evaluate(self, knot: PlaceKnot) -> Rows:
        V, JV, h, Jh, low = self._heights(knot)
        if self.is_cost:
            w = np.sqrt(self.weight)
            return as_rows("cost", w * h[low], w * Jh[low], knot.nq)
        near = np.flatnonzero(h <= h[low] + BOTTOM_BAND)
        values: list[np.ndarray | list[float]] = [[h[low] - float(self.params["tolerance"])], -h[near]]
        jac = [Jh[low][None, :], -Jh[near]]
        if self.face is not None:
            uv = (V[near] - self.origin) @ self.in_plane.T  # (n, 2) metres in the anchor's x, y
            Juv = np.einsum("ai,mij->maj", self.in_plane, JV[near])  # (n, 2, nq)
            for axis in (0, 1):
                top, bottom = int(np.argmax(uv[:, axis])), int(np.argmin(uv[:, axis]))
                values.append([uv[top, axis] - self.face.hi[axis], self.face.lo[axis] - uv[bottom, axis]])
                jac.append(np.vstack([Juv[top, axis], -Juv[bottom, axis]]))
        return as_rows("ineq", np.concatenate(values), np.vstack(jac), knot.nq)
