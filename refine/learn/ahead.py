"""Edges trained ahead as jobs (:meth:`refine.learn.session.Session.train_ahead`): a batch of
independent edges at once, and the edges each outcome makes ready (a chain's next hop) on the
first worker free, so that parallel chains do not wait for each other. Each outcome is kept in
``session.done`` until the search books it, in the serial order."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from refine.learn.trainer import TrainedEdge, train_edge_job
from refine.parallel.base import Executor, Job, JobFailed, Shared
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey

if TYPE_CHECKING:
    from refine.learn.session import Session


def train_ahead(
    session: Session,
    executor: Executor,
    edges: list[EdgeKey],
    then: Callable[[], list[EdgeKey]] | None,
) -> None:
    """Train ``edges`` (they start from their sources' pools) as jobs; as each ends, the edges
    ``then()`` names that are not trained or training yet join the batch."""
    factory, log_dir = Shared(session.factory), session.config.log_dir
    order, failed = list(edges), []

    def job(e: EdgeKey) -> Job[TrainedEdge]:
        return Job(f"{e[0]}->{e[1]}", train_edge_job, (session.job(e), factory, log_dir))

    jobs = [job(e) for e in order]

    def ended(i: int, done: TrainedEdge | JobFailed) -> list[Job[TrainedEdge]]:
        if isinstance(done, JobFailed):
            failed.append(f"training edge {order[i][0]} -> {order[i][1]} failed: {done}")
            return []
        session.done[order[i]] = done
        session.policies[order[i]] = done.policy
        session.remember(jobs[i].args[0], done)
        new = [] if then is None or failed else [e for e in then() if e not in order]
        order.extend(new)
        added = [job(e) for e in new]
        jobs.extend(added)
        return added

    executor.map(list(jobs), on_done=ended)
    if failed:
        raise LearnError(failed[0])
