"""The confident shape (the completion cut above the network's threshold) and the planning fallback
onto it when the network's own cut leaves no grasp or no feasible plan."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.errors import InputError, PreflightError
from kpamctl.object_model import CONFIDENT_CUTS, from_perception
from kpamctl.plan.perceived import plan_perceived
from kpamctl.plan.planner import PlanReport, PlanResult
from kpamctl.spec.validate import load_task
from tests.conftest import REPO

SPEC = REPO / "specs" / "shoe_on_shelf.yaml"


@pytest.fixture(scope="module")
def wide_shoe(tmp_path_factory):
    """Test seed 2000045 of the classic world: a shoe 88–95 mm across the heel, close to what the
    110 mm stroke can open around with 5 mm of room a side."""
    from kpamctl.perception.perceive import perceive
    from kpamctl.synth import synth_frame

    task = load_task(SPEC)
    res = synth_frame(SPEC, 2_000_045, tmp_path_factory.mktemp("wide") / "f.npz", world="classic")
    return task, perceive(res.frame_path, "shoe", workspace=task.workspace)


def _centres(grid) -> set[tuple[int, int, int]]:
    return {tuple(c) for c in np.round(grid.occupied_centers() / grid.voxel_size - 0.5).astype(int)}


def test_the_confident_shape_lies_inside_the_networks_cut(wide_shoe):
    _, perception = wide_shoe
    net = from_perception(perception)
    sure = from_perception(perception, confidence=0.7)
    assert net.shape_confidence is None and sure.shape_confidence == 0.7
    inner, outer = _centres(sure.envelope), _centres(net.envelope)
    assert inner < outer  # a strict subset on the same (aligned) world grid
    assert _centres(sure.occupancy) <= _centres(net.occupancy)
    assert all(np.array_equal(sure.keypoints[k], net.keypoints[k]) for k in net.keypoints)  # the target is the same
    with pytest.raises(InputError, match="probability"):
        from_perception(perception, confidence=1.5)


def _result(ok: bool, message: str = "") -> PlanResult:
    return PlanResult(object() if ok else None, PlanReport(status="success" if ok else "infeasible", message=message))


def test_no_grasp_on_the_networks_cut_falls_back_to_the_confident_shape(wide_shoe):
    _, perception = wide_shoe
    seen = []

    def planner(obj):
        seen.append(obj.shape_confidence)
        if obj.shape_confidence is None:
            raise PreflightError("grasp", "no grasp candidate the gripper can open around")
        return _result(obj.shape_confidence >= 0.8)

    kept = plan_perceived(perception, planner)
    assert seen == [None, *CONFIDENT_CUTS]  # in turn, until one plans
    assert kept.obj.shape_confidence == 0.8 and kept.result.trajectory is not None
    assert "cut at probability 0.8" in kept.result.report.notes[-1] and "no grasp candidate" in kept.result.report.notes[-1]


def test_the_first_outcome_stands_when_no_cut_plans(wide_shoe):
    _, perception = wide_shoe
    error = PreflightError("grasp", "no grasp candidate the gripper can open around")

    def refuses(obj):
        raise error if obj.shape_confidence is None else PreflightError("grasp", "still none")

    with pytest.raises(PreflightError) as caught:
        plan_perceived(perception, refuses)
    assert caught.value is error
    first = _result(False, "no feasible plan")
    kept = plan_perceived(perception, lambda obj: first if obj.shape_confidence is None else _result(False))
    assert kept.result is first and kept.obj.shape_confidence is None


def test_other_preflight_failures_are_not_retried(wide_shoe):
    _, perception = wide_shoe
    calls = []

    def planner(obj):
        calls.append(obj.shape_confidence)
        raise PreflightError("container", "the container cannot take the object")

    with pytest.raises(PreflightError, match="container"):
        plan_perceived(perception, planner)
    assert calls == [None]  # a smaller shape would only hide a container too small
    plain = _result(True)
    assert plan_perceived(perception, lambda obj: plain).result is plain  # a plan on the network's cut is kept


def _widened(perception, power: float = 0.4):
    """``perception`` with its envelope probabilities raised to ``power`` (< 1: every uncertain
    voxel more likely): the network's cut swells beyond what the stroke can open around, while the
    confident cuts of the new probabilities keep about the original cut."""
    import dataclasses

    from kpamctl.perception.resample import world_grid

    obs = perception.observation
    prob = np.stack([perception.prob_obs[0] ** power, perception.prob_obs[1]])
    occupancy, _ = world_grid(prob[0], obs.origin, obs.voxel_size, obs.T_world_obs, perception.thresholds["envelope"])
    return dataclasses.replace(perception, prob_obs=prob, occupancy=occupancy)


def test_a_shoe_cut_too_wide_for_the_stroke_is_planned_on_its_confident_shape(wide_shoe):
    from kpamctl.plan.planner import plan

    task, perception = wide_shoe
    swollen = _widened(perception)
    with pytest.raises(PreflightError) as caught:
        plan(task, from_perception(swollen))
    assert caught.value.check == "grasp"
    kept = plan_perceived(swollen, lambda obj: plan(task, obj))
    assert kept.result.trajectory is not None and kept.obj.shape_confidence in CONFIDENT_CUTS
    assert any("confident shape" in n for n in kept.result.report.notes)


def test_bundles_keep_the_shape_confidence(wide_shoe):
    from kpamctl.object_model import object_from_npz, object_to_npz

    _, perception = wide_shoe
    for level in (None, 0.7):
        back = object_from_npz(object_to_npz(from_perception(perception, confidence=level)))
        assert back.shape_confidence == level


def test_bundles_keep_the_observed_points_the_rim_grasps_read(wide_shoe):
    """A replay plans on the archived object: without the camera's points its rim grasps would open
    around another wall than the recorded run's."""
    from kpamctl.object_model import object_from_npz, object_to_npz

    _, perception = wide_shoe
    obj = from_perception(perception)
    assert obj.observed_points is not None and len(obj.observed_points) > 100
    assert np.array_equal(object_from_npz(object_to_npz(obj)).observed_points, obj.observed_points)
