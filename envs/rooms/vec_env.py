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
    check_all_free,
    check_free,
    check_point_source,
    check_target,
    check_targets,
    draw_points,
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
        # made when first drawn from, from the seed a reset gave (if any): a seeded env
        # replaces them all at its first reset, and an evaluation's or an exploration round's
        # envs start at given states, so their generators were made for nothing
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeded: list[int | None] = [None] * n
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
        check_targets(self.layout, arr)
        self.targets = arr.copy()

    def set_task(self, task: TaskFn | None) -> None:
        self.task = task

    # -- EdgeVecEnv -------------------------------------------------------------------------
    def _start(
        self, idx: list[int], seeds: list[int | None], options: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        # All envs that reset at once are drawn and checked together: an edge whose episodes
        # last a few steps resets most envs every few steps, and one env at a time the resets
        # took two thirds of its training time. Each env still draws from its own generator,
        # start before target, so the draws equal the single env's.
        for k, seed, opts in zip(idx, seeds, options, strict=True):
            unknown = set(opts) - {"state", "target"}
            if unknown:
                raise EnvError(f"unknown reset options {sorted(unknown)}")
            if seed is not None:
                if not (isinstance(seed, int) and seed >= 0):  # as seeding.np_random asks
                    raise EnvError(f"env {k}'s seed must be an int >= 0, got {seed!r}")
                self._rngs[k], self._seeded[k] = None, seed
        states = self._draw("start", self.start_source, idx, options, "state")
        check_all_free(self.layout, states, "start state")
        targets = self._draw("target", self.target_source, idx, options, "target")
        check_targets(self.layout, targets)
        self.states[idx] = states
        self.targets[idx] = targets
        self.steps[idx] = 0
        return [{"state": s} for s in states.copy()]

    def _draw(
        self, name: str, src: PointSource, idx: list[int], options: list[dict[str, Any]], key: str
    ) -> FloatArray:
        """Env ``idx[i]``'s point: ``options[i][key]`` if given, else drawn from ``src``."""
        given = [i for i, o in enumerate(options) if key in o]
        drawn = [i for i, o in enumerate(options) if key not in o]
        default = self.layout.start_point if key == "state" else self.layout.target_point
        out = np.empty((len(idx), 2), dtype=np.float64)
        rngs = [self._rng(idx[i]) for i in drawn] if callable(src) else []  # else unused
        if drawn:
            out[drawn] = draw_points(name, src, rngs, [idx[i] for i in drawn], default)
        for i in given:
            out[i] = as_point(f"options[{key!r}]", options[i][key])
        return out

    def _prepare(self, actions: np.ndarray) -> NDArray[np.float64]:
        act = np.asarray(actions, dtype=np.float64)
        return act if act.shape == (self.num_envs, 2) else act.reshape(self.num_envs, 2)

    def _move(self, actions: NDArray[Any]) -> Moved:
        go = None if self.held is None else np.flatnonzero(~self.held)
        if go is None:
            nxt, _blocked = step_states_blocked(self.layout, self.states, actions)
        else:  # the walls are most of a step: held envs are not moved
            nxt = self.states.copy()
            if len(go):
                nxt[go] = step_states_blocked(self.layout, self.states[go], actions[go])[0]
        no: BoolArray = np.zeros(self.num_envs, dtype=bool)
        return nxt, no, no, [{} for _ in range(self.num_envs)]

    def observations(self) -> ObsArray:
        return observations(self.states, self.targets)

    def _rng(self, k: int) -> np.random.Generator:
        rng = self._rngs[k]
        if rng is None:
            rng = self._rngs[k] = seeding.np_random(self._seeded[k])[0]
            self._seeded[k] = None
        return rng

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
