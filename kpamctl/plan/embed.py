"""What a trajectory file carries so it can be re-checked alone: the spec's text and the object.

The object is stored compactly: category, keypoints, and either its occupancy grid (bit-packed,
base64; with the collision envelope the scene was checked against, when perception gave one) or its
convex pieces' vertices; from an RGBD frame also up to 3000 observed points (for the viewer).
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.voxels import OccupancyGrid, decompose_grid
from kpamctl.limits import MAX_OBJECT_PIECES
from kpamctl.object_model import ObjectModel
from kpamctl.spec.model import TaskSpec


def embed(task: TaskSpec, obj: ObjectModel) -> dict[str, Any]:
    """The ``embedded`` section of a trajectory file."""
    o: dict[str, Any] = {"category": obj.category, "keypoints": {k: np.asarray(v).tolist() for k, v in obj.keypoints.items()}}
    if obj.occupancy is not None:
        o["occupancy"] = _packed(obj.occupancy)
        if obj.envelope is not None and obj.envelope is not obj.occupancy:
            o["envelope"] = _packed(obj.envelope)  # what the scene was checked against (openings capped)
    else:
        o["pieces"] = [p.hull_vertices.tolist() for p in obj.pieces]
    return {"spec_file": str(task.file), "spec_yaml": Path(task.file).read_text(encoding="utf-8"), "object": o}


def embedded_object(data: dict[str, Any], source: str | Path = "trajectory") -> ObjectModel:
    """The object model back from an ``embedded.object`` section that
    :func:`kpamctl.plan.trajectory.load_trajectory` validated. InputError (exit 3), naming
    ``source`` (the trajectory's file) and the field, when its geometry is unusable."""
    from kpamctl.errors import GeometryError, InputError

    keypoints = {k: np.asarray(v, dtype=float) for k, v in data["keypoints"].items()}
    try:
        if "occupancy" in data:
            grid = _unpacked(data["occupancy"])
            envelope = _unpacked(data["envelope"]) if "envelope" in data else None
            pieces = _exact_cover(grid, source)
            return ObjectModel(data["category"], keypoints, pieces, occupancy=grid, source="embedded", envelope=envelope)
        pieces = [ConvexPiece(np.asarray(v, float), name=f"piece{i}") for i, v in enumerate(data["pieces"])]
    except GeometryError as exc:
        raise InputError(f"{source}: $.embedded.object: {exc}") from None
    return ObjectModel(data["category"], keypoints, pieces, source="embedded")


def _exact_cover(grid: OccupancyGrid, source: str | Path) -> list[ConvexPiece]:
    """The exact box cover of an embedded grid (as :func:`kpamctl.geometry.voxels.exact_pieces`),
    of at most MAX_OBJECT_PIECES boxes: a cover far past it is abandoned early. InputError past it."""
    from kpamctl.errors import GeometryError, InputError

    try:
        return decompose_grid(grid, MAX_OBJECT_PIECES, 0.0).pieces
    except GeometryError:
        raise InputError(f"{source}: $.embedded.object.occupancy: its exact cover needs more than {MAX_OBJECT_PIECES} box "
                         "pieces (kpamctl.limits.MAX_OBJECT_PIECES); is the grid noisy, with scattered voxels?") from None


MAX_OBSERVED_POINTS = 3000
"""At most this many observed points travel in a trajectory file (for the viewer)."""


def spec_for(traj, traj_path: str | Path = "trajectory", spec_path: str | Path | None = None) -> TaskSpec:
    """The spec to judge or show a trajectory with: ``spec_path``, else the trajectory's embedded
    copy, else the file it names (relative to ``traj_path`` when not found as given). SpecError /
    InputError (exit 3) when there is none or it is invalid."""
    from kpamctl.errors import InputError, SpecError
    from kpamctl.spec.model import build_task
    from kpamctl.spec.validate import load_task, validate_spec_text

    if spec_path is not None:
        return load_task(spec_path)
    emb = traj.embedded or {}
    if emb.get("spec_yaml"):
        file = Path(emb.get("spec_file") or traj.spec or "embedded.yaml")
        result = validate_spec_text(emb["spec_yaml"], f"{traj_path} (embedded spec)", file.parent)
        if not result.ok:
            raise SpecError(result.diagnostics)
        assert result.document is not None
        return build_task(result.document.data, file)
    if not traj.spec:
        raise InputError(f"{traj_path}: the trajectory names no spec; pass --spec SPEC")
    return _named_spec(Path(traj.spec), traj_path)


SPEC_SUFFIXES = (".yaml", ".yml")
"""What the spec a trajectory names (its ``spec`` field) must end with: it is read only as a YAML task spec."""


def _named_spec(path: Path, traj_path: str | Path) -> TaskSpec:
    """The spec file a trajectory's ``spec`` field names (relative to the trajectory's folder when
    not found as given). It must be a .yaml/.yml file that reads as a YAML mapping; when it does
    not, the error gives its name and line:column only, never its text (a trajectory may name any
    file). A YAML spec with problems reports them as ``kpamctl validate`` does."""
    from kpamctl.errors import Diagnostic, InputError, SpecError
    from kpamctl.spec.validate import load_task
    from kpamctl.spec.yamldoc import load_yaml

    if path.suffix.lower() not in SPEC_SUFFIXES:
        raise InputError(f"{traj_path}: $.spec: '{path}' is not a .yaml/.yml file; the spec a trajectory names is a "
                         "YAML task spec (or pass --spec SPEC)")
    if not path.is_absolute() and not path.exists():
        path = Path(traj_path).parent / path
    if not path.is_file():
        raise InputError(f"{traj_path}: $.spec: the spec file '{path}' is not found; pass --spec SPEC")
    try:
        load_yaml(path)
    except SpecError as exc:
        first = exc.diagnostics[0]
        raise SpecError([Diagnostic(first.file, first.line, first.column, first.path,
                                    f"not a YAML task spec (the trajectory {traj_path} names it in $.spec; "
                                    "`kpamctl validate` on it says why); pass --spec SPEC")]) from None
    return load_task(path)


def add_observed_points(embedded: dict[str, Any], points: np.ndarray, max_points: int = MAX_OBSERVED_POINTS) -> None:
    """Put the frame's observed object points (N×3, world, m) into ``embedded.object`` as
    ``observed_points``: an evenly spread subset of at most ``max_points``, rounded to 0.1 mm."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).round().astype(int)]
    embedded.setdefault("object", {})["observed_points"] = np.round(pts, 4).tolist()


def _packed(grid: OccupancyGrid) -> dict[str, Any]:
    occ = grid.occupancy.astype(bool)
    return {
        "shape": list(occ.shape),
        "origin": grid.origin.tolist(),
        "voxel_size": grid.voxel_size,
        "bits": base64.b64encode(np.packbits(occ.ravel()).tobytes()).decode("ascii"),
    }


def _unpacked(g: dict[str, Any]) -> OccupancyGrid:
    """The grid of a :func:`_packed` section (validated by kpamctl.plan.trajectory: bits fill the shape)."""
    shape = tuple(int(s) for s in g["shape"])
    bits = np.unpackbits(np.frombuffer(base64.b64decode(g["bits"]), dtype=np.uint8))[:int(np.prod(shape))]
    return OccupancyGrid(bits.reshape(shape).astype(bool), np.asarray(g["origin"], float), float(g["voxel_size"]))
