"""Restarts: plan restart 0 … N−1 (in worker processes when ``workers > 1``) and keep the feasible
plan of least cost (ties: the lower restart). Above the planner (it calls it), so that the seeds
and the replay record below it never import the planner.
"""

from __future__ import annotations

import math
from typing import Any

from kpamctl.errors import InputError
from kpamctl.plan.planner import plan


def _plan_one(args: tuple) -> Any:
    """Worker: one restart (module level, so a process pool can pickle it)."""
    task, obj, restart, kwargs = args
    return plan(task, obj, restart=restart, **kwargs)


def plan_restarts(task, obj, *, restarts: int = 1, workers: int = 1, **kwargs) -> Any:
    """Plan restarts 0 … ``restarts``−1 (restart 0 is the plain plan) and keep the feasible
    one of least cost, else the failure of restart 0. ``workers > 1``: that many worker processes
    (spawned, so nothing the parent has loaded is shared). Each result's report names its restart;
    the kept one lists every restart's outcome."""
    if restarts < 1:
        raise InputError(f"--restarts must be at least 1, got {restarts}")
    if restarts == 1:
        return plan(task, obj, restart=0, **kwargs)
    jobs = [(task, obj, i, kwargs) for i in range(restarts)]
    if workers <= 1:
        results = [_plan_one(j) for j in jobs]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(workers, restarts), mp_context=mp.get_context("spawn")) as pool:
            results = list(pool.map(_plan_one, jobs))
    feasible = [r for r in results if r.trajectory is not None]
    best = min(feasible, key=lambda r: (r.report.cost, r.report.restart)) if feasible else results[0]
    best.report.restarts = [{"restart": r.report.restart, "status": r.report.status,
                             "cost": r.report.cost if math.isfinite(r.report.cost) else None,
                             "solve_time_s": round(sum(r.report.times.values()), 4)} for r in results]
    if best.trajectory is not None:
        best.trajectory.report = best.report.to_dict()
    return best
