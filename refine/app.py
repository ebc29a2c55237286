"""What ``python -m refine run`` does: resolve the target, learn, refine, verify, export."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from refine.learn import EdgeEnvFactory, LearnConfig, LearnResult
from refine.loop import Attempt, RefineConfig, autospec, learn
from refine.plots import plot_refinement, plot_success
from refine.procedures import Params
from refine.run import RunDir
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph
from spectrl.specfile import Spec, load_spec
from verify import checker
from verify.export import CertifiedChain


@dataclass
class Target:
    name: str
    spec: Spec | None
    graph: AbstractGraph
    factory: EdgeEnvFactory


def resolve(target: str) -> Target:
    """A scenario name, a registered environment id, or a spec file."""
    from envs.adapters import edge_env_factory

    path = Path(target)
    if target.endswith(".toml") or path.exists():
        spec = load_spec(path)
        if spec.env is None:
            raise AutoSpecError(
                f'{path}: the spec file names no environment; add `env = "<gymnasium id>"` '
                "(see `python -m refine scenarios`)"
            )
        return Target(path.stem, spec, spec.compile(), edge_env_factory(spec.env))
    from envs.scenarios import spec_for

    spec = spec_for(target)
    return Target(target.replace("/", "_"), spec, spec.compile(), edge_env_factory(target))


def run_target(args: argparse.Namespace) -> int:
    tgt = resolve(args.target)
    out = args.out or Path("runs") / f"{tgt.name}-seed{args.seed}"
    run = RunDir(out, resume=args.resume, quiet=args.quiet)
    learn_config = LearnConfig(
        ppo=args.ppo,
        edge_timesteps=args.timesteps,
        n_eval=args.n_eval,
        n_path_eval=args.n_eval,
        n_check=min(200, args.n_eval),
        seed=args.seed,
        progress=not args.no_progress,
        log_dir=str(run.path / "tensorboard"),
        shaping=args.shaping,
        deterministic=args.deterministic,
        patience=args.patience or None,
    ).replace(**({} if args.threads == 1 else {"ppo": _threads(args.ppo, args.threads)}))
    config = RefineConfig(
        threshold=args.threshold,
        learner=args.learner,
        params=Params(avoid_k=args.avoid_k, margin=args.margin),
        max_refinements=args.max_refinements,
    )
    meta: dict[str, Any] = {
        "target": args.target,
        "learner": args.learner,
        "threshold": args.threshold,
        "seed": args.seed,
        "timesteps_per_edge": args.timesteps,
        "n_eval": args.n_eval,
        "ppo": args.ppo,
        "shaping": args.shaping,
        "deterministic": args.deterministic,
    }
    if tgt.spec is not None:
        meta["spec_toml"] = tgt.spec.to_toml()
    chain: CertifiedChain | None = None
    initial: LearnResult | None = None
    done: set[tuple[str, str]] = set()
    if args.resume and run.has_state():
        chain, policies, done = run.load()
        run.log(
            f"resuming {run.path}: {len(chain.steps)} verified refinements so far; "
            f"re-evaluating {len(policies)} saved policies"
        )
        initial = learn(config.learner, chain.current, tgt.factory, learn_config, reuse=policies)
    else:
        if tgt.spec is not None:
            run.write_text("spec.toml", tgt.spec.to_toml())
        run.log(
            f"AutoSpec on {args.target}: {len(tgt.graph.vertices)} vertices, "
            f"{len(tgt.graph.edges)} edges; learner {args.learner}, p = {args.threshold}, "
            f"{args.timesteps} timesteps per edge, seed {args.seed}"
        )
    background = _background(tgt.factory)
    bounds = getattr(tgt.factory, "bounds", None)

    def on_accept(ch: CertifiedChain, res: LearnResult, attempts: list[Attempt]) -> None:
        k = len(ch.steps)
        run.record(f"step {k}: {ch.steps[-1]['info']['procedure']}", res)
        if bounds is not None:
            plot_refinement(
                ch.graphs[-2],
                ch.graphs[-1],
                run.path / f"regions_step{k}.png",
                bounds,
                f"step {k}: {ch.steps[-1]['info']['description']}",
                background,
            )
        run.save(ch, res, attempts, done, meta)
        run.log(f"checkpoint: {run.path / 'certified.json'} ({k} verified steps)")

    if chain is None:
        chain = CertifiedChain(tgt.graph)
    current = chain

    def on_attempt(attempts: list[Attempt]) -> None:
        run.write_summary(current, attempts, meta)

    if initial is None:
        # checkpoint every trained edge, so a killed run resumes without retraining them
        partial = run.load_partial() if args.resume else {}
        if partial:
            run.log(f"resuming the coarse learning: {len(partial)} edge policies already trained")
        else:
            run.log(f"learning the coarse specification with {config.learner} ...")

        def on_edge(edge: tuple[str, str], policy: Any) -> None:
            partial[edge] = policy
            run.save_partial(partial)

        initial = learn(
            config.learner,
            chain.current,
            tgt.factory,
            learn_config,
            reuse=dict(partial),
            on_edge=on_edge,
        )
    if not run.history:
        run.record("coarse", initial)
    run.save(chain, initial, [], done, meta)
    outcome = autospec(
        chain.current,
        tgt.factory,
        learn_config,
        config,
        run.log,
        on_accept,
        on_attempt,
        initial=initial,
        chain=chain,
        done=done,
    )
    run.save(outcome.chain, outcome.final, outcome.attempts, done, meta)
    _pictures(run, outcome.chain, outcome.final)
    n = checker.check_export(outcome.chain.to_json(meta))
    first, last = run.history[0], run.history[-1]
    run.log(
        f"done: {len(outcome.chain.steps)} verified refinements accepted, "
        f"{sum(not a.verified for a in outcome.attempts)} candidates rejected by verification; "
        f"end-to-end success {first['end_to_end']:.3f} -> {last['end_to_end']:.3f}; "
        f"certified export re-checked ({n} obligations): {run.path / 'certified.json'}"
    )
    run.log(f"verify it yourself: python -m refine --verify {run.path / 'certified.json'}")
    return 0


def _threads(ppo: str, threads: int) -> Any:
    import dataclasses

    from refine.learn import get_config

    return dataclasses.replace(get_config(ppo), torch_threads=threads)


def _background(factory: EdgeEnvFactory) -> Any:
    layout = getattr(factory, "layout", None)
    if layout is None:
        return None
    from envs.rooms.render import draw_layout

    return lambda ax: draw_layout(layout, ax)


def _pictures(run: RunDir, chain: CertifiedChain, result: LearnResult) -> None:
    from spectrl.draw import draw_graph

    plot_success(run.history, run.path / "success.png")
    draw_graph(chain.current, run.path / "graph_final.png", title="refined abstract graph")
    if len(chain.graphs) > 1:
        draw_graph(chain.graphs[0], run.path / "graph_initial.png", title="coarse abstract graph")
