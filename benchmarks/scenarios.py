"""The paper's individual-refinement scenarios end to end through ``python -m refine run``.

For each scenario (reach9, avoid9, add9, past9, or9) and seed, one run of the CLI's Algorithm 1
(DiRL edge policies, the four procedures, z3 verification of every candidate, certified export)
with the CLI's default budgets unless ``BUDGETS`` says otherwise (it records why). Per run:
initial and final end-to-end success with 95% Wilson intervals, the procedures accepted (in
order, with the edge and the edge estimate before/after), the candidates rejected by
verification, whether the scenario's intended procedure was accepted, PPO timesteps and
wall-clock seconds. Every run directory (log, summary, certified export) is kept under
``--runs``; the exported chain of each run is re-checked by the exact checker.

Run (one training process at a time):
``python benchmarks/scenarios.py [--seeds 3] [--only add9 or9 [--merge]]`` ->
``benchmarks/results/scenarios.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

SCENARIOS = ("reach9", "avoid9", "add9", "past9", "or9")
#: the procedure each scenario is built to need (paper, "Evaluation of Individual Refinements");
#: SeqRefine is ReachRefine + AvoidRefine, reported as seq_refine with the parts in its details
INTENDED = {
    "reach9": ("seq_refine", "reach_refine"),
    "avoid9": ("seq_refine", "avoid_refine"),
    "add9": ("add_refine", None),
    "past9": ("past_refine", None),
    "or9": ("or_refine", None),
}
#: per-scenario CLI options beyond the defaults, with the reason (empty: CLI defaults)
BUDGETS: dict[str, tuple[list[str], str]] = {}


def run_one(name: str, seed: int, runs: Path) -> dict[str, Any]:
    from refine.cli import main as cli

    out = runs / f"{name}-seed{seed}"
    if out.exists():
        import shutil

        shutil.rmtree(out)
    extra, why = BUDGETS.get(name, ([], "CLI defaults"))
    argv = ["run", name, "--seed", str(seed), "--out", str(out), "--no-progress", "--quiet", *extra]
    t0 = time.perf_counter()
    rc = cli(argv)
    seconds = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    first, last = summary["initial"], summary["final"]
    tried = summary["refinements_tried"]
    accepted = [
        {
            "procedure": a["procedure"],
            "parts": sorted(a["details"]) if a["procedure"] == "seq_refine" else [],
            "edge": a["edge"],
            "edge_success_before": a["success_before"],
            "route_success_after": a["success_after"],
            "description": a["description"],
        }
        for a in tried
        if a["accepted"]
    ]
    proc, part = INTENDED[name]
    intended = any(
        a["procedure"] == proc and (part is None or part in a["parts"]) for a in accepted
    )
    return {
        "scenario": name,
        "seed": seed,
        "exit_code": rc,
        "options": argv[1:],
        "budget_note": why,
        "initial_end_to_end": first["end_to_end"],
        "initial_end_to_end_ci95": first["end_to_end_ci"],
        "final_end_to_end": last["end_to_end"],
        "final_end_to_end_ci95": last["end_to_end_ci"],
        "initial_best_path": first["best_path"],
        "final_best_path": last["best_path"],
        "accepted": accepted,
        "intended_procedure": proc if part is None else f"{proc} ({part})",
        "intended_accepted": intended,
        "candidates_tried": len(tried),
        "rejected_by_verification": sum(not a["verified"] for a in tried),
        "timesteps_initial": first["timesteps"],
        "timesteps_refinement_training": sum(int(a["timesteps"]) for a in tried),
        "seconds": round(seconds, 1),
        "run_dir": str(out),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--only", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--runs", type=Path, default=Path("/tmp/autospec-scenario-runs"))
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/scenarios.json")
    ap.add_argument(
        "--merge", action="store_true", help="keep the rows of the other scenarios already in --out"
    )
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    if args.merge and args.out.exists():
        old = json.loads(args.out.read_text(encoding="utf-8"))["runs"]
        rows = [r for r in old if r["scenario"] not in args.only]
    t_all = time.perf_counter()
    for name in args.only:
        for seed in range(args.seeds):
            row = run_one(name, seed, args.runs)
            rows.append(row)
            procs = (
                ", ".join(
                    a["procedure"] + (f"[{'+'.join(a['parts'])}]" if a["parts"] else "")
                    for a in row["accepted"]
                )
                or "-"
            )
            print(
                f"{name} seed {seed}: {row['initial_end_to_end']:.3f} -> "
                f"{row['final_end_to_end']:.3f}; accepted {procs}; "
                f"intended {'yes' if row['intended_accepted'] else 'NO'}; "
                f"{row['seconds']:.0f} s",
                flush=True,
            )
            _write(args.out, rows, time.perf_counter() - t_all)


def _write(path: Path, rows: list[dict[str, Any]], seconds: float) -> None:
    from spectrl.atomic import atomic_write_text

    doc = {
        "benchmark": "scenarios",
        "description": __doc__.strip().splitlines()[0],
        "defaults": "python -m refine run: 40000 PPO timesteps per edge ('fast' PPO), 300 "
        "rollouts per edge and end-to-end, p = 0.99, centre shaping, stochastic "
        "evaluation, hull margin 0.5, AvoidRefine k = 10, at most 5 refinements",
        "budgets": {k: {"options": v[0], "why": v[1]} for k, v in BUDGETS.items()},
        "python": platform.python_version(),
        "machine": platform.machine(),
        "total_seconds": round(seconds, 1),
        "runs": rows,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
