"""Compile a SpectRL formula to a DiRL abstract graph.

The construction (DiRL, Jothimurugan et al. 2021, §3), on fragments whose source is implicit (its
region is the universe and it has no incoming edges):

* ``achieve b``:     ``src → v`` with ``β(v) = b`` and safe set the universe; ``v`` final.
* ``φ ensuring b``:  every vertex region (but the source's) and every safe set of ``G(φ)`` ∩ ``b``.
* ``φ1; φ2``:        ``G(φ1)`` and ``G(φ2)``; each edge ``src₂ → v`` of ``G(φ2)`` is replaced by an
                     edge ``f → v`` (same safe set) from every final ``f`` of ``G(φ1)``; the finals
                     are ``G(φ2)``'s. (DiRL also conjoins ``φ1``'s final self-loop constraint onto
                     these edges; in our reading ``φ1``'s ``ensuring`` ends when ``φ1`` completes.)
* ``φ1 or φ2``:      the disjoint union with the two sources merged.

Finally the source gets the initial-state region (the universe by default).

Correctness in the monitor's convention of :mod:`spectrl.graph` against the completion semantics
of :mod:`spectrl.semantics`, by induction: ``[i, j] ⊨ φ`` iff ``G(φ)`` has a path from its source
to a final vertex with indices ``i = i_0 <= … <= i_k = j`` meeting the vertex and edge conditions.
``achieve``: the single edge covers ``[i, j)``, the vertex tests ``ζ[j] ∈ b``. ``ensuring``: the
half-open edge intervals cover ``[i, j)`` and the final vertex tests ``j``, so intersecting every
edge and the final vertex with ``b`` adds exactly "``ζ[i..j] ⊆ b``" (intermediate vertices' extra
``∩ b`` is implied, since their index is covered by a later interval or equals ``j``). ``;``: the
hand-over index ``m`` is ``f``'s index; ``G(φ2)``'s source tests nothing. ``or``: a path stays in
one branch. At the top, ``ζ ⊨ G`` adds ``ζ[0] ∈ initial`` and an existential end ``j``, so
``ζ ⊨ compile_formula(φ, dim, I)`` iff ``ζ[0] ∈ I`` and ``ζ ⊨ φ``.

Membership is floating point (``Region.contains``): the graph's vertex regions are row stacks of
the formula's regions, so both sides compute the same row tests; they agree bit for bit for
axis-aligned rows, and for general rows up to the last bit of a dot product on a face.

Vertices are named after their ``achieve`` predicate (``goal``, ``m1|m2``, ``!c``), with ``_1``,
``_2``, ... when a name repeats.
"""

from __future__ import annotations

from dataclasses import dataclass

from spectrl.errors import SpecError
from spectrl.formula import (
    Achieve,
    Ensuring,
    Formula,
    FormulaWalker,
    Or,
    Seq,
    format_predicate,
    meet,
)
from spectrl.graph import AbstractGraph
from spectrl.regions import Region

SRC: None = None  # the implicit source of a fragment


@dataclass
class _Fragment:
    vertices: dict[str, Region]
    edges: dict[tuple[str | None, str], Region]
    finals: list[str]


class _Names:
    def __init__(self, taken: set[str]) -> None:
        self.taken = set(taken)

    def fresh(self, base: str) -> str:
        name, k = base, 0
        while name in self.taken:
            k += 1
            name = f"{base}_{k}"
        self.taken.add(name)
        return name


def compile_formula(
    formula: Formula, dim: int, initial: Region | None = None, source_name: str = "init"
) -> AbstractGraph:
    """The abstract graph ``G`` with ``ζ ⊨ G ⟺ (ζ[0] ∈ initial and ζ ⊨ formula)``."""
    if formula.dim != dim:
        raise SpecError(f"the formula has dimension {formula.dim}, not {dim}")
    init = Region.universe(dim) if initial is None else initial
    if init.dim != dim:
        raise SpecError(f"the initial region has dimension {init.dim}, not {dim}")
    names = _Names({source_name})
    frag = _Build(dim, names).walk(formula)
    vertices = {source_name: init, **frag.vertices}
    edges = {(source_name if u is SRC else u, v): r for (u, v), r in frag.edges.items()}
    return AbstractGraph(dim, vertices, edges, source_name, frozenset(frag.finals))


class _Build(FormulaWalker[_Fragment]):
    def __init__(self, dim: int, names: _Names) -> None:
        self.dim = dim
        self.names = names

    def walk_achieve(self, f: Achieve) -> _Fragment:
        v = self.names.fresh(format_predicate(f.pred).replace(" ", ""))
        return _Fragment({v: f.pred.denotation}, {(SRC, v): Region.universe(self.dim)}, [v])

    def walk_ensuring(self, f: Ensuring, g: _Fragment) -> _Fragment:
        safe = f.pred.denotation
        return _Fragment(
            {v: meet(r, safe) for v, r in g.vertices.items()},
            {e: meet(r, safe) for e, r in g.edges.items()},
            g.finals,
        )

    def walk_seq(self, f: Seq, a: _Fragment, b: _Fragment) -> _Fragment:
        edges = dict(a.edges)
        for (u, v), r in b.edges.items():
            if u is SRC:
                for fin in a.finals:
                    edges[(fin, v)] = r
            else:
                edges[(u, v)] = r
        return _Fragment({**a.vertices, **b.vertices}, edges, b.finals)

    def walk_or(self, f: Or, a: _Fragment, b: _Fragment) -> _Fragment:
        return _Fragment({**a.vertices, **b.vertices}, {**a.edges, **b.edges}, a.finals + b.finals)
