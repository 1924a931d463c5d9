"""Reading a user mesh file, unrepaired (step 1 of :mod:`kpamctl.geometry.mesh_intake`): the file
checks (missing, empty, format), the PLY header's plausibility (:func:`_ply_header_problem`: a
header may not declare more than the file can hold), and the vertices and triangles read by open3d,
finite. ``_read`` is private to the mesh intake by convention."""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np

from kpamctl.errors import GeometryError

MESH_SUFFIXES: tuple[str, ...] = (".obj", ".ply", ".stl")
#: Bytes of a PLY file searched for its ``end_header`` line.
PLY_HEADER_BYTES = 1 << 16
#: Bytes of one value of each PLY property type in a binary file.
_PLY_TYPE_BYTES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8,
}


def _read(p: Path) -> tuple[np.ndarray, np.ndarray]:
    """The file's vertices (float64) and triangles (int64), unrepaired; GeometryError naming the
    file when it is missing, of another format, empty, unreadable or has non-finite vertices."""
    import open3d as o3d

    if not p.is_file():
        raise GeometryError(f"{p}: no such mesh file")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise GeometryError(f"{p}: unsupported mesh format {p.suffix!r}; use {MESH_SUFFIXES}")
    if p.stat().st_size == 0:
        raise GeometryError(f"{p}: empty file")
    if p.suffix.lower() == ".ply":
        problem = _ply_header_problem(p)
        if problem:
            raise GeometryError(f"{p}: {problem}")
    if p.suffix.lower() == ".obj" and _obj_has_polygons(p):
        vertices, triangles = _read_obj_polygons(p)
    else:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            mesh = o3d.io.read_triangle_mesh(p)
        vertices = np.asarray(mesh.vertices, dtype=np.float64).copy()
        triangles = np.asarray(mesh.triangles, dtype=np.int64).copy()
    if len(triangles) == 0 or len(vertices) == 0:
        raise GeometryError(f"{p}: mesh has no triangles (unreadable or empty)")
    if not np.isfinite(vertices).all():
        raise GeometryError(f"{p}: mesh vertices contain NaN or infinity")
    return vertices, triangles


def _obj_has_polygons(path: Path) -> bool:
    """Whether the OBJ file has a face of four or more corners (open3d's reader drops those
    silently: a mesh modelled in quads would lose most of its surface)."""
    with path.open("rb") as f:
        return any(line.startswith(b"f ") and len(line.split()) > 4 for line in f)


def _read_obj_polygons(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """An OBJ file with polygon faces, each triangulated (trimesh's reader, nothing merged yet);
    GeometryError naming the file when it cannot be parsed."""
    import trimesh

    try:
        mesh = cast("trimesh.Trimesh", trimesh.load(str(path), file_type="obj", force="mesh", process=False))  # force="mesh"
    except Exception as exc:  # noqa: BLE001 - any parser failure is this file's problem
        raise GeometryError(f"{path}: cannot read the OBJ file: {exc}") from None
    return np.asarray(mesh.vertices, dtype=np.float64).copy(), np.asarray(mesh.faces, dtype=np.int64).copy()


def _ply_header_problem(path: Path) -> str | None:
    """Why the PLY file's header cannot be true, or None: it declares more elements than the bytes
    after it can hold (a reader allocates what the header declares: a 200-byte file declaring 10⁹
    vertices takes 24 GB), or it does not end within PLY_HEADER_BYTES, or a line is malformed."""
    with open(path, "rb") as fh:
        head = fh.read(PLY_HEADER_BYTES)
    if not head.startswith(b"ply"):
        return None  # not PLY at all: the reader finds no triangles in it
    end = head.find(b"end_header")
    if end < 0:
        return f"PLY header has no 'end_header' line in its first {PLY_HEADER_BYTES} bytes"
    body = path.stat().st_size - (head.find(b"\n", end) + 1 if head.find(b"\n", end) >= 0 else len(head))
    binary, need = False, 0
    elements: list[list[Any]] = []  # [name, count, bytes per element]
    for raw in head[:end].decode("latin-1").splitlines():
        words = raw.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                binary = words[1] != "ascii"
            elif words[0] == "element":
                elements.append([words[1], int(words[2]), 0])
            elif words[0] == "property" and elements:
                # a list costs at least its count; an ascii value at least a digit and a separator
                kind = words[2] if words[1] == "list" else words[1]
                elements[-1][2] += _PLY_TYPE_BYTES[kind] if binary else 2
        except (IndexError, ValueError, KeyError):
            return f"malformed PLY header line {raw.strip()!r}"
    for name, count, per in elements:
        if count < 0:
            return f"PLY header declares {count} {name} elements"
        need += count * per
        if need > body:
            return (f"PLY header declares {count} '{name}' elements, at least {need} bytes, but the file holds "
                    f"{body} bytes after its header")
    return None
