"""Seeds and restarts: where the SQP starts, how many times, and the record that replays a run.

- :func:`load_seed_trajectory` reads ``--seed-trajectory``: a kpamctl ``trajectory.json``, a JSON
  list of joint rows (or of ``{"q": [...]}``), or a CSV of joint rows (an optional header row of
  joint names is checked against the robot). Radians.
- :func:`fit_seed` maps a seed onto the plan's knots: as it is when it has one row per knot, else
  resampled evenly by joint distance.
- :func:`restart_path` perturbs the default initial path for restart ``i ≥ 1`` (smooth bumps on
  the free motions, deterministic in ``i``).
- :class:`PlanControl` records every SQP attempt of a run (grasp rank, route, iterations), and
  in replay mode makes the planner repeat exactly those attempts with no wall clock involved.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from kpamctl.errors import InputError
from kpamctl.limits import MAX_KNOTS

# ------------------------------------------------------------------------------ seed files


def load_seed_trajectory(path: str | Path, joint_names: Sequence[str], lower: Sequence[float] | np.ndarray | None = None,
                         upper: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
    """Joint rows (m × nq, rad) from a trajectory.json, a JSON list of rows, or a CSV; with
    ``lower``/``upper`` (rad) every value within those joint limits (JOINT_LIMIT_TOL, then clipped).

    InputError (exit 3) naming the file, row and column on anything unusable: a file past
    MAX_DOCUMENT_BYTES, more than MAX_KNOTS rows, a row of the wrong length, a value that is not
    a finite number or lies outside its joint's limits."""
    from kpamctl.plan.trajectory import read_document

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: seed trajectory not found")
    text = read_document(path, "seed trajectory")
    if text is None:
        raise InputError(f"{path}: cannot be read as UTF-8 text; a seed is a trajectory.json, a JSON list of joint rows, or a .csv")
    rows = _csv_rows(path, text, joint_names) if path.suffix.lower() == ".csv" else _json_rows(path, _json(path, text), joint_names)
    if len(rows) < 2:
        raise InputError(f"{path}: a seed trajectory needs at least 2 joint rows, got {len(rows)}")
    if len(rows) > MAX_KNOTS:
        raise InputError(f"{path}: {len(rows)} joint rows; a seed trajectory has at most {MAX_KNOTS} (kpamctl.limits.MAX_KNOTS)")
    nq = len(joint_names)
    out = np.zeros((len(rows), nq))
    for i, row in enumerate(rows):
        if len(row) != nq:
            raise InputError(f"{path}: row {i + 1} has {len(row)} values; the robot has {nq} joints ({', '.join(joint_names)})")
        for j, value in enumerate(row):
            out[i, j] = _seed_value(f"{path}: row {i + 1}", f"in column {j + 1} ({joint_names[j]})", value)
    if lower is not None and upper is not None:
        _check_limits(path, out, joint_names, np.asarray(lower, float), np.asarray(upper, float))
        out = np.clip(out, lower, upper)
    return out


def _json(path: Path, text: str) -> Any:
    """The JSON data of a seed file; InputError (located) when it is not JSON."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}:{exc.colno}: not valid JSON ({exc.msg}); a seed is a trajectory.json, "
                         "a JSON list of joint rows, or a .csv") from None
    except (ValueError, RecursionError) as exc:  # an integer of thousands of digits; nesting past the recursion limit
        what = "nested too deep" if isinstance(exc, RecursionError) else str(exc)
        raise InputError(f"{path}: not usable JSON ({what}); a seed is a trajectory.json, a JSON list of joint rows, "
                         "or a .csv") from None


def _seed_value(row: str, column: str, value: Any) -> float:
    """One joint value (rad) of a seed row; InputError naming the ``row`` and ``column`` unless it is
    a finite number."""
    if isinstance(value, bool):  # JSON true/false
        raise InputError(f"{row} has a value that is not a number {column}: {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{row} has a value that is not a number {column}: {_shown(value)}") from None
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise InputError(f"{row} has a non-finite value {column}: {_shown(value)}")
    return x


def _shown(value: Any) -> str:
    """A value for a message: itself when short, else what it is."""
    if isinstance(value, int):
        digits = len(str(abs(value)))
        return str(value) if digits <= 20 else f"an integer of {digits} digits"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return repr(value) if len(value) <= 40 else f"a text of {len(value)} characters"
    return f"a {type(value).__name__}"


def _check_limits(path: Path, rows: np.ndarray, joint_names: Sequence[str], lower: np.ndarray, upper: np.ndarray) -> None:
    """InputError at the first value outside its joint's limits (by more than JOINT_LIMIT_TOL)."""
    from kpamctl.plan.trajectory import JOINT_LIMIT_TOL

    bad = np.argwhere((rows < lower - JOINT_LIMIT_TOL) | (rows > upper + JOINT_LIMIT_TOL))
    if len(bad):
        i, j = (int(v) for v in bad[0])
        raise InputError(f"{path}: row {i + 1} has a value outside its joint's limits in column {j + 1} ({joint_names[j]}): "
                         f"{rows[i, j]:.6g} rad, limits [{lower[j]:.6g}, {upper[j]:.6g}]")


def seed_rows(task, path: str | Path | None) -> np.ndarray | None:
    """``--seed-trajectory`` for ``task``'s robot (None without one), within its joint limits."""
    if path is None:
        return None
    from kpamctl.plan.world import world_for

    robot = world_for(task)[0]
    return load_seed_trajectory(path, robot.joint_names, robot.lower, robot.upper)


def _json_rows(path: Path, data: Any, joint_names: Sequence[str]) -> list:
    if isinstance(data, dict) and "knots" in data:
        names = data.get("joint_names")
        if names is not None and list(names) != list(joint_names):
            raise InputError(f"{path}: joint_names {names} do not match the robot's {list(joint_names)}")
        data = data["knots"]
    if not isinstance(data, list):
        raise InputError(f"{path}: expected a trajectory.json (with 'knots') or a list of joint rows")
    rows = []
    for i, item in enumerate(data):
        if isinstance(item, dict):
            if "q" not in item:
                raise InputError(f"{path}: item {i + 1} has no 'q'")
            item = item["q"]
        if not isinstance(item, list):
            raise InputError(f"{path}: item {i + 1} is not a list of joint values")
        rows.append(item)
    return rows


def _csv_rows(path: Path, text: str, joint_names: Sequence[str]) -> list:
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if rows and not _numeric(rows[0]):
        header = [c.strip() for c in rows[0]]
        if header != list(joint_names):
            raise InputError(f"{path}: header {header} does not match the robot's joint names {list(joint_names)}")
        rows = rows[1:]
    return [[c.strip() for c in r] for r in rows]


def _numeric(row: list[str]) -> bool:
    try:
        [float(c) for c in row]
        return True
    except ValueError:
        return False


def fit_seed(seed: np.ndarray, n_knots: int) -> np.ndarray:
    """The seed as n_knots rows: unchanged when it has that many, else resampled evenly by
    cumulative joint distance (ends kept)."""
    seed = np.asarray(seed, dtype=float)
    if len(seed) == n_knots:
        return seed.copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seed, axis=0), axis=1))])
    if s[-1] <= 0:
        return np.repeat(seed[:1], n_knots, axis=0)
    targets = np.linspace(0.0, s[-1], n_knots)
    return np.column_stack([np.interp(targets, s, seed[:, j]) for j in range(seed.shape[1])])


# ------------------------------------------------------------------------------ restarts

RESTART_BUMP = 0.25
"""Radians: the largest joint offset a restart's bump adds to a free-motion knot."""


def restart_path(path: np.ndarray, free: Sequence[range], restart: int, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``path`` with, for restart ≥ 1, a smooth random bump (a half sine over each free motion's
    interior knots, a random direction per joint, up to RESTART_BUMP rad) — clipped to the limits.
    Restart 0 returns the path unchanged."""
    if restart <= 0:
        return path
    rng = np.random.default_rng(restart)
    out = np.array(path, dtype=float)
    for span in free:
        inner = list(span)[1:-1]
        if not inner:
            continue
        shape = np.sin(np.pi * np.arange(1, len(inner) + 1) / (len(inner) + 1))
        amp = rng.uniform(-RESTART_BUMP, RESTART_BUMP, size=int(out.shape[1]))
        out[inner] += shape[:, None] * amp[None, :]
    return np.clip(out, lower, upper)


# ------------------------------------------------------------------------------ attempts and replay


@dataclass(frozen=True)
class Attempt:
    """One SQP run of a plan: the grasp's rank among the candidates tried, the route ('seed',
    'sqp', 'rrt+sqp'), its iterations, and whether it ended feasible."""

    grasp: int
    route: str
    iterations: int
    feasible: bool

    def to_dict(self) -> dict[str, Any]:
        return {"grasp": self.grasp, "route": self.route, "iterations": self.iterations, "feasible": self.feasible}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Attempt":
        return cls(int(d["grasp"]), str(d["route"]), int(d["iterations"]), bool(d["feasible"]))


@dataclass
class PlanControl:
    """Records a run's attempts; with ``replay`` set, steers the planner through exactly those
    attempts (same grasps, routes and iteration counts) with the wall clock out of the loop."""

    replay: tuple[Attempt, ...] | None = None
    grasps_tried: int | None = None
    """In replay: how many grasps the recorded run got to (a deadline may have stopped it)."""
    attempts: list[Attempt] = field(default_factory=list)

    @property
    def replaying(self) -> bool:
        return self.replay is not None

    def deadline(self, default: float) -> float:
        """The plan's deadline: ``default`` normally, none in replay."""
        return math.inf if self.replaying else default

    def wants_grasp(self, rank: int) -> bool:
        """Whether to process the grasp of this rank (replay: only as far as the recorded run got)."""
        return not self.replaying or self.grasps_tried is None or rank < self.grasps_tried

    def wants(self, rank: int, route: str) -> bool:
        """Whether to run this attempt (replay: only the recorded ones)."""
        return self.replay is None or any(a.grasp == rank and a.route == route for a in self.replay)

    def profile(self, rank: int, route: str, profile: dict[str, Any]) -> dict[str, Any]:
        """The solver profile for this attempt: as given, or in replay with no time limit and
        exactly the recorded number of iterations."""
        if self.replay is None:
            return profile
        rec = next(a for a in self.replay if a.grasp == rank and a.route == route)
        return {**profile, "sqp": {**profile["sqp"], "max_iterations": rec.iterations, "time_limit_s": math.inf}}

    def record(self, rank: int, route: str, iterations: int, feasible: bool) -> None:
        self.attempts.append(Attempt(rank, route, int(iterations), bool(feasible)))

    def to_dict(self, grasps_tried: int) -> dict[str, Any]:
        return {"grasps_tried": grasps_tried, "attempts": [a.to_dict() for a in self.attempts]}

    @classmethod
    def replaying_from(cls, d: dict[str, Any]) -> "PlanControl":
        return cls(tuple(Attempt.from_dict(a) for a in d.get("attempts", [])), int(d["grasps_tried"]))
