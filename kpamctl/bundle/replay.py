"""Replaying a bundle (:func:`replay_bundle`, ``kpamctl replay``): the bundled spec extracted to a
temporary folder, the installation compared with the recorded one, perception rerun on a bundled
frame, the plan rerun clock-free with the recorded restart, seed and attempts, and the trajectory
compared to 1e-9."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.bundle.manifest import _manifest_error
from kpamctl.bundle.names import FRAME_TARGET, PROFILE_MEMBER, SCENE_MEMBER, SEED_MEMBER, _sha
from kpamctl.bundle.read import Bundle, read_bundle
from kpamctl.bundle.write import _json, _plain, _weights, resolved_scene, versions
from kpamctl.errors import FrameError, GeometryError, InputError, PreflightError, SpecError

IDENTICAL_TOL = 1e-9
"""Seconds, radians, metres: the largest difference a replay may show and still be identical."""
PERCEPTION_TOL = 1e-4
"""Metres: a rerun's keypoints within this of the recorded ones count as reproduced."""


@dataclass
class ReplayReport:
    """Outcome of a replay: ``identical`` when the rerun's result matches the bundle's to 1e-9."""

    identical: bool
    status: str
    recorded_status: str
    max_difference: dict[str, float] = field(default_factory=dict)
    """Largest difference per quantity: t (s), q (rad), gripper (m), T_ee_object."""
    perception: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    trajectory: Any | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"identical": self.identical, "status": self.status, "recorded_status": self.recorded_status,
                "max_difference": self.max_difference, "perception": self.perception, "notes": self.notes}


def _target(bundle: Bundle, folder: Path, relative: str, member: str) -> Path:
    """``folder/relative``, resolved; InputError naming ``member`` unless it lies inside ``folder``."""
    root = folder.resolve()
    target = (root / relative).resolve()
    if target == root or not target.is_relative_to(root):
        raise InputError(f"{bundle.path}: member {member!r} would be written outside the replay folder; the bundle is refused")
    return target


def _write_member(bundle: Bundle, folder: Path, relative: str, member: str) -> Path:
    """Write the bytes of ``member`` to ``folder/relative`` (inside ``folder``, see :func:`_target`)."""
    target = _target(bundle, folder, relative, member)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(bundle.files[member])
    except OSError as exc:
        raise InputError(f"{bundle.path}: cannot extract {member} ({exc.strerror or exc})") from None
    return target


def _extract_spec(bundle: Bundle, folder: Path) -> Path:
    """Write every spec/ member under ``folder`` at its own name; the path of the spec itself."""
    names = [name for name in bundle.files if name.startswith("spec/")]
    targets = [_target(bundle, folder, name, name) for name in names]  # every target checked before any write
    for name in names:
        _write_member(bundle, folder, name, name)
    return targets[names.index(bundle.manifest["spec"])]


@contextmanager
def _named_in_bundle(bundle: Bundle, folder: Path) -> Iterator[None]:
    """Input errors raised on the files extracted to ``folder`` name them inside the bundle
    (``BUNDLE!spec/x.yaml``) rather than by their temporary path."""
    prefixes = sorted({f"{folder}{os.sep}", f"{folder.resolve()}{os.sep}"}, key=len, reverse=True)

    def named(text: str) -> str:
        for prefix in prefixes:
            text = text.replace(prefix, f"{bundle.path}!")
        return text

    try:
        yield
    except SpecError as exc:
        raise SpecError([dataclasses.replace(d, file=named(d.file), message=named(d.message)) for d in exc.diagnostics]) from None
    except InputError as exc:
        if type(exc) not in (InputError, FrameError, GeometryError):
            raise
        raise type(exc)(named(str(exc))) from None


def _compare_installation(bundle: Bundle, task, notes: list[str]) -> None:
    m = bundle.manifest
    now = versions()
    changed = [f"{k} {v} → {now.get(k)}" for k, v in m.get("versions", {}).items() if now.get(k) != v and k != "platform"]
    if changed:
        notes.append("versions differ from the recorded run: " + ", ".join(changed))
    if _sha(Path(task.robot.urdf).read_bytes()) != m["robot"]["urdf_sha256"]:
        notes.append(f"the robot model {task.robot.name} differs from the one recorded (resolved/robot.urdf)")
    if _json(resolved_scene(task)) != bundle.files[SCENE_MEMBER]:
        notes.append("the scene resolves differently from the recorded one (resolved/scene.json)")
    if _json(task.profile) != bundle.files[PROFILE_MEMBER]:
        notes.append("the solver profile differs from the recorded one (resolved/solver_profile.json)")
    if m.get("weights") and m["weights"] != _weights(task.category):
        notes.append("the perception weights differ from the recorded ones")


def _rerun_perception(bundle: Bundle, task, obj, folder: Path) -> dict[str, Any]:
    """Perception again on the bundled frame, compared with the recorded outputs."""
    from kpamctl.object_model import from_perception
    from kpamctl.perception.perceive import perceive

    frame = _write_member(bundle, folder, FRAME_TARGET, bundle.manifest["inputs"]["frame"])
    again = from_perception(perceive(frame, task.category, workspace=task.workspace), confidence=obj.shape_confidence)
    kp = max(float(np.linalg.norm(again.keypoints[n] - obj.keypoints[n])) for n in obj.keypoints)
    diff = {}
    for key in ("occupancy", "envelope"):
        a, b = getattr(again, key), getattr(obj, key)
        if a is not None and b is not None:
            diff[key] = int((a.occupancy != b.occupancy).sum()) if a.occupancy.shape == b.occupancy.shape else -1
    ok = kp <= PERCEPTION_TOL and all(v == 0 for v in diff.values())
    return {"reproduced": ok, "keypoints_max_m": kp, "voxels_differing": diff, "tolerance_m": PERCEPTION_TOL}


def _trajectory_difference(a, b: dict[str, Any]) -> dict[str, float]:
    """Largest differences between a Trajectory ``a`` and a recorded trajectory dict ``b``."""
    ka, kb = a.knots, b["knots"]
    if len(ka) != len(kb) or [k.phase for k in ka] != [k["phase"] for k in kb]:
        return {"knots": math.inf}
    if any(len(x.q) != len(y["q"]) for x, y in zip(ka, kb)):
        return {"q": math.inf}
    out = {
        "t": max(abs(x.t - y["t"]) for x, y in zip(ka, kb)),
        "q": max(float(np.abs(np.asarray(x.q) - np.asarray(y["q"])).max()) for x, y in zip(ka, kb)),
        "gripper": max(abs(x.gripper - y["gripper"]) for x, y in zip(ka, kb)),
    }
    if a.T_ee_object is not None and "grasp" in b:
        out["T_ee_object"] = float(np.abs(np.asarray(a.T_ee_object) - np.asarray(b["grasp"]["T_ee_object"])).max())
    return out


def _check_replayable(bundle: Bundle, task) -> None:
    """What only the bundled spec can check: the seed has a value per joint of the robot, and no
    attempt records more SQP iterations than the solver profile allows (a replay runs exactly
    those)."""
    from kpamctl.plan.world import world_for

    joints = world_for(task)[0].joint_names
    if bundle.seed is not None and bundle.seed.shape[1] != len(joints):
        raise InputError(f"{bundle.path}!{SEED_MEMBER}: rows of {bundle.seed.shape[1]} values; the robot "
                         f"{task.robot.name} has {len(joints)} joints ({', '.join(joints)})")
    limit = task.profile["sqp"]["max_iterations"]
    for i, attempt in enumerate(bundle.manifest["result"].get("control", {}).get("attempts", [])):
        if attempt["iterations"] > limit:
            raise _manifest_error(bundle.path, ("result", "control", "attempts", i, "iterations"),
                                  f"records {attempt['iterations']} SQP iterations, more than the solver profile's "
                                  f"max_iterations ({limit})")


def replay_bundle(path: str | Path, *, perception: bool = True) -> ReplayReport:
    """Rerun the bundled plan and compare (see the module docstring). ``perception``: also rerun
    perception on a bundled frame and report whether it reproduces (planning never uses it).
    Files are written only inside a temporary folder (the spec's members at their names, the
    frame as FRAME_TARGET), after :func:`read_bundle` has checked the bundle."""
    from kpamctl.plan.planner import plan
    from kpamctl.plan.seeds import PlanControl
    from kpamctl.spec.validate import load_task

    bundle = read_bundle(path)
    m = bundle.manifest
    recorded = m["result"]
    notes: list[str] = []
    if bundle.unlisted:
        notes.append(f"{len(bundle.unlisted)} member(s) the manifest does not list were not read: "
                     + ", ".join(bundle.unlisted[:5]) + (", …" if len(bundle.unlisted) > 5 else ""))
    obj, seed = bundle.obj, bundle.seed
    with tempfile.TemporaryDirectory(prefix="kpam-replay-") as tmp:
        folder = Path(tmp)
        with _named_in_bundle(bundle, folder):
            task = load_task(_extract_spec(bundle, folder))
            _check_replayable(bundle, task)
            _compare_installation(bundle, task, notes)
            percept: dict[str, Any] = {}
            if perception and obj is not None and "frame" in m["inputs"]:
                percept = _rerun_perception(bundle, task, obj, folder)
                if not percept["reproduced"]:
                    notes.append(f"perception reruns {percept['keypoints_max_m']:.2g} m off the recorded keypoints "
                                 f"(voxels differing: {percept['voxels_differing']}); planning used the recorded outputs")
            if recorded["status"] == "preflight_failed":
                return _replay_preflight(task, obj, seed, recorded, notes, percept)
            assert obj is not None and bundle.report is not None  # a planned bundle holds both (bundle.manifest)
            profile = {**task.profile, "sqp": {**task.profile["sqp"], "time_limit_s": math.inf}}
            clockless = dataclasses.replace(task, profile=profile)
            control = PlanControl.replaying_from(recorded["control"])
            result = plan(clockless, obj, seed_path=seed, restart=recorded["restart"], control=control)
    status = result.report.status
    diff: dict[str, float] = {}
    identical = status == recorded["status"]
    if result.trajectory is not None and bundle.trajectory is not None:
        diff = _trajectory_difference(result.trajectory, bundle.trajectory)
        identical = identical and all(v <= IDENTICAL_TOL for v in diff.values())
    elif result.trajectory is not None or bundle.trajectory is not None:
        identical = False
    else:
        before = bundle.report
        same = before.get("violated") == result.report.violated and before.get("control") == result.report.to_dict()["control"]
        identical = identical and same
        if not same:
            notes.append(f"the failure differs: violated {result.report.violated} (recorded {before.get('violated')})")
    return ReplayReport(identical, status, recorded["status"], diff, percept, notes, result.trajectory)


def _replay_preflight(task, obj, seed, recorded: dict[str, Any], notes: list[str], percept: dict[str, Any]) -> ReplayReport:
    """Replay of a run a pre-flight check stopped: the same check must stop it with the same message."""
    from kpamctl.plan.planner import plan
    from kpamctl.plan.world import world_for
    from kpamctl.plan.preflight import check_start_limits

    want = recorded["error"]
    try:
        check_start_limits(task, world_for(task)[0])
        if obj is not None:
            plan(task, obj, seed_path=seed)
    except PreflightError as exc:
        # the same check with the same measurements (the message names the spec's path, which moved)
        same = exc.check == want["check"] and json.loads(json.dumps(exc.details, default=_plain)) == want["details"]
        if not same:
            notes.append(f"stopped by pre-flight check '{exc.check}': {exc} (recorded '{want['check']}': {want['message']})")
        return ReplayReport(same, "preflight_failed", "preflight_failed", {}, percept, notes)
    notes.append(f"the recorded pre-flight failure ('{want['check']}') did not recur")
    return ReplayReport(False, "planned", "preflight_failed", {}, percept, notes)
