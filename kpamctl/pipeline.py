"""One ``plan`` run as a library call: the start check, perception or the object file, the plan
(with the confident-shape fallback on a perceived object), the observed points embedded for the
viewer. ``kpamctl plan`` is this plus its outputs; Python callers get the same run without the CLI.

Nothing is written here: the caller decides where the trajectory, report and bundle go.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kpamctl.bundle import RunRecord
from kpamctl.errors import PreflightError


@dataclass
class PlanRun:
    """A finished ``plan`` run: its record (inputs, object, result or pre-flight error, as a
    bundle stores it), how long loading or perceiving the object took (s) and what it came from."""

    record: RunRecord
    load_s: float
    source: Path | None
    """The object file or the RGBD frame; None when a pre-flight check stopped before either."""

    @property
    def result(self) -> Any | None:
        """The PlanResult, or None when a pre-flight check stopped the run (``record.error``)."""
        return self.record.result


def run_plan(spec: str | Path, *, object_file: Path | None = None, rgbd: Path | None = None,
             seed_trajectory: Path | None = None, restarts: int = 1, workers: int = 1,
             save_qp: Path | None = None, command: dict[str, Any] | None = None) -> PlanRun:
    """Plan ``spec`` for the object of ``object_file`` or perceived in the frame ``rgbd`` (exactly
    one). A pre-flight check's failure is recorded (``record.error``), not raised; bad inputs raise
    the project's input errors (exit 3). ``command``: the options to record (a bundle keeps them)."""
    from kpamctl.object_model import from_perception, load_object
    from kpamctl.plan.preflight import check_start
    from kpamctl.plan.restarts import plan_restarts
    from kpamctl.plan.seeds import seed_rows
    from kpamctl.spec.validate import load_task

    if (object_file is None) == (rgbd is None):
        raise ValueError("run_plan needs exactly one of object_file and rgbd")
    t = time.perf_counter()
    task = load_task(spec)
    record = RunRecord(task, dict(command or {}), frame_file=rgbd, object_file=object_file, seed_file=seed_trajectory,
                       restarts=restarts, workers=workers)
    try:
        check_start(task)  # before perception: a start outside the joint limits needs no frame
    except PreflightError as exc:
        record.error = exc
        return PlanRun(record, time.perf_counter() - t, None)
    record.seed = seed_rows(task, seed_trajectory)
    perceived = None
    if rgbd is not None:
        from kpamctl.perception.perceive import perceive

        perceived = perceive(rgbd, task.category, workspace=task.workspace)
        record.obj = from_perception(perceived)
    else:
        assert object_file is not None  # exactly one of the two, checked above
        record.obj = load_object(object_file)
    load_s = time.perf_counter() - t

    def planner(obj):
        return plan_restarts(task, obj, restarts=restarts, workers=workers, save_qp=save_qp, seed_path=record.seed)

    try:
        if perceived is not None:  # the confident shape when the completion leaves no grasp or no plan
            from kpamctl.plan.perceived import plan_perceived

            record.result, record.obj = plan_perceived(perceived, planner, obj=record.obj)
        else:
            record.result = planner(record.obj)
    except PreflightError as exc:
        record.error = exc
        return PlanRun(record, load_s, rgbd if rgbd is not None else object_file)
    if perceived is not None and record.result.trajectory is not None:
        from kpamctl.plan.embed import add_observed_points

        obs = perceived.observation
        add_observed_points(record.result.trajectory.embedded, obs.to_world(obs.points_obs))
    return PlanRun(record, load_s, rgbd if rgbd is not None else object_file)
