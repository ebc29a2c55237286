"""PastRefine where the edge's own runs give it nothing to keep: every run of ``u → v`` failed,
and exploration from their starts found no way into β(v) (they all start in a trap, say: the
edge into ``u`` brings every run to the part of β(u) from which β(v) cannot be reached).

States drawn uniformly in β(u) are explored from instead. The states of β(u) on a route found
from them are starts from which β(v) is reachable (the rest of the route reaches it within
β(u → v)); the edge's own starts are ones from which it was not. PastRefine's hyperplane between
the two keeps the reachable side of β(u), and the edges into ``u`` are trained to it. The
candidate is PastRefine's own construction (a subset of β(u), the same obligations and proof
instance); only the evidence that places its hyperplane is explored rather than rolled out.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.edge import EdgeEnvFactory, replays
from refine.explore import ExploreConfig, explore
from refine.learn.rollouts import EdgeRollouts
from refine.learn.task import EdgeTask
from refine.procedures import Candidate, CannotRefine, Outcome, Params, Rollouts, past_refine
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey


def probed_past_refine(
    g: AbstractGraph,
    e: EdgeKey,
    ro: Rollouts,
    factory: EdgeEnvFactory,
    config: ExploreConfig,
    seed: int,
    params: Params,
) -> Outcome:
    """PastRefine on ``e`` with the reachable starts found by exploring from β(u)."""
    u, v = e
    if u == g.source:  # PastRefine never restricts the environment's initial distribution
        return CannotRefine("past_refine", e, f"{u} is the source; its starts are the env's")
    if np.asarray(ro.success, dtype=bool).any():
        return CannotRefine("past_refine", e, "probing is for an edge no run succeeded on")
    bounds = getattr(factory, "bounds", None)
    if bounds is None or replays(factory):
        return CannotRefine(
            "past_refine", e, "the environment cannot start runs at given states within bounds"
        )
    rng = np.random.default_rng(seed)
    task = EdgeTask.from_graph(g, e, bounds, shaping="region")
    try:
        drawn = g.vertices[u].sample(len(ro.trajectories), rng)
        startable = getattr(factory, "startable", None)  # e.g. not in a wall
        drawn = drawn[startable(drawn)] if startable is not None else drawn
        route = explore(factory, task, [x[None, :] for x in drawn], config, seed)
    except AutoSpecError as exc:  # a region it cannot draw from, a state it cannot start at
        return CannotRefine("past_refine", e, f"cannot explore from states of β({u}): {exc}")
    if route is None:
        return CannotRefine(
            "past_refine", e, f"no route into β({v}) from states drawn in β({u}) either"
        )
    good = route.states[g.vertices[u].contains(route.states)]
    if len(good) == 0:
        return CannotRefine("past_refine", e, f"the route found leaves β({u}) at once")
    bad = [np.asarray(t)[:1] for t in ro.trajectories]
    ok = np.array([True] * len(good) + [False] * len(bad))
    none = np.full(len(ok), -1, dtype=np.int64)  # start states labelled, no runs behind them
    trajs = tuple([x[None, :] for x in good] + bad)
    evidence = EdgeRollouts(e, trajs, ok, np.zeros(len(ok), bool), none, none, 0)
    out = past_refine(g, e, evidence, params)
    if not isinstance(out, Candidate):
        return out
    why = (
        f"; no run of {u} -> {v} succeeded, so the side kept is the one where exploration from "
        f"states drawn in β({u}) reached β({v}) ({len(good)} route states), away from the "
        f"{len(bad)} starts"
    )
    details = {**out.details, "evidence": "explored", "route_states": len(good)}
    return dataclasses.replace(out, description=out.description + why, details=details)
