"""Array and callback types shared by every environment of the package (numpy only)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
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
    ) -> tuple[FloatArray, BoolArray]:
        ...
