"""Scene export to MuJoCo (MJCF text): the robot from its URDF, the spec's scene, the true object.

- **Robot**: the URDF's kinematic tree (link frames, joint axes and limits, inertials) with the
  same convex collision primitives the planner uses (capsules fused back, meshes as their hulls).
  Arm joints get position actuators (gains below, force limits from the URDF's efforts) and a
  rotor armature; bodies are gravity-compensated, as a real arm controller does. The gripper's
  finger joints (``RobotModel.gripper``) are prismatic joints under position actuators limited to
  the grip force. The robot does not collide with itself (the planner already kept it apart).
- **Contacts**: :mod:`kpamctl.sim.contact_model` (``ContactModel``): the finger geoms are the
  pads (priority 1, condim 4, μ and the torsional coefficient of the pad's contact patch at the grip
  force); solver options (elliptic cones, impratio, noslip) and contact softness from it too.
  :func:`build_gripper_rig` exports the gripper alone with a free object, for calibration.
- **Scene**: every primitive of every scene object (``kpamctl.scene``), static in the world; a mesh
  scene object becomes its cached voxel pieces, as for the planner.
- **Object**: a free body at the truth's start pose with its collision boxes (hidden in pictures),
  the true mesh as a massless visual, and its mass spread uniformly over the boxes.

Geom names are ``robot/<link>/<piece>``, ``<scene object>/<primitive>`` and ``object/box<i>``;
collision groups: robot × scene, robot × object, object × scene.

Units: metres, radians, kilograms, newtons, seconds.

Why one module: one MJCF document is written here — robot tree, scene, object, contacts and
actuators refer to each other's names and defaults, so splitting it would pass the half-built
document between modules.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kpamctl.errors import GeometryError, InputError
from kpamctl.robot.collision import _origin, fuse_capsules, joint_link, parse_collision_elements
from kpamctl.robot.model import RobotModel
from kpamctl.scene.base import Primitive
from kpamctl.grasp.pad_physics import DEFAULT_GRIP_FORCE
from kpamctl.sim.contact_model import ContactModel
from kpamctl.sim.true_object import TrueObject
from kpamctl.spec.model import TaskSpec

# contype / conaffinity bits: robot × scene, robot × object, object × scene; never robot × robot.
_ROBOT = {"contype": "1", "conaffinity": "2"}
_SCENE = {"contype": "2", "conaffinity": "1"}
_OBJECT = {"contype": "4", "conaffinity": "3"}
_VISUAL = {"contype": "0", "conaffinity": "0", "density": "0"}

ARM_STIFFNESS_PER_EFFORT = 50.0
"""Arm joint gain kp = effort limit × this (N·m/rad per N·m): the actuator saturates at 20 mrad."""
ARM_DAMPING_RATIO = 0.05
"""Arm joint damping kv = kp × this (s): a 50 ms time constant."""
ARM_ARMATURE = 0.1
"""Reflected rotor inertia added to every arm joint (kg·m²), typical of a geared arm joint."""
FINGER_STIFFNESS = 5000.0
"""Finger position gain (N/m)."""
FINGER_DAMPING = 40.0
"""Viscous damping of each finger joint (N·s/m), integrated implicitly. (A velocity gain on the
actuator instead makes the two coupled fingers chatter at a 2 ms step.)"""
FINGER_SPEED = 0.1
"""Speed (m/s) at which the commanded finger position moves, as the WSG 50's speed setting: the
fingers close at this speed whatever the force, then press with the grip force."""
FINGER_ARMATURE = 0.1
"""Reflected drive inertia of a finger (kg)."""
DEFAULT_CONTACT = ContactModel()
"""The contact model scenes are exported with unless told otherwise (frozen: shared safely)."""
CONTACT_TIMECONST = DEFAULT_CONTACT.timeconst
"""Contact time constant (s); its argument is :attr:`kpamctl.sim.contact_model.ContactModel.timeconst`."""
CONTACT_SOLIMP = ContactModel().solimp
"""Contact impedance; :attr:`kpamctl.sim.contact_model.ContactModel.solimp`."""
GRIP_OVERSHOOT = 0.02
"""A gripping finger is commanded this far (m) past fully closed, so it presses at its force limit."""

Contacts = ContactModel
"""The contact model (friction coefficients and the rest): :mod:`kpamctl.sim.contact_model`."""


@dataclass(frozen=True)
class FingerJoint:
    """One finger joint (MJCF name) placed by the opening: ``value = offset + ratio × opening`` (m)."""

    joint: str
    ratio: float
    offset: float


@dataclass(frozen=True)
class GripperDrive:
    """The gripper as exported: the fingers are coupled (equality constraints) to the first one,
    which one position actuator drives, as the WSG 50's single motor drives both fingers."""

    actuator: str
    joints: tuple[FingerJoint, ...]
    grip_force: float
    """Clamping force (N) between the fingers at the actuator's force limit."""

    def ctrl(self, opening: float) -> float:
        """The actuator's target (m) for an opening (m)."""
        return self.joints[0].offset + self.joints[0].ratio * opening


@dataclass(frozen=True)
class SimScene:
    """An exported scene: the MJCF text and the names the simulation drives and watches."""

    xml: str
    arm_joints: tuple[str, ...]
    """Arm joints in the order of the trajectory's ``q``; their actuators have the same names."""
    gripper: GripperDrive
    ee_site: str
    object_body: str
    finger_geoms: tuple[str, ...]
    """Geoms of the finger links (pads), for telling a grip from other contacts."""

    def model(self):
        """Compile the MJCF into a ``mujoco.MjModel``; ``GeometryError`` if MuJoCo rejects it."""
        import mujoco

        try:
            return mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise GeometryError(f"MuJoCo cannot compile the exported scene: {exc}") from None


# ---------------------------------------------------------------------------------------------
# small helpers


def _f(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(values))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-12))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return np.asarray(q) / np.linalg.norm(q)


def _place(el: ET.Element, T: np.ndarray) -> None:
    el.set("pos", _f(T[:3, 3]))
    if not np.allclose(T[:3, :3], np.eye(3), atol=1e-12):
        el.set("quat", _f(quat_wxyz(T[:3, :3])))


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v for k, v in attrs.items() if v is not None})


# ---------------------------------------------------------------------------------------------
# geometry


def _primitive_geoms(parent: ET.Element, asset: ET.Element, name: str, kind: str, size, T: np.ndarray,
                     vertices: np.ndarray | None, attrs: dict[str, str]) -> list[str]:
    """Geoms of one convex primitive (kinds as ``kpamctl.scene.base.Primitive`` / URDF pieces)."""
    g = _sub(parent, "geom", name=name, **attrs)
    if kind == "box":
        g.set("type", "box")
        g.set("size", _f(np.asarray(size, float) / 2))
    elif kind == "sphere":
        g.set("type", "sphere")
        g.set("size", _f(size[0]))
    elif kind in ("cylinder", "capsule"):
        g.set("type", kind)
        g.set("size", _f([size[0], size[1] / 2]))
    elif kind == "convex":
        mesh = f"mesh:{name}"
        _sub(asset, "mesh", name=mesh, vertex=_f(np.asarray(vertices, float).ravel()))
        g.set("type", "mesh")
        g.set("mesh", mesh)
    else:
        raise GeometryError(f"{name}: no MuJoCo geometry for a {kind!r} primitive")
    _place(g, T)
    return [name]


def _scene_primitive(world: ET.Element, asset: ET.Element, owner: str, prim: Primitive, T_world_object: np.ndarray,
                     base_dir: Path, attrs: dict[str, str]) -> None:
    T = T_world_object @ prim.T_object_primitive
    name = f"{owner}/{prim.name}"
    if prim.kind != "mesh":
        _primitive_geoms(world, asset, name, prim.kind, prim.size, T, None, attrs)
        return
    from kpamctl.geometry.mesh_pieces import mesh_to_pieces

    path = Path(prim.file or "")
    if not path.is_absolute():
        path = base_dir / path
    scale = prim.size[0]
    for piece in mesh_to_pieces(path, method="voxels").pieces:
        if piece.box is not None:
            lo, hi = piece.box[0] * scale, piece.box[1] * scale
            T_box = T.copy()
            T_box[:3, 3] = T[:3, :3] @ ((lo + hi) / 2) + T[:3, 3]
            _primitive_geoms(world, asset, f"{name}/{piece.name}", "box", hi - lo, T_box, None, attrs)
        else:
            _primitive_geoms(world, asset, f"{name}/{piece.name}", "convex", None, T, piece.hull_vertices * scale, attrs)


def _inertial(body: ET.Element, link: ET.Element, where: Path) -> None:
    """The URDF link's ``<inertial>`` as MJCF (mass kg, inertia kg·m² about the given frame)."""
    el = link.find("inertial")
    if el is None:
        return
    T = _origin(el, f"link {link.get('name')!r} inertial", where)
    m_el, i_el = el.find("mass"), el.find("inertia")
    try:
        mass = float(m_el.get("value", "")) if m_el is not None else 0.0
        inertia = {k: float(i_el.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")} if i_el is not None else {}
    except (TypeError, ValueError):
        raise GeometryError(f"{where}: link {link.get('name')!r}: inertial mass or inertia is not a number") from None
    if mass <= 0.0:
        return  # a massless link: MuJoCo takes its inertia from its geoms (or it carries none)
    J = np.array([[inertia.get("ixx", 0.0), inertia.get("ixy", 0.0), inertia.get("ixz", 0.0)],
                  [inertia.get("ixy", 0.0), inertia.get("iyy", 0.0), inertia.get("iyz", 0.0)],
                  [inertia.get("ixz", 0.0), inertia.get("iyz", 0.0), inertia.get("izz", 0.0)]])
    if np.any(np.linalg.eigvalsh(J) <= 0):
        r = 0.02  # a missing or invalid inertia: that of a 2 cm ball of the link's mass
        J = np.eye(3) * 0.4 * mass * r * r
    J = T[:3, :3] @ J @ T[:3, :3].T  # about the inertial origin, in link axes
    _sub(body, "inertial", pos=_f(T[:3, 3]), mass=_f(mass),
         fullinertia=_f([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]))


# ---------------------------------------------------------------------------------------------
# robot


def _robot_tree(world: ET.Element, asset: ET.Element, actuators: ET.Element, robot: RobotModel,
                friction: ContactModel, grip_force: float | None, equality: ET.Element, *,
                root_link: str | None = None, T_world_root: np.ndarray | None = None) -> tuple[GripperDrive, str, tuple[str, ...]]:
    """Bodies, joints, geoms and actuators of the robot under ``world``; returns the gripper drive,
    the tool-frame site and the finger geoms. ``grip_force`` (N): None for the gripper's default,
    capped by the URDF's finger effort. ``root_link``: export only the subtree from this link,
    fixed at ``T_world_root`` (the gripper alone, for calibration); default the whole robot."""
    where = Path(robot.urdf_path)
    root = robot.urdf_root()  # as loaded: a built-in's added tool frame included
    links = {link.get("name", ""): link for link in root.findall("link")}  # read_urdf: every link named
    joints = root.findall("joint")
    child_of = {joint_link(j, "child"): j for j in joints}
    children: dict[str, list[ET.Element]] = {}
    for j in joints:
        children.setdefault(joint_link(j, "parent"), []).append(j)
    roots = [n for n in links if n not in child_of]
    if len(roots) != 1:
        raise GeometryError(f"{where}: a robot needs exactly one root link, found {roots}")
    pieces: dict[str, list] = {}
    for spec in fuse_capsules(parse_collision_elements(root, where, robot.package_dirs)):
        pieces.setdefault(spec.link, []).append(spec)
    gripper = robot.gripper
    if gripper is None:
        raise InputError(f"robot '{robot.name}' has no gripper the simulation can close (built-in robots have one)")
    ratios = {gj.name: gj for gj in gripper.joints}
    finger_links = {joint_link(j, "child") for j in joints if j.get("name") in ratios}
    arm = set(robot.joint_names)
    ee = robot.pinocchio_model.frames[robot.ee_frame_id]
    ee_link = ee.name if ee.name in links else None
    if ee_link is None:  # a joint frame: the frame of that joint's child link
        ee_joint = next((j for j in joints if j.get("name") == ee.name), None)
        if ee_joint is None:
            raise GeometryError(f"{where}: tool frame {ee.name!r} is neither a link nor a joint")
        ee_link = joint_link(ee_joint, "child")
    finger_geoms: list[str] = []
    fingers: list[FingerJoint] = []
    limits: list[tuple[float, float]] = []
    efforts = []
    for j in joints:
        lim = j.find("limit")
        if j.get("name") in ratios and lim is not None:
            efforts.append(float(lim.get("effort", "0")))
    cap = min((e for e in efforts if e > 0), default=DEFAULT_GRIP_FORCE * 2)
    force = min(gripper.default_grip_force if grip_force is None else grip_force, cap)
    pad_friction = _f(friction.pad_friction(force))

    def add_link(parent_el: ET.Element, lname: str, T_parent: np.ndarray, joint: ET.Element | None, finger: bool) -> None:
        body = _sub(parent_el, "body", name=lname)
        _place(body, T_parent)
        body.set("gravcomp", "1")
        link = links[lname]
        _inertial(body, link, where)
        if joint is not None and joint.get("type") in ("revolute", "prismatic", "continuous"):
            jname = joint.get("name", "")
            axis_el = joint.find("axis")
            axis = [float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()]
            lim = joint.find("limit")
            lo = float(lim.get("lower", "0")) if lim is not None else 0.0
            hi = float(lim.get("upper", "0")) if lim is not None else 0.0
            effort = float(lim.get("effort", "0")) if lim is not None else 0.0
            jtype = "slide" if joint.get("type") == "prismatic" else "hinge"
            j_el = _sub(body, "joint", name=jname, type=jtype, axis=_f(axis))
            if lo < hi:
                j_el.set("range", _f([lo, hi]))
                j_el.set("limited", "true")
            if jname in ratios:
                j_el.set("armature", _f(FINGER_ARMATURE))
                j_el.set("damping", _f(FINGER_DAMPING))
                fingers.append(FingerJoint(jname, ratios[jname].ratio, ratios[jname].offset))
                limits.append((lo, hi))
            elif jname in arm:
                j_el.set("armature", _f(ARM_ARMATURE))
                if effort <= 0:
                    raise GeometryError(f"{where}: joint {jname!r} needs an effort limit (N·m) to be simulated")
                kp = ARM_STIFFNESS_PER_EFFORT * effort
                _sub(actuators, "position", name=jname, joint=jname, kp=_f(kp), kv=_f(kp * ARM_DAMPING_RATIO),
                     forcerange=_f([-effort, effort]))
            # a locked joint stays at its default (0): no actuator, held by its range
        for spec in pieces.get(lname, []):
            name = f"robot/{spec.name}"
            attrs = dict(_ROBOT, friction=pad_friction if finger else _f(friction.scene),
                         rgba="0.75 0.55 0.2 1" if finger else "0.85 0.85 0.87 1")
            if finger:  # a pad's condim and friction triplet decide its contacts (not the larger of the two)
                attrs["priority"] = "1"
                attrs["condim"] = str(friction.pad_condim)
            vertices = spec.params if spec.kind == "convex" else None
            _primitive_geoms(body, asset, name, spec.kind, spec.params, spec.T_link_piece, vertices, attrs)
            if finger:
                finger_geoms.append(name)
        if lname == ee_link:  # a joint's frame is its child link's frame
            _sub(body, "site", name="ee", size="0.005", rgba="1 0 0 0")
        for child_joint in children.get(lname, []):
            child = joint_link(child_joint, "child")
            add_link(body, child, _origin(child_joint, f"joint {child_joint.get('name')!r}", where), child_joint,
                     finger or child in finger_links)

    if root_link is None:
        add_link(world, roots[0], np.eye(4), None, False)
    else:
        if root_link not in links:
            raise GeometryError(f"{where}: no link {root_link!r}")
        add_link(world, root_link, np.eye(4) if T_world_root is None else T_world_root, None, root_link in finger_links)
    if not fingers:
        raise GeometryError(f"{where}: none of the gripper joints {sorted(ratios)} is a prismatic or revolute joint")
    order = {gj.name: i for i, gj in enumerate(gripper.joints)}
    fingers.sort(key=lambda f: order[f.joint])
    f0 = fingers[0]
    for f in fingers[1:]:  # f = f.offset + f.ratio · (q0 − f0.offset) / f0.ratio
        k = f.ratio / f0.ratio
        _sub(equality, "joint", joint1=f.joint, joint2=f0.joint, polycoef=_f([f.offset - k * f0.offset, k, 0, 0, 0]))
    lever = sum(f.ratio for f in fingers) / f0.ratio  # actuator force per newton of clamping force
    lo, hi = limits[0]
    _sub(actuators, "position", name="gripper", joint=f0.joint, kp=_f(FINGER_STIFFNESS * lever),
         forcerange=_f([-force * lever, force * lever]), ctrlrange=_f([lo - GRIP_OVERSHOOT, hi]))
    return GripperDrive("gripper", tuple(fingers), force), "ee", tuple(finger_geoms)


# ---------------------------------------------------------------------------------------------
# the whole scene


def _header(model_name: str, timestep: float, contact: ContactModel) -> tuple[ET.Element, ET.Element, ET.Element, ET.Element, ET.Element]:
    """The MJCF root with the solver options and contact defaults of ``contact``; returns the root,
    asset, worldbody, actuator and equality elements."""
    root = ET.Element("mujoco", model=model_name)
    _sub(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="auto")
    _sub(root, "option", timestep=_f(timestep), integrator="implicitfast", cone=contact.cone,
         impratio=_f(contact.impratio), noslip_iterations=str(int(contact.noslip_iterations)))
    default = _sub(root, "default")
    _sub(default, "geom", solref=_f([contact.timeconst, 1.0]), solimp=_f(contact.solimp))
    _sub(default, "joint", solreflimit=_f([contact.timeconst, 1.0]))
    _sub(default, "equality", solref=_f([contact.timeconst, 1.0]))
    visual = _sub(root, "visual")
    _sub(visual, "global", offwidth="1280", offheight="960")
    _sub(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.5 0.5 0.5")
    asset = _sub(root, "asset")
    world = _sub(root, "worldbody")
    _sub(world, "light", name="sun", directional="true", pos="0 0 3", dir="-0.3 0.2 -1", diffuse="0.6 0.6 0.6")
    return root, asset, world, _sub(root, "actuator"), _sub(root, "equality")


def _object_body(world: ET.Element, asset: ET.Element, obj: TrueObject, contact: ContactModel, visual: bool) -> None:
    """The true object as a free body ``object``: its collision boxes with its mass spread uniformly
    over them, and (``visual``) the true mesh as a massless visual."""
    body = _sub(world, "body", name="object")
    _place(body, obj.T_world_object)
    _sub(body, "freejoint", name="object")
    volume = float(sum(8 * np.prod(h) for _c, _R, h in obj.boxes))
    density = obj.mass / volume
    for i, (c, R, h) in enumerate(obj.boxes):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, c
        g = _sub(body, "geom", name=f"object/box{i}", type="box", size=_f(h), density=_f(density),
                 friction=_f(contact.object), group="3", rgba="0.8 0.3 0.3 1", **_OBJECT)
        _place(g, T)
    if visual:
        _sub(asset, "mesh", name="object_visual", vertex=_f(obj.vertices.ravel()), face=" ".join(map(str, obj.triangles.ravel())))
        _sub(body, "geom", name="object/visual", type="mesh", mesh="object_visual", rgba="0.9 0.9 0.85 1", group="1", **_VISUAL)
    else:  # pictures show the collision boxes then
        for g in body.findall("geom"):
            g.set("group", "2")


def build_scene(task: TaskSpec, robot: RobotModel, obj: TrueObject, *, timestep: float = 0.002,
                friction: ContactModel = DEFAULT_CONTACT, grip_force: float | None = None, visual: bool = True) -> SimScene:
    """The MJCF scene of ``task`` with ``robot`` and the true object ``obj`` at its start pose;
    ``friction``: the contact model (:mod:`kpamctl.sim.contact_model`); ``grip_force``: the
    gripper's clamping force (N), default the gripper's ``default_grip_force``; ``visual``: include the true mesh for
    pictures (it has no effect on the physics)."""
    root, asset, world, actuators, equality = _header(f"kpamctl {task.task}", timestep, friction)

    scene_attrs = dict(_SCENE, friction=_f(friction.scene), rgba="0.55 0.6 0.68 1")
    for name, sobj in task.scene.items():
        for prim in sobj.kind.primitives():
            _scene_primitive(world, asset, name, prim, sobj.T_world_object, task.file.parent, scene_attrs)

    gripper, ee_site, finger_geoms = _robot_tree(world, asset, actuators, robot, friction, grip_force, equality)

    _object_body(world, asset, obj, friction, visual)

    ET.indent(root)
    return SimScene(ET.tostring(root, encoding="unicode"), tuple(robot.joint_names), gripper, ee_site, "object", finger_geoms)


def gripper_link(robot: RobotModel) -> str:
    """The link the gripper's finger joints hang from (the WSG 50's body)."""
    root = robot.urdf_root()
    names = {gj.name for gj in (robot.gripper.joints if robot.gripper else ())}
    parents = {joint_link(j, "parent") for j in root.findall("joint") if j.get("name") in names}
    if len(parents) != 1:
        raise GeometryError(f"{robot.urdf_path}: the finger joints hang from {sorted(parents)}, not one link")
    return parents.pop()


def build_gripper_rig(robot: RobotModel, obj: TrueObject, T_world_gripper: np.ndarray, *, timestep: float = 0.001,
                      friction: ContactModel = DEFAULT_CONTACT, grip_force: float | None = None) -> SimScene:
    """The robot's gripper alone, exported as in :func:`build_scene` (same finger bodies, pads,
    coupling, drive and contact model) from :func:`gripper_link` down, fixed in the world at
    ``T_world_gripper``, with the free object ``obj`` and no scene: the calibration rig of
    ``tests/test_physics_calibration.py``."""
    root, asset, world, actuators, equality = _header("kpamctl gripper rig", timestep, friction)
    gripper, ee_site, finger_geoms = _robot_tree(world, asset, actuators, robot, friction, grip_force, equality,
                                                 root_link=gripper_link(robot), T_world_root=T_world_gripper)
    _object_body(world, asset, obj, friction, False)
    ET.indent(root)
    return SimScene(ET.tostring(root, encoding="unicode"), (), gripper, ee_site, "object", finger_geoms)
