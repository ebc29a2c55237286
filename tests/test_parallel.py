"""Independent jobs on this process, a pool of worker processes and Ray: the same outcomes in
the same order, failed jobs retried then reported, dead workers replaced, and a refinement run
whose candidates train in parallel gives the serial run's export, numbers and policies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

import refine.loop as loop
from refine.cli import main
from refine.loop import RefineConfig, RefinementRun
from refine.parallel import (
    Executor,
    ExecutorError,
    Job,
    JobFailed,
    ProcessExecutor,
    SerialExecutor,
    Shared,
    get_executor,
    run_job,
)
from refine.procedures import Candidate
from spectrl.graph import AbstractGraph
from spectrl.regions import Region
from verify.export import CertifiedChain

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_refine_loop import FakeLearner, FakeResult, FakeRollouts, _graph  # noqa: E402
from test_runs import _same_run as _same  # noqa: E402

# ---------------------------------------------------------------- jobs a worker can import


def square(x: int) -> int:
    return x * x


def pid_of(shared: Any) -> tuple[int, int]:
    return os.getpid(), id(shared)


def fail(message: str) -> None:
    raise ValueError(message)


def die_once(marker: str) -> str:
    """Kill this worker the first time; succeed when tried again."""
    if not os.path.exists(marker):
        Path(marker).write_text("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return "second try"


def die(_: int) -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def bar_and_sigint(seconds: float) -> bool:
    """Draw a (silent) tqdm bar, as learners do, work for ``seconds``, and say whether Ctrl-C
    is ignored here."""
    from tqdm import tqdm

    with tqdm(total=1, disable=True) as bar:
        bar.update(1)
    time.sleep(seconds)
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN


INTERRUPTED = """
import sys
sys.path.insert(0, "tests")
from refine.parallel import Job, ProcessExecutor
from test_parallel import bar_and_sigint

def ctrl_c(i, ignored):  # as Ctrl-C in the run while the other job is busy in its worker
    print(ignored)
    raise KeyboardInterrupt

try:
    with ProcessExecutor(2) as ex:
        ex.map([Job("quick", bar_and_sigint, (0.0,)), Job("busy", bar_and_sigint, (60.0,))], ctrl_c)
except KeyboardInterrupt:
    pass
"""


def _jobs(n: int) -> list[Job[int]]:
    return [Job(f"square{i}", square, (i,)) for i in range(n)]


# ---------------------------------------------------------------- executors


@pytest.fixture(scope="module")
def pool() -> Any:
    with ProcessExecutor(2, retries=1) as ex:
        yield ex


def test_the_cli_knows_every_back_end() -> None:
    from refine import parallel
    from refine.config import BACKENDS

    assert BACKENDS == parallel.BACKENDS


def test_get_executor_chooses_and_refuses() -> None:
    assert isinstance(get_executor("process", 1), SerialExecutor)
    with get_executor("process", 2) as two, get_executor("process", 0) as per_core:
        assert isinstance(two, ProcessExecutor)
        assert per_core.workers == (os.cpu_count() or 1), "0: one per core"
    with pytest.raises(ExecutorError, match="unknown back end 'slurm'"):
        get_executor("slurm", 2)
    with pytest.raises(ExecutorError, match="needs --backend ray"):
        get_executor("process", 2, address="ray://head:10001")
    with pytest.raises(ExecutorError, match="workers must be an integer >= 1, got 0"):
        SerialExecutor(0)


def test_outcomes_come_in_job_order(pool: ProcessExecutor) -> None:
    want = [i * i for i in range(7)]
    assert SerialExecutor().map(_jobs(7)) == want
    assert pool.map(_jobs(7)) == want


def _chains(ex: Executor) -> tuple[list[Any], list[int]]:
    """Two chains of squares, each job added as the one before it ends (a chain's next hop)."""
    ended: list[int] = []

    def then(i: int, outcome: Any) -> list[Job[int]]:
        ended.append(i)
        return [Job(f"square{outcome}", square, (outcome,))] if outcome < 100 else []

    return ex.map([Job("a", square, (2,)), Job("b", square, (3,))], on_done=then), ended


def test_jobs_added_as_others_end_run_in_the_same_batch(pool: ProcessExecutor) -> None:
    want = [4, 9, 16, 81, 256, 6561]  # a: 2 -> 4 -> 16 -> 256; b: 3 -> 9 -> 81 -> 6561
    for ex in (SerialExecutor(), pool):
        out, ended = _chains(ex)
        assert sorted(out) == sorted(want) and len(out) == len(want), ex.describe()
        assert sorted(ended) == list(range(len(want))), "each job's end is told once"
    out, _ = _chains(SerialExecutor())
    assert out == want, "outcomes in the order the jobs were added"


def test_a_shared_argument_is_unpickled_once_per_worker(pool: ProcessExecutor) -> None:
    big = Shared(list(range(1000)))
    out = pool.map([Job(f"j{i}", pid_of, (big,)) for i in range(8)])
    per_worker: dict[int, set[int]] = {}
    for pid, obj in out:
        per_worker.setdefault(pid, set()).add(obj)
    assert all(len(objs) == 1 for objs in per_worker.values()), per_worker


def test_a_raising_job_is_retried_then_reported(pool: ProcessExecutor) -> None:
    for ex in (SerialExecutor(retries=1), pool):
        out = ex.map([Job("bad", fail, ("no luck",)), *_jobs(2)])
        bad = out[0]
        assert isinstance(bad, JobFailed) and bad.tries == 2 and bad.name == "bad"
        assert "ValueError: no luck" in bad.error and "no luck" in str(bad)
        assert out[1:] == [0, 1]


def test_a_dead_worker_is_replaced_and_its_job_tried_again(
    pool: ProcessExecutor, tmp_path: Path
) -> None:
    out = pool.map([Job("dies once", die_once, (str(tmp_path / "m"),)), *_jobs(3)])
    assert out == ["second try", 0, 1, 4]
    # a job that always kills its worker uses up its tries; the others still finish
    out = pool.map([Job("killer", die, (0,)), *_jobs(3)])
    assert isinstance(out[0], JobFailed) and "worker process died" in out[0].error
    assert out[1:] == [0, 1, 4], "a death is charged to the job that died, not its neighbours"
    assert pool.map(_jobs(2)) == [0, 1], "the pool works again afterwards"


def test_an_interrupted_pool_leaks_nothing_and_its_workers_leave_ctrl_c_to_the_run() -> None:
    # Ctrl-C reaches a terminal's whole process group; a worker must not die of it mid-job,
    # and ending the workers at once used to leak tqdm's lock ("leaked semaphore objects")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", INTERRUPTED]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
    assert "leaked" not in out.stderr, out.stderr


def test_ray_runs_jobs_and_reports_failures() -> None:
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with get_executor("ray", 2, retries=1) as ex:
        assert ex.map(_jobs(4)) == [0, 1, 4, 9]
        bad = ex.map([Job("bad", fail, ("on ray",))])[0]
        assert isinstance(bad, JobFailed) and "on ray" in bad.error
    assert not ray.is_initialized(), "the local Ray it started is shut down"


def test_ray_joins_a_running_cluster(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray_cli = Path(sys.executable).parent / "ray"
    if not ray_cli.exists():
        pytest.skip("no ray command next to this Python")
    port = "6392"
    start = [str(ray_cli), "start", "--head", "--port", port, "--num-cpus", "1"]
    start += ["--include-dashboard", "false", "--disable-usage-stats"]
    subprocess.run(start, check=True, capture_output=True, timeout=120)
    try:
        with get_executor("ray", 2, address=f"127.0.0.1:{port}") as ex:
            assert "cluster at 127.0.0.1" in ex.describe()
            assert ex.map(_jobs(3)) == [0, 1, 4]
    finally:
        subprocess.run([str(ray_cli), "stop", "--force"], capture_output=True, timeout=120)


# ---------------------------------------------------------------- the loop


class InProcess(Executor):
    """Runs jobs here but claims ``workers``, so the loop trains candidates ahead."""

    backend = "test"

    def __init__(self, workers: int) -> None:
        super().__init__(workers)
        self.batches: list[int] = []

    def map(self, jobs: Sequence[Job[Any]], on_done: Any = None) -> list[Any]:
        self.batches.append(len(jobs))
        return [run_job(j) for j in jobs]


class JobLearner(FakeLearner):
    def job(self, graph: Any, factory: Any, **kw: Any) -> Job[Any]:
        return Job(kw.get("label") or "learn", self.learn, (graph, factory))


def test_candidates_trained_ahead_leave_the_serial_attempts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Three candidates trained at once; the first reaches p, so the run records only it (as the
    serial run does, which never trains the other two)."""
    g, e = _graph(), ("START", "GOAL")
    cands = []
    for i, hi in enumerate((9.0, 9.5, 9.8)):
        V = dict(g.vertices, GOAL=Region.box([8, 8], [hi, 10]))
        h = {v: v for v in V}
        cands.append(Candidate("reach_refine", e, g.replace(vertices=V), h, (e,), (e,), f"c{i}"))
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: cands)

    def outcome(graph: Any) -> FakeResult:
        p = 0.1 if graph is g else 1.0
        return FakeResult(graph, {e: FakeRollouts(p)}, ("START", "GOAL"))

    def run(executor: Executor | None) -> RefinementRun:
        learner = JobLearner(outcome)
        initial = learner.learn(g, None)
        config = RefineConfig(max_refinements=1, explore=None)
        chain = CertifiedChain(g)
        r = RefinementRun(
            None, learner, config, chain, initial, log=lambda s: None, executor=executor
        )  # type: ignore[arg-type]
        return r.run()

    ahead = InProcess(3)
    serial, parallel = run(None), run(ahead)
    assert ahead.batches == [3]

    def rows(r: RefinementRun) -> list[dict[str, Any]]:
        drop = ("seconds", "verify_seconds")
        return [{k: v for k, v in a.to_json().items() if k not in drop} for a in r.attempts]

    assert rows(parallel) == rows(serial)
    assert [a.description for a in parallel.attempts] == ["c0"] and parallel.attempts[0].accepted
    assert parallel.chain.current == serial.chain.current


# ---------------------------------------------------------------- whole runs

ARGS = ["run", "reach9", "--timesteps", "1000", "--n-eval", "16", "-p", "0.3"]
ARGS += ["--max-refinements", "2", "--seed", "3", "--quiet", "--no-progress"]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("par") / "serial"
    assert main([*ARGS, "--out", str(out)]) == 0
    return out


def test_a_process_pool_run_is_the_serial_run(serial_run: Path, tmp_path: Path) -> None:
    assert main([*ARGS, "--out", str(tmp_path / "pool"), "--workers", "2"]) == 0
    _same(serial_run, tmp_path / "pool")
    log = (tmp_path / "pool" / "refinement.log").read_text()
    assert "training 2 candidates at once on 2 process worker(s)" in log
    assert "[step1.2-add_refine]" in log, "the workers' log lines reach the run's log"


def test_a_ray_run_is_the_serial_run(serial_run: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    assert main([*ARGS, "--out", str(out), "--workers", "2", "--backend", "ray"]) == 0
    _same(serial_run, out)


def test_a_worker_killed_mid_run_does_not_lose_the_run(serial_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "refine", *ARGS, "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    log, killed = out / "refinement.log", None
    deadline = time.monotonic() + 300
    while killed is None and proc.poll() is None and time.monotonic() < deadline:
        if log.exists() and "training 2 candidates at once" in log.read_text():
            killed = _kill_a_worker(proc.pid)
        time.sleep(0.02)
    assert proc.wait(timeout=600) == 0
    assert killed is not None, "no worker was found to kill"
    assert "a worker process died" in log.read_text()
    _same(serial_run, out)


def _kill_a_worker(parent: int) -> int | None:
    for pid in _workers(parent):
        os.kill(pid, signal.SIGKILL)
        return pid
    return None


def test_kill_9_during_a_parallel_batch_leaves_no_worker_and_resumes(
    serial_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "k9"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "refine", *ARGS, "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    log, workers = out / "refinement.log", []
    deadline = time.monotonic() + 300
    while not workers and proc.poll() is None and time.monotonic() < deadline:
        if log.exists() and "training 2 candidates at once" in log.read_text():
            workers = _workers(proc.pid)
        time.sleep(0.02)
    assert workers, "the run had no workers to orphan"
    proc.kill()
    proc.wait()
    # a worker looks for its parent once a second; on a loaded machine that can take longer
    deadline = time.monotonic() + 60
    while [w for w in workers if _alive(w)] and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not [w for w in workers if _alive(w)], "orphaned workers run on"
    assert main(["run", "--out", str(out), "--resume", "--quiet", "--no-progress"]) == 0
    _same(serial_run, out)


def _workers(parent: int) -> list[int]:
    kids = subprocess.run(["pgrep", "-P", str(parent)], capture_output=True, text=True).stdout
    return [p for p in map(int, kids.split()) if b"spawn_main" in _cmdline(p)]


def _alive(pid: int) -> bool:
    """Running, not a zombie (an orphan's exit may be reaped late in a container)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _one_step(
    g: AbstractGraph, outcome: Any, executor: Executor | None, **config: Any
) -> RefinementRun:
    """One refinement step of ``g`` by a :class:`JobLearner` of ``outcome`` (``executor``:
    where its candidates train; None: here, one after another)."""
    learner = JobLearner(outcome)
    chain, initial = CertifiedChain(g), learner.learn(g, None)
    return RefinementRun(
        None,  # type: ignore[arg-type]
        learner,
        RefineConfig(max_refinements=1, **config),
        chain,
        initial,
        log=lambda s: None,
        executor=executor,
    ).run()


def _shrunk(g: AbstractGraph, hi: float, name: str, proc: str) -> Candidate:
    """A candidate of ``proc`` whose GOAL is cut to x <= ``hi``."""
    V = dict(g.vertices, GOAL=Region.box([8, 8], [hi, 10]))
    e = ("START", "GOAL")
    return Candidate(proc, e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), name)


@pytest.mark.parametrize(
    ("p_other", "want"),
    [
        (0.0, [("other", False, 0.0), ("route", True, 0.6)]),  # nothing else helps
        (0.5, [("other", False, 0.5), ("route", True, 0.6)]),  # the route helps more
        (0.7, [("other", True, 0.7), ("route", False, 0.6)]),  # the other one helps more
        (0.995, [("other", True, 0.995)]),  # the other one reaches p: no route is recorded
    ],
)
def test_a_route_trained_ahead_is_used_exactly_when_the_serial_run_would_use_it(
    monkeypatch: pytest.MonkeyPatch, p_other: float, want: list[tuple[str, bool, float]]
) -> None:
    """With workers, RouteRefine's candidate trains beside the other candidates; it is
    recorded only when none of them reached p, and accepted when it is the best of them."""
    import numpy as np

    g, e = _graph(), ("START", "GOAL")
    other = _shrunk(g, 9.0, "other", "or_refine")
    route = _shrunk(g, 9.5, "route", "route_refine")
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [other])
    made: list[int] = []

    def explore(*a: Any, **k: Any) -> Candidate:
        made.append(1)
        return route

    monkeypatch.setattr(loop, "explore_refine", explore)

    def outcome(graph: Any) -> FakeResult:
        p = 0.0 if graph is g else p_other if graph is other.graph else 0.6
        ro = FakeRollouts(p, (np.zeros((2, 2)),), np.zeros(1, bool))
        return FakeResult(graph, {e: ro}, ("START", "GOAL"))

    def run(executor: Executor | None) -> RefinementRun:
        return _one_step(g, outcome, executor)

    def rows(r: RefinementRun) -> list[tuple[str, bool, float | None]]:
        return [(a.description, a.accepted, a.p_after) for a in r.attempts]

    ahead = InProcess(2)
    serial, parallel = run(None), run(ahead)
    assert rows(parallel) == rows(serial)
    assert ahead.batches == [2], "the route trained beside the other candidate"
    assert rows(parallel) == want
    # the serial run makes the route only when it needs it; with workers it is made ahead
    assert len(made) == (2 if len(want) == 2 else 1)


def test_the_out_edges_of_a_vertex_train_at_once_with_the_serial_results(tmp_path: Path) -> None:
    """or9's source has two out-edges: DiRL trains them as jobs, with the same books, export,
    policies and TensorBoard sub-runs as one after another."""
    args = ["run", "or9", "--timesteps", "1000", "--n-eval", "16", "-p", "0.9"]
    args += ["--max-refinements", "1", "--seed", "2", "--quiet", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "s")]) == 0
    assert main([*args, "--out", str(tmp_path / "p"), "--workers", "2"]) == 0
    _same(tmp_path / "s", tmp_path / "p")
    for d in ("s", "p"):
        tb = tmp_path / d / "tensorboard" / "coarse"
        assert sorted(p.name for p in tb.iterdir()) == ["START-to-MID1", "START-to-MID2", "learner"]
        assert list((tb / "START-to-MID2").glob("events.out.tfevents.*"))


def test_the_hops_of_parallel_chains_train_at_once_with_the_serial_results(
    pool: ProcessExecutor, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two chains of three hops: each chain's next hop trains as soon as the hop before it
    ends (a hop's vertex is ready once the hop into it was trained ahead and succeeded), so
    neither chain waits for the other; nothing is trained twice, and DiRL's books are the
    serial search's."""
    import numpy as np
    from test_learn import tiny_config

    import envs
    from refine.learn import get_learner
    from refine.learn.plan import Switch
    from refine.learn.session import Session

    U = Region.universe(2)
    src = Region(2, Region.box([1, 1], [2, 2]).pieces + Region.box([6, 1], [7, 2]).pieces)
    V = {
        "S": src,
        "A": Region.box([0.5, 2.5], [2.5, 4.5]),
        "A2": Region.box([0.5, 3.5], [2.5, 5.5]),
        "B": Region.box([5.5, 2.5], [7.5, 4.5]),
        "B2": Region.box([5.5, 3.5], [7.5, 5.5]),
        "T": Region.box([0.5, 4.0], [7.5, 7.5]),
    }
    chains = (("S", "A", "A2", "T"), ("S", "B", "B2", "T"))
    E = {(c[i], c[i + 1]): U for c in chains for i in range(3)}
    g = AbstractGraph(2, V, E, "S", frozenset({"T"}))
    sw = Switch("S", chains, ([[1.5, 1.5]], [[6.5, 1.5]]))
    f = envs.edge_env_factory("dirl9", initial=src)
    batches: list[list[Any]] = []
    ahead = Session.train_ahead

    def spy(s: Session, edges: list[Any], then: Any = None) -> None:
        batches.append(list(edges))

        def more() -> list[Any]:
            new = then()
            batches[-1].extend(e for e in new if e not in batches[-1])
            return new

        ahead(s, edges, more)

    monkeypatch.setattr(Session, "train_ahead", spy)
    cfg = tiny_config(edge_horizon=40, edge_timesteps=2048, deterministic=False)
    one = get_learner("dirl", cfg).learn(g, f, switches=[sw], seed=0)
    batches.clear()
    two = get_learner("dirl", cfg).learn(g, f, switches=[sw], seed=0, executor=pool)
    assert all(r.successes > 0 for r in one.rollouts.values())  # every hop is reached
    # one batch: each chain's next hop joins it as the hop before it ends
    first, *rest = [b for b in batches if b]
    assert first[:2] == [("S", "A"), ("S", "B")] and not rest, batches
    assert set(first[2:4]) == {("A", "A2"), ("B", "B2")}
    assert set(first[4:]) == {("A2", "T"), ("B2", "T")}
    assert one.history == two.history and one.timesteps == two.timesteps
    for e, ro in one.rollouts.items():
        assert np.array_equal(ro.success, two.rollouts[e].success), e
        assert np.array_equal(ro.starts, two.rollouts[e].starts), e


def test_a_scoped_learn_call_in_a_worker_leaves_out_what_it_would_leave_out_here(
    pool: ProcessExecutor,
) -> None:
    """A candidate's call names its scope; a reused edge outside it whose starts are those of
    an estimate it has is no work here, so it is kept, in a worker as in this process (the
    policy travels without its estimates, but with which ones it has)."""
    from test_learn import tiny_config

    import envs
    from refine.learn import get_learner

    U = Region.universe(2)
    V = {
        "S": Region.box([1, 1], [2, 2]),
        "A": Region.box([0.5, 2.5], [2.5, 4.5]),
        "T": Region.box([0.5, 4.0], [3.5, 7.5]),
    }
    g = AbstractGraph(2, V, {("S", "A"): U, ("A", "T"): U}, "S", frozenset({"T"}))
    f = envs.edge_env_factory("dirl9", initial=V["S"])
    cfg = tiny_config(edge_horizon=40, edge_timesteps=1024, deterministic=False)
    learner = get_learner("dirl", cfg)
    first = learner.learn(g, f)
    assert first.rollouts[("S", "A")].successes > 0  # A is reached: its out-edge is learned
    kw: dict[str, Any] = {"reuse": {("S", "A"): first.policies[("S", "A")]}, "scope": {("A", "T")}}
    here = learner.learn(g, f, salt="again", **kw)
    (there,) = pool.map([learner.job(g, f, salt="again", **kw)])
    assert here.deferred == there.deferred == frozenset()
    assert set(here.rollouts) == set(there.rollouts) == {("S", "A"), ("A", "T")}
    for e, ro in here.rollouts.items():
        assert (ro.success == there.rollouts[e].success).all(), e


@pytest.mark.parametrize(("route_first", "want"), [(0.5, ["route"]), (0.9, ["route", "other"])])
def test_a_route_first_is_made_once_with_or_without_workers(
    monkeypatch: pytest.MonkeyPatch, route_first: float, want: list[str]
) -> None:
    """An edge below ``route_first`` gets its route before the other candidates, with workers
    too: it is made and trained once (not also ahead), and the attempts are the serial run's."""
    import numpy as np

    g, e = _graph(), ("START", "GOAL")
    other, route = _shrunk(g, 9.0, "other", "or_refine"), _shrunk(g, 9.5, "route", "route_refine")
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [other])
    made: list[int] = []
    monkeypatch.setattr(loop, "explore_refine", lambda *a, **k: made.append(1) or route)

    def outcome(graph: Any) -> FakeResult:
        p = 0.0 if graph is g else 0.7 if graph is other.graph else 0.6
        ro = FakeRollouts(p, (np.zeros((2, 2)),), np.zeros(1, bool))
        return FakeResult(graph, {e: ro}, ("START", "GOAL"))

    def run(executor: Executor | None) -> list[str]:
        r = _one_step(g, outcome, executor, route_first=route_first)
        return [a.description for a in r.attempts]

    assert run(None) == want and made == [1]
    assert run(InProcess(2)) == want and made == [1, 1]  # not made ahead as well
