"""Array and callback types shared by every environment of the package (numpy only), and the
one check of a task hook's output."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from envs.errors import EnvError
from spectrl.types import BoolArray, FloatArray, IntArray, ObsArray

__all__ = [
    "BoolArray",
    "Box",
    "FloatArray",
    "IntArray",
    "ObsArray",
    "Sampler",
    "TaskFn",
    "check_task_output",
]

#: a closed axis-aligned box ``(lo, hi)``
Box = tuple[tuple[float, ...], tuple[float, ...]]

#: ``sampler(rng, n) -> (n, state_dim)`` float64 spec-space states (or target points).
Sampler = Callable[[np.random.Generator, int], FloatArray]


@runtime_checkable
class TaskFn(Protocol):
    """Vectorised reward and termination of a transition batch: ``task(prev_states, states) ->
    (reward (N,), terminated (N,))``, called once per step on the states before and after it."""

    def __call__(
        self, prev_states: FloatArray, states: FloatArray, /
    ) -> tuple[FloatArray, BoolArray]: ...


def check_task_output(out: object, n: int) -> tuple[FloatArray, BoolArray]:
    """Validate and normalise a task's ``(reward, terminated)``."""
    if not (isinstance(out, tuple) and len(out) == 2):
        raise EnvError("a task must return a (reward, terminated) pair")
    rew = np.asarray(out[0], dtype=np.float64).reshape(-1)
    term = np.asarray(out[1], dtype=bool).reshape(-1)
    if rew.shape != (n,) or term.shape != (n,):
        raise EnvError(f"task returned shapes {rew.shape}, {term.shape}; expected ({n},)")
    if not np.all(np.isfinite(rew)):
        raise EnvError("task returned a NaN or infinite reward")
    return rew, term
