"""What ``python -m refine run`` does: resolve the target, learn, refine, verify, export."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from envs.edge import EdgeEnvFactory
from refine.config import RunConfig
from refine.learn import Learner, LearnResult, get_learner
from refine.loop import AcceptedStep, Attempt, RefinementRun, RunHooks
from refine.plots import plot_refinement, plot_success
from refine.run import RunDir
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.specfile import Spec, load_spec
from verify import checker
from verify.export import CertifiedChain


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
    from envs.thirdparty import is_shipped, third_party

    path = Path(target)
    if target.endswith(".toml") or path.exists():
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
    return Target(name, spec, spec.compile(), edge_env_factory(env, initial=initial, **extra))


class RunDirHooks(RunHooks):
    """Checkpoints the run directory after every attempt and accepted step."""

    def __init__(self, run: RunDir, meta: dict[str, Any], factory: EdgeEnvFactory) -> None:
        self.run = run
        self.meta = meta
        self.bounds = getattr(factory, "bounds", None)
        self.background = _background(factory)

    def on_attempt(self, run: RefinementRun, attempt: Attempt) -> None:
        self.run.write_summary(run.chain, run.attempts, self.meta)

    def on_accept(self, run: RefinementRun, step: AcceptedStep) -> None:
        ch = run.chain
        self.run.record(f"step {step.index}: {step.procedure}", run.result)
        if self.bounds is not None:
            plot_refinement(
                ch.graphs[-2],
                ch.graphs[-1],
                self.run.path / f"regions_step{step.index}.png",
                self.bounds,
                f"step {step.index}: {step.description}",
                self.background,
            )
        self.run.save(ch, run.result, run.attempts, run.tried, self.meta)
        self.run.log(
            f"checkpoint: {self.run.path / 'certified.json'} ({step.index} verified steps)"
        )


def run_target(
    target: str,
    config: RunConfig,
    out: Path | None,
    *,
    resume: bool = False,
    quiet: bool = False,
    progress: bool = True,
) -> RefinementRun:
    """Run AutoSpec on ``target`` (see :func:`resolve`) into the run directory ``out``."""
    tgt = resolve(target, config.seed)
    run = RunDir(out or Path("runs") / f"{tgt.name}-seed{config.seed}", resume=resume, quiet=quiet)
    meta: dict[str, Any] = {"target": target, **config.to_json(), "spec_toml": tgt.spec.to_toml()}
    learner = get_learner(
        config.learner,
        config.learn_config(log_dir=str(run.path / "tensorboard"), progress=progress),
    )
    if resume and run.has_state():
        chain, policies, tried = run.load()
        run.log(
            f"resuming {run.path}: {len(chain.steps)} verified refinements so far; "
            f"re-evaluating {len(policies)} saved policies"
        )
        initial = learner.learn(chain.current, tgt.factory, reuse=policies)
    else:
        run.write_text("spec.toml", tgt.spec.to_toml())
        run.log(
            f"AutoSpec on {target}: {len(tgt.graph.vertices)} vertices, "
            f"{len(tgt.graph.edges)} edges; learner {config.learner}, p = {config.threshold}, "
            f"{config.timesteps} timesteps per edge, seed {config.seed}"
        )
        chain, tried = CertifiedChain(tgt.graph), set()
        initial = _coarse(run, learner, tgt, resume)
    if not run.history:
        run.record("coarse", initial)
    refinement = RefinementRun(
        tgt.factory,
        learner,
        config.refine_config(),
        chain,
        initial,
        hooks=RunDirHooks(run, meta, tgt.factory),
        log=run.log,
        tried=tried,
    )
    run.save(chain, initial, [], refinement.tried, meta)
    refinement.run()
    _finish(run, refinement, meta)
    return refinement


def _coarse(run: RunDir, learner: Learner, tgt: Target, resume: bool) -> LearnResult:
    """Learn the coarse spec, checkpointing every trained edge so that a killed run resumes
    without retraining them."""
    partial = run.load_partial() if resume else {}
    if partial:
        run.log(f"resuming the coarse learning: {len(partial)} edge policies already trained")
    else:
        run.log(f"learning the coarse specification with {learner.name} ...")

    def on_edge(edge: EdgeKey, policy: Any) -> None:
        partial[edge] = policy
        run.save_partial(partial)

    return learner.learn(tgt.graph, tgt.factory, reuse=dict(partial), on_edge=on_edge)


def _finish(run: RunDir, refinement: RefinementRun, meta: dict[str, Any]) -> None:
    chain = refinement.chain
    run.save(chain, refinement.result, refinement.attempts, refinement.tried, meta)
    _pictures(run, chain)
    n = checker.check_export(chain.to_json(meta))
    first, last = run.history[0], run.history[-1]
    rejected = sum(not a.verified for a in refinement.attempts)
    run.log(
        f"done: {len(chain.steps)} verified refinements accepted, {rejected} candidates "
        f"rejected by verification; end-to-end success {first['end_to_end']:.3f} -> "
        f"{last['end_to_end']:.3f}; certified export re-checked ({n} obligations): "
        f"{run.path / 'certified.json'}"
    )
    run.log(f"verify it yourself: python -m refine --verify {run.path / 'certified.json'}")


def _background(factory: EdgeEnvFactory) -> Any:
    layout = getattr(factory, "layout", None)
    if layout is None:
        return None
    from envs.rooms.render import draw_layout

    return lambda ax: draw_layout(layout, ax)


def _pictures(run: RunDir, chain: CertifiedChain) -> None:
    from spectrl.draw import draw_graph

    plot_success(run.history, run.path / "success.png")
    draw_graph(chain.current, run.path / "graph_final.png", title="refined abstract graph")
    if len(chain.graphs) > 1:
        draw_graph(chain.graphs[0], run.path / "graph_initial.png", title="coarse abstract graph")
