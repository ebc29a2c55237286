"""Exploration for an edge that no run has traversed: find one route from its start states into
its target, so that waypoints can be placed along it (:func:`refine.procedures.route_refine`).

This is Go-Explore's "first return, then explore" (Ecoffet et al., Nature 2021) over an archive
of cells of the state space: runs are restored to archived states and take random, persistent
actions; every new cell reached inside the edge's safe set joins the archive with the segment
of states that reached it. Half of each batch returns to the least-chosen cells (novelty), half
to the cells closest to the target by the edge's own distance (progress), so a maze's dead-end
pockets slow the search down but cannot trap it. Nothing here knows the layout: it needs an
environment that can start runs at given states, the edge's regions and the state bounds.

The route is only a proposal. Waypoints placed on it are verified like any refinement, and the
edges between them are learned by the learner; exploration never produces a policy.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces

from envs.edge import EdgeEnvFactory, replays
from envs.types import FloatArray
from refine.learn.task import EdgeTask
from refine.procedures import CannotRefine, Outcome, route_refine
from spectrl.graph import AbstractGraph, EdgeKey

Cell = tuple[int, ...]
#: the occupancy grid that tests straight hops is this many times finer than the archive's
FINE = 4


@dataclass(frozen=True)
class ExploreConfig:
    """``steps``: the most environment steps one search may take; ``batch`` runs per round,
    each ``walk`` steps from its chosen cell; ``resolution`` cells per coordinate across the
    bounds; an action is kept for the next step with probability ``persist``. Waypoints are
    at most ``max_hop`` route cells apart, each a box ``width`` cells either side."""

    steps: int = 1_000_000
    batch: int = 256
    walk: int = 24
    resolution: int = 64
    persist: float = 0.8
    max_hop: int = 32
    width: float = 1.0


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
        idx = np.floor((np.asarray(X, np.float64) - self.lo) / self.fine).astype(np.int64)
        return all(self._cell(tuple(r)) for r in idx.tolist())

    def _cell(self, c: Cell) -> bool:
        if c in self.seen:
            return True
        near = [tuple(x + d for x, d in zip(c, o, strict=True)) for o in _offsets(len(c))]
        return 2 * sum(n in self.seen for n in near) > len(near)


def _offsets(dim: int) -> list[tuple[int, ...]]:
    return [o for o in itertools.product((-1, 0, 1), repeat=dim) if any(o)]


@dataclass
class Archive:
    """Cells seen inside the safe set: a representative state, the parent cell and the states
    that led from the parent's representative here (an executed segment)."""

    lo: FloatArray
    size: FloatArray
    rep: dict[Cell, FloatArray] = field(default_factory=dict)
    parent: dict[Cell, Cell | None] = field(default_factory=dict)
    segment: dict[Cell, FloatArray] = field(default_factory=dict)
    chosen: dict[Cell, int] = field(default_factory=dict)
    moves: set[tuple[Cell, Cell]] = field(default_factory=set)
    #: cells of a grid ``FINE`` times finer that some explored safe state lies in
    seen: set[Cell] = field(default_factory=set)

    @property
    def fine(self) -> FloatArray:
        out: FloatArray = self.size / FINE
        return out

    def visit(self, X: FloatArray) -> None:
        idx = np.unique(np.floor((X - self.lo) / self.fine).astype(np.int64), axis=0)
        self.seen.update(tuple(r) for r in idx.tolist())

    def sight(self) -> Sight:
        return Sight(frozenset(self.seen), self.lo, self.fine)

    def cell(self, x: FloatArray) -> Cell:
        return tuple(int(v) for v in np.floor((x - self.lo) / self.size))

    def cells(self, X: FloatArray) -> list[Cell]:
        idx = np.floor((X - self.lo) / self.size).astype(np.int64)
        return [tuple(r) for r in idx.tolist()]

    def add(self, c: Cell, rep: FloatArray, parent: Cell | None, seg: FloatArray) -> bool:
        if c in self.rep:
            return False
        self.rep[c], self.parent[c], self.segment[c] = rep, parent, seg
        self.chosen[c] = 0
        return True

    def route(self, c: Cell) -> FloatArray:
        """The executed states from a root cell to ``c``'s representative."""
        parts = []
        while c is not None:
            parts.append(self.segment[c])
            nxt = self.parent[c]
            c = nxt  # type: ignore[assignment]
        return np.concatenate(parts[::-1])


@dataclass(frozen=True)
class Route:
    """An executed route from a start state into the target (``states[-1]`` is in it), the
    archive it was found in, and the environment steps the search took."""

    states: FloatArray
    archive: Archive
    steps: int


def _archive(bounds: tuple[FloatArray, FloatArray], config: ExploreConfig) -> Archive:
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    return Archive(lo, np.maximum((hi - lo) / config.resolution, 1e-9))


def _seed(archive: Archive, task: EdgeTask, trajectories: list[FloatArray]) -> None:
    """Archive the safe states of earlier runs; a cell's segment is the run's states from where
    it entered the previous cell (routes are continuous up to a cell's width)."""
    for z in trajectories:
        z = np.asarray(z, np.float64)
        safe = task.safe.contains(z)
        archive.visit(z[np.cumprod(safe) > 0])
        cells = archive.cells(z)
        archive.add(cells[0], z[0], None, z[:1])
        prev, start = cells[0], 0
        for t in range(1, len(z)):
            if not safe[t]:
                break
            c = cells[t]
            if c == prev:
                continue
            archive.add(c, z[t], prev, z[start + 1 : t + 1])
            archive.moves.add((prev, c))
            prev, start = c, t


def _choose(archive: Archive, task: EdgeTask, n: int, rng: np.random.Generator) -> list[Cell]:
    keys = list(archive.rep)
    reps = np.array([archive.rep[c] for c in keys])
    novelty = 1.0 / np.sqrt(1.0 + np.array([archive.chosen[c] for c in keys], np.float64))
    half = n // 2
    picks = list(rng.choice(len(keys), size=n - half, p=novelty / novelty.sum()))
    dist = task.distance(reps)
    near = np.argsort(dist)[: max(1, min(len(keys), 4 * half))]
    w = novelty[near] / novelty[near].sum()
    picks += list(near[rng.choice(len(near), size=half, p=w)])
    out = [keys[int(i)] for i in picks]
    for c in out:
        archive.chosen[c] += 1
    return out


def _actions(space: spaces.Space, n: int, rng: np.random.Generator) -> np.ndarray:
    if isinstance(space, spaces.Box):
        lo = np.where(np.isfinite(space.low), space.low, -1.0)
        hi = np.where(np.isfinite(space.high), space.high, 1.0)
        return rng.uniform(lo, hi, size=(n, *space.shape)).astype(np.float32)
    return np.array([space.sample() for _ in range(n)])


def explore(
    factory: EdgeEnvFactory,
    task: EdgeTask,
    trajectories: list[FloatArray],
    config: ExploreConfig,
    seed: int,
) -> Route | None:
    """Search for a route into ``task.target`` from the start states of ``trajectories`` (the
    edge's own evaluation runs, whose states seed the archive). None when the budget runs out,
    or when the environment cannot start runs at given states or has no bounds."""
    if replays(factory) or factory.bounds is None or not trajectories:
        return None
    rng = np.random.default_rng(seed)
    archive = _archive(factory.bounds, config)
    _seed(archive, task, trajectories)
    if not archive.rep:
        return None
    steps = 0
    while steps < config.steps:
        picked = _choose(archive, task, config.batch, rng)
        found = _round(factory, task, archive, picked, config, rng)
        steps += config.batch * config.walk
        if found is not None:
            return Route(found, archive, steps)
    return None


def _round(
    factory: EdgeEnvFactory,
    task: EdgeTask,
    archive: Archive,
    picked: list[Cell],
    config: ExploreConfig,
    rng: np.random.Generator,
) -> FloatArray | None:
    """One batch of walks from the picked cells; the route into the target if one got there."""
    starts = np.array([archive.rep[c] for c in picked])
    n = len(picked)
    venv = factory.make(
        n,
        task=None,
        starts=starts,
        target=task.target_point,
        seed=int(rng.integers(2**31 - 1)),
        max_episode_steps=config.walk + 1,
    )
    try:
        venv.reset()
        walks = [factory.states(venv)]
        alive = np.ones(n, dtype=bool)
        act = _actions(venv.action_space, n, rng)
        origin = list(picked)
        seg_start = np.zeros(n, dtype=np.int64)
        for t in range(1, config.walk + 1):
            fresh = _actions(venv.action_space, n, rng)
            keep = rng.random(n) < config.persist
            act = np.where(keep.reshape(-1, *([1] * (act.ndim - 1))), act, fresh)
            venv.step(act)
            X = factory.states(venv)
            walks.append(X)
            alive &= task.safe.contains(X) | task.target.contains(X)
            archive.visit(X[alive])
            hit = alive & task.target.contains(X)
            if hit.any():
                j = int(np.flatnonzero(hit)[0])
                tail = np.array([w[j] for w in walks[int(seg_start[j]) :]])
                return np.concatenate([archive.route(origin[j]), tail[1:]])
            for j, c in zip(np.flatnonzero(alive).tolist(), archive.cells(X[alive]), strict=True):
                if c == origin[j]:
                    continue
                seg = np.array([w[j] for w in walks[int(seg_start[j]) :]])
                archive.add(c, X[j].copy(), origin[j], seg[1:] if len(seg) > 1 else seg)
                archive.moves.add((origin[j], c))
                origin[j], seg_start[j] = c, t
    finally:
        venv.close()
    return None


def shortcut(route: Route, task: EdgeTask) -> FloatArray:
    """The route's cells shortened over the archive's observed moves (Dijkstra on cell-centre
    distances), as representative states from the route's first cell to its last."""
    a = route.archive
    cells = a.cells(route.states)
    first, goal_state = cells[0], route.states[-1]
    graph: dict[Cell, list[Cell]] = {}
    for x, y in a.moves:
        graph.setdefault(x, []).append(y)
    # the route's own consecutive cells are moves too (the last one enters the target)
    for x, y in itertools.pairwise(cells):
        if x != y:
            graph.setdefault(x, []).append(y)
    goal = cells[-1]
    reps = dict(a.rep)
    reps.setdefault(goal, goal_state)
    for c in cells:
        reps.setdefault(c, route.states[cells.index(c)])
    best = {first: 0.0}
    back: dict[Cell, Cell] = {}
    heap = [(0.0, first)]
    while heap:
        d, x = heapq.heappop(heap)
        if x == goal:
            break
        if d > best.get(x, math.inf):
            continue
        for y in graph.get(x, []):
            nd = d + float(np.linalg.norm(reps[y] - reps[x]))
            if nd < best.get(y, math.inf):
                best[y], back[y] = nd, x
                heapq.heappush(heap, (nd, y))
    path = [goal]
    while path[-1] != first:
        path.append(back[path[-1]])
    out = np.array([reps[c] for c in reversed(path)])
    out[-1] = goal_state
    return out


def _sources(a: FloatArray, half: FloatArray) -> FloatArray:
    """``a`` and the corners of the box ``a ± half`` (a hop's runs start anywhere in it)."""
    dim = len(a)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=dim))) * half
    out: FloatArray = np.vstack([a[None, :], a + corners])
    return out


def _seen_by(sight: Sight, sources: FloatArray, b: FloatArray) -> int:
    """How many of ``sources`` see ``b`` in a straight line over explored space."""
    step = sight.step
    count = 0
    for src in sources:
        n = int(np.ceil(np.linalg.norm(b - src) / step)) + 1
        count += sight.explored(src + np.linspace(0.0, 1.0, n)[:, None] * (b - src))
    return count


def place_waypoints(
    route: Route,
    path: FloatArray,
    max_hop: int,
    half: FloatArray,
    starts: FloatArray | None = None,
) -> FloatArray:
    """Waypoints along ``path`` (a shortcut route of cell representatives). From each waypoint
    the next one is the farthest later path point, at most ``max_hop`` points on, that the
    whole box around it sees over explored space: a policy heading straight for the next
    waypoint is then not stopped by a wall it cannot see. The first hop starts from the edge's
    own start states (``starts``, default the route's first point), not from one point; where
    no point is seen from all sources, the farthest one seen from the most. A waypoint always
    lies outside the previous one's box, so no hop is empty. The path's last point (in the
    target) is not a waypoint. ``(k, dim)``, possibly empty."""
    out: list[FloatArray] = []
    i, m = 0, len(path) - 1
    sight = route.archive.sight()
    sources = path[:1] if starts is None or len(starts) == 0 else _spread(starts, 32)
    while True:
        ahead = [
            k
            for k in range(i + 1, min(m, i + max_hop) + 1)
            if k == m or np.any(np.abs(path[k] - path[i]) > half)
        ]
        if not ahead:
            break
        seen = [_seen_by(sight, sources, path[k]) for k in ahead]
        most = max(seen)
        j = next(k for k, c in zip(reversed(ahead), reversed(seen), strict=True) if c == most)
        if most == 0:
            j = ahead[0]
        if j >= m:
            break
        out.append(path[j])
        # runs of the next hop start in the free part of the waypoint's box only
        i, sources = j, np.array([p for p in _sources(path[j], half) if sight.explored(p[None])])
    return np.array(out, dtype=np.float64).reshape(len(out), path.shape[1])


def _spread(X: FloatArray, n: int) -> FloatArray:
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


def explore_refine(
    g: AbstractGraph,
    e: EdgeKey,
    trajectories: list[FloatArray],
    factory: EdgeEnvFactory,
    config: ExploreConfig,
    seed: int,
) -> Outcome:
    """RouteRefine for ``e``: explore for a route from the edge's own start states, shorten it,
    and place waypoints on it (:func:`refine.procedures.route_refine`)."""
    if getattr(factory, "bounds", None) is None or replays(factory):
        return CannotRefine(
            "route_refine", e, "the environment cannot start runs at given states within bounds"
        )
    task = EdgeTask.from_graph(g, e, factory.bounds, shaping="region")
    route = explore(factory, task, trajectories, config, seed)
    if route is None:
        return CannotRefine(
            "route_refine",
            e,
            f"exploration found no route into β({e[1]}) within β({e[0]}→{e[1]}) "
            f"in {config.steps} steps",
        )
    path = shortcut(route, task)
    half = route.archive.size * config.width
    starts = np.array([np.asarray(z, np.float64)[0] for z in trajectories])
    wps = place_waypoints(route, path, config.max_hop, half, starts)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    details = {
        "exploration_steps": route.steps,
        "cells": len(route.archive.rep),
        "route_length": round(length, 2),
        "waypoints": [[round(float(v), 3) for v in w] for w in wps],
    }
    return route_refine(g, e, wps, half, details)
