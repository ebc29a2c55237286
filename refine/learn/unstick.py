"""Unsticking: random actions for a run whose state has stopped changing.

In the rooms a move into a wall is blocked and the state stays where it is; a policy whose
action there points into the wall stays too, until the edge times out (docs/DESIGN.md §7, "How
a good hop still fails": every failure of a learned chain of hundred was such a timeout). The
controller watches each run's spec-space state; once it has been exactly the same for ``after``
steps, the run takes uniform random actions from the action space for ``steps`` steps, then the
policy acts again. In an environment whose state always changes (velocities, noise) it never
fires. It changes which actions are taken, never the spec, its regions or their certificates.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.types import BoolArray, FloatArray
from spectrl.errors import LearnError


@dataclass(frozen=True)
class Unstick:
    """After ``after`` steps without a change of state, ``steps`` random actions."""

    after: int
    steps: int

    def __post_init__(self) -> None:
        if self.after < 1 or self.steps < 1:
            raise LearnError(
                f"unstick needs after >= 1 and steps >= 1 (got after={self.after}, "
                f"steps={self.steps}); to turn it off, leave it out (after = 0 on the CLI)"
            )

    def controller(self, n: int, action_space: Any, seed: int) -> Unsticker:
        return Unsticker(self, n, action_space, seed)


class Unsticker:
    """The per-run state of :class:`Unstick` over one batch of ``n`` runs."""

    def __init__(self, rule: Unstick, n: int, action_space: Any, seed: int) -> None:
        self.rule = rule
        # a copy: seeding the environment's own space would change its later samples
        self.space = copy.deepcopy(action_space)
        self.space.seed(seed)
        self.prev: FloatArray | None = None
        self.still = np.zeros(n, dtype=np.int64)
        self.left = np.zeros(n, dtype=np.int64)
        self.random: NDArray[Any] | None = None

    def __call__(
        self, state: FloatArray, act: NDArray[Any], live: BoolArray | None = None
    ) -> NDArray[Any]:
        """The actions to take in ``state`` (one row per run), given the policy's ``act``;
        runs outside ``live`` (finished ones: their later states are not looked at) never
        count as stalled."""
        s = np.asarray(state)
        if self.prev is not None:
            moved = (s != self.prev).any(axis=1)
            self.still = np.where(moved, 0, self.still + 1)
        if live is not None:
            self.still[~live] = 0
        self.prev = s.copy()
        if self.random is None:
            self.random = np.zeros_like(act)
        new = (self.left == 0) & (self.still >= self.rule.after)
        if new.any():
            self.random[new] = self._draws(int(np.count_nonzero(new)))
        self.left[new] = self.rule.steps
        self.still[new] = 0
        on = self.left > 0
        if not on.any():
            return act
        out = np.array(act, copy=True)
        out[on] = self.random[on]
        self.left[on] -= 1
        return out

    def _draws(self, k: int) -> NDArray[Any]:
        """``k`` draws of ``space.sample()``, in one call for a bounded float box (sampled one
        by one they took a third of an evaluation)."""
        sp = self.space
        if isinstance(sp, gym.spaces.Box) and sp.is_bounded() and sp.dtype.kind == "f":
            # Box.sample of a bounded float box is uniform(low, high) of its shape, cast
            out: NDArray[Any] = sp.np_random.uniform(sp.low, sp.high, size=(k, *sp.shape))
            return out.astype(sp.dtype)
        return np.stack([sp.sample() for _ in range(k)])


def unsticker(rule: Unstick | None, n: int, action_space: Any, seed: int) -> Unsticker | None:
    return None if rule is None else rule.controller(n, action_space, seed)
