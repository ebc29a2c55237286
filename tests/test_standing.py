"""The README's tables from the results files: the newest run of each seed stands for it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import standing


def _row(target: str, seed: int, after: float | None, accepted: list[str], **kw: object) -> dict:
    final = {"measured": False, "note": "not measured: no path with positive estimates"}
    if after is not None:
        final = {
            "measured": True,
            "product": after,
            "end_to_end": after,
            "end_to_end_ci": [after - 0.01, after + 0.01],
        }
    extra = {"seconds_to": kw.pop("seconds_to")} if "seconds_to" in kw else {}
    return {
        **extra,
        "target": target,
        "config": {"seed": seed, "timesteps": 40000, **kw},
        "initial": {"measured": False},
        "final": final,
        "accepted": accepted,
        "timesteps": 123456,
        "seconds": 10.0 * (seed + 1),
        "intended": "or_refine",
    }


def test_standing_takes_the_newest_row_per_seed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rows = [
        _row("or9", 0, 0.5, ["route_refine"]),
        _row("or9", 1, None, []),
        _row("or9", 0, 0.9, ["or_refine"], seconds_to={"0.6": 4.0, "0.8": 9.5}),
    ]  # seed 0 again, newer code (with its times to each level)
    doc = {"experiment": "nine", "rows": rows}
    (tmp_path / "experiments_nine.json").write_text(json.dumps(doc))
    base = {"experiment": "nine_baseline", "rows": [_row("or9", 2, 0.1, [])]}
    (tmp_path / "experiments_nine_baseline.json").write_text(json.dumps(base))
    other = {"experiment": "nine", "rows": [_row("or9", 0, 0.2, [])]}  # named as another
    (tmp_path / "experiments_nine_route.json").write_text(json.dumps(other))
    monkeypatch.setattr(standing, "RESULTS", tmp_path)
    table = standing.standing().splitlines()
    assert len(table) == 3  # header, rule, or9 (the baseline file is another experiment)
    assert (
        "| or9 | seed 0, seed 1 | 0.900, not measured | 0.450 (0.000) | or_refine: 1/2 |"
        in table[2]
    )
    assert "| 4 (of 1) / 10 (of 1) |" in table[2]  # seed 1's row predates the times
    assert standing.PAPER["or9"] in table[2] and standing.GOAL["or9"] in table[2]
    history = standing.history().splitlines()
    assert len(history) == 2 + 5  # every row, oldest first
    assert "not measured → 0.500 [0.490, 0.510]" in history[2] and "0.12 M" in history[2]


def test_benchmark_run_directories_are_named_by_the_run_and_never_reused(tmp_path: Path) -> None:
    import experiments

    from refine.config import RunConfig

    cfg = RunConfig(seed=3, layout=4, timesteps=80_000)
    first = experiments._run_dir(tmp_path, "random100", cfg, set())
    assert first.name == "random100-layout4-80k-seed3"
    first.mkdir()  # an earlier run's directory (a collected, stopped run) is kept
    again = experiments._run_dir(tmp_path, "random100", cfg, set())
    assert again.name == "random100-layout4-80k-seed3.2"
    third = experiments._run_dir(tmp_path, "random100", cfg, {again})
    assert third.name == "random100-layout4-80k-seed3.3"
    dirl = RunConfig(seed=0, edge_horizon=21)
    assert experiments._run_dir(tmp_path, "x/dirl_9rooms_spec4.toml", dirl, set()).name == (
        "dirl_9rooms_spec4-40k-h21-seed0"
    )
    mean = RunConfig(seed=0, edge_horizon=21, deterministic=True)
    assert experiments._run_dir(tmp_path, "dirl_9rooms_spec4.toml", mean, set()).name == (
        "dirl_9rooms_spec4-40k-h21-det-seed0"
    )


def test_a_run_at_another_horizon_stands_apart(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = "envs/specs/dirl_9rooms_spec4.toml"
    rows = [
        _row(spec, 0, 0.97, []),
        _row(spec, 0, 0.77, [], edge_horizon=21),
        _row(spec, 0, 1.0, [], edge_horizon=21, deterministic=True),
    ]
    (tmp_path / "experiments_dirl.json").write_text(
        json.dumps({"experiment": "dirl", "rows": rows})
    )
    monkeypatch.setattr(standing, "RESULTS", tmp_path)
    table = standing.standing().splitlines()[2:]
    assert [line.split(" | ")[0:3] for line in table] == [
        ["| dirl_9rooms_spec4", "seed 0", "0.970"],
        ["| dirl_9rooms_spec4, 21 steps per edge", "seed 0", "0.770"],
        ["| dirl_9rooms_spec4, 21 steps per edge, mean actions", "seed 0", "1.000"],
    ]
    assert all(standing.GOAL["dirl_9rooms_spec4"] in line for line in table)


def test_the_dirl_sweep_runs_the_horizons_it_is_given() -> None:
    import experiments

    args = experiments.parser().parse_args(["dirl", "--seeds", "1-2", "--horizons", "21"])
    runs = experiments.plan(args)
    assert len(runs) == 4 * 2
    assert {over["edge_horizon"] for _, over, _ in runs} == {21}
    assert {over["seed"] for _, over, _ in runs} == {1, 2}
    assert not any("deterministic" in over for _, over, _ in runs)
    det = experiments.parser().parse_args(["dirl", "--horizons", "21", "--deterministic"])
    assert {over["deterministic"] for _, over, _ in experiments.plan(det)} == {True}


def test_a_row_records_when_the_run_first_reached_each_level() -> None:
    import experiments

    history = [
        {"end_to_end": None, "seconds": 5.0},  # no path yet
        {"end_to_end": 0.7, "seconds": 20.0},
        {"end_to_end": 0.65, "seconds": 30.0},  # a lower point does not move the first time
        {"end_to_end": 0.85, "seconds": 40.0},
    ]
    assert experiments.reached(history) == {"0.6": 20.0, "0.8": 40.0, "0.9": None}
    older = [{"end_to_end": 0.95}]  # a history from before the points had their seconds
    assert experiments.reached(older) == {}
