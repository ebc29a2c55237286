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

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from envs.errors import EnvError
from envs.panda.env import PandaWallEnv
from envs.types import BoolArray, FloatArray, ObsArray, Sampler, TaskFn
from envs.vecenv import EdgeVecEnv, Moved

#: tries per reset when a sampled start is not reachable by the arm (sampler starts only)
RESAMPLE_TRIES = 10


def _rows(name: str, value: object, n: int) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (3,):
        arr = np.tile(arr, (n, 1))
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
        raise EnvError(f"{name} must be finite with shape (3,) or ({n}, 3), got {arr.shape}")
    return arr.copy()


class PandaVecEnv(EdgeVecEnv):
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
        self._own_arm = arm is None
        self.arm = arm if arm is not None else PandaWallEnv()
        self.start_source: Sampler | FloatArray = (
            starts if callable(starts) else _rows("starts", starts, n)
        )
        self.targets: FloatArray = _rows("target", target, n)
        self._reset_targets = self.targets.copy()
        self.states: FloatArray = np.zeros((n, 3))
        self.joints: FloatArray = np.zeros((n, 7))
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        super().__init__(
            n,
            self.arm.observation_space,
            self.arm.action_space,
            task=task,
            max_episode_steps=max_episode_steps,
        )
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

    # -- EdgeVecEnv -------------------------------------------------------------------------
    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        out = []
        for k, seed in zip(idx, seeds, strict=True):
            if seed is not None:
                self._rngs[k] = seeding.np_random(seed)[0]
            self._reset_one(k)
            out.append({"state": self.states[k].copy()})
        return out

    def observations(self) -> ObsArray:
        return np.concatenate([self.states, self.targets], axis=1).astype(np.float32)

    def set_targets(self, targets: object) -> None:
        """Change the current targets of all envs now (``(3,)`` or ``(num_envs, 3)``)."""
        self.targets = _rows("targets", targets, self.num_envs)

    def _prepare(self, actions: np.ndarray) -> NDArray[np.float64]:
        return np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def _move(self, actions: NDArray[Any]) -> Moved:
        for k in range(self.num_envs):
            self._load(k)
            self.arm.step(actions[k])
            self._store(k)
        no: BoolArray = np.zeros(self.num_envs, dtype=bool)
        return self.states.copy(), no, no, [{} for _ in range(self.num_envs)]

    def close(self) -> None:
        if self._own_arm:
            self.arm.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "target":
            return [self.targets[k].copy() for k in self._idx(indices)]
        return super().get_attr(attr_name, indices)
