"""The global random streams that SB3 and torch draw from, kept per use.

SB3 samples actions from torch's global generator and shuffles minibatches with numpy's global
one, and ``PPO(seed=...)`` re-seeds both for the whole process. Left alone, an evaluation's
draws would depend on everything that ran before it in the process, so a resumed run, which
re-evaluates saved policies in a fresh process, would draw other numbers than the run it
continues. Here every evaluation runs under :func:`seeded` with its own seed (derived from
``(seed, edge, salt)``), and every trainer keeps its own streams in an :class:`RngStreams`, so
no result depends on the order of the work or on what ran earlier in the process.
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch


def _global_state() -> tuple[Any, Any, Any]:
    return torch.get_rng_state(), np.random.get_state(), random.getstate()


def _set_global_state(state: tuple[Any, Any, Any]) -> None:
    torch.set_rng_state(state[0])
    np.random.set_state(state[1])
    random.setstate(state[2])


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Run the block with torch's, numpy's and Python's global generators seeded from
    ``seed``; the process's own streams are restored afterwards."""
    saved = _global_state()
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)
    try:
        yield
    finally:
        _set_global_state(saved)


class RngStreams:
    """The global streams of one trainer: :meth:`active` swaps them in for a block (model
    creation, a training chunk) and saves where they stopped for the next block."""

    def __init__(self, seed: int) -> None:
        with seeded(seed):
            self._state = _global_state()

    @contextlib.contextmanager
    def active(self) -> Iterator[None]:
        saved = _global_state()
        _set_global_state(self._state)
        try:
            yield
        finally:
            self._state = _global_state()
            _set_global_state(saved)
