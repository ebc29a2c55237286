"""Decide ``P ⊆ Q`` exactly with z3 over the regions' short rationals.

``P ⊆ Q`` holds iff ``P(x) ∧ ¬Q(x)`` is unsatisfiable over the reals. Each piece of ``P`` is one
query. The constraints are written as SMT-LIB text, which z3 parses ~6x faster than building
the same terms through its Python API (docs/DESIGN.md §6). A "not a subset" answer comes with
z3's model, re-checked exactly with ``Fraction`` arithmetic before it is reported.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import z3

from spectrl.errors import DimensionMismatchError
from spectrl.regions import Polytope, Region, Row

Verdict = Literal["subset", "not_subset", "unknown"]

#: per-query timeout; z3's time is heavy-tailed on "not a subset" answers (docs/DESIGN.md §6)
DEFAULT_TIMEOUT_MS = 20_000


@dataclass(frozen=True)
class SubsetResult:
    verdict: Verdict
    #: a point of P outside Q, exactly checked (only for "not_subset")
    witness: tuple[Fraction, ...] | None = None
    #: index of the piece of P that the verdict concerns (the failing one, if any)
    piece: int | None = None
    reason: str = ""
    seconds: float = 0.0

    @property
    def holds(self) -> bool:
        return self.verdict == "subset"


def _num(q: Fraction) -> str:
    s = f"(/ {abs(q.numerator)}.0 {q.denominator}.0)" if q.denominator != 1 else f"{abs(q)}.0"
    return f"(- {s})" if q < 0 else s


def _lhs(a: Sequence[Fraction]) -> str:
    terms = [f"(* {_num(c)} x{j})" for j, c in enumerate(a) if c != 0]
    if not terms:
        return "0.0"
    return terms[0] if len(terms) == 1 else f"(+ {' '.join(terms)})"


def _atom(row: Row) -> str:
    a, b, strict = row
    return f"({'<' if strict else '<='} {_lhs(a)} {_num(b)})"


def _negated(row: Row) -> str:
    a, b, strict = row
    return f"({'>=' if strict else '>'} {_lhs(a)} {_num(b)})"


def _not_in(q: Polytope) -> str:
    if q.n_rows == 0:
        return "false"
    atoms = [_negated(r) for r in q.rows()]
    return atoms[0] if len(atoms) == 1 else f"(or {' '.join(atoms)})"


class _Session:
    """One solver per obligation: ``¬Q`` is parsed once, each piece of ``P`` is a push/pop scope
    (creating a solver and re-parsing ``¬Q`` per piece cost more than the checks themselves)."""

    def __init__(self, dim: int, outside: Sequence[Polytope], timeout_ms: int) -> None:
        self.dim = dim
        self.solver = z3.Solver()
        self.solver.set("timeout", int(timeout_ms))
        lines = [f"(declare-fun x{j} () Real)" for j in range(dim)]
        lines += [f"(assert {_not_in(q)})" for q in outside]
        self.solver.from_string("\n".join(lines))

    def check(self, p: Polytope) -> tuple[str, tuple[Fraction, ...] | None, str]:
        s = self.solver
        s.push()
        try:
            if p.n_rows:
                s.from_string("\n".join(f"(assert {_atom(r)})" for r in p.rows()))
            res = s.check()
            if res == z3.unsat:
                return "unsat", None, ""
            if res == z3.unknown:
                return "unknown", None, s.reason_unknown()
            m = s.model()
            point = []
            for j in range(self.dim):
                v = m.eval(z3.Real(f"x{j}"), model_completion=True)
                if not isinstance(v, z3.RatNumRef):
                    return "unknown", None, f"z3 returned a non-rational model value {v}"
                point.append(Fraction(v.numerator_as_long(), v.denominator_as_long()))
            return "sat", tuple(point), ""
        finally:
            s.pop()


def decide_subset(
    P: Polytope | Region, Q: Polytope | Region, timeout_ms: int = DEFAULT_TIMEOUT_MS
) -> SubsetResult:
    """Exact verdict on ``P ⊆ Q``; ``unknown`` (timeout, solver failure) never counts as a pass."""
    p, q = Region.lift(P), Region.lift(Q)
    if p.dim != q.dim:
        raise DimensionMismatchError(
            f"subset obligation between regions of dimension {p.dim} and {q.dim}"
        )
    t0 = time.perf_counter()
    session = _Session(p.dim, q.pieces, timeout_ms) if p.pieces else None
    for i, piece in enumerate(p.pieces):
        assert session is not None
        status, point, why = _check_piece(session, piece)
        if status == "unsat":
            continue
        dt = time.perf_counter() - t0
        if status == "unknown":
            return SubsetResult("unknown", None, i, f"z3 gave up on piece {i}: {why}", dt)
        assert point is not None
        if piece.contains_exact(point) and not q.contains_exact(point):
            return SubsetResult("not_subset", point, i, f"piece {i} of P has a point outside Q", dt)
        return SubsetResult(
            "unknown", None, i, f"z3's model for piece {i} failed the exact re-check", dt
        )
    return SubsetResult("subset", None, None, "", time.perf_counter() - t0)


def _check_piece(
    session: _Session, piece: Polytope
) -> tuple[str, tuple[Fraction, ...] | None, str]:
    # a seam for tests that simulate solver failures
    return session.check(piece)


def decide_empty(P: Polytope | Region, timeout_ms: int = DEFAULT_TIMEOUT_MS) -> SubsetResult:
    """``P = ∅`` as the obligation ``P ⊆ ∅``."""
    p = Region.lift(P)
    return decide_subset(p, Region.empty(p.dim), timeout_ms)
