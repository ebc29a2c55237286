"""A candidate is scored by its route alone: its learn call leaves out the edges outside its
scope that would cost work (``scope``), and only the accepted candidate has them estimated
(``LearnResult.completed_by``). The run is the run that learns every candidate's whole graph:
the same export, history, final result and accepted attempts; a rejected candidate may only
have trained less."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import refine.learn.dirl as dirl
import refine.learn.result as result
from refine.cli import main

ARGS = ["run", "or9", "--timesteps", "1000", "--n-eval", "16", "-p", "0.3", "--seed", "0"]


def _strip(x: Any) -> Any:
    """A summary without its wall-clock times."""
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if not k.endswith("seconds")}
    return [_strip(v) for v in x] if isinstance(x, list) else x


def _run(out: Path) -> tuple[str, Any]:
    """The run's certified export and its summary."""
    assert main([*ARGS, "--max-refinements", "3", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    summary.pop("export")  # names the run directory
    return (out / "certified.json").read_text(), _strip(summary)


def test_leaving_the_edges_past_a_candidate_out_changes_no_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    completed: list[list[Any]] = []
    real = result.LearnResult.completed_by

    def spy(self: result.LearnResult, rest: result.LearnResult) -> result.LearnResult:
        completed.append(sorted(self.deferred))
        return real(self, rest)

    monkeypatch.setattr(result.LearnResult, "completed_by", spy)
    scoped = _run(tmp_path / "scoped")
    assert completed and all(completed)  # an accepted candidate had edges left out
    monkeypatch.setattr(dirl, "_deferred", lambda *a: False)  # every edge estimated
    whole = _run(tmp_path / "whole")
    assert whole[0] == scoped[0]  # the certified export
    (a, s), (b, w) = (_books(scoped[1]), _books(whole[1]))
    assert a == b  # everything but the rejected candidates' timesteps
    assert all(x <= y for x, y in zip(s, w, strict=True))


def _books(summary: dict[str, Any]) -> tuple[dict[str, Any], list[int]]:
    """A summary without the rejected candidates' timesteps (and their total), and those."""
    tried = summary["refinements_tried"]
    rejected = [a.pop("timesteps") for a in tried if not a["accepted"]]
    summary.pop("timesteps_trained")
    return summary, rejected
