"""DiRL (Jothimurugan et al., NeurIPS 2021): Dijkstra over the abstract graph with edge cost
``-log P(e)``, training each edge from the reach distribution of the best path to its source."""

from __future__ import annotations

import heapq
import math

import numpy as np

from refine.learn.base import Learner
from refine.learn.joins import ChainRef, arrivals, chain_joins, last_hop
from refine.learn.policy import EdgePolicy
from refine.learn.result import edge_seed
from refine.learn.session import Session
from spectrl.graph import EdgeKey
from spectrl.types import FloatArray


class DiRL(Learner):
    """Pop the cheapest vertex ``u`` (the source first); train every edge ``u → v`` to a
    not-yet-finished ``v`` from the states reached at ``u`` by ``u``'s best incoming edge (the
    initial states at the source), estimate ``P(u → v)`` from ``n_eval`` rollouts and relax
    ``cost(v) = cost(u) - log P(u → v)``; stop when a final vertex is popped. Vertices whose
    incoming edges all have estimate 0 are never expanded. The chains of a switch
    (:mod:`refine.learn.plan`) are all trained: each serves its own share of the runs, so
    the edge into a vertex another chain reached first is trained too, and once a final vertex
    is popped the chains' vertices still waiting are expanded before the search stops."""

    name = "dirl"

    def _run(self, session: Session, reuse: dict[EdgeKey, EdgePolicy]) -> None:
        g = session.graph
        cost: dict[str, float] = {g.source: 0.0}
        parent: dict[str, EdgeKey] = {}
        finished: set[str] = set()
        heap: list[tuple[float, str]] = [(0.0, g.source)]
        session.set_starts(g.source, None)
        chained = {e for sw in session.switches for e in sw.edges}
        on_chain = {a for a, _ in chained}
        joins = {} if session.replays else chain_joins(session.switches)
        ended = False  # a final vertex was popped: only the chains are finished

        def fresh(es: list[EdgeKey]) -> list[EdgeKey]:
            return [e for e in es if e not in reuse and e not in session.done]

        def beside() -> list[EdgeKey]:  # chain hops out of other vertices, at once
            return fresh(_beside(session, heap, finished, parent, chained, joins, reuse))

        while heap:
            c, u = heapq.heappop(heap)
            if u in finished or (ended and u not in on_chain):
                continue
            if u in joins and (wait := _pending(joins[u], session, finished, cost)) > c:
                heapq.heappush(heap, (wait, u))  # until every chain into u is trained
                continue
            finished.add(u)
            if u != g.source:
                session.set_starts(u, _starts_at(session, u, parent[u], joins), parent[u])
            if u in g.finals:
                ended = True
                if not any(v in on_chain and v not in finished for _, v in heap):
                    break
                continue
            edges = [
                (u, v)
                for v in sorted(g.successors(u))
                if (u, v) in chained or (v not in finished and not ended)
            ]
            edges = [e for e in edges if not _deferred(session, e, reuse.get(e))]
            if session.executor is not None:
                session.train_ahead(list(dict.fromkeys(fresh(edges) + beside())), then=beside)
            for e in edges:
                v = e[1]
                if e in reuse:
                    session.reuse(e, reuse[e])
                elif e not in session.done:
                    session.train(e)
                ro = session.final_eval(e)
                if ro.successes == 0:
                    continue
                nc = cost[u] - math.log(ro.p_hat)
                if nc < cost.get(v, math.inf) - 1e-12:
                    cost[v] = nc
                    parent[v] = e
                    heapq.heappush(heap, (nc, v))


def _beside(
    session: Session,
    heap: list[tuple[float, str]],
    finished: set[str],
    parent: dict[str, EdgeKey],
    chained: set[EdgeKey],
    joins: dict[str, list[ChainRef]],
    reuse: dict[EdgeKey, EdgePolicy],
) -> list[EdgeKey]:
    """The chain hops that can train now beside the popped vertex's edges, on the executor's
    other workers: one per chain, the first not yet trained. A chain vertex is ready when the
    edge the serial search will enter it by is known -- it waits in the heap with every way
    in done, or its one way in was trained ahead and succeeded -- so its start states and
    seeds are those the search gives it when it pops it (it pops every chain vertex: chains
    are all trained). Their starts are set now, to those values; the pops and books stay in
    the serial order."""
    g, out, seen = session.graph, [], set(finished)
    # the heap's vertices, and the heads of edges trained ahead out of finished ones (the
    # popped vertex's, booked after this)
    todo = [w for _, w in sorted(heap)] + sorted(v for a, v in session.done if a in finished)
    while todo:
        w = todo.pop(0)
        if w in seen or w in joins or w in g.finals:
            continue
        seen.add(w)
        nxt = [(w, v) for v in g.successors(w) if (w, v) in chained]
        ins = g.predecessors(w)
        pending = [(a, w) for a in ins if (a, w) in session.done]
        if len(ins) == 1 and pending and session.done[pending[0]].rollouts.successes > 0:
            via = pending[0]
        elif not pending and w in parent and all(a in finished for a in ins):
            via = parent[w]
        else:
            continue
        if not nxt:  # off every chain: the search may never pop it, so its starts wait
            continue
        session.set_starts(w, _starts_at(session, w, via, joins), via)
        for e in nxt:
            if e in session.done:  # trained ahead: its head can be ready in turn
                todo.append(e[1])
            elif e not in session.rollouts and not _deferred(session, e, reuse.get(e)):
                out.append(e)
    return out


def _deferred(session: Session, e: EdgeKey, policy: EdgePolicy | None) -> bool:
    """Whether ``e`` is left out (``Learner.learn``'s ``scope``): outside the scope, and it
    would cost work -- it has no policy to reuse, or its starts have changed, so that it would
    be rolled out again."""
    if session.scope is None or e in session.scope:
        return False
    if policy is not None and session.job(e).estimate_key() in policy.estimates:
        return False  # its starts are those of an estimate it has: no work here
    session.deferred.add(e)
    return True


def _pending(
    refs: list[ChainRef], session: Session, finished: set[str], cost: dict[str, float]
) -> float:
    """The cost after which the last chain into a join that can still arrive there will have
    trained its last hop: the latest first unfinished vertex of such a chain (``-inf`` if every
    chain is trained or cannot arrive: no vertex of it has been reached)."""
    wait = -math.inf
    for sw, i in refs:
        if last_hop((sw, i)) in session.rollouts:
            continue
        y = next((v for v in sw.chains[i][1:-1] if v not in finished), None)
        if y is not None and y in cost:
            wait = max(wait, cost[y] + 1e-9)
    return wait


def _starts_at(
    session: Session, u: str, via: EdgeKey, joins: dict[str, list[ChainRef]]
) -> FloatArray:
    """DiRL's reach distribution of ``via``; at a join that ``via`` is a chain into, the
    arrivals of all its chains (:mod:`refine.learn.joins`)."""
    refs = joins.get(u, [])
    if any(last_hop(r) == via for r in refs):
        rng = np.random.default_rng(edge_seed(session.config.seed, (u, ""), "arrivals"))
        mixed = arrivals(refs, session.rollouts, session.starts, session.config.n_eval, rng)
        if mixed is not None:
            return mixed
    ahead = session.done.get(via)  # trained ahead, not booked yet (:func:`_beside`)
    return (ahead.rollouts if ahead is not None else session.rollouts[via]).reached_states
