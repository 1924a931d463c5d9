"""Failure hints, each from a mistake a new user makes in a copy of the shipped spec.

The place-level ones go through ``kpamctl plan`` (exit 4, no trajectory, the hint on screen and
every failure in ``--report``). The trajectory-level ones are judged on the planner's own initial
path for the mistaken spec (what the SQP starts from, linearised exactly as the SQP does); a full
failing plan runs into the SQP's time limit, so that end-to-end run is marked slow.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from kpamctl.object_model import save_object_json
from kpamctl.plan.hints import Failure, summary, trajectory_failures
from kpamctl.plan.problem import TrajectoryProblem
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_clearance_rules import initial_problem
from tests.test_planner import mug_object
from tests.test_preflight import _spec

SPEC = REPO / "specs" / "mug_in_box.yaml"
TOL = 1e-4


def _plan_fails(tmp_path, run_cli, spec):
    obj_file = tmp_path / "mug.json"
    save_object_json(mug_object(), obj_file)
    out, report = tmp_path / "t.json", tmp_path / "report.json"
    result = run_cli("plan", spec, "--object", obj_file, "-o", out, "--report", report)
    assert result.code == 4, result.out + result.err
    assert not out.exists() and "Traceback" not in result.err
    data = json.loads(report.read_text())
    assert data["status"] == "infeasible" and data["failures"]
    for f in data["failures"]:
        assert set(f) >= {"term", "knot", "amount", "pair", "hint", "phase"} and f["amount"] > TOL and f["hint"]
    return result, data


def _failure(data, term_prefix):
    return next(f for f in data["failures"] if f["term"].startswith(term_prefix))


def test_point_to_point_target_outside_the_container(tmp_path, run_cli):
    # the offset meant to lift the mug 15 mm off the floor, typed into x: 200 mm sideways, outside the box
    result, data = _plan_fails(tmp_path, run_cli, _spec(tmp_path, "offset: [0, 0, 0.015]", "offset: [0.2, 0, 0.015]"))
    p2p = _failure(data, "point_to_point")
    assert "lies 80 mm outside the inner walls of 'container'" in p2p["hint"]  # 200 mm from the centre of a 240 mm box
    cont = _failure(data, "containment")
    assert "fits 'container' with" in cont["hint"] and "point_to_point targets lie inside the container" in cont["hint"]
    assert "hint: the target container.floor_center + [0.2, 0, 0.015] lies 80 mm outside" in result.err  # the summary


def test_clearance_larger_than_the_container_allows(tmp_path, run_cli):
    # 6 cm of clearance asked from everything, inside a 24 cm box holding a 10 cm mug
    _, data = _plan_fails(tmp_path, run_cli, _spec(tmp_path, "clearance: {min_distance: 0.01}", "clearance: {min_distance: 0.06}"))
    f = _failure(data, "clearance")
    assert f["phase"] == "place" and "no place pose keeps clearance.min_distance (0.06 m)" in f["hint"]


# ------------------------------------------------------------------------------ trajectory level

def initial_failures(spec_path) -> tuple[TrajectoryProblem, list[Failure]]:
    """The planner's first grasp, place and initial path for ``spec_path``, linearised, as failures."""
    problem, x = initial_problem(load_task(spec_path))
    return problem, trajectory_failures(problem, problem.linearize(x), TOL, mug_object())


def test_place_approach_from_the_side_goes_through_the_wall(tmp_path):
    problem, failures = initial_failures(_spec(tmp_path, "direction: [0, 0, -1], distance: 0.10", "direction: [1, 0, 0], distance: 0.10"))
    wall = [f for f in failures if f.pair and f.pair[0] == "object" and f.pair[1].startswith("container/")]
    assert wall and all("passes through the wall of 'container': come in from above" in f.hint for f in wall)
    assert wall[0].details["distance"] < 0  # the mug's envelope inside the wall on the way in


def test_place_approach_too_short_to_clear_the_rim(tmp_path):
    problem, failures = initial_failures(_spec(tmp_path, "direction: [0, 0, -1], distance: 0.10", "direction: [0, 0, -1], distance: 0.02"))
    f = next(f for f in failures if f.pair and f.pair[1].startswith("container/"))
    assert f.hint.startswith("increase place.approach.distance (now 0.020 m) by at least")
    assert "below the rim of 'container'" in f.hint and f.phase == "transfer"


def test_pregrasp_offset_too_short(tmp_path):
    problem, failures = initial_failures(_spec(tmp_path, "pregrasp_offset: 0.10", "pregrasp_offset: 0.01"))
    lifted = next(f for f in failures if f.pair == ("object", "table/box"))
    assert lifted.phase == "lift" and "raises it only grasp.pregrasp_offset = 0.01 m" in lifted.hint
    hand = [f for f in failures if f.pair and f.pair[1] == "object" and f.phase == "approach"]
    assert hand and all("increase grasp.pregrasp_offset" in f.hint for f in hand)


def test_an_obstacle_in_the_way_is_named(tmp_path):
    wall = "  wall:\n    box: {size: [0.04, 0.6, 0.5]}\n    pose: {xyz: [0.45, 0.17, 0.25]}\n\nworkspace:"
    problem, failures = initial_failures(_spec(tmp_path, "workspace:", wall))
    hit = [f for f in failures if f.pair and f.pair[1] == "wall/box"]
    assert hit and hit[0].pair[0].startswith("robot/iiwa_link_")
    worst = max(hit, key=lambda f: f.amount)
    assert worst.details["distance"] < 0 and "'wall' blocks the way" in worst.hint


def test_clearance_failures_report_the_measured_distance(tmp_path):
    """A knot failure's distance is the pair's true signed distance there (required − shortfall)."""
    problem, failures = initial_failures(_spec(tmp_path, "pregrasp_offset: 0.10", "pregrasp_offset: 0.01"))
    f = next(f for f in failures if f.term == "clearance" and f.pair == ("object", "table/box"))
    state = problem.object_state(f.knot, problem.place_knot().T_world_object)
    rows = problem.world.query(problem._kins[f.knot], state, margin=problem.margin)
    d = min(r.distance for r in rows if (r.a, r.b) == tuple(f.details["pieces"]))
    assert f.details["distance"] == pytest.approx(d, abs=1e-6)  # reported to the µm
    assert f.amount == pytest.approx(f.details["required"] - d, abs=1e-9)


def test_summary_lines_are_short_and_point_to_the_report():
    fs = [Failure("clearance", 0.004 + i * 1e-3, "m", "hint text", knot=3, phase="approach", pair=("robot/a", "table/box"))
          for i in range(8)]
    lines = summary(fs, limit=6)
    assert len(lines) == 7 and lines[-1] == "... and 2 more (see --report)"
    assert lines[0] == "clearance at knot 3 (approach) robot/a vs table/box: short by 4 mm — hint: hint text"
    assert Failure("keypoint_axis_alignment $.x", 0.02, "", "h").to_dict()["pair"] is None


@pytest.mark.slow
def test_side_approach_end_to_end(tmp_path, run_cli):
    _, data = _plan_fails(tmp_path, run_cli, _spec(tmp_path, "direction: [0, 0, -1], distance: 0.10", "direction: [1, 0, 0], distance: 0.10"))
    assert any("sideways" in f["hint"] or "passes through the wall" in f["hint"] for f in data["failures"])
    assert np.isfinite([f["amount"] for f in data["failures"]]).all()
