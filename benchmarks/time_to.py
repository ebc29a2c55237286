"""Seconds until a run's end-to-end success first reaches a bar, for two option sets side by side.

    python benchmarks/time_to.py random100 --seeds 0,1 --until 0.8 \\
        --arm off="--hop-keep 0" --arm on="--hop-keep 0.995"

For each seed every arm's run starts at once (one process each, ``--workers 1``: a machine of
two cores runs two arms without oversubscribing), from the scenario's recommended options plus
the arm's flags. A run is stopped at the first ``[initial]``/``[after step k]`` line of its
``refinement.log`` whose end-to-end success reaches ``--until`` (it can be resumed), or when it
ends. Each row: the arm, seed, seconds to the bar (``null`` if never reached), the success and
step then, the timesteps of the log's ``trained`` lines up to it, and the load averages seen.
Rows are appended to ``benchmarks/results/time_to.json``.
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

OUT = Path(__file__).parent / "results" / "time_to.json"
E2E = re.compile(r"\[(initial|after step (\d+))\].*end-to-end success (\d\.\d+)")
TRAINED = re.compile(r"trained (\d+) timesteps")


def reached(log: Path, until: float) -> tuple[int, float, int] | None:
    """(step, success, timesteps so far) at the first report at or above ``until``."""
    if not log.exists():
        return None
    steps = 0
    for line in log.read_text().splitlines():
        if m := TRAINED.search(line):
            steps += int(m.group(1))
        if (m := E2E.search(line)) and float(m.group(3)) >= until:
            return int(m.group(2) or 0), float(m.group(3)), steps
    return None


def race(args: argparse.Namespace, seed: int, commit: str) -> list[dict[str, Any]]:
    procs, t0, loads = {}, time.time(), [os.getloadavg()[0]]
    for name, flags in args.arm:
        out = args.runs / f"{name}-seed{seed}"
        if out.exists():
            sys.exit(f"error: {out} exists; remove it or pass another --runs")
        cmd = [sys.executable, "-m", "refine", "run", args.target, "--seed", str(seed)]
        cmd += ["--workers", "1", "--no-progress", "--quiet", "--out", str(out), *flags]
        procs[name] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL), out, flags)
    rows: dict[str, dict[str, Any]] = {}
    while len(rows) < len(procs):
        time.sleep(5)
        loads.append(os.getloadavg()[0])
        for name, (proc, out, flags) in procs.items():
            if name in rows:
                continue
            hit = reached(out / "refinement.log", args.until)
            if hit is None and proc.poll() is None:
                continue
            if proc.poll() is None:  # stopped at the bar: the run directory can be resumed
                proc.terminate()
            proc.wait()
            rows[name] = {
                "target": args.target,
                "seed": seed,
                "arm": name,
                "flags": " ".join(flags),
                "until": args.until,
                "seconds": None if hit is None else round(time.time() - t0, 1),
                "step": None if hit is None else hit[0],
                "success": None if hit is None else hit[1],
                "timesteps": None if hit is None else hit[2],
                "commit": commit,
            }
    for row in rows.values():
        row["load_average"] = f"{min(loads):.1f}-{max(loads):.1f}"
    return list(rows.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("target")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--until", type=float, default=0.8)
    ap.add_argument(
        "--arm",
        action="append",
        required=True,
        type=lambda s: (s.split("=", 1)[0], shlex.split(s.split("=", 1)[1])),
        help='NAME="FLAGS", e.g. on="--hop-keep 0.995" (two or more)',
    )
    ap.add_argument("--runs", type=Path, default=Path("runs/time_to"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    old = json.loads(args.out.read_text()) if args.out.exists() else {"rows": []}
    for seed in [int(s) for s in args.seeds.split(",")]:
        rows = race(args, seed, commit)
        old["rows"].extend(rows)
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(old, indent=1) + "\n")
        tmp.replace(args.out)
        for r in rows:
            print(f"{r['arm']} seed {seed}: {r['seconds']} s to {r['success']} (step {r['step']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
