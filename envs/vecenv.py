"""One base for the package's batched edge environments (rooms, Panda, replayed Gymnasium envs).

Every edge env is ``num_envs`` episodes in spec space (``states``: ``(num_envs, state_dim)``)
with a vectorised task hook (:class:`envs.types.TaskFn`) called once per step on the states
before and after it. What differs between environments is how a batch moves and how an episode
starts; the SB3 conventions are written once here:

* a done env resets at once and its last observation is in ``infos[k]["terminal_observation"]``,
  its last spec-space state in ``infos[k]["terminal_state"]`` (:func:`envs.edge.stepped`);
* ``infos[k]["TimeLimit.truncated"]`` says whether the episode was cut (horizon or the
  environment's own truncation) rather than ended (task or the environment's termination);
* env ``k`` is seeded with ``seed + k`` (``VecEnv.seed``), used at its next reset.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from envs.errors import EnvError
from envs.types import BoolArray, FloatArray, ObsArray, TaskFn, check_task_output

#: what one batch step of the environment returns: states, terminated, truncated, infos
Moved = tuple[FloatArray, BoolArray, BoolArray, list[dict[str, Any]]]


class EdgeVecEnv(VecEnv):
    """Base of the batched edge envs. Subclasses set ``states`` and implement :meth:`_move`,
    :meth:`_start` and :meth:`observations`."""

    states: FloatArray

    def __init__(
        self,
        num_envs: int,
        observation_space: gym.spaces.Space[Any],
        action_space: gym.spaces.Space[Any],
        *,
        task: TaskFn | None,
        max_episode_steps: int,
    ) -> None:
        if int(num_envs) < 1:
            raise EnvError("num_envs must be >= 1")
        if int(max_episode_steps) < 1:
            raise EnvError("max_episode_steps must be >= 1")
        self.task = task
        self.max_episode_steps = int(max_episode_steps)
        self.steps = np.zeros(int(num_envs), dtype=np.int64)
        self.render_mode = None
        self._actions: NDArray[Any] | None = None
        #: envs the caller is done with (see :meth:`hold`)
        self.held: BoolArray | None = None
        super().__init__(int(num_envs), observation_space, action_space)

    def hold(self, mask: BoolArray) -> None:
        """The envs the caller no longer looks at (a rollout's finished runs): :meth:`_move`
        may leave their states as they are. Cleared by :meth:`reset`."""
        self.held = np.asarray(mask, dtype=bool).copy()

    # -- what a subclass provides -------------------------------------------------------------
    @abstractmethod
    def _move(self, actions: NDArray[Any]) -> Moved:
        """Step every env: the new states, the environment's own ``terminated`` and
        ``truncated`` flags (all False where the environment has no episodes of its own) and
        per-env step infos."""

    @abstractmethod
    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        """Start a new episode in each env of ``idx`` (``seeds[i]``: a seed for env
        ``idx[i]``'s generator or None to continue it; ``options[i]``: its reset options);
        returns their reset infos."""

    @abstractmethod
    def observations(self) -> ObsArray:
        """The current observations of all envs."""

    def _prepare(self, actions: np.ndarray) -> NDArray[Any]:
        return np.asarray(actions)

    # -- VecEnv -------------------------------------------------------------------------------
    def reset(self) -> ObsArray:
        self.held = None
        idx = list(range(self.num_envs))
        options = [dict(o or {}) for o in self._options]
        for k, info in zip(idx, self._start(idx, list(self._seeds), options), strict=True):
            self.steps[k] = 0
            self.reset_infos[k] = info
        self._reset_seeds()
        self._reset_options()
        return self.observations()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self._prepare(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise EnvError("step_wait called without step_async")
        acts, self._actions = self._actions, None
        n = self.num_envs
        prev = self.states.copy()
        nxt, env_term, env_trunc, infos = self._move(acts)
        if self.task is not None:
            rew, term = check_task_output(self.task(prev, nxt.copy()), n)
        else:
            rew, term = np.zeros(n), np.zeros(n, dtype=bool)
        self.states = nxt
        self.steps += 1
        ended: BoolArray = term | env_term
        cut: BoolArray = ((self.steps >= self.max_episode_steps) | env_trunc) & ~ended
        dones: BoolArray = ended | cut
        done_idx = np.flatnonzero(dones).tolist()
        if done_idx:
            term_obs = self.observations()
            for k in done_idx:
                infos[k]["terminal_observation"] = term_obs[k]
                infos[k]["terminal_state"] = self.states[k].copy()
                infos[k]["TimeLimit.truncated"] = bool(cut[k])
            fresh = self._start(done_idx, [None] * len(done_idx), [{} for _ in done_idx])
            for k, info in zip(done_idx, fresh, strict=True):
                self.steps[k] = 0
                infos[k].update({key: v for key, v in info.items() if key != "state"})
                self.reset_infos[k] = info
        return self.observations(), rew.astype(np.float32), dones, infos

    def close(self) -> None:
        return None

    # -- SB3 plumbing: the envs are logical, so attributes and methods are the vec env's ------
    def _idx(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._idx(indices)
        if attr_name == "state":
            return [self.states[k].copy() for k in idx]
        value = getattr(self, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._idx(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
