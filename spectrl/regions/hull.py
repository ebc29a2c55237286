"""Convex hulls of sample points as short-rational H-representations.

Every sample is inside the result *exactly*: normals are rounded to a grid, then each offset is
set from the samples with a rigorous floating-point error margin and rounded outward.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from spectrl.errors import DegenerateHullError, DimensionMismatchError, EmptyInputError
from spectrl.regions.polytope import Polytope, _as_points
from spectrl.regions.rational import NORMAL_GRID, ceil_grid, on_grid

Method = Literal["auto", "qhull", "template"]

#: above this dimension qhull's facet count explodes (docs/DESIGN.md §3); use a template instead
QHULL_MAX_DIM = 6


@dataclass(frozen=True)
class HullResult:
    polytope: Polytope
    #: "qhull", "template", "point" or "segment"; "+affine" when the samples span a flat
    method: str
    n_points: int
    affine_dim: int
    coords: tuple[int, ...]
    note: str = ""


def hull(
    points: np.ndarray | Sequence[Sequence[float]],
    coords: Sequence[int] | None = None,
    method: Method = "auto",
    max_facets: int = 5000,
) -> HullResult:
    """The convex hull of ``points`` in the coordinates ``coords``, lifted back to the full space
    (other coordinates free).

    ``method="auto"`` uses qhull up to :data:`QHULL_MAX_DIM` dimensions and at most ``max_facets``
    facets, else the template polytope with directions ``±e_i`` and ``±e_i ± e_j``. Degenerate
    samples (one point, duplicates, points on a flat) are handled in their affine hull, which is
    kept as a thin slab so that the samples stay inside exactly.
    """
    X = np.asarray(points, dtype=float)
    if X.ndim != 2 or X.shape[0] == 0:
        raise EmptyInputError(
            f"hull needs a non-empty (N, dim) array of points, got shape {np.shape(points)}"
        )
    dim = X.shape[1]
    X = _as_points(X, dim)
    cs = tuple(range(dim)) if coords is None else tuple(int(c) for c in coords)
    if not cs or len(set(cs)) != len(cs) or any(not 0 <= c < dim for c in cs):
        raise DimensionMismatchError(
            f"hull coordinates {list(cs)} must be distinct indices in 0..{dim - 1}"
        )
    if method not in ("auto", "qhull", "template"):
        raise DegenerateHullError(f"unknown hull method {method!r}; use auto, qhull or template")
    Y = np.unique(X[:, cs], axis=0)
    k = len(cs)
    centre = Y.mean(axis=0)
    _, S, Vt = np.linalg.svd(Y - centre, full_matrices=True)
    scale = max(1.0, float(np.abs(Y).max()))
    r = int(np.sum(1e-9 * scale < S)) if len(S) else 0

    note = ""
    if r == 0:
        normals, used = _template(k, axes_only=True), "point"
    elif method == "template" or (method == "auto" and r > QHULL_MAX_DIM):
        normals, used = _template(k), "template"
    elif r == 1:
        normals, used = np.vstack([Vt[0], -Vt[0]]), "segment"
    else:
        try:
            Z = (Y - centre) @ Vt[:r].T
            eq = ConvexHull(Z).equations[:, :r]
            normals, used = eq @ Vt[:r], "qhull"
            if method == "auto" and len(normals) > max_facets:
                note = f"qhull gave {len(normals)} facets (> {max_facets}); used the template"
                normals, used = _template(k), "template"
        except QhullError as exc:
            if method == "qhull":
                raise DegenerateHullError(f"qhull failed on {len(Y)} points: {exc}") from exc
            note = f"qhull failed ({str(exc).splitlines()[0]}); used the template"
            normals, used = _template(k), "template"
    if 0 < r < k and used != "template":
        # the flat's normal directions, kept as slabs around the samples
        normals = np.vstack([normals, Vt[r:], -Vt[r:]])
        used += "+affine"
    rows = _rows(normals, Y)
    A = []
    for q, _ in rows:
        full = [Fraction(0)] * dim
        for c, v in zip(cs, q, strict=True):
            full[c] = v
        A.append(tuple(full))
    P = Polytope(dim, tuple(A), tuple(d for _, d in rows), (False,) * len(rows))
    return HullResult(P, used, int(X.shape[0]), r, cs, note)


def _template(k: int, axes_only: bool = False) -> np.ndarray:
    dirs = []
    eye = np.eye(k)
    for i in range(k):
        dirs += [eye[i], -eye[i]]
    if not axes_only:
        for i in range(k):
            for j in range(i + 1, k):
                for si in (1, -1):
                    for sj in (1, -1):
                        dirs.append(si * eye[i] + sj * eye[j])
    return np.array(dirs)


def _rows(normals: np.ndarray, Y: np.ndarray) -> list[tuple[tuple[Fraction, ...], Fraction]]:
    """Quantise each normal, then set its offset so every sample satisfies the row exactly."""
    out: dict[tuple[Fraction, ...], Fraction] = {}
    Y.shape[1]
    for n in normals:
        n = n / np.max(np.abs(n))
        q = tuple(on_grid(v, NORMAL_GRID, "hull normal") for v in n)
        if all(v == 0 for v in q):
            continue
        qf = np.array([float(v) for v in q])
        vals = Y @ qf
        i = int(np.argmax(vals))
        # |fl(q·s) - q·s| <= (k+2)·2^-53·Σ|q_i s_i| (float(q) rounding included); 1e-12 covers it
        mag = float(np.max(np.abs(Y) @ np.abs(qf)))
        d = ceil_grid(vals[i] + 1e-12 * (1.0 + mag))
        if q not in out or d > out[q]:
            out[q] = d
    return list(out.items())
