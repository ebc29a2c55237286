"""Speed of RouteRefine's waypoint placement (``refine.waypoints``: the lines of sight that
:func:`~refine.waypoints.plan` scores) against the same module at an earlier commit, on the
routes a random100 run explores, side by side in one process, the arms alternating; every
repeat also checks that both arms place the same waypoints, bit for bit.

Run: ``python benchmarks/place_speed.py [--base REF] [--repeats 5]`` ->
``benchmarks/results/place_speed.json`` (medians, with the load average: the machine is
shared). ``REF`` (default ``HEAD``) names the commit whose ``refine/waypoints.py`` is the old
arm; the new arm is the working tree's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from benchmarks.oldcode import git, module_at  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "place_speed.json"
#: (layout, edge): edges that the runs of benchmarks/results/time_to.json route
CASES = [(3, ("START_1", "M2")), (0, ("M1", "MG"))]


def _case(layout: int, edge: tuple[str, str]) -> tuple[Any, ...]:
    """The edge's exploration from 50 start states (the spec's initial states for START_1,
    else free states drawn in the source's region), and :func:`~refine.waypoints.plan`'s
    arguments as :func:`refine.explore.place_waypoints` makes them (the sight aside)."""
    from envs.rooms.dynamics import is_free
    from refine.app import resolve
    from refine.explore import ExploreConfig, explore, near_cells, shortcut
    from refine.learn.task import EdgeTask
    from refine.waypoints import spread

    tgt = resolve("random100", layout)
    g, f = tgt.graph, tgt.factory
    task = EdgeTask.from_graph(g, edge, f.bounds, shaping="center")
    rng = np.random.default_rng(0)
    if edge[0] == "START_1":
        starts = f.initial_states(rng, 50)
    else:
        x = g.vertices[edge[0]].sample(400, rng)
        starts = x[is_free(f.layout, x)][:50]
    cfg = ExploreConfig(branches=4)
    route = explore(f, task, [s[None] for s in starts], cfg, 0)
    assert route is not None, f"layout {layout}: exploration found no route for {edge}"
    path, sources = shortcut(route, task), spread(starts, 32)
    extra = near_cells(route, sources, path, cfg.off_path)
    half = route.archive.size * cfg.width
    return route.archive, (path, cfg.max_hop, half, sources, task.target.contains, extra)


def _place(waypoints: ModuleType, archive: Any, args: tuple[Any, ...]) -> tuple[Any, ...]:
    """``waypoints.plan`` on a sight of the module's own (its grid built in the call)."""
    sight = waypoints.Sight(frozenset(archive.seen), archive.lo, archive.fine)
    hops = waypoints.plan(sight, *args)
    return hops.points.tobytes(), hops.half.tobytes(), hops.seen, hops.roomy


def main(argv: list[str] | None = None) -> int:
    import torch

    from refine import waypoints as new

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="HEAD")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    old = module_at(args.base, "refine/waypoints.py", "waypoints_old")
    base = git("rev-parse", "--short", args.base)
    rows, loads = [], [os.getloadavg()[0]]
    for layout, edge in CASES:
        case = _case(layout, edge)
        times: dict[str, list[float]] = {"old": [], "new": []}
        for r in range(args.repeats):
            out = {}
            arms = [("old", old), ("new", new)]
            for name, mod in arms if r % 2 == 0 else arms[::-1]:  # who goes first alternates
                t = time.perf_counter()
                out[name] = _place(mod, *case)
                times[name].append(time.perf_counter() - t)
            if out["old"] != out["new"]:
                raise SystemExit(f"layout {layout} {edge}: the two arms' waypoints differ")
            loads.append(os.getloadavg()[0])
        med = {k: statistics.median(v) for k, v in times.items()}
        rows.append(
            {
                "layout": layout,
                "edge": list(edge),
                "seconds_old": round(med["old"], 3),
                "seconds_new": round(med["new"], 3),
                "speedup": round(med["old"] / med["new"], 2),
                "same_waypoints": True,
            }
        )
        print(f"layout {layout} {edge}: {med['old']:.2f} s -> {med['new']:.2f} s", flush=True)
    head = git("describe", "--always", "--dirty")
    doc = {
        "benchmark": "place_speed",
        "base": base,
        "new": head,
        "repeats": args.repeats,
        "rows": rows,
        "load_average": f"{min(loads):.1f}-{max(loads):.1f}",
        "note": "medians of repeats, the two arms alternating within each; the waypoints "
        "of both arms compared bit for bit on every repeat",
    }
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
