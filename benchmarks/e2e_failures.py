"""Where a run's end-to-end failures happen: its final path policy rolled out from the initial
states, each failure charged to the hop it ended on, beside that hop's estimate from its own
start pool. A hop whose end-to-end failure rate is well above ``1 - estimate`` fails from the
states the path really hands over, which its pool did not hold.

Run: ``python benchmarks/e2e_failures.py RUN_DIR [RUN_DIR ...] [--n 1000]``. Results:
``benchmarks/results/e2e_failures.json`` (one row per run directory, with the load average).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def timeouts_on(ro: Any, pol: Any, edge: tuple[str, str], most: int = 8) -> dict[str, Any]:
    """What the runs that timed out on ``edge`` did over its ``horizon`` steps: their
    distance to the hop's target point at the start, closest and at the end, and how far they
    moved over the last 50 steps (near 0: stuck)."""
    import numpy as np

    i = ro.edges.index(edge)
    tp = np.asarray(pol.policies[edge].target_point, np.float64)
    rows = []
    for j in np.flatnonzero(ro.timed_out & (ro.segment == i))[:most]:
        z = ro.trajectories[j][-pol.horizon - 1 :]
        d = np.linalg.norm(z - tp, axis=1)
        moved = float(np.linalg.norm(np.diff(z[-51:], axis=0), axis=1).sum())
        rows.append(
            [
                round(float(d[0]), 2),
                round(float(d.min()), 2),
                round(float(d[-1]), 2),
                round(moved, 2),
                np.round(z[-1], 2).tolist(),
            ]
        )
    return {"columns": ["d_start", "d_min", "d_end", "moved_last50", "end"], "runs": rows}


def measure(run_dir: Path, n: int) -> dict[str, Any]:
    from refine.api import load_policy

    pol = load_policy(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    est = {(a, b): p for a, b, p, _ in summary["final"]["edges"]}
    t0 = time.perf_counter()
    ro = pol.rollout(n).runs
    hops = []
    for e, (entered, timeouts, unsafe) in ro.failures_by_edge().items():
        fails = timeouts + unsafe
        hops.append(
            {
                "edge": list(e),
                "estimate": est.get(e),
                "entered": entered,
                "timeouts": timeouts,
                "left_safe": unsafe,
                "e2e_success": round(1 - fails / entered, 4) if entered else None,
            }
        )
    lost = [h for h in hops if h["e2e_success"] is not None and h["estimate"] is not None]
    lost.sort(key=lambda h: h["e2e_success"] - h["estimate"])
    worst = sorted(hops, key=lambda h: -(h["timeouts"] + h["left_safe"]))[:5]
    for h in worst:
        h["timed_out_runs"] = timeouts_on(ro, pol, tuple(h["edge"]))
    return {
        "run": str(run_dir),
        "n": ro.n,
        "end_to_end": round(ro.p_hat, 4),
        "completed_not_satisfied": int((ro.completed & ~ro.satisfied).sum()),
        "failures": int((~ro.completed).sum()),
        "seconds": round(time.perf_counter() - t0, 1),
        "load_avg": os.getloadavg()[0],
        "worst_vs_estimate": lost[:10],
        "hops": hops,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/e2e_failures.json")
    a = ap.parse_args()
    rows = []
    for d in a.runs:
        row = measure(d, a.n)
        print(json.dumps({k: row[k] for k in ("run", "end_to_end", "failures", "seconds")}))
        for h in row["worst_vs_estimate"]:
            print("  ", h)
        rows.append(row)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
