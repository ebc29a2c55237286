"""End-to-end runs of a learn call's plan, in the call or afterwards.

The refinement loop chooses among a weak edge's candidates by the edge's own estimate, so only
the accepted candidate needs its plan rolled out end to end: a learn call made with
``end_to_end=False`` leaves it to :func:`measured`, which runs exactly what the call would have
run (the same policies, target points, horizons and seed). On a 71-edge random100 path the
end-to-end runs were most of a candidate's time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from envs.edge import EdgeEnvFactory
from envs.types import FloatArray
from refine.learn.config import LearnConfig
from refine.learn.path import PathRollouts, run_path
from refine.learn.plan import Plan
from refine.learn.policy import EdgePolicy
from refine.learn.result import LearnResult, edge_seed
from spectrl.graph import AbstractGraph, EdgeKey


def path_runs(
    factory: EdgeEnvFactory,
    graph: AbstractGraph,
    plan: Plan,
    policies: Mapping[EdgeKey, EdgePolicy],
    points: Mapping[EdgeKey, FloatArray],
    horizons: Mapping[EdgeKey, int],
    config: LearnConfig,
) -> PathRollouts:
    """``config.n_path_eval`` runs of ``plan`` from the initial states, seeded by the run."""
    return run_path(
        factory,
        graph,
        plan,
        policies,
        points,
        config.n_path_eval,
        edge_seed(config.seed, ("", ""), "path"),
        horizons,
        config.deterministic,
        config.unstick,
    )


def measured(result: LearnResult, factory: EdgeEnvFactory) -> LearnResult:
    """``result`` with the end-to-end runs its learn call left out (itself if it has them, has
    no plan, or its configuration asks for none)."""
    if result.end_to_end is not None or result.plan is None or result.config.n_path_eval <= 0:
        return result
    e2e = path_runs(
        factory,
        result.graph,
        result.plan,
        result.policies,
        result.points,
        result.horizons,
        result.config,
    )
    steps = sum(len(t) - 1 for t in e2e.trajectories)
    return dataclasses.replace(result, end_to_end=e2e, eval_steps=result.eval_steps + steps)
