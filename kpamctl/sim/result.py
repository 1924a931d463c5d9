"""The outcome of executing one plan in physics (``kpamctl simulate``), as small named records."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from kpamctl.outcomes import Outcome

GRASP_FAILURE = Outcome.GRASP_FAILURE
"""The object slipped in the gripper beyond the limits, or the fingers missed it (paper, Table II)."""
EXECUTION_FAILURE = Outcome.EXECUTION_FAILURE
"""A collision with the scene, or the object did not end at its target (paper, Table II)."""

FAILURE_MODES = {
    "missed": "the fingers did not hold the object when the grip closed, or it never left its support",
    "drop": "the object fell out of the grip while carried",
    "slip": "the object slid in the grip beyond the translation limit while carried",
    "turn": "the object turned in the grip beyond the rotation limit while carried",
    "collision": "the carried object or the robot touched the scene",
    "tip-over": "the object was released upright enough but fell over as it settled",
    "bounce": "the released object bounced or slid off its target",
    "off target": "the object did not end at its target (released off it)",
    "misaligned": "the object rests at its target but a judged orientation constraint fails",
    "still moving": "the object had not come to rest when the simulation ended",
    "unstable": "the simulation went unstable",
}
"""What went physically wrong in a failed run (``SimulationResult.mode``), by name."""


@dataclass(frozen=True)
class SceneContact:
    """Contact between a robot or object geom and a scene primitive over a time span.

    ``a`` is ``robot/<link>/<piece>`` or ``object``; ``b`` is ``<scene object>/<primitive>``;
    times in seconds; ``depth`` the deepest penetration seen (m); ``phase`` that of the first
    contact; ``collision``: whether it counts as one (robot against the scene at any time, the held
    object against it after lift-off and before the release).
    """

    a: str
    b: str
    first_t: float
    last_t: float
    depth: float
    phase: str
    collision: bool


@dataclass(frozen=True)
class PlaceError:
    """One place constraint of the spec judged at the object's final pose.

    ``value`` in ``unit`` (m for positions and margins, deg for angles): distance to the target
    (point_to_point), signed distance (point_to_plane), angle (axis terms), worst margin inside the
    container (containment, negative = outside), height of the lowest point above the plane
    (support). ``holds``: the spec's own test at the final pose; ``judged``: whether physics success
    depends on it (orientation terms where the object rests on a support; see docs/physics.md).
    """

    label: str
    type: str
    value: float | None
    unit: str
    tolerance: float | None
    holds: bool | None
    judged: bool


@dataclass
class SimulationResult:
    """What happened when a plan was executed in MuJoCo against the true object.

    Lengths in metres, angles in radians unless named ``_deg``, times in seconds.
    """

    success: bool
    failure: str | None
    """``"grasp failure"``, ``"execution failure"`` or None on success."""
    reason: str
    """One line saying why (or what was checked, on success)."""
    final_pose: list[list[float]]
    """The object frame's final world pose (4×4)."""
    final_keypoints: dict[str, list[float]]
    place_offset_m: float
    """How far the object ended from where the plan puts it (its frame origin, m)."""
    place_errors: list[PlaceError]
    target: str
    """The scene object the place constraints refer to and the test of being at it."""
    on_target: bool
    """In the container / on the peg / on the shelf (the test ``target`` names)."""
    upright_ok: bool
    """The judged orientation constraints hold at the final pose."""
    settled: bool
    """The object came to rest before the simulation ended."""
    grasped: bool
    """Both fingers touched the object when the grip had closed, and it left its support."""
    slip_m: float
    """Largest translation of the object relative to the tool frame while carried (m)."""
    slip_rad: float
    """Largest rotation of the object relative to the tool frame while carried (rad)."""
    collision: bool
    mode: str | None = None
    """Of a failure, what went physically wrong: a key of :data:`FAILURE_MODES`; None on success."""
    release_height_m: float | None = None
    """How far (m) the object's lowest point was above where it finally rests, when the fingers
    began to open: the drop a place leaves the object (None: never released)."""
    drop_m: float | None = None
    """How far (m) the object's centre of mass fell from the release to the end."""
    settle_shift_m: float | None = None
    """How far (m) the object's frame moved horizontally from the release to the end."""
    settle_turn_deg: float | None = None
    """How far (degrees) the object turned from the release to the end."""
    contacts: list[SceneContact] = field(default_factory=list)
    sim_time_s: float = 0.0
    """Simulated time (s)."""
    wall_time_s: float = 0.0
    """Wall-clock time of the whole call (s): loading, export, simulation, judging."""
    times_s: dict[str, float] = field(default_factory=dict)
    """Wall-clock time per stage (s)."""
    frames_written: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    """MuJoCo's warnings during the run (an unstable simulation is a failure)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (lists and numbers)."""
        d = asdict(self)
        return _plain(d)

    def summary(self) -> str:
        """The one-line verdict that ends ``kpamctl simulate``'s text output."""
        verdict = Outcome.SUCCESS if self.success else self.failure
        return (f"physics={verdict} on_target={str(self.on_target).lower()} slip_m={self.slip_m:.4f} "
                f"slip_deg={np.degrees(self.slip_rad):.2f} collision={str(self.collision).lower()} "
                f"wall_s={self.wall_time_s:.2f}")


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (np.floating, float)):
        return round(float(v), 6)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v
