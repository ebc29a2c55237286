"""Plans with switches: each run takes the chain its start state selects; the plan's value
counts each chain by its share; the end-to-end runs, DiRL and the loop's scoring follow them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import envs
from envs.rooms.dynamics import HEADING_SCALE
from refine.learn.path import run_path
from refine.learn.plan import (
    Plan,
    Switch,
    best_plan,
    candidate_switch,
    chain_switches,
    edge_gains,
    live_switches,
    plan_value,
)
from refine.learn.result import best_path
from refine.scoring import could_beat, stop_reason, versus, weak_edges
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph
from spectrl.pathfollow import PathFollower
from spectrl.regions import Region

LEFT, RIGHT = (1.0, 1.0, 2.0, 2.0), (6.0, 1.0, 7.0, 2.0)


def _box(lo_x: float, lo_y: float, hi_x: float, hi_y: float) -> Region:
    return Region.box([lo_x, lo_y], [hi_x, hi_y])


def _diamond() -> tuple[AbstractGraph, Switch]:
    """S (two boxes) -> A -> T and S -> B -> T, and a direct S -> T, in dirl9's first room."""
    U = Region.universe(2)
    src = Region(2, _box(*LEFT).pieces + _box(*RIGHT).pieces)
    V = {"S": src, "A": _box(1, 5, 2, 6), "B": _box(6, 5, 7, 6), "T": _box(3.5, 6.5, 4.5, 7.5)}
    E = {("S", "A"): U, ("A", "T"): U, ("S", "B"): U, ("B", "T"): U, ("S", "T"): U}
    g = AbstractGraph(2, V, E, "S", frozenset({"T"}))
    sw = Switch("S", (("S", "A", "T"), ("S", "B", "T")), (np.array([[1.5, 1.5]]), [[6.5, 1.5]]))
    return g, sw


def test_a_switch_selects_by_the_nearest_anchor_and_round_trips() -> None:
    g, sw = _diamond()
    X = np.array([[1.2, 1.9], [6.9, 1.1], [3.9, 1.5], [4.1, 1.5]])
    assert sw.select(X).tolist() == [0, 1, 0, 1]
    assert sw.shares(X).tolist() == [0.5, 0.5]
    back = Switch.from_json(sw.to_json())
    assert back.chains == sw.chains and all(
        np.array_equal(a, b) for a, b in zip(back.anchors, sw.anchors, strict=True)
    )
    assert sw.holds(g) and sw.edges == {("S", "A"), ("A", "T"), ("S", "B"), ("B", "T")}
    gone = g.replace(edges={k: r for k, r in g.edges.items() if k != ("B", "T")})
    assert live_switches(g, [sw]) == [sw] and live_switches(gone, [sw]) == []
    steps = [{"info": {}}, {"info": {"switch": sw.to_json()}}]
    assert [s.chains for s in chain_switches(steps)] == [sw.chains]
    with pytest.raises(LearnError, match="finite points of one dimension"):
        Switch("S", sw.chains, (np.zeros((1, 2)), np.full((1, 2), np.nan)))
    with pytest.raises(LearnError, match="finite points of one dimension"):
        Switch("S", sw.chains, (np.zeros((1, 2)), np.zeros((1, 3))))
    with pytest.raises(LearnError, match="two or more chains"):
        Switch("S", (("S", "A", "T"),), (np.zeros((1, 2)),))
    with pytest.raises(LearnError, match=r"step 2: info\.switch"):
        chain_switches([{"info": {}}, {"info": {"switch": {"at": "S"}}}])


def test_a_switch_follows_a_later_refinement_of_its_chains() -> None:
    g, sw = _diamond()
    U = Region.universe(2)
    # B -> T refined into B -> W -> T, S -> A into S -> V -> A (a new first edge)
    V = {**g.vertices, "W": _box(6, 6, 7, 7), "V": _box(1, 3, 2, 4)}
    E = {k: r for k, r in g.edges.items() if k not in {("B", "T"), ("S", "A")}}
    E |= {("B", "W"): U, ("W", "T"): U, ("S", "V"): U, ("V", "A"): U}
    refined = AbstractGraph(2, V, E, "S", frozenset({"T"}))
    live = live_switches(refined, [sw])[0]
    assert live.chains == (("S", "V", "A", "T"), ("S", "B", "W", "T"))
    assert live.holds(refined)
    assert all(a is b for a, b in zip(live.anchors, sw.anchors, strict=True))
    assert sw.reattach(g) is sw
    # no way from B to T but the chain of A: the switch is gone, not rerouted through A
    cut = refined.replace(edges={k: r for k, r in E.items() if k != ("W", "T")} | {("B", "A"): U})
    assert live_switches(cut, [sw]) == []


def test_a_switch_follows_a_pastrefine_split_of_a_chain_vertex() -> None:
    g, sw = _diamond()
    U = Region.universe(2)
    # PastRefine on A -> T: a copy A* of A (its good start states) takes the edge over, with
    # the edges into A copied; A keeps its other edges (none here)
    V = {**g.vertices, "A*": _box(1, 5, 1.5, 6)}
    E = {k: r for k, r in g.edges.items() if k != ("A", "T")}
    E |= {("S", "A*"): U, ("A*", "T"): U}
    split = AbstractGraph(2, V, E, "S", frozenset({"T"}))
    live = live_switches(split, [sw])[0]
    assert live.chains == (("S", "A*", "T"), ("S", "B", "T")) and live.holds(split)
    # deeper in a chain: S -> B -> C -> T with C split into C*
    V2 = {**g.vertices, "C": _box(6, 6, 7, 7), "C*": _box(6, 6, 6.5, 7)}
    E2 = {k: r for k, r in g.edges.items() if k != ("B", "T")}
    E2 |= {("B", "C"): U, ("B", "C*"): U, ("C*", "T"): U}
    deep = Switch("S", (("S", "A", "T"), ("S", "B", "C", "T")), sw.anchors)
    live = live_switches(AbstractGraph(2, V2, E2, "S", frozenset({"T"})), [deep])[0]
    assert live.chains == (("S", "A", "T"), ("S", "B", "C*", "T"))


def test_the_best_plan_takes_the_switch_only_when_its_shares_make_it_better() -> None:
    g, sw = _diamond()
    est = {("S", "A"): 0.9, ("A", "T"): 1.0, ("S", "B"): 0.8, ("B", "T"): 0.5, ("S", "T"): 0.6}
    even = {sw.key: np.array([0.5, 0.5])}
    plan, value = best_plan(g, est, [sw], even)
    assert plan is not None and plan.switches == [sw]
    assert value == pytest.approx(0.5 * 0.9 + 0.5 * 0.8 * 0.5)  # 0.65 > 0.6
    assert plan.main_path == ("S", "A", "T") and plan.depth == 2
    assert set(plan.edges) == sw.edges
    lower = {e: p - 0.1 for e, p in est.items()}
    assert plan_value(plan, lower, even) == pytest.approx(0.5 * 0.8 * 0.9 + 0.5 * 0.7 * 0.4)
    # most runs on the weaker chain: the direct edge is better
    plan, value = best_plan(g, est, [sw], {sw.key: np.array([0.1, 0.9])})
    assert plan is not None and plan.switches == [] and plan.main_path == ("S", "T")
    assert value == pytest.approx(0.6)
    # without a switch the plan is the best path
    plan, value = best_plan(g, est, [], {})
    path, prod = best_path(g, est)
    assert plan is not None and plan.main_path == path and value == pytest.approx(prod)


def test_edge_gains_weigh_a_chain_by_its_share() -> None:
    g, sw = _diamond()
    est = {("S", "A"): 0.9, ("A", "T"): 0.5, ("S", "B"): 0.9, ("B", "T"): 0.2, ("S", "T"): 0.0}
    shares = {sw.key: np.array([0.9, 0.1])}
    plan, value = best_plan(g, est, [sw], shares)
    assert plan is not None and plan.switches == [sw]
    gain = edge_gains(plan, est, shares)
    assert gain[("A", "T")] == pytest.approx(0.9 * 0.9 * 0.5)
    assert gain[("B", "T")] == pytest.approx(0.1 * 0.9 * 0.8)
    assert gain[("S", "A")] == pytest.approx(0.9 * 0.1 * 0.5)
    # the loop repairs the chain most runs take first, though the other's edge is weaker
    ro = {e: SimpleNamespace(p_hat=p) for e, p in est.items()}
    res = SimpleNamespace(
        rollouts=ro, plan=plan, estimates=est, shares=shares, graph=g, product=value
    )
    assert weak_edges(res, 0.99, {})[:2] == [("A", "T"), ("B", "T")]  # type: ignore[arg-type]
    # along a path the gains order the edges as their estimates do
    line = {("S", "A"): 0.7, ("A", "T"): 0.4, ("S", "T"): 0.1}
    path_plan, _ = best_plan(g, line, [], {})
    assert path_plan is not None
    gain = edge_gains(path_plan, line, {})
    assert gain[("A", "T")] > gain[("S", "A")]


def test_the_follower_routes_each_run_by_its_successor() -> None:
    a, b, t = _box(0, 0, 1, 1), _box(5, 0, 6, 1), _box(2, 2, 3, 3)
    U = Region.universe(2)
    # edges: 0 = S -> A, 1 = A -> T, 2 = S -> B, 3 = B -> T
    nxt = {0: 1, 2: 3, 1: 4, 3: 4}
    follow = PathFollower(
        [a, t, b, t],
        [U] * 4,
        [10] * 4,
        2,
        lambda seg, X: np.array([nxt[int(i)] for i in seg]),
        np.array([0, 2]),
    )
    follow.observe(np.array([[0.5, 0.5], [9.0, 9.0]]))
    assert follow.segment.tolist() == [1, 2]
    follow.observe(np.array([[2.5, 2.5], [5.5, 0.5]]))
    assert follow.segment.tolist() == [4, 3] and follow.completed.tolist() == [True, False]


class _Towards:
    """Straight at the observed target point (rooms observe its angle; an action is a speed
    and a heading)."""

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        speed, th = np.minimum(1.0, obs[:, 3]), obs[:, 2].astype(np.float64)
        back = np.abs(th) > np.pi / 2  # headings span ±π/2: behind is backwards
        th = np.where(back, th - np.sign(th) * np.pi, th)
        speed = np.where(back, -speed, speed)
        return np.stack([speed, th / HEADING_SCALE], axis=1).astype(np.float32)


def test_end_to_end_runs_take_the_chain_their_start_selects() -> None:
    g, sw = _diamond()
    f = envs.edge_env_factory("dirl9", initial=g.vertices["S"])
    est = {**{e: 1.0 for e in g.edges}, ("S", "T"): 0.5}
    plan, _ = best_plan(g, est, [sw], {sw.key: np.array([0.5, 0.5])})
    assert plan is not None and plan.switches == [sw]
    points = {e: np.asarray(g.vertices[e[1]].chebyshev()[0], np.float64) for e in g.edges}
    pols = {e: _Towards() for e in g.edges}
    ro = run_path(f, g, plan, pols, points, 24, seed=3, edge_horizon=30)
    assert ro.completed.all() and ro.satisfied.all() and ro.path == ("S", "A", "T")
    for z in ro.trajectories:
        left = z[0, 0] < 4.0
        through_a = bool(g.vertices["A"].contains(z).any())
        through_b = bool(g.vertices["B"].contains(z).any())
        assert (through_a, through_b) == (left, not left)
    fails = ro.failures_by_edge()
    left = int(sum(z[0, 0] < 4.0 for z in ro.trajectories))
    assert fails[("S", "A")] == (left, 0, 0) and fails[("S", "B")] == (24 - left, 0, 0)
    assert fails[("A", "T")][0] + fails[("B", "T")][0] == 24
    assert ro.arrivals is not None
    first = np.where(np.isnan(ro.arrivals[0]), ro.arrivals[1], ro.arrivals[0])  # S->A or S->B
    assert np.array_equal(first, np.array([z[0] for z in ro.trajectories]))
    i = ro.edges.index(("A", "T"))
    got_on = ~np.isnan(ro.arrivals[i, :, 0])
    assert got_on.sum() == fails[("A", "T")][0]
    assert g.vertices["A"].contains(ro.arrivals[i][got_on]).all()
    # two steps per edge: every run times out on its first edge, and is charged to it there
    short = run_path(f, g, plan, pols, points, 24, seed=3, edge_horizon=2).failures_by_edge()
    assert short[("S", "A")] == (left, left, 0) and short[("S", "B")] == (24 - left, 24 - left, 0)
    assert short[("A", "T")] == short[("B", "T")] == (0, 0, 0)
    # the path alone sends every run through A
    line = run_path(f, g, ("S", "A", "T"), pols, points, 24, seed=3, edge_horizon=30)
    assert all(g.vertices["A"].contains(z).any() for z in line.trajectories)


def test_a_candidate_without_a_switch_brings_none() -> None:
    class _C:
        procedure, details = "add_refine", {"x": 1}

    assert candidate_switch(_C()) == []
    assert Plan.linear(_diamond()[0], ("S", "T")).edges == [("S", "T")]


@pytest.mark.parametrize("name", ["dirl", "lsts"])
def test_a_learner_trains_each_chain_from_its_group_and_every_chain_to_the_end(
    name: str,
) -> None:
    from refine.learn import get_learner
    from tests.test_learn import tiny_config

    U = Region.universe(2)
    src = Region(2, _box(*LEFT).pieces + _box(*RIGHT).pieces)
    # big, near targets: a tiny budget reaches them
    V = {
        "S": src,
        "A": _box(0.5, 2.5, 2.5, 4.5),
        "B": _box(5.5, 2.5, 7.5, 4.5),
        "T": _box(0.5, 4.0, 7.5, 7.5),
    }
    E = {("S", "A"): U, ("A", "T"): U, ("S", "B"): U, ("B", "T"): U}
    g = AbstractGraph(2, V, E, "S", frozenset({"T"}))
    sw = Switch("S", (("S", "A", "T"), ("S", "B", "T")), ([[1.5, 1.5]], [[6.5, 1.5]]))
    f = envs.edge_env_factory("dirl9", initial=src)
    cfg = tiny_config(edge_horizon=40, edge_timesteps=1024, deterministic=False)
    # LSTS opens a vertex's edges once an edge into it checks at its threshold
    learner = get_learner(name, cfg, **({"threshold": 0.3} if name == "lsts" else {}))
    res = learner.learn(g, f, switches=[sw], seed=0)
    # each first hop ran from its own group's start states only
    assert (res.rollouts[("S", "A")].starts[:, 0] < 4.0).all()
    assert (res.rollouts[("S", "B")].starts[:, 0] > 4.0).all()
    assert res.shares[sw.key].sum() == pytest.approx(1.0) and res.shares[sw.key].min() > 0.2
    # the chain reaching T second is trained to T as well (sampled actions reach these boxes)
    reached = [h for h in ("A", "B") if res.rollouts[("S", h)].successes > 0]
    assert all((h, "T") in res.rollouts for h in reached)
    assert len(reached) == 2 and all(res.rollouts[(h, "T")].successes for h in reached)
    assert res.plan is not None and res.plan.switches == [sw]
    assert res.summary()["switches"][0]["at"] == "S"
    assert res.end_to_end is not None and res.end_to_end.n == 16


def test_the_saved_path_policy_takes_the_chain_of_its_first_state() -> None:
    from types import SimpleNamespace

    import gymnasium as gym

    from refine.pathpolicy import PathPolicy

    g, sw = _diamond()
    space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def pol(e: tuple[str, str]) -> object:
        c = np.asarray(g.vertices[e[1]].chebyshev()[0], np.float64)
        return SimpleNamespace(
            act=_Towards().act,
            target_point=c,
            horizon=30,
            model=SimpleNamespace(action_space=space),
        )

    pols = {e: pol(e) for e in g.edges}
    spec = SimpleNamespace(env_table=None, dim=2, name="diamond")
    policy = PathPolicy(g, ("S", "A", "T"), pols, spec, "dirl9", {}, (sw,))  # type: ignore[arg-type]
    assert set(policy.edges) == sw.edges
    for start, chain in (([6.5, 1.5], ("S", "B")), ([1.5, 1.5], ("S", "A"))):
        policy.reset()
        policy.predict(np.array(start))
        assert policy.edge == chain
    with pytest.raises(Exception, match="not in the graph"):
        gone = g.replace(edges={k: r for k, r in g.edges.items() if k != ("B", "T")})
        PathPolicy(gone, ("S", "A", "T"), pols, spec, "dirl9", {}, (sw,))  # type: ignore[arg-type]


def test_dirl_starts_a_join_from_the_arrivals_of_every_chain() -> None:
    """Two chains end at T, one arriving on the left, one on the right: T's out-edge is
    trained from both sides' arrival states, not from the first chain's alone."""
    from refine.learn import get_learner
    from tests.test_learn import tiny_config

    U = Region.universe(2)
    src = Region(2, _box(*LEFT).pieces + _box(*RIGHT).pieces)
    V = {
        "S": src,
        "A": _box(0.5, 2.5, 2.5, 4.5),
        "B": _box(5.5, 2.5, 7.5, 4.5),
        "T": _box(0.5, 4.0, 7.5, 5.5),
        "G": _box(3.0, 6.5, 5.0, 7.5),
    }
    E = {("S", "A"): U, ("A", "T"): U, ("S", "B"): U, ("B", "T"): U, ("T", "G"): U}
    g = AbstractGraph(2, V, E, "S", frozenset({"G"}))
    sw = Switch("S", (("S", "A", "T"), ("S", "B", "T")), ([[1.5, 1.5]], [[6.5, 1.5]]))
    f = envs.edge_env_factory("dirl9", initial=src)
    cfg = tiny_config(edge_horizon=40, edge_timesteps=1024, deterministic=False)
    res = get_learner("dirl", cfg).learn(g, f, switches=[sw], seed=0)
    assert all(res.rollouts[e].successes > 0 for e in [("A", "T"), ("B", "T")])
    pool = res.rollouts[("T", "G")].starts
    assert V["T"].contains(pool).all()
    assert (pool[:, 0] < 4.0).any() and (pool[:, 0] > 4.0).any()


def test_a_join_mixes_arrivals_by_share_and_chain_success() -> None:
    from types import SimpleNamespace

    from refine.learn.joins import _apportion, arrivals, chain_joins

    _, sw = _diamond()
    assert chain_joins([sw]) == {"T": [(sw, 0), (sw, 1)]}
    left, right = np.zeros((5, 2)), np.ones((5, 2))

    def ro(p: float, reach: np.ndarray | None = None) -> object:
        return SimpleNamespace(p_hat=p, successes=int(p * 10), reached_states=reach)

    rollouts = {("S", "A"): ro(1.0), ("A", "T"): ro(0.5, left)}
    rollouts |= {("S", "B"): ro(1.0), ("B", "T"): ro(1.0, right)}
    starts = {"S": np.array([[1.5, 1.5]] * 3 + [[6.5, 1.5]])}  # shares 0.75, 0.25
    rng = np.random.default_rng(0)
    mixed = arrivals(chain_joins([sw])["T"], rollouts, starts, 40, rng)  # type: ignore[arg-type]
    assert mixed is not None and len(mixed) == 40
    assert int((mixed[:, 0] == 0.0).sum()) == 24  # 0.75 * 0.5 against 0.25 * 1.0
    rollouts[("B", "T")] = ro(0.0, right[:0])
    assert arrivals(chain_joins([sw])["T"], rollouts, starts, 40, rng) is None  # type: ignore[arg-type]
    assert _apportion(np.array([0.999, 0.001]), 10) == [9, 1]
    assert sum(_apportion(np.array([0.2, 0.3, 0.5]), 7)) == 7


def _scored(g: AbstractGraph, est: dict[tuple[str, str], float]) -> SimpleNamespace:
    """What the loop's scoring reads of a learner's result, for a plan without switches."""
    path, prod = best_path(g, est)
    plan = None if path is None else Plan.linear(g, path)
    ro = {e: SimpleNamespace(p_hat=p) for e, p in est.items()}
    return SimpleNamespace(rollouts=ro, plan=plan, estimates=est, shares={}, graph=g, product=prod)


def test_an_off_path_edge_is_refined_only_if_its_repair_could_beat_the_best_path() -> None:
    g, _ = _diamond()
    # S -> A -> T at 0.95 * 0.95 = 0.9025; the other branch at best 0.9 * 1 or 1 * 0.3
    est = {("S", "A"): 0.95, ("A", "T"): 0.95, ("S", "B"): 0.9, ("B", "T"): 0.3, ("S", "T"): 0.0}
    res = _scored(g, est)
    assert not could_beat(res, ("B", "T")) and not could_beat(res, ("S", "B"))
    assert could_beat(res, ("S", "T"))  # certain, the direct edge would be the best path
    assert weak_edges(res, 0.99, {}) == [("S", "A"), ("A", "T"), ("S", "T")]  # type: ignore[arg-type]
    tried = {e: p for e, p in est.items() if e not in {("B", "T"), ("S", "B")}}
    assert weak_edges(res, 0.99, tried) == []  # type: ignore[arg-type]
    assert "2 off the best plan could not beat its product 0.902" in stop_reason(
        res,  # type: ignore[arg-type]
        0.99,
        tried,
    )
    # with S -> B near certain, repairing B -> T could beat the path: it is refined
    res = _scored(g, est | {("S", "B"): 0.99})
    assert weak_edges(res, 0.99, tried) == [("B", "T")]  # type: ignore[arg-type]
    # an edge not learned yet (its tail never reached) counts as certain in the bound
    res = _scored(g, {e: p for e, p in est.items() if e != ("B", "T")})
    assert could_beat(res, ("S", "B"))
    # every edge at p: nothing to say but that
    res = _scored(g, dict.fromkeys(est, 0.995))
    assert stop_reason(res, 0.99, {}) == "every learned edge reaches p = 0.99"  # type: ignore[arg-type]


def test_the_stop_and_the_scores_say_what_was_measured() -> None:
    g, _ = _diamond()
    # no path at all: the edges out of S never succeed; A -> T and B -> T cannot make one
    est = {("S", "A"): 0.0, ("A", "T"): 0.5, ("S", "B"): 0.0, ("B", "T"): 0.4, ("S", "T"): 0.0}
    res = _scored(g, est)
    tried = {e: p for e, p in est.items() if e[0] == "S"}
    assert weak_edges(res, 0.99, tried) == []  # type: ignore[arg-type]
    why = stop_reason(res, 0.99, tried)  # type: ignore[arg-type]
    assert "no path has positive estimates" in why and "2 edges" in why, why
    assert "beat its product" not in why
    # a route that improves on 0 by less than 0.0005 is not logged as "0.000 > 0.000"
    assert versus(0.0004, 0.0) == ("0.0004", "0.0000")
    assert versus(0.5, 0.25) == ("0.500", "0.250")
    assert versus(0.1, 0.1) == ("0.100", "0.100")


def test_ties_go_first_to_the_edges_a_paper_procedure_can_refine() -> None:
    g, _ = _diamond()
    est = {("S", "A"): 1.0, ("A", "T"): 0.0, ("S", "B"): 0.0, ("B", "T"): 1.0, ("S", "T"): 0.2}
    res = _scored(g, est)
    asked: list[tuple[str, str]] = []

    def paper(e: tuple[str, str]) -> bool:
        asked.append(e)
        return e == ("S", "B")

    # S -> T is the best path (0.2); the two blocked branches tie at 0 off it
    assert weak_edges(res, 0.99, {}) == [("S", "T"), ("A", "T"), ("S", "B")]  # type: ignore[arg-type]
    assert weak_edges(res, 0.99, {}, paper) == [("S", "T"), ("S", "B"), ("A", "T")]  # type: ignore[arg-type]
    assert sorted(asked) == [("A", "T"), ("S", "B")]  # an edge with no tie is not asked about


def _two_routes() -> tuple[AbstractGraph, Switch, Switch]:
    """The diamond with a second route out of S: S -> C -> M and S -> D -> M, then M -> T;
    a switch on each route (RouteRefine's branches to T, and later ones to M)."""
    g, to_t = _diamond()
    U = Region.universe(2)
    V = {**g.vertices, "C": _box(1, 3, 2, 4), "D": _box(6, 3, 7, 4), "M": _box(3, 3, 4, 4)}
    E = {**g.edges, ("S", "C"): U, ("C", "M"): U, ("S", "D"): U, ("D", "M"): U, ("M", "T"): U}
    to_m = Switch("S", (("S", "C", "M"), ("S", "D", "M")), to_t.anchors)
    return AbstractGraph(2, V, E, "S", frozenset({"T"})), to_t, to_m


def test_a_vertex_keeps_a_switch_per_route_and_the_plan_picks_among_them() -> None:
    g, to_t, to_m = _two_routes()
    # branches to M beside the branches to T: both live; new branches to T replace the old
    assert live_switches(g, [to_t, to_m]) == [to_t, to_m] and to_t.key != to_m.key
    again = Switch("S", to_t.chains[::-1], to_t.anchors[::-1])
    assert live_switches(g, [to_t, to_m, again]) == [to_m, again]
    est = {e: 1.0 for e in g.edges} | {("S", "A"): 0.9, ("S", "B"): 0.5, ("S", "T"): 0.0}
    shares = {to_t.key: np.array([0.5, 0.5]), to_m.key: np.array([0.5, 0.5])}
    # the route to T at 0.7; to M at 0.95 (the first hops from their own groups only)
    plan, value = best_plan(g, est | {("S", "C"): 0.95, ("S", "D"): 0.95}, [to_t, to_m], shares)
    assert plan is not None and plan.switches == [to_m] and value == pytest.approx(0.95)
    plan, value = best_plan(g, est | {("S", "C"): 0.5, ("S", "D"): 0.5}, [to_t, to_m], shares)
    assert plan is not None and plan.switches == [to_t] and value == pytest.approx(0.7)
    # a chain's first hop is never a way for all of S's runs, whichever switch it is in
    plan, value = best_plan(g, est | {("S", "C"): 0.0, ("S", "D"): 0.0}, [to_t, to_m], {})
    assert plan is None and value == 0.0


def test_each_chain_starts_from_its_group_beside_another_routes_switch() -> None:
    from refine.learn.session import Session
    from tests.test_learn import tiny_config

    g, to_t, to_m = _two_routes()
    f = envs.edge_env_factory("dirl9", initial=g.vertices["S"])
    s = Session("dirl", g, f, tiny_config(), [to_t, to_m])
    s.starts["S"] = np.array([[1.5, 1.5]] * 3 + [[6.5, 1.5]])
    for head, left in (("A", True), ("B", False), ("C", True), ("D", False)):
        pool = s.job(("S", head)).pool
        assert pool is not None and ((pool[:, 0] < 4.0) == left).all(), head
    assert {k: v.tolist() for k, v in s.shares().items()} == {
        to_t.key: [0.75, 0.25],
        to_m.key: [0.75, 0.25],
    }
