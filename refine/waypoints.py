"""Where RouteRefine puts its waypoints on an explored route (:mod:`refine.explore`): explored
space as an occupancy grid, straight-line sight over it, and the choice of waypoint boxes as a
shortest path over the route's points.

Nothing here knows the layout: explored space is the set of fine cells that some safe state of
the search lay in, and a hop is good when every state its runs can start from sees the hop's
target point in a straight line over explored space. The boxes are only proposals: the chain
they give is verified like any refinement (:func:`refine.routing.route_refine`).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from envs.types import FloatArray

Cell = tuple[int, ...]
#: the occupancy grid that tests straight hops is this many times finer than the archive's
FINE = 4
#: a dense occupancy grid is built when it has at most this many cells (else a set lookup)
DENSE_CELLS = 20_000_000
#: the cost of a hop whose target no source sees, in hops (a hop seen by all costs 1)
UNSEEN = 10_000.0
#: a line has room to spare this many fine cells from unexplored space, and a hop whose
#: lines have none costs ``TIGHT`` hops more (runs that graze a door's corner fail)
CLEAR = 3.0
TIGHT = 25.0
#: waypoint boxes tried, as fractions of the configured half-width (the first is preferred);
#: a hop's failures are mostly near misses of its box, so the boxes are as large as sight
#: allows (1 and 0.5 before: docs/DESIGN.md §7c)
SIZES = (2.0, 1.0)


def _offsets(dim: int) -> list[tuple[int, ...]]:
    return [o for o in itertools.product((-1, 0, 1), repeat=dim) if any(o)]


@dataclass(frozen=True)
class Sight:
    """Explored space: the fine cells some explored safe state lies in, with the holes that
    sparse exploration leaves closed (a cell most of whose neighbours are explored counts as
    explored). A wall a few fine cells thick is never explored, and closing a hole widens the
    space by at most one fine cell at a wall's corner, so a straight line that is explored
    throughout runs through free space."""

    seen: frozenset[Cell]
    lo: FloatArray
    fine: FloatArray

    @property
    def step(self) -> float:
        return 0.5 * float(np.min(self.fine))

    def explored(self, X: FloatArray) -> bool:
        return bool(self.inside(np.asarray(X, np.float64).reshape(-1, len(self.lo))).all())

    def inside(self, X: FloatArray) -> np.ndarray:
        """Per point of ``X`` (n, dim): whether it lies in explored space."""
        return self.look(X)[0]

    def clearance(self, X: FloatArray) -> np.ndarray:
        """Per point of ``X``: its distance to unexplored space, in fine cells (0 outside
        explored space; infinite when the grid is too large to hold, so nothing is tight)."""
        return self.look(X)[1]

    def look(self, X: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`inside` and :meth:`clearance` of ``X`` at once (one cell lookup)."""
        idx = np.asarray(X, np.float64) - self.lo  # a new array: the rest is done in place
        idx /= self.fine
        idx = np.floor(idx, out=idx).astype(np.int64)
        grid = _dense(self)
        if grid is None:
            cells = np.array([self._cell(tuple(r)) for r in idx.tolist()], dtype=bool)
            return cells.reshape(len(idx)), np.full(len(idx), np.inf)
        return grid.lookup(idx)

    def _cell(self, c: Cell) -> bool:
        if c in self.seen:
            return True
        near = [tuple(x + d for x, d in zip(c, o, strict=True)) for o in _offsets(len(c))]
        return 2 * sum(n in self.seen for n in near) > len(near)


@dataclass(frozen=True)
class _Grid:
    """A dense occupancy grid from cell index ``base``: explored cells and their distance to
    the nearest unexplored one (Euclidean, in cells). Its outermost cells are unexplored
    (two empty cells on every side, and closing needs most neighbours explored), so a cell
    off the grid reads as its nearest border cell: unexplored, at distance 0."""

    base: np.ndarray
    closed: np.ndarray
    clear: np.ndarray

    def lookup(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        flat = np.zeros(len(idx), dtype=np.int64)  # the C-ordered index, coordinate by coordinate
        for d, size in enumerate(self.closed.shape):
            c = idx[:, d] - self.base[d]
            np.clip(c, 0, size - 1, out=c)
            flat *= size
            flat += c
        return self.closed.ravel()[flat], self.clear.ravel()[flat]


_GRIDS: dict[int, tuple[Sight, _Grid | None]] = {}


def _dense(sight: Sight) -> _Grid | None:
    """The closed occupancy grid of ``sight``, the same cells as :meth:`Sight._cell` decides
    one by one; None when it would be too large."""
    hit = _GRIDS.get(id(sight))
    if hit is not None and hit[0] is sight:
        return hit[1]
    out: _Grid | None = None
    if sight.seen:
        idx = np.array(sorted(sight.seen), dtype=np.int64)
        base = idx.min(axis=0) - 2
        shape = idx.max(axis=0) + 3 - base
        if int(np.prod(shape.astype(np.float64))) <= DENSE_CELLS:
            grid = np.zeros(tuple(int(s) for s in shape), dtype=bool)
            grid[tuple((idx - base).T)] = True
            offs = _offsets(len(base))
            # the grid has two empty cells on every side, so a roll only brings in empty cells
            count = sum(
                np.roll(grid, o, axis=tuple(range(len(base)))).astype(np.int16) for o in offs
            )
            closed = grid | (2 * np.asarray(count) > len(offs))
            out = _Grid(base, closed, distance_transform_edt(closed).astype(np.float32))
    _GRIDS.clear()
    _GRIDS[id(sight)] = (sight, out)
    return out


def seen_by(sight: Sight, sources: FloatArray, b: FloatArray) -> int:
    """How many of ``sources`` see ``b`` in a straight line over explored space."""
    return int(seen_many(sight, np.asarray(sources, np.float64), np.asarray(b)[None])[0][0])


Goal = Callable[[FloatArray], np.ndarray]


def seen_many(
    sight: Sight,
    sources: FloatArray,
    targets: FloatArray,
    box: FloatArray | None = None,
    goal: Goal | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``targets`` (t, dim), how many of ``sources`` (s, dim) see it, and how many
    of those with room to spare: ``CLEAR`` fine cells from unexplored space all along, past the
    first ``CLEAR`` fine cells from the source (a run starts where it starts). A hop's run ends
    where it enters its target, so the part of a line inside the target's box (``box``,
    half-widths (t, dim)) or, for a target whose box row is NaN, inside ``goal`` (the edge's
    target region, which its runs never explore) need not be explored."""
    return seen_boxes(sight, sources, targets, [box], goal)[0]


def seen_boxes(
    sight: Sight,
    sources: FloatArray,
    targets: FloatArray,
    boxes: list[FloatArray | None],
    goal: Goal | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`seen_many` for each of ``boxes`` in turn: the same lines, looked up once."""
    if len(sources) == 0 or len(targets) == 0:
        none = np.zeros(len(targets), dtype=np.int64)
        return [(none, none.copy()) for _ in boxes]
    src = np.repeat(sources, len(targets), axis=0)
    dst = np.tile(targets, (len(sources), 1))
    d = dst - src
    length = np.linalg.norm(d, axis=1)
    n = np.ceil(length / sight.step).astype(np.int64) + 1
    line = np.repeat(np.arange(len(src)), n)
    frac = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    frac = frac / np.repeat(np.maximum(n - 1, 1), n)
    # np.repeat is the gather src[line] (the same numbers), without its index lookups
    pts = np.repeat(src, n, axis=0) + frac[:, None] * np.repeat(d, n, axis=0)
    inside, clear = sight.look(pts)
    roomy0 = clear >= CLEAR
    # the distance from the source matters only at explored points that are tight (an
    # unexplored one spoils its line, or lies where its run has ended, either way), and only
    # near the source: far past CLEAR fine cells from it, a point stays tight
    tight = np.flatnonzero(inside & ~roomy0)
    far = frac[tight] * length[line[tight]] > (CLEAR + 1e-6) * float(np.max(sight.fine))
    tight = tight[~far]
    roomy0[tight] = np.linalg.norm((pts[tight] - src[line[tight]]) / sight.fine, axis=1) < CLEAR
    # only a point that is unexplored or tight can spoil its line, unless its run has ended
    bad = np.flatnonzero(~(inside & roomy0))
    ends = _Ends(pts[bad], line[bad], dst, len(targets), goal)
    shape = (len(sources), len(targets))
    out = []
    for box in boxes:
        go = bad[~ends.inside(box)]
        seen = np.bincount(line[go[~inside[go]]], minlength=len(src)) == 0
        spare = seen & (np.bincount(line[go[~roomy0[go]]], minlength=len(src)) == 0)
        out.append((seen.reshape(shape).sum(axis=0), spare.reshape(shape).sum(axis=0)))
    return out


class _Ends:
    """Which of the points ``pts`` (on lines ``line``) lie where their runs have ended: in the
    target's box, or for a NaN box row in ``goal`` (asked once per set of such points)."""

    def __init__(
        self, pts: FloatArray, line: np.ndarray, dst: FloatArray, n_dst: int, goal: Goal | None
    ) -> None:
        self.pts, self.goal = pts, goal
        self.target = line % n_dst  # lines run from each source to every target in turn
        self.gap = np.abs(pts - dst[line])
        self.asked: tuple[bytes, np.ndarray] | None = None

    def inside(self, box: FloatArray | None) -> np.ndarray:
        pts = self.pts
        if box is None:
            return np.zeros(len(pts), dtype=bool)
        box = np.asarray(box, np.float64)
        ended = np.isnan(box[:, 0])
        end = ended[self.target]
        done = ~end
        rows = box[~ended]
        if len(rows) and (rows == rows[0]).all():  # one box for every target (plan's boxes)
            for k in range(pts.shape[1]):
                done &= self.gap[:, k] <= rows[0, k]
        else:
            half = np.nan_to_num(box)[self.target]
            for k in range(pts.shape[1]):
                done &= self.gap[:, k] <= half[:, k]
        if self.goal is not None and end.any():
            key = end.tobytes()
            if self.asked is None or self.asked[0] != key:
                self.asked = (key, np.asarray(self.goal(pts[end]), dtype=bool))
            done[end] |= self.asked[1]
        return done


def box_sources(sight: Sight, a: FloatArray, half: FloatArray) -> FloatArray:
    """The explored points of a lattice over the box ``a ± half`` (5 per coordinate in up to two
    dimensions, else 3): the free part of the box, where a hop's runs can start."""
    dim = len(a)
    ticks = np.linspace(-1.0, 1.0, 5 if dim <= 2 else 3)
    pts = a + np.array(list(itertools.product(ticks, repeat=dim))) * half
    out: FloatArray = pts[sight.inside(pts)]
    return out if len(out) else np.asarray(a, np.float64)[None]


@dataclass(frozen=True)
class Hops:
    """Waypoints ``points`` (k, dim) with box half-widths ``half`` (k, dim), and for each of the
    k + 1 hops the share of its sources that see its target point, and that see it with room
    to spare (``roomy``)."""

    points: FloatArray
    half: FloatArray
    seen: tuple[float, ...]
    roomy: tuple[float, ...]

    def __len__(self) -> int:
        return len(self.points)


def plan(
    sight: Sight,
    path: FloatArray,
    max_hop: int,
    half: FloatArray,
    starts: FloatArray,
    goal: Goal | None = None,
    extra: FloatArray | None = None,
) -> Hops:
    """The waypoint boxes along ``path`` that make the cheapest chain: a hop costs 1, plus
    ``UNSEEN`` times the share of its sources that do not see its target point up to its box
    (the first hop's sources are ``starts``, a later hop's the free part of the previous box;
    the last hop's target is the path's last point, up to the edge's target region ``goal``,
    by default the point itself). A box is
    centred on a path point, at most ``max_hop`` points past the previous one and outside its
    box, and is one of ``SIZES`` times ``half`` wide: a smaller box keeps the next hop's runs
    away from a wall corner that a larger one straddles. Dijkstra over (point, size), on the
    path's points first moved to the most room nearby (:func:`centred`). A waypoint may also be
    one of ``extra`` (explored points off the path: in front of a door that the start states
    share, on a door's axis), as far along as its nearest path point."""
    path = centred(sight, path)
    m = len(path) - 1
    xs = np.zeros((0, path.shape[1])) if extra is None else centred(sight, extra, ends=True)
    pts = np.vstack([path, xs])
    # an off-path point is as far along as the path point nearest to it, never in the target
    near = np.argmin(np.linalg.norm(xs[:, None, :] - path[None, :, :], axis=2), axis=1)
    prog = np.concatenate([np.arange(m + 1), np.clip(near, 1, m)])
    keep = np.concatenate([np.ones(m + 1, bool), near < m])
    start: tuple[int, int] = (0, -1)
    best: dict[tuple[int, int], float] = {start: 0.0}
    back: dict[tuple[int, int], tuple[tuple[int, int], tuple[float, float]]] = {}
    heap: list[tuple[float, tuple[int, int]]] = [(0.0, start)]
    while heap:
        d, node = heapq.heappop(heap)
        if node[0] == m:
            break
        if d > best.get(node, np.inf):
            continue
        i, s = node
        h = half * SIZES[max(s, 0)]
        src = starts if s < 0 else box_sources(sight, pts[i], h)
        p = 0 if s < 0 else int(prog[i])
        window = keep & (prog > p) & (prog <= p + max_hop)
        window &= np.any(np.abs(pts - pts[i]) > h, axis=1) | (np.arange(len(pts)) == m)
        ahead = np.flatnonzero(window).tolist() or [min(p + 1, m)]
        last = np.array([k == m for k in ahead])
        boxes: list[FloatArray | None] = [np.where(last[:, None], np.nan, half * z) for z in SIZES]
        for s2, (seen, spare) in enumerate(seen_boxes(sight, src, pts[ahead], boxes, goal)):
            cost = 1.0 + UNSEEN * (1.0 - seen / len(src)) + TIGHT * (1.0 - spare / len(src))
            shares = zip((seen / len(src)).tolist(), (spare / len(src)).tolist(), strict=True)
            for k, sh, c in zip(ahead, shares, cost.tolist(), strict=True):
                if k == m and s2 > 0:
                    continue
                nxt, nd = (k, s2 if k < m else 0), d + c + 1e-3 * s2
                if nd < best.get(nxt, np.inf):
                    best[nxt], back[nxt] = nd, (node, sh)
                    heapq.heappush(heap, (nd, nxt))
    return _unwind(back, (m, 0), pts, half)


def centred(sight: Sight, path: FloatArray, reach: int = 2, ends: bool = False) -> FloatArray:
    """``path`` with each point but the first and the last (all of them with ``ends``) moved to
    the explored point of most clearance at most ``reach`` fine cells away per coordinate (the
    nearest of equals): a route's cell representatives lie wherever a random walk crossed the
    cell, often against a door's frame; waypoints in a door's middle leave the runs room."""
    path = np.asarray(path, np.float64).copy()
    if len(path) <= 2 and not ends:
        return path
    ticks = np.arange(-reach, reach + 1, dtype=np.float64)
    offs = np.array(list(itertools.product(ticks, repeat=path.shape[1]))) * sight.fine
    offs = offs[np.argsort(np.linalg.norm(offs, axis=1), kind="stable")]
    for i in range(0, len(path)) if ends else range(1, len(path) - 1):
        cand = path[i] + offs
        room = np.where(sight.inside(cand), sight.clearance(cand), -1.0)
        if room.max() > room[0]:
            path[i] = cand[int(np.argmax(room))]
    return path


def _unwind(
    back: dict[tuple[int, int], tuple[tuple[int, int], tuple[float, float]]],
    end: tuple[int, int],
    path: FloatArray,
    half: FloatArray,
) -> Hops:
    dim = path.shape[1]
    if end not in back:  # the path is a single point: nothing to place
        return Hops(np.zeros((0, dim)), np.zeros((0, dim)), (), ())
    nodes, seen = [], []
    node = end
    while node in back:
        prev, sh = back[node]
        seen.append(sh)
        node = prev
        if node[1] >= 0:
            nodes.append(node)
    nodes.reverse()
    pts = np.array([path[i] for i, _ in nodes], np.float64).reshape(len(nodes), dim)
    halves = np.array([half * SIZES[s] for _, s in nodes], np.float64).reshape(len(nodes), dim)
    seen.reverse()
    return Hops(
        pts, halves, tuple(round(a, 3) for a, _ in seen), tuple(round(b, 3) for _, b in seen)
    )


def spread(X: FloatArray, n: int) -> FloatArray:
    """At most ``n`` of the points ``X``, spread out (farthest-point order from the first)."""
    X = np.unique(np.asarray(X, np.float64), axis=0)
    if len(X) <= n:
        return X
    pick = [0]
    d = np.linalg.norm(X - X[0], axis=1)
    while len(pick) < n:
        k = int(np.argmax(d))
        pick.append(k)
        d = np.minimum(d, np.linalg.norm(X - X[k], axis=1))
    out: FloatArray = X[pick]
    return out
