"""DiRL on DiRL's 9-rooms Spec 3: timesteps and wall-clock to >= 0.95 end-to-end success.

DiRL's Spec 3 is ``(achieve R02 or achieve R20); achieve R22`` -- in keyshor/dirl's
``9rooms_dirl.py`` it is ``spec5`` (its specs 3..7 are the paper's Specs 1..5), in
``envs.get_scenario("dirl9").specs`` the key ``spec3``. Only the route through R20 works: R02 has
no door towards R22, so DiRL must find that ``R02 -> R22`` fails and choose the other path.

Per seed: one DiRL run with early stopping per edge (train in chunks, stop at a check estimate of
0.98, after ``patience`` checks without improvement, or -- ``give_up`` -- after 49,152 timesteps
in which the target was never reached, which is what ends the dead end ``R02 -> R22``), 1000
rollouts per edge and 1000 end-to-end runs of the path policy. ``--learner lsts`` runs LSTS on
the same spec instead (-> ``lsts_rooms.json``). The previous defaults are
``--ppo fast16 --give-up 0 --no-keep-best``. Timesteps are PPO training samples; evaluation
rollout steps are reported separately. Seconds are wall-clock of ``learn`` (imports excluded,
reported apart).

Run: ``python benchmarks/dirl_rooms.py [--seeds 5] [--learner lsts]``
-> ``benchmarks/results/dirl_rooms.json`` (the load average is recorded per seed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--spec", default="spec3")
    ap.add_argument("--ppo", default="fast")
    ap.add_argument("--edge-timesteps", type=int, default=100_000)
    ap.add_argument(
        "--give-up",
        type=int,
        default=None,
        help="LearnConfig.give_up (default: LearnConfig's; 0: never give up early)",
    )
    ap.add_argument("--no-keep-best", action="store_true")
    ap.add_argument("--learner", choices=("dirl", "lsts"), default="dirl")
    ap.add_argument(
        "--out",
        default=None,
        help="default: benchmarks/results/dirl_rooms.json (lsts: lsts_rooms.json)",
    )
    args = ap.parse_args()
    t_import = time.perf_counter()
    import torch

    import envs
    from envs.scenarios import spec_for
    from refine.learn import LearnConfig, learn
    from spectrl.atomic import atomic_write_text

    import_seconds = time.perf_counter() - t_import
    torch.set_num_threads(1)
    graph = spec_for(f"dirl9:{args.spec}").compile()
    factory = envs.edge_env_factory("dirl9")
    config = LearnConfig(
        ppo=args.ppo, edge_timesteps=args.edge_timesteps, keep_best=not args.no_keep_best
    )
    if args.give_up is not None:
        config = config.replace(give_up=args.give_up or None)
    runs = []
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0]
        r = learn(graph, factory, args.learner, config, seed=seed)
        secs = time.perf_counter() - t0
        row = {
            "seed": seed,
            "seconds": secs,
            "timesteps": r.total_timesteps,
            "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "eval_steps": r.eval_steps,
            "best_path": r.best_path,
            "product": r.product,
            "product_ci": r.product_ci,
            "end_to_end": r.end_to_end_p,
            "end_to_end_ci": r.end_to_end_ci,
            "reached_0.95": r.end_to_end_p >= 0.95,
            "edges": {
                f"{u}->{v}": {
                    "p_hat": ro.p_hat,
                    "timesteps": r.timesteps[(u, v)],
                    "seconds": r.seconds[(u, v)],
                }
                for (u, v), ro in r.rollouts.items()
            },
        }
        runs.append(row)
        print(json.dumps(row), flush=True)

    def mean(k: str) -> float:
        return sum(float(x[k]) for x in runs) / len(runs)

    out = {
        "benchmark": "dirl_rooms",
        "learner": args.learner,
        "scenario": "dirl9",
        "spec": args.spec,
        "formula": envs.get_scenario("dirl9").specs[args.spec],
        "config": config.to_json(),
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
        },
        "import_seconds": import_seconds,
        "runs": runs,
        "all_reached_0.95": all(x["reached_0.95"] for x in runs),
        "mean_seconds": mean("seconds"),
        "mean_timesteps": mean("timesteps"),
        "mean_end_to_end": mean("end_to_end"),
        "reference": "keyshor/dirl (ARS): 0.41-0.55 M samples, 86-115 s on a similar machine",
    }
    name = "dirl_rooms.json" if args.learner == "dirl" else "lsts_rooms.json"
    out_path = Path(args.out) if args.out else Path(__file__).parent / "results" / name
    atomic_write_text(out_path, json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k not in ("runs", "config")}, indent=2))


if __name__ == "__main__":
    main()
