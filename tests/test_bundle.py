"""Replay bundles, seeds and restarts: a bundled run replays identically (also when a deadline cut
the original short), a changed or damaged bundle is told apart, and seed files and restarts do
what ``plan --seed-trajectory/--restarts/--workers`` promise."""

from __future__ import annotations

import io
import json
import types
import zipfile

import numpy as np
import pytest

from kpamctl.bundle import RunRecord, read_bundle, replay_bundle, write_bundle
from kpamctl.bundle.names import _sha
from kpamctl.object_model import object_from_npz, object_to_npz
from kpamctl.errors import InputError
from kpamctl.object_model import load_object, save_object_json
from kpamctl.plan.planner import plan, world_for
from kpamctl.plan.restarts import plan_restarts
from kpamctl.plan.seeds import fit_seed, load_seed_trajectory
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"
FRAME = REPO / "examples" / "mug_in_box.npz"


@pytest.fixture
def mug_file(tmp_path):
    path = tmp_path / "mug.json"
    save_object_json(mug_object(), path)
    return path


@pytest.fixture
def planned(tmp_path, run_cli, mug_file):
    """``kpamctl plan --object --bundle`` once: (trajectory file, bundle file)."""
    out, bundle = tmp_path / "t.json", tmp_path / "run.kpam.zip"
    result = run_cli("plan", SPEC, "--object", mug_file, "-o", out, "--bundle", bundle)
    assert result.code == 0, result.err
    return out, bundle


def test_replay_of_a_bundle_is_identical(planned, run_cli, tmp_path):
    out, bundle = planned
    again = tmp_path / "again.json"
    result = run_cli("replay", bundle, "-o", again)
    assert result.code == 0, result.out + result.err
    assert "identical: the replay reproduces the recorded result to 1e-9" in result.out
    a, b = json.loads(out.read_text()), json.loads(again.read_text())
    assert [k["q"] for k in a["knots"]] == [k["q"] for k in b["knots"]] and [k["t"] for k in a["knots"]] == [k["t"] for k in b["knots"]]


def test_a_bundle_holds_what_the_run_used(planned):
    _, path = planned
    b = read_bundle(path)
    m = b.manifest
    assert {"kpamctl", "python", "numpy", "pin", "coal", "toppra", "clarabel"} <= set(m["versions"])
    assert m["spec"] in b.files and b.files[m["spec"]] == SPEC.read_bytes()
    assert {"resolved/robot.urdf", "resolved/scene.json", "resolved/solver_profile.json", "perception/object.npz",
            "result/trajectory.json", "result/report.json", m["inputs"]["object"]} <= set(b.files)
    assert json.loads(b.files["resolved/solver_profile.json"])["sqp"]["time_limit_s"] == 8.0
    assert m["result"]["control"]["attempts"][-1]["feasible"] is True


def test_object_models_round_trip_exactly():
    obj = mug_object()
    obj.expected_error = {"bottom_center": 0.002}
    back = object_from_npz(object_to_npz(obj))
    assert all(np.array_equal(back.keypoints[k], v) for k, v in obj.keypoints.items())
    assert np.array_equal(back.occupancy.occupancy, obj.occupancy.occupancy) and back.occupancy.voxel_size == obj.occupancy.voxel_size
    assert [p.vertices.tolist() for p in back.pieces] == [p.vertices.tolist() for p in obj.pieces]
    assert back.expected_error == {"bottom_center": 0.002} and back.envelope is None


def _rewrite(path, name: str, data: bytes, fix_sha: bool = True) -> None:
    with zipfile.ZipFile(path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    files[name] = data
    if fix_sha:
        manifest = json.loads(files["manifest.json"])
        manifest["files"][name] = _sha(data)
        files["manifest.json"] = json.dumps(manifest).encode()
    with zipfile.ZipFile(path, "w") as z:
        for n, d in files.items():
            z.writestr(n, d)


def test_a_result_that_does_not_reproduce_is_exit_5(planned, run_cli):
    _, bundle = planned
    traj = json.loads(read_bundle(bundle).files["result/trajectory.json"])
    traj["knots"][5]["q"][0] += 1e-6  # as if recorded by a planner that differs at the µrad level
    _rewrite(bundle, "result/trajectory.json", json.dumps(traj).encode())
    result = run_cli("replay", bundle)
    assert result.code == 5, result.out + result.err
    assert "does not reproduce" in result.err and "q 1e-06" in result.out


def test_a_damaged_bundle_is_an_input_error(planned, run_cli):
    _, bundle = planned
    _rewrite(bundle, "spec/mug_in_box.yaml", b"task: tampered\n", fix_sha=False)
    result = run_cli("replay", bundle)
    assert result.code == 3 and "does not match its sha256" in result.err


def test_replay_does_not_depend_on_the_wall_clock(tmp_path, monkeypatch, mug_file):
    """Under heavy load the SQP's time limit cuts attempts short; the bundle records how many
    iterations each got and the replay repeats exactly those, whatever its own clock says."""
    import kpamctl.optim.sqp as sqp

    task, obj = load_task(SPEC), load_object(mug_file)
    clock = {"t": 0.0}

    def loaded_clock() -> float:  # every look at the clock finds 5 s gone: the 8 s limit allows one iteration
        clock["t"] += 5.0
        return clock["t"]

    monkeypatch.setattr(sqp, "time", types.SimpleNamespace(perf_counter=loaded_clock))
    cut = plan(task, obj)
    monkeypatch.undo()
    attempts = cut.report.control["attempts"]
    assert attempts and all(a["iterations"] == 1 for a in attempts)
    free = plan(task, obj)  # the same run on an idle machine converges differently
    assert free.report.control["attempts"] != attempts
    path = tmp_path / "cut.kpam.zip"
    write_bundle(path, RunRecord(task, {"command": "plan"}, object_file=mug_file, obj=obj, result=cut))
    replayed = replay_bundle(path)
    assert replayed.identical, replayed.to_dict()
    assert replayed.status == cut.report.status
    if cut.trajectory is not None:
        assert max(replayed.max_difference.values()) <= 1e-9


def test_a_preflight_failure_is_bundled_and_replays(tmp_path, run_cli, mug_file):
    spec = tmp_path / "bad.yaml"
    spec.write_text(SPEC.read_text().replace("q: [0.0, 0.4,", "q: [3.5, 0.4,"))
    bundle = tmp_path / "bad.kpam.zip"
    assert run_cli("plan", spec, "--object", mug_file, "-o", tmp_path / "t.json", "--bundle", bundle).code == 4
    assert read_bundle(bundle).manifest["result"]["status"] == "preflight_failed"
    result = run_cli("replay", bundle)
    assert result.code == 0 and "replayed: preflight_failed (recorded preflight_failed)" in result.out


# ------------------------------------------------------------------------------ seeds and restarts

JOINTS = world_for(load_task(SPEC))[0].joint_names


def test_seed_files_in_every_accepted_form(tmp_path, planned):
    out, _ = planned
    rows = load_seed_trajectory(out, JOINTS)
    assert rows.shape == (30, 7)
    (tmp_path / "rows.json").write_text(json.dumps(rows.tolist()))
    (tmp_path / "qs.json").write_text(json.dumps([{"q": r} for r in rows.tolist()]))
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", header=",".join(JOINTS), comments="")
    (tmp_path / "rows.csv").write_text(buf.getvalue())
    (tmp_path / "bare.csv").write_text("\n".join(",".join(repr(v) for v in r) for r in rows.tolist()))
    for name in ("rows.json", "qs.json", "rows.csv", "bare.csv"):
        assert np.array_equal(load_seed_trajectory(tmp_path / name, JOINTS), rows), name


@pytest.mark.parametrize("text, message", [
    ("0,0,0\n1,1,1\n", "row 1 has 3 values; the robot has 7 joints"),
    ("a,b,c,d,e,f,g\n" + "0,0,0,0,0,0,0\n" * 2, "does not match the robot's joint names"),
    ("0,0,0,0,0,0,0\n", "needs at least 2 joint rows"),
    ("0,0,0,0,0,0,0\n0,0,0,nan,0,0,0\n", "row 2 has a non-finite value"),
])
def test_bad_seed_files_are_input_errors_naming_the_row(tmp_path, text, message):
    path = tmp_path / "seed.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_seed_trajectory(path, JOINTS)


def test_a_bad_seed_file_on_the_command_line_is_exit_3(tmp_path, run_cli, mug_file):
    seed = tmp_path / "seed.json"
    seed.write_text("{not json")
    out = tmp_path / "t.json"
    result = run_cli("plan", SPEC, "--object", mug_file, "-o", out, "--seed-trajectory", seed)
    assert result.code == 3 and "not valid JSON" in result.err and not out.exists()


def test_fit_seed_resamples_other_lengths_by_joint_distance():
    seed = np.array([[0.0] * 7, [1.0] * 7, [3.0] * 7])
    fitted = fit_seed(seed, 5)
    assert fitted.shape == (5, 7) and np.allclose(fitted[:, 0], [0.0, 0.75, 1.5, 2.25, 3.0])
    assert np.array_equal(fit_seed(seed, 3), seed)


def test_warm_start_from_a_previous_plan(planned, run_cli, tmp_path, mug_file):
    out, _ = planned
    again = tmp_path / "warm.json"
    result = run_cli("plan", SPEC, "--object", mug_file, "-o", again, "--seed-trajectory", out)
    assert result.code == 0, result.err
    report = json.loads(again.read_text())["report"]
    assert report["route"] == "seed" and report["control"]["attempts"] == [{"grasp": 0, "route": "seed", "iterations": report["sqp_iterations"], "feasible": True}]
    assert report["sqp_iterations"] <= json.loads(out.read_text())["report"]["sqp_iterations"]


def test_restarts_keep_the_feasible_plan_of_least_cost_and_replay(tmp_path, mug_file):
    task, obj = load_task(SPEC), load_object(mug_file)
    best = plan_restarts(task, obj, restarts=3, workers=1)
    outcomes = best.report.restarts
    assert [r["restart"] for r in outcomes] == [0, 1, 2]
    feasible = [r for r in outcomes if r["status"] == "success"]
    assert best.report.cost == min(r["cost"] for r in feasible) and best.trajectory.report["restarts"] == outcomes
    path = tmp_path / "restarts.kpam.zip"
    write_bundle(path, RunRecord(task, {"command": "plan"}, object_file=mug_file, obj=obj, result=best, restarts=3))
    assert replay_bundle(path).identical


@pytest.mark.slow  # spawned workers import kpamctl afresh: ~15 s on two busy cores
def test_restarts_in_worker_processes_match_the_serial_ones(tmp_path, run_cli, mug_file):
    out = tmp_path / "t.json"
    result = run_cli("plan", SPEC, "--object", mug_file, "-o", out, "--restarts", "2", "--workers", "2")
    assert result.code == 0, result.err
    parallel = json.loads(out.read_text())["report"]
    serial = plan_restarts(load_task(SPEC), load_object(mug_file), restarts=2, workers=1).report
    assert [r["cost"] for r in parallel["restarts"]] == [r["cost"] for r in serial.restarts]


@pytest.mark.slow
def test_replay_of_an_rgbd_bundle(tmp_path, run_cli):
    out, bundle = tmp_path / "a.json", tmp_path / "a.kpam.zip"
    assert run_cli("plan", SPEC, "--rgbd", FRAME, "-o", out, "--bundle", bundle).code == 0
    result = run_cli("replay", bundle)
    assert result.code == 0 and "identical" in result.out and "perception" in result.out
