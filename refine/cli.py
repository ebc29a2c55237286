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

from spectrl.errors import AutoSpecError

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
        help="re-check a certified export with the exact checker and exit "
        "(0 certified, 1 refuted, 2 unreadable or malformed)",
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
    try:
        return _run(args)
    except AutoSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; resume with --resume --out <run dir>", file=sys.stderr)
        return 130


def _verify(path: str, spec: str | None = None) -> int:
    """The exact checker first (standard library only), then, when the export records its
    specification (or ``--spec`` names one), that the chain really starts from it: otherwise a
    consistent edit of the coarse graph and its refinement would go unnoticed."""
    from verify import checker

    rc = checker.main([path])
    if rc != 0:
        return rc
    import json

    from refine.anchor import AnchorError, check_anchor

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        what = check_anchor(doc, spec)
    except AnchorError as exc:
        print(f"{path}: REFUTED: {exc}")
        return 1
    except AutoSpecError as exc:
        print(f"{path}: unreadable: {exc}", file=sys.stderr)
        return 2
    if what:
        print(f"{path}: {what}")
    return 0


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
