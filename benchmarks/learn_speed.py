"""PPO edge-training speed and success of every PPO configuration, in one run.

Each configuration trains the 9-rooms edges ``START -> R02`` (DiRL's 9-rooms, up through two
doors) and ``START -> R20`` (right through two doors) for the same number of timesteps, once per
seed; after every chunk the edge is evaluated with
``--rollouts`` deterministic rollouts (fresh start states per checkpoint). Steps/second count
training time only (``model.learn``), not the evaluations; the reported figure is the median
over seeds. Success at a checkpoint is pooled over the seeds (Wilson 95% interval); per-seed
values are listed too, since most of the variance is between seeds.

A configuration may replace the paper's as the default only if it is >= 10x the paper's steps/s
and on every edge its pooled success at the final checkpoint (equal timesteps) is at least the
paper's (``verdict[...]["eligible_final"]``); ``eligible_curve`` also asks the same of the mean
over all checkpoints. The pooled intervals treat the seeds' rollouts as one
sample, so they understate the between-seed spread: read ``per_seed`` too.

Run: ``python benchmarks/learn_speed.py [--seeds 3] [--timesteps N] [--configs paper,fast]
[--edges START-R02,START-R20]``
-> ``benchmarks/results/learn_speed.json`` (with the load average before and after each run;
measure on an idle machine).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import torch

import envs
from envs.scenarios import spec_for
from refine.learn import LearnConfig, PPOConfig, Session, wilson_interval
from refine.learn.ppo import CONFIGS
from spectrl.atomic import atomic_write_text

#: candidates measured besides the named configurations (not selectable by name elsewhere)
CANDIDATES: dict[str, PPOConfig] = {
    # 512 samples per update, 8 epochs
    "fast32t": PPOConfig(
        name="fast32t", num_envs=32, n_steps=16, batch_size=512, n_epochs=8, learning_rate=1e-3
    ),
    "fast64t": PPOConfig(
        name="fast64t", num_envs=64, n_steps=8, batch_size=512, n_epochs=8, learning_rate=1e-3
    ),
    # 1024 samples per update with 64 envs
    "fast64s": PPOConfig(
        name="fast64s", num_envs=64, n_steps=16, batch_size=512, n_epochs=8, learning_rate=1e-3
    ),
}


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def run_one(
    config: PPOConfig,
    timesteps: int,
    chunk: int,
    seed: int,
    rollouts: int,
    edge: tuple[str, str] = ("START", "R02"),
) -> dict[str, Any]:
    graph = spec_for("dirl9:spec3").compile()
    factory = envs.edge_env_factory("dirl9")
    s = Session("bench", graph, factory, LearnConfig(ppo=config, n_check=rollouts, seed=seed))
    s.set_starts(graph.source, None)
    pol = s.new_policy(edge)
    curve = []
    train_s = 0.0
    load0 = load()
    while pol.timesteps < timesteps:
        t0 = time.perf_counter()
        before = pol.model.num_timesteps
        pol.model.learn(total_timesteps=chunk, reset_num_timesteps=False)
        train_s += time.perf_counter() - t0
        pol.timesteps += pol.model.num_timesteps - before
        ro = s.evaluate(edge, rollouts, f"bench{pol.timesteps}")
        curve.append(
            {
                "timesteps": pol.timesteps,
                "train_seconds": round(train_s, 3),
                "successes": ro.successes,
                "n": ro.n,
                "p_hat": ro.p_hat,
            }
        )
    row = {
        "seed": seed,
        "timesteps": pol.timesteps,
        "train_seconds": train_s,
        "steps_per_second": pol.timesteps / train_s,
        "final_p_hat": curve[-1]["p_hat"],
        "load_before": load0,
        "load_after": load(),
        "curve": curve,
    }
    print(
        config.name,
        {k: v for k, v in row.items() if k != "curve"},
        [c["p_hat"] for c in curve],
        flush=True,
    )
    return row


def summarize(config: PPOConfig, runs: list[dict[str, Any]]) -> dict[str, Any]:
    checkpoints = []
    for i, c in enumerate(runs[0]["curve"]):
        k = sum(r["curve"][i]["successes"] for r in runs)
        n = sum(r["curve"][i]["n"] for r in runs)
        checkpoints.append(
            {
                "timesteps": c["timesteps"],
                "p_pooled": k / n,
                "ci95": list(wilson_interval(k, n)),
                "per_seed": [r["curve"][i]["p_hat"] for r in runs],
            }
        )
    sps = [r["steps_per_second"] for r in runs]
    return {
        "config": config.to_json(),
        "steps_per_second": statistics.median(sps),
        "steps_per_second_per_seed": sps,
        "final": checkpoints[-1],
        "mean_success_over_checkpoints": statistics.fmean(c["p_pooled"] for c in checkpoints),
        "checkpoints": checkpoints,
        "runs": runs,
    }


def verdicts(res: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Per configuration: speed ratio over the paper's (median steps/s over all runs) and whether
    it may be the default: ``eligible_final`` -- >= 10x and, on every edge, pooled success at the
    final checkpoint >= the paper's; ``eligible_curve`` -- also the mean over the checkpoints
    >= the paper's on every edge (stricter; with 3-5 seeds the curve means differ by more than
    that between reruns)."""
    names = list(next(iter(res.values())))
    if "paper" not in names:
        return {}
    out: dict[str, Any] = {}
    ref = statistics.median(
        x for r in res.values() for x in r["paper"]["steps_per_second_per_seed"]
    )
    for name in names:
        sps = statistics.median(
            x for r in res.values() for x in r[name]["steps_per_second_per_seed"]
        )
        per_edge = {
            key: {
                "final_p_pooled": r[name]["final"]["p_pooled"],
                "final_ci95": r[name]["final"]["ci95"],
                "paper_final_p_pooled": r["paper"]["final"]["p_pooled"],
                "mean_over_checkpoints": r[name]["mean_success_over_checkpoints"],
                "paper_mean_over_checkpoints": r["paper"]["mean_success_over_checkpoints"],
            }
            for key, r in res.items()
        }
        fast_enough = sps / ref >= 10.0
        final_ok = all(e["final_p_pooled"] >= e["paper_final_p_pooled"] for e in per_edge.values())
        curve_ok = all(
            e["mean_over_checkpoints"] >= e["paper_mean_over_checkpoints"]
            for e in per_edge.values()
        )
        out[name] = {
            "steps_per_second": sps,
            "speed_ratio_over_paper": sps / ref,
            "edges": per_edge,
            "eligible_final": name == "paper" or (fast_enough and final_ok),
            "eligible_curve": name == "paper" or (fast_enough and final_ok and curve_ok),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--timesteps", type=int, default=40_960)
    ap.add_argument("--chunk", type=int, default=8192)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rollouts", type=int, default=500)
    ap.add_argument(
        "--edges", default="START-R02,START-R20", help="edges out of START, comma-separated (u-v)"
    )
    ap.add_argument("--configs", default=",".join([*CONFIGS, *CANDIDATES]))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "learn_speed.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    pool = {**CONFIGS, **CANDIDATES}
    names = [n for n in args.configs.split(",") if n]
    edges = [tuple(e.split("-")) for e in args.edges.split(",") if e]
    t0 = time.perf_counter()
    load_start = load()
    res: dict[str, dict[str, Any]] = {}
    for u, v in edges:
        key = f"{u}->{v}"
        res[key] = {}
        for name in names:
            cfg = pool[name]
            res[key][name] = summarize(
                cfg,
                [
                    run_one(cfg, args.timesteps, args.chunk, seed, args.rollouts, (u, v))
                    for seed in range(args.seeds)
                ],
            )
    verdict = verdicts(res)
    out = {
        "benchmark": "learn_speed",
        "edges": [f"dirl9 {u} -> {v}" for u, v in edges],
        "timesteps": args.timesteps,
        "chunk": args.chunk,
        "seeds": args.seeds,
        "rollouts_per_checkpoint_per_seed": args.rollouts,
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
            "cpus": os.cpu_count(),
        },
        "load_average_start": load_start,
        "load_average_end": load(),
        "wall_seconds": time.perf_counter() - t0,
        "verdict": verdict,
        "results": res,
    }
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(out, indent=1) + "\n")
    for key, r in res.items():
        print(key)
        for name, x in r.items():
            f = x["final"]
            print(
                f"  {name:8s} {x['steps_per_second']:8.0f} steps/s  final p {f['p_pooled']:.3f} "
                f"[{f['ci95'][0]:.3f}, {f['ci95'][1]:.3f}] per seed {f['per_seed']}  "
                f"mean over checkpoints {x['mean_success_over_checkpoints']:.3f}"
            )
    for name, vd in verdict.items():
        print(
            f"{name:8s} x{vd['speed_ratio_over_paper']:.1f}  eligible (final): "
            f"{vd['eligible_final']}  (final and curve): {vd['eligible_curve']}"
        )


if __name__ == "__main__":
    main()
