"""Panda reach with an invisible wall."""

from __future__ import annotations

import numpy as np
import pytest

from envs.errors import EnvError
from envs.panda import PANDA_REGIONS, PANDA_SPEC, WALL, PandaWallEnv, segment_hits_box
from envs.panda.env import SET_TOLERANCE, START_POINT
from envs.rooms.task import BoxReachTask


@pytest.fixture(scope="module")
def env() -> PandaWallEnv:
    e = PandaWallEnv()
    yield e  # type: ignore[misc]
    e.close()


def test_wall_blocks_and_is_invisible(env: PandaWallEnv) -> None:
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,)  # ee xyz + target xyz: nothing about the wall
    for _ in range(20):
        obs, *_rest, info = env.step(np.array([0.0, 1.0, 0.0], np.float32))
    assert info["blocked"] and env.state[1] < WALL[0][1]
    # over the top works
    for _ in range(12):
        env.step(np.array([0.0, 0.0, 1.0]))
    for _ in range(20):
        env.step(np.array([0.0, 1.0, 0.0]))
    assert env.state[1] > WALL[1][1] and env.state[2] > WALL[1][2]


def test_deterministic(env: PandaWallEnv) -> None:
    def run() -> np.ndarray:
        env.reset(seed=0, options={"state": [0.45, -0.2, 0.2]})
        rng = np.random.default_rng(1)
        return np.array([env.step(rng.uniform(-1, 1, 3))[0] for _ in range(30)])

    np.testing.assert_array_equal(run(), run())


def test_bad_input_and_task(env: PandaWallEnv) -> None:
    with pytest.raises(EnvError):
        env.reset(options={"state": [0.5, 0.0, 0.2]})  # inside the wall
    with pytest.raises(EnvError):
        env.reset(options={"state": [2.0, 0.0, 0.2]})
    env.reset()
    with pytest.raises(EnvError):
        env.step([np.nan, 0.0, 0.0])
    env.task = BoxReachTask(target=list(PANDA_REGIONS["RED"]))
    try:
        _, r, term, _, _ = env.step([0.0, 0.0, 1.0])
        assert r > 0 and not term
    finally:
        env.task = None
    assert "RED" in PANDA_SPEC and "avoid WALL" in PANDA_SPEC


def test_every_state_the_arm_reached_can_be_set_again(env: PandaWallEnv) -> None:
    # RouteRefine starts walks and hops at states the arm reached; at the workspace's edges 1
    # in 15 of them took more inverse-kinematics passes from home than the reset gave (a
    # panda_wall run at 10k timesteps per edge ended with "not reachable by the arm")
    rng = np.random.default_rng(0)
    reached = [np.array([0.5681331753730774, -0.3485269546508789, 0.5484200716018677])]
    for _ in range(8):
        env.reset(options={"state": START_POINT})
        a = rng.uniform(-1, 1, 3)
        for _ in range(50):
            a = rng.uniform(-1, 1, 3) if rng.random() < 0.2 else a
            env.step(a)
            reached.append(env.state.copy())
    for s in reached:
        _, info = env.reset(options={"state": s})
        assert np.linalg.norm(info["state"] - s) <= SET_TOLERANCE


def test_regions_geometry() -> None:
    red, wall = PANDA_REGIONS["RED"][0], PANDA_REGIONS["WALL"][0]
    # part of RED lies inside the wall (unreachable), part above it
    assert red[0][2] < wall[1][2] < red[1][2]
    from envs.rooms.task import in_boxes

    inside_wall = np.array([[0.5, 0.0, 0.2]])
    assert not in_boxes(inside_wall, list(PANDA_REGIONS["NOT_WALL"])).any()
    assert in_boxes(
        np.array([[0.5, -0.2, 0.2], [0.5, 0.0, 0.5]]), list(PANDA_REGIONS["NOT_WALL"])
    ).all()
    lo, hi = np.asarray(WALL[0]), np.asarray(WALL[1])
    assert segment_hits_box(np.array([0.5, -0.2, 0.2]), np.array([0.5, 0.2, 0.2]), lo, hi)
    assert not segment_hits_box(np.array([0.5, -0.2, 0.5]), np.array([0.5, 0.2, 0.5]), lo, hi)


# ---------------------------------------------------------------------------- learners' factory
def test_panda_edge_factory_matches_single_envs() -> None:
    import envs
    from envs.adapters import PandaEdgeEnvFactory
    from envs.edge import EdgeEnvFactory

    f = envs.edge_env_factory("autospec/PandaWall-v0")
    assert isinstance(f, PandaEdgeEnvFactory) and isinstance(f, EdgeEnvFactory)
    assert isinstance(envs.edge_env_factory("panda_wall", horizon=7), PandaEdgeEnvFactory)
    assert f.state_dim == 3 and f.horizon == 100
    rng = np.random.default_rng(0)
    starts = f.initial_states(rng, 3)
    lo, hi = f.start_lo, f.start_hi
    assert np.all((starts >= lo) & (starts <= hi))
    target = np.array([0.5, 0.23, 0.15])
    a = f.make(3, task=None, starts=starts, target=target, seed=0, max_episode_steps=50)
    b = f.make(2, task=None, starts=starts[:2], target=target, seed=1, max_episode_steps=50)
    obs = a.reset()
    b.reset()
    assert obs.shape == (3, 6) and np.allclose(f.states(a), starts, atol=5e-3)
    singles = []
    for s in starts:
        e = PandaWallEnv()
        e.reset(options={"state": s, "target": target})
        singles.append(e)
    try:
        for _ in range(6):  # interleave two vec envs on the factory's one arm
            act = rng.uniform(-1, 1, size=(3, 3)).astype(np.float32)
            a.step(act)
            b.step(act[:2])
            for e, u in zip(singles, act, strict=True):
                e.step(u)
        assert np.allclose(f.states(a), [e.state for e in singles])
        assert np.allclose(f.states(b), f.states(a)[:2])
    finally:
        for e in singles:
            e.close()
    new = f.set_targets(a, np.tile([0.5, 0.0, 0.45], (3, 1)))
    assert np.allclose(new[:, 3:], [0.5, 0.0, 0.45])
    with pytest.raises(EnvError, match="PandaVecEnv"):
        f.states(
            envs.edge_env_factory("dirl9").make(
                1,
                task=None,
                starts=np.array([[2.0, 2.0]]),
                target=np.array([2.0, 2.0]),
                seed=0,
                max_episode_steps=5,
            )
        )
    f.close()


def test_panda_vec_env_task_and_auto_reset() -> None:
    from envs.panda.vec_env import PandaVecEnv

    task = BoxReachTask(target=[((0.0, -1.0, 0.0), (1.0, 1.0, 1.0))])  # all: done at once
    sampler_calls: list[int] = []

    def sampler(rng: np.random.Generator, n: int) -> np.ndarray:
        sampler_calls.append(n)
        return np.tile([0.5, -0.22, 0.15], (n, 1))

    v = PandaVecEnv(
        2, starts=sampler, target=np.array([0.5, 0.2, 0.15]), task=task, max_episode_steps=3, seed=0
    )
    try:
        v.reset()
        _, rew, done, infos = v.step(np.zeros((2, 3), np.float32))
        assert done.all() and np.all(rew >= 10.0)
        assert all("terminal_observation" in i for i in infos)
        assert not any(i["TimeLimit.truncated"] for i in infos)
        assert len(sampler_calls) == 4  # two resets, two auto-resets
    finally:
        v.close()


def test_panda_learns_end_to_end_with_a_tiny_budget() -> None:
    import envs
    from envs.scenarios import spec_for
    from refine.learn import LearnConfig, PPOConfig, learn

    f = envs.edge_env_factory("panda_wall")
    g = spec_for("panda_wall").compile()
    cfg = LearnConfig(
        ppo=PPOConfig(name="tiny", num_envs=4, n_steps=32, batch_size=64, n_epochs=1),
        edge_timesteps=128,
        eval_every=128,
        n_check=4,
        n_eval=4,
        n_path_eval=4,
        edge_horizon=20,
    )
    res = learn(g, f, "dirl", cfg, seed=0)
    assert set(res.rollouts) <= set(g.edges) and res.rollouts
    for ro in res.rollouts.values():
        assert ro.n == 4 and all(t.shape[1] == 3 and len(t) <= 21 for t in ro.trajectories)
    f.close()
