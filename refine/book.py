"""The books of one run: the success history, the attempts, what a checkpoint's state and
summary hold, the training budget as it is really spent, the TensorBoard labels of the learn
calls and the run-level TensorBoard curve.

A run's numbers live here, apart from the files (:mod:`refine.run`) and the flow
(:mod:`refine.app`), so that the state a checkpoint commits and the summary a user reads are made
from one record.
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from envs.edge import EdgeEnvFactory
from refine.config import RunConfig
from refine.learn import LearnConfig, Learner, LearnResult, get_learner
from refine.learn.callbacks import most_timesteps
from refine.learn.plan import Switch
from refine.loop import Attempt
from refine.parallel import Executor, Job
from refine.run import RunDirError
from spectrl.graph import AbstractGraph, EdgeKey
from verify.export import CertifiedChain

SUMMARY_FORMAT = "autospec.summary"


class LabelledLearner:
    """The run's learner, giving every learn call its own TensorBoard directory: ``coarse``,
    ``resume-step<k>``, or the loop's label ``step<k>.<i>-<procedure>`` for the i-th candidate of
    step k."""

    def __init__(self, name: str, config: LearnConfig, tensorboard: Path | None) -> None:
        self.name = name
        self.config = config
        self.tensorboard = tensorboard
        self.label = "coarse"
        #: the labels of the learn calls made in this process (their TensorBoard sub-runs)
        self.labels: list[str] = []
        #: trains independent edges of a learn call made here at once (None: one by one)
        self.executor: Executor | None = None

    def learn(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, Any] | None = None,
        on_edge: Any = None,
        label: str | None = None,
        switches: Sequence[Switch] = (),
        horizons: Mapping[EdgeKey, int] | None = None,
        end_to_end: bool = True,
        scope: Collection[EdgeKey] | None = None,
    ) -> LearnResult:
        name = label or self.label
        out = self._learner(name).learn(
            graph,
            factory,
            reuse=reuse,
            on_edge=on_edge,
            executor=self.executor,
            switches=switches,
            salt=label or "",  # a refinement step's edges get their own seeds
            horizons=horizons,
            end_to_end=end_to_end,
            scope=scope,
        )
        self.labels.append(name)
        return out

    def job(
        self,
        graph: AbstractGraph,
        factory: EdgeEnvFactory,
        *,
        reuse: Mapping[EdgeKey, Any] | None = None,
        label: str | None = None,
        switches: Sequence[Switch] = (),
        horizons: Mapping[EdgeKey, int] | None = None,
        end_to_end: bool = True,
        scope: Collection[EdgeKey] | None = None,
    ) -> Job[LearnResult]:
        name = label or self.label
        self.labels.append(name)
        job = self._learner(name).job(
            graph,
            factory,
            reuse=reuse,
            switches=switches,
            salt=label or "",
            horizons=horizons,
            end_to_end=end_to_end,
            scope=scope,
        )
        return dataclasses.replace(job, name=name)

    def _learner(self, label: str) -> Learner:
        cfg = self.config
        if self.tensorboard is not None:
            cfg = cfg.replace(log_dir=str(self.tensorboard / label))
        return get_learner(self.name, cfg)


def budget(config: RunConfig, learn: LearnConfig) -> dict[str, int]:
    """What ``--timesteps`` buys per edge: PPO trains in whole updates of ``num_envs * n_steps``
    steps and the trainer checks every ``eval_every``, so the budget is rounded up."""
    ppo = learn.ppo_config
    return {
        "timesteps_option": config.timesteps,
        "per_edge_at_most": most_timesteps(learn, config.learner),
        "ppo_update": ppo.num_envs * ppo.n_steps,
        "check_every": learn.eval_every,
    }


def history_entry(
    label: str, result: LearnResult, seconds: float, timesteps: int | None = None
) -> dict[str, Any]:
    """One point of the success history (the coarse learning, or an accepted step), with the
    run's seconds so far (how long the run took to each level of success)."""
    return {
        "label": label,
        "end_to_end": result.end_to_end_p,
        "end_to_end_ci": list(result.end_to_end_ci),
        "end_to_end_n": 0 if result.end_to_end is None else result.end_to_end.n,
        "product": result.product,
        "product_ci": list(result.product_ci),
        "best_path": list(result.best_path) if result.best_path else None,
        # the chains a switch sends a share of the runs along (the path policy needs them)
        "switches": [s.to_json() for s in (result.plan.switches if result.plan else [])],
        "timesteps": result.total_timesteps if timesteps is None else timesteps,
        "edges": [[a, b, ro.p_hat, ro.n] for (a, b), ro in sorted(result.rollouts.items())],
        "seconds": round(seconds, 1),
    }


class RunBook:
    """History, attempts (those of earlier processes too), TensorBoard labels and seconds."""

    def __init__(self, target: str, config: RunConfig, learn: LearnConfig, tb: Path | None):
        self.target = target
        self.config = config
        self.budget = budget(config, learn)
        self.history: list[dict[str, Any]] = []
        self.prior_attempts: list[dict[str, Any]] = []
        #: TensorBoard sub-runs (learn-call labels, or label/edge) the last checkpoint holds
        self.tensorboard: list[str] = []
        self.seconds_before = 0.0
        self.stop_reason: str | None = None
        self.tb = tb
        self._writer: Any = None

    def restore(self, state: dict[str, Any]) -> None:
        self.history = list(state.get("history", []))
        self.prior_attempts = list(state.get("attempts", []))
        self.tensorboard = list(state.get("tensorboard", []))
        self.seconds_before = float(state.get("seconds", 0.0))

    @staticmethod
    def tried(state: dict[str, Any]) -> dict[EdgeKey, float | None]:
        """The weak edges a checkpoint's state records as tried (see :meth:`state`), with their
        estimate then; ``[u, v]`` entries (checkpoints older than the estimate) give None, and
        such an edge is not tried again."""
        rows = state.get("tried", [])
        out: dict[EdgeKey, float | None] = {}
        for row in rows if isinstance(rows, list) else [rows]:
            ok = (
                isinstance(row, list)
                and len(row) in (2, 3)
                and all(isinstance(v, str) for v in row[:2])
            )
            if ok and len(row) == 3:
                ok = isinstance(row[2], int | float) and not isinstance(row[2], bool)
            if not ok:
                raise RunDirError(
                    f"state.json: field 'tried' has {row!r}; each entry must be [u, v] or [u, "
                    "v, estimate] (the run directory is damaged: start a new run with another "
                    "--out)"
                )
            out[(row[0], row[1])] = float(row[2]) if len(row) == 3 else None
        return out

    @staticmethod
    def retried(state: dict[str, Any]) -> int:
        """The retry rounds a checkpoint's loop had begun (none in checkpoints older than them)."""
        n = state.get("retried", 0)
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise RunDirError(
                f"state.json: field 'retried' has {n!r}; it must be a count >= 0 (the run "
                "directory is damaged: start a new run with another --out)"
            )
        return n

    def record(
        self, label: str, result: LearnResult, seconds: float, timesteps: int | None = None
    ) -> None:
        """A history point ``seconds`` into this process's part of the run."""
        self.history.append(history_entry(label, result, self.seconds_before + seconds, timesteps))
        self._plot(len(self.history) - 1, self.history[-1])

    def attempts(self, attempts: Iterable[Attempt]) -> list[dict[str, Any]]:
        return [*self.prior_attempts, *(a.to_json() for a in attempts)]

    def state(
        self,
        phase: str,
        tried: Mapping[EdgeKey, float | None],
        attempts: Iterable[Attempt],
        tensorboard: Iterable[str],
        seconds: float,
        retried: int = 0,
    ) -> dict[str, Any]:
        """What a checkpoint commits besides the chain and the policies."""
        return {
            "phase": phase,
            "tried": sorted([[*e, p] if p is not None else list(e) for e, p in tried.items()]),
            "retried": retried,
            "attempts": self.attempts(attempts),
            "history": self.history,
            "tensorboard": sorted(set(tensorboard)),
            "seconds": round(self.seconds_before + seconds, 1),
        }

    def summary(
        self, chain: CertifiedChain, attempts: Iterable[Attempt], seconds: float
    ) -> dict[str, Any]:
        tried = self.attempts(attempts)
        coarse = self.history[0]["timesteps"] if self.history else 0
        return {
            "format": SUMMARY_FORMAT,
            "target": self.target,
            "options": self.config.to_json(),
            "budget": self.budget,
            "timesteps_trained": coarse + sum(int(a["timesteps"]) for a in tried),
            "initial": self.history[0] if self.history else None,
            "final": self.history[-1] if self.history else None,
            "history": self.history,
            "refinements_tried": tried,
            "refinements_accepted": len(chain.steps),
            "stop_reason": self.stop_reason,
            "export": "certified.json",
            "seconds": round(self.seconds_before + seconds, 1),
        }

    # ------------------------------------------------------------------ TensorBoard
    def _plot(self, step: int, entry: dict[str, Any]) -> None:
        """The run's curve in ``tensorboard/run``: success after each accepted step, with the
        step index (0: the coarse specification) on the x axis."""
        if self.tb is None:
            return
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(log_dir=str(self.tb / "run"))
        w = self._writer
        w.add_scalar("end_to_end/success", entry["end_to_end"], step)
        w.add_scalar("end_to_end/ci_low", entry["end_to_end_ci"][0], step)
        w.add_scalar("end_to_end/ci_high", entry["end_to_end_ci"][1], step)
        w.add_scalar("product/success", entry["product"], step)
        w.add_scalar("threshold", self.config.threshold, step)
        w.flush()

    def reset_tensorboard(self, keep_partial: Iterable[str] = ()) -> None:
        """On resume: drop the sub-runs of learn calls no checkpoint holds (a killed process's),
        and redraw the run curve from the restored history."""
        if self.tb is None or not self.tb.is_dir():
            return
        keep = set(self.tensorboard) | set(keep_partial)
        for d in self.tb.iterdir():
            inside = {k.split("/", 1)[1] for k in keep if k.startswith(d.name + "/")}
            if d.name == "run" or (d.name not in keep and not inside):
                shutil.rmtree(d, ignore_errors=True)
            elif d.name not in keep:
                for sub in d.iterdir():
                    if sub.name not in inside:
                        shutil.rmtree(sub, ignore_errors=True)
        for k, entry in enumerate(self.history):
            self._plot(k, entry)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
