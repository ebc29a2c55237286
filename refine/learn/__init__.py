"""Learners for abstract graphs: DiRL and LSTS with SB3 PPO edge policies.

Typical use::

    from refine.learn import learn, LearnConfig
    result = learn(graph, factory, "dirl", LearnConfig(edge_timesteps=50_000), seed=0)
    result.rollouts[edge]           # EdgeRollouts per trained edge
    result.end_to_end_p             # measured end-to-end success of the path policy
    learn(refined_graph, factory, "dirl", reuse={e: result.policies[e] for e in keep})

``factory`` implements :class:`envs.edge.EdgeEnvFactory` (for the project's rooms
scenarios: ``envs.edge_env_factory(name)``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from envs.edge import EdgeEnvFactory
from refine.learn.base import Learner
from refine.learn.config import LearnConfig
from refine.learn.dirl import DiRL
from refine.learn.jobs import EdgeJob, evaluate
from refine.learn.lsts import LSTS
from refine.learn.path import PathRollouts, run_path
from refine.learn.plan import Plan, Switch, best_plan
from refine.learn.policy import EdgePolicy, load_policies, save_policies
from refine.learn.ppo import FAST, PAPER, PPOConfig, get_config, set_threads
from refine.learn.result import LearnResult, best_path, edge_seed
from refine.learn.rollouts import EdgeRollouts, edge_outcome, make_rollouts, outcomes, run_edge
from refine.learn.session import Session
from refine.learn.stats import wilson_interval
from refine.learn.task import EdgeTask, target_point
from refine.learn.trainer import EdgeTrainer, TrainedEdge, train_edge
from refine.learn.unstick import Unstick
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey

LEARNERS: dict[str, type[Learner]] = {"dirl": DiRL, "lsts": LSTS}


def get_learner(name: str | Learner, config: LearnConfig | None = None, **kwargs: Any) -> Learner:
    """A learner by name (``"dirl"``, ``"lsts"``); keyword arguments go to its constructor."""
    if isinstance(name, Learner):
        return name
    try:
        cls = LEARNERS[name.lower()]
    except KeyError:
        raise LearnError(f"unknown learner {name!r}; known: {sorted(LEARNERS)}") from None
    return cls(config, **kwargs)


def learn(
    graph: AbstractGraph,
    factory: EdgeEnvFactory,
    learner: str | Learner = "dirl",
    config: LearnConfig | None = None,
    *,
    reuse: Mapping[EdgeKey, EdgePolicy] | None = None,
    seed: int | None = None,
    on_edge: Callable[[EdgeKey, EdgePolicy], None] | None = None,
    switches: Sequence[Switch] = (),
    horizons: Mapping[EdgeKey, int] | None = None,
    **kwargs: Any,
) -> LearnResult:
    """Run a learner on ``graph``; see :class:`LearnConfig` for the settings,
    :class:`Switch` for chains that each serve a share of a vertex's runs and
    :mod:`refine.horizons` for edges with horizons of their own."""
    return get_learner(learner, config, **kwargs).learn(
        graph,
        factory,
        reuse=reuse,
        seed=seed,
        on_edge=on_edge,
        switches=switches,
        horizons=horizons,
    )


__all__ = [
    "FAST",
    "LEARNERS",
    "LSTS",
    "PAPER",
    "DiRL",
    "EdgeEnvFactory",
    "EdgeJob",
    "EdgePolicy",
    "EdgeRollouts",
    "EdgeTask",
    "EdgeTrainer",
    "LearnConfig",
    "LearnResult",
    "Learner",
    "PPOConfig",
    "PathRollouts",
    "Plan",
    "Session",
    "Switch",
    "TrainedEdge",
    "Unstick",
    "best_path",
    "best_plan",
    "edge_outcome",
    "edge_seed",
    "evaluate",
    "get_config",
    "get_learner",
    "learn",
    "load_policies",
    "make_rollouts",
    "outcomes",
    "run_edge",
    "run_path",
    "save_policies",
    "set_threads",
    "target_point",
    "train_edge",
    "wilson_interval",
]
