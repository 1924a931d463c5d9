"""The one door every user mesh comes in through: read, repair into a closed solid, report.

Scanned and exported meshes are rarely clean solids: STL files repeat every corner, exporters
leave zero-area and doubled triangles, scans have holes, floating specks and fins, and parts are
often modelled as separate overlapping shells. :func:`intake_mesh` turns such a file into a
watertight, edge- and vertex-manifold triangle mesh (metres) with positive volume, and says what it
changed (:class:`IntakeReport`); it refuses (:class:`~kpamctl.errors.GeometryError`, exit 3, naming
the file) only what encloses no volume at all, e.g. a lone open sheet.

Steps, in order (the thresholds are module constants, documented in docs/meshes.md):

1. read OBJ/PLY/STL with open3d (file checks as before: missing, empty, format, PLY header); an
   OBJ file with faces of four or more corners (quads, n-gons: open3d drops them) is read with
   trimesh, which triangulates them;
2. weld duplicate vertices, drop degenerate (zero-area) and duplicate faces (trimesh);
3. split into edge-connected components (an edge shared by three or more faces, or a vertex
   where two surfaces touch, separates components) and drop *debris*: components whose area is
   under DEBRIS_AREA_FRACTION of the largest one's;
4. units: with a category and no explicit scale, a mesh of implausible size that is plausible at
   ×0.001 (millimetres) or ×0.01 (centimetres) is scaled;
5. close holes up to HOLE_RADIUS_FRACTION of the object's size (open3d's ``fill_holes``), then make
   the winding consistent and the normals point outwards (trimesh ``fix_normals``);
6. closed components become manifold3d solids and overlapping ones are united into one;
7. if any component is still not a closed manifold, the whole mesh is remeshed as a solid: the
   signed distance to it (inside where a majority of ray-parity votes and the generalised winding
   number > 1/2 agree, so holes and open sheets do not flip it; inside the components that are
   closed manifolds in any case, so an open part buried in a closed one cannot carve it) is sampled on a grid of pitch REMESH_CELLS⁻¹ × the object's size and its
   zero level set is extracted by manifold3d (marching tetrahedra, manifold by construction);
8. the surface moved is measured: distances between points sampled on the kept input surface and
   on the output, both ways (max ≈ symmetric Hausdorff, and mean), in metres.

Reading is in :mod:`kpamctl.geometry.mesh_read`, making parts one solid (manifold, union, remesh,
last check) in :mod:`kpamctl.geometry.mesh_solid`; this module runs the steps and reports.

Libraries: trimesh (welding, face filters, components, normals, sampling), open3d (reading, hole
filling, ray-cast signed distance), libigl (generalised winding number) and manifold3d (manifold
solids, unions, level-set remeshing).

Why one module: the one door for user meshes: each repair step reads the previous one's result and
adds to one report, which is what the module is for.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, cast

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.mesh_read import MESH_SUFFIXES, PLY_HEADER_BYTES, _read  # noqa: F401  (the constants re-exported)
from kpamctl.geometry.mesh_solid import (  # noqa: F401  (the remesh constants re-exported)
    REMESH_MIN_THICKNESS, REMESH_RAY_VOTES, REMESH_SIMPLIFY_FRACTION, _check_solid, _manifold, _remesh, _unite,
)
from kpamctl.geometry.o3d_tensor import o3d_tensor

DEBRIS_AREA_FRACTION = 0.01
"""A component with less surface area than this fraction of the largest component's is debris and
dropped (scan floaters and stray triangles are ≪ 1 %; a mug's handle is 10–20 % of its body)."""
HOLE_RADIUS_FRACTION = 0.15
"""Holes up to this fraction of the object's size (largest bounding-box side) in radius are closed
by triangulating their boundary (15 mm on a 10 cm mug: scan gaps and missing triangles, not the
mouth of an open-topped shell, which the remesh closes instead)."""
REMESH_CELLS = 50
"""A remesh samples the signed distance at a pitch of the object's size / this (2 mm on a 10 cm
mug, 6 mm on a 30 cm shoe): detail finer than a pitch is lost. The level set calls back into
Python per grid point (2·(cells + 5)³ calls), so a remesh takes about 1 s at 50 and 6 s at 80."""
REMESH_MIN_PITCH_M = 0.0005
"""Metres: the finest remesh pitch (a grid over a small object need not be finer than 0.5 mm)."""
MOVED_SAMPLES = 20_000
"""Points sampled on each surface to measure how far the surface moved."""
UNIT_SCALES: tuple[tuple[float, str], ...] = ((0.001, "millimetres"), (0.01, "centimetres"))
"""Scales tried when a mesh's size is implausible for its category, with the units they mean."""


@dataclass(frozen=True)
class IntakeReport:
    """What :func:`intake_mesh` changed. Counts are of the file's elements; lengths are metres
    (after scaling). ``remesh_pitch_m`` is None when the mesh was not remeshed; ``scale`` is the
    factor applied to the file's coordinates and ``scale_reason`` why ("" when 1 and not given)."""

    path: Path
    merged_vertices: int = 0
    degenerate_faces: int = 0
    duplicate_faces: int = 0
    debris_components: int = 0
    debris_faces: int = 0
    non_manifold_edges: int = 0
    non_manifold_vertices: int = 0
    flipped_faces: int = 0
    holes_closed: int = 0
    parts_united: int = 0
    remesh_pitch_m: float | None = None
    scale: float = 1.0
    scale_reason: str = ""
    moved_max_m: float = 0.0
    moved_mean_m: float = 0.0

    @property
    def repaired(self) -> bool:
        """True when anything was changed (then :meth:`line` is worth printing)."""
        counts = (self.merged_vertices, self.degenerate_faces, self.duplicate_faces, self.debris_components,
                  self.non_manifold_edges, self.non_manifold_vertices, self.flipped_faces, self.holes_closed,
                  self.parts_united)
        return any(counts) or self.remesh_pitch_m is not None or bool(self.scale_reason)

    def line(self) -> str:
        """One line for a person, e.g. ``repaired cup.obj: merged 12 duplicate vertices, …;
        surface moved ≤ 0.8 mm (mean 0.1 mm)``; "" when nothing was repaired."""
        if not self.repaired:
            return ""

        def n(count: int, one: str, many: str | None = None) -> str:
            return f"{count} {one if count == 1 else (many or one + 's')}"

        parts: list[str] = [f"{self.scale_reason}: scaled by {self.scale:g}"] if self.scale_reason else []
        counted = ((self.merged_vertices, "merged {}", "duplicate vertex", "duplicate vertices"),
                   (self.degenerate_faces, "dropped {}", "degenerate face", None),
                   (self.duplicate_faces, "dropped {}", "duplicate face", None),
                   (self.debris_components, "dropped {} (" + n(self.debris_faces, "face") + ")", "debris component", None),
                   (self.non_manifold_edges, "removed {}", "non-manifold edge", None),
                   (self.non_manifold_vertices, "removed {}", "non-manifold vertex", "non-manifold vertices"),
                   (self.flipped_faces, "flipped {} to consistent outward winding", "face", None),
                   (self.holes_closed, "closed {}", "hole", None))
        parts += [what.format(n(count, one, many)) for count, what, one, many in counted if count]
        if self.parts_united:
            parts.append(f"united {self.parts_united} overlapping parts into one solid")
        if self.remesh_pitch_m is not None:
            parts.append(f"remeshed as a solid at {self.remesh_pitch_m * 1e3:.2g} mm")
        text = f"repaired {self.path.name}: " + ", ".join(parts)
        if self.moved_max_m > 0.0 or self.remesh_pitch_m is not None or self.holes_closed:
            text += f"; surface moved ≤ {self.moved_max_m * 1e3:.2g} mm (mean {self.moved_mean_m * 1e3:.2g} mm)"
        return text


class IntakeResult(NamedTuple):
    """A repaired closed solid: ``vertices`` (V×3 float64, metres), ``triangles`` (T×3 int64,
    outward winding) and the :class:`IntakeReport` of what was done."""

    vertices: np.ndarray
    triangles: np.ndarray
    report: IntakeReport


def intake_mesh(
    path: str | os.PathLike[str],
    *,
    category: str | None = None,
    scale: float | None = None,
    max_extent_m: float = 10.0,
) -> IntakeResult:
    """Read the mesh file at ``path`` and repair it into a closed manifold solid (see the module
    docstring for the steps). ``scale`` multiplies the file's coordinates (overrides unit
    detection); without it and with a ``category``, millimetre and centimetre files are detected
    by size. Raises GeometryError naming the file when it cannot be read, encloses no volume, or is
    larger than ``max_extent_m`` metres after scaling."""
    import trimesh

    p = Path(path)
    vertices, triangles = _read(p)
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise GeometryError(f"{p}: scale must be a positive finite number, got {scale!r}")
    counts: dict[str, int] = {}
    mesh = trimesh.Trimesh(vertices, triangles, process=False, validate=False)
    referenced = len(np.unique(mesh.faces))
    mesh.merge_vertices()
    counts["merged_vertices"] = referenced - len(np.unique(mesh.faces))
    keep = mesh.nondegenerate_faces()
    counts["degenerate_faces"] = int((~keep).sum())
    mesh.update_faces(keep)
    keep = mesh.unique_faces()
    counts["duplicate_faces"] = int((~keep).sum())
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise GeometryError(f"{p}: mesh has only degenerate triangles")
    counts["non_manifold_edges"] = _non_manifold_edges(mesh.faces)
    counts["non_manifold_vertices"] = _non_manifold_vertices(mesh.vertices, mesh.faces)

    parts = _components(mesh)
    areas = np.array([part.area for part in parts])
    debris = areas < DEBRIS_AREA_FRACTION * areas.max()
    counts["debris_components"] = int(debris.sum())
    counts["debris_faces"] = int(sum(len(part.faces) for part, d in zip(parts, debris) if d))
    parts = [part for part, d in zip(parts, debris) if not d]

    kept = cast("trimesh.Trimesh", trimesh.util.concatenate(parts))  # meshes in, a mesh out
    factor, reason = _scale(p, kept.vertices, category, scale)
    if factor != 1.0:
        for part in parts:
            part.apply_scale(factor)
        kept = cast("trimesh.Trimesh", trimesh.util.concatenate(parts))
    size = float(np.ptp(kept.vertices, axis=0).max())
    if size <= 0.0:
        raise GeometryError(f"{p}: mesh has zero extent")
    if size > max_extent_m:
        raise GeometryError(f"{p}: mesh is {size:.4g} m across, over {max_extent_m} m; units look like "
                            "millimetres (meshes must be in metres)")

    holes_closed, flipped, solids, open_parts = 0, 0, [], 0
    for part in parts:
        closed, n_closed, n_flipped = _close_and_orient(part, HOLE_RADIUS_FRACTION * size)
        holes_closed += n_closed
        flipped += n_flipped
        solid = _manifold(closed)
        if solid is None:
            open_parts += 1
        else:
            solids.append((closed, solid))

    united, pitch = 0, None
    if open_parts == 0 and len(solids) == 1:
        out_v, out_f = solids[0][0].vertices, solids[0][0].faces
    elif open_parts == 0:
        out_v, out_f, united = _unite(p, [s for _, s in solids])
    else:
        pitch = max(size / REMESH_CELLS, REMESH_MIN_PITCH_M)
        out_v, out_f = _remesh(p, kept, pitch, [closed for closed, _ in solids])
    out_v = np.array(out_v, dtype=np.float64)  # own, writable copies (trimesh caches are read-only)
    out_f = np.array(out_f, dtype=np.int64)
    _check_solid(p, out_v, out_f)

    report = IntakeReport(p, **counts, flipped_faces=flipped, holes_closed=holes_closed, parts_united=united,
                          remesh_pitch_m=pitch, scale=factor, scale_reason=reason)
    if report.repaired and (report.remesh_pitch_m is not None or any(
            getattr(report, k) for k in ("holes_closed", "parts_united", "non_manifold_edges", "debris_components",
                                         "degenerate_faces", "non_manifold_vertices"))):
        moved = surface_moved(kept.vertices, kept.faces, out_v, out_f)
        report = _with(report, moved_max_m=moved[0], moved_mean_m=moved[1])
    return IntakeResult(out_v, out_f, report)


def surface_moved(v_in: np.ndarray, f_in: np.ndarray, v_out: np.ndarray, f_out: np.ndarray,
                  samples: int = MOVED_SAMPLES) -> tuple[float, float]:
    """Metres: (max, mean) of the distances from points sampled on each surface to the other
    (the max approximates the symmetric Hausdorff distance); sampling is seeded, so repeatable."""
    import trimesh

    dists = []
    for (va, fa), (vb, fb) in (((v_in, f_in), (v_out, f_out)), ((v_out, f_out), (v_in, f_in))):
        points, _ = trimesh.sample.sample_surface(trimesh.Trimesh(va, fa, process=False), samples, seed=0)
        dists.append(_distance_to(vb, fb, points))
    d = np.concatenate(dists)
    return float(d.max()), float(d.mean())


def _components(mesh) -> list:
    """The mesh's edge-connected components (an edge of three or more faces connects none of
    them), unrepaired (trimesh's ``split`` would fill triangular holes without saying so)."""
    import trimesh

    groups = trimesh.graph.connected_components(mesh.face_adjacency, nodes=np.arange(len(mesh.faces)), min_len=1)
    return mesh.submesh(groups, only_watertight=False, repair=False, append=False)


def _non_manifold_edges(faces: np.ndarray) -> int:
    """Edges shared by more than two faces."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, n = np.unique(edges, axis=0, return_counts=True)
    return int((n > 2).sum())


def _non_manifold_vertices(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Vertices whose faces do not form one fan (open3d's test), e.g. two cones touching at a tip."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(vertices, dtype=np.float64)),
                                     o3d.utility.Vector3iVector(np.array(faces, dtype=np.int32)))
    return len(mesh.get_non_manifold_vertices())


def _scale(p: Path, vertices: np.ndarray, category: str | None, scale: float | None) -> tuple[float, str]:
    """The factor to apply to the file's coordinates and why: ``scale`` if given; else, with a
    category, the first of UNIT_SCALES (the one whose size is nearest the category's typical size
    when several fit) that makes an implausibly sized mesh plausible; else 1."""
    if scale is not None:
        return float(scale), ("" if scale == 1.0 else "scale given")
    if category is None:
        return 1.0, ""
    from kpamctl.category import CATEGORIES
    from kpamctl.category import object_size, size_problem

    size = object_size(vertices)
    if size <= 0.0 or not size_problem(category, size, smallest=True):
        return 1.0, ""
    lo, hi = CATEGORIES[category].extent_m
    typical = math.sqrt(lo * hi)
    fits = [(abs(math.log(size * s / typical)), s, units) for s, units in UNIT_SCALES
            if not size_problem(category, size * s, smallest=True)]
    if not fits:
        return 1.0, ""
    _, s, units = min(fits)
    return s, f"units look like {units}"


def _boundary_loops(faces: np.ndarray) -> int:
    """Closed loops of boundary edges (edges of exactly one face): the holes of a surface."""
    import trimesh

    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    boundary = edges[trimesh.grouping.group_rows(edges, require_count=1)]
    if len(boundary) == 0:
        return 0
    return len(trimesh.graph.connected_components(boundary, min_len=1))


def _close_and_orient(part, hole_radius_m: float):
    """``part`` with holes up to ``hole_radius_m`` closed (open3d) and outward, consistent winding
    (trimesh); also the number of holes closed and of the part's own faces flipped."""
    import open3d as o3d
    import trimesh

    holes = _boundary_loops(part.faces)
    faces0 = np.asarray(part.faces)
    if holes:
        # a hole of three or four edges, whatever its size, takes one or two flat triangles (trimesh);
        # longer loops up to hole_radius_m are triangulated by open3d (VTK's hole filler)
        part = part.copy()
        trimesh.repair.fill_holes(part)
    if _boundary_loops(part.faces):
        tm = o3d.t.geometry.TriangleMesh()
        tm.vertex.positions = o3d_tensor(np.asarray(part.vertices, dtype=np.float64))
        tm.triangle.indices = o3d_tensor(np.asarray(part.faces, dtype=np.int64))
        filled = tm.fill_holes(hole_radius_m)
        v = filled.vertex.positions.numpy().astype(np.float64)
        f = filled.triangle.indices.numpy().astype(np.int64)
        if len(v) >= len(part.vertices) and np.array_equal(v[: len(part.vertices)], np.asarray(part.vertices)):
            part = trimesh.Trimesh(v, f, process=False, validate=False)
        # else: the filler moved vertices; keep the open part (the remesh will close it)
    closed = part.copy()
    trimesh.repair.fix_normals(closed, multibody=False)
    return closed, holes - _boundary_loops(closed.faces), _flipped(faces0, np.asarray(closed.faces))


def _flipped(before: np.ndarray, after: np.ndarray) -> int:
    """How many faces of ``before`` appear in ``after`` with the opposite orientation."""

    def oriented(f: np.ndarray) -> np.ndarray:
        # rotate each face so its smallest index comes first: equal rows ⇔ same orientation
        k = np.argmin(f, axis=1)
        idx = (k[:, None] + np.arange(3)) % 3
        return np.take_along_axis(f, idx, axis=1)

    a, b = oriented(before), oriented(after)
    same = {tuple(r) for r in b.tolist()}
    present = {tuple(sorted(r)) for r in b.tolist()}
    return sum(1 for r in a.tolist() if tuple(r) not in same and tuple(sorted(r)) in present)


def _distance_to(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Metres: the distance from each point to the nearest triangle of the mesh (open3d)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d_tensor(np.asarray(vertices, dtype=np.float32)),
                        o3d_tensor(np.asarray(faces, dtype=np.uint32)))
    return scene.compute_distance(o3d_tensor(np.asarray(points, dtype=np.float32))).numpy().astype(np.float64)


def _with(report: IntakeReport, **changes) -> IntakeReport:
    """A copy of ``report`` with ``changes``."""
    from dataclasses import replace

    return replace(report, **changes)