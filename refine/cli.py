"""``python -m refine``: run AutoSpec on a scenario or spec file, list scenarios, verify exports.

python -m refine                       the built-in default scenario, end to end
python -m refine run reach9 --seed 1   a scenario (or a spec file) with options
python -m refine scenarios             the scenarios that ship with the toolkit
python -m refine --verify FILE         exact re-check of a certified export (0/1/2)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

DEFAULT_SCENARIO = "reach9"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m refine",
        description="AutoSpec: learn a SpectRL specification, refine its weak edges with "
        "verified refinements, and export the certified result.",
        epilog="With no command, runs the default scenario "
        f"({DEFAULT_SCENARIO}) end to end with the default budgets.",
    )
    p.add_argument(
        "--verify",
        metavar="FILE",
        help="re-check a certified export exactly, and that it starts from its specification; "
        "exit 0 certified, 1 refuted, 2 unreadable",
    )
    p.add_argument(
        "--spec",
        metavar="SPEC.toml",
        default=None,
        help="with --verify: check that the chain starts from this spec file "
        "(default: the spec text recorded in the export)",
    )
    sub = p.add_subparsers(dest="command")
    run = sub.add_parser(
        "run",
        help="run AutoSpec on a scenario name or a spec file",
        description="Learn, refine and export a certified specification.",
    )
    run.add_argument(
        "target",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"scenario name (see `scenarios`) or a .toml spec file whose `env` is a "
        f"registered environment (default {DEFAULT_SCENARIO})",
    )
    _run_options(run)
    sub.add_parser("scenarios", help="list the scenarios that ship with the toolkit")
    ver = sub.add_parser("verify", help="same as --verify FILE")
    ver.add_argument("file")
    ver.add_argument("--spec", metavar="SPEC.toml", default=None)
    return p


def _run_options(run: argparse.ArgumentParser) -> None:
    """One option per :class:`~refine.config.RunConfig` field, with its help and default."""
    from refine.config import LEARNERS, PPO_CONFIGS, SHAPINGS, RunConfig

    choices = {"learner": LEARNERS, "ppo": PPO_CONFIGS, "shaping": SHAPINGS}
    for f in dataclasses.fields(RunConfig):
        flags = [f"--{f.name.replace('_', '-')}", *(["-p"] if f.name == "threshold" else [])]
        help_ = f.metadata["help"]
        if f.type in ("bool", bool):
            run.add_argument(*flags, action="store_true", help=help_)
            continue
        kind = {"int": int, "float": float, "str": str}[str(f.type)]
        run.add_argument(
            *flags,
            type=kind,
            default=f.default,
            choices=choices.get(f.name),
            help=f"{help_} (default: %(default)s)",
        )
    run.add_argument(
        "--out", type=Path, default=None, help="run directory (default runs/<target>-seed<seed>)"
    )
    run.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    run.add_argument("--no-progress", action="store_true", help="no progress bars")
    run.add_argument("--quiet", action="store_true", help="log to the run directory only")


def _run(args: argparse.Namespace) -> int:
    from refine.app import run_target
    from refine.config import RunConfig

    config = RunConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(RunConfig)})
    run_target(
        args.target,
        config,
        args.out,
        resume=args.resume,
        quiet=args.quiet,
        progress=not args.no_progress,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.verify is not None:
        return _verify(args.verify, args.spec)
    if args.command == "verify":
        return _verify(args.file, args.spec)
    if args.command == "scenarios":
        return _scenarios()
    if args.command is None:
        args = _parser().parse_args(["run"])
    from spectrl.errors import AutoSpecError  # here: --verify must run without numpy

    try:
        return _run(args)
    except AutoSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; resume with --resume --out <run dir>", file=sys.stderr)
        return 130


def _verify(path: str, spec: str | None = None) -> int:
    """The exact checker (standard library only), then the tie to the specification: the chain must
    start from the recorded spec (or ``--spec``), compiled and compared exactly. The verdict is
    decided whole, then printed once: a consistent edit of the coarse graph and its refinements
    is caught here, not by the checker."""
    from verify import checker

    code, what, chain = checker.verify_file(path)
    if chain is not None:
        code, what = _anchor(chain, what, spec)
    print(f"{path}: {what}", file=sys.stderr if code == 2 else sys.stdout)
    return code


def _anchor(chain: Any, what: str, spec: str | None) -> tuple[int, str]:
    from verify import checker

    if spec is None and chain.spec is None:
        return 0, f"chain {what}; {checker.NO_SPEC}"
    try:
        from refine.anchor import AnchorError, check_anchor
        from spectrl.errors import AutoSpecError
    except ImportError as exc:  # compiling a spec needs numpy and scipy; the chain did not
        need = f"compiling the specification needs {exc.name}, which is not installed"
        if spec is not None:
            return 2, f"unreadable: --spec {spec}: {need}"
        return 0, f"chain {what}; spec anchor NOT checked ({need})"
    try:
        return 0, f"{what}; {check_anchor(chain, spec)}"
    except AnchorError as exc:
        return 1, f"REFUTED: {exc}"
    except AutoSpecError as exc:
        return 2, f"unreadable: {exc}"
    except Exception as exc:  # never a traceback, never a pass
        return 2, f"unreadable: {type(exc).__name__}: {checker.show(str(exc))}"


def _scenarios() -> int:
    from envs.scenarios import SCENARIOS, get_scenario

    rows: list[tuple[str, Any, Any]] = []
    for name in SCENARIOS:
        try:
            sc = get_scenario(name) if name != "random100" else get_scenario(name, seed=0)
        except TypeError:
            continue
        rows.append((name, sc.refinement or "-", sc.failure_mode or sc.description))
    width = max(len(r[0]) for r in rows)
    for name, ref, why in rows:
        print(f"{name:{width}s}  {ref}")
        print(f"{'':{width}s}  failure mode: {why}")
    return 0
