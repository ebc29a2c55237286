"""Edge environments for any Gymnasium environment: copies stepped as a batch, started from the
environment's own reset, from a restored state, or by replaying the path policy.

docs/DESIGN.md §7: a third-party environment usually cannot restore a state, so an edge out of a
vertex ``u`` other than the source is started by resetting the environment and running the path
policy to ``u`` (the edge policies along the best path, each until its target region is reached)
before handing over to the edge being trained or evaluated. An environment that can restore a
state (a ``set_state(env, state)`` function: the fast path) starts there directly instead, like
the project's own environments. Edges out of the source start from the environment's own reset.

The copies live in an :class:`envs.pool.EnvPool` (made once, reused by every vec env, in this
process or in worker processes); a batch call steps all the copies it names. The edge policies
observe the environment's features (its flattened observation, or a part of it) concatenated
with the target point, so one environment serves every edge.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv

from envs.edge import FactoryBase, Prefix
from envs.gym_vec import GymReplayVecEnv, Memo, ResetPlan, StartRecord, StateFn, StateFnObserve
from envs.pool import EnvPool, EnvRecipe, Observe, SetState
from envs.types import FloatArray, Sampler, TaskFn
from spectrl.errors import LearnError

__all__ = ["GymReplayFactory", "GymReplayVecEnv", "StateFnObserve", "features_space"]


def features_space(space: gym.spaces.Space[Any]) -> gym.spaces.Box:
    """The policy features of a ``Box`` observation space: the flattened box."""
    if not isinstance(space, gym.spaces.Box):
        raise LearnError(f"the environment's observation space must be a Box, got {space}")
    return gym.spaces.Box(
        np.asarray(space.low, np.float64).reshape(-1),
        np.asarray(space.high, np.float64).reshape(-1),
        dtype=np.float64,
    )


class GymReplayFactory(FactoryBase):
    """An :class:`~envs.edge.EdgeEnvFactory` for any Gymnasium environment; without
    ``set_state`` it has the replay extension (``replays = True``).

    * ``make_env()``: a fresh environment (copies are made once and reused, see
      :class:`envs.pool.EnvPool`; ``workers > 0`` puts them in worker processes).
    * ``state_fn(observation)``: the spec-space state, ``(state_dim,)``, of a ``Box``
      observation; or ``observe`` (:data:`~envs.pool.Observe`) with ``features`` (the space of
      the policy features it returns), for any observation space.
    * ``horizon``: the task's episode length in steps; ``bounds``: a box containing every
      reachable state (centres unbounded target regions and bounds the target part of the
      observation space), or ``None``.
    * ``set_state(env, state) -> observation``: restores a spec-space state in a just reset
      copy. With it, starts are restored (array rows or sampler draws) and no prefix is ever
      replayed (``replays = False``). A setter with an ``observation`` parameter is also given
      the policy features these envs recorded at that state (None for a state never visited):
      a start pool's states come back with their velocities.
    * ``max_replays``: resets tried per start before an env starts after a failed prefix
      (``info["replay"]["ok"]`` False).
    * ``record_starts``: keep ``(last prefix edge or None, prefix ok, start state)`` of every
      start in ``self.starts_log`` (for tests and diagnostics).

    Edges out of the source start from the environment's own ``reset(seed=...)``: without a
    setter every start does (samplers and arrays are ignored); with one, a start drawn by
    :meth:`initial_states` (or that sampler itself) is reproduced by resetting with its seed.
    """

    def __init__(
        self,
        make_env: Callable[[], gym.Env[Any, Any]],
        state_fn: StateFn | None,
        state_dim: int,
        horizon: int,
        bounds: tuple[FloatArray, FloatArray] | None = None,
        *,
        max_replays: int = 10,
        record_starts: bool = False,
        set_state: SetState | None = None,
        workers: int = 0,
        observe: Observe | None = None,
        features: gym.spaces.Box | None = None,
    ) -> None:
        if int(max_replays) < 1:
            raise LearnError(f"max_replays must be >= 1, got {max_replays}")
        super().__init__(state_dim, horizon, bounds)
        if observe is None:
            if state_fn is None:
                raise LearnError("give state_fn (a Box observation) or observe and features")
            observe = StateFnObserve(state_fn, state_dim)
        self.make_env = make_env
        self.recipe = EnvRecipe(make_env, observe, set_state, _takes_observation(set_state))
        self.replays = set_state is None
        self.memo = Memo() if set_state is not None else None
        self.workers = int(workers)
        self.max_replays = int(max_replays)
        self.starts_log: list[StartRecord] | None = [] if record_starts else None
        self._features = features
        self._spare: gym.Env[Any, Any] | None = None
        self._pool: EnvPool | None = None
        self._seed_of: dict[bytes, int] = {}

    @property
    def spare(self) -> gym.Env[Any, Any]:
        """A copy in this process (spaces, initial states)."""
        if self._spare is None:
            self._spare = self.make_env()
        return self._spare

    @property
    def pool(self) -> EnvPool:
        if self._pool is None:
            self._pool = EnvPool(self.recipe, self.workers)
        return self._pool

    def features(self) -> gym.spaces.Box:
        if self._features is None:
            self._features = features_space(self.spare.observation_space)
        return self._features

    def initial_states(self, rng: np.random.Generator, n: int) -> FloatArray:
        out: FloatArray = np.zeros((n, self._state_dim))
        for i, s in enumerate(rng.integers(0, 2**31 - 1, size=n).tolist()):
            obs, _ = self.spare.reset(seed=int(s))
            out[i] = self.recipe.observe(obs)[1]
            if not self.replays:
                if len(self._seed_of) > 100_000:
                    self._seed_of.clear()
                self._seed_of[out[i].tobytes()] = int(s)
        return out

    def _planner(
        self, starts: Sampler | FloatArray | Prefix, n: int
    ) -> Callable[[int, np.random.Generator, int | None], ResetPlan] | None:
        """Where each reset starts: None (the environment's own reset) for a replaying
        factory and for the source's own sampler; else a restored state."""
        if self.replays or isinstance(starts, tuple):
            return None
        if callable(starts) and starts == self.initial_states:
            return None
        rows = None if callable(starts) else np.asarray(starts, np.float64).reshape(n, -1)
        sampler = starts if callable(starts) else None

        def plan(k: int, rng: np.random.Generator, seed: int | None) -> ResetPlan:
            if rows is not None:
                s = rows[k]
            else:
                assert sampler is not None
                s = np.asarray(sampler(rng, 1), np.float64).reshape(-1)
            own = self._seed_of.get(s.tobytes())
            if own is not None:
                return None, own
            return (s, self.memo.get(s) if self.memo is not None else None), seed

        return plan

    def make(
        self,
        num_envs: int,
        *,
        task: TaskFn | None,
        starts: Sampler | FloatArray | Prefix,
        target: FloatArray,
        seed: int | None,
        max_episode_steps: int,
    ) -> VecEnv:
        if int(num_envs) < 1:
            raise LearnError("num_envs must be >= 1")
        prefix: Prefix = starts if isinstance(starts, tuple) else ()
        if prefix and not self.replays:
            raise LearnError("this factory restores states; it does not replay prefixes")
        features = self.features()
        return GymReplayVecEnv(
            self.pool,
            features,
            self.spare.action_space,
            self._state_dim,
            int(num_envs),
            prefix=prefix,
            plan=self._planner(starts, int(num_envs)),
            target=np.asarray(target, np.float64),
            task=task,
            max_episode_steps=max_episode_steps,
            max_replays=self.max_replays,
            bounds=self._bounds,
            seed=seed,
            record=self.starts_log,
            memo=self.memo,
        )

    @staticmethod
    def _venv(venv: VecEnv) -> GymReplayVecEnv:
        if not isinstance(venv, GymReplayVecEnv):
            raise LearnError(f"expected a GymReplayVecEnv, got {type(venv).__name__}")
        return venv

    def states(self, venv: VecEnv) -> FloatArray:
        out: FloatArray = self._venv(venv).states.copy()
        return out

    def set_targets(self, venv: VecEnv, targets: FloatArray) -> NDArray[np.float32]:
        return self._venv(venv).set_targets(targets)

    def close(self) -> None:
        if self._spare is not None:
            self._spare.close()
            self._spare = None
        if self._pool is not None:
            self._pool.close()
            self._pool = None


def _takes_observation(fn: object) -> bool:
    """Whether a setter accepts ``observation=`` (a :class:`envs.observe.FunctionRef` is asked
    for the function it names)."""
    import inspect

    target = fn.load() if hasattr(fn, "load") else fn
    if target is None:
        return False
    try:
        params = inspect.signature(target).parameters  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return "observation" in params or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()
    )
