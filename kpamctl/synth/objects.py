"""The object to put in a synthetic scene: a procedural instance, or a user's mesh (+ keypoints).

A user mesh (OBJ/PLY/STL, metres) comes in through :func:`kpamctl.geometry.mesh_intake.intake_mesh`
(repaired into a closed solid; a millimetre or centimetre file is scaled, or ``scale`` is applied),
must then be of a plausible size for the category (:func:`kpamctl.category.size_problem`: a mesh
in the wrong units renders as a speck or fills the scene) and is assumed to be upright in its own
frame (z up). It is placed with its lowest point on the table
and the centre of its x–y bounding box as the placement point (``base_offset``). Its keypoints,
if given, are a JSON object ``{name: [x, y, z]}`` in the mesh file's frame and units (scaled with
the mesh) with names from the category (a subset is allowed). A user mesh has no capped envelope: the mesh itself is used.
"""

from __future__ import annotations

import colorsys
import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.category import CATEGORIES
from kpamctl.errors import GeometryError, InputError
from kpamctl.fileio import read_json
from kpamctl.limits import MAX_COORDINATE_M, MAX_SPEC_BYTES
from kpamctl.synth.instance import DEFAULT_WORLD, make_instance, rgb_triple
from kpamctl.synth.mesh_utils import Mesh
from kpamctl.transforms import translation


@dataclass(frozen=True, eq=False)
class SynthObject:
    """An object to render (object frame, metres).

    ``envelope_source`` is ``"capped"`` for procedural instances (openings capped) and ``"mesh"``
    for user meshes (the envelope is the mesh). ``base_offset`` (4×4) maps the object frame to the
    frame that is placed upright on the table (identity for procedural instances).
    """

    category: str
    seed: int
    params: dict[str, Any]
    mesh: Mesh
    envelope: Mesh
    envelope_source: str
    keypoints: dict[str, np.ndarray]
    color: tuple[float, float, float]
    base_offset: np.ndarray


def procedural_object(category: str, seed: int, world: str = DEFAULT_WORLD) -> SynthObject:
    """The procedural instance of ``category`` made from ``seed`` in the synthetic ``world``
    (recorded in its ``params`` as ``world``)."""
    inst = make_instance(category, seed, world)
    params = {**inst.params, "world": world}
    return SynthObject(
        category, inst.seed, params, inst.mesh, inst.envelope, "capped", inst.keypoints, inst.color, np.eye(4)
    )


def load_keypoints_json(path: str | os.PathLike[str], category: str) -> dict[str, np.ndarray]:
    """Keypoints ``{name: [x, y, z]}`` (metres) from a JSON file; InputError naming the file and
    the problem for a missing file, bad JSON, a name not in ``category`` or a bad value."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such keypoints file")
    data = read_json(p, "keypoints file", MAX_SPEC_BYTES)
    if not isinstance(data, dict):
        raise InputError(f"{p}: keypoints must be a JSON object {{name: [x, y, z]}}, got {type(data).__name__}")
    known = list(CATEGORIES[category].keypoints)
    out: dict[str, np.ndarray] = {}
    for name, value in data.items():
        if name not in known:
            raise InputError(f"{p}: unknown keypoint {name!r} for category {category!r}; known: {known}")
        ok = (
            isinstance(value, list)
            and len(value) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= MAX_COORDINATE_M
                    for v in value)
        )
        if not ok:
            raise InputError(f"{p}: keypoint {name!r} must be [x, y, z] (three finite numbers within "
                             f"±{MAX_COORDINATE_M:g} m), got {value!r}")
        out[name] = np.asarray(value, dtype=np.float64)
    return out


def user_object(
    mesh_path: str | os.PathLike[str],
    category: str,
    seed: int,
    keypoints_json: str | os.PathLike[str] | None = None,
    *,
    scale: float | None = None,
) -> SynthObject:
    """A user's mesh as the scene's object, repaired on the way in (GeometryError if it cannot be
    made a solid or is of a size no object of ``category`` has). ``scale`` multiplies the mesh's
    and the keypoints' coordinates (default: detected from the size, see ``intake_mesh``);
    ``params["repairs"]`` is the intake's one-line report ("" for a clean mesh)."""
    from kpamctl.geometry.mesh_pieces import load_mesh
    from kpamctl.category import object_size, size_problem

    loaded = load_mesh(mesh_path, category=category, scale=scale)
    problem = size_problem(category, object_size(loaded.vertices), smallest=True)
    if problem:
        raise GeometryError(f"{mesh_path}: the mesh {problem}")
    factor = loaded.report.scale if loaded.report is not None else 1.0
    keypoints = load_keypoints_json(keypoints_json, category) if keypoints_json is not None else {}
    keypoints = {name: point * factor for name, point in keypoints.items()}
    v = loaded.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    base = translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    rng = np.random.default_rng([int(seed), 0x75736572])
    color = rgb_triple(colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.15, 0.8), rng.uniform(0.4, 0.9)))
    path = Path(mesh_path).resolve()
    params = {
        "mesh": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "keypoints_json": str(Path(keypoints_json).resolve()) if keypoints_json is not None else None,
        "scale": factor,
        "repairs": loaded.report.line() if loaded.report is not None else "",
    }
    mesh = Mesh(v, loaded.triangles)
    return SynthObject(category, int(seed), params, mesh, mesh, "mesh", keypoints, color, base)
