"""Geometric analysis of layouts: reachability over the room graph and over a fine grid.

The grid flood fill uses the environment's own move check (:func:`segment_allowed`), so "state
B is reachable from state A" here means: there is a sequence of legal moves of length <= h*sqrt(2)
between grid-cell centres, which the agent (max speed >= h*sqrt(2)) can follow exactly.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from envs.errors import EnvError
from envs.rooms.dynamics import classify, segment_allowed
from envs.rooms.layout import Room, RoomsLayout
from envs.rooms.task import in_boxes
from envs.types import Box

_OFFSETS = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)])


def room_reachable(
    layout: RoomsLayout, sources: Iterable[Room], avoid: Iterable[Room] = ()
) -> set[Room]:
    """Rooms reachable from ``sources`` through doors (one-way doors respected), never entering
    a room in ``avoid`` (sources are always included)."""
    banned = set(avoid)
    seen = set(sources)
    queue = deque(seen)
    while queue:
        room = queue.popleft()
        for nb in layout.neighbors(room):
            if nb not in seen and nb not in banned:
                seen.add(nb)
                queue.append(nb)
    return seen


def room_distance(layout: RoomsLayout, a: Room, b: Room, avoid: Iterable[Room] = ()) -> int | None:
    """Fewest doors on a route from room ``a`` to room ``b`` (None if there is none)."""
    banned = set(avoid)
    dist = {a: 0}
    queue = deque([a])
    while queue:
        room = queue.popleft()
        if room == b:
            return dist[room]
        for nb in layout.neighbors(room):
            if nb not in dist and nb not in banned:
                dist[nb] = dist[room] + 1
                queue.append(nb)
    return None


def chain_reachable(
    layout: RoomsLayout, start: Iterable[Room], stages: Sequence[Iterable[Room]]
) -> list[set[Room]]:
    """For a sequence of stages (sets of rooms, e.g. the rooms of ``M1 or M2``, then of ``MG``):
    the rooms of each stage reachable by visiting the stages in order from ``start``."""
    current = set(start)
    out: list[set[Room]] = []
    for stage in stages:
        current = room_reachable(layout, current) & set(stage)
        out.append(current)
    return out


def rooms_in_box(layout: RoomsLayout, box: Box) -> list[Room]:
    """Rooms whose interior meets the interior of the box."""
    lo, hi = box
    out = []
    for room in layout.rooms:
        (a, b), (c, d) = layout.room_box(room)
        if a < hi[0] and lo[0] < c and b < hi[1] and lo[1] < d:
            out.append(room)
    return out


@dataclass(frozen=True)
class GridReach:
    """Result of a grid flood fill: cell centres, free mask and BFS step counts (-1 = not
    reached)."""

    h: float
    centers: NDArray[np.float64]  # (gx, gy, 2)
    free: NDArray[np.bool_]  # (gx, gy)
    dist: NDArray[np.int64]  # (gx, gy)

    @property
    def reached(self) -> NDArray[np.bool_]:
        res: NDArray[np.bool_] = self.dist >= 0
        return res

    def cells(self, points: object) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        gx, gy = self.free.shape
        ix = np.clip(np.floor(pts[:, 0] / self.h).astype(np.intp), 0, gx - 1)
        iy = np.clip(np.floor(pts[:, 1] / self.h).astype(np.intp), 0, gy - 1)
        return ix, iy

    def reached_at(self, points: object) -> NDArray[np.bool_]:
        """Whether the grid cell containing each point was reached."""
        ix, iy = self.cells(points)
        res: NDArray[np.bool_] = self.dist[ix, iy] >= 0
        return res

    def box_cells(self, boxes: Sequence[Box]) -> NDArray[np.bool_]:
        """Free cells whose centres lie in the union of the boxes."""
        flat = self.centers.reshape(-1, 2)
        res: NDArray[np.bool_] = in_boxes(flat, boxes).reshape(self.free.shape) & self.free
        return res


def grid_reach(
    layout: RoomsLayout,
    sources: object,
    *,
    h: float = 0.5,
    forbidden: Sequence[Box] = (),
    backward: bool = False,
) -> GridReach:
    """Flood fill over the centres of an ``h``-grid from the cells containing ``sources``.

    ``forbidden``: boxes whose cells may not be entered (e.g. unsafe regions). ``backward``:
    compute the cells *from which* a source cell can be reached instead (one-way doors make
    the two differ).
    """
    if not 0 < h * np.sqrt(2) <= layout.max_speed:
        raise EnvError(f"grid step h={h} needs h*sqrt(2) <= max_speed={layout.max_speed}")
    (_, _), (x1, y1) = layout.extent
    gx, gy = int(np.ceil(x1 / h)), int(np.ceil(y1 / h))
    xs = (np.arange(gx) + 0.5) * h
    ys = (np.arange(gy) + 0.5) * h
    centers = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
    flat = centers.reshape(-1, 2)
    free = (classify(layout, flat)[0] != 0).reshape(gx, gy)
    free_ok = free & ~in_boxes(flat, forbidden).reshape(gx, gy) if forbidden else free
    dist = np.full((gx, gy), -1, dtype=np.int64)
    pts = np.asarray(sources, dtype=np.float64).reshape(-1, 2)
    ix = np.clip(np.floor(pts[:, 0] / h).astype(np.intp), 0, gx - 1)
    iy = np.clip(np.floor(pts[:, 1] / h).astype(np.intp), 0, gy - 1)
    keep = free_ok[ix, iy]
    front = np.unique(np.stack([ix[keep], iy[keep]], axis=1), axis=0)
    dist[front[:, 0], front[:, 1]] = 0
    level = 0
    while len(front):
        level += 1
        cand = (front[:, None, :] + _OFFSETS[None]).reshape(-1, 2)
        src = np.repeat(front, len(_OFFSETS), axis=0)
        ok = (cand[:, 0] >= 0) & (cand[:, 0] < gx) & (cand[:, 1] >= 0) & (cand[:, 1] < gy)
        cand, src = cand[ok], src[ok]
        ok = free_ok[cand[:, 0], cand[:, 1]] & (dist[cand[:, 0], cand[:, 1]] < 0)
        cand, src = cand[ok], src[ok]
        if len(cand) == 0:
            break
        a = centers[src[:, 0], src[:, 1]]
        b = centers[cand[:, 0], cand[:, 1]]
        allowed = segment_allowed(layout, b, a) if backward else segment_allowed(layout, a, b)
        cand = cand[allowed]
        if len(cand) == 0:
            break
        front = np.unique(cand, axis=0)
        dist[front[:, 0], front[:, 1]] = level
    return GridReach(h=h, centers=centers, free=free, dist=dist)
