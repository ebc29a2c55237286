"""Hop horizons (refine.horizons): RouteRefine gives each hop a horizon from its boxes and the
runs' speed, the accepted step records them, and the learner, the end-to-end runs and the saved
path policy all use them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.adapters import edge_env_factory
from envs.scenarios import spec_for
from refine.horizons import (
    HOP_MIN,
    as_horizons,
    candidate_horizons,
    chain_horizons,
    hop_horizons,
    run_speed,
)
from refine.learn import LearnConfig, Session
from refine.learn.path import run_path
from refine.procedures import Candidate
from refine.routing import explore_refine
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph
from spectrl.regions import Region
from tests.test_explore import SMALL, _add9


def _line(n: int, step: float) -> np.ndarray:
    return np.stack([np.arange(n) * step, np.zeros(n)], axis=1)


def test_speed_is_how_far_moving_runs_go_per_step() -> None:
    stalled = np.zeros((30, 2))
    assert run_speed([_line(50, 0.8), stalled]) == pytest.approx(0.8)
    assert run_speed([stalled, stalled[:1]]) is None  # nothing moved: no speed to go by


def _graph(far: float) -> AbstractGraph:
    box = Region.box([0, 0], [1, 1])
    return AbstractGraph(
        dim=2,
        vertices={"a": box, "b": Region.box([far, 0], [far + 1, 1])},
        edges={("a", "b"): Region.universe(2)},
        source="a",
        finals=frozenset({"b"}),
    )


@pytest.mark.parametrize(
    ("far", "speed", "want"),
    [(2.0, 1.0, HOP_MIN), (20.0, 1.0, 211), (20.0, 0.5, 421), (500.0, 1.0, 1000)],
)
def test_a_hop_gets_factor_times_its_straight_run_within_bounds(
    far: float, speed: float, want: int
) -> None:
    # the farthest points of [0,1]² and [far, far+1]×[0,1] are (far + 1, 1) apart: 21.02 for 20
    ((u, v, h),) = hop_horizons(_graph(far), [("a", "b")], speed, 10.0, 1000)
    assert (u, v) == ("a", "b") and h == want


def test_recorded_horizons_are_read_back_and_checked() -> None:
    steps = [
        {"info": {"horizons": [["a", "b", 60]]}},
        {"info": {}},
        {"info": {"horizons": [["a", "b", 70], ["b", "c", 80]]}},
    ]
    assert chain_horizons(steps) == {("a", "b"): 70, ("b", "c"): 80}  # the later step wins
    with pytest.raises(LearnError, match=r"step 1: info.horizons: not a list of \[u, v, steps\]"):
        chain_horizons([{"info": {"horizons": [["a", "b"]]}}])
    with pytest.raises(LearnError, match="at least 1 step"):
        as_horizons([["a", "b", 0]])


def test_route_refine_gives_each_hop_a_horizon_and_the_learner_uses_it() -> None:
    g, f, e, trajs = _add9()
    out = explore_refine(g, e, trajs, f, SMALL, seed=1)
    assert isinstance(out, Candidate)
    hz = candidate_horizons(out)
    assert set(hz) == set(out.train)
    assert all(HOP_MIN <= h <= f.horizon for h in hz.values())
    assert min(hz.values()) < f.horizon  # a hop a few steps long is cut well short
    off = explore_refine(g, e, trajs, f, dataclasses.replace(SMALL, hop_horizon=0.0), seed=1)
    assert isinstance(off, Candidate) and "horizons" not in off.details
    s = Session("dirl", out.graph, f, LearnConfig(), horizons=hz)
    hop = out.train[1]
    s.set_starts(hop[0], out.graph.vertices[hop[0]].sample(8, np.random.default_rng(0)))
    assert s.job(hop).horizon == hz[hop]
    capped = Session("dirl", out.graph, f, LearnConfig(edge_horizon=30), horizons=hz)
    assert capped.horizon_of(hop) == 30  # never past the run's own edge horizon


def test_a_hop_trains_to_its_own_stop_and_other_edges_to_the_edge_stop() -> None:
    g, f, e, trajs = _add9()
    out = explore_refine(g, e, trajs, f, SMALL, seed=1)
    assert isinstance(out, Candidate)
    hop, other = out.train[1], out.train[2]
    conf = LearnConfig(stop_at=0.99, hop_stop_at=0.998)
    s = Session("dirl", out.graph, f, conf, horizons={hop: candidate_horizons(out)[hop]})
    for k in (hop, other):
        s.set_starts(k[0], out.graph.vertices[k[0]].sample(8, np.random.default_rng(0)))
    assert s.job(hop).config.stop_at == 0.998
    assert s.job(other).config.stop_at == 0.99  # an edge without a hop horizon is no hop
    same = LearnConfig(stop_at=0.99)
    assert same.for_hop() is same  # no hop stop: a hop stops where any edge does
    with pytest.raises(LearnError, match="hop_stop_at must be in"):
        LearnConfig(hop_stop_at=1.5)


def test_runs_recorded_before_the_hop_options_resume_without_them() -> None:
    from refine.config import RunConfig
    from spectrl.errors import AutoSpecError

    old = RunConfig.from_json({"seed": 3})  # a run.json from before hop horizons and stops
    assert (old.hop_horizon, old.hop_stop) == (0.0, 0.0)
    assert old.learn_config().hop_stop_at is None
    new = RunConfig()
    assert new.learn_config().hop_stop_at == new.hop_stop > new.stop_at
    with pytest.raises(AutoSpecError, match="hop_stop"):
        RunConfig(hop_stop=2.0)


class _Still:
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.zeros((len(obs), 2), np.float32)


def test_a_path_run_times_out_on_an_edge_at_that_edges_horizon() -> None:
    f = edge_env_factory("reach9")
    g = spec_for("reach9").compile()
    edges = list(g.edges)
    pols = {k: _Still() for k in edges}
    tps = {k: np.asarray(g.vertices[k[1]].chebyshev()[0]) for k in edges}
    path = [edges[0][0], edges[0][1]]
    ro = run_path(f, g, path, pols, tps, 4, 0, {edges[0]: 7})
    assert all(len(z) == 8 for z in ro.trajectories) and ro.timed_out.all()
