"""DiRL (Jothimurugan et al., NeurIPS 2021): Dijkstra over the abstract graph with edge cost
``-log P(e)``, training each edge from the reach distribution of the best path to its source."""

from __future__ import annotations

import heapq
import math

from refine.learn.base import Learner
from refine.learn.policy import EdgePolicy
from refine.learn.session import Session
from spectrl.graph import EdgeKey


class DiRL(Learner):
    """Pop the cheapest vertex ``u`` (the source first); train every edge ``u → v`` to a
    not-yet-finished ``v`` from the states reached at ``u`` by ``u``'s best incoming edge (the
    initial states at the source), estimate ``P(u → v)`` from ``n_eval`` rollouts and relax
    ``cost(v) = cost(u) - log P(u → v)``; stop when a final vertex is popped. Vertices whose
    incoming edges all have estimate 0 are never expanded."""

    name = "dirl"

    def _run(self, session: Session, reuse: dict[EdgeKey, EdgePolicy]) -> None:
        g = session.graph
        cost: dict[str, float] = {g.source: 0.0}
        parent: dict[str, EdgeKey] = {}
        finished: set[str] = set()
        heap: list[tuple[float, str]] = [(0.0, g.source)]
        session.set_starts(g.source, None)
        while heap:
            c, u = heapq.heappop(heap)
            if u in finished:
                continue
            finished.add(u)
            if u != g.source:
                session.set_starts(u, session.rollouts[parent[u]].reached_states, parent[u])
            if u in g.finals:
                break
            edges = [(u, v) for v in sorted(g.successors(u)) if v not in finished]
            session.train_ahead([e for e in edges if e not in reuse])
            for e in edges:
                v = e[1]
                if e in reuse:
                    session.reuse(e, reuse[e])
                elif e not in session.done:
                    session.train(e)
                ro = session.final_eval(e)
                if ro.successes == 0:
                    continue
                nc = c - math.log(ro.p_hat)
                if nc < cost.get(v, math.inf) - 1e-12:
                    cost[v] = nc
                    parent[v] = e
                    heapq.heappush(heap, (nc, v))
