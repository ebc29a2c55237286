"""Edge tasks: one abstract-graph edge ``u → v`` as a vectorised reach-avoid task.

Per transition ``s → s'`` (``s`` is safe: episodes end at the first unsafe state):

* ``s' ∈ β(v)``: reached -- reward ``progress + reach_bonus``, terminated (the target's state
  need not be safe, as in the monitor convention of :mod:`spectrl.graph`);
* else ``s' ∉ β(u → v)``: left the safe set -- reward ``progress + unsafe_penalty``, terminated;
* else: reward ``progress = progress_scale * (d(s) - d(s'))``, ``d`` the signed distance to
  ``β(v)`` (per polytope piece the largest normalised row violation, min over pieces).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from envs.types import BoolArray, FloatArray
from spectrl.errors import LearnError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region

SHAPINGS = ("region", "center")


def _pieces_rows(region: Region) -> list[tuple[FloatArray, FloatArray]]:
    out = []
    for p in region.pieces:
        A, b = p.A_float, p.b_float
        norms = np.linalg.norm(A, axis=1)
        keep = norms > 0
        out.append((A[keep] / norms[keep, None], b[keep] / norms[keep]))
    return out


def _outside_distance(rows: list[tuple[FloatArray, FloatArray]], points: FloatArray) -> FloatArray:
    """Distance outside the union of polytopes given by normalised rows (a lower bound, exact on a
    face's normal cone; negative inside): ``-spectrl.semantics.signed_distance`` with the rows
    normalised once, since it runs on every environment step; ``+inf`` for the empty union."""
    X = np.asarray(points, dtype=np.float64)
    best = np.full(len(X), np.inf)
    for A, b in rows:
        d = np.full(len(X), -np.inf) if len(b) == 0 else np.max(X @ A.T - b, axis=1)
        best = np.minimum(best, d)
    return best


def target_point(region: Region, bounds: tuple[FloatArray, FloatArray] | None = None) -> FloatArray:
    """A centre of ``region`` (Chebyshev centre of its roomiest piece), clipped to ``bounds``."""
    reg = region
    if bounds is not None:
        lo, hi = bounds
        reg = region.intersect(Region.box([float(v) for v in lo], [float(v) for v in hi]))
    try:
        c, r = reg.chebyshev()
    except Exception as exc:  # LP failure or empty region
        raise LearnError(f"cannot centre the target region: {exc}") from exc
    c = np.asarray(c, dtype=np.float64)
    if not np.all(np.isfinite(c)) or not np.isfinite(r) or r < 0:
        raise LearnError(
            f"the target region has no finite centre (radius {r}); give the factory bounds"
        )
    return c


@dataclass(frozen=True, eq=False)
class EdgeTask:
    """The reach-avoid task of ``edge`` (callable as a :data:`envs.edge.TaskFn`)."""

    edge: EdgeKey
    target: Region
    safe: Region
    target_point: FloatArray
    reach_bonus: float = 10.0
    unsafe_penalty: float = -10.0
    progress_scale: float = 1.0
    #: "region": signed distance to β(v); "center": distance to the target point (the paper's
    #: rooms observe the distance to the goal, and a centre inside an unreachable part of the
    #: goal is exactly what ReachRefine repairs)
    shaping: str = "region"
    _rows: list[tuple[FloatArray, FloatArray]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.target.dim != self.safe.dim:
            raise LearnError(
                f"edge {self.edge}: target has dimension {self.target.dim}, "
                f"safe set {self.safe.dim}"
            )
        if self.shaping not in SHAPINGS:
            raise LearnError(
                f"edge {self.edge}: shaping must be one of {SHAPINGS}, got {self.shaping!r}"
            )
        object.__setattr__(self, "_rows", _pieces_rows(self.target))
        object.__setattr__(self, "target_point", np.asarray(self.target_point, np.float64))

    @classmethod
    def from_graph(
        cls,
        graph: AbstractGraph,
        edge: EdgeKey,
        bounds: tuple[FloatArray, FloatArray] | None = None,
        **params: Any,
    ) -> EdgeTask:
        if edge not in graph.edges:
            raise LearnError(f"{edge[0]!r} -> {edge[1]!r} is not an edge of the graph")
        target = graph.vertices[edge[1]]
        return cls(edge, target, graph.edges[edge], target_point(target, bounds), **params)

    @property
    def dim(self) -> int:
        return self.target.dim

    def distance(self, points: FloatArray) -> FloatArray:
        if self.shaping == "center":
            out: FloatArray = np.linalg.norm(np.asarray(points) - self.target_point, axis=1)
            return out
        return _outside_distance(self._rows, points)

    def params(self) -> dict[str, Any]:
        return {
            "reach_bonus": self.reach_bonus,
            "unsafe_penalty": self.unsafe_penalty,
            "progress_scale": self.progress_scale,
            "shaping": self.shaping,
        }

    def step(
        self, prev_states: FloatArray, states: FloatArray
    ) -> tuple[FloatArray, BoolArray, BoolArray]:
        """``(reward, terminated, reached)`` of a transition batch."""
        d0 = np.maximum(self.distance(prev_states), 0.0)
        d1 = np.maximum(self.distance(states), 0.0)
        reward = self.progress_scale * (d0 - d1)
        reached = self.target.contains(states)
        unsafe = ~reached & ~self.safe.contains(states)
        reward = reward + self.reach_bonus * reached + self.unsafe_penalty * unsafe
        return reward, reached | unsafe, reached

    def __call__(self, prev_states: FloatArray, states: FloatArray) -> tuple[FloatArray, BoolArray]:
        reward, done, _ = self.step(prev_states, states)
        return reward, done
