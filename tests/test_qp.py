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


def test_a_start_past_the_linear_constraints_is_projected_onto_them() -> None:
    from kpamctl.optim.sqp import LINEAR_SLACK, start_point

    problem = _StepProblem()
    x = start_point(problem, np.array([0.0, 2.0]), {"solver": "clarabel"})  # a step of 2 against a limit of 0.1
    assert float(np.max(problem.linear.A @ x - problem.linear.b)) <= LINEAR_SLACK
    np.testing.assert_allclose(x, [0.95, 1.05], atol=1e-6)  # the nearest point on |x₁ − x₀| = 0.1
    inside = np.array([0.3, 0.35])
    np.testing.assert_array_equal(start_point(problem, inside, {"solver": "clarabel"}), inside)  # left as it is


def test_the_sqp_from_such_a_start_converges_instead_of_shrinking_its_region_away() -> None:
    from kpamctl.optim.sqp import solve_sqp

    profile = {"sqp": {"max_iterations": 30, "constraint_tolerance": 1e-4, "penalty_initial": 10.0, "penalty_factor": 10.0},
               "trust_region": {"initial": 0.05, "min": 1e-4, "max": 1.0, "expand": 2.0, "shrink": 0.5, "accept_ratio": 0.1},
               "qp": {"solver": "clarabel"}}
    result = solve_sqp(_StepProblem(), np.array([0.0, 2.0]), profile)
    assert result.feasible and result.status == "converged", result.status
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-3)
