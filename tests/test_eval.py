"""kpamctl eval: trials end to end, outcome tallies, the Markdown table, resuming, baselines, bad input."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from kpamctl.eval.trials import EvalSummary, TrialResult, markdown, run_eval, summarise
from kpamctl.eval.baselines import keypoints_only_object, object_for, template_object

SPEC = "specs/mug_in_box.yaml"


@pytest.fixture(scope="module")
def one_trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    summary = run_eval(SPEC, 1, seed=3, out_dir=out, geometries=["completion"], pages=False, progress=False)
    return out, summary


def test_eval_runs_a_trial_and_writes_table_summary_and_trial(one_trial):
    out, summary = one_trial
    trial = summary.trials["completion"][0]
    assert trial.seed == 2_000_003  # offset 3 into the test range
    assert trial.outcome in ("success", "grasp failure", "planning failure", "execution failure")
    assert set(trial.kp_err_mm) == {"bottom_center", "top_center", "handle_center"}
    assert all(0 <= e < 50 for e in trial.kp_err_mm.values())
    assert {"synth", "perceive", "plan"} <= set(trial.times_s)
    stored = json.loads((out / "trials" / "completion" / "2000003.json").read_text())
    assert stored["outcome"] == trial.outcome and stored["seed"] == 2_000_003
    if trial.trajectory:
        assert (out / trial.trajectory).is_file()
    table = (out / "results.md").read_text()
    assert "| geometry | trials | successes |" in table and "kPAM-SC" in table
    data = json.loads((out / "summary.json").read_text())
    assert data["n"] == 1 and data["rows"]["completion"]["trials"] == 1
    assert re.fullmatch(r"task=mug_in_box n=1 success=(0|1)\.000 geometry=completion", summary.last_line())
    # the frame and its truth are removed once judged
    assert not list((out / "frames").glob("*.npz"))


def test_eval_resumes_from_the_trial_files(one_trial):
    out, first = one_trial
    path = out / "trials" / "completion" / "2000003.json"
    before = path.stat().st_mtime_ns
    again = run_eval(SPEC, 1, seed=3, out_dir=out, geometries=["completion"], pages=False, progress=False)
    assert path.stat().st_mtime_ns == before  # reused, not rerun
    assert again.trials["completion"][0].outcome == first.trials["completion"][0].outcome


def _trial(seed: int, outcome: str, reason: str = "", plan: float = 1.0) -> TrialResult:
    return TrialResult(seed, "completion", outcome, reason, kp_err_mm={"a": 2.0, "b": 4.0}, times_s={"plan": plan, "perceive": 0.1})


def test_summary_counts_each_outcome_class_and_splits_execution_failures():
    trials = [_trial(1, "success", plan=1.0), _trial(2, "success", plan=3.0), _trial(3, "grasp failure", "closed finger 3 mm off"),
              _trial(4, "planning failure", "no feasible plan"), _trial(5, "execution failure", "collision: a vs b"),
              _trial(6, "execution failure", "target missed: containment")]
    row = summarise(trials)
    assert row["trials"] == 6 and row["successes"] == 2 and row["success_rate"] == pytest.approx(2 / 6)
    assert (row["grasp_failures"], row["planning_failures"], row["execution_failures"]) == (1, 1, 2)
    assert (row["collisions"], row["targets_missed"]) == (1, 1)
    assert row["kp_mean_mm"] == pytest.approx(3.0)
    assert row["plan_median_s"] == pytest.approx(1.0)
    assert row["physics_success_rate"] is None


def test_markdown_lists_every_failed_trial_with_its_reason(tmp_path):
    trials = {"completion": [_trial(1, "success"), _trial(2, "execution failure", "collision: robot/x vs container/wall | deep")],
              "none": [TrialResult(1, "none", "planning failure", "no place pose"), TrialResult(2, "none", "success")]}
    summary = EvalSummary("mug_in_box", 2, ["completion", "none"], {g: summarise(t) for g, t in trials.items()}, trials,
                          tmp_path / "results.md", tmp_path / "summary.json")
    text = markdown(summary, SPEC, 0, 2)
    assert "--geometry completion --geometry none" in text
    assert "| kPAM (keypoints only) | 2 | 1 (50%) |" in text
    failed = [line for line in text.splitlines() if line.startswith("| completion |") or line.startswith("| none |")]
    assert len(failed) == 2
    assert "collision: robot/x vs container/wall / deep" in text  # a '|' in a reason cannot break the table


def test_physics_disagreements_are_listed_with_their_mode(tmp_path):
    """Trials where the kinematic judge and physics disagree, either way, are listed with why;
    failures are counted by physical mode, and the release heights and drops summarised."""
    def sim(success, mode=None, reason="", release=0.012, drop=0.013):
        return {"success": success, "failure": None if success else "execution failure", "mode": mode, "reason": reason,
                "release_height_m": release, "drop_m": drop}

    trials = [_trial(1, "success"), _trial(2, "success"), _trial(3, "grasp failure", "pad contacts 40° off antipodal"),
              _trial(4, "planning failure", "no feasible plan")]
    trials[0].physics = sim(True)
    trials[1].physics = sim(False, "tip-over", "not at the target: upright 50°", release=0.03, drop=0.05)
    trials[2].physics = sim(True)  # held in physics though the kinematic friction cone refused it
    row = summarise(trials)  # trial 4 never planned: no physics, agrees with nothing to disagree with
    assert row["physics_successes"] == 2 and row["physics_failure_modes"] == {"tip-over": 1}
    got = {d["seed"]: d for d in row["disagreements"]}
    assert set(got) == {2, 3}
    assert got[2]["kinematic"] == "success" and got[2]["mode"] == "tip-over" and "upright" in got[2]["why"]
    assert got[3]["physics"] == "success" and got[3]["mode"] == "kinematic only" and "antipodal" in got[3]["why"]
    assert row["release_height_mm"] == {"median": 12.0, "max": 30.0}
    assert row["drop_mm"]["max"] == pytest.approx(50.0)
    summary = EvalSummary("shoe_on_shelf", 4, ["completion"], {"completion": row}, {"completion": trials},
                          tmp_path / "results.md", tmp_path / "summary.json")
    text = markdown(summary, SPEC, 0, 2)
    assert "## Where the kinematic judge and physics disagree" in text
    assert "| completion | 2 | success | execution failure | tip-over |" in text
    assert "| kPAM-SC (keypoints + shape completion) | tip-over 1 | 12.0 / 30.0 | 13.0 / 50.0 |" in text


def test_eval_rejects_unknown_geometry_and_bad_spec(run_cli, tmp_path):
    r = run_cli("eval", SPEC, "--instances", "1", "-o", tmp_path / "e", "--geometry", "magic")
    assert r.code == 3 and "unknown geometry 'magic'" in r.err and "Traceback" not in r.err
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\ntask: [\n")
    r = run_cli("eval", bad, "--instances", "1", "-o", tmp_path / "e2")
    assert r.code == 3 and "bad.yaml" in r.err
    assert not (tmp_path / "e2" / "results.md").exists()


@pytest.fixture(scope="module")
def perception(tmp_path_factory):
    from kpamctl.perception.perceive import perceive
    from kpamctl.synth import synth_frame

    res = synth_frame(SPEC, 2_000_010, tmp_path_factory.mktemp("frame") / "f.npz", world="classic")
    return perceive(res.frame_path, "mug")


def test_keypoints_only_object_carries_the_keypoints_and_no_geometry(perception):
    obj = keypoints_only_object(perception)
    assert set(obj.keypoints) == {"bottom_center", "top_center", "handle_center"}
    (piece,) = obj.pieces  # one point-sized cube, at the lowest keypoint
    assert np.allclose(piece.hull_vertices.mean(axis=0), obj.keypoints["bottom_center"], atol=1e-9)
    assert np.ptp(piece.hull_vertices, axis=0).max() <= 0.001 + 1e-12
    # grasps come from what the camera saw: the observed voxels, fewer than the completed object's
    assert obj.occupancy.occupancy.sum() < perception.occupancy.occupancy.sum()
    assert obj.envelope.occupancy.sum() == 1


def test_template_object_is_a_posed_template_near_the_observation(perception):
    obj = template_object(perception)
    completed = object_for(perception, "completion")
    assert obj.occupancy.occupancy.any() and obj.envelope.occupancy.any()
    centre = lambda g: g.centers(np.argwhere(g.occupancy)).mean(axis=0)  # noqa: E731
    assert np.linalg.norm(centre(obj.envelope) - centre(completed.envelope)) < 0.02
    assert obj.keypoints.keys() == completed.keypoints.keys()


def test_the_oracle_plans_with_the_true_object_on_the_same_instance(tmp_path):
    summary = run_eval(SPEC, 1, seed=3, out_dir=tmp_path, geometries=["completion", "oracle"], pages=False, progress=False)
    perceived, oracle = summary.trials["completion"][0], summary.trials["oracle"][0]
    assert oracle.seed == perceived.seed == 2_000_003
    assert oracle.outcome == "success", oracle.reason  # the true mug in the box: the task is feasible
    assert set(oracle.kp_err_mm) == set(perceived.kp_err_mm) and not any(oracle.kp_err_mm.values())
    assert "oracle (the true object: an upper bound)" in (tmp_path / "results.md").read_text()
    with pytest.raises(Exception, match="truth file"):
        object_for(None, "oracle")
