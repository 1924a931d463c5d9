"""A robot's URDF ``<visual>`` geometry for pictures: each link's visual meshes and primitives in
the link's frame, reduced to a triangle budget.

Used by :mod:`kpamctl.viz.plan_scene` in place of the collision pieces when the URDF has visual
geometry (the Panda's COLLADA meshes from example-robot-data); a URDF without any (the built-in
iiwa14_wsg50) is drawn from its collision pieces as before. Meshes are read through Coal's Assimp
loader (STL, OBJ, COLLADA …) and found as the collision meshes are
(:func:`kpamctl.robot.collision.resolve_mesh_path`, the model's ``package_dirs``). For looking at,
not for checking. Units: metres.
"""

from __future__ import annotations

import coal
import numpy as np

from kpamctl.errors import GeometryError
from kpamctl.robot.collision import _origin, resolve_mesh_path
from kpamctl.robot.model import RobotModel
from kpamctl.viz.meshes import TriMesh, decimated, merged, primitive_mesh, transformed

MAX_LINK_TRIANGLES = 2500
"""Each link's visual mesh is reduced to about this many triangles (the Panda's links have 600 to
15 000; the page redraws the robot at every knot)."""


def visual_meshes(robot: RobotModel, max_triangles: int = MAX_LINK_TRIANGLES) -> dict[str, TriMesh]:
    """Link name → its visual geometry (link frame, m), for the links that have any; empty when
    the URDF has no ``<visual>`` element. ``GeometryError`` naming the URDF for a visual mesh that
    cannot be found or read."""
    where = robot.urdf_path
    out: dict[str, TriMesh] = {}
    for link in robot.urdf_root().findall("link"):
        name = link.get("name", "")
        parts = []
        for k, vis in enumerate(link.findall("visual")):
            what = f"link {name!r} visual #{k}"
            geometry = vis.find("geometry")
            shape = None if geometry is None or len(geometry) != 1 else geometry[0]
            if shape is None:
                continue
            T = _origin(vis, what, where)
            if shape.tag == "mesh":
                scale = np.array([float(v) for v in shape.get("scale", "1 1 1").split()], dtype=float)
                mesh = _load(resolve_mesh_path(shape.get("filename", ""), where, robot.package_dirs), scale, where)
            elif shape.tag == "box":
                mesh = primitive_mesh("box", tuple(float(v) for v in shape.get("size", "0 0 0").split()))
            elif shape.tag in ("cylinder", "capsule"):
                mesh = primitive_mesh(shape.tag, (float(shape.get("radius", "0")), float(shape.get("length", "0"))))
            elif shape.tag == "sphere":
                mesh = primitive_mesh("sphere", (float(shape.get("radius", "0")),))
            else:
                continue
            parts.append(transformed(mesh, T))
        if parts:
            out[name] = decimated(merged(parts), max_triangles)
    return out


def _load(path, scale: np.ndarray, where) -> TriMesh:
    """A mesh file's vertices and triangles (m, ``scale`` applied) through Coal's Assimp loader."""
    try:
        bvh = coal.MeshLoader().load(str(path), np.asarray(scale, dtype=float))
    except Exception as exc:  # Coal raises ValueError for unreadable / unknown formats
        raise GeometryError(f"{where}: cannot load visual mesh {path}: {exc}") from exc
    verts = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
    tris = np.array([[t[0], t[1], t[2]] for t in (bvh.tri_indices(i) for i in range(bvh.num_tris))], dtype=np.int64)
    return TriMesh(verts, tris.reshape(-1, 3))
