"""What ``python -m refine run`` does: resolve the target, learn, refine, verify, export.

:func:`run_target` creates the run directory (or opens it with ``resume``), learns the coarse
specification (a checkpoint after every trained edge), runs the verified refinement loop (a
checkpoint after every accepted step) and finishes: a last checkpoint, the pictures, the export
re-checked. A resumed run restores its options, chain, policies and books from the committed
checkpoint; every evaluation is seeded from its own ``(seed, edge, salt)``
(:mod:`refine.learn.seeding`), so re-evaluating the saved policies gives the checkpoint's numbers
and the resumed run continues as the uninterrupted one would have. Everything is reported
through :mod:`logging` (:mod:`refine.logs`); nothing is printed.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from envs.edge import EdgeEnvFactory
from envs.errors import UnknownEnvError
from refine.book import LabelledLearner, RunBook
from refine.config import (
    DEFAULT_SCENARIO,
    RunConfig,
    default_out,
    flag,
    is_spec_file,
    recorded_target,
    shown_target,
)
from refine.horizons import chain_horizons
from refine.learn import EdgePolicy, LearnResult
from refine.learn.plan import chain_switches
from refine.learn.policy import edge_tag
from refine.logs import run_log
from refine.loop import AcceptedStep, Attempt, RefinementRun, RunHooks
from refine.parallel import Executor, SerialExecutor, get_executor
from refine.plots import plot_refinement, plot_success
from refine.run import Checkpoint, RunDir, RunDirError, resumed_options
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region
from spectrl.specfile import Spec, load_spec
from verify import checker
from verify.export import CertifiedChain

LOG = logging.getLogger(__name__)


@dataclass
class Target:
    """What a run learns: its name, the coarse spec, its graph and the environment factory;
    ``notes``: what resolving checked (e.g. the share of reset states in the initial region)."""

    name: str
    spec: Spec
    graph: AbstractGraph
    factory: EdgeEnvFactory
    notes: tuple[str, ...] = ()


def resolve(target: str, seed: int = 0) -> Target:
    """A scenario name, a registered environment id, or a spec file. ``seed`` picks the layout
    of scenarios generated per seed (random100), for the spec and the environment alike.

    A spec file whose ``env`` is not one of the toolkit's scenarios (any Gymnasium id, or an
    ``[env]`` table) runs on that environment (:mod:`envs.thirdparty`): the id, the map and the
    regions are checked against it, and its own reset states must lie in β(source)."""
    from envs.adapters import edge_env_factory
    from envs.scenarios import layout_seeded
    from envs.thirdparty import is_shipped, outside, third_party

    path = Path(target)
    from_file = is_spec_file(target)
    if from_file:
        spec = load_spec(path)
        if spec.env is None:
            raise AutoSpecError(
                f'{path}: the spec file names no environment; add `env = "<gymnasium id>"` '
                "or an [env] table (see `python -m refine scenarios` and the README)"
            )
        if not is_shipped(spec):
            bound, factory, notes = third_party(spec, path, seed)
            for note in notes:
                logging.getLogger("autospec").info(note)
            return Target(path.stem, bound, bound.compile(), factory, tuple(notes))
        env, name, extra = spec.env, path.stem, dict[str, int]()
    else:
        from envs.scenarios import spec_for

        extra = {"seed": seed} if layout_seeded(target) else {}
        spec = spec_for(target, seed=extra.get("seed"))
        env, name = target, target.replace("/", "_")
    # runs out of the source start in the spec's initial region, whatever the env's default
    initial = spec.regions[spec.initial] if spec.initial else None
    try:
        shipped = edge_env_factory(env, initial=initial, **extra)
    except AutoSpecError as e:
        if not from_file:
            raise
        if isinstance(e, UnknownEnvError):
            raise AutoSpecError(f"{path}: env: {e}") from None
        raise AutoSpecError(
            f"{path}: env {env!r} does not fit this spec ({e}); a spec on a shipped "
            "scenario's env keeps that scenario's dim and coords"
        ) from None
    world = getattr(shipped, "bounds", None)  # a region outside it failed once training began
    if from_file and world is not None and (out := outside(spec, Region.box(*world))):
        box = ", ".join(f"{a:g}..{b:g}" for a, b in zip(*world, strict=True))
        msg = f"region {out!r} lies outside the world [{box}] of {env!r}; move it inside"
        raise AutoSpecError(f"{path}: regions.{out}: {msg}")
    return Target(name, spec, spec.compile(), shipped)


@dataclass
class _Run:
    """One process's work on a run directory."""

    run: RunDir
    book: RunBook
    tgt: Target
    meta: dict[str, Any]
    learner: LabelledLearner

    def commit(
        self,
        phase: str,
        chain: CertifiedChain,
        policies: dict[EdgeKey, EdgePolicy],
        tried: Mapping[EdgeKey, float | None] | None = None,
        attempts: list[Attempt] | None = None,
        partial: tuple[str, ...] = (),
        retried: int = 0,
    ) -> Path:
        labels = [*self.book.tensorboard, *self.learner.labels, *partial]
        s = self.run.seconds()
        state = self.book.state(phase, tried or {}, attempts or (), labels, s, retried)
        summary = self.book.summary(chain, attempts or (), s)
        return self.run.commit(chain, self.meta, policies, state, summary)


class RunDirHooks(RunHooks):
    """Keeps the summary current after every attempt; checkpoints every accepted step."""

    def __init__(self, ctx: _Run, initial: LearnResult) -> None:
        self.ctx = ctx
        self.bounds = getattr(ctx.tgt.factory, "bounds", None)
        self.background = _background(ctx.tgt.factory)
        #: the result the next accepted step refines (its weak edge's runs justify the step)
        self.before = initial

    def on_attempt(self, run: RefinementRun, attempt: Attempt) -> None:
        c = self.ctx
        c.run.write_summary(c.book.summary(run.chain, run.attempts, c.run.seconds()))

    def on_accept(self, run: RefinementRun, step: AcceptedStep) -> None:
        c, ch = self.ctx, run.chain
        c.book.record(f"step {step.index}: {step.procedure}", run.result, c.run.seconds())
        # drawn before the checkpoint: a run killed between the two redoes the step on resume
        # (the same step, the same picture); drawn after, the picture would be lost for good
        self._draw(run, step)
        where = c.commit(
            "refine", ch, run.result.policies, run.tried, run.attempts, retried=run.retried
        )
        LOG.info("checkpoint %s: %d verified steps (%s)", where.name, step.index, c.run.path)
        self.before = run.result

    def _draw(self, run: RefinementRun, step: AcceptedStep) -> None:
        c, ch = self.ctx, run.chain
        if self.bounds is None:
            return
        picture = c.run.path / f"regions_step{step.index}.png"
        try:  # a picture that cannot be drawn costs only itself
            plot_refinement(
                ch.graphs[-2],
                ch.graphs[-1],
                picture,
                self.bounds,
                f"step {step.index}: {step.description}",
                self.background,
                coords=c.tgt.spec.coords,
                evidence=self.before.rollouts.get(step.edge),
                procedure=step.procedure,
            )
        except Exception as exc:  # any drawing failure: the run goes on
            LOG.warning("%s not drawn: %s: %s", picture.name, type(exc).__name__, exc)


def run_target(
    target: str | None = None,
    config: RunConfig | None = None,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    progress: bool = False,
) -> RefinementRun:
    """Run AutoSpec on ``target`` (see :func:`resolve`) into the run directory ``out``
    (default ``runs/<target>-seed<seed>``). With ``resume``, continue the run in ``out``: its
    target and options are the ones it was started with; ``config`` may differ from them only
    in :data:`~refine.config.RESUMABLE` options (anything else raises :class:`RunDirError`)."""
    changed: dict[str, tuple[Any, Any]] = {}
    if resume:
        target, config, path, changed = resumed_options(target, config, out)
        tgt = resolve(target, config.layout_seed)
        run = RunDir.open(path)
    else:
        target, config = target or DEFAULT_SCENARIO, config or RunConfig()
        tgt = resolve(target, config.layout_seed)
        path = Path(out) if out is not None else default_out(target, config.seed)
        target = recorded_target(target)  # a spec file by its absolute path
        run = RunDir.create(path, target, config, tgt.spec.to_toml())
    try:
        if resume and (run.path / "spec.toml").read_text(encoding="utf-8") != tgt.spec.to_toml():
            raise RunDirError(
                f"{target} is no longer the specification {run.path / 'spec.toml'} holds (the "
                "spec or its scenario changed since the run started); it cannot be resumed"
            )
        if changed:
            run.write_options(target, config)
        return _run_in(run, target, config, tgt, changed, resume, progress)
    finally:
        run.unlock()


def _run_in(
    run: RunDir,
    target: str,
    config: RunConfig,
    tgt: Target,
    changed: dict[str, tuple[Any, Any]],
    resume: bool,
    progress: bool,
) -> RefinementRun:
    learn = config.learn_config(progress=progress)
    tb = run.path / "tensorboard"
    ctx = _Run(
        run,
        RunBook(target, config, learn, tb),
        tgt,
        {"target": target, **config.result_options(), "spec_toml": tgt.spec.to_toml()},
        LabelledLearner(config.learner, learn, tb),
    )
    with run_log(run.path / "refinement.log"):
        try:
            for k, (old, new) in changed.items():
                LOG.info("resuming with --%s %s (the run started with %s)", flag(k), new, old)
            return _execute(ctx, config, resume)
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (refine.cli's Terminated)
            how = "SIGTERM" if type(exc).__name__ == "Terminated" else "Ctrl-C"
            LOG.warning(
                "interrupted (%s); resume with: refine run --out %s --resume", how, run.path
            )
            raise
        finally:
            ctx.book.close()


def _execute(ctx: _Run, config: RunConfig, resume: bool) -> RefinementRun:
    with get_executor(config.backend, config.workers, config.address) as executor:
        if not isinstance(executor, SerialExecutor):
            LOG.info("independent edges and candidates are trained on %s", executor.describe())
            ctx.learner.executor = executor
        refinement = _refine(ctx, config, resume, executor)
    _finish(ctx, refinement)
    return refinement


def _refine(ctx: _Run, config: RunConfig, resume: bool, executor: Executor) -> RefinementRun:
    run, book, tgt = ctx.run, ctx.book, ctx.tgt
    ckpt = run.checkpoint() if resume else None
    _announce(ctx, config)
    resumed = ckpt is not None and ckpt.phase == "refine"
    if ckpt is not None and ckpt.phase == "refine":
        book.restore(ckpt.state)
        book.reset_tensorboard()
        chain, tried, retried = ckpt.chain, book.tried(ckpt.state), book.retried(ckpt.state)
        initial = _reevaluate(ctx, ckpt)
    else:
        partial: dict[EdgeKey, EdgePolicy] = {}
        if ckpt is not None:
            book.restore(ckpt.state)
            partial = ckpt.policies
        elif resume:
            LOG.info("resuming %s: no checkpoint yet, starting from the beginning", run.path)
        book.reset_tensorboard(keep_partial=[f"coarse/{edge_tag(e)}" for e in partial])
        chain, tried, retried = CertifiedChain(tgt.graph), {}, 0
        initial = _coarse(ctx, partial)
        ctx.commit("refine", chain, initial.policies)
    refinement = RefinementRun(
        tgt.factory,
        ctx.learner,
        config.refine_config(),
        chain,
        initial,
        hooks=RunDirHooks(ctx, initial),
        log=LOG.info,
        tried=tried,
        resumed=resumed,
        executor=executor,
        retried=retried,
    )
    return refinement.run()


def _announce(ctx: _Run, config: RunConfig) -> None:
    g, b = ctx.tgt.graph, ctx.book.budget
    LOG.info(
        "AutoSpec on %s: %d vertices, %d edges; learner %s, p = %s, seed %d; run directory %s",
        shown_target(ctx.book.target),
        len(g.vertices),
        len(g.edges),
        config.learner,
        config.threshold,
        config.seed,
        ctx.run.path,
    )
    note = config.recommended_note(ctx.book.target)
    if note:
        LOG.info(note)
    if b["per_edge_at_most"] != b["timesteps_option"]:
        LOG.info(
            "budget: PPO trains in whole updates of %d steps, so --timesteps %d gives each edge "
            "at most %d timesteps (summary.json records the timesteps actually trained)",
            b["ppo_update"],
            b["timesteps_option"],
            b["per_edge_at_most"],
        )
    else:
        LOG.info("budget: at most %d timesteps per edge", b["per_edge_at_most"])
    for line in ctx.tgt.notes:  # what was checked of the environment, and how edges start
        LOG.info("%s", line)


def _coarse(ctx: _Run, partial: dict[EdgeKey, EdgePolicy]) -> LearnResult:
    """Learn the coarse spec, committing a checkpoint after every trained edge so that a killed
    run resumes without retraining them."""
    if partial:
        LOG.info("resuming the coarse learning: %d edge policies already trained", len(partial))
    else:
        LOG.info("learning the coarse specification with %s ...", ctx.learner.name)
    done = dict(partial)
    chain = CertifiedChain(ctx.tgt.graph)

    def on_edge(edge: EdgeKey, policy: EdgePolicy) -> None:
        done[edge] = policy
        ctx.commit("coarse", chain, done, partial=tuple(f"coarse/{edge_tag(e)}" for e in done))

    ctx.learner.label = "coarse"
    result = ctx.learner.learn(ctx.tgt.graph, ctx.tgt.factory, reuse=partial, on_edge=on_edge)
    # the timesteps of the edges trained before the interruption count as well
    earlier = sum(p.timesteps for p in partial.values())
    ctx.book.record("coarse", result, ctx.run.seconds(), result.total_timesteps + earlier)
    return result


def _reevaluate(ctx: _Run, ckpt: Checkpoint) -> LearnResult:
    k = len(ckpt.chain.steps)
    LOG.info(
        "resuming %s: %d verified refinement steps so far; re-evaluating %d saved policies",
        ctx.run.path,
        k,
        len(ckpt.policies),
    )
    ctx.learner.label = f"resume-step{k}"
    result = ctx.learner.learn(
        ckpt.chain.current,
        ctx.tgt.factory,
        reuse=ckpt.policies,
        switches=chain_switches(ckpt.chain.steps),
        horizons=chain_horizons(ckpt.chain.steps),
    )
    last = ctx.book.history[-1] if ctx.book.history else None
    if last is not None and (last["end_to_end"], last["product"]) != (
        result.end_to_end_p,
        result.product,
    ):
        LOG.warning(
            "the re-evaluation gives end-to-end %.3f, product %.3f where the checkpoint has "
            "%.3f, %.3f (other code, torch, numpy or --threads?); the run goes on from these",
            result.end_to_end_p,
            result.product,
            last["end_to_end"],
            last["product"],
        )
    return result


def _measured(entry: dict[str, Any]) -> str:
    """A history entry's end-to-end success; without a path nothing was rolled out."""
    return "not measured" if entry["best_path"] is None else f"{entry['end_to_end']:.3f}"


def _finish(ctx: _Run, refinement: RefinementRun) -> None:
    chain, book = refinement.chain, ctx.book
    book.stop_reason = refinement.stop_reason
    r = refinement
    ctx.commit("refine", chain, r.result.policies, r.tried, r.attempts, retried=r.retried)
    _pictures(ctx, chain)
    n = checker.check_export(chain.to_json(ctx.meta))
    first, last = book.history[0], book.history[-1]
    summary = book.summary(chain, refinement.attempts, ctx.run.seconds())
    rejected = sum(not a["verified"] for a in summary["refinements_tried"])
    LOG.info(
        "done (stopped: %s): %d verified refinements accepted, %d candidates rejected by "
        "verification; end-to-end success %s -> %s; %d PPO timesteps trained; certified "
        "export re-checked (%d obligations): %s",
        refinement.stop_reason,
        len(chain.steps),
        rejected,
        _measured(first),
        _measured(last),
        summary["timesteps_trained"],
        n,
        ctx.run.path / "certified.json",
    )
    LOG.info("verify it yourself: python -m refine --verify %s", ctx.run.path / "certified.json")


def _background(factory: EdgeEnvFactory) -> Any:
    layout = getattr(factory, "layout", None)
    if layout is None:
        return None
    from envs.rooms.render import draw_layout

    return lambda ax: draw_layout(layout, ax)


def _pictures(ctx: _Run, chain: CertifiedChain) -> None:
    from spectrl.draw import draw_graph

    path, history, p = ctx.run.path, ctx.book.history, ctx.book.config.threshold
    plot_success(history, path / "success.png", p, ctx.book.target)

    def estimates(entry: dict[str, Any]) -> dict[tuple[str, str], float]:
        return {(str(e[0]), str(e[1])): float(e[2]) for e in entry["edges"]}

    last = estimates(history[-1]) if history else {}
    title = f"refined abstract graph ({len(chain.steps)} verified steps), edge estimates"
    draw_graph(chain.current, path / "graph_final.png", title=title, p=last, threshold=p)
    if len(chain.graphs) > 1:
        first = estimates(history[0]) if history else {}
        title = "coarse abstract graph, edge estimates"
        draw_graph(chain.graphs[0], path / "graph_initial.png", title=title, p=first, threshold=p)
