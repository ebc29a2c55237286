"""Does a hop learn faster when it starts from the previous hop's network? Side by side on one
RouteRefine chain.

A chain's hops are the same kind of task -- a short line of sight to a box, observed relative to
its target point -- so the policy that reached hop k's box may be most of the way to hop k+1's.
Each arm learns the same candidate's chain (``explore_refine`` from 50 start states drawn in the
source's rooms, hop horizons on) with the run's settings (sampled actions, centre shaping,
unstick 5/5, a hop stops at 0.998 confirmed by ``--confirm`` rollouts, 80k timesteps per hop
at most) and only the start of training changed: ``cold`` (PPO's own initialisation),
``warm`` (the previous hop's network, its action noise reset, where it already reaches the hop's
target in half its check rollouts: ``LearnConfig.warm_gate``), ``warm_always`` (the previous
hop's network, whatever it reaches), ``warm_noise`` (the same, its noise kept). Reported per
arm: each hop's estimate and timesteps, what the offered network reached before training
(``zero_shot``), the product, the measured end to end success (``--n`` rollouts), timesteps
and seconds, with the load average.

Run: ``python benchmarks/warm_hops.py [--edge M1,M3] [--room 5,1] [--seeds 0,1]
[--arms cold,warm,warm_always,warm_noise]``. Results: ``benchmarks/results/warm_hops.json``
(rows appended).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.route_chain import chain_config, chain_graph, explored_candidate  # noqa: E402


@contextmanager
def watched(keep_noise: bool, zero_shot: dict[Any, float]) -> Iterator[None]:
    """Record what each offered network reached before training (``zero_shot``, by edge);
    with ``keep_noise``, ``warm_params`` keeps the previous hop's action noise."""
    import refine.learn.session as session
    from refine.learn.trainer import EdgeTrainer

    plain, try_warm = session.warm_params, EdgeTrainer._try_warm

    def recorded(self: Any, init: Any) -> None:
        try_warm(self, init)
        zero_shot[self.job.edge] = float(self.warm_p)

    if keep_noise:
        session.warm_params = lambda pol: plain(pol, reset_noise=False)  # type: ignore[assignment]
    EdgeTrainer._try_warm = recorded  # type: ignore[method-assign]
    try:
        yield
    finally:
        session.warm_params = plain  # type: ignore[assignment]
        EdgeTrainer._try_warm = try_warm  # type: ignore[method-assign]


def arm(cand: Any, edge: Any, src: Any, f: Any, seed: int, name: str, a: Any) -> dict[str, Any]:
    from refine.horizons import candidate_horizons
    from refine.learn import Unstick, get_learner

    hz = candidate_horizons(cand)
    conf = chain_config(80_000, seed).replace(
        unstick=Unstick(5, 5),
        stop_at=0.998,
        confirm=a.confirm,
        n_eval=a.n,
        n_path_eval=a.n,
        warm_start=name != "cold",
        warm_gate=0.5 if name == "warm" else 0.0,
    )
    sub = chain_graph(cand.graph, list(cand.route), edge, src)
    t0 = time.perf_counter()
    zero: dict[Any, float] = {}
    with watched(name == "warm_noise", zero):
        res = get_learner("dirl", conf).learn(sub, f, horizons=hz)
    return {
        "arm": name,
        "hops": [round(res.estimates.get(e, 0.0), 4) for e in cand.route],
        "hop_timesteps": [res.timesteps.get(e, 0) for e in cand.route],
        "zero_shot": [None if e not in zero else round(zero[e], 3) for e in cand.route],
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
    ap.add_argument("--arms", default="cold,warm,warm_always")
    ap.add_argument("--confirm", type=int, default=1000)
    ap.add_argument("--n", type=int, default=1000, help="rollouts per estimate and end to end")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/warm_hops.json")
    a = ap.parse_args()
    import torch

    from spectrl.atomic import atomic_write_text

    torch.set_num_threads(1)
    for seed in [int(s) for s in a.seeds.split(",")]:
        edge, src, f, cand = explored_candidate(a.edge, a.room, seed)
        row: dict[str, Any] = {"edge": list(edge), "rooms": a.room, "seed": seed}
        row["n_hops"] = len(cand.route)
        row["arms"] = [arm(cand, edge, src, f, seed, name, a) for name in a.arms.split(",")]
        print(json.dumps(row), flush=True)
        doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
        doc["rows"].append(row)
        atomic_write_text(a.out, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
