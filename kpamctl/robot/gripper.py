"""What a parallel-jaw gripper is to kpamctl beyond its URDF: how the opening drives the finger
joints, its stroke and grip forces, and the tool frame added to a URDF that lacks one.

Facts and their sources (docs/robots.md, "Built-in robots"):

* Schunk WSG 50-110: stroke 110 mm (each finger 0–55 mm), gripping force up to 80 N (Weiss
  Robotics / Schunk, "WSG 50 gripper" data sheet).
* Franka Hand (Panda): stroke 80 mm (each finger 0–40 mm, the URDF's finger joint limits 0–0.04 m),
  grasping force 70 N continuous, 140 N maximum (Franka Emika, "Panda datasheet", Hand). kpamctl
  plans within the continuous force.

Units: metres, newtons.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from kpamctl.errors import GeometryError
from kpamctl.robot.builtin import ToolFrame


@dataclass(frozen=True)
class GripperJoint:
    """A joint driven by the gripper opening: ``value = offset + ratio * opening`` (rad or m)."""

    name: str
    ratio: float
    offset: float = 0.0


@dataclass(frozen=True)
class GripperSpec:
    """How the gripper opening (metres, ``0 … max_opening``) places the finger joints.

    ``default_opening`` is used when a call gives no opening; ``None`` means fully open.
    ``max_grip_force`` (N): the most a plan grips with (the gripper's rated force, continuous
    where the data sheet gives one); ``default_grip_force`` (N): the clamping force grasps are
    checked at and the least a plan grips with.
    """

    joints: tuple[GripperJoint, ...]
    max_opening: float
    default_opening: float | None = None
    max_grip_force: float = 80.0
    default_grip_force: float = 40.0


BUILTIN_GRIPPERS: dict[str, GripperSpec] = {
    # WSG 50-110: 110 mm stroke; each finger's inner face moves 0–55 mm from the centre; 80 N.
    "iiwa14_wsg50": GripperSpec(
        joints=(GripperJoint("wsg_finger_left_joint", 0.5), GripperJoint("wsg_finger_right_joint", 0.5)),
        max_opening=0.110,
        max_grip_force=80.0,
        default_grip_force=40.0,
    ),
    # Franka Hand: 80 mm stroke; each finger 0–40 mm (the pads touch at 0); 70 N continuous.
    "panda": GripperSpec(
        joints=(GripperJoint("panda_finger_joint1", 0.5), GripperJoint("panda_finger_joint2", 0.5)),
        max_opening=0.080,
        max_grip_force=70.0,
        default_grip_force=40.0,
    ),
}


def add_tool_frame(root: ET.Element, frame: ToolFrame, where: Path) -> None:
    """Add ``frame`` to the parsed URDF ``root`` in place: a link of that name and a fixed joint
    ``<name>_joint`` from ``frame.parent``. ``GeometryError`` naming ``where`` when the parent link
    is missing or the name is taken."""
    links = {link.get("name") for link in root.findall("link")}
    if frame.parent not in links:
        raise GeometryError(f"{where}: tool frame {frame.name!r}: parent link {frame.parent!r} not found")
    joints = {j.get("name") for j in root.findall("joint")}
    if frame.name in links or f"{frame.name}_joint" in joints:
        raise GeometryError(f"{where}: tool frame {frame.name!r}: the URDF already has a link or joint of that name")
    if not all(math.isfinite(v) for v in (*frame.xyz, *frame.rpy)):
        raise GeometryError(f"{where}: tool frame {frame.name!r}: non-finite placement")
    ET.SubElement(root, "link", name=frame.name)
    joint = ET.SubElement(root, "joint", name=f"{frame.name}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=frame.parent)
    ET.SubElement(joint, "child", link=frame.name)
    ET.SubElement(joint, "origin", xyz=" ".join(repr(float(v)) for v in frame.xyz),
                  rpy=" ".join(repr(float(v)) for v in frame.rpy))
