"""Abstract graphs (DiRL) and abstract reachability ``ζ ⊨ G``.

The index convention, used by the monitor here, the compiler, the witness checks and the Coq
development alike: a trajectory ``ζ = ζ[0..T]`` satisfies ``G`` iff there are a path
``u_0 → u_1 → … → u_k`` from the source ``u_0`` to a final vertex ``u_k`` (``k >= 0``) and indices
``0 = i_0 <= i_1 <= … <= i_k <= T`` with

* ``ζ[i_j] ∈ β(u_j)`` for every ``j``, and
* ``ζ[t] ∈ β(u_{j-1} → u_j)`` for every ``j >= 1`` and ``i_{j-1} <= t < i_j``.

So the state at which an edge is entered is in its safe set, the state at which it is left (the
target vertex's index) need not be, and consecutive vertices may share an index.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spectrl.errors import FormatError, GraphError
from spectrl.regions import Region, RowTable
from spectrl.regions.io import decode_pieces

FORMAT = "autospec.graph"
VERSION = 1

EdgeKey = tuple[str, str]


@dataclass(frozen=True)
class AbstractGraph:
    """A DAG with region-labelled vertices and safe-region-labelled edges.

    Vertices are named by strings; ``vertices`` maps a name to its region ``β(v)`` and ``edges``
    maps ``(u, v)`` to the safe region ``β(u → v)``. Instances are immutable: the ``with_*``
    methods return new graphs.
    """

    dim: int
    vertices: Mapping[str, Region]
    edges: Mapping[EdgeKey, Region]
    source: str
    finals: frozenset[str]
    _succ: dict[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", dict(self.vertices))
        object.__setattr__(self, "edges", dict(self.edges))
        object.__setattr__(self, "finals", frozenset(self.finals))
        self._validate()
        succ: dict[str, list[str]] = {v: [] for v in self.vertices}
        for u, v in self.edges:
            succ[u].append(v)
        object.__setattr__(self, "_succ", {u: tuple(vs) for u, vs in succ.items()})

    def _validate(self) -> None:
        if self.source not in self.vertices:
            raise GraphError(f"the source {self.source!r} is not a vertex")
        missing = sorted(self.finals - set(self.vertices))
        if missing:
            raise GraphError(f"final vertices {missing} are not vertices of the graph")
        if not self.finals:
            raise GraphError("an abstract graph needs at least one final vertex")
        for name, reg in self.vertices.items():
            if not isinstance(reg, Region):
                raise GraphError(f"vertex {name!r} is labelled by a {type(reg).__name__}")
            if reg.dim != self.dim:
                raise GraphError(
                    f"vertex {name!r} has a region of dimension {reg.dim}; the graph has {self.dim}"
                )
        for (u, v), reg in self.edges.items():
            for end in (u, v):
                if end not in self.vertices:
                    raise GraphError(f"edge {u!r} -> {v!r} uses the unknown vertex {end!r}")
            if not isinstance(reg, Region) or reg.dim != self.dim:
                raise GraphError(f"edge {u!r} -> {v!r} needs a safe region of dimension {self.dim}")

    # ----------------------------------------------------------------- structure
    def successors(self, u: str) -> tuple[str, ...]:
        return self._succ[u]

    def predecessors(self, v: str) -> tuple[str, ...]:
        return tuple(u for (u, w) in self.edges if w == v)

    def topological_order(self) -> list[str] | None:
        """Vertices in topological order, or ``None`` if the graph has a cycle."""
        indeg = dict.fromkeys(self.vertices, 0)
        for _, v in self.edges:
            indeg[v] += 1
        ready = [v for v in self.vertices if indeg[v] == 0]
        order: list[str] = []
        while ready:
            u = ready.pop()
            order.append(u)
            for v in self._succ[u]:
                indeg[v] -= 1
                if indeg[v] == 0:
                    ready.append(v)
        return order if len(order) == len(self.vertices) else None

    def is_acyclic(self) -> bool:
        return self.topological_order() is not None

    def find_cycle(self) -> list[str] | None:
        """One cycle as a vertex list ``[v0, v1, ..., v0]``, or ``None``."""
        colour = dict.fromkeys(self.vertices, 0)
        parent: dict[str, str] = {}
        for root in self.vertices:
            if colour[root]:
                continue
            stack: list[tuple[str, Iterator[str]]] = [(root, iter(self._succ[root]))]
            colour[root] = 1
            while stack:
                u, it = stack[-1]
                nxt = next(it, None)
                if nxt is None:
                    colour[u] = 2
                    stack.pop()
                elif colour[nxt] == 1:
                    cyc = [u]
                    while cyc[-1] != nxt:
                        cyc.append(parent[cyc[-1]])
                    return [*reversed(cyc), u]
                elif colour[nxt] == 0:
                    parent[nxt] = u
                    colour[nxt] = 1
                    stack.append((nxt, iter(self._succ[nxt])))
        return None

    # ----------------------------------------------------------------- functional updates
    def replace(
        self,
        vertices: Mapping[str, Region] | None = None,
        edges: Mapping[EdgeKey, Region] | None = None,
        source: str | None = None,
        finals: Iterable[str] | None = None,
    ) -> AbstractGraph:
        return AbstractGraph(
            self.dim,
            self.vertices if vertices is None else vertices,
            self.edges if edges is None else edges,
            self.source if source is None else source,
            frozenset(self.finals if finals is None else finals),
        )

    def fresh_name(self, base: str) -> str:
        if base not in self.vertices:
            return base
        k = 1
        while f"{base}_{k}" in self.vertices:
            k += 1
        return f"{base}_{k}"

    # ----------------------------------------------------------------- semantics
    def satisfies(self, trajectory: np.ndarray) -> bool:
        return satisfies(self, trajectory)

    # ----------------------------------------------------------------- JSON
    def to_json(self, table: RowTable | None = None) -> dict[str, Any]:
        """JSON with regions as row-index runs into ``table`` (shared with other documents when
        given, else embedded)."""
        own = table is None
        t = RowTable(self.dim) if table is None else table
        doc: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "dim": self.dim,
            "source": self.source,
            "finals": sorted(self.finals),
            "vertices": {v: t.encode(r) for v, r in self.vertices.items()},
            "edges": [[u, v, t.encode(r)] for (u, v), r in self.edges.items()],
        }
        if own:
            doc["rows"] = t.to_json()
        return doc

    @classmethod
    def from_json(
        cls, doc: Any, rows: list[Any] | None = None, where: str = "graph"
    ) -> AbstractGraph:
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise FormatError(f"{where}: 'format' must be {FORMAT!r}")
        if doc.get("version") != VERSION:
            raise FormatError(f"{where}: unsupported version {doc.get('version')!r}")
        dim = doc.get("dim")
        if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
            raise FormatError(f"{where}.dim: expected a positive integer")
        table = RowTable.parse(doc["rows"] if rows is None else rows, dim, f"{where}.rows")
        verts = doc.get("vertices")
        edges = doc.get("edges")
        if not isinstance(verts, dict) or not isinstance(edges, list):
            raise FormatError(f"{where}: 'vertices' must be an object and 'edges' a list")
        V = {
            str(v): decode_pieces(p, table, dim, f"{where}.vertices.{v}") for v, p in verts.items()
        }
        E: dict[EdgeKey, Region] = {}
        for i, e in enumerate(edges):
            if not (isinstance(e, list) and len(e) == 3 and all(isinstance(x, str) for x in e[:2])):
                raise FormatError(f"{where}.edges[{i}]: expected [from, to, pieces]")
            E[(e[0], e[1])] = decode_pieces(e[2], table, dim, f"{where}.edges[{i}]")
        finals = doc.get("finals")
        if not isinstance(finals, list):
            raise FormatError(f"{where}.finals: expected a list of vertex names")
        try:
            return cls(dim, V, E, str(doc.get("source")), frozenset(map(str, finals)))
        except GraphError as exc:
            raise FormatError(f"{where}: {exc}") from exc


def satisfies(graph: AbstractGraph, trajectory: np.ndarray) -> bool:
    """``ζ ⊨ G`` with the module's index convention, in ``O(|E|·T)``."""
    return bool(reach_indices(graph, trajectory)[1])


def satisfies_all(graph: AbstractGraph, trajectories: Sequence[np.ndarray]) -> np.ndarray:
    """:func:`satisfies` of each trajectory, with one membership test per region for all of
    them together (a thousand runs of a long path each testing every region was most of the
    verdicts' time)."""
    if not trajectories:
        return np.zeros(0, dtype=bool)
    Zs = [_checked(graph, z) for z in trajectories]
    first = np.cumsum([0, *(len(z) for z in Zs[:-1])])
    R = _reach(graph, np.concatenate(Zs), first)
    hit = np.logical_or.reduce([R[f] for f in graph.finals])
    return np.logical_or.reduceat(hit, first)


def reach_indices(
    graph: AbstractGraph, trajectory: np.ndarray
) -> tuple[dict[str, np.ndarray], bool]:
    """For every vertex ``v``, the indices ``i`` at which some path from the source can be at
    ``v`` (``ζ[i] ∈ β(v)`` and everything before it justified); and whether a final vertex is
    reached."""
    R = _reach(graph, _checked(graph, trajectory), np.zeros(1, dtype=np.int64))
    return R, any(R[f].any() for f in graph.finals)


def _checked(graph: AbstractGraph, trajectory: np.ndarray) -> np.ndarray:
    Z = np.asarray(trajectory, dtype=float)
    if Z.ndim != 2 or Z.shape[1] != graph.dim or Z.shape[0] == 0:
        raise GraphError(
            f"a trajectory is a non-empty (T+1, {graph.dim}) array, got shape {np.shape(Z)}"
        )
    if not np.all(np.isfinite(Z)):
        raise GraphError("the trajectory contains NaN or infinite states")
    return Z


def _reach(graph: AbstractGraph, Z: np.ndarray, first: np.ndarray) -> dict[str, np.ndarray]:
    """The reach sets of the trajectories laid end to end in ``Z``, ``first`` their first
    indices: a scan over the vertices in topological order, each edge in one vector pass.

    Regions are tested only where their answer can matter: an edge's safe set at the indices
    at or after a reach of its source in their own trajectory (an unsafe state before the
    reach a run starts from cannot break it), a vertex's region at the indices the edge
    would justify. On a long path most states lie before most vertices are reached, and
    testing every region on every state of a thousand runs was most of the verdicts' time."""
    n = Z.shape[0]
    R = {v: np.zeros(n, dtype=bool) for v in graph.vertices}
    R[graph.source][first] = graph.vertices[graph.source].contains(Z[first])
    order = graph.topological_order()
    if order is None:
        raise GraphError(f"the graph has a cycle {graph.find_cycle()}; abstract graphs are DAGs")
    steps = np.arange(n)
    begins = np.zeros(n, dtype=np.int64)
    begins[first] = first
    begins = np.maximum.accumulate(begins)  # the first index of each state's own trajectory
    for u in order:
        if not R[u].any():
            continue
        # the last index <= t reached at u in t's own trajectory (-1: none)
        reached = np.maximum.accumulate(np.where(R[u], steps, -1))
        reached[reached < begins] = -1
        live = np.flatnonzero(reached >= 0)
        since = reached[live]
        for v in graph.successors(u):
            # the last unsafe index < t among the live ones: every state in [since, t) is
            # live, so the unsafe states left out all lie before ``since``
            unsafe = np.where(graph.edges[(u, v)].contains(Z[live]), -1, live)
            broken = np.concatenate(([-1], np.maximum.accumulate(unsafe)[:-1]))
            # at v at t: some i <= t is reached at u and every state in [i, t) is safe
            cand = live[since > broken]
            R[v][cand[graph.vertices[v].contains(Z[cand])]] = True
    return R
