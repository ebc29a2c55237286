"""What the refinement loop needs of a learner (:class:`LearnerLike`, e.g.
:class:`refine.learn.Learner`): tests and other learners implement it without subclassing."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from envs.edge import EdgeEnvFactory
from refine.learn import LearnResult
from refine.learn.plan import Switch
from refine.parallel import Job
from spectrl.graph import AbstractGraph, EdgeKey


class LearnerLike(Protocol):
    """What the loop needs of a learner (:class:`refine.learn.Learner`)."""

    @property
    def name(self) -> str: ...

    def learn(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, Any] | None = None,
        label: str | None = None,
        switches: Sequence[Switch] = (),
    ) -> LearnResult: ...

    def job(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, Any] | None = None,
        label: str | None = None,
        switches: Sequence[Switch] = (),
    ) -> Job[LearnResult]:
        """The same learn call as a job for an executor (needed only with workers > 1)."""
        ...
