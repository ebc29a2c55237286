"""Edges trained ahead as jobs (:meth:`refine.learn.session.Session.train_ahead`): a batch of
independent edges at once, and the edges each outcome makes ready (a chain's next hop) on the
first worker free, so that parallel chains do not wait for each other. Each outcome is handed
to ``keep`` as it comes; the search books it later, in the serial order."""

from __future__ import annotations

from collections.abc import Callable

from envs.edge import EdgeEnvFactory
from refine.learn.jobs import EdgeJob
from refine.learn.trainer import TrainedEdge, train_edge_job
from refine.parallel.base import Executor, Job, JobFailed, Shared
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey


def train_ahead(
    executor: Executor,
    edges: list[EdgeKey],
    job_of: Callable[[EdgeKey], EdgeJob],
    factory: EdgeEnvFactory,
    log_dir: str | None,
    keep: Callable[[EdgeKey, EdgeJob, TrainedEdge], None],
    then: Callable[[], list[EdgeKey]] | None,
) -> None:
    """Train ``edges`` (they start from their sources' pools) as jobs; as each ends, its
    outcome is kept and the edges ``then()`` names that are not trained or training yet join
    the batch."""
    shared = Shared(factory)
    order, failed = list(edges), []

    def job(e: EdgeKey) -> Job[TrainedEdge]:
        return Job(f"{e[0]}->{e[1]}", train_edge_job, (job_of(e), shared, log_dir))

    jobs = [job(e) for e in order]

    def ended(i: int, done: TrainedEdge | JobFailed) -> list[Job[TrainedEdge]]:
        if isinstance(done, JobFailed):
            failed.append(f"training edge {order[i][0]} -> {order[i][1]} failed: {done}")
            return []
        keep(order[i], jobs[i].args[0], done)
        new = [] if then is None or failed else [e for e in then() if e not in order]
        order.extend(new)
        added = [job(e) for e in new]
        jobs.extend(added)
        return added

    executor.map(list(jobs), on_done=ended)
    if failed:
        raise LearnError(failed[0])
