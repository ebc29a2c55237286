"""Seconds until a run's end-to-end success first reaches a bar, for two option sets side by side.

    python benchmarks/time_to.py random100 --seeds 0,1 --until 0.8 \\
        --arm off="--hop-keep 0" --arm on="--hop-keep 0.995"

For each seed every arm's run starts at once (one process each, ``--workers 1``: a machine of
two cores runs two arms without oversubscribing), or with ``--alone`` one after the other,
each with the machine to itself and a worker per core (``--workers 0``: the time a user of
the machine sees); from the scenario's recommended options plus the arm's flags and
``--until``: a run ends at the first ``[initial]``/``[after step k]`` report whose measured
end-to-end success reaches the bar (resumed with a higher one, it carries on), or where it
would have ended without one. Each row: the arm, seed, seconds to the bar (``null`` if never
reached), the success and step then, the timesteps of the log's ``trained`` lines up to it,
the run's return code, the load averages seen and the machine's speed before and after
(:func:`probe`); a child that exits with an error gets a warning too. Rows are appended to
``benchmarks/results/time_to.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import experiments

OUT = Path(__file__).parent / "results" / "time_to.json"
E2E = re.compile(r"\[(initial|after step (\d+))\].*end-to-end success (\d\.\d+)")
TRAINED = re.compile(r"trained (\d+) timesteps")


def reports(log: Path) -> list[tuple[int, float, int, float]]:
    """(step, success, timesteps so far, the line's time) of each ``[initial]``/``[after step
    k]`` report with an end-to-end success."""
    out: list[tuple[int, float, int, float]] = []
    steps = 0
    for line in log.read_text().splitlines() if log.exists() else []:
        if m := TRAINED.search(line):
            steps += int(m.group(1))
        if m := E2E.search(line):
            when = time.mktime(time.strptime(line[:19], "%Y-%m-%d %H:%M:%S"))
            out.append((int(m.group(2) or 0), float(m.group(3)), steps, when))
    return out


def reached(log: Path, until: float) -> tuple[int, float, int, float] | None:
    """The first report at or above ``until`` (as the log rounds it)."""
    return next((r for r in reports(log) if r[1] >= until), None)


def at_bar(run: Path) -> tuple[int, float, int, float] | None:
    """The report a run stopped at, if ``--until`` stopped it: its last (the loop compares the
    exact success, which the log rounds)."""
    summary = run / "summary.json"
    if not summary.exists() or "reached --until" not in json.loads(summary.read_text()).get(
        "stop_reason", ""
    ):
        return None
    return reports(run / "refinement.log")[-1]


def arm(text: str) -> tuple[str, list[str]]:
    name, eq, flags = text.partition("=")
    if not eq or not name:
        raise argparse.ArgumentTypeError(f'an arm is NAME="FLAGS", got {text!r}')
    out = shlex.split(flags)
    if any(f == "--until" or f.startswith("--until=") for f in out):
        raise argparse.ArgumentTypeError(f"arm {name!r}: the bar is time_to's own --until")
    return name, out


def bar(text: str) -> float:
    x = float(text)
    if not 0.0 < x <= 1.0:
        raise argparse.ArgumentTypeError(f"--until must be in (0, 1], got {text}")
    return x


def probe(repeats: int = 3) -> float:
    """Milliseconds of a fixed piece of a run's work (a PPO minibatch's forward and backward
    passes, one torch thread, and a rooms step of 32 envs, 200 times each; the best of
    ``repeats``): how fast the machine is just now. A shared machine's speed drifts -- the
    same step of 32 envs took 34 and 67 us an hour apart here -- so seconds measured at
    different times are read beside it."""
    import numpy as np
    import torch

    from envs.rooms import grid_layout
    from envs.rooms.dynamics import step_states

    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(4, 64), torch.nn.Tanh(), torch.nn.Linear(64, 64), torch.nn.Tanh()
    )
    x = torch.rand(512, 4, generator=gen)
    layout, rng = grid_layout(3, 3), np.random.default_rng(0)
    s = np.tile([4.0, 4.0], (32, 1))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(200):
            net(x).sum().backward()
            s = step_states(layout, s, rng.uniform(-1, 1, (32, 2)))
        best = min(best, time.perf_counter() - t0)
    return round(1e3 * best, 1)


def race(
    args: argparse.Namespace, seed: int, commit: str, arms: list[tuple[str, list[str]]]
) -> list[dict[str, Any]]:
    """The runs of ``seed`` under ``arms`` at once, each stopped at the bar; a row per arm."""
    workers = "0" if args.alone else "1"
    outs = {name: args.runs / f"{name}-seed{seed}" for name, _ in arms}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    speed = [probe()]
    t0, loads, rows = time.time(), [os.getloadavg()[0]], {}
    try:
        for name, flags in arms:
            cmd = [sys.executable, "-m", "refine", "run", args.target, "--seed", str(seed)]
            cmd += ["--workers", workers, "--no-progress", "--quiet", "--out", str(outs[name])]
            cmd += ["--until", str(args.until)]
            procs[name] = subprocess.Popen([*cmd, *flags], stdout=subprocess.DEVNULL)
        while len(rows) < len(procs):
            time.sleep(5)
            loads.append(os.getloadavg()[0])
            for name, flags in arms:
                if name in rows or (rc := procs[name].poll()) is None:
                    continue
                hit = at_bar(outs[name])
                rows[name] = {
                    "target": args.target,
                    "seed": seed,
                    "arm": name,
                    "flags": " ".join(flags),
                    "until": args.until,
                    "seconds": None if hit is None else round(hit[3] - t0, 1),
                    "step": None if hit is None else hit[0],
                    "success": None if hit is None else hit[1],
                    "timesteps": None if hit is None else hit[2],
                    "returncode": rc,
                    "placement": "alone, a worker per core" if args.alone else "side by side",
                    "commit": commit,
                }
                if rc != 0:
                    print(f"warning: arm {name} exited with {rc}; see {outs[name]}")
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.terminate()
                proc.wait()
    for row in rows.values():
        row["load_average"] = f"{min(loads):.1f}-{max(loads):.1f}"
        row["probe_ms"] = [*speed, probe()]  # before and after (benchmarks/time_to.probe)
    return list(rows.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("target")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--until", type=bar, default=0.8)
    ap.add_argument(
        "--arm",
        action="append",
        required=True,
        type=arm,
        help='NAME="FLAGS", e.g. on="--hop-keep 0.995" (one or more, names unique)',
    )
    ap.add_argument(
        "--alone",
        action="store_true",
        help="run the arms one after the other, each with a worker per core",
    )
    ap.add_argument("--runs", type=Path, default=Path("runs/time_to"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    names = [name for name, _ in args.arm]
    if len(set(names)) < len(names):
        ap.error(f"arm names must be unique, got {names}")
    commit = experiments._commit()
    seeds = [int(s) for s in args.seeds.split(",")]
    outs = [args.runs / f"{name}-seed{seed}" for seed in seeds for name in names]
    if taken := [str(o) for o in outs if o.exists()]:  # before any run: no row is lost
        sys.exit(f"error: {', '.join(taken)} exists; remove it or pass another --runs")
    old = json.loads(args.out.read_text()) if args.out.exists() else {"rows": []}
    for seed in seeds:
        groups = [[a] for a in args.arm] if args.alone else [args.arm]
        rows = [row for arms in groups for row in race(args, seed, commit, arms)]
        old["rows"].extend(rows)
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(old, indent=1) + "\n")
        tmp.replace(args.out)
        for r in rows:
            print(f"{r['arm']} seed {seed}: {r['seconds']} s to {r['success']} (step {r['step']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
