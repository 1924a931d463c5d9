"""Writing a replay bundle: what a ``plan`` run was given and produced (:class:`RunRecord`), the
versions and files it depended on, and :func:`write_bundle` (``plan --bundle``). ``_json``,
``_plain`` and ``_weights`` are also used by replay (private to :mod:`kpamctl.bundle` by
convention)."""

from __future__ import annotations

import io
import json
import math
import os
import platform
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl import __version__
from kpamctl.bundle.names import BUNDLE_FORMAT, _sha, unsafe_name_reason
from kpamctl.errors import InputError, PreflightError
from kpamctl.fileio import write_atomic
from kpamctl.object_model import object_to_npz

VERSION_PACKAGES = ("numpy", "scipy", "pin", "coal", "toppra", "qpsolvers", "clarabel", "torch", "onnxruntime")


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
        assert run.result is not None  # a run without a pre-flight error has a result
        report = run.result.report
        result = {"status": report.status, "restart": report.restart, "control": report.control}
        files["result/report.json"] = _json(report.to_dict())
        if run.result.trajectory is not None:
            from kpamctl.plan.trajectory import Trajectory

            files["result/trajectory.json"] = _json(Trajectory.to_dict(run.result.trajectory))
    for name in files:
        reason = unsafe_name_reason(name)
        if reason is not None:
            raise InputError(f"{path}: cannot put {name!r} into a bundle: not a safe relative path ({reason})")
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

