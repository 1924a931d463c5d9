"""The trajectory optimisation problem of kPAM-SC (eq. 2–6), convexified for the SQP.

Variables: the joint configurations of every knot but the start (fixed) and the release knot
(which repeats the place configuration). Costs: joint-path smoothness Σ‖q_{t+1} − q_t‖² plus the
spec's costs at the place knot. Constraints: joint limits and a per-segment joint step limit
(linear, exact); the grasp pose and the straight-line motions (equalities); the spec's place
constraints; clearance ≥ δ at every knot and swept between knots, with the object resting before
the grasp, attached to the gripper from the grasp to the place knot, and resting where it was put
after the release.

Why one module: one class, TrajectoryProblem, whose linearisation builds every row of the SQP from
shared per-knot kinematics; the place problem and the held-object knot are their own modules.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from kpamctl.geometry.bodies import Body
from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.optim.problem import LinearConstraints, Linearization
from kpamctl.plan.held import HeldKnot, skew
from kpamctl.plan.layout import LINE_STEPS, Layout
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec
from kpamctl.plan.aim import aim_terms
from kpamctl.terms import TERM_TYPES, TermType

HAND_OBJECT_MIN = 0.003
"""Metres: hand-vs-object clearance on the straight lines into the grasp and out of the release,
where the open fingers straddle the object by design."""


CLEARANCE_BUFFER = 0.003
"""Metres added to the spec's clearance when planning: the linearised, knot-and-hull constraints
are met to the SQP's tolerance (1 mm) and between knots the joint-space path bulges off the hull
by up to a millimetre or two; the dense check then finds the spec's clearance."""

PAIR_CLEARANCE_BUFFER = 0.001
"""Metres added instead, around the place, to a pair's own clearance (a spec ``clearance`` term
between two named things, e.g. a handle loop around a peg): there the motion is the straight
approach line in short, rotation-free steps, whose joint path leaves the knots' hulls by about a
tenth of a millimetre, and a tight pair has no 3 mm to spare."""


def planning_clearance(task: TaskSpec, a: str, b: str, near_place: bool) -> float:
    """The clearance (m) the planner asks of a pair: the spec's (global, or the pair's own near the
    place) plus CLEARANCE_BUFFER, or PAIR_CLEARANCE_BUFFER where the pair's own applies."""
    need = task.required_clearance(a, b, near_place)
    own = near_place and frozenset((a.split("/", 1)[0], b.split("/", 1)[0])) in task.pair_clearances
    return need + (PAIR_CLEARANCE_BUFFER if own else CLEARANCE_BUFFER)


PATH_BUFFER = 0.002
"""Added to a path constraint's rows at the knots (metres for a plane bound, the sine and cosine
rows of an alignment: about 0.1–0.5° at 5–45°), so that it still holds between the knots, which
only the dense check sees."""

MAX_JOINT_STEP = 0.4
"""Radians: the largest change of any joint between consecutive knots (a linear constraint of the
problem; it keeps the swept hulls' rotation bulge small)."""

LEAVING_SUPPORT_MIN = -0.001
"""Metres: the held object against the scene on the segment out of the grasp, where it starts
resting on its support (contact is expected; penetration is not)."""


@dataclass(frozen=True)
class Grasp:
    """A grasp: tool-frame pose in the world at perception time, and finger openings (m)."""

    T_world_ee: np.ndarray
    width: float
    """Opening when closed on the object."""
    open_width: float
    """Opening on the way in and after release."""

    @cached_property
    def T_ee_object(self) -> np.ndarray:
        """The object's pose in the tool frame (4×4, m): the inverse of the grasp pose, made once."""
        return np.linalg.inv(self.T_world_ee)


class _RowBuffer:
    """Accumulates rows whose Jacobians touch one or two knot blocks of the variable vector."""

    def __init__(self, nq: int):
        self.nq = nq
        self.values: list[float] = []
        self.labels: list[str] = []
        self._r: list[np.ndarray] = []
        self._c: list[np.ndarray] = []
        self._v: list[np.ndarray] = []

    def add(self, values, blocks: list[tuple[int | None, np.ndarray]], label: str | list[str]) -> None:
        """``blocks``: (variable block index or None for a fixed knot, Jacobian m × nq); ``label``
        names every row, or is a list with one name per row."""
        values = np.atleast_1d(np.asarray(values, dtype=float))
        m = len(values)
        if m == 0:
            return
        rows = np.arange(len(self.values), len(self.values) + m)
        for block, J in blocks:
            if block is None:
                continue
            J = np.asarray(J, dtype=float).reshape(m, self.nq)
            self._r.append(np.repeat(rows, self.nq))
            self._c.append(np.tile(np.arange(block * self.nq, (block + 1) * self.nq), m))
            self._v.append(J.ravel())
        self.values.extend(values.tolist())
        self.labels.extend(label if isinstance(label, list) else [label] * m)

    def matrix(self, n: int) -> tuple[np.ndarray, sp.csr_matrix]:
        m = len(self.values)
        if not self._r:
            return np.asarray(self.values), sp.csr_matrix((m, n))
        M = sp.coo_matrix((np.concatenate(self._v), (np.concatenate(self._r), np.concatenate(self._c))), shape=(m, n))
        return np.asarray(self.values), M.tocsr()


def pose_error(T: np.ndarray, T_target: np.ndarray) -> np.ndarray:
    """[position error; rotation error log(R Rₜᵀ)] (m, rad)."""
    return np.concatenate([T[:3, 3] - T_target[:3, 3], pin.log3(T[:3, :3] @ T_target[:3, :3].T)])


class TrajectoryProblem:
    """kPAM-SC's trajectory problem for one grasp; implements :class:`kpamctl.optim.problem.SQPProblem`."""

    def __init__(
        self,
        task: TaskSpec,
        robot: RobotModel,
        world: CollisionWorld,
        layout: Layout,
        grasp: Grasp,
        object_bodies: tuple[Body, ...],
        keypoints: dict[str, np.ndarray],
        hull: np.ndarray,
        *,
        envelope: tuple[Body, ...] | None = None,
        max_step: float = MAX_JOINT_STEP,
        hand_object_min: float = HAND_OBJECT_MIN,
        keypoint_errors: dict[str, float] | None = None,
    ):
        self.task, self.robot, self.world, self.layout, self.grasp = task, robot, world, layout, grasp
        self.bodies, self.keypoints, self.hull = object_bodies, keypoints, hull
        self.envelope = envelope
        self.keypoint_errors = keypoint_errors or {}
        self.hand_object_min = hand_object_min
        """Hand-vs-object clearance (m) on the straight lines: HAND_OBJECT_MIN, or less for a grasp
        that leaves less room between the open fingers and the object."""
        profile = task.profile
        self.margin = task.query_margin
        self.swept = bool(profile["collision"].get("swept", True))
        self.nq = robot.nq
        self.knots = layout.variable_knots
        self.block = {k: i for i, k in enumerate(self.knots)}
        for k in (layout.grasp_closed, layout.release):
            self.block[k] = self.block[layout.same_as(k)]
        self.n = len(self.knots) * self.nq
        self.q_start = np.asarray(task.start_q, dtype=float)
        self.terms: list[TermType] = [TERM_TYPES[t.type](t, task) for t in (*task.constraints, *task.costs)]
        self.aims: list[TermType] = aim_terms(task)
        self.path_terms: list[TermType] = [TERM_TYPES[t.type](t, task) for t in task.transfer]
        """Path constraints, rows at every knot of the carry (``Layout.transfer_knots``)."""
        self.openings = self._openings()
        self._clearances: dict[tuple[str, str, bool], float] = {}
        self._kins = {k: robot.kinematics() for k in range(layout.n_knots)}
        self._kins[0].update(self.q_start, self.openings[0])
        carry = list(layout.transfer_knots()) if self.path_terms else []
        self._path_segments = list(zip(carry[:-1], carry[1:]))
        """Consecutive carry knots whose middle the path constraints also hold at."""
        self._mid_kins = {a: robot.kinematics() for a, _ in self._path_segments}
        self._build_quadratic()
        self._build_linear(max_step)
        self._line_targets()

    # ------------------------------------------------------------------ fixed parts

    def _openings(self) -> list[float]:
        L = self.layout
        held = range(L.grasp_closed, L.place + 1)
        return [self.grasp.width if k in held else self.grasp.open_width for k in range(L.n_knots)]

    def _segments(self) -> list[tuple[int, int]]:
        L = self.layout
        return [(k, k + 1) for k in range(L.n_knots - 1) if (k, k + 1) not in L.repeated_segments]

    def _build_quadratic(self) -> None:
        rows, cols, vals = [], [], []
        segs = self._segments()
        for s, (a, b) in enumerate(segs):
            for k, sign in ((a, -1.0), (b, 1.0)):
                if k == 0:
                    continue
                blk = self.block[k]
                rows.append(np.arange(s * self.nq, (s + 1) * self.nq))
                cols.append(np.arange(blk * self.nq, (blk + 1) * self.nq))
                vals.append(np.full(self.nq, sign))
        D = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(len(segs) * self.nq, self.n)).tocsr()
        d0 = np.zeros(len(segs) * self.nq)
        for s, (a, _b) in enumerate(segs):
            if a == 0:
                d0[s * self.nq:(s + 1) * self.nq] = -self.q_start
        self.P = (2.0 * D.T @ D).tocsc()
        self.c = 2.0 * (D.T @ d0)
        self._D, self._d0 = D, d0

    def _build_linear(self, max_step: float) -> None:
        lb = np.tile(self.robot.lower, len(self.knots))
        ub = np.tile(self.robot.upper, len(self.knots))
        D, d0 = self._D, self._d0
        A = sp.vstack([D, -D], format="csr")
        step = np.full(D.shape[0], max_step)
        b = np.concatenate([step - d0, step + d0])
        self.linear = LinearConstraints(lb, ub, A, b)

    def _line_targets(self) -> None:
        """Tool-frame targets of the approach and lift lines (fixed by the grasp)."""
        L, T_g = self.layout, self.grasp.T_world_ee
        z = T_g[:3, 2]
        offset = self.task.pregrasp_offset
        self.fixed_targets: dict[int, np.ndarray] = {}
        line = list(L.approach_line())
        for i, k in enumerate(line):
            s = i / (len(line) - 1)
            T = T_g.copy()
            T[:3, 3] = T_g[:3, 3] - (1 - s) * offset * z
            self.fixed_targets[k] = T
        lift = list(L.lift_line())[1:]
        for i, k in enumerate(lift, start=1):
            T = T_g.copy()
            T[:3, 3] = T_g[:3, 3] + (i / len(lift)) * offset * np.array([0.0, 0.0, 1.0])
            self.fixed_targets[k] = T
        pa = self.task.place_approach
        self.place_dir = pa.direction if pa is not None else np.array([0.0, 0.0, -1.0])
        self.place_dist = pa.distance if pa is not None else offset
        self.retreat_dist = offset

    # ------------------------------------------------------------------ helpers

    def q_of(self, x: np.ndarray, k: int) -> np.ndarray:
        if k == 0:
            return self.q_start
        b = self.block[k]
        return x[b * self.nq:(b + 1) * self.nq]

    def full_path(self, x: np.ndarray) -> np.ndarray:
        """Every knot's configuration (n_knots × nq), start and release included."""
        return np.array([self.q_of(x, k) for k in range(self.layout.n_knots)])

    def initial_vector(self, path: np.ndarray) -> np.ndarray:
        return np.concatenate([path[k] for k in self.knots])

    def state(self, **kw) -> ObjectState:
        """The object with its robot-facing bodies and its envelope against the scene."""
        return ObjectState(self.bodies, envelope=self.envelope, **kw)

    def object_state(self, k: int, T_world_placed: np.ndarray | None) -> ObjectState:
        L = self.layout
        if k < L.grasp:
            return self.state()
        if k == L.grasp:
            return self.state(hand_contact=True)
        if k <= L.place:
            return self.state(T_ee_object=self.grasp.T_ee_object, hand_contact=True)
        return self.state(T_world_object=T_world_placed, hand_contact=k == L.release)

    def _relaxed(self, k: int) -> bool:
        """Knots where hand-vs-object needs only be ≥ HAND_OBJECT_MIN: the straight lines into the
        grasp and out of the release (the pregrasp and the last retreat knot keep the clearance)."""
        L = self.layout
        return L.pregrasp < k < L.grasp or L.release < k < L.retreat

    def _clearance(self, a: str, b: str, near_place: bool) -> float:
        """:func:`planning_clearance` of the pair of body labels ``a``, ``b`` (m), kept per pair of
        owners: it depends on nothing else, and a linearisation asks it for hundreds of rows."""
        key = (a.split("/", 1)[0], b.split("/", 1)[0], near_place)
        need = self._clearances.get(key)
        if need is None:
            need = self._clearances[key] = planning_clearance(self.task, a, b, near_place)
        return need

    def _update(self, x: np.ndarray) -> None:
        for k in range(1, self.layout.n_knots):
            self._kins[k].update(self.q_of(x, k), self.openings[k])
        for a, b in self._path_segments:
            self._mid_kins[a].update(0.5 * (self.q_of(x, a) + self.q_of(x, b)), self.openings[a])

    def place_knot(self) -> HeldKnot:
        """The held object at the place knot (after ``linearize``/``values``)."""
        L = self.layout
        obj = self.state(T_ee_object=self.grasp.T_ee_object, hand_contact=True)
        return HeldKnot(self._kins[L.place], self.task, self.grasp.T_ee_object, self.keypoints, self.hull, self.world, obj,
                        self.margin, self.keypoint_errors)

    # ------------------------------------------------------------------ linearisation

    def linearize(self, x: np.ndarray) -> Linearization:
        self._update(x)
        L, nq = self.layout, self.nq
        res, ineq, eq = _RowBuffer(nq), _RowBuffer(nq), _RowBuffer(nq)
        place = self.place_knot()
        bP = self.block[L.place]
        self.term_rows: list[tuple[TermType, Any]] = []
        for term in self.terms:
            lin = term.evaluate(place)
            self.term_rows.append((term, lin))
            target = res if lin.kind == "cost" else ineq
            target.add(lin.values, [(bP, lin.jac)], term.label)
        for term in self.aims:  # towards the middle of each tolerance (plan/aim.py)
            lin = term.evaluate(place)
            res.add(lin.values, [(bP, lin.jac)], term.label)
        T_placed = place.T_world_object
        # path constraints at every knot of the carry and in the middle of each segment between two
        # (the joint path's midpoint, where it bulges furthest from the knots; ∂/∂q_a = ∂/∂q_b =
        # half the midpoint's Jacobian), tightened by PATH_BUFFER for the rest of the way between them
        points = [(self._kins[k], [(k, 1.0)], f"knot {k}") for k in (L.transfer_knots() if self.path_terms else ())]
        points += [(self._mid_kins[a], [(a, 0.5), (b, 0.5)], f"between knots {a} and {b}") for a, b in self._path_segments]
        for kin, weights, where in points:
            held = HeldKnot(kin, self.task, self.grasp.T_ee_object, self.keypoints, self.hull, keypoint_errors=self.keypoint_errors)
            for term in self.path_terms:
                path_rows = term.evaluate(held)
                ineq.add(path_rows.values + PATH_BUFFER, [(self.block[k], w * path_rows.jac) for k, w in weights], f"{term.label}|{where}")
        # straight lines and the grasp pose
        for k, T_t in self.fixed_targets.items():
            kin = self._kins[k]
            J = kin.frame_jacobian(self.robot.ee_frame_id)
            eq.add(pose_error(kin.frame_pose(self.robot.ee_frame_id), T_t), [(self.block[k], J)], f"grasp pose|knot {k}" if k == L.grasp else f"straight line|knot {k}")
        kinP = self._kins[L.place]
        T_P = kinP.frame_pose(self.robot.ee_frame_id)
        J_P = kinP.frame_jacobian(self.robot.ee_frame_id)
        # into the place along the spec's approach direction; out of the release straight back
        # along the gripper's own axis (the way the open fingers came in around the object)
        z_P = T_P[:3, 2]
        dz_P = -skew(z_P) @ J_P[3:]  # ∂z_P/∂q_P
        for ks, back in ((list(L.place_line())[:-1], True), (list(L.retreat_line())[1:], False)):
            n_line = LINE_STEPS
            for i, k in enumerate(ks):
                frac = (n_line - i) / n_line if back else (i + 1) / n_line
                T_t = T_P.copy()
                dP = -J_P.copy()
                if back:
                    T_t[:3, 3] = T_P[:3, 3] - frac * self.place_dist * self.place_dir
                else:
                    T_t[:3, 3] = T_P[:3, 3] - frac * self.retreat_dist * z_P
                    dP[:3] += frac * self.retreat_dist * dz_P
                kin = self._kins[k]
                J = kin.frame_jacobian(self.robot.ee_frame_id)
                eq.add(pose_error(kin.frame_pose(self.robot.ee_frame_id), T_t), [(self.block[k], J), (bP, dP)], f"straight line|knot {k}")
        # clearance at knots
        hand = self.world.hand_labels
        for k in range(1, L.n_knots):
            if k in (L.grasp_closed, L.release):
                continue  # same configuration as the grasp / place knot, checked there
            obj = self.object_state(k, T_placed)
            relaxed = self._relaxed(k)
            rows = self.world.query(self._kins[k], obj, margin=self.margin)
            if rows:
                near_place = k >= L.preplace
                need = np.array([self.hand_object_min if relaxed and r.a in hand and r.b.startswith("object/")
                                 else self._clearance(r.a, r.b, near_place) for r in rows])
                ineq.add(need - np.array([r.distance for r in rows]), [(self.block[k], -np.array([r.jac for r in rows]))],
                         [f"clearance|knot {k}: {r.a} vs {r.b}" for r in rows])
        # swept clearance between knots
        if self.swept:
            for a, b in self._segments():
                if L.grasp_closed <= a and b <= L.place:
                    obj = self.state(T_ee_object=self.grasp.T_ee_object, hand_contact=True)
                elif a >= L.release:
                    obj = self.state(T_world_object=T_placed)
                else:
                    obj = self.state()
                relaxed = (L.pregrasp <= a and b <= L.grasp) or (L.release <= a and b <= L.retreat)
                leaving_support = a == L.grasp_closed  # the held object starts on its support
                swept_rows = self.world.query_swept(self._kins[a], self._kins[b], obj, margin=self.margin)
                if not swept_rows:
                    continue
                near_place = a >= L.preplace
                need = np.array([
                    LEAVING_SUPPORT_MIN if leaving_support and r.a.startswith("object/")
                    else self.hand_object_min if relaxed and r.a in hand and r.b.startswith("object/")
                    else self._clearance(r.a, r.b, near_place)
                    for r in swept_rows
                ])
                blocks = [(self.block.get(a) if a != 0 else None, -np.array([r.jac0 for r in swept_rows])),
                          (self.block[b], -np.array([r.jac1 for r in swept_rows]))]
                ineq.add(need - np.array([r.distance for r in swept_rows]), blocks, [f"swept clearance|knots {a}-{b}: {r.a} vs {r.b}" for r in swept_rows])
        r, R = res.matrix(self.n)
        g, G = ineq.matrix(self.n)
        h, E = eq.matrix(self.n)
        return Linearization(r, R, g, G, h, E, ineq.labels, eq.labels)

    values = linearize
