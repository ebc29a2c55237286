"""Pure, vectorised rooms dynamics shared by the single and the batched environment.

Action scaling (DiRL's): an action ``a in [-1, 1]^2`` (clipped) is ``(speed, heading)`` with
``v = max_speed * a[0]`` (so ``|v| <= max_speed``, default 1; negative speed moves backwards)
and ``theta = (pi/2) * a[1]``; the proposed next state is ``s + v * (cos theta, sin theta)``.
A move whose segment leaves the free space (crosses a wall, leaves the map, enters a one-way
door from the wrong side) is blocked: the state stays where it was.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from envs.errors import EnvError
from envs.rooms import kernel
from envs.rooms.kernel import ROOM, WALL, XPASS, YPASS
from envs.rooms.layout import RoomsLayout
from envs.types import BoolArray, FloatArray

HEADING_SCALE = np.pi / 2


def _as_points(name: str, a: object) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise EnvError(f"{name} must have shape (N, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise EnvError(f"{name} contain NaN or infinite values")
    return arr


def classify(
    layout: RoomsLayout, pts: FloatArray
) -> tuple[NDArray[np.int8], NDArray[np.intp], NDArray[np.intp], FloatArray, FloatArray]:
    """Kind of each point (WALL/ROOM/XPASS/YPASS), its cell (ci, cj) and the position (px, py)
    relative to the cell's lower-left corner. WALL also covers points outside the map."""
    p, r = layout.period, layout.room_size
    x, y = pts[:, 0], pts[:, 1]
    fi = np.floor(x / p)
    fj = np.floor(y / p)
    inside = (fi >= 0) & (fj >= 0) & (fi < layout.nx) & (fj < layout.ny)
    # np.clip's wrapper costs more than the clipping on a step's few points
    ci = np.minimum(np.maximum(fi, 0), layout.nx - 1).astype(np.intp)
    cj = np.minimum(np.maximum(fj, 0), layout.ny - 1).astype(np.intp)
    px = x - ci * p
    py = y - cj * p
    in_x = px <= r
    in_y = py <= r
    room = in_x & in_y
    kind = np.where(inside & room, ROOM, WALL).astype(np.int8)
    # most points are in a room; only the others need their cell's doors
    gap = np.flatnonzero(inside & ~room)
    if len(gap):
        d = layout.array("doors")[ci[gap], cj[gap]]  # x open, lo, hi; y open, lo, hi
        gx, gy, gin_x, gin_y = px[gap], py[gap], in_x[gap], in_y[gap]
        xpass = ~gin_x & gin_y & (d[:, 0] > 0) & (gy >= d[:, 1]) & (gy <= d[:, 2])
        ypass = gin_x & ~gin_y & (d[:, 3] > 0) & (gx >= d[:, 4]) & (gx <= d[:, 5])
        kind[gap[xpass]] = XPASS
        kind[gap[ypass]] = YPASS
    return kind, ci, cj, px, py


def is_free(layout: RoomsLayout, states: object) -> BoolArray:
    """Which states lie in the free space (room interiors and open door passages)."""
    pts = _as_points("states", states)
    return classify(layout, pts)[0] != WALL


def proposed_states(layout: RoomsLayout, states: FloatArray, actions: FloatArray) -> FloatArray:
    """The unconstrained next states ``s + v (cos theta, sin theta)`` (see the module docstring)."""
    a = np.minimum(np.maximum(actions, -1.0), 1.0)
    v = layout.max_speed * a[:, 0]
    th = HEADING_SCALE * a[:, 1]
    out = np.empty_like(states)
    out[:, 0] = states[:, 0] + v * np.cos(th)
    out[:, 1] = states[:, 1] + v * np.sin(th)
    return out


def segment_allowed(layout: RoomsLayout, s1: FloatArray, s2: FloatArray) -> BoolArray:
    """For each row, whether the segment ``s1 -> s2`` stays in the free space.

    Every ``s1`` must be free (raises :class:`EnvError` otherwise); segments must be shorter than
    the wall thickness (true for every move of the dynamics). Compiled where numba is
    installed (:mod:`envs.rooms.kernel`, the same answers), else :func:`vectorised_allowed`.
    """
    s1, s2 = np.asarray(s1, dtype=np.float64), np.asarray(s2, dtype=np.float64)
    if s1.ndim != 2 or s1.shape != s2.shape or s1.shape[1] != 2:
        raise EnvError(f"segments need (N, 2) start and end points, got {s1.shape} and {s2.shape}")
    got = kernel.allowed(layout, s1, s2)
    if got is None:
        return vectorised_allowed(layout, s1, s2)
    ok, bad = got
    if bad >= 0:
        raise EnvError(f"state {s1[bad].tolist()} is not in the free space of the map")
    return ok


def vectorised_allowed(layout: RoomsLayout, s1: FloatArray, s2: FloatArray) -> BoolArray:
    """:func:`segment_allowed` in numpy, all rows at once."""
    k1, i1, j1, _, _ = classify(layout, s1)
    if np.any(k1 == WALL):
        bad = s1[k1 == WALL][0]
        raise EnvError(f"state {bad.tolist()} is not in the free space of the map")
    k2, i2, j2, _, _ = classify(layout, s2)
    same = (i1 == i2) & (j1 == j2)
    ok = same & (k1 == k2) & (k2 != WALL)  # same room, or same passage: convex pieces
    mixed = ((k1 == ROOM) & (k2 >= XPASS)) | ((k1 >= XPASS) & (k2 == ROOM))
    if np.any(mixed):
        idx = np.nonzero(mixed)[0]
        ok[idx] = _cross_ok(
            layout, s1[idx], s2[idx], k1[idx], k2[idx], i1[idx], j1[idx], i2[idx], j2[idx]
        )
    return ok


def _cross_ok(
    layout: RoomsLayout,
    s1: FloatArray,
    s2: FloatArray,
    k1: NDArray[np.int8],
    k2: NDArray[np.int8],
    i1: NDArray[np.intp],
    j1: NDArray[np.intp],
    i2: NDArray[np.intp],
    j2: NDArray[np.intp],
) -> BoolArray:
    """Room <-> passage moves: the segment must cross the shared face inside the door opening."""
    p, r = layout.period, layout.room_size
    room_first = k1 == ROOM
    rs = np.where(room_first[:, None], s1, s2)  # the room end
    qs = np.where(room_first[:, None], s2, s1)  # the passage end
    ri = np.where(room_first, i1, i2)
    rj = np.where(room_first, j1, j2)
    di = np.where(room_first, i2, i1)  # cell of the passage = its door key
    dj = np.where(room_first, j2, j1)
    kind = np.where(room_first, k2, k1)
    is_x = kind == XPASS
    # axis a: the coordinate across the wall; b: the coordinate along it
    ra = np.where(is_x, rs[:, 0], rs[:, 1])
    rb = np.where(is_x, rs[:, 1], rs[:, 0])
    qa = np.where(is_x, qs[:, 0], qs[:, 1])
    qb = np.where(is_x, qs[:, 1], qs[:, 0])
    r_along = np.where(is_x, rj, ri)
    d_along = np.where(is_x, dj, di)
    r_across = np.where(is_x, ri, rj)
    d_across = np.where(is_x, di, dj)
    lower = r_across == d_across  # room is the lower room of the door
    upper = r_across == d_across + 1
    adjacent = (r_along == d_along) & (lower | upper)
    plane = np.where(lower, d_across * p + r, (d_across + 1) * p)
    denom = qa - ra
    safe = np.where(denom == 0, 1.0, denom)
    t = (plane - ra) / safe
    cross = rb + t * (qb - rb) - d_along * p
    lo = np.where(is_x, layout.array("x_lo")[di, dj], layout.array("y_lo")[di, dj])
    hi = np.where(is_x, layout.array("x_hi")[di, dj], layout.array("y_hi")[di, dj])
    direction = np.where(is_x, layout.array("x_dir")[di, dj], layout.array("y_dir")[di, dj])
    # entering the passage (room end first) from the lower room needs direction != -1,
    # from the upper room direction != +1; leaving a passage is always allowed
    entering = room_first
    dir_ok = ~entering | (lower & (direction != -1)) | (upper & (direction != 1))
    ok: BoolArray = adjacent & (denom != 0) & (cross >= lo) & (cross <= hi) & dir_ok
    return ok


def step_states_blocked(
    layout: RoomsLayout, states: object, actions: object
) -> tuple[FloatArray, BoolArray]:
    """Like :func:`step_states`, also returning which moves were blocked."""
    s = _as_points("states", states)
    a = _as_points("actions", actions)
    if len(a) != len(s):
        raise EnvError(f"{len(s)} states but {len(a)} actions")
    nxt = proposed_states(layout, s, a)
    ok = segment_allowed(layout, s, nxt)
    out = np.where(ok[:, None], nxt, s)
    return out, ~ok


def step_states(layout: RoomsLayout, states: object, actions: object) -> FloatArray:
    """One step of the rooms dynamics for a batch: ``(N, 2)`` states, ``(N, 2)`` actions in
    ``[-1, 1]^2`` (clipped) -> ``(N, 2)`` next states. Raises :class:`EnvError` on NaN input or a
    state outside the free space."""
    return step_states_blocked(layout, states, actions)[0]


def observations(states: FloatArray, targets: FloatArray) -> NDArray[np.float32]:
    """The paper's observation ``(x, y, angle to target, distance to target)`` as float32."""
    d = targets - states
    obs = np.empty((len(states), 4), dtype=np.float32)
    obs[:, 0] = states[:, 0]
    obs[:, 1] = states[:, 1]
    obs[:, 2] = np.arctan2(d[:, 1], d[:, 0])
    obs[:, 3] = np.hypot(d[:, 0], d[:, 1])
    return obs
