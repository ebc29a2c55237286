"""Jobs on Ray: a local Ray started for the executor's lifetime, or a running cluster joined at
``address`` (every node needs this package installed, as for any Ray application).

Ray retries a task whose worker died and, with ``retry_exceptions``, one that raised, up to
``retries`` times; a task that still fails comes back as :class:`JobFailed`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from refine.parallel.base import (
    Done,
    Executor,
    ExecutorError,
    Job,
    JobFailed,
    T,
    failure_text,
    run_job,
    tell,
)


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            "--backend ray needs Ray, which is not installed: pip install 'autospec[ray]' "
            "(or use --backend process)"
        ) from None
    return ray


class RayExecutor(Executor):
    """Jobs as Ray tasks of one CPU each, at most ``workers`` of them at a time on a local Ray."""

    backend = "ray"

    def __init__(self, workers: int, retries: int = 2, address: str = "") -> None:
        super().__init__(workers, retries)
        ray = _ray()
        self.address = address
        #: shut down on close only the Ray this executor started
        self._started = not ray.is_initialized()
        if self._started:
            options: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
            if address:
                ray.init(address=address, **options)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, **options)
        self._task = ray.remote(run_job).options(
            num_cpus=1, max_retries=retries, retry_exceptions=True
        )

    def map(self, jobs: Sequence[Job[T]], on_done: Done | None = None) -> list[T | JobFailed]:
        ray, todo = _ray(), list(jobs)
        index = {self._task.remote(job): i for i, job in enumerate(todo)}
        out: dict[int, T | JobFailed] = {}
        waiting = list(index)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            i = index[ready[0]]
            try:
                out[i] = ray.get(ready[0])
            except Exception as exc:  # RayTaskError (the job raised), WorkerCrashedError, ...
                out[i] = JobFailed(todo[i].name, self.retries + 1, failure_text(exc))
            for k in tell(on_done, todo, i, out[i]):
                ref = self._task.remote(todo[k])
                index[ref] = k
                waiting.append(ref)
        return [out[i] for i in range(len(todo))]

    def close(self) -> None:
        if self._started:
            _ray().shutdown()
            self._started = False

    def describe(self) -> str:
        where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
        return f"{self.workers} worker(s) on {where}"
