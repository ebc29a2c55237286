"""Training one edge: an SB3 PPO model on the edge's batched environment, trained in chunks and
checked after each one; the callbacks of :mod:`refine.learn.callbacks` decide when to stop.

:func:`train_edge` is the whole job -- train until a rule fires, then the final ``n_eval``
evaluation -- as a function of an :class:`~refine.learn.jobs.EdgeJob` and an environment
factory.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from envs.edge import EdgeEnvFactory
from envs.types import BoolArray, FloatArray, TaskFn
from refine.learn.callbacks import (
    KEEP_SHARE,
    CallbackList,
    Check,
    StopAtBudget,
    TensorBoardChecks,
    TrainCallback,
    stopping_rules,
)
from refine.learn.jobs import EdgeJob, evaluate, rollout_steps
from refine.learn.policy import EdgePolicy, Params, edge_tag, load_params
from refine.learn.ppo import ObsScaler, ScaledVecEnv, make_ppo
from refine.learn.rollouts import EdgeRollouts
from refine.learn.seeding import RngStreams
from spectrl.graph import EdgeKey


class EdgeTrainer:
    """The PPO model of one edge and its training books (timesteps, checks, training hits)."""

    def __init__(self, job: EdgeJob, factory: EdgeEnvFactory, attempt: int = 0) -> None:
        self.job = job
        self.factory = factory
        #: restarts of the same edge train from other seeds
        self.attempt = attempt
        self.timesteps = 0
        self.train_hits = 0
        self.checks: list[Check] = []
        #: whether training stopped because the estimate reached ``stop_at`` (confirmed)
        self.reached_stop = False
        #: whether training stopped at a confirmation that reached ``keep_at`` (StopOnKeep)
        self.settled = False
        #: the best confirmation's pooled estimate and the network it confirmed
        self.confirmed: tuple[float, dict[str, Any]] | None = None
        self.seconds = 0.0
        self.eval_steps = 0
        #: this trainer's own global streams (PPO's seeding, action draws, minibatch shuffles)
        self.rng = RngStreams(self._seed())
        #: what the network a warm start offered reached on this edge before training
        self.warm_p: float | None = None
        #: that check, if the trainer starts from the offered network
        self.warm: Check | None = None
        with self.rng.active():
            self.policy = self._new_policy()
        if attempt == 0 and job.init is not None:  # a restart tries PPO's own start
            self._try_warm(job.init)

    def _counting(self) -> TaskFn:
        """The edge task, also counting the training episodes that reach the target."""
        task = self.job.task

        def counted(prev: FloatArray, states: FloatArray) -> tuple[FloatArray, BoolArray]:
            reward, done, reached = task.step(prev, states)
            self.train_hits += int(np.count_nonzero(reached))
            return reward, done

        return counted

    def _new_policy(self) -> EdgePolicy:
        job, ppo = self.job, self.job.config.ppo_config
        seed = self._seed()
        starts = job.prefix if job.prefix is not None else job.sampler(self.factory)
        # a replaying factory also takes a prefix as its starts (envs.edge)
        make: Callable[..., VecEnv] = self.factory.make
        venv = make(
            ppo.num_envs,
            task=self._counting(),
            starts=starts,
            target=job.task.target_point,
            seed=seed,
            max_episode_steps=job.horizon,
        )
        scaler = ObsScaler.for_space(venv.observation_space) if ppo.scale_obs else None
        model = make_ppo(venv if scaler is None else ScaledVecEnv(venv, scaler), ppo, seed)
        t = job.task
        return EdgePolicy(
            job.edge, model, ppo, t.target_point, job.horizon, t.params(), 0, seed, scaler
        )

    def _try_warm(self, init: Params) -> None:
        """Start from ``init`` if it already reaches the target in ``warm_gate`` of the
        ``n_check`` rollouts, else from PPO's own initialisation (restored exactly)."""
        net = self.policy.model.policy
        own = {k: v.detach().clone() for k, v in net.state_dict().items()}
        load_params(self.policy.model, init)
        t0 = time.perf_counter()
        self.warm_p = self.evaluate(self.job.config.n_check, "warm").p_hat
        self.seconds += time.perf_counter() - t0
        if self.warm_p < self.job.config.warm_gate:
            net.load_state_dict(own)
            return
        self.warm = Check(0, self.warm_p, 0)
        self.checks.append(self.warm)

    def _seed(self) -> int:
        salt = self.job.config.salt
        return self.job.seed(f"train{salt}" if self.attempt == 0 else f"train{self.attempt}{salt}")

    @property
    def best(self) -> float:
        return max((c.p_hat for c in self.checks), default=0.0)

    def absorb(self, other: EdgeTrainer) -> None:
        """Count the work of a discarded attempt at the same edge."""
        self.timesteps += other.timesteps
        self.seconds += other.seconds
        self.eval_steps += other.eval_steps

    def note_confirmed(self, pooled: float) -> None:
        """Remember the network at a confirmation, if it is the best one so far (only where
        ``keep_at`` may ask for it)."""
        if self.job.config.keep_at is not None and pooled > self.best_confirmed():
            sd = self.policy.model.policy.state_dict()
            self.confirmed = (pooled, {k: v.detach().clone() for k, v in sd.items()})

    def best_confirmed(self) -> float:
        return -1.0 if self.confirmed is None else self.confirmed[0]

    def never_reached(self) -> bool:
        """Whether no training episode and no check rollout has reached the target."""
        return self.train_hits == 0 and all(c.p_hat == 0.0 for c in self.checks)

    def evaluate(self, n: int, salt: str) -> EdgeRollouts:
        ro = evaluate(self.job, self.factory, self.policy, n, salt)
        self.eval_steps += rollout_steps(ro)
        return ro

    def chunk(self, timesteps: int) -> Check:
        """Train about ``timesteps`` more (whole PPO updates), then check the edge with
        ``n_check`` rollouts."""
        t0 = time.perf_counter()
        model = self.policy.model
        before = model.num_timesteps
        with self.rng.active():  # independent of any other trainer's chunks in between
            model.learn(total_timesteps=max(timesteps, 1), reset_num_timesteps=False)
        done = model.num_timesteps - before
        self.policy.timesteps += done
        self.timesteps += done
        ro = self.evaluate(self.job.config.n_check, f"check{self.policy.timesteps}")
        self.seconds += time.perf_counter() - t0
        check = Check(self.policy.timesteps, ro.p_hat, self.train_hits)
        self.checks.append(check)
        return check

    def train(self, callback: TrainCallback) -> EdgePolicy:
        """Train in chunks of ``eval_every`` until ``callback`` says stop; a warm start's check
        is the first (a network that already passes ``stop_at`` is not trained at all)."""
        cfg = self.job.config
        callback.init_callback(self)
        callback.on_training_start()
        go = self.warm is None or callback.on_check(self.warm)
        while go:
            left = cfg.edge_timesteps - self.timesteps
            check = self.chunk(min(cfg.eval_every, max(left, 1)))
            go = callback.on_check(check)
        callback.on_training_end()
        if self.settled and self.confirmed is not None:  # the network that was confirmed
            self.policy.model.policy.load_state_dict(self.confirmed[1])
        return self.policy


@dataclass(eq=False)
class TrainedEdge:
    """What an edge job returns: the policy, its ``n_eval`` rollouts and the books."""

    policy: EdgePolicy
    rollouts: EdgeRollouts
    timesteps: int
    seconds: float
    eval_steps: int
    checks: list[Check]
    train_hits: int


def best_of_restarts(
    trainer: EdgeTrainer,
    callbacks: list[TrainCallback],
    fresh: Callable[[], list[TrainCallback]] = list,
) -> EdgeTrainer:
    """Train ``trainer`` until a stopping rule fires (``callbacks``: logging, progress); an edge
    that reached its target but not ``stop_at`` is trained again from other seeds, up to
    ``restarts`` times (``fresh()``: their callbacks), and the attempt with the best check is
    returned, charged with the work of the others (PPO's outcome on one edge varies widely
    between seeds). A check at ``stop_at`` that its confirmation refuted is short of it. A
    warm start (:meth:`EdgeTrainer._try_warm`) that ends short of a ``stop_at`` is a bet lost:
    the edge is trained once more from PPO's own initialisation, whatever it reached, unless a
    confirmation reached ``keep_at`` (the attempt settled); the bet gets ``KEEP_SHARE`` of the
    edge's budget."""
    cfg = trainer.job.config
    warm = trainer.warm is not None and cfg.stop_at is not None
    rules = stopping_rules(cfg)
    if warm:  # a warm start that learns at all learns fast (docs/DESIGN.md §7e)
        rules.append(StopAtBudget(int(cfg.edge_timesteps * KEEP_SHARE)))
    trainer.train(CallbackList([*rules, *callbacks]))
    for attempt in range(1, cfg.restarts + 1 + warm):
        if trainer.reached_stop or trainer.settled:
            break
        if trainer.best == 0.0 and not (warm and attempt == 1):
            break
        other = EdgeTrainer(trainer.job, trainer.factory, attempt)
        other.train(CallbackList([*stopping_rules(cfg), *fresh()]))
        better = (other.reached_stop, other.settled, other.best) > (
            trainer.reached_stop,
            trainer.settled,
            trainer.best,
        )
        keep, drop = (other, trainer) if better else (trainer, other)
        keep.absorb(drop)
        trainer = keep
    return trainer


def train_edge(
    job: EdgeJob, factory: EdgeEnvFactory, callbacks: list[TrainCallback] | None = None
) -> TrainedEdge:
    """Train ``job``'s edge as :meth:`Session.train <refine.learn.session.Session.train>` does
    (stopping rules, restarts, plus ``callbacks``), then estimate it from ``n_eval`` rollouts."""
    return finish(best_of_restarts(EdgeTrainer(job, factory), list(callbacks or [])))


def train_edge_job(job: EdgeJob, factory: EdgeEnvFactory, log_dir: str | None) -> TrainedEdge:
    """:func:`train_edge` in a worker, with the edge's TensorBoard sub-run under ``log_dir``."""
    trainer = EdgeTrainer(job, factory)
    if log_dir is None:
        return finish(best_of_restarts(trainer, []))
    writer, logger = edge_tensorboard(log_dir, job.edge, trainer)
    try:
        done = finish(best_of_restarts(trainer, [TensorBoardChecks(writer)]))
        writer.add_scalar("edge/success", done.rollouts.p_hat, done.timesteps)
        return done
    finally:
        writer.flush()
        logger.close()


def edge_tensorboard(log_dir: str, edge: EdgeKey, trainer: EdgeTrainer) -> tuple[Any, Any]:
    """The edge's TensorBoard sub-run: SB3's own logger writes its ``train/*``, ``time/*`` (and
    ``rollout/*``) metrics there, and the edge's checks and estimate go to the same writer."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat

    fmt = TensorBoardOutputFormat(f"{log_dir}/{edge_tag(edge)}")
    logger = Logger(folder=None, output_formats=[fmt])
    trainer.policy.model.set_logger(logger)
    return fmt.writer, logger


def finish(trainer: EdgeTrainer) -> TrainedEdge:
    """The final ``n_eval`` estimate of a trainer's policy."""
    t0 = time.perf_counter()
    ro = trainer.evaluate(trainer.job.config.n_eval, "eval")
    trainer.seconds += time.perf_counter() - t0
    return TrainedEdge(
        trainer.policy,
        ro,
        trainer.timesteps,
        trainer.seconds,
        trainer.eval_steps,
        list(trainer.checks),
        trainer.train_hits,
    )
