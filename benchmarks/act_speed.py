"""Speed of an edge policy's action pass: ``EdgePolicy.act`` on the actor's own layers as
``addmm`` kernels, against the same pass through SB3's modules, at the batch sizes a rollout
sees (a check's 200 runs, a straggler or ten at its end), side by side in one process, the
arms alternating.

Run: ``python benchmarks/act_speed.py`` -> ``benchmarks/results/act_speed.json`` (medians of
repeats, with the load average: the machine is shared).
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

OUT = ROOT / "benchmarks" / "results" / "act_speed.json"


def _policy() -> Any:
    from envs import edge_env_factory
    from envs.scenarios import spec_for
    from refine.learn import LearnConfig
    from refine.learn.session import Session

    graph = spec_for("dirl9:spec3").compile()
    s = Session("bench", graph, edge_env_factory("dirl9"), LearnConfig(seed=0))
    s.set_starts(graph.source, None)
    return s.trainer(("START", "R02")).policy


def _side_by_side(arms: list[Any], calls: int, repeats: int = 15) -> list[float]:
    """Median microseconds per call of each arm, the arms alternating within each repeat (so
    the machine's load falls on both alike)."""
    times: list[list[float]] = [[] for _ in arms]
    for _ in range(repeats):
        for k, fn in enumerate(arms):
            t = time.perf_counter()
            for _ in range(calls):
                fn()
            times[k].append((time.perf_counter() - t) / calls * 1e6)
    return [statistics.median(ts) for ts in times]


def main() -> None:
    import torch

    from refine.learn import policy as mod

    torch.set_num_threads(1)
    pol = _policy()
    rng = np.random.default_rng(0)
    load_before = os.getloadavg()
    rows = []
    for n in (1, 10, 200, 1000):
        obs = rng.uniform(-30, 30, (n, 4)).astype(np.float32)
        layers = mod._actor_layers(pol.model.policy)

        def arm(use: Any, o: Any = obs) -> Any:
            def call() -> None:
                mod._LAYERS[pol.model.policy] = use  # None: SB3's modules, the code before
                pol.act(o)

            return call

        fast, slow = _side_by_side([arm(layers), arm(None)], 1000 if n < 1000 else 150)
        mod._LAYERS[pol.model.policy] = layers
        rows.append({"rows": n, "modules_us": round(slow, 1), "layers_us": round(fast, 1)})
        print(f"{n:5d} rows: modules {slow:7.1f} us, layers {fast:7.1f} us ({slow / fast:.2f}x)")
    out = {
        "benchmark": "act_speed",
        "what": "median microseconds per EdgePolicy.act call (deterministic), dirl9 START->R02",
        "how": "the two arms alternate within each of 15 repeats",
        "rows": rows,
        "torch_threads": 1,
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
    }
    OUT.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
