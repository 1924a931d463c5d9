"""The SQP's convex subproblem: its assembly and the direct Clarabel call against qpsolvers'."""

from __future__ import annotations

import numpy as np
import qpsolvers
import scipy.sparse as sp

from kpamctl.optim.problem import LinearConstraints, Linearization
from kpamctl.optim.qp import build_qp, solve_qp


def _subproblem(rng: np.random.Generator, n: int = 12, mg: int = 9, mh: int = 4, mr: int = 5):
    P = sp.random(n, n, density=0.3, random_state=1)
    P = (P @ P.T + sp.identity(n)).tocsc()
    lin = Linearization(
        residuals=rng.normal(size=mr), residual_jac=sp.random(mr, n, density=0.4, random_state=2, format="csr"),
        ineq=rng.normal(size=mg), ineq_jac=sp.random(mg, n, density=0.4, random_state=3, format="csr"),
        eq=rng.normal(size=mh) * 0.1, eq_jac=sp.random(mh, n, density=0.5, random_state=4, format="csr"),
    )
    A = sp.random(6, n, density=0.3, random_state=5, format="csr")
    linear = LinearConstraints(np.full(n, -2.0), np.full(n, 2.0), A, np.full(6, 1.0))
    return P, rng.normal(size=n), rng.uniform(-0.5, 0.5, n), lin, linear


def test_blocks_are_where_the_formulation_puts_them() -> None:
    rng = np.random.default_rng(0)
    P, c, x, lin, linear = _subproblem(rng)
    n, mg, mh = len(x), len(lin.ineq), len(lin.eq)
    qp = build_qp(P, c, x, lin, linear, mu=10.0, radius=0.3)
    m = n + mg + 2 * mh
    H = (P + 2.0 * lin.residual_jac.T @ lin.residual_jac).toarray()
    np.testing.assert_array_equal(qp.P.toarray()[:n, :n], H)
    assert not qp.P.toarray()[n:].any() and not qp.P.toarray()[:, n:].any()
    G = qp.G.toarray()
    np.testing.assert_array_equal(G[:mg, :n], lin.ineq_jac.toarray())
    np.testing.assert_array_equal(G[:mg, n:n + mg], -np.eye(mg))
    np.testing.assert_array_equal(G[mg:, :n], linear.A.toarray())
    assert not G[mg:, n:].any() and not G[:mg, n + mg:].any()
    np.testing.assert_allclose(qp.h, np.concatenate([-lin.ineq, linear.b - linear.A @ x]))
    E = qp.A.toarray()
    np.testing.assert_array_equal(E[:, :n], lin.eq_jac.toarray())
    np.testing.assert_array_equal(E[:, n + mg:n + mg + mh], -np.eye(mh))
    np.testing.assert_array_equal(E[:, n + mg + mh:], np.eye(mh))
    assert qp.P.shape == (m, m) and np.all(qp.q[n:] == 10.0)
    np.testing.assert_allclose(qp.lb[:n], np.maximum(linear.lb - x, -0.3))
    np.testing.assert_allclose(qp.ub[:n], np.minimum(linear.ub - x, 0.3))
    assert np.all(qp.lb[n:] == 0.0) and np.all(np.isinf(qp.ub[n:]))


def test_direct_clarabel_gives_what_qpsolvers_gives() -> None:
    rng = np.random.default_rng(1)
    for _ in range(3):
        P, c, x, lin, linear = _subproblem(rng)
        qp = build_qp(P, c, x, lin, linear, mu=100.0, radius=0.2)
        z = solve_qp(qp, "clarabel", {"direct_solve_method": "qdldl"})
        ref = qpsolvers.solve_qp(qp.P, qp.q, G=qp.G, h=qp.h, A=qp.A, b=qp.b, lb=qp.lb, ub=qp.ub, solver="clarabel",
                                 direct_solve_method="qdldl")
        assert z is not None and ref is not None
        np.testing.assert_allclose(z, ref, rtol=0, atol=1e-12)


def test_an_infeasible_subproblem_gives_no_step() -> None:
    rng = np.random.default_rng(2)
    P, c, x, lin, linear = _subproblem(rng)
    qp = build_qp(P, c, x, lin, linear, mu=1.0, radius=0.2)
    qp.lb[0], qp.ub[0] = 1.0, -1.0  # an empty box
    assert solve_qp(qp, "clarabel") is None


class _StepProblem:
    """Two-knot toy SQP problem: min ‖x − target‖² with |x₁ − x₀| ≤ 0.1 (linear, as the planner's
    joint-step limit) and the nonlinear row x₀² + x₁² ≥ 0.25 (g = 0.25 − ‖x‖² ≤ 0)."""

    n = 2

    def __init__(self) -> None:
        self.target = np.array([1.0, 1.0])
        self.P = sp.csc_matrix(2.0 * np.eye(2))
        self.c = -2.0 * self.target
        D = sp.csr_matrix(np.array([[-1.0, 1.0], [1.0, -1.0]]))
        self.linear = LinearConstraints(np.full(2, -3.0), np.full(2, 3.0), D, np.full(2, 0.1))

    def linearize(self, x: np.ndarray) -> Linearization:
        return Linearization(np.zeros(0), sp.csr_matrix((0, 2)), np.array([0.25 - x @ x]), sp.csr_matrix(-2.0 * x[None, :]),
                             np.zeros(0), sp.csr_matrix((0, 2)))

    values = linearize


PROFILE = {"sqp": {"max_iterations": 60, "constraint_tolerance": 1e-4, "penalty_initial": 10.0, "penalty_factor": 10.0,
                   "max_penalty_rounds": 3},
           "trust_region": {"initial": 0.1, "min": 1e-4, "max": 1.0, "expand": 2.0, "shrink": 0.5, "accept_ratio": 0.1},
           "qp": {"solver": "clarabel"}}


def test_a_start_no_subproblem_can_leave_gives_what_solving_every_subproblem_gives(monkeypatch) -> None:
    """From a start with a step of 2 against a limit of 0.1 every subproblem is infeasible: once
    Clarabel proves the first one so, the rest are not solved, and the result is the one the SQP
    reaches solving them all (status, iterations, iterate, penalty, last subproblem)."""
    import kpamctl.optim.sqp as sqp_module

    for start in ([0.0, 2.0], [0.1, 0.6]):  # the second: clearance-feasible (‖x‖ ≥ 0.5) but past the step limit
        short = sqp_module.solve_sqp(_StepProblem(), np.array(start), PROFILE)
        real = sqp_module.solve_qp_status

        def never_proven(qp, solver="clarabel", options=None):
            z, outcome = real(qp, solver, options)
            return z, "failed" if outcome == "infeasible" else outcome

        monkeypatch.setattr(sqp_module, "solve_qp_status", never_proven)
        full = sqp_module.solve_sqp(_StepProblem(), np.array(start), PROFILE)
        monkeypatch.undo()
        assert short.status == full.status == "qp_failed"
        assert (short.iterations, short.feasible, short.penalty) == (full.iterations, full.feasible, full.penalty)
        np.testing.assert_array_equal(short.x, full.x)
        np.testing.assert_array_equal(short.last_qp.lb, full.last_qp.lb)
        assert short.qp_solves == 1 < full.qp_solves == full.iterations
    assert full.feasible  # the second start's nonlinear row holds: returned as it is, as before


def test_a_feasible_start_is_solved_as_usual() -> None:
    from kpamctl.optim.sqp import solve_sqp

    result = solve_sqp(_StepProblem(), np.array([0.3, 0.35]), PROFILE)
    assert result.feasible and result.status == "converged" and result.qp_solves == result.iterations
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-3)
