"""The campaign executors (kpamctl.eval.executor): the local process pool and Ray give the same
results; a Ray worker killed mid-job has its job retried, and a job whose worker dies on every
retry is an infrastructure failure; kpamctl eval on Ray matches the default executor trial for trial."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from kpamctl.eval.executor import run_jobs

ray = pytest.importorskip("ray")
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the jobs below travel by value to the workers


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False, _node_ip_address="127.0.0.1")
    yield
    ray.shutdown()


def square(x: int) -> int:
    return x * x


def die_once(marker: str, x: int) -> int:
    """Kills its own worker process the first time it runs for ``marker``."""
    m = Path(marker)
    if not m.exists():
        m.write_text("died")
        os._exit(1)
    return x + 100


def always_die(x: int) -> int:
    os._exit(1)


def _collect(**kw):
    got: dict[int, object] = {}
    lost: dict[int, BaseException] = {}
    run_jobs(on_result=lambda i, r: got.__setitem__(i, r), on_failure=lambda i, e: lost.__setitem__(i, e), **kw)
    return got, lost


def test_both_backends_give_the_same_results(local_ray):
    jobs = [(i,) for i in range(6)]
    by_process, _ = _collect(fn=square, jobs=jobs, workers=2, executor="process")
    by_ray, lost = _collect(fn=square, jobs=jobs, workers=2, executor="ray")
    assert by_process == by_ray == {i: i * i for i in range(6)} and not lost


def test_a_killed_worker_has_its_job_retried_and_every_job_is_there_once(local_ray, tmp_path):
    jobs = [(str(tmp_path / "m2"), i) if i == 2 else (str(tmp_path / f"ok{i}"), i) for i in range(5)]
    for i in range(5):
        if i != 2:
            (tmp_path / f"ok{i}").write_text("no death here")
    got, lost = _collect(fn=die_once, jobs=jobs, workers=2, executor="ray")
    assert got == {i: i + 100 for i in range(5)} and not lost
    assert (tmp_path / "m2").read_text() == "died"  # the worker did die once


def test_a_job_whose_worker_always_dies_is_an_infrastructure_failure(local_ray):
    got, lost = _collect(fn=always_die, jobs=[(0,)], workers=1, executor="ray", retries=1)
    assert not got and list(lost) == [0]


def test_eval_on_ray_matches_the_default_executor(tmp_path, run_cli):
    ray.shutdown()  # the command starts (and stops) its own local Ray
    a = run_cli("eval", "specs/mug_in_box.yaml", "--instances", "1", "--seed", "0", "--no-pages", "-o", tmp_path / "a")
    b = run_cli("eval", "specs/mug_in_box.yaml", "--instances", "1", "--seed", "0", "--no-pages", "--executor", "ray",
                "--workers", "1", "-o", tmp_path / "b")
    assert a.code == b.code == 0, b.err
    assert a.out.strip().splitlines()[-1] == b.out.strip().splitlines()[-1]
    ta, tb = (json.loads((tmp_path / d / "trials" / "completion" / "2000000.json").read_text()) for d in "ab")
    assert (ta["outcome"], ta["reason"], ta["kp_err_mm"]) == (tb["outcome"], tb["reason"], tb["kp_err_mm"])
    if ta["trajectory"]:
        ka, kb = (json.loads((tmp_path / d / ta["trajectory"]).read_text())["knots"] for d in "ab")
        assert ka == kb


def test_an_unknown_executor_is_a_usage_error(tmp_path, run_cli):
    r = run_cli("eval", "specs/mug_in_box.yaml", "--instances", "1", "--executor", "dask", "-o", tmp_path / "x")
    assert r.code == 3 and "dask" in r.err
