"""The exact checker of certified refinement chains. Standard library only: it is the part to trust.

A chain ``G_0 ⇝ G_1 ⇝ … ⇝ G_k`` is certified when, in every step, each obligation derived
*here* from the two graphs and the witness (docs/DESIGN.md §5) has a certificate that checks in
``Fraction`` arithmetic (§6). Whether ``G_0`` is the compiled specification needs the spec
compiler: this file does not check it and says so (``python -m refine --verify`` checks it).

The whole file is validated before any step is checked, used or not, against one grammar (numbers
are ``"n"`` or ``"n/d"`` strings, as the exporter writes them) and under caps that bound the work a
hostile file can cause. ``python -m verify.checker FILE`` prints one line and exits 0 certified,
1 refuted (naming the step and the obligation) or 2 unreadable (naming the field).
"""

from __future__ import annotations

import json
import os
import re
import stat
import sys
from collections import Counter
from fractions import Fraction
from typing import Any

FORMAT, VERSION, GRAPH_FORMAT = "autospec.certified-refinement", 2, "autospec.graph"
MAX_BYTES, MAX_DIM, MAX_ROWS, MAX_REFS = 16 << 20, 64, 200_000, 2_000_000
MAX_VERTICES, MAX_EDGES, MAX_OBLIGATIONS, MAX_NAME, MAX_SPEC = 2000, 20_000, 100_000, 200, 1 << 20
#: multipliers times coordinates in all proofs: what checking them can cost (a random100 run's
#: export has about 20,000; a file of cheap rows that each cost a Farkas check took minutes)
MAX_WORK = 2_000_000
SHORT = 2**31  # region rows are short rationals (spectrl.regions.rational); multipliers may be long
NUMBER = re.compile(r"-?(?:0|[1-9][0-9]{0,199})(?:/[1-9][0-9]{0,199})?")  # at most 200 digits
NO_SPEC = "NOT tied to a specification (no spec recorded; pass --spec FILE to refine --verify)"
NOT_COMPILED = "spec anchor NOT checked (only python -m refine --verify compiles meta.spec_toml)"

Row = tuple[tuple[Fraction, ...], Fraction, bool]
Pieces = list[list[int]]  # a region: for each piece, the indices of its rows in the table
Key = tuple[str, Any, Any]  # ("vertex", v, h v) or ("edge", (x, y), (a, b)): β_r(…) ⊆ β(…)


class Malformed(Exception):
    """The file does not follow the format (exit code 2)."""


class Refuted(Exception):
    """The file is well formed but does not prove what it claims (exit code 1)."""


def show(x: Any) -> str:
    s = str(x) if isinstance(x, Fraction) else repr(x)
    return s if len(s) <= 60 else f"{s[:40]}… ({len(s)} characters)"


def describe(key: Key) -> str:
    kind, r, t = key
    if kind == "vertex":
        return f"β_r({r}) ⊆ β({t})"
    return f"safe_r({r[0]} -> {r[1]}) ⊆ β({t[0]} -> {t[1]})"


def _need(ok: bool, where: str, what: str, got: Any) -> None:
    if not ok:
        raise Malformed(f"{where}: expected {what}, got {show(got)}")


def _is(v: Any, want: Any) -> bool:
    return type(v) is type(want) and v == want  # 2.0 and True are not the version 2 or 1


def number(v: Any, where: str) -> Fraction:
    _need(isinstance(v, str) and NUMBER.fullmatch(v) is not None, where, 'a "n/d" string', v)
    n, _, d = v.partition("/")
    return Fraction(int(n), int(d or "1"))


def _int(v: Any, where: str, hi: int, lo: int = 0) -> int:
    ok = isinstance(v, int) and not isinstance(v, bool) and lo <= v < hi
    _need(ok, where, f"an integer in [{lo}, {hi})", v)
    return int(v)


def _list(v: Any, where: str, most: int, least: int = 0) -> list[Any]:
    ok = isinstance(v, list) and least <= len(v) <= most
    _need(ok, where, f"a list of {least} to {most} entries", v)
    return list(v)


def _obj(v: Any, where: str, keys: set[str], optional: frozenset[str] = frozenset()) -> dict:
    ok = isinstance(v, dict) and keys <= set(v) <= keys | optional
    _need(
        ok,
        where,
        f"an object with the keys {sorted(keys)}",
        sorted(v) if isinstance(v, dict) else v,
    )
    return dict(v)


def _names(v: Any, where: str, kind: str = "vertex") -> Any:
    """A vertex name, or for an edge a ``[from, to]`` pair of them."""
    if kind == "edge":
        return tuple(_names(n, where) for n in _list(v, where, 2, 2))
    _need(isinstance(v, str) and 0 < len(v) <= MAX_NAME, where, "a vertex name", v)
    return v


class Chain:
    """A validated export: the row table, the graphs and, per step, the witness and the proofs."""

    def __init__(self, doc: Any) -> None:
        keys = {"format", "version", "dim", "rows", "graphs", "steps"}
        top = _obj(doc, "the file", keys, frozenset({"meta"}))
        _need(_is(top["format"], FORMAT), "format", repr(FORMAT), top["format"])
        old = "(python -m verify.upgrade converts version 1)"
        _need(_is(top["version"], VERSION), "version", f"{VERSION} {old}", top["version"])
        self.dim = _int(top["dim"], "dim", MAX_DIM + 1, 1)
        rows = _list(top["rows"], "rows", MAX_ROWS)
        self.rows = [self._row(r, f"rows[{i}]") for i, r in enumerate(rows)]
        self.refs = self.work = 0
        graphs = _list(top["graphs"], "graphs", MAX_ROWS, 1)
        self.graphs = [self._graph(g, f"graphs[{i}]") for i, g in enumerate(graphs)]
        steps = _list(top["steps"], "steps", len(graphs) - 1, len(graphs) - 1)
        self.steps = [self._step(s, f"steps[{i}]") for i, s in enumerate(steps)]
        meta = top.get("meta", {})
        _need(isinstance(meta, dict), "meta", "an object", meta)
        self.spec = meta.get("spec_toml")
        ok = self.spec is None or (isinstance(self.spec, str) and len(self.spec) <= MAX_SPEC)
        _need(ok, "meta.spec_toml", "the text of the spec file", self.spec)

    def _row(self, r: Any, where: str) -> Row:
        d = self.dim
        ok = isinstance(r, list) and len(r) == d + 2 and r[d] in ("<=", "<")
        _need(ok, where, f'[a_1, …, a_{d}, "<=" or "<", b]', r)
        nums = [number(v, f"{where}[{j}]") for j, v in enumerate(r) if j != d]
        ok = all(abs(q.numerator) < SHORT and q.denominator < SHORT for q in nums)
        _need(ok, where, "short rationals (below 2^31)", r)
        return tuple(nums[:d]), nums[d], r[d] == "<"

    def _pieces(self, v: Any, where: str) -> Pieces:
        out = []
        for i, runs in enumerate(_list(v, where, MAX_ROWS)):
            idx: list[int] = []
            for k, run in enumerate(_list(runs, f"{where}[{i}]", MAX_ROWS)):
                w, n = f"{where}[{i}][{k}]", len(self.rows)
                start = _int(_list(run, w, 2, 2)[0], w, n)
                end = _int(run[1], w, n + 1, start + 1)
                self.refs += end - start  # runs are short to write but expand: cap what they cost
                _need(self.refs <= MAX_REFS, w, f"at most {MAX_REFS} row references in all", run)
                idx.extend(range(start, end))
            out.append(idx)
        return out

    def _graph(self, doc: Any, where: str) -> dict[str, Any]:
        g = _obj(doc, where, {"format", "version", "dim", "source", "finals", "vertices", "edges"})
        got = (g["format"], g["version"], g["dim"])
        ok = all(map(_is, got, (GRAPH_FORMAT, 1, self.dim)))
        _need(ok, where, f"format {GRAPH_FORMAT!r}, version 1, dim {self.dim}", got)
        verts = g["vertices"]
        ok = isinstance(verts, dict) and 0 < len(verts) <= MAX_VERTICES
        _need(ok, f"{where}.vertices", f"an object of 1 to {MAX_VERTICES} vertices", verts)
        V = {
            _names(v, where): self._pieces(p, f"{where}.vertices[{v!r}]") for v, p in verts.items()
        }
        E: dict[tuple[str, str], Pieces] = {}
        for i, e in enumerate(_list(g["edges"], f"{where}.edges", MAX_EDGES)):
            w = f"{where}.edges[{i}]"
            key = _names(_list(e, w, 3, 3)[:2], w, "edge")
            _need(key[0] in V and key[1] in V and key not in E, w, "a new edge of vertices", e)
            E[key] = self._pieces(e[2], w)
        ends = [g["source"], *_list(g["finals"], f"{where}.finals", len(V), 1)]
        _need(all(_names(v, where) in V for v in ends), where, "a source and finals in V", ends)
        return {"V": V, "E": E, "source": ends[0], "finals": set(ends[1:])}

    def _step(self, doc: Any, where: str) -> tuple[dict[str, str | None], dict[Key, list[Any]]]:
        s = _obj(doc, where, {"witness", "certificates"}, frozenset({"info"}))
        h = s["witness"]
        _need(isinstance(h, dict) and len(h) <= MAX_VERTICES, f"{where}.witness", "an object", h)
        for v, t in h.items():
            _names(v, f"{where}.witness")
            if t is not None:
                _names(t, f"{where}.witness[{v!r}]")
        certs: dict[Key, list[Any]] = {}
        for i, c in enumerate(_list(s["certificates"], f"{where}.certificates", MAX_OBLIGATIONS)):
            w = f"{where}.certificates[{i}]"
            kind = "vertex" if isinstance(c, dict) and "vertex" in c else "edge"
            c = _obj(c, w, {kind, "onto", "proof"})
            key = (kind, _names(c[kind], w, kind), _names(c["onto"], w, kind))
            _need(key not in certs, w, "one certificate per obligation", describe(key))
            proof = _list(c["proof"], f"{w}.proof", MAX_ROWS)
            certs[key] = [self._proof(p, f"{w}.proof[{k}]") for k, p in enumerate(proof)]
        return h, certs

    def _proof(self, doc: Any, where: str) -> tuple[Any, ...]:
        """A piece's proof: ``("empty", λ)`` or ``("cover", k, [λ per row of Q's piece k])``."""
        if isinstance(doc, dict) and "empty" in doc:
            return ("empty", self._lam(_obj(doc, where, {"empty"})["empty"], f"{where}.empty"))
        p = _obj(doc, where, {"cover", "rows"})
        rows = []
        for r, e in enumerate(_list(p["rows"], f"{where}.rows", MAX_ROWS)):
            w = f"{where}.rows[{r}]"
            if isinstance(e, dict) and "map" in e:  # a unit multiplier vector
                self.work += self.dim  # the Farkas check it needs if it is not the row itself
                _need(self.work <= MAX_WORK, w, f"at most {MAX_WORK} multiplier coordinates", e)
                rows.append({_int(_obj(e, w, {"map"})["map"], w, MAX_ROWS): Fraction(1)})
            else:
                rows.append(self._lam(_obj(e, w, {"lambda"})["lambda"], f"{w}.lambda"))
        return ("cover", _int(p["cover"], f"{where}.cover", MAX_ROWS), rows)

    def _lam(self, doc: Any, where: str) -> dict[int, Fraction]:
        # Carathéodory: dim + 1 multipliers always suffice, and the cap bounds the arithmetic
        self.work += len(doc) * self.dim if isinstance(doc, list) else 0
        _need(self.work <= MAX_WORK, where, f"at most {MAX_WORK} multiplier coordinates", doc)
        lam = {}
        for e in _list(doc, where, self.dim + 1, 1):
            lam[_int(_list(e, where, 2, 2)[0], where, MAX_ROWS)] = number(e[1], where)
        _need(len(lam) == len(doc), where, "one multiplier per row", doc)
        return lam


def _farkas(rows: list[Row], piece: list[int], lam: dict[int, Fraction], t: Row, at: str) -> None:
    """``λ >= 0``, ``Σ λ_i a_i = q`` and ``Σ λ_i b_i <= d`` (``<`` needs a strict row or slack)."""
    q, d, strict = t
    comb, s, strict_used = [Fraction(0)] * len(q), Fraction(0), False
    for i, v in lam.items():
        if not (i < len(piece) and v >= 0):
            raise Refuted(f"{at}: row {i} is not a row of the piece or has a negative multiplier")
        a, b, st = rows[piece[i]]
        for j, aj in enumerate(a):
            comb[j] += v * aj
        s += v * b
        strict_used = strict_used or (st and v > 0)
    if tuple(comb) != q:
        raise Refuted(f"{at}: the multipliers do not combine to the normal of the row they prove")
    if s > d or (s == d and strict and not strict_used):
        raise Refuted(f"{at}: the combined offset {show(s)} does not imply the bound {show(d)}")


def check_subset(
    rows: list[Row], dim: int, P: Pieces, Q: Pieces, proof: list[Any], at: str
) -> None:
    """Raise :class:`Refuted` unless ``proof`` puts every piece of P inside some piece of Q."""
    if len(proof) != len(P):
        raise Refuted(f"{at}: {len(proof)} proof entries for {len(P)} pieces")
    for i, (piece, entry) in enumerate(zip(P, proof, strict=True)):
        if entry[0] == "empty":
            zero = ((Fraction(0),) * dim, Fraction(0), True)
            _farkas(rows, piece, entry[1], zero, f"{at}: proof[{i}].empty")
            continue
        _, k, lams = entry
        if k >= len(Q) or len(lams) != len(Q[k]):
            raise Refuted(f"{at}: proof[{i}] needs a piece of Q and one entry per row of it")
        for r, (t, lam) in enumerate(zip(Q[k], lams, strict=True)):
            m = next(iter(lam))
            if not (len(lam) == 1 and lam[m] == 1 and m < len(piece) and piece[m] == t):
                _farkas(rows, piece, lam, rows[t], f"{at}: proof[{i}].rows[{r}]")


def derive(G: dict[str, Any], Gr: dict[str, Any], h: dict[str, Any]) -> tuple[list[str], list[Key]]:
    """Structural violations and subset obligations of the step ``G ⇝ G_r`` under the witness
    ``h`` (docs/DESIGN.md §5). Graphs are ``{"V": vertices, "E": edges, "source", "finals"}``."""
    V, E, Vr, Er = G["V"], G["E"], list(Gr["V"]), list(Gr["E"])
    if set(h) != set(Vr):
        diff = sorted(set(h) ^ set(Vr))[:3]
        return [f"the witness must map exactly the vertices of G_r; differs on {show(diff)}"], []
    errors = [f"the witness maps {show(v)} to {show(t)}, which is not a vertex of G"
              for v, t in h.items() if t is not None and t not in V]  # fmt: skip
    if h[Gr["source"]] != G["source"]:
        errors.append(f"the source {show(Gr['source'])} of G_r must map to the source of G")
    errors += [f"final vertex {show(f)} of G_r maps to {show(h[f])}, not a final vertex of G"
               for f in sorted(Gr["finals"]) if h[f] not in G["finals"]]  # fmt: skip
    succ: dict[str, list[str]] = {v: [] for v in Vr}
    indeg = dict.fromkeys(Vr, 0)
    for x, y in Er:
        succ[x].append(y)
        indeg[y] += 1
    order = [v for v in Vr if indeg[v] == 0]
    for x in order:  # Kahn's algorithm: the list grows while it is walked
        for y in succ[x]:
            indeg[y] -= 1
            if indeg[y] == 0:
                order.append(y)
    if len(order) < len(Vr):
        return [*errors, f"G_r has a cycle through {show([v for v in Vr if indeg[v]][:3])}"], []
    obligations: list[Key] = [("vertex", v, h[v]) for v in Vr if h[v] is not None]
    # S: images of the mapped vertices a path through unmapped ones comes from; T: goes to
    S = {v: set() if h[v] is None else {h[v]} for v in Vr}
    T = {v: set() if h[v] is None else {h[v]} for v in Vr}
    for x in order:
        for y in succ[x]:
            if h[y] is None:
                S[y] |= S[x]
    for x in reversed(order):
        for y in succ[x]:
            if h[x] is None:
                T[x] |= T[y]
    for x, y in Er:
        for a in sorted(S[x]):
            for b in sorted(T[y]):
                if (a, b) in E:
                    obligations.append(("edge", (x, y), (a, b)))
                else:
                    errors.append(f"a path through {x} -> {y} maps onto {a} -> {b}, not an edge")
                if len(obligations) + len(errors) > MAX_OBLIGATIONS:
                    raise Malformed(f"the step has more than {MAX_OBLIGATIONS} obligations")
    return list(dict.fromkeys(errors)), obligations


def check_chain(chain: Chain) -> int:
    """Check every step of a validated chain; returns the number of obligations checked."""
    n = 0
    for i, (h, certs) in enumerate(chain.steps):
        G, Gr = chain.graphs[i], chain.graphs[i + 1]
        errors, obligations = derive(G, Gr, h)
        missing = [f"no certificate for {describe(k)}" for k in obligations if k not in certs]
        extra = set(certs) - set(obligations)
        errors += [*missing, *(f"{describe(k)} is not an obligation" for k in sorted(extra))]
        if errors:
            raise Refuted(f"steps[{i}]: {errors[0]}")
        n += len(obligations)
        for key in obligations:
            side = "V" if key[0] == "vertex" else "E"
            at = f"steps[{i}] ({describe(key)})"
            check_subset(chain.rows, chain.dim, Gr[side][key[1]], G[side][key[2]], certs[key], at)
    return n


def check_export(doc: Any) -> int:
    """Validate and check a certified export; returns the number of obligations checked."""
    return check_chain(Chain(doc))


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    dup = [k for k, n in Counter(k for k, _ in pairs).items() if n > 1]
    _need(not dup, "a JSON object", "distinct keys", dup[:3])
    return dict(pairs)


def read(path: str) -> Any:
    """The JSON document at ``path``, size capped; duplicate keys refused."""
    # O_NONBLOCK: opening a FIFO with no writer would wait for one, forever
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise Malformed(f"{path} is not a regular file")
        data = f.read(MAX_BYTES + 1)
    _need(len(data) <= MAX_BYTES, path, f"at most {MAX_BYTES} bytes", f"{len(data)} or more")
    try:
        return json.loads(data, object_pairs_hook=_unique)
    except RecursionError as exc:  # the json module's own depth guard
        raise Malformed("the JSON is nested too deeply") from exc
    except ValueError as exc:  # also integers of more than 4300 digits
        raise Malformed(f"not JSON: {show(str(exc))}") from exc


def verify_file(path: str) -> tuple[int, str, Chain | None]:
    """``(exit code, verdict, chain)``: the whole verdict, decided before anything is printed."""
    try:
        chain = Chain(read(path))
        n = check_chain(chain)
    except OSError as exc:
        return 2, f"unreadable: {exc.strerror or exc}", None
    except Malformed as exc:
        return 2, f"unreadable: {exc}", None
    except Refuted as exc:
        return 1, f"REFUTED: {exc}", None
    except Exception as exc:  # a shape the checks above did not anticipate: never a pass
        return 2, f"unreadable: {type(exc).__name__}: {show(str(exc))}", None
    return 0, f"certified ({n} obligations, {len(chain.steps)} refinement steps)", chain


HELP = """Checks a certified refinement chain exactly, with the standard library only.

Checked: the whole file against the format (version 2) and its caps; for every step, the
obligations re-derived here from the two graphs and the witness (vertex and macro-edge subset
obligations, source to source, finals to finals, acyclicity), each with its certificate checked
in exact rational arithmetic. NOT checked: that the first graph is the compiled specification
(that needs the spec compiler: `python -m refine --verify FILE` checks it, from meta.spec_toml or
--spec). One line is printed; exit 0 certified, 1 refuted, 2 unreadable."""


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m verify.checker",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("file", metavar="FILE", help="a certified export (certified.json)")
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    except SystemExit as exc:  # --help: 0; a usage error: 2, as for an unreadable file
        return int(exc.code or 0)
    code, what, chain = verify_file(args.file)
    if chain is not None:
        what = f"chain {what}; {NO_SPEC if chain.spec is None else NOT_COMPILED}"
    print(f"{args.file}: {what}", file=sys.stderr if code == 2 else sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main())
