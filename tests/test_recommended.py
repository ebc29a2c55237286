"""A scenario's recommended options: the CLI and the benchmarks start a run from them, a flag
given on the command line wins, the run log says which were used."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import refine.app
from refine.cli import main
from refine.config import RECOMMENDED, RunConfig, recommended


def test_a_new_cli_run_starts_from_the_scenarios_recommended_options(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[RunConfig] = []
    monkeypatch.setattr(refine.app, "run_target", lambda t, c, *a, **k: seen.append(c))
    argv = ["run", "random100", "--seed", "3", "--branches", "2", "--quiet", "--out"]
    assert main([*argv, str(tmp_path / "a")]) == 0
    cfg = seen[-1]
    rec = RECOMMENDED["random100"]
    assert cfg.branches == 2 and cfg.seed == 3  # given on the command line
    assert all(getattr(cfg, k) == v for k, v in rec.items() if k != "branches")
    # a scenario without recommendations, and a spec file, get RunConfig's defaults
    assert main(["run", "reach9", "--quiet", "--out", str(tmp_path / "b")]) == 0
    assert seen[-1] == RunConfig()
    assert recommended("envs/specs/reach9.toml") == {} and recommended(None) == {}
    assert recommended("hundred") == RECOMMENDED["random100"]  # both large worlds


def test_the_run_log_says_where_a_run_departs_from_them() -> None:
    rec: dict[str, Any] = RECOMMENDED["random100"]
    note = RunConfig.for_target("random100").recommended_note("random100")
    assert note.startswith("options recommended for random100: --timesteps 80000")
    assert note.endswith("(this run uses them)")
    note = RunConfig.for_target("random100", timesteps=1000).recommended_note("random100")
    assert note.endswith("(this run has --timesteps 1000)")
    # an option the recommendation leaves out is named where it is not the default
    note = RunConfig.for_target("random100", seed=3, route_first=0.5).recommended_note("random100")
    assert note.endswith("(this run has --route-first 0.5)")
    assert RunConfig().recommended_note("reach9") == ""
    assert RunConfig.for_target("random100").max_refinements == rec["max_refinements"]
