"""Certificates for subset obligations ``P ⊆ Q`` that a standard-library checker can re-verify.

For each piece of ``P`` the certificate either proves it empty or names a piece ``Q_k`` of ``Q``
and proves every row ``q·x <= d`` of ``Q_k`` from the rows of the piece with Farkas multipliers
``λ >= 0``, ``λᵀA = q``, ``λᵀb <= d``. When ``Q_k``'s row is literally one of the piece's rows
(regions built by stacking rows) the multipliers are a unit vector, written as a row map. Other
multipliers come from the LP dual and are made exact by solving ``A_Sᵀ y = q`` in ``Fraction`` on
the LP's support rows (docs/DESIGN.md §6: rounding the float duals fails almost always).

There is one file format for the checker: a stand-alone certificate for ``P ⊆ Q``
(:func:`subset_certificate`) is a one-step chain from a vertex labelled ``Q`` to one labelled ``P``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from scipy.optimize import linprog

from spectrl.errors import DimensionMismatchError
from spectrl.graph import AbstractGraph
from spectrl.regions import Polytope, Region, Row, RowTable
from spectrl.regions.rational import to_str
from verify import checker

Multipliers = dict[int, Fraction]


@dataclass(frozen=True)
class CertifyResult:
    #: the proof part of a certificate (one entry per piece of P), or None if none was found
    proof: list[dict[str, Any]] | None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.proof is not None


def certify_subset(P: Polytope | Region, Q: Polytope | Region) -> CertifyResult:
    p, q = Region.lift(P), Region.lift(Q)
    if p.dim != q.dim:
        raise DimensionMismatchError(f"certificate between dimensions {p.dim} and {q.dim}")
    proof: list[dict[str, Any]] = []
    for i, piece in enumerate(p.pieces):
        entry = _certify_piece(piece, q)
        if entry is None:
            return CertifyResult(None, f"no certificate for piece {i} of P")
        proof.append(entry)
    return CertifyResult(proof)


def subset_certificate(P: Polytope | Region, Q: Polytope | Region) -> dict[str, Any] | None:
    """A self-contained certificate for ``P ⊆ Q`` that :func:`verify.checker.check_export` reads:
    the one-step chain ``{v: Q} ⇝ {v: P}`` whose only obligation is ``P ⊆ Q``."""
    res = certify_subset(P, Q)
    if res.proof is None:
        return None
    p, q = Region.lift(P), Region.lift(Q)
    table = RowTable(p.dim)
    graphs = [
        AbstractGraph(p.dim, {"v": r}, {}, "v", frozenset({"v"})).to_json(table) for r in (q, p)
    ]
    cert = {"vertex": "v", "onto": "v", "proof": res.proof}
    return {
        "format": checker.FORMAT,
        "version": checker.VERSION,
        "dim": p.dim,
        "rows": table.to_json(),
        "graphs": graphs,
        "steps": [{"witness": {"v": "v"}, "certificates": [cert]}],
    }


def _certify_piece(piece: Polytope, q: Region) -> dict[str, Any] | None:
    rows = piece.rows()
    by_normal: dict[tuple[Fraction, ...], list[int]] = {}
    for i, (a, _, _) in enumerate(rows):
        by_normal.setdefault(a, []).append(i)
    # covers made of row maps first: they are the cheapest to check
    for k, qk in enumerate(q.pieces):
        maps = [_row_map(rows, by_normal, r) for r in qk.rows()]
        if all(m is not None for m in maps):
            return {"cover": k, "rows": [{"map": m} for m in maps]}
    for k, qk in enumerate(q.pieces):
        entries: list[dict[str, Any]] = []
        for r in qk.rows():
            m = _row_map(rows, by_normal, r)
            if m is not None:
                entries.append({"map": m})
                continue
            lam = _lp_multipliers(piece, r)
            if lam is None:
                break
            entries.append({"lambda": _mult_json(lam)})
        else:
            return {"cover": k, "rows": entries}
    lam = _emptiness(piece)
    if lam is not None:
        return {"empty": _mult_json(lam)}
    return None


def _row_map(
    rows: list[Row], by_normal: dict[tuple[Fraction, ...], list[int]], r: Row
) -> int | None:
    a, d, strict = r
    for i in by_normal.get(a, ()):
        _, b, s = rows[i]
        if b < d or (b == d and (s or not strict)):
            return i
    return None


def _mult_json(lam: Multipliers) -> list[list[Any]]:
    return [[i, to_str(v)] for i, v in sorted(lam.items()) if v != 0]


def _valid(rows: list[Row], lam: Multipliers, target: Row) -> bool:
    a, d, strict = target
    if any(v < 0 for v in lam.values()):
        return False
    n = len(a)
    comb = [sum((lam[i] * rows[i][0][j] for i in lam), Fraction(0)) for j in range(n)]
    if tuple(comb) != tuple(a):
        return False
    s = sum((lam[i] * rows[i][1] for i in lam), Fraction(0))
    return s < d or (s == d and (not strict or any(lam[i] > 0 and rows[i][2] for i in lam)))


def _lp_multipliers(piece: Polytope, target: Row) -> Multipliers | None:
    """Exact multipliers for ``target`` from the dual of ``max target·x`` over the piece."""
    if piece.n_rows == 0:
        return None
    A, b = piece.A_float, piece.b_float
    c = np.array([float(v) for v in target[0]])
    res = linprog(-c, A_ub=A, b_ub=b, bounds=[(None, None)] * piece.dim, method="highs")
    if res.status != 0:
        return None
    lam = -np.asarray(res.ineqlin.marginals)
    lam_exact = _exactify(piece.rows(), lam, target[0])
    if lam_exact is None or not _valid(piece.rows(), lam_exact, target):
        return None
    return lam_exact


def _emptiness(piece: Polytope) -> Multipliers | None:
    """Multipliers with ``λᵀA = 0`` and ``λᵀb < 0`` (or ``= 0`` on a strict row)."""
    m, n = piece.n_rows, piece.dim
    if m == 0:
        return None
    A, b = piece.A_float, piece.b_float
    # min λᵀb  s.t.  Aᵀλ = 0, Σλ = 1, λ >= 0
    A_eq = np.vstack([A.T, np.ones((1, m))])
    b_eq = np.concatenate([np.zeros(n), [1.0]])
    res = linprog(b, A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * m, method="highs")
    if res.status != 0 or res.fun > 1e-9:
        return None
    zero_target: Row = (tuple(Fraction(0) for _ in range(n)), Fraction(0), True)
    lam = _exactify(piece.rows(), np.asarray(res.x), zero_target[0], normalise=True)
    if lam is None or not _valid(piece.rows(), lam, zero_target):
        return None
    return lam


def _exactify(
    rows: list[Row], lam: np.ndarray, q: Sequence[Fraction], normalise: bool = False
) -> Multipliers | None:
    """Solve ``Σ_{i∈S} y_i a_i = q`` exactly on the support ``S`` of the float multipliers."""
    support = [i for i in np.argsort(-lam) if lam[i] > 1e-9 * max(1.0, float(lam.max()))]
    if not support:
        return None
    n = len(q)
    # unknowns y_i (i in S); equations: one per coordinate (+ Σy = 1 to fix the scale)
    M = [[rows[i][0][j] for i in support] for j in range(n)]
    rhs = list(q)
    if normalise:
        M.append([Fraction(1)] * len(support))
        rhs.append(Fraction(1))
    y = _solve_exact(M, rhs)
    if y is None:
        return None
    return {int(support[k]): v for k, v in enumerate(y) if v != 0}


def _solve_exact(M: list[list[Fraction]], rhs: list[Fraction]) -> list[Fraction] | None:
    """One solution of ``M y = rhs`` by Gauss–Jordan elimination (free unknowns set to 0)."""
    rows = [[*list(r), v] for r, v in zip(M, rhs, strict=True)]
    n_var = len(M[0]) if M else 0
    pivots: list[int] = []
    r = 0
    for c in range(n_var):
        piv = next((i for i in range(r, len(rows)) if rows[i][c] != 0), None)
        if piv is None:
            continue
        rows[r], rows[piv] = rows[piv], rows[r]
        inv = 1 / rows[r][c]
        rows[r] = [v * inv for v in rows[r]]
        for i in range(len(rows)):
            if i != r and rows[i][c] != 0:
                f = rows[i][c]
                rows[i] = [vi - f * vr for vi, vr in zip(rows[i], rows[r], strict=True)]
        pivots.append(c)
        r += 1
        if r == len(rows):
            break
    if any(all(v == 0 for v in row[:-1]) and row[-1] != 0 for row in rows):
        return None
    y = [Fraction(0)] * n_var
    for i, c in enumerate(pivots):
        y[c] = rows[i][-1]
    return y
