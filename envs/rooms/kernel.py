"""The wall test of a rooms step, compiled with numba: :func:`envs.rooms.dynamics.segment_allowed`
row by row, with the same arithmetic in the same order, so that its answers are the same bit
for bit (``tests/test_rooms_kernel.py`` checks it against the vectorised rule).

A step of PPO's 32 envs is some 150 small numpy calls, and their overhead, not the arithmetic,
was about a tenth of a random100 run's time. Without numba the vectorised rule is used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

from envs.rooms.layout import RoomsLayout
from envs.types import BoolArray, FloatArray

#: point kinds (``dynamics.classify``)
WALL, ROOM, XPASS, YPASS = 0, 1, 2, 3
F = TypeVar("F", bound=Callable[..., Any])

try:
    import numba

    def _jit(f: F) -> F:
        try:
            return cast(F, numba.njit(cache=True, nogil=True)(f))
        except RuntimeError:
            # No writable cache beside the source or in the user's cache directory (a
            # read-only install run by a user with no home): compile in each process instead.
            return cast(F, numba.njit(nogil=True)(f))

    COMPILED = True
except ImportError:  # a platform numba has no wheel for: the vectorised rule

    def _jit(f: F) -> F:
        return f

    COMPILED = False


@_jit
def _kind(x: float, y: float, p: float, r: float, nx: int, ny: int, doors: Any) -> Any:
    """One point's kind and cell, as ``dynamics.classify`` finds them."""
    fi = np.floor(x / p)
    fj = np.floor(y / p)
    inside = fi >= 0 and fj >= 0 and fi < nx and fj < ny
    ci = int(min(max(fi, 0.0), nx - 1.0))
    cj = int(min(max(fj, 0.0), ny - 1.0))
    px = x - ci * p
    py = y - cj * p
    in_x = px <= r
    in_y = py <= r
    kind = WALL
    if inside and in_x and in_y:
        kind = ROOM
    elif inside:
        d = doors[ci, cj]  # x open, lo, hi; y open, lo, hi
        if not in_x and in_y and d[0] > 0 and py >= d[1] and py <= d[2]:
            kind = XPASS
        elif in_x and not in_y and d[3] > 0 and px >= d[4] and px <= d[5]:
            kind = YPASS
    return kind, ci, cj


@_jit
def _cross(
    rs: Any,
    qs: Any,
    room: Any,
    door: Any,
    room_first: bool,
    is_x: bool,
    p: float,
    r: float,
    faces: Any,
) -> bool:
    """A move between a room (end ``rs``, cell ``room``) and a passage (end ``qs``, cell
    ``door``), as ``dynamics._cross_ok``: it crosses the shared face inside the door's opening,
    in a direction the door allows."""
    a, b = (0, 1) if is_x else (1, 0)
    r_along, d_along = (room[1], door[1]) if is_x else (room[0], door[0])
    r_across, d_across = (room[0], door[0]) if is_x else (room[1], door[1])
    lower = r_across == d_across
    upper = r_across == d_across + 1
    denom = qs[a] - rs[a]
    if not (r_along == d_along and (lower or upper)) or denom == 0:
        return False
    plane = d_across * p + r if lower else (d_across + 1) * p
    t = (plane - rs[a]) / denom
    cross = rs[b] + t * (qs[b] - rs[b]) - d_along * p
    lo, hi, direction = faces[0 if is_x else 1, door[0], door[1]]
    if not (cross >= lo and cross <= hi):
        return False
    return not room_first or (lower and direction != -1) or (upper and direction != 1)


@_jit
def _allowed(
    s1: Any, s2: Any, p: float, r: float, nx: int, ny: int, doors: Any, faces: Any
) -> tuple[Any, int]:
    """Per row, whether ``s1 -> s2`` stays in the free space; and the first row whose ``s1``
    is not free (-1: none), for the caller's error."""
    n = s1.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        k1, i1, j1 = _kind(s1[k, 0], s1[k, 1], p, r, nx, ny, doors)
        if k1 == WALL:
            return ok, k
        k2, i2, j2 = _kind(s2[k, 0], s2[k, 1], p, r, nx, ny, doors)
        if i1 == i2 and j1 == j2 and k1 == k2:  # the same room or passage: a convex piece
            ok[k] = True
        elif k1 == ROOM and k2 >= XPASS:
            ok[k] = _cross(s1[k], s2[k], (i1, j1), (i2, j2), True, k2 == XPASS, p, r, faces)
        elif k1 >= XPASS and k2 == ROOM:
            ok[k] = _cross(s2[k], s1[k], (i2, j2), (i1, j1), False, k1 == XPASS, p, r, faces)
    return ok, -1


def allowed(layout: RoomsLayout, s1: FloatArray, s2: FloatArray) -> tuple[BoolArray, int] | None:
    """:func:`_allowed` on ``layout`` (None without numba: the caller uses the vectorised rule)."""
    if not COMPILED:
        return None
    p, r = float(layout.period), float(layout.room_size)
    doors, faces = layout.array("doors"), layout.array("faces")
    return _allowed(s1, s2, p, r, layout.nx, layout.ny, doors, faces)
