"""What a certified export proves, re-derived without ``verify/``, for the mutation tests.

spectrl decodes the rows and the graphs; the obligations are enumerated path by path (DESIGN.md
§5: exponential in general, fine for test graphs); each certificate's Farkas claims are re-derived
from the format's definition (README, "Checking an export"). ``valid`` is True exactly when the
file follows the format and every step is proven.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from fractions import Fraction
from typing import Any

from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph
from spectrl.regions import Polytope, Region

NUMBER = re.compile(r"-?(0|[1-9][0-9]{0,199})(/[1-9][0-9]{0,199})?")
TOP = {"format", "version", "dim", "rows", "graphs", "steps"}
GRAPH = {"format", "version", "dim", "source", "finals", "vertices", "edges"}


def valid(doc: Any) -> bool:
    try:
        return _valid(doc)
    except (AutoSpecError, KeyError, IndexError, TypeError, ValueError, AttributeError):
        return False


def _is_int(v: Any) -> bool:
    return type(v) is int


def _is_name(v: Any) -> bool:
    return type(v) is str and 0 < len(v) <= 200


def _valid(doc: Any) -> bool:
    if type(doc) is not dict or set(doc) not in (TOP, TOP | {"meta"}):
        return False
    if doc["format"] != "autospec.certified-refinement" or not _is_int(doc["version"]):
        return False
    if doc["version"] != 2:
        return False
    meta = doc.get("meta", {})
    if type(meta) is not dict or type(meta.get("spec_toml", "")) is not str:
        return False
    dim = doc["dim"]
    if not _is_int(dim) or not 1 <= dim <= 64:
        return False
    graphs = []
    for g in doc["graphs"]:
        if type(g) is not dict or set(g) != GRAPH or not _is_int(g["dim"]) or g["dim"] != dim:
            return False
        if g["format"] != "autospec.graph" or not _is_int(g["version"]):
            return False
        if not (_is_name(g["source"]) and all(_is_name(f) for f in g["finals"])):
            return False
        if not all(_is_name(v) for v in g["vertices"]) or len(g["finals"]) > len(g["vertices"]):
            return False
        ends = [(e[0], e[1]) for e in g["edges"] if type(e) is list and len(e) == 3]
        if len(set(ends)) != len(g["edges"]) or not all(map(_is_name, sum(ends, ()))):
            return False
        graphs.append(AbstractGraph.from_json(g, doc["rows"]))
    if not graphs or type(doc["steps"]) is not list or len(doc["steps"]) != len(graphs) - 1:
        return False
    return all(_step(graphs[i], graphs[i + 1], s, dim) for i, s in enumerate(doc["steps"]))


def _paths(Gr: AbstractGraph, h: dict[str, Any], a: str) -> Iterator[tuple[str, list[Any]]]:
    """Every path from the mapped ``a`` through unmapped vertices to a mapped one."""
    todo: list[tuple[str, list[Any]]] = [(a, [])]
    while todo:
        x, edges = todo.pop()
        for y in Gr.successors(x):
            if h[y] is not None:
                yield y, [*edges, (x, y)]
            else:
                todo.append((y, [*edges, (x, y)]))


def _step(G: AbstractGraph, Gr: AbstractGraph, s: Any, dim: int) -> bool:
    if type(s) is not dict or set(s) not in (
        {"witness", "certificates"},
        {"witness", "certificates", "info"},
    ):
        return False
    h = s["witness"]
    if type(h) is not dict or set(h) != set(Gr.vertices):
        return False
    if not all(t is None or (_is_name(t) and t in G.vertices) for t in h.values()):
        return False
    if h[Gr.source] != G.source or any(h[f] not in G.finals for f in Gr.finals):
        return False
    if not Gr.is_acyclic():
        return False
    needed: dict[Any, tuple[Region, Region]] = {}
    for v, t in h.items():
        if t is not None:
            needed[("vertex", v, t)] = (Gr.vertices[v], G.vertices[t])
            for b, edges in _paths(Gr, h, v):
                if (t, h[b]) not in G.edges:
                    return False
                for e in edges:
                    needed[("edge", e, (t, h[b]))] = (Gr.edges[e], G.edges[(t, h[b])])
    proofs: dict[Any, Any] = {}
    for c in s["certificates"]:
        kind = "vertex" if "vertex" in c else "edge"
        if set(c) != {kind, "onto", "proof"}:
            return False
        if kind == "vertex" and not (_is_name(c["vertex"]) and _is_name(c["onto"])):
            return False
        if kind == "edge" and not all(
            type(p) is list and len(p) == 2 and all(map(_is_name, p))
            for p in (c["edge"], c["onto"])
        ):
            return False
        key = (
            (kind, c[kind], c["onto"])
            if kind == "vertex"
            else (kind, tuple(c["edge"]), tuple(c["onto"]))
        )
        if key in proofs or not _proof_shape(c["proof"], dim):
            return False
        proofs[key] = c["proof"]
    if set(proofs) != set(needed):
        return False
    return all(_proves(proofs[k], P, Q, dim) for k, (P, Q) in needed.items())


def _lam(doc: Any, dim: int) -> dict[int, Fraction] | None:
    if type(doc) is not list or not 1 <= len(doc) <= dim + 1:
        return None
    out = {}
    for e in doc:
        if type(e) is not list or len(e) != 2 or not _is_int(e[0]) or e[0] < 0:
            return None
        if type(e[1]) is not str or not NUMBER.fullmatch(e[1]):
            return None
        out[e[0]] = Fraction(e[1])
    return out if len(out) == len(doc) else None


def _claims(entry: Any, dim: int) -> list[dict[int, Fraction] | None]:
    if type(entry) is not dict:
        return [None]
    if set(entry) == {"empty"}:
        return [_lam(entry["empty"], dim)]
    if set(entry) != {"cover", "rows"} or not _is_int(entry["cover"]) or entry["cover"] < 0:
        return [None]
    if type(entry["rows"]) is not list:
        return [None]
    out: list[dict[int, Fraction] | None] = []
    for r in entry["rows"]:
        if type(r) is dict and set(r) == {"map"}:
            out.append({r["map"]: Fraction(1)} if _is_int(r["map"]) and r["map"] >= 0 else None)
        elif type(r) is dict and set(r) == {"lambda"}:
            out.append(_lam(r["lambda"], dim))
        else:
            out.append(None)
    return out


def _proof_shape(proof: Any, dim: int) -> bool:
    return type(proof) is list and all(None not in _claims(e, dim) for e in proof)


def _implies(piece: Polytope, lam: dict[int, Fraction], target: Any) -> bool:
    q, d, strict = target
    rows = piece.rows()
    if any(i >= len(rows) or v < 0 for i, v in lam.items()):
        return False
    comb = tuple(
        sum((v * rows[i][0][j] for i, v in lam.items()), Fraction(0)) for j in range(len(q))
    )
    off = sum((v * rows[i][1] for i, v in lam.items()), Fraction(0))
    used = any(v > 0 and rows[i][2] for i, v in lam.items())
    return comb == tuple(q) and (off < d or (off == d and (not strict or used)))


def _proves(proof: list[Any], P: Region, Q: Region, dim: int) -> bool:
    if len(proof) != len(P.pieces):
        return False
    zero = ((Fraction(0),) * dim, Fraction(0), True)
    for piece, entry in zip(P.pieces, proof, strict=True):
        lams = _claims(entry, dim)
        if "empty" in entry:
            if not _implies(piece, lams[0] or {}, zero):
                return False
            continue
        k = entry["cover"]
        if k >= len(Q.pieces) or len(lams) != Q.pieces[k].n_rows:
            return False
        for lam, target in zip(lams, Q.pieces[k].rows(), strict=True):
            if not _implies(piece, lam or {}, target):
                return False
    return True
