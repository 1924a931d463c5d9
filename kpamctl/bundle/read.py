"""Opening and verifying a bundle (:func:`read_bundle`): the archive's members within the limits
of :mod:`kpamctl.limits` (count, names, sizes one by one and together, sha256), the manifest read
first, and the members replay reads (object model, seed, recorded trajectory and report) parsed
and checked. The size limits are read from this module's globals at call time."""

from __future__ import annotations

import json
import struct
import sys
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.bundle.manifest import _check_manifest, _json_word
from kpamctl.bundle.names import (MANIFEST, OBJECT_MEMBER, REPORT_MEMBER, SEED_MEMBER, TRAJECTORY_MEMBER, _check_name,
                                  _sha)
from kpamctl.errors import InputError
from kpamctl.limits import MAX_BUNDLE_MANIFEST_BYTES, MAX_BUNDLE_MEMBER_BYTES, MAX_BUNDLE_MEMBERS, MAX_BUNDLE_TOTAL_BYTES, MAX_KNOTS
from kpamctl.npz_io import NpzError, npy_array
from kpamctl.object_model import object_from_npz

_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, zlib.error, struct.error,
               ValueError, NotImplementedError, RuntimeError)
"""What :mod:`zipfile` raises on a damaged archive (bad CRC, truncated or inconsistent headers,
undecodable names, unsupported features)."""


def _mib(n: int) -> str:
    """A byte count as MiB for messages."""
    return f"{n / (1 << 20):g} MiB"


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
        if not (isinstance(k, dict) and _number(k.get("t")) and _number(k.get("gripper")) and isinstance(k.get("phase"), str)
                and isinstance(q, list) and all(_number(v) for v in q) and len(q) == (width if width is not None else len(q))):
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
