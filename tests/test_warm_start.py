"""Warm starts (LearnConfig.warm_start): a hop starts from the network of the edge its source
was reached by, where that network already reaches the hop's target; otherwise, and for a bet
that ends short of ``stop_at``, from PPO's own initialisation."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
import torch

import envs
from envs.scenarios import spec_for
from refine.config import RunConfig
from refine.learn import EdgeTrainer, LearnConfig, PPOConfig
from refine.learn.callbacks import Check
from refine.learn.policy import load_params, warm_params
from refine.learn.session import Session
from refine.learn.trainer import best_of_restarts
from spectrl.errors import AutoSpecError, LearnError
from spectrl.graph import AbstractGraph

torch.set_num_threads(1)

TINY = PPOConfig(name="tiny", num_envs=8, n_steps=32, batch_size=64, n_epochs=2)
FIRST, HOP = ("START", "R20"), ("R20", "R22")


def tiny(**kw: object) -> LearnConfig:
    base: dict[str, object] = dict(
        ppo=TINY, edge_timesteps=512, eval_every=256, n_check=8, n_eval=16, n_path_eval=16
    )
    return LearnConfig(**{**base, "stop_at": None, "patience": None, **kw})  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def nine() -> tuple[AbstractGraph, envs.RoomsEdgeEnvFactory]:
    return spec_for("dirl9:spec3").compile(), envs.edge_env_factory("dirl9")


def session(nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], **kw: object) -> Session:
    """A session that has trained FIRST and starts HOP (a hop: it has a horizon of its own)
    from FIRST's arrivals."""
    g, f = nine
    s = Session("dirl", g, f, tiny(**kw), horizons={HOP: 40})
    s.set_starts("START", None)
    s.train(FIRST)
    s.final_eval(FIRST)
    s.set_starts("R20", g.vertices["R20"].sample(8, np.random.default_rng(0)), via=FIRST)
    return s


def params(t: EdgeTrainer) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in t.policy.model.policy.state_dict().items()}


@dataclass
class Fake:
    p_hat: float
    successes: int = 0
    n: int = 8
    trajectories: tuple[np.ndarray, ...] = ()


def test_a_hop_is_offered_the_network_its_source_was_reached_by(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
) -> None:
    s = session(nine, warm_start=True)
    init = s.job(HOP).init
    assert init is not None
    first = s.policies[FIRST].model.policy.state_dict()
    for k, v in init.items():
        want = np.zeros_like(v) if k == "log_std" else first[k].numpy()
        assert np.array_equal(v, want), k  # the noise is reset, the rest copied
    assert s.job(FIRST).init is None  # not a hop
    assert session(nine).job(HOP).init is None  # warm starts off (the default)


def test_the_offered_network_is_kept_only_where_it_reaches_the_target(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = session(nine, warm_start=True, warm_gate=0.5)
    job = s.job(HOP)
    assert job.init is not None
    cold = params(EdgeTrainer(dataclasses.replace(job, init=None), s.factory))
    for p, kept in ((0.75, True), (0.25, False)):
        monkeypatch.setattr(EdgeTrainer, "evaluate", lambda self, n, salt, p=p: Fake(p))
        t = EdgeTrainer(job, s.factory)
        assert t.warm_p == p
        got = params(t)
        want = job.init if kept else cold
        assert all(np.array_equal(got[k], want[k]) for k in want)  # cold: PPO's own, exactly
        assert (t.warm is not None) == kept and (t.checks == [Check(0, p, 0)]) == kept


def test_an_offered_network_at_stop_at_is_not_trained(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = session(nine, warm_start=True, stop_at=0.9)
    monkeypatch.setattr(EdgeTrainer, "evaluate", lambda self, n, salt: Fake(1.0, 8))
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.reached_stop and t.timesteps == 0 and t.attempt == 0


def test_a_warm_start_short_of_stop_at_is_trained_again_from_ppos_own_start(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = session(nine, warm_start=True, stop_at=0.99)
    plain = session(nine, stop_at=0.99)
    outcomes = iter([0.7, 0.8])  # the warm attempt, then the cold one

    def fake_train(self: EdgeTrainer, callback: object) -> object:
        self.timesteps += 1000
        self.checks.append(Check(1000, next(outcomes), 1))
        return self.policy

    monkeypatch.setattr(EdgeTrainer, "evaluate", lambda self, n, salt: Fake(0.6))
    monkeypatch.setattr(EdgeTrainer, "train", fake_train)
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.attempt == 1 and t.warm is None and t.best == 0.8 and t.timesteps == 2000
    # without a warm start, no restart (restarts = 0)
    outcomes = iter([0.7])
    cold = best_of_restarts(EdgeTrainer(plain.job(HOP), s.factory), [])
    assert cold.attempt == 0 and cold.timesteps == 1000


def test_a_warm_start_short_of_stop_at_has_half_the_budget_then_a_cold_one_the_whole(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = session(nine, warm_start=True, stop_at=0.99, edge_timesteps=1024)
    monkeypatch.setattr(EdgeTrainer, "evaluate", lambda self, n, salt: Fake(0.6, 5))
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.attempt == 0 and t.warm is not None  # equal best checks: the first attempt stays
    assert t.timesteps == 512 + 1024  # the bet's half, then the cold attempt's whole budget


def test_a_warm_started_hop_trains_from_its_check_and_reproduces(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
) -> None:
    runs = []
    for _ in range(2):
        s = session(nine, warm_start=True, warm_gate=0.0)  # always take the offered network
        s.train(HOP)
        t = s.trainers[HOP]
        assert t.warm is not None and t.checks[0] == t.warm and t.timesteps == 512
        runs.append((params(t), s.final_eval(HOP).success))
    (a, sa), (b, sb) = runs
    assert all(np.array_equal(a[k], b[k]) for k in a) and np.array_equal(sa, sb)


def test_parameters_of_another_shape_are_refused(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
) -> None:
    s = session(nine)
    bigger = session(nine, ppo=TINY.replace(net_arch=(32,)))
    with pytest.raises(LearnError, match="cannot start a network of shapes"):
        load_params(s.policies[FIRST].model, warm_params(bigger.policies[FIRST]))
    with pytest.raises(LearnError, match="warm_gate must be in"):
        LearnConfig(warm_gate=1.5)


def test_runs_start_warm_by_default_and_older_runs_resume_cold() -> None:
    assert RunConfig().learn_config().warm_start
    assert not RunConfig(warm_start=False).learn_config().warm_start
    assert not RunConfig.from_json({"seed": 1}).warm_start  # a run.json from before the option


def confirming(
    captured: dict[str, dict[str, np.ndarray]],
    confirms: dict[int, int],
    checks: dict[int, float] | None = None,
) -> object:
    """An ``evaluate`` whose check after ``t`` timesteps is ``checks[t]`` (all pass, 8 of 8,
    without ``checks``; else 0.5) and whose confirmation then has ``confirms[t]`` (else 6)
    successes of 8; the network at each confirmation is kept."""

    def evaluate(self: EdgeTrainer, n: int, salt: str) -> Fake:
        if salt.startswith("confirm"):
            t = int(salt.removeprefix("confirm"))
            captured[salt] = params(self)
            k = confirms.get(t, 6)
            return Fake(k / 8, k, 8)
        if checks is not None and salt.startswith("check"):
            p = checks.get(int(salt.removeprefix("check")), 0.5)
            return Fake(p, int(p * 8), 8)
        return Fake(1.0, 8, 8)

    return evaluate


def test_a_warm_start_confirmed_at_keep_at_is_kept_not_trained_again(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    captured: dict[str, dict[str, np.ndarray]] = {}
    kw = dict(warm_start=True, stop_at=0.99, confirm=8, edge_timesteps=1024)
    s, off = session(nine, **kw, hop_keep_at=0.9), session(nine, **kw)
    # the offered network: 8 of 8, then 7 of 8 confirming (15/16 = 0.9375, short of 0.99)
    monkeypatch.setattr(EdgeTrainer, "evaluate", confirming(captured, {0: 7}))
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.settled and not t.reached_stop and t.attempt == 0 and t.warm is not None
    assert t.timesteps == 512  # half the budget, and no cold attempt after it
    got, want = params(t), captured["confirm0"]
    assert all(np.array_equal(got[k], want[k]) for k in want)  # the network it confirmed
    # without keep_at, the same bet is lost and the hop trained again from PPO's start
    lost = best_of_restarts(EdgeTrainer(off.job(HOP), off.factory), [])
    assert not lost.settled and lost.timesteps == 512 + 1024


def test_a_hop_confirmed_at_keep_at_stops_at_half_its_budget_with_that_network(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    captured: dict[str, dict[str, np.ndarray]] = {}
    s = session(nine, stop_at=0.99, confirm=8, edge_timesteps=1024, hop_keep_at=0.9)
    # 15/16 after 256 timesteps, 14/16 after 512: the better confirmation is the earlier one
    monkeypatch.setattr(EdgeTrainer, "evaluate", confirming(captured, {256: 7, 512: 6}))
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.settled and t.timesteps == 512 and t.best_confirmed() == 15 / 16
    got, want = params(t), captured["confirm256"]
    assert all(np.array_equal(got[k], want[k]) for k in want)
    assert not all(np.array_equal(got[k], captured["confirm512"][k]) for k in want)
    # not a hop: keep_at is the hops' only (hop_keep_at), so it trains its whole budget
    first = best_of_restarts(EdgeTrainer(s.job(FIRST), s.factory), [])
    assert not first.settled and first.timesteps == 1024


def test_a_settled_hop_keeps_its_best_confirmation_not_its_best_check(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    captured: dict[str, dict[str, np.ndarray]] = {}
    s = session(nine, stop_at=0.99, confirm=8, edge_timesteps=2048, hop_keep_at=0.9)
    # checks of 1.0 after 256 and 512 timesteps (confirmed at 13/16 and 15/16), then 0.5: the
    # best check is the first (KeepBest restores it), the best confirmation the second
    checks = {256: 1.0, 512: 1.0}
    monkeypatch.setattr(EdgeTrainer, "evaluate", confirming(captured, {256: 5, 512: 7}, checks))
    t = best_of_restarts(EdgeTrainer(s.job(HOP), s.factory), [])
    assert t.settled and t.timesteps == 1024 and t.best_confirmed() == 15 / 16
    got, want, other = params(t), captured["confirm512"], captured["confirm256"]
    assert all(np.array_equal(got[k], want[k]) for k in want)
    assert not all(np.array_equal(got[k], other[k]) for k in want)


def test_keeping_confirmed_hops_is_an_option_off_by_default() -> None:
    assert RunConfig().learn_config().hop_keep_at is None
    assert RunConfig.from_json({"seed": 1}).hop_keep == 0.0  # a run recorded before it
    assert RunConfig(hop_keep=0.995).learn_config().hop_keep_at == 0.995
    for bad in ({"hop_keep": 0.999}, {"hop_keep": 0.9, "confirm": 0}):  # would do nothing
        with pytest.raises(AutoSpecError, match="needs confirm > 0 and a value below"):
            RunConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(AutoSpecError, match="hop_keep"):
        RunConfig(hop_keep=1.5)
    with pytest.raises(LearnError, match="hop_keep_at must be in"):
        LearnConfig(hop_keep_at=0.0)


def test_an_edge_stopped_at_a_confirmed_check_keeps_that_network_not_a_refuted_better_one(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory], monkeypatch: pytest.MonkeyPatch
) -> None:
    captured: dict[str, dict[str, np.ndarray]] = {}
    s = session(nine, stop_at=0.85, confirm=8, edge_timesteps=2048)
    # a check of 1.0 after 256 timesteps refuted (13/16 < 0.85), one of 7/8 after 512
    # confirmed (15/16): the run stops there, below its best check, with the confirmed network
    checks = {256: 1.0, 512: 0.875}
    monkeypatch.setattr(EdgeTrainer, "evaluate", confirming(captured, {256: 5, 512: 8}, checks))
    t = best_of_restarts(EdgeTrainer(s.job(FIRST), s.factory), [])
    assert t.reached_stop and t.timesteps == 512 and t.best == 1.0
    got, want, refuted = params(t), captured["confirm512"], captured["confirm256"]
    assert all(np.array_equal(got[k], want[k]) for k in want)
    assert not all(np.array_equal(got[k], refuted[k]) for k in want)
