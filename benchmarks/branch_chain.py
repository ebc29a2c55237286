"""RouteRefine with branches on its own: one blocking edge of hundred from a source spanning
several rooms, explored, one chain per group of start states (:mod:`refine.routing`), learned by
DiRL with the switch that sends each run along its group's chain; against the single chain
from the same exploration, learned with the same options.

Run: ``python benchmarks/branch_chain.py [--seed S] [--edge M2,M3] [--room "7,1;8,1;7,2;8,2"]
[--branches 4] [--timesteps 80000] [--single] [--workers 2] [--quick]``, or on another
target's own edge, e.g. ``--target random100 --layout 0 --edge START_1,M2`` (its starts drawn
from the spec's initial region). Results: ``benchmarks/results/branch_chain.json`` (one row per
run, with the load average: the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.route_chain import chain_config, learn_chain, setup  # noqa: E402


def run(
    edge: tuple[str, str],
    rooms: list[tuple[int, int]],
    seed: int,
    timesteps: int,
    branches: int,
    single: bool,
    target: str = "hundred",
    layout: int = 0,
    workers: int = 0,
) -> dict[str, Any]:
    from refine.explore import ExploreConfig, explore, waypoint_boxes
    from refine.learn.plan import candidate_switch
    from refine.procedures import Candidate
    from refine.routing import branch_groups, branch_refine, route_refine_boxes

    cfg = ExploreConfig(branches=branches)
    if target == "hundred":
        g, src, f, task, starts = setup(edge, rooms, seed)
    elif target == "quick":
        g, src, f, task, starts = quick_setup(seed)
        edge = ("S", "T")
        cfg = ExploreConfig(steps=400_000, batch=128, off_path=20, branches=branches)
    else:  # the edge as the target's spec has it, from its source's own start states
        from refine.app import resolve
        from refine.learn.task import EdgeTask

        tgt = resolve(target, layout)
        g, f = tgt.graph, tgt.factory
        src = g.vertices[edge[0]]
        task = EdgeTask.from_graph(g, edge, f.bounds, shaping="region")
        starts = f.initial_states(np.random.default_rng(seed), 50)
    t0 = time.perf_counter()
    route = explore(f, task, [s[None] for s in starts], cfg, seed)
    assert route is not None, "exploration found no route"
    boxes, details = waypoint_boxes(route, task, starts, cfg)
    groups = branch_groups(f, task, route, starts, cfg, seed)
    cand = branch_refine(g, edge, groups, details)  # each chain ends in its entry waypoint
    assert isinstance(cand, Candidate), cand
    place_s = time.perf_counter() - t0
    conf = chain_config(timesteps, seed)
    out: dict[str, Any] = {
        "target": target,
        "layout": layout if target not in ("hundred", "quick") else None,
        "edge": list(edge),
        "rooms": [list(r) for r in rooms],
        "seed": seed,
        "timesteps_per_edge": timesteps,
        "branches": branches,
        "groups": [len(a) for a, _, _ in groups],
        "first_hop_sight": details["hop_sight"][0],
        "place_seconds": round(place_s, 1),
    }
    out["branched"] = learn_chain(cand, edge, src, f, conf, candidate_switch(cand))
    if workers > 1:  # the same chains with their hops streamed onto worker processes
        from refine.parallel import ProcessExecutor

        with ProcessExecutor(workers) as ex:
            par = learn_chain(cand, edge, src, f, conf, candidate_switch(cand), ex)
        out[f"branched_{workers}_workers"] = par
        keys = ("hops", "hop_timesteps", "product", "end_to_end", "timesteps")
        out["same_as_serial"] = all(par[k] == out["branched"][k] for k in keys)
    if single:
        entry = (np.asarray(details["entry"]), route.archive.size * cfg.width)
        one = route_refine_boxes(g, edge, boxes, details, entry)
        assert isinstance(one, Candidate)
        out["single"] = learn_chain(one, edge, src, f, conf)
    out["load_average"] = [round(v, 2) for v in os.getloadavg()]
    return out


def quick_setup(seed: int) -> tuple[Any, Any, Any, Any, np.ndarray]:
    """dirl9 with a source of two rooms and a room between them (no first waypoint in sight
    of both: two groups) and a target two rooms up, for the test-sized run."""
    import envs
    from refine.learn.task import EdgeTask
    from spectrl.graph import AbstractGraph
    from spectrl.regions import Region

    src = Region(2, Region.box([1, 1], [7, 7]).pieces + Region.box([21, 1], [27, 7]).pieces)
    V = {"S": src, "T": Region.box([11, 21], [17, 27])}
    g = AbstractGraph(2, V, {("S", "T"): Region.universe(2)}, "S", frozenset({"T"}))
    f = envs.edge_env_factory("dirl9", initial=src)
    task = EdgeTask.from_graph(g, ("S", "T"), f.bounds, shaping="region")
    return g, src, f, task, f.initial_states(np.random.default_rng(seed), 24)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="hundred", help="hundred, or e.g. random100")
    ap.add_argument("--layout", type=int, default=0, help="the layout of random100")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edge", default="M2,M3")
    ap.add_argument("--room", default="7,1;8,1;7,2;8,2")
    ap.add_argument("--branches", type=int, default=4)
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--single", action="store_true", help="also learn the single chain")
    ap.add_argument("--workers", type=int, default=0, help="also learn it on N worker processes")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/branch_chain.json"))
    ap.add_argument("--quick", action="store_true", help="test-sized: dirl9, 2048 per hop")
    a = ap.parse_args(argv)
    if a.quick:
        a.target, a.timesteps = "quick", 2048
    import torch

    torch.set_num_threads(1)
    edge = tuple(a.edge.split(","))
    rooms = [(int(r.split(",")[0]), int(r.split(",")[1])) for r in a.room.split(";")]
    row = run(
        (edge[0], edge[1]),
        rooms,
        a.seed,
        a.timesteps,
        a.branches,
        a.single,
        a.target,
        a.layout,
        a.workers,
    )
    path = Path(a.out)
    doc = json.loads(path.read_text()) if path.exists() else {"rows": []}
    doc["rows"].append(row)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
