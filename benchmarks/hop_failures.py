"""What the failing runs of a learned RouteRefine chain do, and whether the way its hops are run
changes that: one chain of hundred learned as in ``route_chain.py`` (sampled actions, confirmed
stops), then every hop rolled out 1000 times from the same start states with its sampled
actions, its deterministic actions, and sampled actions with the toolkit's unstick controller
(``refine.learn.Unstick``: random actions for ``r`` steps once the state has not moved for
``k`` steps). For each: the success,
how many failures left the safe set or timed out, and for the failures their end state and
closest approach to the hop's target.

Run: ``python benchmarks/hop_failures.py [--seed S] [--edge M3,M4] [--room 4,4]``. Results:
``benchmarks/results/hop_failures.json`` (one row per run, with the load average).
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
sys.path.insert(0, str(ROOT / "benchmarks"))

#: (k, r) of the unstick controller; (0, 0) is the policy alone
UNSTICK = ((2, 4), (3, 8), (5, 5))


def describe(ro: Any, task: Any) -> dict[str, Any]:
    fail = np.flatnonzero(~ro.success)
    ends = [ro.trajectories[j] for j in fail]
    return {
        "success": round(ro.p_hat, 3),
        "left_safe": int(ro.left_safe.sum()),
        "timeouts": int(len(fail) - ro.left_safe[fail].sum()),
        "fail_closest": [round(float(task.distance(z).min()), 2) for z in ends[:10]],
        "fail_end": [np.round(z[-1], 2).tolist() for z in ends[:10]],
        "fail_still_last100": [len(np.unique(np.round(z[-100:], 3), axis=0)) for z in ends[:10]],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edge", default="M3,M4")
    ap.add_argument("--room", default="4,4")
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/hop_failures.json")
    a = ap.parse_args()
    import route_chain

    from refine.learn import Unstick
    from refine.learn.rollouts import run_edge
    from refine.learn.task import EdgeTask

    seen: dict[str, Any] = {}
    edge = (a.edge.split(",")[0], a.edge.split(",")[1])
    room = (int(a.room.split(",")[0]), int(a.room.split(",")[1]))
    opts = {"deterministic": False, "stop_at": 0.99, "confirm": 300}
    chain = route_chain.run(edge, [room], a.seed, a.timesteps, learn_options=opts, keep=seen)
    g, f, res = seen["graph"], seen["factory"], seen["result"]
    hops = []
    for h in chain["hops"]:
        e = (h[0], h[1])
        ro, task = res.rollouts[e], EdgeTask.from_graph(g, e, f.bounds, shaping="region")
        starts = ro.starts[np.random.default_rng(7).integers(len(ro.starts), size=1000)]
        row: dict[str, Any] = {"hop": list(e), "estimate": h[2], "horizon": ro.horizon}
        for name, det, un in [("sampled", False, (0, 0)), ("deterministic", True, (0, 0))] + [
            (f"unstick{k},{r}", False, (k, r)) for k, r in UNSTICK
        ]:
            rule = None if un == (0, 0) else Unstick(*un)
            args = (e, task.target, task.safe, task.target_point, starts, ro.horizon, 11, det)
            row[name] = describe(run_edge(f, res.policies[e], *args, unstick=rule), task)
        print(
            json.dumps(
                {
                    k: row[k] if k in ("hop", "estimate") else row[k]["success"]
                    for k in row
                    if k != "horizon"
                }
            ),
            flush=True,
        )
        hops.append(row)
    doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
    doc["about"] = __doc__.split("\n\n")[0]
    doc["rows"].append(
        {
            "edge": list(edge),
            "room": list(room),
            "seed": a.seed,
            "learn_options": opts,
            "chain_end_to_end": chain["end_to_end"],
            "hops": hops,
            "load_average": [round(v, 2) for v in os.getloadavg()],
        }
    )
    from spectrl.atomic import atomic_write_text

    atomic_write_text(a.out, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
