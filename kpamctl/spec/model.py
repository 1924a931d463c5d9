"""The typed form of a validated task spec, with defaults filled in and world poses computed."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from kpamctl.robot.builtin import BUILTIN_ROBOTS
from kpamctl.scene import SCENE_KINDS, SceneKind
from kpamctl.scene.base import Face
from kpamctl.spec.profiles import DEFAULT_PROFILE, load_profile, resolve_profile
from kpamctl.spec.yamldoc import format_path
from kpamctl.terms import TERM_TYPES
from kpamctl.transforms import pose_from_spec

DEFAULT_KNOTS = 30
DEFAULT_MIN_CLEARANCE = 0.01  # metres
DEFAULT_PREGRASP_OFFSET = 0.10  # metres


@dataclass(frozen=True)
class TermSpec:
    """One cost or constraint as written: its type, role, fields, and where it is in the spec."""

    type: str
    role: Literal["constraint", "cost"]
    params: dict[str, Any]
    where: str


@dataclass(frozen=True)
class SceneObject:
    """A static scene object: its kind (with parameters) and its pose in the world."""

    name: str
    kind: SceneKind
    T_world_object: np.ndarray

    def anchor(self, name: str) -> np.ndarray:
        """World pose (4×4, metres) of one of the object's anchor frames."""
        return self.T_world_object @ self.kind.anchors()[name]

    def face(self, name: str) -> Face | None:
        """The bounded flat face the anchor ``name`` lies on (bounds in the anchor's x, y), if any."""
        return self.kind.faces().get(name)


@dataclass(frozen=True)
class RobotRef:
    """Which robot a task uses: a built-in name or a user URDF (paths resolved)."""

    name: str
    ee_frame: str
    urdf: Path
    builtin: bool
    package_dirs: tuple[Path, ...] = ()


@dataclass(frozen=True)
class PlaceApproach:
    """Final straight-line motion into the place pose: unit world direction, length in metres."""

    direction: np.ndarray
    distance: float


@dataclass(frozen=True)
class TaskSpec:
    """A validated task spec."""

    file: Path
    task: str
    category: str
    keypoints: tuple[str, ...]
    robot: RobotRef
    start_q: np.ndarray
    start_opening: float | None
    scene: dict[str, SceneObject]
    workspace: tuple[np.ndarray, np.ndarray] | None
    grasp_approach: str
    pregrasp_offset: float
    place_approach: PlaceApproach | None
    constraints: tuple[TermSpec, ...]
    costs: tuple[TermSpec, ...]
    min_clearance: float
    knots: int
    profile_name: str
    profile: dict[str, Any] = field(repr=False)
    description: str = ""
    transfer: tuple[TermSpec, ...] = ()
    """Path constraints (``transfer.constraints``): terms that hold at every state of the carry,
    from the end of the lift line to the start of the place approach."""
    motion_pair_clearances: dict[frozenset, float] = field(default_factory=dict)
    """Per-pair clearances (m) from ``clearance.pairs``: ``{owners: δ}``, owners being 'object',
    'robot' or scene object names; they replace the global clearance for those pairs along the
    whole motion (a place clearance term for the same pair wins around the place)."""

    @property
    def pair_clearances(self) -> dict[frozenset, float]:
        """Per-pair clearances (m) that clearance constraints state for the place: ``{owners: δ}``,
        owners being 'object', 'robot' or scene object names. Around the place (the approach into
        it, the release and retreat) they replace the global clearance for those pairs."""
        out: dict[frozenset, float] = {}
        for t in self.constraints:
            pair = TERM_TYPES[t.type].pair_clearance(t.params)
            if pair is not None:
                out[pair[0]] = pair[1]
        return out

    def required_clearance(self, a: str, b: str, near_place: bool) -> float:
        """The clearance (m) a pair of bodies (labels 'owner/…') needs: near the place a clearance
        constraint's own for that pair, else the pair's ``clearance.pairs`` entry, else the global one."""
        owners = frozenset((a.split("/", 1)[0], b.split("/", 1)[0]))
        if near_place and owners in self.pair_clearances:
            return self.pair_clearances[owners]
        return self.motion_pair_clearances.get(owners, self.min_clearance)

    @property
    def query_margin(self) -> float:
        """Distance (m) within which pairs are linearised: the largest clearance asked for (global
        or by a clearance term) plus the profile's ``collision.query_margin``."""
        asked = ([self.min_clearance] + list(self.motion_pair_clearances.values())
                 + [d for t in (*self.constraints, *self.costs) if (d := TERM_TYPES[t.type].stated_clearance(t.params)) is not None])
        return max(asked) + float(self.profile["collision"]["query_margin"])

    def resolve_point(self, target: str | list[float], offset: list[float] | None = None) -> np.ndarray:
        """World position (metres) of a term target: an anchor 'OBJECT.ANCHOR' or a world point.

        ``offset`` is expressed in the anchor's frame (world axes for a plain point).
        """
        if isinstance(target, str):
            obj, anchor = target.split(".", 1)
            T = self.scene[obj].anchor(anchor)
            return T[:3, 3] + T[:3, :3] @ np.asarray(offset or [0.0, 0.0, 0.0], dtype=float)
        return np.asarray(target, dtype=float) + np.asarray(offset or [0.0, 0.0, 0.0], dtype=float)


def _robot(raw: str | dict, spec_dir: Path) -> RobotRef:
    if isinstance(raw, str):
        info = BUILTIN_ROBOTS[raw]
        return RobotRef(name=raw, ee_frame=info.ee_frame, urdf=info.urdf, builtin=True)
    urdf = (spec_dir / raw["urdf"]).resolve()
    dirs = tuple((spec_dir / d).resolve() for d in raw.get("package_dirs", ()))
    return RobotRef(name=urdf.stem, ee_frame=raw["ee_frame"], urdf=urdf, builtin=False, package_dirs=dirs)


def _unit(v: list[float]) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def build_task(data: dict[str, Any], file: Path) -> TaskSpec:
    """The typed spec from data that passed both validation passes."""
    spec_dir = file.parent
    scene = {}
    for name, obj in data["scene"].items():
        key = next(k for k in obj if k in SCENE_KINDS)
        scene[name] = SceneObject(name, SCENE_KINDS[key](obj[key]), pose_from_spec(obj.get("pose")))
    place = data["place"]
    terms = {
        role: tuple(
            TermSpec(t["type"], role[:-1], t, format_path(("place", role, i)))  # type: ignore[arg-type]
            for i, t in enumerate(place.get(role, []))
        )
        for role in ("constraints", "costs")
    }
    approach = place.get("approach")
    ws = data.get("workspace")
    traj = data.get("trajectory", {})
    profile_name = traj.get("profile", DEFAULT_PROFILE)
    profile_path = resolve_profile(profile_name, spec_dir)
    assert profile_path is not None, "validated specs name an existing profile"
    grasp = data.get("grasp", {})
    return TaskSpec(
        file=file,
        task=data["task"],
        category=data["category"],
        keypoints=tuple(data["keypoints"]),
        robot=_robot(data["robot"], spec_dir),
        start_q=np.asarray(data["start"]["q"], dtype=float),
        start_opening=data["start"].get("opening"),
        scene=scene,
        workspace=(np.asarray(ws["min"], float), np.asarray(ws["max"], float)) if ws else None,
        grasp_approach=grasp.get("approach", "top_down"),
        pregrasp_offset=float(grasp.get("pregrasp_offset", DEFAULT_PREGRASP_OFFSET)),
        place_approach=PlaceApproach(_unit(approach["direction"]), float(approach["distance"])) if approach else None,
        constraints=terms["constraints"],
        costs=terms["costs"],
        min_clearance=float(data.get("clearance", {}).get("min_distance", DEFAULT_MIN_CLEARANCE)),
        knots=int(traj.get("knots", DEFAULT_KNOTS)),
        profile_name=profile_name,
        profile=load_profile(profile_path),
        description=data.get("description", ""),
        transfer=tuple(TermSpec(t["type"], "constraint", t, format_path(("transfer", "constraints", i)))
                       for i, t in enumerate(data.get("transfer", {}).get("constraints", []))),
        motion_pair_clearances={frozenset(p["between"]): float(p["min_distance"]) for p in data.get("clearance", {}).get("pairs", [])},
    )
