"""Warm starts on their own (``LearnConfig.warm_start``): one edge explored once, its chain of
waypoints placed once, then learned twice by DiRL, each hop's PPO from fresh parameters and
from the policy of the hop before it (checked before any training; kept untrained if it
already meets the stop). The rooms observe the angle and distance to the target, so "head for
the target" can carry over from hop to hop; the question is how many timesteps it saves and
what it costs in success.

Run: ``python benchmarks/warm_start.py [--target random100] [--layout 0] [--edge START_1,M2]
[--seed 0] [--timesteps 80000] [--ways cold,warm]``. Results:
``benchmarks/results/warm_start.json`` (one row per run, with the load average: the machine is
shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.route_chain import chain_config, learn_chain, placed  # noqa: E402


def run(
    target: str,
    layout: int,
    edge: tuple[str, str],
    seed: int,
    steps: int,
    ways: tuple[str, ...] = ("cold", "warm"),
) -> dict[str, Any]:
    from refine.procedures import Candidate
    from refine.routing import route_refine_boxes

    at = placed(target, layout, edge, seed)
    g, f = at["graph"], at["factory"]
    cand = route_refine_boxes(g, edge, at["boxes"], at["details"], at["entry"])
    assert isinstance(cand, Candidate)
    conf = chain_config(steps, seed)
    out: dict[str, Any] = {
        "target": target,
        "layout": layout,
        "edge": list(edge),
        "seed": seed,
        "timesteps_per_edge": steps,
        "hops": len(cand.route),
    }
    for name in ways:  # the placement is deterministic: one way per run compares too
        warm = name == "warm"
        res = learn_chain(cand, edge, g.vertices[edge[0]], f, conf.replace(warm_start=warm))
        res["untrained_hops"] = sum(1 for t in res["hop_timesteps"] if t == 0)
        out[name] = res
    out["load_average"] = [round(v, 2) for v in os.getloadavg()]
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="random100")
    ap.add_argument("--layout", type=int, default=0)
    ap.add_argument("--edge", default="START_1,M2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--ways", default="cold,warm", help="cold, warm or both")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/warm_start.json"))
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    edge = tuple(a.edge.split(","))
    ways = tuple(a.ways.split(","))
    row = run(a.target, a.layout, (edge[0], edge[1]), a.seed, a.timesteps, ways)
    path = Path(a.out)
    doc = json.loads(path.read_text()) if path.exists() else {"rows": []}
    doc["rows"].append(row)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
