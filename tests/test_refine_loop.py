"""The verified refinement loop: unsound candidates are never trained or accepted."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

import refine.loop as loop
from refine.config import RunConfig
from refine.horizons import chain_horizons
from refine.learn.plan import Plan, Switch
from refine.loop import RefineConfig, autospec
from refine.procedures import Candidate
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region


@dataclass
class FakeRollouts:
    p_hat: float
    trajectories: tuple[np.ndarray, ...] = ()
    success: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    left_safe: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    reach_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    exit_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def starts(self) -> np.ndarray:
        return np.array([t[0] for t in self.trajectories]).reshape(len(self.trajectories), 2)


@dataclass
class FakeResult:
    graph: AbstractGraph
    rollouts: dict[EdgeKey, FakeRollouts]
    best_path: tuple[str, ...] | None = None
    policies: dict[EdgeKey, Any] = field(default_factory=dict)
    product: float = 0.0
    product_ci: tuple[float, float] = (0.0, 1.0)
    end_to_end_p: float = 0.0
    end_to_end_ci: tuple[float, float] = (0.0, 1.0)
    end_to_end: Any = None
    total_timesteps: int = 0
    total_seconds: float = 0.0
    shares: dict[str, Any] = field(default_factory=dict)

    @property
    def plan(self) -> Plan | None:
        return None if self.best_path is None else Plan.linear(self.graph, self.best_path)

    @property
    def estimates(self) -> dict[EdgeKey, float]:
        return {e: r.p_hat for e, r in self.rollouts.items()}


class FakeLearner:
    """A learner that trains nothing: ``outcome(graph)`` says what learning gave."""

    name = "fake"

    def __init__(self, outcome: Any) -> None:
        self.outcome = outcome
        self.calls: list[dict[str, Any]] = []

    def learn(self, graph: AbstractGraph, factory: object, **kw: Any) -> Any:
        self.calls.append(kw)
        return self.outcome(graph)


def _graph() -> AbstractGraph:
    V = {"START": Region.box([0, 0], [2, 2]), "GOAL": Region.box([8, 8], [10, 10])}
    return AbstractGraph(2, V, {("START", "GOAL"): Region.universe(2)}, "START", {"GOAL"})


def test_an_unsound_candidate_is_rejected_and_never_trained(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    g = _graph()
    e = ("START", "GOAL")
    calls: list[AbstractGraph] = []

    def fake_learn(graph: AbstractGraph) -> FakeResult:
        calls.append(graph)
        return FakeResult(
            graph, {e: FakeRollouts(0.2 if len(calls) == 1 else 1.0)}, ("START", "GOAL")
        )

    V = dict(g.vertices)
    V["GOAL"] = Region.box([8, 8], [11, 10])  # NOT inside the original goal
    bad = Candidate(
        "reach_refine", e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), "a goal that grew"
    )
    V2 = dict(g.vertices)
    V2["GOAL"] = Region.box([8, 8], [9, 10])
    good = Candidate(
        "reach_refine",
        e,
        g.replace(vertices=V2),
        {v: v for v in V2},
        (e,),
        (e,),
        "a goal that shrank",
    )
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [bad, good])
    logs: list[str] = []
    fake = FakeLearner(fake_learn)
    out = autospec(g, object(), fake, RefineConfig(max_refinements=1), logs.append)  # type: ignore[arg-type]
    first, second = out.attempts
    assert not first.verified and first.failure is not None
    assert (
        "vertex GOAL" in first.failure
        and "is in the first region but not the second" in first.failure
    )
    assert all(c.vertices["GOAL"] != V["GOAL"] for c in calls), "an unverified graph was trained"
    assert second.verified and second.accepted
    assert len(out.chain.steps) == 1 and out.chain.current.vertices["GOAL"] == V2["GOAL"]
    assert any("REJECTED by verification" in line for line in logs)
    # the coarse graph is measured end to end as it is learned, a candidate once accepted
    assert [kw.get("end_to_end", True) for kw in fake.calls] == [True, False]


def _smaller_goal(monkeypatch: pytest.MonkeyPatch) -> tuple[AbstractGraph, EdgeKey]:
    """:func:`_graph` and its edge START -> GOAL, with ReachRefine's one candidate patched in:
    the same graph with a smaller goal."""
    g = _graph()
    e = ("START", "GOAL")
    V = dict(g.vertices)
    V["GOAL"] = Region.box([8, 8], [9, 10])
    cand = Candidate(
        "reach_refine", e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), "a smaller goal"
    )
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [cand])
    return g, e


def test_a_candidate_that_does_not_help_is_not_accepted(monkeypatch: pytest.MonkeyPatch) -> None:
    g, e = _smaller_goal(monkeypatch)
    fake = FakeLearner(lambda graph: FakeResult(graph, {e: FakeRollouts(0.3)}, ("START", "GOAL")))
    out = autospec(g, object(), fake, RefineConfig(), lambda s: None)  # type: ignore[arg-type]
    assert len(out.chain.steps) == 0 and out.attempts[0].verified and not out.attempts[0].accepted


def test_threshold_is_checked() -> None:
    with pytest.raises(Exception, match="threshold"):
        RefineConfig(threshold=1.5)


def test_a_tried_edge_is_tried_again_only_once_its_estimate_has_changed() -> None:
    g = _graph()
    e = ("START", "GOAL")
    r = FakeResult(g, {e: FakeRollouts(0.5)}, ("START", "GOAL"))
    assert loop.weak_edges(r, 0.99, {}) == [e]  # type: ignore[arg-type]
    assert loop.weak_edges(r, 0.99, {e: 0.5}) == []  # type: ignore[arg-type]
    assert loop.weak_edges(r, 0.99, {e: 0.4}) == [e]  # type: ignore[arg-type]
    assert loop.weak_edges(r, 0.99, {e: None}) == []  # type: ignore[arg-type]


def test_a_step_elsewhere_makes_a_tried_edge_weak_again(monkeypatch: pytest.MonkeyPatch) -> None:
    # two edges in a row; the second is tried first (weakest), nothing helps it; the first is
    # then refined, which moves the second's start states: the second is tried again
    V = {
        "A": Region.box([0, 0], [2, 2]),
        "B": Region.box([4, 4], [6, 6]),
        "C": Region.box([8, 8], [10, 10]),
    }
    E = {("A", "B"): Region.universe(2), ("B", "C"): Region.universe(2)}
    g = AbstractGraph(2, V, E, "A", {"C"})
    ab, bc = ("A", "B"), ("B", "C")

    def fake_learn(graph: AbstractGraph) -> FakeResult:
        shrunk = graph.vertices["B"] != V["B"]
        ro = {ab: FakeRollouts(1.0 if shrunk else 0.8), bc: FakeRollouts(0.6 if shrunk else 0.5)}
        return FakeResult(graph, ro, ("A", "B", "C"))

    def cands(graph: AbstractGraph, edge: EdgeKey, *a: Any, **k: Any) -> list[Candidate]:
        if edge != ab or graph.vertices["B"] != V["B"]:
            return []
        W = dict(graph.vertices, B=Region.box([4, 4], [5, 5]))
        return [
            Candidate(
                "reach_refine",
                ab,
                graph.replace(vertices=W),
                {v: v for v in W},
                (ab, bc),
                (ab,),
                "B shrank",
            )
        ]

    monkeypatch.setattr(loop, "candidates", cands)
    cfg = RefineConfig(max_refinements=3, explore=None)
    out = autospec(g, object(), FakeLearner(fake_learn), cfg, lambda s: None)  # type: ignore[arg-type]
    assert len(out.chain.steps) == 1
    assert out.tried == {bc: 0.6, ab: 0.8}  # B -> C tried at 0.5, then again at 0.6
    assert "each was tried at its current estimate" in out.stop_reason


def test_a_candidate_that_changes_nothing_is_not_trained(monkeypatch: pytest.MonkeyPatch) -> None:
    g = _graph()
    e = ("START", "GOAL")
    calls: list[AbstractGraph] = []

    def fake_learn(graph: AbstractGraph) -> FakeResult:
        calls.append(graph)
        return FakeResult(graph, {e: FakeRollouts(0.3)}, ("START", "GOAL"))

    same = Candidate("reach_refine", e, g, {v: v for v in g.vertices}, (e,), (e,), "no change")
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [same])
    logs: list[str] = []
    cfg = RefineConfig(explore=None)
    out = autospec(g, object(), FakeLearner(fake_learn), cfg, logs.append)  # type: ignore[arg-type]
    assert len(calls) == 1 and out.attempts == []  # the coarse learning only
    assert any("the refined graph is the current one" in line for line in logs)


def test_an_accepted_branch_step_records_its_switch_and_later_learning_gets_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from refine.learn.plan import chain_switches
    from refine.routing import branch_refine
    from refine.waypoints import Hops

    g, e = _graph(), ("START", "GOAL")

    def hops(p: list[float]) -> Hops:
        return Hops(np.array([p]), np.full((1, 2), 0.5), (1.0, 1.0), (1.0, 1.0))

    groups = [
        (np.array([[0.5, 0.5]]), hops([4.0, 1.0]), None),
        (np.array([[1.5, 1.5]]), hops([1.0, 4.0]), (np.array([9.0, 9.0]), np.full(2, 0.5))),
    ]
    cand = branch_refine(g, e, groups, {"hop_sight": [0.5]})
    assert isinstance(cand, Candidate)
    hz = [[u, v, 60 + i] for i, (u, v) in enumerate(cand.train)]  # as explore_refine adds them
    cand = dataclasses.replace(cand, details={**cand.details, "horizons": hz})
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [])
    monkeypatch.setattr(loop, "explore_refine", lambda *a, **k: cand)
    given: list[Any] = []
    horizons: list[Any] = []

    class Learner(FakeLearner):
        def learn(self, graph: AbstractGraph, factory: object, **kw: Any) -> Any:
            given.append(list(kw.get("switches", ())))
            horizons.append(dict(kw.get("horizons") or {}))
            return self.outcome(graph)

    def outcome(graph: AbstractGraph) -> FakeResult:
        if graph is g:
            ro = FakeRollouts(0.2, (np.zeros((2, 2)),), np.zeros(1, bool))
            return FakeResult(g, {e: ro}, ("START", "GOAL"))
        # the first chain serves 0.75 of the runs at 1.0, the second 0.25 at 0.6
        est = {k: (0.6 if k[0] == "START" and ".b2." in k[1] else 1.0) for k in graph.edges}
        rollouts = {k: FakeRollouts(p) for k, p in est.items()}
        path = (cand.details["switch"]["chains"][0][0], *cand.details["switch"]["chains"][0][1:])
        key = Switch.from_json(cand.details["switch"]).key
        return FakeResult(graph, rollouts, path, shares={key: np.array([0.75, 0.25])})

    run = autospec(g, object(), Learner(outcome), RefineConfig(max_refinements=1), lambda s: None)  # type: ignore[arg-type]
    assert [s.procedure for s in run.steps] == ["route_refine"]
    assert run.attempts[-1].p_after == pytest.approx(0.75 + 0.25 * 0.6)
    (sw,) = chain_switches(run.chain.steps)
    assert sw.chains == tuple(tuple(c) for c in cand.details["switch"]["chains"])
    # the second chain ends in its entry waypoint, inside GOAL
    assert sw.chains[1][-2].endswith(".in") and not sw.chains[0][-2].endswith(".in")
    assert given[0] == [] and [s.at for s in given[-1]] == ["START"]
    # the hops' horizons go to the learner and into the certified step, for later steps
    want = {(u, v): h for u, v, h in hz}
    assert horizons[0] == {} and horizons[-1] == want
    assert chain_horizons(run.chain.steps) == want


def test_of_tied_weak_edges_one_a_paper_procedure_can_refine_comes_first() -> None:
    # or9's shape: both branches blocked at 0; only M1 -> G has an OrRefine (through M2, whose
    # edge into G is learned), S -> M2 only RouteRefine's exploration, so M1 -> G is tried first
    box = Region.box
    V = {"S": box([0, 0], [1, 1]), "M1": box([4, 0], [5, 1])}
    V |= {"M2": box([0, 4], [1, 5]), "G": box([4, 4], [5, 5])}
    pairs = [("S", "M1"), ("S", "M2"), ("M1", "G"), ("M2", "G")]
    g = AbstractGraph(2, V, {e: Region.universe(2) for e in pairs}, "S", {"G"})
    p = {("S", "M1"): 1.0, ("S", "M2"): 0.0, ("M1", "G"): 0.0, ("M2", "G"): 1.0}

    def fake_learn(graph: AbstractGraph) -> FakeResult:
        return FakeResult(graph, {e: FakeRollouts(p.get(e, 0.0)) for e in graph.edges})

    cfg = RefineConfig(max_refinements=1, explore=None)
    out = autospec(g, object(), FakeLearner(fake_learn), cfg, lambda s: None)  # type: ignore[arg-type]
    assert list(out.tried)[:2] == [("M1", "G"), ("S", "M2")]
    assert out.attempts[0].procedure == "or_refine" and out.attempts[0].edge == ("M1", "G")


@pytest.mark.parametrize("retries", [0, 1])
def test_a_retry_round_tries_every_weak_edge_again_from_new_seeds(
    monkeypatch: pytest.MonkeyPatch, retries: int
) -> None:
    g, e = _smaller_goal(monkeypatch)
    fake = FakeLearner(lambda graph: None)
    # the coarse graph 0.5; the candidate's first training 0.4 (not kept), its retry 0.9
    outcomes = iter([0.5, 0.4, 0.9])
    fake.outcome = lambda graph: FakeResult(graph, {e: FakeRollouts(next(outcomes))}, (e[0], e[1]))
    logs: list[str] = []
    cfg = RefineConfig(max_refinements=3, retries=retries, explore=None)
    out = autospec(g, object(), fake, cfg, logs.append)  # type: ignore[arg-type]
    labels = [kw.get("label") for kw in fake.calls[1:]]
    if retries == 0:
        assert len(out.chain.steps) == 0 and labels == ["step1.1-reach_refine"]
        assert (
            out.stop_reason == "no weak edge left to refine: each was tried at its current estimate"
        )
        return
    assert labels == ["step1.1-reach_refine", "step1.2-reach_refine"]  # new training seeds
    assert any("retry round 1 of 1" in line for line in logs)
    assert len(out.chain.steps) == 1 and out.retried == 1
    assert out.steps[0].success_after == pytest.approx(0.9)
    assert out.stop_reason.endswith(
        "each was tried at its current estimate (after 1 retry round(s))"
    )


@pytest.mark.parametrize(("coarse", "steps"), [(0.85, 0), (0.5, 1)])
def test_a_run_stops_once_its_measured_end_to_end_success_reaches_until(
    monkeypatch: pytest.MonkeyPatch, coarse: float, steps: int
) -> None:
    g, e = _smaller_goal(monkeypatch)
    # the product stays below the bar: the measured end-to-end success is what counts
    outcomes = iter([coarse, 0.9, 0.95])
    fake = FakeLearner(lambda graph: None)

    def outcome(graph: AbstractGraph) -> FakeResult:
        q = next(outcomes)
        return FakeResult(graph, {e: FakeRollouts(q)}, e, product=0.1, end_to_end_p=q)

    fake.outcome = outcome
    cfg = RefineConfig(max_refinements=3, until=0.8, explore=None)
    out = autospec(g, object(), fake, cfg, lambda s: None)  # type: ignore[arg-type]
    assert len(out.chain.steps) == steps and len(fake.calls) == 1 + steps
    want = 0.85 if steps == 0 else 0.9
    assert out.stop_reason == f"end-to-end success {want:.3f} reached --until 0.8"


def test_until_is_a_success_probability() -> None:
    with pytest.raises(AutoSpecError, match=r"until must be in \[0, 1\] \(0: never\), got 1.5"):
        RefineConfig(until=1.5)
    assert RunConfig(until=0.8).refine_config().until == 0.8


def test_retries_are_counted_in_a_run_and_never_below_zero() -> None:
    with pytest.raises(AutoSpecError, match="retries must be >= 0, got -1"):
        RefineConfig(retries=-1)


@pytest.mark.parametrize(("after", "hi", "kept"), [(0.30, 0.33, False), (0.75, 0.78, True)])
def test_a_step_whose_whole_graph_does_worse_beyond_doubt_is_refused(
    monkeypatch: pytest.MonkeyPatch, after: float, hi: float, kept: bool
) -> None:
    """Its route reaches p, but measured end to end it lowers today's 0.80 [0.77, 0.83] (its
    interval wholly below): refused, the chain stays as it was; intervals that overlap (lower
    by chance, perhaps): accepted."""
    g, e = _smaller_goal(monkeypatch)

    def outcome(graph: AbstractGraph) -> FakeResult:
        p, ci = (0.8, (0.77, 0.83)) if graph is g else (after, (after - 0.03, hi))
        ro = FakeRollouts(0.5 if graph is g else 1.0)
        return FakeResult(
            graph, {e: ro}, ("START", "GOAL"), end_to_end_p=p, end_to_end_ci=ci, end_to_end=object()
        )

    logs: list[str] = []
    run = autospec(g, object(), FakeLearner(outcome), RefineConfig(max_refinements=1), logs.append)  # type: ignore[arg-type]
    (att,) = run.attempts
    assert att.verified and att.p_after == 1.0 and att.accepted == kept
    assert len(run.chain.steps) == int(kept) and (run.result.end_to_end_p == after) == kept
    if not kept:
        assert (
            att.failure is not None
            and "0.300 [0.270, 0.330] is below today's 0.800 [0.770, 0.830]" in att.failure
        )
        assert any("refused once its whole graph was learned" in line for line in logs)


@pytest.mark.parametrize(
    ("route_first", "keep_best", "tried", "accepted"),
    [
        (0.0, True, ["reach_refine", "route_refine"], ["reach_refine"]),  # the paper's order
        (0.5, True, ["route_refine"], ["route_refine"]),  # a route first; its 0.7 reaches 0.5
        (0.9, True, ["route_refine", "reach_refine"], ["reach_refine"]),  # short: the rest
        (0.5, False, ["route_refine", "reach_refine"], []),  # nothing below p is accepted
    ],
)
def test_an_edge_far_below_p_can_be_given_a_route_first(
    monkeypatch: pytest.MonkeyPatch,
    route_first: float,
    keep_best: bool,
    tried: list[str],
    accepted: list[str],
) -> None:
    g, e = _graph(), ("START", "GOAL")

    def shrunk(procedure: str, hi: list[float]) -> Candidate:
        V = {**g.vertices, "GOAL": Region.box([8, 8], hi)}
        return Candidate(procedure, e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), "x")

    cut, route = shrunk("reach_refine", [9, 10]), shrunk("route_refine", [10, 9])
    p = {id(g): 0.2, id(cut.graph): 0.95, id(route.graph): 0.7}
    fake = FakeLearner(lambda graph: FakeResult(graph, {e: FakeRollouts(p[id(graph)])}, e))
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [cut])
    monkeypatch.setattr(loop, "explore_refine", lambda *a, **k: route)
    cfg = RefineConfig(max_refinements=1, route_first=route_first, keep_best=keep_best)
    run = autospec(g, object(), fake, cfg, lambda s: None)  # type: ignore[arg-type]
    assert [a.procedure for a in run.attempts] == tried  # a route is made and trained once
    assert [s.procedure for s in run.steps] == accepted
    with pytest.raises(AutoSpecError, match="route_first"):
        RefineConfig(route_first=1.5)


def test_a_route_first_is_a_run_option_off_by_default() -> None:
    from refine.config import RunConfig

    assert RunConfig().refine_config().route_first == 0.0
    assert RunConfig.from_json({"seed": 1}).route_first == 0.0  # a run recorded before it
    assert RunConfig(route_first=0.5).refine_config().route_first == 0.5
    with pytest.raises(AutoSpecError, match="route_first"):
        RunConfig(route_first=-0.1)
