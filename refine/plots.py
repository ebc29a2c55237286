"""Pictures of a run, in the style of :mod:`spectrl.draw`: the regions before and after each
accepted refinement with the runs that justified it, and the success after each step.

``regions_step<k>.png``: two panels in the spec's coordinates. Before: the vertex regions, the
part of the plane outside the weak edge's safe set (hatched), the weak edge's evaluation runs
(successes, runs that left the safe set, timeouts) with their reached states. After: the refined
regions (the changed ones outlined thick), the new safe set, and the points the procedure took
the hull of. The legend under the panels names every colour.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from refine.learn import EdgeRollouts
from spectrl.atomic import atomic_path
from spectrl.draw import (
    AVOID_COLOUR,
    DPI,
    FINAL_COLOUR,
    FONT,
    SAFE_COLOUR,
    SOURCE_COLOUR,
    WALL_COLOUR,
    colours,
    fill_mask,
    fill_region,
    graph_roles,
)
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region

Background = Callable[[Any], None]
#: how many runs of the weak edge are drawn
MAX_RUNS = 40
#: past this many regions in the legend, the waypoints (``u~v...``) share one entry
LEGEND_REGIONS = 12


def hull_points(
    procedure: str, ro: EdgeRollouts, g: AbstractGraph, edge: EdgeKey, avoid_k: int = 10
) -> dict[str, np.ndarray]:
    """The points each procedure builds its region from (as :mod:`refine.procedures` does):
    ReachRefine the successful runs' states inside the target, AvoidRefine the last ``avoid_k``
    states of the runs that left the safe set, AddRefine the successful runs' midpoints,
    PastRefine the start states of successful and failing runs."""
    trajs = [np.asarray(t) for t in ro.trajectories]
    ok = np.asarray(ro.success, dtype=bool)
    out: dict[str, np.ndarray] = {}
    if procedure in ("seq_refine", "reach_refine"):
        target = g.vertices[edge[1]]
        pts = [t[target.contains(t)] for t, s in zip(trajs, ok, strict=True) if s]
        if pts:
            out["reached states the hull is taken of"] = np.concatenate(pts)
    if procedure in ("seq_refine", "avoid_refine"):
        tails = [
            t[max(0, int(x) - avoid_k + 1) : int(x) + 1]
            for t, left, x in zip(trajs, ro.left_safe, ro.exit_index, strict=True)
            if left and x >= 0
        ]
        if tails:
            out["unsafe tail states (hull removed)"] = np.concatenate(tails)
    if procedure == "add_refine":
        mids = [t[int(j) // 2] for t, s, j in zip(trajs, ok, ro.reach_index, strict=True) if s]
        if mids:
            out["midpoints of successful runs"] = np.array(mids)
    if procedure == "past_refine" and len(trajs):
        starts = np.array([t[0] for t in trajs])
        out["starts of successful runs"] = starts[ok]
        out["starts of failing runs"] = starts[~ok]
    return out


def plot_refinement(
    before: AbstractGraph,
    after: AbstractGraph,
    path: str | os.PathLike[str],
    bounds: tuple[Sequence[float], Sequence[float]],
    title: str,
    background: Background | None = None,
    trajectories: Sequence[np.ndarray] = (),
    *,
    coords: Sequence[str] | None = None,
    evidence: EdgeRollouts | None = None,
    procedure: str = "",
    avoid_k: int = 10,
) -> bool:
    """Two panels (before / after) of the vertex regions of 2-D graphs, with the weak edge's
    runs (``evidence``) and the points ``procedure`` built its region from; ``False`` if the
    graphs are not 2-D."""
    if before.dim != 2:
        return False
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    changed = {v for v in after.vertices if before.vertices.get(v) != after.vertices[v]}
    roles = {**graph_roles(before), **graph_roles(after)}
    cmap = colours(
        [*before.vertices, *(v for v in after.vertices if v not in before.vertices)], roles
    )
    names = list(coords) if coords else ["x", "y"]
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    fig = Figure(figsize=(11, 5.2 * aspect + 1.6))
    axes = fig.subplots(1, 2)
    handles: dict[str, Any] = {}
    edge = evidence.edge if evidence is not None else None
    for ax, g, label, hl in (
        (axes[0], before, "before", set()),
        (axes[1], after, "after", changed),
    ):
        if background is not None:
            background(ax)
            handles["wall"] = Patch(fc=WALL_COLOUR, label="wall")
        _regions(ax, g, lo, hi, cmap, hl, handles)
        for v in hl & set(before.vertices):  # where the refined regions were
            fill_region(ax, before.vertices[v], cmap[v], lo, hi, alpha=0, lw=1.0, linestyle="--")
            handles["was"] = Line2D([], [], color="0.3", ls="--", label="the region before")
        _unsafe(ax, g, lo, hi, handles, edge if label == "before" else None, before)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel(names[0], fontsize=FONT)
        ax.set_ylabel(names[1], fontsize=FONT)
        ax.tick_params(labelsize=FONT - 1)
    if evidence is not None:
        a, b = evidence.edge
        axes[0].set_title(
            f"before: weak edge {a} → {b}, {evidence.n} runs, success {evidence.p_hat:.2f}",
            fontsize=FONT + 1,
        )
        _runs(axes[0], evidence, handles)
        pts = hull_points(procedure, evidence, before, evidence.edge, avoid_k)
        _points(axes[1], pts, handles)
    else:
        axes[0].set_title("before", fontsize=FONT + 1)
    for Z in trajectories[:MAX_RUNS]:
        axes[1].plot(Z[:, 0], Z[:, 1], "-", color="black", lw=0.5, alpha=0.5, zorder=6)
    axes[1].set_title(f"after: {procedure or 'refined'}", fontsize=FONT + 1)
    fig.suptitle(title, fontsize=FONT + 2)
    handles = fold_waypoints(handles)
    fig.legend(
        handles=list(handles.values()),
        loc="lower center",
        ncol=min(4, max(1, len(handles))),
        fontsize=FONT - 1,
        frameon=False,
    )
    rows = (len(handles) + 3) // 4
    fig.tight_layout(rect=(0, 0.045 * rows + 0.02, 1, 1))
    _save(fig, path, tight=False)
    return True


def _regions(
    ax: Any,
    g: AbstractGraph,
    lo: np.ndarray,
    hi: np.ndarray,
    cmap: dict[str, str],
    highlight: set[str],
    handles: dict[str, Any],
) -> None:
    for name, reg in g.vertices.items():
        if name == g.source and reg.pieces and not reg.pieces[0].is_bounded():
            continue
        thick = name in highlight
        fill_region(ax, reg, cmap[name], lo, hi, alpha=0.3, lw=2.6 if thick else 1.2, zorder=3)
        key = f"region {name}"
        if key not in handles:
            handles[key] = Patch(fc=cmap[name], alpha=0.45, ec=cmap[name], label=f"β({name})")
    if highlight:
        handles["changed"] = Patch(fc="none", ec="black", lw=2.6, label="refined region")


def fold_waypoints(handles: dict[str, Any], most: int = LEGEND_REGIONS) -> dict[str, Any]:
    """The legend's handles with the waypoint regions (names with ``~``, made by AddRefine and
    RouteRefine) folded into one entry once there are more than ``most`` regions: a chain of
    fifty hops would otherwise fill the figure with its legend."""
    regions = [k for k in handles if k.startswith("region ")]
    points = [k for k in regions if "~" in k]
    if len(regions) <= most or not points:
        return handles
    folded = Patch(fc="0.75", alpha=0.45, ec="0.4", label=f"{len(points)} waypoint regions (u~v…)")
    out: dict[str, Any] = {}
    for k, h in handles.items():
        if k not in points:
            out[k] = h
        elif "waypoints" not in out:  # where the first waypoint was
            out["waypoints"] = folded
    return out


def _unsafe(
    ax: Any,
    g: AbstractGraph,
    lo: np.ndarray,
    hi: np.ndarray,
    handles: dict[str, Any],
    edge: EdgeKey | None,
    before: AbstractGraph,
) -> None:
    """Hatch what lies outside the safe set of the weak edge (before) or of every edge whose
    safe set the step changed (after)."""
    universe = Region.universe(g.dim)
    if edge is not None:
        edges = [edge] if edge in g.edges else []
    else:
        edges = [e for e, s in g.edges.items() if before.edges.get(e) != s]
    for e in edges:
        if g.edges[e] == universe:
            continue
        # cell by cell: a refined safe set's complement can need thousands of pieces
        safe = g.edges[e]
        # the lambda is called before the loop moves on, so it sees this safe set
        fill_mask(ax, lambda X: ~safe.contains(X), AVOID_COLOUR, lo, hi)  # noqa: B023
        handles["unsafe"] = Patch(
            fc="none", ec=AVOID_COLOUR, hatch="////", label="outside the edge's safe set (AVOID)"
        )


def _runs(ax: Any, ro: EdgeRollouts, handles: dict[str, Any]) -> None:
    """The weak edge's evaluation runs, coloured by outcome, with reached and exit states."""
    styles = {
        "success": (SOURCE_COLOUR, "run reaching the target"),
        "left": (FINAL_COLOUR, "run leaving the safe set"),
        "timeout": ("0.5", "run timing out"),
    }
    for k, t in enumerate(ro.trajectories[:MAX_RUNS]):
        kind = "success" if ro.success[k] else ("left" if ro.left_safe[k] else "timeout")
        colour, label = styles[kind]
        Z = np.asarray(t)
        ax.plot(Z[:, 0], Z[:, 1], "-", color=colour, lw=0.6, alpha=0.6, zorder=5)
        handles.setdefault(kind, Line2D([], [], color=colour, lw=1.0, label=label))
    reached = ro.reached_states
    if len(reached):
        ax.plot(
            reached[:, 0],
            reached[:, 1],
            "o",
            ms=3,
            mfc=SOURCE_COLOUR,
            mec="black",
            mew=0.4,
            zorder=7,
        )
        handles["reached"] = Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=4,
            mfc=SOURCE_COLOUR,
            mec="black",
            label="state where a run reached the target",
        )
    ex = ro.exit_states
    if len(ex):
        ax.plot(ex[:, 0], ex[:, 1], "x", ms=4, color=FINAL_COLOUR, zorder=7)
        handles["exit"] = Line2D(
            [], [], ls="", marker="x", color=FINAL_COLOUR, label="first state outside the safe set"
        )


def _points(ax: Any, pts: dict[str, np.ndarray], handles: dict[str, Any]) -> None:
    marks = ["P", "o", "s", "D"]
    for k, (label, P) in enumerate(pts.items()):
        if not len(P):
            continue
        colour = FINAL_COLOUR if "fail" in label or "unsafe" in label else "black"
        ax.plot(
            P[:, 0],
            P[:, 1],
            marks[k % 4],
            ms=3,
            mfc=colour,
            mec="white",
            mew=0.3,
            alpha=0.8,
            zorder=7,
        )
        handles[label] = Line2D(
            [],
            [],
            ls="",
            marker=marks[k % 4],
            ms=5,
            mfc=colour,
            mec="white",
            label=f"{label} ({len(P)})",
        )


def plot_success(
    history: Sequence[dict[str, Any]],
    path: str | os.PathLike[str],
    threshold: float | None = None,
    target: str = "",
) -> None:
    """End-to-end success (measured) and the product of the edge estimates after each stage,
    with 95% intervals, against the accepted step (0: the coarse specification); the threshold
    ``p`` as a dashed line."""
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(history))
    for key, label, colour in (
        ("end_to_end", "end-to-end success (measured, 95% CI)", "tab:blue"),
        ("product", "product of edge estimates (95% band)", SAFE_COLOUR),
    ):
        y = np.array([h[key] for h in history])
        ci = np.array([h[f"{key}_ci"] for h in history]).reshape(len(history), 2)
        ax.plot(x, y, "o-", label=label, color=colour)
        ax.fill_between(x, ci[:, 0], ci[:, 1], alpha=0.15, color=colour)
    if threshold is not None:
        ax.axhline(threshold, ls="--", color=FINAL_COLOUR, lw=1, label=f"threshold p = {threshold}")
    ticks = [
        h["label"].replace("step ", "").replace(": ", "\n") if k else f"0\n{h['label']}"
        for k, h in enumerate(history)
    ]
    ax.set_xticks(x, ticks, fontsize=FONT - 1)
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel("accepted refinement step (0: the coarse specification)", fontsize=FONT)
    ax.set_ylabel("success probability", fontsize=FONT)
    ax.set_title(f"{target}: success after each verified refinement".strip(": "), fontsize=FONT + 1)
    ax.grid(alpha=0.3)
    # below the axes: inside, it covered the points of a run whose success stays low
    fig.legend(loc="outside lower center", ncol=2, fontsize=FONT - 1, frameon=False)
    _save(fig, path, tight=False)


def _save(fig: Figure, path: str | os.PathLike[str], tight: bool = True) -> None:
    if tight:
        fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
