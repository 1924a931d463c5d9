"""``trajectory.json``: the planned pick-and-place motion (``schemas/trajectory.schema.json``).

Knots carry time (s), joint positions (rad), gripper opening (m) and the phase of the fixed mode
sequence: approach → grasp → lift → transfer → preplace → place → release → retreat. The object is
at rest before the grasp knot, attached to the tool frame (``T_ee_object``) from the grasp knot to
the place knot, and at rest again where it was placed from the release knot on.

Why one module: the trajectory's dataclasses and their one reader, whose located error messages
(file, line, column) need the JSON offsets computed in the same pass.
"""

from __future__ import annotations

import base64
import binascii
import bisect
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl import __version__
from kpamctl.errors import Diagnostic, InputError, SpecError
from kpamctl.fileio import write_atomic
from kpamctl.limits import (
    MAX_COORDINATE_M,
    MAX_DOCUMENT_BYTES,
    MAX_GRID_VOXELS,
    MAX_INTEGER_DIGITS,
    MAX_KNOTS,
    MAX_TRAJECTORY_S,
    MAX_YAML_DEPTH,
)
from kpamctl.transforms import rigid_problem
from kpamctl.spec.schema import schema_diagnostics
from kpamctl.spec.yamldoc import PathKey, Position, YamlDocument, format_path, load_yaml

PHASES = ("approach", "grasp", "lift", "transfer", "preplace", "place", "release", "retreat")
HELD_PHASES = frozenset({"grasp", "lift", "transfer", "preplace", "place"})
"""Phases whose knots carry the object in the gripper."""
CONTACT_PHASES = frozenset({"grasp", "release"})
"""Knots at which the hand touches the object by design."""
JOINT_LIMIT_TOL = 1e-6
"""rad (m for a prismatic joint): how far past a joint limit a knot may be (the QP solver's slack)."""
OPENING_TOL = 1e-9
"""m: how far outside the gripper's range an opening may be (as the robot model accepts it)."""


@dataclass
class Knot:
    """One trajectory knot: time (s), joint positions (rad), gripper opening (m), phase."""

    t: float
    q: np.ndarray
    gripper: float
    phase: str
    line: bool = False
    """On the straight line into the grasp or out of the release (fingers straddle the object)."""


@dataclass
class Trajectory:
    """A planned trajectory and what it was planned with."""

    robot: str
    joint_names: list[str]
    knots: list[Knot]
    T_ee_object: np.ndarray | None = None
    grip_force: float | None = None
    """N: the clamping force the plan's grasp was checked to hold the object with (None: not stated)."""
    keypoints: dict[str, np.ndarray] = field(default_factory=dict)
    task: str = ""
    spec: str = ""
    report: dict[str, Any] = field(default_factory=dict)
    completed_mesh: str = ""
    embedded: dict[str, Any] = field(default_factory=dict)
    """The spec's text and the object model (see kpamctl.plan.embed)."""
    file: str = ""
    """The file it was read from, naming it in messages (not written)."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kpamctl_version": __version__,
            "task": self.task,
            "spec": self.spec,
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "knots": [{"t": k.t, "q": np.asarray(k.q).tolist(), "gripper": k.gripper, "phase": k.phase, **({"line": True} if k.line else {})}
                      for k in self.knots],
        }
        if self.report:
            out["report"] = self.report
        if self.T_ee_object is not None:
            out["grasp"] = {"T_ee_object": np.asarray(self.T_ee_object).tolist()}
            if self.grip_force is not None:
                out["grasp"]["grip_force"] = float(self.grip_force)
        if self.keypoints:
            out["keypoints"] = {k: np.asarray(v).tolist() for k, v in self.keypoints.items()}
        if self.completed_mesh:
            out["completed_mesh"] = self.completed_mesh
        if self.embedded:
            out["embedded"] = self.embedded
        return out


def load_trajectory(path: str | Path) -> Trajectory:
    """Read and validate a trajectory file; SpecError (exit 3) with located problems.

    JSON is parsed as JSON (fast) and located only when it has problems; text that is not JSON is
    read through the position-keeping YAML loader (JSON is YAML), so its syntax errors are located
    too. The limits (``kpamctl.limits``) are looked at first, then the schema, then the checks the
    schema cannot state: every number finite, positions within MAX_COORDINATE_M, a rigid grasp,
    an embedded object whose arrays agree with their shapes."""
    path = Path(path)
    text = read_document(path, "trajectory")
    data = _json_data(str(path), text) if text is not None else None
    if data is not None and not _has_problems(data):
        return _build(data, str(path))
    doc = _json_document(str(path), text, data) if text is not None and data is not None else load_yaml(path, max_bytes=MAX_DOCUMENT_BYTES)
    problems = [doc.diagnostic(where, message) for where, message in _limit_problems(doc.data)]
    if not problems:
        problems = schema_diagnostics(doc, "trajectory")
    if not problems:
        problems = [doc.diagnostic(where, message) for where, message in _problems(doc.data)]
    if problems:
        raise SpecError(problems)
    return _build(doc.data, str(path))


def read_document(path: Path, what: str) -> str | None:
    """The UTF-8 text of a file of at most MAX_DOCUMENT_BYTES (the size is looked at before
    reading, and no more than that is ever read); None when it cannot be read as text (missing,
    a folder, binary), which the YAML loader then reports, located. InputError (exit 3) past the
    limit; ``what`` names the kind of file in that message."""
    try:
        size = path.stat().st_size
        if size <= MAX_DOCUMENT_BYTES:
            with path.open("rb") as f:
                raw = f.read(MAX_DOCUMENT_BYTES + 1)
            size = len(raw)
    except OSError:
        return None
    if size > MAX_DOCUMENT_BYTES:
        raise InputError(f"{path}: {size} bytes or more; a {what} file has at most {MAX_DOCUMENT_BYTES >> 20} MiB "
                         "(kpamctl.limits.MAX_DOCUMENT_BYTES)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _json_data(name: str, text: str) -> Any | None:
    """``text`` parsed as JSON, or None when it is not JSON (a syntax error, an integer beyond
    Python's digit limit: the YAML loader locates those). NaN and Infinity literals parse here and
    are refused, located, with every other non-finite number. SpecError when nested too deep."""
    try:
        return json.loads(text)
    except ValueError:
        return None
    except RecursionError:
        _json_offsets(name, text)  # raises at the first list or mapping nested too deep
        raise SpecError([Diagnostic(name, 1, 1, "$", f"nested deeper than {MAX_YAML_DEPTH} levels "
                                    "(kpamctl.limits.MAX_YAML_DEPTH)")]) from None


def _has_problems(data: Any) -> bool:
    """Whether :func:`load_trajectory` would report anything for ``data`` (JSON, not located)."""
    from kpamctl.spec.schema import _validator

    return bool(_limit_problems(data)) or not _validator("trajectory").is_valid(data) or bool(_problems(data))


# ------------------------------------------------------------------------------ JSON positions

_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[{}\[\],:]|[^\s{}\[\],:"]+')
"""A JSON token: a string, a punctuation mark, or a bare word (number, true, false, null, NaN)."""


def _json_document(name: str, text: str, data: Any) -> YamlDocument:
    """``data`` parsed from the JSON ``text``, with the line and column of every value and key."""
    values, keys = _json_offsets(name, text)
    starts = _line_starts(text)
    return YamlDocument(name, data, {p: _position(starts, o) for p, o in values.items()},
                        {p: _position(starts, o) for p, o in keys.items()})


def _json_offsets(name: str, text: str) -> tuple[dict[PathKey, int], dict[PathKey, int]]:
    """Character offsets of every value and every mapping key of the well-formed JSON ``text``, by
    path (iterative: any depth). SpecError at the first list or mapping nested deeper than
    MAX_YAML_DEPTH."""
    values: dict[PathKey, int] = {}
    keys: dict[PathKey, int] = {}
    stack: list[list] = []  # per open container: [its path, is a mapping, current key or index, a key is next]
    for m in _JSON_TOKEN.finditer(text):
        tok = m.group()
        if tok == ",":
            top = stack[-1]
            if top[1]:
                top[3] = True
            else:
                top[2] += 1
        elif tok in (":", "]", "}"):
            if tok != ":":
                stack.pop()
        elif stack and stack[-1][1] and stack[-1][3]:
            top = stack[-1]
            top[2], top[3] = (tok[1:-1] if "\\" not in tok else json.loads(tok)), False
            keys[top[0] + (top[2],)] = m.start()
        else:
            where = stack[-1][0] + (stack[-1][2],) if stack else ()
            values[where] = m.start()
            if tok in ("{", "["):
                if len(stack) >= MAX_YAML_DEPTH:
                    pos = _position(_line_starts(text), m.start())
                    raise SpecError([Diagnostic(name, pos.line, pos.column, format_path(where),
                                                f"nested deeper than {MAX_YAML_DEPTH} levels (kpamctl.limits.MAX_YAML_DEPTH)")])
                stack.append([where, tok == "{", 0, tok == "{"])
    return values, keys


def _line_starts(text: str) -> list[int]:
    """Character offset at which each line of ``text`` starts."""
    return [0] + [m.end() for m in re.finditer("\n", text)]


def _position(starts: list[int], offset: int) -> Position:
    """1-based line and column of a character offset, given :func:`_line_starts`."""
    line = bisect.bisect_right(starts, offset)
    return Position(line, offset - starts[line - 1] + 1)


# ------------------------------------------------------------------------------ checks


def _limit_problems(data: Any) -> list[tuple[PathKey, str]]:
    """Past a limit, or a number no check can use (looked at before the schema): too many knots,
    numbers that are not finite or have too many digits, nesting too deep."""
    problems: list[tuple[PathKey, str]] = []
    knots = data.get("knots") if isinstance(data, dict) else None
    if isinstance(knots, list) and len(knots) > MAX_KNOTS:
        problems.append((("knots",), f"{len(knots)} knots; a trajectory has at most {MAX_KNOTS} (kpamctl.limits.MAX_KNOTS)"))
    return problems + _number_problems(data)


def _number_problems(data: Any) -> list[tuple[PathKey, str]]:
    """Every number that is not finite (NaN, Infinity, or beyond ±1.8e308) or is an integer of more
    than MAX_INTEGER_DIGITS digits, and every list or mapping nested deeper than MAX_YAML_DEPTH."""
    problems: list[tuple[PathKey, str]] = []
    too_long = 10 ** MAX_INTEGER_DIGITS
    stack: list[tuple[PathKey, Any]] = [((), data)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, bool):
            continue
        if isinstance(value, float) and not math.isfinite(value):
            problems.append((where, f"{json.dumps(value)} is not a finite number"))
        elif isinstance(value, int) and abs(value) >= too_long:
            problems.append((where, f"an integer of more than {MAX_INTEGER_DIGITS} digits (kpamctl.limits.MAX_INTEGER_DIGITS)"))
        elif isinstance(value, (dict, list)):
            if len(where) >= MAX_YAML_DEPTH:
                problems.append((where, f"nested deeper than {MAX_YAML_DEPTH} levels (kpamctl.limits.MAX_YAML_DEPTH)"))
                continue
            items = value.items() if isinstance(value, dict) else enumerate(value)
            stack.extend((where + (k,), v) for k, v in items)
    return problems


def _problems(data: dict) -> list[tuple[PathKey, str]]:
    """Problems of a schema-valid trajectory that the schema cannot state: (where, message)."""
    return _knot_problems(data) + _grasp_problems(data) + _embedded_problems(data.get("embedded", {}))


def _knot_problems(data: dict) -> list[tuple[PathKey, str]]:
    """Joint counts, times that go backwards or past MAX_TRAJECTORY_S, held knots without a grasp."""
    problems: list[tuple[PathKey, str]] = []
    n = len(data["joint_names"])
    for i, k in enumerate(data["knots"]):
        if len(k["q"]) != n:
            problems.append((("knots", i, "q"), f"has {len(k['q'])} values; the trajectory has {n} joints"))
    times = [k["t"] for k in data["knots"]]
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            problems.append((("knots", i, "t"), f"time goes backwards ({times[i]:g} s after {times[i - 1]:g} s)"))
    if times[-1] > MAX_TRAJECTORY_S:
        problems.append((("knots", len(times) - 1, "t"), f"{times[-1]:g} s; a trajectory lasts at most {MAX_TRAJECTORY_S:g} s "
                         "(kpamctl.limits.MAX_TRAJECTORY_S)"))
    if any(k["phase"] in HELD_PHASES for k in data["knots"]) and "grasp" not in data:
        problems.append(((), "knots carry the object but there is no grasp.T_ee_object"))
    return problems


def _grasp_problems(data: dict) -> list[tuple[PathKey, str]]:
    """``grasp.T_ee_object`` must be a rigid transform whose translation is within MAX_COORDINATE_M."""
    if "grasp" not in data:
        return []
    where: PathKey = ("grasp", "T_ee_object")
    problem = rigid_problem(np.asarray(data["grasp"]["T_ee_object"], dtype=float))
    if problem:
        return [(where, problem)]
    return _far_problem([row[3] for row in data["grasp"]["T_ee_object"][:3]], where)


def _far_problem(point: list[float], where: PathKey) -> list[tuple[PathKey, str]]:
    """A position (m) with a coordinate of magnitude beyond MAX_COORDINATE_M, reported at ``where``."""
    far = max(abs(x) for x in point)
    if far <= MAX_COORDINATE_M:
        return []
    return [(where, f"{far:g} m from the origin; positions are within {MAX_COORDINATE_M:g} m (kpamctl.limits.MAX_COORDINATE_M)")]


def _embedded_problems(embedded: dict) -> list[tuple[PathKey, str]]:
    """The embedded object (see kpamctl.plan.embed): a known category and its keypoints, one geometry
    (``occupancy`` or ``pieces``), grids whose bits fill their shape. (The schema bounds every
    [x, y, z] by MAX_COORDINATE_M.)"""
    obj = embedded.get("object")
    if obj is None:
        return []
    where: PathKey = ("embedded", "object")
    problems = _category_problems(obj, where)
    if "occupancy" not in obj and "pieces" not in obj:
        problems.append((where, "has no geometry: needs 'occupancy' (a voxel grid) or 'pieces' (convex pieces)"))
    for name in ("occupancy", "envelope"):
        if name in obj:
            problems += _grid_problems(obj[name], where + (name,))
    return problems


def _category_problems(obj: dict, where: PathKey) -> list[tuple[PathKey, str]]:
    """A known category, and only keypoints it has."""
    from kpamctl.category import CATEGORIES

    category = CATEGORIES.get(obj["category"])
    if category is None:
        return [(where + ("category",), f"unknown category '{obj['category']}'; known: {', '.join(CATEGORIES)}")]
    return [(where + ("keypoints", name), f"category '{category.name}' has no keypoint '{name}'")
            for name in obj["keypoints"] if name not in category.keypoints]


def _grid_problems(grid: dict, where: PathKey) -> list[tuple[PathKey, str]]:
    """A bit-packed grid (kpamctl.plan.embed): at most MAX_GRID_VOXELS voxels, base64 bits that fill
    exactly its shape with at least one occupied voxel, its far corner within MAX_COORDINATE_M."""
    shape = [int(s) for s in grid["shape"]]
    n = math.prod(shape)
    dims = "×".join(map(str, shape))
    if n > MAX_GRID_VOXELS:
        return [(where + ("shape",), f"{dims} = {n} voxels; a grid has at most {MAX_GRID_VOXELS} (kpamctl.limits.MAX_GRID_VOXELS)")]
    try:
        raw = base64.b64decode(grid["bits"], validate=True)
    except (binascii.Error, ValueError):
        return [(where + ("bits",), "is not base64 text")]
    if len(raw) != (n + 7) // 8:
        return [(where + ("bits",), f"holds {len(raw)} bytes of voxel bits; the shape {dims} needs {(n + 7) // 8}")]
    if not np.unpackbits(np.frombuffer(raw, dtype=np.uint8))[:n].any():
        return [(where + ("bits",), "no voxel is occupied; an object needs at least one")]
    return _far_problem([o + grid["voxel_size"] * s for o, s in zip(grid["origin"], shape)], where + ("shape",))


def check_robot_fit(traj: Trajectory, robot: Any) -> None:
    """InputError (exit 3) unless ``traj`` is a motion of ``robot`` (a kpamctl.robot.model.RobotModel):
    its joint names, every knot's joints within their limits (JOINT_LIMIT_TOL) and its gripper
    opening within the gripper's range. The message names the trajectory's file and the field."""
    source = traj.file or "trajectory"
    if list(robot.joint_names) != list(traj.joint_names):
        raise InputError(f"{source}: $.joint_names {list(traj.joint_names)} do not match robot '{robot.name}' "
                         f"{list(robot.joint_names)}")
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    for i, k in enumerate(traj.knots):
        out = np.flatnonzero((k.q < lower - JOINT_LIMIT_TOL) | (k.q > upper + JOINT_LIMIT_TOL))
        if out.size:
            j = int(out[0])
            raise InputError(f"{source}: $.knots[{i}].q[{j}]: {k.q[j]:.6g} is outside joint '{robot.joint_names[j]}' "
                             f"limits [{lower[j]:.6g}, {upper[j]:.6g}]")
        if robot.gripper is not None and not -OPENING_TOL <= k.gripper <= robot.max_opening + OPENING_TOL:
            raise InputError(f"{source}: $.knots[{i}].gripper: {k.gripper:.6g} m is outside the gripper's opening "
                             f"0 … {robot.max_opening:g} m")


def _build(data: dict, file: str) -> Trajectory:
    """The trajectory of validated ``data`` read from ``file``."""
    grasp = data.get("grasp")
    return Trajectory(
        robot=data["robot"],
        joint_names=list(data["joint_names"]),
        knots=[Knot(float(k["t"]), np.asarray(k["q"], float), float(k["gripper"]), k["phase"], bool(k.get("line", False))) for k in data["knots"]],
        T_ee_object=np.asarray(grasp["T_ee_object"], float) if grasp else None,
        grip_force=float(grasp["grip_force"]) if grasp and "grip_force" in grasp else None,
        keypoints={k: np.asarray(v, float) for k, v in data.get("keypoints", {}).items()},
        task=data.get("task", ""),
        spec=data.get("spec", ""),
        report=data.get("report", {}),
        completed_mesh=data.get("completed_mesh", ""),
        embedded=data.get("embedded", {}),
        file=file,
    )


def save_trajectory(traj: Trajectory, path: str | Path) -> None:
    """Write ``traj`` as JSON atomically (no partial file on failure)."""
    write_atomic(path, json.dumps(traj.to_dict(), indent=1) + "\n")


def knot_modes(traj: Trajectory) -> list[str]:
    """Per knot: ``rest`` (before the grasp), ``contact`` (grasp or release knot, object resting),
    ``held`` (from the last grasp knot, gripper closed, to the place knot), ``placed`` (after)."""
    phases = [k.phase for k in traj.knots]
    grasps = [i for i, p in enumerate(phases) if p == "grasp"]
    places = [i for i, p in enumerate(phases) if p == "place"]
    if not grasps or traj.T_ee_object is None:
        return ["rest"] * len(phases)
    first_held, last_held = grasps[-1], (places[-1] if places else len(phases) - 1)
    modes = []
    for i, p in enumerate(phases):
        if i < grasps[0]:
            modes.append("rest")
        elif i < first_held:
            modes.append("contact")
        elif i <= last_held:
            modes.append("held")
        elif p == "release" and phases[i - 1] != "release":
            modes.append("contact")
        else:
            modes.append("placed")
    return modes
