"""Diagnosis of the large rooms experiments (issue #11): why do the blocking edges never succeed?

For ``hundred`` and ``random100`` (layout seeds 0..4) every edge ``u -> v`` of the compiled
abstract graph is trained *independently*: start states are uniform over the free part of
``u``'s region (not the reach states of upstream edges), so an edge's difficulty is measured in
isolation. Per edge (SB3 PPO, ``fast`` config, torch threads 1, one training seed):

* **budget**: centre shaping, edge horizon = the layout's (1000); one training run evaluated
  after 40k, 80k, 120k and 200k timesteps (300 rollouts each, sampled actions as the CLI does;
  deterministic actions too at the last budget);
* **shaping**: region shaping, same horizon, evaluated at 40k and 80k (``--region-extend 200000``
  continues it to 200k when the centre-shaped edge is nearly blocking at 200k; the first two
  edges of the committed results were run so, with the horizon variant at 80k);
* **horizon**: centre shaping with edge horizon 300 (train and evaluate), evaluated at 40k;
* to stay in the compute budget, the region and horizon variants are skipped for edges that
  centre shaping already solves at 80k (p̂ >= ``--strong``, default 0.95);
* **failures**: timeout vs left the safe set; steps blocked by a wall (the state did not move:
  exact for sampled actions, whose speed is never exactly 0); closest approach of the failing
  runs to the target (the library's signed distance to the region, quantiles) and where it lies:
  its room, that room's room-graph distance to the target, whether it is on a shortest room
  route, and its geodesic distance to the target (Dijkstra on a 0.5 grid with the env's own move
  check). The ground truth (doors, room graph, geodesics) is used ONLY for the diagnosis;
* **waypoints**: where a waypoint taken from the failing runs would lie -- at their best progress
  by the edge's own shaping distance (AddRefine-like), at rarely visited cells (Go-Explore-like
  novelty, with and without the distance tie-break), and (oracle, ground truth) at the visited
  state closest to the target by geodesic distance -- scored by geodesic progress and detour;
* **ground truth per edge**: room-graph (BFS) distance from the source block's rooms to the
  target block, Euclidean distance, geodesic lower bound, fraction of starts that can reach the
  target at all (sealed rooms, one-way traps, disconnected blocks).

Edges whose target no start can reach (ground truth) are not trained (``--train-infeasible``).
The trivial ``START -> START_1`` edge (target = start region) is recorded, not trained.

Run (from the worktree): ``python benchmarks/large_diagnosis.py`` (~60 min on an idle core: about
75 s per edge, 46 trained edges)
-> ``benchmarks/results/large_diagnosis.json`` (+ ``large_diagnosis_*.png``). Resumable: the
JSON is rewritten after every edge and finished edges are skipped on restart (each edge records
the key of the settings it ran with; ``settings_history`` lists them; ``--fresh`` starts over).
``--quick``: a smoke run (hundred, 2 edges, tiny budgets) into ``/tmp/large_diagnosis_quick``.
``--plots-only``: redraw the PNGs from the JSON. The per-point plot data (closest points, a few
trajectories) is kept apart in ``large_diagnosis_points.json``.

The committed results used a reduced schedule on random100 (compute ran short; see
``settings_history`` in the JSON and docs/notes/large-experiments-diagnosis.md)::

    python benchmarks/large_diagnosis.py --layouts hundred --region-budgets 80000 \
        --region-extend 200000 --short-budget 80000     # hundred: region 80k/200k, H=300 80k
    python benchmarks/large_diagnosis.py --layouts random100:0 --budgets 40000 80000 --strong 0
    python benchmarks/large_diagnosis.py --layouts random100:1 random100:2 random100:3 \
        random100:4 --budgets 40000 80000 --strong 0 --no-det
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import platform
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np

LAYOUTS: list[tuple[str, int | None]] = [("hundred", None)] + [("random100", s) for s in range(5)]
RESULTS = Path(__file__).resolve().parent / "results"
Q = (0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0)


# ----------------------------------------------------------------------------- small helpers
def r3(x: float) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) else round(x, 3)


def quantiles(a: Any) -> dict[str, float | None] | None:
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return None
    return {f"q{int(q * 100)}": r3(np.quantile(a, q)) for q in Q}


def load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def region_of_vertex(sc: Any, vertex: str) -> str:
    """The scenario region of a graph vertex (``START_1`` is a copy of ``START``)."""
    if vertex in sc.regions:
        return vertex
    base = vertex.rsplit("_", 1)[0]
    if base in sc.regions:
        return base
    raise KeyError(vertex)


# ----------------------------------------------------------------------------- ground truth
class Geo:
    """Ground-truth geometry of one layout, for the diagnosis only: a 0.5-grid graph whose moves
    pass the env's own segment check (one-way doors respected), geodesic distances by Dijkstra
    (Euclidean step lengths), and the room graph."""

    def __init__(self, layout: Any, h: float = 0.5) -> None:
        from scipy.sparse import csr_matrix

        from envs.rooms.dynamics import classify, segment_allowed

        self.layout, self.h = layout, h
        (_, _), (x1, y1) = layout.extent
        gx, gy = math.ceil(x1 / h), math.ceil(y1 / h)
        self.gx, self.gy = gx, gy
        xs, ys = (np.arange(gx) + 0.5) * h, (np.arange(gy) + 0.5) * h
        self.centers = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        self.free = classify(layout, self.centers)[0] != 0
        rows, cols, w = [], [], []
        ii, jj = np.meshgrid(np.arange(gx), np.arange(gy), indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            ni, nj = ii + di, jj + dj
            ok = (ni >= 0) & (ni < gx) & (nj >= 0) & (nj < gy)
            a = (ii * gy + jj)[ok]
            b = (ni * gy + nj)[ok]
            keep = self.free[a] & self.free[b]
            a, b = a[keep], b[keep]
            allowed = segment_allowed(layout, self.centers[a], self.centers[b])
            rows.append(a[allowed])
            cols.append(b[allowed])
            w.append(np.full(int(allowed.sum()), h * math.hypot(di, dj)))
        n = gx * gy
        self.G = csr_matrix(
            (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        self.GT = self.G.T.tocsr()

    def cells(self, pts: Any) -> Any:
        """Grid cell of each point (a free neighbour if the point's own cell centre is not)."""
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        ix = np.clip(np.floor(p[:, 0] / self.h).astype(np.intp), 0, self.gx - 1)
        iy = np.clip(np.floor(p[:, 1] / self.h).astype(np.intp), 0, self.gy - 1)
        idx = ix * self.gy + iy
        for k in np.flatnonzero(~self.free[idx]):
            best, bd = idx[k], math.inf
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = ix[k] + di, iy[k] + dj
                    if 0 <= a < self.gx and 0 <= b < self.gy and self.free[a * self.gy + b]:
                        d = float(np.hypot(*(self.centers[a * self.gy + b] - p[k])))
                        if d < bd:
                            best, bd = a * self.gy + b, d
            idx[k] = best
        return idx

    def to_boxes(self, boxes: Any) -> Any:
        """Geodesic distance from every cell to the union of boxes (inf: cannot reach it)."""
        from scipy.sparse.csgraph import dijkstra

        from envs.rooms.task import in_boxes

        tgt = np.flatnonzero(self.free & in_boxes(self.centers, boxes))
        return dijkstra(self.GT, indices=tgt, min_only=True)

    def from_point(self, pt: Any) -> Any:
        from scipy.sparse.csgraph import dijkstra

        return dijkstra(self.G, indices=int(self.cells(pt)[0]))

    # room graph --------------------------------------------------------------------------
    def room_cell(self, pts: Any) -> list[tuple[int, int]]:
        """(i, j) of the grid cell of rooms each point lies in (a door passage counts as its
        lower room, the door's key)."""
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        per = self.layout.period
        i = np.clip(np.floor(p[:, 0] / per).astype(int), 0, self.layout.nx - 1)
        j = np.clip(np.floor(p[:, 1] / per).astype(int), 0, self.layout.ny - 1)
        return list(zip(i.tolist(), j.tolist(), strict=True))

    def room_dist_to(self, targets: list[tuple[int, int]]) -> dict[tuple[int, int], int]:
        """Fewest doors from every room to the nearest target room (one-way doors respected)."""
        rev: dict[tuple[int, int], list[tuple[int, int]]] = {r: [] for r in self.layout.rooms}
        for r in self.layout.rooms:
            for nb in self.layout.neighbors(r):
                rev[nb].append(r)
        dist = {t: 0 for t in targets}
        q = deque(targets)
        while q:
            r = q.popleft()
            for p in rev[r]:
                if p not in dist:
                    dist[p] = dist[r] + 1
                    q.append(p)
        return dist

    def room_dist_from(self, src: tuple[int, int]) -> dict[tuple[int, int], int]:
        dist = {src: 0}
        q = deque([src])
        while q:
            r = q.popleft()
            for nb in self.layout.neighbors(r):
                if nb not in dist:
                    dist[nb] = dist[r] + 1
                    q.append(nb)
        return dist


class EdgeTruth:
    """Ground truth for one edge: geodesic and room distances to its target."""

    def __init__(self, geo: Geo, sc: Any, src_region: str, tgt_region: str) -> None:
        from envs.rooms.analysis import rooms_in_box

        self.geo = geo
        lay = sc.layout
        self.src_boxes, self.tgt_boxes = sc.region(src_region), sc.region(tgt_region)
        self.src_rooms = [r for b in self.src_boxes for r in rooms_in_box(lay, b)]
        self.tgt_rooms = [r for b in self.tgt_boxes for r in rooms_in_box(lay, b)]
        self.geo_T = geo.to_boxes(self.tgt_boxes)
        self.dT = geo.room_dist_to(self.tgt_rooms)
        self.dS = {s: geo.room_dist_from(s) for s in self.src_rooms}

    def geo_to_target(self, pts: Any) -> Any:
        return self.geo_T[self.geo.cells(pts)]

    def room_to_target(self, room: tuple[int, int]) -> float:
        return float(self.dT.get(room, math.inf))

    def on_route(self, room: tuple[int, int], start_room: tuple[int, int] | None = None) -> bool:
        """Whether ``room`` lies on a shortest room route from ``start_room`` (default: from some
        room of the source block) to the target block."""
        starts = [start_room] if start_room in self.dS else self.src_rooms
        for s in starts:
            dT_s = self.dT.get(s)
            if dT_s is None or room not in self.dS[s] or room not in self.dT:
                continue
            if self.dS[s][room] + self.dT[room] == dT_s:
                return True
        return False

    def summary(self, starts: Any) -> dict[str, Any]:
        g = self.geo_to_target(starts)
        ok = np.isfinite(g)
        (slo, shi), (tlo, thi) = self.src_boxes[0], self.tgt_boxes[0]
        sc_ = np.add(slo, shi) / 2
        tc_ = np.add(tlo, thi) / 2
        gap = np.maximum(np.maximum(np.subtract(tlo, starts), np.subtract(starts, thi)), 0)
        eu = np.hypot(gap[:, 0], gap[:, 1])
        return {
            "source_rooms": [list(r) for r in self.src_rooms],
            "target_rooms": [list(r) for r in self.tgt_rooms],
            "room_dist_per_source_room": {f"{r[0]},{r[1]}": self.dT.get(r) for r in self.src_rooms},
            "room_dist_min": min(
                (self.dT[r] for r in self.src_rooms if r in self.dT), default=None
            ),
            "euclid_center_to_center": r3(float(np.hypot(*(tc_ - sc_)))),
            "euclid_start_to_region": quantiles(eu),
            "reachable_fraction": r3(ok.mean()),
            "geodesic_start_to_region": quantiles(g[ok]) if ok.any() else None,
            "detour_ratio_median": r3(float(np.median(g[ok] / np.maximum(eu[ok], 1e-9))))
            if ok.any()
            else None,
        }


# ----------------------------------------------------------------------------- analysis
def analyse(
    ro: Any, own: Any, region_task: Any, truth: EdgeTruth, full: bool, cell: float = 1.0
) -> dict[str, Any]:
    """Outcome statistics of one evaluation (``own``: the trained task, whose ``distance`` is
    the shaping distance; ``region_task``: same edge with region shaping, for the signed
    distance)."""
    from refine.learn import wilson_interval

    n, k = ro.n, ro.successes
    fail = ~np.asarray(ro.success, bool)
    left = np.asarray(ro.left_safe, bool)
    lo, hi = wilson_interval(k, n)
    trajs = ro.trajectories
    steps = np.array([len(t) - 1 for t in trajs])
    blocked = np.array([int(np.all(t[1:] == t[:-1], axis=1).sum()) for t in trajs])
    out: dict[str, Any] = {
        "n": n,
        "successes": k,
        "p_hat": r3(k / n),
        "ci95": [r3(lo), r3(hi)],
        "failures": int(fail.sum()),
        "timeouts": int((fail & ~left).sum()),
        "left_safe": int(left.sum()),
        "reach_steps": quantiles(np.asarray(ro.reach_index)[~fail]) if k else None,
        "blocked_fraction_failing": r3(blocked[fail].sum() / max(steps[fail].sum(), 1))
        if fail.any()
        else None,
        "blocked_fraction_successful": r3(blocked[~fail].sum() / max(steps[~fail].sum(), 1))
        if k
        else None,
    }
    if not fail.any():
        return out
    idx = np.flatnonzero(fail)
    own_min, cpts, sd_min = [], [], []
    for i in idx:
        t = trajs[i]
        d = own.distance(t)
        j = int(np.argmin(d))
        own_min.append(float(d[j]))
        cpts.append(t[j])
        sd_min.append(float(np.min(region_task.distance(t))))
    cpts_a = np.array(cpts)
    sd = np.array(sd_min)
    out["closest_signed_distance"] = quantiles(sd)
    out["closest_own_distance"] = quantiles(own_min)
    out["near_miss_within_1"] = r3(float((sd <= 1.0).mean()))
    if not full:
        return out
    starts = np.array([trajs[i][0] for i in idx])
    g_start = truth.geo_to_target(starts)
    g_close = truth.geo_to_target(cpts_a)
    reach_ok = np.isfinite(g_start)
    start_rooms = truth.geo.room_cell(starts)
    close_rooms = truth.geo.room_cell(cpts_a)
    best_geo = np.array([float(np.min(truth.geo_to_target(trajs[i]))) for i in idx])
    on_route = np.array(
        [truth.on_route(cr, sr) for cr, sr in zip(close_rooms, start_rooms, strict=True)]
    )
    r_start = np.array([truth.room_to_target(r) for r in start_rooms])
    r_close = np.array([truth.room_to_target(r) for r in close_rooms])
    rooms_hist: dict[str, int] = {}
    for r in close_rooms:
        key = f"{r[0]},{r[1]}"
        rooms_hist[key] = rooms_hist.get(key, 0) + 1
    m = reach_ok
    ratio_close = g_close[m] / np.maximum(g_start[m], 1e-9)
    ratio_best = best_geo[m] / np.maximum(g_start[m], 1e-9)
    visited_rooms = set()
    for i in idx:
        visited_rooms.update(truth.geo.room_cell(trajs[i][::5]))
    out["failing_from_unreachable_start"] = int((~reach_ok).sum())
    out["closest"] = {
        "rooms": dict(sorted(rooms_hist.items(), key=lambda kv: -kv[1])),
        "on_shortest_room_route": r3(on_route[m].mean()) if m.any() else None,
        "room_dist_to_target": quantiles(r_close[m]),
        "room_dist_start_to_target": quantiles(r_start[m]),
        "room_progress_fraction": r3(float((r_close[m] < r_start[m]).mean())) if m.any() else None,
        "geodesic_to_target": quantiles(g_close[m]),
        "geodesic_start_to_target": quantiles(g_start[m]),
        "geodesic_ratio_closest": quantiles(ratio_close),
        "geodesic_ratio_best_visited": quantiles(ratio_best),
        "closest_is_not_best_visited": r3(float((g_close[m] > best_geo[m] + 2.0).mean()))
        if m.any()
        else None,
        "unreachable_closest": int((~np.isfinite(g_close[m])).sum()),
    }
    out["visited_rooms_failing"] = len(visited_rooms)
    out["waypoints"] = waypoint_candidates(
        trajs, idx, own, truth, cpts_a, np.array(own_min), starts, g_start, cell
    )
    # for the plots: closest points (with geodesics) and a few failing trajectories
    out["plot"] = {
        "closest_points": np.round(cpts_a, 2).tolist(),
        "closest_geodesic": [r3(v) for v in g_close],
        "start_geodesic": [r3(v) for v in g_start],
        "trajectories": [np.round(trajs[i][::4], 1).tolist() for i in idx[:4]],
    }
    return out


def waypoint_candidates(
    trajs: Any,
    idx: Any,
    own: Any,
    truth: EdgeTruth,
    cpts: Any,
    own_min: Any,
    starts: Any,
    g_start: Any,
    cell: float,
) -> dict[str, Any]:
    """Score waypoint choices computed from the failing runs (method-side information only:
    trajectories and the edge's own distance) by ground-truth geodesic progress."""
    m = np.isfinite(g_start)
    if not m.any():
        return {"note": "every failing run started where the target cannot be reached"}
    g0 = float(np.median(g_start[m]))
    # a representative start: the failing reachable run whose start geodesic is the median
    k_med = int(np.flatnonzero(m)[np.argmin(np.abs(g_start[m] - g0))])
    from_start = truth.geo.from_point(starts[k_med])
    g0_med = float(g_start[k_med])

    def score(pts: Any) -> dict[str, Any]:
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return {"n": 0}
        c = truth.geo.cells(pts)
        gT = truth.geo_T[c]
        gS = from_start[c]
        rooms = truth.geo.room_cell(pts)
        hist: dict[str, int] = {}
        for r in rooms:
            hist[f"{r[0]},{r[1]}"] = hist.get(f"{r[0]},{r[1]}", 0) + 1
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        fin = np.isfinite(gT)
        med = float(np.median(gT[fin])) if fin.any() else math.inf
        return {
            "n": len(pts),
            "bbox": [np.round(lo, 2).tolist(), np.round(hi, 2).tolist()],
            "rooms": dict(sorted(hist.items(), key=lambda kv: -kv[1])[:5]),
            "n_rooms": len(hist),
            "reachable_to_target": r3(fin.mean()),
            "geodesic_to_target_median": r3(med),
            "progress_median": r3(1.0 - med / g0),
            "on_shortest_room_route": r3(float(np.mean([truth.on_route(r) for r in rooms]))),
            "detour_via_median": r3(
                float(np.median((gS + gT)[fin & np.isfinite(gS)] / max(g0_med, 1e-9)))
            )
            if (fin & np.isfinite(gS)).any()
            else None,
        }

    out: dict[str, Any] = {"median_start_geodesic": r3(g0)}
    # (a) AddRefine-like: best progress by the edge's own distance (closest approach per run;
    # the best quarter of them is the waypoint set)
    order = np.argsort(own_min)
    out["closest_approach_all"] = score(cpts)
    out["closest_approach_best_quarter"] = score(cpts[order[: max(1, len(order) // 4)]])
    # visit counts per cell (number of failing runs visiting each cell)
    counts: dict[tuple[int, int], int] = {}
    first_t: dict[tuple[int, int], list[int]] = {}
    for i in idx:
        t = trajs[i]
        c = np.floor(t / cell).astype(int)
        _, first = np.unique(c, axis=0, return_index=True)
        for f in first:
            key = (int(c[f, 0]), int(c[f, 1]))
            counts[key] = counts.get(key, 0) + 1
            first_t.setdefault(key, []).append(int(f))
    keys = list(counts)
    cnt = np.array([counts[x] for x in keys])
    centres = (np.array(keys, dtype=np.float64) + 0.5) * cell
    rare = cnt <= max(1, int(np.quantile(cnt, 0.1)))
    out["visited_cells"] = len(keys)
    out["rare_threshold_runs"] = int(max(1, int(np.quantile(cnt, 0.1))))
    # (b) Go-Explore-like novelty: the rarely visited cells (frontier of the visited set)
    out["novelty_rare_cells"] = score(centres[rare])
    # (c) novelty + the edge's own distance: the rare cells closest to the target
    if rare.any():
        d_own = own.distance(centres[rare])
        o2 = np.argsort(d_own)
        out["novelty_then_distance"] = score(centres[rare][o2[: max(1, len(o2) // 4)]])
    # (d) exploration depth: cells first reached latest (median first-visit step, top 5%)
    depth = np.array([np.median(first_t[x]) for x in keys])
    deep = depth >= np.quantile(depth, 0.95)
    out["deepest_first_visit"] = score(centres[deep])
    # (e) oracle (ground truth): per failing run, its visited state nearest the target by
    # geodesic distance
    best = []
    for i in idx:
        gt = truth.geo_to_target(trajs[i])
        best.append(trajs[i][int(np.argmin(gt))])
    out["oracle_best_visited"] = score(np.array(best))
    return out


# ----------------------------------------------------------------------------- training
class EdgeRunner:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args

    def variant(
        self,
        ctx: dict[str, Any],
        edge: tuple[str, str],
        shaping: str,
        horizon: int,
        budgets: list[int],
        det_final: bool,
    ) -> dict[str, Any]:
        """Train one edge once with checkpoints and evaluate (sampled actions) after each
        budget; the last budget gets the full failure analysis and, with ``det_final``, a
        deterministic evaluation too."""
        from refine.learn import EdgeTask, LearnConfig, Session, run_edge

        a = self.args
        g, fac = ctx["graph"], ctx["factory"]
        cfg = LearnConfig(
            ppo=a.ppo,
            edge_timesteps=max(budgets),
            n_eval=a.n_eval,
            n_check=1,
            stop_at=None,
            patience=None,
            give_up=None,
            shaping=shaping,
            deterministic=False,
            edge_horizon=horizon,
            seed=a.seed,
        )
        s = Session("diag", g, fac, cfg)
        s.set_starts(edge[0], ctx["pool"])
        task = s.task(edge)
        region_task = EdgeTask.from_graph(g, edge, fac.bounds, shaping="region")
        trainer = s.trainer(edge)
        pol = trainer.policy
        starts = ctx["eval_starts"]
        rows: list[dict[str, Any]] = []
        t_train = t_eval = 0.0
        for b in budgets:
            t0 = time.perf_counter()
            need = b - pol.model.num_timesteps
            if need > 0:
                pol.model.learn(total_timesteps=need, reset_num_timesteps=False)
            t_train += time.perf_counter() - t0
            t0 = time.perf_counter()
            last = b == budgets[-1]
            for det in [False, True] if last and det_final else [False]:
                ro = run_edge(
                    fac,
                    pol,
                    edge,
                    task.target,
                    task.safe,
                    task.target_point,
                    starts,
                    horizon,
                    ctx["eval_seed"],
                    det,
                )
                row = analyse(ro, task, region_task, ctx["truth"], full=last and not det)
                row.update(
                    {
                        "budget": b,
                        "timesteps": int(pol.model.num_timesteps),
                        "deterministic": det,
                        "train_hits": int(trainer.train_hits),
                    }
                )
                rows.append(row)
            t_eval += time.perf_counter() - t0
        return {
            "shaping": shaping,
            "horizon": horizon,
            "evals": rows,
            "train_seconds": round(t_train, 2),
            "eval_seconds": round(t_eval, 2),
            "target_point": [float(v) for v in task.target_point],
        }


def settings(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "ppo": args.ppo,
        "budgets": args.budgets,
        "region_budgets": args.region_budgets,
        "region_extend": args.region_extend,
        "short_horizon": args.short_horizon,
        "short_budget": args.short_budget,
        "n_eval": args.n_eval,
        "seed": args.seed,
        "weak": args.weak,
        "strong": args.strong,
        "layouts": args.layouts,
        "edges": args.edges,
        "add_variants": args.add_variants,
        "no_det": args.no_det,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny smoke run")
    ap.add_argument("--plots-only", action="store_true")
    ap.add_argument("--ppo", default="fast")
    ap.add_argument("--budgets", type=int, nargs="+", default=[40_000, 80_000, 120_000, 200_000])
    ap.add_argument(
        "--region-budgets",
        type=int,
        nargs="+",
        default=[40_000, 80_000],
        help="region shaping: evaluated after each of these budgets",
    )
    ap.add_argument(
        "--region-extend",
        type=int,
        default=0,
        help="continue region shaping to this budget when the centre-shaped edge "
        "is (nearly) blocking at its last budget (0: never)",
    )
    ap.add_argument("--short-horizon", type=int, default=300)
    ap.add_argument("--short-budget", type=int, default=40_000)
    ap.add_argument("--n-eval", type=int, default=300)
    ap.add_argument(
        "--weak",
        type=float,
        default=0.05,
        help="'nearly blocking' for --region-extend: centre p̂ at the last budget below this",
    )
    ap.add_argument(
        "--strong",
        type=float,
        default=0.95,
        help="skip the region and short-horizon variants of an edge whose centre "
        "p̂ at the second budget is at least this (already solved)",
    )
    ap.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="start no new edge after this many minutes (resume later)",
    )
    ap.add_argument("--seed", type=int, default=0, help="training seed (LearnConfig.seed)")
    ap.add_argument(
        "--layouts",
        nargs="+",
        default=None,
        help="e.g. hundred random100:0 (default: hundred and random100 seeds 0..4)",
    )
    ap.add_argument("--edges", nargs="+", default=None, help="only these edges, as U->V")
    ap.add_argument("--train-infeasible", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--fresh", action="store_true", help="ignore an existing results file")
    ap.add_argument(
        "--no-det",
        action="store_true",
        help="skip the deterministic evaluation at the last centre budget",
    )
    ap.add_argument(
        "--add-variants",
        action="store_true",
        help="second pass: add the region and short-horizon variants to finished "
        "edges run without them (first pass with --strong 0)",
    )
    args = ap.parse_args()
    if args.quick:
        args.budgets, args.region_budgets = [4096, 8192], [4096, 8192]
        args.short_budget, args.n_eval = 8192, 50
        args.layouts = args.layouts or ["hundred"]
        args.edges = args.edges or ["START_1->M1", "M1->M3"]
    out_path = args.out or (
        Path("/tmp/large_diagnosis_quick/large_diagnosis.json")
        if args.quick
        else RESULTS / "large_diagnosis.json"
    )
    if args.plots_only:
        plots(load_doc(out_path), out_path)
        return
    layouts = (
        LAYOUTS
        if args.layouts is None
        else [(x.split(":")[0], int(x.split(":")[1]) if ":" in x else None) for x in args.layouts]
    )

    t_import = time.perf_counter()
    import torch

    import envs
    from envs.rooms.sampling import RegionSampler
    from envs.scenarios import spec_for
    from refine.learn import edge_seed, set_threads
    from spectrl.regions import Region

    import_seconds = time.perf_counter() - t_import
    set_threads(1)
    torch.set_num_threads(1)
    key = hashlib.sha1(json.dumps(settings(args), sort_keys=True).encode()).hexdigest()[:12]
    doc: dict[str, Any] = {}
    if out_path.exists() and not args.fresh:
        doc = load_doc(out_path)
        print(f"resuming {out_path} (finished edges are kept with their own settings)", flush=True)
        hist = doc.setdefault("settings_history", [])
        if not hist or hist[-1]["settings_key"] != key:
            hist.append({"settings_key": key, "settings": settings(args)})
    if not doc:
        doc = {
            "benchmark": "large_diagnosis",
            "description": "each edge of hundred / random100 (seeds 0..4) trained independently "
            "from uniform starts over the free part of its source region",
            "settings": settings(args),
            "settings_key": key,
            "settings_history": [{"settings_key": key, "settings": settings(args)}],
            "machine": {
                "python": platform.python_version(),
                "torch": torch.__version__,
                "torch_threads": torch.get_num_threads(),
                "cpus": os.cpu_count(),
                "platform": platform.platform(),
            },
            "import_seconds": round(import_seconds, 2),
            "notes": [
                "success = p̂ over n_eval rollouts from the same uniform start states at every "
                "budget and variant of an edge; ci95 = Wilson",
                "sampled actions unless deterministic=true; centre shaping and horizon = the "
                "layout's unless stated",
                "blocked = steps whose state did not change (a move crossing a wall)",
                "geodesic = Dijkstra on a 0.5 grid with the env's move check (ground truth, "
                "diagnosis only); room distances = BFS on the door graph",
                "one training seed per edge and variant",
            ],
            "layouts": {},
        }
    runner = EdgeRunner(args)
    t_all = time.perf_counter()
    stop = False
    for name, seed in layouts:
        if stop:
            break
        sc = envs.get_scenario(name, **({} if seed is None else {"seed": seed}))
        lname = sc.name
        g = spec_for(name, seed=seed).compile()
        fac = envs.edge_env_factory(sc)
        t0 = time.perf_counter()
        geo = Geo(sc.layout)
        lay_doc = doc["layouts"].setdefault(
            lname,
            {
                "scenario": name,
                "seed": seed,
                "corners": {k: list(v) for k, v in sc.facts.get("corners", {}).items()},
                "source": g.source,
                "finals": sorted(g.finals),
                "graph_edges": [f"{u}->{v}" for u, v in g.edges],
                "edges": {},
            },
        )
        lay_doc["geo_seconds"] = round(time.perf_counter() - t0, 2)
        for u, v in g.edges:
            ename = f"{u}->{v}"
            if args.edges and ename not in args.edges:
                continue
            prev = lay_doc["edges"].get(ename)
            add = (
                args.add_variants
                and prev is not None
                and "center" in prev
                and prev.get("region") is None
                and prev.get("short_horizon") is None
            )
            if prev is not None and not add:
                continue
            if args.max_minutes and time.perf_counter() - t_all > 60 * args.max_minutes:
                print(f"time limit: stopping before {lname} {ename}", flush=True)
                stop = True
                break
            src_r, tgt_r = region_of_vertex(sc, u), region_of_vertex(sc, v)
            if src_r == tgt_r:
                lay_doc["edges"][ename] = {
                    "trivial": True,
                    "note": "target region = source region (success 1 at step 0)",
                }
                continue
            truth = EdgeTruth(geo, sc, src_r, tgt_r)
            sampler = RegionSampler(sc.layout, Region.boxes(sc.region(src_r)))
            pool = sampler(np.random.default_rng(edge_seed(args.seed, (u, v), "pool")), 20_000)
            eval_starts = sampler(
                np.random.default_rng(edge_seed(args.seed, (u, v), "evalst")), args.n_eval
            )
            gt = truth.summary(eval_starts)
            row: dict[str, Any] = {
                "source_region": src_r,
                "target_region": tgt_r,
                "ground_truth": gt,
            }
            if gt["reachable_fraction"] == 0 and not args.train_infeasible:
                row["skipped"] = "no start state can reach the target (ground truth)"
                lay_doc["edges"][ename] = row
                save_doc(doc, out_path)
                print(f"{lname} {ename}: infeasible, skipped", flush=True)
                continue
            ctx = {
                "graph": g,
                "factory": fac,
                "pool": pool,
                "eval_starts": eval_starts,
                "eval_seed": edge_seed(args.seed, (u, v), "eval"),
                "truth": truth,
            }
            te = time.perf_counter()
            load0 = load()
            if add:  # second pass: only the shaping and horizon variants
                assert prev is not None
                row = prev
                centre = prev["center"]
            else:
                centre = runner.variant(
                    ctx, (u, v), "center", fac.horizon, args.budgets, not args.no_det
                )
            cb = sorted({r["budget"] for r in centre["evals"]})
            p_at = {r["budget"]: r["p_hat"] for r in centre["evals"] if not r["deterministic"]}
            region = short = None
            if p_at.get(cb[1] if len(cb) > 1 else cb[0], 0.0) < args.strong:
                rb = list(args.region_budgets)
                if args.region_extend and p_at[args.budgets[-1]] < args.weak:
                    rb.append(args.region_extend)
                region = runner.variant(ctx, (u, v), "region", fac.horizon, rb, False)
                short = runner.variant(
                    ctx, (u, v), "center", args.short_horizon, [args.short_budget], False
                )
            if add:
                row.update(
                    {
                        "variants_settings_key": key,
                        "region": region,
                        "short_horizon": short,
                        "variants_seconds": round(time.perf_counter() - te, 1),
                        "variants_load_average": {"start": load0, "end": load()},
                    }
                )
            else:
                row.update(
                    {
                        "settings_key": key,
                        "center": centre,
                        "region": region,
                        "short_horizon": short,
                        "seconds": round(time.perf_counter() - te, 1),
                        "load_average": {"start": load0, "end": load()},
                    }
                )
            row["verdict"] = verdict(row)
            lay_doc["edges"][ename] = row
            doc["summary"] = summarise(doc)
            save_doc(doc, out_path)
            print(
                f"{lname} {ename}: {json.dumps(row['verdict'])} [{row.get('seconds')} s, load "
                f"{load0[0]}, total {time.perf_counter() - t_all:.0f} s]",
                flush=True,
            )
    doc["summary"] = summarise(doc)
    doc["wall_seconds_this_invocation"] = round(time.perf_counter() - t_all, 1)
    save_doc(doc, out_path)
    plots(doc, out_path)
    print(json.dumps(doc["summary"], indent=1))


# ----------------------------------------------------------------------------- files
def _points_path(path: Path) -> Path:
    return path.with_name(path.stem + "_points.json")


def save_doc(doc: dict[str, Any], path: Path) -> None:
    """The results without the per-point plot data (indented), and the centre variant's plot
    data (closest points of the failing runs, a few trajectories) compact in
    ``<stem>_points.json``."""
    from spectrl.atomic import atomic_write_text

    slim = json.loads(json.dumps(doc))
    points: dict[str, Any] = {}
    for lname, lay in slim["layouts"].items():
        for ename, row in lay["edges"].items():
            for var in ("center", "region", "short_horizon"):
                for i, ev in enumerate((row.get(var) or {}).get("evals", [])):
                    plot = ev.pop("plot", None)
                    if plot is not None and var == "center":  # the maps draw centre runs only
                        points[f"{lname}|{ename}|{var}|{i}"] = plot
    atomic_write_text(_points_path(path), json.dumps(points, separators=(",", ":")) + "\n")
    atomic_write_text(path, json.dumps(slim, indent=1) + "\n")


def load_doc(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text())
    pp = _points_path(path)
    points = json.loads(pp.read_text()) if pp.exists() else {}
    for key, plot in points.items():
        lname, ename, var, i = key.split("|")
        row = doc["layouts"].get(lname, {}).get("edges", {}).get(ename)
        if row and row.get(var):
            row[var]["evals"][int(i)]["plot"] = plot
    return doc


# ----------------------------------------------------------------------------- verdicts
def _p(var: dict[str, Any], budget: int | None = None, det: bool = False) -> float | None:
    rows = [
        r
        for r in var["evals"]
        if r["deterministic"] == det and (budget is None or r["budget"] == budget)
    ]
    return rows[-1]["p_hat"] if rows else None


def verdict(row: dict[str, Any]) -> dict[str, Any]:
    c, rg, sh = row["center"], row["region"], row["short_horizon"]
    cp = [[r["budget"], r["p_hat"]] for r in c["evals"] if not r["deterministic"]]
    rp = [] if rg is None else [[r["budget"], r["p_hat"]] for r in rg["evals"]]
    all_p = [r["p_hat"] for v in (c, rg, sh) if v is not None for r in v["evals"]]
    return {
        "center_sampled": cp,
        "center_deterministic_final": _p(c, det=True),
        "region_sampled": rp,
        "short_horizon_sampled": None if sh is None else _p(sh),
        "reachable_fraction": row["ground_truth"]["reachable_fraction"],
        "blocks_center": all(p == 0 for _, p in cp) and not _p(c, det=True),
        "blocks_everywhere": all(p == 0 for p in all_p),
    }


def summarise(doc: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"layouts": {}}
    for lname, lay in doc["layouts"].items():
        edges = lay["edges"]
        blocking = [e for e, r in edges.items() if r.get("verdict", {}).get("blocks_everywhere")]
        blocking_c = [e for e, r in edges.items() if r.get("verdict", {}).get("blocks_center")]
        infeasible = [e for e, r in edges.items() if "skipped" in r]

        def p_of(e: str, which: str, edges: dict[str, Any] = edges) -> float:
            r = edges.get(e)
            if r is None:
                return float("nan")
            if r.get("trivial"):
                return 1.0
            if "skipped" in r:
                return 0.0
            vd = r["verdict"]
            if which == "cli":  # the CLI's per-edge budget and settings (first budget)
                return vd["center_sampled"][0][1]
            if which == "center_max_budget":
                return vd["center_sampled"][-1][1]
            vals = [p for _, p in vd["center_sampled"]] + [p for _, p in vd["region_sampled"]]
            vals += [vd["short_horizon_sampled"] or 0.0, vd["center_deterministic_final"] or 0.0]
            return max(vals)

        paths = graph_paths(lay)
        pinfo = []
        for p in paths:
            es = [f"{a}->{b}" for a, b in itertools.pairwise(p)]
            if any(e not in edges for e in es):
                continue
            rowp = {"path": p}
            for which in ("cli", "center_max_budget", "best_variant"):
                ps = [p_of(e, which) for e in es]
                rowp[which] = {
                    "all_edges_positive": all(x > 0 for x in ps),
                    "product_of_independent_estimates": r3(float(np.prod(ps))),
                }
            pinfo.append(rowp)
        out["layouts"][lname] = {
            "edges_done": len(edges),
            "blocking_everywhere": blocking,
            "blocking_center": blocking_c,
            "infeasible_ground_truth": infeasible,
            "paths": pinfo,
            "any_path_all_positive": {
                w: any(x[w]["all_edges_positive"] for x in pinfo)
                for w in ("cli", "center_max_budget", "best_variant")
            }
            if pinfo
            else None,
        }
    return out


def graph_paths(lay: dict[str, Any]) -> list[list[str]]:
    succ: dict[str, list[str]] = {}
    for e in lay["graph_edges"]:
        a, b = e.split("->")
        succ.setdefault(a, []).append(b)
    out: list[list[str]] = []

    def walk(p: list[str]) -> None:
        if p[-1] in lay["finals"]:
            out.append(p)
            return
        for nb in succ.get(p[-1], []):
            walk([*p, nb])

    walk([lay["source"]])
    return out


# ----------------------------------------------------------------------------- plots
def plots(doc: dict[str, Any], out_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = out_path.with_suffix("")
    lays = list(doc["layouts"].items())
    if not lays:
        return
    # 1. success vs budget per edge
    ncol = 3
    nrow = math.ceil(len(lays) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 3.8 * nrow), squeeze=False)
    for ax, (lname, lay) in zip(axes.ravel(), lays, strict=False):
        k = 0
        for ename, r in lay["edges"].items():
            if "center" not in r:
                continue
            col = f"C{k % 10}"
            k += 1
            ev = [x for x in r["center"]["evals"] if not x["deterministic"]]
            b = [x["budget"] / 1000 for x in ev]
            p = [x["p_hat"] for x in ev]
            lo = [x["p_hat"] - x["ci95"][0] for x in ev]
            hi = [x["ci95"][1] - x["p_hat"] for x in ev]
            ax.errorbar(b, p, yerr=[lo, hi], color=col, marker="o", ms=3, capsize=2, label=ename)
            dt = [x for x in r["center"]["evals"] if x["deterministic"]]
            if dt:
                ax.plot([dt[-1]["budget"] / 1000], [dt[-1]["p_hat"]], "x", color=col, ms=7)
            if r.get("region"):
                rv = [x for x in r["region"]["evals"] if not x["deterministic"]]
                ax.plot(
                    [x["budget"] / 1000 for x in rv],
                    [x["p_hat"] for x in rv],
                    "s--",
                    color=col,
                    mfc="none",
                    ms=5,
                    lw=0.8,
                )
            if r.get("short_horizon"):
                sv = r["short_horizon"]["evals"][-1]
                ax.plot([sv["budget"] / 1000 + 4], [sv["p_hat"]], "^", color=col, mfc="none", ms=6)
        ax.set_title(lname, fontsize=9)
        ax.set_xlabel("PPO timesteps (k)")
        ax.set_ylabel("edge success p̂ (sampled)")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(fontsize=6, loc="best")
    for ax in axes.ravel()[len(lays) :]:
        ax.axis("off")
    fig.suptitle(
        "Independent edges: o-line centre shaping (H=1000, 95% Wilson), x deterministic "
        "at the last budget, □ region shaping, △ centre H=300",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(f"{stem}_success.png", dpi=110)
    plt.close(fig)
    # 2. closest approach maps for blocking edges (the two with the largest detour ratio;
    # preferably one on hundred and one on a random layout)
    cands = []
    for lname, lay in lays:
        for ename, r in lay["edges"].items():
            vd = r.get("verdict")
            if not vd or not vd["blocks_center"]:
                continue
            last = [x for x in r["center"]["evals"] if "plot" in x]
            if not last:
                continue
            dr = r["ground_truth"].get("detour_ratio_median") or 0
            cands.append((lname.startswith("hundred"), dr, lname, ename, r, last[-1]))
    cands.sort(key=lambda c: (-c[0], -c[1]))
    picks = [c for c in cands if c[0]][:1] + [c for c in cands if not c[0]][:1]
    for _, _, lname, ename, r, ev in picks:
        closest_map(
            doc, lname, ename, r, ev, Path(f"{stem}_closest_{lname}_{ename.replace('->', '-')}.png")
        )
    # 3. shaping and horizon at the same budget
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4.2))
    xs, ys, xs2, ys2 = [], [], [], []
    for _, lay in lays:
        for _, r in lay["edges"].items():
            if not r.get("short_horizon") or not r.get("region"):
                continue
            b = r["short_horizon"]["evals"][-1]["budget"]
            c = [
                x["p_hat"]
                for x in r["center"]["evals"]
                if x["budget"] == b and not x["deterministic"]
            ]
            rg = [
                x["p_hat"]
                for x in r["region"]["evals"]
                if x["budget"] == b and not x["deterministic"]
            ]
            if c and rg:
                xs.append(c[0])
                ys.append(rg[0])
            if c:
                xs2.append(c[0])
                ys2.append(r["short_horizon"]["evals"][-1]["p_hat"])
    a1.scatter(xs, ys, s=18)
    a1.plot([0, 1], [0, 1], "k:", lw=0.8)
    a1.set_xlabel("centre shaping p̂")
    a1.set_ylabel("region shaping p̂")
    a1.set_title("shaping, same budget, H=1000", fontsize=9)
    a2.scatter(xs2, ys2, s=18, color="C1")
    a2.plot([0, 1], [0, 1], "k:", lw=0.8)
    a2.set_xlabel("centre, H=1000 p̂")
    a2.set_ylabel("centre, H=300 p̂")
    a2.set_title("edge horizon, same budget", fontsize=9)
    for a in (a1, a2):
        a.set_xlim(-0.03, 1.03)
        a.set_ylim(-0.03, 1.03)
        a.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(f"{stem}_shaping_horizon.png", dpi=110)
    plt.close(fig)


def closest_map(
    doc: dict[str, Any], lname: str, ename: str, r: dict[str, Any], ev: dict[str, Any], path: Path
) -> None:
    import matplotlib.pyplot as plt

    import envs
    from envs.rooms.render import draw_layout

    lay = doc["layouts"][lname]
    sc = envs.get_scenario(
        lay["scenario"], **({} if lay["seed"] is None else {"seed": lay["seed"]})
    )
    regions = {
        r["source_region"]: sc.region(r["source_region"]),
        r["target_region"]: sc.region(r["target_region"]),
    }
    pl = ev["plot"]
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    draw_layout(
        sc.layout,
        ax,
        regions=regions,
        trajectories=[np.asarray(t) for t in pl["trajectories"][:3]],
        label_rooms=True,
    )
    pts = np.asarray(pl["closest_points"])
    gc = np.array([np.nan if v is None else v for v in pl["closest_geodesic"]], float)
    gs = np.array([np.nan if v is None else v for v in pl["start_geodesic"]], float)
    ratio = gc / gs
    unreach = ~np.isfinite(ratio)
    sca = ax.scatter(
        pts[~unreach, 0],
        pts[~unreach, 1],
        c=ratio[~unreach],
        cmap="viridis_r",
        vmin=0,
        vmax=1.5,
        s=14,
        zorder=8,
        edgecolors="black",
        linewidths=0.3,
    )
    if unreach.any():
        ax.scatter(
            pts[unreach, 0],
            pts[unreach, 1],
            marker="x",
            color="red",
            s=14,
            zorder=8,
            label="start cannot reach target",
        )
        ax.legend(loc="lower right", fontsize=7)
    tp = r["center"]["target_point"]
    ax.plot(tp[0], tp[1], "*", color="gold", markeredgecolor="black", ms=14, zorder=9)
    fig.colorbar(sca, ax=ax, shrink=0.7, label="geodesic to target: closest point / start")
    ax.set_title(
        f"{lname} {ename}\nclosest approach (by centre distance) of the "
        f"{len(pts)} failing runs after {ev['budget'] // 1000}k steps",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
