"""RouteRefine on its own: explore one blocking edge of hundred, place the waypoints, learn the
chain of hops with DiRL, report every hop's estimate and the chain's end-to-end success.

Run: ``python benchmarks/route_chain.py [--seed S] [--edge M1,M3] [--room 5,1[;6,1...]]``. The
edge's start states are drawn uniformly from the named rooms of its source (``--room``, one or
several separated by ``;``), as if the edge into the source had arrived there; several rooms
make the first hop leave a multi-room source. ``--label`` names the row (e.g. the placement
version measured). Results: ``benchmarks/results/route_chain.json`` (one row per
run, with the load average: the machine is shared).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable, Container, Iterator
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _boxes(route: Any, task: Any, starts: np.ndarray, cfg: Any) -> tuple[list[Any], dict[str, Any]]:
    """The waypoint boxes, through ``waypoint_boxes`` where it exists (an older checkout: one box
    per point, all ``half`` wide)."""
    import refine.explore as ex

    if hasattr(ex, "waypoint_boxes"):
        out: tuple[list[Any], dict[str, Any]] = ex.waypoint_boxes(route, task, starts, cfg)
        return out
    path = ex.shortcut(route, task)
    half = route.archive.size * cfg.width
    wps = ex.place_waypoints(route, path, cfg.max_hop, half, starts)
    return [[(w, half)] for w in wps], {}


def setup(
    edge: tuple[str, str], rooms: list[tuple[int, int]], seed: int
) -> tuple[Any, Any, Any, Any, np.ndarray]:
    """Hundred's graph, the source region of ``rooms``, a factory starting there, the edge's
    task and 50 start states drawn uniformly from the rooms."""
    import envs
    from envs.scenarios import spec_for
    from refine.learn.task import EdgeTask
    from spectrl.regions import Region

    g = spec_for("hundred").compile()
    boxes = [(np.array(r) * 10.0 + 1.0, np.array(r) * 10.0 + 7.0) for r in rooms]
    src = Region.boxes(
        ([Fraction(int(v)) for v in lo], [Fraction(int(v)) for v in hi]) for lo, hi in boxes
    )
    f = envs.edge_env_factory("hundred", initial=src)
    task = EdgeTask.from_graph(g, edge, f.bounds, shaping="region")
    rng = np.random.default_rng(seed)
    which = rng.integers(len(boxes), size=50)
    starts = np.array([rng.uniform(*boxes[k]) for k in which])
    return g, src, f, task, starts


def explored_candidate(edge_text: str, rooms_text: str, seed: int) -> tuple[Any, Any, Any, Any]:
    """RouteRefine's candidate for hundred's ``edge_text`` (``"M1,M3"``) from 50 start states in
    ``rooms_text`` (``"5,1;4,1"``), as the chain benchmarks compare arms on it: the edge, its
    source region, the factory and the candidate."""
    from refine.explore import ExploreConfig
    from refine.procedures import Candidate
    from refine.routing import explore_refine

    edge = tuple(edge_text.split(","))
    rooms = [tuple(int(v) for v in r.split(",")) for r in rooms_text.split(";")]
    g, src, f, _task, starts = setup(edge, rooms, seed)  # type: ignore[arg-type]
    cand = explore_refine(g, edge, [s[None] for s in starts], f, ExploreConfig(), seed)
    assert isinstance(cand, Candidate), cand
    return edge, src, f, cand


def placed(target: str, layout: int, edge: tuple[str, str], seed: int) -> dict[str, Any]:
    """``edge`` of a target's own spec explored once from 50 of its initial states and its
    waypoints placed: the graph, factory, task, waypoint boxes, details and entry waypoint."""
    from refine.app import resolve
    from refine.explore import ExploreConfig, explore, waypoint_boxes
    from refine.learn.task import EdgeTask

    tgt = resolve(target, layout)
    g, f = tgt.graph, tgt.factory
    task = EdgeTask.from_graph(g, edge, f.bounds, shaping="region")
    starts = f.initial_states(np.random.default_rng(seed), 50)
    cfg = ExploreConfig()
    route = explore(f, task, [s[None] for s in starts], cfg, seed)
    assert route is not None, "exploration found no route"
    boxes, details = waypoint_boxes(route, task, starts, cfg)
    entry = (np.asarray(details["entry"]), route.archive.size * cfg.width)
    return {
        "graph": g,
        "factory": f,
        "task": task,
        "boxes": boxes,
        "details": details,
        "entry": entry,
    }


def chain_graph(graph: Any, chain: list[Any], edge: tuple[str, str], src: Any) -> Any:
    """The graph of ``chain`` alone (from ``edge``'s source, whose region is ``src``)."""
    from spectrl.graph import AbstractGraph

    return AbstractGraph(
        2,
        {v: (src if v == edge[0] else graph.vertices[v]) for e in chain for v in e},
        {e: graph.edges[e] for e in chain},
        edge[0],
        frozenset({edge[1]}),
    )


def chain_config(timesteps: int, seed: int) -> Any:
    """How the chain benchmarks learn a chain: the run's defaults (sampled actions, a stop at
    0.99 confirmed by 300 rollouts, centre shaping) with 300 rollouts per estimate."""
    from refine.learn import LearnConfig

    return LearnConfig(
        edge_timesteps=timesteps,
        n_eval=300,
        n_path_eval=300,
        seed=seed,
        deterministic=False,
        stop_at=0.99,
        confirm=300,
        shaping="center",
    )


def learn_chain(
    cand: Any,
    edge: tuple[str, str],
    src: Any,
    f: Any,
    conf: Any,
    switches: Any = (),
    executor: Any = None,
) -> dict[str, Any]:
    """A candidate's new edges learned alone by DiRL (from ``edge``'s source, region
    ``src``; ``executor``: parallel chains train on its workers): per hop its estimate, the
    shares of any switch, product, end to end, timesteps and seconds."""
    from refine.learn import get_learner

    sub = chain_graph(cand.graph, list(cand.route), edge, src)
    t0 = time.perf_counter()
    res = get_learner("dirl", conf).learn(sub, f, switches=switches, executor=executor)
    est = res.estimates
    return {
        "description": cand.description,
        "hops": [[a, b, round(est[(a, b)], 3) if (a, b) in est else None] for a, b in cand.route],
        "hop_timesteps": [res.timesteps.get((a, b)) for a, b in cand.route],
        "shares": {u: np.round(s, 3).tolist() for u, s in res.shares.items()},
        "product": round(res.product, 3),
        "end_to_end": None if res.end_to_end is None else round(res.end_to_end.p_hat, 3),
        "timesteps": res.total_timesteps,
        "learn_seconds": round(time.perf_counter() - t0, 1),
    }


@contextmanager
def retasked(change: Callable[[Any], Any], edges: Container[Any]) -> Iterator[None]:
    """Inside, the learners' task of each edge in ``edges`` is ``change(task)``."""
    from refine.learn.task import EdgeTask

    real = EdgeTask.from_graph.__func__  # type: ignore[attr-defined]

    def changed(cls: Any, graph: Any, e: Any, bounds: Any = None, **params: Any) -> Any:
        t = real(cls, graph, e, bounds, **params)
        return change(t) if e in edges else t

    EdgeTask.from_graph = classmethod(changed)  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        EdgeTask.from_graph = classmethod(real)  # type: ignore[method-assign,assignment]


def run(
    edge: tuple[str, str],
    rooms: list[tuple[int, int]],
    seed: int,
    timesteps: int,
    funnel: bool = False,
    restarts: int = 0,
    learn_options: dict[str, Any] | None = None,
    keep: dict[str, Any] | None = None,
    ahead: bool = False,
) -> dict[str, Any]:
    """One chain learned; ``keep``, if given, receives its ``graph``, ``factory`` and
    learning ``result``."""
    from refine.explore import ExploreConfig, explore
    from refine.learn import LearnConfig, learn
    from refine.procedures import Candidate
    from refine.routing import route_refine

    g, src, f, task, starts = setup(edge, rooms, seed)
    cfg = ExploreConfig(funnel=True) if funnel else ExploreConfig()
    t0 = time.perf_counter()
    route = explore(f, task, [s[None] for s in starts], cfg, seed)
    assert route is not None, "exploration found no route"
    boxes_, info = _boxes(route, task, starts, cfg)
    wps = np.array([b[0][0] for b in boxes_])
    halves = np.array([b[0][1] for b in boxes_])
    cand = route_refine(g, edge, wps, halves)
    if ahead:  # each waypoint also holds every later box: an overshooting run has reached it
        boxes_ = [[b for later in boxes_[k:] for b in later] for k in range(len(boxes_))]
    if any(len(b) > 1 for b in boxes_):
        from refine.routing import route_refine_boxes

        cand = route_refine_boxes(g, edge, boxes_)
    assert isinstance(cand, Candidate)
    explore_s = time.perf_counter() - t0
    chain = [e for e in cand.route]
    sub = chain_graph(cand.graph, chain, edge, src)
    conf = LearnConfig(
        edge_timesteps=timesteps,
        n_eval=300,
        n_path_eval=300,
        seed=seed,
        restarts=restarts,
        **(learn_options or {}),
    )
    t1 = time.perf_counter()
    # a waypoint that also holds later boxes is still aimed at its own box's centre
    points = {w: boxes_[k][0][0] for k, w in enumerate(v for _, v in chain[:-1])} if ahead else {}
    aims = {e: np.asarray(points[e[1]], np.float64) for e in chain if e[1] in points}
    with retasked(lambda t: dataclasses.replace(t, target_point=aims[t.edge]), aims):
        res = learn(sub, f, "dirl", conf)
    if keep is not None:
        keep.update(graph=sub, factory=f, result=res)
    return {
        "edge": list(edge),
        "rooms": [list(r) for r in rooms],
        "seed": seed,
        "timesteps_per_edge": timesteps,
        "restarts": restarts,
        "ahead": ahead,
        "learn_options": learn_options or {},
        "exploration_steps": route.steps,
        "waypoints": np.round(wps, 2).tolist(),
        "half_widths": np.round(halves, 3).tolist(),
        "hop_sight": info.get("hop_sight"),
        "hop_room": info.get("hop_room"),
        "funnel": info.get("funnel"),
        "hops": [
            [a, b, None if (a, b) not in res.rollouts else round(res.rollouts[(a, b)].p_hat, 3)]
            for a, b in chain
        ],
        "hop_timesteps": [res.timesteps.get(e, 0) for e in chain],
        "product": round(res.product, 3),
        "end_to_end": None if res.end_to_end is None else round(res.end_to_end.p_hat, 3),
        "explore_seconds": round(explore_s, 1),
        "learn_seconds": round(time.perf_counter() - t1, 1),
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


def _options(a: argparse.Namespace) -> dict[str, Any]:
    """The LearnConfig options of the command line."""
    return {
        "deterministic": not a.stochastic,
        "stop_at": a.stop_at,
        "confirm": a.confirm,
        "shaping": a.shaping,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edge", default="M1,M3")
    ap.add_argument("--room", default="5,1")
    ap.add_argument("--timesteps", type=int, default=80_000)
    ap.add_argument("--label", default="")
    ap.add_argument("--funnel", action="store_true", help="branch the first waypoints")
    ap.add_argument("--restarts", type=int, default=0, help="retrain weak hops from new seeds")
    ap.add_argument("--ahead", action="store_true", help="each waypoint holds the later boxes")
    ap.add_argument("--shaping", default="region", choices=("region", "center"))
    ap.add_argument("--stochastic", action="store_true", help="evaluate with sampled actions")
    ap.add_argument("--stop-at", type=float, default=0.98, help="a hop's early stop")
    ap.add_argument("--confirm", type=int, default=0, help="rollouts confirming a hop's stop")
    ap.add_argument("--sizes", default="", help="waypoint box sizes tried, e.g. 2,1")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/route_chain.json")
    a = ap.parse_args()
    import refine.waypoints as wp

    if a.sizes:  # the placement's box sizes (fractions of the cell-sized half-width)
        wp.SIZES = tuple(float(x) for x in a.sizes.split(","))
    u, v = a.edge.split(",")
    rooms = [(int(r.split(",")[0]), int(r.split(",")[1])) for r in a.room.split(";")]
    row = {
        "label": a.label,
        "sizes": list(wp.SIZES),
        **run((u, v), rooms, a.seed, a.timesteps, a.funnel, a.restarts, _options(a), None, a.ahead),
    }
    print(json.dumps(row), flush=True)
    doc = json.loads(a.out.read_text()) if a.out.exists() else {"rows": []}
    doc["rows"].append(row)
    from spectrl.atomic import atomic_write_text

    atomic_write_text(a.out, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
