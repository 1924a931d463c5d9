"""What every term type shares: the spec fields it reads and the semantic checks on them.

The schema fragment ``schemas/terms/<type>.schema.json`` fixes a term's structure; a term class
declares which of its fields name keypoints, scene anchors or directions so that validation can
check them against the rest of the spec. The maths of each term (value and Jacobian with respect to
the joint configuration) lives in the same module.

Why one module: the contract every term type implements: the Protocols it reads, the named results
it returns and the base class's default hooks, in one place so a new term reads one file.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Iterator, Literal, NamedTuple, Protocol

import numpy as np

from kpamctl.scene import RESERVED_NAMES, SceneKind

if TYPE_CHECKING:
    from kpamctl.geometry.distance import DistanceRow


class TermSource(Protocol):
    """What a term is built from: one entry of a spec's ``place`` (``kpamctl.spec.model.TermSpec``).
    Terms sit below the spec package (which validates with them), so they name only what they read.
    Read-only members, so that frozen dataclasses (``TermSpec``) satisfy it."""

    @property
    def type(self) -> str: ...
    @property
    def role(self) -> str:
        """``constraint`` or ``cost``."""
    @property
    def where(self) -> str:
        """Its path in the spec, e.g. ``$.place.constraints[2]``."""
    @property
    def params(self) -> dict[str, Any]: ...


class TaskContext(Protocol):
    """What a term reads of its task (``kpamctl.spec.model.TaskSpec``): the scene objects by name
    (each with ``anchor``/``face``/``T_world_object``), the solver profile, and target points."""

    @property
    def scene(self) -> dict[str, Any]: ...
    @property
    def profile(self) -> dict[str, Any]: ...

    def resolve_point(self, target: Any, offset: Any = None) -> np.ndarray:
        """World position (m) of an anchor 'OBJECT.ANCHOR' or a world point, with ``offset``."""


@dataclass
class CostForm:
    """A :class:`TermSource` made by a term itself: its own fields restated as a cost (the place
    seed's centring residuals). Satisfies the Protocol the spec's ``TermSpec`` does."""

    type: str
    role: str
    params: dict[str, Any]
    where: str


class HintContext(Protocol):
    """What a term's failure hint may say of its task beyond the term itself (``kpamctl.plan.hints``
    provides it): the object's name for people, the other violated terms, and two measurements the
    planner makes with the object model."""

    @property
    def category(self) -> str:
        """The object's category (``object`` when unknown), for the wording."""

    @property
    def conflict(self) -> str:
        """``'; it conflicts with A, B'`` naming the other violated terms, or ``''``."""

    def container_excess(self, term: TermSource) -> float | None:
        """How much (m) the object is wider than the opening of the container the containment
        ``term`` names (negative: room to spare); None without an object model."""

    def outside_container(self, point: np.ndarray) -> tuple[str, float] | None:
        """(container, how far (m) the world ``point`` lies outside its inner walls, horizontally)
        for the first container a containment constraint names that the point is not inside."""


class AtRest(NamedTuple):
    """A place constraint measured on the object resting at its final pose (``kpamctl.sim.judge``):
    ``value`` in ``unit`` (``m`` or ``deg``), the spec's ``tolerance`` as one number (None for a
    per-axis box), and whether the spec's constraint ``holds`` there."""

    value: float
    unit: str
    tolerance: float | None
    holds: bool


class KeypointTarget(NamedTuple):
    """A keypoint a term puts at a world point: the keypoint's name, the target (world, m) and the
    tolerance as a ball radius (m; a box's half-diagonal; 0 for a cost)."""

    keypoint: str
    target: np.ndarray
    radius: float


class KeypointAxis(NamedTuple):
    """An axis between two keypoints a term holds along a world direction: the keypoints' names,
    the unit target direction (world) and the tolerance (rad)."""

    start: str
    end: str
    target: np.ndarray
    tolerance: float


class Problem(NamedTuple):
    """A semantic problem in one term: where inside the term (keys and indices; () is the term
    itself) and why."""

    where: tuple[str | int, ...]
    message: str


@dataclass(frozen=True)
class SpecContext:
    """What a term may refer to: the task's keypoints and its scene objects (name → kind)."""

    keypoints: frozenset[str]
    scene: dict[str, SceneKind]
    unresolved: frozenset[str] = frozenset()
    """Scene objects that exist but are malformed, so their anchors are unknown (not checked)."""
    category_keypoints: frozenset[str] = frozenset()
    """Every keypoint of the task's category (the task may list only some)."""

    def keypoint_problem(self, name: Any) -> str | None:
        """Why ``name`` is not a usable keypoint, or None."""
        if not isinstance(name, str) or name in self.keypoints:
            return None
        if name in self.category_keypoints:
            return f"keypoint '{name}' is not listed under 'keypoints'; add it there"
        close = difflib.get_close_matches(name, sorted(self.keypoints), n=1, cutoff=0.75)
        if close:
            return f"unknown keypoint '{name}'; did you mean '{close[0]}'?"
        listed = ", ".join(sorted(self.keypoints)) or "none"
        return f"unknown keypoint '{name}'; the task lists: {listed} (add it under 'keypoints')"

    def anchor_problem(self, ref: Any) -> str | None:
        """Why ``ref`` ('OBJECT.ANCHOR') does not name a scene anchor, or None."""
        if not isinstance(ref, str) or "." not in ref:
            return None
        obj, anchor = ref.split(".", 1)
        if obj in self.unresolved:
            return None
        if obj not in self.scene:
            names = ", ".join(sorted(self.scene)) or "none"
            return f"'{ref}' refers to scene object '{obj}', which the scene does not have (it has: {names})"
        anchors = self.scene[obj].anchor_names()
        if anchor not in anchors:
            return f"scene object '{obj}' ({self.scene[obj].key}) has no anchor '{anchor}'; its anchors: {', '.join(anchors)}"
        return None


def _is_zero_vector(value: Any) -> bool:
    return (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        and float(np.linalg.norm(value)) < 1e-9
    )


class Rows(NamedTuple):
    """A term linearised at one configuration.

    ``kind``: ``ineq`` rows must be ≤ 0, ``eq`` rows = 0, ``cost`` rows are residuals r with cost
    Σ r². ``jac`` is ∂values/∂q (m × nq). Units follow the term (metres, or cosines).
    """

    kind: Literal["ineq", "eq", "cost"]
    values: np.ndarray
    jac: np.ndarray


class PlaceKnot(Protocol):
    """What a term sees at the place knot: the held object moving with the gripper.

    The object frame is the world frame at perception time; a point ``p`` of the object is at
    ``T_world_ee(q) · T_ee_object · p`` now.
    """

    @property
    def nq(self) -> int: ...
    @property
    def task(self) -> TaskContext: ...
    @property
    def hull(self) -> np.ndarray:
        """Vertices (m × 3, object frame) of the convex hull of the object's geometry."""

    def keypoint(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and Jacobian (3 × nq) of a keypoint."""

    def points(self, p_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (m × 3) and Jacobians (m × 3 × nq) of object-frame points."""

    def axis(self, v: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """World direction (3,) and Jacobian (3 × nq) of a unit vector fixed to the object
        (``frame='object'``, given in the object frame) or to the tool frame (``'gripper'``)."""

    def distances(self) -> list["DistanceRow"]:
        """Signed distances of the held object and robot against the scene at this knot."""


def as_rows(kind: Literal["ineq", "eq", "cost"], values, jac, nq: int) -> Rows:
    """Rows with their arrays shaped (m,) and (m, nq)."""
    v = np.atleast_1d(np.asarray(values, dtype=float))
    return Rows(kind, v, np.asarray(jac, dtype=float).reshape(len(v), nq))


def unit(v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


class TermType:
    """Base of the term types. Subclasses set the class attributes and may add ``extra_checks``;
    an instance is a term compiled against a task, linearised by :meth:`evaluate`."""

    type_name: ClassVar[str]
    """The YAML ``type:`` of this term."""
    can_be_cost: ClassVar[bool] = True
    keypoint_fields: ClassVar[tuple[str, ...]] = ()
    """Fields that name a keypoint of the task."""
    point_fields: ClassVar[tuple[str, ...]] = ()
    """Fields that are a scene anchor 'OBJECT.ANCHOR' or a world point [x, y, z]."""
    anchor_fields: ClassVar[tuple[str, ...]] = ()
    """Fields that must be a scene anchor."""
    direction_fields: ClassVar[tuple[str, ...]] = ()
    """Fields that are directions and so must not be zero."""
    violation_unit: ClassVar[str] = "m"
    """Unit of :meth:`violation` as a failure report states it: ``m`` for positions and distances,
    ``''`` for the alignment terms' cosines."""
    judged_at_rest: ClassVar[bool] = False
    """Whether physics success is judged by this constraint at the object's resting pose (where it
    rests on a support): the orientation terms; a released object drops, so positions are reported
    but not judged."""
    centred_cost: ClassVar[bool] = False
    """Whether the term's cost form is zero at the centre of the constraint's tolerance (a keypoint
    on its target, an axis on its direction); the place seed's keypoint step aims at it."""
    reads_distances: ClassVar[bool] = False
    """Whether the term's rows come from the knot's scene distances (``PlaceKnot.distances``), so
    that a knot without a scene (the keypoint step's) cannot judge it."""
    path_constraint: ClassVar[bool] = False
    """Whether the term may be a path constraint (the spec's ``transfer.constraints``), holding at
    every state of the carry rather than at the place: a statement about the held object's pose
    alone (an orientation, a side of a plane). Clearance along the motion is ``clearance.pairs``."""

    @classmethod
    def check_spec(cls, term: dict[str, Any], ctx: SpecContext) -> Iterator[Problem]:
        """Semantic problems of one (structurally valid or not) term of this type."""
        for field in cls.keypoint_fields:
            msg = ctx.keypoint_problem(term.get(field))
            if msg:
                yield Problem((field,), msg)
        for field in cls.point_fields + cls.anchor_fields:
            msg = ctx.anchor_problem(term.get(field))
            if msg:
                yield Problem((field,), msg)
        for field in cls.direction_fields:
            if _is_zero_vector(term.get(field)):
                yield Problem((field,), "must be a non-zero direction")
        yield from cls.extra_checks(term, ctx)

    @classmethod
    def extra_checks(cls, term: dict[str, Any], ctx: SpecContext) -> Iterator[Problem]:
        """Checks particular to a term type; none by default."""
        return iter(())

    @classmethod
    def container(cls, params: dict[str, Any]) -> str | None:
        """The scene container a term of these ``params`` puts the object in, or None."""
        return None

    @classmethod
    def stated_clearance(cls, params: dict[str, Any]) -> float | None:
        """The clearance (m) a term of these ``params`` asks of some pair, or None."""
        return None

    @classmethod
    def pair_clearance(cls, params: dict[str, Any]) -> tuple[frozenset[str], float] | None:
        """(the two owners, clearance (m)) a term of these ``params`` states for one named pair,
        or None."""
        return None

    @classmethod
    def keypoint_axis(cls, params: dict[str, Any]) -> KeypointAxis | None:
        """The keypoint axis a term of these ``params`` aligns with a direction, or None."""
        return None

    def __init__(self, term: TermSource, task: TaskContext):
        self.term = term
        self.task = task
        self.params = term.params
        self.is_cost = term.role == "cost"
        self.weight = float(self.params.get("weight", 1.0))
        self.label = self.params.get("name") or f"{term.type} {term.where}"

    def target_point(self, field: str = "target") -> np.ndarray:
        """World position (m) of a target field (anchor or point) with the term's ``offset``."""
        return self.task.resolve_point(self.params[field], self.params.get("offset"))

    def evaluate(self, knot: PlaceKnot) -> Rows:
        """The term's rows linearised at the knot's configuration."""
        raise NotImplementedError

    def cost_at_tolerance(self) -> float | None:
        """For a constraint with a centre (a keypoint on its target, an axis on its direction):
        the value of its cost form at weight 1 on the edge of its tolerance; None for terms with no
        centre to aim at. The planner weights an *aim* cost by it, so every such constraint pulls
        towards its centre equally hard, whatever its units (see ``sqp.aim_cost``)."""
        return None

    def keypoint_target(self) -> KeypointTarget | None:
        """The keypoint this term puts at a world point (the place seed moves the object so that it
        meets it; the reach check asks whether the robot can bring it there), or None."""
        return None

    def centring(self) -> Callable[[PlaceKnot], Rows] | None:
        """Residual rows of a knot that vanish with the object in the middle of this constraint's
        tolerance, for the place seed's keypoint step; by default the cost form (weight 1, no
        tolerance) of a :attr:`centred_cost` term, else None."""
        if not self.centred_cost:
            return None
        params = {k: v for k, v in self.params.items() if k not in ("tolerance", "tolerance_deg")}
        form = CostForm(self.term.type, "cost", {**params, "weight": 1.0}, self.term.where)
        return type(self)(form, self.task).evaluate

    def measure_at_rest(self, knot: PlaceKnot) -> AtRest | None:
        """The constraint measured on the object resting at ``knot`` (no joints: ``nq`` 0), in the
        spec's own units; None for terms about the place knot rather than the resting object
        (clearance, the gripper's axes)."""
        return None

    def _at_rest(self, knot: PlaceKnot, value: float, unit: str = "m", tolerance: Any = None) -> AtRest:
        """An :class:`AtRest` with :meth:`satisfied` as its verdict; ``tolerance`` defaults to the
        term's ``tolerance`` field (a per-axis list becomes None)."""
        tol = self.params.get("tolerance") if tolerance is None else tolerance
        number = float(tol) if isinstance(tol, (int, float)) else None
        return AtRest(float(value), unit, number, bool(self.satisfied(knot)))

    def hint(self, ctx: HintContext) -> str:
        """What to change when this constraint does not hold at the place, in the spec's own
        fields (``kpamctl.plan.hints``)."""
        return f"loosen this term or the terms it conflicts with{ctx.conflict}"

    def satisfied(self, knot: PlaceKnot, tol: float = 1e-6) -> bool:
        """Whether the term, as the spec states it, holds at the knot (constraints only). The
        optimiser may enforce a conservative form; this judges the spec's own."""
        return self.violation(self.evaluate(knot)) <= tol

    def path_value(self, knot: PlaceKnot) -> tuple[float, str]:
        """For a path constraint: the quantity it bounds at ``knot`` in the spec's own units
        (value, unit), which ``kpamctl check`` reports at its worst along the carry."""
        return self.violation(self.evaluate(knot)), self.violation_unit

    def violation(self, rows: Rows) -> float:
        """How far a constraint is from holding (0 when it holds); for a cost, its value."""
        if self.is_cost:
            return float(rows.values @ rows.values)
        if rows.kind == "eq":
            return float(np.abs(rows.values).max(initial=0.0))
        return float(max(rows.values.max(initial=0.0), 0.0))


def scene_or_reserved_problem(name: Any, ctx: SpecContext) -> str | None:
    """Why ``name`` is neither a scene object nor one of the reserved names, or None."""
    if not isinstance(name, str) or name in ctx.scene or name in ("object", "robot"):
        return None
    names = ", ".join(["object", "robot", *sorted(ctx.scene)])
    return f"'{name}' is not a scene object, 'object' or 'robot' (known: {names})"


__all__ = ["AtRest", "CostForm", "HintContext", "KeypointAxis", "KeypointTarget", "Problem", "SpecContext", "TermType",
           "scene_or_reserved_problem", "RESERVED_NAMES"]
