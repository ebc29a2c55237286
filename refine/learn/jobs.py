"""One edge as a job: the plain data that training or evaluating an edge needs.

An :class:`EdgeJob` names the edge, its reach-avoid task (target, safe set, observed target
point, shaping), where its runs start (the environment's initial states, a pool of states
reached at the source vertex, or -- for environments that cannot restore a state -- the prefix
path policy to replay), the edge horizon and the learner's configuration with its seed.
Everything in it can be pickled, so the same job runs in this process, in a worker pool or on a
cluster; the environment factory is the only other input.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.edge import EdgeEnvFactory, Prefix
from envs.types import FloatArray, Sampler
from refine.learn.config import LearnConfig
from refine.learn.policy import EdgePolicy, Params
from refine.learn.result import edge_seed
from refine.learn.rollouts import EdgeRollouts, run_edge
from refine.learn.task import EdgeTask
from spectrl.graph import EdgeKey


@dataclass(frozen=True, eq=False)
class EdgeJob:
    """Train or evaluate ``edge``.

    ``pool``: the start states of the edge's source (``None``: the environment's own initial
    states, for edges out of the graph's source); ``prefix``: for a replaying factory, the path
    policy to the source vertex, replayed before every run instead of drawing from ``pool``;
    ``init``: the policy parameters training starts from (``None``: PPO's own initialisation;
    see :func:`~refine.learn.policy.warm_params`).
    """

    edge: EdgeKey
    task: EdgeTask
    config: LearnConfig
    horizon: int
    pool: FloatArray | None = None
    prefix: Prefix | None = None
    init: Params | None = None

    def seed(self, salt: str) -> int:
        return edge_seed(self.config.seed, self.edge, salt)

    def estimate_key(self) -> tuple[Any, ...]:
        """What the job's ``n_eval`` estimate depends on besides its policy and factory: the
        task, the starts (by digest), the horizon and the seeded draws."""
        pool = None if self.pool is None else hashlib.sha256(self.pool.tobytes()).hexdigest()
        t, c = self.task, self.config
        point = tuple(float(v) for v in t.target_point)
        draws = (c.n_eval, c.seed, c.deterministic, c.unstick)
        shape = None if self.pool is None else self.pool.shape
        return (self.edge, pool, shape, t.target, t.safe, point, self.horizon, *draws)

    def sampler(self, factory: EdgeEnvFactory) -> Sampler:
        """Where training episodes start: uniform draws from the pool, or the environment's
        initial states."""
        if self.pool is None:
            return factory.initial_states
        pool = self.pool

        def sample(rng: np.random.Generator, n: int) -> FloatArray:
            out: FloatArray = pool[rng.integers(0, len(pool), size=n)]
            return out

        return sample

    def eval_starts(self, factory: EdgeEnvFactory, n: int, salt: str) -> FloatArray:
        rng = np.random.default_rng(self.seed(salt))
        return np.asarray(self.sampler(factory)(rng, n), dtype=np.float64)


def evaluate(
    job: EdgeJob, factory: EdgeEnvFactory, policy: EdgePolicy, n: int, salt: str = "eval"
) -> EdgeRollouts:
    """``n`` rollouts of ``policy`` on the job's edge; ``salt`` picks the start draws and the
    environment seeds (a check and the final estimate use different ones)."""
    t = job.task
    return run_edge(
        factory,
        policy,
        job.edge,
        t.target,
        t.safe,
        t.target_point,
        job.eval_starts(factory, n, salt),
        job.horizon,
        job.seed(salt),
        job.config.deterministic,
        job.prefix,
        job.config.unstick,
    )


def rollout_steps(ro: EdgeRollouts) -> int:
    return sum(len(t) - 1 for t in ro.trajectories)
