"""Batched rooms environment: a stable-baselines3 ``VecEnv`` stepping all envs in numpy.

Env ``k`` behaves exactly like a :class:`envs.rooms.env.RoomsEnv` reset with seed ``seed + k``
(SB3's convention for ``VecEnv.seed``) and stepped with the same actions, auto-reset included:
each env owns its own generator, used only when that env resets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from envs.errors import EnvError
from envs.rooms.dynamics import observations, step_states_blocked
from envs.rooms.env import (
    PointSource,
    action_space,
    as_point,
    check_free,
    check_point_source,
    check_target,
    draw_point,
    observation_space,
)
from envs.rooms.layout import RoomsLayout
from envs.rooms.task import check_task_output
from envs.types import FloatArray, TaskFn


class RoomsVecEnv(VecEnv):
    """``num_envs`` rooms environments stepped together.

    ``start``/``target``: a :data:`envs.rooms.env.PointSource` -- None (layout default), a
    ``(2,)`` point, a ``(num_envs, 2)`` array (row k for env k) or a sampler ``(rng, n) -> (n, 2)``
    called with env k's generator at each of its resets. ``task``: vectorised reward/termination
    (:class:`envs.rooms.task.TaskFn`) called once per step on all envs. Episodes are truncated
    after ``max_episode_steps`` (default ``layout.horizon``). Done envs reset automatically; their
    last observation is in ``infos[k]["terminal_observation"]`` and ``infos[k]
    ["TimeLimit.truncated"]`` says whether the episode was cut by the horizon (SB3 conventions).
    """

    def __init__(
        self,
        layout: RoomsLayout,
        num_envs: int,
        *,
        task: TaskFn | None = None,
        max_episode_steps: int | None = None,
        start: PointSource = None,
        target: PointSource = None,
        seed: int | None = None,
    ) -> None:
        if not isinstance(layout, RoomsLayout):
            raise EnvError(f"layout must be a RoomsLayout, got {type(layout).__name__}")
        if int(num_envs) < 1:
            raise EnvError("num_envs must be >= 1")
        n = int(num_envs)
        self.layout = layout
        self.task = task
        self.render_mode = None
        self.max_episode_steps = int(layout.horizon if max_episode_steps is None
                                     else max_episode_steps)
        if self.max_episode_steps < 1:
            raise EnvError("max_episode_steps must be >= 1")
        self.start_source = check_point_source("start", start, n)
        self.target_source = check_point_source("target", target, n)
        self.states: FloatArray = np.tile(np.asarray(layout.start_point, np.float64), (n, 1))
        self.targets: FloatArray = np.tile(np.asarray(layout.target_point, np.float64), (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        self._actions: NDArray[np.float64] | None = None
        super().__init__(n, observation_space(layout), action_space())
        if seed is not None:
            self.seed(seed)

    # -- configuration ----------------------------------------------------------------------
    def set_start(self, start: PointSource) -> None:
        """Start source for later resets (explicit reset options still take precedence)."""
        self.start_source = check_point_source("start", start, self.num_envs)

    def set_target(self, target: PointSource) -> None:
        """Target source for later resets (:meth:`set_targets` changes the current ones)."""
        self.target_source = check_point_source("target", target, self.num_envs)

    def set_targets(self, targets: object) -> None:
        """Change the current targets immediately: ``(2,)`` or ``(num_envs, 2)``."""
        arr = np.asarray(targets, dtype=np.float64)
        if arr.shape == (2,):
            arr = np.tile(arr, (self.num_envs, 1))
        if arr.shape != (self.num_envs, 2) or not np.all(np.isfinite(arr)):
            raise EnvError(f"targets must be finite with shape (2,) or ({self.num_envs}, 2)")
        for t in arr:
            check_target(self.layout, t)
        self.targets = arr.copy()

    def set_task(self, task: TaskFn | None) -> None:
        self.task = task

    # -- resets -----------------------------------------------------------------------------
    def _reset_one(self, k: int, options: dict[str, Any]) -> None:
        unknown = set(options) - {"state", "target"}
        if unknown:
            raise EnvError(f"unknown reset options {sorted(unknown)}")
        rng = self._rngs[k]
        if "state" in options:
            state = as_point("options['state']", options["state"])
        else:
            state = draw_point("start", self.start_source, rng, k, self.layout.start_point)
        check_free(self.layout, state, "start state")
        if "target" in options:
            target = as_point("options['target']", options["target"])
        else:
            target = draw_point("target", self.target_source, rng, k, self.layout.target_point)
        check_target(self.layout, target)
        self.states[k] = state
        self.targets[k] = target
        self.steps[k] = 0

    def reset(self) -> NDArray[np.float32]:
        for k in range(self.num_envs):
            if self._seeds[k] is not None:
                self._rngs[k] = seeding.np_random(self._seeds[k])[0]
            self._reset_one(k, self._options[k] or {})
            self.reset_infos[k] = {"state": self.states[k].copy()}
        self._reset_seeds()
        self._reset_options()
        return observations(self.states, self.targets)

    # -- stepping ---------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        act = np.asarray(actions, dtype=np.float64)
        if act.shape != (self.num_envs, 2):
            act = act.reshape(self.num_envs, 2)
        self._actions = act

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise EnvError("step_wait called without step_async")
        prev = self.states
        nxt, _blocked = step_states_blocked(self.layout, prev, self._actions)
        self._actions = None
        n = self.num_envs
        if self.task is not None:
            rew, term = check_task_output(self.task(prev, nxt), n)
        else:
            rew, term = np.zeros(n), np.zeros(n, dtype=bool)
        self.states = nxt
        self.steps += 1
        trunc = (self.steps >= self.max_episode_steps) & ~term
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        if np.any(dones):
            term_obs = observations(nxt, self.targets)
            for k in np.flatnonzero(dones).tolist():
                infos[k]["terminal_observation"] = term_obs[k]
                infos[k]["TimeLimit.truncated"] = bool(trunc[k])
                self._reset_one(k, {})
        obs = observations(self.states, self.targets)
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        return None

    # -- SB3 plumbing -----------------------------------------------------------------------
    def _idx(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._idx(indices)
        if attr_name == "state":
            return [self.states[k].copy() for k in idx]
        if attr_name == "target":
            return [self.targets[k].copy() for k in idx]
        value = getattr(self, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = self._idx(indices)
        if attr_name in ("state", "target"):
            arr = as_point(attr_name, value)
            if attr_name == "state":
                check_free(self.layout, arr, "state")
            else:
                check_target(self.layout, arr)
            for k in idx:
                (self.states if attr_name == "state" else self.targets)[k] = arr
            return
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._idx(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Env k gets seed ``seed + k`` at the next :meth:`reset` (SB3 convention)."""
        return super().seed(seed)
