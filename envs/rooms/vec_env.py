"""Batched rooms environment: a stable-baselines3 ``VecEnv`` stepping all envs in numpy.

Env ``k`` behaves exactly like a :class:`envs.rooms.env.RoomsEnv` reset with seed ``seed + k``
(SB3's convention for ``VecEnv.seed``) and stepped with the same actions, auto-reset included:
each env owns its own generator, used only when that env resets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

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
from envs.types import BoolArray, FloatArray, ObsArray, TaskFn
from envs.vecenv import EdgeVecEnv, Moved


class RoomsVecEnv(EdgeVecEnv):
    """``num_envs`` rooms environments stepped together.

    ``start``/``target``: a :data:`envs.rooms.env.PointSource` -- None (layout default), a
    ``(2,)`` point, a ``(num_envs, 2)`` array (row k for env k) or a sampler ``(rng, n) -> (n, 2)``
    called with env k's generator at each of its resets. ``task``: vectorised reward/termination
    (:class:`envs.types.TaskFn`) called once per step on all envs. Episodes are truncated
    after ``max_episode_steps`` (default ``layout.horizon``); resets follow
    :class:`envs.vecenv.EdgeVecEnv` (SB3 conventions).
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
        self.start_source = check_point_source("start", start, n)
        self.target_source = check_point_source("target", target, n)
        self.states: FloatArray = np.tile(np.asarray(layout.start_point, np.float64), (n, 1))
        self.targets: FloatArray = np.tile(np.asarray(layout.target_point, np.float64), (n, 1))
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        horizon = layout.horizon if max_episode_steps is None else max_episode_steps
        super().__init__(
            n, observation_space(layout), action_space(), task=task, max_episode_steps=horizon
        )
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

    # -- EdgeVecEnv -------------------------------------------------------------------------
    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        out = []
        for k, seed, opts in zip(idx, seeds, options, strict=True):
            if seed is not None:
                self._rngs[k] = seeding.np_random(seed)[0]
            self._reset_one(k, opts)
            out.append({"state": self.states[k].copy()})
        return out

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

    def _prepare(self, actions: np.ndarray) -> NDArray[np.float64]:
        act = np.asarray(actions, dtype=np.float64)
        return act if act.shape == (self.num_envs, 2) else act.reshape(self.num_envs, 2)

    def _move(self, actions: NDArray[Any]) -> Moved:
        nxt, _blocked = step_states_blocked(self.layout, self.states, actions)
        no: BoolArray = np.zeros(self.num_envs, dtype=bool)
        return nxt, no, no, [{} for _ in range(self.num_envs)]

    def observations(self) -> ObsArray:
        return observations(self.states, self.targets)

    # -- SB3 plumbing -----------------------------------------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "target":
            return [self.targets[k].copy() for k in self._idx(indices)]
        return super().get_attr(attr_name, indices)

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
