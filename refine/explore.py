"""Exploration for an edge that no run has traversed: find one route from its start states into
its target, so that waypoints can be placed along it (:func:`refine.routing.route_refine`).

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
from typing import Any

import numpy as np
from gymnasium import spaces

from envs.edge import EdgeEnvFactory, replays, stepped
from envs.types import FloatArray
from refine.funnel import Box, funnel
from refine.learn.task import EdgeTask
from refine.waypoints import FINE, Cell, Hops, Sight, plan, spread


@dataclass(frozen=True)
class ExploreConfig:
    """``steps``: the most environment steps one search may take; ``batch`` runs per round,
    each ``walk`` steps from its chosen cell; ``resolution`` cells per coordinate across the
    bounds; an action is kept for the next step with probability ``persist``. Waypoints are
    at most ``max_hop`` route cells apart, each a box ``width`` cells either side. Once a
    route is found, ``polish`` more rounds walk from its cells: the search stops at the first
    run into the target, so the route's last stretch is explored along that one run only,
    and sight needs the space around it. ``off_path``: how many explored cells off the route
    may be waypoints too (more is slower to place). ``funnel``: where the first waypoint is
    not in sight of every start state, branch the first waypoints (:mod:`refine.funnel`; it
    needs a learner with ``shaping = "region"``). ``branches``: up to this many parallel
    chains, one per group of start states that see a first waypoint (:mod:`refine.routing`;
    1: one chain), each group at least ``min_group`` of the start states. ``hop_horizon``: each
    hop's horizon in straight-run steps across its boxes (:mod:`refine.horizons`; 0: the
    environment's)."""

    steps: int = 1_000_000
    batch: int = 256
    walk: int = 24
    resolution: int = 64
    persist: float = 0.8
    max_hop: int = 32
    width: float = 1.0
    polish: int = 16
    off_path: int = 150
    funnel: bool = False
    branches: int = 1
    min_group: float = 0.1
    hop_horizon: float = 10.0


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
        idx = np.floor((X - self.lo) / self.fine).astype(np.int64)
        self.seen.update(map(tuple, idx.tolist()))  # a set: repeats need no np.unique first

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
            cells = list(dict.fromkeys(c for c in archive.cells(found) if c in archive.rep))
            for _ in range(config.polish):
                picked = [cells[int(k)] for k in rng.integers(len(cells), size=config.batch)]
                _round(factory, task, archive, picked, config, rng, stop=False)
                steps += config.batch * config.walk
            if config.branches > 1:  # groups are found by sight among the start states
                steps += _around_starts(factory, task, archive, trajectories, config, rng)
            return Route(found, archive, steps)
    return None


def _around_starts(
    factory: EdgeEnvFactory,
    task: EdgeTask,
    archive: Archive,
    trajectories: list[FloatArray],
    config: ExploreConfig,
    rng: np.random.Generator,
) -> int:
    """``polish`` more rounds of walks from the start states' cells: the search heads for the
    target, so space around starts far from it is explored along a few runs only, and sight
    between start states needs it. Returns the steps taken."""
    firsts = np.array([np.asarray(z, np.float64)[0] for z in trajectories])
    cells = list(dict.fromkeys(c for c in archive.cells(firsts) if c in archive.rep))
    for _ in range(config.polish):
        picked = [cells[int(k)] for k in rng.integers(len(cells), size=config.batch)]
        _round(factory, task, archive, picked, config, rng, stop=False)
    return config.polish * config.batch * config.walk


def _round(
    factory: EdgeEnvFactory,
    task: EdgeTask,
    archive: Archive,
    picked: list[Cell],
    config: ExploreConfig,
    rng: np.random.Generator,
    stop: bool = True,
) -> FloatArray | None:
    """One batch of walks from the picked cells; the route into the target if one got there
    (unless ``stop`` is false: then the walks only explore, into the target too)."""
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
            out = venv.step(act)
            X, over = stepped(factory, venv, out[2], out[3])
            walks.append(X)
            alive &= task.safe.contains(X) | task.target.contains(X)
            archive.visit(X[alive])
            hit = alive & task.target.contains(X)
            if stop and hit.any():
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
            alive &= ~over  # the environment ended the walk: it goes on from a reset
    finally:
        venv.close()
    return None


def _moves(route: Route) -> tuple[dict[Cell, list[Cell]], dict[Cell, FloatArray], Cell]:
    """The archive's observed moves with the route's own (the last one enters the target), a
    representative state per cell (the target cell's is the route's last state), the target
    cell."""
    a = route.archive
    cells = a.cells(route.states)
    graph: dict[Cell, list[Cell]] = {}
    for x, y in a.moves:
        graph.setdefault(x, []).append(y)
    for x, y in itertools.pairwise(cells):
        if x != y:
            graph.setdefault(x, []).append(y)
    reps = dict(a.rep)
    for c, x in zip(cells, route.states, strict=True):
        reps.setdefault(c, x)
    reps[cells[-1]] = route.states[-1]
    return graph, reps, cells[-1]


def _dijkstra(
    graph: dict[Cell, list[Cell]], reps: dict[Cell, FloatArray], root: Cell, stop: Cell | None
) -> dict[Cell, Cell]:
    """Shortest paths from ``root`` on cell-centre distances: each reached cell's predecessor."""
    best = {root: 0.0}
    back: dict[Cell, Cell] = {}
    heap = [(0.0, root)]
    while heap:
        d, x = heapq.heappop(heap)
        if x == stop:
            break
        if d > best.get(x, math.inf):
            continue
        for y in graph.get(x, []):
            nd = d + float(np.linalg.norm(reps[y] - reps[x]))
            if nd < best.get(y, math.inf):
                best[y], back[y] = nd, x
                heapq.heappush(heap, (nd, y))
    return back


def shortcut(route: Route, task: EdgeTask) -> FloatArray:
    """The route's cells shortened over the archive's observed moves (Dijkstra on cell-centre
    distances), as representative states from the route's first cell to its last."""
    graph, reps, goal = _moves(route)
    first = route.archive.cell(route.states[0])
    back = _dijkstra(graph, reps, first, goal)
    path = [goal]
    while path[-1] != first:
        path.append(back[path[-1]])
    return np.array([reps[c] for c in reversed(path)])


def routes_from(route: Route, starts: FloatArray) -> list[FloatArray | None]:
    """For each start state, the shortest way over the archive's moves from its cell into the
    target (one tree: ways that meet go on together), as ``[start, representatives...,
    route's last state]``; None where the start's cell has no way there."""
    graph, reps, goal = _moves(route)
    rev: dict[Cell, list[Cell]] = {}
    for x, ys in graph.items():
        for y in ys:
            rev.setdefault(y, []).append(x)
    toward = _dijkstra(rev, reps, goal, None)
    out: list[FloatArray | None] = []
    for s in np.asarray(starts, np.float64):
        c = route.archive.cell(s)
        if c != goal and c not in toward:
            out.append(None)
            continue
        way = [c]
        while way[-1] != goal:
            way.append(toward[way[-1]])
        out.append(np.array([s, *(reps[x] for x in way[1:])]))
    return out


def place_waypoints(
    route: Route,
    path: FloatArray,
    max_hop: int,
    half: FloatArray,
    starts: FloatArray | None = None,
    task: EdgeTask | None = None,
    off_path: int = 0,
) -> Hops:
    """Waypoint boxes along ``path`` (a shortcut route of cell representatives) such that every
    state a hop can start from sees the hop's target point in a straight line over explored
    space, so a policy heading straight for it is not stopped by a wall it cannot see
    (:func:`refine.waypoints.plan`). The first hop starts from the edge's own start states
    (``starts``, at most 32 of them spread out; default the route's first point), a later hop
    from the free part of the previous box. The path's last point (in the target) is not a
    waypoint; the last hop needs sight only up to ``task``'s target, which its runs never
    explore (they end on entering it). Up to ``off_path`` waypoint candidates lie off the path,
    at explored cells near the start states or near the path."""
    sources = path[:1] if starts is None or len(starts) == 0 else spread(starts, 32)
    goal = None if task is None else task.target.contains
    extra = near_cells(route, sources, path, off_path)
    return plan(route.archive.sight(), path, max_hop, half, sources, goal, extra)


def near_cells(route: Route, sources: FloatArray, path: FloatArray, n: int) -> FloatArray:
    """Explored cells' representatives off the path that could be waypoints: within the
    bounding box of ``sources`` (one cell wider on every side: a first waypoint the start
    states share) or within a cell of a path point (e.g. on a door's axis in front of it); at
    most ``n`` of them, spread out."""
    if n <= 0:
        return np.zeros((0, path.shape[1]))
    reps = np.array(list(route.archive.rep.values()))
    size = route.archive.size
    lo, hi = sources.min(axis=0) - size, sources.max(axis=0) + size
    by_starts = np.all((reps >= lo) & (reps <= hi), axis=1)
    by_path = np.zeros(len(reps), dtype=bool)
    for chunk in np.array_split(np.arange(len(reps)), max(1, len(reps) // 512)):
        gap = np.abs(reps[chunk, None, :] - path[None, :, :]) <= size
        by_path[chunk] = np.any(np.all(gap, axis=2), axis=1)
    out = reps[by_starts | by_path]
    return spread(out, n) if len(out) else out


def waypoint_boxes(
    route: Route, task: EdgeTask, starts: FloatArray, config: ExploreConfig
) -> tuple[list[list[Box]], dict[str, Any]]:
    """The waypoints of a found route, each a list of boxes (centre, half-width), and what
    placed them: one box per waypoint (:func:`place_waypoints`), or with ``config.funnel`` a
    funnel of branches where the first waypoint is not in sight of every start state."""
    path = shortcut(route, task)
    half = route.archive.size * config.width
    hops = place_waypoints(route, path, config.max_hop, half, starts, task, config.off_path)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    details: dict[str, Any] = {
        "exploration_steps": route.steps,
        "cells": len(route.archive.rep),
        "route_length": round(length, 2),
        "waypoints": [[round(float(v), 3) for v in w] for w in hops.points],
        "half_widths": [[round(float(v), 3) for v in w] for w in hops.half],
        "hop_sight": list(hops.seen),
        "entry": [float(v) for v in path[-1]],
        "hop_room": list(hops.roomy),
    }
    boxes = [[(p, h)] for p, h in zip(hops.points, hops.half, strict=True)]
    if config.funnel and hops.seen and hops.seen[0] < 1.0:
        ways = [w for w in routes_from(route, spread(starts, 32)) if w is not None]
        main = routes_from(route, route.states[:1])[0]
        goal = task.target.contains
        sight = route.archive.sight()
        f = None if main is None else funnel(sight, main, ways, config.max_hop, half, goal)
        if f is not None:
            boxes = f.boxes
            details["funnel"] = {
                "branches": f.branches,
                "depth": f.depth,
                "covered": f.covered,
                "pieces": [len(b) for b in f.boxes],
                "trunk_sight": list(f.trunk.seen),
            }
    return boxes, details
