"""``trajectory.json``: the planned pick-and-place motion (``schemas/trajectory.schema.json``).

Knots carry time (s), joint positions (rad), gripper opening (m) and the phase of the fixed mode
sequence: approach → grasp → lift → transfer → preplace → place → release → retreat. The object is
at rest before the grasp knot, attached to the tool frame (``T_ee_object``) from the grasp knot to
the place knot, and at rest again where it was placed from the release knot on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kpamctl import __version__
from kpamctl.errors import SpecError
from kpamctl.fileio import write_atomic
from kpamctl.spec.schema import schema_diagnostics
from kpamctl.spec.yamldoc import load_yaml

PHASES = ("approach", "grasp", "lift", "transfer", "preplace", "place", "release", "retreat")
HELD_PHASES = frozenset({"grasp", "lift", "transfer", "preplace", "place"})
"""Phases whose knots carry the object in the gripper."""
CONTACT_PHASES = frozenset({"grasp", "release"})
"""Knots at which the hand touches the object by design."""


@dataclass
class Knot:
    """One trajectory knot: time (s), joint positions (rad), gripper opening (m), phase."""

    t: float
    q: np.ndarray
    gripper: float
    phase: str
    line: bool = False
    """On the straight line into the grasp or out of the release (fingers straddle the object)."""


@dataclass
class Trajectory:
    """A planned trajectory and what it was planned with."""

    robot: str
    joint_names: list[str]
    knots: list[Knot]
    T_ee_object: np.ndarray | None = None
    keypoints: dict[str, np.ndarray] = field(default_factory=dict)
    task: str = ""
    spec: str = ""
    report: dict[str, Any] = field(default_factory=dict)
    completed_mesh: str = ""
    embedded: dict[str, Any] = field(default_factory=dict)
    """The spec's text and the object model (see kpamctl.plan.embed)."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kpamctl_version": __version__,
            "task": self.task,
            "spec": self.spec,
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "knots": [{"t": k.t, "q": np.asarray(k.q).tolist(), "gripper": k.gripper, "phase": k.phase, **({"line": True} if k.line else {})}
                      for k in self.knots],
        }
        if self.report:
            out["report"] = self.report
        if self.T_ee_object is not None:
            out["grasp"] = {"T_ee_object": np.asarray(self.T_ee_object).tolist()}
        if self.keypoints:
            out["keypoints"] = {k: np.asarray(v).tolist() for k, v in self.keypoints.items()}
        if self.completed_mesh:
            out["completed_mesh"] = self.completed_mesh
        if self.embedded:
            out["embedded"] = self.embedded
        return out


def load_trajectory(path: str | Path) -> Trajectory:
    """Read and validate a trajectory file; SpecError (exit 3) with located problems.

    A well-formed file is read as plain JSON (fast); anything the schema or the checks below
    reject is read again through the position-keeping YAML loader, so its errors are located."""
    data = _plain_json(path)
    if data is not None and not _problems(data):
        return _build(data)
    doc = load_yaml(path)  # JSON is YAML: located syntax errors
    problems = schema_diagnostics(doc, "trajectory")
    data = doc.data
    if not problems:
        problems = [doc.diagnostic(where, message) for where, message in _problems(data)]
    if problems:
        raise SpecError(problems)
    return _build(data)


def _plain_json(path: str | Path) -> dict | None:
    """The file as JSON data if it is a schema-valid trajectory, else None."""
    from kpamctl.spec.schema import _validator

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not _validator("trajectory").is_valid(data):
        return None
    return data


def _problems(data: dict) -> list[tuple[tuple, str]]:
    """Consistency problems the schema cannot state: (where, message)."""
    problems: list[tuple[tuple, str]] = []
    n = len(data["joint_names"])
    for i, k in enumerate(data["knots"]):
        if len(k["q"]) != n:
            problems.append((("knots", i, "q"), f"has {len(k['q'])} values; the trajectory has {n} joints"))
    times = [k["t"] for k in data["knots"]]
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            problems.append((("knots", i, "t"), f"time goes backwards ({times[i]:g} s after {times[i - 1]:g} s)"))
    if any(k["phase"] in HELD_PHASES for k in data["knots"]) and "grasp" not in data:
        problems.append(((), "knots carry the object but there is no grasp.T_ee_object"))
    return problems


def _build(data: dict) -> Trajectory:
    grasp = data.get("grasp")
    return Trajectory(
        robot=data["robot"],
        joint_names=list(data["joint_names"]),
        knots=[Knot(float(k["t"]), np.asarray(k["q"], float), float(k["gripper"]), k["phase"], bool(k.get("line", False))) for k in data["knots"]],
        T_ee_object=np.asarray(grasp["T_ee_object"], float) if grasp else None,
        keypoints={k: np.asarray(v, float) for k, v in data.get("keypoints", {}).items()},
        task=data.get("task", ""),
        spec=data.get("spec", ""),
        report=data.get("report", {}),
        completed_mesh=data.get("completed_mesh", ""),
        embedded=data.get("embedded", {}),
    )


def save_trajectory(traj: Trajectory, path: str | Path) -> None:
    """Write ``traj`` as JSON atomically (no partial file on failure)."""
    write_atomic(path, json.dumps(traj.to_dict(), indent=1) + "\n")
