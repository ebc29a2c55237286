"""The run log never prints a number it did not measure: without a path there is no
end-to-end success, so it says "not measured", not 0.000 [0.000, 1.000]."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from refine.app import _measured
from refine.scoring import report


def test_a_graph_without_a_path_is_reported_as_not_measured() -> None:
    lines: list[str] = []
    report(lines.append, "initial", SimpleNamespace(best_path=None))  # type: ignore[arg-type]
    assert lines == [
        "[initial] no path with positive estimates yet; end-to-end success not measured"
    ]
    entry: dict[str, Any] = {"best_path": None, "end_to_end": 0.0}
    assert _measured(entry) == "not measured"
    assert _measured({"best_path": ["S", "T"], "end_to_end": 0.25}) == "0.250"
