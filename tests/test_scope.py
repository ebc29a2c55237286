"""A candidate is scored by its route alone: its learn call leaves out the reused edges past the
route whose starts changed (``scope``), and only the accepted candidate has them estimated
(``LearnResult.completed_by``). The run is the run that estimates every candidate's edges."""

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
    assert _run(tmp_path / "whole") == scoped
