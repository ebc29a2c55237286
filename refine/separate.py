"""Max-margin hyperplanes between successful and failing start states (PastRefine).

An LP decides strict separability first; then a hard-margin QP (separable) or a soft-margin QP
(not separable) through cvxpy with Clarabel: OSQP hit its iteration limit on hard margins and
returned ``optimal_inaccurate`` on soft ones in our measurements (docs/DESIGN.md §6). The normal is
rounded to a short-rational grid and the offset is then set from the samples themselves, so the
kept side provably contains the successful starts it claims to.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import cvxpy as cp
import numpy as np
from scipy.optimize import linprog

from spectrl.errors import AutoSpecError
from spectrl.regions.rational import ceil_grid, on_grid


class SeparationError(AutoSpecError):
    """No usable hyperplane (degenerate samples or a solver failure)."""


@dataclass(frozen=True)
class Separation:
    """The halfspace ``normal·x <= offset`` on the successful side."""

    normal: tuple[Fraction, ...]
    offset: Fraction
    separable: bool
    solver: str
    margin: float
    kept_successes: int
    kept_failures: int


def strictly_separable(pos: np.ndarray, neg: np.ndarray) -> bool:
    """Is there ``w, c`` with ``w·p >= c + 1 > c - 1 >= w·n``? (an LP, no objective)"""
    d = pos.shape[1]
    A = np.vstack(
        [np.hstack([-pos, np.ones((len(pos), 1))]), np.hstack([neg, -np.ones((len(neg), 1))])]
    )
    b = -np.ones(len(pos) + len(neg))
    res = linprog(np.zeros(d + 1), A_ub=A, b_ub=b, bounds=[(None, None)] * (d + 1), method="highs")
    return bool(res.status == 0)


def separating_halfspace(pos: np.ndarray, neg: np.ndarray, C: float = 1.0) -> Separation:
    pos, neg = np.asarray(pos, dtype=float), np.asarray(neg, dtype=float)
    if len(pos) == 0 or len(neg) == 0:
        raise SeparationError("need at least one successful and one failing start state")
    if not (np.isfinite(pos).all() and np.isfinite(neg).all()):
        raise SeparationError("start states contain NaN or infinite values")
    # centre and scale so the QP is well conditioned; undone on the normal below
    X = np.vstack([pos, neg])
    mu, sd = X.mean(axis=0), X.std(axis=0)
    sd[sd < 1e-12] = 1.0
    P, N = (pos - mu) / sd, (neg - mu) / sd
    separable = strictly_separable(P, N)
    d = P.shape[1]
    w, c = cp.Variable(d), cp.Variable()
    if separable:
        cons = [P @ w - c >= 1, N @ w - c <= -1]
        prob = cp.Problem(cp.Minimize(cp.sum_squares(w)), cons)
    else:
        xi_p, xi_n = cp.Variable(len(P), nonneg=True), cp.Variable(len(N), nonneg=True)
        cons = [P @ w - c >= 1 - xi_p, N @ w - c <= -1 + xi_n]
        prob = cp.Problem(
            cp.Minimize(0.5 * cp.sum_squares(w) + C * (cp.sum(xi_p) + cp.sum(xi_n))), cons
        )
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SeparationError(f"Clarabel failed: {exc}") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or w.value is None:
        raise SeparationError(f"the margin QP ended with status {prob.status}")
    w_raw = np.asarray(w.value) / sd  # back to the original coordinates
    scale = float(np.max(np.abs(w_raw)))
    if scale < 1e-12:
        raise SeparationError("the hyperplane degenerated (zero normal): the classes overlap")
    normal = [on_grid(v / scale) for v in w_raw]
    wf = np.array([float(v) for v in normal])
    sp, sn = pos @ wf, neg @ wf
    cut = (sp.min() + sn.max()) / 2 if separable and sp.min() > sn.max() else _soft_cut(sp, sn)
    # successful side: normal·x >= cut, written as (-normal)·x <= -cut, rounded outward
    offset = ceil_grid(-cut + 1e-9 * (1 + abs(cut)))
    neg_normal = tuple(-v for v in normal)
    kept_p = int(np.sum(-sp <= float(offset)))
    kept_n = int(np.sum(-sn <= float(offset)))
    if kept_p == 0:
        raise SeparationError("the hyperplane keeps none of the successful start states")
    margin = float((sp.min() - sn.max()) / 2 / np.linalg.norm(wf)) if separable else 0.0
    return Separation(neg_normal, offset, separable, "clarabel", margin, kept_p, kept_n)


def _soft_cut(sp: np.ndarray, sn: np.ndarray) -> float:
    """The threshold along the rounded normal that misclassifies the fewest samples."""
    cands = np.unique(np.concatenate([sp, sn]))
    best, best_err = float(cands[0]), None
    for t in cands:
        err = int(np.sum(sp < t) + np.sum(sn >= t))
        if best_err is None or err < best_err:
            best, best_err = float(t), err
    return best
