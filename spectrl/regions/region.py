"""Regions: finite unions of polytopes of one dimension (the empty union is the empty set)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from spectrl.errors import (
    DimensionMismatchError,
    EmptyInputError,
    EmptyRegionError,
    RegionError,
    RegionTooLargeError,
)
from spectrl.regions.polytope import Polytope, Row, _as_points, rejection_sample
from spectrl.regions.rational import Number

#: the most candidate pieces one union, intersection or difference may build: differences
#: multiply pieces (each level of nested complements multiplies them again) and every candidate
#: costs an LP, so an unbounded operation is a hang, not an answer
MAX_PIECES = 20_000


@dataclass(frozen=True)
class Region:
    """A union of :class:`Polytope` pieces, all of dimension ``dim``."""

    dim: int
    pieces: tuple[Polytope, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.dim, int) or self.dim < 1:
            raise RegionError(f"a region needs a dimension >= 1, got {self.dim!r}")
        for i, p in enumerate(self.pieces):
            if not isinstance(p, Polytope):
                raise RegionError(f"piece {i} of a region is a {type(p).__name__}, not a Polytope")
            if p.dim != self.dim:
                raise DimensionMismatchError(
                    f"piece {i} has dimension {p.dim} but the region has dimension {self.dim}"
                )

    # ----------------------------------------------------------------- constructors
    @classmethod
    def of(cls, *pieces: Polytope) -> Region:
        if not pieces:
            raise EmptyInputError("Region.of needs at least one polytope; use Region.empty(dim)")
        return cls(pieces[0].dim, tuple(pieces))

    @classmethod
    def empty(cls, dim: int) -> Region:
        return cls(dim, ())

    @classmethod
    def universe(cls, dim: int) -> Region:
        return cls(dim, (Polytope.universe(dim),))

    @classmethod
    def box(cls, lo: Sequence[Number], hi: Sequence[Number]) -> Region:
        return cls.of(Polytope.box(lo, hi))

    @classmethod
    def boxes(cls, boxes: Iterable[tuple[Sequence[Number], Sequence[Number]]]) -> Region:
        ps = tuple(Polytope.box(lo, hi) for lo, hi in boxes)
        if not ps:
            raise EmptyInputError("Region.boxes needs at least one (lo, hi) pair")
        return cls(ps[0].dim, ps)

    @staticmethod
    def lift(x: Polytope | Region) -> Region:
        return x if isinstance(x, Region) else Region(x.dim, (x,))

    # ----------------------------------------------------------------- set algebra
    def union(self, other: Polytope | Region, max_pieces: int = MAX_PIECES) -> Region:
        o = Region.lift(other)
        _check(self.dim, o.dim, "unite")
        _cap(len(self.pieces) + len(o.pieces), max_pieces, "union", self, o)
        return Region(self.dim, self.pieces + o.pieces)

    def intersect(self, other: Polytope | Region, max_pieces: int = MAX_PIECES) -> Region:
        """Pairwise intersection of pieces (rows stacked, ours first); empty pieces dropped."""
        o = Region.lift(other)
        _check(self.dim, o.dim, "intersect")
        _cap(len(self.pieces) * len(o.pieces), max_pieces, "intersection", self, o)
        out = [p.intersect(q) for p in self.pieces for q in o.pieces]
        return Region(self.dim, tuple(p for p in out if not p.is_empty()))

    def difference(
        self, other: Polytope | Region, drop_flat: bool = True, max_pieces: int = MAX_PIECES
    ) -> Region:
        """``self \\ other`` as disjoint pieces ``P ∧ q_1 … q_{j-1} ∧ ¬q_j`` (docs/DESIGN.md §3).

        With ``drop_flat`` pieces without interior are dropped: the result is then the difference
        up to a set of measure zero and always a subset of ``self``. Raises
        :class:`~spectrl.errors.RegionTooLargeError` before it would consider more than
        ``max_pieces`` candidate pieces in all.
        """
        o = Region.lift(other)
        _check(self.dim, o.dim, "subtract")
        pieces = list(self.pieces)
        work = 0
        for q in o.pieces:
            work += len(pieces) * q.n_rows
            _cap(work, max_pieces, "difference", self, o)
            pieces = [r for p in pieces for r in subtract(p, q, drop_flat)]
        return Region(self.dim, tuple(pieces))

    def complement(self, max_pieces: int = MAX_PIECES) -> Region:
        return Region.universe(self.dim).difference(self, False, max_pieces)

    def cut(self, a: Sequence[Number], b: Number, strict: bool = False) -> Region:
        return Region(self.dim, tuple(p.cut(a, b, strict) for p in self.pieces))

    # ----------------------------------------------------------------- numerics
    def contains(self, points: np.ndarray | Sequence[float], tol: float = 0.0) -> np.ndarray:
        X = _as_points(points, self.dim)
        out = np.zeros(X.shape[0], dtype=bool)
        for p in self.pieces:
            out |= p.contains(X, tol)
        return out

    def contains_exact(self, point: Sequence[Number]) -> bool:
        return any(p.contains_exact(point) for p in self.pieces)

    def is_empty(self) -> bool:
        return all(p.is_empty() for p in self.pieces)

    def thin_and_strict(self) -> bool:
        """No piece has an interior and some piece has a strict row: :meth:`is_empty` (a test
        of the closure) cannot tell such a region from an empty one (``x < 0 ∧ x >= 0``)."""
        pieces = self.pieces
        return any(any(p.strict) for p in pieces) and not any(p.has_interior() for p in pieces)

    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the piece with the largest inscribed ball."""
        if not self.pieces:
            raise EmptyRegionError("the empty region has no centre")
        return max((p.chebyshev() for p in self.pieces), key=lambda cr: cr[1])

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        boxes = [p.bounding_box() for p in self.pieces if not p.is_empty()]
        if not boxes:
            raise EmptyRegionError("the region is empty, so it has no bounding box")
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        return lo, hi

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniform in the union (rejection from the union's bounding box, falling back
        to pieces weighted by their box volume when the union fills little of its box)."""
        solid = [p for p in self.pieces if p.has_interior()]
        if not solid:
            raise EmptyRegionError("cannot sample: the region has no piece with an interior")
        lo, hi = self.bounding_box()
        X = rejection_sample(self.contains, lo, hi, n, rng)
        if X is not None:
            return X
        # Thin unions: sample pieces weighted by box volume (approximately uniform; overlaps and
        # boxes looser than their pieces skew the weights).
        vols = np.array(
            [np.prod(np.maximum(p.bounding_box()[1] - p.bounding_box()[0], 1e-12)) for p in solid]
        )
        counts = rng.multinomial(n, vols / vols.sum())
        parts = [p.sample(int(k), rng) for p, k in zip(solid, counts, strict=True) if k > 0]
        return np.concatenate(parts)[:n]

    @property
    def n_rows(self) -> int:
        return sum(p.n_rows for p in self.pieces)


def negate(row: Row) -> Row:
    """The complement of one halfspace: ``¬(a·x <= b)`` is ``-a·x < -b`` and vice versa."""
    a, b, strict = row
    return (tuple(-v for v in a), -b, not strict)


def subtract(p: Polytope, q: Polytope, drop_flat: bool = True) -> list[Polytope]:
    """``p \\ q`` as the disjoint pieces ``p ∧ q_1 … q_{j-1} ∧ ¬q_j``."""
    if q.n_rows == 0:
        return []
    rows = q.rows()
    out: list[Polytope] = []
    for j in range(len(rows)):
        piece = p.stack([*rows[:j], negate(rows[j])])
        if drop_flat and not piece.has_interior():
            continue
        if not drop_flat and piece.is_empty():
            continue
        out.append(piece)
    return out


def _cap(n: int, most: int, op: str, a: Region, b: Region) -> None:
    if n > most:
        raise RegionTooLargeError(
            f"the {op} of a region of {len(a.pieces)} pieces ({a.n_rows} rows) and one of "
            f"{len(b.pieces)} pieces ({b.n_rows} rows) needs more than {most} candidate pieces; "
            "simplify the regions (nested complements and differences multiply pieces)"
        )


def _check(d1: int, d2: int, op: str) -> None:
    if d1 != d2:
        raise DimensionMismatchError(f"cannot {op} regions of dimension {d1} and {d2}")
