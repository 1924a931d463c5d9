"""The named failure report: every violated term of a failed plan, where, by how much, and a hint.

A :class:`Failure` is one violated term (a spec constraint at the place knot) or one pair of
bodies whose clearance stays short (at its worst knot or segment), one straight line the tool
cannot follow, or the grasp pose. Hints are rules on what failed where, stated in the spec's own
fields ("increase place.approach.distance", "the mug is wider than the container opening by
7 mm"); they name numbers the planner measured, never guesses about the user. A spec term's hint
and the unit of its violation are the term's own (:meth:`kpamctl.terms.base.TermType.hint`,
``violation_unit``); this module gives it the measurements it asks for (:class:`_HintContext`).

Units: metres and radians (amounts of angle terms are degrees, as the spec writes them).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from kpamctl.object_model import ObjectModel
from kpamctl.plan.preflight import container_fit
from kpamctl.spec.model import TaskSpec, TermSpec
from kpamctl.terms import TERM_TYPES
from kpamctl.terms.base import TermSource

if TYPE_CHECKING:
    from kpamctl.optim.problem import Linearization
    from kpamctl.plan.problem import TrajectoryProblem

MAX_PAIRS = 12
"""Clearance failures listed per kind (worst first); the rest are counted."""


@dataclass(frozen=True)
class Failure:
    """One violated term: ``amount`` by which it fails (in ``unit``), the knot (or first knot of a
    segment) and its phase, the pair of bodies for clearance, and a hint."""

    term: str
    amount: float
    unit: str
    hint: str
    knot: int | None = None
    phase: str = ""
    pair: tuple[str, str] | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["pair"] = list(self.pair) if self.pair else None
        out["amount"] = round(float(self.amount), 6)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Failure":
        return cls(**{**d, "pair": tuple(d["pair"]) if d.get("pair") else None})

    def line(self) -> str:
        """One line for people: what, where, how much; then the hint."""
        scale, u = (1000.0, "mm") if self.unit == "m" else (1.0, self.unit)
        where = f" at knot {self.knot} ({self.phase})" if self.knot is not None else ""
        pair = f" {self.pair[0]} vs {self.pair[1]}" if self.pair else ""
        return f"{self.term}{where}{pair}: short by {self.amount * scale:.3g} {u} — hint: {self.hint}"


# ------------------------------------------------------------------------------ spec term hints

def _term(task: TaskSpec, label: str) -> TermSpec | None:
    for t in (*task.constraints, *task.costs):
        if (t.params.get("name") or f"{t.type} {t.where}") == label:
            return t
    return None


@dataclass(frozen=True)
class _HintContext:
    """A :class:`kpamctl.terms.base.HintContext`: what a term's hint may measure of its task, with
    the object model (``obj``) and its hull vertices (``points``, world, m) where known."""

    task: TaskSpec
    obj: ObjectModel | None
    points: np.ndarray | None
    conflict: str

    @property
    def category(self) -> str:
        return self.obj.category if self.obj is not None else "object"

    def container_excess(self, term: TermSource) -> float | None:
        if self.obj is None or self.points is None:
            return None
        return container_fit(self.task, term, self.points, self.obj).excess  # type: ignore[arg-type]

    def outside_container(self, point: np.ndarray) -> tuple[str, float] | None:
        return _outside_container(self.task, point)


def _containment_names(task: TaskSpec) -> list[str]:
    """The containers the place constraints put the object in, in spec order."""
    return [c for t in task.constraints if (c := TERM_TYPES[t.type].container(t.params)) is not None]


def term_hint(task: TaskSpec, t: TermSpec, obj: ObjectModel | None, points: np.ndarray | None, violated: list[str]) -> str:
    """What to change when the spec term ``t`` does not hold at the place (the other violated
    terms' labels in ``violated``): the term's own :meth:`~kpamctl.terms.base.TermType.hint`."""
    term = TERM_TYPES[t.type](t, task)
    others = [v for v in violated if v != term.label]
    conflict = f"; it conflicts with {', '.join(others)}" if others else ""
    return term.hint(_HintContext(task, obj, points, conflict))


def _unit(t: TermSpec) -> str:
    """The unit of the term's violation in a failure (``m``, or ``''`` for cosines)."""
    return TERM_TYPES[t.type].violation_unit


def _outside_container(task: TaskSpec, point: np.ndarray) -> tuple[str, float] | None:
    """(container, how far (m) ``point`` lies outside its inner walls, horizontally) for the first
    container a containment constraint names that ``point`` is not between the walls of."""
    for name in _containment_names(task):
        cont = task.scene[name]
        lo, hi = cont.kind.inner_box()
        u = (point - cont.T_world_object[:3, 3]) @ cont.T_world_object[:3, :3]
        by = float(np.max(np.maximum(lo[:2] - u[:2], u[:2] - hi[:2])))
        if by > 0:
            return cont.name, by
    return None


def _sideways(problem: "TrajectoryProblem") -> str | None:
    """The container a containment constraint names whose opening the place approach does not
    come down through (its direction more than 30° off the container's downward axis), if any."""
    for name in sorted(set(_containment_names(problem.task))):
        z_c = problem.task.scene[name].T_world_object[:3, 2]
        if float(problem.place_dir @ z_c) > -np.cos(np.radians(30.0)):
            return name
    return None


def place_failures(task: TaskSpec, violations: dict[str, float], tol: float, obj: ObjectModel | None = None,
                   points: np.ndarray | None = None, knot: int | None = None) -> list[Failure]:
    """Failures of the place knot (index ``knot``) alone, when no trajectory was optimised: each
    term's violation (the terms' own row units: metres for positions and clearance) and its hint."""
    violated = [k for k, v in violations.items() if v > tol]
    out = []
    for label in violated:
        t = _term(task, label)
        if t is not None:
            out.append(Failure(label, violations[label], _unit(t), term_hint(task, t, obj, points, violated), knot=knot, phase="place"))
        elif label == "clearance":
            out.append(Failure(label, violations[label], "m", clearance_place_hint(task), knot=knot, phase="place"))
    return sorted(out, key=lambda f: -f.amount)


def clearance_place_hint(task: TaskSpec) -> str:
    """Hint when the place pose itself cannot keep the clearance."""
    return (f"no place pose keeps clearance.min_distance ({task.min_clearance} m) from the scene while the other terms hold: "
            "lower it, give the container pair its own clearance term (between: [object, CONTAINER]), or use a larger container")


# ------------------------------------------------------------------------------ trajectory

def _parse(full: str) -> tuple[str, int | None, int | None, tuple[str, str] | None]:
    """A row label ``'clearance|knot 5: a vs b'`` → (kind, knot, second knot, pair)."""
    kind, _, detail = full.partition("|")
    if not detail:
        return kind, None, None, None
    where, _, pair_text = detail.partition(": ")
    pair = tuple(pair_text.split(" vs ", 1)) if " vs " in pair_text else None
    nums = where.split(" ", 1)[1] if " " in where else ""
    a, _, b = nums.partition("-")
    return kind, int(a) if a.isdigit() else None, int(b) if b.isdigit() else None, pair  # type: ignore[return-value]


def _body(label: str) -> str:
    """The body a collision piece belongs to: the object's pieces are one body, 'object'; robot
    links and scene pieces keep their labels."""
    return "object" if label.startswith("object/") else label


def _apart(distance: float, name: str) -> str:
    """"stays 3.0 mm from 'wall'" or "penetrates 'wall' by 7.1 mm" for a signed distance (m)."""
    return f"stays {distance * 1000:.1f} mm from '{name}'" if distance >= 0 else f"penetrates '{name}' by {-distance * 1000:.1f} mm"


def _containers(task: TaskSpec) -> set[str]:
    return set(_containment_names(task)) | {
        n for n, o in task.scene.items() if getattr(o.kind, "key", "") == "container"}


def _held_bottom(problem: "TrajectoryProblem", k: int) -> float:
    """Lowest z (m) of the held object's hull at knot ``k``."""
    kin = problem._kins[k]
    T = kin.frame_pose(problem.robot.ee_frame_id) @ problem.grasp.T_ee_object
    return float((problem.hull @ T[:3, :3].T + T[:3, 3])[:, 2].min())


def clearance_hint(problem: "TrajectoryProblem", kind: str, k: int, k2: int | None, pair: tuple[str, str], distance: float, required: float,
                   cat: str = "object") -> str:
    """What to change when ``pair`` stays closer than ``required`` (m) at knot ``k`` (segment k–k2);
    ``cat``: the object's category, for the wording."""
    task, L = problem.task, problem.layout
    a, b = pair
    oa, ob = a.split("/", 1)[0], b.split("/", 1)[0]
    last = k2 if k2 is not None else k
    containers = _containers(task)
    if oa == "object" and ob in containers and L.lift <= k and last <= L.place:
        cont = task.scene[ob]
        _, hi = cont.kind.inner_box()
        rim = float((cont.T_world_object @ np.array([0.0, 0.0, hi[2], 1.0]))[2])
        if _sideways(problem) == ob:
            return (f"the straight approach along place.approach.direction {np.round(problem.place_dir, 3).tolist()} passes through "
                    f"the wall of '{ob}': come in from above its opening (direction [0, 0, -1])")
        below = rim - _held_bottom(problem, L.preplace)
        if last <= L.preplace + 1 and below > -required:
            return (f"increase place.approach.distance (now {problem.place_dist:.3f} m) by at least {below + required:.3f} m: "
                    f"the pre-place pose holds the {cat}'s bottom {below * 1000:.0f} mm below the rim of '{ob}'")
        return (f"the {cat} comes within {distance * 1000:.1f} mm of '{ob}' while lowered into it (needs {required * 1000:.1f} mm): "
                f"use a wider container, move the place target to its centre, or give the pair its own clearance term "
                f"(between: [object, {ob}]) for the place")
    if oa == "robot" and ob in containers and k >= L.preplace:
        return (f"the gripper meets '{ob}' while placing (needs {required * 1000:.1f} mm): the fingers need room beside the {cat} "
                f"inside the container; use a wider container or give the pair its own clearance term (between: [robot, {ob}])")
    if oa == "object" and L.grasp_closed <= k < L.lift and not ob.startswith(("robot", "object")):
        return (f"the {cat} {_apart(distance, ob)} while lifted (needs {required * 1000:.1f} mm): the lift raises it only "
                f"grasp.pregrasp_offset = {task.pregrasp_offset} m before the transfer; increase the offset")
    if oa == "robot" and ob == "object" and k <= L.grasp:
        return (f"the hand comes within {distance * 1000:.1f} mm of the {cat} before grasping it (needs {required * 1000:.1f} mm): "
                "increase grasp.pregrasp_offset so the approach starts farther above it")
    if ob != "robot" and ob != "object":
        phase = L.phases[k]
        if distance < 0:
            return (f"{a} {_apart(distance, ob)} during the {phase} on the best path found: '{ob}' blocks the way; move it, "
                    "or the object or place target so that the arm can pass")
        return (f"{a} {_apart(distance, ob)} during the {phase} (needs {required * 1000:.1f} mm): "
                f"lower clearance.min_distance (now {task.min_clearance} m), or move '{ob}' or the start out of the way")
    return f"{a} {_apart(distance, b)} (needs {required * 1000:.1f} mm): lower clearance.min_distance or make room"


def line_hint(problem: "TrajectoryProblem", kind: str, k: int) -> str:
    """What to change when the tool cannot follow a straight line (or reach the grasp) at knot ``k``."""
    L, task = problem.layout, problem.task
    if kind == "grasp pose":
        return "the grasp pose is out of reach or against a joint limit: move the object closer to the robot"
    if k <= L.grasp:
        return (f"the tool cannot descend straight onto the grasp from grasp.pregrasp_offset = {task.pregrasp_offset} m above it: "
                "lower the offset, or move the object where the arm is less stretched")
    if k <= L.lift:
        return f"the tool cannot lift the object straight up by grasp.pregrasp_offset = {task.pregrasp_offset} m: lower the offset"
    if k <= L.place and _sideways(problem) is not None:
        return (f"place.approach.direction {np.round(problem.place_dir, 3).tolist()} comes in sideways through the wall of "
                f"'{_sideways(problem)}', so the straight approach and the clearance cannot both hold: come in from above its "
                "opening (direction [0, 0, -1])")
    if k <= L.place:
        return (f"the tool cannot follow place.approach (direction {np.round(problem.place_dir, 3).tolist()}, "
                f"distance {problem.place_dist} m) into the place: shorten place.approach.distance or move the target closer")
    return f"the tool cannot back straight out of the release by {problem.retreat_dist} m: lower grasp.pregrasp_offset"


def path_hint(problem: "TrajectoryProblem", label: str, k: int) -> str:
    """What to change when a path constraint (``transfer.constraints``) cannot hold at knot ``k``."""
    return (f"{label} cannot hold along the carry (knot {k}, {problem.layout.phases[k]}) with this grasp: loosen its "
            "tolerance, or let the grasp keep it (a top-down grasp holds the object as it stood; grasp.approach)")


def trajectory_failures(problem: "TrajectoryProblem", lin: "Linearization", tol: float, obj: ObjectModel | None = None) -> list[Failure]:
    """Every violated row group of the final linearisation ``lin`` of ``problem`` (a
    TrajectoryProblem updated to its final iterate), as failures with hints: spec terms at the
    place knot, clearance per pair at its worst knot or segment, straight lines and the grasp."""
    task, L = problem.task, problem.layout
    cat = obj.category if obj is not None else "object"
    place = problem.place_knot()
    violated_terms = []
    term_amounts = {}
    for term in problem.terms:
        if term.is_cost:
            continue
        v = term.violation(term.evaluate(place))
        if v > tol:
            violated_terms.append(term.label)
            term_amounts[term.label] = v
    out = []
    for label in violated_terms:
        t = _term(task, label)
        out.append(Failure(label, term_amounts[label], _unit(t) if t is not None else "m", term_hint(task, t, obj, problem.hull, violated_terms)
                           if t is not None else "", knot=L.place, phase="place"))
    worst: dict[tuple, tuple[float, int, int | None, str]] = {}
    for full, value in [*zip(lin.ineq_labels, lin.ineq), *zip(lin.eq_labels, np.abs(lin.eq))]:
        if value <= tol or "|" not in full:
            continue
        kind, k, k2, pair = _parse(full)
        if k is None:
            continue
        key = (kind, tuple(_body(x) for x in pair)) if pair else (kind, k)
        if value > worst.get(key, (-1.0,))[0]:
            worst[key] = (float(value), k, k2, full)
    by_kind: dict[str, list[Failure]] = {}
    path_labels = {term.label: term for term in problem.path_terms}
    for (kind, _), (value, k, k2, full) in sorted(worst.items(), key=lambda kv: -kv[1][0]):
        _, _, _, pair = _parse(full)
        if kind in path_labels:
            f = Failure(kind, value, path_labels[kind].violation_unit, path_hint(problem, kind, k), knot=k, phase=L.phases[k])
        elif pair is not None:
            required = _required(problem, kind, k, k2, pair)
            distance = required - value
            f = Failure(kind, value, "m", clearance_hint(problem, kind, k, k2, pair, distance, required, cat), knot=k,
                        phase=L.phases[k], pair=(_body(pair[0]), _body(pair[1])),
                        details={"distance": round(distance, 6), "required": round(required, 6), "pieces": list(pair),
                                 **({"segment": [k, k2]} if k2 is not None else {})})
        else:
            f = Failure(kind, value, "m", line_hint(problem, kind, k), knot=k, phase=L.phases[k])
        by_kind.setdefault(kind, []).append(f)
    for kind, fs in by_kind.items():
        out += fs[:MAX_PAIRS]
        if len(fs) > MAX_PAIRS:
            out.append(Failure(kind, fs[MAX_PAIRS].amount, "m", f"{len(fs) - MAX_PAIRS} more {kind} failure(s), each smaller",
                               details={"more": len(fs) - MAX_PAIRS}))
    return out


def _required(problem: "TrajectoryProblem", kind: str, k: int, k2: int | None, pair: tuple[str, str]) -> float:
    """The distance (m) the planner asked of ``pair`` there: the row's value is required − distance,
    so the required distance is recomputed by the same rule the rows use."""
    from kpamctl.plan.problem import LEAVING_SUPPORT_MIN, planning_clearance

    L = problem.layout
    a, b = pair
    hand_object = a in problem.world.hand_labels and b.startswith("object/")
    if kind == "swept clearance":
        assert k2 is not None  # a swept row's label names both knots of its segment
        if k == L.grasp_closed and a.startswith("object/"):
            return LEAVING_SUPPORT_MIN
        relaxed = (L.pregrasp <= k and k2 <= L.grasp) or (L.release <= k and k2 <= L.retreat)
        near = k >= L.preplace
    else:
        relaxed = problem._relaxed(k)
        near = k >= L.preplace
    if relaxed and hand_object:
        return problem.hand_object_min
    return planning_clearance(problem.task, a, b, near)


def summary(failures: list[Failure | dict[str, Any]], limit: int = 6) -> list[str]:
    """Short lines for the terminal: the first ``limit`` failures (the report has all of them)."""
    lines = [(f if isinstance(f, Failure) else Failure.from_dict(f)).line() for f in failures[:limit]]
    if len(failures) > limit:
        lines.append(f"... and {len(failures) - limit} more (see --report)")
    return lines
