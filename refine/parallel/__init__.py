"""Independent jobs (candidate trainings, runs of a sweep) in this process, on a pool of worker
processes or on Ray; see :mod:`refine.parallel.base`."""

from __future__ import annotations

import os

from refine.parallel.base import (
    Executor,
    ExecutorError,
    Job,
    JobFailed,
    SerialExecutor,
    Shared,
    run_job,
)
from refine.parallel.local import ProcessExecutor

#: the back ends (refine.config.BACKENDS names them for the CLI, which must not import this)
BACKENDS = ("process", "ray")


def get_executor(
    backend: str = "process", workers: int = 1, address: str = "", retries: int = 2
) -> Executor:
    """The executor for ``workers`` workers (0: one per core of this machine): in this process for
    one local worker, else a pool of worker processes (``"process"``) or Ray (``"ray"``;
    ``address`` joins a running cluster, otherwise a local Ray is started and shut down on
    :meth:`~Executor.close`)."""
    if workers == 0:
        workers = os.cpu_count() or 1
    if backend not in BACKENDS:
        raise ExecutorError(f"unknown back end {backend!r}; known: {list(BACKENDS)}")
    if backend == "ray":
        from refine.parallel.ray_cluster import RayExecutor

        return RayExecutor(workers, retries, address)
    if address:
        raise ExecutorError(f"--address {address!r} needs --backend ray")
    if workers == 1:
        return SerialExecutor(1, retries)
    return ProcessExecutor(workers, retries)


__all__ = [
    "BACKENDS",
    "Executor",
    "ExecutorError",
    "Job",
    "JobFailed",
    "ProcessExecutor",
    "SerialExecutor",
    "Shared",
    "get_executor",
    "run_job",
]
