"""The learners' settings (:class:`LearnConfig`): budgets, stopping rules, evaluation and reward
shaping, shared by DiRL and LSTS."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from refine.learn.ppo import PPOConfig, get_config
from refine.learn.unstick import Unstick
from spectrl.errors import LearnError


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
    * ``confirm``: when a check reaches ``stop_at``, this many more rollouts must agree (the
      pooled estimate still at least ``stop_at``) before the edge stops (0: stop at once).
    * ``hop_stop_at``: ``stop_at`` for the edges with horizons of their own (RouteRefine's
      hops, :mod:`refine.horizons`; ``None``: ``stop_at``). A chain of n hops is as sure as
      the product of its hops, so a hop must be surer than an edge the chain replaces.
    * ``warm_start``: a hop whose source vertex was reached by a trained edge starts training
      from that edge's network (its action noise reset; :func:`~refine.learn.policy.warm_params`)
      instead of PPO's random one. Consecutive hops of a chain are the same kind of task -- a
      short line of sight, observed relative to the target -- so the previous hop's policy is
      most of the way there. Only a network that already reaches the hop's target in
      ``warm_gate`` of ``n_check`` rollouts is kept (a chain that turns a corner asks the
      network to unlearn its last hop); one that ends short of ``stop_at`` is trained again
      from PPO's own initialisation, as are restarts (docs/DESIGN.md §7e).
    * ``keep_at``/``hop_keep_at``: once an edge (a hop) has had half its budget
      (:data:`~refine.learn.callbacks.KEEP_SHARE`), a confirmation that pooled to at least
      this stops it with the network it confirmed, and a warm start whose bet reached it is
      kept rather than trained again (``None``: never; needs ``confirm`` > 0; at or above
      the stop it changes nothing). A hop's stop asks for about two failures in a thousand;
      in most warm starts that missed it the last check was at 0.990 or more, and the
      retrain from scratch cost 50-80k timesteps more (docs/DESIGN.md §7e).
    * ``restarts``: an edge whose best check reached its target but not ``stop_at`` is
      trained again from another seed, at most this many times; the best attempt is kept.
    * ``keep_best``: when an edge stops below its best check estimate (patience, budget),
      restore the parameters of the best check (the deterministic policy of a small-batch PPO
      can swing between checks); the reported estimate is still a fresh ``n_eval`` evaluation.
    * ``n_eval``: rollouts per edge for the reported estimate (the paper uses 1000);
      ``n_path_eval``: end-to-end runs of the path policy (0: skip).
    * ``edge_horizon``: steps per edge (default: the factory's horizon).
    * ``deterministic``: evaluate with the policies' deterministic actions.
    * ``unstick``: in checks, estimates and end-to-end runs, random actions for a run whose
      state has stopped changing (:class:`~refine.learn.unstick.Unstick`; ``None``: never).
    * reward shaping: ``reach_bonus``, ``unsafe_penalty``, ``progress_scale`` (see
      :mod:`refine.learn.task`).
    * ``salt``: mixed into the training seeds only (a refinement step's own attempt at an
      edge); the estimates' draws depend on ``seed`` alone.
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
    restarts: int = 0
    warm_start: bool = False
    warm_gate: float = 0.5
    confirm: int = 0
    hop_stop_at: float | None = None
    keep_at: float | None = None
    hop_keep_at: float | None = None
    n_eval: int = 1000
    n_path_eval: int = 1000
    edge_horizon: int | None = None
    deterministic: bool = True
    unstick: Unstick | None = None
    reach_bonus: float = 10.0
    unsafe_penalty: float = -10.0
    progress_scale: float = 1.0
    shaping: str = "region"
    seed: int = 0
    salt: str = ""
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
        for key in ("stop_at", "hop_stop_at", "keep_at", "hop_keep_at"):
            v = getattr(self, key)
            if v is not None and not 0.0 < v <= 1.0:
                raise LearnError(f"LearnConfig.{key} must be in (0, 1], got {v}")
        if not 0.0 <= self.warm_gate <= 1.0:
            raise LearnError(f"LearnConfig.warm_gate must be in [0, 1], got {self.warm_gate}")
        if self.give_up is not None and self.give_up < 1:
            raise LearnError(f"LearnConfig.give_up must be >= 1, got {self.give_up}")
        for key in ("restarts", "confirm"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 0:
                raise LearnError(f"LearnConfig.{key} must be an integer >= 0, got {v!r}")
        if self.patience is not None and self.patience < 1:
            raise LearnError(f"LearnConfig.patience must be >= 1, got {self.patience}")
        get_config(self.ppo)

    @property
    def ppo_config(self) -> PPOConfig:
        return get_config(self.ppo)

    def replace(self, **changes: Any) -> LearnConfig:
        return dataclasses.replace(self, **changes)

    def for_hop(self) -> LearnConfig:
        """What a hop (an edge with a horizon of its own) trains with."""
        stop = self.stop_at if self.hop_stop_at is None else self.hop_stop_at
        keep = self.keep_at if self.hop_keep_at is None else self.hop_keep_at
        if (stop, keep) == (self.stop_at, self.keep_at):
            return self
        return self.replace(stop_at=stop, keep_at=keep)

    def to_json(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["ppo"] = self.ppo_config.to_json()
        d["unstick"] = None if self.unstick is None else dataclasses.asdict(self.unstick)
        return d
