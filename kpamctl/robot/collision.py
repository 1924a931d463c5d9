"""Robot collision geometry: URDF ``<collision>`` elements → convex Coal shapes, and the
self-collision pair filter.

Everything here is convex on purpose: Coal returns exact signed (negative) distances only for
convex pairs (box, sphere, cylinder, capsule, ``Convex``); mesh (BVH) pairs report ~0 on
penetration. A URDF mesh therefore becomes the convex hull of its vertices, and a cylinder with a
sphere of the same radius at both ends (how a capsule is written in URDF) is fused back into one
``coal.Capsule`` — the same point set, one shape instead of three.

Units: metres. Poses are 4×4 homogeneous ``numpy`` arrays ``T_a_b`` mapping points in frame ``b``
to frame ``a``.

Why one module: the URDF's collision elements are read, resolved, fused into capsules and hulled in
one pass per link, with the located errors of one reader.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import coal
import numpy as np

from kpamctl.errors import GeometryError

SHAPE_KINDS = ("box", "sphere", "cylinder", "capsule", "convex")
_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class CollisionPiece:
    """One convex collision primitive rigidly attached to a robot link.

    ``frame_id`` is the Pinocchio frame of ``link`` (its BODY frame); the piece's world pose at a
    configuration is ``T_world_frame @ T_frame_piece``. ``shape`` is centred at the piece frame the
    way Coal defines it (box: centre, side lengths; cylinder/capsule: centre, axis along z).
    """

    name: str
    link: str
    frame_id: int
    shape: coal.ShapeBase
    T_frame_piece: np.ndarray
    kind: str


class CollisionPair(NamedTuple):
    """Two indices into ``RobotModel.collision_pieces`` checked against each other (``a < b``)."""

    a: int
    b: int


@dataclass(frozen=True)
class PieceSpec:
    """A parsed ``<collision>`` element before it is bound to a Pinocchio frame.

    ``params``: box → (x, y, z) side lengths; sphere → (r,); cylinder/capsule → (r, length);
    convex → the hull's vertices (N×3, in the piece frame, scale applied). Metres.
    """

    name: str
    link: str
    kind: str
    params: tuple | np.ndarray
    T_link_piece: np.ndarray


# ---------------------------------------------------------------------------------------------
# URDF parsing


def read_urdf(path: Path) -> tuple[str, ET.Element]:
    """Read and XML-parse a URDF file; ``GeometryError`` naming the file on any problem."""
    if not path.exists():
        raise GeometryError(f"{path}: URDF file not found")
    if not path.is_file():
        raise GeometryError(f"{path}: not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GeometryError(f"{path}: cannot read URDF: {exc}") from exc
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise GeometryError(f"{path}: not valid XML ({exc})") from exc
    if root.tag != "robot":
        raise GeometryError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = root.findall("link")
    if not links:
        raise GeometryError(f"{path}: URDF defines no <link>")
    names = [link.get("name", "") for link in links]
    if any(not n for n in names):
        raise GeometryError(f"{path}: a <link> has no name")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GeometryError(f"{path}: duplicate link names {dup}")
    known = set(names)
    for joint in root.findall("joint"):
        jname = joint.get("name") or "?"
        for tag in ("parent", "child"):
            el = joint.find(tag)
            ref = None if el is None else el.get("link")
            if ref is None:
                raise GeometryError(f"{path}: joint {jname!r} has no <{tag} link=...>")
            if ref not in known:
                raise GeometryError(f"{path}: joint {jname!r} refers to unknown {tag} link {ref!r}")
    return text, root


def joint_link(joint: ET.Element, tag: str) -> str:
    """The link a joint's ``<parent>`` or ``<child>`` (``tag``) names (:func:`read_urdf` checks that it has one)."""
    el = joint.find(tag)
    ref = None if el is None else el.get("link")
    if ref is None:
        raise GeometryError(f"joint {joint.get('name') or '?'!r} has no <{tag} link=...>")
    return ref


def _floats(text: str | None, n: int, what: str, path: Path) -> list[float]:
    try:
        vals = [float(v) for v in (text or "").split()]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise GeometryError(f"{path}: {what}: expected {n} finite numbers, got {text!r}")
    return vals


def _positive(el: ET.Element, attr: str, what: str, path: Path) -> float:
    (v,) = _floats(el.get(attr), 1, f"{what} {attr}", path)
    if v <= 0.0:
        raise GeometryError(f"{path}: {what} {attr} must be > 0, got {v}")
    return v


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (radians) → rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(el: ET.Element, what: str, path: Path) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin")
    if o is not None:
        T[:3, 3] = _floats(o.get("xyz", "0 0 0"), 3, f"{what} origin xyz", path)
        T[:3, :3] = rpy_matrix(*_floats(o.get("rpy", "0 0 0"), 3, f"{what} origin rpy", path))
    return T


def resolve_mesh_path(filename: str, urdf_path: Path, package_dirs: Sequence[Path]) -> Path:
    """Locate a URDF mesh reference (``package://pkg/rel``, ``file://abs`` or a path relative to
    the URDF's folder). ``package://`` is searched in ``package_dirs`` (each either the package
    folder itself or a folder containing it), then ``$ROS_PACKAGE_PATH``."""
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        pkg, _, rel = rest.partition("/")
        roots = list(package_dirs) + [
            Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p
        ]
        candidates = []
        for root in roots:
            root = Path(root)
            candidates.append(root / pkg / rel)
            if root.name == pkg:
                candidates.append(root / rel)
        candidates.append(urdf_path.parent / rel)  # common layout: meshes next to the URDF
        for c in candidates:
            if c.is_file():
                return c
        raise GeometryError(
            f"{urdf_path}: mesh {filename!r} not found (searched package dirs "
            f"{[str(r) for r in roots] or 'none'} and {urdf_path.parent})"
        )
    if filename.startswith("file://"):
        p = Path(filename[len("file://") :])
    else:
        p = Path(filename)
        if not p.is_absolute():
            p = urdf_path.parent / p
    if not p.is_file():
        raise GeometryError(f"{urdf_path}: mesh file {filename!r} not found (looked at {p})")
    return p


def load_mesh_vertices(mesh_path: Path, scale: np.ndarray, urdf_path: Path) -> np.ndarray:
    """Vertices (N×3, metres, scale applied) of a mesh file read through Coal's Assimp loader."""
    try:
        bvh = coal.MeshLoader().load(str(mesh_path), np.asarray(scale, dtype=float))
    except Exception as exc:  # Coal raises ValueError for unreadable / unknown formats
        raise GeometryError(f"{urdf_path}: cannot load mesh {mesh_path}: {exc}") from exc
    verts = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
    if len(verts) == 0:
        raise GeometryError(f"{urdf_path}: mesh {mesh_path} has no vertices")
    if not np.isfinite(verts).all():
        raise GeometryError(f"{urdf_path}: mesh {mesh_path} has non-finite vertices")
    return verts


def parse_collision_elements(
    root: ET.Element, urdf_path: Path, package_dirs: Sequence[Path] = ()
) -> list[PieceSpec]:
    """Every ``<collision>`` of every link as a ``PieceSpec``, meshes already loaded as points.

    Raises ``GeometryError`` (naming ``urdf_path``) for malformed geometry or missing meshes.
    """
    specs: list[PieceSpec] = []
    for link in root.findall("link"):
        lname = link.get("name")
        if not lname:
            raise GeometryError(f"{urdf_path}: a <link> has no name")
        for k, col in enumerate(link.findall("collision")):
            what = f"link {lname!r} collision {k}"
            T = _origin(col, what, urdf_path)
            geo = col.find("geometry")
            shapes = [] if geo is None else list(geo)
            if len(shapes) != 1:
                raise GeometryError(f"{urdf_path}: {what}: <geometry> must hold exactly one shape")
            g = shapes[0]
            name = f"{lname}/{col.get('name') or k}"
            if g.tag == "box":
                size = _floats(g.get("size"), 3, f"{what} box size", urdf_path)
                if min(size) <= 0:
                    raise GeometryError(f"{urdf_path}: {what}: box size must be > 0, got {size}")
                specs.append(PieceSpec(name, lname, "box", tuple(size), T))
            elif g.tag == "sphere":
                r = _positive(g, "radius", f"{what} sphere", urdf_path)
                specs.append(PieceSpec(name, lname, "sphere", (r,), T))
            elif g.tag == "cylinder":
                r = _positive(g, "radius", f"{what} cylinder", urdf_path)
                h = _positive(g, "length", f"{what} cylinder", urdf_path)
                specs.append(PieceSpec(name, lname, "cylinder", (r, h), T))
            elif g.tag == "capsule":  # not standard URDF, but some exporters write it
                r = _positive(g, "radius", f"{what} capsule", urdf_path)
                h = _positive(g, "length", f"{what} capsule", urdf_path)
                specs.append(PieceSpec(name, lname, "capsule", (r, h), T))
            elif g.tag == "mesh":
                fname = g.get("filename")
                if not fname:
                    raise GeometryError(f"{urdf_path}: {what}: <mesh> has no filename")
                scale = np.array(_floats(g.get("scale", "1 1 1"), 3, f"{what} mesh scale", urdf_path))
                mpath = resolve_mesh_path(fname, urdf_path, package_dirs)
                verts = load_mesh_vertices(mpath, scale, urdf_path)
                specs.append(PieceSpec(name, lname, "convex", verts, T))
            else:
                raise GeometryError(f"{urdf_path}: {what}: unsupported geometry <{g.tag}>")
    return specs


# ---------------------------------------------------------------------------------------------
# Shapes


def fuse_capsules(specs: Sequence[PieceSpec]) -> list[PieceSpec]:
    """Replace each cylinder that has a same-radius sphere centred on both ends of its axis (same
    link) by one capsule; spheres used as caps are dropped. The union of points is unchanged."""
    out: list[PieceSpec] = []
    used: set[int] = set()
    fused: dict[int, PieceSpec] = {}
    for i, s in enumerate(specs):
        if s.kind != "cylinder":
            continue
        r, h = s.params
        ends = [s.T_link_piece[:3, :3] @ np.array([0.0, 0.0, z]) + s.T_link_piece[:3, 3] for z in (-h / 2, h / 2)]
        caps = []
        for end in ends:
            for j, c in enumerate(specs):
                if (
                    c.kind == "sphere"
                    and c.link == s.link
                    and abs(c.params[0] - r) < _TOL
                    and np.linalg.norm(c.T_link_piece[:3, 3] - end) < 1e-7
                ):
                    caps.append(j)
                    break
        if len(caps) == 2:
            used.update(caps)
            base = s.name.removesuffix("_shaft")
            fused[i] = PieceSpec(base, s.link, "capsule", (r, h), s.T_link_piece)
    for i, s in enumerate(specs):
        if i in used:
            continue
        out.append(fused.get(i, s))
    return out


def convex_hull(points: np.ndarray, where: str) -> coal.Convex:
    """The convex hull of ``points`` (N×3) as a ``coal.Convex``.

    The hull is computed with SciPy's Qhull (which raises on degenerate input) and handed to Coal
    as vertices plus outward triangles, because Coal's own ``convexHull`` segfaults on flat or
    degenerate point sets. ``GeometryError`` mentions ``where`` when the points span no volume.
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) < 4:
        raise GeometryError(f"{where}: a convex piece needs at least 4 points, got {len(pts)}")
    extent = float(np.ptp(pts, axis=0).max())
    sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if extent <= 0.0 or sv[-1] <= 1e-9 * max(sv[0], 1e-300):
        raise GeometryError(f"{where}: mesh is flat or degenerate (its points span no volume)")
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError) as exc:
        raise GeometryError(f"{where}: convex hull failed: {str(exc).splitlines()[0]}") from exc
    remap = np.full(len(pts), -1, dtype=int)
    remap[hull.vertices] = np.arange(len(hull.vertices))
    vec = coal.StdVec_Vec3s()
    for i in hull.vertices:
        vec.append(pts[i].copy())
    tris = coal.StdVec_Triangle()
    for simplex, eq in zip(hull.simplices, hull.equations):
        a, b, c = pts[simplex]
        if np.dot(np.cross(b - a, c - a), eq[:3]) < 0.0:
            simplex = simplex[[0, 2, 1]]
        tris.append(coal.Triangle(*(int(remap[v]) for v in simplex)))
    return coal.Convex(vec, tris)


def make_shape(spec: PieceSpec, where: str) -> coal.ShapeBase:
    """The Coal shape of a parsed piece (convex pieces become their hull)."""
    if spec.kind == "box":
        return coal.Box(*spec.params)
    if spec.kind == "sphere":
        return coal.Sphere(spec.params[0])
    if spec.kind == "cylinder":
        return coal.Cylinder(*spec.params)
    if spec.kind == "capsule":
        return coal.Capsule(*spec.params)
    if spec.kind == "convex":
        return convex_hull(np.asarray(spec.params), f"{where}: {spec.name}")
    raise GeometryError(f"{where}: unknown piece kind {spec.kind!r}")


def build_pieces(specs: Sequence[PieceSpec], frame_ids: Mapping[str, int], where: str) -> list[CollisionPiece]:
    """Bind parsed pieces to the Pinocchio BODY frames of their links and build their shapes."""
    pieces = []
    for s in specs:
        if s.link not in frame_ids:
            raise GeometryError(f"{where}: link {s.link!r} has no frame in the kinematic model")
        T = np.array(s.T_link_piece, dtype=float)
        T.flags.writeable = False
        pieces.append(CollisionPiece(s.name, s.link, frame_ids[s.link], make_shape(s, where), T, s.kind))
    return pieces


# ---------------------------------------------------------------------------------------------
# Self-collision filter


def self_collision_pairs(
    pieces: Sequence[CollisionPiece],
    link_body: Mapping[str, int],
    body_parent: Mapping[int, int],
    exclude_links: Iterable[tuple[str, str]] = (),
) -> list[CollisionPair]:
    """Piece pairs worth checking for self-collision.

    ``link_body`` maps each link to its *moving body*: the nearest joint on its path to the root
    that the planner moves (0 = fixed to the world); links sharing a body never move relative to
    each other under ``q`` (e.g. gripper housing, fingers, fingertips and the last arm link; the
    fingers move only with the opening). ``body_parent`` gives each moving body's parent body.
    Excluded: pieces on the same body, pieces on adjacent bodies (one joint apart), and the
    ``exclude_links`` pairs (link names, either order).
    """
    skip = {frozenset(p) for p in exclude_links}
    pairs = []
    for i in range(len(pieces)):
        bi = link_body[pieces[i].link]
        for j in range(i + 1, len(pieces)):
            bj = link_body[pieces[j].link]
            if bi == bj or body_parent.get(bi) == bj or body_parent.get(bj) == bi:
                continue
            if frozenset((pieces[i].link, pieces[j].link)) in skip:
                continue
            pairs.append(CollisionPair(i, j))
    return pairs
