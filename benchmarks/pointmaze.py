"""The PointMaze tutorial, end to end: the numbers the README quotes come from here.

Run: ``python benchmarks/pointmaze.py [--seed S] [--timesteps N] [--n-eval N]`` (needs
``pip install -e ".[robotics]"``). It

1. runs ``python -m refine run examples/pointmaze/pointmaze.toml`` (the CLI, real output kept),
2. checks the export with ``python -m refine --verify``,
3. loads the run's path policy through the Python API and measures it again (the run's seed,
   and fresh seeds),
4. draws the maze with the coarse and final regions and rollouts of the final path policy,

then copies the run's files to ``examples/pointmaze/run/`` and writes
``benchmarks/results/pointmaze.json`` (with the machine's load averages: it is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

SPEC = ROOT / "examples" / "pointmaze" / "pointmaze.toml"
EXAMPLE = ROOT / "examples" / "pointmaze"
TRIED = ("edge", "procedure", "verified", "accepted", "success_before", "success_after", "seconds")
KEEP = ("certified.json", "summary.json", "refinement.log", "spec.toml", "success.png")


def run_cli(args: list[str]) -> tuple[int, str, float]:
    t = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "refine", *args], cwd=ROOT, capture_output=True, text=True
    )
    out = "\n".join(
        line for line in (p.stdout + p.stderr).splitlines() if "Adroit" not in line
    )  # gymnasium-robotics' import notice
    return p.returncode, out, time.perf_counter() - t


def picture(run: Path, rollouts: Any, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    import refine
    from envs.maze import walls
    from spectrl.draw import polygon

    chain = refine.read_chain(run / "certified.json")
    assert chain.env is not None and chain.spec is not None
    maze = chain.env.make_kwargs()["maze_map"]
    lo, hi = (np.array([float(x) for x in b]) for b in chain.env.bounds or ((-3, -2), (3, 2)))
    n = len(chain.steps)
    steps = f"{n} verified refinement{'' if n == 1 else 's'}"
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, g, title in (
        (axes[0], chain.graphs[0], "coarse specification"),
        (axes[1], chain.final, f"after {steps}, with 40 rollouts of the path policy"),
    ):
        for (x0, y0), (x1, y1) in walls(maze):
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.35", zorder=1))
        cmap = matplotlib.colormaps["tab10"]
        for k, (name, reg) in enumerate(g.vertices.items()):
            for p in reg.pieces:
                poly = polygon(p, lo, hi)
                if poly is not None:
                    ax.fill(poly[:, 0], poly[:, 1], color=cmap(k % 10), alpha=0.35, zorder=2)
            c = reg.bounding_box()
            mid = (np.clip(c[0], lo, hi) + np.clip(c[1], lo, hi)) / 2
            ax.text(*mid, name, ha="center", va="center", fontsize=7, weight="bold", zorder=5)
        lava = chain.spec.regions.get("LAVA")
        if lava is not None:
            for p in lava.pieces:
                poly = polygon(p, lo, hi)
                if poly is not None:
                    ax.fill(poly[:, 0], poly[:, 1], color="tab:red", alpha=0.6, zorder=2)
        if g is chain.final:
            for z, ok in zip(
                rollouts.trajectories[:40], rollouts.runs.satisfied[:40], strict=False
            ):
                ax.plot(z[:, 0], z[:, 1], color="tab:green" if ok else "tab:red", lw=0.7, zorder=4)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=40_000)
    ap.add_argument("--n-eval", type=int, default=100)
    ap.add_argument("--max-refinements", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("runs/pointmaze-tutorial"))
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks/results/pointmaze.json")
    ap.add_argument("--no-copy", action="store_true", help="leave examples/pointmaze/ alone")
    args = ap.parse_args()
    import refine

    load0 = os.getloadavg()
    run = args.out if args.out.is_absolute() else ROOT / args.out
    if run.exists():
        shutil.rmtree(run)
    options = [
        f"--seed={args.seed}",
        f"--timesteps={args.timesteps}",
        f"--n-eval={args.n_eval}",
        f"--max-refinements={args.max_refinements}",
    ]
    command = ["run", str(SPEC.relative_to(ROOT)), f"--out={args.out}", *options, "--no-progress"]
    code, output, seconds = run_cli(command)
    print(output, flush=True)
    if code != 0:
        raise SystemExit(f"the run failed with exit code {code}")
    vcode, verify, _ = run_cli(["--verify", str(args.out / "certified.json")])
    print(verify)
    summary = json.loads((run / "summary.json").read_text())
    policy = refine.load_policy(run)
    again = policy.rollout()
    fresh = policy.rollout(200, seed=2024)
    picture(run, fresh, run / "maze.png")
    result = {
        "command": "python -m refine " + " ".join(command),
        "exit_code": code,
        "seconds": round(seconds, 1),
        "initial": {
            k: summary["initial"][k]
            for k in ("end_to_end", "end_to_end_ci", "product", "best_path")
        },
        "final": {
            k: summary["final"][k] for k in ("end_to_end", "end_to_end_ci", "product", "best_path")
        },
        "accepted": [a["procedure"] for a in summary["refinements_tried"] if a.get("accepted")],
        "tried": [{k: a[k] for k in TRIED} for a in summary["refinements_tried"]],
        # every PPO timestep the run trained, the candidates it did not accept included
        "timesteps_trained": summary["timesteps_trained"],
        "stop_reason": summary["stop_reason"],
        "verify": {"exit_code": vcode, "line": verify},
        "api_rollout_run_seed": {"n": again.n, "p_hat": again.p_hat, "ci": list(again.ci)},
        "api_rollout_fresh_seeds": {"n": fresh.n, "p_hat": fresh.p_hat, "ci": list(fresh.ci)},
        "machine": {
            "cpus": os.cpu_count(),
            "loadavg_before": [round(x, 2) for x in load0],
            "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        },
    }
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    if not args.no_copy:
        dest = EXAMPLE / "run"
        if dest.exists():
            shutil.rmtree(dest)
        dest.mkdir(parents=True)
        for f in [*KEEP, "maze.png", *(p.name for p in run.glob("regions_step*.png"))]:
            if (run / f).exists():
                shutil.copy2(run / f, dest / f)
        (dest / "output.txt").write_text(f"$ python -m refine {' '.join(command)}\n{output}\n")


if __name__ == "__main__":
    main()
