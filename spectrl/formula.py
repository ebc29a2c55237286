"""SpectRL predicates and formulas as frozen, hashable dataclasses.

Predicates are in negation normal form: an :class:`Atom` is a named region, :class:`Not` applies
to atoms only, and :class:`Conj` / :class:`Disj` combine predicates. ``~p`` (and the parser's
``!``) push a negation down to the atoms by De Morgan, so every predicate denotes a region built
from its atoms' regions (and → intersection, or → union, not → complement). The Boolean
semantics evaluates a predicate by membership in that region, so the semantics and the compiled
graph test exactly the same sets.

Formulas: ``Achieve(b)``, ``Ensuring(φ, b)``, ``Seq(φ1, φ2)``, ``Or(φ1, φ2)``. Their meaning is in
:mod:`spectrl.semantics`; their text form (what :func:`format_formula` prints and
:mod:`spectrl.parser` reads) is ``achieve b``, ``φ ensuring b`` / ``φ avoid a``, ``φ1; φ2``,
``φ1 or φ2``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Generic, TypeVar

from spectrl.errors import SpecError
from spectrl.regions import Region

#: words the formula syntax uses; they cannot name regions
KEYWORDS = frozenset({"achieve", "reach", "ensuring", "avoid", "or", "not", "and"})
NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
T = TypeVar("T")


def check_name(name: str) -> str:
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise SpecError(
            f"region name {name!r} is not an identifier (letters, digits, '_'; not starting "
            "with a digit)"
        )
    if name in KEYWORDS:
        raise SpecError(f"region name {name!r} is a keyword of the formula syntax; rename it")
    return name


# ----------------------------------------------------------------------------- predicates
@dataclass(frozen=True)
class Atom:
    """An atomic predicate: the states in the named region."""

    name: str
    region: Region = field(repr=False)

    def __post_init__(self) -> None:
        check_name(self.name)
        if not isinstance(self.region, Region):
            raise SpecError(f"atom {self.name!r} needs a Region, got {type(self.region).__name__}")

    @property
    def dim(self) -> int:
        return self.region.dim

    @property
    def denotation(self) -> Region:
        return self.region

    def __and__(self, other: Predicate) -> Conj:
        return Conj(self, other)

    def __or__(self, other: Predicate) -> Disj:
        return Disj(self, other)

    def __invert__(self) -> Not:
        return Not(self)


@dataclass(frozen=True)
class Not:
    """The complement of an atom (negation normal form: only atoms are negated)."""

    atom: Atom

    def __post_init__(self) -> None:
        if not isinstance(self.atom, Atom):
            raise SpecError("Not applies to atoms only; use ~p to negate a compound predicate")

    @property
    def dim(self) -> int:
        return self.atom.dim

    @cached_property
    def denotation(self) -> Region:
        return self.atom.region.complement()

    def __and__(self, other: Predicate) -> Conj:
        return Conj(self, other)

    def __or__(self, other: Predicate) -> Disj:
        return Disj(self, other)

    def __invert__(self) -> Atom:
        return self.atom


@dataclass(frozen=True)
class Conj:
    left: Predicate
    right: Predicate

    def __post_init__(self) -> None:
        _same_dim(self.left, self.right, "&")

    @property
    def dim(self) -> int:
        return self.left.dim

    @cached_property
    def denotation(self) -> Region:
        return meet(self.left.denotation, self.right.denotation)

    def __and__(self, other: Predicate) -> Conj:
        return Conj(self, other)

    def __or__(self, other: Predicate) -> Disj:
        return Disj(self, other)

    def __invert__(self) -> Disj:
        return Disj(~self.left, ~self.right)


@dataclass(frozen=True)
class Disj:
    left: Predicate
    right: Predicate

    def __post_init__(self) -> None:
        _same_dim(self.left, self.right, "|")

    @property
    def dim(self) -> int:
        return self.left.dim

    @cached_property
    def denotation(self) -> Region:
        return self.left.denotation.union(self.right.denotation)

    def __and__(self, other: Predicate) -> Conj:
        return Conj(self, other)

    def __or__(self, other: Predicate) -> Disj:
        return Disj(self, other)

    def __invert__(self) -> Conj:
        return Conj(~self.left, ~self.right)


Predicate = Atom | Not | Conj | Disj


def meet(a: Region, b: Region) -> Region:
    """``a ∩ b`` by stacking rows, dropping only pieces whose closure is clearly empty.

    ``Region.intersect`` also drops flat pieces with strict rows, which can lose a
    lower-dimensional part of the set; here a piece stays unless the LP says its closure is
    empty with margin, so membership in the result is exactly membership in both.
    """
    pieces = []
    for p in a.pieces:
        for q in b.pieces:
            r = p.intersect(q)
            if r.chebyshev()[1] >= -1e-7:
                pieces.append(r)
    return Region(a.dim, tuple(pieces))


def literals(p: Predicate) -> Iterator[Atom | Not]:
    """The leaves of a predicate (atoms and negated atoms), left to right."""
    if isinstance(p, Atom | Not):
        yield p
    else:
        yield from literals(p.left)
        yield from literals(p.right)


def atoms(p: Predicate) -> Iterator[Atom]:
    for lit in literals(p):
        yield lit if isinstance(lit, Atom) else lit.atom


def format_predicate(p: Predicate, level: int = 0) -> str:
    """Text with minimal parentheses: ``|`` (level 0) binds looser than ``&`` (1) and ``!``."""
    if isinstance(p, Atom):
        return p.name
    if isinstance(p, Not):
        return "!" + p.atom.name
    op, mine = ("|", 0) if isinstance(p, Disj) else ("&", 1)
    text = f"{format_predicate(p.left, mine)} {op} {format_predicate(p.right, mine + 1)}"
    return f"({text})" if level > mine else text


def _same_dim(a: Predicate, b: Predicate, op: str) -> None:
    if a.dim != b.dim:
        raise SpecError(f"cannot combine predicates of dimension {a.dim} and {b.dim} with {op!r}")


# ----------------------------------------------------------------------------- formulas
@dataclass(frozen=True)
class Achieve:
    """Reach a state satisfying ``pred``."""

    pred: Predicate

    @property
    def dim(self) -> int:
        return self.pred.dim


@dataclass(frozen=True)
class Ensuring:
    """``body`` while every state (up to its completion) satisfies ``pred``."""

    body: Formula
    pred: Predicate

    def __post_init__(self) -> None:
        if self.body.dim != self.pred.dim:
            raise SpecError(
                f"'ensuring' a predicate of dimension {self.pred.dim} on a formula of "
                f"dimension {self.body.dim}"
            )

    @property
    def dim(self) -> int:
        return self.body.dim


@dataclass(frozen=True)
class Seq:
    """``first``, then ``second`` from the state at which ``first`` completes."""

    first: Formula
    second: Formula

    def __post_init__(self) -> None:
        if self.first.dim != self.second.dim:
            raise SpecError(f"';' of formulas of dimension {self.first.dim} and {self.second.dim}")

    @property
    def dim(self) -> int:
        return self.first.dim


@dataclass(frozen=True)
class Or:
    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        if self.left.dim != self.right.dim:
            raise SpecError(f"'or' of formulas of dimension {self.left.dim} and {self.right.dim}")

    @property
    def dim(self) -> int:
        return self.left.dim


Formula = Achieve | Ensuring | Seq | Or


def avoid(body: Formula, pred: Predicate) -> Ensuring:
    """``body avoid p`` is ``body ensuring ¬p``."""
    return Ensuring(body, ~pred)


class FormulaWalker(Generic[T]):
    """A bottom-up walk over a formula (pysmt's walkers): one method per node type, found in a
    dispatch table, each given the results of the node's sub-formulas. The walk is iterative
    (nesting depth cannot exhaust the stack) and visits sub-formulas left to right."""

    def walk_achieve(self, f: Achieve) -> T:
        raise NotImplementedError

    def walk_ensuring(self, f: Ensuring, body: T) -> T:
        raise NotImplementedError

    def walk_seq(self, f: Seq, first: T, second: T) -> T:
        raise NotImplementedError

    def walk_or(self, f: Or, left: T, right: T) -> T:
        raise NotImplementedError

    def walk(self, formula: Formula) -> T:
        table: dict[type, Any] = {
            Achieve: self.walk_achieve,
            Ensuring: self.walk_ensuring,
            Seq: self.walk_seq,
            Or: self.walk_or,
        }
        done: dict[int, T] = {}
        stack: list[tuple[Formula, bool]] = [(formula, False)]
        while stack:
            f, expanded = stack.pop()
            kids = _children(f)
            if expanded or not kids:
                fn = table.get(type(f))
                if fn is None:
                    raise SpecError(f"not a formula: {f!r}")
                done[id(f)] = fn(f, *(done[id(k)] for k in kids))
                continue
            stack.append((f, True))
            stack.extend((k, False) for k in reversed(kids))
        return done[id(formula)]


def _children(f: Formula) -> tuple[Formula, ...]:
    if isinstance(f, Ensuring):
        return (f.body,)
    if isinstance(f, Seq):
        return (f.first, f.second)
    if isinstance(f, Or):
        return (f.left, f.right)
    return ()


class _Atoms(FormulaWalker[list[Atom]]):
    def walk_achieve(self, f: Achieve) -> list[Atom]:
        return list(atoms(f.pred))

    def walk_ensuring(self, f: Ensuring, body: list[Atom]) -> list[Atom]:
        return [*body, *atoms(f.pred)]

    def walk_seq(self, f: Seq, first: list[Atom], second: list[Atom]) -> list[Atom]:
        return [*first, *second]

    def walk_or(self, f: Or, left: list[Atom], right: list[Atom]) -> list[Atom]:
        return [*left, *right]


class _Targets(FormulaWalker[list[Predicate]]):
    def walk_achieve(self, f: Achieve) -> list[Predicate]:
        return [f.pred]

    def walk_ensuring(self, f: Ensuring, body: list[Predicate]) -> list[Predicate]:
        return body

    def walk_seq(self, f: Seq, first: list[Predicate], second: list[Predicate]) -> list[Predicate]:
        return [*first, *second]

    def walk_or(self, f: Or, left: list[Predicate], right: list[Predicate]) -> list[Predicate]:
        return [*left, *right]


def achieve_targets(f: Formula) -> list[Predicate]:
    """The predicate of every ``achieve`` in ``f``, left to right."""
    return _Targets().walk(f)


def formula_atoms(f: Formula) -> Iterator[Atom]:
    """The atoms of ``f``, left to right (with repetitions)."""
    yield from _Atoms().walk(f)


#: binding levels of the text form: ``or`` 0, ``;`` 1, postfix ``ensuring``/``avoid`` 2
_OR, _SEQ, _POSTFIX, _ATOM = 0, 1, 2, 3
Text = tuple[str, int]


def _at(text: Text, level: int) -> str:
    """``text`` as an operand that must bind at least as tightly as ``level``."""
    return f"({text[0]})" if text[1] < level else text[0]


class _Format(FormulaWalker[Text]):
    """Both binary operators parse left-associatively, so a right operand of the same operator
    gets parentheses and the text parses back to the same tree."""

    def walk_achieve(self, f: Achieve) -> Text:
        return "achieve " + format_predicate(f.pred), _ATOM

    def walk_ensuring(self, f: Ensuring, body: Text) -> Text:
        if isinstance(f.pred, Not):
            return f"{_at(body, _POSTFIX)} avoid {f.pred.atom.name}", _POSTFIX
        return f"{_at(body, _POSTFIX)} ensuring {format_predicate(f.pred)}", _POSTFIX

    def walk_seq(self, f: Seq, first: Text, second: Text) -> Text:
        return f"{_at(first, _SEQ)}; {_at(second, _POSTFIX)}", _SEQ

    def walk_or(self, f: Or, left: Text, right: Text) -> Text:
        return f"{_at(left, _OR)} or {_at(right, _SEQ)}", _OR


def format_formula(f: Formula) -> str:
    """Parseable text with minimal parentheses."""
    return _Format().walk(f)[0]
