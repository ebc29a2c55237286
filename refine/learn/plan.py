"""Plans: what a path policy follows when the start states of one vertex are better served by
different ways on (docs/DESIGN.md §7b).

``ζ ⊨ G`` asks each run to follow *some* path of ``G``, not the same path for every run. A
:class:`Switch` at a vertex ``u`` names parallel chains ``u → … → v`` (RouteRefine's branches,
one per group of start states) and picks each run's chain by its state when it is at ``u``:
the chain whose group has the nearest anchor (one of the group's start states). A
:class:`Plan` is a path with switches: per vertex the next vertex, or a switch. Its value is
the product of edge estimates along a path, with a switch counting each chain by the share of
``u``'s start states it selects (each chain's first edge is trained and estimated from its
own group only, so its estimate is conditional on the group).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from envs.types import FloatArray
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.types import IntArray


@dataclass(frozen=True, eq=False)
class Switch:
    """At vertex ``at``: chain ``i`` is ``chains[i]`` (``at`` first), taken by the runs whose
    state is nearest to one of ``anchors[i]`` (``(m_i, dim)``; ties to the lower index)."""

    at: str
    chains: tuple[tuple[str, ...], ...]
    anchors: tuple[FloatArray, ...]

    def __post_init__(self) -> None:
        if len(self.chains) < 2 or len(self.chains) != len(self.anchors):
            raise LearnError(
                f"a switch at {self.at!r} needs two or more chains, each with anchors; got "
                f"{len(self.chains)} chains and {len(self.anchors)} anchor sets"
            )
        for c, a in zip(self.chains, self.anchors, strict=True):
            if len(c) < 2 or c[0] != self.at or len(a) == 0:
                raise LearnError(f"switch at {self.at!r}: chain {list(c)} or its anchors is empty")
        anchors = tuple(np.atleast_2d(np.asarray(a, np.float64)) for a in self.anchors)
        dims = {a.shape[1] for a in anchors}
        if len(dims) != 1 or any(a.ndim != 2 or not np.isfinite(a).all() for a in anchors):
            raise LearnError(
                f"switch at {self.at!r}: the anchors must be finite points of one dimension, "
                f"got arrays of shapes {[a.shape for a in anchors]}"
            )
        object.__setattr__(self, "anchors", anchors)

    @property
    def dim(self) -> int:
        return int(self.anchors[0].shape[1])

    @property
    def heads(self) -> tuple[str, ...]:
        return tuple(c[1] for c in self.chains)

    @property
    def key(self) -> str:
        """Names the switch among those at its vertex (its chains' first hops are its own)."""
        return f"{self.at}>{','.join(self.heads)}"

    @property
    def ends(self) -> frozenset[str]:
        return frozenset(c[-1] for c in self.chains)

    @property
    def edges(self) -> set[EdgeKey]:
        return {(c[i], c[i + 1]) for c in self.chains for i in range(len(c) - 1)}

    def select(self, states: FloatArray) -> IntArray:
        """The chain each state takes."""
        X = np.atleast_2d(np.asarray(states, np.float64))
        d = np.stack(
            [np.min(np.linalg.norm(X[:, None] - a[None], axis=2), axis=1) for a in self.anchors]
        )
        out: IntArray = np.argmin(d, axis=0)
        return out

    def shares(self, states: FloatArray) -> FloatArray:
        """The share of ``states`` each chain takes."""
        if len(states) == 0:
            return np.zeros(len(self.chains))
        return np.bincount(self.select(states), minlength=len(self.chains)) / len(states)

    def holds(self, graph: AbstractGraph) -> bool:
        """Whether every chain is a path of ``graph`` (a later step may have refined it away)."""
        return self.dim == graph.dim and all(e in graph.edges for e in self.edges)

    def reattach(self, graph: AbstractGraph) -> Switch | None:
        """This switch on ``graph``, where a later step may have refined a chain's edge
        ``x → y`` into ``x → w₁ → … → y``: the edge is replaced by the shortest path of
        ``graph`` from ``x`` to ``y`` through vertices on no chain, the anchors kept (the
        groups are the same start states). Where ``x`` has no way to ``y`` left (PastRefine
        moved ``x → y`` to a copy ``x*`` of ``x``, entered from ``x``'s predecessors), the
        chain goes through a vertex on no chain between ``x``'s predecessor and ``y``.
        ``None`` if a chain's vertex is gone, no such path exists or two chains would share
        their first edge."""
        if self.at not in graph.vertices or self.dim != graph.dim:
            return None
        if self.holds(graph):
            return self
        on = {v for c in self.chains for v in c}
        chains = []
        for c in self.chains:
            out = [c[0]]
            for x, y in pairwise(c):
                hop = [y] if (x, y) in graph.edges else _detour(graph, x, y, on)
                if hop is None and len(out) > 1:  # through a copy of x, from x's predecessor
                    copies = [
                        v
                        for v in sorted(graph.successors(out[-2]))
                        if v not in on and (v, y) in graph.edges
                    ]
                    hop = [copies[0], y] if copies else None
                    out.pop()
                if hop is None:
                    return None
                out += hop
            chains.append(tuple(out))
        if len({c[1] for c in chains}) < len(chains):
            return None
        return Switch(self.at, tuple(chains), self.anchors)

    def to_json(self) -> dict[str, Any]:
        return {
            "at": self.at,
            "chains": [list(c) for c in self.chains],
            "anchors": [np.round(a, 6).tolist() for a in self.anchors],
        }

    @classmethod
    def from_json(cls, doc: Any, where: str = "switch") -> Switch:
        try:
            return cls(
                str(doc["at"]),
                tuple(tuple(str(v) for v in c) for c in doc["chains"]),
                tuple(np.asarray(a, np.float64) for a in doc["anchors"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise LearnError(f"{where}: not a switch ({exc})") from exc


def _detour(graph: AbstractGraph, x: str, y: str, avoid: set[str]) -> list[str] | None:
    """The shortest path ``x → … → y`` of ``graph`` (without ``x``) whose interior avoids
    ``avoid``, ties broken by name; ``None`` if there is none."""
    if x not in graph.vertices or y not in graph.vertices:
        return None
    parent: dict[str, str] = {x: x}
    frontier = [x]
    while frontier and y not in parent:
        nxt = []
        for u in frontier:
            for v in sorted(graph.successors(u)):
                if v not in parent and (v == y or v not in avoid):
                    parent[v] = u
                    nxt.append(v)
        frontier = [v for v in nxt if v != y]
    if y not in parent:
        return None
    path = [y]
    while parent[path[-1]] != x:
        path.append(parent[path[-1]])
    return path[::-1]


def chain_switches(steps: Sequence[Mapping[str, Any]]) -> list[Switch]:
    """The switches recorded by the accepted steps of a certified chain (``info.switch``)."""
    out = []
    for k, st in enumerate(steps):
        doc = st.get("info", {}).get("switch")
        if doc is not None:
            out.append(Switch.from_json(doc, f"step {k + 1}: info.switch"))
    return out


def candidate_switch(cand: Any) -> list[Switch]:
    """The switch a candidate brings (RouteRefine's branches), as a list of zero or one."""
    doc = getattr(cand, "details", {}).get("switch")
    return [] if doc is None else [Switch.from_json(doc, f"{cand.procedure}: switch")]


def live_switches(graph: AbstractGraph, switches: Sequence[Switch]) -> list[Switch]:
    """The switches whose chains are still paths of ``graph`` (re-attached where a later
    step refined one of their edges: :meth:`Switch.reattach`). A vertex keeps one switch per
    route: a later switch replaces one at its vertex whose chains end where its own do, and
    sits beside one whose chains go elsewhere (branches to ``M1`` and, later, to ``M2``)."""
    out: list[Switch] = []
    for s in switches:
        if (live := s.reattach(graph)) is not None:
            out = [o for o in out if o.at != live.at or o.ends != live.ends] + [live]
    return out


#: the edge (index into the plan's edges) each run starts on, from its first state
Route = Callable[[FloatArray], IntArray]
#: the edge each run goes on to from the edge it completed (the number of edges: complete)
Successor = Callable[[IntArray, FloatArray], IntArray]


@dataclass(frozen=True, eq=False)
class Plan:
    """Per vertex on the plan, the next vertex or a switch; the plan ends at a final vertex.
    ``edges`` in the order a run can meet them (depth first from the source)."""

    source: str
    finals: frozenset[str]
    step: Mapping[str, str | Switch]

    @classmethod
    def linear(cls, graph: AbstractGraph, path: Sequence[str]) -> Plan:
        steps = {path[i]: path[i + 1] for i in range(len(path) - 1)}
        return cls(path[0], frozenset({path[-1]}), steps)

    @classmethod
    def along(cls, path: Sequence[str], switches: Sequence[Switch]) -> Plan:
        """The plan that follows ``path`` and, at each switch's vertex, the switch's chains
        (which meet ``path`` again where they end), as :func:`best_plan` made it."""
        step: dict[str, str | Switch] = {path[i]: path[i + 1] for i in range(len(path) - 1)}
        for sw in switches:
            step[sw.at] = sw
            for c in sw.chains:
                step.update({c[i]: c[i + 1] for i in range(1, len(c) - 1)})
        return cls(path[0], frozenset({path[-1]}), step)

    @property
    def edges(self) -> list[EdgeKey]:
        out: list[EdgeKey] = []
        for u in self._reached():
            nxt = self.step[u]
            out += [(u, h) for h in ([nxt] if isinstance(nxt, str) else nxt.heads)]
        return out

    def _reached(self) -> list[str]:
        """The vertices a run can be at that have a next step, depth first from the source."""
        out: list[str] = []
        todo, seen = [self.source], set()
        while todo:
            u = todo.pop()
            if u in seen or u in self.finals or u not in self.step:
                continue
            seen.add(u)
            out.append(u)
            nxt = self.step[u]
            todo += reversed([nxt] if isinstance(nxt, str) else list(nxt.heads))
        return out

    @property
    def main_path(self) -> tuple[str, ...]:
        """The path through each switch's first chain (for logs and summaries)."""
        path = [self.source]
        while path[-1] not in self.finals and path[-1] in self.step:
            nxt = self.step[path[-1]]
            path.append(nxt if isinstance(nxt, str) else nxt.heads[0])
        return tuple(path)

    @property
    def depth(self) -> int:
        """The most edges a run can follow."""
        memo: dict[str, int] = {}

        def d(u: str) -> int:
            if u not in memo:
                nxt = self.step.get(u) if u not in self.finals else None
                heads = [] if nxt is None else [nxt] if isinstance(nxt, str) else nxt.heads
                memo[u] = max((1 + d(h) for h in heads), default=0)
            return memo[u]

        return d(self.source)

    @property
    def switches(self) -> list[Switch]:
        """The switches a run can meet."""
        return [s for u in self._reached() if isinstance(s := self.step[u], Switch)]

    def follow(self) -> tuple[list[EdgeKey], Route | None, Successor | None]:
        """The plan's edges, and for :class:`~spectrl.pathfollow.PathFollower` the ``start``
        and ``successor`` functions that route each run along it by its state."""
        edges = self.edges
        if not self.switches:  # a path: the next edge in order
            return edges, None, None
        index = {e: i for i, e in enumerate(edges)}
        k = len(edges)

        def out_of(v: str, X: FloatArray) -> IntArray:
            if v in self.finals or v not in self.step:
                return np.full(len(X), k, dtype=np.int64)
            nxt = self.step[v]
            if isinstance(nxt, str):
                return np.full(len(X), index[(v, nxt)], dtype=np.int64)
            heads = np.array([index[(v, h)] for h in nxt.heads], dtype=np.int64)
            return heads[nxt.select(X)]

        def successor(segments: IntArray, X: FloatArray) -> IntArray:
            out = np.full(len(segments), k, dtype=np.int64)
            for i in np.unique(segments).tolist():
                m = segments == i
                out[m] = out_of(edges[i][1], X[m])
            return out

        return edges, (lambda X: out_of(self.source, X)), successor


def _value(
    u: str,
    choice: str | Switch,
    est: Mapping[EdgeKey, float],
    value: Mapping[str, float],
    shares: Mapping[str, FloatArray],
) -> float:
    """The value of going on from ``u`` by ``choice`` (an out-edge's head or a switch)."""
    if isinstance(choice, str):
        return est.get((u, choice), 0.0) * value.get(choice, 0.0)
    w = shares.get(choice.key, np.zeros(len(choice.chains)))
    return sum(
        float(s) * est.get((u, h), 0.0) * value.get(h, 0.0)
        for s, h in zip(w, choice.heads, strict=True)
    )


def best_plan(
    graph: AbstractGraph,
    estimates: Mapping[EdgeKey, float],
    switches: Sequence[Switch],
    shares: Mapping[str, FloatArray],
) -> tuple[Plan | None, float]:
    """The plan maximising its value (``(None, 0.0)`` if no final vertex can be reached with
    positive estimates). ``shares[sw.key]``: the share of ``sw.at``'s start states each chain
    of ``sw`` takes. A chain's first edge is no option on its own: its estimate is
    conditional on its group."""
    order = graph.topological_order()
    if order is None:
        raise LearnError(f"the graph has a cycle {graph.find_cycle()}; abstract graphs are DAGs")
    at: dict[str, list[Switch]] = {}
    for sw in switches:
        at.setdefault(sw.at, []).append(sw)
    value: dict[str, float] = {}
    step: dict[str, str | Switch] = {}
    for u in reversed(order):
        if u in graph.finals:
            value[u] = 1.0
            continue
        best, pick = 0.0, None
        here = at.get(u, [])
        # a chain's first edge is estimated from its own group only: never a way for all runs
        heads = {h for sw in here for h in sw.heads}
        singles = [v for v in sorted(graph.successors(u)) if v not in heads]
        choices: list[str | Switch] = [*singles, *here]
        for choice in choices:
            val = _value(u, choice, estimates, value, shares)
            if val > best * (1 + 1e-12):
                best, pick = val, choice
        if pick is not None:
            value[u], step[u] = best, pick
    if value.get(graph.source, 0.0) <= 0.0:
        return None, 0.0
    return Plan(graph.source, graph.finals, step), value[graph.source]


def plan_value(
    plan: Plan, estimates: Mapping[EdgeKey, float], shares: Mapping[str, FloatArray]
) -> float:
    """The value of ``plan`` under ``estimates`` (e.g. the edges' lower bounds)."""
    return _values(plan, estimates, shares)[plan.source]


def _values(
    plan: Plan, estimates: Mapping[EdgeKey, float], shares: Mapping[str, FloatArray]
) -> dict[str, float]:
    """Per vertex a run of ``plan`` can reach, its value from there on."""
    memo: dict[str, float] = {}

    def v(u: str) -> float:
        if u not in memo:
            nxt = plan.step.get(u)
            if u in plan.finals or nxt is None:
                memo[u] = float(u in plan.finals)
            else:
                heads = [nxt] if isinstance(nxt, str) else list(nxt.heads)
                memo[u] = _value(u, nxt, estimates, {h: v(h) for h in heads}, shares)
        return memo[u]

    v(plan.source)
    return memo


def edge_gains(
    plan: Plan, estimates: Mapping[EdgeKey, float], shares: Mapping[str, FloatArray]
) -> dict[EdgeKey, float]:
    """Per edge of ``plan``, what the plan's value would gain were the edge certain: the
    share of runs that take it, times its failure rate, times the value from its head on.
    Along a path this orders the edges as their estimates do; a switch's chains count by
    the share of runs they take."""
    value = _values(plan, estimates, shares)
    edges = plan.edges
    indeg: dict[str, int] = {}
    for _, h in edges:
        indeg[h] = indeg.get(h, 0) + 1
    reach, gains = {plan.source: 1.0}, {}
    todo = [plan.source]
    while todo:  # the plan's vertices in topological order: a vertex once all its ways in
        u = todo.pop()
        out = [(a, h) for a, h in edges if a == u]
        nxt = plan.step.get(u)
        w = np.ones(len(out))
        if isinstance(nxt, Switch):
            w = shares.get(nxt.key, np.zeros(len(out)))
        for (_, h), share in zip(out, w, strict=True):
            p, took = estimates.get((u, h), 0.0), reach.get(u, 0.0) * float(share)
            gains[(u, h)] = took * (1.0 - p) * value.get(h, 0.0)
            reach[h] = reach.get(h, 0.0) + took * p
            indeg[h] -= 1
            if indeg[h] == 0:
                todo.append(h)
    return gains
