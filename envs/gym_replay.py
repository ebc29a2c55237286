"""Edge environments for any Gymnasium environment, started by replaying the path policy.

docs/DESIGN.md §7: a third-party environment usually cannot restore a state, so an edge out of a
vertex ``u`` other than the source is started by resetting the environment and running the path
policy to ``u`` (the edge policies along the best path, each until its target region is reached)
before handing over to the edge being trained or evaluated. Slower than restoring a state, but
it needs nothing but a Gymnasium environment with a ``Box`` observation space and a map
``state_fn`` from its observations to the coordinates the regions live in.

The edge policies observe the environment's observation concatenated with the target point, so
one environment serves every edge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from envs.edge import FactoryBase, Prefix
from envs.types import FloatArray, ObsArray, Sampler, TaskFn
from envs.vecenv import EdgeVecEnv, Moved
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey
from spectrl.pathfollow import PathFollower

StateFn = Callable[[Any], Any]
#: ``(last edge of the replayed prefix or None, prefix ok, start state)``
StartRecord = tuple[EdgeKey | None, bool, FloatArray]


def _target_space(
    space: gym.spaces.Box, dim: int, bounds: tuple[FloatArray, FloatArray] | None
) -> gym.spaces.Box:
    low = np.asarray(space.low, np.float64).reshape(-1)
    high = np.asarray(space.high, np.float64).reshape(-1)
    if bounds is None:
        tlo, thi = np.full(dim, -np.inf), np.full(dim, np.inf)
    else:
        tlo, thi = np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64)
    return gym.spaces.Box(
        np.concatenate([low, tlo]).astype(np.float32),
        np.concatenate([high, thi]).astype(np.float32),
        dtype=np.float32,
    )


class GymReplayVecEnv(EdgeVecEnv):
    """``num_envs`` Gymnasium environments stepped in turn (DummyVecEnv style) for one edge.

    Observations are ``concat(env observation, target point)`` (float32); ``task`` rewards and
    terminates on the spec-space states ``state_fn(observation)`` (``None``: reward 0, no
    termination); the environment's own termination also ends an episode, and episodes are
    truncated after ``max_episode_steps`` steps or when the environment truncates (SB3
    conventions of :class:`envs.vecenv.EdgeVecEnv`). Each reset runs ``prefix`` (see
    :meth:`_start`); the outcome is in ``reset_infos[k]["replay"]`` (and the step info of an
    auto-reset) as ``{"ok", "attempts", "steps"}``, and ``replay_ok[k]`` says whether env
    ``k``'s current episode started after a successful prefix. Env ``k`` is reset with seed
    ``seed + k`` the first time (SB3 convention) and unseeded afterwards.
    """

    def __init__(
        self,
        envs: Sequence[gym.Env[Any, Any]],
        state_fn: StateFn,
        state_dim: int,
        *,
        prefix: Prefix,
        target: FloatArray,
        task: TaskFn | None,
        max_episode_steps: int,
        max_replays: int,
        bounds: tuple[FloatArray, FloatArray] | None,
        seed: int | None,
        record: list[StartRecord] | None = None,
    ) -> None:
        if not envs:
            raise LearnError("a GymReplayVecEnv needs at least one environment")
        space = envs[0].observation_space
        if not isinstance(space, gym.spaces.Box):
            raise LearnError(f"the environment's observation space must be a Box, got {space}")
        self.envs = list(envs)
        self.state_fn = state_fn
        self.state_dim = int(state_dim)
        self.prefix = tuple(prefix)
        self.max_replays = int(max_replays)
        self.record = record
        n = len(self.envs)
        self.obs_dim = int(np.prod(space.shape))
        self.targets: FloatArray = np.tile(self._point(target), (n, 1))
        self.raw: NDArray[np.float64] = np.zeros((n, self.obs_dim))
        self.states: FloatArray = np.zeros((n, self.state_dim))
        self.replay_ok = np.zeros(n, dtype=bool)
        super().__init__(
            n,
            _target_space(space, self.state_dim, bounds),
            envs[0].action_space,
            task=task,
            max_episode_steps=max_episode_steps,
        )
        if seed is not None:
            self.seed(seed)

    # -- helpers ------------------------------------------------------------------------------
    def _point(self, p: object) -> FloatArray:
        arr: FloatArray = np.asarray(p, dtype=np.float64).reshape(-1)
        if arr.shape != (self.state_dim,):
            raise LearnError(f"a target point must have {self.state_dim} coordinates")
        return arr

    def _state(self, obs: Any) -> FloatArray:
        s: FloatArray = np.asarray(self.state_fn(obs), dtype=np.float64).reshape(-1)
        if s.shape != (self.state_dim,):
            raise LearnError(f"state_fn returned shape {s.shape}, expected ({self.state_dim},)")
        return s

    def _set(self, k: int, obs: Any) -> None:
        self.raw[k] = np.asarray(obs, np.float64).reshape(-1)
        self.states[k] = self._state(obs)

    def _obs(self, idx: Sequence[int] | NDArray[np.int64], targets: FloatArray) -> ObsArray:
        out: ObsArray = np.concatenate([self.raw[idx], targets], axis=1).astype(np.float32)
        return out

    def observations(self) -> ObsArray:
        return self._obs(np.arange(self.num_envs), self.targets)

    def set_targets(self, targets: object) -> ObsArray:
        arr = np.asarray(targets, dtype=np.float64)
        if arr.shape == (self.state_dim,):
            arr = np.tile(arr, (self.num_envs, 1))
        if arr.shape != (self.num_envs, self.state_dim) or not np.all(np.isfinite(arr)):
            raise LearnError(
                f"targets must be finite with shape ({self.num_envs}, {self.state_dim})"
            )
        self.targets = arr.copy()
        return self.observations()

    # -- starting: reset, then replay the prefix ----------------------------------------------
    def _reset_env(self, k: int, seed: int | None) -> None:
        obs, _ = self.envs[k].reset(seed=seed)
        self._set(k, obs)
        self.steps[k] = 0

    def _run_prefix(self, idx: list[int]) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
        """Run the prefix path policy in the envs ``idx`` (just reset); returns whether each
        reached the prefix's last target and how many steps it took."""
        p = self.prefix
        follow = PathFollower(
            [e.target for e in p], [e.safe for e in p], [e.horizon for e in p], len(idx)
        )
        used = np.zeros(len(idx), dtype=np.int64)
        tps = np.array([e.target_point for e in p], dtype=np.float64).reshape(
            len(p), self.state_dim
        )
        while True:
            follow.observe(self.states[idx])
            if not follow.alive.any():
                break
            live = np.flatnonzero(follow.alive)
            rows = [idx[j] for j in live]
            obs = self._obs(rows, tps[follow.segment[live]])
            acts: list[Any] = [None] * len(live)
            for i, e in enumerate(p):
                sel = follow.segment[live] == i
                if sel.any():
                    a = e.policy.act(obs[sel], e.deterministic)
                    for pos, act in zip(np.flatnonzero(sel).tolist(), a, strict=True):
                        acts[pos] = act
            over = np.zeros(len(idx), dtype=bool)
            for pos, j in enumerate(live.tolist()):
                k = idx[j]
                o, _r, term, trunc, _info = self.envs[k].step(self._clip(acts[pos]))
                self._set(k, o)
                used[j] += 1
                over[j] = term or trunc  # the environment's episode is over: nothing to hand over
            follow.stop(over)
            follow.tick()
        return follow.completed, used

    def _clip(self, action: Any) -> Any:
        space = self.action_space
        if isinstance(space, gym.spaces.Box):
            return np.clip(
                np.asarray(action, dtype=space.dtype).reshape(space.shape), space.low, space.high
            )
        return action

    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        """Reset the envs ``idx`` and replay the prefix; an env whose prefix fails is reset and
        replayed again, at most ``max_replays`` attempts in all, then starts where its last
        attempt ended (``ok`` False). Only the first attempt uses the env's seed."""
        info: dict[int, dict[str, Any]] = {k: {"ok": False, "attempts": 0, "steps": 0} for k in idx}
        seed_of = dict(zip(idx, seeds, strict=True))
        pending = list(idx)
        while pending:
            for k in pending:
                self._reset_env(k, seed_of.pop(k, None))
                info[k]["attempts"] += 1
            ok, used = self._run_prefix(pending)
            for k, good, u in zip(pending, ok.tolist(), used.tolist(), strict=True):
                info[k]["ok"] = bool(good)
                info[k]["steps"] += int(u)
            pending = [
                k
                for k, good in zip(pending, ok.tolist(), strict=True)
                if not good and info[k]["attempts"] < self.max_replays
            ]
        for k in idx:
            self.replay_ok[k] = info[k]["ok"]
            if self.record is not None:
                last = self.prefix[-1].edge if self.prefix else None
                self.record.append((last, bool(info[k]["ok"]), self.states[k].copy()))
        return [{"replay": info[k], "state": self.states[k].copy()} for k in idx]

    # -- EdgeVecEnv -------------------------------------------------------------------------
    def _move(self, actions: NDArray[Any]) -> Moved:
        n = self.num_envs
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = []
        for k in range(n):
            o, _r, t, tr, info = self.envs[k].step(self._clip(actions[k]))
            self._set(k, o)
            term[k], trunc[k] = bool(t), bool(tr)
            infos.append(dict(info))
        return self.states.copy(), term, trunc, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # -- SB3 plumbing: these envs are real Gymnasium envs ----------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[k], attr_name) for k in self._idx(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for k in self._idx(indices):
            setattr(self.envs[k], attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return [
            getattr(self.envs[k], method_name)(*method_args, **method_kwargs)
            for k in self._idx(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        out = []
        for k in self._idx(indices):
            env: Any = self.envs[k]
            found = False
            while isinstance(env, gym.Wrapper):
                if isinstance(env, wrapper_class):
                    found = True
                    break
                env = env.env
            out.append(found)
        return out


class GymReplayFactory(FactoryBase):
    """An :class:`~envs.edge.EdgeEnvFactory` (with the replay extension,
    ``replays = True``) for any Gymnasium environment with a ``Box`` observation space.

    * ``make_env()``: a fresh environment (one per env of every vec env made; closed with it).
    * ``state_fn(observation)``: the spec-space state, ``(state_dim,)``.
    * ``horizon``: the task's episode length in steps; ``bounds``: a box containing every
      reachable state (centres unbounded target regions and bounds the target part of the
      observation space), or ``None``.
    * ``max_replays``: resets tried per start before an env starts after a failed prefix
      (``info["replay"]["ok"]`` False).
    * ``record_starts``: keep ``(last prefix edge or None, prefix ok, start state)`` of every
      start in ``self.starts_log`` (for tests and diagnostics).

    Starts that are samplers or arrays are ignored (the environment cannot restore a state):
    every env starts from the environment's own ``reset(seed=...)`` -- the source's edges -- or,
    given a :data:`~envs.edge.Prefix`, from where the replayed path policy hands
    over. :meth:`initial_states` resets a spare environment with seeds drawn from ``rng``.
    """

    replays = True

    def __init__(
        self,
        make_env: Callable[[], gym.Env[Any, Any]],
        state_fn: StateFn,
        state_dim: int,
        horizon: int,
        bounds: tuple[FloatArray, FloatArray] | None = None,
        *,
        max_replays: int = 10,
        record_starts: bool = False,
    ) -> None:
        if int(max_replays) < 1:
            raise LearnError(f"max_replays must be >= 1, got {max_replays}")
        super().__init__(state_dim, horizon, bounds)
        self.make_env = make_env
        self.state_fn = state_fn
        self.max_replays = int(max_replays)
        self.starts_log: list[StartRecord] | None = [] if record_starts else None
        self._spare: gym.Env[Any, Any] | None = None

    def initial_states(self, rng: np.random.Generator, n: int) -> FloatArray:
        if self._spare is None:
            self._spare = self.make_env()
        out: FloatArray = np.zeros((n, self._state_dim))
        for i, s in enumerate(rng.integers(0, 2**31 - 1, size=n).tolist()):
            obs, _ = self._spare.reset(seed=int(s))
            out[i] = np.asarray(self.state_fn(obs), np.float64).reshape(-1)
        return out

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
        return GymReplayVecEnv(
            [self.make_env() for _ in range(int(num_envs))],
            self.state_fn,
            self._state_dim,
            prefix=prefix,
            target=np.asarray(target, np.float64),
            task=task,
            max_episode_steps=max_episode_steps,
            max_replays=self.max_replays,
            bounds=self._bounds,
            seed=seed,
            record=self.starts_log,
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
