"""Training episodes that start where the edge's check runs failed (``LearnConfig.recover``).

A hop's failing runs mostly come close to the target, miss it and then wander off: measured on
random100 layout 1 (`benchmarks/e2e_failures.py`), the runs that timed out on its weakest hops
came within 0.8-1.2 of the target point and ended 5-60 away, after up to 1000 steps. Training
episodes start only from the source's pool, so states past the target are seldom trained from,
and the policy is poor there. With ``recover = q``, a share ``q`` of the training episodes
starts from states of the failed check runs instead (a few per run, from its safe stretch);
the checks and the estimate still start from the pool alone, so the estimate means what it
meant. Only the training distribution changes: nothing the verifier decides depends on it.
"""

from __future__ import annotations

import numpy as np

from envs.types import FloatArray, Sampler
from refine.learn.rollouts import EdgeRollouts

#: states kept per failed run, and the most kept in all (the newest)
PER_RUN = 4
KEEP = 2048


class RecoveryStarts:
    """A sampler: ``share`` of the draws from failed runs' states (once there are any), the
    rest from ``pool``."""

    def __init__(self, pool: Sampler, share: float, seed: int) -> None:
        self.pool, self.share = pool, share
        self.states: FloatArray | None = None
        self._rng = np.random.default_rng(seed)

    def add(self, ro: EdgeRollouts) -> None:
        """Keep a few states of each failed run of ``ro``, before any unsafe exit."""
        picked = []
        for j in np.flatnonzero(~ro.success):
            z = ro.trajectories[j]
            stop = int(ro.exit_index[j]) if ro.left_safe[j] else len(z)
            if stop > 1:
                picked.append(z[self._rng.integers(1, stop, size=min(PER_RUN, stop - 1))])
        if not picked:
            return
        new = np.concatenate(picked)
        old = new[:0] if self.states is None else self.states
        self.states = np.concatenate([old, new])[-KEEP:]

    def __call__(self, rng: np.random.Generator, n: int) -> FloatArray:
        out = np.asarray(self.pool(rng, n), dtype=np.float64)
        if self.states is None or self.share <= 0.0:
            return out
        swap = rng.random(n) < self.share
        out[swap] = self.states[rng.integers(0, len(self.states), size=int(swap.sum()))]
        return out
