"""Spec files: TOML (read with the stdlib ``tomllib``) naming regions and a formula.

::

    name = "nine-rooms-reach"
    env = "autospec/NineRoomsReach-v0"   # optional Gymnasium id (or an [env] table below)
    dim = 2
    coords = ["x", "y"]                  # optional coordinate names (length dim)
    initial = "start"                    # optional: the initial-state region (graph source)
    formula = "achieve start; (achieve m1 or achieve m2) ensuring safe; achieve goal"
    [regions.start]
    box = { lo = [0, 0], hi = [2, 2] }
    [regions.goal]
    union = [ { box = { lo = [8, 8], hi = [10, 10] } }, { polytope = { A = [[1, 0]], b = [5] } } ]
    [regions.inner]
    difference = { of = "safe", minus = "tri" }

A region is a table with exactly one of ``box = {lo, hi}``, ``polytope = {A, b, strict?}``
(``A x <= b``, ``<`` where ``strict``), ``union = [r, ...]``, ``intersection = [r, ...]``,
``difference = {of = r, minus = r}`` or ``complement = r``, where each ``r`` is such a table or
the name of another region. Numbers are ints, decimals (read exactly from their text: ``0.1`` is
``1/10``) or ``"p/q"`` strings. Every named region must be non-empty; ``achieve`` targets and the
initial region must also be bounded (they are sampled and drawn). Instead of an ``env`` string, an
``[env]`` table may name any Gymnasium environment and say how the regions see its observations
(:mod:`spectrl.envtable`). Errors are
:class:`~spectrl.errors.SpecError` messages ``file:line:col: what was expected``.

A spec file may come from anyone (an export records one), so its work is bounded before it is
done: the text, the dimension, the nesting, the formula and each region operation are capped
(``MAX_*`` below), and numbers are checked against their grammar before any arithmetic.
"""

from __future__ import annotations

import os
import stat
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from spectrl.atomic import atomic_write_text
from spectrl.compile import compile_formula
from spectrl.envtable import EnvTable, env_locations, parse_env_table
from spectrl.errors import AutoSpecError, SpecError
from spectrl.formula import NAME_RE, Formula, achieve_targets, check_name, format_formula
from spectrl.graph import AbstractGraph
from spectrl.parser import FormulaSyntaxError, parse_formula, tokenize
from spectrl.regions import Polytope, Region
from spectrl.regions.rational import exact, show_number
from spectrl.tomltext import BadNumber, Locator, key_text, nesting, parse_float, value_text

TOP_KEYS = ("name", "env", "dim", "coords", "initial", "formula", "description", "regions")
KINDS = ("box", "polytope", "union", "intersection", "difference", "complement")

#: caps on what a spec file may make the loader do (each is far above any real spec)
MAX_CHARS, MAX_DIM, MAX_REGIONS, MAX_NESTING = 1 << 20, 64, 1000, 32
#: formula tokens: the formula is parsed and compiled recursively, so its size is its depth
MAX_TOKENS = 256
#: candidate pieces per region operation; each costs an LP (nested complements explode)
MAX_PIECES = 500
#: the constraints of one piece (intersections stack them, and test each stack for emptiness)
MAX_ROWS = 1024


@dataclass(frozen=True)
class Spec:
    """A parsed spec file. ``definitions`` keeps each region's source form (exact numbers) so
    :meth:`to_toml` writes boxes as boxes; regions without one are written as polytopes."""

    name: str
    dim: int
    regions: Mapping[str, Region]
    formula: Formula
    env: str | None = None
    coords: tuple[str, ...] | None = None
    initial: str | None = None
    description: str | None = None
    definitions: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    #: the ``[env]`` table (``env`` is then its id)
    env_table: EnvTable | None = None

    def compile(self) -> AbstractGraph:
        init = None if self.initial is None else self.regions[self.initial]
        return compile_formula(self.formula, self.dim, init, source_name=self.initial or "init")

    def to_toml(self) -> str:
        out = [f"name = {value_text(self.name)}"]
        if self.description is not None:
            out.append(f"description = {value_text(self.description)}")
        if self.env is not None and self.env_table is None:
            out.append(f"env = {value_text(self.env)}")
        out.append(f"dim = {self.dim}")
        if self.coords is not None:
            out.append(f"coords = {value_text(list(self.coords))}")
        if self.initial is not None:
            out.append(f"initial = {value_text(self.initial)}")
        out.append(f"formula = {value_text(format_formula(self.formula))}")
        if self.env_table is not None:
            out.extend(["", *self.env_table.to_toml()])
        for rname, reg in self.regions.items():
            defn = self.definitions.get(rname) or _region_definition(reg)
            out.append("")
            out.append(f"[regions.{key_text(rname)}]")
            out.extend(f"{key_text(k)} = {value_text(v)}" for k, v in defn.items())
        return "\n".join(out) + "\n"

    def save(self, path: str | os.PathLike[str]) -> None:
        atomic_write_text(path, self.to_toml())


def load_spec(path: str | os.PathLike[str]) -> Spec:
    p = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO with no writer would wait for one, forever
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise SpecError(f"{p}: not a regular file; give the spec file itself")
            data = f.read(MAX_CHARS + 1)
        if len(data) > MAX_CHARS:
            raise SpecError(f"{p}: a spec file has at most {MAX_CHARS} bytes")
        text = data.decode("utf-8")
    except OSError as exc:
        raise SpecError(f"{p}: cannot read the spec file: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise SpecError(f"{p}: the spec file is not UTF-8 text") from exc
    return loads_spec(text, str(p))


def loads_spec(text: str, filename: str = "<string>") -> Spec:
    return _Loader(text, filename).spec()


# ----------------------------------------------------------------------------- loading
class _Loader:
    def __init__(self, text: str, filename: str) -> None:
        self.text = text
        self.file = filename
        self.loc = Locator(text)
        self.defs: dict[str, Any] = {}
        self.resolved: dict[str, Region] = {}
        self.resolving: list[str] = []

    def fail(self, msg: str, where: tuple[int, int] | None = None) -> SpecError:
        pos = f"{where[0]}:{where[1]}:" if where else ""
        return SpecError(f"{self.file}:{pos} {msg}")

    def at_key(self, key: str) -> tuple[int, int] | None:
        return self.loc.key(key)

    def spec(self) -> Spec:
        doc = self.toml()
        for k in doc:
            if k not in TOP_KEYS:
                raise self.fail(
                    f"unknown key {k!r}; a spec file has {', '.join(TOP_KEYS)}", self.at_key(k)
                )
        name = self.string(doc, "name", required=True)
        description = self.string(doc, "description")
        dim, coords = self.shape(doc)
        regions = doc.get("regions")
        if not isinstance(regions, dict) or not 0 < len(regions) <= MAX_REGIONS:
            raise self.fail(f"expected a [regions] table with 1 to {MAX_REGIONS} regions")
        self.dim = dim
        self.defs = regions
        for rname in regions:
            try:
                check_name(rname)
            except SpecError as exc:
                raise self.fail(str(exc), self.loc.region(rname)) from exc
        for rname in regions:
            self.named(rname, None)
        initial = self.string(doc, "initial")
        if initial is not None:
            if initial not in self.resolved:
                raise self.fail(
                    f"'initial' names the unknown region {initial!r} (defined: "
                    f"{', '.join(self.resolved)})",
                    self.at_key("initial"),
                )
            self.bounded(initial, "the initial region")
        ftext = self.string(doc, "formula", required=True)
        assert ftext is not None and name is not None
        formula = self.formula(ftext)
        env, table = self.environment(doc.get("env"), dim)
        return Spec(
            name=name,
            dim=dim,
            regions=dict(self.resolved),
            formula=formula,
            env=env,
            coords=coords,
            initial=initial,
            description=description,
            definitions={k: self.normal(v) for k, v in regions.items()},
            env_table=table,
        )

    def environment(self, v: Any, dim: int) -> tuple[str | None, EnvTable | None]:
        """``env``: a Gymnasium id, or an ``[env]`` table (checked here as text only)."""
        if v is None or isinstance(v, str):
            return self.string({"env": v}, "env"), None
        where = env_locations(self.text)
        for rname in self.resolved:
            pos = self.loc.region(rname)
            if pos is not None:
                where[f"regions.{rname}"] = pos
        table = parse_env_table(v, dim, self.file, where)
        return table.id, table

    def toml(self) -> dict[str, Any]:
        """The parsed file, its size and nesting checked before tomllib sees it."""
        if len(self.text) > MAX_CHARS:
            raise self.fail(f"a spec file has at most {MAX_CHARS} characters")
        if nesting(self.text) > MAX_NESTING:
            raise self.fail(f"arrays and tables nest more than {MAX_NESTING} deep")
        try:
            return tomllib.loads(self.text, parse_float=parse_float)
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{self.file}: not valid TOML: {exc}") from exc
        except ValueError as exc:  # int() refuses integers of more than 4300 digits
            raise SpecError(f"{self.file}: not valid TOML: an integer has too many digits") from exc
        except RecursionError as exc:  # a backstop for the nesting cap above
            raise SpecError(f"{self.file}: not valid TOML: nested too deeply") from exc

    def shape(self, doc: dict[str, Any]) -> tuple[int, tuple[str, ...] | None]:
        """``dim`` and ``coords``."""
        dim = doc.get("dim")
        if not isinstance(dim, int) or isinstance(dim, bool) or not 1 <= dim <= MAX_DIM:
            raise self.fail(
                f"'dim' must be a positive integer (at most {MAX_DIM}), "
                f"got {show_number(repr(dim))}",
                self.at_key("dim"),
            )
        coords = doc.get("coords")
        if coords is not None:
            ok = isinstance(coords, list) and all(isinstance(c, str) and c for c in coords)
            if not ok or len(coords) != dim or len(set(coords)) != dim:
                raise self.fail(
                    f"'coords' must be {dim} distinct non-empty names (dim = {dim}), "
                    f"got {coords!r}",
                    self.at_key("coords"),
                )
        return dim, tuple(coords) if coords is not None else None

    def formula(self, ftext: str) -> Formula:
        try:
            n_tokens = len(tokenize(ftext))
        except FormulaSyntaxError as exc:
            where = self.loc.in_string("formula", exc.offset)
            raise self.fail(f"in the formula: {exc.message}", where) from exc
        if n_tokens > MAX_TOKENS:
            raise self.fail(
                f"the formula has more than {MAX_TOKENS} tokens; name parts of it as regions "
                "or split the task",
                self.at_key("formula"),
            )
        try:
            formula = parse_formula(ftext, self.resolved)
        except FormulaSyntaxError as exc:
            where = self.loc.in_string("formula", exc.offset)
            raise self.fail(f"in the formula: {exc.message}", where) from exc
        except SpecError as exc:
            raise self.fail(f"in the formula: {exc}", self.at_key("formula")) from exc
        self.check_targets(formula)
        return formula

    def string(self, doc: dict[str, Any], key: str, required: bool = False) -> str | None:
        v = doc.get(key)
        if v is None and not required:
            return None
        if not isinstance(v, str) or not v.strip():
            what = "missing" if v is None else f"{v!r}"
            raise self.fail(f"'{key}' must be a non-empty string ({what})", self.at_key(key))
        return v

    # -------------------------------------------------------------- regions
    def named(self, rname: str, user: str | None) -> Region:
        if rname in self.resolved:
            return self.resolved[rname]
        where = self.loc.region(rname)
        if rname not in self.defs:
            raise self.fail(
                f"region {user!r} refers to the unknown region {rname!r} "
                f"(defined: {', '.join(self.defs)})",
                self.loc.region(user) if user else None,
            )
        if rname in self.resolving:
            cycle = " -> ".join([*self.resolving[self.resolving.index(rname) :], rname])
            raise self.fail(f"regions refer to each other in a cycle: {cycle}", where)
        if len(self.resolving) >= MAX_NESTING:  # checked before recursing: the stack is finite
            raise self.fail(f"regions refer to each other more than {MAX_NESTING} deep", where)
        self.resolving.append(rname)
        try:
            reg = self.region(self.defs[rname], rname, f"regions.{rname}", 0)
        except SpecError:
            raise
        except AutoSpecError as exc:  # a RegionError from the region algebra
            raise self.fail(f"region {rname!r}: {exc}", where) from exc
        self.resolving.pop()
        if reg.is_empty():
            raise self.fail(f"region {rname!r} is empty; check its bounds", where)
        if reg.thin_and_strict():
            msg = "has no interior, and its strict rows (<) may leave it empty; give it width"
            raise self.fail(f"region {rname!r} {msg}", where)
        self.resolved[rname] = reg
        return reg

    def region(self, d: Any, owner: str, what: str, depth: int) -> Region:
        where = self.loc.region(owner)
        if isinstance(d, str):
            return self.named(d, owner)
        if depth >= MAX_NESTING:  # dotted keys nest tables without brackets
            raise self.fail(f"regions.{owner}: regions nest more than {MAX_NESTING} deep", where)
        if not isinstance(d, dict) or len(d) != 1 or next(iter(d)) not in KINDS:
            got = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise self.fail(
                f"{what}: expected a table with exactly one of {', '.join(KINDS)} "
                f"or a region name, got {got}",
                where,
            )
        kind, v = next(iter(d.items()))
        sub = f"{what}.{kind}"
        if kind == "box":
            lo, hi = self.fields(v, sub, ("lo", "hi"), ())
            self.vector(lo, f"{sub}.lo", where)
            self.vector(hi, f"{sub}.hi", where)
            return Region.box(lo, hi)
        if kind == "polytope":
            A, b, strict = self.fields(v, sub, ("A", "b"), ("strict",))
            if not isinstance(A, list) or not isinstance(b, list) or len(A) != len(b):
                raise self.fail(f"{sub}: A (a list of rows) and b need one entry per row", where)
            for i, row in enumerate(A):
                self.vector(row, f"{sub}.A[{i}]", where)
            self.numbers(b, f"{sub}.b", where)
            if strict is not None and (
                not isinstance(strict, list)
                or len(strict) != len(b)
                or not all(isinstance(s, bool) for s in strict)
            ):
                raise self.fail(f"{sub}.strict: expected {len(b)} booleans", where)
            return Region.lift(Polytope.from_rows(A, b, strict, dim=self.dim))
        if kind == "difference":
            of, minus = self.fields(v, sub, ("of", "minus"), ())
            return self.region(of, owner, f"{sub}.of", depth + 1).difference(
                self.region(minus, owner, f"{sub}.minus", depth + 1), max_pieces=MAX_PIECES
            )
        if kind == "complement":
            return self.region(v, owner, sub, depth + 1).complement(MAX_PIECES)
        if not isinstance(v, list) or not v:
            raise self.fail(f"{sub}: expected a non-empty list of regions", where)
        parts = [self.region(x, owner, f"{sub}[{i}]", depth + 1) for i, x in enumerate(v)]
        out = parts[0]
        for r in parts[1:]:
            out = out.union(r, MAX_PIECES) if kind == "union" else out.intersect(r, MAX_PIECES)
            if max((p.n_rows for p in out.pieces), default=0) > MAX_ROWS:  # each step costs more
                raise self.fail(
                    f"{sub}: a piece of this region has more than {MAX_ROWS} constraints; "
                    "intersect fewer regions",
                    where,
                )
        return out

    def fields(
        self, v: Any, what: str, required: tuple[str, ...], optional: tuple[str, ...]
    ) -> list[Any]:
        where = self.loc.region(self.resolving[-1]) if self.resolving else None
        if not isinstance(v, dict):
            raise self.fail(f"{what}: expected a table with {', '.join(required)}", where)
        for k in v:
            if k not in required + optional:
                raise self.fail(
                    f"{what}: unknown key {k!r} (expected {', '.join(required + optional)})", where
                )
        for k in required:
            if k not in v:
                raise self.fail(f"{what}: missing {k!r}", where)
        return [v.get(k) for k in required + optional]

    def vector(self, v: Any, what: str, where: tuple[int, int] | None) -> None:
        if not isinstance(v, list) or len(v) != self.dim:
            n = len(v) if isinstance(v, list) else type(v).__name__
            raise self.fail(
                f"{what}: expected {self.dim} numbers (dim = {self.dim}), got {n}", where
            )
        self.numbers(v, what, where)

    def numbers(self, v: list[Any], what: str, where: tuple[int, int] | None) -> None:
        for i, x in enumerate(v):
            if isinstance(x, BadNumber):
                raise self.fail(f"{what}[{i}] {x.why}", where)
            if isinstance(x, bool) or not isinstance(x, int | Fraction | str):
                raise self.fail(f'{what}[{i}]: expected a number or a "p/q" string', where)
            try:
                exact(x, f"{what}[{i}]")
            except AutoSpecError as exc:
                raise self.fail(str(exc), where) from exc

    def bounded(self, rname: str, what: str) -> None:
        reg = self.resolved[rname]
        if not all(p.is_bounded() for p in reg.pieces if not p.is_empty()):
            raise self.fail(
                f"{what} {rname!r} is unbounded; intersect it with a box around the workspace",
                self.loc.region(rname),
            )

    def check_targets(self, f: Formula) -> None:
        for pred in achieve_targets(f):
            reg = pred.denotation
            if reg.is_empty():
                raise self.fail(
                    "in the formula: the target of 'achieve' is empty", self.at_key("formula")
                )
            if not all(p.is_bounded() for p in reg.pieces):
                raise self.fail(
                    "in the formula: the target of 'achieve' is unbounded; intersect it with "
                    "a box around the workspace",
                    self.at_key("formula"),
                )

    def normal(self, d: Any) -> Any:
        """The definition with every number exact (``Fraction``), as written back."""
        if isinstance(d, dict):
            return {k: self.normal(v) for k, v in d.items()}
        if isinstance(d, list):
            return [self.normal(v) for v in d]
        if isinstance(d, int | Fraction) and not isinstance(d, bool):
            return Fraction(d)
        if isinstance(d, str) and not NAME_RE.match(d):
            return exact(d)
        return d


def _region_definition(reg: Region) -> dict[str, Any]:
    def poly(p: Polytope) -> dict[str, Any]:
        body: dict[str, Any] = {"A": [list(r) for r in p.A], "b": list(p.b)}
        if any(p.strict):
            body["strict"] = list(p.strict)
        return {"polytope": body}

    if not reg.pieces:
        raise SpecError("cannot write an empty region to a spec file")
    if len(reg.pieces) == 1:
        return poly(reg.pieces[0])
    return {"union": [poly(p) for p in reg.pieces]}
