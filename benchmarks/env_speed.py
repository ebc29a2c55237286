"""Environment speed: steps/second of the single and batched rooms envs and of Panda.

Run: ``python benchmarks/env_speed.py`` -> ``benchmarks/results/env_speed.json``.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import envs
from envs.panda import PandaWallEnv
from envs.rooms import RoomsEnv, RoomsVecEnv


def _rate(fn: Any, steps: int, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return steps / best


def bench_single(n: int = 20_000) -> float:
    sc = envs.get_scenario("dirl9")
    env = RoomsEnv(sc.layout)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (n, 2)).astype(np.float32)

    def run() -> None:
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return _rate(run, n)


def bench_vec(num_envs: int, n_steps: int = 200) -> float:
    sc = envs.get_scenario("dirl9")
    vec = RoomsVecEnv(sc.layout, num_envs, start=sc.start_sampler(), seed=0)
    vec.reset()
    acts = np.random.default_rng(0).uniform(-1, 1, (n_steps, num_envs, 2)).astype(np.float32)

    def run() -> None:
        for a in acts:
            vec.step(a)

    return _rate(run, n_steps * num_envs)


def bench_panda(n: int = 2_000) -> float:
    env = PandaWallEnv()
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (n, 3)).astype(np.float32)

    def run() -> None:
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    rate = _rate(run, n, repeats=2)
    env.close()
    return rate


def main() -> None:
    results: dict[str, Any] = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
        "rooms_single_steps_per_s": round(bench_single()),
        "rooms_batched_steps_per_s": {str(n): round(bench_vec(n)) for n in (64, 512, 4096)},
        "panda_steps_per_s": round(bench_panda()),
    }
    out = Path(__file__).parent / "results" / "env_speed.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
