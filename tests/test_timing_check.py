"""The timing check: TOPP-RA's result sampled densely against the velocity and acceleration
limits; what TOPP-RA alone leaves above them is found, the timed path keeps within them, and a
violation makes the plan fail rather than warn."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.plan import planner
from kpamctl.plan.timing import TimedPath, _stretch, check_timing, limits, time_path
from kpamctl.robot.model import RobotModel
from kpamctl.spec.validate import load_task
from tests.conftest import REPO
from tests.test_planner import mug_object

ROBOT = RobotModel.builtin("iiwa14_wsg50")


def wavy_path(n: int = 30) -> np.ndarray:
    """A smooth 7-joint path with large, unequal motions (rad)."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    start = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0])
    return start + np.sin(np.pi * t * np.array([1, 2, 1, 3, 1, 2, 4])) * np.array([1.0, 0.5, 0.8, 0.4, 1.0, 0.6, 1.2])


def test_topp_ra_alone_exceeds_the_limits_between_grid_points_and_the_check_sees_it():
    v, a = limits(ROBOT.velocity_limits)
    raw, _, _ = _stretch(wavy_path(), v, a, 0.0, 60)
    check = check_timing(TimedPath(np.zeros(30), [raw], v, a), ROBOT.joint_names)
    assert not check.ok and check.worst > 1.05
    assert check.where[1] == "acceleration" and "limit by" in check.message()


def test_the_timed_path_keeps_every_joint_within_its_limits():
    timed = time_path(wavy_path(), ROBOT.velocity_limits, dwell={10: 0.5, 20: 0.5})
    check = check_timing(timed, ROBOT.joint_names)
    assert check.ok and check.worst <= 1.0
    report = check.to_dict()
    assert set(report["velocity_ratio"]) == set(ROBOT.joint_names) == set(report["acceleration_ratio"])
    assert max(report["velocity_ratio"].values()) <= 1.0 and max(report["acceleration_ratio"].values()) <= 1.0
    assert max(timed.slowdowns) > 1.0  # it had to slow down: TOPP-RA alone broke them
    assert check.samples > 1000
    assert np.all(np.diff(timed.times) >= 0) and timed.times[0] == 0.0


def test_the_check_judges_speed_independently_of_how_the_path_was_timed():
    timed = time_path(wavy_path(), ROBOT.velocity_limits)
    fast = TimedPath(timed.times / 2, [s.slowed(0.5) for s in timed.stretches], timed.velocity_limits, timed.acceleration_limits)
    slow, quick = check_timing(timed), check_timing(fast)
    # twice as fast: speeds double, accelerations quadruple
    assert quick.velocity == pytest.approx(2 * slow.velocity, rel=1e-9)
    assert quick.acceleration == pytest.approx(4 * slow.acceleration, rel=1e-9)
    assert not quick.ok


def test_the_arm_rests_at_dwell_knots():
    path = wavy_path()
    path = np.insert(path, 11, path[10], axis=0)  # the gripper closes at knot 10: knot 11 repeats it
    timed = time_path(path, ROBOT.velocity_limits, dwell={10: 0.5})
    assert timed.times[11] - timed.times[10] == pytest.approx(0.5)
    for stretch in timed.stretches:
        t, _, qd, _ = stretch.sample()
        assert np.abs(qd[0]).max() == 0.0 and np.abs(qd[-1]).max() < 1e-9  # rest to rest


def test_a_timing_violation_fails_the_plan(monkeypatch):
    """With the check made to find a violation, plan() writes nothing and says which joint."""
    task = load_task(REPO / "specs" / "mug_in_box.yaml")

    def too_fast(*args, **kwargs):
        timed = time_path(*args, **kwargs)
        return TimedPath(timed.times / 2, [s.slowed(0.5) for s in timed.stretches], timed.velocity_limits, timed.acceleration_limits)

    monkeypatch.setattr(planner, "time_path", too_fast)
    result = planner.plan(task, mug_object())
    assert result.trajectory is None and result.report.status == "timing_violation"
    assert result.report.timing["ok"] is False and result.report.timing["worst_ratio"] > 1.0
    assert "limit by" in result.report.message and result.report.violated == ["timing"]


def test_a_plan_reports_its_worst_ratio_per_joint():
    result = planner.plan(load_task(REPO / "specs" / "mug_in_box.yaml"), mug_object())
    assert result.report.status == "success"
    timing = result.trajectory.report["timing"]
    assert timing["ok"] and timing["worst_ratio"] <= 1.0
    assert len(timing["velocity_ratio"]) == len(ROBOT.joint_names)


def test_toppra_loads_without_pyplot_and_its_plt_still_works():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from kpamctl.plan.timing import _toppra\n"
        "_toppra()\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib was imported'\n"
        "import toppra.algorithm.algorithm as alg\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import matplotlib.pyplot as plt\n"
        "assert alg.plt.figure is plt.figure\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
