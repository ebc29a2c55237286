"""RouteRefine: exploration finds a route where no run succeeded, the waypoints along it give a
candidate that passes verification, and environments that cannot restore a state are refused."""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.adapters import edge_env_factory
from envs.gym_replay import GymReplayFactory
from envs.scenarios import spec_for
from refine.explore import ExploreConfig, explore, place_waypoints, shortcut
from refine.learn import EdgeTask
from refine.procedures import Candidate, CannotRefine
from refine.routing import explore_refine
from refine.waypoints import seen_by
from verify import decide_subset
from verify.witness import verify_step

SMALL = ExploreConfig(steps=400_000, batch=128, off_path=20)


def _add9() -> tuple:
    spec = spec_for("add9")
    g = spec.compile()
    f = edge_env_factory("add9")
    (e,) = [k for k in g.edges if k[1] == "GOAL"]
    starts = f.initial_states(np.random.default_rng(0), 16)
    return g, f, e, [s[None] for s in starts]


def test_exploration_finds_a_route_through_the_staircase() -> None:
    g, f, e, trajs = _add9()
    task = EdgeTask.from_graph(g, e, f.bounds, shaping="region")
    route = explore(f, task, trajs, SMALL, seed=0)
    assert route is not None and route.steps <= SMALL.steps
    assert task.target.contains(route.states[-1:])[0]
    assert task.safe.contains(route.states[:-1]).all()
    path = shortcut(route, task)
    assert len(path) <= len(route.states) and task.target.contains(path[-1:])[0]
    starts = np.array([z[0] for z in trajs])
    wps = place_waypoints(route, path, SMALL.max_hop, route.archive.size * SMALL.width, starts)
    # the staircase turns at every door: a straight line cannot go from START to GOAL
    assert len(wps) >= 2
    # the first hop starts anywhere in START: every start state sees the first waypoint
    assert seen_by(route.archive.sight(), starts, wps.points[0]) == len(starts)
    assert wps.half.shape == wps.points.shape and len(wps.seen) == len(wps) + 1
    again = explore(f, task, trajs, SMALL, seed=0)
    assert again is not None and np.array_equal(again.states, route.states)  # seeded


def test_the_waypoint_chain_is_verified_and_sound() -> None:
    g, f, e, trajs = _add9()
    out = explore_refine(g, e, trajs, f, SMALL, seed=1)
    assert isinstance(out, Candidate) and out.procedure == "route_refine"
    k = len(out.details["waypoints"])
    # k waypoints and the entry waypoint, inside the target where the route enters it
    assert len(out.train) == len(out.route) == k + 2 and e not in out.graph.edges
    entry = out.route[-1][0]
    assert entry.endswith(".in")
    inside = decide_subset(out.graph.vertices[entry], g.vertices[e[1]])
    assert inside.verdict == "subset"
    assert out.route[0][0] == e[0] and out.route[-1][1] == e[1]
    assert all(out.witness[w] is None for w in out.graph.vertices if w not in g.vertices)
    report = verify_step(g, out.graph, out.witness)
    assert report.ok, report.failure
    for w in out.graph.vertices:
        if w not in g.vertices:  # every waypoint lies in the weak edge's safe set
            assert decide_subset(out.graph.vertices[w], g.edges[e]).verdict == "subset"


def test_a_factory_that_cannot_restore_states_is_refused() -> None:
    import gymnasium as gym

    g, _, e, trajs = _add9()
    replay = GymReplayFactory(
        lambda: gym.make("MountainCarContinuous-v0"),
        lambda o: np.asarray(o, np.float64),
        2,
        10,
        (np.zeros(2), np.full(2, 28.0)),
    )
    out = explore_refine(g, e, trajs, replay, SMALL, seed=0)
    assert isinstance(out, CannotRefine) and "cannot start runs" in out.reason


def test_branches_give_one_verified_chain_per_group_of_start_states() -> None:
    """A source of two rooms with a room between them: no first waypoint is in sight of
    both, so each room's start states get their own chain, and the witness still holds."""
    from refine.learn.plan import candidate_switch
    from spectrl.graph import AbstractGraph
    from spectrl.regions import Region
    from verify.witness import verify_step

    src = Region(2, Region.box([1, 1], [7, 7]).pieces + Region.box([21, 1], [27, 7]).pieces)
    V = {"S": src, "T": Region.box([11, 21], [17, 27])}
    g = AbstractGraph(2, V, {("S", "T"): Region.universe(2)}, "S", frozenset({"T"}))
    f = edge_env_factory("dirl9", initial=src)
    starts = f.initial_states(np.random.default_rng(0), 24)
    cfg = dataclasses.replace(SMALL, branches=3)
    out = explore_refine(g, ("S", "T"), [s[None] for s in starts], f, cfg, seed=0)
    assert isinstance(out, Candidate), out
    (sw,) = candidate_switch(out)
    assert sw.at == "S" and len(sw.chains) == 2 and sw.holds(out.graph)
    # a group per room: the anchors of each chain lie in one room
    rooms = {frozenset((a[:, 0] > 14).tolist()) for a in sw.anchors}
    assert rooms == {frozenset({True}), frozenset({False})}
    assert all(c[0] == "S" and c[-1] == "T" and len(c) >= 3 for c in sw.chains)
    assert set(out.train) == sw.edges and ("S", "T") not in out.graph.edges
    assert all(out.witness[v] is None for c in sw.chains for v in c[1:-1])
    # each chain's anchors are start states, every anchor in one group only
    anchors = np.vstack(sw.anchors)
    assert len(np.unique(anchors, axis=0)) == len(anchors) and src.contains(anchors).all()
    assert verify_step(g, out.graph, out.witness, 20_000).ok
    # one chain only (the default) where branching is off
    one = explore_refine(g, ("S", "T"), [s[None] for s in starts], f, SMALL, seed=0)
    assert isinstance(one, Candidate) and candidate_switch(one) == []


def test_a_pool_in_a_trap_is_cut_off_by_pastrefine_on_explored_starts() -> None:
    """past9 with every run of MID -> GOAL starting in the trap room (1, 1): no run succeeds
    and no route leaves it, so PastRefine keeps the side of MID where exploration from states
    drawn in MID reached GOAL; the step is verified like any PastRefine."""
    from refine.learn.rollouts import EdgeRollouts
    from refine.probe import probed_past_refine
    from refine.procedures import Params

    g, f = spec_for("past9").compile(), edge_env_factory("past9")
    e = ("MID", "GOAL")
    rng = np.random.default_rng(0)
    trap = np.column_stack([rng.uniform(11, 17, 32), rng.uniform(11, 17, 32)])
    none = np.full(32, -1)
    ro = EdgeRollouts(
        e, tuple(s[None] for s in trap), np.zeros(32, bool), ~none.astype(bool), none, none, 100
    )
    route_first = explore_refine(g, e, list(ro.trajectories), f, SMALL, seed=0)
    assert isinstance(route_first, CannotRefine), "no route out of the trap"
    out = probed_past_refine(g, e, ro, f, SMALL, 0, Params())
    assert isinstance(out, Candidate) and out.procedure == "past_refine", out
    kept = out.graph.vertices["MID*"]
    assert not kept.contains(trap).any() and kept.contains(np.array([[4.0, 14.0]]))[0]
    assert out.details["evidence"] == "explored" and "no run of MID -> GOAL" in out.description
    assert verify_step(g, out.graph, out.witness).ok
    assert isinstance(
        probed_past_refine(g, ("START", "MID"), ro, f, SMALL, 0, Params()), CannotRefine
    ), "the source's starts are the environment's"
