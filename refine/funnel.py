"""A funnel of waypoints for an edge whose start states lie where no single waypoint is in
sight of them all (a source region that spans several rooms): RouteRefine's first waypoints
become unions of boxes, one branch per group of start states, that meet in one box and go on
as one chain (:func:`refine.explore.explore_refine`).

The path policy follows one vertex path, so every start state must pass the same waypoints;
they may differ in how far they are from the meeting box. Waypoint ``k`` is the union of the
``k``-th box of every branch, and a branch that has reached the meeting box stays in it: the
meeting box is a piece of every later waypoint of the funnel, and a run that starts inside its
target has reached it. So a start state one hop from the meeting box and one three hops away
both follow ``u → w1 → w2 → w3 → …``, each hop of each branch in straight-line sight (the
branches are placed by :func:`refine.waypoints.plan`).

A waypoint's region is any subset of β(e) for RouteRefine's soundness (``route_refine_sound``
in ``proofs/Procedures.v`` takes one region per waypoint), so the funnel needs no new proof.
Its hops need a learner whose reward measures progress to the nearest piece of the target
(``shaping = "region"``): to the centre of one piece, the other branches are pulled away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.types import FloatArray
from refine.waypoints import Goal, Hops, Sight, box_sources, plan, seen_many

Box = tuple[FloatArray, FloatArray]


@dataclass(frozen=True)
class Funnel:
    """Per waypoint, its boxes (centre, half-width); ``branches`` distinct ways in, ``depth``
    waypoints up to the meeting box, ``covered`` the share of start states whose branch sees
    every hop (the rest sees at least part of it)."""

    boxes: list[list[Box]]
    branches: int
    depth: int
    covered: float
    trunk: Hops


def _meeting(main: FloatArray, ways: list[FloatArray]) -> int:
    """The first point of ``main`` past its start that every way passes (at most the last but
    one: the meeting box is a waypoint)."""
    passed = [{tuple(p) for p in w} for w in ways]
    for j in range(1, len(main) - 1):
        if all(tuple(main[j]) in s for s in passed):
            return j
    return len(main) - 2


def _branch(
    sight: Sight, way: FloatArray, meet: FloatArray, hm: FloatArray, max_hop: int, half: FloatArray
) -> tuple[list[Box], bool]:
    """The boxes from ``way[0]`` to the meeting box (included), and whether every hop is seen."""
    k = next(i for i, p in enumerate(way) if np.array_equal(p, meet))
    if k == 0:
        return [(meet, hm)], True
    inside: Goal = lambda X: np.all(np.abs(X - meet) <= hm, axis=1)  # noqa: E731
    hops = plan(sight, way[: k + 1], max_hop, half, way[:1], inside)
    boxes = [(p, h) for p, h in zip(hops.points, hops.half, strict=True)]
    return [*boxes, (meet, hm)], min(hops.seen) >= 1.0


def _join(sight: Sight, start: FloatArray, branches: list[list[Box]]) -> list[Box] | None:
    """The longest rest of a branch whose box ``start`` sees with room to spare, if any (the
    start then keeps pace with the branch)."""
    best: list[Box] | None = None
    for b in branches:
        centres = np.array([c for c, _ in b])
        _, spare = seen_many(sight, start[None], centres, np.array([h for _, h in b]))
        for i in np.flatnonzero(spare > 0).tolist():
            if best is None or len(b) - i > len(best):
                best = b[i:]
    return best


def funnel(
    sight: Sight,
    main: FloatArray,
    ways: list[FloatArray],
    max_hop: int,
    half: FloatArray,
    goal: Goal | None,
) -> Funnel | None:
    """The funnel from the start states of ``ways`` (each start's way into the target, one
    tree) into ``main`` (the route's own way), then on along ``main`` to its last point. None
    when ``main`` is too short to have a meeting box."""
    if len(main) < 3 or not ways:
        return None
    j = _meeting(main, ways)
    meet, hm = main[j], np.asarray(half, np.float64)
    branches: dict[tuple[float, ...], list[Box]] = {}
    seen_all = 0
    # the longest ways first: a start that sees a box of an earlier branch with room to spare
    # joins it there, so a room's start states share one branch
    for w in sorted(ways, key=len, reverse=True):
        if not any(np.array_equal(p, meet) for p in w):
            continue
        boxes = _join(sight, w[0], list(branches.values()))
        ok = boxes is not None
        if boxes is None:
            boxes, ok = _branch(sight, w, meet, hm, max_hop, half)
        seen_all += ok
        key = tuple(np.round(np.concatenate([np.concatenate(b) for b in boxes]), 3).tolist())
        branches[key] = boxes
    if not branches:
        return None
    depth = max(len(b) for b in branches.values())
    stages: list[list[Box]] = []
    for k in range(depth):
        pieces: dict[tuple[float, ...], Box] = {}
        for b in branches.values():
            c, h = b[min(k, len(b) - 1)]
            pieces.setdefault(tuple(np.round(np.concatenate([c, h]), 3).tolist()), (c, h))
        stages.append(list(pieces.values()))
    trunk = plan(sight, main[j:], max_hop, half, box_sources(sight, meet, hm), goal)
    stages += [[(p, h)] for p, h in zip(trunk.points, trunk.half, strict=True)]
    return Funnel(stages, len(branches), depth, round(seen_all / len(ways), 3), trunk)
