"""Path policies: edge policies run in sequence along a path of the abstract graph, switching
when each target is reached, and their end-to-end success measured with the monitor."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from envs.edge import EdgeEnvFactory, stepped
from envs.types import BoolArray, FloatArray, IntArray
from refine.learn.plan import Plan, Route, Successor
from refine.learn.rollouts import BatchPolicy
from refine.learn.seeding import seeded
from refine.learn.stats import wilson_interval
from refine.learn.unstick import Unstick, unsticker
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey, satisfies_all
from spectrl.pathfollow import PathFollower


@dataclass(frozen=True, eq=False)
class PathRollouts:
    """End-to-end runs of a path policy from the initial states. ``satisfied`` is the monitor's
    verdict ``ζ ⊨ G`` on each full trajectory; ``completed`` says whether the path policy itself
    reached the last vertex of its path."""

    path: tuple[str, ...]
    trajectories: tuple[FloatArray, ...]
    satisfied: BoolArray
    completed: BoolArray
    edges: tuple[EdgeKey, ...] = ()
    segment: IntArray | None = None  # the index in ``edges`` each run ended on (len: done)
    timed_out: BoolArray | None = None
    entered: BoolArray | None = None  # (edge, run): the run was on the edge at some step
    arrivals: FloatArray | None = None  # (edge, run, dim): the state it got on the edge (NaN)

    @property
    def n(self) -> int:
        return len(self.trajectories)

    @property
    def p_hat(self) -> float:
        return float(self.satisfied.mean()) if self.n else 0.0

    def ci95(self) -> tuple[float, float]:
        return wilson_interval(int(self.satisfied.sum()), self.n)

    def failures_by_edge(self) -> dict[EdgeKey, tuple[int, int, int]]:
        """For each edge the runs that took it, and of those the ones that ended on it
        unfinished by timing out and by leaving its safe set: ``(entered, timed out, left
        safe)``. An end-to-end failure is charged to the hop where it happened, from the
        states the path really hands over, not from the hop's training pool."""
        out: dict[EdgeKey, tuple[int, int, int]] = {}
        if self.segment is None or self.timed_out is None or self.entered is None:
            return out
        fail = ~self.completed
        for i, e in enumerate(self.edges):
            here = fail & (self.segment == i)
            out[e] = (
                int(self.entered[i].sum()),
                int((here & self.timed_out).sum()),
                int((here & ~self.timed_out).sum()),
            )
        return out


def path_edges(path: Sequence[str]) -> list[EdgeKey]:
    return [(path[i], path[i + 1]) for i in range(len(path) - 1)]


def run_path(
    factory: EdgeEnvFactory,
    graph: AbstractGraph,
    path: Sequence[str] | Plan,
    policies: Mapping[EdgeKey, BatchPolicy],
    target_points: Mapping[EdgeKey, FloatArray],
    n: int,
    seed: int,
    edge_horizon: int | Mapping[EdgeKey, int],
    deterministic: bool = True,
    unstick: Unstick | None = None,
) -> PathRollouts:
    """Run the path policy ``n`` times from ``factory.initial_states``. Each edge gets at most
    ``edge_horizon`` steps (one number, or one per edge); a run stops when the path is
    complete, an edge times out or a state leaves the current edge's safe set (and is not in
    its target). ``unstick``: as for
    :func:`~refine.learn.rollouts.run_edge`. A :class:`~refine.learn.plan.Plan` routes each
    run at its switches by its state; ``target_points`` then holds every edge of the plan."""
    plan, edges, first, successor = _checked_plan(graph, path, policies)
    k = len(edges)
    rng = np.random.default_rng(seed)
    starts = np.asarray(factory.initial_states(rng, n), dtype=np.float64)
    tps = np.array([np.asarray(target_points[e], np.float64) for e in edges])
    hz = [edge_horizon[e] if isinstance(edge_horizon, Mapping) else edge_horizon for e in edges]
    total = max(hz) * plan.depth
    targets = [graph.vertices[e[1]] for e in edges]
    follow = PathFollower(
        targets,
        [graph.edges[e] for e in edges],
        hz,
        n,
        successor,
        None if first is None else first(starts),
    )
    end = np.full(n, total, dtype=np.int64)
    entered = np.zeros((k, n), dtype=bool)
    arrive = np.full((k, n, starts.shape[1]), np.nan)
    S = np.empty((total + 1, n, starts.shape[1]))
    with seeded(seed):  # the policies' action draws depend on this run alone
        venv = factory.make(
            n, task=None, starts=starts, target=tps[0], seed=seed, max_episode_steps=total + 1
        )
        try:
            venv.reset()
            S[0] = factory.states(venv)
            free = unsticker(unstick, n, venv.action_space, seed)
            over = np.zeros(n, dtype=bool)  # the environment ended the episode at the last step
            for t in range(total + 1):
                end[follow.observe(S[t])] = t
                if over.any():  # judged on the state it ended in, and on nothing after it
                    gone = over & follow.alive
                    follow.stop(gone)
                    end[gone] = t
                live = np.flatnonzero(follow.alive)
                new = live[~entered[follow.segment[live], live]]
                arrive[follow.segment[new], new] = S[t, new]
                entered[follow.segment[new], new] = True
                if not follow.alive.any() or t == total:
                    break
                obs = factory.set_targets(venv, tps[np.minimum(follow.segment, k - 1)])
                act = np.zeros((n, *np.shape(venv.action_space.sample())), dtype=np.float32)
                for i, runs in follow.groups():
                    act[runs] = policies[edges[i]].act(obs[runs], deterministic)
                out = venv.step(act if free is None else free(S[t], act, follow.alive))
                S[t + 1], over = stepped(factory, venv, out[2], out[3])
                follow.tick()
        finally:
            venv.close()
    trajs = tuple(np.array(S[: int(end[j]) + 1, j]) for j in range(n))
    sat = satisfies_all(graph, trajs)
    return _result(plan, trajs, sat, follow, tuple(edges), (entered, arrive), np.array(hz))


def _checked_plan(
    graph: AbstractGraph, path: Sequence[str] | Plan, policies: Mapping[EdgeKey, BatchPolicy]
) -> tuple[Plan, list[EdgeKey], Route | None, Successor | None]:
    """The plan to follow, its edges and its routing, every edge in the graph with a policy."""
    plan = path if isinstance(path, Plan) else Plan.linear(graph, path) if path else None
    edges, first, successor = plan.follow() if plan is not None else ([], None, None)
    if plan is None or not edges:
        raise LearnError("a path policy needs a path with at least one edge")
    for e in edges:
        if e not in graph.edges:
            raise LearnError(f"{e[0]!r} -> {e[1]!r} is not an edge of the graph")
        if e not in policies:
            raise LearnError(f"no policy for the edge {e[0]!r} -> {e[1]!r}")
    return plan, edges, first, successor


def _result(
    plan: Plan,
    trajs: tuple[FloatArray, ...],
    sat: BoolArray,
    follow: PathFollower,
    edges: tuple[EdgeKey, ...],
    on: tuple[BoolArray, FloatArray],
    horizons: IntArray,
) -> PathRollouts:
    entered, arrive = on
    last = np.minimum(follow.segment, len(edges) - 1)
    unfinished = np.flatnonzero(~follow.completed)
    for j in unfinished[~entered[last[unfinished], unfinished]]:  # failed on arriving
        entered[last[j], j] = True
        arrive[last[j], j] = trajs[j][-1]
    timed = ~follow.completed & (follow.seg_steps >= horizons[last])
    return PathRollouts(
        plan.main_path, trajs, sat, follow.completed.copy(), edges, last, timed, entered, arrive
    )
