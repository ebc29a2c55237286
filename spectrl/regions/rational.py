"""Short exact rationals: the number type of every region coefficient.

z3 decides subset relations fast only when numerators and denominators are small (docs/DESIGN.md §3:
~1,000x slower with ``Fraction(float)`` values), so every coefficient is quantised when a region
is made and must satisfy ``|numerator|, denominator < 2**31``.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction
from typing import SupportsFloat

from spectrl.errors import InvalidCoefficientError

LIMIT = 2**31
Number = int | float | str | Fraction

#: grid for computed normals (hull facets, separating hyperplanes)
NORMAL_GRID = 10**6

#: the number texts people write: integers, decimals with an optional exponent, and "p/q"; the
#: length and exponent are capped before any arithmetic (``Fraction("1e999999999")`` takes minutes)
MAX_TEXT, MAX_EXPONENT = 64, 40
_TEXT = re.compile(r"[+-]?(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE]([+-]?[0-9]+))?|[0-9]+/[0-9]+)")


def show_number(x: object) -> str:
    """A number for a message: never a thousand digits."""
    s = str(x)
    return s if len(s) <= 40 else f"{s[:20]}… ({len(s)} characters)"


def check_short(q: Fraction, what: str = "coefficient") -> Fraction:
    if abs(q.numerator) >= LIMIT or q.denominator >= LIMIT:
        raise InvalidCoefficientError(
            f"{what} {show_number(q)} is not a short rational (|numerator| and denominator must "
            "be < 2^31); round it (e.g. to 6 decimals) or rescale the coordinates"
        )
    return q


def parse_number(text: str, what: str = "coefficient") -> Fraction:
    """The rational a number's text stands for (``"0.1"`` is 1/10, ``"3/8"`` is 3/8, ``"1e3"`` is
    1000), checked against the grammar and its caps before any arithmetic."""
    t = text.strip()
    m = _TEXT.fullmatch(t) if len(t) <= MAX_TEXT else None
    if m is None:
        raise InvalidCoefficientError(
            f"{what} {show_number(repr(text))} is not a rational number (write an integer, a "
            f'decimal such as 0.25 or 1e-3, or "p/q"; at most {MAX_TEXT} characters)'
        )
    if m.group(1) is not None and abs(int(m.group(1))) > MAX_EXPONENT:
        raise InvalidCoefficientError(
            f"{what} {t!r}: exponents beyond ±{MAX_EXPONENT} are refused (no short rational "
            "has one)"
        )
    try:
        return Fraction(t)
    except ZeroDivisionError as exc:
        raise InvalidCoefficientError(f"{what} {t!r} divides by zero") from exc


def exact(x: Number, what: str = "coefficient") -> Fraction:
    """The rational a user meant: ``0.1`` is ``1/10`` (its shortest decimal), ``"3/8"`` is 3/8.

    A float whose shortest decimal is long (``2.6140000000000003``) is read as the nearest rational
    with denominator <= 10^6 when that is within 1e-9 (relative) of it; otherwise it is an error.
    """
    if isinstance(x, bool):
        raise InvalidCoefficientError(f"{what} must be a number, got the boolean {x}")
    if isinstance(x, Fraction):
        q = x
    elif isinstance(x, int):
        q = Fraction(x)
    elif isinstance(x, str):
        q = parse_number(x, what)
    else:
        f = _finite(x, what)
        q = Fraction(repr(f))
        if abs(q.numerator) >= LIMIT or q.denominator >= LIMIT:
            # float noise such as 2.6140000000000003: take the short rational it stands for
            near = Fraction(f).limit_denominator(10**6)
            if abs(float(near) - f) <= 1e-9 * max(1.0, abs(f)):
                q = near
    return check_short(q, what)


def _finite(x: SupportsFloat, what: str) -> float:
    try:
        f = float(x)
    except (TypeError, ValueError) as exc:
        raise InvalidCoefficientError(f"{what} {x!r} is not a number") from exc
    if not math.isfinite(f):
        raise InvalidCoefficientError(f"{what} is {f}; regions need finite coefficients")
    return f


def on_grid(x: SupportsFloat, grid: int = NORMAL_GRID, what: str = "coefficient") -> Fraction:
    """Round to the nearest multiple of ``1/grid`` (for normals, where any nearby value will do)."""
    f = _finite(x, what)
    return check_short(Fraction(round(f * grid), grid), what)


def offset_grid(magnitude: float) -> int:
    """The finest power-of-ten grid on which offsets of this size stay short."""
    grid = NORMAL_GRID
    while grid > 1 and (abs(magnitude) + 1) * grid >= LIMIT:
        grid //= 10
    return grid


def ceil_grid(x: SupportsFloat, grid: int | None = None, what: str = "offset") -> Fraction:
    """Round up to the grid: offsets are rounded outward so no sample falls outside."""
    f = _finite(x, what)
    g = offset_grid(f) if grid is None else grid
    return check_short(Fraction(math.ceil(f * g), g), what)


def to_str(q: Fraction) -> str:
    return str(q.numerator) if q.denominator == 1 else f"{q.numerator}/{q.denominator}"
