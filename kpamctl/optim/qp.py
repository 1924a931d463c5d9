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
    """The convex subproblem at ``x`` with penalty ``mu`` and trust-region half-width ``radius``."""
    n, mg, mh = len(x), len(lin.ineq), len(lin.eq)
    R = lin.residual_jac
    H = P + 2.0 * (R.T @ R)
    grad = P @ x + c + 2.0 * (R.T @ lin.residuals)
    m = n + mg + 2 * mh
    P_full = sp.block_diag([H, sp.csc_matrix((m - n, m - n))], format="csc")
    q = np.concatenate([grad, np.full(m - n, mu)])
    G_rows = [sp.hstack([lin.ineq_jac, -sp.identity(mg), sp.csr_matrix((mg, 2 * mh))])] if mg else []
    h_rows = [-lin.ineq] if mg else []
    if linear.A is not None and linear.A.shape[0]:
        G_rows.append(sp.hstack([linear.A, sp.csr_matrix((linear.A.shape[0], m - n))]))
        h_rows.append(linear.b - linear.A @ x)
    G = sp.vstack(G_rows, format="csc") if G_rows else sp.csc_matrix((0, m))
    h = np.concatenate(h_rows) if h_rows else np.zeros(0)
    if mh:
        A = sp.hstack([lin.eq_jac, sp.csr_matrix((mh, mg)), -sp.identity(mh), sp.identity(mh)], format="csc")
        b = -lin.eq
    else:
        A, b = sp.csc_matrix((0, m)), np.zeros(0)
    lb = np.concatenate([np.maximum(linear.lb - x, -radius), np.zeros(m - n)])
    ub = np.concatenate([np.minimum(linear.ub - x, radius), np.full(m - n, np.inf)])
    return QP(P_full, q, G, h, A, b, lb, ub, n)


def solve_qp(qp: QP, solver: str = "clarabel", options: dict | None = None) -> np.ndarray | None:
    """Solve through qpsolvers; the full solution z, or None if the backend failed."""
    kwargs = dict(options or {})
    try:
        with warnings.catch_warnings():  # an infeasible QP is answered below (None: shrink the trust region)
            warnings.simplefilter("ignore", UserWarning)
            z = qpsolvers.solve_qp(
                qp.P, qp.q, G=qp.G if qp.G.shape[0] else None, h=qp.h if qp.G.shape[0] else None,
                A=qp.A if qp.A.shape[0] else None, b=qp.b if qp.A.shape[0] else None,
                lb=qp.lb, ub=qp.ub, solver=solver, **kwargs,
            )
    except Exception:  # noqa: BLE001 - a backend failure is reported as "no step"
        return None
    return None if z is None or not np.isfinite(z).all() else z
