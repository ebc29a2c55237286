"""Training callbacks in stable-baselines3's style: the stopping rules, keep-best, TensorBoard and
progress of one edge's training, each a small object instead of a branch in the trainer.

An :class:`~refine.learn.trainer.EdgeTrainer` trains in chunks of ``eval_every`` timesteps and
checks the edge after each chunk (``n_check`` rollouts). Every callback sees every check;
training stops after the first check at which any callback's :meth:`TrainCallback.on_check`
returns False (all of them are still called, so their books stay complete).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from refine.learn.config import LearnConfig
from refine.learn.jobs import EdgeJob
from refine.learn.policy import EdgePolicy
from refine.learn.rollouts import EdgeRollouts

#: a check must beat the best earlier one by this much to count as an improvement
MIN_DELTA = 0.01
#: the share of an edge's budget after which a confirmed ``keep_at`` stops it (and the share a
#: warm start's bet gets): on 80 hops of four chains every warm start that reached its stop did
#: so within 40k of 80k (docs/DESIGN.md §7e)
KEEP_SHARE = 0.5


@dataclass(frozen=True)
class Check:
    """One check of an edge: its policy's timesteps, the check estimate and how many training
    episodes had reached the target so far."""

    timesteps: int
    p_hat: float
    train_hits: int


class EdgeTrainer(Protocol):
    """What a callback sees of :class:`refine.learn.trainer.EdgeTrainer`."""

    job: EdgeJob
    policy: EdgePolicy
    timesteps: int
    reached_stop: bool

    settled: bool

    def never_reached(self) -> bool: ...

    def note_confirmed(self, pooled: float) -> None: ...

    def best_confirmed(self) -> float: ...

    def evaluate(self, n: int, salt: str) -> EdgeRollouts: ...


class TrainCallback:
    """Base class (SB3's ``BaseCallback`` shape): ``init_callback`` binds the trainer, then
    ``on_training_start``, ``on_check`` after every chunk, ``on_training_end``."""

    trainer: EdgeTrainer

    def init_callback(self, trainer: EdgeTrainer) -> None:
        self.trainer = trainer

    def on_training_start(self) -> None:
        return None

    def on_check(self, check: Check) -> bool:
        """Whether training should go on."""
        return True

    def on_training_end(self) -> None:
        return None


class CallbackList(TrainCallback):
    def __init__(self, callbacks: Sequence[TrainCallback]) -> None:
        self.callbacks = list(callbacks)

    def init_callback(self, trainer: EdgeTrainer) -> None:
        super().init_callback(trainer)
        for c in self.callbacks:
            c.init_callback(trainer)

    def on_training_start(self) -> None:
        for c in self.callbacks:
            c.on_training_start()

    def on_check(self, check: Check) -> bool:
        go = [c.on_check(check) for c in self.callbacks]
        return all(go)

    def on_training_end(self) -> None:
        for c in self.callbacks:
            c.on_training_end()


class StopOnEstimate(TrainCallback):
    """Stop once a check estimate reaches ``stop_at``; with ``confirm`` > 0, only once
    ``confirm`` more rollouts of the same policy, pooled with the check's, agree. A check of
    200 rollouts passes a policy of true success 0.97 at 0.98 about one time in four, and on a
    path of twenty such edges the shortfall multiplies; the confirmation runs only when a
    check passes, so an edge that is clearly short or clearly done pays nothing for it."""

    def __init__(self, stop_at: float, confirm: int = 0, n_check: int = 0) -> None:
        self.stop_at = stop_at
        self.confirm = confirm
        self.n_check = n_check

    def on_check(self, check: Check) -> bool:
        if check.p_hat < self.stop_at:
            return True
        if self.confirm > 0:
            ro = self.trainer.evaluate(self.confirm, f"confirm{check.timesteps}")
            pooled = (check.p_hat * self.n_check + ro.successes) / (self.n_check + ro.n)
            self.trainer.note_confirmed(pooled)
            if pooled < self.stop_at:
                return True
        self.trainer.reached_stop = True
        return False


class StopOnKeep(TrainCallback):
    """Stop once the edge has had ``after`` timesteps and one of its confirmations (the check
    and its ``confirm`` rollouts pooled, :class:`StopOnEstimate`) reached ``keep_at``: the
    trainer then keeps the network of its best confirmation. The first ``after`` timesteps
    aim at ``stop_at``; the rest are for an edge that is not yet good enough."""

    def __init__(self, keep_at: float, after: int) -> None:
        self.keep_at = keep_at
        self.after = after

    def on_check(self, check: Check) -> bool:
        if self.trainer.timesteps >= self.after and self.trainer.best_confirmed() >= self.keep_at:
            self.trainer.settled = True
        return not self.trainer.settled


class _Best(TrainCallback):
    """Tracks the best check so far and the checks since it last improved by ``MIN_DELTA``."""

    def on_training_start(self) -> None:
        self.best = -1.0
        self.stale = 0

    def on_check(self, check: Check) -> bool:
        if check.p_hat > self.best + MIN_DELTA:
            self.best, self.stale = check.p_hat, 0
            self.improved(check)
        else:
            self.stale += 1
        return True

    def improved(self, check: Check) -> None:
        return None


class StopOnPlateau(_Best):
    """Stop after ``patience`` checks without improving the best estimate."""

    def __init__(self, patience: int) -> None:
        self.patience = patience

    def on_check(self, check: Check) -> bool:
        super().on_check(check)
        return self.stale < self.patience


class StopWhenNeverReached(TrainCallback):
    """Stop once ``give_up`` timesteps have passed without the target ever being reached (see
    :class:`~refine.learn.config.LearnConfig`)."""

    def __init__(self, give_up: int) -> None:
        self.give_up = give_up

    def on_check(self, check: Check) -> bool:
        return not (self.trainer.timesteps >= self.give_up and self.trainer.never_reached())


def most_timesteps(config: LearnConfig, learner: str = "dirl") -> int:
    """The most timesteps one edge is trained for, ``edge_timesteps`` as it is really spent.
    SB3 trains in whole rollouts of ``num_envs * n_steps`` steps; DiRL's trainer asks for
    ``min(eval_every, what is left)`` per chunk and LSTS for ``eval_every``, and both stop at
    the first check at or past the budget (so 8000 becomes 8192 with the fast PPO)."""
    ppo = config.ppo_config
    update = ppo.num_envs * ppo.n_steps
    done = 0
    while done < config.edge_timesteps:
        left = config.edge_timesteps - done
        ask = config.eval_every if learner == "lsts" else min(config.eval_every, max(left, 1))
        done += -(-ask // update) * update
    return done


class StopAtBudget(TrainCallback):
    """Stop once the edge has had ``timesteps`` (really :func:`most_timesteps`)."""

    def __init__(self, timesteps: int) -> None:
        self.timesteps = timesteps

    def on_check(self, check: Check) -> bool:
        return self.trainer.timesteps < self.timesteps


class KeepBest(_Best):
    """Remember the parameters of the best check; if training ends below it (patience, budget),
    restore them (a small-batch PPO's policy can swing between checks). An edge that stopped
    at a confirmed ``stop_at`` keeps the network that was confirmed: an earlier, higher check
    may be one whose confirmation refuted it."""

    def on_training_start(self) -> None:
        super().on_training_start()
        self.params: dict[str, Any] | None = None
        self.last = -1.0

    def improved(self, check: Check) -> None:
        sd = self.trainer.policy.model.policy.state_dict()
        self.params = {k: v.detach().clone() for k, v in sd.items()}

    def on_check(self, check: Check) -> bool:
        self.last = check.p_hat
        return super().on_check(check)

    def on_training_end(self) -> None:
        if self.params is not None and self.last < self.best and not self.trainer.reached_stop:
            self.trainer.policy.model.policy.load_state_dict(self.params)


class TensorBoardChecks(TrainCallback):
    """Each check's estimate as ``edge/check`` in the edge's own TensorBoard sub-run (the one
    SB3's logger writes ``train/*`` and ``time/*`` to), over the edge's timesteps."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer

    def on_check(self, check: Check) -> bool:
        # SB3 dumps at the start of an update, so the last update's train/* would wait for the
        # next chunk (forever, after the last one): write them now
        self.trainer.policy.model.logger.dump(check.timesteps)
        self.writer.add_scalar("edge/check", check.p_hat, check.timesteps)
        self.writer.add_scalar("edge/train_hits", check.train_hits, check.timesteps)
        return True


class Progress(TrainCallback):
    """A tqdm bar of one edge's training: timesteps out of the most it can get, with the rate,
    the time left and the last check's estimate."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar
        self.seen = 0

    def on_training_start(self) -> None:
        self.seen = self.trainer.timesteps

    def on_check(self, check: Check) -> bool:
        self.bar.update(check.timesteps - self.seen)
        self.seen = check.timesteps
        self.bar.set_postfix_str(f"check {check.p_hat:.2f}", refresh=False)
        return True


def stopping_rules(config: LearnConfig) -> list[TrainCallback]:
    """The rules :class:`~refine.learn.config.LearnConfig` asks for, in the order they are
    documented there."""
    out: list[TrainCallback] = []
    if config.stop_at is not None:
        out.append(StopOnEstimate(config.stop_at, config.confirm, config.n_check))
        if config.keep_at is not None and config.confirm > 0:  # after the confirmation it reads
            out.append(StopOnKeep(config.keep_at, int(config.edge_timesteps * KEEP_SHARE)))
    if config.patience is not None:
        out.append(StopOnPlateau(config.patience))
    if config.give_up is not None:
        out.append(StopWhenNeverReached(config.give_up))
    out.append(StopAtBudget(config.edge_timesteps))
    if config.keep_best:
        out.append(KeepBest())
    return out
