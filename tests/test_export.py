"""kpamctl export: a plan in the forms controllers take (ROS JointTrajectory fields, CSV, npz),
checked by its schema and read back to the plan's own knots."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from kpamctl.plan.export import knot_derivatives, read_ros
from kpamctl.plan.planner import plan
from kpamctl.plan.trajectory import load_trajectory, save_trajectory
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    result = plan(load_task(SPEC), mug_object())
    assert result.trajectory is not None
    path = tmp_path_factory.mktemp("export") / "traj.json"
    save_trajectory(result.trajectory, path)
    return path, load_trajectory(path)


@pytest.mark.parametrize("name", ["t.ros.json", "t.ros.yaml"])
def test_ros_form_round_trips_to_the_plans_knots(planned, tmp_path, run_cli, name):
    path, traj = planned
    out = tmp_path / name
    result = run_cli("export", path, "--format", "ros", "-o", out)
    assert result.code == 0, result.err
    names, t, q = read_ros(out)  # schema-checked on the way in
    assert names == list(traj.joint_names)
    np.testing.assert_allclose(t, [k.t for k in traj.knots], atol=1e-9)
    np.testing.assert_allclose(q, [k.q for k in traj.knots], atol=1e-12)


def test_ros_form_has_the_joint_trajectory_fields_and_a_gripper_stream(planned, tmp_path, run_cli):
    path, traj = planned
    out = tmp_path / "t.json"
    assert run_cli("export", path, "-o", out).code == 0
    data = json.loads(out.read_text())
    point = data["joint_trajectory"]["points"][5]
    assert set(point) == {"positions", "velocities", "accelerations", "time_from_start"}
    assert set(point["time_from_start"]) == {"sec", "nanosec"}
    grip = data["gripper_trajectory"]
    assert grip["joint_names"] == ["wsg_finger_left_joint", "wsg_finger_right_joint"]
    assert [p["opening_m"] for p in grip["points"]] == [k.gripper for k in traj.knots]
    assert grip["points"][0]["positions"] == pytest.approx([0.5 * traj.knots[0].gripper] * 2)
    assert grip["grip_force_n"] == traj.grip_force


def test_a_malformed_ros_file_is_refused_naming_the_field(planned, tmp_path, run_cli):
    path, _ = planned
    out = tmp_path / "t.json"
    assert run_cli("export", path, "-o", out).code == 0
    data = json.loads(out.read_text())
    del data["joint_trajectory"]["points"][3]["velocities"]
    out.write_text(json.dumps(data))
    with pytest.raises(Exception, match=r"points\]?\[3\].*velocities|\$\.joint_trajectory\.points\[3\]"):
        read_ros(out)


def test_csv_and_npz_forms(planned, tmp_path, run_cli):
    path, traj = planned
    assert run_cli("export", path, "--format", "csv", "-o", tmp_path / "t.csv").code == 0
    rows = list(csv.reader((tmp_path / "t.csv").open()))
    assert rows[0] == ["time_s", *traj.joint_names, "gripper_opening_m"]
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(table[:, 0], [k.t for k in traj.knots])
    np.testing.assert_array_equal(table[:, 1:-1], [k.q for k in traj.knots])
    assert run_cli("export", path, "--format", "npz", "-o", tmp_path / "t.npz").code == 0
    with np.load(tmp_path / "t.npz") as z:
        assert z["q"].shape == z["qd"].shape == z["qdd"].shape == (len(traj.knots), len(traj.joint_names))
        assert list(z["joint_names"]) == list(traj.joint_names)
        np.testing.assert_allclose(z["qd"][[0, -1]], 0.0, atol=1e-12)  # rest to rest


def test_knot_velocities_are_zero_where_the_arm_dwells_and_follow_the_motion():
    t = np.array([0.0, 1.0, 2.0, 2.5, 3.0, 3.5])
    q = np.array([[0.0], [1.0], [2.0], [2.0], [1.5], [1.0]])  # rests from t = 2 to 2.5
    d = knot_derivatives(t, q)
    assert d.qd[2, 0] == pytest.approx(0.0) and d.qd[3, 0] == pytest.approx(0.0)
    assert d.qd[1, 0] > 0 > d.qd[4, 0]
    assert d.qd[0, 0] == 0.0 and d.qd[-1, 0] == 0.0


def test_export_of_a_missing_file_is_exit_3(tmp_path, run_cli):
    result = run_cli("export", tmp_path / "none.json", "-o", tmp_path / "o.json")
    assert result.code == 3 and "none.json" in result.err
