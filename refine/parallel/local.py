"""A pool of worker processes on this machine.

Workers are started with ``spawn`` (a fresh interpreter: no torch state or threads inherited
through ``fork``) and kept for the executor's lifetime, so torch and SB3 are imported once per
worker. Each worker runs one torch thread (small MLPs are 20-60x slower with two on a small
shared CPU).
"""

from __future__ import annotations

import logging
import logging.handlers
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from types import TracebackType
from typing import Any

from refine.parallel.base import (
    Done,
    Executor,
    ExecutorError,
    Job,
    JobFailed,
    T,
    current_job,
    failure_text,
    run_job,
    tell,
)

LOG = logging.getLogger(__name__)
#: why a job's try ended when its pool broke
DIED = "a worker process died (killed, or out of memory) while this job was unfinished"


def _start_worker(logs: Any, parent: int) -> None:
    # Ctrl-C reaches a terminal's whole process group; the run alone decides what it means
    # (it stops and ends its workers), so a job is never cut short as if it had failed
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # tqdm's bars share a multiprocessing lock by default, registered with the parent's
    # resource tracker; a worker ended at once (an interrupted run) leaked it, with a warning
    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())
    # before torch is imported: its thread pools read these once
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    # the worker's log records go to the parent's handlers, named after their job
    handler = logging.handlers.QueueHandler(logs)
    handler.addFilter(_name_job)
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG)
    threading.Thread(target=_orphaned, args=(parent,), daemon=True).start()


def _orphaned(parent: int) -> None:
    """End this worker once its parent is gone (killed with -9: no one else would stop a job
    that may run for minutes, nor the resumed run's competition for the cores)."""
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(70)


def _name_job(record: logging.LogRecord) -> bool:
    job = current_job()
    if job:
        record.msg = f"  [{job}] {record.getMessage().strip()}"
        record.args = None
    return True


class _Relay(logging.Handler):
    """Hands the workers' log records to this process's loggers (a QueueListener handler)."""

    def emit(self, record: logging.LogRecord) -> None:
        logger = logging.getLogger(record.name)
        if logger.isEnabledFor(record.levelno):
            logger.handle(record)


class ProcessExecutor(Executor):
    """``workers`` processes of this machine. A job that raises is tried again; a worker that
    dies breaks the pool, which is replaced, and the jobs unfinished in it run again one at a
    time, where a death counts against the job that died. Jobs that use up their tries come
    back as :class:`JobFailed`."""

    backend = "process"

    def __init__(self, workers: int, retries: int = 2) -> None:
        super().__init__(workers, retries)
        self._pool: ProcessPoolExecutor | None = None
        self._context = multiprocessing.get_context("spawn")
        self._logs: Any = self._context.Queue()
        self._relay = logging.handlers.QueueListener(self._logs, _Relay())
        self._relay.start()

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=self._context,
                initializer=_start_worker,
                initargs=(self._logs, os.getpid()),
            )
        return self._pool

    def map(self, jobs: Sequence[Job[T]], on_done: Done | None = None) -> list[T | JobFailed]:
        done: dict[int, T | JobFailed] = {}
        todo_jobs: list[Job[Any]] = list(jobs)
        tries = [0] * len(todo_jobs)
        todo, alone = list(range(len(todo_jobs))), False
        while todo:
            # after a worker died, the unfinished jobs run one at a time, so that a death is
            # charged to the job that caused it and not to the jobs beside it
            rounds = [[i] for i in todo] if alone else [todo]
            todo = []
            for batch in rounds:
                again, broken = self._round(todo_jobs, batch, done, tries, on_done, alone)
                todo += again
                alone = alone or broken
            todo.sort()
        return [done[i] for i in range(len(todo_jobs))]

    def _round(
        self,
        jobs: list[Job[Any]],
        batch: list[int],
        done: dict[int, Any],
        tries: list[int],
        on_done: Done | None,
        alone: bool,
    ) -> tuple[list[int], bool]:
        """Run ``batch`` at once, and the jobs ``on_done`` adds as the batch's jobs end (in the
        next rounds, when jobs run one at a time); the jobs to try again, and whether the pool
        broke."""
        futures = self._submit(jobs, batch)
        again: list[int] = []
        broken, size = False, len(batch)
        while futures:
            ended, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in sorted(ended, key=futures.__getitem__):
                i = futures.pop(fut)
                try:
                    done[i] = fut.result()
                except BrokenProcessPool:
                    broken, error = True, DIED
                    if size > 1:  # whose fault is unknown: no one's try counts
                        again.append(i)
                        continue
                except Exception as exc:  # the job raised in its worker
                    error = failure_text(exc)
                else:  # outside the try: what on_done raises is the caller's, not the job's
                    added = tell(on_done, jobs, i, done[i])
                    tries += [0] * len(added)
                    if alone or broken:
                        again += added
                    elif added:
                        futures.update(self._submit(jobs, list(added)))
                        size += len(added)
                    continue
                tries[i] += 1
                if tries[i] > self.retries:
                    done[i] = JobFailed(jobs[i].name, tries[i], error)
                    added = tell(on_done, jobs, i, done[i])
                    tries += [0] * len(added)
                    again += added
                else:
                    again.append(i)
        if broken:
            LOG.warning(
                "a worker process died; %d unfinished job(s) run again, one at a time: %s",
                len(again),
                ", ".join(jobs[i].name for i in again) or "none",
            )
            self._discard(now=True)
        return again, broken

    def _submit(self, jobs: Sequence[Job[T]], todo: list[int]) -> dict[Future[Any], int]:
        """Submit ``todo``; a pool found broken (a worker died between batches) is replaced
        first, at no job's cost."""
        for _ in range(3):
            pool = self._get_pool()
            try:
                return {pool.submit(run_job, jobs[i]): i for i in todo}
            except BrokenProcessPool:
                LOG.warning("a worker process died between jobs; starting a new pool")
                self._discard(now=True)
        raise ExecutorError(f"could not start {self.workers} worker processes")

    def _discard(self, now: bool) -> None:
        """Drop the pool; ``now``: end its workers at once (a job may run for minutes, and an
        interrupted run must not wait for it)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if not now:
            pool.shutdown(wait=True)
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=10)

    def close(self) -> None:
        self._discard(now=False)
        self._relay.stop()

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._discard(now=exc is not None)
        self._relay.stop()
