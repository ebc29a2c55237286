"""GymReplayFactory: edges started by replaying the path policy in a plain Gymnasium env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from numpy.typing import NDArray

from envs.edge import EdgeEnvFactory, PrefixEdge, ReplayEdgeEnvFactory
from envs.gym_replay import GymReplayFactory, GymReplayVecEnv
from refine.learn import LearnConfig, PPOConfig, Session, learn
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph
from spectrl.regions import Region

torch.set_num_threads(1)

TINY = PPOConfig(name="tiny", num_envs=4, n_steps=32, batch_size=64, n_epochs=2)
INIT = Region.box([0, 0], [1, 1])
A = Region.box([1.2, -10], [10, 10])
B = Region.box([1.2, 1.2], [10, 10])
GRAPH = AbstractGraph(
    2,
    {"init": INIT, "A": A, "B": B},
    {("init", "A"): Region.universe(2), ("A", "B"): Region.universe(2)},
    "init",
    frozenset({"B"}),
)


class PointMass(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """A 2-D point mass; reset draws a start in [0, 1]^2 and takes no state option."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.pos = np.zeros(2)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError("PointMass cannot restore a state")
        self.pos = self.np_random.uniform(0.0, 1.0, size=2)
        return self.pos.astype(np.float32), {}

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        self.pos = np.clip(self.pos + 0.5 * np.asarray(action, np.float64), -10.0, 10.0)
        return self.pos.astype(np.float32), 0.0, False, False, {"moved": True}


def factory(**kw: Any) -> GymReplayFactory:
    return GymReplayFactory(
        PointMass,
        lambda o: np.asarray(o, np.float64),
        2,
        20,
        (np.array([-10.0, -10.0]), np.array([10.0, 10.0])),
        **kw,
    )


class Const:
    def __init__(self, a: list[float]) -> None:
        self.a = np.asarray(a, np.float32)

    def act(self, obs: NDArray[np.float32], deterministic: bool = True) -> NDArray[np.float32]:
        return np.tile(self.a, (len(obs), 1))


def prefix_edge(policy: Const, target: Region = A) -> PrefixEdge:
    return PrefixEdge(("init", "A"), policy, target, Region.universe(2), np.array([5.0, 0.0]), 20)


def test_protocol_and_vec_env_shapes() -> None:
    f = factory()
    assert isinstance(f, EdgeEnvFactory) and isinstance(f, ReplayEdgeEnvFactory) and f.replays
    init = f.initial_states(np.random.default_rng(0), 5)
    assert init.shape == (5, 2) and INIT.contains(init).all()
    n = 3

    def task(prev: NDArray[np.float64], s: NDArray[np.float64]) -> Any:
        return -np.linalg.norm(s, axis=1), B.contains(s)

    venv = f.make(
        n,
        task=task,
        starts=(prefix_edge(Const([1.0, 0.0])),),
        target=np.array([5.0, 5.0]),
        seed=7,
        max_episode_steps=4,
    )
    assert isinstance(venv, GymReplayVecEnv)
    assert venv.observation_space.shape == (4,) and venv.action_space.shape == (2,)
    obs = venv.reset()
    assert obs.shape == (n, 4) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    assert np.allclose(obs[:, 2:], [5.0, 5.0])
    s0 = f.states(venv)
    assert s0.shape == (n, 2) and A.contains(s0).all()  # handed over inside A
    assert all(venv.reset_infos[k]["replay"]["ok"] for k in range(n))
    assert np.allclose(obs[:, :2], s0)
    saw_done = False
    for _ in range(6):
        obs, rew, dones, infos = venv.step(np.tile([0.0, 0.0], (n, 1)))
        assert obs.shape == (n, 4) and rew.shape == (n,) and rew.dtype == np.float32
        assert dones.shape == (n,) and dones.dtype == bool and len(infos) == n
        for k in np.flatnonzero(dones):
            saw_done = True
            assert infos[k]["terminal_observation"].shape == (4,)
            assert infos[k]["TimeLimit.truncated"] is True
            assert infos[k]["replay"]["ok"] and A.contains(f.states(venv)[k][None])[0]
    assert saw_done
    new = f.set_targets(venv, np.array([[1.0, 2.0]] * n))
    assert new.shape == (n, 4) and np.allclose(new[:, 2:], [1.0, 2.0])
    venv.close()
    # same seed, same starts; the source's edges start from the env's own reset
    a = f.make(2, task=None, starts=init, target=np.zeros(2), seed=3, max_episode_steps=5)
    b = f.make(2, task=None, starts=init, target=np.zeros(2), seed=3, max_episode_steps=5)
    assert np.array_equal(a.reset(), b.reset()) and INIT.contains(f.states(a)).all()


def test_failed_prefix_retries_then_starts_anyway() -> None:
    f = factory(max_replays=3)
    venv = f.make(
        2,
        task=None,
        starts=(prefix_edge(Const([0.0, 0.0])),),
        target=np.zeros(2),
        seed=0,
        max_episode_steps=5,
    )
    venv.reset()
    for k in range(2):
        assert venv.reset_infos[k]["replay"]["ok"] is False
        assert venv.reset_infos[k]["replay"]["attempts"] == 3
        assert venv.reset_infos[k]["replay"]["steps"] == 3 * 20
    with pytest.raises(LearnError, match="Box"):
        _discrete_obs_env()


def _discrete_obs_env() -> None:
    class Disc(PointMass):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = gym.spaces.Discrete(3)  # type: ignore[assignment]

    GymReplayFactory(Disc, lambda o: o, 2, 5).make(
        1, task=None, starts=np.zeros((1, 2)), target=np.zeros(2), seed=0, max_episode_steps=1
    )


def test_session_needs_the_path_to_a_vertex() -> None:
    s = Session("dirl", GRAPH, factory(), LearnConfig(ppo=TINY))
    with pytest.raises(LearnError, match="no path policy to 'A'"):
        s.prefix("A")
    assert s.prefix("init") == ()


def test_dirl_end_to_end_with_replay() -> None:
    f = factory(record_starts=True)
    cfg = LearnConfig(
        ppo=TINY,
        edge_timesteps=256,
        eval_every=128,
        n_check=8,
        n_eval=16,
        n_path_eval=8,
        stop_at=None,
        patience=None,
        deterministic=False,
    )
    res = learn(GRAPH, f, "dirl", cfg, seed=0)
    e1, e2 = ("init", "A"), ("A", "B")
    assert set(res.rollouts) == {e1, e2} and set(res.policies) == {e1, e2}
    for e in (e1, e2):
        ro = res.rollouts[e]
        assert ro.n == 16 and 0.0 <= ro.p_hat <= 1.0 and res.timesteps[e] >= 256
        assert all(t.shape[1] == 2 for t in ro.trajectories)
    assert res.rollouts[e1].p_hat > 0
    assert INIT.contains(res.rollouts[e1].starts).all()
    assert res.best_path in (None, ("init", "A", "B"))
    if res.best_path is not None:
        assert res.end_to_end is not None and res.end_to_end.n == 8
    assert res.starts["A"].shape[1] == 2 and A.contains(res.starts["A"]).all()
    log = f.starts_log
    assert log is not None
    replayed = [(ok, s) for last, ok, s in log if last == e1]
    assert replayed and any(ok for ok, _ in replayed)
    for ok, s in replayed:
        if ok:
            assert A.contains(s[None])[0]
    assert all(INIT.contains(s[None])[0] for last, _, s in log if last is None)
    # evaluation rollouts of the second edge start where the prefix handed over
    ro2 = res.rollouts[e2]
    ok_frac = np.mean([ok for ok, _ in replayed])
    if ok_frac == 1.0:
        assert A.contains(ro2.starts).all()
    summary = res.summary()
    assert [d["edge"] for d in summary["edges"]] == [list(e1), list(e2)]
