"""TOML helpers the standard library lacks: source positions for error messages, and a writer.

``tomllib`` gives parsed values without positions, so :class:`Locator` finds where a key or a
region is defined by scanning the text (good enough for the flat spec-file layout), and maps an
offset inside a string value (the formula) to the file's line and column, escapes included.
"""

from __future__ import annotations

import json
import re
from decimal import Decimal, localcontext
from fractions import Fraction
from typing import Any

from spectrl.errors import AutoSpecError
from spectrl.regions.rational import parse_number, show_number


class BadNumber:
    """What ``tomllib`` hands us for a float we refuse (``nan``, ``1e999999999``): kept so the
    error can say where, instead of computing ``10**999999999``."""

    def __init__(self, text: str, why: str) -> None:
        self.text, self.why = text, why

    def __repr__(self) -> str:
        return show_number(self.text)


def parse_float(text: str) -> Fraction | BadNumber:
    t = text.replace("_", "")
    if t.lstrip("+-") in ("nan", "inf"):
        return BadNumber(t, f"is {t}; regions need finite numbers")
    try:
        return parse_number(t)
    except AutoSpecError as exc:
        return BadNumber(t, str(exc).removeprefix("coefficient "))


class Locator:
    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.text = text
        self._regions: dict[str, tuple[int, int] | None] = {}

    def key(self, key: str) -> tuple[int, int] | None:
        """(line, column), 1-based, of a top-level ``key = …``."""
        pat = re.compile(rf"^(\s*){re.escape(key)}\s*=")
        for n, line in enumerate(self.lines, 1):
            if line.lstrip().startswith("["):
                return None  # past the top-level table
            m = pat.match(line)
            if m:
                return n, len(m.group(1)) + 1
        return None

    def region(self, name: str) -> tuple[int, int] | None:
        """Where region ``name`` is defined: its ``[regions.name]`` header, a ``name = …`` key
        inside ``[regions]``, or a dotted ``regions.name…`` key (each name's scan once: a
        region of many parts asks for its place once per part)."""
        if name not in self._regions:
            self._regions[name] = self._find_region(name)
        return self._regions[name]

    def _find_region(self, name: str) -> tuple[int, int] | None:
        q = rf"(?:{re.escape(name)}|\"{re.escape(name)}\"|'{re.escape(name)}')"
        header = re.compile(rf"^\s*\[\s*regions\s*\.\s*({q})\s*[\].]")
        dotted = re.compile(rf"^\s*regions\s*\.\s*({q})\s*[=.]")
        inner = re.compile(rf"^\s*({q})\s*[=.]")
        in_regions = False
        for n, line in enumerate(self.lines, 1):
            for pat in (header, dotted):
                m = pat.match(line)
                if m:
                    return n, m.start(1) + 1
            if line.lstrip().startswith("["):
                in_regions = re.match(r"^\s*\[\s*regions\s*\]", line) is not None
            elif in_regions:
                m = inner.match(line)
                if m:
                    return n, m.start(1) + 1
        return None

    def in_string(self, key: str, offset: int) -> tuple[int, int] | None:
        """(line, column) of character ``offset`` of the string value of top-level ``key``."""
        pos = self.key(key)
        if pos is None:
            return None
        start = _line_start(self.text, pos[0]) + pos[1] - 1
        m = re.compile(rf"{re.escape(key)}\s*=\s*").match(self.text, start)
        if m is None:
            return None
        i = m.end()
        quote = next((q for q in ('"""', "'''", '"', "'") if self.text.startswith(q, i)), None)
        if quote is None:
            return None
        i += len(quote)
        if len(quote) == 3 and self.text.startswith("\n", i):
            i += 1  # TOML trims a newline right after the opening delimiter
        basic = quote[0] == '"'
        k = 0
        while k < offset and i < len(self.text):
            if basic and self.text[i] == "\\":
                nxt = self.text[i + 1 : i + 2]
                i += {"u": 6, "U": 10}.get(nxt, 2)
            else:
                i += 1
            k += 1
        line = self.text.count("\n", 0, i) + 1
        col = i - (self.text.rfind("\n", 0, i) + 1) + 1
        return line, col


def _line_start(text: str, line: int) -> int:
    pos = 0
    for _ in range(line - 1):
        pos = text.index("\n", pos) + 1
    return pos


# ----------------------------------------------------------------------------- writer
def number_text(q: Fraction) -> str:
    """An exact TOML number: an integer, a decimal when ``q`` has a finite expansion (it reads
    back exactly), else a ``"p/q"`` string."""
    if q.denominator == 1:
        return str(q.numerator)
    d = q.denominator
    twos = fives = 0
    while d % 2 == 0:
        d //= 2
        twos += 1
    while d % 5 == 0:
        d //= 5
        fives += 1
    if d != 1:
        return f'"{q.numerator}/{q.denominator}"'
    with localcontext() as ctx:
        ctx.prec = 200
        text = format(Decimal(q.numerator) / Decimal(q.denominator), "f")
    return text


def value_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, Fraction):
        return number_text(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value_text(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{key_text(k)} = {value_text(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def key_text(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k, ensure_ascii=False)


# what can start a string, a comment or a level of nesting, and where each kind of string or
# comment ends (matched from just after its opening; an unclosed one runs to the end of its
# line or of the text). Each is matched once, from a known position, so the scan is linear:
# a pattern tried at every position rescans an unclosed string's rest from each quote in it
_SPECIAL = re.compile(r"[#\"'\[\]{}]")
_ENDS = {
    '"""': re.compile(r'(?:\\.|[^\\"]|"(?!""))*(?:"""|\Z)', re.S),
    "'''": re.compile(r"(?:[^']|'(?!''))*(?:'''|\Z)"),
    '"': re.compile(r'(?:\\.|[^"\\\n])*(?:"|$)', re.M),
    "'": re.compile(r"[^'\n]*(?:'|$)", re.M),
    "#": re.compile(r"[^\n]*"),
}


def nesting(text: str) -> int:
    """How deeply arrays and inline tables nest, found without recursing (``tomllib`` recurses
    once per level, so a deep file would exhaust the stack before it is rejected)."""
    depth = deepest = i = 0
    while (m := _SPECIAL.search(text, i)) is not None:
        c, i = m.group(), m.end()
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
        else:  # a string or a comment: the brackets in it do not nest
            opening = c * 3 if c != "#" and text.startswith(c * 3, m.start()) else c
            end = _ENDS[opening].match(text, m.start() + len(opening))
            i = end.end() if end is not None else len(text)
    return deepest
