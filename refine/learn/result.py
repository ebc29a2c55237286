"""What a learner returns (:class:`LearnResult`), the best path by edge estimates and per-edge
seeds."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from envs.types import FloatArray
from refine.learn.config import LearnConfig
from refine.learn.path import PathRollouts
from refine.learn.plan import Plan
from refine.learn.policy import EdgePolicy, save_policies
from refine.learn.rollouts import EdgeRollouts
from spectrl.atomic import atomic_write_text
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey


@dataclass(eq=False)
class LearnResult:
    """What a learner returns.

    ``policies``/``rollouts``: per trained (or reused) edge; ``rollouts[e]`` are the ``n_eval``
    evaluation runs from the start distribution the edge was trained for. ``starts[v]``: the
    start states used for the edges out of ``v`` (the initial states for the source, else the
    reach states of ``v``'s best incoming edge). ``best_path``: the cheapest path (cost
    ``-log p̂``) from the source to a final vertex, ``None`` if none has positive estimates;
    ``product``: the product of the edge estimates along it, ``product_ci`` the product of the
    edges' Wilson bounds (a heuristic band, not an exact interval); ``end_to_end``: the measured
    runs of the composed path policy (monitor ``ζ ⊨ G``).
    """

    learner: str
    graph: AbstractGraph
    config: LearnConfig
    policies: dict[EdgeKey, EdgePolicy]
    rollouts: dict[EdgeKey, EdgeRollouts]
    starts: dict[str, FloatArray]
    best_path: tuple[str, ...] | None
    product: float
    product_ci: tuple[float, float]
    end_to_end: PathRollouts | None
    timesteps: dict[EdgeKey, int]
    seconds: dict[EdgeKey, float]
    eval_steps: int
    total_seconds: float
    reused: frozenset[EdgeKey] = frozenset()
    history: list[dict[str, Any]] = field(default_factory=list)
    #: the best path with its switches (``None`` with ``best_path``); ``shares``: per switch,
    #: the share of its vertex's start states each chain takes
    plan: Plan | None = None
    shares: dict[str, FloatArray] = field(default_factory=dict)
    #: per edge of the plan, its target point and horizon: what its end-to-end runs need
    #: (:func:`refine.learn.measure.measured`, when the learn call left them out)
    points: dict[EdgeKey, FloatArray] = field(default_factory=dict)
    horizons: dict[EdgeKey, int] = field(default_factory=dict)
    #: the edges this call left out, and so the edges past them (``scope``)
    deferred: frozenset[EdgeKey] = frozenset()

    def completed_by(self, rest: LearnResult) -> LearnResult:
        """``rest`` -- a learn call of the same graph that reused every policy of this one --
        with this call's books: the timesteps and seconds of the edges trained here, as if the
        edges this call left out had been estimated here."""
        mine = [e for e in self.timesteps if e not in self.reused]
        return dataclasses.replace(
            rest,
            timesteps={**rest.timesteps, **{e: self.timesteps[e] for e in mine}},
            seconds={**rest.seconds, **{e: self.seconds.get(e, 0.0) for e in mine}},
            reused=rest.reused - frozenset(mine),
            eval_steps=self.eval_steps + rest.eval_steps,
            total_seconds=self.total_seconds + rest.total_seconds,
        )

    @property
    def estimates(self) -> dict[EdgeKey, float]:
        return {e: r.p_hat for e, r in self.rollouts.items()}

    @property
    def total_timesteps(self) -> int:
        return sum(self.timesteps.values())

    @property
    def end_to_end_p(self) -> float:
        return 0.0 if self.end_to_end is None else self.end_to_end.p_hat

    @property
    def end_to_end_ci(self) -> tuple[float, float]:
        return (0.0, 1.0) if self.end_to_end is None else self.end_to_end.ci95()

    def summary(self) -> dict[str, Any]:
        return {
            "learner": self.learner,
            "best_path": None if self.best_path is None else list(self.best_path),
            "switches": [
                {**s.to_json(), "shares": self.shares.get(s.key, np.zeros(0)).round(4).tolist()}
                for s in (self.plan.switches if self.plan else [])
            ],
            "product": self.product,
            "product_ci": list(self.product_ci),
            "end_to_end": self.end_to_end_p,
            "end_to_end_ci": list(self.end_to_end_ci),
            "end_to_end_n": 0 if self.end_to_end is None else self.end_to_end.n,
            "edges": [
                {
                    "edge": list(e),
                    **r.summary(),
                    "timesteps": self.timesteps.get(e, 0),
                    "seconds": self.seconds.get(e, 0.0),
                    "reused": e in self.reused,
                }
                for e, r in self.rollouts.items()
            ],
            "total_timesteps": self.total_timesteps,
            "eval_steps": self.eval_steps,
            "total_seconds": self.total_seconds,
            "config": self.config.to_json(),
        }

    def save(self, directory: str | os.PathLike[str]) -> None:
        """``summary.json`` and the policies (see :func:`refine.learn.policy.save_policies`)."""
        save_policies(directory, self.policies)
        atomic_write_text(
            Path(directory) / "summary.json", json.dumps(self.summary(), indent=1) + "\n"
        )


def edge_seed(seed: int, edge: EdgeKey, salt: str = "") -> int:
    """A stable per-edge seed (independent of Python's hash randomisation)."""
    return zlib.crc32(f"{seed}|{edge[0]}|{edge[1]}|{salt}".encode()) % (2**31 - 1)


def best_path(
    graph: AbstractGraph, estimates: Mapping[EdgeKey, float]
) -> tuple[tuple[str, ...] | None, float]:
    """The path from the source to a final vertex maximising the product of edge estimates
    (edges without an estimate or with estimate 0 are unusable); ``(None, 0.0)`` if none."""
    order = graph.topological_order()
    if order is None:
        raise LearnError(f"the graph has a cycle {graph.find_cycle()}; abstract graphs are DAGs")
    cost = {graph.source: 0.0}
    parent: dict[str, str] = {}
    for u in order:
        if u not in cost:
            continue
        for v in sorted(graph.successors(u)):
            p = estimates.get((u, v), 0.0)
            if p <= 0.0:
                continue
            c = cost[u] - math.log(p)
            if c < cost.get(v, math.inf) - 1e-12:
                cost[v] = c
                parent[v] = u
    finals = sorted((cost[f], f) for f in graph.finals if f in cost)
    if not finals:
        return None, 0.0
    c, f = finals[0]
    path = [f]
    while path[-1] != graph.source:
        path.append(parent[path[-1]])
    return tuple(reversed(path)), math.exp(-c)
