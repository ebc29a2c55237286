"""The paper's experiments run from one command each; here at tiny budgets, on a randomized
100-rooms layout that no benchmark uses, so nothing is tuned to the benchmark's layouts."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import experiments
import time_to

pytestmark = pytest.mark.slow


def test_nine_rooms_quick(tmp_path: Path) -> None:
    out = tmp_path / "nine.json"
    argv = ["nine", "--quick", "--seeds", "0", "--only", "reach9", "--out", str(out)]
    assert experiments.main([*argv, "--runs", str(tmp_path / "runs")]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["target"] == "reach9" and row["config"]["timesteps"] == 4096
    for when in ("initial", "final"):
        est = row[when]
        assert est["measured"] is False or 0.0 <= est["end_to_end"] <= 1.0
    assert out.with_suffix(".png").exists()
    # two seeds on two worker processes: rows as they finish, seed 0 the same as run here
    par = tmp_path / "nine2.json"
    argv = ["nine", "--quick", "--seeds", "0-1", "--only", "reach9", "--out", str(par)]
    assert experiments.main([*argv, "--runs", str(tmp_path / "r2"), "--workers", "2"]) == 0
    rows = {r["config"]["seed"]: r for r in json.loads(par.read_text())["rows"]}
    assert sorted(rows) == [0, 1]
    for key in ("initial", "final", "accepted", "timesteps"):
        assert rows[0][key] == row[key], key


def test_random100_quick_on_an_unseen_layout(tmp_path: Path) -> None:
    out = tmp_path / "r100.json"
    argv = ["random100", "--quick", "--seeds", "0", "--layouts", "917", "--out", str(out)]
    assert experiments.main([*argv, "--runs", str(tmp_path / "runs")]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["layout"] == 917 and row["config"]["layout"] == 917
    # no path is reported as not measured, never as 0.000 [0.000, 1.000]
    for when in ("initial", "final"):
        est = row[when]
        assert est["measured"] or "not measured" in est["note"]


def test_branch_chain_quick(tmp_path: Path) -> None:
    """The branched-chain benchmark end to end at a test size: two groups, both chains and
    the single chain learned, every number in range."""
    import branch_chain

    out = tmp_path / "branch.json"
    branch_chain.main(["--quick", "--single", "--workers", "2", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["same_as_serial"], "streamed onto workers, the chains learn what they learn here"
    assert row["target"] == "quick" and row["edge"] == ["S", "T"] and len(row["groups"]) == 2
    ((key, shares),) = row["branched"]["shares"].items()
    assert key.startswith("S>") and len(shares) == 2
    for way in ("branched", "single"):
        res = row[way]
        assert 0.0 <= res["product"] <= 1.0 and res["timesteps"] > 0
        assert res["hops"][-1][1] == "T"


def test_time_to_races_two_arms_and_stops_each_at_the_bar(tmp_path: Path) -> None:
    log = tmp_path / "refinement.log"
    log.write_text(
        "2026-12-24 08:00:00   edge A -> B: trained 8192 timesteps in 1.0 s; estimate 0.5\n"
        "2026-12-24 08:00:05 [initial] best path A -> B; end-to-end success 0.512 [0.4, 0.6]\n"
        "2026-12-24 08:00:07   edge B -> C: trained 1024 timesteps in 1.0 s; estimate 0.9\n"
        "2026-12-24 08:00:09 [after step 1] best path A -> B -> C; end-to-end success 0.840\n"
    )
    assert time_to.reached(log, 0.5)[:3] == (0, 0.512, 8192)  # type: ignore[index]
    assert time_to.reached(log, 0.8)[:3] == (1, 0.84, 9216)  # type: ignore[index]
    assert time_to.reached(log, 0.9) is None
    out = tmp_path / "time_to.json"
    tiny = "--timesteps 1000 --n-eval 16 -p 0.3 --max-refinements 1"  # 0.125 at [initial]
    argv = ["reach9", "--until", "0.1", "--runs", str(tmp_path / "runs"), "--out", str(out)]
    assert time_to.main([*argv, "--arm", f"a={tiny}", "--arm", f"b={tiny} --hop-keep 0.9"]) == 0
    rows = {r["arm"]: r for r in json.loads(out.read_text())["rows"]}
    assert sorted(rows) == ["a", "b"] and rows["b"]["flags"].endswith("--hop-keep 0.9")
    for name, r in rows.items():  # each run ends by itself, at the bar or its own end
        summary = json.loads((tmp_path / "runs" / f"{name}-seed0" / "summary.json").read_text())
        assert r["returncode"] == 0
        assert (r["seconds"] is not None) == ("reached --until 0.1" in summary["stop_reason"])
        assert r["seconds"] is None or r["success"] >= 0.1
    assert any(r["seconds"] is not None for r in rows.values())
    assert {r["placement"] for r in rows.values()} == {"side by side"}
    assert all(len(r["probe_ms"]) == 2 and min(r["probe_ms"]) > 0 for r in rows.values())
    alone = ["--runs", str(tmp_path / "alone"), "--out", str(tmp_path / "alone.json"), "--alone"]
    assert time_to.main([*argv[:3], *alone, "--arm", f"a={tiny}"]) == 0
    (row,) = json.loads((tmp_path / "alone.json").read_text())["rows"]
    run = json.loads((tmp_path / "alone" / "a-seed0" / "run.json").read_text())
    assert row["placement"] == "alone, a worker per core" and run["options"]["workers"] == 0
    with pytest.raises(SystemExit, match="exists"):
        time_to.main([*argv, "--arm", f"a={tiny}"])
    with pytest.raises(SystemExit):  # argparse: an arm without flags, two arms of one name
        time_to.main([*argv, "--arm", "a"])
    with pytest.raises(SystemExit):
        time_to.main([*argv, "--arm", f"c={tiny}", "--arm", f"c={tiny}"])
    with pytest.raises(SystemExit):  # the bar is time_to's: in (0, 1], not an arm's flag
        time_to.main([*argv, "--arm", f"d={tiny} --until 0.5"])
    with pytest.raises(SystemExit):
        time_to.main([*argv[:1], "--until", "0", "--arm", f"e={tiny}"])
    t = time_to.reached(log, 0.8)
    assert t is not None and t[3] - time_to.reached(log, 0.5)[3] == 4.0  # type: ignore[index]
