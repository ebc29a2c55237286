"""Batched rooms env: SB3 VecEnv conventions and exact agreement with the single env."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv

import envs
from envs.errors import EnvError
from envs.rooms import BoxReachTask, RoomsEnv, RoomsVecEnv, box_sampler, choice_sampler
from envs.rooms.dynamics import is_free
from envs.rooms.sampling import RegionSampler
from spectrl.regions import Region


def test_single_and_batched_agree_step_by_step() -> None:
    sc = envs.get_scenario("dirl9")
    n, seed, horizon, steps = 6, 11, 17, 60
    goal = sc.region("R20")
    task = BoxReachTask(target=list(goal), safe=list(sc.region("NOT_R10")))
    start = box_sampler(*sc.region("START")[0])
    target = box_sampler(*sc.region("R22")[0])
    vec = RoomsVecEnv(
        sc.layout, n, task=task, max_episode_steps=horizon, start=start, target=target
    )
    vec.seed(seed)
    vobs = vec.reset()
    singles = [
        RoomsEnv(sc.layout, task=task, max_episode_steps=horizon, start=start, target=target)
        for _ in range(n)
    ]
    sobs = np.stack([e.reset(seed=seed + k)[0] for k, e in enumerate(singles)])
    np.testing.assert_array_equal(vobs, sobs)
    rng = np.random.default_rng(0)
    # drive towards the first room's door so that some episodes terminate early
    bias = np.array([0.8, 0.0])
    n_done = 0
    for _ in range(steps):
        acts = np.clip(bias + 0.6 * rng.standard_normal((n, 2)), -1, 1).astype(np.float32)
        vobs, vrew, vdone, vinfo = vec.step(acts)
        for k, e in enumerate(singles):
            o, r, term, trunc, _ = e.step(acts[k])
            assert vdone[k] == (term or trunc)
            assert vrew[k] == np.float32(r)
            if term or trunc:
                n_done += 1
                np.testing.assert_array_equal(vinfo[k]["terminal_observation"], o)
                assert vinfo[k]["TimeLimit.truncated"] == (trunc and not term)
                o, _ = e.reset()
            else:
                assert "terminal_observation" not in vinfo[k]
            np.testing.assert_array_equal(vobs[k], o)
            np.testing.assert_array_equal(vec.states[k], e.unwrapped.state)
    assert n_done >= n  # auto-reset exercised


def test_vec_env_protocol_and_options() -> None:
    sc = envs.get_scenario("dirl16")
    starts = np.array([[4.0, 4.0], [14.0, 4.0], [4.0, 14.0]])
    vec = RoomsVecEnv(sc.layout, 3, start=starts, seed=0)
    assert isinstance(vec, VecEnv)
    obs = vec.reset()
    assert obs.shape == (3, 4) and obs.dtype == np.float32
    np.testing.assert_array_equal(vec.states, starts)
    vec.set_options([{"state": [24.0, 24.0]}, {}, {"target": [4.0, 4.0]}])
    vec.reset()
    np.testing.assert_array_equal(vec.states[0], [24.0, 24.0])
    np.testing.assert_array_equal(vec.targets[2], [4.0, 4.0])
    assert vec.get_attr("state", indices=[1])[0].tolist() == [14.0, 4.0]
    vec.set_targets([[4.0, 4.0], [14.0, 14.0], [24.0, 24.0]])
    np.testing.assert_array_equal(vec.get_attr("target"), vec.targets)
    vec.set_start(choice_sampler([[4.0, 4.0], [4.5, 4.5]]))
    vec.reset()
    assert set(map(tuple, vec.states.tolist())) <= {(4.0, 4.0), (4.5, 4.5)}
    assert vec.env_is_wrapped(object) == [False] * 3  # type: ignore[arg-type]
    obs, rew, done, infos = vec.step(np.zeros((3, 2), np.float32))
    assert rew.shape == (3,) and done.dtype == bool and len(infos) == 3
    with pytest.raises(EnvError):
        vec.set_start(np.zeros((5, 2)))
    with pytest.raises(EnvError):
        RoomsVecEnv(sc.layout, 2, start=[[9.0, 9.0], [4.0, 4.0]]).reset()
    with pytest.raises(EnvError):
        vec.step(np.full((3, 2), np.nan))


def test_time_limit_truncation_flags() -> None:
    sc = envs.get_scenario("dirl9")
    vec = RoomsVecEnv(sc.layout, 4, max_episode_steps=3, seed=1)
    vec.reset()
    for _ in range(3):
        _, _, done, infos = vec.step(np.zeros((4, 2), np.float32))
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert (vec.steps == 0).all()


def test_sb3_ppo_smoke() -> None:
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    sc = envs.get_scenario("dirl9")
    vec = RoomsVecEnv(sc.layout, 8, max_episode_steps=20, seed=0)
    model = PPO("MlpPolicy", vec, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # else SB3 makes a dir in /tmp
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256  # two updates of 8 envs x 16 steps
    after = model.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in after)  # the updates trained
    act, _ = model.predict(vec.reset(), deterministic=True)
    assert act.shape == (8, 2) and vec.action_space.contains(np.clip(act, -1, 1)[0])


@pytest.mark.parametrize(
    "boxes",
    [
        [((3, 3), (5, 5))],  # one box inside a room: no rejection
        [((6, 2), (12, 6)), ((2, 8), (6, 9))],  # boxes across walls: rejection
    ],
)
def test_batched_resets_draw_what_single_envs_draw(boxes: list[Any]) -> None:
    """A batch of resets is drawn in one call (``RegionSampler.draw_each``) and still equals,
    env for env, the single env's draws from its own generator."""
    sc = envs.get_scenario("dirl9")
    sampler = RegionSampler(sc.layout, Region.boxes(boxes))
    n, seed = 40, 3
    vec = RoomsVecEnv(sc.layout, n, start=sampler, max_episode_steps=1)
    vec.seed(seed)
    vec.reset()
    singles = [RoomsEnv(sc.layout, start=sampler, max_episode_steps=1) for _ in range(n)]
    want = [e.reset(seed=seed + k) and e.unwrapped.state for k, e in enumerate(singles)]
    np.testing.assert_array_equal(vec.states, np.stack(want))
    acts = np.zeros((n, 2), np.float32)
    vec.step(acts)  # every episode is truncated: all envs reset together
    for e in singles:
        e.step(acts[0])
        e.reset()
    np.testing.assert_array_equal(vec.states, np.stack([e.unwrapped.state for e in singles]))
    assert bool(np.all(is_free(sc.layout, vec.states)))
    rngs = [np.random.default_rng(k) for k in range(n)]
    alone = np.concatenate([sampler(np.random.default_rng(k), 1) for k in range(n)])
    np.testing.assert_array_equal(sampler.draw_each(rngs), alone)


def test_a_bad_seed_is_refused_at_the_reset_that_gives_it() -> None:
    # generators are made when first drawn from, but a seed is checked when it is given
    sc = envs.get_scenario("dirl16")
    vec = RoomsVecEnv(sc.layout, 2, start=np.array([[4.0, 4.0], [14.0, 4.0]]))
    vec.seed(-1)
    with pytest.raises(EnvError, match="env 0's seed must be an int >= 0, got -1"):
        vec.reset()
