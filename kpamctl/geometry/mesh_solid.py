"""Closed parts made one manifold solid (steps 6–7 of :mod:`kpamctl.geometry.mesh_intake`): a part
as a manifold3d solid (:func:`_manifold`), the union of overlapping solids (:func:`_unite`), the
remesh of what stays open as a solid by its signed distance's level set (:func:`_remesh`), and the
last check of the output (:func:`_check_solid`). The remesh constants are documented in
docs/meshes.md; the helpers are private to the mesh intake by convention."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.geometry.o3d_tensor import o3d_tensor

REMESH_SIMPLIFY_FRACTION = 0.1
"""A remeshed surface is simplified (manifold3d, manifoldness kept) where that moves it by less
than this fraction of the pitch: flat and gently curved regions need few triangles."""
REMESH_MIN_THICKNESS = 0.25
"""A remeshed solid must be on average at least this many pitches thick (volume ≥ this × pitch ×
the input's area) or it is refused: what the winding number lifts near the joints of open sheets
is a sliver, not the object (a 3 mm-walled mug is 0.75 pitches thick on average at 2 mm)."""
REMESH_RAY_VOTES = 5
"""Rays in random directions whose crossing parity votes on whether a grid point is inside."""


def _manifold(part):
    """The part as a manifold3d solid, or None when it is not a closed oriented 2-manifold with
    positive volume."""
    import manifold3d

    if not part.is_watertight or not part.is_winding_consistent:
        return None
    try:
        solid = manifold3d.Manifold(manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(part.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(part.faces, dtype=np.uint64)))
    except Exception:  # manifold3d.ManifoldError: not an oriented 2-manifold
        return None
    if solid.is_empty() or solid.volume() <= 0.0:
        return None
    return solid


def _unite(p: Path, solids: list) -> tuple[np.ndarray, np.ndarray, int]:
    """The union of closed solids: vertices, triangles, and how many parts overlapped (0 when the
    union changed nothing: disjoint parts are kept as they are)."""
    import manifold3d

    union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
    total = sum(s.volume() for s in solids)
    overlapped = union.volume() < total * (1.0 - 1e-6)
    if union.is_empty():
        raise GeometryError(f"{p}: cannot be made a solid: the union of its parts is empty")
    if not overlapped:
        solids_v, solids_f, off = [], [], 0
        for s in solids:
            m = s.to_mesh64()
            solids_v.append(np.asarray(m.vert_properties)[:, :3])
            solids_f.append(np.asarray(m.tri_verts, dtype=np.int64) + off)
            off += len(solids_v[-1])
        return np.concatenate(solids_v), np.concatenate(solids_f), 0
    m = union.to_mesh64()
    return np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts, dtype=np.int64), len(solids)


def _remesh(p: Path, mesh, pitch: float, solids: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The solid bounded by ``mesh`` (inside by ray votes), united with the already closed parts
    ``solids`` (trimesh meshes: inside them is inside whatever the votes say), remeshed at
    ``pitch`` metres by manifold3d's level set of the trilinearly interpolated signed distance."""
    import igl
    import manifold3d
    import open3d as o3d

    lo = mesh.vertices.min(axis=0) - 2 * pitch
    hi = mesh.vertices.max(axis=0) + 2 * pitch
    shape = np.ceil((hi - lo) / pitch).astype(int) + 1
    axes = [lo[i] + np.arange(shape[i]) * pitch for i in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d_tensor(mesh.vertices.astype(np.float32)),
                        o3d_tensor(mesh.faces.astype(np.uint32)))
    sdf = -scene.compute_signed_distance(o3d_tensor(nodes.astype(np.float32)),
                                         nsamples=REMESH_RAY_VOTES).numpy().astype(np.float64)
    # Ray votes are fooled near open sheets (half the rays from a point beside a sheet cross it):
    # a point the votes call inside stays inside only where the generalised winding number, which
    # no open sheet lifts past 1/2, agrees (libigl).
    inside = np.flatnonzero(sdf > 0)
    if len(inside):
        winding = igl.fast_winding_number(np.asarray(mesh.vertices, dtype=np.float64),
                                          np.asarray(mesh.faces, dtype=np.int64), nodes[inside])
        sdf[inside[winding < 0.5]] *= -1.0
    # An open part inside a closed one (a handle whose back face, buried in a mug's wall, was never
    # modelled) fools the ray votes there: the closed parts' own insides are kept (a union).
    for part in solids or []:
        own = o3d.t.geometry.RaycastingScene()
        own.add_triangles(o3d_tensor(np.asarray(part.vertices, dtype=np.float32)),
                          o3d_tensor(np.asarray(part.faces, dtype=np.uint32)))
        sdf = np.maximum(sdf, -own.compute_signed_distance(o3d_tensor(nodes.astype(np.float32))).numpy())
    if not (sdf > 0).any():
        raise GeometryError(f"{p}: cannot be made a solid: the surface encloses no volume "
                            "(an open sheet or loose triangles?)")
    grid = sdf.reshape(tuple(shape))
    nx, ny, nz = (int(s) - 1 for s in shape)
    x0, y0, z0 = (float(c) for c in lo)
    inv = 1.0 / pitch
    g = grid.tolist()  # nested lists: scalar indexing is several times faster than numpy's

    def value(x: float, y: float, z: float) -> float:
        fx, fy, fz = (x - x0) * inv, (y - y0) * inv, (z - z0) * inv
        i, j, k = min(max(int(fx), 0), nx - 1), min(max(int(fy), 0), ny - 1), min(max(int(fz), 0), nz - 1)
        u, v, w = fx - i, fy - j, fz - k
        a, b = g[i], g[i + 1]
        c00 = a[j][k] + (a[j][k + 1] - a[j][k]) * w
        c01 = a[j + 1][k] + (a[j + 1][k + 1] - a[j + 1][k]) * w
        c10 = b[j][k] + (b[j][k + 1] - b[j][k]) * w
        c11 = b[j + 1][k] + (b[j + 1][k + 1] - b[j + 1][k]) * w
        c0 = c00 + (c01 - c00) * v
        c1 = c10 + (c11 - c10) * v
        return c0 + (c1 - c0) * u

    solid = manifold3d.Manifold.level_set(value, [*lo.tolist(), *hi.tolist()], pitch)
    solid = solid.simplify(pitch * REMESH_SIMPLIFY_FRACTION)
    if solid.is_empty() or solid.volume() < REMESH_MIN_THICKNESS * pitch * mesh.area:
        raise GeometryError(f"{p}: cannot be made a solid: the surface encloses almost no volume "
                            f"({max(solid.volume(), 0.0) * 1e6:.3g} cm³ for {mesh.area * 1e4:.3g} cm² of surface at a "
                            f"{pitch * 1e3:.2g} mm pitch: open sheets, or walls much thinner than that?)")
    m = solid.to_mesh64()
    return np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts, dtype=np.int64)


def _check_solid(p: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """GeometryError unless the output is a watertight, edge- and vertex-manifold surface with
    outward winding and positive volume (a last check of the repair, never expected to fire)."""
    import open3d as o3d
    import trimesh

    mesh = trimesh.Trimesh(vertices, triangles, process=False, validate=False)
    o3 = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices),
                                   o3d.utility.Vector3iVector(triangles.astype(np.int32)))
    if not (mesh.is_watertight and mesh.is_winding_consistent and o3.is_edge_manifold()
            and o3.is_vertex_manifold() and mesh.volume > 0.0):
        raise GeometryError(f"{p}: cannot be made a solid: the repaired surface is still not a closed manifold")
