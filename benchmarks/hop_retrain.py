"""What raises a weak hop? Retrain it from where the end-to-end runs really got on it.

From a finished run directory: its final path policy rolled out end to end (1000 runs), the
hops where most runs failed, and each hop retrained from scratch from the states where the
end-to-end runs got on it (its arrival pool), at the run's own options (budget, shaping,
unstick, stop rule), per seed as it is and, with ``--grow F``, with its target box ``F`` times
as wide (within the hop's safe set); each estimate from 1000 rollouts of the arrival pool.
The spread between seeds is PPO's own; a grown box that catches the failures says they were
near misses.

Run: ``python benchmarks/hop_retrain.py RUN_DIR [--hops 3] [--seeds 0,1] [--grow 2]``.
Results: ``benchmarks/results/hop_retrain.json`` (rows appended, with the load average).
Training episodes from failed check runs' states (``recover``, code at b6f5668) were measured
with an earlier version of this script: ``benchmarks/results/recovery_starts.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def weak_hops(ro: Any, k: int) -> list[tuple[tuple[str, str], Any]]:
    """The ``k`` hops with the most end-to-end failures, each with its arrival states."""
    fails = ro.failures_by_edge()
    worst = sorted(fails, key=lambda e: -(fails[e][1] + fails[e][2]))[:k]
    out = []
    for e in worst:
        a = ro.arrivals[ro.edges.index(e)]
        out.append((e, a[~np.isnan(a).any(axis=1)]))
    return out


def retrain(run_dir: Path, edge: Any, pool: Any, seed: int, grow: float = 1.0) -> dict[str, Any]:
    """The hop trained from ``pool``; ``grow``: its target box that many times as wide (about
    its centre, within the hop's safe set), to see whether near misses are the failures."""
    from refine.api import load_policy
    from refine.app import resolve
    from refine.config import RunConfig
    from refine.learn.jobs import EdgeJob
    from refine.learn.task import EdgeTask
    from refine.learn.trainer import train_edge

    pol = load_policy(run_dir)
    opts = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))["options"]
    cfg = RunConfig(**opts).learn_config().replace(seed=seed)
    factory = resolve(pol.target, pol.layout).factory
    task = EdgeTask.from_graph(
        pol.graph,
        edge,
        factory.bounds,
        reach_bonus=cfg.reach_bonus,
        unsafe_penalty=cfg.unsafe_penalty,
        progress_scale=cfg.progress_scale,
        shaping=cfg.shaping,
    )
    from refine.learn.jobs import evaluate

    if grow != 1.0:
        from spectrl.regions import Region

        lo, hi = task.target.bounding_box()
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * grow
        box = Region.box((mid - half).tolist(), (mid + half).tolist()).intersect(task.safe)
        task = replace(task, target=box)
    t0 = time.perf_counter()
    job = EdgeJob(edge, task, cfg, pol.horizon, pool=pool)
    done = train_edge(job, factory)
    det = replace(job, config=cfg.replace(deterministic=True))
    ro_det = evaluate(det, factory, done.policy, cfg.n_eval)
    return {
        "edge": list(edge),
        "grow": grow,
        "seed": seed,
        "estimate": round(done.rollouts.p_hat, 4),
        "estimate_deterministic": round(ro_det.p_hat, 4),
        "timesteps": done.timesteps,
        "seconds": round(time.perf_counter() - t0, 1),
        "load_avg": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("run", type=Path)
    ap.add_argument("--hops", type=int, default=3)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--grow", type=float, default=1.0, help="also train with the box this wide")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/hop_retrain.json")
    a = ap.parse_args()
    from refine.api import load_policy

    ro = load_policy(a.run).rollout(1000).runs
    rows = json.loads(a.out.read_text()) if a.out.exists() else []
    for edge, pool in weak_hops(ro, a.hops):
        entered, t, u = ro.failures_by_edge()[edge]
        print(f"{edge}: {entered} runs took it, {t + u} failed; pool {len(pool)}", flush=True)
        for seed in [int(s) for s in a.seeds.split(",")]:
            for grow in [1.0, a.grow] if a.grow != 1.0 else [1.0]:
                row = retrain(a.run, edge, pool, seed, grow)
                row |= {"run": str(a.run), "e2e_entered": entered, "e2e_failed": t + u}
                print(json.dumps(row), flush=True)
                rows.append(row)
                a.out.parent.mkdir(parents=True, exist_ok=True)
                a.out.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
