"""RouteRefine's candidate (:func:`explore_refine`): explore for a route, then place one chain
of waypoints on it (:mod:`refine.explore`) or, for an edge whose start states no single first
waypoint is in sight of (a source spanning several rooms), one chain per group of them.

``ζ ⊨ G`` lets each run follow its own path, so the chains run side by side, ``u → b1.1 → … →
v`` and ``u → b2.1 → … → v``, every waypoint unmapped: each chain is a macro-edge of ``u → v``
and the witness conditions of docs/DESIGN.md §5 already cover it (``route_refine_sound`` in
``proofs/Procedures.v``, once per chain). Which chain a run takes is the path policy's choice,
not the spec's: a :class:`~refine.learn.plan.Switch` at ``u`` sends each run along the chain
whose group has the start state nearest to its own, and each chain's first hop is trained from
its own group's states only.

The groups are made greedily from up to 32 spread-out start states: of the states not yet
served, the one most of the others see in a straight line (the middle of a room, say) gets a
chain, planned for the states that see it (:func:`refine.waypoints.plan`, along its way into
the target over a search of their own); the states that see the chain's first waypoint form
its group, and the rest go on to
the next chain, up to ``ExploreConfig.branches`` chains. A group smaller than
``ExploreConfig.min_group`` of the states gets no chain of its own; its states, and those left
over, take the chain of the nearest group's anchors.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from envs.edge import EdgeEnvFactory, replays
from envs.types import FloatArray
from refine.explore import ExploreConfig, Route, explore, near_cells, routes_from, waypoint_boxes
from refine.funnel import Box
from refine.horizons import hop_horizons, run_speed
from refine.learn.plan import Switch
from refine.learn.task import EdgeTask
from refine.procedures import Candidate, CannotRefine, Outcome
from refine.waypoints import Hops, Sight, plan, seen_many, spread
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Polytope, Region

#: a group's start states (its anchors), its chain's waypoints and where its route enters the
#: target (a box: the entry waypoint)
Group = tuple[FloatArray, Hops, Box | None]


def explore_refine(
    g: AbstractGraph,
    e: EdgeKey,
    trajectories: list[FloatArray],
    factory: EdgeEnvFactory,
    config: ExploreConfig,
    seed: int,
    starts: FloatArray | None = None,
) -> Outcome:
    """RouteRefine for ``e``: explore for a route from the start states of ``trajectories``,
    shorten it and place waypoints on it (:func:`refine.routing.route_refine`); with
    ``config.branches`` above 1 and start states (``starts``, default the trajectories')
    that no single first waypoint is in sight of, one chain per group (:func:`branch_refine`)."""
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
    if starts is None:
        starts = np.array([np.asarray(z, np.float64)[0] for z in trajectories])
    boxes, details = waypoint_boxes(route, task, starts, config)
    out: Outcome | None = None
    if config.branches > 1 and details["hop_sight"] and details["hop_sight"][0] < 1.0:
        groups = branch_groups(factory, task, route, starts, config, seed)
        if len(groups) > 1:
            out = branch_refine(g, e, groups, details)
    if out is None:
        entry = (np.asarray(details["entry"], np.float64), route.archive.size * config.width)
        out = route_refine_boxes(g, e, boxes, details, entry)
    speed = run_speed([*trajectories, route.states])
    if not isinstance(out, Candidate) or config.hop_horizon <= 0 or speed is None:
        return out
    rows = hop_horizons(out.graph, out.train, speed, config.hop_horizon, factory.horizon)
    return dataclasses.replace(out, details={**out.details, "horizons": rows})


def _sees(sight: Sight, sources: FloatArray, hops: Hops) -> np.ndarray:
    """Which of ``sources`` see the first waypoint of ``hops`` over explored space."""
    t, h = hops.points[:1], hops.half[:1]
    return np.array([seen_many(sight, s[None], t, h)[0][0] > 0 for s in sources], dtype=bool)


def _medoid(sight: Sight, left: FloatArray) -> tuple[int, np.ndarray]:
    """The state of ``left`` that most of the others see in a straight line, and which see
    it: the middle of the largest group that is in sight of itself (a room, say)."""
    see = np.array([seen_many(sight, s[None], left)[0] > 0 for s in left])
    see |= np.eye(len(left), dtype=bool)
    j = int(np.argmax(see.sum(axis=0)))
    return j, see[:, j]


def branch_groups(
    factory: EdgeEnvFactory,
    task: EdgeTask,
    route: Route,
    starts: FloatArray,
    config: ExploreConfig,
    seed: int,
) -> list[Group]:
    """The groups of start states (anchors) and each group's chain of waypoints; one group
    when a single chain serves them all. ``route`` (explored from every start state) finds
    each group's middle; each group's chain is placed on a search of its own, from the states
    that see its middle (a route from elsewhere leaves the space around them unexplored)."""
    goal = task.target.contains
    middles = route.archive.sight()  # one sight object: its dense grid is built once
    left = spread(starts, 32)
    n = len(left)
    groups: list[Group] = []
    for k in range(2 * max(1, config.branches)):  # a bound: most rounds make a group
        if not len(left) or len(groups) >= max(1, config.branches):
            break
        j, near = _medoid(middles, left)
        own = explore(factory, task, [s[None] for s in left[near]], config, seed + k + 1)
        way = None if own is None else routes_from(own, left[j : j + 1])[0]
        if own is None or way is None:  # no route from it: it takes the nearest group's
            left = np.delete(left, j, axis=0)
            continue
        extra = near_cells(own, left[near], way, config.off_path)
        sight, half = own.archive.sight(), own.archive.size * config.width
        hops = plan(sight, way, config.max_hop, half, left[near], goal, extra)
        if len(hops) == 0:
            break
        mine = _sees(sight, left, hops)
        mine[j] = True
        # a chain costs as much to learn as any other: too few states for one take the
        # nearest group's chain instead
        if mine.sum() >= config.min_group * n or not groups:
            groups.append((left[mine], hops, (way[-1], half)))
        left = left[~mine]
    return groups


def grid(x: np.ndarray) -> list[Fraction]:
    """Coordinates on a 1/1000 grid: short rationals for z3 (docs/DESIGN.md §3)."""
    return [Fraction(round(float(v) * 1000), 1000) for v in x]


def route_refine(
    g: AbstractGraph,
    e: EdgeKey,
    waypoints: np.ndarray,
    half_width: np.ndarray,
    details: dict[str, Any] | None = None,
) -> Outcome:
    """A chain of waypoints ``u → w1 → … → wk → u'`` (AddRefine applied ``k`` times): each
    ``β(wi) = β(e) ∩ box(waypoint i ± half_width)`` (one half-width for all, or one row per
    waypoint), every new edge with safe set ``β(e)``, every ``wi`` unmapped; ``e`` itself is
    removed. For an edge no run has traversed, the waypoints come from an explored route
    (:mod:`refine.explore`), not from the rollouts."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, g.dim)
    halves = np.broadcast_to(np.asarray(half_width, dtype=np.float64), pts.shape)
    boxes = [[(c, r)] for c, r in zip(pts, halves, strict=True)]
    return route_refine_boxes(g, e, boxes, details)


def route_refine_boxes(
    g: AbstractGraph,
    e: EdgeKey,
    boxes: Sequence[Sequence[tuple[np.ndarray, np.ndarray]]],
    details: dict[str, Any] | None = None,
    entry: Box | None = None,
) -> Outcome:
    """RouteRefine with each waypoint a union of boxes (centre, half-width): ``β(wi) = β(e) ∩
    (box_1 ∪ … ∪ box_n)``; ``entry``, a box where the route enters ``β(u')``, adds a last
    waypoint ``β(e) ∩ β(u') ∩ box`` (:func:`chain`). ``route_refine_sound`` takes any region
    per waypoint."""
    u, v = e
    if len(boxes) == 0:
        return CannotRefine("route_refine", e, "the explored route needs no waypoint")
    graph, h, (chain,) = _chains(g, e, [(boxes, f"{u}~{v}.", entry)])
    new = tuple(itertools.pairwise(chain))
    unions = sum(len(p) > 1 for p in boxes)
    return Candidate(
        "route_refine",
        e,
        graph,
        h,
        new,
        new,
        f"{len(boxes)} waypoints along an explored route from {u} to {v}"
        + (f" ({unions} of them unions of boxes)" if unions else ""),
        dict(details or {}),
    )


def _chains(
    g: AbstractGraph, e: EdgeKey, specs: Sequence[tuple[Sequence[Sequence[Box]], str, Box | None]]
) -> tuple[AbstractGraph, dict[str, str | None], list[tuple[str, ...]]]:
    """``g`` with ``e`` replaced by one chain ``u → … → u'`` per (boxes, name prefix, entry),
    every new edge with safe set ``β(e)``; the witness (every waypoint unmapped) and the
    chains."""
    u, v = e
    safe, V = g.edges[e], dict(g.vertices)
    E = {k: r for k, r in g.edges.items() if k != e}
    h: dict[str, str | None] = {x: x for x in g.vertices}
    chains: list[tuple[str, ...]] = []
    for boxes, prefix, entry in specs:
        chain = (u, *_chain(g, e, V, boxes, prefix, entry), v)
        h.update({w: None for w in chain[1:-1]})
        E.update({k: safe for k in itertools.pairwise(chain)})
        chains.append(chain)
    return g.replace(vertices=V, edges=E), h, chains


def _chain(
    g: AbstractGraph,
    e: EdgeKey,
    V: dict[str, Region],
    boxes: Sequence[Sequence[Box]],
    prefix: str,
    entry: Box | None,
) -> list[str]:
    """Add a chain's waypoints to ``V`` (fresh names ``prefix1``, ...) and return them. The
    entry waypoint, inside the target, is where the last hop aims: at the target region's
    centre it would aim at whatever lies there (a wall between the rooms of a region of four),
    and a run that reaches the entry waypoint has reached the target too."""
    safe, out = g.edges[e], []
    for i, pieces in enumerate(boxes):
        w = g.replace(vertices=V).fresh_name(f"{prefix}{i + 1}")
        polys = [Polytope.box(grid(c - r), grid(c + r)) for c, r in pieces]
        V[w] = Region(g.dim, tuple(p.intersect(b) for b in polys for p in safe.pieces))
        out.append(w)
    if entry is not None:
        box = Region(g.dim, (Polytope.box(grid(entry[0] - entry[1]), grid(entry[0] + entry[1])),))
        inside = safe.intersect(g.vertices[e[1]]).intersect(box)
        # a sliver along the target's border would be a target no run can hit
        if inside.pieces and inside.chebyshev()[1] >= 0.25 * float(np.min(entry[1])):
            w = g.replace(vertices=V).fresh_name(f"{prefix}in")
            V[w] = inside
            out.append(w)
    return out


def branch_refine(
    g: AbstractGraph, e: EdgeKey, groups: list[Group], details: dict[str, Any]
) -> Outcome:
    """The candidate with one chain per group, every new edge with safe set ``β(e)``, ``e``
    removed; its switch (in ``details["switch"]``) routes each run by its start."""
    u, v = e
    if len(groups) < 2:
        return CannotRefine("route_refine", e, "one chain serves every start state")
    specs = [
        (
            [[(c, r)] for c, r in zip(hops.points, hops.half, strict=True)],
            f"{u}~{v}.b{b + 1}.",
            entry,
        )
        for b, (_, hops, entry) in enumerate(groups)
    ]
    graph, h, chains = _chains(g, e, specs)
    switch = Switch(u, tuple(chains), tuple(a for a, _, _ in groups))
    new = tuple(k for c in chains for k in itertools.pairwise(c))
    info = {
        **details,
        "switch": switch.to_json(),
        "branches": [
            {"anchors": len(a), "waypoints": len(hops), "hop_sight": list(hops.seen)}
            for a, hops, _ in groups
        ],
    }
    sizes = ", ".join(str(len(c) - 2) for c in chains)
    return Candidate(
        "route_refine",
        e,
        graph,
        h,
        new,
        new,
        f"{len(chains)} chains of waypoints ({sizes}) along explored routes from {u} to {v}, "
        "one per group of start states",
        info,
    )
