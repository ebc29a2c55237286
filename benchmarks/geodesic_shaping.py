"""Does a reward shaped by the distance *along explored space* learn what the straight-line
distance cannot?

A hop's reward today is the progress of a straight-line distance (to its target's centre or
region). From a start whose straight line is blocked by a wall, that progress leads into the
wall, which is why RouteRefine places a waypoint wherever a line of sight ends (17-24 hops per
chain on hundred) and why a first hop out of several rooms learns about 0.3. Exploration has
already mapped the free space it walked (``refine.waypoints.Sight``); the geodesic distance
over it (Dijkstra on its fine cells, from the target's cells) has no such dead ends.

This benchmark explores one edge of hundred as RouteRefine does, then learns side by side:
``hops`` (RouteRefine's chain, straight-line shaping, as a run does), ``hops-geo`` (the same
chain, geodesic shaping per hop) and ``edge-geo`` (the coarse edge alone, no waypoints,
geodesic shaping). Only the reward changes; regions, starts and budgets are the same.

Run: ``python benchmarks/geodesic_shaping.py --edge M2,M3 --room "7,1;8,1;7,2;8,2" --seed 0``.
Results: ``benchmarks/results/geodesic_shaping.json`` (one row per run, with the load average).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from refine.learn.task import EdgeTask  # noqa: E402
from refine.waypoints import Sight, _dense, _offsets  # noqa: E402
from spectrl.regions import Region  # noqa: E402


@dataclass(frozen=True)
class Field:
    """Geodesic distance to a target over explored fine cells, extended to every cell of the
    grid (an unexplored cell: its nearest explored cell's value plus the straight distance)."""

    lo: np.ndarray
    fine: np.ndarray
    base: np.ndarray
    values: np.ndarray

    def __call__(self, X: np.ndarray) -> np.ndarray:
        idx = np.floor((np.asarray(X, np.float64) - self.lo) / self.fine).astype(np.int64)
        rel = np.clip(idx - self.base, 0, np.array(self.values.shape) - 1)
        out: np.ndarray = self.values[tuple(rel.T)]
        return out


def geodesic(sight: Sight, target: Region) -> Field:
    grid = _dense(sight)
    assert grid is not None
    shape = grid.closed.shape
    centres = (
        np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(
            -1, len(shape)
        )
        + grid.base
        + 0.5
    ) * sight.fine + sight.lo
    goal = target.contains(centres).reshape(shape)
    free = grid.closed | goal
    ids = -np.ones(shape, np.int64)
    ids[free] = np.arange(int(free.sum()))
    rows, cols, w = [], [], []
    for o in _offsets(len(shape)):
        if any(v < 0 for v in o):
            continue  # each undirected pair once
        a = ids
        b = np.full(shape, -1, np.int64)
        src = tuple(slice(max(0, -v), s - max(0, v)) for v, s in zip(o, shape, strict=True))
        dst = tuple(slice(max(0, v), s - max(0, -v)) for v, s in zip(o, shape, strict=True))
        b[src] = ids[dst]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(np.full(int(ok.sum()), float(np.linalg.norm(np.array(o) * sight.fine))))
    n = int(free.sum())
    g = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), (n, n))
    d = dijkstra(g.tocsr(), directed=False, indices=ids[goal], min_only=True)
    values = np.full(shape, np.inf)
    values[free] = d
    reach = np.isfinite(values)
    dist, near = distance_transform_edt(~reach, sampling=sight.fine, return_indices=True)
    out = values[tuple(near)] + dist
    return Field(np.asarray(sight.lo), np.asarray(sight.fine), grid.base, out)


def _fields(t: EdgeTask) -> dict[str, Any]:
    """The constructor arguments of ``t``, its shaping "region" (the distance is overridden)."""
    keys = ("edge", "target", "safe", "target_point", "reach_bonus", "unsafe_penalty")
    return {k: getattr(t, k) for k in (*keys, "progress_scale")} | {"shaping": "region"}


@dataclass(frozen=True, eq=False)
class GeoTask(EdgeTask):
    field_: Field | None = field(default=None)

    def distance(self, points: np.ndarray) -> np.ndarray:
        assert self.field_ is not None
        return self.field_(points)


def run(
    edge: tuple[str, str], rooms: list[tuple[int, int]], seed: int, timesteps: int, modes: list[str]
) -> dict[str, Any]:
    from route_chain import chain_config, chain_graph, retasked, setup

    from refine.explore import ExploreConfig, explore, waypoint_boxes
    from refine.learn import learn
    from refine.routing import route_refine, route_refine_boxes

    g, src, f, task, starts = setup(edge, rooms, seed)
    cfg = ExploreConfig()
    route = explore(f, task, [s[None] for s in starts], cfg, seed)
    assert route is not None, "exploration found no route"
    sight = route.archive.sight()
    bx, _ = waypoint_boxes(route, task, starts, cfg)
    if any(len(b) > 1 for b in bx):
        cand = route_refine_boxes(g, edge, bx)
    else:
        cand = route_refine(
            g, edge, np.array([b[0][0] for b in bx]), np.array([b[0][1] for b in bx])
        )
    out: dict[str, Any] = {
        "edge": list(edge),
        "rooms": [list(r) for r in rooms],
        "seed": seed,
        "timesteps_per_edge": timesteps,
        "modes": {},
    }
    for mode in modes:
        chain = list(cand.route) if mode.startswith("hops") else [edge]
        sub = chain_graph(cand.graph if mode.startswith("hops") else g, chain, edge, src)
        fields = {e: geodesic(sight, sub.vertices[e[1]]) for e in chain} if "geo" in mode else {}
        conf = chain_config(timesteps, seed)
        t0 = time.perf_counter()
        with retasked(lambda t, fs=fields: GeoTask(**_fields(t), field_=fs[t.edge]), fields):
            res = learn(sub, f, "dirl", conf)
        out["modes"][mode] = {
            "hops": [
                [a, b, None if (a, b) not in res.rollouts else round(res.rollouts[(a, b)].p_hat, 3)]
                for a, b in chain
            ],
            "timesteps": int(sum(res.timesteps.values())),
            "product": round(res.product, 3),
            "end_to_end": None if res.end_to_end is None else round(res.end_to_end.p_hat, 3),
            "seconds": round(time.perf_counter() - t0, 1),
        }
        print(mode, json.dumps(out["modes"][mode]), flush=True)
    out["load_average"] = [round(v, 2) for v in os.getloadavg()]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edge", default="M2,M3")
    ap.add_argument("--room", default="7,1;8,1;7,2;8,2")
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--modes", default="hops,hops-geo,edge-geo")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/geodesic_shaping.json")
    a = ap.parse_args()
    u, v = a.edge.split(",")
    rooms = [(int(r.split(",")[0]), int(r.split(",")[1])) for r in a.room.split(";")]
    row = run((u, v), rooms, a.seed, a.timesteps, a.modes.split(","))
    doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
    doc["about"] = __doc__.split("\n\n")[0]
    doc["rows"].append(row)
    from spectrl.atomic import atomic_write_text

    atomic_write_text(a.out, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
