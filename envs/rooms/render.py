"""Pictures of rooms layouts (matplotlib, Agg backend): walls, doors, labelled regions,
trajectories, in the style of :mod:`spectrl.draw` (the run pictures use the same)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import FancyArrow, Rectangle
from numpy.typing import NDArray

from envs.rooms.layout import RoomsLayout
from spectrl.draw import DPI, FONT, WALL_COLOUR, colours, is_avoid

BoxLike = tuple[Sequence[float], Sequence[float]]
RegionMap = Mapping[str, Sequence[BoxLike]]

_PALETTE = [
    "tab:green",
    "tab:red",
    "tab:blue",
    "tab:orange",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
]


def draw_layout(
    layout: RoomsLayout,
    ax: Any,
    *,
    regions: RegionMap | None = None,
    trajectories: Sequence[NDArray[np.floating[Any]]] = (),
    targets: Sequence[Sequence[float]] = (),
    label_rooms: bool = False,
) -> None:
    """Draw a layout into a matplotlib axis (its limits: the layout's extent)."""
    (x0, y0), (x1, y1) = layout.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    _draw_rooms(layout, ax, label_rooms)
    _draw_doors(layout, ax)
    _draw_regions(ax, regions or {})
    _draw_trajectories(ax, trajectories)
    for tgt in targets:
        ax.plot(tgt[0], tgt[1], "*", markersize=9, color="gold", markeredgecolor="black", zorder=7)


def _draw_rooms(layout: RoomsLayout, ax: Any, label_rooms: bool) -> None:
    (x0, y0), (x1, y1) = layout.extent
    ax.add_patch(
        Rectangle(
            (x0, y0), x1 - x0, y1 - y0, facecolor=WALL_COLOUR, edgecolor="black", lw=1.5, zorder=0
        )
    )
    for room in layout.rooms:
        (a, b), (c, d) = layout.room_box(room)
        ax.add_patch(Rectangle((a, b), c - a, d - b, facecolor="white", edgecolor="none", zorder=1))
        if label_rooms:
            ax.text(
                (a + c) / 2,
                b + 0.4,
                f"{room[0]},{room[1]}",
                ha="center",
                va="bottom",
                fontsize=6,
                color="0.5",
                zorder=2,
            )


def _draw_doors(layout: RoomsLayout, ax: Any) -> None:
    for axis, doors in (("x", layout.xdoors), ("y", layout.ydoors)):
        for key, door in doors.items():
            (a, b), (c, d) = layout.door_box(axis, key)
            ax.add_patch(
                Rectangle((a, b), c - a, d - b, facecolor="white", edgecolor="none", zorder=1)
            )
            if door.direction == 0:
                continue
            mx, my = (a + c) / 2, (b + d) / 2
            length = 0.8 * layout.wall * door.direction
            dx, dy = (length, 0.0) if axis == "x" else (0.0, length)
            ax.add_patch(
                FancyArrow(
                    mx - dx / 2,
                    my - dy / 2,
                    dx,
                    dy,
                    width=0.15,
                    head_width=0.6,
                    head_length=0.5,
                    color="tab:orange",
                    length_includes_head=True,
                    zorder=3,
                )
            )


def _draw_regions(ax: Any, regions: RegionMap) -> None:
    """Region boxes in the shared style: regions to avoid hatched black, the others filled."""
    cmap = colours(regions)
    for name, boxes in regions.items():
        color, avoid = cmap[name], is_avoid(name)
        for k, (lo, hi) in enumerate(boxes):
            ax.add_patch(
                Rectangle(
                    (lo[0], lo[1]),
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    facecolor="none" if avoid else color,
                    alpha=0.6 if avoid else 0.25,
                    hatch="////" if avoid else None,
                    edgecolor=color,
                    linewidth=1.2,
                    zorder=4,
                )
            )
            if k == 0:
                ax.text(
                    lo[0] + 0.2,
                    hi[1] - 0.2,
                    name,
                    ha="left",
                    va="top",
                    fontsize=FONT - 2,
                    color=color,
                    weight="bold",
                    zorder=6,
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.6},
                )


def _draw_trajectories(ax: Any, trajectories: Sequence[NDArray[np.floating[Any]]]) -> None:
    for t, traj in enumerate(trajectories):
        arr = np.asarray(traj, dtype=np.float64)
        if arr.ndim == 2 and len(arr) > 0:
            color = _PALETTE[t % len(_PALETTE)]
            ax.plot(arr[:, 0], arr[:, 1], "-", linewidth=1.0, alpha=0.8, zorder=5, color=color)
            ax.plot(arr[0, 0], arr[0, 1], "o", markersize=3, color="black", zorder=6)


def render_layout(
    layout: RoomsLayout,
    path: str | Path | None = None,
    *,
    regions: RegionMap | None = None,
    trajectories: Sequence[NDArray[np.floating[Any]]] = (),
    targets: Sequence[Sequence[float]] = (),
    title: str | None = None,
    size_inches: float = 6.0,
    dpi: int = 120,
    label_rooms: bool = False,
) -> Any:
    """Render a layout (walls grey, free space white, one-way doors as orange arrows) with
    labelled region boxes (``{name: [(lo, hi), ...]}``) and trajectories (``(T, 2)`` arrays).

    Writes a PNG to ``path`` if given; returns the matplotlib Figure (close it when done).
    """
    fig, ax = plt.subplots(figsize=(size_inches, size_inches), dpi=dpi)
    draw_layout(
        layout,
        ax,
        regions=regions,
        trajectories=trajectories,
        targets=targets,
        label_rooms=label_rooms,
    )
    ax.set_title(title if title is not None else layout.name, fontsize=FONT + 1)
    ax.set_xlabel("x", fontsize=FONT)
    ax.set_ylabel("y", fontsize=FONT)
    ax.tick_params(labelsize=FONT - 1)
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(str(path), format="png", dpi=max(dpi, DPI))
    return fig


def render_rgb(
    layout: RoomsLayout,
    *,
    regions: RegionMap | None = None,
    trajectories: Sequence[NDArray[np.floating[Any]]] = (),
    targets: Sequence[Sequence[float]] = (),
    size_inches: float = 4.0,
    dpi: int = 80,
) -> NDArray[np.uint8]:
    """The same picture as an ``(H, W, 3)`` uint8 array (for ``render_mode="rgb_array"``)."""
    fig = render_layout(
        layout,
        regions=regions,
        trajectories=trajectories,
        targets=targets,
        size_inches=size_inches,
        dpi=dpi,
    )
    try:
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        out: NDArray[np.uint8] = np.ascontiguousarray(rgba[:, :, :3], dtype=np.uint8)
    finally:
        plt.close(fig)
    return out
