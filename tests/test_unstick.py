"""Unsticking (refine.learn.unstick): random actions only for runs whose state has stalled, the
same ones for the same seed, wired through run_edge, the run's options and the saved policy."""

from __future__ import annotations

import runpy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import envs
import refine
from refine import RunConfig
from refine.learn import Unstick, run_edge
from refine.learn.unstick import Unsticker
from spectrl.errors import LearnError
from spectrl.regions import Region

ROOT = Path(__file__).resolve().parents[1]
BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)


def _drive(ctl: Unsticker, states: np.ndarray) -> np.ndarray:
    """The actions the controller takes over ``states`` (T, n, d) when the policy says 0."""
    return np.array([ctl(s, np.zeros((len(s), 2), np.float32)) for s in states])


def test_only_a_stalled_run_gets_random_actions_held_for_the_escape() -> None:
    T = 8
    still = np.zeros((T, 1, 2))
    moving = np.arange(T, dtype=float)[:, None, None] * np.ones((T, 1, 2))
    acts = _drive(Unstick(2, 3).controller(2, BOX, seed=0), np.concatenate([still, moving], 1))
    assert not acts[:, 1].any()  # a moving run keeps the policy's actions
    assert not acts[:2, 0].any()  # two unchanged states are not yet a stall
    escape = acts[2:5, 0]
    assert escape.any() and (escape == escape[0]).all()  # one random action, held
    assert (np.abs(acts) <= 1).all()


def test_a_run_that_moves_again_is_left_alone_and_the_seed_fixes_the_draws() -> None:
    states = np.zeros((10, 1, 2))
    states[4:] = 1.0  # moved at step 4 (during the first escape), then stuck again
    a = _drive(Unstick(3, 2).controller(1, BOX, seed=5), states)
    b = _drive(Unstick(3, 2).controller(1, BOX, seed=5), states)
    c = _drive(Unstick(3, 2).controller(1, BOX, seed=6), states)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    hit = a[:, 0].any(axis=1)
    assert hit.tolist() == [False, False, False, True, True, False, False, True, True, False]


@pytest.mark.parametrize(
    "space",
    [BOX, spaces.Box(np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 3.0]), dtype=np.float64)],
)
def test_many_stalled_runs_draw_what_one_by_one_sampling_draws(space: spaces.Box) -> None:
    """All runs that stall at once get their random actions in one call, equal to that many
    ``space.sample()`` calls on the space seeded alike."""
    n = 30
    ctl = Unstick(1, 1).controller(n, space, seed=9)
    ref = Unstick(1, 1).controller(n, space, seed=9).space
    zero = np.zeros((n, space.shape[0]), np.float32)
    ctl(np.zeros((n, 2)), zero)
    got = ctl(np.zeros((n, 2)), zero)  # every run has now stalled for one step
    want = np.stack([ref.sample() for _ in range(n)])
    np.testing.assert_array_equal(got, want.astype(got.dtype))
    assert bool(space.contains(got[0].astype(space.dtype)))


def test_the_rule_refuses_zero_and_the_run_option_maps_to_it() -> None:
    with pytest.raises(LearnError, match="after >= 1 and steps >= 1"):
        Unstick(0, 4)
    assert RunConfig().learn_config().unstick is None
    cfg = RunConfig(unstick=2, unstick_steps=5).learn_config()
    assert cfg.unstick == Unstick(2, 5) and cfg.to_json()["unstick"] == {"after": 2, "steps": 5}
    with pytest.raises(Exception, match="unstick"):
        RunConfig(unstick=-1)


class _IntoTheWall:
    """Full speed straight ahead along -x: into the first wall, and it stays there."""

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.tile(np.array([[-1.0, 0.0]], np.float32), (len(obs), 1))


@pytest.mark.parametrize("rule", [None, Unstick(3, 4)])
def test_run_edge_stays_at_the_wall_without_and_gets_off_it_with(rule: Unstick | None) -> None:
    f = envs.edge_env_factory("dirl9")
    starts = np.array([[4.0, 4.0], [5.0, 3.0]])
    far = Region.box([26.0, 26.0], [27.0, 27.0])
    args = (("u", "v"), far, Region.universe(2), np.array([26.5, 26.5]), starts, 60, 3)
    ro = run_edge(f, _IntoTheWall(), *args, unstick=rule)
    for z in ro.trajectories:
        tail = z[-20:]
        stuck = bool((tail == tail[0]).all())
        assert stuck == (rule is None)
    again = run_edge(f, _IntoTheWall(), *args, unstick=rule)
    pairs = zip(ro.trajectories, again.trajectories, strict=True)
    assert all(np.array_equal(x, y) for x, y in pairs)


def test_the_saved_path_policy_unsticks_as_the_run_did(tmp_path: Path) -> None:
    gym.registry.pop("quickstart/Glide-v0", None)  # the example registers it each run
    example = runpy.run_path(str(ROOT / "examples" / "python_api.py"), run_name="example")
    spec = tmp_path / "glide.toml"
    spec.write_text(example["SPEC"])
    opts = dict(timesteps=2048, n_eval=24, deterministic=True, unstick=1, unstick_steps=2)
    run = refine.autospec(spec, out=tmp_path / "run", **opts)  # type: ignore[arg-type]
    assert run.summary["final"]["best_path"], "the example's spec has a path at 2048 timesteps"
    policy = run.policy()
    assert policy.unstick == Unstick(1, 2)
    assert policy.rollout().p_hat == run.end_to_end  # the run's seed, deterministic actions
    policy.reset()
    assert np.shape(policy.predict(np.zeros(4, np.float32))) == (2,)
