"""Independent jobs and the executors that run them (docs/DESIGN.md §11).

A :class:`Job` is a module-level function with picklable arguments and a name for reports. An
:class:`Executor` runs a batch of jobs and returns one outcome per job, in the jobs' order: the
job's value, or a :class:`JobFailed` once the job has raised (or its worker has died) on every
one of its ``1 + retries`` tries. Nothing about a job depends on where it runs -- each job
carries its own seeds -- so every back end gives the serial run's results.

:class:`Shared` wraps an argument that many jobs send (an environment factory): a worker
unpickles each distinct one once and keeps it, so what it builds lazily (simulators) is built
once per worker, not once per job.
"""

from __future__ import annotations

import hashlib
import pickle
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Generic, TypeVar

from spectrl.errors import AutoSpecError

T = TypeVar("T")
R = TypeVar("R", covariant=True)


class ExecutorError(AutoSpecError):
    """An executor cannot be built (unknown back end, Ray missing, bad worker count)."""


@dataclass(frozen=True, eq=False)
class Job(Generic[R]):
    """``fn(*args, **kwargs)``; ``fn`` must be importable by name (a module-level function)."""

    name: str
    fn: Callable[..., R]
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)


#: ``on_done(index, outcome)``: a job of the batch has ended; the jobs it returns (if any) are
#: run too, numbered on from the batch's (work that waited for this outcome streams in)
Done = Callable[[int, Any], Sequence[Job[Any]] | None]


@dataclass(frozen=True)
class JobFailed:
    """A job that raised or lost its worker on every try: which, how often, and the last error."""

    name: str
    tries: int
    error: str

    def __str__(self) -> str:
        return (
            f"job {self.name!r} failed {self.tries} time(s): {self.error.strip().splitlines()[-1]}"
        )


class Shared:
    """An argument sent to each worker process once per distinct value (by content digest)."""

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __reduce__(self) -> tuple[Any, ...]:
        return (_shared, _pickled(self.obj))


def _pickled(obj: Any) -> tuple[str, bytes]:
    """``obj``'s content digest and bytes. The first digest of an object is the one
    :func:`digest` keeps (in a worker, the one it came with: pickling a copy again need not
    give the same bytes)."""
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    key = hashlib.sha256(blob).hexdigest()
    held = _DIGESTS.get(id(obj))
    if held is None or held[0] is not obj:
        _DIGESTS[id(obj)] = (obj, key)
    return key, blob


#: the shared arguments this process has unpickled, by digest
_SHARED: dict[str, Shared] = {}
#: the content digest of objects by identity (each held, so that its id stays its own)
_DIGESTS: dict[int, tuple[Any, str]] = {}


def _shared(digest: str, blob: bytes) -> Shared:
    if digest not in _SHARED:
        _SHARED[digest] = Shared(pickle.loads(blob))
        _DIGESTS[id(_SHARED[digest].obj)] = (_SHARED[digest].obj, digest)
    return _SHARED[digest]


def digest(obj: Any) -> str:
    """The digest ``Shared(obj)`` travels by (in a worker, the one ``obj`` came with): what a
    process holds of another's factory, so that rollouts made with it are known for its copy.
    Taken once per object, when it is first sent or asked for. Like the identity
    test it stands beside, it does not notice an object changed after rollouts were made with
    it here; its copies sent after the change travel by a new digest, so theirs miss (and
    are rolled out again)."""
    got = _DIGESTS.get(id(obj))
    return got[1] if got is not None and got[0] is obj else _pickled(obj)[0]


def same_digest(held: Any, obj: Any) -> bool:
    """Whether ``held`` is the digest of ``obj`` (another process's copy of it)."""
    return isinstance(held, str) and held == digest(obj)


#: the name of the job this process is running ('' between jobs)
_CURRENT = [""]


def current_job() -> str:
    return _CURRENT[0]


def run_job(job: Job[T]) -> T:
    """Call the job (in whichever process it landed), unwrapping its shared arguments."""
    args = tuple(a.obj if isinstance(a, Shared) else a for a in job.args)
    kwargs = {k: v.obj if isinstance(v, Shared) else v for k, v in job.kwargs.items()}
    _CURRENT[0] = job.name
    try:
        return job.fn(*args, **kwargs)
    finally:
        _CURRENT[0] = ""


def failure_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))


class Executor(ABC):
    """Runs batches of independent jobs on ``workers`` workers, retrying a failed job
    ``retries`` times. Use as a context manager, or call :meth:`close`."""

    backend = ""

    def __init__(self, workers: int = 1, retries: int = 2) -> None:
        if not isinstance(workers, int) or workers < 1:
            raise ExecutorError(f"workers must be an integer >= 1, got {workers!r}")
        if not isinstance(retries, int) or retries < 0:
            raise ExecutorError(f"retries must be an integer >= 0, got {retries!r}")
        self.workers = workers
        self.retries = retries

    @abstractmethod
    def map(self, jobs: Sequence[Job[T]], on_done: Done | None = None) -> list[T | JobFailed]:
        """Run every job; outcomes in the jobs' order. ``on_done(i, outcome)`` is called here
        as each job ends (in the order they end), so results can be saved as they come; the
        jobs it returns join the batch at once (outcomes in the order they were added)."""

    def close(self) -> None:
        return None

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def describe(self) -> str:
        return f"{self.workers} {self.backend} worker(s)"


class SerialExecutor(Executor):
    """Every job in this process, one after another (the default: ``workers = 1``)."""

    backend = "serial"

    def map(self, jobs: Sequence[Job[T]], on_done: Done | None = None) -> list[T | JobFailed]:
        todo: list[Job[Any]] = list(jobs)
        out: list[T | JobFailed] = []
        while len(out) < len(todo):
            out.append(_serially(todo[len(out)], self.retries))
            tell(on_done, todo, len(out) - 1, out[-1])
        return out

    def describe(self) -> str:
        return "this process"


def tell(on_done: Done | None, jobs: list[Job[Any]], i: int, outcome: Any) -> range:
    """Report job ``i``'s outcome; the jobs ``on_done`` adds are appended to ``jobs``, and their
    indices returned."""
    n = len(jobs)
    if on_done is not None:
        jobs.extend(on_done(i, outcome) or ())
    return range(n, len(jobs))


def _serially(job: Job[T], retries: int) -> T | JobFailed:
    error = ""
    for _ in range(retries + 1):
        try:
            return run_job(job)
        except Exception as exc:  # a failed job is reported; the run goes on
            error = failure_text(exc)
    return JobFailed(job.name, retries + 1, error)
