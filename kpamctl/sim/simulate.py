"""Execute a planned trajectory in MuJoCo against the true object and report what happened.

The arm's position actuators track the knots (linear in joint space between their times, velocity
feed-forward, gravity compensated); the gripper grips at its force limit from the grasp knot to the
release and holds the planned openings elsewhere. After the last knot the arm holds still until
the object is at rest (or ``SimOptions.max_settle_s`` has passed). Along the way the simulation
watches the object relative to the tool frame (slip) and every contact with the scene. (that
bookkeeping is :mod:`kpamctl.sim.watch`).

Headless: nothing is rendered unless pictures are asked for (``video``/``frames``), through EGL
(``MUJOCO_GL=egl``, set here unless the caller chose a backend).

Why one module: one simulation run — stepping, the grasp's bookkeeping, the release record and the
judging of the outcome — reads one shared state of the MuJoCo data; the judge's term measurements
are in sim/judge.
"""

from __future__ import annotations

import math
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterator

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless pictures

import mujoco  # noqa: E402  (the physics extra; kpamctl.sim is never imported by the planner)

from kpamctl.errors import InputError  # noqa: E402
from kpamctl.plan.embed import spec_for  # noqa: E402
from kpamctl.plan.trajectory import Trajectory, check_robot_fit  # noqa: E402
from kpamctl.robot.model import RobotModel, load_robot  # noqa: E402
from kpamctl.sim.judge import PoseKnot, at_target, place_errors, target_of  # noqa: E402
from kpamctl.sim.mjcf import FINGER_SPEED, Contacts, SimScene, build_scene  # noqa: E402
from kpamctl.sim.result import EXECUTION_FAILURE, GRASP_FAILURE, SceneContact, SimulationResult  # noqa: E402
from kpamctl.sim.schedule import Schedule, schedule_of  # noqa: E402
from kpamctl.sim.true_object import TrueObject, load_true_object  # noqa: E402
from kpamctl.sim.watch import _contacts, _Geoms, _pose, _recently_touching, _sample, _scene_touching, _Watch  # noqa: E402
from kpamctl.spec.model import TaskSpec  # noqa: E402


DROP_M = 0.05
"""m: an object that moved this far in the grip while carried fell out of it (a drop, not a slip)."""
TIP_OVER_DEG = 20.0
"""Degrees: a released object whose judged orientation fails and that turned more than this while
settling tipped over; less, and it was misaligned when released."""
BOUNCE_M = 0.02
"""m: a released object off its target that moved more than this while settling bounced or slid off."""
LIFT_CLEAR_S = 0.1
"""The object has left its support once it has touched no scene geometry for this long (s)."""
REST_LEVER_M = 0.1
"""Metres: the object's angular speed counts as the speed of a point this far from its centre."""


def _at_rest(v: np.ndarray, options: "SimOptions") -> bool:
    """Whether the object's velocity ``v`` (linear m/s, angular rad/s) is below ``options.rest_speed``."""
    return bool(np.linalg.norm(v[:3]) < options.rest_speed and REST_LEVER_M * np.linalg.norm(v[3:]) < options.rest_speed)


@dataclass(frozen=True)
class SimOptions:
    """Physical and judging parameters of a simulation (SI units)."""

    timestep: float = 0.002
    """Physics step (s) while the gripper is open."""
    grip_timestep: float = 0.001
    """Physics step (s) while the fingers hold the object: the grip's stiff contacts (time constant
    ``kpamctl.sim.mjcf.CONTACT_TIMECONST``) creep at 2 ms (measured: 7–11 mm of slip, 0.3–2 mm at 1 ms)."""
    grip_force: float | None = None
    """Clamping force of the gripper (N); None: the trajectory's ``grasp.grip_force`` (what the plan
    was checked to hold with), else the gripper's ``GripperSpec.default_grip_force`` (40 N for both built-ins)."""
    friction: Contacts = field(default_factory=Contacts)
    """The contact model (``kpamctl.sim.contact_model.ContactModel``): friction, pad condim and
    torsion, cones, impratio, noslip, contact softness; each value's source in docs/physics.md."""
    object_mass: float | None = None
    """Object mass (kg); None: by category (mug 0.3 kg)."""
    min_settle_s: float = 0.3
    max_settle_s: float = 2.0
    """After the last knot the arm holds still at least / at most this long (s)."""
    hang_settle_s: float = 5.0
    """... at most this long (s) when the object hangs (a rack's peg): it swings about the peg
    after the release, its handle bouncing on it, for seconds (measured: still swinging 2 s after
    the release on seeds 2000257 and 2000282)."""
    recent_s: float = 0.2
    """A scene object that touched the object within this long (s) before the end touches it at
    the end: a swinging object's contact comes and goes from step to step."""
    rest_speed: float = 0.005
    """The object is at rest when its speed (m/s) and its angular speed × REST_LEVER_M are below this."""
    rest_hold_s: float = 0.2
    """After the trajectory, the run ends once the object has been at rest this long (s) and the
    least settling time has passed."""
    slip_limit_m: float = 0.01
    slip_limit_rad: float = math.radians(10.0)
    """A failed trial whose object slipped beyond either limit while carried (before any
    collision) is a grasp failure."""
    contact_dt: float = 0.002
    """How often contacts are looked at (s); the rest of the watch, pictures and the end test too."""
    sample_dt: float = 0.005
    """How often slip is sampled (s)."""
    fps: float = 20.0
    """Pictures per simulated second."""
    width: int = 480
    height: int = 360




def simulate_plan(traj: Trajectory, truth: str | Path | TrueObject, *, video: str | Path | None = None,
                  frames: str | Path | None = None, spec: TaskSpec | None = None,
                  options: SimOptions = SimOptions()) -> SimulationResult:
    """Execute ``traj`` in MuJoCo with the true object of ``truth`` (a ``*.truth.npz`` or a loaded
    :class:`TrueObject`) and judge the outcome (see docs/physics.md).

    ``spec``: the task (default: the spec embedded in the trajectory). ``video``: an ``.mp4``/``.gif``
    to write; ``frames``: a folder for PNG frames. Raises ``InputError`` (exit 3) for unusable
    inputs; a physical failure is a result (``success=False``), not an exception.
    """
    t_wall = time.perf_counter()
    times: dict[str, float] = {}
    if video is not None:
        from kpamctl.sim.video import check_video_target

        check_video_target(Path(video))
    if frames is not None and Path(frames).exists() and not Path(frames).is_dir():
        raise InputError(f"{frames}: --frames needs a folder, and this is a file")
    task = spec if spec is not None else spec_for(traj)
    robot = load_robot(task.robot)
    check_robot_fit(traj, robot)
    if traj.T_ee_object is None:
        raise InputError("the trajectory carries no grasp (grasp.T_ee_object); nothing to execute")
    sched = schedule_of(traj)
    obj = truth if isinstance(truth, TrueObject) else load_true_object(truth, options.object_mass)
    if options.object_mass is not None and isinstance(truth, TrueObject):
        obj = replace(obj, mass=options.object_mass)
    times["load"] = time.perf_counter() - t_wall

    grip_force = options.grip_force if options.grip_force is not None else traj.grip_force
    if grip_force is not None and not grip_force > 0:
        raise InputError(f"grip force must be > 0 N, got {grip_force}")
    pictures: list[np.ndarray] | None = [] if (video is not None or frames is not None) else None
    with mujoco_warnings() as mj_warnings:
        t = time.perf_counter()
        scene = build_scene(task, robot, obj, timestep=options.timestep, friction=options.friction,
                            grip_force=grip_force, visual=pictures is not None)
        model = scene.model()
        data = mujoco.MjData(model)
        times["export"] = time.perf_counter() - t

        t = time.perf_counter()
        target = target_of(task)
        settle = options.hang_settle_s if target is not None and target.kind == "rack" else options.max_settle_s
        watch = _run(model, data, scene, sched, obj, options, pictures, settle)
        times["simulate"] = time.perf_counter() - t

    t = time.perf_counter()
    result = _judge(task, robot, traj, sched, obj, model, data, scene, watch, options)
    result.warnings = mj_warnings
    if _went_unstable(data):
        result.success, result.failure, result.mode = False, EXECUTION_FAILURE, "unstable"
        result.reason = f"the simulation went unstable (MuJoCo: {mj_warnings[0] if mj_warnings else 'bad state'}); {result.reason}"
    times["judge"] = time.perf_counter() - t
    if pictures is not None:
        t = time.perf_counter()
        from kpamctl.sim.video import write_frames, write_video

        if frames is not None:
            result.frames_written += write_frames(pictures, Path(frames))
        if video is not None:
            result.frames_written += write_video(pictures, Path(video), options.fps)
        times["pictures"] = time.perf_counter() - t
    result.times_s = {k: round(v, 4) for k, v in times.items()}
    result.wall_time_s = time.perf_counter() - t_wall
    return result


@contextmanager
def mujoco_warnings() -> Iterator[list[str]]:
    """MuJoCo's warnings inside the block, gathered into the list it yields instead of printed and
    appended to ``MUJOCO_LOG.TXT`` in the current folder (MuJoCo's default); the handler that was
    set before is set again after."""
    seen: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(seen.append)
    try:
        yield seen
    finally:
        mujoco.set_mju_user_warning(previous)


_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
             mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL,
             mujoco.mjtWarning.mjWARN_CONTACTFULL, mujoco.mjtWarning.mjWARN_CNSTRFULL)
"""MuJoCo's warnings of a state gone non-finite or huge (it then resets the state and goes on), or
of contacts or constraint rows dropped for want of memory (an object then falls through what it
rests on): either way the run no longer shows what the plan does."""


def _went_unstable(data) -> bool:
    """Whether MuJoCo found a non-finite or huge position, velocity, acceleration or control, or
    dropped contacts or constraints (see :data:`_UNSTABLE`)."""
    return any(data.warning[int(w)].number > 0 for w in _UNSTABLE)


# ---------------------------------------------------------------------------------------------
# the run


def _run(model, data, scene: SimScene, sched: Schedule, obj: TrueObject, options: SimOptions,
         pictures: list[np.ndarray] | None, max_settle: float) -> _Watch:
    arm_q = np.array([model.joint(j).qposadr[0] for j in scene.arm_joints])
    arm_a = np.array([model.actuator(j).id for j in scene.arm_joints])
    arm_lead = -model.actuator_biasprm[arm_a, 2] / model.actuator_gainprm[arm_a, 0]  # kv / kp (s)
    grip = scene.gripper
    fing_q = np.array([model.joint(f.joint).qposadr[0] for f in grip.joints])
    ratio = np.array([f.ratio for f in grip.joints])
    offset = np.array([f.offset for f in grip.joints])
    grip_a = model.actuator(grip.actuator).id
    grip_ctrl = model.actuator_ctrlrange[grip_a, 0]
    site = model.site(scene.ee_site).id
    body = model.body(scene.object_body).id
    obj_v = model.joint(scene.object_body).dofadr[0]
    geoms = _Geoms(model, scene)

    q0, _ = sched.reference(0.0)
    data.qpos[arm_q] = q0
    data.qpos[fing_q] = offset + ratio * sched.opening[0]
    data.ctrl[arm_a] = q0
    grip_cmd = data.ctrl[grip_a] = grip.ctrl(sched.opening[0])
    mujoco.mj_forward(model, data)

    renderer = cam = None
    if pictures is not None:
        try:
            renderer = mujoco.Renderer(model, options.height, options.width)
        except Exception as exc:  # noqa: BLE001 - no GL context: say how to get one
            raise InputError(f"cannot render pictures ({type(exc).__name__}: {exc}); rendering needs EGL "
                             "(MUJOCO_GL=egl and libEGL) — run without --video/--frames for the physics alone") from None
        cam = _camera_from_scene(model, obj)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False

    watch = _Watch()
    fine_from, fine_to = sched.grip_start - 0.05, sched.release + 0.1  # while the grip holds: the fine step
    next_sample = next_frame = next_contact = 0.0
    end = sched.duration + max_settle
    rest_since: float | None = None
    noslip_carried = int(options.friction.noslip_iterations_carried)
    touching_scene = True
    while True:
        now = data.time
        q_ref, v_ref = sched.reference(now)
        data.ctrl[arm_a] = q_ref + arm_lead * v_ref  # kp(q_ref − q) + kv(v_ref − q̇), inside the force limit
        model.opt.timestep = options.grip_timestep if fine_from <= now < fine_to else options.timestep
        carried = watch.lift_off_t is not None and sched.gripping(now) and not touching_scene  # lifted, touching only the fingers
        model.opt.noslip_iterations = noslip_carried if carried else options.friction.noslip_iterations
        target = grip_ctrl if sched.gripping(now) else grip.ctrl(sched.opening_at(now))
        grip_cmd += float(np.clip(target - grip_cmd, -FINGER_SPEED * model.opt.timestep, FINGER_SPEED * model.opt.timestep))
        data.ctrl[grip_a] = grip_cmd
        mujoco.mj_step(model, data)
        now = data.time
        if watch.release_pose is None and now >= sched.release:
            watch.release_pose = _pose(data.xpos[body], data.xmat[body])
        if now + 1e-9 < next_contact:
            continue
        next_contact = now + options.contact_dt
        touched = touching_scene = _contacts(data, geoms, sched, watch, now)
        if watch.lift_off_t is None and sched.grip_settled <= now < sched.release:
            watch.clear_since = None if touched else (watch.clear_since if watch.clear_since is not None else now)
            if watch.clear_since is not None and now - watch.clear_since >= LIFT_CLEAR_S:
                watch.lift_off_t = watch.clear_since
        if now >= next_sample:
            next_sample = now + options.sample_dt
            _sample(data, site, body, sched, watch, options, now, geoms)
        if renderer is not None and pictures is not None and now >= next_frame:  # set together
            next_frame = now + 1.0 / options.fps
            renderer.update_scene(data, camera=cam)
            pictures.append(renderer.render().copy())
        if now >= sched.duration:
            v = data.qvel[obj_v:obj_v + 6]
            rest_since = (rest_since if rest_since is not None else now) if _at_rest(v, options) else None
            if rest_since is not None and now - rest_since >= options.rest_hold_s and now >= sched.duration + options.min_settle_s:
                break
            if now >= end:
                break
    if renderer is not None:
        renderer.close()
    return watch


def _camera_from_scene(model, obj: TrueObject):
    cam = mujoco.MjvCamera()
    centre = obj.T_world_object[:3, 3]
    cam.lookat[:] = [centre[0], centre[1] + 0.15, 0.15]
    cam.distance, cam.azimuth, cam.elevation = 1.6, -30.0, -25.0
    return cam




# ---------------------------------------------------------------------------------------------
# the verdict


def _judge(task: TaskSpec, robot: RobotModel, traj: Trajectory, sched: Schedule, obj: TrueObject, model, data,
           scene: SimScene, watch: _Watch, options: SimOptions) -> SimulationResult:
    geoms = _Geoms(model, scene)
    body = model.body(scene.object_body).id
    T_final = _pose(data.xpos[body], data.xmat[body])
    place = [k for k in traj.knots if k.phase == "place"]
    q_place = place[-1].q if place else traj.knots[-1].q
    T_planned = robot.ee_pose(q_place) @ traj.T_ee_object @ obj.T_world_object
    offset_xy = float(np.linalg.norm(T_final[:2, 3] - T_planned[:2, 3]))

    T0 = obj.T_world_object
    knot = PoseKnot(task, T_final @ np.linalg.inv(T0), obj.world_keypoints(T0), obj.world_vertices(T0))
    target = target_of(task)
    errors = place_errors(task, knot, target)
    touching_scene = _scene_touching(data, geoms) | _recently_touching(watch, geoms, float(data.time) - options.recent_s)
    on_target, why_not = at_target(task, target, obj.world_vertices(T_final), touching_scene)
    upright = all(e.holds for e in errors if e.judged)
    v = data.qvel[model.joint(scene.object_body).dofadr[0]:][:6]
    settled = _at_rest(v, options)

    touching = len(watch.fingers)
    grasped = touching >= min(2, len(scene.gripper.joints)) and watch.lift_off_t is not None
    grasp_t = sched.grip_settled if not grasped else watch.slip_exceeded_t
    collision_t = watch.first_collision[0] if watch.first_collision else None
    hanging = target is not None and target.kind == "rack"  # a hanging object may still swing
    problems: list[str] = []
    if watch.first_collision is not None:
        t_c, a, b, phase = watch.first_collision
        problems.append(f"collision: {a} touched {b} at t={t_c:.2f} s ({phase})")
    if not on_target:
        problems.append(f"not at the target: {why_not}")
    elif not upright:
        bad = [f"{e.label} {e.value:.1f} {e.unit} (tolerance {e.tolerance:g})" for e in errors if e.judged and not e.holds]
        problems.append(f"not at the target: {'; '.join(bad)}")
    elif not settled and not hanging:
        problems.append("the object was still moving when the simulation ended")
    release = _release_record(obj, watch.release_pose, T_final)
    judged = [e.label.split(" ", 1)[0] for e in errors if e.judged]
    mode: str | None = None
    failure, reason = None, (target.describe() if target else "placed") + ("; " + ", ".join(judged) + (" holds" if len(judged) == 1 else " hold") if judged else "")
    if not grasped or problems:
        # the class of a failure: the grasp's, when it missed or slipped before any collision
        if grasp_t is not None and (collision_t is None or grasp_t <= collision_t):
            failure = GRASP_FAILURE
            if not grasped:
                mode = "missed"
                reason = (f"missed: {touching} finger(s) on the object when the grip closed"
                          if touching < 2 else "missed: the object never left its support")
            else:
                mode = ("drop" if watch.slip_m > DROP_M else "slip" if watch.slip_m > options.slip_limit_m else "turn")
                reason = (f"slipped: {watch.slip_m * 1000:.1f} mm / {math.degrees(watch.slip_rad):.1f}° relative to the "
                          f"gripper (limits {options.slip_limit_m * 1000:.0f} mm / {math.degrees(options.slip_limit_rad):.0f}°)")
            reason = "; ".join([reason] + problems)
        else:
            failure, reason = EXECUTION_FAILURE, "; ".join(problems)
            mode = _execution_mode(collision_t is not None, on_target, upright, release)

    contacts = [SceneContact(*geoms.pair(code), r[0], r[1], r[2], r[3], bool(r[4]))
                for code, r in sorted(watch.contacts.items(), key=lambda kv: kv[1][0])]
    return SimulationResult(
        success=failure is None,
        failure=failure,
        reason=reason,
        final_pose=T_final.tolist(),
        final_keypoints={k: v.tolist() for k, v in obj.world_keypoints(T_final).items()},
        place_offset_m=offset_xy,
        place_errors=errors,
        target=target.describe() if target else "",
        on_target=on_target,
        upright_ok=upright,
        settled=settled,
        grasped=grasped,
        slip_m=watch.slip_m,
        slip_rad=watch.slip_rad,
        collision=collision_t is not None,
        mode=mode,
        release_height_m=release.height if release else None,
        drop_m=release.drop if release else None,
        settle_shift_m=release.shift if release else None,
        settle_turn_deg=release.turn_deg if release else None,
        contacts=contacts,
        sim_time_s=float(data.time),
    )


@dataclass(frozen=True)
class ReleaseRecord:
    """How the object went from the release to rest (metres, degrees)."""

    height: float
    """Its lowest point at the release above its lowest point at the end."""
    drop: float
    """Fall of its frame origin (its centre, for the true objects) from the release to the end."""
    shift: float
    """Horizontal move of its frame from the release to the end."""
    turn_deg: float
    """Its turn from the release to the end."""


def _release_record(obj: TrueObject, at_release: np.ndarray | None, T_final: np.ndarray) -> ReleaseRecord | None:
    if at_release is None:
        return None
    low = lambda T: float(obj.world_vertices(T)[:, 2].min()) if len(obj.vertices) else float(T[2, 3])  # noqa: E731
    R = at_release[:3, :3].T @ T_final[:3, :3]
    turn = math.degrees(math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))
    return ReleaseRecord(low(at_release) - low(T_final), float(at_release[2, 3] - T_final[2, 3]),
                         float(np.linalg.norm(at_release[:2, 3] - T_final[:2, 3])), turn)


def _execution_mode(collided: bool, on_target: bool, upright: bool, release: ReleaseRecord | None) -> str:
    """The :data:`kpamctl.sim.result.FAILURE_MODES` key of an execution failure (the first problem)."""
    if collided:
        return "collision"
    if not on_target:
        return "bounce" if release is not None and release.shift > BOUNCE_M else "off target"
    if not upright:
        return "tip-over" if release is not None and release.turn_deg > TIP_OVER_DEG else "misaligned"
    return "still moving"