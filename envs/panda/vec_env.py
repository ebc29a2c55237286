"""Batched Panda-wall environment: an SB3 ``VecEnv`` of ``num_envs`` logical
:class:`~envs.panda.env.PandaWallEnv` episodes stepped with one simulated arm.

The Panda env is kinematic (no velocities): an episode is fully described by the end-effector
state, the target, the joint angles and the step count (:meth:`PandaWallEnv.snapshot`). Each
step restores env ``k``'s snapshot into the arm, steps it with env ``k``'s action and stores the
new snapshot -- DummyVecEnv semantics (sequential, identical to ``num_envs`` separate envs) with
one PyBullet client instead of ``num_envs`` of them. The task hook (``(N, 3)`` states, same
protocol as the rooms envs) is applied once per step to the whole batch.

Env ``k`` draws its starts with its own generator, seeded ``seed + k`` (SB3's convention); done
envs reset automatically, with ``infos[k]["terminal_observation"]`` and
``infos[k]["TimeLimit.truncated"]`` as in SB3.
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
from envs.panda.env import PandaWallEnv
from envs.rooms.task import check_task_output
from envs.types import FloatArray, Sampler, TaskFn

#: tries per reset when a sampled start is not reachable by the arm (sampler starts only)
RESAMPLE_TRIES = 10


def _rows(name: str, value: object, n: int) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (3,):
        arr = np.tile(arr, (n, 1))
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
        raise EnvError(f"{name} must be finite with shape (3,) or ({n}, 3), got {arr.shape}")
    return arr.copy()


class PandaVecEnv(VecEnv):
    """``num_envs`` Panda-wall episodes on one arm (see the module docstring).

    ``starts``: a sampler ``(rng, n) -> (n, 3)`` (called with env ``k``'s generator at each of
    its resets) or a ``(num_envs, 3)``/``(3,)`` array; ``target``: ``(3,)`` or ``(num_envs, 3)``.
    ``arm``: the simulated arm to use (shared, e.g. by a factory; not closed by :meth:`close`
    unless the vec env created it).
    """

    def __init__(
        self,
        num_envs: int,
        *,
        starts: Sampler | FloatArray,
        target: FloatArray,
        task: TaskFn | None = None,
        max_episode_steps: int = 100,
        seed: int | None = None,
        arm: PandaWallEnv | None = None,
    ) -> None:
        n = int(num_envs)
        if n < 1:
            raise EnvError("num_envs must be >= 1")
        if int(max_episode_steps) < 1:
            raise EnvError("max_episode_steps must be >= 1")
        self._own_arm = arm is None
        self.arm = arm if arm is not None else PandaWallEnv()
        self.task = task
        self.max_episode_steps = int(max_episode_steps)
        self.start_source: Sampler | FloatArray = (
            starts if callable(starts) else _rows("starts", starts, n))
        self.targets: FloatArray = _rows("target", target, n)
        self._reset_targets = self.targets.copy()
        self.states: FloatArray = np.zeros((n, 3))
        self.joints: FloatArray = np.zeros((n, 7))
        self.steps = np.zeros(n, dtype=np.int64)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        self._actions: NDArray[np.float64] | None = None
        self.render_mode = None
        super().__init__(n, self.arm.observation_space, self.arm.action_space)
        if seed is not None:
            self.seed(seed)

    # -- one logical env on the arm ---------------------------------------------------------
    def _load(self, k: int) -> None:
        self.arm.restore((self.states[k], self.targets[k], self.joints[k], 0))

    def _store(self, k: int) -> None:
        self.states[k] = self.arm.state
        self.joints[k] = self.arm.joints()

    def _reset_one(self, k: int) -> None:
        target = self._reset_targets[k]
        if not callable(self.start_source):
            self.arm.reset(options={"state": self.start_source[k], "target": target})
        else:
            for attempt in range(RESAMPLE_TRIES):
                s = np.asarray(self.start_source(self._rngs[k], 1), np.float64).reshape(3)
                try:
                    self.arm.reset(options={"state": s, "target": target})
                    break
                except EnvError:
                    if attempt == RESAMPLE_TRIES - 1:
                        raise
        self.targets[k] = target
        self.steps[k] = 0
        self._store(k)

    def _obs(self) -> NDArray[np.float32]:
        return np.concatenate([self.states, self.targets], axis=1).astype(np.float32)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> NDArray[np.float32]:
        for k in range(self.num_envs):
            if self._seeds[k] is not None:
                self._rngs[k] = seeding.np_random(self._seeds[k])[0]
            self._reset_one(k)
            self.reset_infos[k] = {"state": self.states[k].copy()}
        self._reset_seeds()
        self._reset_options()
        return self._obs()

    def set_targets(self, targets: object) -> None:
        """Change the current targets of all envs now (``(3,)`` or ``(num_envs, 3)``)."""
        self.targets = _rows("targets", targets, self.num_envs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise EnvError("step_wait called without step_async")
        prev = self.states.copy()
        for k in range(self.num_envs):
            self._load(k)
            self.arm.step(self._actions[k])
            self._store(k)
        self._actions = None
        n = self.num_envs
        if self.task is not None:
            rew, term = check_task_output(self.task(prev, self.states.copy()), n)
        else:
            rew, term = np.zeros(n), np.zeros(n, dtype=bool)
        self.steps += 1
        trunc = (self.steps >= self.max_episode_steps) & ~term
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        if np.any(dones):
            term_obs = self._obs()
            for k in np.flatnonzero(dones).tolist():
                infos[k]["terminal_observation"] = term_obs[k]
                infos[k]["TimeLimit.truncated"] = bool(trunc[k])
                self._reset_one(k)
        return self._obs(), rew.astype(np.float32), dones, infos

    def close(self) -> None:
        if self._own_arm:
            self.arm.close()

    # -- SB3 plumbing -----------------------------------------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        if attr_name == "state":
            return [self.states[k].copy() for k in idx]
        if attr_name == "target":
            return [self.targets[k].copy() for k in idx]
        return [getattr(self, attr_name) for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
