"""One convex subproblem of the SQP, assembled sparse and solved through qpsolvers.

Variables z = [Δx (n), s_g (m_g), s_h⁺ (m_h), s_h⁻ (m_h)]:

    min  ½ΔxᵀPΔx + (Px + c)ᵀΔx + ‖r + RΔx‖² + μ(Σs_g + Σs_h⁺ + Σs_h⁻)
    s.t. g + GΔx ≤ s_g,   h + EΔx = s_h⁺ − s_h⁻,   s ≥ 0,
         max(lb − x, −τ) ≤ Δx ≤ min(ub − x, τ),   A(x + Δx) ≤ b.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import qpsolvers
import scipy.sparse as sp

from kpamctl.optim.problem import Linearization, LinearConstraints


@dataclass
class QP:
    """A QP in qpsolvers' form: min ½zᵀPz + qᵀz s.t. Gz ≤ h, Az = b, lb ≤ z ≤ ub."""

    P: sp.csc_matrix
    q: np.ndarray
    G: sp.csc_matrix
    h: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    n: int

    def save(self, path: str | Path) -> None:
        """Write the QP to an .npz for inspection (``--save-qp``), atomically."""
        import io

        from kpamctl.fileio import write_atomic

        buf = io.BytesIO()
        np.savez_compressed(buf, P=self.P.toarray(), q=self.q, G=self.G.toarray(), h=self.h, A=self.A.toarray(), b=self.b, lb=self.lb, ub=self.ub, n=self.n)
        write_atomic(path, buf.getvalue())


def build_qp(P: sp.csc_matrix, c: np.ndarray, x: np.ndarray, lin: Linearization, linear: LinearConstraints,
             mu: float, radius: float) -> QP:
    """The convex subproblem at ``x`` with penalty ``mu`` and trust-region half-width ``radius``.

    Every block is assembled as (row, column, value) triplets and each matrix converted once:
    the same matrices as stacking the blocks with scipy's block functions, without their
    per-block conversions."""
    n, mg, mh = len(x), len(lin.ineq), len(lin.eq)
    R = lin.residual_jac
    H = P + 2.0 * (R.T @ R)
    grad = P @ x + c + 2.0 * (R.T @ lin.residuals)
    m = n + mg + 2 * mh
    Hc = H.tocoo()
    P_full = sp.csc_matrix((Hc.data, (Hc.row, Hc.col)), shape=(m, m))
    q = np.concatenate([grad, np.full(m - n, mu)])
    rows, cols, vals = [], [], []
    if mg:  # g + GΔx − s_g ≤ 0
        Gc = lin.ineq_jac.tocoo()
        rows += [Gc.row, np.arange(mg)]
        cols += [Gc.col, n + np.arange(mg)]
        vals += [Gc.data, np.full(mg, -1.0)]
    h_rows = [-lin.ineq] if mg else []
    if linear.A is not None and linear.A.shape[0]:
        Ac = linear.A.tocoo()
        rows.append(Ac.row + mg)
        cols.append(Ac.col)
        vals.append(Ac.data)
        h_rows.append(linear.b - linear.A @ x)
    h = np.concatenate(h_rows) if h_rows else np.zeros(0)
    G = _csc(rows, cols, vals, (len(h), m))
    if mh:  # h + EΔx − s⁺ + s⁻ = 0
        Ec = lin.eq_jac.tocoo()
        eye = np.arange(mh)
        A = _csc([Ec.row, eye, eye], [Ec.col, n + mg + eye, n + mg + mh + eye], [Ec.data, np.full(mh, -1.0), np.full(mh, 1.0)], (mh, m))
        b = -lin.eq
    else:
        A, b = sp.csc_matrix((0, m)), np.zeros(0)
    lb = np.concatenate([np.maximum(linear.lb - x, -radius), np.zeros(m - n)])
    ub = np.concatenate([np.minimum(linear.ub - x, radius), np.full(m - n, np.inf)])
    return QP(P_full, q, G, h, A, b, lb, ub, n)


def _csc(rows: list, cols: list, vals: list, shape: tuple[int, int]) -> sp.csc_matrix:
    """A CSC matrix from lists of triplet arrays (duplicates summed)."""
    if not rows:
        return sp.csc_matrix(shape)
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape)


def solve_qp(qp: QP, solver: str = "clarabel", options: dict | None = None) -> np.ndarray | None:
    """Solve the QP; the full solution z, or None if the backend failed."""
    return solve_qp_status(qp, solver, options)[0]


def solve_qp_status(qp: QP, solver: str = "clarabel", options: dict | None = None) -> tuple[np.ndarray | None, str]:
    """Solve the QP: (z, ``solved``), or (None, ``infeasible``) when the backend proves that no z
    meets the constraints (Clarabel's primal infeasibility certificate), or (None, ``failed``).
    Clarabel is called directly, with the problem qpsolvers would give it
    (:func:`_solve_clarabel`); any other backend through qpsolvers (its failures are ``failed``)."""
    kwargs = dict(options or {})
    try:
        with warnings.catch_warnings():  # an infeasible QP is answered below (None: shrink the trust region)
            warnings.simplefilter("ignore", UserWarning)
            if solver == "clarabel":
                z, status = _solve_clarabel(qp, kwargs)
            else:
                z = qpsolvers.solve_qp(
                    qp.P, qp.q, G=qp.G if qp.G.shape[0] else None, h=qp.h if qp.G.shape[0] else None,
                    A=qp.A if qp.A.shape[0] else None, b=qp.b if qp.A.shape[0] else None,
                    lb=qp.lb, ub=qp.ub, solver=solver, **kwargs,
                )
                status = "solved" if z is not None else "failed"
    except Exception:  # noqa: BLE001 - a backend failure is reported as "no step"
        return None, "failed"
    if z is None or not np.isfinite(z).all():
        return None, status if status != "solved" else "failed"
    return z, "solved"


def _solve_clarabel(qp: QP, options: dict) -> tuple[np.ndarray | None, str]:
    """Clarabel on the QP in its conic form, as qpsolvers' Clarabel backend states it: the
    equalities in a zero cone, then the inequalities, −z ≤ −lb and z ≤ ub in a nonnegative cone,
    less the rows whose bound is infinite, which Clarabel's presolve would drop (the slacks' upper
    bounds: about a third of the rows). (z, ``solved``), (None, ``infeasible``) on a primal
    infeasibility certificate, else (None, ``failed``)."""
    import clarabel

    m = qp.P.shape[0]
    blocks, rhs = [], []
    if qp.A.shape[0]:
        blocks.append(qp.A)
        rhs.append(qp.b)
    n_eq = qp.A.shape[0]
    for M, bound in ((qp.G, qp.h), (-sp.identity(m, format="csr"), -qp.lb), (sp.identity(m, format="csr"), qp.ub)):
        keep = np.flatnonzero(bound < np.inf)
        if len(keep) < len(bound):
            M, bound = M.tocsr()[keep], bound[keep]
        if len(bound):
            blocks.append(M)
            rhs.append(bound)
    cones = ([clarabel.ZeroConeT(n_eq)] if n_eq else []) + [clarabel.NonnegativeConeT(sum(len(r) for r in rhs) - n_eq)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in options.items():
        setattr(settings, key, value)
    solver = clarabel.DefaultSolver(qp.P, qp.q, sp.vstack(blocks, format="csc"), np.concatenate(rhs), cones, settings)
    result = solver.solve()
    if result.status == clarabel.SolverStatus.Solved:
        return np.array(result.x), "solved"
    return None, "infeasible" if result.status == clarabel.SolverStatus.PrimalInfeasible else "failed"
