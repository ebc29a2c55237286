"""Pictures: an abstract graph as a layered DAG, and named 2-D regions (unions of polytopes),
in one style shared by every picture of the toolkit (``envs.pictures``, the rooms renderer and a
run's pictures): the source and start regions green, final and goal regions red, regions to
avoid black and hatched, every other region a colour fixed by its name, safe sets orange.

Both write PNGs atomically. Figures are made with ``matplotlib.figure.Figure`` directly (Agg
rendering, no pyplot): no display, no global backend switch, nothing left open.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from scipy.spatial import ConvexHull, HalfspaceIntersection

from spectrl.atomic import atomic_path
from spectrl.errors import SpecError
from spectrl.graph import AbstractGraph
from spectrl.regions import Polytope, Region

# ----------------------------------------------------------------------------- style
SOURCE_COLOUR = "tab:green"
FINAL_COLOUR = "tab:red"
AVOID_COLOUR = "black"
SAFE_COLOUR = "tab:orange"
WALL_COLOUR = "0.35"
#: the colours of the other regions (none of the role colours above)
PALETTE = (
    "tab:blue",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "navy",
    "darkgoldenrod",
    "teal",
    "indigo",
)
AVOID_PREFIXES = ("avoid", "unsafe", "danger", "wall", "obstacle", "center_")
DPI = 150
FONT = 9


def is_avoid(name: str) -> bool:
    return name.lower().startswith(AVOID_PREFIXES)


def region_colour(name: str, role: str | None = None) -> str:
    """The colour of a region in every picture: by its role (``"source"``, ``"final"``), else
    by its name (``START*``/``INIT*`` green, ``GOAL*`` red, avoided regions black), else a
    palette colour fixed by the name."""
    low = name.lower()
    if role == "source" or (role is None and low.startswith(("start", "init"))):
        return SOURCE_COLOUR
    if role == "final" or (role is None and low.startswith("goal")):
        return FINAL_COLOUR
    if is_avoid(name):
        return AVOID_COLOUR
    return PALETTE[zlib.crc32(name.encode()) % len(PALETTE)]


def colours(names: Iterable[str], roles: Mapping[str, str] | None = None) -> dict[str, str]:
    """:func:`region_colour` of each name, with the palette colours made distinct within one
    picture (a name whose colour is taken gets the next free one)."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for n in names:
        c = region_colour(n, (roles or {}).get(n))
        if c in PALETTE:
            k = PALETTE.index(c)
            for i in range(len(PALETTE)):
                if PALETTE[(k + i) % len(PALETTE)] not in taken:
                    c = PALETTE[(k + i) % len(PALETTE)]
                    break
        out[n] = c
        taken.add(c)
    return out


def graph_roles(graph: AbstractGraph) -> dict[str, str]:
    return {
        v: "source" if v == graph.source else ("final" if v in graph.finals else "vertex")
        for v in graph.vertices
    }


# ----------------------------------------------------------------------------- graphs
def layers(graph: AbstractGraph) -> dict[str, int]:
    """Longest-path depth from the roots: every edge points to a deeper layer."""
    order = graph.topological_order()
    if order is None:
        raise SpecError(f"cannot lay out a graph with a cycle {graph.find_cycle()}")
    depth = dict.fromkeys(order, 0)
    for u in order:
        for v in graph.successors(u):
            depth[v] = max(depth[v], depth[u] + 1)
    return depth


def draw_graph(
    graph: AbstractGraph,
    path: str | os.PathLike[str],
    title: str | None = None,
    p: Mapping[tuple[str, str], float] | None = None,
    threshold: float | None = None,
) -> None:
    """Vertices by name in layers (source left, green; finals red with a double border);
    edges with a constrained safe set dashed orange, unconstrained ones grey; ``p``: each
    edge's success estimate written on it (red when below ``threshold``); a legend."""
    depth = layers(graph)
    by_layer: dict[int, list[str]] = {}
    for v in graph.vertices:  # insertion order keeps siblings in formula order
        by_layer.setdefault(depth[v], []).append(v)
    pos: dict[str, tuple[float, float]] = {}
    for d, vs in by_layer.items():
        for k, v in enumerate(vs):
            pos[v] = (2.6 * d, (len(vs) - 1) / 2 - k)
    width = max(5.0, 2.0 + 2.6 * len(by_layer))
    height = max(3.0, 1.2 * max(len(vs) for vs in by_layer.values()) + 1.6)
    fig = Figure(figsize=(width, height))
    ax = fig.subplots()
    boxes = _vertex_boxes(ax, graph, pos)
    _edges(ax, graph, pos, boxes, p, threshold)
    xs = [q[0] for q in pos.values()]
    ys = [q[1] for q in pos.values()]
    ax.set_xlim(min(xs) - 1.3, max(xs) + 1.3)
    ax.set_ylim(min(ys) - 0.9, max(ys) + 0.8)
    ax.axis("off")
    ax.legend(
        handles=_graph_legend(p is not None),
        loc="lower center",
        ncol=3,
        fontsize=FONT - 1,
        bbox_to_anchor=(0.5, -0.02),
        frameon=False,
    )
    if title:
        ax.set_title(title, fontsize=FONT + 1)
    _save(fig, path)


def _vertex_boxes(
    ax: Any, graph: AbstractGraph, pos: Mapping[str, tuple[float, float]]
) -> dict[str, Any]:
    """The vertices as named boxes: the source green, finals red with a thick border."""
    boxes: dict[str, Any] = {}
    for v, (x, y) in pos.items():
        final = v in graph.finals
        face = "#dff5d8" if v == graph.source else ("#fde0dd" if final else "white")
        boxes[v] = ax.text(
            x,
            y,
            v,
            ha="center",
            va="center",
            fontsize=FONT + 1,
            bbox={
                "boxstyle": "round,pad=0.5",
                "fc": face,
                "ec": "black",
                "lw": 2.4 if final else 1.0,
            },
            zorder=6,
        )
    return boxes


def _edges(
    ax: Any,
    graph: AbstractGraph,
    pos: Mapping[str, tuple[float, float]],
    boxes: Mapping[str, Any],
    p: Mapping[tuple[str, str], float] | None,
    threshold: float | None,
) -> None:
    """Arrows from box to box (dashed orange: a safe-set constraint), with the estimates."""
    universe = Region.universe(graph.dim)
    for (u, v), safe in graph.edges.items():
        free = safe == universe
        ax.annotate(
            "",
            xy=pos[v],
            xytext=pos[u],
            arrowprops={
                "arrowstyle": "-|>",
                "color": "0.45" if free else SAFE_COLOUR,
                "linestyle": "-" if free else "--",
                "patchA": boxes[u].get_bbox_patch(),
                "patchB": boxes[v].get_bbox_patch(),
                "shrinkA": 2,
                "shrinkB": 2,
                "lw": 1.4,
            },
        )
        if p is not None and (u, v) in p:
            low = threshold is not None and p[(u, v)] < threshold
            (x0, y0), (x1, y1) = pos[u], pos[v]
            ax.text(
                (x0 + x1) / 2,
                (y0 + y1) / 2,
                f"{p[(u, v)]:.2f}",
                ha="center",
                va="center",
                fontsize=FONT - 1,
                color=FINAL_COLOUR if low else "black",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.9},
                zorder=5,
            )


def _graph_legend(with_p: bool) -> list[Patch | Line2D]:
    out: list[Patch | Line2D] = [
        Patch(fc="#dff5d8", ec="black", label="source"),
        Patch(fc="#fde0dd", ec="black", lw=2.4, label="final"),
        Line2D([], [], color="0.45", lw=1.4, label="edge, no safe-set constraint"),
        Line2D([], [], color=SAFE_COLOUR, lw=1.4, ls="--", label="edge with a safe set (avoid)"),
    ]
    if with_p:
        out.append(
            Patch(
                fc="white", ec="none", label="0.87 on an edge: its success estimate (red: below p)"
            )
        )
    return out


# ----------------------------------------------------------------------------- regions
def polygon(p: Polytope, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Vertices (counter-clockwise) of a 2-D polytope clipped to the box ``[lo, hi]``; ``None``
    when the clipped piece has no interior (strict rows are drawn as closed)."""
    clipped = p.intersect(Polytope.box(list(lo), list(hi)))
    centre, radius = clipped.chebyshev()
    if not radius > 1e-9:
        return None
    halfspaces = np.hstack([clipped.A_float, -clipped.b_float[:, None]])
    pts = HalfspaceIntersection(halfspaces, centre).intersections
    hull = ConvexHull(pts)
    return np.asarray(pts[hull.vertices])


#: cells per side of the grid :func:`fill_mask` draws a region on
MASK_CELLS = 400


def fill_mask(
    ax: Any,
    inside: Callable[[np.ndarray], np.ndarray],
    colour: str,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    alpha: float = 0.55,
    hatch: str = "////",
    zorder: float = 2,
) -> None:
    """Hatch the cells of a grid over ``[lo, hi]`` whose centres ``inside`` (points to booleans)
    accepts: how a region too large to write as pieces is drawn (a picture, not a subset
    decision; the grid's cell is the picture's resolution)."""
    xs = np.linspace(lo[0], hi[0], MASK_CELLS)
    ys = np.linspace(lo[1], hi[1], MASK_CELLS)
    X, Y = np.meshgrid(xs, ys)
    mask = np.asarray(inside(np.column_stack([X.ravel(), Y.ravel()])), dtype=float)
    if not mask.any():
        return
    cs = ax.contourf(
        X,
        Y,
        mask.reshape(X.shape),
        levels=[0.5, 1.5],
        colors="none",
        hatches=[hatch],
        alpha=alpha,
        zorder=zorder,
    )
    cs.set_edgecolor(colour)
    cs.set_linewidth(0)


def fill_region(
    ax: Any,
    region: Region,
    colour: str,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    alpha: float = 0.3,
    lw: float = 1.2,
    hatch: str | None = None,
    zorder: float = 3,
    linestyle: str = "-",
) -> np.ndarray | None:
    """Fill every piece of a 2-D region clipped to ``[lo, hi]`` (hatched, for regions to avoid);
    returns the centre of its largest piece (where a label goes), ``None`` if nothing shows."""
    best: tuple[float, np.ndarray] | None = None
    for piece in region.pieces:
        poly = polygon(piece, lo, hi)
        if poly is None:
            continue
        if alpha <= 0:
            pass
        elif hatch is None:
            ax.fill(poly[:, 0], poly[:, 1], color=colour, alpha=alpha, lw=0, zorder=zorder)
        else:
            ax.fill(
                poly[:, 0],
                poly[:, 1],
                fc="none",
                ec=colour,
                hatch=hatch,
                lw=0,
                alpha=alpha,
                zorder=zorder,
            )
        if lw > 0:
            ring = np.vstack([poly, poly[:1]]).T
            ax.plot(*ring, color=colour, lw=lw, ls=linestyle, zorder=zorder + 0.5)
        area = ConvexHull(poly).volume
        if best is None or area > best[0]:
            best = (area, poly.mean(axis=0))
    return None if best is None else best[1]


def check_bounds(bounds: tuple[Sequence[float], Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all(lo < hi):
        raise SpecError(f"bounds must be ((xlo, ylo), (xhi, yhi)) with lo < hi, got {bounds}")
    return lo, hi


def draw_regions(
    regions: Mapping[str, Region],
    path: str | os.PathLike[str],
    bounds: tuple[Sequence[float], Sequence[float]],
    trajectories: Sequence[np.ndarray] = (),
    coords: Sequence[str] = ("x", "y"),
    title: str | None = None,
) -> None:
    """Fill each named 2-D region (every piece, clipped to ``bounds = (lo, hi)``) in the shared
    style and label it at the centre of its largest piece; optionally overlay trajectories."""
    lo, hi = check_bounds(bounds)
    fig = Figure(figsize=(6, 6 * float((hi[1] - lo[1]) / (hi[0] - lo[0]))))
    ax = fig.subplots()
    cmap = colours(regions)
    for name, reg in regions.items():
        if reg.dim != 2:
            raise SpecError(f"region {name!r} has dimension {reg.dim}; only 2-D regions are drawn")
        avoid = is_avoid(name)
        at = fill_region(ax, reg, cmap[name], lo, hi, hatch="////" if avoid else None)
        if at is not None:
            ax.text(
                float(at[0]),
                float(at[1]),
                name,
                ha="center",
                va="center",
                fontsize=FONT,
                weight="bold",
                zorder=8,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
            )
    for Z in trajectories:
        Z = np.asarray(Z, dtype=float)
        ax.plot(Z[:, 0], Z[:, 1], "-", color="black", lw=0.8, alpha=0.7)
        ax.plot(Z[:1, 0], Z[:1, 1], "o", color="black", ms=3)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel(coords[0])
    ax.set_ylabel(coords[1])
    if title:
        ax.set_title(title)
    _save(fig, path)


def _save(fig: Figure, path: str | os.PathLike[str]) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
