"""Training episodes that start where the edge's checks failed.

A policy that heads for its target from where the edge's runs start has seen few of the states
beyond it: on hundred's RouteRefine chains the failing runs of a 0.97 hop pass beside its box,
go on two rooms and stay against a wall there (``benchmarks/hop_failures.py``), because nothing
taught the policy to turn back from a state it never visited. :class:`HardStarts` starts a share
of the training episodes at such states: after every check, states of its failed runs from their
closest approach to the target on (the overshoot and where they got stuck) join a bounded pool.
The edge's estimates are still taken from its own start states only (:func:`~refine.learn.jobs.
evaluate` draws them from the job, not from here), so this changes what PPO practises, never
what is measured. It needs an environment that can start runs at given states.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.types import FloatArray, Sampler
from refine.learn.rollouts import EdgeRollouts
from refine.learn.task import EdgeTask

#: states taken from each failed run, and the most the pool keeps (the newest)
PER_RUN = 4
CAP = 4096


@dataclass
class HardStarts:
    """A start sampler: ``base`` (the edge's own starts), and with probability ``share`` a
    state of the pool once it has any."""

    base: Sampler
    share: float
    pool: list[FloatArray] = field(default_factory=list)

    def __call__(self, rng: np.random.Generator, n: int) -> FloatArray:
        out = np.array(self.base(rng, n), dtype=np.float64)
        if self.pool:
            pick = rng.random(n) < self.share
            if pick.any():
                P = np.asarray(self.pool)
                out[pick] = P[rng.integers(0, len(P), size=int(pick.sum()))]
        return out

    def add(self, ro: EdgeRollouts, task: EdgeTask, rng: np.random.Generator) -> int:
        """Pool states of the failed runs of ``ro``; returns how many were added."""
        added = 0
        for z, ok in zip(ro.trajectories, ro.success, strict=True):
            if ok:
                continue
            z = np.asarray(z, dtype=np.float64)
            z = z[task.safe.contains(z) & ~task.target.contains(z)]
            if len(z) == 0:
                continue
            tail = z[int(np.argmin(task.distance(z))) :]
            k = np.unique(rng.integers(0, len(tail), size=PER_RUN - 1))
            for x in (tail[0], *tail[k]):
                self.pool.append(x)
                added += 1
        del self.pool[:-CAP]
        return added
