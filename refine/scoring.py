"""How the refinement loop weighs edges and candidates: which weak edge comes next, what a
candidate's route must beat, which candidates are not worth training, which policies carry
over to a candidate's graph."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from refine.learn import LearnResult
from refine.learn.plan import Switch, best_plan, edge_gains
from refine.procedures import Candidate, CannotRefine, Outcome
from spectrl.graph import AbstractGraph, EdgeKey


def route_success(
    result: LearnResult,
    route: tuple[EdgeKey, ...],
    old: AbstractGraph | None = None,
    switch: Sequence[Switch] = (),
) -> float:
    """Product of the route's edge estimates. A route that starts at a vertex the refinement
    created (PastRefine's ``u*``) must first be entered: its best incoming edge counts too. A
    route of parallel chains (``switch``) counts each chain by the share of runs it takes."""
    if switch:
        sw = switch[0]
        shares = result.shares.get(sw.key, np.zeros(len(sw.chains)))
        est = result.estimates
        chains = [
            math.prod(est.get((c[i], c[i + 1]), 0.0) for i in range(len(c) - 1)) for c in sw.chains
        ]
        return float(sum(float(s) * p for s, p in zip(shares, chains, strict=True)))
    p = 1.0
    for e in route:
        ro = result.rollouts.get(e)
        p *= 0.0 if ro is None else ro.p_hat
    if route and old is not None and route[0][0] not in old.vertices:
        first = route[0][0]
        into = [ro.p_hat for (a, b), ro in result.rollouts.items() if b == first]
        p *= max(into, default=0.0)
    return p


def baseline(result: LearnResult, old: AbstractGraph, cand: Candidate) -> float:
    """What the candidate's route must beat: the weak edge's estimate, times the best way into
    its source when the route starts at a vertex the refinement created (so both sides count
    the same edges)."""
    p = result.rollouts[cand.edge].p_hat
    first = cand.route[0][0] if cand.route else None
    if first is not None and first not in old.vertices:
        u = cand.witness.get(first)
        if u is not None and u != old.source:
            p *= max((ro.p_hat for (a, b), ro in result.rollouts.items() if b == u), default=0.0)
    return p


def weak_edges(
    result: LearnResult,
    threshold: float,
    done: Mapping[EdgeKey, float | None],
    paper: Callable[[EdgeKey], bool] | None = None,
) -> list[EdgeKey]:
    """Learned edges below ``p`` that were not tried yet, or whose estimate has changed since
    they were tried (``done``: the estimate then, None if unknown): those on the best path
    first, then those off it that :func:`could_beat` it; each group weakest first, ties in
    path order (the edge that blocks a path is the one to repair). With switches on the plan,
    its edges come by what their repair would gain end to end
    (:func:`~refine.learn.plan.edge_gains`): a weak chain that
    few runs take waits for one that many take. Among edges tied on that score, those that one
    of the paper's procedures can refine (``paper``, e.g. an OrRefine through a learned branch)
    come before those that only RouteRefine's exploration could."""
    weak = _untried(result, threshold, done)
    plan = result.plan
    first = [e for e in (plan.edges if plan is not None else []) if e in weak]

    def score(e: EdgeKey) -> float:
        return result.rollouts[e].p_hat

    if plan is not None and plan.switches:  # a chain counts by the share of runs it takes
        gain = edge_gains(plan, result.estimates, result.shares)
        first = _ordered(first, lambda e: -gain[e], paper)
    else:
        first = _ordered(first, score, paper)  # stable: ties keep path order
    rest = [e for e in weak if e not in first and could_beat(result, e)]
    return first + _ordered(rest, score, paper)


def _ordered(
    edges: list[EdgeKey],
    key: Callable[[EdgeKey], float],
    paper: Callable[[EdgeKey], bool] | None,
) -> list[EdgeKey]:
    """``edges`` by ``key``; within a tie, the edges ``paper`` accepts first (it is asked only
    about tied edges: it makes the procedures' candidates)."""
    out = sorted(edges, key=key)
    if paper is None:
        return out
    tied = {k for k, n in Counter(key(e) for e in out).items() if n > 1}
    rank = {e: 0 if key(e) not in tied or paper(e) else 1 for e in out}
    return sorted(out, key=lambda e: (key(e), rank[e]))


def stop_reason(result: LearnResult, threshold: float, done: Mapping[EdgeKey, float | None]) -> str:
    """Why the loop stops once :func:`weak_edges` is empty, for the log and the summary."""
    below = [e for e, ro in result.rollouts.items() if ro.p_hat < threshold]
    if not below:
        return f"every learned edge reaches p = {threshold}"
    on = set(result.plan.edges) if result.plan is not None else set()
    off = [e for e in _untried(result, threshold, done) if e not in on]
    if off and result.plan is None:
        return (
            f"no weak edge left to refine: no path has positive estimates, and none of the "
            f"{len(off)} edges off the tried ones would give one even if certain; the rest "
            "were tried at their current estimates"
        )
    if off:
        return (
            f"no weak edge left to refine: {len(off)} off the best plan could not beat its "
            f"product {result.product:.3f} even if certain; the rest were tried at their "
            "current estimates"
        )
    return "no weak edge left to refine: each was tried at its current estimate"


def versus(after: float, before: float) -> tuple[str, str]:
    """Two success probabilities with the fewest decimals (3 to 6) that tell them apart: a
    route whose hops all succeed sometimes improves on 0 by less than 0.0005."""
    for d in range(3, 7):
        a, b = f"{after:.{d}f}", f"{before:.{d}f}"
        if a != b:
            return a, b
    return f"{after:.3f}", f"{before:.3f}"


def _untried(
    result: LearnResult, threshold: float, done: Mapping[EdgeKey, float | None]
) -> list[EdgeKey]:
    """The edges below ``p`` not tried yet, or tried at another estimate than today's."""
    return [
        e
        for e, ro in result.rollouts.items()
        if ro.p_hat < threshold and (e not in done or changed(done[e], ro.p_hat))
    ]


def could_beat(result: LearnResult, e: EdgeKey) -> bool:
    """Whether repairing ``e``, an edge off the best plan, could give a better plan: were ``e``
    certain, and every edge not learned yet certain too (an optimistic bound), would the best
    plan beat today's? If not, the estimates say its repair is time spent for nothing (a weak
    branch of a choice whose other branch already works better than it ever could)."""
    est = {k: 1.0 for k in result.graph.edges} | result.estimates | {e: 1.0}
    plan = result.plan
    switches = plan.switches if plan is not None else []
    _, bound = best_plan(result.graph, est, switches, result.shares)
    return bound > result.product * (1 + 1e-9)


def changed(then: float | None, now: float) -> bool:
    """Whether an edge tried at estimate ``then`` is worth trying again: an accepted step
    elsewhere changed where its runs start (so its candidates differ); with the same estimate
    its candidates would be trained again to the same results."""
    return then is not None and then != now


def no_op(g: AbstractGraph, out: Outcome) -> Outcome:
    """A candidate whose graph is the current one (e.g. a hull of reached states that covers
    the whole target) would only re-evaluate the same policies: not worth a training round."""
    if isinstance(out, Candidate) and out.graph == g:
        return CannotRefine(out.procedure, out.edge, "the refined graph is the current one")
    return out


def reusable(
    result: LearnResult, old: AbstractGraph, new: AbstractGraph, train: tuple[EdgeKey, ...]
) -> dict[EdgeKey, Any]:
    """Policies whose edge task is unchanged (same safe set, same target region)."""
    out = {}
    for e, pol in result.policies.items():
        if e in train or e not in new.edges:
            continue
        if new.edges[e] == old.edges[e] and new.vertices[e[1]] == old.vertices[e[1]]:
            out[e] = pol
    return out


def lowers(before: LearnResult, after: LearnResult) -> str | None:
    """Why ``after`` (a completed candidate's result) is worse than ``before`` beyond sampling
    error, or None: its measured end-to-end success's 95% interval wholly below today's
    (without end-to-end runs: the best plans' bands, each edge at its Wilson bounds). A
    candidate is judged by its own route; this catches one that lowers the plan as a whole (a
    switch that took another route's start-state split, docs/DESIGN.md §7f). Refusing a
    verified step is always sound: the chain stays as certified."""
    if before.end_to_end is not None and after.end_to_end is not None:
        what, now, new = "end-to-end success", before.end_to_end_ci, after.end_to_end_ci
        p, q = before.end_to_end_p, after.end_to_end_p
    else:
        what, now, new = "best plan's product", before.product_ci, after.product_ci
        p, q = before.product, after.product
    if p > 0.0 and new[1] < now[0]:
        return (
            f"its {what} {q:.3f} [{new[0]:.3f}, {new[1]:.3f}] is below today's "
            f"{p:.3f} [{now[0]:.3f}, {now[1]:.3f}]"
        )
    return None


def report(log: Callable[[str], None], when: str, r: LearnResult) -> None:
    if not r.best_path:  # nothing was rolled out: no number, not 0.000 [0.000, 1.000]
        log(f"[{when}] no path with positive estimates yet; end-to-end success not measured")
        return
    lo, hi = r.end_to_end_ci
    plo, phi = r.product_ci
    path = " -> ".join(r.best_path)
    for sw in r.plan.switches if r.plan else []:
        shares = ", ".join(f"{s:.2f}" for s in r.shares.get(sw.key, []))
        path += f" (at {sw.at}: {len(sw.chains)} chains by start state, shares {shares})"
    log(
        f"[{when}] best path {path}; product of edge estimates {r.product:.3f} "
        f"[{plo:.3f}, {phi:.3f}]; end-to-end success {r.end_to_end_p:.3f} [{lo:.3f}, {hi:.3f}]"
    )
