"""Tie a certified export to the specification it claims to refine.

The exact checker proves that every graph of the chain refines the one before it. Which coarse
specification the chain starts from is a separate fact: the export records the spec file's text
(``meta.spec_toml``), and this module compiles it and compares it with the first graph exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spectrl.errors import AutoSpecError, FormatError
from spectrl.graph import AbstractGraph
from spectrl.regions import Polytope, Region
from spectrl.specfile import load_spec, loads_spec
from verify import checker


class AnchorError(AutoSpecError):
    """The chain does not start from the recorded (or given) specification."""


def first_graph(chain: checker.Chain) -> AbstractGraph:
    """``graphs[0]`` of a checked chain, built from the rows the checker has already read."""
    rows, dim = chain.rows, chain.dim

    def region(pieces: checker.Pieces) -> Region:
        return Region(
            dim,
            tuple(
                Polytope(
                    dim,
                    tuple(rows[i][0] for i in p),
                    tuple(rows[i][1] for i in p),
                    tuple(rows[i][2] for i in p),
                )
                for p in pieces
            ),
        )

    g = chain.graphs[0]
    V = {v: region(p) for v, p in g["V"].items()}
    E = {e: region(p) for e, p in g["E"].items()}
    return AbstractGraph(dim, V, E, g["source"], g["finals"])


def check_anchor(doc: Any, spec_path: str | None = None) -> str:
    """Compare ``graphs[0]`` with the compiled spec (``spec_path``, else the recorded one).

    Returns what was checked, or ``''`` when the export records no spec and none is given.
    Raises :class:`AnchorError` if the chain starts elsewhere and another
    :class:`~spectrl.errors.AutoSpecError` if the spec or the export cannot be read.
    """
    try:
        chain = doc if isinstance(doc, checker.Chain) else checker.Chain(doc)
    except checker.Malformed as exc:
        raise FormatError(str(exc)) from exc
    if spec_path is not None:
        spec, source = load_spec(spec_path), str(Path(spec_path))
    elif chain.spec is None:
        return ""
    else:
        spec, source = loads_spec(chain.spec, "meta.spec_toml"), "the recorded specification"
    if spec.dim != chain.dim:
        raise AnchorError(f"{source} has dimension {spec.dim} but the chain has {chain.dim}")
    expected, first = spec.compile(), first_graph(chain)
    for name in sorted(set(expected.vertices) | set(first.vertices)):
        if expected.vertices.get(name) != first.vertices.get(name):
            raise AnchorError(f"graphs[0] differs from {source} at vertex {checker.show(name)}")
    for key in sorted(set(expected.edges) | set(first.edges)):
        if expected.edges.get(key) != first.edges.get(key):
            edge = f"{checker.show(key[0])} -> {checker.show(key[1])}"
            raise AnchorError(f"graphs[0] differs from {source} at edge {edge}")
    if (expected.source, expected.finals) != (first.source, first.finals):
        raise AnchorError(f"graphs[0] has another source or final set than {source}")
    return f"the chain starts from {source} (compiled and compared exactly)"
