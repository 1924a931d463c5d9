"""Triangle meshes (OBJ / PLY / STL, metres) → repaired (:mod:`kpamctl.geometry.mesh_intake`) → convex
pieces, cached on disk.

Methods (all give pieces in the mesh's own frame, metres):

- ``"coacd"``: approximate convex decomposition with CoACD. Follows concave shapes closely but takes
  seconds to tens of seconds (~13 s on a mug): meant for static scene meshes, decomposed once.
- ``"voxels"``: voxelise the solid conservatively and cover it with boxes
  (:func:`kpamctl.geometry.voxels.decompose_grid`); tens of milliseconds, for objects where speed
  matters. Every point of the solid lies inside the pieces.
- ``"hull"``: the single convex hull of the vertices; fastest and coarsest (fills every concavity).

Results are cached under :func:`default_cache_dir` by the SHA-256 of the file bytes and the
parameters, written atomically (temporary file + rename), so a file is decomposed once.

CoACD is imported lazily and only after open3d: importing ``coacd`` first breaks open3d.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.mesh_intake import IntakeReport, intake_mesh
from kpamctl.geometry.o3d_tensor import o3d_tensor
from kpamctl.geometry.voxels import (
    DEFAULT_MAX_INFLATION_VOXELS,
    DEFAULT_MAX_PIECES,
    OccupancyGrid,
    decompose_grid,
)

Method = Literal["coacd", "voxels", "hull"]
METHODS: tuple[str, ...] = ("coacd", "voxels", "hull")
#: Bump when the decomposition or the cache layout changes; old entries are then ignored.
CACHE_FORMAT = "kpamctl-pieces-1"
class TriangleMesh(NamedTuple):
    """A closed manifold triangle mesh: ``vertices`` (V×3, metres), ``triangles`` (T×3 int), the
    file it came from and the :class:`IntakeReport` of the repairs made on the way in."""

    vertices: np.ndarray
    triangles: np.ndarray
    path: Path
    report: IntakeReport | None = None


class MeshPieces(NamedTuple):
    """Result of :func:`mesh_to_pieces`: the pieces, how they were made, the cache entry used."""

    pieces: list[ConvexPiece]
    method: str
    cache_hit: bool
    cache_path: Path | None


def default_cache_dir() -> Path:
    """``$KPAMCTL_CACHE/pieces`` if ``KPAMCTL_CACHE`` is set, else ``~/.cache/kpamctl/pieces``."""
    root = os.environ.get("KPAMCTL_CACHE")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "kpamctl"
    return base / "pieces"


def load_mesh(
    path: str | os.PathLike[str],
    max_extent_m: float = 10.0,
    *,
    category: str | None = None,
    scale: float | None = None,
) -> TriangleMesh:
    """Read a triangle mesh (metres) through :func:`kpamctl.geometry.mesh_intake.intake_mesh`,
    which repairs it into a closed manifold solid; ``report`` says what was repaired.

    Raises :class:`GeometryError`, naming the file, when it is missing, not OBJ/PLY/STL, empty,
    has non-finite vertices, encloses no volume (e.g. a lone open sheet), or is larger than
    ``max_extent_m`` metres (likely millimetres). ``category`` enables unit detection and ``scale``
    overrides it (see ``intake_mesh``).
    """
    result = intake_mesh(path, category=category, scale=scale, max_extent_m=max_extent_m)
    return TriangleMesh(result.vertices, result.triangles, Path(path), result.report)


def voxelize_mesh(mesh: TriangleMesh, resolution: int = 32) -> OccupancyGrid:
    """A conservative ``resolution``³ occupancy grid of the solid bounded by ``mesh``.

    A voxel is occupied when its centre is inside the mesh or the surface passes within half a
    voxel diagonal of its centre, so every point of the solid lies in an occupied voxel. The grid
    is cubic, centred on the mesh, with one voxel of margin on the longest side.
    """
    import open3d as o3d

    if resolution < 3:
        raise GeometryError(f"voxel resolution must be at least 3, got {resolution}")
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    h = float((hi - lo).max()) / (resolution - 2)
    origin = (lo + hi) / 2.0 - h * resolution / 2.0
    axes = [o + (np.arange(resolution) + 0.5) * h for o in origin]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d_tensor(mesh.vertices.astype(np.float32)),
        o3d_tensor(mesh.triangles.astype(np.uint32)),
    )
    query = o3d_tensor(centres.astype(np.float32))
    inside = scene.compute_occupancy(query).numpy() > 0.5
    # float32 queries: widen the surface band by a hair so rounding never drops a voxel.
    near = scene.compute_distance(query).numpy() <= h * (np.sqrt(3.0) / 2.0) * (1 + 1e-5)
    occ = (inside | near).reshape((resolution,) * 3)
    return OccupancyGrid(occ, origin, h)


def mesh_to_pieces(
    path: str | os.PathLike[str],
    method: Method = "coacd",
    *,
    max_pieces: int = DEFAULT_MAX_PIECES,
    coacd_threshold: float = 0.05,
    voxel_resolution: int = 32,
    max_inflation_voxels: float = DEFAULT_MAX_INFLATION_VOXELS,
    cache_dir: str | os.PathLike[str] | None = None,
    use_cache: bool = True,
) -> MeshPieces:
    """Convex pieces (metres, mesh frame) of the closed mesh at ``path``, cached on disk.

    ``method`` is ``"coacd"`` (``coacd_threshold``: CoACD's concavity threshold, ``max_pieces``:
    its hull limit), ``"voxels"`` (``voxel_resolution``³ grid; ``max_pieces`` and
    ``max_inflation_voxels`` as in :func:`decompose_grid`) or ``"hull"``. ``cache_dir`` defaults to
    :func:`default_cache_dir`; ``use_cache=False`` neither reads nor writes it.
    """
    if method not in METHODS:
        raise GeometryError(f"unknown decomposition method {method!r}; use one of {METHODS}")
    p = Path(path)
    if not p.is_file():
        raise GeometryError(f"{p}: no such mesh file")
    params: dict[str, object] = {"method": method, "suffix": p.suffix.lower()}
    if method == "coacd":
        params |= {"max_pieces": int(max_pieces), "threshold": float(coacd_threshold)}
    elif method == "voxels":
        params |= {
            "max_pieces": int(max_pieces),
            "resolution": int(voxel_resolution),
            "max_inflation_voxels": float(max_inflation_voxels),
        }
    entry: Path | None = None
    if use_cache:
        entry = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        entry = entry / f"{_cache_key(p.read_bytes(), params)}.npz"
        cached = _read_cache(entry)
        if cached is not None:
            return MeshPieces(cached, method, True, entry)

    mesh = load_mesh(p)
    if method == "hull":
        pieces = [ConvexPiece(ConvexPiece(mesh.vertices).hull_vertices, name="hull")]
    elif method == "voxels":
        grid = voxelize_mesh(mesh, voxel_resolution)
        pieces = decompose_grid(grid, max_pieces, max_inflation_voxels).pieces
    else:
        pieces = _coacd_pieces(mesh, coacd_threshold, max_pieces)
    if entry is not None:
        _write_cache(entry, pieces, params)
    return MeshPieces(pieces, method, False, entry)


def _coacd_pieces(mesh: TriangleMesh, threshold: float, max_pieces: int) -> list[ConvexPiece]:
    """CoACD decomposition; slivers CoACD returns flat (zero volume) are dropped."""
    import open3d  # noqa: F401  # must be imported before coacd (see module docstring)

    try:
        import coacd
    except ImportError:
        raise GeometryError(
            f"{mesh.path}: method 'coacd' needs the coacd package (pip install coacd); "
            "use method='voxels' or 'hull' instead"
        ) from None
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(mesh.vertices, mesh.triangles),
        threshold=threshold,
        max_convex_hull=max_pieces if max_pieces > 0 else -1,
        seed=0,
    )
    pieces: list[ConvexPiece] = []
    for verts, _faces in parts:
        try:
            piece = ConvexPiece(np.asarray(verts, dtype=np.float64))
        except GeometryError:
            continue
        pieces.append(ConvexPiece(piece.hull_vertices, name=f"coacd{len(pieces)}"))
    if not pieces:
        raise GeometryError(f"{mesh.path}: CoACD returned no solid pieces")
    return pieces


def _cache_key(data: bytes, params: dict[str, object]) -> str:
    """SHA-256 of the cache format, the parameters and the file bytes."""
    h = hashlib.sha256()
    h.update(CACHE_FORMAT.encode())
    h.update(json.dumps(params, sort_keys=True).encode())
    h.update(data)
    return h.hexdigest()


def _read_cache(entry: Path) -> list[ConvexPiece] | None:
    """Pieces stored at ``entry``, or ``None`` when missing or unreadable (then recomputed)."""
    if not entry.is_file():
        return None
    try:
        with np.load(entry, allow_pickle=False) as data:
            if str(data["format"]) != CACHE_FORMAT:
                return None
            vertices, counts, names = data["vertices"], data["counts"], data["names"]
            splits = np.cumsum(counts)[:-1]
            return [ConvexPiece(v, str(n)) for v, n in zip(np.split(vertices, splits), names)]
    except (OSError, ValueError, KeyError, GeometryError):
        return None


def _write_cache(entry: Path, pieces: list[ConvexPiece], params: dict[str, object]) -> None:
    """Store ``pieces`` at ``entry`` atomically; a cache that cannot be written only warns."""
    tmp: str | None = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=entry.parent, prefix=".tmp-", suffix=".npz")
        with os.fdopen(fd, "wb") as f:
            np.savez(
                f,
                format=np.array(CACHE_FORMAT),
                params=np.array(json.dumps(params, sort_keys=True)),
                vertices=np.concatenate([pc.vertices for pc in pieces] + [np.zeros((0, 3))]),
                counts=np.array([len(pc.vertices) for pc in pieces], dtype=np.int64),
                names=np.array([pc.name for pc in pieces]),
            )
        os.replace(tmp, entry)
        tmp = None
    except OSError as exc:
        warnings.warn(f"could not write piece cache {entry}: {exc}", stacklevel=3)
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
