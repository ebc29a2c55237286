"""The base of the learners: ``Learner.learn(graph, factory, reuse=...)`` runs a
:class:`~refine.learn.session.Session` and returns its :class:`~refine.learn.result.LearnResult`."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

from envs.edge import EdgeEnvFactory
from refine.learn.config import LearnConfig
from refine.learn.policy import EdgePolicy
from refine.learn.result import LearnResult
from refine.learn.session import Session
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey


class Learner(ABC):
    """Base of the learners: ``learn(graph, factory, reuse=...)`` returns a :class:`LearnResult`."""

    name: ClassVar[str] = ""

    def __init__(self, config: LearnConfig | None = None, **overrides: Any) -> None:
        cfg = config or LearnConfig()
        self.config = cfg.replace(**overrides) if overrides else cfg

    def learn(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, EdgePolicy] | None = None,
        seed: int | None = None,
        on_edge: Callable[[EdgeKey, EdgePolicy], None] | None = None,
    ) -> LearnResult:
        """Learn edge policies for ``graph``. ``reuse``: already trained policies for some
        edges, which are re-evaluated from the new start distributions but not trained.
        ``on_edge(edge, policy)`` is called after each newly trained edge (to checkpoint it)."""
        cfg = self.config if seed is None else self.config.replace(seed=seed)
        for e in reuse or {}:
            if e not in graph.edges:
                raise LearnError(
                    f"reused policy for {e[0]!r} -> {e[1]!r}: not an edge of the graph"
                )
        session = Session(self.name, graph, factory, cfg)
        session.on_edge = on_edge
        self._run(session, dict(reuse or {}))
        return session.result()

    @abstractmethod
    def _run(self, session: Session, reuse: dict[EdgeKey, EdgePolicy]) -> None: ...
