"""The README's tables from ``benchmarks/results/experiments_*.json``.

``standing()``: per scenario, the newest run of each seed (and layout), beside the paper's
number and the goal: what a reader needs to know where the toolkit stands. ``history()``: every
row, oldest first, with the code and options it ran (the rows of older code are the record of
what each change did).

Run: ``python benchmarks/experiments.py table [--all]``.
"""

from __future__ import annotations

import json
from pathlib import Path
from statistics import mean
from typing import Any

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"

#: the paper's reported end-to-end success, before → after (Section 5)
PAPER = {
    "reach9": "0.15 → 0.85",
    "avoid9": "0.30 → 0.75",
    "add9": "0.20 → 0.90",
    "past9": "0.40 → 0.80",
    "or9": "0 → succeeds",
    "hundred": "≈0 → ≈0.6",
    "random100": "≈0.2 → ≈0.6 (plateau ≈0.5), 390 ± 42 s on 6 cores",
    "panda_wall": "improves (ReachRefine on the first edge, PastRefine on the second)",
}
DIRL_SPECS = (("9rooms", 3), ("9rooms", 4), ("9rooms", 5), ("16rooms", 3))
#: the goal of issue 11, per scenario
GOAL = {
    "reach9": "≥ 0.95 on 5/5 seeds",
    "avoid9": "≥ 0.95 on 5/5 seeds",
    "add9": "≥ 0.95 on 5/5 seeds",
    "past9": "≥ 0.90 on 5/5 seeds",
    "or9": "≥ 0.95 on 5/5 seeds",
    "hundred": "≥ 0.85",
    "random100": "mean ≥ 0.80 over 5 layouts, each ≥ 0.60, ≤ 390 s",
    "panda_wall": "≥ 0.80",
    **{f"dirl_{w}_spec{k}": "≥ 0.95 on 5/5 seeds" for w, k in DIRL_SPECS},
}


def rows() -> list[tuple[str, dict[str, Any]]]:
    """(experiment, row) for every row of every results file, in file order."""
    out = []
    for f in sorted(RESULTS.glob("experiments_*.json")):
        doc = json.loads(f.read_text())
        # the file names the experiment: an older file may carry another's name inside
        out += [(f.stem.removeprefix("experiments_"), r) for r in doc["rows"]]
    return out


def fmt(e: dict[str, Any]) -> str:
    return f"{e['end_to_end']:.3f}" if e.get("measured") else "not measured"


def latest(all_rows: list[tuple[str, dict[str, Any]]]) -> dict[str, list[dict[str, Any]]]:
    """Per scenario (and budget, where a scenario ran at several), the newest row of each
    (seed, layout) of the AutoSpec runs with DiRL; the files named ``<name>_<variant>`` (the
    learner alone, LSTS, one chain) are other experiments."""
    newest: dict[tuple[str, int, bool, int, int, int], dict[str, Any]] = {}
    for experiment, r in all_rows:
        if "_" not in experiment:
            c = r["config"]
            target, h = Path(r["target"]).stem, c.get("edge_horizon", 0)
            det = bool(c.get("deterministic"))
            newest[(target, h, det, c["timesteps"], c["seed"], c.get("layout", -1))] = r
    budgets: dict[str, set[int]] = {}
    for target, _h, _d, b, _s, _l in newest:
        budgets.setdefault(target, set()).add(b)
    out: dict[str, list[dict[str, Any]]] = {}
    for (target, h, det, b, _s, _l), r in sorted(newest.items(), key=lambda kv: kv[0]):
        name = target if len(budgets[target]) == 1 else f"{target} at {b // 1000}k"
        name += f", {h} steps per edge" if h else ""
        name += ", mean actions" if det else ""
        out.setdefault(name, []).append(r)
    return out


def standing() -> str:
    lines = [
        "| scenario | runs (newest per seed/layout) | end-to-end after: each | mean (min) "
        "| intended procedure accepted | s per run (median) | s to 0.6 / 0.8 (median) | paper "
        "| goal |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for target, rs in latest(rows()).items():
        vals = [r["final"]["end_to_end"] if r["final"].get("measured") else 0.0 for r in rs]
        runs = ", ".join(
            f"layout {r['config']['layout']}"
            if r["config"].get("layout", -1) >= 0
            else f"seed {r['config']['seed']}"
            for r in rs
        )
        intended = [r.get("intended") for r in rs if r.get("intended")]
        got = sum(r.get("intended") in r["accepted"] for r in rs)
        seconds = sorted(r["seconds"] for r in rs)
        lines.append(
            f"| {target} | {runs} | {', '.join(fmt(r['final']) for r in rs)} "
            f"| {mean(vals):.3f} ({min(vals):.3f}) "
            f"| {f'{intended[0]}: {got}/{len(rs)}' if intended else '-'} "
            f"| {seconds[len(seconds) // 2]:.0f} | {_to(rs, '0.6')} / {_to(rs, '0.8')} "
            f"| {PAPER.get(_base(target), '-')} "
            f"| {GOAL.get(_base(target), '-')} |"
        )
    return "\n".join(lines)


def _to(rs: list[dict[str, Any]], level: str) -> str:
    """The median seconds the runs took to first reach ``level`` end to end, over the runs
    that record it (``seconds_to``), a run that never did counting as the slowest; ``-`` if
    none records it (older rows), with ``(of k)`` when only k of the runs do."""
    known = [r["seconds_to"][level] for r in rs if level in r.get("seconds_to", {})]
    if not known:
        return "-"
    ts = sorted(known, key=lambda t: (t is None, t or 0.0))
    mid = ts[len(ts) // 2]
    out = "never" if mid is None else f"{mid:.0f}"
    return out if len(known) == len(rs) else f"{out} (of {len(known)})"


def _base(name: str) -> str:
    """The scenario of a standing row's name (``add9 at 80k``, ``dirl_9rooms_spec3, 21 ...``)."""
    return name.split()[0].rstrip(",")


def _options(r: dict[str, Any]) -> str:
    from refine.config import RunConfig

    c, run = r["config"], ""
    if c.get("max_refinements", 10) != 10:
        run += f", --max-refinements {c['max_refinements']}"
    if c.get("workers", 1) > 1:
        run += f", {c['workers']} workers"
    if c.get("restarts", 0) > 0:
        run += f", --restarts {c['restarts']}"
    if c.get("unstick", 0) > 0:
        run += f", --unstick {c['unstick']} --unstick-steps "
        run += str(c.get("unstick_steps", RunConfig.unstick_steps))
    if c.get("branches", 1) > 1:
        run += f", --branches {c['branches']}"
    if c.get("hop_horizon", 0) > 0:  # rows from before it had no cap
        run += f", --hop-horizon {c['hop_horizon']:g}"
    if c.get("hop_stop", 0) > 0:  # rows from before it stopped at --stop-at
        run += f", --hop-stop {c['hop_stop']:g}"
    for key in ("hop_keep", "route_first"):  # speed options, off (0) by default
        if c.get(key, 0) > 0:
            run += f", --{key.replace('_', '-')} {c[key]:g}"
    return run


def history() -> str:
    lines = [
        "| experiment | run | end-to-end before → after [95%] | product after | accepted "
        "| timesteps | s |",
        "|---|---|---|---|---|---|---|",
    ]
    for experiment, r in rows():
        a, b = r["initial"], r["final"]
        run = f"{Path(r['target']).stem} seed {r['config']['seed']}"
        if r["config"].get("layout", -1) >= 0:
            run += f" layout {r['config']['layout']}"
        if r.get("finished") is False:
            run += f" (stopped after {len(r['accepted'])} steps)"
        if r.get("commit"):
            run += f", code {r['commit']}"
        run += _options(r)
        after = fmt(b)
        if b.get("measured") and b.get("end_to_end_ci"):
            lo, hi = b["end_to_end_ci"]
            after += f" [{lo:.3f}, {hi:.3f}]"
        product = f"{b['product']:.3f}" if b.get("measured") else "-"
        steps = f"{r['timesteps'] / 1e6:.2f} M" if r.get("timesteps") else "-"
        lines.append(
            f"| {experiment} | {run} | {fmt(a)} → {after} | {product} | "
            f"{', '.join(r['accepted']) or '-'} | {steps} | {r['seconds']:.0f} |"
        )
    return "\n".join(lines)
