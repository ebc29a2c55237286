"""One learning run over an abstract graph: the books a learner keeps while it trains edges.

A :class:`Session` knows where each vertex's runs start (its start pool, or the path policy to
replay there), turns an edge into an :class:`~refine.learn.jobs.EdgeJob`, runs the job
(:mod:`refine.learn.trainer`) with logging and progress callbacks, and assembles the
:class:`~refine.learn.result.LearnResult`: the best path, its product estimate and the measured
end-to-end success of the path policy. DiRL and LSTS differ only in which edge they train next.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from envs.edge import EdgeEnvFactory, Prefix, PrefixEdge, replays
from envs.types import FloatArray
from refine.learn.ahead import train_ahead
from refine.learn.callbacks import (
    CallbackList,
    Progress,
    TensorBoardChecks,
    TrainCallback,
    most_timesteps,
)
from refine.learn.config import LearnConfig
from refine.learn.jobs import EdgeJob, evaluate, rollout_steps
from refine.learn.measure import path_runs
from refine.learn.path import PathRollouts
from refine.learn.plan import Plan, Switch, best_plan, live_switches, plan_value
from refine.learn.policy import EdgePolicy, Params, edge_tag, warm_params
from refine.learn.ppo import set_threads
from refine.learn.result import LearnResult, best_path, edge_seed
from refine.learn.rollouts import EdgeRollouts
from refine.learn.task import EdgeTask
from refine.learn.trainer import (
    EdgeTrainer,
    TrainedEdge,
    best_of_restarts,
    edge_tensorboard,
    finish,
)
from refine.parallel.base import Executor, same_digest
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey

LOG = logging.getLogger(__name__)


class Session:
    """One learning run: trains and evaluates edges, keeps the books."""

    def __init__(
        self,
        learner: str,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        config: LearnConfig,
        switches: Sequence[Switch] = (),
        horizons: Mapping[EdgeKey, int] | None = None,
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
        #: the switches whose chains runs take by their state (§7b), at most one per route
        self.switches = live_switches(graph, switches)
        self.factory = factory
        self.config = config
        #: called with every newly trained edge policy once it is evaluated (checkpointing)
        self.on_edge: Callable[[EdgeKey, EdgePolicy], None] | None = None
        self.horizon = int(config.edge_horizon or factory.horizon)
        #: edges with a horizon of their own (RouteRefine's hops), at most ``horizon``
        self.horizons = {e: min(int(h), self.horizon) for e, h in (horizons or {}).items()}
        #: the factory starts non-source edges by replaying the path policy (docs/DESIGN.md §7)
        self.replays = replays(factory)
        #: per vertex, the edge whose reach states are its start pool (its best incoming edge)
        self.via: dict[str, EdgeKey] = {}
        set_threads(config.ppo_config.torch_threads)
        self.t0 = time.perf_counter()
        self.policies: dict[EdgeKey, EdgePolicy] = {}
        self.rollouts: dict[EdgeKey, EdgeRollouts] = {}
        self.tasks: dict[EdgeKey, EdgeTask] = {}
        self.starts: dict[str, FloatArray] = {}
        self.timesteps: dict[EdgeKey, int] = {}
        self.seconds: dict[EdgeKey, float] = {}
        self.trainers: dict[EdgeKey, EdgeTrainer] = {}
        self.reused: set[EdgeKey] = set()
        #: reused edges whose starts had not changed: their estimate is the one they had
        self.kept: set[EdgeKey] = set()
        self.history: list[dict[str, Any]] = []
        self.eval_steps = 0
        self.global_steps = 0
        self._writers: dict[str, Any] = {}
        self._sb3_loggers: list[Any] = []
        self._loggers: dict[EdgeKey, CallbackList] = {}
        self._bars: dict[EdgeKey, Any] = {}
        #: trains the edges of one DiRL frontier at once (None: here, one after another)
        self.executor: Executor | None = None
        #: edges trained by jobs, waiting for final_eval to book them
        self.done: dict[EdgeKey, TrainedEdge] = {}
        #: roll the plan out end to end in :meth:`result` (else :func:`measure.measured` can)
        self.measure_path = True
        #: the edges the caller needs (``Learner.learn``), and the reused ones left out
        self.scope: frozenset[EdgeKey] | None = None
        self.deferred: set[EdgeKey] = set()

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
            t, pol, h = self.task(e), self.policies[e], self.horizon_of(e)
            edge = PrefixEdge(
                e, pol, t.target, t.safe, t.target_point, h, self.config.deterministic
            )
            out.append(edge)
            v = e[0]
        return tuple(reversed(out))

    def horizon_of(self, edge: EdgeKey) -> int:
        return self.horizons.get(edge, self.horizon)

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

    def job(self, edge: EdgeKey) -> EdgeJob:
        """The edge as a job, starting where its source's runs start."""
        u = edge[0]
        source = u == self.graph.source
        pool = None if source else self.starts[u]
        for sw in self.switches:
            if sw.at == u and edge[1] in sw.heads:
                pool = self.branch_pool(sw, edge[1])
        return EdgeJob(
            edge,
            self.task(edge),
            self.config.for_hop() if edge in self.horizons else self.config,
            self.horizon_of(edge),
            pool=pool,
            prefix=self.prefix(u) if self.replays and not source else None,
            init=self.warm_start(edge),
        )

    def warm_start(self, edge: EdgeKey) -> Params | None:
        """What a hop starts training from (``LearnConfig.warm_start``): the network of the edge
        its source was reached by, if that has the hop's PPO settings."""
        on = self.config.warm_start and edge in self.horizons
        pol = self.policies.get(self.via.get(edge[0], ("", ""))) if on else None
        return warm_params(pol) if pol and pol.config == self.config.ppo_config else None

    def branch_pool(self, sw: Switch, head: str) -> FloatArray:
        """The start states of ``sw.at`` that take the chain through ``head`` (its group's
        anchors if none does: the chain is then trained, and unused)."""
        i = sw.heads.index(head)
        X = self.starts[sw.at]
        mine = X[sw.select(X) == i]
        return mine if len(mine) else sw.anchors[i]

    def shares(self) -> dict[str, FloatArray]:
        """Per switch, the share of its vertex's start states each chain takes."""
        return {s.key: s.shares(self.starts[s.at]) for s in self.switches if s.at in self.starts}

    # ------------------------------------------------------------------ edges
    def trainer(self, edge: EdgeKey) -> EdgeTrainer:
        if edge not in self.trainers:
            self.trainers[edge] = EdgeTrainer(self.job(edge), self.factory)
            self.policies[edge] = self.trainers[edge].policy
        return self.trainers[edge]

    def _logger(self, edge: EdgeKey) -> CallbackList:
        """Progress and TensorBoard callbacks of ``edge``, bound to its trainer."""
        if edge not in self._loggers:
            tr = self.trainer(edge)
            cbs: list[TrainCallback] = [Progress(self._bar(edge))]
            if self._tb:
                cbs.append(TensorBoardChecks(self._edge_writer(edge, tr)))
            log = CallbackList(cbs)
            log.init_callback(tr)
            log.on_training_start()
            self._loggers[edge] = log
        return self._loggers[edge]

    def train_chunk(self, edge: EdgeKey, timesteps: int) -> float:
        """Train ``edge`` for about ``timesteps`` more steps and return its check estimate
        (LSTS trains its edges chunk by chunk)."""
        tr, log = self.trainer(edge), self._logger(edge)
        before = tr.timesteps
        check = tr.chunk(timesteps)
        log.on_check(check)
        self._count(edge, tr, tr.timesteps - before)
        return check.p_hat

    def train(self, edge: EdgeKey) -> EdgePolicy:
        """Train ``edge`` from its source's start pool until a stopping rule fires, with
        restarts (:func:`~refine.learn.trainer.best_of_restarts`)."""
        tr, log = self.trainer(edge), self._logger(edge)
        before = tr.timesteps
        tr = best_of_restarts(tr, log.callbacks, lambda: [Progress(self._bar(edge))])
        self.trainers[edge] = tr
        self.policies[edge] = tr.policy
        self._count(edge, tr, tr.timesteps - before)
        return tr.policy

    def train_ahead(
        self, edges: list[EdgeKey], then: Callable[[], list[EdgeKey]] | None = None
    ) -> None:
        """With an executor, train ``edges`` as jobs at once, and the edges ``then()`` names as
        each ends (:func:`refine.learn.ahead.train_ahead`); without one, nothing: each edge
        is trained by :meth:`train` in its turn."""
        if self.executor is None or len(edges) < 2:
            return

        def keep(e: EdgeKey, job: EdgeJob, done: TrainedEdge) -> None:
            self.done[e] = done
            self.policies[e] = done.policy
            self.remember(job, done)  # as a trainer's here: later calls reuse it

        log_dir = self.config.log_dir
        train_ahead(self.executor, edges, self.job, self.factory, log_dir, keep, then)

    def _count(self, edge: EdgeKey, tr: EdgeTrainer, done: int) -> None:
        self.timesteps[edge] = tr.timesteps
        self.seconds[edge] = tr.seconds
        self.global_steps += done

    def never_reached(self, edge: EdgeKey) -> bool:
        return self.trainers[edge].never_reached()

    def final_eval(self, edge: EdgeKey) -> EdgeRollouts:
        """The reported ``n_eval`` estimate of ``edge`` (trained here, by a job, or reused)."""
        if edge in self.done:
            done = self.done.pop(edge)
            self.global_steps += done.timesteps
        elif edge in self.trainers:
            tr = self.trainers.pop(edge)
            done = finish(tr)
            self.remember(tr.job, done)
        else:
            done = self._evaluate_reused(edge)
        self.record(edge, done)
        if self.on_edge is not None and edge not in self.reused:
            self.on_edge(edge, self.policies[edge])
        return done.rollouts

    def _evaluate_reused(self, edge: EdgeKey) -> TrainedEdge:
        """A reused policy's estimate from its source's starts now; where they are the starts
        of an estimate it already has, that one (the rollouts are seeded by what the key
        holds, so they would come out the same; their steps are booked all the same, so a
        resumed run, which rolls them out again, reports the same numbers)."""
        t0 = time.perf_counter()
        job, pol = self.job(edge), self.policies[edge]
        hit = pol.estimates.get(job.estimate_key())
        if hit is not None and (hit[0] is self.factory or same_digest(hit[0], self.factory)):
            ro = hit[1]
            self.kept.add(edge)
        else:
            ro = evaluate(job, self.factory, pol, self.config.n_eval)
        done = TrainedEdge(pol, ro, 0, time.perf_counter() - t0, rollout_steps(ro), [], 0)
        self.remember(job, done)
        return done

    def remember(self, job: EdgeJob, done: TrainedEdge) -> None:
        # the latest only (the result holds the same rollouts); a replayed prefix's policies
        # are part of the starts, which the key does not hold
        if job.prefix is None:
            done.policy.estimates = {job.estimate_key(): (self.factory, done.rollouts)}

    def record(self, edge: EdgeKey, done: TrainedEdge) -> None:
        """Book a finished edge job."""
        self.policies[edge] = done.policy
        self.rollouts[edge] = done.rollouts
        self.timesteps[edge] = done.timesteps
        self.seconds[edge] = done.seconds
        self.eval_steps += done.eval_steps
        ro = done.rollouts
        lo, hi = ro.ci95()
        if edge in self.reused:
            how = "reused, same starts" if edge in self.kept else "reused, re-evaluated"
        else:
            how = f"trained {done.timesteps} timesteps in {done.seconds:.1f} s"
            w = self._writers.get(edge_tag(edge))
            if w is not None:
                w.add_scalar("edge/success", ro.p_hat, done.timesteps)
        est = f"estimate {ro.p_hat:.3f} [{lo:.3f}, {hi:.3f}] from {ro.n} runs"
        LOG.debug("  edge %s -> %s: %s; %s", *edge, how, est)
        if edge in self._bars:
            self._bars.pop(edge).close()
        self.history.append(
            {"edge": list(edge), "p_hat": done.rollouts.p_hat, "timesteps": self.global_steps}
        )

    def reuse(self, edge: EdgeKey, policy: EdgePolicy) -> None:
        if policy.edge != edge:
            raise LearnError(f"the policy for {policy.edge} cannot be reused for {edge}")
        self.policies[edge] = policy
        self.reused.add(edge)

    # ------------------------------------------------------------------ logging
    @property
    def _tb(self) -> bool:
        return self.config.log_dir is not None

    def _bar(self, edge: EdgeKey) -> Any:
        """The progress bar of one edge: timesteps out of the most it can get, with ETA."""
        from tqdm import tqdm

        bar = tqdm(
            total=most_timesteps(self.config, self.learner),
            desc=f"{edge[0]}->{edge[1]}",
            unit="step",
            unit_scale=True,
            leave=False,
            dynamic_ncols=True,
            disable=not self.config.progress,
        )
        self._bars[edge] = bar
        return bar

    def _edge_writer(self, edge: EdgeKey, trainer: EdgeTrainer) -> Any:
        """The edge's TensorBoard sub-run (:func:`~refine.learn.trainer.edge_tensorboard`)."""
        assert self.config.log_dir is not None
        writer, logger = edge_tensorboard(self.config.log_dir, edge, trainer)
        self._sb3_loggers.append(logger)
        self._writers[edge_tag(edge)] = writer
        return writer

    def writer(self, name: str) -> Any:
        """The TensorBoard writer of sub-run ``name`` under ``log_dir``."""
        if name not in self._writers:
            from torch.utils.tensorboard import SummaryWriter

            self._writers[name] = SummaryWriter(log_dir=f"{self.config.log_dir}/{name}")
        return self._writers[name]

    # ------------------------------------------------------------------ result
    def _path_setup(self, plan: Plan) -> tuple[dict[EdgeKey, FloatArray], dict[EdgeKey, int]]:
        """The plan's target points and horizons: what its end-to-end runs need."""
        points = {e: self.task(e).target_point for e in plan.edges}
        return points, {e: self.horizon_of(e) for e in plan.edges}

    def result(self) -> LearnResult:
        est = {e: r.p_hat for e, r in self.rollouts.items()}
        plan: Plan | None
        shares = self.shares()
        if self.switches:
            plan, prod = best_plan(self.graph, est, self.switches, shares)
            path = None if plan is None else plan.main_path
        else:
            path, prod = best_path(self.graph, est)
            plan = None if path is None else Plan.linear(self.graph, path)
        ci = (0.0, 0.0)
        e2e: PathRollouts | None = None
        points, horizons = self._path_setup(plan) if plan is not None else ({}, {})
        if plan is not None:
            # the plan's value with every edge at its lower, then its upper Wilson bound
            lo = {e: r.ci95()[0] for e, r in self.rollouts.items()}
            hi = {e: r.ci95()[1] for e, r in self.rollouts.items()}
            ci = (plan_value(plan, lo, shares), plan_value(plan, hi, shares))
            if self.config.n_path_eval > 0 and self.measure_path:
                e2e = path_runs(
                    self.factory, self.graph, plan, self.policies, points, horizons, self.config
                )
                self.eval_steps += sum(len(t) - 1 for t in e2e.trajectories)
        if self._tb:
            w = self.writer("learner")
            if e2e is not None:
                w.add_scalar("end_to_end/success", e2e.p_hat, self.global_steps)
            w.add_scalar("product/success", prod, self.global_steps)
        for w in self._writers.values():
            w.flush()
        for logger in self._sb3_loggers:
            logger.close()
        for w in self._writers.values():
            w.close()
        for bar in self._bars.values():
            bar.close()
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
            plan=plan,
            shares=shares,
            points=points,
            horizons=horizons,
            deferred=frozenset(self.deferred),
        )
