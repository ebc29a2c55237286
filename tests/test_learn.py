"""Learners: edge outcomes vs the monitor, edge tasks, DiRL/LSTS end to end with tiny budgets."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import envs
from envs.scenarios import spec_for
from refine.learn import (
    EdgeTask,
    EdgeTrainer,
    LearnConfig,
    PPOConfig,
    Session,
    best_path,
    edge_outcome,
    get_learner,
    learn,
    load_policies,
    make_rollouts,
    run_edge,
    target_point,
    wilson_interval,
)
from refine.learn.measure import measured
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey, satisfies
from spectrl.regions import Region

torch.set_num_threads(1)

TARGET = Region.box([2, 2], [3, 3])
SAFE = Region.box([0, 0], [3, 2.5])
EDGE_GRAPH = AbstractGraph(
    2, {"u": Region.universe(2), "v": TARGET}, {("u", "v"): SAFE}, "u", frozenset({"v"})
)

TINY = PPOConfig(name="tiny", num_envs=8, n_steps=32, batch_size=64, n_epochs=2)


def tiny_config(**kw: object) -> LearnConfig:
    base = dict(
        ppo=TINY,
        edge_timesteps=512,
        eval_every=256,
        n_check=8,
        n_eval=16,
        n_path_eval=16,
        stop_at=None,
        patience=None,
    )
    base.update(kw)
    return LearnConfig(**base)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- outcomes
def test_outcome_hand_made() -> None:
    # reach at index 2, everything before it safe
    z = np.array([[1, 1], [1.5, 2], [2.5, 2.6], [5, 5]])
    assert edge_outcome(z, TARGET, SAFE) == (True, False, 2, -1)
    # the reaching state itself need not be safe (2.5, 2.6 is outside SAFE)
    assert not SAFE.contains(z[2:3])[0]
    # leaves at index 1 before reaching
    z2 = np.array([[1, 1], [1, 2.8], [2.5, 2.5]])
    assert edge_outcome(z2, TARGET, SAFE) == (False, True, -1, 1)
    # start inside the target: success at 0
    assert edge_outcome(np.array([[2.5, 2.2], [0, 0]]), TARGET, SAFE) == (True, False, 0, -1)
    # horizon cuts the reach off
    assert edge_outcome(z, TARGET, SAFE, horizon=1) == (False, False, -1, -1)
    # never leaves, never reaches
    assert edge_outcome(np.array([[1, 1], [1, 1.5]]), TARGET, SAFE) == (False, False, -1, -1)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 4), st.floats(0, 4)), min_size=1, max_size=8), st.integers(0, 8)
)
def test_outcome_agrees_with_monitor(points: list[tuple[float, float]], horizon: int) -> None:
    z = np.array(points, dtype=float)
    ok, left, reach, exit_ = edge_outcome(z, TARGET, SAFE, horizon)
    cut = z[: horizon + 1]
    assert ok == satisfies(EDGE_GRAPH, cut)
    if ok:
        assert satisfies(EDGE_GRAPH, cut[: reach + 1]) and not left and exit_ == -1
        assert reach == 0 or not satisfies(EDGE_GRAPH, cut[:reach])
    if left:
        assert not SAFE.contains(cut[exit_ : exit_ + 1])[0]
        assert SAFE.contains(cut[:exit_]).all()


def test_make_rollouts_fields() -> None:
    S = np.array(
        [
            [[1, 1], [1, 1], [1, 1]],
            [[2.5, 2.5], [1, 2.8], [1, 1.2]],
            [[0, 0], [2.5, 2.6], [1, 1.4]],
        ],
        dtype=float,
    )  # (T+1=3, N=3, 2)
    ro = make_rollouts(("u", "v"), S, TARGET, SAFE)
    assert ro.success.tolist() == [True, False, False]
    assert ro.left_safe.tolist() == [False, True, False]
    assert ro.reach_index.tolist() == [1, -1, -1]
    assert ro.exit_index.tolist() == [-1, 1, -1]
    assert [len(t) for t in ro.trajectories] == [2, 2, 3]
    assert np.allclose(ro.starts, S[0])
    assert np.allclose(ro.reached_states, [[2.5, 2.5]])
    assert np.allclose(ro.exit_states, [[1, 2.8]])
    assert ro.p_hat == pytest.approx(1 / 3)
    lo, hi = ro.ci95()
    assert 0 < lo < 1 / 3 < hi < 1


def test_wilson() -> None:
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)
    assert wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(LearnError, match="successes=3, n=2"):
        wilson_interval(3, 2)


# ---------------------------------------------------------------------------- task
def test_edge_task_reward_and_termination() -> None:
    task = EdgeTask(("u", "v"), TARGET, SAFE, np.array([2.5, 2.5]))
    prev = np.array([[1, 1], [1, 2], [1, 2]], dtype=float)
    now = np.array([[1.5, 1.5], [2.5, 2.7], [1, 2.8]])
    rew, term = task(prev, now)
    assert term.tolist() == [False, True, True]
    assert rew[0] == pytest.approx(0.5)  # signed distance 1 -> 0.5 (max row violation)
    assert rew[1] > 10 and rew[2] < -9
    assert task.distance(np.array([[2.5, 2.5]]))[0] == pytest.approx(-0.5)


# ---------------------------------------------------------------------------- learners
@pytest.fixture(scope="module")
def nine() -> tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]:
    return spec_for("dirl9:spec3").compile(), envs.edge_env_factory("dirl9")


@pytest.mark.parametrize("name", ["dirl", "lsts"])
def test_learner_end_to_end(
    name: str, nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], tmp_path: object
) -> None:
    g, f = nine
    res = learn(g, f, name, tiny_config(log_dir=str(tmp_path)), seed=3)
    assert res.learner == name
    assert set(res.rollouts) <= set(g.edges) and res.rollouts
    for e, ro in res.rollouts.items():
        assert ro.edge == e and ro.n == 16 and ro.horizon == f.horizon
        assert ro.success.shape == (16,) and not (ro.success & ro.left_safe).any()
        assert all(t.shape[1] == 2 and len(t) <= f.horizon + 1 for t in ro.trajectories)
        assert res.timesteps[e] >= 256
    assert 0.0 <= res.product <= 1.0
    assert res.product_ci[0] <= res.product <= res.product_ci[1] or res.best_path is None
    if res.best_path is not None:
        assert res.end_to_end is not None and res.end_to_end.n == 16
        for z, sat in zip(res.end_to_end.trajectories, res.end_to_end.satisfied, strict=True):
            assert sat == satisfies(g, z)
    assert "START" in res.starts
    # one TensorBoard sub-run per trained edge, plus the learner's own scalars
    runs = {p.parent.name for p in tmp_path.rglob("events*")}  # type: ignore[attr-defined]
    assert {f"{a}-to-{b}" for a, b in res.rollouts} | {"learner"} <= runs
    summary = res.summary()
    assert summary["total_timesteps"] == res.total_timesteps


def test_end_to_end_runs_left_out_then_measured_are_the_ones_the_call_makes(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
) -> None:
    g, f = nine
    # a short edge inside the first room: sampled actions reach it at a tiny budget, so there
    # is a plan, and the end-to-end runs draw their actions (the same draws, or they differ)
    V = {"START": g.vertices["START"], "NEAR": Region.box([0.5, 5.5], [7.5, 7.5])}
    sub = g.replace(vertices=V, edges={("START", "NEAR"): Region.universe(2)}, finals=["NEAR"])
    cfg = tiny_config(deterministic=False, seed=2, edge_horizon=40, edge_timesteps=1024)
    learner = get_learner("dirl", cfg)
    inline = learner.learn(sub, f)
    later = learner.learn(sub, f, end_to_end=False)
    assert inline.end_to_end is not None and later.end_to_end is None
    assert later.eval_steps < inline.eval_steps
    done = measured(later, f)
    assert done.end_to_end is not None and done.eval_steps == inline.eval_steps
    assert np.array_equal(done.end_to_end.satisfied, inline.end_to_end.satisfied)
    for x, y in zip(done.end_to_end.trajectories, inline.end_to_end.trajectories, strict=True):
        assert np.array_equal(x, y)
    assert measured(done, f) is done and measured(inline, f) is inline


def test_same_seed_same_result(nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]) -> None:
    g, f = nine
    sub = g.replace(edges={("START", "R20"): g.edges[("START", "R20")]}, finals=["R20"])
    a = learn(sub, f, "dirl", tiny_config(), seed=1)
    b = learn(sub, f, "dirl", tiny_config(), seed=1)
    e = ("START", "R20")
    assert a.timesteps == b.timesteps
    assert np.array_equal(a.rollouts[e].success, b.rollouts[e].success)
    for x, y in zip(a.rollouts[e].trajectories, b.rollouts[e].trajectories, strict=True):
        assert np.array_equal(x, y)
    pa = a.policies[e].model.policy.state_dict()
    pb = b.policies[e].model.policy.state_dict()
    assert all(torch.equal(pa[k], pb[k]) for k in pa)


def test_reuse_and_save_load(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], tmp_path: object
) -> None:
    g, f = nine
    sub = g.replace(edges={("START", "R20"): g.edges[("START", "R20")]}, finals=["R20"])
    first = learn(sub, f, "dirl", tiny_config(), seed=2)
    e = ("START", "R20")
    first.save(tmp_path)  # type: ignore[arg-type]
    loaded = load_policies(tmp_path)  # type: ignore[arg-type]
    assert set(loaded) == {e} and loaded[e].timesteps == first.policies[e].timesteps
    obs = np.random.default_rng(0).uniform(0, 20, size=(5, 4)).astype(np.float32)
    assert np.allclose(loaded[e].act(obs), first.policies[e].act(obs))
    again = learn(sub, f, "dirl", tiny_config(), seed=2, reuse=loaded)
    assert again.reused == frozenset({e}) and again.timesteps[e] == 0
    assert again.rollouts[e].p_hat == first.rollouts[e].p_hat
    with pytest.raises(LearnError, match="not an edge"):
        learn(sub, f, "dirl", tiny_config(), reuse={("R20", "START"): loaded[e]})


def test_best_path_and_names(nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]) -> None:
    g, _ = nine
    est = {("START", "R02"): 0.9, ("R02", "R22"): 0.1, ("START", "R20"): 0.5, ("R20", "R22"): 0.5}
    path, p = best_path(g, est)
    assert path == ("START", "R20", "R22") and p == pytest.approx(0.25)
    assert best_path(g, {}) == (None, 0.0)
    assert get_learner("LSTS", epsilon=0.2).name == "lsts"
    with pytest.raises(LearnError, match="unknown learner 'x'"):
        get_learner("x")
    with pytest.raises(LearnError, match="edge_timesteps must be an integer >= 1, got 0"):
        LearnConfig(edge_timesteps=0)


def test_give_up_on_a_dead_end(nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]) -> None:
    g, f = nine
    e = ("R02", "R22")  # R02 has no door towards R22: the target is never reached
    start = np.tile(target_point(g.vertices["R02"], f.bounds), (4, 1))
    for give_up, expect in ((512, 512), (None, 1024)):
        s = Session("dirl", g, f, tiny_config(edge_timesteps=1024, give_up=give_up))
        s.set_starts("R02", start)
        s.train(e)
        assert s.timesteps[e] == expect and s.never_reached(e)
        assert [c.timesteps for c in s.trainers[e].checks] == list(range(256, expect + 1, 256))
    with pytest.raises(LearnError, match="give_up"):
        LearnConfig(give_up=0)


@pytest.mark.parametrize("keep_best", [True, False])
def test_keep_best_restores_the_best_check(
    keep_best: bool,
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    g, f = nine
    e = ("START", "R20")
    s = Session("dirl", g, f, tiny_config(edge_timesteps=1024, keep_best=keep_best))
    s.set_starts("START", None)
    estimates = iter([0.5, 0.9, 0.2, 0.1])
    seen: list[dict[str, torch.Tensor]] = []

    class Fake:
        def __init__(self, p: float) -> None:
            self.p_hat = p

    def fake_evaluate(self: EdgeTrainer, n: int, salt: str = "") -> Fake:
        sd = s.policies[e].model.policy.state_dict()
        seen.append({k: v.clone() for k, v in sd.items()})
        return Fake(next(estimates))

    monkeypatch.setattr(EdgeTrainer, "evaluate", fake_evaluate)
    s.train(e)
    assert len(seen) == 4
    final = s.policies[e].model.policy.state_dict()
    want = seen[1] if keep_best else seen[3]
    assert all(torch.equal(final[k], want[k]) for k in final)


@pytest.mark.parametrize(
    ("confirm", "stops_at"),
    [(0, 256), (32, 768)],  # without a confirmation the first check at stop_at stops the edge
)
def test_a_check_at_stop_at_is_confirmed_before_the_edge_stops(
    confirm: int,
    stops_at: int,
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    g, f = nine
    e = ("START", "R20")
    cfg = tiny_config(edge_timesteps=1024, stop_at=0.9, confirm=confirm, n_check=8)
    s = Session("dirl", g, f, cfg)
    s.set_starts("START", None)
    # checks (8 rollouts) pass at 256 and 768; the first confirmation (32 rollouts) finds 20
    # successes: pooled (8 + 20) / 40 = 0.7 < 0.9, so training goes on; the second finds 32
    results = iter(
        [
            (8, 8, "check256"),
            (20, 32, "confirm256"),
            (4, 8, "check512"),
            (8, 8, "check768"),
            (32, 32, "confirm768"),
            (16, 16, "eval"),
        ]
    )
    asked: list[tuple[int, str]] = []

    class Fake:
        def __init__(self, k: int, n: int) -> None:
            self.p_hat, self.successes, self.n = k / n, k, n

    def fake_evaluate(self: EdgeTrainer, n: int, salt: str = "") -> Fake:
        asked.append((n, salt))
        if confirm == 0 and salt == "eval":
            return Fake(16, 16)
        k, m, want = next(results)
        assert (m, salt) == (n, want)
        return Fake(k, m)

    monkeypatch.setattr(EdgeTrainer, "evaluate", fake_evaluate)
    s.train(e)
    assert s.timesteps[e] == stops_at
    assert [c.timesteps for c in s.trainers[e].checks][-1] == stops_at
    if confirm:
        assert (32, "confirm256") in asked and (32, "confirm768") in asked
    else:
        assert not any(salt.startswith("confirm") for _, salt in asked)
    with pytest.raises(LearnError, match="confirm"):
        LearnConfig(confirm=-1)


def test_jobs_and_policies_pickle(nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]) -> None:
    """A job (with a trained prefix policy) survives pickling, and the unpickled policy acts
    exactly as the original: what a worker process needs."""
    import pickle

    from refine.learn import EdgeJob, evaluate

    g, f = nine
    sub = g.replace(edges={("START", "R20"): g.edges[("START", "R20")]}, finals=["R20"])
    res = learn(sub, f, "dirl", tiny_config(), seed=2)
    e = ("START", "R20")
    pol = res.policies[e]
    job = Session("dirl", sub, f, tiny_config(seed=2)).job(e)
    back: EdgeJob = pickle.loads(pickle.dumps(job))
    pol2 = pickle.loads(pickle.dumps(pol))
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 4)).astype(np.float32)
    assert np.array_equal(pol.act(obs), pol2.act(obs))
    a = evaluate(job, f, pol, 8, "x")
    b = evaluate(back, f, pol2, 8, "x")
    assert np.array_equal(a.success, b.success)
    assert all(np.array_equal(s, t) for s, t in zip(a.trajectories, b.trajectories, strict=True))


def test_an_edge_short_of_stop_at_is_retrained_and_the_best_attempt_kept(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    from refine.learn.callbacks import Check

    g, f = nine
    e = ("START", "R20")
    outcomes = iter([0.4, 0.9, 0.7])  # best checks of attempts 0, 1, 2

    def fake_train(self: EdgeTrainer, callback: object) -> object:
        self.timesteps += 1000
        self.checks.append(Check(1000, next(outcomes), 1))
        return self.policy

    monkeypatch.setattr(EdgeTrainer, "train", fake_train)
    s = Session("dirl", g, f, tiny_config(restarts=2))
    s.set_starts("START", None)
    s.train(e)
    kept = s.trainers[e]
    assert kept.attempt == 1 and kept.best == 0.9  # the best of the three attempts
    assert s.timesteps[e] == 3000  # every attempt's work is counted
    seeds = {EdgeTrainer(s.job(e), f, a).policy.seed for a in range(3)}
    assert len(seeds) == 3  # each attempt trains from its own seed
    with pytest.raises(LearnError, match="restarts"):
        LearnConfig(restarts=-1)


def test_a_stop_its_confirmation_refuted_is_retrained_and_a_confirmed_one_kept(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    from refine.learn.callbacks import Check

    g, f = nine
    e = ("START", "R20")
    # attempt 0: a check of 1.0 that its confirmation refuted; attempt 1: 0.95, confirmed
    outcomes = iter([(1.0, False), (0.95, True), (0.99, True)])

    def fake_train(self: EdgeTrainer, callback: object) -> object:
        p, confirmed = next(outcomes)
        self.timesteps += 1000
        self.checks.append(Check(1000, p, 1))
        self.reached_stop = confirmed
        return self.policy

    monkeypatch.setattr(EdgeTrainer, "train", fake_train)
    s = Session("dirl", g, f, tiny_config(restarts=3, stop_at=0.9, confirm=32))
    s.set_starts("START", None)
    s.train(e)
    kept = s.trainers[e]
    assert kept.attempt == 1 and kept.reached_stop  # confirmed beats a higher refuted check
    assert s.timesteps[e] == 2000  # no third attempt once one is confirmed


def test_learning_leaves_nothing_in_the_temp_directory(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    g, f = nine
    learn(g, f, "dirl", tiny_config(), seed=0)
    assert not list(tmp_path.glob("SB3-*"))  # SB3's default logger makes one per learn()


def test_a_reused_edge_from_the_same_starts_keeps_its_estimate(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Rolled out again, the same policy from the same starts gives the same rollouts (they
    are seeded): the estimate is taken back instead, its steps booked as before."""
    import refine.learn.session as session_mod

    U = Region.universe(2)
    # big, near targets in the first room: sampled actions reach them at a tiny budget
    V = {"S": Region.box([1, 1], [2, 2]), "A": Region.box([0.5, 2.5], [2.5, 4.5])}
    V["T"] = Region.box([0.5, 4.0], [7.5, 7.5])
    e, e2 = ("S", "A"), ("A", "T")
    sub = AbstractGraph(2, V, {e: U, e2: U}, "S", frozenset({"T"}))
    f = envs.edge_env_factory("dirl9", initial=V["S"])
    cfg = tiny_config(edge_horizon=40, edge_timesteps=1024, deterministic=False)
    first = learn(sub, f, "dirl", cfg, seed=2)
    first.save(tmp_path)
    fresh = learn(sub, f, "dirl", cfg, seed=2, reuse=load_policies(tmp_path))
    calls: list[EdgeKey] = []
    real = session_mod.evaluate

    def counted(job: Any, *a: Any, **kw: Any) -> Any:
        calls.append(job.edge)
        return real(job, *a, **kw)

    monkeypatch.setattr(session_mod, "evaluate", counted)
    again = learn(sub, f, "dirl", cfg, seed=2, reuse=first.policies)
    assert calls == [] and again.reused == frozenset(first.rollouts) == frozenset({e, e2})
    for k in first.rollouts:  # the same numbers as rolling out the loaded copies again
        assert again.rollouts[k] is first.rollouts[k]
        assert np.array_equal(again.rollouts[k].success, fresh.rollouts[k].success)
    assert again.eval_steps == fresh.eval_steps
    # other starts: rolled out again
    other = learn(sub, f, "dirl", cfg, seed=3, reuse=first.policies)
    assert e in calls and other.rollouts[e] is not first.rollouts[e]


def test_a_salted_learn_call_trains_from_other_seeds(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
) -> None:
    """A refinement step that retrains an edge gives it a new attempt: the same edge, starts
    and budget with the step's salt is trained from other seeds, while the estimate's draws
    stay those of the run's seed."""
    from refine.learn.jobs import EdgeJob
    from refine.learn.task import EdgeTask
    from refine.learn.trainer import EdgeTrainer

    g, f = nine
    e = next(e for e in g.edges if e[0] == g.source)
    task = EdgeTask.from_graph(g, e, f.bounds)

    def weights(salt: str) -> torch.Tensor:
        tr = EdgeTrainer(EdgeJob(e, task, tiny_config(salt=salt), 40), f)
        return torch.cat([p.detach().flatten() for p in tr.policy.model.policy.parameters()])

    assert torch.equal(weights(""), weights(""))
    assert not torch.equal(weights(""), weights("step1.1-seq_refine"))
    job = EdgeJob(e, task, tiny_config(), 40)
    salted = EdgeJob(e, task, tiny_config(salt="step1.1-seq_refine"), 40)
    assert job.estimate_key() == salted.estimate_key()


class _Wander:
    """Random actions from its own generator (the same for the same batch of observations)."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng(4)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.rng.uniform(-1, 1, (len(obs), 2)).astype(np.float32)


def test_run_edge_ends_each_run_where_its_whole_trajectory_says() -> None:
    """Runs stop being stepped once they end; their outcomes are still those that
    :func:`make_rollouts` finds in the whole array (ended runs stay where they ended)."""
    f = envs.edge_env_factory("dirl9")
    starts = np.random.default_rng(0).uniform(3.0, 5.0, (60, 2))
    target = Region.box([5.0, 3.0], [6.0, 5.0])
    safe = Region.box([0.0, 0.0], [28.0, 28.0]).difference(Region.box([2.0, 2.0], [3.2, 6.0]))
    ro = run_edge(f, _Wander(), ("u", "v"), target, safe, np.array([5.5, 4.0]), starts, 25, 3)
    last = max(len(z) for z in ro.trajectories)
    padded = np.stack(
        [np.concatenate([z, np.repeat(z[-1:], last - len(z), 0)]) for z in ro.trajectories], 1
    )
    whole = make_rollouts(("u", "v"), padded, target, safe, 25)
    timed_out = ~ro.success & ~ro.left_safe
    assert ro.success.any() and ro.left_safe.any() and timed_out.any()
    for name in ("success", "left_safe", "reach_index", "exit_index"):
        np.testing.assert_array_equal(getattr(ro, name), getattr(whole, name))
    assert all(len(z) == 26 for z, t in zip(ro.trajectories, timed_out, strict=True) if t)


@pytest.mark.parametrize("deterministic", [True, False])
def test_edge_policy_acts_as_sb3_predicts(deterministic: bool) -> None:
    """``EdgePolicy.act`` skips ``predict``'s per-call overhead; its actions (sampled ones
    from the same torch seed) and clipping are SB3's."""
    graph = spec_for("dirl9:spec3").compile()
    s = Session("t", graph, envs.edge_env_factory("dirl9"), LearnConfig(seed=1))
    s.set_starts(graph.source, None)
    pol = s.trainer(("START", "R02")).policy
    obs = np.random.default_rng(0).uniform(-30, 30, (64, 4)).astype(np.float32)
    x = obs if pol.scaler is None else pol.scaler(obs)
    torch.manual_seed(3)
    want, _ = pol.model.predict(x, deterministic=deterministic)
    torch.manual_seed(3)
    got = pol.act(obs, deterministic)
    np.testing.assert_array_equal(got, np.asarray(want, np.float32))
    assert got.dtype == np.float32 and (np.abs(got) <= 1).all()


def test_ppo_settings_for_speed_leave_the_numbers_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    # Adam's multi-tensor step and unchecked distributions are there for speed only: PPO's
    # parameters after training are the per-tensor, checked run's, bit for bit (SB3's own eps
    # included, which it drops once given any optimizer arguments)
    import refine.learn.ppo as ppo_mod

    layout = envs.grid_layout(2, 1, horizon=40)
    task = envs.BoxReachTask(target=[((10.0, 2.0), (12.0, 4.0))])

    def trained() -> torch.Tensor:
        venv = envs.RoomsVecEnv(layout, 8, task=task, start=(3.0, 3.0), target=(11.0, 3.0), seed=1)
        model = ppo_mod.make_ppo(venv, TINY, seed=0)
        model.learn(768)
        return torch.cat([p.detach().flatten() for p in model.policy.parameters()])

    fast = trained()
    monkeypatch.setattr(ppo_mod, "OPTIMIZER_KWARGS", {"foreach": False, "eps": 1e-5})
    # the checked run: validation on (restored after the test), and make_ppo may not switch it off
    dist = torch.distributions.Distribution
    monkeypatch.setattr(dist, "_validate_args", True)
    monkeypatch.setattr(dist, "set_default_validate_args", staticmethod(lambda v: None))
    plain = trained()
    assert dist._validate_args
    assert torch.equal(fast, plain)
    assert not torch.equal(fast, torch.zeros_like(fast))


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_the_actors_own_layers_give_predicts_actions_bit_for_bit(activation: str) -> None:
    """``EdgePolicy.act`` runs an MLP actor's layers as ``addmm`` kernels of its own parameter
    tensors (ELU has none here: SB3's modules run); after the network changes in place (as
    training and warm starts change it) the actions are still ``predict``'s."""
    from stable_baselines3 import PPO

    from refine.learn.policy import EdgePolicy, _actor_layers
    from refine.learn.ppo import FAST

    env = gym.make("MountainCarContinuous-v0")
    act_fn = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}[activation]
    model = PPO("MlpPolicy", env, policy_kwargs={"activation_fn": act_fn}, device="cpu", seed=0)
    pol = EdgePolicy(("u", "v"), model, FAST, np.zeros(2), 10)
    assert (_actor_layers(model.policy) is None) == (activation == "elu")
    obs = np.random.default_rng(0).uniform(-1, 1, (9, 2)).astype(np.float32)
    for _ in range(3):
        for rows in (obs[:1], obs):
            want, _ = model.predict(rows, deterministic=True)
            np.testing.assert_array_equal(pol.act(rows), np.asarray(want, np.float32))
        with torch.no_grad():  # as an optimizer step or load_state_dict does: in place
            for p in model.policy.parameters():
                p.add_(0.1 * torch.randn_like(p))
        first = model.policy.mlp_extractor.policy_net[0]  # and a parameter replaced outright
        first.weight = torch.nn.Parameter(first.weight.detach() * 1.5)
