"""Plan a pick-and-place trajectory for a task spec and an object model.

compile (robot, scene, layout) → grasp candidates → for each: IK for the grasp and its straight
lines, the place knot (kPAM keypoint optimisation over the joints), IK for the place lines, a
joint-space interpolation as the initial path → the full SQP → TOPP-RA timing. The first grasp
whose SQP ends feasible gives the plan; otherwise the report says which terms stayed violated.

Why one module: the plan loop (grasps, twins, routes, deadline, replay control) and the result it
reports are one function's state; grasp choice, place, seeds, hints and timing are their own
modules.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull

from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.distance import ObjectState
from kpamctl.geometry.voxels import below_support, cap_cavities, near_points, pieces_within_budget
from kpamctl.grasp.hand import FLIP_ABOUT_APPROACH
from kpamctl.grasp.pad_physics import DEFAULT_GRIP_FORCE
from kpamctl.object_model import ObjectModel, check_object_for_task
from kpamctl.optim.sqp import SQPResult, solve_sqp
from kpamctl.plan.embed import embed
from kpamctl.plan.layout import make_layout
from kpamctl.plan.place import solve_place
from kpamctl.plan.problem import CLEARANCE_BUFFER, HAND_OBJECT_MIN, Grasp, TrajectoryProblem
from kpamctl.plan.hints import place_failures, trajectory_failures
from kpamctl.plan.preflight import run_preflight
from kpamctl.plan.seeds import PlanControl, fit_seed, restart_path
from kpamctl.plan.timing import check_timing, time_path
from kpamctl.plan.trajectory import Knot, Trajectory
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TaskSpec
from kpamctl.terms import TERM_TYPES
from kpamctl.plan.carry import CARRY_SAMPLES_PER_INTERVAL, CARRY_SLOWDOWNS, held_timing  # noqa: F401  (re-exported)
from kpamctl.plan.grasp_choice import grasp_candidates, rank_by_finger_room, reachable_grasp  # noqa: F401
from kpamctl.plan.initial_path import TRANSFER_RISE, initial_path, rrt_path  # noqa: F401
from kpamctl.plan.world import PlanningWorld, world_for  # noqa: F401  (re-exported)


@dataclass
class PlanReport:
    """What happened: status, where the time went, and how well each term holds."""

    status: str = "failed"
    route: str = ""
    message: str = ""
    times: dict[str, float] = field(default_factory=dict)
    sqp_iterations: int = 0
    grasps_tried: int = 0
    residuals: dict[str, float] = field(default_factory=dict)
    violated: list[str] = field(default_factory=list)
    min_clearance: dict[str, Any] = field(default_factory=dict)
    worst_rows: dict[str, str] = field(default_factory=dict)
    failures: list[dict[str, Any]] = field(default_factory=list)
    """Every violated term: knot, amount, pair, hint (kpamctl.plan.hints.Failure.to_dict)."""
    timing: dict[str, Any] = field(default_factory=dict)
    """The dense timing check: worst velocity/acceleration ratio per joint (kpamctl.plan.timing)."""
    hold: dict[str, Any] = field(default_factory=dict)
    """The carry's loads on the grasp and the grip force chosen for them (kpamctl.grasp.hold)."""
    notes: list[str] = field(default_factory=list)
    cost: float = float("inf")
    restart: int = 0
    restarts: list[dict[str, Any]] = field(default_factory=list)
    control: dict[str, Any] = field(default_factory=dict)
    """The attempts made (grasp rank, route, iterations), which a replay repeats."""
    no_grasp: bool = False
    """Whether it stopped for want of a grasp (no candidate on the geometry, or none reachable):
    a grasp failure in the paper's classes, where every other infeasible plan is a planning one."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "route": self.route,
            "message": self.message,
            "solve_time_s": round(sum(self.times.values()), 4),
            "times_s": {k: round(v, 4) for k, v in self.times.items()},
            "sqp_iterations": self.sqp_iterations,
            "grasps_tried": self.grasps_tried,
            "residuals": self.residuals,
            "violated": self.violated,
            "min_clearance": self.min_clearance,
            "worst_rows": self.worst_rows,
            "failures": self.failures,
            "timing": self.timing,
            **({"hold": self.hold} if self.hold else {}),
            "notes": self.notes,
            "cost": None if not np.isfinite(self.cost) else round(float(self.cost), 9),
            "restart": self.restart,
            **({"restarts": self.restarts} if self.restarts else {}),
            "control": self.control,
        }


@dataclass
class PlanResult:
    trajectory: Trajectory | None
    report: PlanReport


def check_qp_backend(task: TaskSpec) -> None:
    """The solver profile's ``qp.solver`` must be a qpsolvers backend installed here (InputError)."""
    import qpsolvers

    from kpamctl.errors import InputError

    name = task.profile["qp"]["solver"]
    if name not in qpsolvers.available_solvers:
        raise InputError(f"solver profile '{task.profile_name}': qp.solver '{name}' is not installed "
                         f"(available here: {', '.join(sorted(qpsolvers.available_solvers))}; pip install the backend's package)")


def object_hull(obj: ObjectModel) -> np.ndarray:
    """Vertices of the convex hull of the object's pieces (world at perception, m)."""
    pts = np.vstack([p.hull_vertices for p in obj.pieces])
    return pts[ConvexHull(pts).vertices]


ENVELOPE_PIECES = 32
ENVELOPE_INFLATION_VOXELS = 1.5


GRIP_DWELL_S = 0.5
"""Seconds the trajectory rests at the grasp and at the place knot while the fingers close or open."""
TIGHT_ROOM_SPARE = 0.001
TIGHT_ROOM_MIN = 0.0005
"""Metres: a grasp whose open hand has less than HAND_OBJECT_MIN of room to the object is planned
with its room less TIGHT_ROOM_SPARE as the hand–object clearance on the straight lines, and at
least TIGHT_ROOM_MIN."""
THREAD_EXACT_RADIUS = 0.03
"""Metres: around a threaded keypoint (see :func:`threaded_keypoints`) the envelope keeps its exact
cover — the handle loop and the wall beside it, which a peg through the loop passes within a few
millimetres of; an inflated cover (up to 1.5 voxels ≈ 6 mm) would close the loop."""


def threaded_keypoints(task: TaskSpec) -> list[str]:
    """Keypoints the spec puts onto a scene object it also asks a clearance of its own from: a
    ``point_to_point`` constraint whose target is an anchor of a scene object that a ``clearance``
    term pairs with ``object`` (a mug's handle over a rack's peg)."""
    paired = {name for owners in task.pair_clearances for name in owners if "object" in owners and name != "object"}
    out = []
    for t in task.constraints:
        target = t.params.get("target")
        onto = TERM_TYPES[t.type](t, task).keypoint_target()  # a keypoint put at a point (point_to_point)
        if onto is not None and isinstance(target, str) and target.split(".", 1)[0] in paired:
            out.append(onto.keypoint)
    return out


def planning_bodies(obj: ObjectModel, task: TaskSpec | None = None) -> tuple[tuple, tuple | None]:
    """(bodies against the robot, envelope against the scene) for planning.

    With an occupancy grid: the robot meets the exact voxel cover (hollow, no inflation: fingers go
    into a mug and close on its wall),
    the scene meets its collision envelope (openings capped) in as few boxes as a budget starting
    at ENVELOPE_PIECES allows, each within ENVELOPE_INFLATION_VOXELS of the occupancy (conservative),
    except within THREAD_EXACT_RADIUS of the ``task``'s threaded keypoints, where it is exact."""
    if obj.occupancy is None:
        return tuple(bodies_from_pieces(obj.pieces, "object")), None
    capped = obj.envelope if obj.envelope is not None else cap_cavities(obj.occupancy)
    keep_out = below_support(capped)
    threaded = [obj.keypoints[k] for k in (threaded_keypoints(task) if task is not None else []) if k in obj.keypoints]
    if threaded:
        keep_out |= near_points(capped, np.array(threaded), THREAD_EXACT_RADIUS)
    env = pieces_within_budget(capped, (ENVELOPE_PIECES, 64, 4096), ENVELOPE_INFLATION_VOXELS, keep_out)
    return tuple(bodies_from_pieces(obj.pieces, "object")), tuple(bodies_from_pieces(env, "object"))


def plan(task: TaskSpec, obj: ObjectModel, *, max_grasps: int = 3, save_qp: str | Path | None = None,
         seed_path: np.ndarray | None = None, restart: int = 0, control: PlanControl | None = None,
         planning_world: PlanningWorld | None = None) -> PlanResult:
    """Plan for ``task`` with the object model ``obj``. An infeasible task gives a failed result
    with its named failures, except what the pre-flight checks prove infeasible before any
    optimisation: PreflightError (exit 4). ``seed_path``: joint rows (rad) tried first as the
    initial path (kpamctl.plan.seeds); ``restart`` ≥ 1: perturbed initial paths and RRT seed;
    ``control``: records the SQP attempts, or replays recorded ones without the wall clock;
    ``planning_world``: the task's robot and collision world when the caller holds them (else built)."""
    check_qp_backend(task)
    check_object_for_task(obj, task)
    control = control if control is not None else PlanControl()
    report = PlanReport(restart=restart)
    t0 = time.perf_counter()
    deadline = control.deadline(t0 + float(task.profile["sqp"].get("time_limit_s", 60.0)))  # the whole plan's budget
    robot, world = planning_world if planning_world is not None else world_for(task)
    layout = make_layout(task.knots)
    bodies, envelope = planning_bodies(obj, task)
    hull = object_hull(obj)
    grasps = grasp_candidates(obj, robot, task, world)
    checked = run_preflight(task, obj, robot, world, ObjectState(bodies, envelope=envelope), grasps, hull, CLEARANCE_BUFFER)
    task, report.notes = checked.task, checked.notes
    report.times["compile"] = time.perf_counter() - t0
    if not grasps:
        report.message, report.no_grasp = "no grasp candidate on the object's geometry", True
        return PlanResult(None, report)
    best_failure: tuple[SQPResult, TrajectoryProblem] | None = None
    best_place = None
    ik_time = sqp_time = 0.0
    t = time.perf_counter()
    n_candidates = len(grasps)
    ranked = rank_by_finger_room(grasps, robot, world, bodies, enough=max_grasps, q_start=task.start_q,
                                 arm_clearance=lambda a, b: task.required_clearance(a, b, False))
    ik_time += time.perf_counter() - t
    if not ranked:
        report.times["ik"] = ik_time
        report.message = f"no grasp candidate is reachable: none of the {n_candidates} has an IK solution (is the object within the robot's reach?)"
        report.no_grasp = True
        return PlanResult(None, report)
    order, screened = list(ranked), False
    for rank in range(min(max_grasps, n_candidates)):
        if rank >= len(order):
            break
        cand, room = order[rank]
        if time.perf_counter() > deadline:
            break
        if not control.wants_grasp(rank):
            break
        report.grasps_tried += 1
        t = time.perf_counter()
        # the grasp as ranked, then its finger-swapped twin when the first leaves no place or no
        # initial path: the wrist turn the place needs may run the last joint into its limit one
        # way and not the other
        for T_grasp in (cand.T_world_ee, cand.T_world_ee @ FLIP_ABOUT_APPROACH):
            grasp = Grasp(T_grasp, cand.width, cand.open_width)
            problem = TrajectoryProblem(task, robot, world, layout, grasp, bodies, obj.keypoints, hull, envelope=envelope,
                                        hand_object_min=min(HAND_OBJECT_MIN, max(room - TIGHT_ROOM_SPARE, TIGHT_ROOM_MIN)),
                                        keypoint_errors=obj.expected_error)
            placed = solve_place(task, robot, world, grasp.T_world_ee, bodies, obj.keypoints, hull, task.start_q, envelope=envelope,
                                 keypoint_errors=obj.expected_error)
            if best_place is None or placed.result.violation < best_place.result.violation:
                best_place = placed
            path = initial_path(problem, placed.q) if placed.feasible else None
            if path is not None or seed_path is not None:
                break
        if path is None and not screened:  # the first choice leaves no place: rank the rest by the hand's room there
            screened = True
            order = order[:1] + screen_for_place(task, robot, world, grasps, order[0][0], bodies, obj.keypoints, hull, report.notes)
        if path is not None:
            path = restart_path(path, (range(0, layout.pregrasp + 1), range(layout.lift, layout.preplace + 1)), restart, robot.lower, robot.upper)
        ik_time += time.perf_counter() - t
        if path is None and seed_path is None:
            continue
        # the SQP from the interpolated path; if it fails, the global fallback: RRT-Connect through
        # the free motions, then the SQP from its path
        result = None
        routes = (("seed", lambda: fit_seed(seed_path, layout.n_knots) if seed_path is not None else None),
                  ("sqp", lambda path=path: path),
                  ("rrt+sqp", lambda path=path, problem=problem: rrt_path(problem, path, seed=restart) if path is not None else None))
        for route, make_seed in routes:
            if result is not None and time.perf_counter() > deadline:
                break
            if not control.wants(rank, route):
                continue
            t = time.perf_counter()
            seed = make_seed()
            ik_time += time.perf_counter() - t
            if seed is None:
                continue
            t = time.perf_counter()
            attempt = solve_sqp(problem, problem.initial_vector(seed), control.profile(rank, route, task.profile), deadline=deadline)
            sqp_time += time.perf_counter() - t
            report.sqp_iterations += attempt.iterations
            control.record(rank, route, attempt.iterations, attempt.feasible)
            if attempt.feasible:
                report.times["ik"], report.times["sqp"] = ik_time, sqp_time
                report.route, report.cost = route, attempt.cost
                report.control = control.to_dict(report.grasps_tried)
                return _success(task, robot, problem, attempt, report, obj)
            if result is None or attempt.violation < result.violation:
                result = attempt
        if result is None:
            continue
        if best_failure is None or result.violation < best_failure[0].violation:
            best_failure = (result, problem)
    report.times["ik"], report.times["sqp"] = ik_time, sqp_time
    report.control = control.to_dict(report.grasps_tried)
    timed_out = time.perf_counter() > deadline
    if best_failure is None:
        report.status = "infeasible"
        if best_place is not None:
            tol = task.profile["sqp"]["constraint_tolerance"]
            report.residuals = {k: round(v, 6) for k, v in best_place.violations.items()}
            report.violated = [k for k, v in best_place.violations.items() if v > tol]
            report.failures = [f.to_dict() for f in place_failures(task, best_place.violations, tol, obj, hull, knot=layout.place)]
        report.message = (f"no place pose satisfies the spec for any of {report.grasps_tried} grasps tried"
                          + (f"; violated: {', '.join(report.violated)}" if report.violated else "")
                          + (f"; stopped at the {task.profile['sqp'].get('time_limit_s')} s time limit" if timed_out else ""))
        return PlanResult(None, report)
    result, problem = best_failure
    if save_qp is not None and result.last_qp is not None:
        result.last_qp.save(save_qp)
    _fill_residuals(report, problem, result)
    lin = result.linearization if result.linearization is not None else problem.linearize(result.x)
    report.failures = [f.to_dict() for f in trajectory_failures(problem, lin, task.profile["sqp"]["constraint_tolerance"], obj)]
    report.status = "infeasible"
    report.message = (f"no feasible plan: violated {', '.join(report.violated) or 'constraints'} (largest violation {result.violation:.4g})"
                      + (f"; stopped at the {task.profile['sqp'].get('time_limit_s')} s time limit" if timed_out else ""))
    return PlanResult(None, report)


SCREEN_GRASPS = 8
"""Grasp candidates the place screen measures when the first choice leaves no place."""


def screen_for_place(task: TaskSpec, robot, world, grasps: list, tried, bodies, keypoints: dict[str, np.ndarray],
                     hull: np.ndarray, notes: list[str]) -> list[tuple[Any, float]]:
    """The reachable candidates other than ``tried`` (each with its finger room), those whose
    place leaves the hand room first (in finger-room order), then by that room
    (:mod:`kpamctl.plan.place_screen`); a note says so when the order changed."""
    from kpamctl.plan.place_screen import place_room

    rest = [(c, r) for c, r in rank_by_finger_room(grasps, robot, world, bodies, enough=len(grasps), q_start=task.start_q)
            if not np.allclose(c.T_world_ee, tried.T_world_ee, atol=1e-9)][:SCREEN_GRASPS]
    rooms = [place_room(task, robot, world, c.T_world_ee, c.width, bodies, keypoints, hull, task.start_q).margin for c, _ in rest]
    ranked = sorted(range(len(rest)), key=lambda i: (rooms[i] < 0, -rooms[i] if rooms[i] < 0 else i))
    if ranked != list(range(len(rest))):
        notes.append(f"the first grasp left no place; the other {len(rest)} ranked by the hand's room at their place "
                     f"(best {max(rooms, default=float('-inf')) * 1000:+.0f} mm beyond the clearance)")
    return [rest[i] for i in ranked]


def _fill_residuals(report: PlanReport, problem: TrajectoryProblem, result: SQPResult) -> None:
    """Residuals, violated constraints, worst rows and the minimum clearance of the result (the
    SQP's own linearisation at its final iterate; only the terms are evaluated again)."""
    problem._update(result.x)
    lin = result.linearization if result.linearization is not None else problem.linearize(result.x)
    tol = problem.task.profile["sqp"]["constraint_tolerance"]
    residuals: dict[str, float] = {}
    place = problem.place_knot()
    for term in problem.terms:
        rows = term.evaluate(place)
        residuals[term.label] = round(term.violation(rows), 6)
        if not term.is_cost and term.violation(rows) > tol:
            report.violated.append(term.label)
    worst: dict[str, tuple[float, str]] = {}
    for full, v in [*zip(lin.ineq_labels, np.maximum(lin.ineq, 0.0)), *zip(lin.eq_labels, np.abs(lin.eq))]:
        label, _, detail = full.partition("|")
        if label in ("clearance", "swept clearance", "straight line", "grasp pose"):
            residuals[label] = round(max(residuals.get(label, 0.0), float(v)), 6)
            if detail and float(v) > worst.get(label, (0.0, ""))[0]:
                worst[label] = (float(v), detail)
    report.worst_rows = {k: f"{d} ({v:.4g})" for k, (v, d) in worst.items()}
    for label in ("clearance", "swept clearance", "straight line", "grasp pose"):
        if residuals.get(label, 0.0) > tol and label not in report.violated:
            report.violated.append(label)
    report.residuals = residuals
    near: list[tuple[float, str, str, int]] = []
    placed = problem.place_knot().T_world_object
    for k in range(1, problem.layout.n_knots):
        if k in (problem.layout.grasp_closed, problem.layout.release):
            continue
        obj = problem.object_state(k, placed)
        near += [(r.distance, r.a, r.b, k) for r in problem.world.query(problem._kins[k], obj, margin=problem.margin)]
    if near:
        d, a, b, k = min(near)
        report.min_clearance = {"distance": round(d, 6), "pair": [a, b], "knot": k}


def _success(task: TaskSpec, robot: RobotModel, problem: TrajectoryProblem, result: SQPResult, report: PlanReport, obj: ObjectModel) -> PlanResult:
    _fill_residuals(report, problem, result)
    t = time.perf_counter()
    path = problem.full_path(result.x)
    dwell = {problem.layout.grasp: GRIP_DWELL_S, problem.layout.place: GRIP_DWELL_S}
    timed = time_path(path, robot.velocity_limits, dwell=dwell)
    timing = check_timing(timed, robot.joint_names)
    report.times["timing"] = time.perf_counter() - t
    report.timing = timing.to_dict()
    if not timing.ok:  # a limit-breaking trajectory is an error, never written
        report.status, report.message = "timing_violation", timing.message()
        report.violated = ["timing"]
        return PlanResult(None, report)
    t = time.perf_counter()
    grip_force = robot.gripper.default_grip_force if robot.gripper else DEFAULT_GRIP_FORCE
    timed, load, slower = held_timing(robot, problem, path, dwell, obj, timed)
    if slower > 1.0:
        report.notes.append(f"slowed the trajectory {slower:g} times so that the grip holds the carry")
    if load is not None:
        report.hold = {"torque_nm": round(load.torque, 4), "gravity_torque_nm": round(load.gravity_torque, 4),
                       "shear_n": round(load.shear, 3), "peak_acceleration_ms2": round(load.peak_acceleration, 3),
                       "grip_force_n": load.grip_force, "margin": round(load.margin(), 3), "holds": load.holds}
        if not load.holds:  # the carry's loads need more than the gripper's rated force: never written
            report.status, report.violated = "hold_violation", ["hold"]
            report.message = (f"the carry needs more grip than the gripper has: {load.torque:.3f} N·m about the closing axis "
                              f"and {load.shear:.1f} N along the pads, against {load.margin():.2f}× that at {load.grip_force:g} N")
            return PlanResult(None, report)
        grip_force = load.grip_force
    if slower > 1.0:  # retimed: the dense check of the timing that is written
        report.timing = check_timing(timed, robot.joint_names).to_dict()
    report.times["hold"] = time.perf_counter() - t
    times = timed.times
    report.status = "success"
    L = problem.layout
    straddle = set(L.approach_line()) | {L.grasp_closed} | set(L.retreat_line())
    knots = [Knot(float(times[k]), path[k], float(problem.openings[k]), L.phases[k], k in straddle) for k in range(len(path))]
    traj = Trajectory(
        robot=robot.name,
        joint_names=list(robot.joint_names),
        knots=knots,
        T_ee_object=problem.grasp.T_ee_object,
        grip_force=grip_force,
        keypoints=obj.keypoints,
        task=task.task,
        spec=str(task.file),
        report=report.to_dict(),
        embedded=embed(task, obj),
    )
    return PlanResult(traj, report)
