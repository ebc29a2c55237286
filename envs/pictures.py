"""``python -m envs.pictures OUTDIR [--only NAME ...] [--seed N]``: one PNG per scenario with its
layout and labelled spec regions (``NAME.png``) and one per spec with the compiled abstract graph
(``NAME_graph.png``, or ``NAME_KEY_graph.png`` for scenarios with several specs).

The rooms pictures come from :meth:`envs.scenarios.base.Scenario.render` (walls grey, one-way
doors as orange arrows, derived ``NOT_*`` complements not drawn); the Panda picture is a side
view (y-z projection: the wall between START and GREEN, RED over its top).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle

from envs.scenarios import get_scenario, scenario_names, spec_for
from spectrl.draw import DPI, FONT, draw_graph, is_avoid, region_colour
from spectrl.formula import format_formula
from spectrl.specfile import Spec

PANDA = "panda_wall"


def _title(name: str, env: str | None, formula: str) -> str:
    lines = textwrap.wrap(formula, 52)
    return "\n".join([f"{name} ({env})" if env else name, *lines])


def scenario_pictures(name: str, outdir: Path, seed: int = 0) -> list[Path]:
    """Write the pictures of one scenario (a name of :func:`scenario_names` or ``panda_wall``);
    returns the files written."""
    outdir.mkdir(parents=True, exist_ok=True)
    if name == PANDA:
        spec = spec_for(PANDA)
        return [panda_picture(spec, outdir / f"{PANDA}.png"), _graph(spec, PANDA, outdir, None)]
    sc = get_scenario(name, **({"seed": seed} if name == "random100" else {}))
    label = sc.name
    specs = {k: sc.load_spec(k) for k in sc.specs}
    formula = (
        format_formula(next(iter(specs.values())).formula)
        if len(specs) == 1
        else (f"{len(specs)} specs: " + ", ".join(specs))
    )
    fig = sc.render(
        outdir / f"{label}.png", title=_title(label, sc.env_id, formula), label_rooms=True
    )
    plt.close(fig)
    out = [outdir / f"{label}.png"]
    for key, spec in specs.items():
        out.append(_graph(spec, label, outdir, key if len(specs) > 1 else None))
    return out


def _graph(spec: Spec, label: str, outdir: Path, key: str | None) -> Path:
    path = outdir / (f"{label}_{key}_graph.png" if key else f"{label}_graph.png")
    title = "\n".join(textwrap.wrap(f"{spec.name}: {format_formula(spec.formula)}", 80))
    draw_graph(spec.compile(), path, title=title)
    return path


def panda_picture(spec: Spec, path: Path) -> Path:
    """Side view (y horizontal, z up) of the Panda spec's boxes."""
    # RED and GREEN keep the colours they are named after; the rest as in every picture
    colours = {"RED": "tab:red", "GREEN": "tab:olive", "WORKSPACE": "none"}
    fig, ax = plt.subplots(figsize=(6, 5), dpi=110)
    try:
        for rname, reg in spec.regions.items():
            lo, hi = (tuple(float(v) for v in x) for x in reg.bounding_box())
            colour = colours.get(rname) or region_colour(rname)
            avoid = is_avoid(rname)
            ax.add_patch(
                Rectangle(
                    (lo[1], lo[2]),
                    hi[1] - lo[1],
                    hi[2] - lo[2],
                    facecolor="none" if avoid else colour,
                    hatch="////" if avoid else None,
                    alpha=0.35 if colour != "none" and not avoid else 1,
                    edgecolor="black" if rname == "WORKSPACE" else colour,
                    linewidth=1.2,
                    zorder=3 if rname == "RED" else 2,
                )
            )
            if rname != "WORKSPACE":
                ax.text(
                    (lo[1] + hi[1]) / 2,
                    hi[2] + 0.01,
                    rname,
                    ha="center",
                    va="bottom",
                    fontsize=FONT,
                    weight="bold",
                    zorder=5,
                )
        (lo, hi) = (tuple(float(v) for v in x) for x in spec.regions["WORKSPACE"].bounding_box())
        ax.set_xlim(lo[1] - 0.02, hi[1] + 0.02)
        ax.set_ylim(0.0, hi[2] + 0.05)
        ax.set_aspect("equal")
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z (m)")
        ax.set_title(_title(PANDA, spec.env, format_formula(spec.formula)), fontsize=10)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(str(path), format="png", dpi=DPI)
    finally:
        plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m envs.pictures", description=__doc__)
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=[*scenario_names(), PANDA])
    parser.add_argument("--seed", type=int, default=0, help="random100's layout seed")
    args = parser.parse_args(argv)
    for name in args.only or [*scenario_names(), PANDA]:
        for path in scenario_pictures(name, args.outdir, seed=args.seed):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
