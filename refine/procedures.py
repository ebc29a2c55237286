"""The four refinement procedures of AutoSpec, each returning a candidate ``(G_r, witness)``.

None of them is trusted: the loop verifies every candidate (:func:`verify.witness.verify_step`)
before it trains or accepts it. The constructions are the corrected ones of docs/DESIGN.md §5 and
``proofs/Procedures.v``:

* SeqRefine = ReachRefine (``β(u') ∩ hull(reached)``) + AvoidRefine (``β(e) \\ hull(tails)``),
  identity witness;
* AddRefine: a waypoint ``w`` (unmapped) with ``β(w) = β(e) ∩ hull(midpoints)``;
* PastRefine: ``u*`` with ``β(u*) = β(u) ∩ {H >= 0}`` (the paper omits ``∩ β(u)``, which is
  unsound), ``u* ↦ u``; not for the source, whose states the environment draws;
* OrRefine: a fresh copy ``c`` of another parent (``c`` unmapped), never an in-place edit.

When the rollouts cannot support a procedure (no successful runs, no failing runs, a degenerate
sample), it returns :class:`CannotRefine` with the reason; it never invents regions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Protocol

import numpy as np

from refine.separate import separating_halfspace
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import HullResult, Polytope, Region, hull
from spectrl.regions.hull import Method
from verify.witness import Witness


class Rollouts(Protocol):
    """What the procedures read from an edge's evaluation rollouts (see ``refine.learn``)."""

    @property
    def trajectories(self) -> Sequence[np.ndarray]: ...

    @property
    def success(self) -> np.ndarray: ...

    @property
    def left_safe(self) -> np.ndarray: ...

    @property
    def reach_index(self) -> np.ndarray: ...

    @property
    def exit_index(self) -> np.ndarray: ...


@dataclass(frozen=True)
class Candidate:
    """A proposed refinement step; ``train`` are the edges whose policies must be (re)trained and
    ``route`` the edges whose product of success estimates replaces the weak edge's."""

    procedure: str
    edge: EdgeKey
    graph: AbstractGraph
    witness: Witness
    train: tuple[EdgeKey, ...]
    route: tuple[EdgeKey, ...]
    description: str
    details: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CannotRefine:
    procedure: str
    edge: EdgeKey
    reason: str


Outcome = Candidate | CannotRefine


@dataclass(frozen=True)
class Params:
    """Knobs of the procedures. ``margin`` grows each hull outward (sound: the result is still
    intersected with the original region, or is an unmapped waypoint)."""

    avoid_k: int = 10
    margin: float = 0.0
    min_points: int = 1
    hull_method: Method = "auto"
    coords: tuple[int, ...] | None = None


def _coords(region: Region, params: Params) -> tuple[int, ...]:
    """The coordinates a region constrains (docs/DESIGN.md §3), unless the user named them."""
    if params.coords is not None:
        return params.coords
    used = sorted({j for p in region.pieces for a in p.A for j, v in enumerate(a) if v != 0})
    return tuple(used) if used else tuple(range(region.dim))


def _hull(points: np.ndarray, region: Region, params: Params) -> HullResult:
    res = hull(points, coords=_coords(region, params), method=params.hull_method)
    if params.margin > 0:
        res = _grow(res, params.margin)
    return res


def _grow(res: HullResult, margin: float) -> HullResult:
    P = res.polytope
    b = []
    for a, off in zip(P.A, P.b, strict=True):
        norm = float(np.sqrt(sum(float(v) ** 2 for v in a)))
        b.append(off + Fraction(round(margin * norm * 1000), 1000))
    grown = Polytope(P.dim, P.A, tuple(b), P.strict)
    return HullResult(
        grown,
        res.method,
        res.n_points,
        res.affine_dim,
        res.coords,
        (res.note + f"; grown by {margin}").lstrip("; "),
    )


def _stack(region: Region, poly: Polytope) -> Region:
    """``region ∩ poly`` with the original rows first in every piece (trivial certificates)."""
    return Region(region.dim, tuple(p.intersect(poly) for p in region.pieces))


def _info(res: HullResult) -> dict[str, Any]:
    return {
        "hull_method": res.method,
        "hull_rows": res.polytope.n_rows,
        "hull_points": res.n_points,
        "hull_note": res.note,
    }


# ---------------------------------------------------------------------------- SeqRefine
def reach_refine(g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()) -> Outcome:
    """``β(u') ← β(u') ∩ hull(states of successful runs inside β(u'))``."""
    _u, v = e
    target = g.vertices[v]
    wins = [np.asarray(t) for t, s in zip(ro.trajectories, ro.success, strict=True) if s]
    if not wins:
        return CannotRefine("reach_refine", e, "no successful run reached the target")
    pts = np.concatenate([t[target.contains(t)] for t in wins])
    if len(pts) < params.min_points:
        return CannotRefine("reach_refine", e, f"only {len(pts)} reached states inside β({v})")
    try:
        res = _hull(pts, target, params)
    except AutoSpecError as exc:
        return CannotRefine("reach_refine", e, f"hull of the reached states failed: {exc}")
    V = dict(g.vertices)
    V[v] = _stack(target, res.polytope)
    g_r = g.replace(vertices=V)
    train = tuple(k for k in g.edges if k[1] == v)
    return Candidate(
        "reach_refine",
        e,
        g_r,
        {x: x for x in V},
        train,
        (e,),
        f"β({v}) ∩ hull of {len(pts)} reached states",
        _info(res),
    )


def avoid_refine(g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()) -> Outcome:
    """``β(e) ← β(e) \\ hull(last k states of the runs that left β(e))``."""
    safe = g.edges[e]
    tails = []
    for t, left, x in zip(ro.trajectories, ro.left_safe, ro.exit_index, strict=True):
        if left and x >= 0:
            tails.append(np.asarray(t)[max(0, int(x) - params.avoid_k + 1) : int(x) + 1])
    if not tails:
        return CannotRefine("avoid_refine", e, "no run left the safe region")
    pts = np.concatenate(tails)
    try:
        res = _hull(pts, safe, params)
    except AutoSpecError as exc:
        return CannotRefine("avoid_refine", e, f"hull of the unsafe tails failed: {exc}")
    E = dict(g.edges)
    E[e] = safe.difference(res.polytope)
    # the edge's runs start in β(u): a tail shorter than k reaches back into it, and removing
    # start states from the safe set only fails the runs that start there, at step 0, whatever
    # the policy does; they stay safe (still a subset of β(e), so the step stays sound)
    starts = safe.intersect(g.vertices[e[0]]).intersect(res.polytope)
    kept = "" if starts.is_empty() else "; the start states of β(" + e[0] + ") are kept"
    if not starts.is_empty():
        E[e] = E[e].union(starts)
    if not E[e].pieces:
        return CannotRefine("avoid_refine", e, "the unsafe hull covers the whole safe region")
    return Candidate(
        "avoid_refine",
        e,
        g.replace(edges=E),
        {x: x for x in g.vertices},
        (e,),
        (e,),
        f"β({e[0]}→{e[1]}) minus the hull of {len(pts)} unsafe tail states "
        f"({len(E[e].pieces)} pieces{kept})",
        _info(res),
    )


def seq_refine(g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()) -> Outcome:
    """ReachRefine and AvoidRefine together (either alone if the other cannot refine)."""
    reach = reach_refine(g, e, ro, params)
    g1 = reach.graph if isinstance(reach, Candidate) else g
    avoid = avoid_refine(g1, e, ro, params)
    parts = [c for c in (reach, avoid) if isinstance(c, Candidate)]
    if not parts:
        reasons = "; ".join(c.reason for c in (reach, avoid) if isinstance(c, CannotRefine))
        return CannotRefine("seq_refine", e, reasons)
    last = parts[-1]
    train = tuple(dict.fromkeys(k for c in parts for k in c.train))
    details = {c.procedure: c.details for c in parts}
    return Candidate(
        "seq_refine",
        e,
        last.graph,
        {x: x for x in g.vertices},
        train,
        (e,),
        " and ".join(c.description for c in parts),
        details,
    )


# ---------------------------------------------------------------------------- AddRefine
def add_refine(g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()) -> Outcome:
    """A waypoint ``w`` with ``β(w) = β(e) ∩ hull(midpoints of successful runs)`` on ``u → u'``."""
    u, v = e
    mids = [
        np.asarray(t)[int(j) // 2]
        for t, s, j in zip(ro.trajectories, ro.success, ro.reach_index, strict=True)
        if s and j >= 1
    ]
    if not mids:
        return CannotRefine("add_refine", e, "no successful run long enough to have a midpoint")
    safe = g.edges[e]
    try:
        res = _hull(np.array(mids), safe, params)
    except AutoSpecError as exc:
        return CannotRefine("add_refine", e, f"hull of the midpoints failed: {exc}")
    w = g.fresh_name(f"{u}~{v}")
    V = dict(g.vertices)
    V[w] = _stack(safe, res.polytope)
    E = {k: r for k, r in g.edges.items() if k != e}
    E[(u, w)] = safe
    E[(w, v)] = safe
    h: dict[str, str | None] = {x: x for x in g.vertices}
    h[w] = None
    return Candidate(
        "add_refine",
        e,
        g.replace(vertices=V, edges=E),
        h,
        ((u, w), (w, v)),
        ((u, w), (w, v)),
        f"waypoint {w} = β(e) ∩ hull of {len(mids)} midpoints",
        _info(res),
    )


# ---------------------------------------------------------------------------- PastRefine
def past_refine(g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()) -> Outcome:
    """Split ``u`` by a max-margin hyperplane between successful and failing start states."""
    u, v = e
    if u == g.source:
        # the source's states are the environment's initial distribution, which no refinement
        # can change: restricting β(source) would only fail the runs that start elsewhere
        return CannotRefine(
            "past_refine",
            e,
            f"{u} is the source; its start states are the environment's initial distribution",
        )
    starts = np.array([np.asarray(t)[0] for t in ro.trajectories])
    ok = np.asarray(ro.success, dtype=bool)
    if not ok.any():
        return CannotRefine("past_refine", e, "no successful run to keep")
    if ok.all():
        return CannotRefine("past_refine", e, "no failing run to separate from")
    cs = _coords(g.vertices[u], params)
    try:
        sep = separating_halfspace(starts[ok][:, cs], starts[~ok][:, cs])
    except AutoSpecError as exc:
        return CannotRefine("past_refine", e, f"no separating hyperplane: {exc}")
    a = [Fraction(0)] * g.dim
    for c, val in zip(cs, sep.normal, strict=True):
        a[c] = val
    half = Polytope(g.dim, (tuple(a),), (sep.offset,), (False,))
    restricted = _stack(g.vertices[u], half)
    details = {
        "separable": sep.separable,
        "solver": sep.solver,
        "margin": sep.margin,
        "kept_successes": sep.kept_successes,
        "kept_failures": sep.kept_failures,
    }
    V = dict(g.vertices)
    us = g.fresh_name(f"{u}*")
    V[us] = restricted
    E = {k: r for k, r in g.edges.items() if k != e}
    for p in g.predecessors(u):
        E[(p, us)] = g.edges[(p, u)]
    E[(us, v)] = g.edges[e]
    finals = set(g.finals) | ({us} if u in g.finals else set())
    h: dict[str, str | None] = {x: x for x in g.vertices}
    h[us] = u
    train = (*((p, us) for p in g.predecessors(u)), (us, v))
    return Candidate(
        "past_refine",
        e,
        g.replace(vertices=V, edges=E, finals=finals),
        h,
        train,
        ((us, v),),
        f"{us} = β({u}) ∩ successful side of a hyperplane",
        details,
    )


# ---------------------------------------------------------------------------- OrRefine
def or_refine(
    g: AbstractGraph, e: EdgeKey, ro: Rollouts | None = None, params: Params = Params()
) -> list[Outcome]:
    """Alternative routes ``u → c → u'`` through fresh copies ``c`` of other parents of ``u'``
    (or of a vertex with the same region as ``u'``: the compiler keeps the two ``goal`` vertices
    of ``a; goal or b; goal`` apart)."""
    u, v = e
    targets = [x for x in g.vertices if x == v or g.vertices[x] == g.vertices[v]]
    parents = [(p, x) for x in targets for p in g.predecessors(x) if p not in (u, v)]
    if not parents:
        return [CannotRefine("or_refine", e, f"{v} has no other parent to route through")]
    out: list[Outcome] = []
    for p, x in dict.fromkeys(parents):
        c = g.fresh_name(f"{p}@{u}")
        V = dict(g.vertices)
        V[c] = g.vertices[p]
        E = dict(g.edges)
        E[(u, c)] = g.edges[e]
        E[(c, v)] = g.edges[e].intersect(g.edges[(p, x)])
        h: dict[str, str | None] = {y: y for y in g.vertices}
        h[c] = None
        out.append(
            Candidate(
                "or_refine",
                e,
                g.replace(vertices=V, edges=E),
                h,
                ((u, c), (c, v)),
                ((u, c), (c, v)),
                f"route {u} → copy of {p} → {v}",
                {"through": p},
            )
        )
    return out


PROCEDURES = ("seq_refine", "add_refine", "past_refine", "or_refine", "route_refine")


def candidates(
    g: AbstractGraph, e: EdgeKey, ro: Rollouts, params: Params = Params()
) -> list[Outcome]:
    """Every procedure's outcome for edge ``e``, in the paper's order."""
    return [
        seq_refine(g, e, ro, params),
        add_refine(g, e, ro, params),
        past_refine(g, e, ro, params),
        *or_refine(g, e, ro, params),
    ]
