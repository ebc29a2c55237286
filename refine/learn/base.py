"""The base of the learners: ``Learner.learn(graph, factory, reuse=...)`` runs a
:class:`~refine.learn.session.Session` and returns its :class:`~refine.learn.result.LearnResult`."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any, ClassVar

from envs.edge import EdgeEnvFactory
from refine.learn.config import LearnConfig
from refine.learn.plan import Switch
from refine.learn.policy import EdgePolicy
from refine.learn.result import LearnResult
from refine.learn.session import Session
from refine.parallel.base import Executor, Job, Shared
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
        label: str | None = None,
        executor: Executor | None = None,
        switches: Sequence[Switch] = (),
        salt: str = "",
        horizons: Mapping[EdgeKey, int] | None = None,
        end_to_end: bool = True,
        scope: Collection[EdgeKey] | None = None,
    ) -> LearnResult:
        """Learn edge policies for ``graph``. ``reuse``: already trained policies for some
        edges, which are re-evaluated from the new start distributions but not trained.
        ``on_edge(edge, policy)`` is called after each newly trained edge (to checkpoint it).
        ``label`` names the call: its TensorBoard logs go to ``log_dir/label``. ``executor``
        trains the edges that are independent of each other at once (DiRL: a vertex's
        out-edges), with the same results. ``switches``: chains that each serve a share of a
        vertex's runs (:mod:`refine.learn.plan`; those no longer in ``graph`` are ignored).
        ``salt``: new training seeds for this call (a refinement step that retrains an edge
        gives it a fresh attempt, not the same seeds that trained it before). ``horizons``:
        edges with fewer steps than the environment's horizon (RouteRefine's hops).
        ``end_to_end=False``: leave the plan's end-to-end runs to
        :func:`~refine.learn.measure.measured` (a candidate that may not be accepted).
        ``scope``: the edges whose estimates the caller needs; DiRL leaves out an edge outside
        it that would cost work (it has no policy to reuse, or its starts have changed), and
        the edges only it leads to (``LearnResult.deferred``; a candidate's route is scored
        alone, and only the accepted one is completed, :meth:`LearnResult.completed_by`)."""
        cfg = self.config if seed is None else self.config.replace(seed=seed)
        if salt:
            cfg = cfg.replace(salt=salt)
        if label and cfg.log_dir is not None:
            cfg = cfg.replace(log_dir=f"{cfg.log_dir}/{label}")
        for e in reuse or {}:
            if e not in graph.edges:
                raise LearnError(
                    f"reused policy for {e[0]!r} -> {e[1]!r}: not an edge of the graph"
                )
        session = Session(self.name, graph, factory, cfg, switches, horizons)
        session.on_edge = on_edge
        session.executor = executor
        session.measure_path = end_to_end
        session.scope = None if scope is None else frozenset(scope)
        self._run(session, dict(reuse or {}))
        return session.result()

    def job(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, EdgePolicy] | None = None,
        label: str | None = None,
        switches: Sequence[Switch] = (),
        salt: str = "",
        horizons: Mapping[EdgeKey, int] | None = None,
        end_to_end: bool = True,
        scope: Collection[EdgeKey] | None = None,
    ) -> Job[LearnResult]:
        """This learn call as a job for :mod:`refine.parallel` (a worker process or a Ray
        task), with no progress bar: workers share one terminal. It gives what :meth:`learn`
        gives here."""
        quiet = copy.copy(self)
        quiet.config = self.config.replace(progress=False)
        return Job(
            label or f"{self.name} on {len(graph.edges)} edges",
            learn_in_job,
            (quiet, graph, Shared(factory)),
            {
                "reuse": dict(reuse or {}),
                "label": label,
                "switches": tuple(switches),
                "salt": salt,
                "horizons": dict(horizons or {}),
                "end_to_end": end_to_end,
                "scope": None if scope is None else frozenset(scope),
            },
        )

    @abstractmethod
    def _run(self, session: Session, reuse: dict[EdgeKey, EdgePolicy]) -> None: ...


def learn_in_job(
    learner: Learner,
    graph: AbstractGraph,
    factory: EdgeEnvFactory,
    *,
    reuse: Mapping[EdgeKey, EdgePolicy],
    label: str | None,
    switches: Sequence[Switch] = (),
    salt: str = "",
    horizons: Mapping[EdgeKey, int] | None = None,
    end_to_end: bool = True,
    scope: Collection[EdgeKey] | None = None,
) -> LearnResult:
    """What a :meth:`Learner.job` runs, wherever it runs."""
    return learner.learn(
        graph,
        factory,
        reuse=reuse,
        label=label,
        switches=switches,
        salt=salt,
        horizons=horizons,
        end_to_end=end_to_end,
        scope=scope,
    )
