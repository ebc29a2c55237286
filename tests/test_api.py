"""The Python API a user finds in ``refine``: the examples script end to end (tiny budgets), a
loaded path policy reproducing the run's end-to-end success, chains read only when certified."""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest

import refine
from spectrl.errors import AutoSpecError

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_exports_the_entry_points_lazily() -> None:
    for name in refine.__all__:
        assert getattr(refine, name) is not None, name
    code = "import sys, refine; refine.RunConfig(); print('numpy' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip() == "False"  # --verify stays standard-library only
    with pytest.raises(AttributeError):
        _ = refine.no_such_name  # type: ignore[attr-defined]


def _rollout_builds_the_runs_layout(policy: refine.PathPolicy) -> None:
    """A run in another layout than its seed (``--layout``, random100) is rolled out in that
    layout: the world is built from the run's layout, not from its seed."""
    import refine.app

    asked: list[int] = []

    def resolve(target: str, seed: int = 0) -> Any:
        asked.append(seed)
        raise RuntimeError("stop here")

    config = {**policy.config, "seed": 3, "layout": 917}
    moved = refine.PathPolicy(
        policy.graph, policy.path, policy.policies, policy.spec, policy.target, config
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(refine.app, "resolve", resolve)
        with pytest.raises(RuntimeError, match="stop here"):
            moved.rollout(4)
    assert asked == [917]


def test_the_api_example_runs_and_the_loaded_policy_reproduces_the_run(tmp_path: Path) -> None:
    gym.registry.pop("quickstart/Glide-v0", None)  # the example registers it each run
    example = runpy.run_path(str(ROOT / "examples" / "python_api.py"), run_name="example")
    out = tmp_path / "run"
    res = example["main"](["--timesteps", "2048", "--n-eval", "24", "--out", str(out)])
    run, chain, policy, again = res["run"], res["chain"], res["policy"], res["rollout"]
    assert "the chain starts from the recorded specification" in chain.verdict
    assert chain.config == refine.RunConfig(timesteps=2048, n_eval=24, deterministic=True)
    assert chain.env.id == "quickstart/Glide-v0" and chain.final == chain.graphs[-1]
    lo, hi = run.end_to_end_ci
    assert again.n == 24 and lo <= again.p_hat <= hi
    assert again.p_hat == run.end_to_end  # deterministic actions, the run's own seed
    fresh = policy.rollout(24, seed=12345)
    assert fresh.n == 24 and all(t.shape[1] == 2 for t in fresh.trajectories)
    _rollout_builds_the_runs_layout(policy)
    # a changed export is not read
    doc = json.loads((out / "certified.json").read_text())
    doc["rows"][0][-1] = "12345"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(AutoSpecError, match=r"bad\.json"):
        refine.read_chain(bad)
