"""Boolean and quantitative semantics of SpectRL formulas on finite trajectories.

A trajectory is an array ``ζ`` of shape ``(T+1, dim)``, one row a state. ``ζ[i..j]`` is the
segment of states ``i`` to ``j`` inclusive.

**The reading implemented here** ("completion semantics"). ``φ`` holds on a segment ``[i, j]``,
written ``[i, j] ⊨ φ``, when the segment *starts* at ``i`` and ``φ`` is *completed* at ``j``:

* ``[i, j] ⊨ achieve b``       iff ``ζ[j] ∈ b``;
* ``[i, j] ⊨ φ ensuring b``    iff ``[i, j] ⊨ φ`` and ``ζ[k] ∈ b`` for every ``i <= k <= j``;
* ``[i, j] ⊨ φ1; φ2``          iff ``[i, m] ⊨ φ1`` and ``[m, j] ⊨ φ2`` for some ``i <= m <= j``;
* ``[i, j] ⊨ φ1 or φ2``        iff ``[i, j] ⊨ φ1`` or ``[i, j] ⊨ φ2``;

and ``ζ ⊨ φ`` iff ``[0, j] ⊨ φ`` for some ``0 <= j <= T``.

How this differs from the literal SpectRL definitions (Jothimurugan et al. 2019; the same DP is in
keyshor/dirl ``TaskSpec.quantitative_semantics_dp``: ``achieve`` anywhere in the segment,
``ensuring`` to the segment's end, ``φ1; φ2`` split strictly as ``[i, m]`` and ``[m+1, j]``, the
whole trajectory at the top), and why:

1. *Completion at the top.* The task counts as done once it is completed; states after that are
   not constrained (literal SpectRL requires an ``ensuring`` set until the end of the episode).
   DiRL's abstract reachability, and hence our graph monitor, only ever looks at a prefix.
2. *Each ``achieve`` completes its segment,* so in ``φ1; φ2`` the second task starts at the state
   where the first one is achieved, and ``φ1``'s ``ensuring`` sets bind only up to that state.
3. *Non-strict sequencing.* The hand-over state belongs to both segments: it is in both tasks'
   ``ensuring`` sets, and one state may complete ``achieve a; achieve b`` when it is in ``a ∩ b``.
   The graph convention lets consecutive vertices share an index, so strictness is not
   expressible there.

A consequence of 3 to keep in mind when writing specs: ``achieve a; achieve b avoid a`` can never
hold (the state completing ``achieve a`` is in ``a`` and starts the avoiding task); write
``achieve a; achieve b avoid a2`` with ``a2`` the part of ``a`` that must really be avoided.

With this reading ``ζ ⊨ φ ⟺ ζ ⊨ compile_formula(φ)`` holds for every trajectory (see
:mod:`spectrl.compile`; property-tested). ``achieve`` and ``or`` agree with SpectRL exactly, and
a trajectory satisfying a formula here has a prefix satisfying it in SpectRL's non-strict reading.

**Quantitative semantics** (:func:`robustness`) follows the same recursion with ``max``/``min``:
an atom's score is the signed distance ``min_rows (b_r - a_r·x)/|a_r|`` (exact depth inside a
polytope, a lower bound on the distance outside), maximised over pieces; ``¬a`` negates, ``&``/``|``
take min/max; finally the sign is clamped to the predicate's exact region membership, so a score
``> 0`` always means "inside". Hence ``robustness(φ, ζ) > 0 ⟹ ζ ⊨ φ``.

Cost: ``O(T²)`` memory per subformula, ``O(T³)`` per ``;``; fine for episode lengths in the
hundreds.
"""

from __future__ import annotations

import numpy as np

from spectrl.errors import SpecError
from spectrl.formula import (
    Achieve,
    Atom,
    Conj,
    Ensuring,
    Formula,
    FormulaWalker,
    Not,
    Or,
    Predicate,
    Seq,
)
from spectrl.regions import Region


# ----------------------------------------------------------------------------- predicates
def holds(pred: Predicate, states: np.ndarray) -> np.ndarray:
    """Membership of each state in the predicate's region (the test the graph uses too)."""
    return pred.denotation.contains(_states(states, pred.dim))


def signed_distance(region: Region, states: np.ndarray) -> np.ndarray:
    """``max_pieces min_rows (b - a·x)/|a|``: depth inside, a lower bound of distance outside."""
    X = _states(states, region.dim)
    out = np.full(X.shape[0], -np.inf)
    for p in region.pieces:
        A, b = p.A_float, p.b_float
        if A.shape[0] == 0:
            return np.full(X.shape[0], np.inf)
        norms = np.linalg.norm(A, axis=1)
        live = norms > 0
        # a zero row reads 0 <= b (or 0 < b): always true (no constraint) or never true
        if np.any(b[~live] < 0) or np.any((b[~live] == 0) & np.asarray(p.strict)[~live]):
            continue
        if not np.any(live):
            return np.full(X.shape[0], np.inf)
        d = (b[live] - X @ A[live].T) / norms[live]
        out = np.maximum(out, d.min(axis=1))
    return out


def predicate_robustness(pred: Predicate, states: np.ndarray) -> np.ndarray:
    X = _states(states, pred.dim)
    raw = _raw(pred, X)
    inside = pred.denotation.contains(X)
    return np.where(inside, np.maximum(raw, 0.0), np.minimum(raw, 0.0))


def _raw(pred: Predicate, X: np.ndarray) -> np.ndarray:
    if isinstance(pred, Atom):
        return signed_distance(pred.region, X)
    if isinstance(pred, Not):
        return -signed_distance(pred.atom.region, X)
    left, right = _raw(pred.left, X), _raw(pred.right, X)
    return np.minimum(left, right) if isinstance(pred, Conj) else np.maximum(left, right)


# ----------------------------------------------------------------------------- Boolean
def segment_table(f: Formula, trajectory: np.ndarray) -> np.ndarray:
    """``M[i, j]`` is ``[i, j] ⊨ f`` (``False`` below the diagonal)."""
    Z = _states(trajectory, f.dim)
    return _Bool(Z).walk(f)


def satisfies(f: Formula, trajectory: np.ndarray) -> bool:
    """``ζ ⊨ f`` in the completion semantics of this module."""
    return bool(segment_table(f, trajectory)[0].any())


class _Bool(FormulaWalker[np.ndarray]):
    def __init__(self, Z: np.ndarray) -> None:
        self.Z = Z
        self.upper = np.triu(np.ones((len(Z), len(Z)), dtype=bool))
        self.memo: dict[Predicate, np.ndarray] = {}

    def walk_achieve(self, f: Achieve) -> np.ndarray:
        return self.upper & _member(f.pred, self.Z, self.memo)[None, :]

    def walk_ensuring(self, f: Ensuring, body: np.ndarray) -> np.ndarray:
        return body & _all_in(_member(f.pred, self.Z, self.memo))

    def walk_seq(self, f: Seq, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return (first.astype(float) @ second.astype(float)) > 0.5

    def walk_or(self, f: Or, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return left | right


def _member(p: Predicate, Z: np.ndarray, memo: dict[Predicate, np.ndarray]) -> np.ndarray:
    if p not in memo:
        memo[p] = p.denotation.contains(Z)
    return memo[p]


def _all_in(inside: np.ndarray) -> np.ndarray:
    """``W[i, j]``: every state ``i..j`` is inside (``i <= j``)."""
    n = len(inside)
    bad = np.concatenate([[0], np.cumsum(~inside)])
    W = (bad[None, 1:] - bad[:-1, None]) == 0
    return W & np.triu(np.ones((n, n), dtype=bool))


# ----------------------------------------------------------------------------- quantitative
def robustness_table(f: Formula, trajectory: np.ndarray) -> np.ndarray:
    """``R[i, j]``: quantitative value of ``[i, j] ⊨ f`` (``-inf`` below the diagonal)."""
    Z = _states(trajectory, f.dim)
    return _Quant(Z).walk(f)


def robustness(f: Formula, trajectory: np.ndarray) -> float:
    """``max_j R[0, j]``; positive only on satisfying trajectories (usable as a reward)."""
    return float(robustness_table(f, trajectory)[0].max())


class _Quant(FormulaWalker[np.ndarray]):
    def __init__(self, Z: np.ndarray) -> None:
        self.Z = Z
        n = len(Z)
        self.lower = np.tril(np.ones((n, n), dtype=bool), -1)
        self.memo: dict[Predicate, np.ndarray] = {}

    def _below(self, R: np.ndarray) -> np.ndarray:
        R[self.lower] = -np.inf
        return R

    def walk_achieve(self, f: Achieve) -> np.ndarray:
        n = len(self.Z)
        return self._below(np.broadcast_to(_rho(f.pred, self.Z, self.memo)[None, :], (n, n)).copy())

    def walk_ensuring(self, f: Ensuring, body: np.ndarray) -> np.ndarray:
        rho = _rho(f.pred, self.Z, self.memo)
        n = len(self.Z)
        run = np.full((n, n), -np.inf)
        for i in range(n):
            run[i, i:] = np.minimum.accumulate(rho[i:])
        return self._below(np.minimum(body, run))

    def walk_seq(self, f: Seq, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        n = len(self.Z)
        R = np.full((n, n), -np.inf)
        for m in range(n):
            R = np.maximum(R, np.minimum(first[:, m : m + 1], second[m : m + 1, :]))
        return self._below(R)

    def walk_or(self, f: Or, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return self._below(np.maximum(left, right))


def _rho(p: Predicate, Z: np.ndarray, memo: dict[Predicate, np.ndarray]) -> np.ndarray:
    if p not in memo:
        memo[p] = predicate_robustness(p, Z)
    return memo[p]


def _states(trajectory: np.ndarray, dim: int) -> np.ndarray:
    Z = np.asarray(trajectory, dtype=float)
    if Z.ndim != 2 or Z.shape[1] != dim or Z.shape[0] == 0:
        raise SpecError(f"a trajectory is a non-empty (T+1, {dim}) array, got shape {np.shape(Z)}")
    if not np.all(np.isfinite(Z)):
        raise SpecError("the trajectory contains NaN or infinite states")
    return Z
