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

A bundle is a file people send each other, so :func:`read_bundle` trusts nothing in it: the
manifest is read first and checked field by field, only the members it lists are inflated (each
and all together within the limits of :mod:`kpamctl.limits`), every member name must be a safe
relative path, and the members replay parses are checked as ``plan`` writes them; anything else
is an input error (exit 3) before a byte is written. Replay writes only inside its temporary
folder, each target resolved there again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import re
import struct
import sys
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl import __version__
from kpamctl.errors import FrameError, GeometryError, InputError, PreflightError, SpecError
from kpamctl.fileio import write_atomic
from kpamctl.limits import MAX_BUNDLE_MANIFEST_BYTES, MAX_BUNDLE_MEMBER_BYTES, MAX_BUNDLE_MEMBERS, MAX_BUNDLE_TOTAL_BYTES, MAX_KNOTS
from kpamctl.npz_io import NpzError, npy_array
from kpamctl.object_model import object_from_npz, object_to_npz
from kpamctl.spec.yamldoc import PathKey, format_path

BUNDLE_FORMAT = "kpam-bundle-1"
IDENTICAL_TOL = 1e-9
"""Seconds, radians, metres: the largest difference a replay may show and still be identical."""
PERCEPTION_TOL = 1e-4
"""Metres: a rerun's keypoints within this of the recorded ones count as reproduced."""
VERSION_PACKAGES = ("numpy", "scipy", "pin", "coal", "toppra", "qpsolvers", "clarabel", "torch")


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


# ------------------------------------------------------------------------------ reading: archive and members

MANIFEST = "manifest.json"
OBJECT_MEMBER, SEED_MEMBER = "perception/object.npz", "seeds/seed.npy"
TRAJECTORY_MEMBER, REPORT_MEMBER = "result/trajectory.json", "result/report.json"
SCENE_MEMBER, PROFILE_MEMBER = "resolved/scene.json", "resolved/solver_profile.json"
FRAME_TARGET = "input/frame.npz"
"""Where replay writes the bundled frame in its temporary folder, whatever the manifest calls it."""
INPUT_KEYS = ("frame", "object")
"""What ``inputs`` in a manifest may name: the RGBD frame (``plan --rgbd``) or the object file."""

_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, zlib.error, struct.error,
               ValueError, NotImplementedError, RuntimeError)
"""What :mod:`zipfile` raises on a damaged archive (bad CRC, truncated or inconsistent headers,
undecodable names, unsupported features)."""
_SHA256 = re.compile(r"[0-9a-f]{64}")
_DRIVE = re.compile(r"[A-Za-z]:")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def _mib(n: int) -> str:
    """A byte count as MiB for messages."""
    return f"{n / (1 << 20):g} MiB"


def unsafe_name_reason(name: str) -> str | None:
    """Why ``name`` is not a safe relative POSIX path for a bundle member (None when it is): an
    absolute path, a drive letter, a backslash, a control character, or a '..', '.' or empty
    component."""
    parts = name.split("/")
    for reason, bad in (("an absolute path", name.startswith("/")), ("a drive letter", bool(_DRIVE.match(name))),
                        ("a backslash", "\\" in name), ("a control character", bool(_CONTROL.search(name))),
                        ("a '..' component", ".." in parts), ("an empty or '.' component", "" in parts or "." in parts)):
        if bad:
            return reason
    return None


def _check_name(where: str, name: str) -> None:
    """InputError naming the member unless ``name`` is a safe relative path (:func:`unsafe_name_reason`)."""
    reason = unsafe_name_reason(name)
    if reason is not None:
        raise InputError(f"{where}: member {name!r} is not a safe relative path inside the bundle ({reason}); "
                         "the bundle is refused")


def _archive_members(path: Path, z: zipfile.ZipFile) -> dict[str, zipfile.ZipInfo]:
    """Every member of the archive by name, after the checks on all of them: at most
    MAX_BUNDLE_MEMBERS, each name safe (:func:`unsafe_name_reason`; a folder entry's trailing '/'
    aside), none twice."""
    infos = z.infolist()
    if len(infos) > MAX_BUNDLE_MEMBERS:
        raise InputError(f"{path}: {len(infos)} members, more than the {MAX_BUNDLE_MEMBERS} a bundle may hold")
    members: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        _check_name(str(path), info.filename.removesuffix("/") if info.is_dir() else info.filename)
        if info.filename in members:
            raise InputError(f"{path}: member {info.filename!r} appears twice in the archive; the bundle is refused")
        members[info.filename] = info
    return members


def _too_big(where: str, name: str, size: int, limit: int, what: str) -> InputError:
    return InputError(f"{where}: {name} inflates to {size} bytes, more than the {_mib(limit)} {what}")


def _read_member(where: str, z: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int, what: str = "a bundle member may hold") -> bytes:
    """A member's bytes, inflated to at most ``limit`` bytes: its declared size is checked first,
    and the read stops past the limit whatever the header says. Only stored or deflated members."""
    name = info.filename
    if info.flag_bits & 0x1:
        raise InputError(f"{where}: {name} is encrypted; bundle members are not")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise InputError(f"{where}: {name} uses zip compression method {info.compress_type}; bundle members are stored or deflated")
    if info.file_size > limit:
        raise _too_big(where, name, info.file_size, limit, what)
    with z.open(info) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _too_big(where, name, len(data), limit, what)
    return data


def _read_listed(path: Path, z: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo], listed: dict[str, str]) -> dict[str, bytes]:
    """The members the manifest lists (name → sha256), each checked against its sha256; their
    declared sizes together at most MAX_BUNDLE_TOTAL_BYTES before any is inflated."""
    for name in listed:
        if name not in members:
            raise InputError(f"{path}: {name} is listed in the manifest but missing")
    declared = sum(members[name].file_size for name in listed)
    if declared > MAX_BUNDLE_TOTAL_BYTES:
        raise InputError(f"{path}: the members the manifest lists inflate to {declared} bytes, more than the "
                         f"{_mib(MAX_BUNDLE_TOTAL_BYTES)} a bundle may hold in all")
    files: dict[str, bytes] = {}
    for name, sha in listed.items():
        files[name] = _read_member(str(path), z, members[name], MAX_BUNDLE_MEMBER_BYTES)
        if _sha(files[name]) != sha:
            raise InputError(f"{path}: {name} does not match its sha256 in the manifest (the bundle was altered)")
    return files


# ------------------------------------------------------------------------------ reading: the manifest

_TYPE_WORDS = {dict: "an object", list: "a list", str: "a string", int: "an integer", bool: "true or false"}


def _json_word(value: Any) -> str:
    """What a JSON value is, for messages."""
    if value is None:
        return "null"
    for kind, word in ((bool, "true or false"), (int, "an integer"), (float, "a number"), (str, "a string"),
                       (list, "a list"), (dict, "an object")):
        if isinstance(value, kind):
            return word
    return type(value).__name__


def _manifest_error(path: Path, where: PathKey, message: str) -> InputError:
    return InputError(f"{path}!{MANIFEST}: {format_path(where)}: {message}")


def _field(path: Path, data: dict[str, Any], where: PathKey, kind: type, *, required: bool = True) -> Any:
    """``data[where[-1]]`` (``where``: its place in the manifest), of type ``kind`` (an integer is
    never a boolean); None when absent and not ``required``. InputError naming the field otherwise."""
    key = where[-1]
    if key not in data:
        if required:
            raise _manifest_error(path, where, "is missing")
        return None
    value = data[key]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise _manifest_error(path, where, f"must be {_TYPE_WORDS[kind]}, got {_json_word(value)}")
    return value


def _count(path: Path, data: dict[str, Any], where: PathKey) -> int:
    """A required non-negative integer field."""
    value = _field(path, data, where, int)
    if value < 0:
        raise _manifest_error(path, where, f"must be 0 or more, got {value}")
    return value


def _member_field(path: Path, data: dict[str, Any], where: PathKey, files: dict[str, str], prefix: str = "") -> str:
    """A field that names a member: a string naming a member ``files`` lists (under ``prefix``)."""
    name = _field(path, data, where, str)
    if name not in files or not name.startswith(prefix):
        under = f" under {prefix}" if prefix else ""
        raise _manifest_error(path, where, f"names {name!r}, which is not a member listed in $.files{under}")
    return name


def _check_files(path: Path, m: dict[str, Any]) -> dict[str, str]:
    """``files``: safe member names, none the manifest and none inside another, each with a sha256."""
    files = _field(path, m, ("files",), dict)
    for name, sha in files.items():
        _check_name(f"{path}!{MANIFEST}: $.files", name)
        if name == MANIFEST:
            raise _manifest_error(path, ("files",), f"lists {MANIFEST} itself")
        if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
            raise _manifest_error(path, ("files", name), "must be a sha256 (64 lowercase hex digits)")
    folders = {name.rsplit("/", i)[0] for name in files for i in range(1, name.count("/") + 1)}
    for name in files:
        if name in folders:
            raise _manifest_error(path, ("files",), f"lists {name!r} both as a file and as a folder of other members")
    return files


def _check_result(path: Path, m: dict[str, Any], files: dict[str, str]) -> None:
    """``result``: its status, and for a pre-flight failure the error, else the restart, the
    attempts (PlanControl) and the members a found or failed plan leaves."""
    result = _field(path, m, ("result",), dict)
    status = _field(path, result, ("result", "status"), str)
    if status == "preflight_failed":
        error = _field(path, result, ("result", "error"), dict)
        for key, kind in (("check", str), ("message", str), ("details", dict)):
            _field(path, error, ("result", "error", key), kind)
        return
    _count(path, result, ("result", "restart"))
    control = _field(path, result, ("result", "control"), dict)
    _count(path, control, ("result", "control", "grasps_tried"))
    for i, attempt in enumerate(_field(path, control, ("result", "control", "attempts"), list)):
        where: PathKey = ("result", "control", "attempts", i)
        if not isinstance(attempt, dict):
            raise _manifest_error(path, where, f"must be an object, got {_json_word(attempt)}")
        for key in ("grasp", "iterations"):
            _count(path, attempt, (*where, key))
        _field(path, attempt, (*where, "route"), str)
        _field(path, attempt, (*where, "feasible"), bool)
    for name in (OBJECT_MEMBER, REPORT_MEMBER):
        if name not in files:
            raise _manifest_error(path, ("files",), f"lists no {name}, which a bundle of a '{status}' plan holds")


def _check_manifest(path: Path, m: Any) -> dict[str, Any]:
    """The manifest, checked: an object of the format this kpamctl reads, the right types in every
    field replay uses, every member name safe, and every field that names a member naming one
    ``files`` lists. InputError naming the field otherwise."""
    if not isinstance(m, dict):
        raise _manifest_error(path, (), f"must be an object, got {_json_word(m)}")
    if m.get("format") != BUNDLE_FORMAT:
        raise InputError(f"{path}: bundle format {m.get('format')!r}, this kpamctl reads {BUNDLE_FORMAT!r}")
    files = _check_files(path, m)
    _member_field(path, m, ("spec",), files, prefix="spec/")
    inputs = _field(path, m, ("inputs",), dict)
    for key in inputs:
        if key not in INPUT_KEYS:
            raise _manifest_error(path, ("inputs", key), f"is not an input a bundle records ({', '.join(INPUT_KEYS)})")
        _member_field(path, inputs, ("inputs", key), files, prefix="input/")
    robot = _field(path, m, ("robot",), dict)
    _field(path, robot, ("robot", "urdf_sha256"), str)
    for key, kind in (("versions", dict), ("weights", dict), ("command", dict), ("spec_source", str), ("restarts", int), ("workers", int)):
        _field(path, m, (key,), kind, required=False)
    if m.get("seed_file") is not None:
        _field(path, m, ("seed_file",), str)
    for name in (SCENE_MEMBER, PROFILE_MEMBER):
        if name not in files:
            raise _manifest_error(path, ("files",), f"lists no {name}, which every bundle holds")
    _check_result(path, m, files)
    return m


def _read_manifest(path: Path, z: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo]) -> dict[str, Any]:
    """manifest.json, read (at most MAX_BUNDLE_MANIFEST_BYTES), parsed and checked."""
    if MANIFEST not in members:
        raise InputError(f"{path}: no {MANIFEST}; not a kpamctl bundle")
    raw = _read_member(str(path), z, members[MANIFEST], MAX_BUNDLE_MANIFEST_BYTES, "a bundle manifest may hold")
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise InputError(f"{path}: {MANIFEST} is not valid JSON ({exc})") from None
    return _check_manifest(path, manifest)


# ------------------------------------------------------------------------------ reading: contents


def _number(value: Any) -> bool:
    """Whether a JSON value is a finite number (not a boolean)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) <= sys.float_info.max


def _json_member(path: Path, files: dict[str, bytes], name: str) -> dict[str, Any]:
    """A JSON member that must be an object."""
    display = f"{path}!{name}"
    try:
        data = json.loads(files[name].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise InputError(f"{display}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{display}: $: must be an object, got {_json_word(data)}")
    return data


def _recorded_trajectory(path: Path, files: dict[str, bytes]) -> dict[str, Any]:
    """result/trajectory.json, checked in what replay compares: at most MAX_KNOTS knots, each with
    a finite ``t`` (s), ``q`` (rad; the same count in every knot), ``gripper`` (m) and a ``phase``;
    a finite 4×4 ``grasp.T_ee_object`` when there is one."""
    data = _json_member(path, files, TRAJECTORY_MEMBER)
    display = f"{path}!{TRAJECTORY_MEMBER}"
    knots = data.get("knots")
    if not isinstance(knots, list) or not 1 <= len(knots) <= MAX_KNOTS:
        raise InputError(f"{display}: $.knots: must be a list of 1 to {MAX_KNOTS} knots")
    width = None
    for i, k in enumerate(knots):
        q = k.get("q") if isinstance(k, dict) else None
        ok = (isinstance(k, dict) and _number(k.get("t")) and _number(k.get("gripper")) and isinstance(k.get("phase"), str)
              and isinstance(q, list) and all(_number(v) for v in q) and len(q) == (width if width is not None else len(q)))
        if not ok:
            raise InputError(f"{display}: $.knots[{i}]: must hold finite t, gripper and q (as many as the other knots) and a phase")
        width = len(q)
    if "grasp" in data:
        T = data["grasp"].get("T_ee_object") if isinstance(data["grasp"], dict) else None
        if not (isinstance(T, list) and len(T) == 4 and all(isinstance(r, list) and len(r) == 4 and all(_number(v) for v in r) for r in T)):
            raise InputError(f"{display}: $.grasp.T_ee_object: must be a 4×4 list of finite numbers")
    return data


def _seed_rows(path: Path, files: dict[str, bytes]) -> np.ndarray:
    """seeds/seed.npy: 2 to MAX_KNOTS finite joint rows (rad)."""
    display = f"{path}!{SEED_MEMBER}"
    try:
        seed = npy_array(files[SEED_MEMBER])
    except NpzError as exc:
        raise InputError(f"{display}: {exc}") from None
    if seed.ndim != 2 or not 2 <= len(seed) <= MAX_KNOTS or seed.dtype.kind not in "fiu" or not np.isfinite(seed).all():
        raise InputError(f"{display}: must be 2 to {MAX_KNOTS} rows of finite joint positions, got shape {seed.shape} "
                         f"of {seed.dtype}")
    return seed.astype(float)


@dataclass
class Bundle:
    """An opened bundle: its manifest, its listed files (name → bytes) and what replay reads of
    them, already checked."""

    path: Path
    manifest: dict[str, Any]
    files: dict[str, bytes]
    unlisted: list[str] = field(default_factory=list)
    """Members the manifest does not list: never inflated, never used."""
    obj: Any | None = None
    """The ObjectModel of perception/object.npz (None without one)."""
    seed: np.ndarray | None = None
    """The rows of seeds/seed.npy (rad; None without one)."""
    trajectory: dict[str, Any] | None = None
    """result/trajectory.json (None without one)."""
    report: dict[str, Any] | None = None
    """result/report.json (None without one)."""

    def json(self, name: str) -> Any:
        return json.loads(self.files[name].decode("utf-8"))


def read_bundle(path: str | Path) -> Bundle:
    """Open and verify a bundle; InputError (exit 3) naming the member, the field or the limit
    otherwise. Nothing is written anywhere.

    manifest.json is read first (at most MAX_BUNDLE_MANIFEST_BYTES) and checked
    (:func:`_check_manifest`); then only the members it lists are inflated, each at most
    MAX_BUNDLE_MEMBER_BYTES and together MAX_BUNDLE_TOTAL_BYTES, and checked against their sha256;
    the archive has at most MAX_BUNDLE_MEMBERS members, every name safe. Last, the members replay
    reads (object model, seed, recorded trajectory and report) are parsed and checked."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: bundle not found")
    try:
        with zipfile.ZipFile(path) as z:
            members = _archive_members(path, z)
            manifest = _read_manifest(path, z, members)
            files = _read_listed(path, z, members, manifest["files"])
    except _ZIP_ERRORS as exc:
        raise InputError(f"{path}: not a readable .kpam.zip bundle ({exc})") from None
    unlisted = sorted(n for n, info in members.items() if n != MANIFEST and n not in files and not info.is_dir())
    return Bundle(path, manifest, files, unlisted,
                  obj=object_from_npz(files[OBJECT_MEMBER], f"{path}!{OBJECT_MEMBER}") if OBJECT_MEMBER in files else None,
                  seed=_seed_rows(path, files) if SEED_MEMBER in files else None,
                  trajectory=_recorded_trajectory(path, files) if TRAJECTORY_MEMBER in files else None,
                  report=_json_member(path, files, REPORT_MEMBER) if REPORT_MEMBER in files else None)


# ------------------------------------------------------------------------------ replay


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
    from kpamctl.plan.planner import world_for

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
