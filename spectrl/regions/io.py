"""JSON for regions: a shared table of exact rows, pieces as runs of row indices.

A row is ``[a_1, ..., a_n, op, b]`` with every number an exact rational string (``"3/8"``) and
``op`` one of ``"<="`` and ``"<"``. A piece is a list of half-open index runs ``[start, end)`` into
the table, so regions built by stacking rows (a refined region, the pieces of a difference) refer to
shared rows instead of repeating them (docs/DESIGN.md §6). Several regions may share one table.
"""

from __future__ import annotations

import re
from fractions import Fraction
from typing import Any

from spectrl.errors import FormatError
from spectrl.regions.polytope import Polytope, Row
from spectrl.regions.rational import check_short, show_number, to_str
from spectrl.regions.region import Region

FORMAT = "autospec.region"
VERSION = 1

#: what :func:`to_str` writes for a short rational, and nothing else: checked before any arithmetic
#: (the same grammar as ``verify.checker``, which cannot import this package)
_EXACT = re.compile(r"-?(?:0|[1-9][0-9]{0,9})(?:/[1-9][0-9]{0,9})?")


class RowTable:
    """Deduplicating table of rows; :meth:`encode` turns a region into index runs."""

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self.rows: list[Row] = []
        self._index: dict[Row, int] = {}

    def add(self, row: Row) -> int:
        if row not in self._index:
            self._index[row] = len(self.rows)
            self.rows.append(row)
        return self._index[row]

    def encode(self, region: Region | Polytope) -> list[list[list[int]]]:
        reg = Region.lift(region)
        if reg.dim != self.dim:
            raise FormatError(f"region of dimension {reg.dim} in a table of dimension {self.dim}")
        return [_runs([self.add(r) for r in p.rows()]) for p in reg.pieces]

    def to_json(self) -> list[list[str]]:
        return [row_to_json(r) for r in self.rows]

    @staticmethod
    def parse(doc: Any, dim: int, where: str) -> list[Row]:
        if not isinstance(doc, list):
            raise FormatError(f"{where}: expected a list of rows")
        return [row_from_json(r, dim, f"{where}[{i}]") for i, r in enumerate(doc)]


def row_to_json(row: Row) -> list[str]:
    a, b, strict = row
    return [*(to_str(v) for v in a), "<" if strict else "<=", to_str(b)]


def row_from_json(doc: Any, dim: int, where: str) -> Row:
    if not isinstance(doc, list) or len(doc) != dim + 2:
        raise FormatError(
            f"{where}: a row in dimension {dim} is a list of {dim} coefficients, an operator and "
            f"an offset ({dim + 2} entries)"
        )
    op = doc[dim]
    if op not in ("<=", "<"):
        raise FormatError(f"{where}: operator {op!r} must be '<=' or '<'")
    nums = [_num(v, f"{where}[{i}]") for i, v in enumerate(doc) if i != dim]
    return (tuple(nums[:dim]), nums[dim], op == "<")


def _num(v: Any, where: str) -> Fraction:
    if not isinstance(v, str) or _EXACT.fullmatch(v) is None:
        raise FormatError(
            f'{where}: numbers are exact rational strings like "3/8", got {show_number(repr(v))}'
        )
    n, _, d = v.partition("/")
    return check_short(Fraction(int(n), int(d or "1")), where)


def decode_pieces(doc: Any, rows: list[Row], dim: int, where: str) -> Region:
    if not isinstance(doc, list):
        raise FormatError(f"{where}: expected a list of pieces")
    pieces = []
    for i, runs in enumerate(doc):
        idx = _expand(runs, len(rows), f"{where}[{i}]")
        sel = [rows[j] for j in idx]
        pieces.append(
            Polytope(
                dim,
                tuple(r[0] for r in sel),
                tuple(r[1] for r in sel),
                tuple(r[2] for r in sel),
            )
        )
    return Region(dim, tuple(pieces))


def region_to_json(region: Region | Polytope) -> dict[str, Any]:
    reg = Region.lift(region)
    table = RowTable(reg.dim)
    pieces = table.encode(reg)
    return {
        "format": FORMAT,
        "version": VERSION,
        "dim": reg.dim,
        "rows": table.to_json(),
        "pieces": pieces,
    }


def region_from_json(doc: Any, where: str = "region") -> Region:
    if not isinstance(doc, dict):
        raise FormatError(f"{where}: expected a JSON object")
    if doc.get("format") != FORMAT:
        raise FormatError(f"{where}: 'format' must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise FormatError(f"{where}: unsupported version {doc.get('version')!r} (expected 1)")
    dim = doc.get("dim")
    if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
        raise FormatError(f"{where}.dim: expected a positive integer, got {dim!r}")
    rows = RowTable.parse(doc.get("rows"), dim, f"{where}.rows")
    return decode_pieces(doc.get("pieces"), rows, dim, f"{where}.pieces")


def _runs(idx: list[int]) -> list[list[int]]:
    runs: list[list[int]] = []
    for i in idx:
        if runs and runs[-1][1] == i:
            runs[-1][1] = i + 1
        else:
            runs.append([i, i + 1])
    return runs


def _expand(runs: Any, n_rows: int, where: str) -> list[int]:
    if not isinstance(runs, list):
        raise FormatError(f"{where}: a piece is a list of [start, end) runs of row indices")
    out: list[int] = []
    for k, run in enumerate(runs):
        ok = (
            isinstance(run, list)
            and len(run) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in run)
            and 0 <= run[0] < run[1] <= n_rows
        )
        if not ok:
            raise FormatError(
                f"{where}[{k}]: expected [start, end) with 0 <= start < end <= {n_rows}, "
                f"got {run!r}"
            )
        out.extend(range(run[0], run[1]))
    return out
