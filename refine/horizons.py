"""Hop horizons: how many steps each of RouteRefine's hops gets.

A hop runs between two waypoint boxes a few steps apart along a line in explored space, yet
with the environment's horizon (1000 steps in the hundred rooms) a run that misses its box
wanders for all of them: in training such episodes are most of the timesteps, and a check of a
half-learned hop rolled its failing runs out for 1000 steps each, most of an edge's cost
(docs/DESIGN.md §7d). So each hop gets ``factor`` times the steps a straight run at the edge's
runs' speed needs between the farthest points of its two boxes, at least :data:`HOP_MIN` and
at most the environment's horizon. The horizon is the learner's setting, never the spec's: it
changes no region and no certificate, and a run cut short counts as a failure, so estimates
and end-to-end success only err low.

The candidate records them (``details["horizons"]``, ``[u, v, steps]`` rows) and an accepted
step keeps them in its certified ``info`` for the later steps and the saved policies.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from envs.types import FloatArray
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey

#: the fewest steps a hop gets: room for a run that turns a few times on its way
HOP_MIN = 50


def run_speed(trajectories: Iterable[FloatArray]) -> float | None:
    """About the distance a run covers per step: the 90th percentile of the step lengths of
    ``trajectories`` that move at all (stalled steps and a route's few joins do not count)."""
    zs = [np.asarray(z, np.float64) for z in trajectories]
    d = np.concatenate([np.empty(0), *(np.linalg.norm(np.diff(z, axis=0), axis=1) for z in zs)])
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.quantile(d, 0.9)) if len(d) else None


def hop_horizons(
    g: AbstractGraph, edges: Sequence[EdgeKey], speed: float, factor: float, horizon: int
) -> list[list[Any]]:
    """``[u, v, steps]`` per edge: ``factor`` times the straight-run steps between the farthest
    points of the bounding boxes of ``β(u)`` and ``β(v)`` at ``speed``, within
    ``[HOP_MIN, horizon]``."""
    out: list[list[Any]] = []
    for u, v in edges:
        lo_u, hi_u = g.vertices[u].bounding_box()
        lo_v, hi_v = g.vertices[v].bounding_box()
        far = float(np.linalg.norm(np.maximum(np.abs(hi_v - lo_u), np.abs(hi_u - lo_v))))
        steps = factor * far / speed if speed > 0 else math.inf
        h = horizon if not math.isfinite(steps) else min(horizon, max(HOP_MIN, math.ceil(steps)))
        out.append([u, v, int(h)])
    return out


def as_horizons(rows: Any, where: str = "horizons") -> dict[EdgeKey, int]:
    """``[u, v, steps]`` rows (a candidate's or a certified step's) as a mapping."""
    try:
        out = {(str(u), str(v)): int(h) for u, v, h in rows}
    except (TypeError, ValueError) as exc:
        raise LearnError(f"{where}: not a list of [u, v, steps] rows ({exc})") from exc
    if any(h < 1 for h in out.values()):
        raise LearnError(f"{where}: every horizon must be at least 1 step")
    return out


def chain_horizons(steps: Sequence[Mapping[str, Any]]) -> dict[EdgeKey, int]:
    """The hop horizons recorded by the accepted steps of a certified chain (``info.horizons``;
    a later step's win)."""
    out: dict[EdgeKey, int] = {}
    for k, st in enumerate(steps):
        rows = st.get("info", {}).get("horizons")
        if rows is not None:
            out.update(as_horizons(rows, f"step {k + 1}: info.horizons"))
    return out


def candidate_horizons(cand: Any) -> dict[EdgeKey, int]:
    """The hop horizons a candidate brings (none but RouteRefine's)."""
    rows = getattr(cand, "details", {}).get("horizons")
    return {} if rows is None else as_horizons(rows, f"{cand.procedure}: horizons")
