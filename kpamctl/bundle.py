"""Replay bundles (``.kpam.zip``): everything one ``kpamctl plan`` run used, and the rerun that
says whether it reproduces.

A bundle holds:

- ``manifest.json``: format, versions (kpamctl, Python, platform, numpy, scipy, pin, coal,
  toppra, qpsolvers, clarabel, torch), the command line, which files are what, sha256 of each,
  the restart that produced the result and the attempts the planner made (grasp rank, route,
  SQP iterations; see :class:`kpamctl.plan.seeds.PlanControl`), and the result's status;
- ``spec/…``: the spec file and every file it names (a solver profile given by path, a user URDF
  and its package folders, scene meshes), at their paths relative to a common folder;
- ``resolved/``: the robot's URDF as loaded (built-in ones too), the scene as world poses and
  parameters, the solver profile as read — so a changed installation shows up by name;
- ``input/``: the RGBD frame (``plan --rgbd``) or the object file (``plan --object``);
- ``perception/object.npz``: the object model the planner got, exactly (keypoints, walls and
  envelope grids, mesh, confidences, expected errors, pieces) — perception outputs;
- ``seeds/seed.npy``: the ``--seed-trajectory`` rows, if any;
- ``result/report.json`` and ``result/trajectory.json`` (when a plan was found).

:func:`replay_bundle` plans again from the bundled spec and object model with the recorded
restart, seed and attempts, with no wall clock in the loop (a deadline cut short under load is
replayed by its iteration count), and compares the trajectory to 1e-9 (times, joints, gripper,
grasp). Perception is rerun from the bundled frame and compared, but planning uses the recorded
outputs: CPU inference is not bit-exact from run to run (keypoints differ at the µm level).
Never reads ground truth.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl import __version__
from kpamctl.errors import InputError, PreflightError
from kpamctl.fileio import write_atomic

BUNDLE_FORMAT = "kpam-bundle-1"
IDENTICAL_TOL = 1e-9
"""Seconds, radians, metres: the largest difference a replay may show and still be identical."""
PERCEPTION_TOL = 1e-4
"""Metres: a rerun's keypoints within this of the recorded ones count as reproduced."""
VERSION_PACKAGES = ("numpy", "scipy", "pin", "coal", "toppra", "qpsolvers", "clarabel", "torch")


# ------------------------------------------------------------------------------ object models


def object_to_npz(obj) -> bytes:
    """The object model as .npz bytes, exactly (every field the planner reads)."""
    names = list(obj.keypoints)
    arrays: dict[str, Any] = {
        "category": np.array(obj.category), "source": np.array(obj.source), "keypoint_names": np.array(names),
        "keypoints": np.array([obj.keypoints[n] for n in names], dtype=float).reshape(-1, 3),
        "confidence": np.array([obj.confidence.get(n, np.nan) for n in names], dtype=float),
        "expected_error": np.array([obj.expected_error.get(n, np.nan) for n in names], dtype=float),
        "grasps": np.array(obj.grasps, dtype=float).reshape(-1, 4, 4),
        "piece_counts": np.array([len(p.vertices) for p in obj.pieces], dtype=np.int64),
        "piece_vertices": np.vstack([p.vertices for p in obj.pieces]) if obj.pieces else np.zeros((0, 3)),
        "piece_names": np.array([p.name for p in obj.pieces]),
    }
    if obj.shape_confidence is not None:
        arrays["shape_confidence"] = np.array(obj.shape_confidence)
    if obj.sole_top_z is not None:
        arrays["sole_top_z"] = np.array(obj.sole_top_z)
    for key, grid in (("occupancy", obj.occupancy), ("envelope", obj.envelope)):
        if grid is not None:
            arrays[key] = grid.occupancy
            arrays[f"{key}_origin"] = grid.origin
            arrays[f"{key}_voxel_size"] = np.array(grid.voxel_size)
    if obj.mesh is not None:
        arrays["mesh_vertices"], arrays["mesh_triangles"] = obj.mesh
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def object_from_npz(data: bytes):
    """The object model back from :func:`object_to_npz`'s bytes."""
    from kpamctl.geometry.convex import ConvexPiece
    from kpamctl.geometry.voxels import OccupancyGrid
    from kpamctl.object_model import ObjectModel

    with np.load(io.BytesIO(data), allow_pickle=False) as f:
        a = {k: f[k] for k in f.files}
    names = [str(n) for n in a["keypoint_names"]]
    kp = {n: a["keypoints"][i].copy() for i, n in enumerate(names)}
    conf = {n: float(c) for n, c in zip(names, a["confidence"]) if np.isfinite(c)}
    err = {n: float(e) for n, e in zip(names, a["expected_error"]) if np.isfinite(e)}
    pieces, start = [], 0
    for count, name in zip(a["piece_counts"], a["piece_names"]):
        pieces.append(ConvexPiece(a["piece_vertices"][start:start + int(count)].copy(), name=str(name)))
        start += int(count)
    grids = {key: OccupancyGrid(a[key], a[f"{key}_origin"], float(a[f"{key}_voxel_size"])) if key in a else None
             for key in ("occupancy", "envelope")}
    mesh = (a["mesh_vertices"], a["mesh_triangles"]) if "mesh_vertices" in a else None
    return ObjectModel(str(a["category"]), kp, pieces, conf, [g for g in a["grasps"]], grids["occupancy"], mesh,
                       str(a["source"]), expected_error=err, envelope=grids["envelope"],
                       shape_confidence=float(a["shape_confidence"]) if "shape_confidence" in a else None,
                       sole_top_z=float(a["sole_top_z"]) if "sole_top_z" in a else None)


# ------------------------------------------------------------------------------ writing


@dataclass
class RunRecord:
    """What a ``plan`` run was given and what it produced (the CLI fills it in)."""

    task: Any
    """The TaskSpec as loaded (its ``file`` is the spec)."""
    command: dict[str, Any]
    """The command and its options as parsed."""
    object_file: Path | None = None
    frame_file: Path | None = None
    obj: Any | None = None
    """The ObjectModel the planner got (None when a pre-flight check stopped before perception)."""
    seed: np.ndarray | None = None
    seed_file: Path | None = None
    restarts: int = 1
    workers: int = 1
    result: Any | None = None
    """PlanResult, or None when a PreflightError stopped the run (``error``)."""
    error: PreflightError | None = None


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def versions() -> dict[str, str]:
    """Versions of kpamctl, Python, the platform and the packages the result depends on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"kpamctl": __version__, "python": sys.version.split()[0], "platform": platform.platform(), "machine": platform.machine()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def spec_files(task) -> list[Path]:
    """The spec and every file it names (profile by path, user URDF and package folders, meshes)."""
    from kpamctl.spec.profiles import resolve_profile

    files = [Path(task.file).resolve()]
    if task.profile_name.endswith((".yaml", ".yml")):
        p = resolve_profile(task.profile_name, Path(task.file).parent)
        if p is not None:
            files.append(p)
    if not task.robot.builtin:
        files.append(Path(task.robot.urdf).resolve())
        for d in task.robot.package_dirs:
            files += sorted(p.resolve() for p in Path(d).rglob("*") if p.is_file())
    for obj in task.scene.values():
        for prim in obj.kind.primitives():
            if prim.file:
                files.append((Path(task.file).parent / prim.file).resolve())
    seen: list[Path] = []
    for f in files:
        if f not in seen:
            seen.append(f)
    return seen


def resolved_scene(task) -> dict[str, Any]:
    """The scene as the planner places it: per object, its kind, parameters and world pose."""
    return {name: {"kind": o.kind.key, "params": o.kind.params, "T_world_object": np.asarray(o.T_world_object).tolist()}
            for name, o in task.scene.items()}


def _json(data: Any) -> bytes:
    return (json.dumps(data, indent=1, sort_keys=True, default=_plain) + "\n").encode("utf-8")


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    raise TypeError(f"not JSON: {type(v).__name__}")


def write_bundle(path: str | Path, run: RunRecord) -> dict[str, Any]:
    """Write the bundle of ``run`` to ``path`` (atomically); returns its manifest."""
    task = run.task
    files: dict[str, bytes] = {}
    spec_paths = spec_files(task)
    root = Path(os.path.commonpath([str(p.parent) for p in spec_paths]))
    for p in spec_paths:
        try:
            files[f"spec/{p.relative_to(root).as_posix()}"] = p.read_bytes()
        except OSError as exc:
            raise InputError(f"{p}: cannot read it into the bundle: {exc}") from None
    spec_entry = f"spec/{Path(task.file).resolve().relative_to(root).as_posix()}"
    files["resolved/robot.urdf"] = Path(task.robot.urdf).read_bytes()
    files["resolved/scene.json"] = _json(resolved_scene(task))
    files["resolved/solver_profile.json"] = _json(task.profile)
    inputs: dict[str, str] = {}
    for key, src in (("frame", run.frame_file), ("object", run.object_file)):
        if src is not None:
            src = Path(src)
            files[f"input/{src.name}"] = src.read_bytes()
            inputs[key] = f"input/{src.name}"
            if key == "object" and src.suffix == ".json":  # its occupancy grid file rides along
                for extra in src.parent.glob(f"{src.stem}.*"):
                    if extra != src and extra.is_file():
                        files[f"input/{extra.name}"] = extra.read_bytes()
    if run.obj is not None:
        files["perception/object.npz"] = object_to_npz(run.obj)
    if run.seed is not None:
        buf = io.BytesIO()
        np.save(buf, np.asarray(run.seed, dtype=float))
        files["seeds/seed.npy"] = buf.getvalue()
    result: dict[str, Any]
    if run.error is not None:
        result = {"status": "preflight_failed", "error": run.error.to_dict()}
    else:
        report = run.result.report
        result = {"status": report.status, "restart": report.restart, "control": report.control}
        files["result/report.json"] = _json(report.to_dict())
        if run.result.trajectory is not None:
            from kpamctl.plan.trajectory import Trajectory

            files["result/trajectory.json"] = _json(Trajectory.to_dict(run.result.trajectory))
    manifest = {
        "format": BUNDLE_FORMAT,
        "versions": versions(),
        "command": run.command,
        "spec": spec_entry,
        "spec_source": str(task.file),
        "robot": {"name": task.robot.name, "builtin": task.robot.builtin, "urdf_sha256": _sha(files["resolved/robot.urdf"])},
        "inputs": inputs,
        "weights": _weights(task.category) if run.frame_file is not None else {},
        "seed_file": str(run.seed_file) if run.seed_file else None,
        "restarts": run.restarts,
        "workers": run.workers,
        "result": result,
        "files": {name: _sha(data) for name, data in sorted(files.items())},
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("manifest.json", _json(manifest))
        for name, data in sorted(files.items()):
            z.writestr(name, data)
    write_atomic(path, buf.getvalue())
    return manifest


def _weights(category: str) -> dict[str, str]:
    """sha256 of the shipped perception weights of ``category`` (what perception ran with)."""
    from kpamctl.perception.weights import PACKAGE_WEIGHTS

    return {p.name: _sha(p.read_bytes()) for p in sorted(Path(PACKAGE_WEIGHTS).glob(f"{category}_*.pt"))}


# ------------------------------------------------------------------------------ reading and replay


@dataclass
class Bundle:
    """An opened bundle: its manifest and its files (name → bytes)."""

    path: Path
    manifest: dict[str, Any]
    files: dict[str, bytes]

    def json(self, name: str) -> Any:
        return json.loads(self.files[name].decode("utf-8"))


def read_bundle(path: str | Path) -> Bundle:
    """Open and verify a bundle (format, every file's sha256); InputError (exit 3) otherwise."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: bundle not found")
    try:
        with zipfile.ZipFile(path) as z:
            files = {n: z.read(n) for n in z.namelist() if not n.endswith("/")}
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: not a readable .kpam.zip bundle ({exc})") from None
    if "manifest.json" not in files:
        raise InputError(f"{path}: no manifest.json; not a kpamctl bundle")
    try:
        manifest = json.loads(files.pop("manifest.json").decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: manifest.json is not valid JSON ({exc})") from None
    if manifest.get("format") != BUNDLE_FORMAT:
        raise InputError(f"{path}: bundle format {manifest.get('format')!r}, this kpamctl reads {BUNDLE_FORMAT!r}")
    for name, sha in manifest.get("files", {}).items():
        if name not in files:
            raise InputError(f"{path}: {name} is listed in the manifest but missing")
        if _sha(files[name]) != sha:
            raise InputError(f"{path}: {name} does not match its sha256 in the manifest (the bundle was altered)")
    return Bundle(path, manifest, files)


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


def _extract_spec(bundle: Bundle, folder: Path) -> Path:
    for name, data in bundle.files.items():
        if name.startswith("spec/"):
            target = folder / name
            if not target.resolve().is_relative_to(folder.resolve()):
                raise InputError(f"{bundle.path}: {name} points outside the bundle")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
    return folder / bundle.manifest["spec"]


def _compare_installation(bundle: Bundle, task, notes: list[str]) -> None:
    m = bundle.manifest
    now = versions()
    changed = [f"{k} {v} → {now.get(k)}" for k, v in m.get("versions", {}).items() if now.get(k) != v and k != "platform"]
    if changed:
        notes.append("versions differ from the recorded run: " + ", ".join(changed))
    if _sha(Path(task.robot.urdf).read_bytes()) != m["robot"]["urdf_sha256"]:
        notes.append(f"the robot model {task.robot.name} differs from the one recorded (resolved/robot.urdf)")
    if _json(resolved_scene(task)) != bundle.files["resolved/scene.json"]:
        notes.append("the scene resolves differently from the recorded one (resolved/scene.json)")
    if _json(task.profile) != bundle.files["resolved/solver_profile.json"]:
        notes.append("the solver profile differs from the recorded one (resolved/solver_profile.json)")
    if m.get("weights") and m["weights"] != _weights(task.category):
        notes.append("the perception weights differ from the recorded ones")


def _rerun_perception(bundle: Bundle, task, obj, folder: Path) -> dict[str, Any]:
    """Perception again on the bundled frame, compared with the recorded outputs."""
    from kpamctl.object_model import from_perception
    from kpamctl.perception.perceive import perceive

    frame = folder / bundle.manifest["inputs"]["frame"]
    frame.parent.mkdir(parents=True, exist_ok=True)
    frame.write_bytes(bundle.files[bundle.manifest["inputs"]["frame"]])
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
    out = {
        "t": max(abs(x.t - y["t"]) for x, y in zip(ka, kb)),
        "q": max(float(np.abs(np.asarray(x.q) - np.asarray(y["q"])).max()) for x, y in zip(ka, kb)),
        "gripper": max(abs(x.gripper - y["gripper"]) for x, y in zip(ka, kb)),
    }
    if a.T_ee_object is not None and "grasp" in b:
        out["T_ee_object"] = float(np.abs(np.asarray(a.T_ee_object) - np.asarray(b["grasp"]["T_ee_object"])).max())
    return out


def replay_bundle(path: str | Path, *, perception: bool = True) -> ReplayReport:
    """Rerun the bundled plan and compare (see the module docstring). ``perception``: also rerun
    perception on a bundled frame and report whether it reproduces (planning never uses it)."""
    from kpamctl.plan.planner import plan
    from kpamctl.plan.seeds import PlanControl
    from kpamctl.spec.validate import load_task

    bundle = read_bundle(path)
    m = bundle.manifest
    recorded = m["result"]
    notes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="kpam-replay-") as tmp:
        folder = Path(tmp)
        task = load_task(_extract_spec(bundle, folder))
        _compare_installation(bundle, task, notes)
        obj = object_from_npz(bundle.files["perception/object.npz"]) if "perception/object.npz" in bundle.files else None
        percept: dict[str, Any] = {}
        if perception and obj is not None and "frame" in m["inputs"]:
            percept = _rerun_perception(bundle, task, obj, folder)
            if not percept["reproduced"]:
                notes.append(f"perception reruns {percept['keypoints_max_m']:.2g} m off the recorded keypoints "
                             f"(voxels differing: {percept['voxels_differing']}); planning used the recorded outputs")
        seed = np.load(io.BytesIO(bundle.files["seeds/seed.npy"])) if "seeds/seed.npy" in bundle.files else None
        if recorded["status"] == "preflight_failed":
            return _replay_preflight(task, obj, seed, recorded, notes, percept)
        if obj is None:
            raise InputError(f"{bundle.path}: the bundle records a plan but holds no object model (perception/object.npz)")
        profile = {**task.profile, "sqp": {**task.profile["sqp"], "time_limit_s": math.inf}}
        clockless = dataclasses.replace(task, profile=profile)
        control = PlanControl.replaying_from(recorded["control"])
        result = plan(clockless, obj, seed_path=seed, restart=int(recorded.get("restart", 0)), control=control)
    status = result.report.status
    diff: dict[str, float] = {}
    identical = status == recorded["status"]
    if result.trajectory is not None and "result/trajectory.json" in bundle.files:
        diff = _trajectory_difference(result.trajectory, bundle.json("result/trajectory.json"))
        identical = identical and all(v <= IDENTICAL_TOL for v in diff.values())
    elif result.trajectory is not None or "result/trajectory.json" in bundle.files:
        identical = False
    else:
        before = bundle.json("result/report.json")
        same = before.get("violated") == result.report.violated and before.get("control") == result.report.to_dict()["control"]
        identical = identical and same
        if not same:
            notes.append(f"the failure differs: violated {result.report.violated} (recorded {before.get('violated')})")
    return ReplayReport(identical, status, recorded["status"], diff, percept, notes, result.trajectory)


def _replay_preflight(task, obj, seed, recorded: dict[str, Any], notes: list[str], percept: dict[str, Any]) -> ReplayReport:
    """Replay of a run a pre-flight check stopped: the same check must stop it with the same message."""
    from kpamctl.plan.planner import plan, world_for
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
