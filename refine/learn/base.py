"""What every learner shares: configuration, the result type, edge training and evaluation,
best paths, logging and progress."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import zlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, cast

import numpy as np

from envs.edge import EdgeEnvFactory, Prefix, PrefixEdge, ReplayEdgeEnvFactory, replays
from envs.types import BoolArray, FloatArray, Sampler, TaskFn
from refine.learn.path import PathRollouts, path_edges, run_path
from refine.learn.policy import EdgePolicy, save_policies
from refine.learn.ppo import (
    ObsScaler,
    PPOConfig,
    ScaledVecEnv,
    get_config,
    make_ppo,
    set_threads,
)
from refine.learn.rollouts import EdgeRollouts, run_edge
from refine.learn.task import EdgeTask
from spectrl.atomic import atomic_write_text
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey


@dataclass(frozen=True)
class LearnConfig:
    """Settings shared by the learners.

    * ``ppo``: ``"fast"``, ``"paper"`` or a :class:`PPOConfig`.
    * ``edge_timesteps``: the most training timesteps one edge gets.
    * ``eval_every``/``n_check``/``stop_at``/``patience``: every ``eval_every`` timesteps the
      edge is checked with ``n_check`` rollouts; training stops once the estimate reaches
      ``stop_at`` (``None``: never early) or after ``patience`` checks without improving the best
      estimate by 0.01 (``None``: no patience).
    * ``give_up``: stop an edge once it has had this many timesteps without reaching its
      target even once -- in no training episode and no check rollout (``None``: never). A
      dead end (a target the edge cannot reach, such as DiRL's ``R02 -> R22``) then costs
      ``give_up`` timesteps instead of ``patience + 1`` checks. The rule only fires while the
      target has never been seen, but edges can be learned by reward shaping alone with no
      training episode reaching the target: with ``fast32``, ``R20 -> R22`` first succeeded in a
      check after 32k timesteps with zero training hits, so 24k cut it off on 4 of 5 seeds of
      benchmarks/dirl_rooms.py; 48k (six checks of 8192) did not.
    * ``keep_best``: when an edge stops below its best check estimate (patience, budget),
      restore the parameters of the best check (the deterministic policy of a small-batch PPO
      can swing between checks); the reported estimate is still a fresh ``n_eval`` evaluation.
    * ``n_eval``: rollouts per edge for the reported estimate (the paper uses 1000);
      ``n_path_eval``: end-to-end runs of the path policy (0: skip).
    * ``edge_horizon``: steps per edge (default: the factory's horizon).
    * ``deterministic``: evaluate with the policies' deterministic actions.
    * reward shaping: ``reach_bonus``, ``unsafe_penalty``, ``progress_scale`` (see
      :mod:`refine.learn.task`).
    * ``progress``: a tqdm bar; ``log_dir``: TensorBoard scalars (per-edge success).
    """

    ppo: str | PPOConfig = "fast"
    edge_timesteps: int = 100_000
    eval_every: int = 8192
    n_check: int = 200
    stop_at: float | None = 0.98
    patience: int | None = 8
    give_up: int | None = 49_152
    keep_best: bool = True
    n_eval: int = 1000
    n_path_eval: int = 1000
    edge_horizon: int | None = None
    deterministic: bool = True
    reach_bonus: float = 10.0
    unsafe_penalty: float = -10.0
    progress_scale: float = 1.0
    shaping: str = "region"
    seed: int = 0
    progress: bool = False
    log_dir: str | None = None

    def __post_init__(self) -> None:
        for key in ("edge_timesteps", "eval_every", "n_check", "n_eval"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise LearnError(f"LearnConfig.{key} must be an integer >= 1, got {v!r}")
        if not isinstance(self.n_path_eval, int) or self.n_path_eval < 0:
            raise LearnError(f"LearnConfig.n_path_eval must be >= 0, got {self.n_path_eval!r}")
        if self.edge_horizon is not None and self.edge_horizon < 1:
            raise LearnError(f"LearnConfig.edge_horizon must be >= 1, got {self.edge_horizon}")
        if self.stop_at is not None and not 0.0 < self.stop_at <= 1.0:
            raise LearnError(f"LearnConfig.stop_at must be in (0, 1], got {self.stop_at}")
        if self.give_up is not None and self.give_up < 1:
            raise LearnError(f"LearnConfig.give_up must be >= 1, got {self.give_up}")
        if self.patience is not None and self.patience < 1:
            raise LearnError(f"LearnConfig.patience must be >= 1, got {self.patience}")
        get_config(self.ppo)

    @property
    def ppo_config(self) -> PPOConfig:
        return get_config(self.ppo)

    def replace(self, **changes: Any) -> LearnConfig:
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["ppo"] = self.ppo_config.to_json()
        return d


@dataclass(eq=False)
class LearnResult:
    """What a learner returns.

    ``policies``/``rollouts``: per trained (or reused) edge; ``rollouts[e]`` are the ``n_eval``
    evaluation runs from the start distribution the edge was trained for. ``starts[v]``: the
    start states used for the edges out of ``v`` (the initial states for the source, else the
    reach states of ``v``'s best incoming edge). ``best_path``: the cheapest path (cost
    ``-log p̂``) from the source to a final vertex, ``None`` if none has positive estimates;
    ``product``: the product of the edge estimates along it, ``product_ci`` the product of the
    edges' Wilson bounds (a heuristic band, not an exact interval); ``end_to_end``: the measured
    runs of the composed path policy (monitor ``ζ ⊨ G``).
    """

    learner: str
    graph: AbstractGraph
    config: LearnConfig
    policies: dict[EdgeKey, EdgePolicy]
    rollouts: dict[EdgeKey, EdgeRollouts]
    starts: dict[str, FloatArray]
    best_path: tuple[str, ...] | None
    product: float
    product_ci: tuple[float, float]
    end_to_end: PathRollouts | None
    timesteps: dict[EdgeKey, int]
    seconds: dict[EdgeKey, float]
    eval_steps: int
    total_seconds: float
    reused: frozenset[EdgeKey] = frozenset()
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def estimates(self) -> dict[EdgeKey, float]:
        return {e: r.p_hat for e, r in self.rollouts.items()}

    @property
    def total_timesteps(self) -> int:
        return sum(self.timesteps.values())

    @property
    def end_to_end_p(self) -> float:
        return 0.0 if self.end_to_end is None else self.end_to_end.p_hat

    @property
    def end_to_end_ci(self) -> tuple[float, float]:
        return (0.0, 1.0) if self.end_to_end is None else self.end_to_end.ci95()

    def summary(self) -> dict[str, Any]:
        return {
            "learner": self.learner,
            "best_path": None if self.best_path is None else list(self.best_path),
            "product": self.product,
            "product_ci": list(self.product_ci),
            "end_to_end": self.end_to_end_p,
            "end_to_end_ci": list(self.end_to_end_ci),
            "end_to_end_n": 0 if self.end_to_end is None else self.end_to_end.n,
            "edges": [
                {
                    "edge": list(e),
                    **r.summary(),
                    "timesteps": self.timesteps.get(e, 0),
                    "seconds": self.seconds.get(e, 0.0),
                    "reused": e in self.reused,
                }
                for e, r in self.rollouts.items()
            ],
            "total_timesteps": self.total_timesteps,
            "eval_steps": self.eval_steps,
            "total_seconds": self.total_seconds,
            "config": self.config.to_json(),
        }

    def save(self, directory: str | os.PathLike[str]) -> None:
        """``summary.json`` and the policies (see :func:`refine.learn.policy.save_policies`)."""
        save_policies(directory, self.policies)
        atomic_write_text(
            Path(directory) / "summary.json", json.dumps(self.summary(), indent=1) + "\n"
        )


def edge_seed(seed: int, edge: EdgeKey, salt: str = "") -> int:
    """A stable per-edge seed (independent of Python's hash randomisation)."""
    return zlib.crc32(f"{seed}|{edge[0]}|{edge[1]}|{salt}".encode()) % (2**31 - 1)


def best_path(
    graph: AbstractGraph, estimates: Mapping[EdgeKey, float]
) -> tuple[tuple[str, ...] | None, float]:
    """The path from the source to a final vertex maximising the product of edge estimates
    (edges without an estimate or with estimate 0 are unusable); ``(None, 0.0)`` if none."""
    order = graph.topological_order()
    if order is None:
        raise LearnError(f"the graph has a cycle {graph.find_cycle()}; abstract graphs are DAGs")
    cost = {graph.source: 0.0}
    parent: dict[str, str] = {}
    for u in order:
        if u not in cost:
            continue
        for v in sorted(graph.successors(u)):
            p = estimates.get((u, v), 0.0)
            if p <= 0.0:
                continue
            c = cost[u] - math.log(p)
            if c < cost.get(v, math.inf) - 1e-12:
                cost[v] = c
                parent[v] = u
    finals = sorted((cost[f], f) for f in graph.finals if f in cost)
    if not finals:
        return None, 0.0
    c, f = finals[0]
    path = [f]
    while path[-1] != graph.source:
        path.append(parent[path[-1]])
    return tuple(reversed(path)), math.exp(-c)


class Session:
    """One learning run: trains and evaluates edges, keeps the books."""

    def __init__(
        self, learner: str, graph: AbstractGraph, factory: EdgeEnvFactory, config: LearnConfig
    ) -> None:
        if graph.dim != factory.state_dim:
            raise LearnError(
                f"the graph has dimension {graph.dim} but the environment's states have "
                f"{factory.state_dim}"
            )
        if graph.topological_order() is None:
            raise LearnError(f"the graph has a cycle {graph.find_cycle()}")
        self.learner = learner
        self.graph = graph
        self.factory = factory
        self.config = config
        self.ppo = config.ppo_config
        #: called with every newly trained edge policy once it is evaluated (checkpointing)
        self.on_edge: Callable[[EdgeKey, EdgePolicy], None] | None = None
        self.horizon = int(config.edge_horizon or factory.horizon)
        #: the factory starts non-source edges by replaying the path policy (DESIGN.md §7)
        self.replays = replays(factory)
        #: per vertex, the edge whose reach states are its start pool (its best incoming edge)
        self.via: dict[str, EdgeKey] = {}
        set_threads(self.ppo.torch_threads)
        self.t0 = time.perf_counter()
        self.policies: dict[EdgeKey, EdgePolicy] = {}
        self.rollouts: dict[EdgeKey, EdgeRollouts] = {}
        self.tasks: dict[EdgeKey, EdgeTask] = {}
        self.starts: dict[str, FloatArray] = {}
        self.timesteps: dict[EdgeKey, int] = {}
        self.seconds: dict[EdgeKey, float] = {}
        self.reused: set[EdgeKey] = set()
        self.history: list[dict[str, Any]] = []
        self.eval_steps = 0
        self.global_steps = 0
        self.checks: dict[EdgeKey, list[tuple[int, float, int]]] = {}
        self.train_hits: dict[EdgeKey, int] = {}
        self._best_check: dict[EdgeKey, float] = {}
        self._stale: dict[EdgeKey, int] = {}
        self._best_params: dict[EdgeKey, dict[str, Any]] = {}
        self.writer: Any = None
        if config.log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=config.log_dir)
        from tqdm import tqdm

        self.bar = tqdm(desc=learner, unit="step", disable=not config.progress, leave=False)

    # ------------------------------------------------------------------ starts
    def set_starts(
        self, vertex: str, states: FloatArray | None, via: EdgeKey | None = None
    ) -> None:
        """Record the start pool of ``vertex`` (``None``: the initial-state distribution) and
        ``via``, the edge into ``vertex`` whose reach states these are (a replaying factory
        needs it to rebuild the path policy to ``vertex``, see :meth:`prefix`)."""
        if via is not None:
            if via[1] != vertex or via not in self.policies:
                raise LearnError(f"{via} is not a trained edge into {vertex!r}")
            self.via[vertex] = via
        if states is None:
            rng = np.random.default_rng(edge_seed(self.config.seed, (vertex, ""), "init"))
            states = np.asarray(self.factory.initial_states(rng, self.config.n_eval), np.float64)
        if len(states) == 0:
            raise LearnError(f"vertex {vertex!r} has no start states")
        self.starts[vertex] = np.asarray(states, dtype=np.float64)

    def _sampler(self, vertex: str) -> Sampler:
        if vertex == self.graph.source:
            return self.factory.initial_states
        pool = self.starts[vertex]

        def sample(rng: np.random.Generator, n: int) -> FloatArray:
            out: FloatArray = pool[rng.integers(0, len(pool), size=n)]
            return out

        return sample

    def prefix(self, vertex: str) -> Prefix:
        """The path policy from the source to ``vertex`` along the recorded best incoming edges
        (``via``), as a :data:`~envs.edge.Prefix` for a replaying factory."""
        out: list[PrefixEdge] = []
        v = vertex
        while v != self.graph.source:
            e = self.via.get(v)
            if e is None:
                raise LearnError(
                    f"no path policy to {vertex!r} is known (set_starts({v!r}, ..., via=edge))"
                )
            if len(out) > len(self.graph.vertices):
                raise LearnError(f"the recorded path to {vertex!r} has a cycle")
            task = self.task(e)
            out.append(
                PrefixEdge(
                    e,
                    self.policies[e],
                    task.target,
                    task.safe,
                    task.target_point,
                    self.horizon,
                    self.config.deterministic,
                )
            )
            v = e[0]
        return tuple(reversed(out))

    def _replay(self, vertex: str) -> Prefix | None:
        return self.prefix(vertex) if self.replays and vertex != self.graph.source else None

    def _eval_starts(self, edge: EdgeKey, n: int, salt: str) -> FloatArray:
        rng = np.random.default_rng(edge_seed(self.config.seed, edge, salt))
        return np.asarray(self._sampler(edge[0])(rng, n), dtype=np.float64)

    # ------------------------------------------------------------------ edges
    def task(self, edge: EdgeKey) -> EdgeTask:
        if edge not in self.tasks:
            c = self.config
            self.tasks[edge] = EdgeTask.from_graph(
                self.graph,
                edge,
                self.factory.bounds,
                reach_bonus=c.reach_bonus,
                unsafe_penalty=c.unsafe_penalty,
                progress_scale=c.progress_scale,
                shaping=c.shaping,
            )
        return self.tasks[edge]

    def _counting(self, edge: EdgeKey, task: EdgeTask) -> TaskFn:
        """``task``, also counting the training episodes that reach the target
        (``self.train_hits[edge]``)."""
        self.train_hits.setdefault(edge, 0)

        def counted(prev: FloatArray, states: FloatArray) -> tuple[FloatArray, BoolArray]:
            reward, done, reached = task.step(prev, states)
            self.train_hits[edge] += int(np.count_nonzero(reached))
            return reward, done

        return counted

    def new_policy(self, edge: EdgeKey) -> EdgePolicy:
        task = self.task(edge)
        seed = edge_seed(self.config.seed, edge, "train")
        replay = self._replay(edge[0])
        if replay is not None:
            venv = cast(ReplayEdgeEnvFactory, self.factory).make(
                self.ppo.num_envs,
                task=self._counting(edge, task),
                starts=replay,
                target=task.target_point,
                seed=seed,
                max_episode_steps=self.horizon,
            )
        else:
            venv = self.factory.make(
                self.ppo.num_envs,
                task=self._counting(edge, task),
                starts=self._sampler(edge[0]),
                target=task.target_point,
                seed=seed,
                max_episode_steps=self.horizon,
            )
        scaler = ObsScaler.for_space(venv.observation_space) if self.ppo.scale_obs else None
        model = make_ppo(venv if scaler is None else ScaledVecEnv(venv, scaler), self.ppo, seed)
        pol = EdgePolicy(
            edge, model, self.ppo, task.target_point, self.horizon, task.params(), 0, seed, scaler
        )
        self.policies[edge] = pol
        return pol

    def train_chunk(self, edge: EdgeKey, timesteps: int) -> float:
        """Train ``edge`` for about ``timesteps`` more steps (whole PPO updates) and return the
        check estimate from ``n_check`` rollouts."""
        pol = self.policies.get(edge) or self.new_policy(edge)
        t0 = time.perf_counter()
        steps = max(timesteps, 1)
        before = pol.model.num_timesteps
        pol.model.learn(total_timesteps=steps, reset_num_timesteps=False)
        done = pol.model.num_timesteps - before
        pol.timesteps += done
        self.timesteps[edge] = self.timesteps.get(edge, 0) + done
        self.global_steps += done
        self.bar.update(done)
        ro = self.evaluate(edge, self.config.n_check, f"check{pol.timesteps}")
        self.seconds[edge] = self.seconds.get(edge, 0.0) + time.perf_counter() - t0
        self.log(edge, "check", ro.p_hat)
        self.checks.setdefault(edge, []).append(
            (pol.timesteps, ro.p_hat, self.train_hits.get(edge, 0))
        )
        best = self._best_check.get(edge, -1.0)
        if ro.p_hat > best + 0.01:
            self._best_check[edge] = ro.p_hat
            self._stale[edge] = 0
            if self.config.keep_best:
                self._best_params[edge] = {
                    k: v.detach().clone() for k, v in pol.model.policy.state_dict().items()
                }
        else:
            self._stale[edge] = self._stale.get(edge, 0) + 1
        return ro.p_hat

    def should_stop(self, edge: EdgeKey, p_check: float) -> bool:
        c = self.config
        if c.stop_at is not None and p_check >= c.stop_at:
            return True
        if c.patience is not None and self._stale.get(edge, 0) >= c.patience:
            return True
        if (
            c.give_up is not None
            and self.timesteps.get(edge, 0) >= c.give_up
            and self.never_reached(edge)
        ):
            return True
        return self.timesteps.get(edge, 0) >= c.edge_timesteps

    def never_reached(self, edge: EdgeKey) -> bool:
        """Whether no training episode and no check rollout of ``edge`` has reached its target."""
        return self.train_hits.get(edge, 0) == 0 and all(
            p == 0.0 for _, p, _ in self.checks.get(edge, [])
        )

    def train(self, edge: EdgeKey) -> EdgePolicy:
        """Train ``edge`` from its source's start pool until a stopping rule fires."""
        while True:
            left = self.config.edge_timesteps - self.timesteps.get(edge, 0)
            p = self.train_chunk(edge, min(self.config.eval_every, max(left, 1)))
            if self.should_stop(edge, p):
                best = self._best_params.get(edge)
                if best is not None and p < self._best_check.get(edge, -1.0):
                    self.policies[edge].model.policy.load_state_dict(best)
                return self.policies[edge]

    def evaluate(self, edge: EdgeKey, n: int, salt: str = "eval") -> EdgeRollouts:
        pol = self.policies[edge]
        task = self.task(edge)
        starts = self._eval_starts(edge, n, salt)
        ro = run_edge(
            self.factory,
            pol,
            edge,
            task.target,
            task.safe,
            task.target_point,
            starts,
            self.horizon,
            edge_seed(self.config.seed, edge, salt),
            self.config.deterministic,
            self._replay(edge[0]),
        )
        self.eval_steps += sum(len(t) - 1 for t in ro.trajectories)
        return ro

    def final_eval(self, edge: EdgeKey) -> EdgeRollouts:
        t0 = time.perf_counter()
        ro = self.evaluate(edge, self.config.n_eval, "eval")
        self.rollouts[edge] = ro
        self.seconds[edge] = self.seconds.get(edge, 0.0) + time.perf_counter() - t0
        self.timesteps.setdefault(edge, 0)
        self.log(edge, "success", ro.p_hat)
        self.history.append({"edge": list(edge), "p_hat": ro.p_hat, "timesteps": self.global_steps})
        if self.on_edge is not None and edge not in self.reused:
            self.on_edge(edge, self.policies[edge])
        return ro

    def reuse(self, edge: EdgeKey, policy: EdgePolicy) -> None:
        if policy.edge != edge:
            raise LearnError(f"the policy for {policy.edge} cannot be reused for {edge}")
        self.policies[edge] = policy
        self.reused.add(edge)

    def log(self, edge: EdgeKey, what: str, value: float) -> None:
        if self.writer is not None:
            tag = f"{edge[0]}->{edge[1]}".replace(" ", "_")
            self.writer.add_scalar(f"{what}/{tag}", value, self.global_steps)
        self.bar.set_postfix_str(f"{edge[0]}->{edge[1]} {what} {value:.2f}")

    # ------------------------------------------------------------------ result
    def result(self) -> LearnResult:
        est = {e: r.p_hat for e, r in self.rollouts.items()}
        path, prod = best_path(self.graph, est)
        ci = (0.0, 0.0)
        e2e: PathRollouts | None = None
        if path is not None:
            lo = hi = 1.0
            for e in path_edges(path):
                a, b = self.rollouts[e].ci95()
                lo, hi = lo * a, hi * b
            ci = (lo, hi)
            if self.config.n_path_eval > 0:
                e2e = run_path(
                    self.factory,
                    self.graph,
                    path,
                    self.policies,
                    {e: self.task(e).target_point for e in path_edges(path)},
                    self.config.n_path_eval,
                    edge_seed(self.config.seed, ("", ""), "path"),
                    self.horizon,
                    self.config.deterministic,
                )
                self.eval_steps += sum(len(t) - 1 for t in e2e.trajectories)
                if self.writer is not None:
                    self.writer.add_scalar("end_to_end/success", e2e.p_hat, self.global_steps)
        if self.writer is not None:
            self.writer.add_scalar("product/success", prod, self.global_steps)
            self.writer.flush()
            self.writer.close()
        self.bar.close()
        return LearnResult(
            self.learner,
            self.graph,
            self.config,
            dict(self.policies),
            dict(self.rollouts),
            dict(self.starts),
            path,
            prod,
            ci,
            e2e,
            dict(self.timesteps),
            dict(self.seconds),
            self.eval_steps,
            time.perf_counter() - self.t0,
            frozenset(self.reused),
            list(self.history),
        )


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
