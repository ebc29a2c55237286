"""A tiny Gymnasium environment for the third-party tests, registered when this module is
imported (a spec names the module in ``[env].modules``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray


class TinyPoint(gym.Env[Any, NDArray[np.float32]]):
    """A point in [-4, 4]^2 moved by ``0.5 * action`` (observation bounds ±4.1 in float32, as
    most Gymnasium envs have: not short rationals); reset draws the start uniformly in
    ``[start_lo, start_hi]^2``.
    ``dict_obs``: observe ``{"pos": (x, y), "noise": (1,)}`` instead of a Box; ``end_x``: the
    episode terminates once ``x >= end_x`` (a goal that ends the episode); ``tuple_actions``: an
    action space PPO cannot act in."""

    def __init__(
        self,
        start_lo: float = 0.0,
        start_hi: float = 1.0,
        dict_obs: bool = False,
        end_x: float | None = None,
        tuple_actions: bool = False,
    ) -> None:
        box = gym.spaces.Box(-4.1, 4.1, shape=(2,), dtype=np.float32)
        self.observation_space: gym.spaces.Space[Any] = (
            gym.spaces.Dict({"pos": box, "noise": gym.spaces.Box(0.0, 1.0, (1,), np.float32)})
            if dict_obs
            else box
        )
        self.action_space: gym.spaces.Space[Any] = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        if tuple_actions:
            self.action_space = gym.spaces.Tuple((self.action_space, gym.spaces.Discrete(2)))
        self.lo, self.hi, self.dict_obs = float(start_lo), float(start_hi), dict_obs
        self.end_x = end_x
        self.pos = np.zeros(2)

    def _obs(self) -> Any:
        p = self.pos.astype(np.float32)
        return {"pos": p, "noise": np.zeros(1, np.float32)} if self.dict_obs else p

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(self.lo, self.hi, size=2)
        return self._obs(), {}

    def step(self, action: NDArray[np.float32]) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        self.pos = np.clip(self.pos + 0.5 * a, -4.0, 4.0)
        ended = self.end_x is not None and bool(self.pos[0] >= self.end_x)
        return self._obs(), 0.0, ended, False, {}


def set_state(env: gym.Env[Any, Any], state: NDArray[np.float64]) -> Any:
    """The fast path: put the point at ``state``."""
    u: Any = env.unwrapped
    u.pos = np.asarray(state, np.float64).copy()
    return u._obs()


def set_state_observed(
    env: gym.Env[Any, Any], state: NDArray[np.float64], observation: Any = None
) -> Any:
    """A setter that also takes the features recorded at the state (kept for the test)."""
    env.unwrapped.given = observation  # type: ignore[attr-defined]
    return set_state(env, state)


def bad_set_state(env: gym.Env[Any, Any], state: NDArray[np.float64]) -> Any:
    """A setter that does not restore."""
    return env.unwrapped._obs()  # type: ignore[attr-defined]


def xy(obs: Any) -> NDArray[np.float64]:
    return np.asarray(obs["pos"], np.float64)


if "tinyenvs/Point-v0" not in gym.registry:
    gym.register("tinyenvs/Point-v0", entry_point=TinyPoint, max_episode_steps=40)
