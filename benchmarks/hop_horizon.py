"""Hop horizons side by side: one RouteRefine candidate of hundred, its chain learned by DiRL
with each hop's own horizon (:mod:`refine.horizons`) and with the environment's (1000 steps).

The candidate is what ``explore_refine`` gives the edge (from 50 start states drawn in the
source's rooms), so both arms train the same hops; each arm's chain is learned alone at the
run's defaults (sampled actions, a stop at 0.99 confirmed by 300 rollouts, centre shaping, 300
rollouts per estimate and end to end, unstick 5/5). Reported per arm: every hop's estimate and
timesteps, the chain's product and end-to-end success, timesteps and seconds, with the load.

Run: ``python benchmarks/hop_horizon.py [--edge M1,M3] [--room 5,1] [--seeds 0,1]``.
Results: ``benchmarks/results/hop_horizon.json`` (rows appended).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.route_chain import chain_config, chain_graph, explored_candidate  # noqa: E402


def arm(cand: Any, edge: Any, src: Any, f: Any, seed: int, capped: bool) -> dict[str, Any]:
    from refine.horizons import candidate_horizons
    from refine.learn import Unstick, get_learner

    hz = candidate_horizons(cand) if capped else {}
    conf = chain_config(80_000, seed).replace(unstick=Unstick(5, 5))
    sub = chain_graph(cand.graph, list(cand.route), edge, src)
    t0 = time.perf_counter()
    res = get_learner("dirl", conf).learn(sub, f, horizons=hz)
    return {
        "hop_horizons": capped,
        "horizons": [hz.get(e, f.horizon) for e in cand.route],
        "hops": [round(res.estimates.get(e, 0.0), 3) for e in cand.route],
        "hop_timesteps": [res.timesteps.get(e, 0) for e in cand.route],
        "product": round(res.product, 3),
        "end_to_end": None if res.end_to_end is None else round(res.end_to_end.p_hat, 3),
        "timesteps": res.total_timesteps,
        "seconds": round(time.perf_counter() - t0, 1),
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--edge", default="M1,M3")
    ap.add_argument("--room", default="5,1")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/hop_horizon.json")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
    for seed in [int(s) for s in a.seeds.split(",")]:
        edge, src, f, cand = explored_candidate(a.edge, a.room, seed)
        row = {"edge": list(edge), "rooms": a.room, "seed": seed, "hops": len(cand.route)}
        row["arms"] = [arm(cand, edge, src, f, seed, capped) for capped in (False, True)]
        print(json.dumps(row), flush=True)
        doc["rows"].append(row)
        a.out.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
