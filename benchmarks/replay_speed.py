"""Third-party env speed: the batched edge envs on PointMaze against the one-env-at-a-time
``GymReplayVecEnv`` this branch started from (commit f747280, loaded from git history).

Run: ``python benchmarks/replay_speed.py [--quick]`` -> ``benchmarks/results/replay_speed.json``
(needs ``pip install -e ".[robotics]"``). For each implementation, on the tutorial's maze
(``examples/pointmaze/pointmaze.toml``):

* ``make_s``: seconds to make a vec env of ``n`` copies and reset it (the old env makes its
  copies on every ``make``; the pool makes them once, so the second ``make`` is measured too);
* ``step``: steps/s of ``n`` envs under random actions (PPO's rollouts: 32 envs);
* ``edge_start``: steps/s of an edge past the source, whose every episode starts by replaying a
  40-step prefix (replay) or by restoring a state (``set_state``: the fast path), counting the
  edge's own steps only -- what PPO gets;
* ``dirl_two_edges``: DiRL on START -> TOP -> CORNER (training, checks, final estimates and the
  end-to-end evaluation), wall seconds and environment steps per second.

The machine's load averages before and after are recorded: the machine is shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from envs.edge import PrefixEdge  # noqa: E402
from envs.thirdparty import factory_for  # noqa: E402
from spectrl.regions import Region  # noqa: E402
from spectrl.specfile import load_spec  # noqa: E402

SPEC = ROOT / "examples" / "pointmaze" / "pointmaze.toml"
BASELINE = "f747280"


def old_module() -> Any:
    """``envs/gym_replay.py`` as it was at the baseline commit."""
    from benchmarks.oldcode import module_at

    return module_at(BASELINE, "envs/gym_replay.py", "old_gym_replay")


class Push:
    """A prefix policy: push right (the maze's top corridor), whatever it sees."""

    def act(self, obs: Any, deterministic: bool = True) -> Any:
        return np.tile(np.array([1.0, 0.0], np.float32), (len(obs), 1))


def factories(workers: tuple[int, ...]) -> dict[str, Any]:
    import gymnasium as gym

    spec = load_spec(SPEC)
    table = spec.env_table
    assert table is not None
    out: dict[str, Any] = {}
    old = old_module()
    kwargs = table.make_kwargs()

    def make_flat() -> Any:
        return gym.wrappers.FlattenObservation(gym.make(table.id, **kwargs))

    # flattened Dict keys are sorted: achieved_goal (x, y) comes first
    out["old: GymReplayVecEnv, one env at a time"] = old.GymReplayFactory(
        make_flat, lambda o: np.asarray(o[:2], np.float64), 2, 200, None
    )
    for w in workers:
        replay = dataclasses.replace(table, set_state=None, workers=w)
        out[f"new: pool, replay, workers={w}"] = factory_for(spec, replay)[0]
    out["new: pool, set_state (fast path), workers=0"] = factory_for(spec, table)[0]
    return out


def bench_make(f: Any, n: int) -> dict[str, float]:
    out = {}
    for label in ("first", "again"):
        t = time.perf_counter()
        v = f.make(
            n, task=None, starts=np.zeros((n, 2)), target=np.zeros(2), seed=0, max_episode_steps=500
        )
        v.reset()
        out[label] = round(time.perf_counter() - t, 3)
        v.close()
    return out


def bench_step(f: Any, n: int, steps: int) -> float:
    v = f.make(
        n, task=None, starts=np.zeros((n, 2)), target=np.zeros(2), seed=0, max_episode_steps=10**6
    )
    v.reset()
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    t = time.perf_counter()
    for a in acts:
        v.step(a)
    rate = n * steps / (time.perf_counter() - t)
    v.close()
    return round(rate, 1)


def bench_edge_start(f: Any, n: int, steps: int, episode: int = 20) -> float:
    """Steps/s of an edge out of TOP-corridor states: episodes of ``episode`` steps, each
    started by a 40-step prefix (replay) or a restored state (fast path)."""
    starts: Any
    if getattr(f, "replays", True):
        far = Region.box([-1.0, -10], [10, 10])  # reached after ~40 steps of pushing right
        starts = (
            PrefixEdge(
                ("START", "TOP"), Push(), far, Region.universe(2), np.array([2.0, 1.0]), 200
            ),
        )
    else:
        starts = np.tile([[-0.9, 1.0]], (n, 1))
    v = f.make(n, task=None, starts=starts, target=np.zeros(2), seed=0, max_episode_steps=episode)
    v.reset()
    acts = np.random.default_rng(1).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    t = time.perf_counter()
    for a in acts:
        v.step(a)
    rate = n * steps / (time.perf_counter() - t)
    v.close()
    return round(rate, 1)


LEARN_SPEC = """name = "corner"
dim = 2
initial = "START"
formula = "achieve TOP; achieve CORNER"
[regions.START]
box = { lo = [-2.5, 0.5], hi = [-1.5, 1.5] }
[regions.TOP]
box = { lo = [1.5, 0.5], hi = [2.5, 1.5] }
[regions.CORNER]
box = { lo = [1.5, -1.5], hi = [2.5, -0.5] }
"""


def bench_learn(f: Any, timesteps: int) -> dict[str, Any]:
    """DiRL on START -> TOP -> CORNER (the second edge starts past the source: a replayed
    prefix or a restored state): wall seconds and environment steps per second, training and
    evaluation together."""
    from refine.learn import LearnConfig, learn
    from spectrl.specfile import loads_spec

    graph = loads_spec(LEARN_SPEC).compile()
    cfg = LearnConfig(
        edge_timesteps=timesteps,
        eval_every=timesteps // 2,
        n_check=32,
        n_eval=32,
        n_path_eval=32,
        stop_at=None,
        patience=None,
        seed=0,
    )
    t = time.perf_counter()
    res = learn(graph, f, "dirl", cfg)
    seconds = time.perf_counter() - t
    steps = sum(res.timesteps.values()) + res.eval_steps
    return {
        "seconds": round(seconds, 1),
        "env_steps": int(steps),
        "steps_per_s": round(steps / seconds, 1),
        "edges": {f"{a}->{b}": ro.p_hat for (a, b), ro in res.rollouts.items()},
        "end_to_end": res.end_to_end_p,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke test)")
    ap.add_argument("--workers", type=int, nargs="*", default=[0, 2])
    ap.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "replay_speed.json"
    )
    args = ap.parse_args()
    steps = 20 if args.quick else 200
    load0 = os.getloadavg()
    results: dict[str, Any] = {}
    for name, f in factories(tuple(args.workers)).items():
        t0 = time.perf_counter()
        r = {
            "make_s (32 copies)": bench_make(f, 32),
            "step_steps_per_s (32 envs)": bench_step(f, 32, steps),
            "edge_start_steps_per_s (32 envs, 20-step episodes)": bench_edge_start(f, 32, steps),
            "dirl_two_edges": bench_learn(f, 2048 if args.quick else 16384),
        }
        r["seconds"] = round(time.perf_counter() - t0, 1)
        f.close()
        results[name] = r
        print(name, json.dumps(r), flush=True)
    doc = {
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "loadavg_before": [round(x, 2) for x in load0],
            "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        },
        "env": "PointMaze_UMaze-v3 with the tutorial's maze (examples/pointmaze/pointmaze.toml)",
        "baseline": f"envs/gym_replay.py at {BASELINE}",
        "steps_per_measure": steps,
        "results": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
