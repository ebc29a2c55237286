"""How sure must a hop be before it stops training? Side by side on one RouteRefine chain.

A chain of n hops replaces one edge, and the route is accepted when the product of its hops
reaches p; a hop stopped at 0.99 leaves a 20-hop chain near 0.99^20 = 0.82 when its hops sit
just above the stop. Each arm learns the same candidate's chain (``explore_refine`` from 50
start states drawn in the source's rooms, hop horizons on) with the run's defaults (sampled
actions, centre shaping, unstick 5/5, 80k timesteps per hop at most) and only the stop rule
changed: ``stop_at`` (a check at it, confirmed by ``--confirm`` more rollouts pooled with the
check's). Reported per arm: each hop's estimate and timesteps, the product, the measured end
to end success (``--n`` rollouts), timesteps and seconds, with the load average.

Run: ``python benchmarks/hop_stop.py [--edge M1,M3] [--room 5,1] [--seeds 0,1]
[--stops 0.99,0.998]``. Results: ``benchmarks/results/hop_stop.json`` (rows appended).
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


def arm(cand: Any, edge: Any, src: Any, f: Any, seed: int, stop: float, a: Any) -> dict[str, Any]:
    from refine.horizons import candidate_horizons
    from refine.learn import Unstick, get_learner

    hz = candidate_horizons(cand)
    conf = chain_config(80_000, seed).replace(
        unstick=Unstick(5, 5), stop_at=stop, confirm=a.confirm, n_eval=a.n, n_path_eval=a.n
    )
    sub = chain_graph(cand.graph, list(cand.route), edge, src)
    t0 = time.perf_counter()
    res = get_learner("dirl", conf).learn(sub, f, horizons=hz)
    return {
        "stop_at": stop,
        "confirm": a.confirm,
        "hops": [round(res.estimates.get(e, 0.0), 4) for e in cand.route],
        "hop_timesteps": [res.timesteps.get(e, 0) for e in cand.route],
        "product": round(res.product, 4),
        "end_to_end": None if res.end_to_end is None else round(res.end_to_end.p_hat, 4),
        "end_to_end_n": 0 if res.end_to_end is None else res.end_to_end.n,
        "timesteps": res.total_timesteps,
        "seconds": round(time.perf_counter() - t0, 1),
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--edge", default="M1,M3")
    ap.add_argument("--room", default="5,1")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--stops", default="0.99,0.998")
    ap.add_argument("--confirm", type=int, default=1000)
    ap.add_argument("--n", type=int, default=1000, help="rollouts per estimate and end to end")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/hop_stop.json")
    a = ap.parse_args()
    import torch

    from spectrl.atomic import atomic_write_text

    torch.set_num_threads(1)
    doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
    for seed in [int(s) for s in a.seeds.split(",")]:
        edge, src, f, cand = explored_candidate(a.edge, a.room, seed)
        row: dict[str, Any] = {"edge": list(edge), "rooms": a.room, "seed": seed}
        row["n_hops"] = len(cand.route)
        row["arms"] = [arm(cand, edge, src, f, seed, float(s), a) for s in a.stops.split(",")]
        print(json.dumps(row), flush=True)
        doc["rows"].append(row)
        atomic_write_text(a.out, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
