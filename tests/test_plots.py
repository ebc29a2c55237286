"""The run's pictures: a legend that stays readable when a step adds many waypoints, safe sets
too large to write as pieces, and a run that goes on when a picture fails."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pytest
from matplotlib.patches import Patch

from refine.plots import LEGEND_REGIONS, fold_waypoints, plot_refinement
from spectrl.errors import RegionTooLargeError
from spectrl.graph import AbstractGraph
from spectrl.regions import Region


def _handles(names: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {"wall": Patch(label="wall")}
    out.update({f"region {n}": Patch(label=f"β({n})") for n in names})
    out["changed"] = Patch(label="refined region")
    return out


def test_a_long_chain_of_waypoints_shares_one_legend_entry() -> None:
    coarse = ["START", "M1", "GOAL"]
    chain = [f"M1~GOAL.{k}" for k in range(1, 41)]
    folded = fold_waypoints(_handles(coarse[:2] + chain + coarse[2:]))
    labels = [h.get_label() for h in folded.values()]
    assert labels == [
        "wall",
        "β(START)",
        "β(M1)",
        "40 waypoint regions (u~v…)",
        "β(GOAL)",
        "refined region",
    ]


def test_a_few_regions_are_all_named() -> None:
    names = ["START", "START~GOAL", "GOAL"]
    h = _handles(names)
    assert fold_waypoints(h) is h
    many = [f"R{k}" for k in range(LEGEND_REGIONS + 5)]  # no waypoints: nothing to fold
    assert len(fold_waypoints(_handles(many))) == len(many) + 2


def test_a_safe_set_is_drawn_without_its_complement(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # an AvoidRefine'd safe set of 29 pieces: its complement needed more than MAX_PIECES
    # candidate pieces (tens of seconds of LPs, then an error that stopped the run)
    def refused(self: Region, max_pieces: int = 0) -> Region:
        raise RegionTooLargeError("too many pieces")

    monkeypatch.setattr(Region, "complement", refused)
    safe = Region.boxes([((k, 0), (k + 0.5, 8)) for k in range(40)])
    start, goal = Region.box((0, 0), (1, 1)), Region.box((38, 6), (39, 7))
    before = AbstractGraph(2, {"S": start, "G": goal}, {("S", "G"): Region.universe(2)}, "S", {"G"})
    after = AbstractGraph(2, {"S": start, "G": goal}, {("S", "G"): safe}, "S", {"G"})
    out = tmp_path / "step.png"
    assert plot_refinement(before, after, out, ((0, 0), (40, 8)), "step 1")
    assert out.stat().st_size > 10_000


def test_a_picture_that_cannot_be_drawn_leaves_the_run_and_its_step(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import refine
    import refine.app

    def broken(*args: Any, **kwargs: Any) -> bool:
        raise RuntimeError("no ink")

    monkeypatch.setattr(refine.app, "plot_refinement", broken)
    opts = {"timesteps": 1000, "n_eval": 16, "max_refinements": 1, "confirm": 16}
    with caplog.at_level(logging.WARNING, logger="refine"):
        run = refine.autospec("reach9", out=tmp_path / "run", **opts)  # type: ignore[arg-type]
    assert run.accepted == 1
    assert "regions_step1.png not drawn: RuntimeError: no ink" in caplog.text
    assert not (tmp_path / "run" / "regions_step1.png").exists()
    assert len(list((tmp_path / "run" / "checkpoints").iterdir())) == 1
