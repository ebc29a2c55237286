"""Training episodes that start at states of failed check runs (refine.learn.hardstarts)."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs.scenarios import spec_for
from refine.learn import LearnConfig, PPOConfig
from refine.learn.hardstarts import CAP, HardStarts
from refine.learn.rollouts import make_rollouts
from refine.learn.session import Session
from refine.learn.task import EdgeTask
from refine.learn.trainer import EdgeTrainer
from spectrl.errors import LearnError
from spectrl.regions import Region

TARGET = Region.box([2, 2], [3, 3])
SAFE = Region.box([0, 0], [3, 2.5])
TASK = EdgeTask(("u", "v"), TARGET, SAFE, np.array([2.5, 2.5]))


def _base(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.zeros((n, 2)) + rng.random((n, 1)) * 1e-3


def _rollouts() -> object:
    # run 0 reaches the target; run 1 passes (1.9, 1.9) closest, overshoots and sticks;
    # run 2 leaves the safe set (its last state is unsafe)
    S = np.array(
        [
            [[1, 1], [1, 1], [0.5, 2]],
            [[2.5, 2.5], [1.9, 1.9], [0.5, 2.4]],
            [[2.5, 2.5], [1.5, 1.0], [0.5, 2.8]],
            [[2.5, 2.5], [1.0, 0.5], [0.5, 2.8]],
        ],
        dtype=float,
    )
    return make_rollouts(("u", "v"), S, TARGET, SAFE)


def test_an_empty_pool_draws_exactly_the_base_starts() -> None:
    h = HardStarts(_base, 0.5)
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(h(a, 5), _base(b, 5))


def test_failed_runs_add_their_states_from_the_closest_approach_on() -> None:
    h = HardStarts(_base, 0.5)
    added = h.add(_rollouts(), TASK, np.random.default_rng(0))  # type: ignore[arg-type]
    P = np.asarray(h.pool)
    assert added == len(P) > 0
    assert SAFE.contains(P).all() and not TARGET.contains(P).any()
    # the run that reached its target adds nothing; the overshoot's tail starts at (1.9, 1.9)
    assert [1.9, 1.9] in P.tolist() and [1.0, 0.5] in P.tolist()
    assert [1.0, 1.0] not in P.tolist()  # before the closest approach
    assert [0.5, 2.8] not in P.tolist()  # unsafe


def test_a_share_of_the_draws_come_from_the_pool_and_the_pool_is_bounded() -> None:
    h = HardStarts(_base, 0.25)
    for _ in range(CAP):
        h.add(_rollouts(), TASK, np.random.default_rng(0))  # type: ignore[arg-type]
    assert len(h.pool) == CAP
    X = h(np.random.default_rng(1), 4000)
    share = float(np.mean(X.max(axis=1) > 0.01))
    assert 0.2 < share < 0.3


def test_training_uses_hard_starts_and_estimates_do_not() -> None:
    g, f = spec_for("dirl9:spec3").compile(), envs.edge_env_factory("dirl9")
    tiny = PPOConfig(name="tiny", num_envs=8, n_steps=32, batch_size=64, n_epochs=2)
    kw = dict(
        ppo=tiny,
        edge_timesteps=512,
        eval_every=256,
        n_check=16,
        n_eval=16,
        n_path_eval=0,
        stop_at=None,
        patience=None,
    )
    with_hard = Session("dirl", g, f, LearnConfig(hard_starts=0.5, **kw))  # type: ignore[arg-type]
    plain = Session("dirl", g, f, LearnConfig(**kw))  # type: ignore[arg-type]
    e = ("START", "R20")
    for s in (with_hard, plain):
        s.set_starts("START", None)
    tr, base = EdgeTrainer(with_hard.job(e), f), EdgeTrainer(plain.job(e), f)
    assert isinstance(tr.hard, HardStarts) and base.hard is None
    tr.chunk(256)
    assert tr.hard.pool  # a tiny budget fails checks, so the pool fills
    assert np.array_equal(
        with_hard.job(e).eval_starts(f, 16, "eval"), plain.job(e).eval_starts(f, 16, "eval")
    )
    with pytest.raises(LearnError, match="hard_starts"):
        LearnConfig(hard_starts=1.0)
