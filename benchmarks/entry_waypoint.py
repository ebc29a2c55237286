"""RouteRefine's entry waypoint on its own: one edge explored once, its waypoints placed once,
then the chain learned twice by DiRL, with and without the last waypoint where the route
enters the target (``β(e) ∩ β(u') ∩ box``, docs/DESIGN.md §7a). Without it the last hop aims
at the target region's centre, which for a region of four rooms is the wall between them.

Run: ``python benchmarks/entry_waypoint.py [--target random100] [--layout 0]
[--edge START_1,M2] [--seed 0] [--timesteps 80000]``. Results:
``benchmarks/results/entry_waypoint.json`` (one row per run, with the load average).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.route_chain import chain_config, learn_chain, placed  # noqa: E402


def run(target: str, layout: int, edge: tuple[str, str], seed: int, steps: int) -> dict[str, Any]:
    from refine.procedures import Candidate
    from refine.routing import route_refine_boxes

    at = placed(target, layout, edge, seed)
    g, f, entry = at["graph"], at["factory"], at["entry"]
    conf = chain_config(steps, seed)
    out: dict[str, Any] = {
        "target": target,
        "layout": layout,
        "edge": list(edge),
        "seed": seed,
        "timesteps_per_edge": steps,
        "centre_of_target": np.round(at["task"].target_point, 2).tolist(),
        "entry": np.round(entry[0], 2).tolist(),
    }
    for name, ent in (("with_entry", entry), ("without", None)):
        cand = route_refine_boxes(g, edge, at["boxes"], at["details"], ent)
        assert isinstance(cand, Candidate)
        out[name] = learn_chain(cand, edge, g.vertices[edge[0]], f, conf)
    out["load_average"] = [round(v, 2) for v in os.getloadavg()]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="random100")
    ap.add_argument("--layout", type=int, default=0)
    ap.add_argument("--edge", default="START_1,M2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/entry_waypoint.json"))
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    edge = tuple(a.edge.split(","))
    row = run(a.target, a.layout, (edge[0], edge[1]), a.seed, a.timesteps)
    path = Path(a.out)
    doc = json.loads(path.read_text()) if path.exists() else {"rows": []}
    doc["rows"].append(row)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
