"""Dense re-check of a trajectory: is it collision-free, with the spec's clearance?

Every segment between knots is subdivided until no robot or object support point moves more than
``step`` (1 cm by default) between consecutive states, and every state is queried exactly (Coal
signed distances, no linearisation). This is how every claim of "collision-free" is judged.

Required clearance per pair: the spec's ``clearance.min_distance`` everywhere, except hand vs
object, which is excluded at the grasp and release knots and while the object is held, and needs
only to be ≥ 0 (no penetration) on the segments into the grasp and out of the release, where the
open fingers straddle the object by design; and the held object against the scene on the segment
out of the grasp, where it starts on its support (≥ −1 mm: contact, no penetration).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.geometry.bodies import Body
from kpamctl.plan.problem import LEAVING_SUPPORT_MIN
from kpamctl.plan.trajectory import Trajectory, knot_modes
from kpamctl.spec.model import TaskSpec

DEFAULT_STEP = 0.01  # metres of motion of any point between checked states
GRASP_TOUCH = 0.002  # m: a closed finger this close to the true object touches it


@dataclass
class PairClearance:
    """The smallest signed distance seen for one pair over the whole trajectory."""

    a: str
    b: str
    distance: float
    required: float
    t: float
    """Trajectory time (s) where it occurred."""

    @property
    def ok(self) -> bool:
        return self.distance >= self.required


@dataclass
class PathCheck:
    """A path constraint (``transfer.constraints``) over the densely checked carry: its worst
    value in the spec's units (degrees off the target axis, or metres from the plane along its
    normal), where it occurred, and whether it held at every state."""

    value: float
    unit: str
    t: float
    holds: bool
    states: int


@dataclass
class CheckReport:
    """Outcome of a dense check; with ground truth also the place constraints (label → holds) and
    the grasp (finger → distance to the true object when closed, m)."""

    states: int
    pairs: list[PairClearance] = field(default_factory=list)
    place: dict[str, bool] = field(default_factory=dict)
    grasp: dict[str, float] = field(default_factory=dict)
    grasp_angle: float | None = None
    """rad: with the true mesh, the worse pad contact's angle between its surface normal and the
    closing line (kpamctl.grasp.contact); it must be inside the friction cone."""
    path: dict[str, PathCheck] = field(default_factory=dict)
    """Each path constraint's label → its check along the carry (with keypoints to judge it by)."""

    @property
    def violations(self) -> list[PairClearance]:
        return [p for p in self.pairs if not p.ok]

    @property
    def grasp_ok(self) -> bool:
        """Both fingers reach the true object when closing (a finger closed onto the perceived
        width that overlaps the true wall would stop on it: contact); that the open fingers came in
        around it without touching is the dense check's."""
        from kpamctl.grasp.contact import FRICTION_CONE

        return all(d <= GRASP_TOUCH for d in self.grasp.values()) and (self.grasp_angle is None or self.grasp_angle <= FRICTION_CONE)

    @property
    def ok(self) -> bool:
        return not self.violations and all(self.place.values()) and self.grasp_ok and all(p.holds for p in self.path.values())

    @property
    def minimum(self) -> PairClearance | None:
        return min(self.pairs, key=lambda p: p.distance - p.required, default=None)


class _State:
    """One checked state: configuration, opening, time and where the object is."""

    __slots__ = ("q", "opening", "t", "held", "contact", "relaxed", "leaving")

    def __init__(self, q, opening, t, held, contact, relaxed, leaving=False):
        self.q, self.opening, self.t = q, opening, t
        self.held, self.contact, self.relaxed, self.leaving = held, contact, relaxed, leaving


def _support_points(world: CollisionWorld, kin, held_bodies: tuple[Body, ...], T_ee_object) -> np.ndarray:
    poses = kin.piece_poses()
    pts = [p[:3, :3] @ b.support.T + p[:3, 3:4] for p, b in zip(poses, world.robot_bodies)]
    if held_bodies and T_ee_object is not None:
        T = kin.frame_pose(world.robot.ee_frame_id) @ T_ee_object
        pts += [(T @ b.T_parent_body)[:3, :3] @ b.support.T + (T @ b.T_parent_body)[:3, 3:4] for b in held_bodies]
    return np.hstack(pts).T


def densify(world: CollisionWorld, traj: Trajectory, object_bodies: tuple[Body, ...] = (), step: float = DEFAULT_STEP) -> list[_State]:
    """States along the trajectory, no support point moving more than ``step`` (m) between two."""
    kin = world.robot.kinematics()
    states: list[_State] = []
    knots, modes = traj.knots, knot_modes(traj)
    for k in range(len(knots)):
        a, ma = knots[k], modes[k]
        lifting = ma == "held" and k > 0 and modes[k - 1] == "contact"  # closed on the object, still on its support
        on_line = a.line and ma in ("rest", "placed") and ((k > 0 and knots[k - 1].line) and (k + 1 < len(knots) and knots[k + 1].line))
        states.append(_State(a.q, a.gripper, a.t, ma == "held", ma in ("contact", "held"), on_line, lifting))
        if k + 1 == len(knots):
            break
        b, mb = knots[k + 1], modes[k + 1]
        held = ma == "held" and mb == "held"
        gripping = {ma, mb} == {"contact", "held"}  # the fingers close on (or open off) the object
        # the straight lines into the grasp and out of the release, where open fingers straddle the object
        relaxed = (a.line and b.line) or mb == "contact" or ma == "contact"
        leaving = held and k > 0 and modes[k - 1] == "contact"  # lifting off the support
        n = 1
        while True:
            taus = np.linspace(0.0, 1.0, n + 1)
            pts = []
            for tau in taus:
                kin.update((1 - tau) * a.q + tau * b.q, (1 - tau) * a.gripper + tau * b.gripper, jacobians=False)
                pts.append(_support_points(world, kin, object_bodies if held else (), traj.T_ee_object))
            moves = max(float(np.linalg.norm(pts[i + 1] - pts[i], axis=1).max()) for i in range(n))
            if moves <= step:
                break
            n = max(2 * n, int(np.ceil(n * moves / step)))
        for tau in taus[1:-1]:
            states.append(_State((1 - tau) * a.q + tau * b.q, (1 - tau) * a.gripper + tau * b.gripper,
                                 (1 - tau) * a.t + tau * b.t, held, held or gripping, relaxed and not held, leaving))
    return states


def dense_check(
    world: CollisionWorld,
    traj: Trajectory,
    min_clearance: float,
    object_bodies: tuple[Body, ...] = (),
    step: float = DEFAULT_STEP,
    report_margin: float = 0.05,
    task: TaskSpec | None = None,
    keypoints: dict[str, np.ndarray] | None = None,
) -> CheckReport:
    """Check ``traj`` densely; every pair closer than ``min_clearance + report_margin`` is reported
    with its minimum over the trajectory. With ``task``, pairs a clearance constraint names get that
    constraint's clearance from the preplace knot on; with ``keypoints`` (object frame of the plan,
    m) too, the task's path constraints are judged at every state of the carry."""
    states = densify(world, traj, object_bodies, step)
    near_place_from = next((k.t for k in traj.knots if k.phase == "preplace"), float("inf"))
    kin = world.robot.kinematics()
    place_pose = _placed_object_pose(world, traj)
    best: dict[tuple[str, str], PairClearance] = {}
    for s in states:
        kin.update(s.q, s.opening, jacobians=True)
        obj = None
        if object_bodies:
            if s.held:
                obj = ObjectState(object_bodies, T_ee_object=traj.T_ee_object, hand_contact=True)
            else:
                placed = place_pose[1] if place_pose is not None and s.t > place_pose[0] else None
                obj = ObjectState(object_bodies, T_world_object=placed, hand_contact=s.contact)
        for row in world.query(kin, obj, margin=min_clearance + report_margin):
            hand_object = row.a in world.hand_labels and row.b.startswith("object/")
            if hand_object and s.relaxed:
                required = 0.0
            elif s.leaving and row.a.startswith("object/"):
                required = LEAVING_SUPPORT_MIN
            elif task is not None:
                required = task.required_clearance(row.a, row.b, s.t >= near_place_from)
            else:
                required = min_clearance
            key = (row.a, row.b)
            cur = best.get(key)
            if cur is None or row.distance - required < cur.distance - cur.required:
                best[key] = PairClearance(row.a, row.b, row.distance, required, s.t)
    report = CheckReport(len(states), sorted(best.values(), key=lambda p: p.distance - p.required))
    if task is not None and task.transfer and keypoints and traj.T_ee_object is not None:
        report.path = path_checks(world, traj, states, task, keypoints)
    return report


def path_checks(world: CollisionWorld, traj: Trajectory, states: list[_State], task: TaskSpec,
                keypoints: dict[str, np.ndarray]) -> dict[str, PathCheck]:
    """Every path constraint of ``task`` at every held state of the carry (from the end of the lift
    line to the start of the place line), judged as the spec states it for ``keypoints``."""
    from kpamctl.plan.held import HeldKnot
    from kpamctl.terms import TERM_TYPES

    if traj.T_ee_object is None:
        return {}
    lifts = [k.t for k in traj.knots if k.phase == "lift"]
    t0 = lifts[-1] if lifts else 0.0
    t1 = next((k.t for k in traj.knots if k.phase == "preplace"), float("inf"))
    carry = [s for s in states if s.held and t0 - 1e-9 <= s.t <= t1 + 1e-9]
    terms = [TERM_TYPES[t.type](t, task) for t in task.transfer]
    tol = float(task.profile["sqp"]["constraint_tolerance"])
    kin = world.robot.kinematics()
    worst: dict[str, tuple[float, float, str, float]] = {}  # label → (largest row, value, unit, t)
    for s in carry:
        kin.update(s.q, s.opening, jacobians=True)
        knot = HeldKnot(kin, task, traj.T_ee_object, keypoints, np.zeros((0, 3)))
        for term in terms:
            row = float(term.evaluate(knot).values.max())  # ≤ 0 where it holds; the largest is the tightest
            if term.label not in worst or row > worst[term.label][0]:
                worst[term.label] = (row, *term.path_value(knot), s.t)
    return {label: PathCheck(value, unit, t, row <= tol, len(carry)) for label, (row, value, unit, t) in worst.items()}


def _placed_object_pose(world: CollisionWorld, traj: Trajectory) -> tuple[float, np.ndarray] | None:
    """(time of the place knot, the object's world pose after it), if the trajectory releases it."""
    if traj.T_ee_object is None:
        return None
    modes = knot_modes(traj)
    held = [k for k, m in zip(traj.knots, modes) if m == "held"]
    released = [k for k, m in zip(traj.knots, modes) if m in ("contact", "placed") and k.t > (held[-1].t if held else np.inf)]
    if not held or not released:
        return None
    kin = world.robot.kinematics()
    kin.update(held[-1].q, held[-1].gripper, jacobians=False)
    return held[-1].t, kin.frame_pose(world.robot.ee_frame_id) @ traj.T_ee_object


def check_files(traj_path: str | Path, spec_path: str | Path | None = None, object_path: str | Path | None = None,
                step: float = DEFAULT_STEP, truth_path: str | Path | None = None) -> tuple[CheckReport, TaskSpec]:
    """Load a trajectory, its spec (``spec_path`` or the trajectory's own ``spec`` field) and the
    object (``truth_path`` — the synthetic ground truth —, an object file, or the one embedded in the
    trajectory), and check densely against the spec's scene and clearance; with the truth, also the
    place constraints for the true keypoints and the grasp on the true object."""
    from kpamctl.geometry.bodies import bodies_from_pieces
    from kpamctl.geometry.scene_bodies import scene_bodies
    from kpamctl.object_model import load_object
    from kpamctl.plan.embed import spec_for
    from kpamctl.plan.trajectory import check_robot_fit, load_trajectory
    from kpamctl.robot.model import load_robot

    traj = load_trajectory(traj_path)
    spec = spec_for(traj, traj_path, spec_path)
    robot = load_robot(spec.robot)
    check_robot_fit(traj, robot)
    world = CollisionWorld(robot, scene_bodies(spec))
    bodies: tuple[Body, ...] = ()
    truth = None
    if truth_path is not None:
        from kpamctl.eval.truth import load_truth

        truth = load_truth(truth_path)
        bodies = tuple(bodies_from_pieces(truth.pieces, "object"))
    elif object_path is not None:
        bodies = tuple(bodies_from_pieces(load_object(object_path).pieces, "object"))
    elif traj.embedded.get("object"):
        from kpamctl.plan.embed import embedded_object

        bodies = tuple(bodies_from_pieces(embedded_object(traj.embedded["object"], traj_path).pieces, "object"))
    keypoints = truth.keypoints if truth is not None else traj.keypoints
    report = dense_check(world, traj, spec.min_clearance, bodies, step, task=spec, keypoints=keypoints)
    if truth is not None:
        from kpamctl.eval.place_check import place_results

        report.place = place_results(spec, traj, truth, world)
        report.grasp = grasp_on_object(world, traj, bodies)
        if truth.mesh is not None:
            report.grasp_angle = grasp_angle_on_mesh(world, traj, truth.mesh)
    return report, spec



def grasp_on_object(world: CollisionWorld, traj: Trajectory, bodies: tuple[Body, ...]) -> dict[str, float]:
    """Each finger pad's signed distance (m) to the object when the gripper has closed at the grasp
    (the pads: :meth:`kpamctl.grasp.hand.Hand.pad_names`, the finger pieces that squeeze)."""
    from kpamctl.grasp.hand import Hand

    modes = knot_modes(traj)
    closed = [k for k, m in zip(traj.knots, modes) if m == "held"]
    if not closed or not bodies:
        return {"grasp": float("inf")}
    k = closed[0]
    kin = world.robot.kinematics()
    kin.update(k.q, k.gripper)
    pads = {f"robot/{name}" for name in Hand(world.robot).pad_names()}
    out: dict[str, float] = {}
    for row in world.query(kin, ObjectState(bodies), margin=0.05):
        if row.a in pads:
            out[row.a] = min(out.get(row.a, np.inf), row.distance)
    return {f: float(out.get(f, np.inf)) for f in sorted(pads)}


def grasp_angle_on_mesh(world: CollisionWorld, traj: Trajectory, mesh: tuple[np.ndarray, np.ndarray]) -> float:
    """The worse pad contact's angle (rad) to the closing line when the gripper closes at the grasp
    on the (true) mesh ``(vertices, triangles)`` at rest in the world; inf when a pad meets no
    surface facing it, or the trajectory has no grasp."""
    from kpamctl.grasp.contact import closing_angle
    from kpamctl.grasp.hand import Hand

    modes = knot_modes(traj)
    held = [i for i, m in enumerate(modes) if m == "held"]
    if not held or held[0] == 0:
        return float("inf")
    closed, before = traj.knots[held[0]], traj.knots[held[0] - 1]
    T = world.robot.frame_pose(closed.q, world.robot.ee_frame_id, closed.gripper)
    return closing_angle(mesh, T, Hand(world.robot), max(before.gripper, closed.gripper))
