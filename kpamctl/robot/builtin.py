"""Catalogue of the robots that ship with kpamctl, named by the spec's ``robot:`` field.

Kept free of heavy imports so spec validation can check names and joint counts cheaply.

Two built-ins (docs/robots.md):

* ``iiwa14_wsg50``: KUKA LBR iiwa 14 R820 with a Schunk WSG 50 — a URDF written for kpamctl
  (``models/iiwa14_wsg50.urdf``), its tool frame ``ee`` defined there.
* ``panda``: Franka Emika Panda with the Franka Hand — the URDF and meshes of the
  ``example-robot-data`` package (``robots/panda_description/urdf/panda.urdf``, Apache-2.0, from
  franka_ros), used as installed. Its fingers close along the hand's y axis, so the tool frame
  kpamctl wants (z = approach, x = closing) is added at load time as a fixed frame ``ee``
  (:class:`ToolFrame`): on ``panda_hand``, 0.1034 m along its z (franka_ros's ``panda_hand_tcp``,
  the centre of the finger pads) and turned +90° about z, so tool x is the hand's y.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import dataclass
from pathlib import Path

MODELS_DIR = Path(__file__).with_name("models")

EXAMPLE_ROBOT_DATA = "example-robot-data"
"""The pip distribution that ships the Panda's URDF and meshes (a dependency of kpamctl)."""


def example_robot_data_share() -> Path:
    """The folder that holds example-robot-data's ``robots/`` (its ``package://`` root's parent:
    the URDF names meshes ``package://example-robot-data/robots/…``). A path that does not exist
    when the distribution is not installed (loading the robot then says so)."""
    try:
        dist = importlib.metadata.distribution(EXAMPLE_ROBOT_DATA)
    except importlib.metadata.PackageNotFoundError:
        return Path("/nonexistent") / EXAMPLE_ROBOT_DATA
    return Path(str(dist.locate_file("cmeel.prefix/share")))


@dataclass(frozen=True)
class ToolFrame:
    """A fixed frame added to a URDF when it is loaded: a link ``name`` on ``parent`` (a link) at
    ``xyz`` (m) and ``rpy`` (rad, URDF roll-pitch-yaw), through a fixed joint ``<name>_joint``."""

    name: str
    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclass(frozen=True)
class BuiltinRobot:
    """A robot shipped with the package.

    ``dof`` is the number of joints the optimiser moves (the gripper opening is a state
    parameter, not a joint); ``ee_frame`` is the tool frame between the fingertips.
    ``package_dirs``: where its URDF's ``package://`` meshes are found; ``tool_frame``: a frame
    added to the URDF at load time (None: ``ee_frame`` is in the file); ``requires``: the pip
    distribution that ships the URDF, when it is not part of kpamctl.
    """

    name: str
    urdf: Path
    dof: int
    ee_frame: str
    description: str
    package_dirs: tuple[Path, ...] = ()
    tool_frame: ToolFrame | None = None
    requires: str | None = None


_ERD = example_robot_data_share()

BUILTIN_ROBOTS: dict[str, BuiltinRobot] = {
    "iiwa14_wsg50": BuiltinRobot(
        name="iiwa14_wsg50",
        urdf=MODELS_DIR / "iiwa14_wsg50.urdf",
        dof=7,
        ee_frame="ee",
        description="KUKA LBR iiwa 14 R820 with a Schunk WSG 50 parallel gripper",
    ),
    "panda": BuiltinRobot(
        name="panda",
        urdf=_ERD / "example-robot-data/robots/panda_description/urdf/panda.urdf",
        dof=7,
        ee_frame="ee",
        description="Franka Emika Panda with the Franka Hand (example-robot-data's URDF and meshes)",
        package_dirs=(_ERD,),
        tool_frame=ToolFrame("ee", "panda_hand", (0.0, 0.0, 0.1034), (0.0, 0.0, math.pi / 2)),
        requires=EXAMPLE_ROBOT_DATA,
    ),
}
