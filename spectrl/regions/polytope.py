"""Convex polytopes in H-representation with exact short-rational rows.

A :class:`Polytope` is ``{x in R^n : a_i·x <= b_i (or < b_i if row i is strict)}``. The exact
rows are the truth; numpy arrays are a derived view for fast vectorised membership and LPs.
Refinements build new polytopes by *stacking rows* onto existing ones, which keeps every subset
obligation trivially certifiable (docs/DESIGN.md §3).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from spectrl.errors import (
    DimensionMismatchError,
    EmptyRegionError,
    InvalidCoefficientError,
    RegionError,
    UnboundedRegionError,
)
from spectrl.regions import lp
from spectrl.regions.rational import Number, exact

Row = tuple[tuple[Fraction, ...], Fraction, bool]


@dataclass(frozen=True, eq=True)
class Polytope:
    """``{x : A x <= b}`` with ``strict[i]`` making row ``i`` ``<``. Immutable, hashable."""

    dim: int
    A: tuple[tuple[Fraction, ...], ...] = ()
    b: tuple[Fraction, ...] = ()
    strict: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.dim, int) or self.dim < 1:
            raise RegionError(f"a polytope needs a dimension >= 1, got {self.dim!r}")
        if not (len(self.A) == len(self.b) == len(self.strict)):
            raise RegionError(
                f"polytope has {len(self.A)} rows in A, {len(self.b)} offsets in b and "
                f"{len(self.strict)} strictness flags; they must agree"
            )
        for i, row in enumerate(self.A):
            if len(row) != self.dim:
                raise DimensionMismatchError(
                    f"row {i} of A has {len(row)} coefficients but the polytope has dimension "
                    f"{self.dim}"
                )

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_rows(
        cls,
        A: Iterable[Sequence[Number]],
        b: Iterable[Number],
        strict: Iterable[bool] | None = None,
        dim: int | None = None,
    ) -> Polytope:
        """Rows from user numbers (ints, decimal floats, ``"p/q"`` strings), taken exactly."""
        rows = [tuple(exact(a, f"A[{i}][{j}]") for j, a in enumerate(r)) for i, r in enumerate(A)]
        offs = tuple(exact(x, f"b[{i}]") for i, x in enumerate(b))
        if dim is None:
            if not rows:
                raise RegionError("a polytope with no rows needs an explicit dim")
            dim = len(rows[0])
        flags = tuple(bool(s) for s in strict) if strict is not None else (False,) * len(rows)
        return cls(dim, tuple(rows), offs, flags)

    @classmethod
    def universe(cls, dim: int) -> Polytope:
        return cls(dim)

    @classmethod
    def box(cls, lo: Sequence[Number], hi: Sequence[Number]) -> Polytope:
        """The box ``lo <= x <= hi`` (rows: ``x_i <= hi_i`` then ``-x_i <= -lo_i``)."""
        if len(lo) != len(hi):
            raise DimensionMismatchError(f"box lo has {len(lo)} entries but hi has {len(hi)}")
        if len(lo) == 0:
            raise RegionError("a box needs at least one coordinate")
        los = [exact(v, f"lo[{i}]") for i, v in enumerate(lo)]
        his = [exact(v, f"hi[{i}]") for i, v in enumerate(hi)]
        for i, (l_, h_) in enumerate(zip(los, his, strict=True)):
            if l_ > h_:
                raise RegionError(
                    f"box coordinate {i}: lo = {l_} is above hi = {h_}; swap them or fix the bound"
                )
        n = len(los)
        A: list[tuple[Fraction, ...]] = []
        b: list[Fraction] = []
        for i in range(n):
            A.append(_unit(n, i, Fraction(1)))
            b.append(his[i])
        for i in range(n):
            A.append(_unit(n, i, Fraction(-1)))
            b.append(-los[i])
        return cls(n, tuple(A), tuple(b), (False,) * (2 * n))

    @classmethod
    def halfspace(cls, a: Sequence[Number], b: Number, strict: bool = False) -> Polytope:
        return cls.from_rows([a], [b], [strict])

    @classmethod
    def hyperplane(cls, a: Sequence[Number], b: Number) -> Polytope:
        """``a·x = b``, as the two rows ``a·x <= b`` and ``-a·x <= -b`` (equality rows are kept
        as row pairs so every certificate works with non-negative multipliers)."""
        return cls.from_rows([a, [-exact(v) for v in a]], [b, -exact(b)])

    def equal(self, a: Sequence[Number], b: Number) -> Polytope:
        """Intersect with the hyperplane ``a·x = b``."""
        return self.intersect(Polytope.hyperplane(a, b))

    # ----------------------------------------------------------------- structure
    @property
    def n_rows(self) -> int:
        return len(self.b)

    def rows(self) -> list[Row]:
        return list(zip(self.A, self.b, self.strict, strict=True))

    def stack(self, rows: Iterable[Row]) -> Polytope:
        """This polytope with extra rows appended (the original rows stay first)."""
        A, b, s = list(self.A), list(self.b), list(self.strict)
        for a, off, st in rows:
            if len(a) != self.dim:
                raise DimensionMismatchError(
                    f"stacked row has {len(a)} coefficients, polytope has dimension {self.dim}"
                )
            A.append(tuple(a))
            b.append(off)
            s.append(st)
        return Polytope(self.dim, tuple(A), tuple(b), tuple(s))

    def intersect(self, other: Polytope) -> Polytope:
        _same_dim(self.dim, other.dim, "intersect")
        return self.stack(other.rows())

    def cut(self, a: Sequence[Number], b: Number, strict: bool = False) -> Polytope:
        """Intersect with the halfspace ``a·x <= b`` (``<`` if strict)."""
        row = tuple(exact(v, f"a[{j}]") for j, v in enumerate(a))
        return self.stack([(row, exact(b, "b"), strict)])

    # ----------------------------------------------------------------- numerics
    @cached_property
    def A_float(self) -> np.ndarray:
        return np.array([[float(v) for v in r] for r in self.A], dtype=float).reshape(
            self.n_rows, self.dim
        )

    @cached_property
    def b_float(self) -> np.ndarray:
        return np.array([float(v) for v in self.b], dtype=float)

    @cached_property
    def _strict_mask(self) -> np.ndarray:
        return np.array(self.strict, dtype=bool)

    def contains(self, points: np.ndarray | Sequence[float], tol: float = 0.0) -> np.ndarray:
        """Vectorised membership: a bool per row of ``points`` (shape ``(N, dim)`` or ``(dim,)``).

        Floating point, so a point within rounding of a face may go either way; use
        :meth:`contains_exact` where the answer must be exact.
        """
        X = _as_points(points, self.dim)
        if self.n_rows == 0:
            out = np.ones(X.shape[0], dtype=bool)
        else:
            # coordinate by coordinate, not X @ A.T: BLAS may round a row's product
            # differently with other rows beside it, and a point's answer must not depend
            # on the batch it is tested in (the monitor tests subsets of a run's states)
            A = self.A_float
            lhs = X[:, :1] * A[:, 0]
            for j in range(1, self.dim):
                lhs += X[:, j : j + 1] * A[:, j]
            rhs = self.b_float + tol
            ok = lhs <= rhs
            if self._strict_mask.any():  # most regions have no strict row: one comparison
                ok &= np.where(self._strict_mask, lhs < rhs, True)
            out = np.all(ok, axis=1)
        return out if np.ndim(points) == 2 else out[:1]

    def contains_exact(self, point: Sequence[Number]) -> bool:
        if len(point) != self.dim:
            raise DimensionMismatchError(
                f"point has {len(point)} coordinates, polytope has dimension {self.dim}"
            )
        x = [Fraction(v) for v in point]
        for a, off, st in self.rows():
            lhs = sum((ai * xi for ai, xi in zip(a, x, strict=True)), Fraction(0))
            if (lhs >= off) if st else (lhs > off):
                return False
        return True

    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Chebyshev centre and radius (strict rows read as ``<=``); see :func:`lp.chebyshev`."""
        c, r = self._chebyshev
        return c.copy(), r

    @cached_property
    def _chebyshev(self) -> tuple[np.ndarray, float]:
        return lp.chebyshev(self.A_float, self.b_float)

    def has_interior(self) -> bool:
        return self.chebyshev()[1] > lp.INTERIOR_TOL

    def is_empty(self) -> bool:
        """Numerical emptiness: ``True`` when the LP shows even the closure empty (by a margin).

        A set with no interior whose closure is non-empty counts as non-empty here, even if its
        strict rows actually empty it (``x < 0 ∧ x >= 0``); exact answers are :mod:`verify`'s job
        (``decide_empty``). So dropping pieces for which this is ``True`` never loses a point.
        """
        return self.chebyshev()[1] < -lp.INTERIOR_TOL

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tight axis-aligned bounds by 2·dim LPs; raises if empty or unbounded."""
        box = self._bbox
        if isinstance(box, RegionError):
            raise box
        return box[0].copy(), box[1].copy()

    @cached_property
    def _bbox(self) -> tuple[np.ndarray, np.ndarray] | RegionError:
        lo = np.empty(self.dim)
        hi = np.empty(self.dim)
        for i in range(self.dim):
            e = np.zeros(self.dim)
            e[i] = 1.0
            up = lp.extent(self.A_float, self.b_float, e)
            down = lp.extent(self.A_float, self.b_float, -e)
            if up == float("-inf") or down == float("-inf"):
                return EmptyRegionError("the polytope is empty, so it has no bounding box")
            if up is None or down is None:
                return UnboundedRegionError(
                    f"the polytope is unbounded along coordinate {i}; add bounds (for example "
                    "intersect it with a box around the workspace)"
                )
            lo[i], hi[i] = -down, up
        return lo, hi

    def is_bounded(self) -> bool:
        try:
            self.bounding_box()
        except UnboundedRegionError:
            return False
        except EmptyRegionError:
            return True
        return True

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniform in the polytope: rejection from the bounding box, or hit-and-run
        when the polytope fills too little of its box."""
        lo, hi = self.bounding_box()
        if not self.has_interior():
            raise EmptyRegionError(
                "cannot sample uniformly: the polytope has no interior (empty or flat)"
            )
        X = rejection_sample(self.contains, lo, hi, n, rng)
        return X if X is not None else _hit_and_run(self, n, rng)


def rejection_sample(
    contains: Callable[[np.ndarray], np.ndarray],
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
    rng: np.random.Generator,
    rounds: int = 20,
) -> np.ndarray | None:
    """``n`` uniform points of a set inside the box ``[lo, hi]``, or ``None`` if ``rounds`` batches
    did not find enough (the set fills too little of its box)."""
    out: list[np.ndarray] = []
    got = 0
    for _ in range(rounds):
        X = rng.uniform(lo, hi, size=(max(4 * n, 256), len(lo)))
        X = X[contains(X)]
        out.append(X)
        got += len(X)
        if got >= n:
            return np.concatenate(out)[:n]
    return None


def _hit_and_run(P: Polytope, n: int, rng: np.random.Generator) -> np.ndarray:
    A, b = P.A_float, P.b_float
    x, _ = P.chebyshev()
    pts = np.empty((n, P.dim))
    thin = 5 * P.dim
    burn = 50 * P.dim
    k = 0
    step = 0
    while k < n:
        d = rng.normal(size=P.dim)
        d /= np.linalg.norm(d)
        Ad = A @ d
        slack = b - A @ x
        with np.errstate(divide="ignore"):
            t = slack / Ad
        t_hi = np.min(t[Ad > 0]) if np.any(Ad > 0) else 0.0
        t_lo = np.max(t[Ad < 0]) if np.any(Ad < 0) else 0.0
        y = x + rng.uniform(t_lo, t_hi) * d
        if P.contains(y)[0]:
            x = y
        step += 1
        if step > burn and step % thin == 0:
            pts[k] = x
            k += 1
    return pts


def _unit(n: int, i: int, v: Fraction) -> tuple[Fraction, ...]:
    return tuple(v if j == i else Fraction(0) for j in range(n))


def _same_dim(d1: int, d2: int, op: str) -> None:
    if d1 != d2:
        raise DimensionMismatchError(f"cannot {op} regions of dimension {d1} and {d2}")


def _as_points(points: np.ndarray | Sequence[float], dim: int) -> np.ndarray:
    X = np.asarray(points, dtype=float)
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] != dim:
        raise DimensionMismatchError(
            f"points have shape {np.shape(points)}; expected (N, {dim}) or ({dim},)"
        )
    if not np.all(np.isfinite(X)):
        raise InvalidCoefficientError("points contain NaN or infinite coordinates")
    return X
