"""The clearance model (docs/clearance.md), one test per rule: the global ``clearance.min_distance``,
per-pair overrides by name, the same rule for robot–scene, held object–scene and robot–object,
the planner's buffer, the designed exceptions around the grasp, and the checker applying the same
rule as the planner."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.eval.dense_check import dense_check
from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.distance import ObjectState
from kpamctl.plan import planner as P
from kpamctl.plan.layout import make_layout
from kpamctl.plan.place import solve_place
from kpamctl.plan.problem import (CLEARANCE_BUFFER, HAND_OBJECT_MIN, LEAVING_SUPPORT_MIN, PAIR_CLEARANCE_BUFFER, Grasp,
                                  TrajectoryProblem, planning_clearance)
from kpamctl.plan.trajectory import Knot, Trajectory
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"
KINDS = [("robot/iiwa_link_5/link_5", "table/box"),          # robot – scene
         ("object/box3", "container/wall_nx"),               # (held) object – scene
         ("robot/wsg_finger_left/finger_left", "object/box3")]  # robot – object
OVERRIDES = """    - {type: clearance, between: [object, container], min_distance: 0.002}
    - {type: clearance, between: [table, robot], min_distance: 0.03}
    - {type: clearance, between: [robot, object], min_distance: 0.004}
  costs:"""


def _with_overrides(tmp_path):
    path = tmp_path / "overrides.yaml"
    path.write_text(SPEC.read_text().replace("  costs:", OVERRIDES, 1))
    return load_task(path)


@pytest.mark.parametrize("pair", KINDS, ids=["robot-scene", "object-scene", "robot-object"])
def test_rule_1_the_global_clearance_applies_to_every_kind_of_pair_everywhere(pair):
    task = load_task(SPEC)
    assert task.min_clearance == 0.01
    for near in (False, True):
        assert task.required_clearance(*pair, near) == task.required_clearance(*pair[::-1], near) == 0.01


@pytest.mark.parametrize("pair, override", list(zip(KINDS, (0.03, 0.002, 0.004))), ids=["robot-scene", "object-scene", "robot-object"])
def test_rule_2_a_pair_named_by_a_clearance_term_gets_its_own_distance_around_the_place(tmp_path, pair, override):
    task = _with_overrides(tmp_path)
    assert task.required_clearance(*pair, True) == task.required_clearance(*pair[::-1], True) == override
    assert task.required_clearance(*pair, False) == 0.01  # away from the place: the global one
    # by name: every piece of the named body, and only those
    assert task.required_clearance(pair[0].split("/")[0] + "/any_piece", pair[1].split("/")[0] + "/another", True) == override
    assert task.required_clearance("robot/iiwa_link_5/link_5", "container/wall_nx", True) == 0.01


def initial_problem(task):
    """The planner's problem for ``task`` on the test mug (first grasp) and its initial path's
    vector, as ``plan`` builds them; also used by test_hints."""
    obj = mug_object()
    robot, world = P.world_for(task)
    bodies, envelope = P.planning_bodies(obj, task)
    hull = P.object_hull(obj)
    cand, room = P.rank_by_finger_room(P.grasp_candidates(obj, robot, task, world), robot, world, bodies)[0]
    grasp = Grasp(cand.T_world_ee, cand.width, cand.open_width)
    problem = TrajectoryProblem(task, robot, world, make_layout(task.knots), grasp, bodies, obj.keypoints, hull, envelope=envelope,
                                hand_object_min=min(HAND_OBJECT_MIN, max(room - 0.001, 0.0005)))
    placed = solve_place(task, robot, world, grasp.T_world_ee, bodies, obj.keypoints, hull, task.start_q, envelope=envelope)
    path = P.initial_path(problem, placed.q)
    assert path is not None
    return problem, problem.initial_vector(path)


def _initial(task):
    """The planner's problem and initial path for ``task`` (first grasp), linearised."""
    problem, x = initial_problem(task)
    return problem, problem.linearize(x)


def _knot_rows(problem, lin):
    """(knot, a, b, required) of every knot clearance row: required = row value + true distance."""
    out = []
    for label, value in zip(lin.ineq_labels, lin.ineq):
        if not label.startswith("clearance|"):
            continue
        where, _, pair = label.split("|", 1)[1].partition(": ")
        k = int(where.split()[1])
        a, b = pair.split(" vs ")
        state = problem.object_state(k, problem.place_knot().T_world_object)
        d = next(r.distance for r in problem.world.query(problem._kins[k], state, margin=problem.margin) if (r.a, r.b) == (a, b))
        out.append((k, a, b, value + d))
    return out


def test_rule_3_the_planner_asks_the_rule_plus_its_buffer_at_every_knot(tmp_path):
    task = _with_overrides(tmp_path)
    problem, lin = _initial(task)
    L, hand = problem.layout, problem.world.hand_labels
    seen = set()
    for k, a, b, required in _knot_rows(problem, lin):
        if problem._relaxed(k) and a in hand and b.startswith("object/"):
            continue  # rule 4
        near = k >= L.preplace
        assert required == pytest.approx(planning_clearance(task, a, b, near), abs=1e-9), (k, a, b)
        own = near and frozenset((a.split("/")[0], b.split("/")[0])) in task.pair_clearances
        buffer = PAIR_CLEARANCE_BUFFER if own else CLEARANCE_BUFFER
        assert required == pytest.approx(task.required_clearance(a, b, near) + buffer, abs=1e-9)
        seen.add((a.split("/")[0], b.split("/")[0], near))
    assert ("object", "container", True) in seen  # the override was exercised near the place
    assert ("object", "table", False) in seen  # and the global one away from it


def test_rule_4_the_hand_may_come_closer_to_the_object_on_the_grasp_lines():
    task = load_task(SPEC)
    problem, lin = _initial(task)
    hand = problem.world.hand_labels
    relaxed = [(k, req) for k, a, b, req in _knot_rows(problem, lin) if problem._relaxed(k) and a in hand and b.startswith("object/")]
    assert relaxed and all(req == pytest.approx(problem.hand_object_min, abs=1e-9) for _, req in relaxed)
    assert problem.hand_object_min <= HAND_OBJECT_MIN < task.min_clearance
    # at the grasp and while held the hand touches the object by design: its pairs are not counted
    L = problem.layout
    held = problem.object_state(L.lift, None)
    rows = problem.world.query(problem._kins[L.lift], held, margin=1.0)
    assert not [r for r in rows if r.a in hand and r.b.startswith("object/")]
    assert LEAVING_SUPPORT_MIN < 0  # and the held object may leave its support from contact


def _still(q, phases):
    return Trajectory("iiwa14_wsg50", [], [Knot(float(i), np.asarray(q, float), 0.1, p) for i, p in enumerate(phases)])


def test_rule_5_the_checker_applies_the_same_rule(tmp_path):
    """``kpamctl check`` judges each pair by the same required clearance: a hand 6.8 mm over the table
    breaks the global 10 mm; a 5 mm override for robot–table holds from the pre-place on, not before."""
    q_low = [0.0, 0.9, 0.0, -1.6, 0.0, 0.6, 0.0]
    plain = load_task(SPEC)
    path = tmp_path / "low.yaml"
    path.write_text(SPEC.read_text().replace("  costs:", "    - {type: clearance, between: [robot, table], min_distance: 0.005}\n  costs:", 1))
    override = load_task(path)
    robot, world = P.world_for(plain)
    bodies = tuple(bodies_from_pieces(mug_object().pieces, "object"))
    near = _still(q_low, ["preplace", "place", "retreat"])
    far = _still(q_low, ["approach", "approach", "preplace"])
    table = lambda rep: [p for p in rep.pairs if p.b == "table/box" and p.a.startswith("robot/")]  # noqa: E731
    assert not all(p.ok for p in table(dense_check(world, near, plain.min_clearance, bodies, task=plain)))
    assert all(p.ok for p in table(dense_check(world, near, override.min_clearance, bodies, task=override)))
    worst = min(table(dense_check(world, far, override.min_clearance, bodies, task=override)), key=lambda p: p.distance - p.required)
    assert not worst.ok and worst.required == 0.01 and worst.distance == pytest.approx(0.0068, abs=2e-4)


def test_rule_6_self_collision_pairs_keep_the_global_clearance(tmp_path):
    from kpamctl.spec.validate import validate_spec_file

    task = _with_overrides(tmp_path)
    assert task.required_clearance("robot/iiwa_link_3/link_3", "robot/iiwa_link_5/link_5", True) == 0.01
    bad = tmp_path / "self.yaml"
    bad.write_text(SPEC.read_text().replace("  costs:", "    - {type: clearance, between: [robot, robot], min_distance: 0.001}\n  costs:", 1))
    result = validate_spec_file(bad)
    assert not result.ok and any("two different things" in d.message for d in result.diagnostics)
    # self pairs are counted by the collision world (the robot's own filter) like any other pair
    robot, world = P.world_for(task)
    kin = robot.kinematics()
    kin.update(task.start_q)
    own = [r for r in world.query(kin, ObjectState(()), margin=0.1) if r.a.startswith("robot/") and r.b.startswith("robot/")]
    assert own and min(r.distance for r in own) == pytest.approx(0.0737, abs=1e-3)


MOTION_PAIRS = "clearance:\n  min_distance: 0.01\n  pairs:\n    - {between: [robot, table], min_distance: 0.005}\n"


def _with_motion_pair(tmp_path, extra_term: str = ""):
    text = SPEC.read_text()
    assert "clearance: {min_distance: 0.01}\n" in text
    text = text.replace("clearance: {min_distance: 0.01}\n", MOTION_PAIRS)
    if extra_term:
        text = text.replace("  costs:", extra_term + "\n  costs:", 1)
    path = tmp_path / "pairs.yaml"
    path.write_text(text)
    return load_task(path)


def test_rule_2b_clearance_pairs_hold_along_the_whole_motion_and_a_place_term_wins_near_the_place(tmp_path):
    task = _with_motion_pair(tmp_path)
    for near in (False, True):
        assert task.required_clearance("robot/wsg_finger_left/finger_left", "table/box", near) == 0.005
        assert task.required_clearance("table/box", "robot/iiwa_link_7/link_7", near) == 0.005
        assert task.required_clearance("object/box3", "table/box", near) == 0.01  # other pairs: the global one
    assert planning_clearance(task, "robot/wsg_finger_left/finger_left", "table/box", False) == pytest.approx(0.005 + CLEARANCE_BUFFER)
    both = _with_motion_pair(tmp_path, "    - {type: clearance, between: [robot, table], min_distance: 0.02}")
    assert both.required_clearance("robot/x", "table/box", True) == 0.02
    assert both.required_clearance("robot/x", "table/box", False) == 0.005


def test_rule_2b_the_checker_and_the_grasp_sampler_apply_clearance_pairs(tmp_path, monkeypatch):
    """The hand 6.8 mm over the table (test_rule_5's pose) breaks the global 10 mm everywhere, and
    holds everywhere under a 5 mm robot–table pair; the grasp sampler is asked the same figure."""
    q_low = [0.0, 0.9, 0.0, -1.6, 0.0, 0.6, 0.0]
    task = _with_motion_pair(tmp_path)
    robot, world = P.world_for(task)
    bodies = tuple(bodies_from_pieces(mug_object().pieces, "object"))
    far = _still(q_low, ["approach", "approach", "preplace"])
    table = lambda rep: [p for p in rep.pairs if p.b == "table/box" and p.a.startswith("robot/")]  # noqa: E731
    rows = table(dense_check(world, far, task.min_clearance, bodies, task=task))
    assert rows and all(p.ok for p in rows) and all(p.required == 0.005 for p in rows)
    asked = {}

    def spy(*args, **kwargs):
        asked["clearance"] = kwargs["clearance"]
        return []

    import dataclasses

    import kpamctl.grasp.antipodal as antipodal

    monkeypatch.setattr(antipodal, "antipodal_grasps", spy)
    P.grasp_candidates(dataclasses.replace(mug_object(), category="shoe"), robot, task, world)  # not rim-grasped
    table_body = next(b for b in world.static if b.owner == "table")
    container = next(b for b in world.static if b.owner == "container")
    assert asked["clearance"](table_body) == pytest.approx(0.005 + CLEARANCE_BUFFER)
    assert asked["clearance"](container) == pytest.approx(0.01 + CLEARANCE_BUFFER)


@pytest.mark.parametrize("pairs, message", [
    ("[{between: [robot, tabel], min_distance: 0.005}]", "'tabel' is not a scene object"),
    ("[{between: [robot, robot], min_distance: 0.005}]", "two different things"),
    ("[{between: [table, container], min_distance: 0.005}]", "scene objects do not move"),
    ("[{between: [robot, table], min_distance: 0.005}, {between: [table, robot], min_distance: 0.004}]", "already given a clearance"),
    ("[{between: [robot], min_distance: 0.005}]", "exactly 2 items"),
    ("[{between: [robot, table]}]", "min_distance"),
])
def test_clearance_pairs_are_validated_with_their_location(tmp_path, pairs, message):
    from kpamctl.spec.validate import validate_spec_file

    bad = tmp_path / "bad_pairs.yaml"
    bad.write_text(SPEC.read_text().replace("clearance: {min_distance: 0.01}\n", f"clearance:\n  min_distance: 0.01\n  pairs: {pairs}\n"))
    result = validate_spec_file(bad)
    assert not result.ok
    hits = [d for d in result.diagnostics if message in d.message]
    assert hits, [d.message for d in result.diagnostics]
    assert all(d.line > 1 and d.path.startswith("$.clearance") for d in hits)
