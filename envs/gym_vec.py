"""The batched edge env on copies of a Gymnasium environment (:mod:`envs.gym_replay` makes
them): starts from the environment's own reset, from a restored state, or after replaying the
path policy; steps its copies as one batch through an :class:`envs.pool.EnvPool`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from envs.edge import Prefix
from envs.pool import EnvPool
from envs.types import FloatArray, ObsArray, TaskFn
from envs.vecenv import EdgeVecEnv, Moved
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey
from spectrl.pathfollow import PathFollower

StateFn = Callable[[Any], Any]
#: ``(last edge of the replayed prefix or None, prefix ok, start state)``
StartRecord = tuple[EdgeKey | None, bool, FloatArray]
#: the start of a reset (None: the environment's own reset; else the spec-space state to restore
#: and the features recorded there) and its seed
ResetPlan = tuple[tuple[FloatArray, FloatArray | None] | None, int | None]


class Memo:
    """The policy features last seen at each visited spec-space state (keyed by the state's
    bytes), so that a restore can hand the setter more than the spec's coordinates (a maze
    ball's velocity): the learners' start pools are states these envs reported."""

    def __init__(self, most: int = 250_000) -> None:
        self.most = int(most)
        self.seen: dict[bytes, FloatArray] = {}
        self.older: dict[bytes, FloatArray] = {}  # the generation before: the last `most` stay

    def add(self, states: FloatArray, features: FloatArray) -> None:
        if len(self.seen) >= self.most:
            self.older, self.seen = self.seen, {}
        for s, f in zip(states, features, strict=True):
            self.seen[s.tobytes()] = f.copy()

    def get(self, state: FloatArray) -> FloatArray | None:
        key = np.asarray(state, np.float64).tobytes()
        found = self.seen.get(key)
        return found if found is not None else self.older.get(key)


class StateFnObserve:
    """:data:`~envs.pool.Observe` for a ``Box`` observation: the features are the flattened
    observation, the state is ``state_fn(observation)``."""

    def __init__(self, state_fn: StateFn, state_dim: int) -> None:
        self.state_fn = state_fn
        self.state_dim = int(state_dim)

    def __call__(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        s: FloatArray = np.asarray(self.state_fn(obs), dtype=np.float64).reshape(-1)
        if s.shape != (self.state_dim,):
            raise LearnError(f"state_fn returned shape {s.shape}, expected ({self.state_dim},)")
        f: FloatArray = np.asarray(obs, np.float64).reshape(-1)
        return f, s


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
    """``num_envs`` copies of a Gymnasium environment (slots of ``pool``) for one edge.

    Observations are ``concat(features, target point)`` (float32); ``task`` rewards and
    terminates on the spec-space states (``None``: reward 0, no termination); the environment's
    own termination also ends an episode, and episodes are truncated after
    ``max_episode_steps`` steps or when the environment truncates (SB3 conventions of
    :class:`envs.vecenv.EdgeVecEnv`). Each reset is planned by ``plan(k, rng)`` (a state to
    restore, or None for the environment's own reset, and a seed), then runs ``prefix`` (see
    :meth:`_start`); the outcome is in ``reset_infos[k]["replay"]`` (and the step info of an
    auto-reset) as ``{"ok", "attempts", "steps"}``, and ``replay_ok[k]`` says whether env
    ``k``'s current episode started after a successful prefix. Env ``k`` is reset with seed
    ``seed + k`` the first time (SB3 convention) and unseeded afterwards.
    """

    def __init__(
        self,
        pool: EnvPool,
        features: gym.spaces.Box,
        action_space: gym.spaces.Space[Any],
        state_dim: int,
        num_envs: int,
        *,
        prefix: Prefix,
        plan: Callable[[int, np.random.Generator, int | None], ResetPlan] | None,
        target: FloatArray,
        task: TaskFn | None,
        max_episode_steps: int,
        max_replays: int,
        bounds: tuple[FloatArray, FloatArray] | None,
        seed: int | None,
        record: list[StartRecord] | None = None,
        memo: Memo | None = None,
    ) -> None:
        n = int(num_envs)
        if n < 1:
            raise LearnError("num_envs must be >= 1")
        self.pool = pool
        self.slots = pool.lease(n)
        self.state_dim = int(state_dim)
        self.prefix = tuple(prefix)
        self.plan = plan
        self.max_replays = int(max_replays)
        self.record = record
        self.memo = memo
        self.obs_dim = int(np.prod(features.shape))
        self.targets: FloatArray = np.tile(self._point(target), (n, 1))
        self.raw: NDArray[np.float64] = np.zeros((n, self.obs_dim))
        self.states: FloatArray = np.zeros((n, self.state_dim))
        self.replay_ok = np.zeros(n, dtype=bool)
        self._rngs = [np.random.default_rng() for _ in range(n)]
        super().__init__(
            n,
            _target_space(features, self.state_dim, bounds),
            action_space,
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

    def _set(self, idx: Sequence[int], features: FloatArray, states: FloatArray) -> None:
        f = features.reshape(len(idx), self.obs_dim)
        s = states.reshape(len(idx), self.state_dim)
        self.raw[idx] = f
        self.states[idx] = s
        if self.memo is not None:
            self.memo.add(s, f)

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

    def _clip(self, actions: Any, k: int) -> list[Any]:
        space = self.action_space
        if isinstance(space, gym.spaces.Box):
            a = np.asarray(actions, dtype=space.dtype).reshape(k, *space.shape)
            return list(np.clip(a, space.low, space.high))
        return list(actions)

    def _step(self, idx: list[int], actions: Any) -> tuple[Any, Any, list[dict[str, Any]]]:
        """Step the envs ``idx``; returns their terminated and truncated flags and infos."""
        f, s, term, trunc, infos = self.pool.step(
            [self.slots[k] for k in idx], self._clip(actions, len(idx))
        )
        self._set(idx, f, s)
        return term, trunc, infos

    # -- starting: reset (or restore), then replay the prefix --------------------------------
    def _reset_envs(self, idx: list[int], seeds: list[int | None]) -> None:
        plans = [
            self.plan(k, self._rngs[k], sd) if self.plan is not None else (None, sd)
            for k, sd in zip(idx, seeds, strict=True)
        ]
        f, s = self.pool.reset(
            [self.slots[k] for k in idx], [p[1] for p in plans], [p[0] for p in plans]
        )
        self._set(idx, f, s)
        self.steps[idx] = 0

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
        over = np.zeros(len(idx), dtype=bool)
        while True:
            follow.observe(self.states[idx])
            follow.stop(over)  # judged on the state its episode ended in, not after it
            if not follow.alive.any():
                break
            live = np.flatnonzero(follow.alive)
            rows = [idx[j] for j in live]
            obs = self._obs(rows, tps[follow.segment[live]])
            acts: NDArray[Any] | None = None
            for i, e in enumerate(p):
                sel = follow.segment[live] == i
                if sel.any():
                    a = np.asarray(e.policy.act(obs[sel], e.deterministic))
                    if acts is None:
                        acts = np.zeros((len(live), *a.shape[1:]), a.dtype)
                    acts[sel] = a
            term, trunc, _ = self._step(rows, acts)
            used[live] += 1
            over = np.zeros(len(idx), dtype=bool)
            over[live] = term | trunc  # the environment's episode is over: nothing to hand over
            follow.tick()
        return follow.completed & ~over, used  # an episode over at the hand-over: no edge run

    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        """Reset the envs ``idx`` and replay the prefix; an env whose prefix fails is reset and
        replayed again, at most ``max_replays`` attempts in all, then starts where its last
        attempt ended (``ok`` False). Only the first attempt uses the env's seed."""
        info: dict[int, dict[str, Any]] = {k: {"ok": False, "attempts": 0, "steps": 0} for k in idx}
        seed_of = dict(zip(idx, seeds, strict=True))
        for k, sd in seed_of.items():
            if sd is not None:
                self._rngs[k] = np.random.default_rng(sd)
        pending = list(idx)
        while pending:
            self._reset_envs(pending, [seed_of.pop(k, None) for k in pending])
            for k in pending:
                info[k]["attempts"] += 1
            if not self.prefix:
                ok, used = np.ones(len(pending), bool), np.zeros(len(pending), np.int64)
            else:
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
        term, trunc, infos = self._step(list(range(self.num_envs)), actions)
        return self.states.copy(), term, trunc, infos

    def close(self) -> None:
        if self.slots:
            self.pool.release(self.slots)
            self.slots = []

    # -- SB3 plumbing: these envs are real Gymnasium envs ----------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [self.pool.call(self.slots[k], attr_name) for k in self._idx(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for k in self._idx(indices):
            self.pool.call(self.slots[k], "__setattr__", attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return [
            self.pool.call(self.slots[k], method_name, *method_args, **method_kwargs)
            for k in self._idx(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._idx(indices)]
