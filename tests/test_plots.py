"""The run's pictures: a legend that stays readable when a step adds many waypoints."""

from __future__ import annotations

from typing import Any

from matplotlib.patches import Patch

from refine.plots import LEGEND_REGIONS, fold_waypoints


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
