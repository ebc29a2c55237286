"""Regions: construction, set algebra, hulls, sampling, JSON, and errors that teach."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrl.errors import (
    AutoSpecError,
    DegenerateHullError,
    DimensionMismatchError,
    EmptyInputError,
    EmptyRegionError,
    InvalidCoefficientError,
    RegionError,
    UnboundedRegionError,
)
from spectrl.regions import Polytope, Region, hull, region_from_json, region_to_json
from spectrl.regions.rational import LIMIT
from tests.strategies import polytopes, regions

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_box_rows_and_membership() -> None:
    b = Polytope.box([0, "1/2"], [2, 3.5])
    assert b.n_rows == 4 and b.b[1] == Fraction(7, 2) and b.b[3] == Fraction(-1, 2)
    pts = np.array([[1, 1], [2, 3.5], [2.01, 1], [1, 0.4]])
    assert b.contains(pts).tolist() == [True, True, False, False]
    assert b.contains_exact([Fraction(2), Fraction(7, 2)])


def test_strict_rows_exclude_their_boundary() -> None:
    p = Polytope.from_rows([[1, 0]], [1], strict=[True], dim=2)
    assert not p.contains_exact([1, 0]) and p.contains_exact([Fraction(999, 1000), 0])
    assert p.contains(np.array([[1.0, 0.0]])).tolist() == [False]


def test_float_membership_of_strict_and_closed_rows_on_their_boundaries() -> None:
    # x < 1 (strict), y <= 1 (closed), x >= 0 (closed): each boundary point either way
    p = Polytope.from_rows([[1, 0], [0, 1], [-1, 0]], [1, 1, 0], strict=[True, False, False], dim=2)
    pts = np.array([[1, 0.5], [0.5, 1], [0, 0.5], [0.999, 0.999], [0.5, 1.001], [-0.001, 0]])
    assert p.contains(pts).tolist() == [False, True, True, True, False, False]
    closed = Polytope.from_rows([[1, 0], [0, 1]], [1, 1], dim=2)
    assert closed.contains(pts[:2]).tolist() == [True, True]


def test_a_points_membership_does_not_depend_on_the_points_beside_it() -> None:
    # a general cut and points near it: the answer for each point alone equals its answer
    # in the batch (a matrix product may round one row differently with others beside it)
    rng = np.random.default_rng(0)
    for dim in (2, 3, 5):
        a = rng.uniform(-1, 1, dim).round(2)
        p = Polytope.from_rows([[str(v) for v in a]], ["1"], dim=dim)
        X = rng.normal(0, 5, (400, dim))
        X[:, 0] += (1 - X @ a) / a[0]  # onto the face, then within rounding of it
        X[:, 0] += rng.choice([-1e-15, 0.0, 1e-15], 400)
        batch = p.contains(X)
        alone = np.array([p.contains(X[k : k + 1])[0] for k in range(len(X))])
        assert np.array_equal(batch, alone) and 0 < batch.sum() < len(X)


def test_stacking_keeps_the_original_rows_first() -> None:
    b = Polytope.box([0, 0], [4, 4])
    c = b.cut([1, 1], 5).intersect(Polytope.box([1, 1], [3, 3]))
    assert c.rows()[: b.n_rows] == b.rows() and c.n_rows == b.n_rows + 1 + 4


@SETTINGS
@given(st.integers(2, 4).flatmap(lambda d: st.tuples(regions(d), regions(d))))
def test_difference_union_intersection_pointwise(pair: tuple[Region, Region]) -> None:
    P, Q = pair
    rng = np.random.default_rng(1)
    lo = np.full(P.dim, -6.0)
    hi = np.full(P.dim, 13.0)
    X = rng.uniform(lo, hi, size=(3000, P.dim))
    inP, inQ = P.contains(X), Q.contains(X)
    # pieces without interior may be dropped from a difference; generic points never lie on them
    assert (P.difference(Q).contains(X) == (inP & ~inQ)).all()
    assert (P.union(Q).contains(X) == (inP | inQ)).all()
    assert (P.intersect(Q).contains(X) == (inP & inQ)).all()
    assert (P.complement().contains(X) == ~inP).all()
    D = P.difference(Q)
    for piece in D.pieces:  # each piece is a piece of P with rows stacked on
        assert any(piece.rows()[: p.n_rows] == p.rows() for p in P.pieces)


@SETTINGS
@given(st.integers(1, 8).flatmap(lambda d: regions(d, max_pieces=3)))
def test_json_round_trip_loses_nothing(r: Region) -> None:
    doc = json.loads(json.dumps(region_to_json(r)))
    assert region_from_json(doc) == r


@SETTINGS
@given(st.integers(2, 5), st.integers(1, 60), st.integers(0, 2**31 - 1))
def test_hull_contains_every_sample_exactly(dim: int, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, dim)) * rng.uniform(0.01, 20)
    res = hull(X)
    for x in X:
        assert res.polytope.contains_exact([Fraction(v) for v in x])
    for a, b, _ in res.polytope.rows():
        for q in (*a, b):
            assert abs(q.numerator) < LIMIT and q.denominator < LIMIT


def test_hull_of_uniform_points_is_close_to_their_box() -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, size=(2000, 2))
    res = hull(X)
    assert res.method == "qhull"
    lo, hi = res.polytope.bounding_box()
    assert np.allclose(lo, X.min(axis=0), atol=1e-5) and np.allclose(hi, X.max(axis=0), atol=1e-5)


@pytest.mark.parametrize(
    ("points", "method", "affine"),
    [
        ([[1.0, 2.0]], "point", 0),
        ([[1.0, 2.0]] * 5, "point", 0),
        ([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]], "segment+affine", 1),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]], "qhull+affine", 2),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]], "qhull+affine", 2),
        ([[0.0, 0], [1, 0], [0, 1]], "qhull", 2),
    ],
)
def test_degenerate_hulls(points: list[list[float]], method: str, affine: int) -> None:
    res = hull(np.array(points))
    assert res.method == method and res.affine_dim == affine
    for x in points:
        assert res.polytope.contains_exact([Fraction(v) for v in x])
    lo, hi = res.polytope.bounding_box()
    P = np.array(points)
    assert np.all(hi - lo <= P.max(axis=0) - P.min(axis=0) + 1e-5)


def test_hull_in_chosen_coordinates_is_lifted() -> None:
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, size=(100, 4))
    res = hull(X, coords=[0, 2])
    assert res.polytope.dim == 4 and res.coords == (0, 2)
    assert all(a[1] == 0 and a[3] == 0 for a, _, _ in res.polytope.rows())
    far = X.copy()
    far[:, [1, 3]] = 1e3
    assert res.polytope.contains(far).all()


def test_high_dimensional_hull_uses_a_template() -> None:
    rng = np.random.default_rng(4)
    X = rng.normal(size=(300, 8))
    res = hull(X)
    assert res.method == "template" and res.polytope.n_rows == 2 * 8 * 8
    assert res.polytope.contains(X).all()
    capped = hull(rng.normal(size=(400, 4)), max_facets=10)
    assert capped.method == "template" and "facets" in capped.note


def test_sampling_stays_inside() -> None:
    rng = np.random.default_rng(5)
    r = Region.box([0, 0], [10, 10]).difference(Polytope.box([1, 1], [9, 9]))
    X = r.sample(500, rng)
    assert X.shape == (500, 2) and r.contains(X).all()
    thin = Polytope.box([0, 0], [100, 100]).cut([1, -1], "1/10").cut([-1, 1], "1/10")
    Y = thin.sample(50, rng)
    assert thin.contains(Y).all()


@pytest.mark.parametrize(
    ("make", "error", "words"),
    [
        (lambda: Polytope.box([0, float("nan")], [1, 1]), InvalidCoefficientError, "nan"),
        (lambda: Polytope.box([0, 0], [1, float("inf")]), InvalidCoefficientError, "inf"),
        (lambda: Polytope.box([0, 0], [1]), DimensionMismatchError, "lo has 2"),
        (lambda: Polytope.box([2], [1]), RegionError, "swap"),
        (lambda: Polytope.from_rows([[1, 0], [1]], [1, 1]), DimensionMismatchError, "row 1"),
        (lambda: Polytope.from_rows([[1]], ["x/2"]), InvalidCoefficientError, "not a rational"),
        (lambda: Polytope.from_rows([[1]], [2**40]), InvalidCoefficientError, "short rational"),
        (lambda: hull(np.zeros((0, 2))), EmptyInputError, "non-empty"),
        (lambda: hull(np.array([[0.0, np.nan]])), InvalidCoefficientError, "NaN"),
        (lambda: hull(np.zeros((3, 2)), coords=[0, 5]), DimensionMismatchError, "coordinates"),
        (lambda: hull(np.eye(3)[:, :2], method="qhull?"), DegenerateHullError, "unknown"),
        (lambda: Polytope.halfspace([1, 0], 1).bounding_box(), UnboundedRegionError, "unbounded"),
        (
            lambda: Polytope.halfspace([1, 0], 1).sample(3, np.random.default_rng()),
            UnboundedRegionError,
            "add bounds",
        ),
        (lambda: Region.empty(2).sample(3, np.random.default_rng()), EmptyRegionError, "no piece"),
        (
            lambda: Region.box([0, 0], [1, 1]).union(Region.box([0], [1])),
            DimensionMismatchError,
            "dimension 2 and 1",
        ),
        (
            lambda: Polytope.box([0, 0], [1, 1]).contains(np.zeros((3, 3))),
            DimensionMismatchError,
            "(N, 2)",
        ),
    ],
)
def test_bad_input_gets_a_clear_error(make: object, error: type, words: str) -> None:
    with pytest.raises(error) as info:
        make()  # type: ignore[operator]
    assert issubclass(error, AutoSpecError)
    assert words.lower() in str(info.value).lower()


def test_polytopes_are_hashable_values() -> None:
    a = Polytope.box([0, 0], [1, 1])
    b = Polytope.box([0, 0], [1, 1])
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1


@SETTINGS
@given(st.integers(2, 4).flatmap(lambda d: polytopes(d)))
def test_chebyshev_centre_is_inside(p: Polytope) -> None:
    c, r = p.chebyshev()
    if r > 1e-6:
        assert p.contains(c)[0]


def test_equality_rows_are_row_pairs() -> None:
    line = Polytope.box([0, 0], [4, 4]).equal([1, -1], 0)
    assert line.n_rows == 6
    assert line.contains_exact([Fraction(3, 2), Fraction(3, 2)])
    assert not line.contains_exact([Fraction(3, 2), Fraction(2)])
    assert not line.has_interior() and not line.is_empty()
