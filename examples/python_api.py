"""AutoSpec from Python, on an environment defined right here: every entry point of the API.

    python examples/python_api.py                     # the CLI's default budgets (a minute or two)
    python examples/python_api.py --timesteps 2048 --n-eval 32 --out runs/api-demo

1. write a spec whose ``[env]`` table names a Gymnasium id, and load it (``refine.load_spec``);
2. run AutoSpec on it with the CLI's defaults, changed where we say (``refine.autospec``);
3. read the certified chain back, checked exactly (``refine.read_chain``);
4. load the run's path policy and act with it, one observation at a time (``predict``);
5. measure its end-to-end success again (``rollout``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import refine


class Glide(gym.Env[np.ndarray, np.ndarray]):
    """A puck on a 10 x 10 table: it observes (x, y, vx, vy) and pushes (ax, ay); friction
    halves its speed every step. It starts near (1, 1)."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(
            np.array([0, 0, -1, -1], np.float32), np.array([10, 10, 1, 1], np.float32)
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.s = np.zeros(4)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.s = np.array([*self.np_random.uniform(0.5, 1.5, 2), 0.0, 0.0])
        return self.s.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, np.float64), -1, 1)
        v = np.clip(0.5 * self.s[2:] + 0.5 * a, -1, 1)
        self.s = np.concatenate([np.clip(self.s[:2] + v, 0, 10), v])
        return self.s.astype(np.float32), 0.0, False, False, {}


gym.register("quickstart/Glide-v0", entry_point=Glide, max_episode_steps=40)

SPEC = """\
name = "glide"
dim = 2
coords = ["x", "y"]
initial = "START"
formula = "(achieve EAST or achieve NORTH); achieve GOAL"

[env]
id = "quickstart/Glide-v0"     # registered above; a package would go in modules = [...]
map = [0, 1]                   # the regions are over (x, y): observation[0], observation[1]
horizon = 40                   # steps per edge

[regions.START]
box = { lo = [0, 0], hi = [2, 2] }

[regions.EAST]
box = { lo = [7, 0], hi = [9, 2] }

[regions.NORTH]
box = { lo = [0, 7], hi = [2, 9] }

[regions.GOAL]
box = { lo = [7, 7], hi = [9, 9] }
"""


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=refine.RunConfig().timesteps)
    ap.add_argument("--n-eval", type=int, default=refine.RunConfig().n_eval)
    ap.add_argument("--out", type=Path, default=Path("runs/api-demo"))
    args = ap.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)

    # 1. a spec bound to its environment
    spec_file = args.out.parent / "glide.toml"
    spec_file.write_text(SPEC)
    spec = refine.load_spec(spec_file)
    print(f"spec {spec.name!r} on {spec.env}: {len(spec.compile().edges)} edges")

    # 2. AutoSpec with the CLI's defaults (refine.RunConfig), changed where we say
    config = refine.RunConfig(timesteps=args.timesteps, n_eval=args.n_eval, deterministic=True)
    run = refine.autospec(spec_file, config, out=args.out)
    lo, hi = run.end_to_end_ci
    print(f"run: {run.accepted} refinements; end-to-end {run.end_to_end:.3f} [{lo:.3f}, {hi:.3f}]")

    # 3. the certified chain, re-checked exactly and tied to its spec
    chain = refine.read_chain(args.out / "certified.json")
    assert chain.env is not None
    assert chain.env.map is not None
    print(f"chain: {chain.verdict}; env {chain.env.id} reads {chain.env.map.describe()}")

    if not run.summary["final"]["best_path"]:
        print("no path policy reaches GOAL at this budget; try more --timesteps")
        return {"run": run, "chain": chain}

    # 4. the path policy, acting on raw observations of a fresh environment
    policy = refine.load_policy(args.out)
    env = gym.make("quickstart/Glide-v0")
    obs, _ = env.reset(seed=7)
    policy.reset()
    steps = 0
    while not policy.done and steps < policy.horizon * len(policy.edges):
        obs, *_ = env.step(policy.predict(obs))
        steps += 1
    print(f"one episode along {' -> '.join(policy.path)}: completed {policy.completed} in {steps}")

    # 5. end-to-end success measured again (the run's own seed: the same number)
    again = policy.rollout()
    print(f"rollout: {again.p_hat:.3f} over {again.n} episodes (the run said {run.end_to_end:.3f})")
    return {"run": run, "chain": chain, "policy": policy, "rollout": again}


if __name__ == "__main__":
    main()
