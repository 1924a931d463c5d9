"""Hostile trajectories, and what reads them (check, simulate, view, plan --seed-trajectory): every
malformed number, shape, limit or file name is a located input error (exit 3), never an internal
error, a hang or a silently wrong result; nothing is written, and MuJoCo keeps its log to itself.

One valid trajectory is built without planning (a straight approach, a grasp, a lift, with the
spec and a mug embedded) and each test perturbs one field of it."""

from __future__ import annotations

import base64
import copy
import json
import re
import time

import numpy as np
import pytest

from kpamctl.limits import (
    MAX_COORDINATE_M,
    MAX_DOCUMENT_BYTES,
    MAX_GRID_VOXELS,
    MAX_INTEGER_DIGITS,
    MAX_KNOTS,
    MAX_TRAJECTORY_S,
    MAX_YAML_DEPTH,
)
from kpamctl.object_model import save_object_json
from kpamctl.plan.embed import embed
from kpamctl.plan.trajectory import Knot, Trajectory, load_trajectory
from kpamctl.spec.validate import load_task
from kpamctl.transforms import make_transform, rotation_rpy
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"
JOINTS = [f"iiwa_joint_{i}" for i in range(1, 8)]
HOME = [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]
SECRET = "root:x:0:0:do-not-echo-this-line"


@pytest.fixture(scope="module")
def base() -> dict:
    """A valid trajectory's JSON data: 4 knots (approach, grasp open, grasp closed, lift), a rigid
    grasp, keypoints, the spec and a 32³ mug embedded."""
    q = np.array(HOME)
    knots = [Knot(0.5 * i, q + 0.05 * i, g, phase) for i, (g, phase) in
             enumerate([(0.11, "approach"), (0.11, "grasp"), (0.05, "grasp"), (0.05, "lift")])]
    obj = mug_object()
    traj = Trajectory(robot="iiwa14_wsg50", joint_names=JOINTS, knots=knots,
                      T_ee_object=make_transform(rotation_rpy([np.pi, 0.0, 0.3]), [0.0, 0.0, 0.09]),
                      keypoints=obj.keypoints, task="mug_in_box", spec=str(SPEC), report={"status": "success"},
                      embedded=embed(load_task(SPEC), obj))
    return traj.to_dict()


def _write(tmp_path, data: dict, name: str = "t.json") -> str:
    path = tmp_path / name
    path.write_text(json.dumps(data, indent=1))
    return str(path)


def _perturbed(tmp_path, base: dict, change) -> str:
    """``base`` with ``change(data)`` applied, written as t.json."""
    data = copy.deepcopy(base)
    change(data)
    return _write(tmp_path, data)


def _refused(result, file: str, *needles: str) -> None:
    """Exit 3 with a message naming ``file`` and every needle, and no internal error."""
    assert result.code == 3, result.out + result.err
    assert file in result.err and "internal error" not in result.err and "Traceback" not in result.err
    for needle in needles:
        assert needle in result.err, result.err


def _located(result, file: str, where: str) -> None:
    """The message is ``FILE:LINE:COL: error: WHERE: …``."""
    assert re.search(rf"{re.escape(file)}:\d+:\d+: error: {re.escape(where)}: ", result.err), result.err


def test_the_unperturbed_trajectory_is_valid(tmp_path, base):
    traj = load_trajectory(_write(tmp_path, base))
    assert len(traj.knots) == 4 and traj.T_ee_object is not None and traj.embedded["object"]["category"] == "mug"


# ------------------------------------------------------------------------------ numbers


@pytest.mark.parametrize("literal, where", [
    ("Infinity", "$.knots[3].t"),  # the last knot: no time going backwards to hide it
    ("NaN", "$.knots[3].t"),
    ("-Infinity", "$.knots[3].t"),
    ("1e400", "$.knots[3].t"),  # parses as inf
])
def test_non_finite_time_is_refused_located(tmp_path, base, run_cli, literal, where):
    text = json.dumps(base, indent=1).replace('"t": 1.5', f'"t": {literal}')
    path = tmp_path / "t.json"
    path.write_text(text)
    result = run_cli("check", path)
    _refused(result, str(path), "is not a finite number")
    _located(result, str(path), where)


@pytest.mark.parametrize("field, where", [
    (lambda d: d["knots"][1]["q"].__setitem__(2, float("nan")), "$.knots[1].q[2]"),
    (lambda d: d["knots"][2].__setitem__("gripper", float("inf")), "$.knots[2].gripper"),
    (lambda d: d["grasp"]["T_ee_object"][0].__setitem__(0, float("nan")), "$.grasp.T_ee_object[0][0]"),
    (lambda d: d["keypoints"]["top_center"].__setitem__(1, float("nan")), "$.keypoints.top_center[1]"),
    (lambda d: d["embedded"]["object"]["occupancy"].__setitem__("voxel_size", float("nan")), "$.embedded.object.occupancy.voxel_size"),
])
def test_nan_anywhere_is_refused_located(tmp_path, base, run_cli, field, where):
    path = _perturbed(tmp_path, base, field)
    result = run_cli("check", path)
    _refused(result, path, "is not a finite number")
    _located(result, path, where)


def test_an_integer_of_400_digits_is_refused_not_an_overflow(tmp_path, base, run_cli):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(base, indent=1).replace('"t": 1.5', '"t": ' + "9" * 400))
    result = run_cli("check", path)
    _refused(result, str(path), f"more than {MAX_INTEGER_DIGITS} digits")
    _located(result, str(path), "$.knots[3].t")


def test_huge_positions_are_refused(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: d["grasp"]["T_ee_object"][1].__setitem__(3, 1e9))
    result = run_cli("check", path)
    _refused(result, path, f"within {MAX_COORDINATE_M:g} m")
    _located(result, path, "$.grasp.T_ee_object")
    path = _perturbed(tmp_path, base, lambda d: d["keypoints"]["top_center"].__setitem__(0, 1e9))
    result = run_cli("check", path)
    _refused(result, path)
    _located(result, path, "$.keypoints.top_center[0]")


def test_joints_outside_their_limits_are_refused_before_the_dense_check(tmp_path, base, run_cli):
    """q = 1e300 used to keep the dense check subdividing forever."""
    path = _perturbed(tmp_path, base, lambda d: d["knots"][2]["q"].__setitem__(0, 1e300))
    t0 = time.perf_counter()
    result = run_cli("check", path)
    assert time.perf_counter() - t0 < 10
    _refused(result, path, "$.knots[2].q[0]", "iiwa_joint_1", "limits")


def test_a_gripper_opening_past_the_gripper_is_refused(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: d["knots"][0].__setitem__("gripper", 5.0))
    _refused(run_cli("check", path), path, "$.knots[0].gripper", "opening")


def test_joint_names_of_another_robot_are_refused_not_a_name_error(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: d.__setitem__("joint_names", [f"a{i}" for i in range(7)]))
    result = run_cli("check", path)
    _refused(result, path, "$.joint_names", "iiwa14_wsg50")
    assert "NameError" not in result.err


def test_a_trajectory_past_the_time_limit_is_refused(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: d["knots"][3].__setitem__("t", MAX_TRAJECTORY_S + 1))
    result = run_cli("check", path)
    _refused(result, path, f"at most {MAX_TRAJECTORY_S:g} s")
    _located(result, path, "$.knots[3].t")


def test_more_knots_than_the_limit_are_refused_before_the_schema(tmp_path, base, run_cli):
    knot = base["knots"][0]
    data = {**base, "knots": [{**knot, "t": 0.01 * i} for i in range(MAX_KNOTS + 1)]}
    data.pop("grasp")
    path = tmp_path / "t.json"
    path.write_text(json.dumps(data))
    t0 = time.perf_counter()
    result = run_cli("check", path)
    assert time.perf_counter() - t0 < 10
    _refused(result, str(path), f"at most {MAX_KNOTS}")
    _located(result, str(path), "$.knots")


# ------------------------------------------------------------------------------ shapes


@pytest.mark.parametrize("field, where, needle", [
    (lambda d: d["knots"][1].__setitem__("q", HOME[:5]), "$.knots[1].q", "has 5 values; the trajectory has 7 joints"),
    (lambda d: d["grasp"].__setitem__("T_ee_object", d["grasp"]["T_ee_object"][:3]), "$.grasp.T_ee_object", "exactly 4 items, got 3"),
    (lambda d: d["grasp"]["T_ee_object"].__setitem__(2, [0.0, 1.0, 0.0]), "$.grasp.T_ee_object[2]", "got 3"),
    (lambda d: d["grasp"]["T_ee_object"].__setitem__(3, [0.0, 0.0, 1.0, 1.0]), "$.grasp.T_ee_object", "the last row must be [0, 0, 0, 1]"),
    (lambda d: d["grasp"]["T_ee_object"][0].__setitem__(0, 2.0), "$.grasp.T_ee_object", "not orthonormal"),
    (lambda d: d["grasp"].__setitem__("T_ee_object", np.diag([1.0, 1.0, -1.0, 1.0]).tolist()), "$.grasp.T_ee_object", "a reflection"),
    (lambda d: d["keypoints"].__setitem__("top_center", [0.1, 0.2]), "$.keypoints.top_center", "exactly 3 items, got 2"),
    (lambda d: d["embedded"]["object"]["keypoints"].__setitem__("top_center", [0.1, 0.2]), "$.embedded.object.keypoints.top_center", "got 2"),
])
def test_lying_shapes_are_refused_located(tmp_path, base, run_cli, field, where, needle):
    path = _perturbed(tmp_path, base, field)
    result = run_cli("check", path)
    _refused(result, path, needle)
    _located(result, path, where)


def _occupancy(d: dict) -> dict:
    return d["embedded"]["object"]["occupancy"]


@pytest.mark.parametrize("field, where, needle", [
    (lambda d: _occupancy(d).__setitem__("shape", [33, 32, 32]), "$.embedded.object.occupancy.bits", "the shape 33×32×32 needs 4224"),
    (lambda d: _occupancy(d).__setitem__("shape", [32, 32]), "$.embedded.object.occupancy.shape", "got 2"),
    (lambda d: _occupancy(d).__setitem__("bits", "!!not base64!!"), "$.embedded.object.occupancy.bits", "not base64"),
    (lambda d: _occupancy(d).__setitem__("bits", base64.b64encode(bytes(32 ** 3 // 8)).decode()), "$.embedded.object.occupancy.bits",
     "no voxel is occupied"),
    (lambda d: _occupancy(d).__setitem__("origin", [0.0, 0.0]), "$.embedded.object.occupancy.origin", "got 2"),
    (lambda d: d["embedded"]["object"].__setitem__("category", "cat"), "$.embedded.object.category", "unknown category 'cat'"),
    (lambda d: d["embedded"]["object"].pop("category"), "$.embedded.object", "missing required field 'category'"),
    (lambda d: d["embedded"]["object"]["keypoints"].__setitem__("toe", [0.0, 0.0, 0.0]), "$.embedded.object.keypoints.toe", "no keypoint 'toe'"),
    (lambda d: d["embedded"]["object"].pop("occupancy"), "$.embedded.object", "has no geometry"),
])
def test_a_lying_embedded_object_is_refused_located(tmp_path, base, run_cli, field, where, needle):
    path = _perturbed(tmp_path, base, field)
    result = run_cli("check", path)
    _refused(result, path, needle)
    _located(result, path, where)


def test_a_huge_declared_grid_is_refused_before_any_allocation(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: _occupancy(d).__setitem__("shape", [100000, 100000, 100000]))
    t0 = time.perf_counter()
    result = run_cli("check", path)
    assert time.perf_counter() - t0 < 10
    _refused(result, path, f"at most {MAX_GRID_VOXELS}")
    _located(result, path, "$.embedded.object.occupancy.shape")


@pytest.mark.parametrize("pieces, where, needle", [
    ([], "$.embedded.object.pieces", "at least 1 items"),
    ([[]], "$.embedded.object.pieces[0]", "at least 4 items"),
    ([[[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, float("nan")]]], "$.embedded.object.pieces[0][3][2]", "not a finite number"),
])
def test_empty_or_nan_embedded_pieces_are_refused(tmp_path, base, run_cli, pieces, where, needle):
    def change(d):
        d["embedded"]["object"].pop("occupancy")
        d["embedded"]["object"]["pieces"] = pieces

    path = _perturbed(tmp_path, base, change)
    result = run_cli("check", path)
    _refused(result, path, needle)
    _located(result, path, where)


def test_scattered_embedded_voxels_are_refused_by_the_piece_limit(tmp_path, base, run_cli):
    rng = np.random.default_rng(0)
    occ = rng.random((64, 64, 64)) < 0.5  # one box per voxel, nearly: tens of thousands of pieces

    def change(d):
        d["embedded"]["object"]["occupancy"] = {"shape": [64, 64, 64], "origin": [0.5, -0.2, 0.0], "voxel_size": 0.004,
                                                "bits": base64.b64encode(np.packbits(occ.ravel())).decode()}

    path = _perturbed(tmp_path, base, change)
    t0 = time.perf_counter()
    result = run_cli("check", path)
    assert time.perf_counter() - t0 < 10
    _refused(result, path, "$.embedded.object.occupancy", "MAX_OBJECT_PIECES")


# ------------------------------------------------------------------------------ files


def test_deep_nesting_is_refused_located_not_a_recursion_error(tmp_path, run_cli):
    path = tmp_path / "t.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    result = run_cli("check", path)
    _refused(result, str(path), f"nested deeper than {MAX_YAML_DEPTH} levels")
    assert re.search(rf"{re.escape(str(path))}:1:\d+: error: ", result.err)


def test_a_file_past_the_size_limit_is_refused_unread(tmp_path, run_cli):
    path = tmp_path / "t.json"
    with path.open("wb") as f:
        f.truncate(MAX_DOCUMENT_BYTES + 1)  # sparse: nothing is written, and nothing may be read
    t0 = time.perf_counter()
    result = run_cli("check", path)
    assert time.perf_counter() - t0 < 5
    _refused(result, str(path), f"at most {MAX_DOCUMENT_BYTES >> 20} MiB")


def test_broken_json_is_located(tmp_path, base, run_cli):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(base, indent=1)[:-40])
    result = run_cli("check", path)
    _refused(result, str(path), "syntax error")
    assert re.search(rf"{re.escape(str(path))}:\d+:\d+: error: ", result.err)


def _naming_spec(tmp_path, base: dict, spec: str) -> str:
    data = copy.deepcopy(base)
    data.pop("embedded")
    data["spec"] = spec
    return _write(tmp_path, data)


def test_a_spec_field_naming_a_non_yaml_file_is_refused_without_reading_it(tmp_path, base, run_cli):
    secret = tmp_path / "passwd"
    secret.write_text(SECRET + "\n" + SECRET + "\n")
    path = _naming_spec(tmp_path, base, str(secret))
    result = run_cli("check", path)
    _refused(result, path, "$.spec", "not a .yaml/.yml file")
    assert "do-not-echo" not in result.err


def test_a_yaml_named_spec_that_is_not_yaml_is_reported_without_its_text(tmp_path, base, run_cli):
    secret = tmp_path / "passwd.yaml"
    secret.write_text(SECRET + "\n" + SECRET + "\n")
    path = _naming_spec(tmp_path, base, str(secret))
    result = run_cli("check", path)
    _refused(result, str(secret), f"{secret}:1:1: error: $: not a YAML task spec", path)
    assert "do-not-echo" not in result.err


def test_a_missing_named_spec_is_refused(tmp_path, base, run_cli):
    path = _naming_spec(tmp_path, base, "nowhere.yaml")
    _refused(run_cli("check", path), path, "$.spec", "not found")


def test_view_of_a_nan_trajectory_writes_no_page(tmp_path, base, run_cli):
    path = _perturbed(tmp_path, base, lambda d: d["knots"][1]["q"].__setitem__(0, float("nan")))
    page = tmp_path / "plan.html"
    result = run_cli("view", path, "-o", page)
    _refused(result, path, "$.knots[1].q[0]")
    assert not page.exists()


# ------------------------------------------------------------------------------ simulate


@pytest.mark.parametrize("field, where", [
    (lambda d: d["knots"][1]["q"].__setitem__(3, float("nan")), "$.knots[1].q[3]"),
    (lambda d: d["grasp"]["T_ee_object"][1].__setitem__(3, float("nan")), "$.grasp.T_ee_object[1][3]"),
])
def test_simulate_refuses_nan_before_any_physics(tmp_path, base, run_cli, field, where):
    pytest.importorskip("kpamctl.sim")
    path = _perturbed(tmp_path, base, field)
    result = run_cli("simulate", path, "--truth", tmp_path / "frame.truth.npz")  # the trajectory is read first
    _refused(result, path, "is not a finite number")
    _located(result, path, where)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_mujoco_warnings_are_gathered_not_logged_into_the_current_folder(tmp_path, monkeypatch):
    """What simulate_plan runs its physics in: an unstable step warns (MuJoCo's default appends to
    ./MUJOCO_LOG.TXT); here the warning is gathered, the run counts as unstable, and the earlier
    handler comes back. (A whole simulate run that goes unstable needs a plan and a truth file: its
    NaN inputs are refused at the trajectory's boundary before any physics, above.)"""
    pytest.importorskip("kpamctl.sim")
    import mujoco

    from kpamctl.sim.simulate import _went_unstable, mujoco_warnings

    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>')
    data = mujoco.MjData(model)
    data.qpos[0] = np.nan
    before = mujoco.get_mju_user_warning()
    with mujoco_warnings() as seen:
        mujoco.mj_step(model, data)
    assert seen and "Nan, Inf or huge value in QPOS" in seen[0]
    assert _went_unstable(data)  # simulate_plan makes such a run an execution failure
    assert list(tmp_path.iterdir()) == []
    assert mujoco.get_mju_user_warning() is before


# ------------------------------------------------------------------------------ --seed-trajectory


@pytest.fixture(scope="module")
def object_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("obj") / "obj.json"
    save_object_json(mug_object(), path)
    return path


ROW = ",".join(map(str, HOME))


@pytest.mark.parametrize("name, text, needle", [
    ("s.csv", f"{ROW}\n{ROW.replace('1.3', 'nan')}\n", "row 2 has a non-finite value in column 6 (iiwa_joint_6): 'nan'"),
    ("s.csv", f"{ROW}\n{ROW.replace('1.3', '1e400')}\n", "row 2 has a non-finite value in column 6 (iiwa_joint_6): '1e400'"),
    ("s.json", json.dumps([HOME, HOME]).replace("1.3", "Infinity", 1), "row 1 has a non-finite value in column 6 (iiwa_joint_6): inf"),
    ("s.json", json.dumps([HOME, [1e300] + HOME[1:]]), "row 2 has a value outside its joint's limits in column 1 (iiwa_joint_1): 1e+300 rad"),
    ("s.json", json.dumps([HOME, HOME]).replace("0.4", "9" * 400, 1), "row 1 has a non-finite value in column 2 (iiwa_joint_2): an integer of 400 digits"),
    ("s.json", json.dumps([HOME, [True] + HOME[1:]]), "row 2 has a value that is not a number in column 1 (iiwa_joint_1): True"),
    ("s.csv", f"{ROW}\n{ROW.rsplit(',', 1)[0]}\n", "row 2 has 6 values; the robot has 7 joints"),
    ("s.csv", f"{ROW}\n" * (MAX_KNOTS + 1), f"{MAX_KNOTS + 1} joint rows; a seed trajectory has at most {MAX_KNOTS}"),
    ("s.json", "[" * 100_000 + "]" * 100_000, "nested too deep"),
])
def test_bad_seed_trajectories_are_refused_before_planning(tmp_path, run_cli, object_file, name, text, needle):
    seed = tmp_path / name
    seed.write_text(text)
    out = tmp_path / "planned.json"
    t0 = time.perf_counter()
    result = run_cli("plan", SPEC, "--object", object_file, "--seed-trajectory", seed, "-o", out)
    assert time.perf_counter() - t0 < 10
    _refused(result, f"{seed}: ", needle)
    assert not out.exists()
