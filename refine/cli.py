"""``python -m refine`` (or ``autospec``): run AutoSpec on a scenario or spec file, list the
scenarios, verify exports.

python -m refine                       the built-in default scenario, end to end
python -m refine run reach9 --seed 1   a scenario (or a spec file) with options
python -m refine run --out DIR --resume
                                       continue an interrupted run with its own options
python -m refine scenarios             the scenarios that ship with the toolkit
python -m refine --verify FILE         exact re-check of a certified export (0/1/2)

Exit codes of ``run``: 0 done, 2 an error (one line on stderr: a bad target or option, a run
directory that cannot be used), 130 interrupted by Ctrl-C, 143 by SIGTERM (both leave the last
checkpoint and print the command that resumes it).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from refine.config import DEFAULT_SCENARIO, RESUMABLE, flag


def _prog() -> str:
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name if name and name not in ("__main__.py", "-c", "-m") else "python -m refine"


def _parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="AutoSpec: learn a SpectRL specification, refine its weak edges with "
        "verified refinements, and export the certified result.",
        epilog="With no command, runs the default scenario "
        f"({DEFAULT_SCENARIO}) end to end with the default options. "
        f"`{prog} run --help` lists the options with their defaults.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
    sub = p.add_subparsers(dest="command", metavar="{run,scenarios,verify}")
    run = sub.add_parser(
        "run",
        help="run AutoSpec on a scenario name or a spec file",
        description="Learn, refine and export a certified specification into a run directory. "
        "Exit 0 done, 2 error, 130 Ctrl-C, 143 SIGTERM (a killed run resumes with --resume).",
    )
    run.add_argument(
        "target",
        nargs="?",
        default=None,
        help=f"scenario name (see `{prog} scenarios`) or a .toml spec file whose `env` is a "
        f"registered environment (default: {DEFAULT_SCENARIO}; with --resume, the run's own)",
    )
    _run_options(run)
    sub.add_parser(
        "scenarios", help="list the scenarios that ship with the toolkit, with their env ids"
    )
    ver = sub.add_parser("verify", help="same as --verify FILE")
    ver.add_argument("file", help="a certified export (certified.json)")
    ver.add_argument(
        "--spec", metavar="SPEC.toml", default=None, help="check the chain starts from this spec"
    )
    return p


def _run_options(run: argparse.ArgumentParser) -> None:
    """One option per :class:`~refine.config.RunConfig` field, with its help and default. The
    parsed value is ``None`` unless the option is given, so that --resume knows what the user
    asked to change."""
    from refine.config import BACKENDS, LEARNERS, PPO_CONFIGS, SHAPINGS, RunConfig

    choices = {"learner": LEARNERS, "ppo": PPO_CONFIGS, "shaping": SHAPINGS, "backend": BACKENDS}
    opts = run.add_argument_group("run options (recorded in run.json; --resume restores them)")
    for f in dataclasses.fields(RunConfig):
        flags = [f"--{f.name.replace('_', '-')}", *(["-p"] if f.name == "threshold" else [])]
        help_ = f.metadata["help"]
        if f.type in ("bool", bool):
            opts.add_argument(
                *flags,
                action=argparse.BooleanOptionalAction,
                default=None,
                help=f"{help_} (default: {'on' if f.default else 'off'})",
            )
            continue
        kind = {"int": int, "float": float, "str": str}[str(f.type)]
        opts.add_argument(
            *flags,
            type=kind,
            default=None,
            choices=choices.get(f.name),
            metavar=None if f.name in choices else {int: "N", float: "X", str: "S"}[kind],
            help=f"{help_} (default: {f.default})",
        )
    out = run.add_argument_group("run directory and output")
    out.add_argument(
        "--out",
        type=Path,
        default=None,
        help="run directory (default: runs/<target>-seed<seed>); refused if it holds a run "
        "and --resume is not given",
    )
    out.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last checkpoint, with the options it was "
        "started with (changing any but "
        + ", ".join("--" + flag(k) for k in RESUMABLE)
        + " is refused)",
    )
    out.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bars (default: bars on stderr when it is a terminal)",
    )
    out.add_argument(
        "--quiet", action="store_true", help="nothing on the terminal; the log goes to the run dir"
    )


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C."""


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


def _run(args: argparse.Namespace, prog: str) -> int:
    from refine.config import RunConfig, default_out

    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(RunConfig)
        if getattr(args, f.name) is not None
    }
    target = args.target
    out = args.out or default_out(target or DEFAULT_SCENARIO, given.get("seed", 0))
    try:  # from here on, an interruption names the run directory and how to resume it
        from refine.app import run_target
        from refine.logs import ConsoleHandler, attached
        from refine.run import read_options

        # --resume: the run's options, with what the user gave on top (the app refuses changes)
        # a new run starts from the scenario's recommended options (refine.config.RECOMMENDED)
        config = (
            read_options(out)[1].replace(**given)
            if args.resume
            else RunConfig.for_target(target, **given)
        )
        bars = not (args.no_progress or args.quiet) and sys.stderr.isatty()
        console: Any = None if args.quiet else ConsoleHandler(sys.stdout, bars=bars)
        with attached(console) if console is not None else _nothing():
            run_target(target, config, out, resume=args.resume, progress=bars)
    except KeyboardInterrupt as exc:
        return _interrupted(exc, out, prog)
    return 0


class _nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def _interrupted(exc: KeyboardInterrupt, out: Path, prog: str) -> int:
    from refine.run import status

    if threading.current_thread() is threading.main_thread():  # a second signal must not
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # cut the message short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    how, code = ("SIGTERM", 143) if isinstance(exc, Terminated) else ("Ctrl-C", 130)
    if not (out / "run.json").exists():
        print(f"interrupted ({how}) before the run directory was made", file=sys.stderr)
        return code
    cmd = f"{prog} run --out {shlex.quote(str(out))} --resume"
    print(
        f"interrupted ({how}); {out} holds the run ({status(out)}); resume it with: {cmd}",
        file=sys.stderr,
    )
    return code


def main(argv: list[str] | None = None) -> int:
    prog = _prog()
    try:
        return _main(prog, sys.argv[1:] if argv is None else argv)
    except BrokenPipeError:  # `autospec scenarios | head`: the reader is gone, so is the output
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


def _main(prog: str, argv: list[str]) -> int:
    args = _parser(prog).parse_args(argv)
    if args.verify is not None:
        return _verify(args.verify, args.spec)
    if args.command == "verify":
        return _verify(args.file, args.spec)
    if args.command == "scenarios":
        return _scenarios()
    if args.command is None:
        args = _parser(prog).parse_args(["run"])
    from spectrl.errors import AutoSpecError  # here: --verify must run without numpy

    main_thread = threading.current_thread() is threading.main_thread()  # signals need it
    old_int, old = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    if main_thread:
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run(args, prog)
    except AutoSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the run directory (or a file in it) cannot be made or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)
            signal.signal(signal.SIGINT, old_int)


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
    """Every scenario with its environment id, the procedure it is built to need and what goes
    wrong in its coarse spec."""
    from envs.scenarios import get_scenario, scenario_names, spec_for

    rows: list[tuple[str, str, str, str]] = []
    for name in scenario_names():
        sc = get_scenario(name, **({"seed": 0} if name == "random100" else {}))
        why = sc.failure_mode or sc.description
        rows.append((name, sc.env_id or "-", sc.refinement or "-", why))
    panda = spec_for("panda_wall")
    why = panda.description or "a Panda arm task"
    rows.append(("panda_wall", panda.env or "-", "ReachRefine / PastRefine", why))
    width = max(len(r[0]) for r in rows)
    for name, env, ref, why in rows:
        print(f"{name:{width}s}  {env}  (refinement: {ref})")
        print(f"{'':{width}s}  {why}")
    return 0
