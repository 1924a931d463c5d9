"""Second validation pass: what the schema cannot say.

Keypoints exist in the category and are used consistently, scene references name real objects and
anchors, directions are non-zero, the robot / category / solver profile exist, joint counts match,
files the spec points to exist. Written to tolerate a document that failed the schema pass, so all
problems of a file are reported at once.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Iterator, NamedTuple, TypeGuard

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import Diagnostic, SpecError
from kpamctl.robot.builtin import BUILTIN_ROBOTS
from kpamctl.scene import RESERVED_NAMES, SCENE_KINDS, SceneKind
from kpamctl.spec.profiles import bundled_profiles, load_profile, resolve_profile
from kpamctl.spec.yamldoc import PathKey, YamlDocument
from kpamctl.terms import TERM_TYPES, SpecContext
from kpamctl.terms.clearance import pair_problems

class _Issue(NamedTuple):
    """A semantic problem at ``path``; ``at_key`` locates it on the mapping key, not the value."""

    path: PathKey
    message: str
    at_key: bool = False


def _close(word: str, choices: list[str]) -> str:
    match = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean '{match[0]}'?" if match else ""


def _get(data: Any, *keys: str | int) -> Any:
    """``data[k0][k1]…`` or None where the structure is not as expected."""
    for key in keys:
        if isinstance(key, int):
            if not isinstance(data, list) or key >= len(data):
                return None
        elif not isinstance(data, dict):
            return None
        data = data[key] if isinstance(key, int) else data.get(key)
    return data


def _is_vec(value: Any, n: int) -> TypeGuard[list[float]]:
    return isinstance(value, list) and len(value) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    )


def _check_category(data: dict) -> Iterator[_Issue]:
    category = data.get("category")
    if isinstance(category, str) and category not in CATEGORIES:
        names = sorted(CATEGORIES)
        yield _Issue(("category",), f"unknown category '{category}'; known: {', '.join(names)}{_close(category, names)}")
        return
    keypoints = data.get("keypoints")
    if not isinstance(keypoints, list):
        return
    known = CATEGORIES[category].keypoints if category in CATEGORIES else None
    seen: set[str] = set()
    for i, name in enumerate(keypoints):
        if not isinstance(name, str):
            continue
        if name in seen:
            yield _Issue(("keypoints", i), f"keypoint '{name}' is listed twice")
        seen.add(name)
        if known is not None and name not in known:
            yield _Issue(
                ("keypoints", i),
                f"category '{category}' has no keypoint '{name}'; its keypoints: {', '.join(known)}{_close(name, list(known))}",
            )


def _check_robot(data: dict, spec_dir: Path) -> Iterator[_Issue]:
    robot = data.get("robot")
    if isinstance(robot, str):
        if robot not in BUILTIN_ROBOTS:
            names = sorted(BUILTIN_ROBOTS)
            yield _Issue(("robot",), f"unknown robot '{robot}'; built-in robots: {', '.join(names)}{_close(robot, names)} (or give {{urdf: FILE, ee_frame: NAME}})")
            return
        q = _get(data, "start", "q")
        dof = BUILTIN_ROBOTS[robot].dof
        if isinstance(q, list) and len(q) != dof:
            yield _Issue(("start", "q"), f"robot '{robot}' has {dof} joints; start.q has {len(q)} values")
    elif isinstance(robot, dict) and isinstance(robot.get("urdf"), str):
        urdf = spec_dir / robot["urdf"]
        if not urdf.is_file():
            yield _Issue(("robot", "urdf"), f"URDF file '{robot['urdf']}' not found (paths are relative to the spec's folder)")
        elif isinstance(robot.get("ee_frame"), str):
            yield from _check_user_robot(robot, urdf, spec_dir, _get(data, "start", "q"))


def _check_user_robot(robot: dict, urdf: Path, spec_dir: Path, q: Any) -> Iterator[_Issue]:
    """Load a user URDF the way the planner will, so a broken robot is a located spec error."""
    from kpamctl.errors import GeometryError
    from kpamctl.robot.model import RobotModel

    dirs = [spec_dir / d for d in robot.get("package_dirs", []) if isinstance(d, str)]
    try:
        model = RobotModel.from_urdf(urdf, ee_frame=robot["ee_frame"], package_dirs=dirs or None)
    except GeometryError as exc:
        field = "ee_frame" if "frame" in str(exc) and robot["ee_frame"] in str(exc) else "urdf"
        yield _Issue(("robot", field), str(exc))
        return
    if isinstance(q, list) and len(q) != model.nq:
        yield _Issue(("start", "q"), f"robot '{urdf.name}' has {model.nq} joints; start.q has {len(q)} values")


def _check_scene(data: dict, spec_dir: Path) -> Iterator[_Issue]:
    scene = data.get("scene")
    if not isinstance(scene, dict):
        return
    for name, obj in scene.items():
        if name in RESERVED_NAMES:
            yield _Issue(("scene", name), at_key=True, message=f"'{name}' is reserved ({', '.join(sorted(RESERVED_NAMES))}); choose another name")
        if not isinstance(obj, dict):
            continue
        kinds = [k for k in obj if k in SCENE_KINDS]
        if len(kinds) != 1:
            listed = f"it has {', '.join(kinds)}" if kinds else "it has none"
            yield _Issue(("scene", name), at_key=True, message=f"a scene object needs exactly one kind ({', '.join(SCENE_KINDS)}); {listed}")
        pose = obj.get("pose")
        if isinstance(pose, dict):
            given = [k for k in ("rpy", "rpy_deg", "quat") if k in pose]
            if len(given) > 1:
                yield _Issue(("scene", name, "pose", given[1]), f"give one orientation, not {' and '.join(given)}", at_key=True)
            quat = pose.get("quat")
            if _is_vec(quat, 4) and abs(float(np.linalg.norm(quat)) - 1.0) > 1e-3:
                yield _Issue(("scene", name, "pose", "quat"), f"quaternion [w, x, y, z] must have unit length, has {np.linalg.norm(quat):.4g}")
        mesh = obj.get("mesh")
        if isinstance(mesh, dict) and isinstance(mesh.get("file"), str):
            path = spec_dir / mesh["file"]
            if not path.is_file():
                yield _Issue(("scene", name, "mesh", "file"), f"mesh file '{mesh['file']}' not found (paths are relative to the spec's folder)")
            else:
                problem = _mesh_problem(path)
                if problem:
                    yield _Issue(("scene", name, "mesh", "file"), problem)


def _mesh_problem(path: Path) -> str | None:
    """Why the mesh file cannot be used as scene geometry, or None."""
    from kpamctl.errors import GeometryError
    from kpamctl.geometry.mesh_pieces import load_mesh

    try:
        load_mesh(path)
    except GeometryError as exc:
        return str(exc)
    return None


def scene_context(data: dict) -> SpecContext:
    """Keypoints and scene objects as terms see them; malformed objects become 'unresolved'."""
    keypoints = data.get("keypoints")
    names = frozenset(k for k in keypoints if isinstance(k, str)) if isinstance(keypoints, list) else frozenset()
    scene: dict[str, SceneKind] = {}
    unresolved: set[str] = set()
    raw = data.get("scene")
    for name, obj in (raw.items() if isinstance(raw, dict) else ()):
        kinds = [k for k in obj if k in SCENE_KINDS] if isinstance(obj, dict) else []
        try:
            kind = SCENE_KINDS[kinds[0]](obj[kinds[0]])
            kind.anchors()
            scene[name] = kind
        except Exception:  # noqa: BLE001 - malformed parameters were reported by the schema pass
            unresolved.add(name)
    category = CATEGORIES.get(c) if isinstance(c := data.get("category"), str) else None
    return SpecContext(
        keypoints=names,
        scene=scene,
        unresolved=frozenset(unresolved),
        category_keypoints=frozenset(category.keypoints) if category else frozenset(),
    )


def _check_terms(data: dict, ctx: SpecContext) -> Iterator[_Issue]:
    for section, role in (("place", "constraints"), ("place", "costs"), ("transfer", "constraints")):
        terms = _get(data, section, role)
        if not isinstance(terms, list):
            continue
        for i, term in enumerate(terms):
            if not isinstance(term, dict) or term.get("type") not in TERM_TYPES:
                continue  # the schema pass reported it
            for problem in TERM_TYPES[term["type"]].check_spec(term, ctx):
                yield _Issue((section, role, i) + problem.where, problem.message)


def _check_clearance_pairs(data: dict, ctx: SpecContext) -> Iterator[_Issue]:
    """``clearance.pairs``: each pair checked as a clearance term's ``between``, and given once."""
    pairs = _get(data, "clearance", "pairs")
    if not isinstance(pairs, list):
        return
    seen: dict[frozenset, int] = {}
    for i, entry in enumerate(pairs):
        pair = entry.get("between") if isinstance(entry, dict) else None
        if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(n, str) for n in pair):
            continue  # the schema pass reported it
        problems = list(pair_problems(pair, ctx))
        for problem in problems:
            yield _Issue(("clearance", "pairs", i) + problem.where, problem.message)
        key = frozenset(pair)
        if not problems and key in seen:
            yield _Issue(("clearance", "pairs", i, "between"),
                         f"the pair {pair[0]}–{pair[1]} is already given a clearance at clearance.pairs[{seen[key]}]")
        seen.setdefault(key, i)


def _check_vectors(data: dict) -> Iterator[_Issue]:
    direction = _get(data, "place", "approach", "direction")
    if _is_vec(direction, 3) and float(np.linalg.norm(direction)) < 1e-9:
        yield _Issue(("place", "approach", "direction"), "must be a non-zero direction")
    lo, hi = _get(data, "workspace", "min"), _get(data, "workspace", "max")
    if _is_vec(lo, 3) and _is_vec(hi, 3):
        for axis, (a, b) in zip("xyz", zip(lo, hi)):
            if a >= b:
                yield _Issue(("workspace", "max"), f"workspace max.{axis} ({b:g}) must be greater than min.{axis} ({a:g})")


def _check_profile(data: dict, spec_dir: Path, doc: YamlDocument) -> Iterator[Diagnostic]:
    ref = _get(data, "trajectory", "profile")
    if not isinstance(ref, str) or not ref:
        return
    path = resolve_profile(ref, spec_dir)
    if path is None:
        names = sorted(bundled_profiles())
        msg = (
            f"solver profile file '{ref}' not found (paths are relative to the spec's folder)"
            if ref.endswith((".yaml", ".yml"))
            else f"unknown solver profile '{ref}'; bundled: {', '.join(names)}{_close(ref, names)}"
        )
        yield doc.diagnostic(("trajectory", "profile"), msg)
        return
    try:
        load_profile(path)
    except SpecError as exc:
        yield from exc.diagnostics


def semantic_diagnostics(doc: YamlDocument, spec_dir: Path) -> list[Diagnostic]:
    """Every semantic problem of a task spec, located."""
    data = doc.data
    if not isinstance(data, dict):
        return []
    issues: list[_Issue] = []
    ctx = scene_context(data)
    for check in (_check_category(data), _check_robot(data, spec_dir), _check_scene(data, spec_dir),
                  _check_terms(data, ctx), _check_clearance_pairs(data, ctx), _check_vectors(data)):
        issues.extend(check)
    out = [doc.diagnostic(i.path, i.message, key=i.at_key) for i in issues]
    out.extend(_check_profile(data, spec_dir, doc))
    return out
