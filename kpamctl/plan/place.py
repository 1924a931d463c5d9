"""The place knot alone: where to put the held object so the spec's terms hold (kPAM's keypoint
optimisation, solved over the robot's joints so reachability and clearance come with it).

Seeds: the object moved so a constrained keypoint lands on its target, turned about the vertical
by several yaws; each yaw is then refined by kPAM's keypoint step alone (the object's translation
and yaw, no robot) towards the centre of the spec's keypoint constraints, so that e.g. a handle
ends across the peg it must go over. Each seed's tool pose is solved by IK, then the one-knot SQP
(spec terms + clearance against the scene at the place knot + joint limits) refines it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import scipy.sparse as sp

from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.optim.problem import LinearConstraints, Linearization
from kpamctl.optim.sqp import SQPResult, solve_sqp
from kpamctl.plan.held import HeldKnot
from kpamctl.plan.layout import make_layout
from kpamctl.plan.problem import MAX_JOINT_STEP, planning_clearance
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec
from kpamctl.plan.aim import aim_terms
from kpamctl.terms import TERM_TYPES
from kpamctl.terms.base import PlaceKnot, Rows
from kpamctl.transforms import make_transform, rotation_rpy


PLACE_MAX_ITERATIONS = 25
"""The one-knot problem converges in a handful of iterations when it can; this bounds the cost of
proving a seed useless."""


class PlaceProblem:
    """One knot: the place configuration for a given grasp (SQPProblem)."""

    def __init__(self, task: TaskSpec, robot: RobotModel, world: CollisionWorld, T_ee_object: np.ndarray,
                 bodies, keypoints: dict[str, np.ndarray], hull: np.ndarray, q_ref: np.ndarray, regularize: float = 1e-3,
                 envelope=None, keypoint_errors: dict[str, float] | None = None):
        self.task, self.robot, self.world = task, robot, world
        self.T_ee_object, self.keypoints, self.hull = T_ee_object, keypoints, hull
        self.keypoint_errors = keypoint_errors or {}
        self.obj = ObjectState(tuple(bodies), T_ee_object=T_ee_object, hand_contact=True, envelope=envelope)
        self.n = robot.nq
        self.P = sp.csc_matrix(2 * regularize * np.eye(self.n))
        self.c = -2 * regularize * np.asarray(q_ref, dtype=float)
        self.linear = LinearConstraints(robot.lower.copy(), robot.upper.copy())
        self.terms = [TERM_TYPES[t.type](t, task) for t in (*task.constraints, *task.costs)]
        self.aims = aim_terms(task)
        self.margin = task.query_margin
        self.kin = robot.kinematics()

    def knot(self, q: np.ndarray) -> HeldKnot:
        self.kin.update(q)
        return HeldKnot(self.kin, self.task, self.T_ee_object, self.keypoints, self.hull, self.world, self.obj, self.margin,
                        self.keypoint_errors)

    def linearize(self, x: np.ndarray) -> Linearization:
        knot = self.knot(x)
        res_v, res_j, g_v, g_j, labels = [], [], [], [], []
        for term in (*self.terms, *self.aims):
            rows = term.evaluate(knot)
            if rows.kind == "cost":
                res_v.append(rows.values)
                res_j.append(rows.jac)
            else:
                g_v.append(rows.values)
                g_j.append(rows.jac)
                labels += [term.label] * len(rows.values)
        for row in knot.distances():
            g_v.append(np.array([planning_clearance(self.task, row.a, row.b, True) - row.distance]))
            g_j.append(-row.jac[None])
            labels.append("clearance")
        n = self.n
        r = np.concatenate(res_v) if res_v else np.zeros(0)
        R = sp.csr_matrix(np.vstack(res_j)) if res_j else sp.csr_matrix((0, n))
        g = np.concatenate([np.atleast_1d(v) for v in g_v]) if g_v else np.zeros(0)
        G = sp.csr_matrix(np.vstack(g_j)) if g_j else sp.csr_matrix((0, n))
        return Linearization(r, R, g, G, np.zeros(0), sp.csr_matrix((0, n)), labels, [])

    values = linearize

    def violations(self, q: np.ndarray) -> dict[str, float]:
        """Each constraint term's violation at ``q`` (0 when it holds), and the clearance's."""
        knot = self.knot(q)
        out = {t.label: t.violation(t.evaluate(knot)) for t in self.terms if not t.is_cost}
        out["clearance"] = max([self.task.required_clearance(r.a, r.b, True) - r.distance for r in knot.distances()] + [0.0])
        return out


@dataclass
class PlaceSolution:
    """The place configuration found (``feasible`` or the least-violating attempt) and, per
    constraint term, its violation there."""

    q: np.ndarray
    result: SQPResult
    seeds_tried: int
    violations: dict[str, float]

    @property
    def feasible(self) -> bool:
        return self.result.feasible


def place_seeds(task: TaskSpec, keypoints: dict[str, np.ndarray], T_world_grasp: np.ndarray, n_yaws: int = 8) -> list[np.ndarray]:
    """Candidate tool poses at the place knot (world, 4×4): the object translated so the first
    point-to-point keypoint meets its target (else the first anchor any term names), turned about
    the vertical through that keypoint."""
    anchor_kp, target = None, None
    for term in task.constraints + task.costs:
        at = TERM_TYPES[term.type](term, task).keypoint_target()
        if at is not None:
            anchor_kp, target = at.keypoint, at.target
            break
    if target is None:
        refs = [r for t in task.constraints for f in ("target", "plane") if isinstance(r := t.params.get(f), str)]
        containers = [c for t in task.constraints if (c := TERM_TYPES[t.type].container(t.params)) is not None]
        if containers:
            target = task.scene[containers[0]].anchor("center")[:3, 3]
        elif refs:
            target = task.resolve_point(refs[0])
        else:
            target = np.mean(list(keypoints.values()), axis=0)
        pivot = np.mean(list(keypoints.values()), axis=0)
    else:
        assert anchor_kp is not None  # found together with the target
        pivot = keypoints[anchor_kp]
    turn = make_transform(turn_onto_axes(task, keypoints, T_world_grasp))
    seeds = []
    for yaw in np.linspace(0, 2 * np.pi, n_yaws, endpoint=False):
        X = make_transform(rotation_rpy([0, 0, yaw]), target) @ turn @ make_transform(translation=-pivot)
        seeds.append(X @ T_world_grasp)
    return seeds


def turn_onto_axes(task: TaskSpec, keypoints: dict[str, np.ndarray], T_world_grasp: np.ndarray) -> np.ndarray:
    """The rotation (3×3, world) that takes the object's keypoint axis onto the direction the
    first keypoint-axis place constraint asks for, when it is outside that constraint's tolerance
    as perceived (identity otherwise: the yaws about the vertical then do). A half turn (an axis
    asked upside down) goes about the gripper's approach axis made perpendicular to the object's
    axis: a turn of the wrist; any other, the smallest rotation."""
    for term in task.constraints:
        held = TERM_TYPES[term.type].keypoint_axis(term.params)
        a, b = (keypoints.get(held.start), keypoints.get(held.end)) if held is not None else (None, None)
        if held is None or a is None or b is None or np.linalg.norm(b - a) < 1e-9:
            continue
        axis = (b - a) / np.linalg.norm(b - a)
        c = float(np.clip(axis @ held.target, -1.0, 1.0))
        if np.arccos(c) <= held.tolerance:
            return np.eye(3)
        if c < -0.999:
            z = T_world_grasp[:3, 2] - (T_world_grasp[:3, 2] @ axis) * axis
            if np.linalg.norm(z) < 1e-6:
                z = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
            z /= np.linalg.norm(z)
            return 2 * np.outer(z, z) - np.eye(3)  # a half turn about z
        v = np.cross(axis, held.target)
        K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        return np.eye(3) + K + K @ K / (1 + c)
    return np.eye(3)


class PoseKnot:
    """The object moved rigidly by ``X`` (4×4, world; no robot), as a :class:`PlaceKnot` whose four
    variables are a world translation (m) and a turn about the vertical through ``pivot`` (rad):
    what kPAM's keypoint step sees. Scene distances are not part of it (none are returned)."""

    nq = 4

    def __init__(self, task: TaskSpec, X: np.ndarray, keypoints: dict[str, np.ndarray], hull: np.ndarray,
                 pivot: np.ndarray, R_world_grasp: np.ndarray):
        self.task, self.X, self.hull, self.pivot = task, X, hull, pivot
        self._keypoints, self._R_grasp = keypoints, R_world_grasp
        self.keypoint_errors: dict[str, float] = {}

    def points(self, p_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        P = np.atleast_2d(p_object)
        X = P @ self.X[:3, :3].T + self.X[:3, 3]
        J = np.zeros((len(X), 3, 4))
        J[:, :, :3] = np.eye(3)
        r = X - self.pivot
        J[:, 0, 3], J[:, 1, 3] = -r[:, 1], r[:, 0]  # e_z × r
        return X, J

    def keypoint(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        X, J = self.points(self._keypoints[name])
        return X[0], J[0]

    def axis(self, v: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        R = self.X[:3, :3] if frame == "object" else self.X[:3, :3] @ self._R_grasp
        a = R @ np.asarray(v, dtype=float)
        J = np.zeros((3, 4))
        J[0, 3], J[1, 3] = -a[1], a[0]
        return a, J

    def distances(self) -> list:
        return []


KEYPOINT_STEP_ITERATIONS = 20


def _centring_terms(task: TaskSpec) -> list[Callable[[PlaceKnot], Rows]]:
    """Each place constraint's centring residual (:meth:`kpamctl.terms.base.TermType.centring`: the
    cost form at weight 1 of a term whose cost is zero at its tolerance's centre, the middle of the
    band for ``support``): residual rows of a knot, zero with the object in the middle of every
    tolerance."""
    residuals = (TERM_TYPES[t.type](t, task).centring() for t in task.constraints)
    return [r for r in residuals if r is not None]


def keypoint_step(task: TaskSpec, X0: np.ndarray, keypoints: dict[str, np.ndarray], hull: np.ndarray,
                  R_world_grasp: np.ndarray) -> tuple[np.ndarray, bool]:
    """kPAM's keypoint optimisation over the object's translation and yaw from the pose ``X0``
    (4×4 applied to the perceived object): Gauss–Newton on the constraints' cost forms, so the seed
    sits in the middle of their tolerances. Returns the pose and whether every constraint that
    depends on the keypoints alone holds there."""
    costs = _centring_terms(task)
    constraints = [TERM_TYPES[t.type](t, task) for t in task.constraints if not TERM_TYPES[t.type].reads_distances]
    X = X0.copy()
    pivot0 = np.mean(list(keypoints.values()), axis=0)

    def knot_at(X: np.ndarray) -> PoseKnot:
        return PoseKnot(task, X, keypoints, hull, X[:3, :3] @ pivot0 + X[:3, 3], R_world_grasp)

    for _ in range(KEYPOINT_STEP_ITERATIONS if costs else 0):
        knot = knot_at(X)
        rows = [residual(knot) for residual in costs]
        r = np.concatenate([rw.values for rw in rows])
        J = np.vstack([rw.jac for rw in rows])
        step = -np.linalg.solve(J.T @ J + 1e-9 * np.eye(4), J.T @ r)
        step[:3] = np.clip(step[:3], -0.05, 0.05)  # metres
        step[3] = float(np.clip(step[3], -0.5, 0.5))  # radians
        X = make_transform(translation=step[:3]) @ make_transform(rotation_rpy([0, 0, step[3]]), knot.pivot) \
            @ make_transform(translation=-knot.pivot) @ X
        if np.linalg.norm(step[:3]) < 1e-6 and abs(step[3]) < 1e-6:
            break
    tol = float(task.profile["sqp"]["constraint_tolerance"])
    knot = knot_at(X)
    return X, all(t.violation(t.evaluate(knot)) <= tol for t in constraints)


class PlaceSeed(NamedTuple):
    """A tool pose at the place knot (world, 4×4) and whether the spec's keypoint constraints hold
    for the object it carries there."""

    T_world_ee: np.ndarray
    keypoints_hold: bool


def refined_seeds(task: TaskSpec, keypoints: dict[str, np.ndarray], hull: np.ndarray, T_world_grasp: np.ndarray,
                  n_yaws: int = 8) -> list[PlaceSeed]:
    """:func:`place_seeds`, each refined by :func:`keypoint_step`. The distinct refined poses whose
    keypoint constraints hold come first, closest in tool orientation to the grasp first; then the
    unrefined yaws of the rest (for variety when the keypoint step converges to few poses or none
    that hold)."""
    raw = place_seeds(task, keypoints, T_world_grasp, n_yaws)
    T_inv = np.linalg.inv(T_world_grasp)
    good: list[np.ndarray] = []
    rest: list[np.ndarray] = []
    for T in raw:
        X, ok = keypoint_step(task, T @ T_inv, keypoints, hull, T_world_grasp[:3, :3])
        T_ref = X @ T_world_grasp
        if not ok:
            rest.append(T)
        elif not any(np.allclose(T_ref, G, atol=1e-3) for G in good):
            good.append(T_ref)
    closeness = lambda T: -float(np.trace(T[:3, :3].T @ T_world_grasp[:3, :3]))  # noqa: E731
    return [PlaceSeed(T, True) for T in sorted(good, key=closeness)] + [PlaceSeed(T, False) for T in sorted(rest, key=closeness)]


def solve_place(task: TaskSpec, robot: RobotModel, world: CollisionWorld, T_world_grasp: np.ndarray, bodies,
                keypoints: dict[str, np.ndarray], hull: np.ndarray, q_ref: np.ndarray, max_seeds: int = 4,
                envelope=None, keypoint_errors: dict[str, float] | None = None) -> PlaceSolution:
    """The first feasible place configuration over the seeds, else the least-violating attempt.

    Seeds are tried in this order: those whose keypoint constraints hold, those IK reaches (from
    ``q_ref``), those the transfer can reach from the grasp configuration (no joint further from
    it than MAX_JOINT_STEP per transfer segment allows), then as :func:`refined_seeds` ranks them.
    A seed on the far branch of the last joint (seen: 5 rad of wrist turn from the grasp, with
    3.6 rad allowed) leaves the trajectory SQP no feasible step from its initial path."""
    T_ee_object = np.linalg.inv(T_world_grasp)
    problem = PlaceProblem(task, robot, world, T_ee_object, bodies, keypoints, hull, q_ref, envelope=envelope,
                           keypoint_errors=keypoint_errors)
    grasp_ik = solve_ik(robot, T_world_grasp, q_ref)
    layout = make_layout(task.knots)
    reach = MAX_JOINT_STEP * (layout.preplace - layout.lift)
    best: PlaceSolution | None = None
    tried = 0
    starts: list[tuple[bool, bool, bool, int, np.ndarray]] = []
    for seed in refined_seeds(task, keypoints, hull, T_world_grasp):
        ik = solve_ik(robot, seed.T_world_ee, q_ref, max_iterations=100)
        too_far = grasp_ik.success and float(np.abs(ik.q - grasp_ik.q).max()) > reach
        starts.append((not seed.keypoints_hold, not ik.success, too_far, len(starts), ik.q))
    starts.sort(key=lambda s: s[:4])
    # bounded by its iteration cap alone: the wall clock never decides a place solve, so a replay
    # (kpamctl replay) repeats it exactly whatever the machine's load
    profile = {**task.profile, "sqp": {**task.profile["sqp"], "time_limit_s": 3600.0,
                                       "max_iterations": min(PLACE_MAX_ITERATIONS, task.profile["sqp"]["max_iterations"])}}
    for *_, q_seed in starts[:max_seeds]:
        tried += 1
        res = solve_sqp(problem, q_seed, profile)
        if best is None or (res.feasible, -res.violation) > (best.result.feasible, -best.result.violation):
            best = PlaceSolution(res.x, res, tried, problem.violations(res.x))
        if res.feasible:
            break
    assert best is not None  # place_seeds gives n_yaws seeds and max_seeds is at least 1
    best.seeds_tried = tried
    return best
