"""TrajOpt-style SQP: convexify, solve a trust-region QP with ℓ1 penalties, accept by merit ratio,
raise the penalty until the constraints hold.

Merit φ(x) = ½xᵀPx + cᵀx + ‖r(x)‖² + μ(Σmax(0, g(x)) + Σ|h(x)|). Tunables come from a solver
profile (``solvers/*.yaml``): ``sqp``, ``trust_region``, ``qp``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kpamctl.optim.problem import Linearization, SQPProblem
from kpamctl.optim.qp import QP, build_qp, solve_qp_status


@dataclass
class SQPResult:
    """Outcome of one SQP run."""

    x: np.ndarray
    feasible: bool
    """Every nonlinear row within the profile's constraint tolerance."""
    violation: float
    """Largest constraint violation at ``x`` (metres or cosines, per row)."""
    cost: float
    iterations: int
    qp_solves: int
    penalty: float
    time_s: float
    status: str
    last_qp: QP | None = field(default=None, repr=False)
    linearization: Linearization | None = field(default=None, repr=False)


FEASIBLE_PATIENCE = 2
"""Rejected steps in a row after which a feasible iterate is returned as it is."""


def max_violation(lin: Linearization) -> float:
    g = float(np.max(lin.ineq, initial=0.0))
    h = float(np.max(np.abs(lin.eq), initial=0.0))
    return max(g, h, 0.0)


def _merit(problem: SQPProblem, x: np.ndarray, lin: Linearization, mu: float) -> tuple[float, float]:
    """(merit, objective) at x."""
    obj = 0.5 * x @ (problem.P @ x) + problem.c @ x + float(lin.residuals @ lin.residuals)
    pen = float(np.maximum(lin.ineq, 0.0).sum() + np.abs(lin.eq).sum())
    return obj + mu * pen, obj


def _model_merit(problem: SQPProblem, x: np.ndarray, lin: Linearization, dx: np.ndarray, mu: float) -> float:
    xn = x + dx
    r = lin.residuals + lin.residual_jac @ dx
    obj = 0.5 * xn @ (problem.P @ xn) + problem.c @ xn + float(r @ r)
    pen = float(np.maximum(lin.ineq + lin.ineq_jac @ dx, 0.0).sum() + np.abs(lin.eq + lin.eq_jac @ dx).sum())
    return obj + mu * pen


def solve_sqp(problem: SQPProblem, x0: np.ndarray, profile: dict[str, Any], *, deadline: float | None = None,
              log=None) -> SQPResult:
    """Run the SQP from ``x0`` with the profile's settings; ``log(dict)`` sees every iteration."""
    sqp, tr, qpcfg = profile["sqp"], profile["trust_region"], profile["qp"]
    t0 = time.perf_counter()
    limit = sqp.get("time_limit_s", 60.0)
    deadline = t0 + limit if deadline is None else min(deadline, t0 + limit)
    tol = sqp["constraint_tolerance"]
    cost_tol = sqp.get("cost_tolerance", 1e-4)
    step_tol = sqp.get("step_tolerance", 1e-4)
    mu = float(sqp["penalty_initial"])
    radius = float(tr["initial"])
    x = np.clip(np.asarray(x0, dtype=float), problem.linear.lb, problem.linear.ub)
    lin = problem.linearize(x)
    iterations = qp_solves = 0
    last_qp: QP | None = None
    status = "max_iterations"
    rejected = 0
    futile: tuple | None = None
    """Set when a subproblem is proven infeasible at a trust region no later one exceeds (its
    iterate, linearisation, penalty, region): the slacks make every nonlinear row satisfiable, so
    the linear constraints and the box cannot be met together, and with the iterate fixed and the
    region never larger again no later subproblem can be either (the penalty does not enter
    them). The remaining iterations then run their bookkeeping without solving, which gives the
    result solving them would."""
    for _round in range(int(sqp.get("max_penalty_rounds", 5)) + 1):
        while iterations < sqp["max_iterations"]:
            if time.perf_counter() > deadline:
                status = "time_limit"
                break
            iterations += 1
            if futile is not None:  # no subproblem from here on can be feasible: the answer is known
                futile = (x, lin, mu, radius)
                z = None
            else:
                merit, _ = _merit(problem, x, lin, mu)
                qp = build_qp(problem.P, problem.c, x, lin, problem.linear, mu, radius)
                last_qp = qp
                z, outcome = solve_qp_status(qp, qpcfg.get("solver", "clarabel"), qpcfg.get("options"))
                qp_solves += 1
                if outcome == "infeasible" and radius >= float(tr["initial"]) * 0.5:
                    futile = (x, lin, mu, radius)
            if z is None:
                radius *= tr["shrink"]
                if radius < tr["min"]:
                    status = "qp_failed"
                    break
                continue
            dx = z[: problem.n]
            predicted = merit - _model_merit(problem, x, lin, dx, mu)
            if predicted <= cost_tol * max(abs(merit), 1.0) * 1e-2:
                status = "converged"
                break
            x_new = x + dx
            lin_new = problem.linearize(x_new)
            actual = merit - _merit(problem, x_new, lin_new, mu)[0]
            ratio = actual / predicted
            if log is not None:
                log({"it": iterations, "mu": mu, "radius": radius, "merit": merit, "predicted": predicted, "actual": actual,
                     "ratio": ratio, "violation": max_violation(lin), "violation_new": max_violation(lin_new)})
            if ratio > tr["accept_ratio"]:
                rejected = 0
                x, lin = x_new, lin_new
                if ratio > tr.get("expand_ratio", 0.75):
                    radius = min(radius * tr["expand"], tr["max"])
                if actual < cost_tol * max(abs(merit), 1.0):
                    status = "converged"
                    break
            else:
                rejected += 1
                radius *= tr["shrink"]
                if radius < max(tr["min"], step_tol):
                    status = "converged"
                    break
                if rejected >= FEASIBLE_PATIENCE and max_violation(lin) <= tol:
                    status = "converged"  # feasible, and the model keeps overpromising: stop polishing
                    break
        if max_violation(lin) <= tol or status in ("time_limit",) or iterations >= sqp["max_iterations"]:
            break
        mu *= sqp["penalty_factor"]
        radius = max(radius, float(tr["initial"]) * 0.5)
    if futile is not None:  # the subproblem the last iteration would have tried
        last_qp = build_qp(problem.P, problem.c, futile[0], futile[1], problem.linear, futile[2], futile[3])
    violation = max_violation(lin)
    _, cost = _merit(problem, x, lin, 0.0)
    return SQPResult(x, violation <= tol, violation, cost, iterations, qp_solves, mu, time.perf_counter() - t0, status, last_qp, lin)
